"""Loading any fixed-base arm from a URDF into Pinocchio.

A robot is named either by a bundled name (``paper_2dof``, ``ur3``, ``ur5``, ``ur10``, ``panda``)
or by a path to a URDF file. Loading does, in order:

1. read and validate the URDF (yourdfpy parses it; rptc-pin checks masses, inertias and joint
   types and names the offending link or joint in a one-line :class:`RobotLoadError`);
2. turn ``continuous`` joints into unbounded revolute joints (one angle each, so ``nq == nv``;
   their sampling range is one turn, [-π, π]);
3. build the Pinocchio model (fixed base), apply joint armature from an SRDF ``rotor_params``
   entry when there is one, set gravity;
4. lock the extra joints (gripper fingers by default, or the ones named) at their reference
   value with :func:`pinocchio.buildReducedModel`;
5. give every kept joint a finite position range for sampling: the URDF's, or one turn for a
   revolute joint whose URDF range is missing or empty (lower = upper); a prismatic joint without
   one is a :class:`RobotLoadError` (there is no natural range in metres: give it, or lock it).

The result is a frozen :class:`Robot`. Its Pinocchio model is never modified by rptc-pin:
perturbations (:mod:`rptc_pin.model_pair`) build new models.
"""

from __future__ import annotations

import contextlib
import re
import signal
import threading
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import RobotLoadError

__all__ = [
    "BUNDLED_ROBOTS",
    "Robot",
    "bundled_robot_names",
    "load_robot",
    "resolve_robot_path",
]

#: Joint names matching this pattern are locked by default (gripper fingers and the like).
DEFAULT_LOCK_PATTERN = re.compile(r"finger|gripper|knuckle", re.IGNORECASE)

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
    "ur10": _Bundled(
        "robots/ur_description/urdf/ur10_robot.urdf", "erd", description="UR10, 6 DOF"
    ),
    "panda": _Bundled(
        "robots/panda_description/urdf/panda.urdf",
        "erd",
        lock=("panda_finger_joint1", "panda_finger_joint2"),
        description="Franka Panda, 7 arm joints (fingers locked at 0)",
    ),
}


def bundled_robot_names() -> list[str]:
    """The names :func:`load_robot` accepts besides URDF paths."""
    return sorted(BUNDLED_ROBOTS)


def _repo_urdf_dir() -> Path:
    here = Path(__file__).resolve().parent
    for candidate in (here / "_data" / "urdf", here.parent / "urdf"):
        if candidate.is_dir():
            return candidate
    raise RobotLoadError("rptc-pin's bundled urdf/ folder is missing from the installation")


def _erd_share_dir() -> Path:
    """The folder that holds ``example-robot-data/robots`` inside the installed wheel."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as exc:
        raise RobotLoadError(
            "example-robot-data is not installed (pip install example-robot-data)"
        ) from exc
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
        hint = "" if key.endswith(".urdf") else f" (bundled names: {', '.join(bundled_robot_names())})"
        raise RobotLoadError(f"robot '{key}': no such URDF file{hint}")
    if path.is_dir():
        raise RobotLoadError(f"robot '{key}' is a folder, not a URDF file")
    srdf = path.with_suffix(".srdf")
    return path, (srdf if srdf.exists() else None), None


@dataclass(frozen=True, eq=False)
class Robot:
    """A loaded fixed-base arm: its Pinocchio model and what the rest of rptc-pin needs.

    Attributes:
        name: bundled name or the URDF's file stem.
        model: Pinocchio model of the movable (unlocked) joints; ``nq == nv == n``. Treat as
            read-only: :mod:`rptc_pin.model_pair` copies it before changing anything.
        urdf_path: the URDF file that was read.
        urdf_xml: the URDF text actually built (continuous joints made revolute).
        package_dirs: folders that ``package://`` mesh URIs resolve against.
        joint_names: names of the n movable joints, in Pinocchio's order.
        lower, upper: joint position limits used for sampling and default trajectories, (n,) [rad or m].
        effort_limit: URDF effort limits, (n,) [N·m or N]; ``inf`` where the URDF gives none.
        velocity_limit: URDF velocity limits, (n,) [rad/s or m/s]; ``inf`` where none.
        continuous: which joints were ``continuous`` in the URDF, (n,) bool.
        locked_joints: names of the joints locked at ``locked_values``.
        armature: joint armature applied (rotor inertia × gear ratio²), (n,) [kg·m²].
        gravity: magnitude of gravity along −z [m/s²].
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
    _full_model: pin.Model | None = field(default=None, repr=False)
    _lock_ids: tuple[int, ...] = field(default=(), repr=False)
    _q_ref_full: np.ndarray | None = field(default=None, repr=False)

    @property
    def n(self) -> int:
        """Number of movable joints (degrees of freedom)."""
        return self.model.nv

    @property
    def link_masses(self) -> np.ndarray:
        """Mass of the rigid body each movable joint carries, (n,) [kg]."""
        return np.array([self.model.inertias[j].mass for j in range(1, self.model.njoints)])

    def neutral(self) -> np.ndarray:
        """A home posture inside the limits: 0 clipped into [lower, upper], (n,)."""
        return np.clip(np.zeros(self.n), self.lower, self.upper)

    def build_visual_model(self) -> pin.GeometryModel:
        """The visual geometry of the movable model (meshes resolved through package_dirs).

        Raises:
            RobotLoadError: the visual geometry cannot be built (e.g. a mesh file is missing).
        """
        try:
            geom = pin.buildGeomFromUrdfString(
                self._full_model, self.urdf_xml, pin.GeometryType.VISUAL, None, list(self.package_dirs)
            )
            if self._lock_ids:
                _, geom = pin.buildReducedModel(
                    self._full_model, geom, list(self._lock_ids), self._q_ref_full
                )
        except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError
            raise RobotLoadError(f"robot '{self.name}': cannot build visual geometry: {exc}") from exc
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


def _check_inertials(urdf_label: str, xml_root: ET.Element) -> None:
    """Masses ≥ 0, inertia tensors symmetric positive semi-definite, triangle inequality."""
    for link in xml_root.findall("link"):
        name = link.get("name", "?")
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass_el = inertial.find("mass")
        try:
            mass = float(mass_el.get("value")) if mass_el is not None else 0.0
        except (TypeError, ValueError):
            raise RobotLoadError(f"{urdf_label}: link '{name}' has an unreadable mass") from None
        if not np.isfinite(mass):
            raise RobotLoadError(f"{urdf_label}: link '{name}' has a non-finite mass ({mass})")
        if mass < 0.0:
            raise RobotLoadError(f"{urdf_label}: link '{name}' has non-positive mass {mass:g} kg")
        inertia_el = inertial.find("inertia")
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        try:
            vals = {k: float(inertia_el.get(k, 0.0)) for k in keys} if inertia_el is not None else {}
        except (TypeError, ValueError):
            raise RobotLoadError(f"{urdf_label}: link '{name}' has an unreadable inertia") from None
        if not vals:
            continue
        inertia = np.array(
            [
                [vals["ixx"], vals["ixy"], vals["ixz"]],
                [vals["ixy"], vals["iyy"], vals["iyz"]],
                [vals["ixz"], vals["iyz"], vals["izz"]],
            ]
        )  # (3, 3) [kg·m²] about the COM
        if not np.all(np.isfinite(inertia)):
            raise RobotLoadError(f"{urdf_label}: link '{name}' has a non-finite inertia")
        scale = max(float(np.abs(inertia).max()), 1e-300)
        principal = np.linalg.eigvalsh(inertia)
        if mass == 0.0 and scale > 1e-300 and np.abs(inertia).max() > 0.0:
            raise RobotLoadError(
                f"{urdf_label}: link '{name}' has zero mass but a non-zero inertia (non-physical)"
            )
        tol = 1e-9 * scale
        if principal[0] < -tol:
            raise RobotLoadError(
                f"{urdf_label}: link '{name}' has a non-physical inertia "
                f"(not positive semi-definite, principal moments {np.round(principal, 9).tolist()})"
            )
        a, b, c = principal
        if a + b < c - tol:
            raise RobotLoadError(
                f"{urdf_label}: link '{name}' has a non-physical inertia (principal moments "
                f"{a:.6g}, {b:.6g}, {c:.6g} break the triangle inequality)"
            )


def _rewrite_joints(urdf_label: str, xml_root: ET.Element) -> tuple[list[str], int]:
    """Reject floating/planar joints; make continuous joints revolute in [-π, π].

    Returns:
        (names of the joints that were continuous, number of movable joints).
    """
    continuous: list[str] = []
    movable = 0
    for joint in xml_root.findall("joint"):
        jname = joint.get("name", "?")
        jtype = joint.get("type", "")
        if jtype in ("floating", "planar"):
            raise RobotLoadError(
                f"{urdf_label}: joint '{jname}' is {jtype}; rptc-pin handles fixed-base arms only "
                "(remove the joint or lock it)"
            )
        if jtype not in ("revolute", "continuous", "prismatic", "fixed"):
            raise RobotLoadError(f"{urdf_label}: joint '{jname}' has unknown type '{jtype}'")
        if jtype == "fixed":
            continue
        movable += 1
        limit = joint.find("limit")
        if jtype == "continuous":
            continuous.append(jname)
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
                raise RobotLoadError(
                    f"{urdf_label}: joint '{jname}' has lower limit {lo:g} > upper limit {hi:g}"
                )
    return continuous, movable


def load_robot(
    robot: str | Path,
    *,
    lock_joints: Sequence[str] | None = None,
    gravity: float | None = None,
    srdf: str | Path | None = None,
) -> Robot:
    """Load a fixed-base arm from a bundled name or a URDF path.

    Args:
        robot: a bundled name (see :func:`bundled_robot_names`) or a path to a ``.urdf`` file.
        lock_joints: joint names to lock at their reference value (0 clipped into the limits).
            ``None`` locks the bundled robot's extra joints, or for a URDF path every joint whose
            name looks like a gripper's (``finger``, ``gripper``, ``knuckle``). ``()`` locks none.
        gravity: magnitude of gravity along −z [m/s²]; default 9.81 (9.8 for ``paper_2dof``).
        srdf: an SRDF with ``rotor_params`` to read the joint armature from; by default the
            bundled robot's, or ``<urdf stem>.srdf`` beside a URDF path when it exists.

    Returns:
        The loaded :class:`Robot`.

    Raises:
        RobotLoadError: the file is missing or malformed, a link is non-physical, a joint is
            floating/planar, no joint can move, or a named joint does not exist.
    """
    urdf_path, srdf_path, bundled = resolve_robot_path(robot)
    if srdf is not None:
        srdf_path = Path(srdf)
        if not srdf_path.exists():
            raise RobotLoadError(f"SRDF '{srdf}' does not exist")
    label = str(robot) if bundled else str(urdf_path)
    name = str(robot) if bundled else urdf_path.stem
    try:
        text = urdf_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotLoadError(f"{label}: cannot read URDF: {_one_line(exc)}") from exc
    try:
        xml_root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotLoadError(f"{label}: malformed URDF XML: {_one_line(exc)}") from None
    if xml_root.tag != "robot":
        raise RobotLoadError(f"{label}: not a URDF (root element is <{xml_root.tag}>, not <robot>)")

    # yourdfpy parses the URDF into its data model: a structural check (links, joints, parents).
    with _ctrl_c_deferred():
        import yourdfpy

        try:
            parsed = yourdfpy.URDF.load(
                str(urdf_path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False
            )
        except Exception as exc:
            raise RobotLoadError(f"{label}: invalid URDF: {_one_line(exc)}") from None
    link_names = {lk.name for lk in parsed.robot.links}
    for j in parsed.robot.joints:
        for end in (j.parent, j.child):
            if end not in link_names:
                raise RobotLoadError(f"{label}: joint '{j.name}' refers to unknown link '{end}'")

    _check_inertials(label, xml_root)
    continuous, movable = _rewrite_joints(label, xml_root)
    if movable == 0:
        raise RobotLoadError(f"{label}: the URDF has no movable joint")
    xml = ET.tostring(xml_root, encoding="unicode")

    try:
        full = pin.buildModelFromXML(xml)
    except Exception as exc:
        raise RobotLoadError(f"{label}: Pinocchio cannot build the model: {_one_line(exc)}") from None
    if full.nq != full.nv:
        raise RobotLoadError(f"{label}: unsupported joint kinds (nq={full.nq} ≠ nv={full.nv})")
    for j in range(1, full.njoints):
        if full.joints[j].nv != 1:
            raise RobotLoadError(f"{label}: joint '{full.names[j]}' has {full.joints[j].nv} DOF")

    if srdf_path is not None:
        try:
            pin.loadRotorParameters(full, str(srdf_path), False)
        except Exception as exc:
            raise RobotLoadError(f"{label}: cannot read rotor_params of '{srdf_path}': {_one_line(exc)}") from None
    g = gravity if gravity is not None else (bundled.gravity if bundled else 9.81)
    if not np.isfinite(g) or g < 0:
        raise RobotLoadError(f"gravity must be a finite magnitude ≥ 0 m/s², got {g}")
    full.gravity = pin.Motion(np.array([0.0, 0.0, -float(g)]), np.zeros(3))

    names = [full.names[j] for j in range(1, full.njoints)]
    if lock_joints is None:
        if bundled is not None and bundled.lock is not None:
            lock = list(bundled.lock)
        else:
            lock = [n for n in names if DEFAULT_LOCK_PATTERN.search(n)]
    else:
        lock = list(lock_joints)
    unknown = [n for n in lock if n not in names]
    if unknown:
        raise RobotLoadError(
            f"{label}: cannot lock unknown joint(s) {', '.join(unknown)} (joints: {', '.join(names)})"
        )
    if len(lock) == len(names):
        raise RobotLoadError(f"{label}: locking {', '.join(lock)} leaves no movable joint")

    q_ref = np.clip(np.zeros(full.nq), full.lowerPositionLimit, full.upperPositionLimit)
    lock_ids = tuple(int(full.getJointId(n)) for n in lock)
    model = pin.buildReducedModel(full, list(lock_ids), q_ref) if lock_ids else pin.Model(full)
    model.gravity = full.gravity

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
        if n in continuous or not (np.isfinite(lower[i]) and np.isfinite(upper[i])) or lower[i] == upper[i]:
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
        "continuous": np.array([n in continuous for n in kept]),
        "armature": model.armature.copy(),
    }
    for a in arrays.values():
        a.setflags(write=False)

    robot_obj = Robot(
        name=name,
        model=model,
        urdf_path=urdf_path,
        urdf_xml=xml,
        package_dirs=(str(_package_root(urdf_path)),),
        joint_names=tuple(kept),
        locked_joints=tuple(lock),
        locked_values=tuple(float(q_ref[full.joints[i].idx_q]) for i in lock_ids),
        gravity=float(g),
        srdf_path=srdf_path,
        _full_model=full,
        _lock_ids=lock_ids,
        _q_ref_full=q_ref,
        **arrays,
    )
    _check_moves_mass(label, robot_obj)
    return robot_obj


def _package_root(urdf_path: Path) -> Path:
    """The folder against which ``package://NAME/...`` resolves: the parent of NAME's folder.

    example-robot-data's URDFs say ``package://example-robot-data/robots/...``; for any other
    URDF we walk up from the file until a folder with a ``package.xml`` is found.
    """
    p = urdf_path.resolve().parent
    for cand in (p, *p.parents):
        if (cand / "package.xml").exists():
            return cand.parent
    return urdf_path.resolve().parent.parent


def _check_moves_mass(label: str, robot: Robot) -> None:
    """M(q) must be positive definite at the home posture: every joint moves some inertia."""
    data = robot.model.createData()
    M = pin.crba(robot.model, data, robot.neutral())
    M = np.triu(M) + np.triu(M, 1).T
    diag = np.diag(M)
    for i, d in enumerate(diag):
        if d <= 1e-12 * max(1.0, float(diag.max())):
            raise RobotLoadError(
                f"{label}: joint '{robot.joint_names[i]}' moves no mass or inertia (M(q) is singular)"
            )
    if np.linalg.eigvalsh(M)[0] <= 0:
        raise RobotLoadError(f"{label}: M(q) is not positive definite at the home posture")
