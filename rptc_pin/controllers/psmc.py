"""PSMC: the predefined-time sliding mode control the paper compares against, eqs. (38)–(43).

The paper ports the sliding surface and controller of its Ref. [47] to robot arms::

    S   = ė + Sig^(1/2)(z)                                                       (38)
    z   = Sig²(ė) + 2 γ1² diag{exp(|e_i|^p1)} Sig^q1(e)                           (40)
    u_r = −γ1² (q1 + p1 diag{|e_i|^p1}) diag{|e_i|^(q1−1)} diag{exp(|e_i|^p1)} Sgn(S)
          − k Sgn(S) − γ2 diag{exp(α2 |S_i|^p2)} Sig^(β2 q2)(S)                  (39)
    k   = b0 + b1 ‖q‖ + b2 ‖q̇‖²                                                   (41)
    γ1  = 2^((1 − q1/2)/p1) Γ((1 − q1/2)/p1) / (p1 Tc1)                           (42)
    γ2  = α2^((β2 q2 − 1)/p2) Γ((1 − β2 q2)/p2) / (p2 Tc2)                        (43)

with e = q − q_d, ė = q̇ − q̇_d (5) and sig^r(x) = |x|^r sign(x) (4). Every diag{·} acts
elementwise, so the law is evaluated joint by joint with numpy.

Readings (see ``docs/paper-notes.md``):

* u_r of (39) is implemented exactly as printed: it *is* the joint torque, with no model
  compensation (no M̂, Ĉ, ĝ), so gravity is fought by the switching gain k alone.
* (43) is printed with ``· p2 Tc2``; it divides by p2·Tc2 like (42) divides by p1·Tc1
  (the same number for the paper's p2 = Tc2 = 1).
* Sgn is the hard signum (3), as printed (no smoothing).

All exponents are ≥ 0 under the rules of :class:`PSMCParams` (q1 ≥ 1, p1, p2 > 0,
β2 q2 > 0), so no 0^negative power can occur.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import DivergenceError
from .base import Controller, ControllerContext, Params, Reference, require
from .base import number as _number

__all__ = ["PSMC", "PSMCParams", "psmc_gains"]

#: Largest argument of exp(·) that stays finite in float64.
_EXP_MAX = 709.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class PSMCParams(Params):
    """Parameters of the PSMC (38)–(43); defaults are the paper's Table 1.

    Attributes:
        q1: exponent of the surface, 1 ≤ q1 < 2 [-].
        p1: exponent inside exp(|e|^p1), > 0 [-].
        Tc1: predefined time of the sliding phase in (42), > 0 [s].
        q2: exponent of the reaching law, > 0, with β2·q2 < 1 [-].
        p2: exponent inside exp(α2 |S|^p2), > 0 [-].
        Tc2: predefined time of the reaching phase in (43), > 0 [s].
        alpha2: weight inside exp(α2 |S|^p2), > 0 [-].
        beta2: exponent factor of Sig^(β2 q2)(S), > 0, with β2·q2 < 1 [-].
        b0, b1, b2: coefficients of the switching gain k of (41), > 0
            [N·m, N·m/rad, N·m·s²/rad²].
    """

    q1: float = 1.2
    p1: float = 1.0
    Tc1: float = 1.0
    q2: float = 0.5
    p2: float = 1.0
    Tc2: float = 1.0
    alpha2: float = 0.001
    beta2: float = 1.0
    b0: float = 12.0
    b1: float = 2.2
    b2: float = 2.8

    def validate(self, n: int) -> None:
        """Check the rules stated under (39)–(43); ``n`` is the DOF (unused: all scalars)."""
        w = "psmc"
        v = {f.name: _number(w, f.name, getattr(self, f.name)) for f in dataclasses.fields(self)}
        require(1.0 <= v["q1"] < 2.0, f"{w}: q1 must be in [1, 2), got {v['q1']:g}")
        for key in ("p1", "Tc1", "q2", "p2", "Tc2", "alpha2", "beta2", "b0", "b1", "b2"):
            require(v[key] > 0.0, f"{w}: {key} must be > 0, got {v[key]:g}")
        bq = v["beta2"] * v["q2"]
        require(bq < 1.0, f"{w}: beta2*q2 must be < 1, got {v['beta2']:g}*{v['q2']:g} = {bq:g}")


def psmc_gains(params: PSMCParams) -> tuple[float, float]:
    """γ1 of (42) and γ2 of (43) (the latter divided by p2·Tc2, see the module notes).

    Returns:
        ``(gamma1, gamma2)`` [-].
    """
    p = params
    a1 = (1.0 - p.q1 / 2.0) / p.p1  # Γ argument of (42), > 0 since q1 < 2
    gamma1 = 2.0**a1 * math.gamma(a1) / (p.p1 * p.Tc1)
    a2 = (1.0 - p.beta2 * p.q2) / p.p2  # Γ argument of (43), > 0 since β2 q2 < 1
    gamma2 = p.alpha2 ** (-a2) * math.gamma(a2) / (p.p2 * p.Tc2)
    return gamma1, gamma2


class PSMC(Controller):
    """Predefined-time sliding mode control (38)–(43), model-free, hard sign.

    Args:
        context: the nominal model is used only for the DOF n (the law has no model term).
        params: :class:`PSMCParams`.
    """

    name = "psmc"
    Params = PSMCParams

    def __init__(self, context: ControllerContext, params: PSMCParams) -> None:
        super().__init__(context, params)
        p = params
        self.gamma1, self.gamma2 = psmc_gains(p)  # (42), (43) [-]
        self._g1sq = self.gamma1**2
        self._S = np.zeros(self.n)

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """Torque u_r of (39), (n,) [N·m].

        Raises:
            DivergenceError: exp(|e|^p1) or exp(α2 |S|^p2) would overflow.
        """
        p = self.params
        e = q - ref.q  # (n,) [rad], eq. (5)
        de = v - ref.v  # (n,) [rad/s]
        ae = np.abs(e)
        ae_p1 = ae**p.p1  # |e_i|^p1
        if ae_p1.max() > _EXP_MAX:
            raise DivergenceError(f"psmc: exp(|e|^p1) overflows (max |e| = {ae.max():.3g} rad)")
        exp_e = np.exp(ae_p1)  # diag{exp(|e_i|^p1)}
        sign_e = np.sign(e)
        # (40): z = Sig²(ė) + 2 γ1² exp(|e|^p1) Sig^q1(e)   (n,) [rad²/s²]
        z = np.abs(de) * de + (2.0 * self._g1sq) * exp_e * (ae**p.q1 * sign_e)
        # (38): S = ė + Sig^(1/2)(z)   (n,) [rad/s]
        S = de + np.sqrt(np.abs(z)) * np.sign(z)
        sgn_S = np.sign(S)
        aS = np.abs(S)
        arg_S = p.alpha2 * aS**p.p2
        if arg_S.max() > _EXP_MAX:
            raise DivergenceError(f"psmc: exp(α2 |S|^p2) overflows (max |S| = {aS.max():.3g})")
        # (41): switching gain k [N·m]
        k = p.b0 + p.b1 * math.sqrt(float(q @ q)) + p.b2 * float(v @ v)
        # (39), term by term (elementwise diag products), (n,) [N·m]
        u = -self._g1sq * (p.q1 + p.p1 * ae_p1) * ae ** (p.q1 - 1.0) * exp_e * sgn_S
        u -= k * sgn_S
        u -= self.gamma2 * np.exp(arg_S) * (aS ** (p.beta2 * p.q2) * sgn_S)
        self._S = S
        return u

    def internals(self) -> dict[str, np.ndarray]:
        """The sliding variable S of (38) at the last call, (n,) [rad/s]."""
        return {"S": self._S.copy()}

    def reset(self) -> None:
        """Forget the last S."""
        self._S = np.zeros(self.n)
