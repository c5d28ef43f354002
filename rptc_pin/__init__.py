"""rptc-pin: robust predefined-time tracking control on any URDF arm, with Pinocchio dynamics.

Data flow: URDF → :class:`Robot` → :class:`ModelPair` → :class:`InertiaBounds` → controller →
:func:`simulate` (true plant) → :class:`SimLog` → metrics, plots, playback
(:mod:`rptc_pin.playback`, imported on demand because it pulls in meshcat).
"""

from .batch import run_batch, simulate_batch
from .bounds import InertiaBounds, compute_bounds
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

__version__ = "0.1.0"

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
