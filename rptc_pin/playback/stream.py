"""Showing a built scene's motion in real time (shared by the CLI's live playback and the
Jupyter handle), and how long to wait for a meshcat server."""

from __future__ import annotations

import threading
import time

from .scene import Scene

__all__: list[str] = []

SERVER_TIMEOUT = 20.0  # [s] to start or reach a meshcat server


def stream_motion(scene: Scene, speed: float, fps: float, loop: bool, stop: threading.Event | None = None) -> int:
    """Show the motion in real time × speed; returns the number of frames shown.

    Frame k is due at wall time k / fps after the start and shows log time k·speed / fps;
    frames that are already late are skipped, so the motion keeps its real pace. ``stop``
    (the Jupyter handle's) ends the playback at the next frame once it is set.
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
            delay = max(0.0, start + k * period - time.perf_counter())  # [s]
            if stop is None:
                time.sleep(delay)
            elif stop.wait(delay):
                return shown
        if not loop or (stop is not None and stop.is_set()):
            return shown
