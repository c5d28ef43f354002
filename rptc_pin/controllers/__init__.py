"""Tracking controllers: one file each, one interface (:class:`~rptc_pin.controllers.base.Controller`).

Adding a controller: write ``rptc_pin/controllers/<name>.py`` with a :class:`Controller`
subclass (``name``, ``Params``, ``compute_torque``) and add one line to :data:`CONTROLLERS`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .base import Controller, ControllerContext, Params, Reference, parse_params
from .ctc import ComputedTorque
from .ftsmc import FTSMC
from .pd_gravity import PDGravity
from .prsc import PRSC
from .psmc import PSMC
from .pttc import PTTC
from .rptc import RPTC
from .rptc_acc import RPTCAcc

__all__ = [
    "CONTROLLERS",
    "Controller",
    "ControllerContext",
    "Params",
    "Reference",
    "make_controller",
]

#: Registry: config name → controller class.
CONTROLLERS: dict[str, type[Controller]] = {
    RPTC.name: RPTC,
    RPTCAcc.name: RPTCAcc,
    PSMC.name: PSMC,
    PRSC.name: PRSC,
    PTTC.name: PTTC,
    FTSMC.name: FTSMC,
    ComputedTorque.name: ComputedTorque,
    PDGravity.name: PDGravity,
}


def make_controller(name: str, context: ControllerContext, params: Mapping[str, Any] | None = None) -> Controller:
    """Build the controller registered as ``name`` from a parameter mapping (validated)."""
    from ..errors import ConfigError

    if name not in CONTROLLERS:
        raise ConfigError(f"unknown controller {name!r} (known: {', '.join(sorted(CONTROLLERS))})")
    cls = CONTROLLERS[name]
    return cls(context, parse_params(cls.Params, params, name))
