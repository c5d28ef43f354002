"""RPTC at the acceleration level: the law of (21)–(25) for a unit-inertia double integrator,
mapped to torque through the nominal inverse dynamics. Derivation: ``docs/any-arm.md``.

With e = q − q_d, ė = q̇ − q̇_d (5), the nominal model (M_nom, Ĉ, ĝ) and M̂ = c·M_nom::

    u    = M̂(q) ν + Ĉ(q,q̇)q̇ + ĝ(q)                       (one inverse-dynamics call)
    χ    = ė + λ Sig^α(e)                                  (21), λ per joint
    ν    = ν_a − w φ(χ)                                    (22) with M0 → I, η → −q̈_d
    ν_a  = q̈_d − λα diag(|e_i|^(α−1)) ė − ½M̂⁻¹(dM̂/dt)χ − φ(χ)(ėᵀe + exp(S^(r−1))/((r−1)Tc))   (23)
    w    = (ā0 + ā1‖q̇‖² + σ‖ν_a‖) / (1 − σ)              (25)

Two forms of the robust direction φ, ``robust`` =

* ``"unit"`` (default): φ(χ) = χ/‖χ‖_W with ‖x‖_W = √(xᵀWx), W = M̂/m_ref (m_ref a constant,
  by default max_q λmax(M̂) so that W ⪯ I), S = ‖χ‖_W + ½‖e‖², norms in (25) W-weighted. Then
  σ = max |1 − λ(M̂, M)| over the uncertainty set is a rigorous bound (:mod:`rptc_pin.mismatch`)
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
joint limits and the uncertainty p the design covers (:func:`rptc_pin.mismatch.mismatch_bounds`);
a runner that knows better (limits, disturbance bound) passes them explicitly.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, DivergenceError
from .base import Controller, ControllerContext, Params, Reference, joint_vector, require
from .base import is_number as _num
from .rptc import EXP_LIMIT, REACH_LIMIT

__all__ = ["RPTCAcc", "RPTCAccParams"]


def _opt(x, rule, key: str, what: str) -> None:
    if x is not None:
        require(_num(x) and rule(x), f"rptc_acc: {key} must be {what}, got {x!r}")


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
    """

    lam: float | tuple[float, ...] | list[float] = 50.0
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

    def validate(self, n: int) -> None:
        joint_vector(self.lam, n, "rptc_acc: lam")
        require(
            _num(self.alpha) and self.alpha > 1, f"rptc_acc: alpha must be > 1, got {self.alpha}"
        )
        require(_num(self.r) and self.r > 1, f"rptc_acc: r must be > 1, got {self.r}")
        require(_num(self.Tc) and self.Tc > 0, f"rptc_acc: Tc must be > 0, got {self.Tc}")
        require(
            _num(self.kappa) and self.kappa > 0, f"rptc_acc: kappa must be > 0, got {self.kappa}"
        )
        require(
            _num(self.bandwidth) and self.bandwidth >= 0,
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
        require(
            _num(self.uncertainty) and 0 <= self.uncertainty < 1,
            f"rptc_acc: uncertainty must be in [0, 1), got {self.uncertainty}",
        )
        _opt(self.sigma, lambda x: 0 <= x < 1, "sigma", "in [0, 1)")
        _opt(self.inertia_scale, lambda x: x > 0, "inertia_scale", "> 0")
        _opt(self.inertia_ref, lambda x: x > 0, "inertia_ref", "> 0")
        _opt(self.a0, lambda x: x >= 0, "a0", "≥ 0")
        _opt(self.a1, lambda x: x >= 0, "a1", "≥ 0")
        joint_vector(self.d_bar, n, "rptc_acc: d_bar", positive=False)
        require(
            all(x >= 0 for x in np.atleast_1d(np.asarray(self.d_bar, dtype=float))),
            f"rptc_acc: d_bar must be ≥ 0, got {self.d_bar!r}",
        )
        require(
            isinstance(self.samples, int)
            and not isinstance(self.samples, bool)
            and self.samples >= 1,
            f"rptc_acc: samples must be an integer ≥ 1, got {self.samples!r}",
        )
        require(
            isinstance(self.seed, int) and not isinstance(self.seed, bool),
            f"rptc_acc: seed must be an integer, got {self.seed!r}",
        )


class RPTCAcc(Controller):
    """Acceleration-level RPTC: (21)–(25) on ë = ν, torque u = M̂ν + n̂ (see the module docstring).

    Attributes (after construction):
        sigma, inertia_scale, inertia_ref, a0, a1: the values in use (given or automatic).
        mismatch: the :class:`~rptc_pin.mismatch.MismatchBounds` when anything was automatic.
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
            from ..mismatch import cached_mismatch_bounds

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
            from ..mismatch import max_inertia_eig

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
        self._last: dict[str, np.ndarray] = {}

    # -- smoothed directions -------------------------------------------------------------
    def _phi_unit(self, chi: np.ndarray, norm: float, half_k: float) -> np.ndarray:
        """χ/‖χ‖_W, smoothed as tanh(κ‖χ‖/2)·χ/‖χ‖ (→ (κ/2)χ at 0)."""
        if self.hard:
            return chi / norm if norm > 0 else np.zeros_like(chi)
        x = half_k * norm
        if x < 1e-8:
            return half_k * chi
        return (math.tanh(x) / norm) * chi

    def _phi_sgn(self, chi: np.ndarray, half_k: float) -> np.ndarray:
        return np.sign(chi) if self.hard else np.tanh(half_k * chi)

    def _kappa_w(self, w: float) -> float:
        """Half-slope κ_w/2 of the robust term: (κ_w/2)·w = bandwidth (or κ/2 without one)."""
        if self.bandwidth <= 0 or w <= 0:
            return self.half_kappa
        return self.bandwidth / w

    def _reach(self, s: float) -> float:
        expo = s ** (self.r - 1.0)
        if not expo <= EXP_LIMIT:  # also catches NaN
            raise DivergenceError(
                f"exp(·) of eq. (23) overflows: exponent S^(r−1) = {expo:.4g} > {EXP_LIMIT:g}"
            )
        reach = math.exp(expo) / ((self.r - 1.0) * self.Tc)  # [rad/s²]
        if reach > REACH_LIMIT:
            raise DivergenceError(
                f"reaching term exp({expo:.4g})/((r−1)Tc) = {reach:.3g} overflows"
            )
        return reach

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        model, data = self._model, self._data
        c = self.inertia_scale
        e = q - ref.q  # (n,) [rad], (5)
        ed = v - ref.v  # (n,) [rad/s]
        abs_e = np.abs(e)
        pow_e = abs_e ** (self.alpha - 1.0)  # |e_i|^(α−1)
        chi = ed + self.lam * (pow_e * abs_e * np.sign(e))  # (21)
        Mn = pin.crba(model, data, q)
        Mn = np.triu(Mn) + np.triu(Mn, 1).T  # (n, n) [kg·m²]
        g = pin.computeGeneralizedGravity(model, data, q)  # (n,) [N·m]
        # q̈_d − λα diag(|e_i|^(α−1)) ė, (n,) [rad/s²]
        a_b = ref.a - self.lam * self.alpha * pow_e * ed
        eTe_d = float(ed @ e)
        if self.unit:
            C = pin.computeCoriolisMatrix(model, data, q, v)  # (n, n)
            Mh = c * Mn  # M̂
            Wt = Mh / self.inertia_ref  # W = M̂/m_ref (dimensionless)
            norm = math.sqrt(max(float(chi @ Wt @ chi), 0.0))  # ‖χ‖_W
            s = norm + 0.5 * float(e @ e)
            reach = self._reach(s)
            phi0 = self._phi_unit(chi, norm, self.half_kappa)
            # torque image of ν_a: M̂ν_a = M̂(a_b − (ėᵀe + reach)φ) − ½ c (Ĉ + Ĉᵀ) χ
            y = Mh @ (a_b - (eTe_d + reach) * phi0) - 0.5 * c * ((C + C.T) @ chi)
            # ‖ν_a‖_W = √(yᵀM̂⁻¹y / m_ref)
            na = math.sqrt(max(float(y @ np.linalg.solve(Mh, y)), 0.0) / self.inertia_ref)
            w = (self.a0 + self.a1 * float(v @ v) + self.sigma * na) / (1.0 - self.sigma)  # (25)
            hk = self._kappa_w(w)
            phi = self._phi_unit(chi, norm, hk)
            u = y - w * (Mh @ phi) + C @ v + g
        else:
            s = float(np.sum(np.abs(chi))) + 0.5 * float(e @ e)
            reach = self._reach(s)
            nu_a = a_b - (eTe_d + reach) * self._phi_sgn(chi, self.half_kappa)
            na = math.sqrt(float(nu_a @ nu_a))  # ‖ν_a‖
            w = (self.a0 + self.a1 * float(v @ v) + self.sigma * na) / (1.0 - self.sigma)  # (25)
            hk = self._kappa_w(w)
            nu = nu_a - w * self._phi_sgn(chi, hk)
            u = (
                pin.rnea(model, data, q, v, c * nu)
                if c == 1.0
                else c * (Mn @ nu) + pin.nonLinearEffects(model, data, q, v)
            )
        self._last = {"chi": chi, "w": np.array([w]), "kappa_w": np.array([2.0 * hk])}
        return u

    def internals(self) -> dict[str, np.ndarray]:
        """χ of (21), (n,); w of (25), (1,); the robust term's slope κ_w, (1,)."""
        return self._last
