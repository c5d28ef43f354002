"""The robot loader's command-line flags, shared by every command that names a robot or a config.

``--strict-inertia``, ``--repair-inertia``, ``--inertia-from-geometry DENSITY``,
``--xacro-arg NAME=VALUE`` and (for the commands without playback) ``--package-dir DIR``: the
keys ``strict_inertia``, ``repair_inertia``, ``inertia_from_geometry``, ``xacro_args`` and
``package_dirs`` of a config's robot table (:class:`rptc_pin.scenario.config.RobotSpec`), set on every
robot the command loads. A flag that is not given leaves the config's value alone.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from ..errors import ConfigError

__all__ = ["add_load_flags", "load_kwargs", "robot_options"]


def _density(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a density in kg/m³ (e.g. 1000), got {text!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"a density > 0 kg/m³, got {text!r}")
    return x


def add_load_flags(sp: argparse.ArgumentParser, *, package_dir: bool = True, strict: bool = True) -> None:
    """Add the loader's flags to a sub-command (``package_dir=False`` where the command already
    has ``--package-dir`` for its meshes; ``strict=False`` where it has ``--strict-inertia``)."""
    if strict:
        sp.add_argument(
            "--strict-inertia",
            action="store_true",
            help="refuse a slightly non-physical link inertia instead of repairing it",
        )
    sp.add_argument(
        "--repair-inertia",
        action="store_true",
        help="repair ANY non-physical link inertia to the nearest physical one (one warning per link)",
    )
    sp.add_argument(
        "--inertia-from-geometry",
        type=_density,
        default=None,
        metavar="DENSITY",
        help="links without <inertial>: the inertia of their geometry as a uniform solid [kg/m³]",
    )
    sp.add_argument(
        "--xacro-arg",
        action="append",
        default=None,
        metavar="NAME=VALUE",
        help="an argument of a .xacro model (repeatable)",
    )
    if package_dir:
        sp.add_argument(
            "--package-dir",
            action="append",
            default=None,
            metavar="DIR",
            help="a folder holding packages for package://NAME and $(find NAME) (DIR/NAME; repeatable)",
        )


def _xacro_args(args: argparse.Namespace) -> dict[str, str]:
    out: dict[str, str] = {}
    for text in getattr(args, "xacro_arg", None) or ():
        name, sep, value = text.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"--xacro-arg needs NAME=VALUE, got {text!r}")
        out[name.strip()] = value
    return out


def robot_options(args: argparse.Namespace) -> dict[str, Any]:
    """The robot-table keys the flags of ``args`` set (only those given)."""
    out: dict[str, Any] = {}
    if getattr(args, "strict_inertia", False):
        out["strict_inertia"] = True
    if getattr(args, "repair_inertia", False):
        out["repair_inertia"] = True
    if getattr(args, "inertia_from_geometry", None) is not None:
        out["inertia_from_geometry"] = args.inertia_from_geometry
    if getattr(args, "package_dir", None):
        out["package_dirs"] = [str(Path(d).expanduser().resolve()) for d in args.package_dir]
    xargs = _xacro_args(args)
    if xargs:
        out["xacro_args"] = xargs
    return out


def load_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`rptc_pin.model.robot.load_robot` the flags of ``args`` give."""
    opts = robot_options(args)
    if opts.get("strict_inertia") and opts.get("repair_inertia"):
        raise ConfigError("--strict-inertia and --repair-inertia contradict each other: give one")
    return {
        "strict_inertia": opts.get("strict_inertia", False),
        "repair_inertia": opts.get("repair_inertia", False),
        "inertia_from_geometry": opts.get("inertia_from_geometry"),
        "package_dirs": tuple(opts.get("package_dirs", ())),
        "xacro_args": opts.get("xacro_args", {}),
    }
