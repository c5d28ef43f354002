"""Computed-torque control (textbook reference, not in the paper).

With e = q − q_d, ė = q̇ − q̇_d (the paper's eq. (5)) and the nominal model M̂, Ĉ, ĝ::

    u = M̂(q) (q̈_d − Kd ė − Kp e) + Ĉ(q, q̇) q̇ + ĝ(q)

which is one RNEA call, ``rnea(q, q̇, a_cmd)``. On the exact model the error obeys
ë + Kd ė + Kp e = 0; the defaults Kp = 100 /s², Kd = 20 /s are critically damped (ω = 10 rad/s).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from .base import Controller, ControllerContext, Params, Reference, joint_vector

__all__ = ["ComputedTorque", "ComputedTorqueParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class ComputedTorqueParams(Params):
    """Gains of the computed-torque law.

    Attributes:
        kp: position gain Kp, > 0, scalar or per joint [1/s²].
        kd: velocity gain Kd, > 0, scalar or per joint [1/s].
    """

    kp: float | list[float] | tuple[float, ...] = 100.0
    kd: float | list[float] | tuple[float, ...] = 20.0

    def validate(self, n: int) -> None:
        """``kp`` and ``kd`` must be > 0 (scalar or n values)."""
        joint_vector(self.kp, n, "ctc: kp")
        joint_vector(self.kd, n, "ctc: kd")


class ComputedTorque(Controller):
    """Computed-torque (inverse-dynamics) tracking on the nominal model.

    Args:
        context: holds the nominal model used for M̂, Ĉ, ĝ.
        params: :class:`ComputedTorqueParams`.
    """

    name = "ctc"
    Params = ComputedTorqueParams

    def __init__(self, context: ControllerContext, params: ComputedTorqueParams) -> None:
        super().__init__(context, params)
        self.model = context.nominal
        self.data = self.model.createData()
        self.kp = joint_vector(params.kp, self.n, "ctc: kp")  # (n,) [1/s²]
        self.kd = joint_vector(params.kd, self.n, "ctc: kd")  # (n,) [1/s]

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """u = M̂ (q̈_d − Kd ė − Kp e) + Ĉ q̇ + ĝ, (n,) [N·m]."""
        a_cmd = ref.a - self.kd * (v - ref.v) - self.kp * (q - ref.q)  # (n,) [rad/s²]
        return pin.rnea(self.model, self.data, q, v, a_cmd)
