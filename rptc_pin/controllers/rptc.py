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
``sign = "hard"``. C0 q̇ + g0 is one ``nonLinearEffects`` call of the nominal model. λ is a
scalar or one gain per joint (Table 1 prints diag{5, 5}).

The exponent of (23) is checked before exp(·) is taken: above :data:`EXP_LIMIT` the law cannot
be evaluated in floating point and :class:`~rptc_pin.errors.DivergenceError` is raised, which
the simulator turns into a flagged, saved ``diverged`` run.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, DivergenceError
from .base import Controller, ControllerContext, Params, Reference, joint_vector, require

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
        self._last: dict[str, np.ndarray] = {}

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        M0 = self.M0
        e = q - ref.q  # (n,) [rad], eq. (5)
        ed = v - ref.v  # (n,) [rad/s]
        eta = -pin.nonLinearEffects(self._model, self._data, q, v) - M0 * ref.a  # (20) [N·m]
        abs_e = np.abs(e)
        pow_e = abs_e ** (self.alpha - 1.0)  # |e_i|^(α−1)
        chi = ed + self.lam * (pow_e * abs_e * np.sign(e))  # (21): λ Sig^α(e)
        sgn = np.sign(chi) if self.hard else np.tanh(self.half_kappa * chi)  # (3) or (33)
        s = float(np.sum(np.abs(chi)) + 0.5 * (e @ e))  # Σ |χ_i| + ½ e_i²
        expo = s ** (self.r - 1.0)
        if not expo <= EXP_LIMIT:  # also catches NaN
            raise DivergenceError(
                f"exp(·) of eq. (23) overflows: exponent (Σ|χ|+½|e|²)^(r−1) = {expo:.4g} > {EXP_LIMIT:g}"
            )
        reach = math.exp(expo) / ((self.r - 1.0) * self.Tc)
        if M0 * reach > REACH_LIMIT:
            raise DivergenceError(
                f"exp(·) of eq. (23) overflows: exp({expo:.4g}) gives a reaching torque of "
                f"{M0 * reach:.3g} N·m (> {REACH_LIMIT:g})"
            )
        u_r0 = -M0 * (self.lam * self.alpha * pow_e * ed + sgn * (float(ed @ e) + reach))  # (23)
        diff = u_r0 - eta
        w = (self.a0 + self.a1 * float(v @ v) + self.sigma * math.sqrt(float(diff @ diff))) / (
            1.0 - self.sigma
        )  # (25)
        u = -eta + u_r0 - self.u_r1_gain * w * sgn  # (22) with (24)
        self._last = {"chi": chi, "w": np.array([w])}
        return u

    def internals(self) -> dict[str, np.ndarray]:
        """χ of (21), (n,), and w of (25), (1,), at the last call."""
        return self._last
