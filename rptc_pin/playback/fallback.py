"""The visual model playback draws: the robot's own meshes, or a figure made from its kinematics.

:func:`visual_model` builds the robot's visual geometry (:meth:`rptc_pin.model.robot.Robot.build_visual_model`,
every mesh found and checked; an MJCF robot's geoms and meshes from its own file,
:func:`rptc_pin.model.mjcf.mjcf_visual_model`). When a mesh is missing
(:class:`~rptc_pin.model.meshes.MeshMissingError`), or when ``no_meshes``
(``--no-meshes``), it draws the robot from its kinematics instead: a capsule from each joint to
the next (to the tool frame, or the last link's centre of mass, after the last joint) and a
sphere at every joint, sized from the robot's reach, with a one-line notice. A mesh outside the
robot's package roots is still refused: the fallback never reads around that rule.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadWarning
from ..model.meshes import MeshMissingError
from ..model.robot import Robot

__all__ = ["kinematic_figure", "visual_model"]

_GREY = np.array([0.62, 0.64, 0.68, 1.0])
_JOINT = np.array([0.25, 0.27, 0.32, 1.0])


def _segment(a: np.ndarray, b: np.ndarray) -> pin.SE3 | None:
    """The placement of a z-axis capsule from a to b (its centre, z along b − a), or None when a = b."""
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return None
    z = d / length
    R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), z).matrix()
    return pin.SE3(R, 0.5 * (a + b))


def _tip(model: pin.Model, j: int) -> np.ndarray | None:
    """A point beyond the last joint j in its frame: the farthest frame attached to it, else its COM."""
    best = None
    for f in model.frames:
        if f.parentJoint == j and (best is None or np.linalg.norm(f.placement.translation) > np.linalg.norm(best)):
            best = f.placement.translation.copy()
    if best is not None and np.linalg.norm(best) > 1e-9:
        return best
    lever = model.inertias[j].lever
    return lever.copy() if np.linalg.norm(lever) > 1e-9 else None


def kinematic_figure(robot: Robot) -> pin.GeometryModel:
    """Capsules between consecutive joint origins and spheres at the joints, (a geometry model of
    ``robot.model``); the radius is 3 % of the farthest joint or tool point (1 cm to 5 cm)."""
    import coal

    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, robot.neutral())
    reach = max([float(np.linalg.norm(data.oMi[j].translation)) for j in range(model.njoints)] + [0.1])
    r = float(np.clip(0.03 * reach, 0.01, 0.05))
    geom = pin.GeometryModel()
    children = {j: [k for k in range(1, model.njoints) if model.parents[k] == j] for j in range(model.njoints)}
    for j in range(1, model.njoints):
        p = model.parents[j]
        seg = _segment(np.zeros(3), model.jointPlacements[j].translation)  # in the parent joint's frame
        if seg is not None:
            length = float(np.linalg.norm(model.jointPlacements[j].translation))
            obj = pin.GeometryObject(f"link_{j}", p, seg, coal.Capsule(r, length))
            obj.meshColor = _GREY
            geom.addGeometryObject(obj)
        sphere = pin.GeometryObject(f"joint_{j}", j, pin.SE3.Identity(), coal.Sphere(1.4 * r))
        sphere.meshColor = _JOINT
        geom.addGeometryObject(sphere)
        if not children[j]:
            tip = _tip(model, j)
            seg = _segment(np.zeros(3), tip) if tip is not None else None
            if seg is not None:
                obj = pin.GeometryObject(f"tool_{j}", j, seg, coal.Capsule(0.7 * r, float(np.linalg.norm(tip))))
                obj.meshColor = _GREY
                geom.addGeometryObject(obj)
    return geom


def visual_model(
    robot: Robot,
    *,
    package_dirs: Sequence[str | Path] = (),
    allow_outside_meshes: bool = False,
    no_meshes: bool = False,
) -> pin.GeometryModel:
    """The robot's visual model, or its kinematic figure with a notice (see the module docstring)."""
    if no_meshes:
        return kinematic_figure(robot)
    try:
        if robot.model_format == "mjcf":
            from ..model.mjcf import mjcf_visual_model

            return mjcf_visual_model(robot, package_dirs=package_dirs, allow_outside=allow_outside_meshes)
        return robot.build_visual_model(package_dirs=package_dirs, allow_outside_meshes=allow_outside_meshes)
    except MeshMissingError as exc:
        warnings.warn(
            f"{exc}; drawn from its kinematics instead (capsules between the joints, spheres at them; "
            "--no-meshes draws so without looking for meshes)",
            RobotLoadWarning,
            stacklevel=2,
        )
        return kinematic_figure(robot)
