"""rptc-pin: robust predefined-time tracking control on any URDF arm, with Pinocchio dynamics.

Data flow: URDF → :class:`Robot` → :class:`ModelPair` → :class:`InertiaBounds` → controller →
:func:`simulate` (true plant) → :class:`SimLog` → metrics, plots, playback
(:mod:`rptc_pin.playback`, imported on demand because it pulls in meshcat).
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING

__version__ = "0.1.0"

# name -> submodule: imported when first used (PEP 562), so that ``import rptc_pin.cli`` (the
# console script) is light and a Ctrl-C while the heavy modules load (numba, Pinocchio) reaches
# the CLI's handler instead of printing a traceback.
_EXPORTS = {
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
    "CompiledLaw": "controllers.base",
    "SampledReference": "controllers.base",
    "StateViews": "controllers.base",
    "BandLimitedNoise": "disturbances",
    "Disturbance": "disturbances",
    "NoDisturbance": "disturbances",
    "PaperDisturbance": "disturbances",
    "Sinusoids": "disturbances",
    "make_disturbance": "disturbances",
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
    "export_html": "playback",
    "Robot": "robot",
    "bundled_robot_names": "robot",
    "load_robot": "robot",
    "run_batch": "runner",
    "run_config": "runner",
    "run_one": "runner",
    "simulate": "_simulate",
    "PaperExp": "trajectories",
    "PaperSine": "trajectories",
    "PointToPoint": "trajectories",
    "Sinusoid": "trajectories",
    "Trajectory": "trajectories",
    "make_trajectory": "trajectories",
    "sweep": "_sweep.sweep",
}

__all__ = [
    "BoundsError",
    "CONTROLLERS",
    "CompiledLaw",
    "Config",
    "ConfigError",
    "Controller",
    "ControllerContext",
    "BandLimitedNoise",
    "Disturbance",
    "NoDisturbance",
    "PaperDisturbance",
    "PaperExp",
    "PaperSine",
    "PointToPoint",
    "Sinusoid",
    "Sinusoids",
    "DivergenceError",
    "InertiaBounds",
    "ModelPair",
    "Reference",
    "ResultError",
    "Robot",
    "RobotLoadError",
    "RptcError",
    "SampledReference",
    "SimLog",
    "SimulationError",
    "StateViews",
    "Trajectory",
    "__version__",
    "bundled_robot_names",
    "check_assumption",
    "compute_bounds",
    "compute_metrics",
    "config_from_dict",
    "export_html",
    "load_config",
    "load_robot",
    "make_controller",
    "make_disturbance",
    "make_model_pair",
    "make_trajectory",
    "run_batch",
    "run_config",
    "run_one",
    "scale_model",
    "simulate",
    "sweep",
]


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
    from ._simulate import simulate
    from ._sweep.sweep import sweep
    from .bounds import InertiaBounds, check_assumption, compute_bounds
    from .config import Config, config_from_dict, load_config
    from .controllers import CONTROLLERS, Controller, ControllerContext, Reference, make_controller
    from .controllers.base import CompiledLaw, SampledReference, StateViews
    from .disturbances import (
        BandLimitedNoise,
        Disturbance,
        NoDisturbance,
        PaperDisturbance,
        Sinusoids,
        make_disturbance,
    )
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
    from .playback import export_html
    from .robot import Robot, bundled_robot_names, load_robot
    from .runner import run_batch, run_config, run_one
    from .trajectories import PaperExp, PaperSine, PointToPoint, Sinusoid, Trajectory, make_trajectory
