"""PTTC: predefined-time tracking control. The tracking error itself reaches zero at
t0 + t_s, t_s = Tc − margin, from any initial state the actuators can afford. Derivation:
``docs/predefined-time.md`` (equation numbers (P·) are that note's).

Host: the acceleration-level form of ``docs/any-arm.md``. With M̂ = c·M_nom, n̂ = n_nom,

    u = M̂(q) ν + n̂(q, q̇)  =  rnea_nom(q, q̇, c·ν)                                   (P1)

leaves ë = ν − q̈_d + ρ, ρ = −Eν + M⁻¹δ, with ‖Eν‖_W ≤ σ‖ν‖_W and ‖M⁻¹δ‖_W ≤ ā0 + ā1‖q̇‖²
(W = M̂/m_ref; σ, c, m_ref, ā0, ā1 from :mod:`rptc_pin.design.mismatch`).

The law. At the first sample t0 after :meth:`PTTC.reset` the controller latches e0 = e(t0),
ė0 = ė(t0) (e = q − q_d, (5)) and fixes the nominal error trajectory, a time-base generator
of quintic Hermite polynomials in τ = (t − t0)/t_s::

    e*(t) = e0 h0(τ) + t_s ė0 h1(τ)  for τ < 1,   e*(t) = 0  for τ ≥ 1               (P2)
    h0 = 1 − 10τ³ + 15τ⁴ − 6τ⁵,   h1 = τ − 6τ³ + 8τ⁴ − 3τ⁵

so e*(t0) = e0, ė*(t0) = ė0, and e*, ė*, ë* are all 0 at τ = 1. With ε = e − e* and its
integral I = ∫_{t0}^t ε (rectangle rule over the samples), the integral sliding variable

    s = ε̇ + 2λ ε + λ² I                     (s(t0) = 0 exactly)                     (P3)

and the law

    ν_a = q̈_d + ë* − 2λ ε̇ − λ² ε                                                   (P4)
    w   = (ā0 + ā1‖q̇‖² + σ‖ν_a‖_W) / (1 − σ) + η                                    (P5)
    ν   = ν_a − w·sat(s),   sat(s) = s/‖s‖_W if ‖s‖_W > w/β, else (β/w)·s           (P6)

give ṡ = −w·sat(s) + ρ. In continuous time with the hard unit vector (β → ∞) s stays 0 for
all t ≥ t0 (P7), hence ε ≡ 0 and e = e*: e = 0 at every t ≥ t0 + t_s, whatever e0, ė0. With
the boundary layer (finite β, needed at 1 ms ZOH) the loop inside the layer is linear with
poles −λ, −λ, −β and ε stays small instead of zero (P9).

The torque the arm must supply grows with |e0|/t_s²; the largest initial-error box the effort
limits allow at a given Tc is an analysis of its own (:mod:`rptc_pin.analysis.pttc_feasible`,
``rptc-pin feasible ROBOT --tc T``).

The law's arithmetic is compiled (numba; :func:`_law` between the CRBA and the RNEA of (P1),
:func:`_finish` adding τ̂_f after it), called by :meth:`PTTC.compute_torque` and by the
simulator's fast path (:meth:`PTTC.compiled_law`). A batch needs no per-state CRBA: M only
enters the W-norms, and M x = rnea(q, 0, x) of the model without gravity, so ‖ν_a‖_W and ‖s‖_W
of all states come from one ``rneaInParallel`` (2B columns), the torque from a second
(batched and single runs then agree to rounding, not to the bit).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin
from numba import njit

from ..errors import ConfigError
from ..sim.log import batch_buffer
from ..util.jit import BufferTable, entry_point, f64_view, table_int
from ._friction import friction_estimate
from ._kernels import friction_compensation
from .base import (
    CompiledLaw,
    Controller,
    ControllerContext,
    Params,
    Reference,
    SampledReference,
    StateViews,
    check_mismatch_params,
    check_state_buffers,
    is_number,
    joint_vector,
    require,
    require_optional,
)

__all__ = [
    "H0_DDOT_MAX",
    "H0_DOT_MAX",
    "H1_DDOT_MAX",
    "H1_DOT_MAX",
    "H1_MAX",
    "PTTC",
    "PTTCParams",
    "nominal_error",
]

#: max_τ |h0''(τ)| on [0, 1] = 10/√3, at τ = (3 ± √3)/6.
H0_DDOT_MAX = 10.0 / math.sqrt(3.0)
#: max_τ |h0'(τ)| on [0, 1] = 15/8, at τ = 1/2.
H0_DOT_MAX = 15.0 / 8.0
#: max_τ |h1''(τ)| on [0, 1] (12·τ(1−τ)(3−5τ) at τ = (8 − √19)/15).
H1_DDOT_MAX = 12.0 * (lambda x: x * (1.0 - x) * (3.0 - 5.0 * x))((8.0 - math.sqrt(19.0)) / 15.0)
#: max_τ |h1'(τ)| on [0, 1] = 1, at τ = 0.
H1_DOT_MAX = 1.0
#: max_τ |h1(τ)| on [0, 1] = 16/81, at τ = 1/3 (|h0| ≤ 1: h0 falls monotonically from 1 to 0).
H1_MAX = 16.0 / 81.0


def nominal_error(tau: float) -> tuple[float, float, float, float, float, float]:
    """The time-base generator of (P2): (h0, h0', h0'', h1, h1', h1'') at τ, derivatives in τ;
    all zero for τ ≥ 1."""
    return _nominal_error(float(tau))


@njit(cache=True)
def _nominal_error(tau: float) -> tuple[float, float, float, float, float, float]:
    """:func:`nominal_error`, compiled (the law's kernel calls it)."""
    if tau >= 1.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    t2 = tau * tau
    t3 = t2 * tau
    return (
        1.0 - 10.0 * t3 + 15.0 * t3 * tau - 6.0 * t3 * t2,
        -30.0 * t2 + 60.0 * t3 - 30.0 * t2 * t2,
        -60.0 * tau + 180.0 * t2 - 120.0 * t3,
        tau - 6.0 * t3 + 8.0 * t3 * tau - 3.0 * t3 * t2,
        1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t2 * t2,
        -36.0 * tau + 96.0 * t2 - 60.0 * t3,
    )


@dataclasses.dataclass(frozen=True, kw_only=True)
class PTTCParams(Params):
    """Parameters of the predefined-time tracking control.

    Attributes:
        Tc: the predefined time Tc > 0 [s]: e = 0 (continuous time) from t0 + Tc − margin on.
        margin: 0 < margin < Tc [s]; the nominal error trajectory ends at t_s = Tc − margin,
            the rest of Tc is left to the sampled loop's residual. None: 0.2·Tc.
        lam: λ > 0 of (P3)–(P4), scalar or per joint [1/s]: the ε loop's double pole.
        bandwidth: β > 0 of (P6) [1/s]: the robust term's linear gain inside its boundary
            layer (keep β·dt ≲ 1 at the sampling period dt).
        eta: η > 0 of (P5) [rad/s²]: the margin by which w exceeds the mismatch bound.
        uncertainty: p ∈ [0, 1) of the per-link set the automatic σ, c, ā0, ā1 cover.
        sigma, inertia_scale, inertia_ref, a0, a1: σ ∈ [0, 1), c > 0, m_ref > 0 [kg·m²],
            ā0 ≥ 0 [rad/s²], ā1 ≥ 0 [1/rad] as in ``rptc_acc``; None: automatic
            (:func:`rptc_pin.design.mismatch.cached_mismatch_bounds`).
        d_bar: disturbance bound |d_i| ≤ d̄_i [N·m] used by the automatic ā0, ≥ 0.
        samples, seed: posture samples and seed of the automatic estimates.
        friction_estimate: the law's own friction belief { viscous, coulomb, velocity_band }
            (:mod:`rptc_pin.controllers._friction`); its τ̂_f = b̂q̇ + F̂_c tanh(q̇/v_b) is added to
            the torque of (P1). None: none. :func:`rptc_pin.analysis.pttc_feasible.torque_bound` does not count it.
    """

    Tc: float = 1.0
    margin: float | None = None
    lam: float | tuple[float, ...] | list[float] = 80.0
    bandwidth: float = 800.0
    eta: float = 1.0
    uncertainty: float = 0.2
    sigma: float | None = None
    inertia_scale: float | None = None
    inertia_ref: float | None = None
    a0: float | None = None
    a1: float | None = None
    d_bar: float | tuple[float, ...] | list[float] = 0.0
    samples: int = 1000
    seed: int = 0
    friction_estimate: Mapping[str, Any] | None = None

    #: search space of ``rptc-pin tune`` (Tc, the predefined time, is the specification: fixed)
    tunable: ClassVar[Mapping[str, tuple]] = {
        "lam": (5.0, 500.0, "log"), "bandwidth": (50.0, 1000.0, "log"), "eta": (0.1, 20.0, "log"),
    }

    def validate(self, n: int) -> None:
        """The conditions of the derivation: Tc > 0, 0 < margin < Tc, λ, β, η > 0, σ < 1, …"""
        require(is_number(self.Tc) and self.Tc > 0, f"pttc: Tc must be > 0, got {self.Tc!r}")
        require_optional("pttc", self.margin, lambda x: 0 < x < self.Tc, "margin", f"in (0, Tc = {self.Tc:g})")
        joint_vector(self.lam, n, "pttc: lam")
        require(
            is_number(self.bandwidth) and self.bandwidth > 0,
            f"pttc: bandwidth must be > 0, got {self.bandwidth!r}",
        )
        require(is_number(self.eta) and self.eta > 0, f"pttc: eta must be > 0, got {self.eta!r}")
        check_mismatch_params("pttc", self, n)
        friction_estimate(self.friction_estimate, n, "pttc")

    @property
    def t_s(self) -> float:
        """The end of the nominal error trajectory, t_s = Tc − margin [s]."""
        return float(self.Tc) - (0.2 * float(self.Tc) if self.margin is None else float(self.margin))


class PTTC(Controller):
    """Predefined-time tracking control (module docstring, ``docs/predefined-time.md``).

    Attributes (after construction):
        sigma, inertia_scale, inertia_ref, a0, a1: the bounds in use (given or automatic).
        t_s: end of the nominal error trajectory [s] (relative to the first sample).
    """

    name = "pttc"
    Params = PTTCParams

    def __init__(self, context: ControllerContext, params: PTTCParams) -> None:
        super().__init__(context, params)
        p = params
        n = self.n
        self._model = context.nominal
        self._data = context.nominal.createData()
        if any(x is None for x in (p.sigma, p.inertia_scale, p.inertia_ref, p.a0, p.a1)):
            from ..design.mismatch import cached_mismatch_bounds

            mb = cached_mismatch_bounds(
                context.nominal,
                uncertainty=float(p.uncertainty),
                inertia_scale=p.inertia_scale,
                disturbance=tuple(np.broadcast_to(np.asarray(p.d_bar, dtype=float), (n,)).tolist()),
                samples=int(p.samples),
                seed=int(p.seed),
            )
            auto = mb.controller_params("unit")
        else:
            auto = {}
        pick = lambda key: float(auto[key] if getattr(p, key) is None else getattr(p, key))  # noqa: E731
        self.sigma, self.inertia_scale, self.inertia_ref = pick("sigma"), pick("inertia_scale"), pick("inertia_ref")
        self.a0, self.a1 = pick("a0"), pick("a1")  # [rad/s²], [1/rad]
        if not self.sigma < 1.0:
            raise ConfigError(f"pttc: σ = {self.sigma:.4g} ≥ 1: the robust gain (P5) does not exist")
        self.Tc = float(p.Tc)  # [s]
        self.t_s = p.t_s  # [s]
        self.lam = np.array(joint_vector(p.lam, n, "pttc: lam"))  # (n,) [1/s]
        self.k1 = 2.0 * self.lam  # (n,) [1/s]
        self.k0 = self.lam * self.lam  # (n,) [1/s²]
        self.beta = float(p.bandwidth)  # [1/s]
        self.eta = float(p.eta)  # [rad/s²]
        self._last: dict[str, np.ndarray] = {}
        self.friction = friction_estimate(p.friction_estimate, n, "pttc")  # None: none
        self._P = self._pack()
        self.reset()

    @property
    def predefined_time(self) -> float:
        """Tc [s]: the tracking error is zero from t0 + Tc − margin on (continuous time, no
        saturation, bounds valid); sweeps measure the sampled loop against it."""
        return self.Tc

    def reset(self) -> None:
        """Forget the latched initial error and the integral: the next call is a new t0."""
        self._X = _fresh_state(1, self.n)[0]  # [t0 | t_prev | e0 | ė0 | ∫ε | ε_prev], t0 NaN: none yet

    def _pack(self) -> np.ndarray:
        """The kernels' parameters (layout _TS … _JOINT)."""
        n, fr = self.n, self.friction
        f = (np.zeros(n), np.zeros(n), np.ones(n)) if fr is None else (fr.viscous, fr.coulomb, fr.velocity_band)
        scalars = [
            self.t_s, self.t_s**2, self.sigma, self.a0, self.a1, self.eta, self.beta,
            self.inertia_scale, self.inertia_scale / self.inertia_ref, 0.0 if fr is None else 1.0,
        ]  # fmt: skip
        return np.concatenate([scalars, self.k1, self.k0, *f]).astype(np.float64)

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """u of (P1)–(P6), (n,) [N·m]."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        v = np.ascontiguousarray(v, dtype=np.float64)
        ref_q, ref_v, ref_a = (np.ascontiguousarray(x, dtype=np.float64) for x in ref)
        n = self.n
        a, u, L, Wk = np.empty(n), np.empty(n), np.empty(2 * n + 1), np.empty((2, n))
        M = pin.crba(self._model, self._data, q)  # upper triangle of M_nom
        _law(float(t), q, v, M, ref_q, ref_v, ref_a, self._P, self._X, a, L, Wk)  # a = c·ν
        self._last = {"s": L[:n], "e_star": L[n : 2 * n], "w": L[2 * n :]}
        _finish(v, pin.rnea(self._model, self._data, q, v, a), self._P, u)  # (P1) + τ̂_f [N·m]
        return u

    @classmethod
    def has_batched_law(cls) -> bool:
        """True: :meth:`compiled_law` steps any number of states (unless a subclass overrides
        :meth:`compute_torque`)."""
        return cls.compute_torque is PTTC.compute_torque

    def compiled_law(self, reference: SampledReference, state: StateViews) -> CompiledLaw | None:
        """The law bound to a sampled reference and to the simulator's state buffers (the
        protocol of :meth:`rptc_pin.controllers.rptc.RPTC.compiled_law`). One state: ``crba``,
        the kernel of :meth:`compute_torque`, ``rnea`` (the same bits; on a Data of its own,
        whose ``tau`` buffer is the law's torque when there is no τ̂_f to add); B states: two
        ``rneaInParallel`` (module docstring). The latched e0, ė0 and ∫ε are kept per run.

        Returns None for a subclass that overrides :meth:`compute_torque`.

        Raises:
            ValueError: for one state, ``state.q[0]`` or ``state.v[0]`` is not an (n,)
                C-contiguous float64 array.
        """
        if type(self).compute_torque is not PTTC.compute_torque:
            return None
        n = self.n
        Q, V, rows = state.q, state.v, state.rows
        B = Q.shape[0]
        t = np.ascontiguousarray(reference.t, dtype=np.float64)  # (T,) [s]
        R = reference.stacked()  # (T, 3n)
        L = batch_buffer(B, R.shape[0], 2 * n + 1)  # logged [s | e* | w] per run and sample
        U, A = np.empty((B, n)), np.empty((B, n))  # torque [N·m], c·ν [rad/s²]
        X = _fresh_state(B, n)  # per log row
        P, model, data = self._P, self._model, self._data
        if B == 1:
            q, v, L0 = Q[0], V[0], L[0]
            check_state_buffers("pttc", n, q, v)
            # t as the last column of R, one work vector [the run's state X | c·ν (n) | scratch (2n)],
            # and the kernel's buffers as one integer (BufferTable): M read where crba writes it,
            # the data's own M (column-major: its transpose is the C-ordered buffer)
            Rt = np.ascontiguousarray(np.hstack([R, t[:, None]]))  # (T, 3n + 1)
            work = np.concatenate([X[0], np.zeros(3 * n)])
            a = work[X.shape[1] : X.shape[1] + n]  # c·ν, what rnea reads
            crba, rnea, data = pin.crba, pin.rnea, model.createData()
            table = BufferTable([q, v, data.M.T, Rt, P, work, L0, data.tau, U[0]], (n, Rt.shape[0]), owner=data)
            tab = table.address
            law = entry_point(_law_row, 0, tab)
            if self.friction is None:  # the torque is rnea's own output buffer, data.tau
                U = data.tau[np.newaxis, :]

                def step(k: int, m: int, _keep=table) -> int:  # _keep: the table's buffers live with the law
                    crba(model, data, q)
                    law(k, tab)
                    rnea(model, data, q, v, a)
                    return 0

            else:  # τ̂_f added to rnea's output buffer, into U
                finish = entry_point(_finish_row, tab)

                def step(k: int, m: int, _keep=table) -> int:
                    crba(model, data, q)
                    law(k, tab)
                    rnea(model, data, q, v, a)
                    finish(tab)
                    return 0

        else:
            threads = max(int(state.num_threads), 1)
            free = pin.Model(model)
            free.gravity = pin.Motion.Zero()  # rnea(q, 0, x) = M x
            pool, pool0 = pin.ModelPool(model, threads), pin.ModelPool(free, threads)
            Q2, X2, MX = np.empty((2 * B, n)), np.empty((2 * B, n)), np.empty((2 * B, n))  # [q | q], [ν_a | s], M·
            Z = np.zeros((2 * B, n))
            rnea_par = pin.rneaInParallel
            strided = np.zeros((2, 2, 1))[:, 0]  # (m, n) views of any strides
            pre = entry_point(_error_batch, 0, t, strided, strided, R, P, X, rows, Q2, X2, L)
            post = entry_point(_robust_batch, 0, 0, strided, X2, MX, P, A, rows, L)
            finish = entry_point(_finish_batch, strided, U, P)
            friction = self.friction is not None

            def step(k: int, m: int) -> int:
                q, v = Q[:m], V[:m]
                pre(k, t, q, v, R, P, X, rows, Q2, X2, L)  # ε, s, ν_a; Q2 = [q | q], X2 = [ν_a | s]
                rnea_par(threads, pool0, Q2[: 2 * m].T, Z[: 2 * m].T, X2[: 2 * m].T, MX[: 2 * m].T)
                post(k, m, v, X2, MX, P, A, rows, L)  # w, sat(s), c·ν
                rnea_par(threads, pool, q.T, v.T, A[:m].T, U[:m].T)  # (P1)
                if friction:
                    finish(v, U, P)
                return 0

        internals = {"s": L[..., :n], "e_star": L[..., n : 2 * n], "w": L[..., 2 * n :]}
        return CompiledLaw(step=step, torque=U, failure=lambda i: None, internals=internals)

    def internals(self) -> dict[str, np.ndarray]:
        """s of (P3), (n,); e* of (P2), (n,); w of (P5), (1,)."""
        return self._last


# --- the law, compiled (numba, no fast-math: IEEE arithmetic in the written order) -------------

# P: t_s, t_s², σ, ā0, ā1, η, β, c, c/m_ref, friction flag; then per joint k1 = 2λ, k0 = λ², b̂, F̂_c, v_b
_TS, _TS2, _SIGMA, _A0, _A1, _ETA, _BETA, _C, _WS, _FRICTION, _JOINT = range(11)
# X per run: t0 (NaN before the first sample), t_prev, then e0, ė0, ∫ε, ε_prev (n each)
_T0, _TPREV, _XJ = 0, 1, 2


def _fresh_state(B: int, n: int) -> np.ndarray:
    X = np.zeros((B, _XJ + 4 * n))
    X[:, _T0] = np.nan
    return X


@njit(cache=True)
def _error(t, q, v, qd, vd, ad, P, X, s, nu_a, e_star) -> None:
    """(P2)–(P4) at time t [s]: latches e0, ė0 at the first sample, advances ∫ε (rectangle
    rule) in X; s (P3) [rad/s], ν_a (P4) [rad/s²] and e* (P2) [rad] into their (n,) rows."""
    n = q.shape[0]
    e0, ed0, ie, eps_prev = _XJ, _XJ + n, _XJ + 2 * n, _XJ + 3 * n
    if X[_T0] != X[_T0]:  # the first sample: latch e0, ė0 (P2)
        X[_T0], X[_TPREV] = t, t
        for i in range(n):
            X[e0 + i], X[ed0 + i] = q[i] - qd[i], v[i] - vd[i]
    ts = P[_TS]
    h0, h0d, h0dd, h1, h1d, h1dd = _nominal_error((t - X[_T0]) / ts)
    c_ed, c_edd0, c_edd1 = h0d / ts, h0dd / P[_TS2], h1dd / ts  # of ė* and ë*
    dt = t - X[_TPREV]
    X[_TPREV] = t
    k1, k0 = _JOINT, _JOINT + n
    for i in range(n):
        e = q[i] - qd[i]  # [rad], (5)
        ed = v[i] - vd[i]  # [rad/s]
        es = h0 * X[e0 + i] + (ts * h1) * X[ed0 + i]  # e*, (P2)
        eds = c_ed * X[e0 + i] + h1d * X[ed0 + i]  # ė*
        edds = c_edd0 * X[e0 + i] + c_edd1 * X[ed0 + i]  # ë*
        eps = e - es
        epsd = ed - eds
        X[ie + i] = X[ie + i] + dt * X[eps_prev + i]  # ∫ε up to t
        X[eps_prev + i] = eps
        s[i] = epsd + P[k1 + i] * eps + P[k0 + i] * X[ie + i]  # (P3)
        nu_a[i] = ad[i] + edds - P[k1 + i] * epsd - P[k0 + i] * eps  # (P4)
        e_star[i] = es


@njit(cache=True)
def _robust(v, s, nu_a, qa, qs, P, a, w_out) -> None:
    """(P5), (P6) from the quadratic forms qa = ν_aᵀ M ν_a, qs = sᵀ M s of M_nom: a = c·ν
    (n,) [rad/s²] (what the RNEA of (P1) takes) and w into w_out[0]."""
    n = v.shape[0]
    ws = P[_WS]
    norm_a = math.sqrt(max(ws * qa, 0.0))  # ‖ν_a‖_W [rad/s²]
    norm_s = math.sqrt(max(ws * qs, 0.0))  # ‖s‖_W [rad/s]
    vv = 0.0
    for i in range(n):
        vv += v[i] * v[i]
    sigma = P[_SIGMA]
    w = (P[_A0] + P[_A1] * vv + sigma * norm_a) / (1.0 - sigma) + P[_ETA]  # (P5)
    beta = P[_BETA]
    f = beta if norm_s * beta <= w else w / norm_s  # w·sat(s) = f·s, (P6) [1/s]
    c = P[_C]
    for i in range(n):
        a[i] = c * (nu_a[i] - f * s[i])
    w_out[0] = w


@njit(cache=True)
def _quadratic(x, M, Wk) -> float:
    """(xᵀM)x for the symmetric M whose upper triangle is M; Wk (n,) scratch."""
    n = x.shape[0]
    for j in range(n):
        y = 0.0
        for i in range(n):
            y += x[i] * (M[i, j] if i <= j else M[j, i])
        Wk[j] = y
    out = 0.0
    for j in range(n):
        out += Wk[j] * x[j]
    return out


@njit(cache=True)
def _law(t, q, v, M, qd, vd, ad, P, X, a, L, Wk) -> None:
    """c·ν of (P1)–(P6) into a (n,) from M = CRBA(q) (upper triangle); L = [s | e* | w]
    (2n + 1,); Wk (2, n) scratch (ν_a, then one row for the quadratic forms)."""
    n = q.shape[0]
    s, e_star, nu_a = L[:n], L[n : 2 * n], Wk[0]
    _error(t, q, v, qd, vd, ad, P, X, s, nu_a, e_star)
    qa = _quadratic(nu_a, M, Wk[1])
    qs = _quadratic(s, M, Wk[1])
    _robust(v, s, nu_a, qa, qs, P, a, L[2 * n :])


@njit(cache=True)
def _law_row(k, tab) -> None:
    """_law at sample k of the bound reference R = [q_d | q̇_d | q̈_d | t], (T, 3n + 1), on the
    buffers of a :class:`~rptc_pin.util.jit.BufferTable` [q, v, Mᵀ (n, n), R, P, work, L, τ, u | n, T]
    with work = [X | c·ν (n) | scratch (2n)] and Mᵀ the C-ordered transpose of CRBA(q)'s
    column-major M; logs into L[k]."""
    n, T = table_int(tab, 9), table_int(tab, 10)
    x = _XJ + 4 * n  # the length of X
    q, v, M = f64_view(tab, 0, n), f64_view(tab, 1, n), f64_view(tab, 2, (n, n)).T
    R, P = f64_view(tab, 3, (T, 3 * n + 1)), f64_view(tab, 4, _JOINT + 5 * n)
    work, L = f64_view(tab, 5, x + 3 * n), f64_view(tab, 6, (T, 2 * n + 1))
    Wk = work[x + n :].reshape((2, n))
    _law(R[k, 3 * n], q, v, M, R[k, :n], R[k, n : 2 * n], R[k, 2 * n : 3 * n], P, work[:x], work[x : x + n], L[k], Wk)


@njit(cache=True)
def _error_batch(k, t, Q, V, R, P, X, rows, Q2, X2, L) -> None:
    """_error at sample k for every running row b (state X[rows[b]]): s, e* into
    L[rows[b], k]; Q2[b] = Q2[m + b] = q, X2[b] = ν_a, X2[m + b] = s (for M· of both)."""
    m, n = Q.shape[0], Q.shape[1]
    for b in range(m):
        Lb = L[rows[b], k]
        _error(t[k], Q[b], V[b], R[k, :n], R[k, n : 2 * n], R[k, 2 * n :], P, X[rows[b]], Lb[:n], X2[b], Lb[n : 2 * n])
        for i in range(n):
            Q2[b, i] = Q2[m + b, i] = Q[b, i]
            X2[m + b, i] = Lb[i]


@njit(cache=True)
def _robust_batch(k, m, V, X2, MX, P, A, rows, L) -> None:
    """_robust for every running row b from MX[b] = M ν_a, MX[m + b] = M s: c·ν into A[b],
    w into L[rows[b], k]."""
    n = V.shape[1]
    for b in range(m):
        qa, qs = 0.0, 0.0
        for i in range(n):
            qa += X2[b, i] * MX[b, i]
            qs += X2[m + b, i] * MX[m + b, i]
        _robust(V[b], X2[m + b], X2[b], qa, qs, P, A[b], L[rows[b], k, 2 * n :])


@njit(cache=True)
def _finish(v, tau, P, u) -> None:
    """u = τ (+ b̂q̇ + F̂_c tanh(q̇/v_b) with a friction estimate), (n,) [N·m]."""
    n = v.shape[0]
    fr = P[_FRICTION] != 0.0
    j = _JOINT + 2 * n
    for i in range(n):
        x = tau[i]
        if fr:
            x = x + friction_compensation(v[i], P[j + i], P[j + n + i], P[j + 2 * n + i])
        u[i] = x


@njit(cache=True)
def _finish_row(tab) -> None:
    """_finish of the :class:`~rptc_pin.util.jit.BufferTable` of :func:`_law_row`: its τ (rnea's
    output) into its u."""
    n = table_int(tab, 9)
    _finish(f64_view(tab, 1, n), f64_view(tab, 7, n), f64_view(tab, 4, _JOINT + 5 * n), f64_view(tab, 8, n))


@njit(cache=True)
def _finish_batch(V, U, P) -> None:
    """_finish in place for every row b of V (m, n): U[b] += τ̂_f."""
    for b in range(V.shape[0]):
        _finish(V[b], U[b], P, U[b])


# --- the torque the law asks for ----------------------------------------------------------
