"""A compiled plug-in controller: the boundary-layer sliding-mode law of
``examples/my_controller.py``, written as one numba row kernel on
:class:`rptc_pin.controllers.KernelLaw` (the contract: ``docs/kernel-laws.md``).

A config names it like any plug-in, ``controller = "../examples/my_compiled_controller.py:CompiledSMC"``
(``configs/my_compiled_controller.toml``). The base turns the kernel into ``compute_torque``
and into the simulator's fast path for one state or a whole sweep batch.

With e = q − q_d, ė = q̇ − q̇_d and the nominal model M̂, Ĉ, ĝ (Slotine & Li, ch. 7)::

    s = ė + Λ e                                   sliding variable [rad/s]
    u = M̂(q)(q̈_d − Λ ė) + Ĉ(q, q̇) q̇ + ĝ(q) − K sat(s / φ)

The kernel writes a = q̈_d − Λ ė and the switching torque −K sat(s/φ); the base computes
rnea(q, q̇, a) = M̂a + Ĉq̇ + ĝ of the nominal model and adds the two (``torque_by_rnea``,
``adds_torque``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from rptc_pin.controllers import ControllerContext, KernelLaw, Params, record
from rptc_pin.controllers.base import joint_vector, number, require


@dataclasses.dataclass(frozen=True, kw_only=True)
class CompiledSMCParams(Params):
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
        joint_vector(self.lam, n, "smc_bl_compiled: lam")
        joint_vector(self.k, n, "smc_bl_compiled: k")
        require(number("smc_bl_compiled", "phi", self.phi) > 0, f"smc_bl_compiled: phi must be > 0, got {self.phi}")


@njit(cache=True)
def _kernel(t, q, v, ref, nominal, p, s, out, log) -> float:
    """out[0] = q̈_d − Λ ė [rad/s²], out[1] = −K sat(s/φ) [N·m]; logs s [rad/s]."""
    for i in range(q.shape[0]):
        de = v[i] - ref[1, i]  # [rad/s]
        si = de + p.lam[i] * (q[i] - ref[0, i])  # [rad/s]
        x = si / p.phi
        out[0, i] = ref[2, i] - p.lam[i] * de
        out[1, i] = -p.k[i] * min(max(x, -1.0), 1.0)
        log[i] = si
    return 0.0


class CompiledSMC(KernelLaw):
    """Sliding-mode tracking with a boundary layer on the nominal model (module docstring)."""

    name = "smc_bl_compiled"
    Params = CompiledSMCParams
    kernel = _kernel
    logged = (("s", "n"),)
    torque_by_rnea = True
    adds_torque = True

    def __init__(self, context: ControllerContext, params: CompiledSMCParams) -> None:
        super().__init__(context, params)  # validates params for the DOF n
        self.lam = joint_vector(params.lam, self.n, "smc_bl_compiled: lam")  # (n,) [1/s]
        self.k = joint_vector(params.k, self.n, "smc_bl_compiled: k")  # (n,) [N·m]
        self.phi = float(params.phi)  # [rad/s]

    def kernel_params(self) -> np.ndarray:
        """Λ [1/s] and K [N·m], (n,) each; φ [rad/s]."""
        return record(lam=self.lam, k=self.k, phi=self.phi)
