"""Tracking controllers: one file each, one interface (:class:`~rptc_pin.controllers.base.Controller`).

Adding a built-in controller: write ``rptc_pin/controllers/<name>.py`` with a :class:`Controller`
subclass (``name``, ``Params``, ``compute_torque``) and add one line to :data:`CONTROLLERS`.
A controller outside the package is named by a config as ``"package.module:ClassName"`` or
``"path/to/file.py:ClassName"`` (:mod:`rptc_pin.controllers.plugin`); :func:`controller_class`
resolves both kinds of name.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..errors import ConfigError, RptcError
from .base import Controller, ControllerContext, Params, Reference, joint_vector, number, parse_params, require
from .ctc import ComputedTorque
from .ftsmc import FTSMC
from .kernel import KernelLaw, record
from .pd_gravity import PDGravity
from .plugin import is_plugin_spec, load_plugin
from .prsc import PRSC
from .psmc import PSMC
from .pttc import PTTC
from .rptc import RPTC
from .rptc_acc import RPTCAcc

__all__ = [
    "CONTROLLERS",
    "ConfigError",
    "Controller",
    "ControllerContext",
    "KernelLaw",
    "Params",
    "Reference",
    "controller_class",
    "joint_vector",
    "make_controller",
    "number",
    "record",
    "require",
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


def controller_class(spec: str) -> type[Controller]:
    """The class a run's ``controller`` names: a registry name, or a plug-in spec
    (``module:Class``, ``/abs/file.py:Class``, see :func:`rptc_pin.controllers.plugin.canonical_spec`).

    Raises:
        ConfigError: an unknown name, or a plug-in that cannot be loaded (one line).
    """
    from ..errors import ConfigError

    if not isinstance(spec, str):
        raise ConfigError(f"controller must be a string, got {spec!r}")
    if is_plugin_spec(spec):
        return load_plugin(spec)
    if spec not in CONTROLLERS:
        raise ConfigError(
            f"unknown controller {spec!r} (known: {', '.join(sorted(CONTROLLERS))}; "
            "or a plug-in 'package.module:ClassName' / 'path/to/file.py:ClassName')"
        )
    return CONTROLLERS[spec]


def make_controller(name: str, context: ControllerContext, params: Mapping[str, Any] | None = None) -> Controller:
    """Build the controller ``name`` names (registry name or plug-in spec) from a parameter
    mapping, validated by its ``Params``."""
    cls = controller_class(name)
    p = parse_params(cls.Params, params, name)
    try:
        return cls(context, p)
    except RptcError:
        raise
    except (Exception, SystemExit) as exc:  # a plug-in's own bug (or sys.exit): one line (--debug: traceback)
        raise ConfigError(
            f"controller {name!r}: __init__ raised {type(exc).__name__}: {' '.join(str(exc).split())}"
        ) from exc
