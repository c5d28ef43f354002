"""Computed-torque control (textbook reference, not in the paper).

With e = q − q_d, ė = q̇ − q̇_d (the paper's eq. (5)) and the nominal model M̂, Ĉ, ĝ::

    u = M̂(q) (q̈_d − Kd ė − Kp e − Ki ∫e dt) + Ĉ(q, q̇) q̇ + ĝ(q) + τ̂_f(q̇)

which is one RNEA call, ``rnea(q, q̇, a_cmd)``, plus the law's own friction estimate τ̂_f
(zero unless ``friction_estimate`` is given). On the exact model the error obeys
ë + Kd ė + Kp e + Ki ∫e = 0; the defaults Kp = 100 /s², Kd = 20 /s, Ki = 0 are the textbook law,
critically damped (ω = 10 rad/s). The integral action (Ki > 0) removes the steady error a wrong
nominal gravity leaves; Kd = 3ω, Kp = 3ω², Ki = ω³ puts the three poles at −ω. ∫e is the left
Riemann sum over the samples (the controller runs once per sample, zero-order hold).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from ._friction import friction_estimate
from .base import Controller, ControllerContext, Params, Reference, joint_vector, require

__all__ = ["ComputedTorque", "ComputedTorqueParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class ComputedTorqueParams(Params):
    """Gains of the computed-torque law.

    Attributes:
        kp: position gain Kp, > 0, scalar or per joint [1/s²].
        kd: velocity gain Kd, > 0, scalar or per joint [1/s].
        ki: integral gain Ki, ≥ 0, scalar or per joint [1/s³]; 0: no integral action.
        friction_estimate: the law's own friction belief { viscous, coulomb, velocity_band }
            (:mod:`rptc_pin.controllers._friction`); its τ_f = b̂q̇ + F̂_c tanh(q̇/v_b) is added to u.
            None: no compensation.
    """

    kp: float | list[float] | tuple[float, ...] = 100.0
    kd: float | list[float] | tuple[float, ...] = 20.0
    ki: float | list[float] | tuple[float, ...] = 0.0
    friction_estimate: Mapping[str, Any] | None = None

    def validate(self, n: int) -> None:
        """``kp`` and ``kd`` must be > 0, ``ki`` ≥ 0 (scalar or n values)."""
        joint_vector(self.kp, n, "ctc: kp")
        joint_vector(self.kd, n, "ctc: kd")
        ki = joint_vector(self.ki, n, "ctc: ki", positive=False)
        require(bool(np.all(ki >= 0)), f"ctc: ki must be ≥ 0, got {ki.tolist()}")
        friction_estimate(self.friction_estimate, n, "ctc")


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
        self.ki = joint_vector(params.ki, self.n, "ctc: ki", positive=False)  # (n,) [1/s³]
        self.friction = friction_estimate(params.friction_estimate, self.n, "ctc")  # None: none
        self.reset()

    def reset(self) -> None:
        """Forget the integral of the error and the last sample time."""
        self._z = np.zeros(self.n)  # ∫e dt up to the last sample, (n,) [rad·s]
        self._t_last: float | None = None
        self._e_last = np.zeros(self.n)

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """u = M̂ (q̈_d − Kd ė − Kp e − Ki ∫e) + Ĉ q̇ + ĝ (+ τ̂_f(q̇)), (n,) [N·m]."""
        e = q - ref.q  # (n,) [rad], eq. (5)
        if self._t_last is not None and t > self._t_last:
            self._z = self._z + (t - self._t_last) * self._e_last  # left Riemann sum [rad·s]
        self._t_last, self._e_last = t, e
        a_cmd = ref.a - self.kd * (v - ref.v) - self.kp * e - self.ki * self._z  # (n,) [rad/s²]
        u = pin.rnea(self.model, self.data, q, v, a_cmd)
        return u if self.friction is None else u + self.friction.torque(v)
