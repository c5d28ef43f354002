"""RPTC: the robust predefined-time tracking control of Zhang et al. (2020), eqs. (20)–(25), (33).

With e = q − q_d, ė = q̇ − q̇_d (5) and the constant M0 = 2/(γ1+γ2)·I (14):

    η    = −C0(q,q̇)q̇ − g0(q) − M0 q̈_d                                          (20)
    χ    = ė + λ Sig^α(e)                                                       (21)
    u    = −η + u_r0 + u_r1                                                     (22)
    u_r0 = −λα M0 diag(|e_i|^(α−1)) ė − M0 Sgn(χ) ėᵀe
           − M0 Sgn(χ) exp((Σ_i |χ_i| + ½|e_i|²)^(r−1)) / ((r−1)Tc)            (23)
    u_r1 = −(γ1+γ2)/2 · M0 Sgn(χ) w  =  −Sgn(χ) w                               (24)
    w    = (ā0 + ā1‖q̇‖² + σ‖u_r0 − η‖) / (1 − σ),   σ = (γ2−γ1)/(γ1+γ2)        (25), (17)

Sgn is replaced by the smoothed sign (33), (e^{κx} − 1)/(e^{κx} + 1) = tanh(κx/2), unless
``sign = "hard"``. C0 q̇ + g0 is one ``rnea(q, q̇, 0)`` call of the nominal model (what
``nonLinearEffects`` computes; ``rnea`` because its batched twin ``rneaInParallel`` exists). λ is
a scalar or one gain per joint (Table 1 prints diag{5, 5}). The law itself is one compiled
kernel (:func:`_law`, with the shared pieces of :mod:`._kernels`) called by
:meth:`RPTC.compute_torque` and by the simulator's fast path (:meth:`RPTC.compiled_law`, single
and batched runs alike).

The exponent of (23) is checked before exp(·) is taken: above :data:`EXP_LIMIT` the law cannot
be evaluated in floating point and :class:`~rptc_pin.errors.DivergenceError` is raised, which
the simulator turns into a flagged, saved ``diverged`` run.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import ClassVar

import numpy as np
import pinocchio as pin
from numba import njit

from ..errors import ConfigError, DivergenceError
from ..sim.log import batch_buffer
from ..util.jit import BufferTable, entry_point, f64_view, table_int
from ._kernels import EXP_LIMIT, REACH_LIMIT, reaching_term, sliding_variable, smooth_sign
from .base import (
    CompiledLaw,
    Controller,
    ControllerContext,
    Params,
    Reference,
    SampledReference,
    StateViews,
    check_state_buffers,
    is_number,
    joint_vector,
    require,
)

__all__ = ["EXP_LIMIT", "REACH_LIMIT", "RPTC", "RPTCParams", "load_batch_kernel"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class RPTCParams(Params):
    """Parameters of RPTC; defaults are the paper's Table 1.

    Attributes:
        lam: λ of (21), scalar or per joint, > 0 [1/s · rad^(1−α)].
        alpha: α > 1 of (21).
        r: r > 1 of (23).
        Tc: predefined time Tc > 0 of (23) [s].
        a0, a1: ā0 [N·m] and ā1 [N·m·s²/rad²] of the uncertainty bound (18), ≥ 0.
        kappa: κ > 0 of the smoothed sign (33).
        gamma1, gamma2: bounds of M⁻¹ (15); ``None`` takes the automatic bounds.
        sign: ``"smooth"`` (eq. (33)) or ``"hard"`` (eq. (3)).
    """

    lam: float | tuple[float, ...] = 5.0
    alpha: float = 1.1
    r: float = 1.2
    Tc: float = 1.8
    a0: float = 12.0
    a1: float = 2.8
    kappa: float = 100.0
    gamma1: float | None = None
    gamma2: float | None = None
    sign: str = "smooth"

    #: search space of ``rptc-pin tune`` (Tc is the law's specification, not a gain: fixed)
    tunable: ClassVar[Mapping[str, tuple]] = {
        "lam": (0.5, 100.0, "log"), "alpha": (1.01, 2.0), "r": (1.01, 3.0), "kappa": (10.0, 1000.0, "log"),
        "a0": (0.1, 100.0, "log"), "a1": (0.01, 30.0, "log"),
    }  # fmt: skip

    def validate(self, n: int) -> None:
        joint_vector(self.lam, n, "rptc: lam")
        require(is_number(self.alpha) and self.alpha > 1, f"rptc: alpha must be > 1, got {self.alpha}")
        require(is_number(self.r) and self.r > 1, f"rptc: r must be > 1, got {self.r}")
        require(is_number(self.Tc) and self.Tc > 0, f"rptc: Tc must be > 0, got {self.Tc}")
        require(is_number(self.a0) and self.a0 >= 0, f"rptc: a0 must be ≥ 0, got {self.a0}")
        require(is_number(self.a1) and self.a1 >= 0, f"rptc: a1 must be ≥ 0, got {self.a1}")
        require(is_number(self.kappa) and self.kappa > 0, f"rptc: kappa must be > 0, got {self.kappa}")
        require(self.sign in ("smooth", "hard"), f"rptc: sign must be 'smooth' or 'hard', got {self.sign!r}")
        if (self.gamma1 is None) != (self.gamma2 is None):
            raise ConfigError("rptc: give both gamma1 and gamma2, or neither (automatic bounds)")
        if self.gamma1 is not None:
            require(
                is_number(self.gamma1) and is_number(self.gamma2) and 0 < self.gamma1 < self.gamma2,
                f"rptc: need 0 < gamma1 < gamma2, got gamma1={self.gamma1}, gamma2={self.gamma2}",
            )


class RPTC(Controller):
    """Robust predefined-time control, eqs. (20)–(25) with the smoothed sign (33)."""

    name = "rptc"
    Params = RPTCParams

    def __init__(self, context: ControllerContext, params: RPTCParams) -> None:
        super().__init__(context, params)
        p = params
        if p.gamma1 is None:
            if context.bounds is None:
                raise ConfigError("rptc: gamma1/gamma2 not given and no automatic bounds available")
            g1, g2 = context.bounds.gamma1_used, context.bounds.gamma2_used
        else:
            g1, g2 = float(p.gamma1), float(p.gamma2)
        self.gamma1, self.gamma2 = g1, g2
        self.M0 = 2.0 / (g1 + g2)  # (14) [kg·m²], times I
        self.sigma = (g2 - g1) / (g1 + g2)  # (17)
        self.lam = np.array(joint_vector(p.lam, self.n, "rptc: lam"))  # (n,)
        self.alpha = float(p.alpha)
        self.r = float(p.r)
        self.Tc = float(p.Tc)
        self.a0, self.a1 = float(p.a0), float(p.a1)
        self.half_kappa = 0.5 * float(p.kappa)
        self.hard = p.sign == "hard"
        self.u_r1_gain = 0.5 * (g1 + g2) * self.M0  # (γ1+γ2)/2 · M0 of (24), = 1
        self._model = context.nominal
        self._data = context.nominal.createData()
        self._zero = np.zeros(self.n)  # q̈ = 0: rnea(q, q̇, 0) = C0(q,q̇)q̇ + g0(q)
        self._P = _pack(self)  # scalar parameters of the kernel
        self._last: dict[str, np.ndarray] = {}

    @property
    def predefined_time(self) -> float:
        """Tc of (23) [s]: e and ė reach 0 within it from any initial state (Theorem 1)."""
        return self.Tc

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        q = np.ascontiguousarray(q, dtype=np.float64)
        v = np.ascontiguousarray(v, dtype=np.float64)
        ref_q, ref_v, ref_a = (np.ascontiguousarray(x, dtype=np.float64) for x in ref)
        u, L, sg = np.empty(self.n), np.empty(self.n + 1), np.empty(self.n)
        nle = pin.rnea(self._model, self._data, q, v, self._zero)  # C0(q,q̇)q̇ + g0(q), (n,) [N·m]
        status = _law(q, v, nle, ref_q, ref_v, ref_a, self._P, u, L, sg)
        if status != _OK:
            raise self._overflow(status)
        self._last = {"chi": L[: self.n], "w": L[self.n :]}
        return u

    @classmethod
    def has_batched_law(cls) -> bool:
        """True: :meth:`compiled_law` steps any number of states (unless a subclass overrides
        :meth:`compute_torque`, whose law is then not this kernel's)."""
        return cls.compute_torque is RPTC.compute_torque

    def compiled_law(self, reference: SampledReference, state: StateViews) -> CompiledLaw | None:
        """The law bound to a sampled reference and to the simulator's state buffers.

        Same law, same floating-point results as :meth:`compute_torque`, without the per-step
        conversions: the reference rows are indexed inside the compiled kernel, χ and w are
        written straight into per-run logs, and the kernel is called through its compiled entry
        point (no per-call type dispatch, :func:`rptc_pin.util.jit.entry_point`), which the fixed
        types of the bound buffers make safe. One state: one ``rnea`` of the nominal model per
        sample; B states: C0 q̇ + g0 of all of them is one ``pinocchio.rneaInParallel`` call
        (q̈ = 0) on a pool of the nominal model, then the kernel runs row by row (each row's
        torque is the single run's, to the last bit).

        Returns None for a subclass that overrides :meth:`compute_torque`.

        Raises:
            ValueError: for one state, ``state.q[0]`` or ``state.v[0]`` is not an (n,)
                C-contiguous float64 array.
        """
        if type(self).compute_torque is not RPTC.compute_torque:
            return None
        n = self.n
        Q, V, rows = state.q, state.v, state.rows
        B = Q.shape[0]
        R = reference.stacked()  # (T, 3n)
        L = batch_buffer(B, R.shape[0], n + 1)  # logged [χ | w] per run and sample, (B, T, n + 1)
        U = np.empty((B, n))  # [N·m]
        status = np.full(B, _OK)  # per running row: _OK or the exponent of (23) it stopped at
        P, overflow = self._P, self._overflow

        def failure(i: int) -> DivergenceError | None:
            return None if status[i] == _OK else overflow(float(status[i]))

        if B == 1:
            q, v = Q[0], V[0]
            check_state_buffers("rptc", n, q, v)
            model, data, zero, rnea = self._model, self._data, self._zero, pin.rnea
            # the kernel's buffers as one integer (BufferTable); C0 q̇ + g0 read where rnea writes
            # it, the nominal data's own tau. Compiled (first run ever) or loaded now, not inside
            # the timed loop.
            buffers = [q, v, data.tau, R, P, U[0], L[0], status, np.empty(n)]  # np.empty: _law's scratch
            table = BufferTable(buffers, (n, R.shape[0]), owner=data)
            tab = table.address
            kernel = entry_point(_step_row, 0, tab)

            def step(k: int, m: int, _keep=table) -> int:  # _keep: the table's buffers live with the law
                rnea(model, data, q, v, zero)
                return kernel(k, tab)

        else:
            NLE, Z = np.empty((B, n)), np.zeros((B, n))  # C0 q̇ + g0 [N·m]; q̈ = 0
            threads = max(int(state.num_threads), 1)
            pool = pin.ModelPool(self._model, threads)
            rnea_par = pin.rneaInParallel
            kernel = load_batch_kernel()

            def step(k: int, m: int) -> int:
                q, v, nle = Q[:m], V[:m], NLE[:m]
                rnea_par(threads, pool, q.T, v.T, Z[:m].T, nle.T)  # (n, m) column-major views
                return kernel(k, q, v, nle, R, P, U, rows, L, status)

        return CompiledLaw(step=step, torque=U, failure=failure, internals={"chi": L[..., :n], "w": L[..., n:]})

    def _overflow(self, expo: float) -> DivergenceError:
        """The error of eq. (23) for the exponent ``expo`` the kernel stopped at."""
        if not expo <= EXP_LIMIT:
            return DivergenceError(
                f"exp(·) of eq. (23) overflows: exponent (Σ|χ|+½|e|²)^(r−1) = {expo:.4g} > {EXP_LIMIT:g}"
            )
        reach = math.exp(expo) / ((self.r - 1.0) * self.Tc)
        return DivergenceError(
            f"exp(·) of eq. (23) overflows: exp({expo:.4g}) gives a reaching torque of "
            f"{self.M0 * reach:.3g} N·m (> {REACH_LIMIT:g})"
        )

    def internals(self) -> dict[str, np.ndarray]:
        """χ of (21), (n,), and w of (25), (1,), at the last call."""
        return self._last


# --- the law, compiled -------------------------------------------------------------------------
# One sample of eqs. (20)-(25) as a scalar loop over the joints, compiled by numba (no fast-math:
# IEEE arithmetic, no reassociation). compute_torque and the compiled law (one state or many)
# all call this one function, so they agree to the last bit.

_OK = -1.0  # status of a successful call; any other value is the offending exponent of (23)
# layout of the parameter vector P of _law: 10 scalars, then λ per joint
_M0, _ALPHA, _R, _TC, _A0, _A1, _HALF_KAPPA, _SIGMA, _UR1_GAIN, _HARD, _LAM = range(11)


def _pack(c: RPTC) -> np.ndarray:
    P = np.empty(_LAM + c.n)
    P[_M0], P[_ALPHA], P[_R], P[_TC] = c.M0, c.alpha, c.r, c.Tc
    P[_A0], P[_A1], P[_HALF_KAPPA], P[_SIGMA] = c.a0, c.a1, c.half_kappa, c.sigma
    P[_UR1_GAIN], P[_HARD] = c.u_r1_gain, float(c.hard)
    P[_LAM:] = c.lam
    return P


@njit(cache=True)
def _law(q, v, nle, qd, vd, ad, P, u, L, sg) -> float:
    """RPTC at one sample: writes u (n,) [N·m] and L = [χ | w] (n + 1,); returns _OK or the
    exponent of (23). ``sg`` (n,) is scratch (Sgn(χ), used twice).

    ``nle`` is C0(q,q̇)q̇ + g0(q) of the nominal model; (qd, vd, ad) the reference. When the
    exponent of (23) is beyond EXP_LIMIT (or NaN), or the reaching torque beyond REACH_LIMIT, the
    exponent is returned and u is left unspecified.
    """
    n = q.shape[0]
    M0, alpha, r = P[_M0], P[_ALPHA], P[_R]
    s = 0.0  # Σ_i |χ_i| + ½|e_i|²
    ee = 0.0  # eᵀe
    ede = 0.0  # ėᵀe
    vv = 0.0  # q̇ᵀq̇
    for i in range(n):
        e = q[i] - qd[i]  # (5) [rad]
        ed = v[i] - vd[i]  # [rad/s]
        lam = P[_LAM + i]
        c, pow_e = sliding_variable(e, ed, lam, alpha)  # (21)
        L[i] = c
        s += abs(c)
        ee += e * e
        ede += ed * e
        vv += v[i] * v[i]
        # keep what (23) needs per joint in u: λα|e_i|^(α−1) ė_i, finished below
        u[i] = lam * alpha * pow_e * ed
    s += 0.5 * ee
    expo, reach = reaching_term(s, r, P[_TC])  # (23), +inf beyond EXP_LIMIT
    if M0 * reach > REACH_LIMIT:
        return expo
    hard = P[_HARD] != 0.0
    hk = P[_HALF_KAPPA]
    dd = 0.0  # ‖u_r0 − η‖²
    for i in range(n):
        eta = -nle[i] - M0 * ad[i]  # (20) [N·m]
        sgn = sg[i] = smooth_sign(L[i], hk, hard)  # (3) or (33)
        ur0 = -M0 * (u[i] + sgn * (ede + reach))  # (23)
        d = ur0 - eta
        dd += d * d
        u[i] = -eta + ur0  # u = −η + u_r0 (+ u_r1 below), (22)
    sigma = P[_SIGMA]
    wk = (P[_A0] + P[_A1] * vv + sigma * math.sqrt(dd)) / (1.0 - sigma)  # (25)
    g = P[_UR1_GAIN] * wk
    for i in range(n):
        u[i] = u[i] - g * sg[i]  # u_r1 = −(γ1+γ2)/2·M0 Sgn(χ) w, (24)
    L[n] = wk
    return _OK


@njit(cache=True)
def _step_row(k, tab) -> int:
    """_law at sample k of the bound reference R = [q_d | q̇_d | q̈_d], (T, 3n), [χ | w] into L[k],
    on the buffers of a :class:`~rptc_pin.util.jit.BufferTable` [q, v, nle, R, P, u, L, status,
    scratch | n, T]: 0, or 1 with the exponent of (23) in status[0]."""
    n, T = table_int(tab, 9), table_int(tab, 10)
    R, L = f64_view(tab, 3, (T, 3 * n)), f64_view(tab, 6, (T, n + 1))
    P = f64_view(tab, 4, _LAM + n)
    q, v, nle, u = f64_view(tab, 0, n), f64_view(tab, 1, n), f64_view(tab, 2, n), f64_view(tab, 5, n)
    st = _law(q, v, nle, R[k, :n], R[k, n : 2 * n], R[k, 2 * n :], P, u, L[k], f64_view(tab, 8, n))
    if st != _OK:
        f64_view(tab, 7, 1)[0] = st
        return 1
    return 0


def load_batch_kernel():
    """The compiled entry point of the batched kernel (:func:`_step_batch`), compiled or loaded
    from numba's cache now, for the arguments :meth:`RPTC.compiled_law` passes: states as strided
    (m, n) views (any strides: typed as such, which C-ordered arrays also satisfy) and logs as
    ``batch_buffer`` lays them out. Sweep workers call it when they start (:func:`rptc_pin.sweep`), so that their
    first chunk does not pay it."""
    L = batch_buffer(2, 2, 2)  # a strided (B, T, m) buffer (T = 1 or B = 1 would be C-ordered)
    Q = np.zeros((2, 2, 1))[:, 0]  # a strided (m, n) view
    M, rows, status = np.zeros((1, 1)), np.zeros(1, dtype=np.int64), np.zeros(1)
    return entry_point(_step_batch, 0, Q, Q, Q, M, status, M, rows, L, status)


@njit(cache=True)
def _step_batch(k, Q, V, NLE, R, P, U, rows, L, status) -> int:
    """_law at sample k for every row b of (Q, V, NLE), (m, n), torque into U[b]; logs [χ | w]
    of row b in L[rows[b], k] ((B, T, n + 1)) and its status in status[b]; returns how many
    failed."""
    n = Q.shape[1]
    qd, vd, ad = R[k, :n], R[k, n : 2 * n], R[k, 2 * n :]
    sg = np.empty(n)  # scratch of _law
    failed = 0
    for b in range(Q.shape[0]):
        status[b] = _law(Q[b], V[b], NLE[b], qd, vd, ad, P, U[b], L[rows[b], k], sg)
        if status[b] != _OK:
            failed += 1
    return failed
