"""PRSC: the predefined-time robust stabilization control compared against, eqs. (44)–(50).

With e = q − q_d, ė = q̇ − q̇_d (5)::

    q̇_m = q̇_d − α e,   q̈_m = q̈_d − α ė                                         (45)
    S    = q̇ − q̇_m                                                              (44)
    u_r  = u_r1 + u_r2 + Ŷ_r                                                     (46)
    u_r1 = −π/(η Tc) (γ^(1−η/2) ‖S‖^(−η) + γ^(1+η/2) ‖S‖^η) S      if ‖S‖ ≥ δ   (47), (50)
           −π/(η Tc) (γ^(1−η/2) δ^(−η)   + γ^(1+η/2) δ^η)   S      if ‖S‖ < δ
    u_r2 = −k S/‖S‖   if ‖S‖ ≥ δ,    −(k/δ) S   if ‖S‖ < δ                         (48)
    Ŷ_r  = M̂(q) q̈_m + Ĉ(q, q̇) q̇_m + ĝ(q)                                         (49)

Readings (see ``docs/paper-notes.md``): (48) is printed ``−k‖S‖/‖S‖``, which is a scalar; it
means the unit vector −k S/‖S‖ (the only reading that is continuous at ‖S‖ = δ with the inner
branch −(k/δ) S). M̂, Ĉ, ĝ are the nominal model, Ĉ the Christoffel Coriolis matrix that
Pinocchio computes. Both branches of (47) and (48) meet continuously at ‖S‖ = δ, and ‖S‖^(−η)
is only evaluated for ‖S‖ ≥ δ > 0.

Ŷ_r is computed in two Pinocchio passes: ``rnea(q, 0, q̈_m) = M̂ q̈_m + ĝ`` and
``computeCoriolisMatrix(q, q̇) @ q̇_m``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin

from .base import Controller, ControllerContext, Params, Reference, joint_vector, require
from .base import number as _number

__all__ = ["PRSC", "PRSCParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class PRSCParams(Params):
    """Parameters of the PRSC (44)–(50); defaults are the paper's Table 1.

    Attributes:
        alpha: gain of the reference velocity q̇_m of (45), > 0, scalar or per joint [1/s].
        gamma: weight γ of (47)/(50), > 0 [-].
        eta: exponent η of (47)/(50), > 0 [-].
        Tc: predefined time of (47)/(50), > 0 [s].
        k: switching gain of (48), > 0 [N·m].
        delta: boundary-layer width δ of (47)/(48), > 0 [rad/s].
    """

    alpha: float | list[float] | tuple[float, ...] = 5.0
    gamma: float = 0.03
    eta: float = 0.5
    Tc: float = 1.0
    k: float = 150.0
    delta: float = 0.2

    def validate(self, n: int) -> None:
        """Every parameter must be > 0 (text under (50)); ``alpha`` may be per joint."""
        w = "prsc"
        joint_vector(self.alpha, n, f"{w}: alpha")
        for key in ("gamma", "eta", "Tc", "k", "delta"):
            x = _number(w, key, getattr(self, key))
            require(x > 0.0, f"{w}: {key} must be > 0, got {x:g}")


class PRSC(Controller):
    """Predefined-time robust stabilization control (44)–(50) on the nominal model.

    Args:
        context: holds the nominal model used for M̂, Ĉ, ĝ of (49).
        params: :class:`PRSCParams`.
    """

    name = "prsc"
    Params = PRSCParams

    def __init__(self, context: ControllerContext, params: PRSCParams) -> None:
        super().__init__(context, params)
        p = params
        self.model = context.nominal
        self.data = self.model.createData()
        self.alpha = joint_vector(p.alpha, self.n, "prsc: alpha")  # (n,) [1/s]
        c = math.pi / (p.eta * p.Tc)  # [1/s]
        self._c_lo = p.gamma ** (1.0 - p.eta / 2.0)  # γ^(1−η/2)
        self._c_hi = p.gamma ** (1.0 + p.eta / 2.0)  # γ^(1+η/2)
        self._c = c
        # inner-branch gain of (47) + (48), ‖S‖ < δ  [N·m·s/rad]
        self._k_in = c * (self._c_lo * p.delta ** (-p.eta) + self._c_hi * p.delta**p.eta)
        self._k_in += p.k / p.delta
        self._zero = np.zeros(self.n)
        self._zero.setflags(write=False)
        self._S = np.zeros(self.n)

    @property
    def predefined_time(self) -> float:
        """Tc of (47)/(50) [s]: the sliding variable S of (44) reaches 0 within it. On S = 0 the
        error obeys ė = −α e (45) and decays only exponentially, so "e settled by Tc" is a
        stricter test than the law's own promise."""
        return float(self.params.Tc)

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """Torque u_r of (46), (n,) [N·m]."""
        p = self.params
        e = q - ref.q  # (n,) [rad], eq. (5)
        de = v - ref.v  # (n,) [rad/s]
        qd_m = ref.v - self.alpha * e  # (45), (n,) [rad/s]
        qdd_m = ref.a - self.alpha * de  # (n,) [rad/s²]
        S = v - qd_m  # (44), (n,) [rad/s]
        # (49): Ŷ = M̂ q̈_m + ĝ (RNEA at zero velocity) + Ĉ(q, q̇) q̇_m, (n,) [N·m]
        Y = pin.rnea(self.model, self.data, q, self._zero, qdd_m)
        Y += pin.computeCoriolisMatrix(self.model, self.data, q, v) @ qd_m
        nS = math.sqrt(float(S @ S))
        if nS >= p.delta:
            # (50) + (48), outer branches: u_r0 − k S/‖S‖
            gain = self._c * (self._c_lo * nS ** (-p.eta) + self._c_hi * nS**p.eta) + p.k / nS
        else:
            gain = self._k_in  # (47) + (48), inner branches
        self._S = S
        return Y - gain * S

    def internals(self) -> dict[str, np.ndarray]:
        """The sliding variable S of (44) at the last call, (n,) [rad/s]."""
        return {"S": self._S.copy()}

    def reset(self) -> None:
        """Forget the last S."""
        self._S = np.zeros(self.n)
