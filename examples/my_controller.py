"""A plug-in controller: sliding-mode tracking with a boundary layer, on the nominal model.

Not part of the package registry: a config names it by file and class, e.g.
``controller = "../examples/my_controller.py:BoundaryLayerSMC"`` (see
``configs/my_controller.toml``). The interface is the one every built-in controller follows
(:class:`rptc_pin.controllers.Controller`): a ``name``, a frozen keyword-only ``Params``
dataclass whose ``validate(n)`` raises :class:`rptc_pin.ConfigError`, and
``compute_torque(t, q, v, ref) -> tau``.

With e = q − q_d, ė = q̇ − q̇_d and the nominal model M̂, Ĉ, ĝ (Slotine & Li, ch. 7)::

    s = ė + Λ e                                   sliding variable [rad/s]
    u = M̂(q)(q̈_d − Λ ė) + Ĉ(q, q̇) q̇ + ĝ(q) − K sat(s / φ)

sat clips each component to [−1, 1]: inside the layer |s_i| < φ the switching term is the linear
−(K/φ) s, which keeps a sampled loop from chattering; outside it is −K sign(s).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from rptc_pin.controllers import Controller, ControllerContext, Params, Reference, joint_vector, number, require


@dataclasses.dataclass(frozen=True, kw_only=True)
class BoundaryLayerSMCParams(Params):
    """Gains of the boundary-layer sliding-mode law.

    Attributes:
        lam: Λ, slope of the sliding surface, > 0, scalar or per joint [1/s].
        k: K, switching gain, > 0, scalar or per joint [N·m].
        phi: φ, boundary-layer width, > 0 [rad/s].
    """

    lam: float | tuple[float, ...] = 10.0
    k: float | tuple[float, ...] = 150.0
    phi: float = 0.1

    def validate(self, n: int) -> None:
        joint_vector(self.lam, n, "smc_bl: lam")
        joint_vector(self.k, n, "smc_bl: k")
        require(number("smc_bl", "phi", self.phi) > 0, f"smc_bl: phi must be > 0, got {self.phi}")


class BoundaryLayerSMC(Controller):
    """Sliding-mode tracking with a boundary layer on the nominal model (module docstring)."""

    name = "smc_bl"
    Params = BoundaryLayerSMCParams

    def __init__(self, context: ControllerContext, params: BoundaryLayerSMCParams) -> None:
        super().__init__(context, params)  # validates params for the DOF n
        self.model = context.nominal
        self.data = self.model.createData()
        self.lam = joint_vector(params.lam, self.n, "smc_bl: lam")  # (n,) [1/s]
        self.k = joint_vector(params.k, self.n, "smc_bl: k")  # (n,) [N·m]
        self.phi = float(params.phi)  # [rad/s]

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        e, de = q - ref.q, v - ref.v  # (n,) [rad], [rad/s]
        s = de + self.lam * e  # (n,) [rad/s]
        # one RNEA: M̂(q) a + Ĉ(q, q̇) q̇ + ĝ(q) with a = q̈_d − Λ ė, (n,) [N·m]
        u = pin.rnea(self.model, self.data, q, v, ref.a - self.lam * de)
        return u - self.k * np.clip(s / self.phi, -1.0, 1.0)
