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
kernel (:func:`_law`) shared by :meth:`RPTC.compute_torque`, the simulator's fast path
(:meth:`RPTC.fast_law`) and batched runs (:meth:`RPTC.batch_law`).

The exponent of (23) is checked before exp(·) is taken: above :data:`EXP_LIMIT` the law cannot
be evaluated in floating point and :class:`~rptc_pin.errors.DivergenceError` is raised, which
the simulator turns into a flagged, saved ``diverged`` run.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
from numba import njit

from .._jit import entry_point
from ..errors import ConfigError, DivergenceError
from ..log import batch_buffer
from .base import (
    Controller,
    ControllerContext,
    Params,
    Reference,
    check_state_buffers,
    joint_vector,
    require,
)

__all__ = ["EXP_LIMIT", "REACH_LIMIT", "RPTC", "RPTCParams"]

#: Largest exponent accepted in exp(·) of eq. (23): exp(709.78) is the largest finite double.
EXP_LIMIT = 700.0
#: Largest reaching torque M0·exp(·)/((r−1)Tc) of eq. (23) treated as a number rather than an
#: overflow [N·m]: far beyond any actuator, and beyond what an RK4 step can integrate.
REACH_LIMIT = 1e9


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

    def validate(self, n: int) -> None:
        joint_vector(self.lam, n, "rptc: lam")
        require(_num(self.alpha) and self.alpha > 1, f"rptc: alpha must be > 1, got {self.alpha}")
        require(_num(self.r) and self.r > 1, f"rptc: r must be > 1, got {self.r}")
        require(_num(self.Tc) and self.Tc > 0, f"rptc: Tc must be > 0, got {self.Tc}")
        require(_num(self.a0) and self.a0 >= 0, f"rptc: a0 must be ≥ 0, got {self.a0}")
        require(_num(self.a1) and self.a1 >= 0, f"rptc: a1 must be ≥ 0, got {self.a1}")
        require(_num(self.kappa) and self.kappa > 0, f"rptc: kappa must be > 0, got {self.kappa}")
        require(self.sign in ("smooth", "hard"), f"rptc: sign must be 'smooth' or 'hard', got {self.sign!r}")
        if (self.gamma1 is None) != (self.gamma2 is None):
            raise ConfigError("rptc: give both gamma1 and gamma2, or neither (automatic bounds)")
        if self.gamma1 is not None:
            require(
                _num(self.gamma1) and _num(self.gamma2) and 0 < self.gamma1 < self.gamma2,
                f"rptc: need 0 < gamma1 < gamma2, got gamma1={self.gamma1}, gamma2={self.gamma2}",
            )


def _num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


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
        u, L = np.empty(self.n), np.empty(self.n + 1)
        nle = pin.rnea(self._model, self._data, q, v, self._zero)  # C0(q,q̇)q̇ + g0(q), (n,) [N·m]
        status = _law(q, v, nle, ref_q, ref_v, ref_a, self._P, u, L)
        if status != _OK:
            raise self._overflow(status)
        self._last = {"chi": L[: self.n], "w": L[self.n :]}
        return u

    def fast_law(
        self, q_d: np.ndarray, v_d: np.ndarray, a_d: np.ndarray, q: np.ndarray, v: np.ndarray
    ):
        """The law bound to a whole sampled reference and to the state buffers of a simulator,
        for :func:`rptc_pin.simulate.simulate`.

        Same law, same floating-point results as :meth:`compute_torque`, without the per-step
        conversions: the reference rows are indexed inside the compiled kernel, χ and w are
        written straight into per-run logs, and the kernel is called through its compiled entry
        point (no per-call type dispatch, :func:`rptc_pin._jit.entry_point`), which the fixed
        types of the bound buffers make safe.

        Args:
            q_d, v_d, a_d: the reference at every sample, (T, n) each.
            q, v: the simulator's state buffers, (n,) C-contiguous float64 arrays (views are
                fine) that it rewrites in place before each call of ``step``.

        Returns:
            ``(step, internals)``: ``step(k) -> u`` is the torque at sample k for the state held
            in (q, v) at that moment, (n,) [N·m] (a buffer reused by the next call);
            ``internals`` maps ``"chi"`` to (T, n) and ``"w"`` to (T, 1) arrays that ``step``
            fills at row k (NaN where never called).

        Raises:
            ValueError: q or v is not an (n,) C-contiguous float64 array.
        """
        n = self.n
        check_state_buffers("rptc", n, q, v)
        R = np.ascontiguousarray(np.hstack([q_d, v_d, a_d]), dtype=np.float64)  # (T, 3n)
        L = np.full((R.shape[0], n + 1), np.nan)  # logged [χ | w] per sample
        u = np.empty(n)
        model, data, zero, P = self._model, self._data, self._zero, self._P
        rnea, overflow = pin.rnea, self._overflow
        # compiled (first run ever) or loaded now, not inside the timed loop; the types are those
        # of the bound buffers and of the fresh float64 (n,) vector rnea returns
        kernel = entry_point(_step, 0, q, v, zero, R, P, u, L)

        def step(k: int) -> np.ndarray:
            status = kernel(k, q, v, rnea(model, data, q, v, zero), R, P, u, L)
            if status != _OK:
                raise overflow(status)
            return u

        return step, {"chi": L[:, :n], "w": L[:, n:]}

    def batch_law(
        self, q_d: np.ndarray, v_d: np.ndarray, a_d: np.ndarray, batch: int, num_threads: int = 1
    ):
        """The law for B samples stepped together, for :func:`rptc_pin.batch.simulate_batch`.

        C0 q̇ + g0 of all samples is one ``pinocchio.rneaInParallel`` call (q̈ = 0) on a pool of
        the nominal model, then the compiled law runs row by row: each sample's torque is what
        :meth:`fast_law` gives for the same state, to the last bit.

        Args:
            q_d, v_d, a_d: the reference at every sample, (T, n) each (shared by the batch).
            batch: B, the number of samples (rows of the logs).
            num_threads: threads of ``rneaInParallel``.

        Returns:
            ``(step, internals)``: ``step(k, Q, V, rows) -> (U, failed)`` takes the states of the
            m ≤ B samples still running, (m, n) each (views of any strides), and their log rows
            ``rows`` (m,) int64; ``U`` (m, n) [N·m] is a reused buffer and ``failed`` lists
            ``(i, DivergenceError)`` for the rows i whose law could not be evaluated.
            ``internals`` maps ``"chi"`` to (B, T, n) and ``"w"`` to (B, T, 1) views of the logs.
        """
        n = self.n
        R = np.ascontiguousarray(np.hstack([q_d, v_d, a_d]), dtype=np.float64)  # (T, 3n)
        L = batch_buffer(batch, R.shape[0], n + 1)  # logged [χ | w] per sample and time
        U, NLE, status = np.empty((batch, n)), np.empty((batch, n)), np.empty(batch)
        Z = np.zeros((batch, n))  # q̈ = 0
        pool = pin.ModelPool(self._model, max(int(num_threads), 1))
        P, rnea_par, kernel, overflow = self._P, pin.rneaInParallel, _step_batch, self._overflow
        load_batch_kernel(batch)  # compiled or loaded now, not in the loop

        def step(k: int, Q: np.ndarray, V: np.ndarray, rows: np.ndarray):
            m = Q.shape[0]
            u, nle, st = U[:m], NLE[:m], status[:m]
            rnea_par(num_threads, pool, Q.T, V.T, Z[:m].T, nle.T)  # (n, m) column-major views
            if kernel(k, Q, V, nle, R, P, u, rows, L, st) == 0:
                return u, ()
            return u, [(i, overflow(float(st[i]))) for i in np.flatnonzero(st != _OK)]

        return step, {"chi": L[..., :n], "w": L[..., n:]}

    def _overflow(self, expo: float) -> DivergenceError:
        """The error of eq. (23) for the exponent ``expo`` the kernel stopped at."""
        if not expo <= EXP_LIMIT:
            return DivergenceError(
                "exp(·) of eq. (23) overflows: exponent (Σ|χ|+½|e|²)^(r−1) = "
                f"{expo:.4g} > {EXP_LIMIT:g}"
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
# IEEE arithmetic, no reassociation). The single run (RPTC.fast_law), compute_torque and the
# batched run (rptc_pin.batch) all call this one function, so they agree to the last bit.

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
def _sign(x: float) -> float:
    """sign(x) of eq. (3): −1, 0 or 1 (NaN stays NaN), as numpy.sign."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x


@njit(cache=True)
def _law(q, v, nle, qd, vd, ad, P, u, L) -> float:
    """RPTC at one sample: writes u (n,) [N·m] and L = [χ | w] (n + 1,); returns _OK or the
    exponent of (23).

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
        abs_e = abs(e)
        pow_e = abs_e ** (alpha - 1.0)  # |e_i|^(α−1)
        lam = P[_LAM + i]
        c = ed + lam * (pow_e * abs_e * _sign(e))  # (21): ė + λ Sig^α(e)
        L[i] = c
        s += abs(c)
        ee += e * e
        ede += ed * e
        vv += v[i] * v[i]
        # keep what (23) needs per joint in u: λα|e_i|^(α−1) ė_i, finished below
        u[i] = lam * alpha * pow_e * ed
    s += 0.5 * ee
    expo = s ** (r - 1.0)
    if not expo <= EXP_LIMIT:  # also catches NaN
        return expo
    reach = math.exp(expo) / ((r - 1.0) * P[_TC])
    if M0 * reach > REACH_LIMIT:
        return expo
    hard = P[_HARD] != 0.0
    hk = P[_HALF_KAPPA]
    dd = 0.0  # ‖u_r0 − η‖²
    for i in range(n):
        eta = -nle[i] - M0 * ad[i]  # (20) [N·m]
        sgn = _sign(L[i]) if hard else math.tanh(hk * L[i])  # (3) or (33)
        ur0 = -M0 * (u[i] + sgn * (ede + reach))  # (23)
        d = ur0 - eta
        dd += d * d
        u[i] = -eta + ur0  # u = −η + u_r0 (+ u_r1 below), (22)
    sigma = P[_SIGMA]
    wk = (P[_A0] + P[_A1] * vv + sigma * math.sqrt(dd)) / (1.0 - sigma)  # (25)
    g = P[_UR1_GAIN] * wk
    for i in range(n):
        sgn = _sign(L[i]) if hard else math.tanh(hk * L[i])
        u[i] = u[i] - g * sgn  # u_r1 = −(γ1+γ2)/2·M0 Sgn(χ) w, (24)
    L[n] = wk
    return _OK


@njit(cache=True)
def _step(k, q, v, nle, R, P, u, L) -> float:
    """_law at sample k of the bound reference R = [q_d | q̇_d | q̈_d], (T, 3n); [χ | w] into L[k]."""
    n = q.shape[0]
    return _law(q, v, nle, R[k, :n], R[k, n : 2 * n], R[k, 2 * n :], P, u, L[k])


def load_batch_kernel(batch: int = 2) -> None:
    """Compile or load the kernel of :meth:`RPTC.batch_law` for a batch of ``batch`` samples
    (nothing runs): for states given as C-ordered (m, n) arrays or as strided views of wider ones
    (what :mod:`rptc_pin.batch` passes), on logs laid out as batch_law's (numba types a
    time-major buffer as C-ordered for B = 1 and as strided for B ≥ 2). Sweep workers call it
    when they start (:func:`rptc_pin.sweep.sweep`), so their first chunk does not pay it."""
    L = batch_buffer(min(batch, 2), 2, 2)  # (T = 1 would be C-ordered for any B)
    M, rows, status = np.zeros((1, 1)), np.zeros(1, dtype=np.int64), np.zeros(1)
    for Q in (np.zeros((1, 1)), np.zeros((2, 2, 1))[:, 0]):
        entry_point(_step_batch, 0, Q, Q, M, M, status, M, rows, L, status)


@njit(cache=True)
def _step_batch(k, Q, V, NLE, R, P, U, rows, L, status) -> int:
    """_law at sample k for every row b of (Q, V, NLE, U), (B, n); logs [χ | w] of row b in
    L[rows[b], k] ((B_all, T, n + 1)) and its status in status[b]; returns how many failed."""
    n = Q.shape[1]
    qd, vd, ad = R[k, :n], R[k, n : 2 * n], R[k, 2 * n :]
    failed = 0
    for b in range(Q.shape[0]):
        status[b] = _law(Q[b], V[b], NLE[b], qd, vd, ad, P, U[b], L[rows[b], k])
        if status[b] != _OK:
            failed += 1
    return failed
