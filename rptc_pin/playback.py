"""Playback of a result directory in meshcat: live through a server, or as one HTML file.

A result directory (written by ``rptc-pin run``) holds ``metrics.json`` and one log
``<label>.npz`` per run. Both entry points show the chosen runs together:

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

:func:`play` streams the logged motion to a meshcat server in real time (or ``speed`` times
faster), decimated to ``fps`` frames per second. :func:`export_html` records the same scene and
the whole motion as a meshcat animation and writes one HTML file that opens from ``file://``
with no server and no network (see :mod:`rptc_pin.html_export`).

With the environment variable ``RPTC_HEADLESS=1`` nothing opens a browser or waits for one.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import selectors
import subprocess
import sys
import time
import webbrowser
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import zmq
from meshcat.animation import Animation
from pinocchio.visualize import MeshcatVisualizer
from pinocchio.visualize import meshcat_visualizer as _pin_mv

from .errors import ConfigError, ResultError, RptcError
from .html_export import LegendEntry, RecordingWindow
from .log import SimLog
from .robot import Robot, load_robot

__all__ = ["export_html", "play"]

#: Run colours, in run order (0xRRGGBB; matplotlib's tab10).
PALETTE = (0x1F77B4, 0xD62728, 0x2CA02C, 0x9467BD, 0xFF7F0E, 0x8C564B, 0xE377C2, 0x17BECF)
DESIRED_COLOR = 0x222222
GHOST_OPACITY = 0.35
TRACE_POINTS = 2000  # at most this many points per end-effector line
_BACKGROUND = ([0.98, 0.98, 0.99], [0.72, 0.76, 0.82])  # top, bottom RGB in [0, 1]
_VFOV = np.deg2rad(75.0)  # meshcat's default camera
_ASPECT = 4.0 / 3.0  # the view is framed for this width/height ratio
_SERVER_TIMEOUT = 20.0  # [s] to start or reach a meshcat server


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


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _slug(label: str, taken: set[str]) -> str:
    base = re.sub(r"[^A-Za-z0-9_.\-]", "_", label) or "run"
    slug, k = base, 2
    while slug in taken:
        slug, k = f"{base}_{k}", k + 1
    taken.add(slug)
    return slug


def _finite_prefix(*arrays: np.ndarray) -> int:
    ok = np.ones(len(arrays[0]), dtype=bool)
    for a in arrays:
        ok &= np.all(np.isfinite(a.reshape(len(a), -1)), axis=1)
    return len(ok) if ok.all() else int(np.argmin(ok))


def _load_runs(result_dir: str | Path, runs: Sequence[str] | str | None) -> list[_Run]:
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
        raise ResultError(f"'{mpath}' is unreadable: {_one_line(exc)}") from None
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
            raise ResultError(
                f"unknown run label(s) {', '.join(unknown)} in '{d}' (runs: {', '.join(by_label)})"
            )
        if not chosen:
            raise ResultError(f"no run selected in '{d}'")

    out: list[_Run] = []
    taken: set[str] = {"desired"}  # rptc/desired holds the desired paths
    for i, label in enumerate(chosen):
        log = SimLog.load(d / f"{label}.npz")
        robot_key = log.meta.get("robot") or by_label[label].get("robot")
        if not robot_key:
            raise ResultError(f"run '{label}': neither its log nor metrics.json names its robot")
        lock = log.meta.get("lock_joints", by_label[label].get("lock_joints"))
        k = _finite_prefix(log.t, log.q)
        if k == 0:
            raise ResultError(f"run '{label}': its log has no finite sample to show")
        kd = _finite_prefix(log.t, log.q_d)
        t0 = float(log.t[0])
        out.append(
            _Run(
                label=label,
                node=f"rptc/{_slug(label, taken)}",
                robot_key=str(robot_key),
                lock_joints=None if lock is None else tuple(str(j) for j in lock),
                color=PALETTE[i % len(PALETTE)],
                t=np.asarray(log.t[:k], dtype=float) - t0,
                q=np.asarray(log.q[:k], dtype=float),
                q_d=np.asarray(log.q_d[:kd], dtype=float),
            )
        )
    return out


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


def _group_runs(
    runs: list[_Run], package_dirs: Sequence[str | Path] = (), allow_outside_meshes: bool = False
) -> list[_Group]:
    """Load each robot once and group the runs by robot, in order of first appearance."""
    groups: dict[tuple, _Group] = {}
    for run in runs:
        key = (run.robot_key, run.lock_joints)
        if key not in groups:
            robot = load_robot(run.robot_key, lock_joints=run.lock_joints)
            fid, off = _tool_point(robot.model)
            visual = robot.build_visual_model(package_dirs=package_dirs, allow_outside_meshes=allow_outside_meshes)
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
    rel = (
        np.vstack([pts + g.offset for g, pts in zip(groups, local, strict=True)]) - center
    )  # (N, 3)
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
class _Scene:
    groups: list[_Group]
    visualizers: dict[str, _RunVisualizer]  # by run label


def _line(points: np.ndarray, color: int) -> mg.Line:
    return mg.Line(
        mg.PointsGeometry(np.ascontiguousarray(points.T, dtype=np.float32)),
        mg.LineBasicMaterial(color=color),
    )


def _build_scene(vis: meshcat.Visualizer, groups: list[_Group], recorder=None) -> _Scene:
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
    return _Scene(groups, visualizers)


def _legend(groups: list[_Group]) -> tuple[list[LegendEntry], list[str]]:
    entries, notes = [], []
    for g in groups:
        for i, run in enumerate(g.runs):
            how = "solid robot" if i == 0 else "ghost"
            entries.append(LegendEntry(run.color, f"{run.label} ({g.robot.name}, {how})"))
    entries.append(LegendEntry(DESIRED_COLOR, "desired end-effector path"))
    if len(groups) > 1:
        notes.append("robots side by side: " + ", ".join(g.robot.name for g in groups))
    return entries, notes


# --------------------------------------------------------------------------- offline export


def _frames(duration: float, fps: float) -> list[float]:
    """Animation frames 0, 1, 2, … (time = frame / fps) and a last one at the duration."""
    n = int(np.floor(duration * fps + 1e-9))
    frames: list[float] = list(range(n + 1))
    if duration * fps - n > 1e-6:
        frames.append(duration * fps)
    return frames


def _record_animation(vis: meshcat.Visualizer, scene: _Scene, fps: float) -> Animation:
    """Key every visual of every run at each frame (time = frame / fps)."""
    anim = Animation(default_framerate=fps)
    for g in scene.groups:
        model, geoms = g.robot.model, g.visual_model
        for run in g.runs:
            viz = scene.visualizers[run.label]
            data, gdata = model.createData(), geoms.createData()
            names = [
                viz.getViewerNodeName(o, pin.GeometryType.VISUAL) for o in geoms.geometryObjects
            ]
            frames = _frames(run.duration, fps)
            Q = run.q_at(np.array(frames, dtype=float) / fps)  # (F, n)
            for k, q in zip(frames, Q, strict=True):
                pin.forwardKinematics(model, data, q)
                pin.updateGeometryPlacements(model, data, geoms, gdata)
                frame = anim.at_frame(vis, k)
                for gid, name in enumerate(names):
                    # What AnimationFrameVisualizer.set_transform keys, from the unscaled
                    # pose (the mesh scale set by display() stays): position and quaternion
                    # [x, y, z, w].
                    M = gdata.oMg[gid]
                    node = frame[name]
                    node.set_property("position", "vector3", M.translation.tolist())
                    quat = pin.Quaternion(M.rotation).coeffs().tolist()
                    node.set_property("quaternion", "quaternion", quat)
    return anim


def export_html(
    result_dir: str | Path,
    runs: Sequence[str] | None = None,
    out: str | Path | None = None,
    fps: float = 30,
    *,
    package_dirs: Sequence[str | Path] = (),
    allow_outside_meshes: bool = False,
) -> Path:
    """Write the runs' playback as one self-contained HTML file (no server, no network).

    The file holds meshcat's viewer, every robot's meshes (each mesh once, however many runs
    show it), the end-effector traces and desired paths, and a meshcat animation of the
    whole motion at its real duration, ``fps`` frames per second (the viewer's Animations
    panel plays, pauses and scrubs it). Runs on different robots are laid out side by side.

    Args:
        result_dir: a result directory (``metrics.json`` and ``<label>.npz`` per run).
        runs: labels of the runs to show, in this order; default all, in metrics order.
        out: the file to write; default ``<result_dir>/playback.html``.
        fps: animation frames per second, in [1, 120] (30 to 60 is smooth).
        package_dirs: extra folders holding the robots' packages (see :mod:`rptc_pin.meshes`).
        allow_outside_meshes: read meshes outside the robots' package roots too.

    Returns:
        The path written.

    Raises:
        ResultError: the directory, its metrics.json or a log is missing or unreadable, or a
            run label is unknown.
        RobotLoadError: a run's robot cannot be loaded.
        ConfigError: ``fps`` is out of range.
    """
    if not (np.isfinite(fps) and 1 <= fps <= 120):
        raise ConfigError(f"fps must be in [1, 120], got {fps}")
    groups = _group_runs(_load_runs(result_dir, runs), package_dirs, allow_outside_meshes)
    recorder = RecordingWindow(title=f"rptc-pin playback: {Path(result_dir).resolve().name}")
    recorder.legend, recorder.notes = _legend(groups)
    with contextlib.redirect_stdout(io.StringIO()):
        vis = meshcat.Visualizer(window=recorder)
    scene = _build_scene(vis, groups, recorder)
    vis.set_animation(_record_animation(vis, scene, float(fps)), play=True, repetitions=1)
    path = Path(out) if out is not None else Path(result_dir) / "playback.html"
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(vis.static_html(), encoding="utf-8")
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ResultError(f"cannot write '{path}': {_one_line(exc)}") from None
    return path


# --------------------------------------------------------------------------- live playback

# The meshcat server of meshcat 0.3.2, with three changes: its web server listens on the
# loopback interface only (meshcat-server listens on every interface); its reply to "wait"
# goes through the ZMQ stream (meshcat sends it on the raw socket from a timer, which can
# swallow the next request's edge-triggered event and stall the server for good); a browser
# that has just closed is dropped instead of raising inside the command handler. It exits
# by itself when the process that started it dies, however that dies.
_SERVER_CODE = """
import os, sys, threading, time
import tornado.web
from tornado.websocket import WebSocketClosedError
from meshcat.servers import zmqserver

_listen = tornado.web.Application.listen
def _loopback_listen(self, port, address="127.0.0.1", **kwargs):
    return _listen(self, port, address=address, **kwargs)
tornado.web.Application.listen = _loopback_listen

def _wait_for_websockets(self):
    if self.websocket_pool:
        self.zmq_stream.send(b"ok")
    else:
        self.ioloop.call_later(0.1, self.wait_for_websockets)
zmqserver.ZMQWebSocketBridge.wait_for_websockets = _wait_for_websockets

def _forward_to_websockets(self, frames):
    for websocket in list(self.websocket_pool):
        try:
            websocket.write_message(frames[2], binary=True)
        except WebSocketClosedError:
            self.websocket_pool.discard(websocket)
zmqserver.ZMQWebSocketBridge.forward_to_websockets = _forward_to_websockets

_parent = os.getppid()
def _watch_parent():
    while os.getppid() == _parent:
        time.sleep(0.5)
    os._exit(0)
threading.Thread(target=_watch_parent, daemon=True).start()

sys.argv = ["meshcat-server"]
zmqserver.main()
"""


class _Server:
    """A meshcat server subprocess on 127.0.0.1, started and stopped by rptc-pin."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_CODE],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            bufsize=0,  # unbuffered: each readline() below matches one select()
            start_new_session=True,  # Ctrl-C in the terminal reaches us, and we stop it
        )
        try:
            self.zmq_url, self.web_url = self._read_urls()
        except BaseException:
            self.stop()
            raise

    def _read_urls(self) -> tuple[str, str]:
        found: dict[str, str] = {}
        deadline = time.monotonic() + _SERVER_TIMEOUT
        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            while len(found) < 2:
                left = deadline - time.monotonic()
                if left <= 0 or not sel.select(left):
                    raise RptcError(
                        f"the meshcat server did not start within {_SERVER_TIMEOUT:g} s"
                    )
                line = self.proc.stdout.readline().decode("utf-8", "replace").strip()
                if not line and self.proc.poll() is not None:
                    raise RptcError(
                        f"the meshcat server exited at start (code {self.proc.returncode})"
                    )
                key, _, value = line.partition("=")
                if key in ("zmq_url", "web_url"):
                    found[key] = value
        return found["zmq_url"], found["web_url"]

    def stop(self) -> None:
        """Terminate the server and reap it (idempotent)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()


def _check_server(zmq_url: str) -> None:
    """Fail fast (instead of hanging) when nothing answers at zmq_url."""
    sock = zmq.Context.instance().socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, int(_SERVER_TIMEOUT * 1000))
    try:
        sock.connect(zmq_url)
        sock.send(b"url")
        sock.recv()
    except zmq.ZMQError as exc:
        raise RptcError(f"no meshcat server answers at {zmq_url}: {_one_line(exc)}") from None
    finally:
        sock.close()


def _wait_for_browser(sock) -> None:
    """Block until a browser shows the server's page (meshcat's "wait" request)."""
    sock.send(b"wait")
    while True:
        try:
            sock.recv()  # a REQ socket may retry recv after a timeout
            return
        except zmq.Again:
            continue


def _headless() -> bool:
    return os.environ.get("RPTC_HEADLESS", "").strip().lower() not in ("", "0", "false", "no")


def _stream(scene: _Scene, speed: float, fps: float, loop: bool) -> int:
    """Show the motion in real time × speed; returns the number of frames shown.

    Frame k is due at wall time k / fps after the start and shows log time k·speed / fps;
    frames that are already late are skipped, so the motion keeps its real pace.
    """
    duration = max(run.duration for g in scene.groups for run in g.runs)  # [s]
    period = 1.0 / fps  # [s] wall time between frames
    shown = 0
    while True:
        start = time.perf_counter()
        k = 0
        while True:
            tau = min(k * period * speed, duration)  # [s] log time
            for g in scene.groups:
                for run in g.runs:
                    scene.visualizers[run.label].display(run.q_at(tau))
            shown += 1
            if tau >= duration:
                break
            k = max(k + 1, int((time.perf_counter() - start) / period) + 1)
            time.sleep(max(0.0, start + k * period - time.perf_counter()))
        if not loop:
            return shown


def play(
    result_dir: str | Path,
    runs: Sequence[str] | None = None,
    speed: float = 1.0,
    zmq_url: str | None = None,
    open_browser: bool = False,
    loop: bool = False,
    *,
    fps: float = 30,
    keep_alive: bool | None = None,
    package_dirs: Sequence[str | Path] = (),
    allow_outside_meshes: bool = False,
) -> str:
    """Play the runs of a result directory in a meshcat viewer, live.

    Starts a meshcat server on 127.0.0.1 (or connects to the one at ``zmq_url``), prints its
    URL, draws every run's robot (the first run of each robot solid, the others as coloured
    ghosts), end-effector traces and desired paths, then plays the logged motion in real time
    × ``speed`` at ``fps`` frames per second.

    Unless ``RPTC_HEADLESS=1``: a server that ``play`` started waits for a browser to connect
    to the URL before the motion starts (``open_browser`` opens one) and stays up after it until
    Ctrl-C (see ``keep_alive``); with ``zmq_url`` (your own server, whose page you have open)
    the motion starts at once. With ``RPTC_HEADLESS=1`` it never opens, waits for or blocks on
    anything: it plays once (``loop`` is ignored) and stops the server it started.

    Args:
        result_dir: a result directory (``metrics.json`` and ``<label>.npz`` per run).
        runs: labels of the runs to show; default all.
        speed: playback speed, > 0 (1 is real time, 2 twice as fast).
        zmq_url: a running meshcat server's ZeroMQ URL (``tcp://127.0.0.1:6000``); default
            start one, and stop it at the end.
        open_browser: open the viewer in the default web browser.
        loop: play again and again until Ctrl-C.
        fps: frames per second sent to the viewer, in [1, 120].
        keep_alive: keep a server that ``play`` started running after the motion, until
            Ctrl-C; default True unless headless.
        package_dirs: extra folders holding the robots' packages (see :mod:`rptc_pin.meshes`).
        allow_outside_meshes: read meshes outside the robots' package roots too.

    Returns:
        The viewer's URL.

    Raises:
        ResultError: the directory, its metrics.json or a log is missing, or a run label is
            unknown.
        RobotLoadError: a run's robot cannot be loaded.
        ConfigError: ``speed`` or ``fps`` is out of range.
        RptcError: the meshcat server cannot be started or reached.
    """
    if not (np.isfinite(speed) and speed > 0):
        raise ConfigError(f"speed must be > 0, got {speed}")
    if not (np.isfinite(fps) and 1 <= fps <= 120):
        raise ConfigError(f"fps must be in [1, 120], got {fps}")
    headless = _headless()
    groups = _group_runs(_load_runs(result_dir, runs), package_dirs, allow_outside_meshes)

    server = None
    vis = None
    url = ""
    try:
        if zmq_url is None:
            server = _Server()
            zmq_url = server.zmq_url
        else:
            _check_server(zmq_url)
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL its own way
            vis = meshcat.Visualizer(zmq_url=zmq_url)
        sock = vis.window.zmq_socket
        sock.setsockopt(zmq.RCVTIMEO, int(_SERVER_TIMEOUT * 1000))
        sock.setsockopt(zmq.LINGER, 0)
        url = vis.url()
        print(f"meshcat viewer: {url}", flush=True)
        scene = _build_scene(vis, groups)
        for g in groups:
            for i, run in enumerate(g.runs):
                how = "solid robot" if i == 0 else "ghost"
                print(f"  {run.label}: {g.robot.name}, {how}, trace #{run.color:06x}", flush=True)
        if not headless and server is not None:
            if open_browser:
                webbrowser.open(url, new=2)
            print("waiting for a browser to connect (Ctrl-C to stop) ...", flush=True)
            _wait_for_browser(sock)
        elif not headless and open_browser:
            webbrowser.open(url, new=2)
        _stream(scene, float(speed), float(fps), loop and not headless)
        if keep_alive is None:
            keep_alive = not headless
        if server is not None and keep_alive and not headless:
            print("playback finished; the viewer stays up until Ctrl-C", flush=True)
            while server.proc.poll() is None:
                time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    except zmq.Again:
        raise RptcError(
            f"the meshcat server at {zmq_url} stopped answering (no reply in {_SERVER_TIMEOUT:g} s)"
        ) from None
    finally:
        if vis is not None:
            vis.window.zmq_socket.close(linger=0)
        if server is not None:
            server.stop()
    return url
