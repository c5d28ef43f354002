"""Playback of a result directory in meshcat: live through a server, or as one HTML file.

A result directory (written by ``rptc-pin run``) holds ``metrics.json`` and one log
``<label>.npz`` per run. Both entry points show the chosen runs together, in the scene of
:mod:`.scene` (each run's robot, ghosts for the further runs of a robot, end-effector traces,
desired paths, robots side by side, the camera framed on the motion):

* :func:`play` (:mod:`.live`) streams the logged motion to a meshcat server in real time;
* :func:`export_html` (:mod:`.html`) writes the scene and the whole motion as a meshcat
  animation in one HTML file that opens from ``file://`` with no server and no network.

In a Jupyter kernel :func:`play` shows the viewer in the cell and returns a
:class:`LivePlayback` at once (:mod:`.jupyter`); :func:`inline_html` shows an exported file in
the cell. With the environment variable ``RPTC_HEADLESS=1`` nothing opens a browser or waits
for one.
"""

from __future__ import annotations

from .html import export_html
from .jupyter import LivePlayback, inline_html
from .live import play
from .scene import DESIRED_COLOR, GHOST_OPACITY, PALETTE, TRACE_POINTS, playback_title

__all__ = [
    "DESIRED_COLOR",
    "GHOST_OPACITY",
    "PALETTE",
    "TRACE_POINTS",
    "LivePlayback",
    "export_html",
    "inline_html",
    "play",
    "playback_title",
]
