"""The playback scene of a result directory, shared by the live viewer and the HTML export.

Loading: ``metrics.json`` and the chosen ``<label>.npz`` logs become runs, grouped by robot
(each robot loaded once). The scene:

* every run gets its own copy of its robot under the meshcat node ``rptc/<label>``, drawn by
  Pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer` (visual geometry only: meshes,
  or the URDF's cylinders, spheres and boxes). The first run of each robot keeps the URDF's
  own colours; every further run of that robot is a translucent ghost in its run colour;
* the end-effector trace of every run is a line in its run colour, and the desired path
  (forward kinematics of ``q_d``) a dark line;
* runs on different robots (a comparison of arms) are laid out side by side, one robot after
  the other across the view, each robot's runs together;
* the camera is placed so that the whole motion fills the view (meshcat 0.3 has no camera
  target command, so the scene is shifted to put the centre of the motion at the origin).

The end effector is the last frame attached to the last joint (``panda_hand_tcp``,
``tool0``); when that frame is the bare body frame at the joint (``paper_2dof``'s ``link2``),
the centre of mass of the last link is traced instead (the tip mass of ``paper_2dof``).
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from pinocchio.visualize import MeshcatVisualizer
from pinocchio.visualize import meshcat_visualizer as _pin_mv

from ..errors import ResultError
from ..model.robot import Robot, load_robot
from ..sim.log import SimLog
from .fallback import visual_model
from .html_export import LegendEntry

__all__ = [
    "DESIRED_COLOR",
    "GHOST_OPACITY",
    "PALETTE",
    "TRACE_POINTS",
    "Scene",
    "build_scene",
    "group_runs",
    "legend",
    "load_runs",
    "one_line",
    "playback_title",
]

#: Run colours, in run order (0xRRGGBB; matplotlib's tab10).
PALETTE = (0x1F77B4, 0xD62728, 0x2CA02C, 0x9467BD, 0xFF7F0E, 0x8C564B, 0xE377C2, 0x17BECF)
DESIRED_COLOR = 0x222222
GHOST_OPACITY = 0.35
TRACE_POINTS = 2000  # at most this many points per end-effector line
_BACKGROUND = ([0.98, 0.98, 0.99], [0.72, 0.76, 0.82])  # top, bottom RGB in [0, 1]
_VFOV = np.deg2rad(75.0)  # meshcat's default camera
_ASPECT = 4.0 / 3.0  # the view is framed for this width/height ratio


# --------------------------------------------------------------------------- result loading


@dataclass
class _Run:
    label: str
    node: str  # meshcat node of this run, "rptc/<label>"
    robot_key: str
    lock_joints: tuple[str, ...] | None
    color: int
    t: np.ndarray  # (T,) [s] from 0, finite samples only
    q: np.ndarray  # (T, n) [rad]
    q_d: np.ndarray  # (T_d, n) [rad], sampled like q
    note: str = ""  # shown in the legend, e.g. "diverged at t = 0.42 s"
    robot_options: dict = field(default_factory=dict)  # the loader's other options (Robot.load_options)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def q_at(self, tau: np.ndarray | float) -> np.ndarray:
        """Joint positions at times ``tau`` (clipped to the run), (len(tau), n) or (n,)."""
        tau = np.clip(np.asarray(tau, dtype=float), 0.0, self.duration)
        out = np.stack([np.interp(tau, self.t, self.q[:, j]) for j in range(self.q.shape[1])], -1)
        return out


@dataclass
class _Group:
    """The runs of one robot (same robot and same locked joints)."""

    robot: Robot
    visual_model: pin.GeometryModel
    runs: list[_Run]
    tool_frame: int
    tool_offset: np.ndarray  # (3,) [m] in the tool frame
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (3,) [m] layout shift


def one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _slug(label: str, taken: set[str]) -> str:
    base = re.sub(r"[^A-Za-z0-9_.\-]", "_", label) or "run"
    slug, k = base, 2
    while slug in taken:
        slug, k = f"{base}_{k}", k + 1
    taken.add(slug)
    return slug


def _finite_prefix(*arrays: np.ndarray) -> int:
    if any(a.size == 0 for a in arrays):  # an empty log (a run that diverged at t = 0)
        return 0
    ok = np.ones(len(arrays[0]), dtype=bool)
    for a in arrays:
        ok &= np.all(np.isfinite(a.reshape(len(a), -1)), axis=1)
    return len(ok) if ok.all() else int(np.argmin(ok))


def load_runs(result_dir: str | Path, runs: Sequence[str] | str | None) -> list[_Run]:
    """Read ``metrics.json`` and the chosen logs of a result directory."""
    d = Path(result_dir)
    if not d.exists():
        raise ResultError(f"result directory '{d}' does not exist")
    if not d.is_dir():
        raise ResultError(f"'{d}' is not a result directory (not a folder)")
    mpath = d / "metrics.json"
    if not mpath.exists():
        raise ResultError(f"'{d}' has no metrics.json (not an rptc-pin result directory)")
    try:
        metrics = json.loads(mpath.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ResultError(f"'{mpath}' is unreadable: {one_line(exc)}") from None
    entries = metrics.get("runs") if isinstance(metrics, dict) else None
    if not isinstance(entries, list):
        raise ResultError(f"'{mpath}' has no list of runs")
    by_label = {str(e["label"]): e for e in entries if isinstance(e, dict) and "label" in e}
    if not by_label:
        raise ResultError(f"'{mpath}' lists no runs")
    if runs is None:
        chosen = list(by_label)
    else:
        chosen = list(dict.fromkeys([runs] if isinstance(runs, str) else [str(r) for r in runs]))
        unknown = [r for r in chosen if r not in by_label]
        if unknown:
            raise ResultError(f"unknown run label(s) {', '.join(unknown)} in '{d}' (runs: {', '.join(by_label)})")
        if not chosen:
            raise ResultError(f"no run selected in '{d}'")

    out: list[_Run] = []
    skipped: list[str] = []
    taken: set[str] = {"desired"}  # rptc/desired holds the desired paths
    for i, label in enumerate(chosen):
        log = SimLog.load(d / f"{label}.npz")
        robot_key = log.meta.get("robot") or by_label[label].get("robot")
        if not robot_key:
            raise ResultError(f"run '{label}': neither its log nor metrics.json names its robot")
        lock = log.meta.get("lock_joints", by_label[label].get("lock_joints"))
        k = _finite_prefix(log.t, log.q)
        if k == 0:  # nothing to show: say so, show the others
            skipped.append(label)
            continue
        kd = _finite_prefix(log.t, log.q_d)
        t0 = float(log.t[0])
        out.append(
            _Run(
                label=label,
                node=f"rptc/{_slug(label, taken)}",
                robot_key=str(robot_key),
                lock_joints=None if lock is None else tuple(str(j) for j in lock),
                robot_options=_robot_options(log.meta.get("robot_options")),
                color=PALETTE[i % len(PALETTE)],
                t=np.asarray(log.t[:k], dtype=float) - t0,
                q=np.asarray(log.q[:k], dtype=float),
                q_d=np.asarray(log.q_d[:kd], dtype=float),
                note=_failure_note(log),
            )
        )
    if skipped:
        what = f"run(s) {', '.join(skipped)} diverged at t = 0 (no finite sample)"
        if not out:
            raise ResultError(f"nothing to show in '{d}': {what}")
        print(f"rptc-pin: note: {what}: not shown", file=sys.stderr)
    return out


def _failure_note(log: SimLog) -> str:
    """The legend's mark of a failed run ("diverged at t = … s"), or ""."""
    if not log.diverged:
        return ""
    t = log.meta.get("t_fail")
    return f"diverged at t = {t:.3g} s" if isinstance(t, (int, float)) else "diverged"


def playback_title(result_dir: str | Path) -> str:
    """The playback's title: the config's name (and its robots) from metrics.json, not the folder's."""
    d = Path(result_dir)
    try:
        metrics = json.loads((d / "metrics.json").read_text(encoding="utf-8"))
        name = str((metrics.get("config") or {}).get("name") or "")
        robots = list(
            dict.fromkeys(
                str(r.get("robot_name") or Path(str(r.get("robot", ""))).stem)
                for r in metrics.get("runs") or []
                if isinstance(r, dict)
            )
        )
    except (OSError, ValueError, AttributeError):
        name, robots = "", []
    robots = [r for r in robots if r and r != name]
    if not name:
        name = ", ".join(robots) or d.resolve().name
        robots = []
    return f"rptc-pin playback: {name}" + (f" ({', '.join(robots)})" if robots else "")


def _tool_point(model: pin.Model) -> tuple[int, np.ndarray]:
    """The traced end-effector point: (frame id, offset in that frame [m], (3,))."""
    last = model.njoints - 1
    fid = [i for i, f in enumerate(model.frames) if f.parentJoint == last][-1]
    frame = model.frames[fid]
    inertia = model.inertias[last]
    if (
        frame.type == pin.FrameType.BODY
        and frame.placement.isIdentity(1e-12)
        and inertia.mass > 0.0
        and np.linalg.norm(inertia.lever) > 1e-9
    ):
        return fid, np.array(inertia.lever)  # bare link frame at the joint: its COM
    return fid, np.zeros(3)


def _robot_options(x) -> dict:
    """The loader options a log records (JSON), as :func:`rptc_pin.model.robot.load_robot` takes them."""
    if not isinstance(x, dict):
        return {}
    keys = {
        "strict_inertia",
        "repair_inertia",
        "inertia_from_geometry",
        "package_dirs",
        "xacro_args",
        "gravity",
        "srdf",
    }
    out = {k: v for k, v in x.items() if k in keys}
    if "package_dirs" in out:
        out["package_dirs"] = tuple(str(d) for d in out["package_dirs"] or ())
    if "xacro_args" in out:
        out["xacro_args"] = {str(k): str(v) for k, v in (out["xacro_args"] or {}).items()}
    return out


def group_runs(
    runs: list[_Run],
    package_dirs: Sequence[str | Path] = (),
    allow_outside_meshes: bool = False,
    no_meshes: bool = False,
) -> list[_Group]:
    """Load each robot once and group the runs by robot, in order of first appearance; each
    robot's visual model by :func:`rptc_pin.playback.fallback.visual_model`."""
    groups: dict[tuple, _Group] = {}
    for run in runs:
        key = (run.robot_key, run.lock_joints, json.dumps(run.robot_options, sort_keys=True, default=str))
        if key not in groups:
            robot = load_robot(run.robot_key, lock_joints=run.lock_joints, **run.robot_options)
            fid, off = _tool_point(robot.model)
            visual = visual_model(
                robot, package_dirs=package_dirs, allow_outside_meshes=allow_outside_meshes, no_meshes=no_meshes
            )
            groups[key] = _Group(robot, visual, [], fid, off)
        group = groups[key]
        if run.q.shape[1] != group.robot.n:
            raise ResultError(
                f"run '{run.label}': its log has {run.q.shape[1]} joints but robot "
                f"'{run.robot_key}' has {group.robot.n}"
            )
        group.runs.append(run)
    return list(groups.values())


# --------------------------------------------------------------------------- kinematics


def _tool_positions(group: _Group, Q: np.ndarray) -> np.ndarray:
    """End-effector positions of the configurations Q (N, n), (N, 3) [m] in the robot base."""
    model = group.robot.model
    data = model.createData()
    out = np.empty((len(Q), 3))
    for k, q in enumerate(Q):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacement(model, data, group.tool_frame)
        out[k] = data.oMf[group.tool_frame].act(group.tool_offset)
    return out


def _decimate(n: int, m: int) -> np.ndarray:
    """At most m indices of range(n), evenly spread, first and last included."""
    if n <= m:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, m).round().astype(int))


def _group_points(group: _Group) -> np.ndarray:
    """Joint origins and end-effector points over the motion, (N, 3) [m], robot base frame."""
    model = group.robot.model
    data = model.createData()
    pts = []
    for run in group.runs:
        for Q in (run.q, run.q_d):
            for k in _decimate(len(Q), 60):
                pin.forwardKinematics(model, data, Q[k])
                pin.updateFramePlacement(model, data, group.tool_frame)
                pts.extend(data.oMi[j].translation.copy() for j in range(model.njoints))
                pts.append(data.oMf[group.tool_frame].act(group.tool_offset))
    return np.array(pts)


# --------------------------------------------------------------------------- layout and camera


@dataclass(frozen=True)
class _View:
    center: np.ndarray  # (3,) [m] world point put at the origin (the orbit centre)
    camera: np.ndarray  # (3,) [m] camera position relative to the centre, world z-up axes


def _bbox(points: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    return points.min(axis=0) - margin, points.max(axis=0) + margin


def _layout(groups: list[_Group]) -> _View:
    """Place the robots side by side and frame the camera on the whole motion."""
    local = [_group_points(g) for g in groups]
    allpts = np.vstack(local)
    ext = np.ptp(allpts, axis=0)
    size = float(max(ext.max(), 0.2))
    # View direction d (from the centre to the camera): planar motions are seen face-on.
    if ext[1] < 0.05 * size:  # motion in the x-z plane: look from -y
        d = np.array([0.25, -1.0, 0.3])
    elif ext[0] < 0.05 * size:  # motion in the y-z plane: look from +x
        d = np.array([1.0, 0.25, 0.3])
    else:
        d = np.array([1.0, -0.75, 0.55])
    d /= np.linalg.norm(d)
    right = np.cross(-d, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -d)

    margin = 0.08 * size + 0.05  # [m] room for link volumes around joint origins
    cursor = None  # [m] along `right`: where the next robot's box may start
    placed = []
    for g, pts in zip(groups, local, strict=True):
        lo, hi = _bbox(pts, margin)
        along = pts @ right  # (N,) [m]
        shift = 0.0 if cursor is None else cursor - (along.min() - margin)
        g.offset = shift * right
        cursor = shift + along.max() + margin + 0.15 * size
        placed.append(np.array([lo, hi]) + g.offset)
    lo = np.min([p[0] for p in placed], axis=0)
    hi = np.max([p[1] for p in placed], axis=0)
    center = 0.5 * (lo + hi)
    rel = np.vstack([pts + g.offset for g, pts in zip(groups, local, strict=True)]) - center  # (N, 3)
    # Closest camera distance along d at which every point, grown by the margin, is in view.
    depth = rel @ d + margin
    u = np.abs(rel @ right) + margin
    v = np.abs(rel @ up) + margin
    tan_v = np.tan(_VFOV / 2)
    tan_h = tan_v * _ASPECT
    dist = float(np.max(np.maximum(depth + v / tan_v, depth + u / tan_h)))
    return _View(center=center, camera=dist * d)


def _translation(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _apply_view(vis: meshcat.Visualizer, view: _View) -> None:
    shift = _translation(-view.center)
    vis["rptc"].set_transform(shift)
    vis["/Grid"].set_transform(shift)
    vis["/Axes"].set_transform(shift)
    x, y, z = (float(c) for c in view.camera)
    # The camera lives in meshcat's y-up "rotated" frame: world (x, y, z) is (x, z, -y) there.
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])
    vis["/Background"].set_property("top_color", _BACKGROUND[0])
    vis["/Background"].set_property("bottom_color", _BACKGROUND[1])


# --------------------------------------------------------------------------- scene


def _is_mesh_file(geometry_object: pin.GeometryObject) -> bool:
    shape = getattr(_pin_mv, "coal", None)
    if shape is not None and isinstance(geometry_object.geometry, shape.ShapeBase):
        return False
    return _pin_mv.hasMeshFileInfo(geometry_object)


class _MeshFileGeometry(mg.MeshGeometry):
    """A mesh file drawn with the material it is given (meshcat's ``_meshfile_geometry``)."""

    def lower(self, object_data):
        data = super().lower(object_data)
        data["type"] = "_meshfile_geometry"
        return data


def _ghost_material(color: int, opacity: float) -> mg.MeshPhongMaterial:
    """Translucent, and drawn just behind coincident surfaces: where a ghost has the same pose
    as the solid robot the solid one shows, elsewhere the ghost (no depth fighting)."""
    return mg.MeshPhongMaterial(
        color=color,
        transparent=True,
        opacity=opacity,
        depthWrite=False,
        polygonOffset=True,
        polygonOffsetFactor=2,
        polygonOffsetUnits=2,
    )


class _RunVisualizer(MeshcatVisualizer):
    """Pinocchio's MeshcatVisualizer for one run, optionally a tinted ghost.

    A ghost's geometry is Pinocchio's (primitives, meshes), drawn with a plain translucent
    material of the run colour; DAE meshes are sent as plain mesh geometry so that this
    material applies (Pinocchio's DAE loader keeps the file's materials). In an HTML export a
    ghost reuses the meshes already embedded for ``instance_of`` instead of embedding them
    again (``RecordingWindow.add_instance``).
    """

    def __init__(self, model, visual_model, *, ghost=None, instance_of=None, recorder=None):
        super().__init__(model, None, visual_model)
        self._ghost = ghost  # (color 0xRRGGBB, opacity) or None
        self._instance_of = instance_of
        self._recorder = recorder

    def loadMeshFromFile(self, geometry_object):
        suffix = Path(geometry_object.meshPath).suffix.lower()
        if self._ghost is not None and suffix == ".dae":
            with open(geometry_object.meshPath, encoding="utf-8", errors="replace") as f:
                return _MeshFileGeometry(f.read(), "dae")
        return super().loadMeshFromFile(geometry_object)

    def loadViewerGeometryObject(self, geometry_object, geometry_type, color=None):
        if self._ghost is None or geometry_type != pin.GeometryType.VISUAL:
            return super().loadViewerGeometryObject(geometry_object, geometry_type, color)
        node = self.viewer[self.getViewerNodeName(geometry_object, geometry_type)]
        src_viz = self._instance_of
        if src_viz is not None and self._recorder is not None and _is_mesh_file(geometry_object):
            src = src_viz.viewer[src_viz.getViewerNodeName(geometry_object, geometry_type)]
            if self._recorder.has_object(src.path.lower()):
                self._recorder.add_instance(src.path.lower(), node.path.lower(), *self._ghost)
                return None
        if _is_mesh_file(geometry_object):
            obj = self.loadMeshFromFile(geometry_object)
        else:
            obj = self.loadPrimitive(geometry_object)
        if obj is None:  # Pinocchio has warned
            return None
        if isinstance(obj, mg.Object):
            node.set_object(obj)
        else:
            node.set_object(obj, _ghost_material(*self._ghost))
        return None


@dataclass
class Scene:
    groups: list[_Group]
    visualizers: dict[str, _RunVisualizer]  # by run label


def _line(points: np.ndarray, color: int) -> mg.Line:
    return mg.Line(
        mg.PointsGeometry(np.ascontiguousarray(points.T, dtype=np.float32)),
        mg.LineBasicMaterial(color=color),
    )


def build_scene(vis: meshcat.Visualizer, groups: list[_Group], recorder=None) -> Scene:
    """Create every object: robots, traces, desired paths, camera. Nothing moves yet."""
    vis["rptc"].delete()
    view = _layout(groups)
    _apply_view(vis, view)
    visualizers: dict[str, _RunVisualizer] = {}
    for g in groups:
        primary = None
        desired_drawn: list[np.ndarray] = []
        for run in g.runs:
            ghost = None if primary is None else (run.color, GHOST_OPACITY)
            viz = _RunVisualizer(
                g.robot.model,
                g.visual_model,
                ghost=ghost,
                instance_of=primary if recorder is not None else None,
                recorder=recorder,
            )
            viz.initViewer(viewer=vis)
            viz.loadViewerModel(rootNodeName=run.node)
            vis[run.node].set_transform(_translation(g.offset))
            viz.display(run.q[0])
            visualizers[run.label] = viz
            if primary is None:
                primary = viz

            idx = _decimate(len(run.q), TRACE_POINTS)
            vis[f"{run.node}/ee_trace"].set_object(_line(_tool_positions(g, run.q[idx]), run.color))
            if len(run.q_d) and not any(
                len(p) == len(run.q_d) and np.allclose(p, run.q_d, atol=1e-9) for p in desired_drawn
            ):
                desired_drawn.append(run.q_d)
                idx = _decimate(len(run.q_d), TRACE_POINTS)
                node = f"rptc/desired/{run.node.split('/', 1)[1]}"
                vis[node].set_object(_line(_tool_positions(g, run.q_d[idx]), DESIRED_COLOR))
                vis[node].set_transform(_translation(g.offset))
    return Scene(groups, visualizers)


def legend(groups: list[_Group]) -> tuple[list[LegendEntry], list[str]]:
    entries, notes = [], []
    for g in groups:
        for i, run in enumerate(g.runs):
            how = "solid robot" if i == 0 else "ghost"
            mark = f", {run.note}" if run.note else ""
            entries.append(LegendEntry(run.color, f"{run.label} ({g.robot.name}, {how}{mark})"))
    entries.append(LegendEntry(DESIRED_COLOR, "desired end-effector path"))
    if len(groups) > 1:
        notes.append("robots side by side: " + ", ".join(g.robot.name for g in groups))
    return entries, notes
