"""FTSMC: the nonsingular fast terminal sliding mode control compared against, eqs. (53)–(57).

With e = q − q_d, ė = q̇ − q̇_d (5) and the nominal model M0, C0, g0::

    S   = e + Sig^Γ1(e) + Sig^Γ2(ė)                                             (53)
    u   = −M0(q) [ M2 S + (ζ + M1) b(S) + F2
                   + Γ2⁻¹ (I + Γ1 diag{|e|^(Γ1−1)}) Sig^(2−Γ2)(ė) ]              (54)
    ζ   = ‖M0⁻¹(q)‖ (c0 + c1 ‖q‖ + c2 ‖q̇‖²)                                     (55)
    F2  = −M0⁻¹(q) (C0(q, q̇) q̇ + g0(q)) − q̈_d                                   (56)
    b(S) = S/‖S‖ if S ≠ 0, else 0                                                (57)

Γ1, Γ2 are diagonal (scalars or per joint here) and act elementwise.

Why diag{|e|^(Γ1−1)} and not the printed diag{|ė|^(Γ1−I)}: on the nominal model
ë = M0⁻¹u + F2, so

    Ṡ = (I + Γ1 |e|^(Γ1−1)) ė + Γ2 |ė|^(Γ2−1) (M0⁻¹u + F2).

Putting (54) in, Γ2 |ė|^(Γ2−1) · Γ2⁻¹ (I + Γ1 |e|^(Γ1−1)) |ė|^(2−Γ2) sign(ė)
= (I + Γ1 |e|^(Γ1−1)) ė cancels the first term exactly, leaving
Ṡ = −Γ2 |ė|^(Γ2−1) (M2 S + (ζ + M1) b(S)) (+ the model error). That cancellation needs |e|,
the derivative of Sig^Γ1(e); with |ė| it does not happen.

Other readings (see ``docs/paper-notes.md``): c̄0, c̄1, c̄2 of (55) are the b̄0 = 12, b̄1 = 2.2,
b̄2 = 2.8 of the text; M0(q) is the full nominal M(q) (CRBA, joint armature included), not
the constant 6.9·I of the RPTC; ‖M0⁻¹‖ is the spectral norm, 1/λmin(M0); b(S) is the hard unit
vector, as printed.

Expanding (54) with (56), u = M0 a + C0 q̇ + g0 with
a = q̈_d − M2 S − (ζ + M1) b(S) − Γ2⁻¹ (1 + Γ1 |e|^(Γ1−1)) Sig^(2−Γ2)(ė), which is one RNEA
call; M0 itself (CRBA) is only needed for ζ. With Γ1 > 1 and 1 < Γ2 < 2 every exponent is > 0.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin

from .base import Controller, ControllerContext, Params, Reference, joint_vector, require
from .base import number as _number

__all__ = ["FTSMC", "FTSMCParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class FTSMCParams(Params):
    """Parameters of the FTSMC (53)–(57); defaults are the paper's (text under (58)).

    Attributes:
        Gamma1: exponent and weight Γ1 of Sig^Γ1(e), > 1, scalar or per joint [-].
        Gamma2: exponent and weight Γ2 of Sig^Γ2(ė), 1 < Γ2 < 2, scalar or per joint [-].
        M1: extra switching gain of (54), > 0 [rad/s²].
        M2: linear gain of (54), > 0 [1/s² per unit of S].
        c0, c1, c2: coefficients of the uncertainty bound in (55), > 0
            [N·m, N·m/rad, N·m·s²/rad²] (the text's b̄0, b̄1, b̄2).
    """

    Gamma1: float | list[float] | tuple[float, ...] = 2.0
    Gamma2: float | list[float] | tuple[float, ...] = 5.0 / 3.0
    M1: float = 2.0
    M2: float = 2.0
    c0: float = 12.0
    c1: float = 2.2
    c2: float = 2.8

    def validate(self, n: int) -> None:
        """Γ1 > 1 (no 0^negative in |e|^(Γ1−1)), 1 < Γ2 < 2 (Sig^(2−Γ2), |ė|^(Γ2−1)), rest > 0."""
        w = "ftsmc"
        g1 = joint_vector(self.Gamma1, n, f"{w}: Gamma1")
        require(bool(np.all(g1 > 1.0)), f"{w}: Gamma1 must be > 1, got {g1.tolist()}")
        g2 = joint_vector(self.Gamma2, n, f"{w}: Gamma2")
        require(
            bool(np.all((g2 > 1.0) & (g2 < 2.0))),
            f"{w}: Gamma2 must be in (1, 2), got {g2.tolist()}",
        )
        for key in ("M1", "M2", "c0", "c1", "c2"):
            x = _number(w, key, getattr(self, key))
            require(x > 0.0, f"{w}: {key} must be > 0, got {x:g}")


class FTSMC(Controller):
    """Nonsingular fast terminal sliding mode control (53)–(57) on the nominal model.

    Args:
        context: holds the nominal model used for M0, C0, g0.
        params: :class:`FTSMCParams`.
    """

    name = "ftsmc"
    Params = FTSMCParams

    def __init__(self, context: ControllerContext, params: FTSMCParams) -> None:
        super().__init__(context, params)
        self.model = context.nominal
        self.data = self.model.createData()
        self.Gamma1 = joint_vector(params.Gamma1, self.n, "ftsmc: Gamma1")  # (n,) [-]
        self.Gamma2 = joint_vector(params.Gamma2, self.n, "ftsmc: Gamma2")  # (n,) [-]
        self._g1m1 = self.Gamma1 - 1.0  # Γ1 − 1 > 0
        self._2mg2 = 2.0 - self.Gamma2  # 2 − Γ2 > 0
        self._inv_g2 = 1.0 / self.Gamma2  # Γ2⁻¹
        self._S = np.zeros(self.n)

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """Torque u_ft of (54), (n,) [N·m]."""
        p = self.params
        e = q - ref.q  # (n,) [rad], eq. (5)
        de = v - ref.v  # (n,) [rad/s]
        ae, ade = np.abs(e), np.abs(de)
        sign_de = np.sign(de)
        # (53): S = e + Sig^Γ1(e) + Sig^Γ2(ė), (n,)
        S = e + ae**self.Gamma1 * np.sign(e) + ade**self.Gamma2 * sign_de
        nS = math.sqrt(float(S @ S))
        # (55): ‖M0⁻¹‖₂ = 1/λmin(M0) for the symmetric positive-definite M0 (CRBA, upper part)
        M0 = pin.crba(self.model, self.data, q)  # (n, n) [kg·m²]
        lam_min = np.linalg.eigvalsh(M0, UPLO="U")[0]
        zeta = (p.c0 + p.c1 * math.sqrt(float(q @ q)) + p.c2 * float(v @ v)) / lam_min
        # (54) + (56) as a commanded acceleration, (n,) [rad/s²]
        a = ref.a - p.M2 * S
        if nS > 0.0:
            a -= ((zeta + p.M1) / nS) * S  # (ζ + M1) b(S), (57)
        a -= self._inv_g2 * (1.0 + self.Gamma1 * ae**self._g1m1) * (ade**self._2mg2 * sign_de)
        self._S = S
        # u = M0 a + C0 q̇ + g0, (n,) [N·m]
        return pin.rnea(self.model, self.data, q, v, a)

    def internals(self) -> dict[str, np.ndarray]:
        """The sliding variable S of (53) at the last call, (n,)."""
        return {"S": self._S.copy()}

    def reset(self) -> None:
        """Forget the last S."""
        self._S = np.zeros(self.n)
