"""The offline playback: the scene and the whole motion as one self-contained HTML file.

:func:`export_html` records the scene of :mod:`.scene` and the motion as a meshcat animation
in an in-process :class:`~rptc_pin.playback.html_export.RecordingWindow` and writes one HTML file that
opens from ``file://`` with no server and no network (see :mod:`rptc_pin.playback.html_export`).
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from pathlib import Path

import meshcat
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation

from ..errors import ConfigError, ResultError
from ..scenario.outdir import atomic_write
from .html_export import RecordingWindow
from .scene import Scene, build_scene, group_runs, legend, load_runs, playback_title

__all__ = ["export_html"]

# --------------------------------------------------------------------------- offline export


def _frames(duration: float, fps: float) -> list[float]:
    """Animation frames 0, 1, 2, … (time = frame / fps) and a last one at the duration."""
    n = int(np.floor(duration * fps + 1e-9))
    frames: list[float] = list(range(n + 1))
    if duration * fps - n > 1e-6:
        frames.append(duration * fps)
    return frames


def _record_animation(vis: meshcat.Visualizer, scene: Scene, fps: float) -> Animation:
    """Key every visual of every run at each frame (time = frame / fps)."""
    anim = Animation(default_framerate=fps)
    for g in scene.groups:
        model, geoms = g.robot.model, g.visual_model
        for run in g.runs:
            viz = scene.visualizers[run.label]
            data, gdata = model.createData(), geoms.createData()
            names = [viz.getViewerNodeName(o, pin.GeometryType.VISUAL) for o in geoms.geometryObjects]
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


def _check_target(path: Path, *, replace: bool) -> None:
    """Refuse to write over anything but a regular file, and over a file unless ``replace``."""
    if not (path.exists() or path.is_symlink()):
        return
    if path.is_symlink() or not path.is_file():
        raise ResultError(f"'{path}' exists and is not a regular file: choose another --out")
    if not replace:
        raise ResultError(f"'{path}' exists; pass --force to replace it, or choose another --out")


def export_html(
    result_dir: str | Path,
    runs: Sequence[str] | None = None,
    out: str | Path | None = None,
    fps: float = 30,
    *,
    package_dirs: Sequence[str | Path] = (),
    allow_outside_meshes: bool = False,
    no_meshes: bool = False,
    force: bool = False,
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
        package_dirs: extra folders holding the robots' packages (see :mod:`rptc_pin.model.meshes`).
        allow_outside_meshes: read meshes outside the robots' package roots too.
        no_meshes: draw every robot from its kinematics, reading no mesh
            (:mod:`rptc_pin.playback.fallback`; a missing mesh is drawn so anyway, with a notice).
        force: replace an existing ``out`` (the default ``playback.html`` of the result is
            always replaced); something that is not a regular file is never replaced.

    Returns:
        The path written.

    Raises:
        ResultError: the directory, its metrics.json or a log is missing or unreadable, or a
            run label is unknown.
        RobotLoadError: a run's robot cannot be loaded.
        ConfigError: ``fps`` is out of range.
        ResultError: ``out`` exists and ``force`` is not given, or it is not a regular file.
    """
    if not (np.isfinite(fps) and 1 <= fps <= 120):
        raise ConfigError(f"fps must be in [1, 120], got {fps}")
    path = Path(out) if out is not None else Path(result_dir) / "playback.html"
    _check_target(path, replace=force or out is None)
    groups = group_runs(load_runs(result_dir, runs), package_dirs, allow_outside_meshes, no_meshes)
    recorder = RecordingWindow(title=playback_title(result_dir))
    recorder.legend, recorder.notes = legend(groups)
    with contextlib.redirect_stdout(io.StringIO()):
        vis = meshcat.Visualizer(window=recorder)
    scene = build_scene(vis, groups, recorder)
    vis.set_animation(_record_animation(vis, scene, float(fps)), play=True, repetitions=1)
    with atomic_write(path) as fh:
        fh.write(vis.static_html())
    return path
