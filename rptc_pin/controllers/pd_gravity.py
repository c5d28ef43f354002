"""PD control with gravity compensation (textbook reference, not in the paper).

With e = q − q_d, ė = q̇ − q̇_d (the paper's eq. (5)) and the nominal gravity ĝ::

    u = −Kp e − Kd ė + ĝ(q)

For a constant q_d and an exact ĝ this is globally asymptotically stable for any Kp, Kd > 0;
with a wrong ĝ it leaves a steady-state error of about Kp⁻¹ (g − ĝ), and while q_d moves it
lags behind, since it has no feedforward.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from .base import Controller, ControllerContext, Params, Reference, joint_vector

__all__ = ["PDGravity", "PDGravityParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class PDGravityParams(Params):
    """Gains of PD + gravity.

    Attributes:
        kp: stiffness Kp, > 0, scalar or per joint [N·m/rad].
        kd: damping Kd, > 0, scalar or per joint [N·m·s/rad].
    """

    kp: float | list[float] | tuple[float, ...] = 200.0
    kd: float | list[float] | tuple[float, ...] = 20.0

    def validate(self, n: int) -> None:
        """``kp`` and ``kd`` must be > 0 (scalar or n values)."""
        joint_vector(self.kp, n, "pd_gravity: kp")
        joint_vector(self.kd, n, "pd_gravity: kd")


class PDGravity(Controller):
    """PD feedback plus the nominal gravity torque.

    Args:
        context: holds the nominal model used for ĝ.
        params: :class:`PDGravityParams`.
    """

    name = "pd_gravity"
    Params = PDGravityParams

    def __init__(self, context: ControllerContext, params: PDGravityParams) -> None:
        super().__init__(context, params)
        self.model = context.nominal
        self.data = self.model.createData()
        self.kp = joint_vector(params.kp, self.n, "pd_gravity: kp")  # (n,) [N·m/rad]
        self.kd = joint_vector(params.kd, self.n, "pd_gravity: kd")  # (n,) [N·m·s/rad]

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """u = −Kp e − Kd ė + ĝ(q), (n,) [N·m]."""
        g = pin.computeGeneralizedGravity(self.model, self.data, q)  # (n,) [N·m]
        return g - self.kp * (q - ref.q) - self.kd * (v - ref.v)
