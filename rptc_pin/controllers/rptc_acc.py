"""RPTC at the acceleration level: the law of (21)–(25) for a unit-inertia double integrator,
mapped to torque through the nominal inverse dynamics. Derivation: ``docs/any-arm.md``.

With e = q − q_d, ė = q̇ − q̇_d (5), the nominal model (M_nom, Ĉ, ĝ) and M̂ = c·M_nom::

    u    = M̂(q) ν + Ĉ(q,q̇)q̇ + ĝ(q) + τ̂_f(q̇)              (τ̂_f: the law's own friction estimate, 0 by default)
    χ    = ė + λ Sig^α(e)                                  (21), λ per joint
    ν    = ν_a − w φ(χ)                                    (22) with M0 → I, η → −q̈_d
    ν_a  = q̈_d − λα diag(|e_i|^(α−1)) ė − ½M̂⁻¹(dM̂/dt)χ − φ(χ)(ėᵀe + exp(S^(r−1))/((r−1)Tc))   (23)
    w    = (ā0 + ā1‖q̇‖² + σ‖ν_a‖) / (1 − σ)              (25)

Two forms of the robust direction φ, ``robust`` =

* ``"unit"`` (default): φ(χ) = χ/‖χ‖_W with ‖x‖_W = √(xᵀWx), W = M̂/m_ref (m_ref a constant,
  by default max_q λmax(M̂) so that W ⪯ I), S = ‖χ‖_W + ½‖e‖², norms in (25) W-weighted. Then
  σ = max |1 − λ(M̂, M)| over the uncertainty set is a rigorous bound (:mod:`rptc_pin.design.mismatch`)
  and dS/dt ≤ −exp(S^(r−1))/((r−1)Tc) wherever χ ≠ 0. The −½M̂⁻¹(dM̂/dt)χ term
  (dM̂/dt = c(Ĉ + Ĉᵀ)) cancels the derivative of the weight.
* ``"sgn"``: φ(χ) = Sgn(χ), S = Σ|χ_i| + ½‖e‖², Euclidean norms in (25), no weight term: the
  paper's structure. Its Lyapunov argument needs ‖E‖_∞ < 1, which fails on UR5 and Panda
  (docs/any-arm.md), so σ and ā0, ā1 there are a heuristic.

Sgn and the unit vector are smoothed as in (33), tanh(κx/2) (componentwise, or of the norm).
The robust term uses its own slope κ_w = 2·bandwidth/w: inside its boundary layer −wφ(χ) acts
as the linear −(κ_w w/2)χ = −bandwidth·χ, whatever w is (the layer is w/bandwidth thick, the
"balance condition" of Slotine's boundary layers). That keeps the loop gain where a sampled
loop (ZOH, 1 ms) does not chatter: bandwidth·dt ≲ 1. ``bandwidth = 0`` keeps the paper's κ.

σ, c, ā0, ā1 left ``None`` are computed once, at construction, from the nominal model, its
joint limits and the uncertainty p the design covers (:func:`rptc_pin.design.mismatch.mismatch_bounds`);
a runner that knows better (limits, disturbance bound) passes them explicitly.

The nominal terms M̂, n̂ and (dM̂/dt)χ come from the compiled rigid-body module
(:mod:`rptc_pin.model.rbd`) when it handles the model, else from Pinocchio's calls per state
(``nominal_dynamics`` says which). The module is longer than most (≈ 650 lines): the law's
compiled kernels stay next to the law and its parameters, whose layout they share.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin
from numba import njit

from ..errors import ConfigError, DivergenceError
from ..model.rbd import compile_model, mdot_chi, terms, unsupported_reason
from ..sim.log import batch_buffer
from ..util.jit import BufferTable, entry_point, f64_view, i64_view, table_int
from ._friction import friction_estimate
from ._kernels import EXP_LIMIT, REACH_LIMIT, reaching_term, sign, sliding_variable, smooth_sign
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
)

__all__ = ["RPTCAcc", "RPTCAccParams", "load_batch_kernel"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class RPTCAccParams(Params):
    """Parameters of the acceleration-level RPTC.

    Attributes:
        lam: λ of (21), scalar or per joint, > 0.
        alpha: α > 1 of (21).
        r: r > 1 of (23).
        Tc: Tc > 0 of (23) [s].
        kappa: κ > 0 of the smoothed sign (33).
        bandwidth: linear gain of the robust term inside its boundary layer, κ_w·w/2 [1/s]
            (keep bandwidth·dt ≲ 1); 0: the paper's κ_w = κ.
        robust: ``"unit"`` (M̂-weighted unit vector, rigorous σ) or ``"sgn"`` (componentwise Sgn).
        sign: ``"smooth"`` (33) or ``"hard"``.
        uncertainty: p ∈ [0, 1) of the per-link set the design covers (automatic σ, c, ā).
        sigma: σ ∈ [0, 1) of (25); None: automatic.
        inertia_scale: c > 0 of M̂ = c·M_nom; None: automatic (the σ-optimal 2/(μ_lo + μ_hi)).
        inertia_ref: m_ref > 0 of the weight W = M̂/m_ref [kg·m²] ("unit"); None: automatic
            (sampled max_q λmax(M̂(q))). It must be the one ā0, ā1 were computed with.
        a0, a1: ā0, ā1 ≥ 0 of ‖M⁻¹δ‖ ≤ ā0 + ā1‖q̇‖² [rad/s², 1/rad] (W-weighted for "unit",
            Euclidean for "sgn"); None: sampled automatically.
        d_bar: bound of the external disturbance |d_i| ≤ d̄_i [N·m] (scalar or per joint), used
            by the automatic ā0.
        samples, seed: posture samples and seed of the automatic estimates.
        surface_speed: cap of the sliding surface's approach speed λ|e_i|^α [rad/s], scalar or
            per joint: beyond e_max,i = (cap_i/λ_i)^(1/α) the surface (21) and the ½‖e‖² of S
            in (23) use ẽ_i = e_max,i sgn(e_i) (a saturated sliding surface, docs/paper-notes.md),
            so that a far initial state is approached at a speed the joints have. ``"auto"``: half
            of each joint's velocity limit (the context's; none where the URDF gives none);
            ``"none"`` (or None): no cap, (21) as printed.
        saturation: ``"scale"``: when u would exceed the effort limits the context gives (the
            simulator's), the feedback part M̂ν is scaled down, one factor for every joint, so
            that u = n̂ + s·M̂ν stays inside them and keeps its direction; ``"clip"``: u as the
            law gives it (the actuator clips each joint on its own).
        friction_estimate: the law's own friction belief { viscous, coulomb, velocity_band }
            (:mod:`rptc_pin.controllers._friction`); its τ̂_f = b̂q̇ + F̂_c tanh(q̇/v_b) joins the
            nominal terms n̂ = Ĉq̇ + ĝ + τ̂_f (kept whole by ``saturation = "scale"``). None: none.
    """

    lam: float | tuple[float, ...] | list[float] = 200.0
    alpha: float = 1.1
    r: float = 1.2
    Tc: float = 1.8
    kappa: float = 100.0
    bandwidth: float = 800.0
    robust: str = "unit"
    sign: str = "smooth"
    uncertainty: float = 0.2
    sigma: float | None = None
    inertia_scale: float | None = None
    inertia_ref: float | None = None
    a0: float | None = None
    a1: float | None = None
    d_bar: float | tuple[float, ...] | list[float] = 0.0
    samples: int = 1000
    seed: int = 0
    surface_speed: str | float | tuple[float, ...] | list[float] | None = "auto"
    saturation: str = "scale"
    friction_estimate: Mapping[str, Any] | None = None

    #: search space of ``rptc-pin tune`` (Tc is the law's specification, not a gain: fixed)
    tunable: ClassVar[Mapping[str, tuple]] = {
        "lam": (5.0, 500.0, "log"), "alpha": (1.01, 2.0), "r": (1.01, 3.0), "kappa": (10.0, 1000.0, "log"),
        "bandwidth": (50.0, 1000.0, "log"),
    }  # fmt: skip

    def validate(self, n: int) -> None:
        joint_vector(self.lam, n, "rptc_acc: lam")
        if self.surface_speed is not None and self.surface_speed not in ("auto", "none"):
            require(
                not isinstance(self.surface_speed, str),
                f"rptc_acc: surface_speed must be 'auto', 'none', a number or {n} numbers > 0, "
                f"got {self.surface_speed!r}",
            )
            joint_vector(self.surface_speed, n, "rptc_acc: surface_speed")
        require(
            self.saturation in ("scale", "clip"),
            f"rptc_acc: saturation must be 'scale' or 'clip', got {self.saturation!r}",
        )
        require(is_number(self.alpha) and self.alpha > 1, f"rptc_acc: alpha must be > 1, got {self.alpha}")
        require(is_number(self.r) and self.r > 1, f"rptc_acc: r must be > 1, got {self.r}")
        require(is_number(self.Tc) and self.Tc > 0, f"rptc_acc: Tc must be > 0, got {self.Tc}")
        require(is_number(self.kappa) and self.kappa > 0, f"rptc_acc: kappa must be > 0, got {self.kappa}")
        require(
            is_number(self.bandwidth) and self.bandwidth >= 0,
            f"rptc_acc: bandwidth must be ≥ 0, got {self.bandwidth}",
        )
        require(
            self.robust in ("unit", "sgn"),
            f"rptc_acc: robust must be 'unit' or 'sgn', got {self.robust!r}",
        )
        require(
            self.sign in ("smooth", "hard"),
            f"rptc_acc: sign must be 'smooth' or 'hard', got {self.sign!r}",
        )
        check_mismatch_params("rptc_acc", self, n)
        friction_estimate(self.friction_estimate, n, "rptc_acc")


class RPTCAcc(Controller):
    """Acceleration-level RPTC: (21)–(25) on ë = ν, torque u = M̂ν + n̂ (see the module docstring).

    Attributes (after construction):
        sigma, inertia_scale, inertia_ref, a0, a1: the values in use (given or automatic).
        mismatch: the :class:`~rptc_pin.design.mismatch.MismatchBounds` when anything was automatic.
        nominal_dynamics: ``"compiled"`` (the nominal terms from :mod:`rptc_pin.model.rbd`) or
            ``"pinocchio (<why>)"``, the fallback to Pinocchio's calls for a model the compiled
            module does not handle; the runner records it in the log meta and metrics.
    """

    name = "rptc_acc"
    Params = RPTCAccParams

    def __init__(self, context: ControllerContext, params: RPTCAccParams) -> None:
        super().__init__(context, params)
        p = params
        n = self.n
        self._model = context.nominal
        self._data = context.nominal.createData()
        self.unit = p.robust == "unit"
        self.hard = p.sign == "hard"
        self.mismatch = None
        need = [p.sigma, p.inertia_scale, p.a0, p.a1]
        if any(x is None for x in need):
            from ..design.mismatch import cached_mismatch_bounds

            self.mismatch = cached_mismatch_bounds(
                context.nominal,
                uncertainty=float(p.uncertainty),
                inertia_scale=p.inertia_scale,
                disturbance=tuple(np.broadcast_to(np.asarray(p.d_bar, dtype=float), (n,)).tolist()),
                samples=int(p.samples),
                seed=int(p.seed),
            )
            mb = self.mismatch
            c = mb.inertia_scale if p.inertia_scale is None else float(p.inertia_scale)
            sigma = mb.sigma if p.sigma is None else float(p.sigma)
            a0 = (mb.a0 if self.unit else mb.a0_sgn) if p.a0 is None else float(p.a0)
            a1 = (mb.a1 if self.unit else mb.a1_sgn) if p.a1 is None else float(p.a1)
        else:
            c, sigma, a0, a1 = float(p.inertia_scale), float(p.sigma), float(p.a0), float(p.a1)
        if p.inertia_ref is not None:
            m_ref = float(p.inertia_ref)
        elif self.mismatch is not None:
            m_ref = self.mismatch.inertia_ref
        else:
            from ..design.mismatch import max_inertia_eig

            m_ref = c * max_inertia_eig(context.nominal, seed=int(p.seed))
        self.inertia_ref = float(m_ref)
        if not sigma < 1.0:
            raise ConfigError(f"rptc_acc: σ = {sigma:.4g} ≥ 1: the robust gain (25) does not exist")
        self.inertia_scale, self.sigma = float(c), float(sigma)  # c of M̂ = c·M_nom, σ of (25)
        self.a0, self.a1 = float(a0), float(a1)  # ā0 [rad/s²], ā1 [1/rad]
        self.lam = np.array(joint_vector(p.lam, n, "rptc_acc: lam"))  # (n,)
        self.alpha, self.r, self.Tc = float(p.alpha), float(p.r), float(p.Tc)
        self.half_kappa = 0.5 * float(p.kappa)
        self.bandwidth = float(p.bandwidth)
        lim = context.effort_limit
        self.effort_limit = np.full(n, np.inf) if lim is None else np.array(lim, dtype=float)  # (n,) [N·m]
        # scale M̂ν into the limits the simulator applies (none known: nothing to scale)
        self.scale_to_limits = p.saturation == "scale" and bool(np.any(np.isfinite(self.effort_limit)))
        self.surface_speed = _surface_speed(p.surface_speed, context.velocity_limit, n)  # (n,) [rad/s]
        # λ e_max^α = surface_speed: beyond e_max the surface asks for that approach speed, no more
        self.e_max = (self.surface_speed / self.lam) ** (1.0 / self.alpha)  # (n,) [rad], inf: no cap
        self.friction = friction_estimate(p.friction_estimate, n, "rptc_acc")  # None: none
        self._P = _pack(self)  # scalar parameters, λ, limits and friction estimate of the compiled law
        self._S = np.empty((n + 4, n))  # scratch of the law: M̂ (then its Cholesky factor), 4 vectors
        self._D = np.empty((n + 2, n))  # the nominal terms of one state: M, n̂, Ṁχ
        self._last: dict[str, np.ndarray] = {}
        # the nominal dynamics: compiled (rptc_pin.model.rbd) when the model is a tree of 1-DOF joints,
        # else Pinocchio's crba / computeCoriolisMatrix / computeGeneralizedGravity per state
        self._rb = compile_model(context.nominal)
        if self._rb is not None:
            self.nominal_dynamics = "compiled"
            self._W = self._rb.workspace()
        else:
            self.nominal_dynamics = f"pinocchio ({unsupported_reason(context.nominal)})"

    def _overflow(self, expo: float) -> DivergenceError:
        """The error of eq. (23) for the exponent S^(r−1) the kernel stopped at."""
        if not expo <= EXP_LIMIT:  # also NaN
            return DivergenceError(f"exp(·) of eq. (23) overflows: exponent S^(r−1) = {expo:.4g} > {EXP_LIMIT:g}")
        reach = math.exp(expo) / ((self.r - 1.0) * self.Tc)  # [rad/s²]
        return DivergenceError(f"reaching term exp({expo:.4g})/((r−1)Tc) = {reach:.3g} overflows")

    def _pinocchio_terms(self, q: np.ndarray, v: np.ndarray):
        """The fallback's nominal terms: CRBA M (upper triangle), Ĉ(q, q̇), ĝ(q)."""
        model, data = self._model, self._data
        return (
            pin.crba(model, data, q),
            pin.computeCoriolisMatrix(model, data, q, v),
            pin.computeGeneralizedGravity(model, data, q),
        )

    @property
    def predefined_time(self) -> float:
        """Tc of (23) [s]: the reaching term drives S to 0 within it (module docstring)."""
        return self.Tc

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        q = np.ascontiguousarray(q, dtype=np.float64)
        v = np.ascontiguousarray(v, dtype=np.float64)
        ref_q, ref_v, ref_a = (np.ascontiguousarray(x, dtype=np.float64) for x in ref)
        u, L = np.empty(self.n), np.empty(self.n + 2)
        if self._rb is not None:
            rb = self._rb
            status = _row_compiled(
                q, v, ref_q, ref_v, ref_a, self._P, u, L, self._S, self._D, rb.ints, rb.reals, rb.gravity, self._W
            )
        else:
            Mu, C, g = self._pinocchio_terms(q, v)
            status = _row_pinocchio(q, v, Mu, C, g, ref_q, ref_v, ref_a, self._P, u, L, self._S, self._D)
        if status != _OK:
            raise self._overflow(status)
        n = self.n
        self._last = {"chi": L[:n], "w": L[n : n + 1], "kappa_w": L[n + 1 :]}
        return u

    @classmethod
    def has_batched_law(cls) -> bool:
        """True: :meth:`compiled_law` steps any number of states (unless a subclass overrides
        :meth:`compute_torque`)."""
        return cls.compute_torque is RPTCAcc.compute_torque

    def compiled_law(self, reference: SampledReference, state: StateViews) -> CompiledLaw | None:
        """The law bound to a sampled reference and to the simulator's state buffers (the
        protocol of :meth:`rptc_pin.controllers.rptc.RPTC.compiled_law`); the same
        floating-point results as :meth:`compute_torque`.

        With the compiled nominal dynamics (``nominal_dynamics == "compiled"``) one compiled call
        per sample steps every running state, dynamics and law together, and a single run calls
        the same row kernel. Otherwise Pinocchio has no batched CRBA or Coriolis matrix, so the
        nominal terms are computed state by state from Python (three calls per state and sample);
        a batch still saves the plant's ABA calls (``abaInParallel``). Returns None for a
        subclass that overrides :meth:`compute_torque`.

        Raises:
            ValueError: for one state, ``state.q[0]`` or ``state.v[0]`` is not an (n,)
                C-contiguous float64 array.
        """
        if type(self).compute_torque is not RPTCAcc.compute_torque:
            return None
        n = self.n
        Q, V, rows = state.q, state.v, state.rows
        B = Q.shape[0]
        R = reference.stacked()  # (T, 3n)
        L = batch_buffer(B, R.shape[0], n + 2)  # logged [χ | w | κ_w] per run and sample
        U = np.empty((B, n))  # [N·m]
        status = np.full(B, _OK)  # per running row: _OK or the exponent S^(r−1) it stopped at
        P, S, D, overflow = self._P, self._S, self._D, self._overflow

        def failure(i: int) -> DivergenceError | None:
            return None if status[i] == _OK else overflow(float(status[i]))

        if B == 1:
            q, v, u, L0 = Q[0], V[0], U[0], L[0]
            check_state_buffers("rptc_acc", n, q, v)
        if self._rb is not None:
            rb, W = self._rb, self._W
            ints, reals, grav = rb.ints, rb.reals, rb.gravity
            if B == 1:
                # the kernel's buffers as one integer (BufferTable); compiled or loaded now
                buffers = [q, v, R, P, u, L0, S, D, ints, reals, grav, W, status]
                table = BufferTable(buffers, (n, R.shape[0], P.shape[0], reals.shape[1], W.shape[1]))
                tab = table.address
                kernel = entry_point(_step_compiled_row, 0, tab)

                def step(k: int, m: int, _keep=table) -> int:  # _keep: the table's buffers live with the law
                    return kernel(k, tab)

            else:
                kernel = load_batch_kernel()

                def step(k: int, m: int) -> int:
                    return kernel(k, Q[:m], V[:m], R, P, U, rows, L, status, S, D, ints, reals, grav, W)

        else:
            pin_terms = self._pinocchio_terms
            # the entry point for rows of any strides (q, v, and a run's (T, n + 2) rows of the
            # time-major log; one state's C-contiguous rows too), and for the types of what
            # Pinocchio returns
            strided = np.zeros(2 * n)[::2]
            kernel = entry_point(_step_pinocchio, 0, strided, strided, *pin_terms(Q[0], V[0]), R, P, U[0], L[0], S, D)

            def step(k: int, m: int) -> int:
                failed = 0
                for b in range(m):
                    q, v = Q[b], V[b]
                    status[b] = st = kernel(k, q, v, *pin_terms(q, v), R, P, U[b], L[rows[b]], S, D)
                    if st != _OK:
                        failed += 1
                return failed

        internals = {"chi": L[..., :n], "w": L[..., n : n + 1], "kappa_w": L[..., n + 1 :]}
        return CompiledLaw(step=step, torque=U, failure=failure, internals=internals)

    def internals(self) -> dict[str, np.ndarray]:
        """χ of (21), (n,); w of (25), (1,); the robust term's slope κ_w, (1,)."""
        return self._last


def _surface_speed(spec, velocity_limit, n: int) -> np.ndarray:
    """The surface's speed cap per joint [rad/s] (inf: none) from the ``surface_speed`` parameter."""
    if spec is None or spec == "none":
        return np.full(n, np.inf)
    if spec == "auto":
        if velocity_limit is None:
            return np.full(n, np.inf)
        vmax = np.asarray(velocity_limit, dtype=float)
        return np.where(np.isfinite(vmax) & (vmax > 0), 0.5 * vmax, np.inf)
    return np.array(joint_vector(spec, n, "rptc_acc: surface_speed"))


# --- the law, compiled ----------------------------------------------------------------------
# One sample of the module docstring's law as scalar loops (numba, no fast-math): _surface and
# _finish, with the nominal terms in between from the compiled rigid-body module (_row_compiled)
# or from Pinocchio's calls (_row_pinocchio). compute_torque and the compiled law (one state or
# many) call the same row kernel, so they agree to the last bit.

_OK = -1.0  # status of a successful call; any other value is the offending exponent S^(r−1)
# layout of the parameter vector P: 14 scalars, then per joint λ, the effort limit [N·m], the
# surface's error cap e_max [rad] and the friction estimate b̂ [N·m·s/rad], F̂_c [N·m], v_b [rad/s]
_C, _ALPHA, _R, _TC, _HALF_KAPPA, _BANDWIDTH, _SIGMA, _A0, _A1, _MREF, _UNIT, _HARD, _SCALE, _FRIC, _LAM = range(15)


def _pack(c: RPTCAcc) -> np.ndarray:
    n = c.n
    P = np.zeros(_LAM + 6 * n)
    P[_C], P[_ALPHA], P[_R], P[_TC] = c.inertia_scale, c.alpha, c.r, c.Tc
    P[_HALF_KAPPA], P[_BANDWIDTH], P[_SIGMA] = c.half_kappa, c.bandwidth, c.sigma
    P[_A0], P[_A1], P[_MREF] = c.a0, c.a1, c.inertia_ref
    P[_UNIT], P[_HARD] = float(c.unit), float(c.hard)
    P[_SCALE] = float(c.scale_to_limits)
    P[_LAM : _LAM + c.n] = c.lam
    P[_LAM + c.n : _LAM + 2 * c.n] = c.effort_limit
    P[_LAM + 2 * c.n : _LAM + 3 * n] = c.e_max
    P[_FRIC] = float(c.friction is not None)
    if c.friction is not None:
        P[_LAM + 3 * n : _LAM + 4 * n] = c.friction.viscous
        P[_LAM + 4 * n : _LAM + 5 * n] = c.friction.coulomb
        P[_LAM + 5 * n :] = c.friction.velocity_band
    return P


@njit(cache=True)
def _unit_factor(norm: float, half_k: float, hard: bool) -> float:
    """f with φ(χ) = f·χ for the W-unit direction: 1/‖χ‖_W (hard), or tanh(κ‖χ‖_W/2)/‖χ‖_W
    smoothed as (33) (→ κ/2 at ‖χ‖_W = 0)."""
    if hard:
        return 1.0 / norm if norm > 0.0 else 0.0
    if half_k * norm < 1e-8:
        return half_k
    return math.tanh(half_k * norm) / norm


@njit(cache=True)
def _surface(q, v, qd, vd, ad, P, chi, nu) -> tuple[float, float, float]:
    """The first part of the law: χ (21) into chi (n,), q̈_d − λα diag(|e_i|^(α−1)) ė into nu
    (n,), the surface capped beyond e_max; returns (eᵀe, ėᵀe, q̇ᵀq̇) (ẽ in place of e where capped)."""
    n = q.shape[0]
    ee = 0.0  # eᵀe
    ede = 0.0  # ėᵀe
    vv = 0.0  # q̇ᵀq̇
    for i in range(n):
        e = q[i] - qd[i]  # (5) [rad]
        ed = v[i] - vd[i]  # [rad/s]
        lam = P[_LAM + i]
        e_max = P[_LAM + 2 * n + i]  # the surface's cap (inf: none)
        if abs(e) > e_max:  # capped: e → ẽ = e_max sgn(e), constant, in χ (21) and in S (23)
            chi[i] = ed + lam * (e_max ** P[_ALPHA] * sign(e))  # its derivative is ë
            nu[i] = ad[i]
            ee += e_max * e_max  # ½‖ẽ‖² of S, whose derivative has no term of this joint
        else:
            chi[i], pow_e = sliding_variable(e, ed, lam, P[_ALPHA])  # (21)
            nu[i] = ad[i] - lam * P[_ALPHA] * pow_e * ed
            ee += e * e
            ede += ed * e
        vv += v[i] * v[i]
    return ee, ede, vv


@njit(cache=True)
def _add_friction(v, P, nle) -> None:
    """nle += τ̂_f(q̇) = b̂q̇ + F̂_c tanh(q̇/v_b) when the law has a friction estimate."""
    if P[_FRIC] != 0.0:
        n = v.shape[0]
        o = _LAM + 3 * n
        for i in range(n):
            nle[i] += P[o + i] * v[i] + P[o + n + i] * math.tanh(v[i] / P[o + 2 * n + i])


@njit(cache=True)
def _finish(v, M, md, nle, P, u, L, S, ee, ede, vv) -> float:
    """The rest of the law at one sample, after :func:`_surface`: writes u (n,) [N·m] and
    L[n:] = [w | κ_w]; returns _OK or the exponent S^(r−1) of (23) when exp(·) would overflow.

    M: the nominal M(q) (n, n), symmetric; md: Ṁ(q, q̇)χ (n,) ("unit" only, = (Ĉ + Ĉᵀ)χ);
    nle: n̂ = Ĉq̇ + ĝ + τ̂_f (n,) [N·m]; S: (n + 4, n) scratch, rows 0 … n−1 M̂, then its Cholesky
    factor; row n holds ν's first part (from :func:`_surface`), the last three rows the vectors
    of the law (no allocation per call).
    """
    n = v.shape[0]
    c, r, hk0 = P[_C], P[_R], P[_HALF_KAPPA]
    unit, hard = P[_UNIT] != 0.0, P[_HARD] != 0.0
    chi = L[:n]
    nu = S[n]  # q̈_d − λα diag(|e_i|^(α−1)) ė, then ν_a, then ν ("sgn")
    y = S[n + 1]  # M̂ν_a ("unit")
    mchi = S[n + 2]  # M̂χ ("unit")
    z = S[n + 3]  # G⁻¹y ("unit")
    for i in range(n):  # M̂ = c·M
        for j in range(n):
            S[i, j] = c * M[i, j]
    m_ref = P[_MREF]
    norm = 0.0  # ‖χ‖_W, W = M̂/m_ref ("unit")
    if unit:
        quad = 0.0
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += S[i, j] * chi[j]
            mchi[i] = acc
            quad += chi[i] * acc
        norm = math.sqrt(max(quad / m_ref, 0.0))
        s = norm + 0.5 * ee  # S of (23)
    else:
        s = 0.5 * ee
        for i in range(n):
            s += abs(chi[i])
    expo, reach = reaching_term(s, r, P[_TC])  # (23) [rad/s²], +inf beyond EXP_LIMIT
    if reach > REACH_LIMIT:
        return expo
    if unit:
        f0 = _unit_factor(norm, hk0, hard)  # φ(χ) = f0·χ
        for i in range(n):
            nu[i] -= (ede + reach) * f0 * chi[i]
        # y = M̂ν_a = M̂(a_b − (ėᵀe + reach)φ) − ½c·Ṁχ   (dM̂/dt = c(Ĉ + Ĉᵀ) = c·Ṁ)
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += S[i, j] * nu[j]
            y[i] = acc - 0.5 * c * md[i]
        # ‖ν_a‖_W = √(yᵀM̂⁻¹y / m_ref) = ‖G⁻¹y‖/√m_ref with M̂ = GGᵀ (Cholesky, G in S)
        for j in range(n):
            d = S[j, j]
            for k in range(j):
                d -= S[j, k] * S[j, k]
            d = math.sqrt(d) if d > 0.0 else math.nan  # M̂ not positive definite: no norm
            S[j, j] = d
            for i in range(j + 1, n):
                x = S[i, j]
                for k in range(j):
                    x -= S[i, k] * S[j, k]
                S[i, j] = x / d
        zz = 0.0
        for i in range(n):
            x = y[i]
            for k in range(i):
                x -= S[i, k] * z[k]
            z[i] = x / S[i, i]
            zz += z[i] * z[i]
        na = math.sqrt(zz / m_ref)
    else:
        na = 0.0
        for i in range(n):
            nu[i] -= (ede + reach) * smooth_sign(chi[i], hk0, hard)
            na += nu[i] * nu[i]
        na = math.sqrt(na)  # ‖ν_a‖
    sigma = P[_SIGMA]
    w = (P[_A0] + P[_A1] * vv + sigma * na) / (1.0 - sigma)  # (25)
    bw = P[_BANDWIDTH]
    hk = bw / w if bw > 0.0 and w > 0.0 else hk0  # κ_w/2, so that (κ_w/2)·w = bandwidth
    if unit:
        f = w * _unit_factor(norm, hk, hard)  # w·φ(χ) = f·χ
        for i in range(n):
            u[i] = y[i] - f * mchi[i] + nle[i]  # M̂ν + n̂, ν = ν_a − wφ(χ)
    else:
        for i in range(n):
            nu[i] -= w * smooth_sign(chi[i], hk, hard)  # ν
        for i in range(n):
            acc = nle[i]
            for j in range(n):
                acc += c * M[i, j] * nu[j]
            u[i] = acc  # M̂ν + n̂
    if P[_SCALE] != 0.0:  # keep u inside the effort limits by scaling M̂ν, not clipping it
        s = 1.0
        for i in range(n):
            lim = P[_LAM + n + i]
            a = u[i] - nle[i]  # (M̂ν)_i
            if abs(u[i]) > lim:
                s_i = (lim - (nle[i] if a > 0.0 else -nle[i])) / abs(a)  # |n̂_i + s·a_i| = lim
                s = min(s, max(s_i, 0.0))
        if s < 1.0:
            for i in range(n):
                u[i] = nle[i] + s * (u[i] - nle[i])
    L[n] = w
    L[n + 1] = 2.0 * hk
    return _OK


@njit(cache=True)
def _row_compiled(q, v, qd, vd, ad, P, u, L, S, D, ints, reals, grav, W) -> float:
    """The law at one state with the compiled nominal dynamics (:mod:`rptc_pin.model.rbd`): M, n̂ and
    Ṁχ into D ((n + 2, n): M, n̂, Ṁχ), W the rigid-body workspace; see :func:`_finish`."""
    n = q.shape[0]
    M, nle, md = D[:n], D[n], D[n + 1]
    terms(q, v, ints, reals, grav, W, M, nle)
    _add_friction(v, P, nle)
    chi, nu = L[:n], S[n]
    ee, ede, vv = _surface(q, v, qd, vd, ad, P, chi, nu)
    if P[_UNIT] != 0.0:
        mdot_chi(chi, ints, W, md)
    return _finish(v, M, md, nle, P, u, L, S, ee, ede, vv)


@njit(cache=True)
def _row_pinocchio(q, v, Mu, C, g, qd, vd, ad, P, u, L, S, D) -> float:
    """The law at one state from Pinocchio's terms (CRBA's upper triangle Mu, Ĉ, ĝ): the same
    formulas as :func:`_row_compiled`, with n̂ = Ĉq̇ + ĝ and Ṁχ = (Ĉ + Ĉᵀ)χ."""
    n = q.shape[0]
    M, nle, md = D[:n], D[n], D[n + 1]
    for i in range(n):
        acc = g[i]
        for j in range(n):
            M[i, j] = Mu[i, j] if i <= j else Mu[j, i]
            acc += C[i, j] * v[j]
        nle[i] = acc
    _add_friction(v, P, nle)
    chi, nu = L[:n], S[n]
    ee, ede, vv = _surface(q, v, qd, vd, ad, P, chi, nu)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += (C[i, j] + C[j, i]) * chi[j]
        md[i] = acc
    return _finish(v, M, md, nle, P, u, L, S, ee, ede, vv)


@njit(cache=True)
def _step_compiled_row(k, tab) -> int:
    """:func:`_row_compiled` at sample k of the bound reference R = [q_d | q̇_d | q̈_d], (T, 3n),
    on the buffers of a :class:`~rptc_pin.util.jit.BufferTable` [q, v, R, P, u, L, S, D, ints,
    reals, gravity, W, status | n, T, len(P), reals' and W's columns]; logs into L[k]: 0, or 1
    with the exponent it stopped at in status[0]."""
    n, T, nP = table_int(tab, 13), table_int(tab, 14), table_int(tab, 15)
    nr, nw = table_int(tab, 16), table_int(tab, 17)  # columns of reals and W
    q, v, u = f64_view(tab, 0, n), f64_view(tab, 1, n), f64_view(tab, 4, n)
    R, L = f64_view(tab, 2, (T, 3 * n)), f64_view(tab, 5, (T, n + 2))
    S, D = f64_view(tab, 6, (n + 4, n)), f64_view(tab, 7, (n + 2, n))
    ints, reals = i64_view(tab, 8, (n, 2)), f64_view(tab, 9, (n, nr))
    grav, W, P = f64_view(tab, 10, 3), f64_view(tab, 11, (n, nw)), f64_view(tab, 3, nP)
    st = _row_compiled(q, v, R[k, :n], R[k, n : 2 * n], R[k, 2 * n :], P, u, L[k], S, D, ints, reals, grav, W)
    if st != _OK:
        f64_view(tab, 12, 1)[0] = st
        return 1
    return 0


@njit(cache=True)
def _step_batch_compiled(k, Q, V, R, P, U, rows, L, status, S, D, ints, reals, grav, W) -> int:
    """:func:`_row_compiled` at sample k for every row b of (Q, V), (m, n): torque into U[b], logs
    [χ | w | κ_w] into L[rows[b], k] ((B, T, n + 2)), status into status[b]; returns how many
    failed."""
    n = Q.shape[1]
    qd, vd, ad = R[k, :n], R[k, n : 2 * n], R[k, 2 * n :]
    failed = 0
    for b in range(Q.shape[0]):
        status[b] = _row_compiled(Q[b], V[b], qd, vd, ad, P, U[b], L[rows[b], k], S, D, ints, reals, grav, W)
        if status[b] != _OK:
            failed += 1
    return failed


def load_batch_kernel():
    """The compiled entry point of the batched kernel (:func:`_step_batch_compiled`), compiled or
    loaded from numba's cache now, for the arguments :meth:`RPTCAcc.compiled_law` passes: states
    as strided (m, n) views (any strides, which C-ordered arrays also satisfy), logs as
    ``batch_buffer`` lays them out, the rigid-body arrays of :mod:`rptc_pin.model.rbd`. A sweep worker
    may call it when it starts, so that its first chunk does not pay it."""
    L = batch_buffer(2, 2, 2)  # a strided (B, T, m) buffer (T = 1 or B = 1 would be C-ordered)
    Q = np.zeros((2, 2, 1))[:, 0]  # a strided (m, n) view
    M, rows, status = np.zeros((1, 1)), np.zeros(1, dtype=np.int64), np.zeros(1)
    ints, reals, grav = np.zeros((1, 2), dtype=np.int64), np.zeros((1, 1)), np.zeros(3)
    for a in (ints, reals, grav):  # read-only, as RigidBodyModel holds them (another numba type)
        a.setflags(write=False)
    return entry_point(_step_batch_compiled, 0, Q, Q, M, status, M, rows, L, status, M, M, ints, reals, grav, M)


@njit(cache=True)
def _step_pinocchio(k, q, v, Mu, C, g, R, P, u, L, S, D) -> float:
    """:func:`_row_pinocchio` at sample k of the bound reference R; logs into L[k]."""
    n = q.shape[0]
    return _row_pinocchio(q, v, Mu, C, g, R[k, :n], R[k, n : 2 * n], R[k, 2 * n :], P, u, L[k], S, D)
