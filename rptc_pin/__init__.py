"""rptc-pin: robust predefined-time tracking control on any URDF arm, with Pinocchio dynamics.

Data flow: URDF → :class:`Robot` → :class:`ModelPair` → :class:`InertiaBounds` → controller →
:func:`simulate` (true plant) → :class:`SimLog` → metrics, plots, playback
(:mod:`rptc_pin.playback`, imported on demand because it pulls in meshcat).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types
from typing import TYPE_CHECKING

__version__ = "0.1.0"

# name -> submodule: imported when first used (PEP 562), so that ``import rptc_pin.cli`` (the
# console script) is light and a Ctrl-C while the heavy modules load (numba, Pinocchio) reaches
# the CLI's handler instead of printing a traceback
_EXPORTS = {
    "run_batch": "batch",
    "simulate_batch": "batch",
    "InertiaBounds": "bounds",
    "compute_bounds": "bounds",
    "check_assumption": "bounds",
    "Config": "config",
    "config_from_dict": "config",
    "load_config": "config",
    "CONTROLLERS": "controllers",
    "Controller": "controllers",
    "ControllerContext": "controllers",
    "Reference": "controllers",
    "make_controller": "controllers",
    "BoundsError": "errors",
    "ConfigError": "errors",
    "DivergenceError": "errors",
    "ResultError": "errors",
    "RobotLoadError": "errors",
    "RptcError": "errors",
    "SimulationError": "errors",
    "SimLog": "log",
    "compute_metrics": "metrics",
    "ModelPair": "model_pair",
    "make_model_pair": "model_pair",
    "scale_model": "model_pair",
    "Robot": "robot",
    "bundled_robot_names": "robot",
    "load_robot": "robot",
    "run_config": "runner",
    "run_one": "runner",
    "simulate": "simulate",
}

__all__ = [
    "CONTROLLERS",
    "BoundsError",
    "Config",
    "ConfigError",
    "Controller",
    "ControllerContext",
    "DivergenceError",
    "InertiaBounds",
    "ModelPair",
    "Reference",
    "ResultError",
    "Robot",
    "RobotLoadError",
    "RptcError",
    "SimLog",
    "SimulationError",
    "__version__",
    "bundled_robot_names",
    "check_assumption",
    "compute_bounds",
    "compute_metrics",
    "config_from_dict",
    "load_config",
    "load_robot",
    "make_controller",
    "make_model_pair",
    "run_batch",
    "run_config",
    "run_one",
    "scale_model",
    "simulate",
    "simulate_batch",
]


class _Package(types.ModuleType):
    """This package's module type. An exported name that is also a submodule's (``simulate``)
    stays the export: importing the submodule rptc_pin.simulate would otherwise rebind
    ``rptc_pin.simulate`` to the module (the eager ``from .simulate import simulate`` used to
    win by running after it)."""

    def __setattr__(self, name: str, value) -> None:
        if name in _EXPORTS and isinstance(value, types.ModuleType):
            return  # the export is found by __getattr__ below
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:  # a submodule, as ``rptc_pin.metrics`` after ``import rptc_pin``
        if name.startswith("__") or importlib.util.find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module 'rptc_pin' has no attribute {name!r}")
        return importlib.import_module(f".{name}", __name__)
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


if TYPE_CHECKING:  # what the names are, for type checkers and IDEs
    from .batch import run_batch, simulate_batch
    from .bounds import InertiaBounds, check_assumption, compute_bounds
    from .config import Config, config_from_dict, load_config
    from .controllers import CONTROLLERS, Controller, ControllerContext, Reference, make_controller
    from .errors import (
        BoundsError,
        ConfigError,
        DivergenceError,
        ResultError,
        RobotLoadError,
        RptcError,
        SimulationError,
    )
    from .log import SimLog
    from .metrics import compute_metrics
    from .model_pair import ModelPair, make_model_pair, scale_model
    from .robot import Robot, bundled_robot_names, load_robot
    from .runner import run_config, run_one
    from .simulate import simulate
