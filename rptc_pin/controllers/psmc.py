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
elementwise, so the law is evaluated joint by joint, in one compiled row kernel (:func:`_law`,
a :class:`~.kernel.KernelLaw`). The law calls no Pinocchio function.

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
from collections.abc import Mapping
from typing import ClassVar

import numpy as np
from numba import njit

from ._kernels import power, sign
from .base import ControllerContext, Params, require
from .base import number as _number
from .kernel import KernelLaw, record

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

    #: search space of ``rptc-pin tune`` (Tc1, Tc2 are the law's specification: fixed)
    tunable: ClassVar[Mapping[str, tuple]] = {
        "q1": (1.0, 1.95), "p1": (0.5, 2.0), "q2": (0.1, 0.95), "p2": (0.5, 2.0), "alpha2": (1e-4, 1.0, "log"),
        "beta2": (0.1, 1.5), "b0": (0.1, 100.0, "log"), "b1": (0.01, 30.0, "log"), "b2": (0.01, 30.0, "log"),
    }  # fmt: skip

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


class PSMC(KernelLaw):
    """Predefined-time sliding mode control (38)–(43), model-free, hard sign.

    Args:
        context: the nominal model is used only for the DOF n (the law has no model term).
        params: :class:`PSMCParams`.
    """

    name = "psmc"
    Params = PSMCParams
    logged = (("S", "n"),)  # S of (38) [rad/s]

    def __init__(self, context: ControllerContext, params: PSMCParams) -> None:
        super().__init__(context, params)
        self.gamma1, self.gamma2 = psmc_gains(params)  # (42), (43) [-]

    def kernel_params(self) -> np.ndarray:
        """γ1², γ2, q1, p1, p2, α2, β2·q2, b0, b1, b2 of (39)–(43)."""
        p = self.params
        return record(
            g1sq=self.gamma1**2, g2=self.gamma2, q1=p.q1, p1=p.p1, p2=p.p2, alpha2=p.alpha2, bq2=p.beta2 * p.q2,
            b0=p.b0, b1=p.b1, b2=p.b2,
        )  # fmt: skip

    def initial_state(self) -> np.ndarray:
        """The max |e| [rad] or max |S| [rad/s] of an overflow, for its message."""
        return record(overflow=0.0)

    def describe_failure(self, code: float, logged, state) -> str:
        """exp(|e|^p1) or exp(α2 |S|^p2) of (39) overflows."""
        if code == _EXP_E:
            return f"psmc: exp(|e|^p1) overflows (max |e| = {state.overflow:.3g} rad)"
        return f"psmc: exp(α2 |S|^p2) overflows (max |S| = {state.overflow:.3g})"


# --- the law, compiled (numba, no fast-math: IEEE arithmetic in the written order) -------------

_OK, _EXP_E, _EXP_S = 0.0, 1.0, 2.0  # kernel status: evaluated, exp(|e|^p1) or exp(α2|S|^p2) overflows


@njit(cache=True)
def _law(t, q, v, ref, nominal, p, st, u, S) -> float:
    """u_r of (39) into u (n,) [N·m] and S of (38) into S (n,); returns _OK, or _EXP_E / _EXP_S
    with the max |e| or max |S| in st.overflow (u, S then unspecified)."""
    n = q.shape[0]
    qd, vd = ref[0], ref[1]
    g1sq, q1, p1 = p.g1sq, p.q1, p.p1
    max_ae, max_p1 = 0.0, 0.0
    for i in range(n):
        ae = abs(q[i] - qd[i])
        x = power(ae, p1)  # |e_i|^p1
        max_ae, max_p1 = max(max_ae, ae), max(max_p1, x)
    if max_p1 > _EXP_MAX:
        st.overflow = max_ae
        return _EXP_E
    alpha2, p2 = p.alpha2, p.p2
    max_aS, max_arg = 0.0, 0.0
    qq, vv = 0.0, 0.0
    for i in range(n):
        e = q[i] - qd[i]  # [rad], eq. (5)
        de = v[i] - vd[i]  # [rad/s]
        ae = abs(e)
        exp_e = math.exp(power(ae, p1))  # exp(|e_i|^p1)
        z = abs(de) * de + (2.0 * g1sq) * exp_e * (power(ae, q1) * sign(e))  # (40) [rad²/s²]
        s = de + math.sqrt(abs(z)) * sign(z)  # (38) [rad/s]
        S[i] = s
        aS = abs(s)
        max_aS, max_arg = max(max_aS, aS), max(max_arg, alpha2 * power(aS, p2))
        qq += q[i] * q[i]
        vv += v[i] * v[i]
    if max_arg > _EXP_MAX:
        st.overflow = max_aS
        return _EXP_S
    k = p.b0 + p.b1 * math.sqrt(qq) + p.b2 * vv  # (41) [N·m]
    g2, bq2 = p.g2, p.bq2
    for i in range(n):
        ae = abs(q[i] - qd[i])
        ae_p1 = power(ae, p1)
        sg = sign(S[i])
        aS = abs(S[i])
        x = -g1sq * (q1 + p1 * ae_p1) * power(ae, q1 - 1.0) * math.exp(ae_p1) * sg  # (39), term by term
        x = x - k * sg
        u[i] = x - g2 * math.exp(alpha2 * power(aS, p2)) * (power(aS, bq2) * sg)
    return _OK


PSMC.kernel = _law
