"""rptc-pin: robust predefined-time tracking control on any URDF arm, with Pinocchio dynamics.

Data flow: URDF → :class:`Robot` → :class:`ModelPair` → :class:`InertiaBounds` → controller →
simulate (true plant) → log → metrics, plots, playback.
"""

from .bounds import InertiaBounds, compute_bounds
from .errors import (
    BoundsError,
    ConfigError,
    ResultError,
    RobotLoadError,
    RptcError,
    SimulationError,
)
from .model_pair import ModelPair, make_model_pair, scale_model
from .robot import Robot, bundled_robot_names, load_robot

__version__ = "0.1.0"

__all__ = [
    "BoundsError",
    "ConfigError",
    "InertiaBounds",
    "ModelPair",
    "ResultError",
    "Robot",
    "RobotLoadError",
    "RptcError",
    "SimulationError",
    "__version__",
    "bundled_robot_names",
    "compute_bounds",
    "load_robot",
    "make_model_pair",
    "scale_model",
]
