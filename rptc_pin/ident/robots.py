"""The robot to identify: its kinematics are what matters, its URDF inertials are only a prior.

A URDF without inertials (the Robotics Toolbox's IRB140, LBR iiwa, Puma 560 …) does not load for
simulation (``joint … moves no mass or inertia``), but it can be identified: every moving link
without an ``<inertial>`` gets a placeholder (:data:`PLACEHOLDER_MASS` at the link origin, the
inertia of a 10 cm solid sphere), written to a temporary copy of the URDF, and is loaded from it.
The placeholder is the fit's prior only; the data replace it wherever they see the link.
"""

from __future__ import annotations

import tempfile
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

from ..errors import RobotLoadError, RobotLoadWarning
from ..model.robot import Robot, load_robot, resolve_robot_path

__all__ = ["PLACEHOLDER_MASS", "for_identification"]

PLACEHOLDER_MASS = 1.0  #: [kg]
_PLACEHOLDER_INERTIA = 0.4 * PLACEHOLDER_MASS * 0.1**2  # [kg·m²], a solid sphere of radius 0.1 m


def for_identification(robot: str, *, lock_joints=None) -> Robot:
    """Load ``robot``; if a joint moves no mass, load it again with placeholder inertials (notice)."""
    try:
        return load_robot(robot, lock_joints=lock_joints)
    except RobotLoadError as exc:
        if "moves no mass or inertia" not in str(exc):
            raise
    urdf_path, _, _ = resolve_robot_path(robot)
    root = ET.parse(urdf_path).getroot()
    added = []
    for link in root.findall("link"):
        if link.find("inertial") is None:
            el = ET.SubElement(link, "inertial")
            ET.SubElement(el, "origin", xyz="0 0 0", rpy="0 0 0")
            ET.SubElement(el, "mass", value=f"{PLACEHOLDER_MASS:g}")
            i = f"{_PLACEHOLDER_INERTIA:g}"
            ET.SubElement(el, "inertia", ixx=i, ixy="0", ixz="0", iyy=i, iyz="0", izz=i)
            added.append(link.get("name"))
    tmp = Path(tempfile.mkdtemp(prefix="rptc-identify-")) / Path(urdf_path).name
    tmp.write_text(ET.tostring(root, encoding="unicode"), encoding="utf-8")
    warnings.warn(
        RobotLoadWarning(
            f"{urdf_path}: {len(added)} link(s) without <inertial> get a placeholder "
            f"{PLACEHOLDER_MASS:g} kg as the fit's prior: {', '.join(added)}"
        ),
        stacklevel=2,
    )
    return load_robot(tmp, lock_joints=lock_joints)
