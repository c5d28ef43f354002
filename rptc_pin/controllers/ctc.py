"""Computed-torque control (textbook reference, not in the paper).

With e = q − q_d, ė = q̇ − q̇_d (the paper's eq. (5)) and the nominal model M̂, Ĉ, ĝ::

    u = M̂(q) (q̈_d − Kd ė − Kp e − Ki ∫e dt) + Ĉ(q, q̇) q̇ + ĝ(q) + τ̂_f(q̇)

which is one RNEA call, ``rnea(q, q̇, a_cmd)``, plus the law's own friction estimate τ̂_f
(zero unless ``friction_estimate`` is given). On the exact model the error obeys
ë + Kd ė + Kp e + Ki ∫e = 0; the defaults Kp = 100 /s², Kd = 20 /s, Ki = 0 are the textbook law,
critically damped (ω = 10 rad/s). The integral action (Ki > 0) removes the steady error a wrong
nominal gravity leaves; Kd = 3ω, Kp = 3ω², Ki = ω³ puts the three poles at −ω. ∫e is the left
Riemann sum over the samples (the controller runs once per sample, zero-order hold).

The law is one compiled row kernel (:func:`_kernel`, a :class:`~.kernel.KernelLaw`): a_cmd and
∫e; the base computes ``rnea(q, q̇, a_cmd)`` after it and adds τ̂_f.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ._friction import friction_estimate
from .base import ControllerContext, Params, joint_vector, require
from .kernel import KernelLaw, record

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

    #: search space of ``rptc-pin tune`` [1/s², 1/s]
    tunable: ClassVar[Mapping[str, tuple]] = {"kp": (1.0, 1e4, "log"), "kd": (1.0, 300.0, "log")}

    def validate(self, n: int) -> None:
        """``kp`` and ``kd`` must be > 0, ``ki`` ≥ 0 (scalar or n values)."""
        joint_vector(self.kp, n, "ctc: kp")
        joint_vector(self.kd, n, "ctc: kd")
        ki = joint_vector(self.ki, n, "ctc: ki", positive=False)
        require(bool(np.all(ki >= 0)), f"ctc: ki must be ≥ 0, got {ki.tolist()}")
        friction_estimate(self.friction_estimate, n, "ctc")


@njit(cache=True)
def _kernel(t, q, v, ref, nominal, p, s, out, log) -> float:
    """a_cmd = q̈_d − Kd ė − Kp e − Ki ∫e into out (n,) [rad/s²]; ∫e (left Riemann sum) advanced
    first when t > the last sample's time."""
    n = q.shape[0]
    t_last = s.t_last
    step = t > t_last  # False for the first sample (t_last NaN)
    for i in range(n):
        e = q[i] - ref[0, i]  # [rad], eq. (5)
        if step:
            s.integral[i] = s.integral[i] + (t - t_last) * s.e_last[i]
        s.e_last[i] = e
        out[i] = ref[2, i] - p.kd[i] * (v[i] - ref[1, i]) - p.kp[i] * e - p.ki[i] * s.integral[i]
    s.t_last = t
    return 0.0


class ComputedTorque(KernelLaw):
    """Computed-torque (inverse-dynamics) tracking on the nominal model.

    Args:
        context: holds the nominal model used for M̂, Ĉ, ĝ.
        params: :class:`ComputedTorqueParams`.
    """

    name = "ctc"
    Params = ComputedTorqueParams
    kernel = _kernel
    torque_by_rnea = True  # u = rnea(q, q̇, a_cmd) = M̂ a_cmd + Ĉ q̇ + ĝ

    def __init__(self, context: ControllerContext, params: ComputedTorqueParams) -> None:
        super().__init__(context, params)
        self.kp = joint_vector(params.kp, self.n, "ctc: kp")  # (n,) [1/s²]
        self.kd = joint_vector(params.kd, self.n, "ctc: kd")  # (n,) [1/s]
        self.ki = joint_vector(params.ki, self.n, "ctc: ki", positive=False)  # (n,) [1/s³]
        self.friction = friction_estimate(params.friction_estimate, self.n, "ctc")  # None: none
        self.reset()

    def kernel_params(self) -> np.ndarray:
        """Kp [1/s²], Kd [1/s], Ki [1/s³], (n,) each."""
        return record(kp=self.kp, kd=self.kd, ki=self.ki)

    def initial_state(self) -> np.ndarray:
        """∫e dt (n,) [rad·s], e of the last sample (n,) [rad], its time [s] (NaN: none yet)."""
        n = self.n
        return record(integral=np.zeros(n), e_last=np.zeros(n), t_last=math.nan)
