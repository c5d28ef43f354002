"""The URDF text before Pinocchio reads it: every number checked, the joints rewritten, the locks
written in, and what the C-level parsers print captured.

:func:`rptc_pin.model.robot.load_robot` runs these on the parsed XML (``xml.etree``) in its steps 1–3
(``docs/urdf-loading.md``): :func:`rewrite_joints` (``continuous`` → one turn, a floating/planar root → fixed, mimic
joints collected), :func:`locks_with_mimics` and :func:`lock_in_xml` (a locked joint becomes
fixed, its origin absorbing the joint motion), :func:`welded_links` (links no joint moves), and
:func:`c_stderr_captured` (urdfdom's and assimp's fd-2 output turned into our one line). Pure
text work: no Pinocchio model is built here.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
import threading
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadError, RobotLoadWarning

__all__ = [
    "Joints",
    "c_stderr_captured",
    "lock_in_xml",
    "locks_with_mimics",
    "rewrite_joints",
    "root_links",
    "warn_load",
    "welded_links",
    "with_said",
]

_PI = float(np.pi)

# --------------------------------------------------------------------------- C-level stderr

_URDFDOM_WHERE = re.compile(r"\s*at line \d+ in \S+")
_FD2_LOCK = threading.RLock()


@contextlib.contextmanager
def c_stderr_captured():
    """Redirect file descriptor 2 (C/C++ stderr) to a temporary file for the block.

    urdfdom and assimp print their diagnostics straight to fd 2 (``Error: … at line N in
    /project/urdfdom/…``), around our one-line message. Yields a list that receives, when the
    block ends, what they printed as one line (source locations dropped, ``;``-separated)."""
    said: list[str] = []
    with _FD2_LOCK:  # fd 2 is per process: one redirection at a time (threads of a sweep)
        with contextlib.suppress(AttributeError, OSError, ValueError):
            sys.stderr.flush()
        try:
            saved = os.dup(2)
        except OSError:  # no fd 2 at all (a daemon): nothing to capture
            yield said
            return
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 2)
            try:
                yield said
            finally:
                with contextlib.suppress(AttributeError, OSError, ValueError):
                    sys.stderr.flush()
                os.dup2(saved, 2)
                os.close(saved)
                tmp.seek(0)
                text = _URDFDOM_WHERE.sub("", tmp.read().decode("utf-8", "replace"))
                parts = [" ".join(p.split()) for p in re.split(r"(?:^|\n)\s*(?:Error|Warning|Info):\s*", text)]
                said.append("; ".join(p for p in parts if p))


def with_said(message: str, said: list[str]) -> str:
    return f"{message} (parser said: {said[0]})" if said and said[0] else message


# --------------------------------------------------------------------------- URDF checks


def warn_load(message: str) -> None:
    warnings.warn(message, RobotLoadWarning, stacklevel=3)


@dataclass
class Joints:
    """What the joint pass found in the URDF."""

    continuous: list[str] = field(default_factory=list)
    movable: list[str] = field(default_factory=list)  # document order
    fixed_base: list[str] = field(default_factory=list)  # floating/planar root joints made fixed
    mimic: dict[str, tuple[str, float, float]] = field(default_factory=dict)  # j: (primary, k, offset)
    limits: dict[str, tuple[float, float]] = field(default_factory=dict)  # j: (lower, upper)


def root_links(xml_root: ET.Element) -> list[str]:
    children = {c.get("link") for c in xml_root.findall("joint/child")}
    return [lk.get("name") for lk in xml_root.findall("link") if lk.get("name") not in children]


def rewrite_joints(urdf_label: str, xml_root: ET.Element) -> Joints:
    """Continuous joints made revolute in [-π, π]; a floating or planar joint at the root made
    fixed (noted); one elsewhere, or an unknown type, refused; mimic joints collected."""
    out = Joints()
    roots = set(root_links(xml_root))
    for joint in xml_root.findall("joint"):
        jname = joint.get("name", "?")
        jtype = joint.get("type", "")
        if jtype in ("floating", "planar"):
            parent = joint.find("parent")
            if parent is not None and parent.get("link") in roots:
                joint.set("type", "fixed")
                out.fixed_base.append(jname)
                continue
            raise RobotLoadError(
                f"{urdf_label}: joint '{jname}' is {jtype} inside the robot; rptc-pin handles "
                "revolute, continuous and prismatic joints (remove it or make it fixed)"
            )
        if jtype not in ("revolute", "continuous", "prismatic", "fixed"):
            raise RobotLoadError(f"{urdf_label}: joint '{jname}' has unknown type '{jtype}'")
        if jtype == "fixed":
            continue
        out.movable.append(jname)
        limit = joint.find("limit")
        lo, hi = -_PI, _PI
        if jtype == "continuous":
            out.continuous.append(jname)
            joint.set("type", "revolute")
            if limit is None:
                limit = ET.SubElement(joint, "limit", {"effort": "0", "velocity": "0"})
            limit.set("lower", repr(-_PI))
            limit.set("upper", repr(_PI))
        elif limit is not None:
            try:
                lo, hi = float(limit.get("lower", 0.0)), float(limit.get("upper", 0.0))
            except ValueError:
                raise RobotLoadError(f"{urdf_label}: joint '{jname}' has unreadable limits") from None
            if lo > hi:
                raise RobotLoadError(f"{urdf_label}: joint '{jname}' has lower limit {lo:g} > upper limit {hi:g}")
        out.limits[jname] = (lo, hi)
        mimic = joint.find("mimic")
        if mimic is not None:
            out.mimic[jname] = (
                mimic.get("joint", ""),
                float(mimic.get("multiplier", 1.0)),
                float(mimic.get("offset", 0.0)),
            )
    for jname, (primary, _, _) in out.mimic.items():
        if primary in out.mimic:
            raise RobotLoadError(f"{urdf_label}: joint '{jname}' mimics '{primary}', itself a mimic joint")
    return out


def locks_with_mimics(urdf_label: str, lock: list[str], joints: Joints) -> list[str]:
    """The joints to lock: ``lock`` plus the mimic joints of every locked joint (they follow it).

    A mimic joint cannot move in rptc-pin (Pinocchio's forward dynamics, ``aba``, has no mimic
    joint), nor be locked while the joint it follows moves (the coupling would break): both are
    refused in one line rather than turned into independent joints."""
    locked = set(lock)
    out = list(lock)
    for jname, (primary, _, _) in joints.mimic.items():
        if primary in locked and jname not in locked:
            out.append(jname)
            locked.add(jname)
    for jname, (primary, k, off) in joints.mimic.items():
        if primary not in joints.limits:
            if jname in locked:  # nothing to follow: locked where it is
                continue
            raise RobotLoadError(
                f"{urdf_label}: joint '{jname}' mimics '{primary}', which is not a movable joint of the "
                f"URDF: fix the mimic rule, or lock '{jname}' (lock_joints / --lock)"
            )
        if primary not in locked:
            how = f"q = {k:g}·q_{primary} {'+' if off >= 0 else '−'} {abs(off):g}"
            state = "is locked while" if jname in locked else "would move while"
            raise RobotLoadError(
                f"{urdf_label}: joint '{jname}' mimics '{primary}' ({how}) and {state} '{primary}' "
                f"moves: rptc-pin cannot simulate mimic joints; lock '{primary}' (its mimic joints "
                "follow it) with lock_joints / --lock"
            )
    return out


def joint_motion(joint: ET.Element, value: float) -> pin.SE3:
    """The motion of a revolute/prismatic joint at ``value`` [rad or m], in its own frame."""
    axis_el = joint.find("axis")
    axis = np.array([float(x) for x in axis_el.get("xyz").split()]) if axis_el is not None else np.array([1.0, 0, 0])
    axis = axis / np.linalg.norm(axis)
    if joint.get("type") == "prismatic":
        return pin.SE3(np.eye(3), axis * value)
    return pin.SE3(pin.AngleAxis(value, axis).matrix(), np.zeros(3))


def lock_in_xml(xml_root: ET.Element, values: dict[str, float]) -> None:
    """Make each joint of ``values`` fixed at that value: its origin absorbs the joint motion.

    Locking in the URDF text (instead of ``pinocchio.buildReducedModel``, which looks frames up
    by name alone and fails when a link and a joint share one) gives the model and the visual
    geometry from the same text, with the same frames."""
    for joint in xml_root.findall("joint"):
        jname = joint.get("name")
        if jname not in values:
            continue
        value = values[jname]
        if value != 0.0:
            origin = joint.find("origin")
            if origin is None:
                origin = ET.SubElement(joint, "origin")
            xyz = np.array([float(x) for x in origin.get("xyz", "0 0 0").split()])
            rpy = np.array([float(x) for x in origin.get("rpy", "0 0 0").split()])
            placed = pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz) * joint_motion(joint, value)
            origin.set("xyz", " ".join(repr(float(x)) for x in placed.translation))
            origin.set("rpy", " ".join(repr(float(x)) for x in pin.rpy.matrixToRpy(placed.rotation)))
        joint.set("type", "fixed")
        for tag in ("mimic", "limit", "axis", "dynamics", "safety_controller", "calibration"):
            for el in joint.findall(tag):
                joint.remove(el)


def welded_links(xml_root: ET.Element) -> set[str]:
    """Links no joint moves: the root(s) and what fixed joints attach to them."""
    welded = set(root_links(xml_root))
    fixed = [
        (j.find("parent").get("link"), j.find("child").get("link"))
        for j in xml_root.findall("joint")
        if j.get("type") == "fixed" and j.find("parent") is not None and j.find("child") is not None
    ]
    grew = True
    while grew:
        grew = False
        for parent, child in fixed:
            if parent in welded and child not in welded:
                welded.add(child)
                grew = True
    return welded
