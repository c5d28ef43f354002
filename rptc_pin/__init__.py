"""rptc-pin: robust predefined-time tracking control on any URDF arm, with Pinocchio dynamics.

Data flow: URDF → :class:`Robot` → :class:`ModelPair` → :class:`InertiaBounds` → controller →
:func:`simulate` (true plant) → :class:`SimLog` → metrics, plots, playback
(:mod:`rptc_pin.playback`, imported on demand because it pulls in meshcat).
"""

from __future__ import annotations

import importlib
import importlib.util

__version__ = "0.1.0"

# The public API, listed once: name -> the submodule that defines it, imported when first used
# (PEP 562), so that ``import rptc_pin.cli`` (the console script) is light and a Ctrl-C while the
# heavy modules load (numba, Pinocchio) reaches the CLI's handler instead of printing a traceback.
_EXPORTS = {
    "BandLimitedNoise": "plant.disturbances",
    "BoundsError": "errors",
    "CONTROLLERS": "controllers",
    "CompiledLaw": "controllers.base",
    "Config": "scenario.config",
    "ConfigError": "errors",
    "Controller": "controllers",
    "ControllerContext": "controllers",
    "Disturbance": "plant.disturbances",
    "DivergenceError": "errors",
    "InertiaBounds": "design.bounds",
    "ModelPair": "model.model_pair",
    "NoDisturbance": "plant.disturbances",
    "PaperDisturbance": "plant.disturbances",
    "PaperExp": "scenario.trajectories",
    "PaperSine": "scenario.trajectories",
    "PointToPoint": "scenario.trajectories",
    "Reference": "controllers",
    "ResultError": "errors",
    "Robot": "model.robot",
    "RobotLoadError": "errors",
    "RptcError": "errors",
    "SampledReference": "controllers.base",
    "SimLog": "sim.log",
    "SimulationError": "errors",
    "Sinusoid": "scenario.trajectories",
    "Sinusoids": "plant.disturbances",
    "StateViews": "controllers.base",
    "Trajectory": "scenario.trajectories",
    "build_scenario": "scenario.runner",
    "bundled_robot_names": "model.robot",
    "check_assumption": "design.bounds",
    "compute_bounds": "design.bounds",
    "compute_metrics": "analysis.metrics",
    "config_from_dict": "scenario.config",
    "default_config": "scenario.runner",
    "export_html": "playback",
    "load_config": "scenario.config",
    "load_robot": "model.robot",
    "make_controller": "controllers",
    "make_disturbance": "plant.disturbances",
    "make_model_pair": "model.model_pair",
    "make_trajectory": "scenario.trajectories",
    "run_batch": "scenario.runner",
    "run_config": "scenario.runner",
    "run_one": "scenario.runner",
    "scale_model": "model.model_pair",
    "simulate": "sim.simulate",
    "sweep": "sweeps.sweep",
    "with_params": "scenario.overrides",
}

__all__ = sorted([*_EXPORTS, "__version__"])


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:  # a submodule, as ``rptc_pin.analysis.metrics`` after ``import rptc_pin``
        if name.startswith("__") or importlib.util.find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module 'rptc_pin' has no attribute {name!r}")
        return importlib.import_module(f".{name}", __name__)
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
