"""PD control with gravity compensation (textbook reference, not in the paper).

With e = q − q_d, ė = q̇ − q̇_d (the paper's eq. (5)) and the nominal gravity ĝ::

    u = −Kp e − Kd ė + ĝ(q) + τ̂_f(q̇)

where τ̂_f is the law's own friction estimate, zero unless ``friction_estimate`` is given.

For a constant q_d and an exact ĝ this is globally asymptotically stable for any Kp, Kd > 0;
with a wrong ĝ it leaves a steady-state error of about Kp⁻¹ (g − ĝ), and while q_d moves it
lags behind, since it has no feedforward.

With ``per_inertia = true`` the gains are given per unit of inertia and scaled per joint by
the joint's smallest effective inertia over sampled postures of the nominal model,
m_i = 1 / max_q (M̂⁻¹(q))_ii: Kp_i = kp·m_i, Kd_i = kd·m_i. One (kp [1/s²], kd [1/s]) pair then
suits every joint of an arm whose inertias span decades: a 1 ms sampled velocity loop needs
about Kd_i·dt·(M⁻¹)_ii < 2, which a shared Kd in N·m·s/rad breaks on light wrists and, near
postures where two joint axes align, a diagonal M̂_ii breaks on the shoulder.

The law is one compiled row kernel (:func:`_kernel`, a :class:`~.kernel.KernelLaw` that asks
for the nominal gravity ĝ(q)); the base adds τ̂_f.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin
from numba import njit

from ..util.budget import MAX_POSTURES, check_count, check_seed
from ._friction import friction_estimate
from .base import ControllerContext, Params, joint_vector, require
from .kernel import KernelLaw, record

__all__ = ["PDGravity", "PDGravityParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class PDGravityParams(Params):
    """Gains of PD + gravity.

    Attributes:
        kp: stiffness Kp, > 0, scalar or per joint [N·m/rad].
        kd: damping Kd, > 0, scalar or per joint [N·m·s/rad].
        per_inertia: kp, kd are per unit inertia [1/s², 1/s], scaled by 1/max_q (M̂⁻¹)_ii.
        samples, seed: postures sampled for max_q (M̂⁻¹)_ii (with ``per_inertia``).
        friction_estimate: the law's own friction belief { viscous, coulomb, velocity_band }
            (:mod:`rptc_pin.controllers._friction`); its τ_f = b̂q̇ + F̂_c tanh(q̇/v_b) is added to u.
            None: no compensation.
    """

    kp: float | list[float] | tuple[float, ...] = 200.0
    kd: float | list[float] | tuple[float, ...] = 20.0
    per_inertia: bool = False
    samples: int = 200
    seed: int = 0
    friction_estimate: Mapping[str, Any] | None = None

    #: search space of ``rptc-pin tune`` [N·m/rad, N·m·s/rad] (per unit inertia with per_inertia)
    tunable: ClassVar[Mapping[str, tuple]] = {"kp": (1.0, 1e4, "log"), "kd": (0.1, 1000.0, "log")}

    def validate(self, n: int) -> None:
        """``kp`` and ``kd`` must be > 0 (scalar or n values)."""
        joint_vector(self.kp, n, "pd_gravity: kp")
        joint_vector(self.kd, n, "pd_gravity: kd")
        require(
            isinstance(self.per_inertia, bool),
            f"pd_gravity: per_inertia must be true or false, got {self.per_inertia!r}",
        )
        check_count(self.samples, "pd_gravity: samples", most=MAX_POSTURES)
        check_seed(self.seed, "pd_gravity: seed")
        friction_estimate(self.friction_estimate, n, "pd_gravity")


@njit(cache=True)
def _kernel(t, q, v, ref, nominal, p, s, out, log) -> float:
    """u = ĝ − Kp e − Kd ė into out (n,) [N·m], ĝ = ``nominal`` (n,)."""
    for i in range(q.shape[0]):
        out[i] = nominal[i] - p.kp[i] * (q[i] - ref[0, i]) - p.kd[i] * (v[i] - ref[1, i])
    return 0.0


class PDGravity(KernelLaw):
    """PD feedback plus the nominal gravity torque.

    Args:
        context: holds the nominal model used for ĝ.
        params: :class:`PDGravityParams`.
    """

    name = "pd_gravity"
    Params = PDGravityParams
    kernel = _kernel
    nominal = "gravity"

    def __init__(self, context: ControllerContext, params: PDGravityParams) -> None:
        super().__init__(context, params)
        self.kp = joint_vector(params.kp, self.n, "pd_gravity: kp")  # (n,) [N·m/rad]
        self.kd = joint_vector(params.kd, self.n, "pd_gravity: kd")  # (n,) [N·m·s/rad]
        if params.per_inertia:
            m = _effective_inertia(self.model, params.samples, params.seed)  # (n,) [kg·m²]
            self.kp, self.kd = self.kp * m, self.kd * m
        self.friction = friction_estimate(params.friction_estimate, self.n, "pd_gravity")  # None: none

    def kernel_params(self) -> np.ndarray:
        """Kp [N·m/rad], Kd [N·m·s/rad], (n,) each."""
        return record(kp=self.kp, kd=self.kd)


def _effective_inertia(model: pin.Model, samples: int, seed: int) -> np.ndarray:
    """1 / max over ``samples`` seeded postures (and the neutral one) of (M̂⁻¹(q))_ii, (n,) [kg·m²]."""
    from ..design.mismatch import joint_box

    lo, hi = joint_box(model)
    rng = np.random.default_rng(seed)
    qs = np.vstack([np.clip(np.zeros(model.nq), lo, hi), rng.uniform(lo, hi, (samples, len(lo)))])
    data = model.createData()
    worst = np.zeros(model.nv)  # max_q (M̂⁻¹)_ii [1/(kg·m²)]
    for q in qs:
        pin.computeMinverse(model, data, q)
        worst = np.maximum(worst, np.diag(data.Minv))  # the diagonal is filled
    return 1.0 / worst
