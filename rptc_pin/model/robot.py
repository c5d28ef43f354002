"""Loading any fixed-base arm from a URDF into Pinocchio.

A robot is named either by a bundled name (``paper_2dof``, ``ur3``, ``ur5``, ``ur10``, ``panda``)
or by a path to a URDF file. Loading does, in order (the rules: ``docs/urdf-loading.md``):

1. read the URDF: every number finite, the structure valid (yourdfpy parses it); whatever urdfdom
   or assimp print on the C-level stderr is captured into the one-line :class:`RobotLoadError`;
2. rewrite the joints in the URDF text: ``continuous`` → revolute in one turn [-π, π] (one angle,
   ``nq == nv``); a ``floating``/``planar`` joint at the root → fixed (noted); mimic joints
   collected (never free joints: locked with the joint they follow, or refused);
3. lock the extra joints (gripper fingers by default, or the ones named) at their reference
   value, in the text: a locked joint becomes fixed, its origin absorbing the joint motion;
4. judge every link's inertia (:mod:`rptc_pin.model.inertia`): links no joint moves are ignored, a
   slightly non-physical moving link is repaired (or refused with ``strict_inertia``), a grossly
   non-physical one refused;
5. build the Pinocchio model (fixed base), apply joint armature from an SRDF ``rotor_params``
   entry when there is one, set gravity;
6. give every kept joint a finite position range for sampling: the URDF's, or one turn for a
   revolute joint whose URDF range is missing or empty (lower = upper); a prismatic joint without
   one is a :class:`RobotLoadError` (there is no natural range in metres: give it, or lock it);
7. issue what was changed or assumed as one-line :class:`RobotLoadWarning` notices.

The result is a frozen :class:`Robot`. Its Pinocchio model is never modified by rptc-pin:
perturbations (:mod:`rptc_pin.model.model_pair`) build new models.

The text work of steps 1–3 (checks, joint rewriting, locks in the XML, parser noise) lives in
:mod:`rptc_pin.model.urdf_text`, the inertia rules of step 4 in :mod:`rptc_pin.model.inertia`. This module
stays near 700 lines on purpose: :func:`load_robot`'s steps, the :class:`Robot` they build, the
bundled robots and the rule of the automatic locks are one concept, read in one file.
"""

from __future__ import annotations

import contextlib
import re
import signal
import threading
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadError
from .link_inertias import (
    GEOMETRY_HINT,
    check_inertials,
    doubtful_inertials,
    fill_from_geometry,
    inertia_scale,
    links_without_inertial,
)
from .meshes import mesh_file, package_search_dirs
from .mjcf import is_mjcf_text, read_mjcf_arm
from .urdf_grammar import (
    check_built_inertias,
    check_numbers,
    check_tree,
    drop_vendor_extensions,
    parse_xml_text,
    read_text_file,
)
from .urdf_text import (
    Joints,
    c_stderr_captured,
    lock_in_xml,
    locks_with_mimics,
    rewrite_joints,
    root_links,
    warn_load,
    welded_links,
    with_said,
)
from .xacro_expand import expand_xacro, is_xacro

__all__ = [
    "BUNDLED_ROBOTS",
    "Robot",
    "bundled_robot_names",
    "load_robot",
    "resolve_robot_path",
]

#: Joint names matching this pattern are locked by default (gripper fingers and the like).
DEFAULT_LOCK_PATTERN = re.compile(r"finger|gripper|knuckle", re.IGNORECASE)
#: Words (of a joint name cut at ``_``, digits and camelCase) that make a joint a hand's and
#: locked by default: the hand itself and the parts no arm joint is named after.
HAND_WORDS = frozenset({"hand", "thumb", "palm", "pinky", "phalanx"})
#: Finger names that are also ordinary words ("middle_cervical_X" of a human model): a hand's
#: only next to a phalanx or hand-motion word (``Left_index_q1``, ``hand_ring_flex_1_joint``).
FINGER_NAMES = frozenset({"index", "middle", "ring", "little"})
_PHALANX_WORDS = frozenset({"flex", "abd", "mcp", "pip", "dip", "proximal", "distal", "tip", "virtual"})
#: A joint that names one of these is an arm's, never locked by the hand words (a wrist that
#: carries a hand, ``hand_wrist_joint``); the finger/gripper/knuckle pattern still applies.
ARM_WORDS = frozenset({"wrist", "elbow", "shoulder", "forearm", "arm"})
_WORD = re.compile(r"[A-Z]?[a-z]+|[A-Z]+(?![a-z])|\d+")


def is_hand_joint(name: str) -> bool:
    """Whether the loader locks joint ``name`` by default: it matches
    :data:`DEFAULT_LOCK_PATTERN` (finger, gripper, knuckle), or it names no arm part
    (:data:`ARM_WORDS`) and names a hand part (:data:`HAND_WORDS`) or a finger
    (:data:`FINGER_NAMES`) with a phalanx word or a joint number (``q1``)."""
    if DEFAULT_LOCK_PATTERN.search(name):
        return True
    words = [w.lower() for w in _WORD.findall(name)]
    if ARM_WORDS.intersection(words):
        return False
    if HAND_WORDS.intersection(words):
        return True
    phalanx = _PHALANX_WORDS.intersection(words) or re.search(r"(?:^|_)q\d", name)
    return bool(FINGER_NAMES.intersection(words) and phalanx)


_PI = float(np.pi)


@dataclass(frozen=True)
class _Bundled:
    urdf: str  # path inside the data root ("repo" for rptc-pin's urdf/, "erd" for example-robot-data)
    root: str
    srdf: str | None = None
    gravity: float = 9.81  # [m/s²]
    lock: tuple[str, ...] | None = None
    description: str = ""


BUNDLED_ROBOTS: dict[str, _Bundled] = {
    "paper_2dof": _Bundled(
        "paper_2dof.urdf",
        "repo",
        srdf="paper_2dof.srdf",
        gravity=9.8,
        description="planar 2-link arm of eqs. (34)-(37), true parameters",
    ),
    "ur3": _Bundled("robots/ur_description/urdf/ur3_robot.urdf", "erd", description="UR3, 6 DOF"),
    "ur5": _Bundled("robots/ur_description/urdf/ur5_robot.urdf", "erd", description="UR5, 6 DOF"),
    "ur10": _Bundled("robots/ur_description/urdf/ur10_robot.urdf", "erd", description="UR10, 6 DOF"),
    "panda": _Bundled(
        "robots/panda_description/urdf/panda.urdf",
        "erd",
        lock=("panda_finger_joint1", "panda_finger_joint2"),
        description="Franka Panda, 7 arm joints (fingers locked at 0)",
    ),
}


def model_stem(path: str | Path) -> str:
    """A model file's name without its extensions: ``arm`` for ``arm.urdf``, ``arm.urdf.xacro``,
    ``arm.xml``."""
    name = Path(path).name
    for ext in (".xacro", ".urdf", ".xml", ".mjcf"):
        name = name[: -len(ext)] if name.endswith(ext) and len(name) > len(ext) else name
    return name


def bundled_robot_names() -> list[str]:
    """The names :func:`load_robot` accepts besides URDF paths."""
    return sorted(BUNDLED_ROBOTS)


def _repo_urdf_dir() -> Path:
    here = Path(__file__).resolve().parents[1]  # the package folder
    for candidate in (here / "_data" / "urdf", here.parent / "urdf"):
        if candidate.is_dir():
            return candidate
    raise RobotLoadError("rptc-pin's bundled urdf/ folder is missing from the installation")


def _erd_share_dir() -> Path:
    """The folder that holds ``example-robot-data/robots`` inside the installed wheel."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as exc:
        raise RobotLoadError("example-robot-data is not installed (pip install example-robot-data)") from exc
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if "example-robot-data" in parts and "robots" in parts:
            p = Path(str(dist.locate_file(f))).resolve()
            while p.name != "example-robot-data":
                p = p.parent
            return p
    raise RobotLoadError("example-robot-data is installed but ships no robots/ folder")


def resolve_robot_path(robot: str | Path) -> tuple[Path, Path | None, _Bundled | None]:
    """Map a bundled name or a URDF path to ``(urdf_path, srdf_path | None, bundled | None)``."""
    key = str(robot)
    if key in BUNDLED_ROBOTS:
        b = BUNDLED_ROBOTS[key]
        base = _repo_urdf_dir() if b.root == "repo" else _erd_share_dir()
        srdf = base / b.srdf if b.srdf else None
        return base / b.urdf, srdf, b
    path = Path(key).expanduser()
    if not path.exists():
        model = key.endswith((".urdf", ".xml", ".xacro"))
        hint = "" if model else f" (bundled names: {', '.join(bundled_robot_names())})"
        raise RobotLoadError(f"robot '{key}': no such URDF file (nor a xacro or MJCF one){hint}")
    if path.is_dir():
        raise RobotLoadError(f"robot '{key}' is a folder, not a model file")
    srdf = path.parent / f"{model_stem(path)}.srdf"
    return path, (srdf if srdf.exists() else None), None


@dataclass(frozen=True, eq=False)
class Robot:
    """A loaded fixed-base arm: its Pinocchio model and what the rest of rptc-pin needs.

    Attributes:
        name: bundled name or the URDF's file stem.
        model: Pinocchio model of the movable (unlocked) joints; ``nq == nv == n``. Treat as
            read-only: :mod:`rptc_pin.model.model_pair` copies it before changing anything.
        urdf_path: the URDF file that was read.
        urdf_xml: the URDF text the model is built from (joints rewritten and locked, inertias
            repaired or ignored as noted); for an MJCF model, the file's text as read.
        package_dirs: the folders D searched for ``package://NAME`` as ``D/NAME`` (see
            :mod:`rptc_pin.model.meshes`; ``build_visual_model`` takes more).
        joint_names: names of the n movable joints, in Pinocchio's order.
        lower, upper: joint position limits used for sampling and default trajectories, (n,) [rad or m].
        effort_limit: URDF effort limits, (n,) [N·m or N]; ``inf`` where the URDF gives none.
        velocity_limit: URDF velocity limits, (n,) [rad/s or m/s]; ``inf`` where none.
        continuous: which joints were ``continuous`` in the URDF, (n,) bool.
        locked_joints: names of the joints locked at ``locked_values``.
        armature: joint armature applied (rotor inertia × gear ratio²), (n,) [kg·m²].
        gravity: magnitude of gravity along −z [m/s²].
        limbs: the movable joints of each kinematic subtree hanging from the base, in order.
        notices: one line for each thing the loader changed or assumed (an inertia repaired,
            a floating base fixed to the world); also issued as ``RobotLoadWarning``.
    """

    name: str
    model: pin.Model
    urdf_path: Path
    urdf_xml: str
    package_dirs: tuple[str, ...]
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    effort_limit: np.ndarray
    velocity_limit: np.ndarray
    continuous: np.ndarray
    locked_joints: tuple[str, ...]
    locked_values: tuple[float, ...]
    armature: np.ndarray
    gravity: float
    srdf_path: Path | None = None
    limbs: tuple[tuple[str, ...], ...] = ()
    notices: tuple[str, ...] = ()
    model_format: str = "urdf"  # "urdf" (also from a xacro) or "mjcf" (:mod:`rptc_pin.model.mjcf`)
    load_options: tuple[tuple[str, Any], ...] = ()  # the load_robot options given (besides the locks), JSON values
    left_out_bodies: tuple[str, ...] = ()  # MJCF: top bodies that are not the arm (props, goal markers)
    fixed_base_joints: tuple[str, ...] = ()  # MJCF: free joints at the arm's root, welded where the file puts them

    @property
    def n(self) -> int:
        """Number of movable joints (degrees of freedom)."""
        return self.model.nv

    def frame_id(self, name: str, kind: str = "body") -> int:
        """The id of the model frame ``name`` of one kind: ``"body"`` (a link), ``"joint"``,
        ``"fixed"`` (a fixed or locked joint) or ``"op"`` (an operational frame).

        A URDF may give a link and a joint the same name; asking for a name alone is ambiguous.

        Raises:
            RobotLoadError: no frame of that kind has that name.
        """
        kinds = {
            "body": pin.FrameType.BODY,
            "joint": pin.FrameType.JOINT,
            "fixed": pin.FrameType.FIXED_JOINT,
            "op": pin.FrameType.OP_FRAME,
        }
        if kind not in kinds:
            raise ValueError(f"frame kind must be one of {', '.join(kinds)}, got {kind!r}")
        if not self.model.existFrame(name, kinds[kind]):
            have = [f.name for f in self.model.frames if f.type == kinds[kind]]
            raise RobotLoadError(f"robot '{self.name}' has no {kind} frame '{name}' ({kind} frames: {', '.join(have)})")
        return int(self.model.getFrameId(name, kinds[kind]))

    @property
    def prismatic(self) -> np.ndarray:
        """Which joints are prismatic (positions in m, efforts in N), (n,) bool; the others are
        revolute (rad, N·m)."""
        kinds = [self.model.joints[j].shortname() for j in range(1, self.model.njoints)]
        return np.array([k.startswith("JointModelP") and "Planar" not in k for k in kinds])  # PX, PY, PZ, Prismatic*

    @property
    def link_masses(self) -> np.ndarray:
        """Mass of the rigid body each movable joint carries, (n,) [kg]."""
        return np.array([self.model.inertias[j].mass for j in range(1, self.model.njoints)])

    def neutral(self) -> np.ndarray:
        """A home posture inside the limits: 0 clipped into [lower, upper], (n,)."""
        return np.clip(np.zeros(self.n), self.lower, self.upper)

    def build_visual_model(
        self, *, package_dirs: Sequence[str | Path] = (), allow_outside_meshes: bool = False
    ) -> pin.GeometryModel:
        """The visual geometry of the movable model, its meshes found and checked first.

        Args:
            package_dirs: extra folders that hold packages (``D/NAME`` for ``package://NAME``).
            allow_outside_meshes: read meshes outside the robot's package roots too.

        Raises:
            RobotLoadError: a mesh is missing or outside the package roots
                (:func:`rptc_pin.model.meshes.resolve_meshes`), or Pinocchio cannot build the geometry
                (what its mesh loader printed is in the message).
        """
        from .meshes import resolve_meshes

        plan = resolve_meshes(
            self.urdf_xml,
            self.urdf_path,
            package_dirs=package_dirs,
            allow_outside=allow_outside_meshes,
            label=f"robot '{self.name}'",
        )
        with c_stderr_captured() as said:
            try:
                geom = pin.buildGeomFromUrdfString(self.model, plan.xml, pin.GeometryType.VISUAL, None, [])
                failure = None
            except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError
                failure = exc
        if failure is not None:
            raise RobotLoadError(
                with_said(f"robot '{self.name}': cannot build visual geometry: {_one_line(failure)}", said)
            ) from None
        return geom


@contextlib.contextmanager
def _ctrl_c_deferred():
    """Hold back a Ctrl-C (SIGINT) until the block ends, then raise KeyboardInterrupt.

    yourdfpy imports trimesh, whose optional imports sit in ``except BaseException`` clauses
    (over a hundred of them): a Ctrl-C during that import (≈ 1 s) was swallowed there and the
    command went on as if nothing had happened. Outside the main thread (no signal handlers
    there) the block just runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: hit.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler if previous is None else previous)
    if hit:
        raise KeyboardInterrupt


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _build_model(urdf_label: str, xml: str) -> pin.Model:
    with c_stderr_captured() as said:
        try:
            return pin.buildModelFromXML(xml)
        except Exception as exc:
            failure = exc
    raise RobotLoadError(
        with_said(f"{urdf_label}: Pinocchio cannot build the model: {_one_line(failure)}", said)
    ) from None


def _limbs(model: pin.Model) -> tuple[tuple[str, ...], ...]:
    """The joints of each kinematic subtree that hangs from the base, in joint order."""
    return tuple(
        tuple(model.names[k] for k in model.subtrees[j]) for j in range(1, model.njoints) if model.parents[j] == 0
    )


def _read_urdf(label: str, text: str) -> tuple[ET.Element, list[str]]:
    """The URDF's XML tree as urdfdom reads it (:mod:`rptc_pin.model.urdf_grammar`): a named <robot>
    with links forming a tree, every number by urdfdom's grammar and finite, vendor extensions
    dropped. Returns the tree and the notices of what was dropped."""
    xml_root = parse_xml_text(label, text, "URDF")
    if xml_root.tag != "robot":
        raise RobotLoadError(f"{label}: not a URDF (root element is <{xml_root.tag}>, not <robot>)")
    if not xml_root.get("name"):
        raise RobotLoadError(f"{label}: the <robot> element has no name (an empty or unexpanded URDF?)")
    if xml_root.find("link") is None:
        raise RobotLoadError(f"{label}: the URDF has no <link>")
    notices = drop_vendor_extensions(label, xml_root)
    check_numbers(label, xml_root)
    check_tree(label, xml_root)
    return xml_root, notices


def _parse_structure(label: str, xml_root: ET.Element):
    """yourdfpy's data model of the URDF: a structural check (links, joints, their parents)."""
    import io

    with _ctrl_c_deferred():
        import yourdfpy

        with c_stderr_captured() as said:
            try:
                parsed = yourdfpy.URDF.load(
                    io.BytesIO(ET.tostring(xml_root)),
                    build_scene_graph=False,
                    load_meshes=False,
                    load_collision_meshes=False,
                )
                failure = None
            except Exception as exc:
                failure = exc
        if failure is not None:
            raise RobotLoadError(with_said(f"{label}: invalid URDF: {_one_line(failure)}", said)) from None
    link_names = {lk.name for lk in parsed.robot.links}
    for j in parsed.robot.joints:
        for end in (j.parent, j.child):
            if end not in link_names:
                raise RobotLoadError(f"{label}: joint '{j.name}' refers to unknown link '{end}'")
    return parsed


def _choose_locks(
    label: str, full: pin.Model, lock_joints: Sequence[str] | None, bundled: _Bundled | None, joints: Joints
) -> tuple[list[str], dict[str, float]]:
    """The joints to lock and their values: 0 clipped into the limits, a mimic joint where its
    rule puts it (see :func:`load_robot`)."""
    names = [full.names[j] for j in range(1, full.njoints)]  # Pinocchio's (depth-first) order
    if lock_joints is None:
        if bundled is not None and bundled.lock is not None:
            lock = list(bundled.lock)
        else:
            lock = [n for n in names if is_hand_joint(n)]
    else:
        lock = list(dict.fromkeys(lock_joints))
    unknown = [n for n in lock if n not in names]
    if unknown:
        raise RobotLoadError(f"{label}: cannot lock unknown joint(s) {', '.join(unknown)} (joints: {', '.join(names)})")
    if lock_joints is None:
        # the automatic locks: a joint that a locked mimic joint follows is locked too (a hand
        # joint driving finger joints), and a robot whose every joint looks like a finger's
        # (a finger test bench) keeps them all
        lock = list(dict.fromkeys(lock + [p for n in lock if n in joints.mimic and (p := joints.mimic[n][0]) in names]))
        if len(locks_with_mimics(label, lock, joints)) == len(names):
            lock = []
    lock = locks_with_mimics(label, lock, joints)
    if len(lock) == len(names):
        raise RobotLoadError(f"{label}: locking {', '.join(lock)} leaves no movable joint")
    q_ref = np.clip(np.zeros(full.nq), full.lowerPositionLimit, full.upperPositionLimit)
    values = {n: float(q_ref[full.joints[full.getJointId(n)].idx_q]) for n in lock}
    for n in lock:
        if n in joints.mimic and joints.mimic[n][0] in values:
            primary, k, off = joints.mimic[n]
            values[n] = k * values[primary] + off
    return lock, values


def _load_armature(label: str, model: pin.Model, srdf_path: Path) -> None:
    """Set the model's armature from the SRDF's rotor_params (finite, ≥ 0)."""
    with c_stderr_captured() as said:
        try:
            pin.loadRotorParameters(model, str(srdf_path), False)
            failure = None
        except Exception as exc:
            failure = exc
    if failure is not None:
        raise RobotLoadError(
            with_said(f"{label}: cannot read rotor_params of '{srdf_path}': {_one_line(failure)}", said)
        ) from None
    arm = model.armature  # (n,) [kg·m²]
    bad = [model.names[j] for j in range(1, model.njoints) if not (np.isfinite(arm[j - 1]) and arm[j - 1] >= 0)]
    if bad:
        raise RobotLoadError(
            f"{label}: rotor_params of '{srdf_path}' give a non-finite or negative armature "
            f"for joint(s) {', '.join(bad)}"
        )


def _base_notice(label: str, base: str, made_fixed: list[str], limbs: tuple[tuple[str, ...], ...]) -> str:
    """One line: the base is fixed to the world, its limbs, and what to lock to keep one."""
    made = ", ".join(f"'{j}'" for j in made_fixed)
    line = (
        f"{label}: {'floating joint ' + made + ' made fixed: ' if made else ''}base link '{base}' "
        "fixed to the world (rptc-pin simulates fixed-base robots)"
    )
    if len(limbs) > 1:
        keep = max(limbs, key=len)
        others = [j for lb in limbs if lb is not keep for j in lb]
        line += (
            f"; {len(limbs)} limbs hang from it, first joints "
            + ", ".join(f"'{lb[0]}' ({len(lb)} joint{'s' if len(lb) > 1 else ''})" for lb in limbs)
            + f"; to keep only the limb of '{keep[0]}', lock {','.join(others)} "
            "(rptc-pin info lists every limb)"
        )
    return line


def load_robot(
    robot: str | Path,
    *,
    lock_joints: Sequence[str] | None = None,
    gravity: float | None = None,
    srdf: str | Path | None = None,
    strict_inertia: bool = False,
    repair_inertia: bool = False,
    inertia_from_geometry: float | None = None,
    package_dirs: Sequence[str | Path] = (),
    xacro_args: Mapping[str, str] | None = None,
) -> Robot:
    """Load a fixed-base robot from a bundled name or a URDF path.

    Args:
        robot: a bundled name (see :func:`bundled_robot_names`) or a path to a ``.urdf`` file.
        lock_joints: joint names to lock at their reference value (0 clipped into the limits).
            ``None`` locks the bundled robot's extra joints, or for a URDF path every joint whose
            name is a hand's or a gripper's (:func:`is_hand_joint`). ``()`` locks none.
            The mimic joints of a locked joint are locked with it, where the mimic rule puts them.
        gravity: magnitude of gravity along −z [m/s²]; default 9.81 (9.8 for ``paper_2dof``).
        srdf: an SRDF with ``rotor_params`` to read the joint armature from; by default the
            bundled robot's, or ``<urdf stem>.srdf`` beside a URDF path when it exists.
        strict_inertia: refuse a moving link whose inertia is slightly non-physical instead of
            repairing it (see :mod:`rptc_pin.model.inertia`).
        repair_inertia: repair any non-physical inertia of a moving link to the nearest physical
            one (a massless link's inertia dropped), one notice per link, instead of refusing a
            grossly non-physical one. Contradicts ``strict_inertia``.
        inertia_from_geometry: a density [kg/m³]: every moving link without ``<inertial>`` gets
            the inertia of its collision (else visual) geometry as a uniform solid
            (:mod:`rptc_pin.model.geometry_inertia`), with a loud notice.
        package_dirs: extra folders holding packages (``D/NAME`` for ``package://NAME`` and a
            xacro's ``$(find NAME)``), for the meshes ``inertia_from_geometry`` reads.
        xacro_args: ``$(arg NAME)`` values of a ``.xacro`` model (:mod:`rptc_pin.model.xacro_expand`).

    Returns:
        The loaded :class:`Robot`. What the loader changed or assumed (an inertia repaired, a
        floating base fixed to the world) is in ``Robot.notices`` and issued as
        :class:`~rptc_pin.errors.RobotLoadWarning` (one line each).

    Raises:
        RobotLoadError: the file is missing or malformed, a number is not finite, a moving link is
            grossly non-physical, a joint is floating/planar inside the robot or a free mimic
            joint, no joint can move, or a named joint does not exist.
    """
    urdf_path, srdf_path, bundled = resolve_robot_path(robot)
    if srdf is not None:
        srdf_path = Path(srdf)
        if not srdf_path.exists():
            raise RobotLoadError(f"SRDF '{srdf}' does not exist")
    label = str(robot) if bundled else str(urdf_path)
    name = str(robot) if bundled else model_stem(urdf_path)
    if is_xacro(urdf_path):
        text = expand_xacro(label, urdf_path, args=xacro_args, package_dirs=package_dirs)
    else:
        text = read_text_file(label, urdf_path, "URDF")
        if is_mjcf_text(text):
            return _load_mjcf(label, name, urdf_path, text, lock_joints, gravity)
    xml_root, read_notices = _read_urdf(label, text)
    parsed = _parse_structure(label, xml_root)
    joints = rewrite_joints(label, xml_root)
    if not joints.movable:
        raise RobotLoadError(f"{label}: the URDF has no movable joint")
    full = _build_model(label, ET.tostring(xml_root, encoding="unicode"))
    lock, values = _choose_locks(label, full, lock_joints, bundled, joints)
    lock_in_xml(xml_root, values)

    welded = welded_links(xml_root)
    notices = read_notices + check_inertials(
        label, xml_root, welded, inertia_scale(full), strict=strict_inertia, repair=repair_inertia
    )

    def mesh_path(uri: str) -> Path:
        return mesh_file(uri, urdf_path, package_dirs=package_dirs, label=label)

    missing = links_without_inertial(xml_root, welded)
    if inertia_from_geometry is not None:
        notices += fill_from_geometry(label, xml_root, welded, float(inertia_from_geometry), mesh_path)
        missing = links_without_inertial(xml_root, welded)
    elif missing and len(missing) == len([lk for lk in xml_root.findall("link") if lk.get("name") not in welded]):
        raise RobotLoadError(
            f"{label}: no moving link has an <inertial> ({', '.join(missing)}), so every joint moves no mass or "
            f"inertia: a kinematics-only URDF gives no dynamics; {GEOMETRY_HINT}"
        )
    notices += doubtful_inertials(label, xml_root, welded)
    xml = ET.tostring(xml_root, encoding="unicode")
    model = _build_model(label, xml)
    check_built_inertias(label, model, xml_root)
    if model.nq != model.nv:
        raise RobotLoadError(f"{label}: unsupported joint kinds (nq={model.nq} ≠ nv={model.nv})")
    for j in range(1, model.njoints):
        if model.joints[j].nv != 1:
            raise RobotLoadError(f"{label}: joint '{model.names[j]}' has {model.joints[j].nv} DOF")

    if srdf_path is not None:
        _load_armature(label, model, srdf_path)
    g = gravity if gravity is not None else (bundled.gravity if bundled else 9.81)
    if not np.isfinite(g) or g < 0:
        raise RobotLoadError(f"gravity must be a finite magnitude ≥ 0 m/s², got {g}")
    model.gravity = pin.Motion(np.array([0.0, 0.0, -float(g)]), np.zeros(3))

    limbs = _limbs(model)
    if joints.fixed_base or len(limbs) > 1:
        notices.append(_base_notice(label, root_links(xml_root)[0], joints.fixed_base, limbs))

    kept = [model.names[j] for j in range(1, model.njoints)]
    parsed_joints = {j.name: j for j in parsed.robot.joints}

    def _limit(attr: str) -> np.ndarray:
        out = []
        for n in kept:
            lim = parsed_joints[n].limit
            val = getattr(lim, attr, None) if lim is not None else None
            out.append(float(val) if val else np.inf)
        return np.array(out)

    lower = model.lowerPositionLimit.copy()
    upper = model.upperPositionLimit.copy()
    for i, n in enumerate(kept):
        if n in joints.continuous or not (np.isfinite(lower[i]) and np.isfinite(upper[i])) or lower[i] == upper[i]:
            if parsed_joints[n].type == "prismatic":  # no "one turn" for a slider: its range is needed
                raise RobotLoadError(
                    f"{label}: prismatic joint '{n}' has no position range in the URDF "
                    f"(lower = {lower[i]:g}, upper = {upper[i]:g}): give <limit lower=... upper=...> [m], "
                    "which the bounds of M^-1 and the sampled states need, or lock the joint"
                )
            lower[i], upper[i] = -_PI, _PI  # one turn
    arrays = {
        "lower": lower,
        "upper": upper,
        "effort_limit": _limit("effort"),
        "velocity_limit": _limit("velocity"),
        "continuous": np.array([n in joints.continuous for n in kept]),
        "armature": model.armature.copy(),
    }
    for a in arrays.values():
        a.setflags(write=False)
    unlimited = [n for n, e in zip(kept, arrays["effort_limit"], strict=True) if not np.isfinite(e)]
    if unlimited:
        notices.append(no_effort_notice(label, unlimited))

    robot_obj = Robot(
        name=name,
        model=model,
        urdf_path=urdf_path,
        urdf_xml=xml,
        package_dirs=tuple(str(d) for d in package_search_dirs(urdf_path)),
        joint_names=tuple(kept),
        locked_joints=tuple(lock),
        locked_values=tuple(values[n] for n in lock),
        gravity=float(g),
        srdf_path=srdf_path,
        limbs=limbs,
        notices=tuple(notices),
        load_options=_options(
            gravity=gravity,
            srdf=srdf,
            strict_inertia=strict_inertia,
            repair_inertia=repair_inertia,
            inertia_from_geometry=inertia_from_geometry,
            package_dirs=package_dirs,
            xacro_args=xacro_args,
        ),
        **arrays,
    )
    line = _check_moves_mass(label, robot_obj, missing)
    if line is not None:
        notices.append(line)
        robot_obj = replace(robot_obj, notices=tuple(notices))
    for line in notices:  # the robot loads: say what was changed or assumed
        warn_load(line)
    return robot_obj


def _load_mjcf(
    label: str, name: str, path: Path, text: str, lock_joints: Sequence[str] | None, gravity: float | None
) -> Robot:
    """The :class:`Robot` of an MJCF file (:mod:`rptc_pin.model.mjcf`)."""
    arm = read_mjcf_arm(
        label, path, lock=None if lock_joints is None else list(lock_joints), auto_lock=is_hand_joint, gravity=gravity
    )
    if gravity is not None and (not np.isfinite(gravity) or gravity < 0):
        raise RobotLoadError(f"gravity must be a finite magnitude ≥ 0 m/s², got {gravity}")
    model = arm.model
    kept = tuple(model.names[j] for j in range(1, model.njoints))
    arrays = {
        "lower": arm.lower,
        "upper": arm.upper,
        "effort_limit": arm.effort_limit,
        "velocity_limit": arm.velocity_limit,
        "continuous": arm.continuous,
        "armature": model.armature.copy(),
    }
    for a in arrays.values():
        a.setflags(write=False)
    notices = list(arm.notices)
    unlimited = [n for n, e in zip(kept, arm.effort_limit, strict=True) if not np.isfinite(e)]
    if unlimited:
        notices.append(no_effort_notice(label, unlimited))
    robot_obj = Robot(
        name=name,
        model=model,
        urdf_path=path,
        urdf_xml=text,
        package_dirs=(),
        joint_names=kept,
        locked_joints=arm.locked,
        locked_values=arm.locked_values,
        gravity=arm.gravity,
        limbs=arm.limbs,
        notices=(),
        model_format="mjcf",
        left_out_bodies=arm.left_out,
        fixed_base_joints=arm.fixed_base,
        load_options=_options(gravity=gravity),
        **arrays,
    )
    line = _check_moves_mass(label, robot_obj)
    if line is not None:
        notices.append(line)
    robot_obj = replace(robot_obj, notices=tuple(notices))
    for line in notices:
        warn_load(line)
    return robot_obj


def _options(**given: Any) -> tuple[tuple[str, Any], ...]:
    """The load options that differ from the defaults, as JSON values (for a log's meta)."""
    out = []
    for k, v in given.items():
        if v is None or v is False or (not isinstance(v, (int, float)) and not v):
            continue
        if k == "package_dirs":
            v = [str(Path(d).expanduser().resolve()) for d in v]
        elif k == "xacro_args":
            v = {str(a): str(b) for a, b in dict(v).items()}
        elif k == "srdf":
            v = str(Path(v).resolve())
        out.append((k, v))
    return tuple(out)


def no_effort_notice(label: str, joints: Sequence[str]) -> str:
    """The one line for joints whose model gives no effort limit (URDF ``effort="0"`` or none)."""
    return (
        f'{label}: no effort limit for joint(s) {", ".join(joints)} (effort="0" or none in the model): their '
        "torque is unbounded and no run saturates; give effort_limit = [...] [N·m or N] in the config to clip"
    )


#: λmin/λmax of M(q) at the home posture below which the load warns (real arms: 1e-4 and above)
NEAR_SINGULAR_RATIO = 1e-9


def _check_moves_mass(label: str, robot: Robot, missing: Sequence[str] = ()) -> str | None:
    """M(q) must be positive definite at the home posture: every joint moves some inertia.
    Returns a notice when it is nearly singular (λmin/λmax < :data:`NEAR_SINGULAR_RATIO`): a
    joint whose links carry almost no inertia makes the closed loop diverge within a few steps."""
    data = robot.model.createData()
    M = pin.crba(robot.model, data, robot.neutral())
    M = np.triu(M) + np.triu(M, 1).T
    diag = np.diag(M)
    for i, d in enumerate(diag):
        if d <= 1e-12 * max(1.0, float(diag.max())):
            why = (
                f": link(s) {', '.join(missing)} have no <inertial>; {GEOMETRY_HINT}"
                if missing
                else "; lock it (lock_joints / --lock), or identify the arm from a log of it moving "
                "(rptc-pin identify LOG --robot URDF, docs/identification.md)"
            )
            raise RobotLoadError(
                f"{label}: joint '{robot.joint_names[i]}' moves no mass or inertia (M(q) is singular){why}"
            )
    w, V = np.linalg.eigh(M)
    if w[0] <= 0:
        raise RobotLoadError(f"{label}: M(q) is not positive definite at the home posture")
    if w[0] < NEAR_SINGULAR_RATIO * w[-1]:
        joints = [robot.joint_names[int(i)] for i in np.argsort(-np.abs(V[:, 0]))[:3] if abs(V[i, 0]) > 0.3]
        return (
            f"{label}: M(q) is nearly singular at the home posture (smallest eigenvalue {w[0]:.2g}, "
            f"{w[0] / w[-1]:.1e} of the largest) along joint(s) {', '.join(joints)}: what they move carries almost "
            "no inertia, so a closed loop at 1 ms will likely diverge; lock them (lock_joints / --lock) or "
            "give them armature"
        )
    return None
