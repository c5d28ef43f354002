"""Playback inside a Jupyter kernel: the viewer in the cell, the motion on a background thread.

A Jupyter cell that blocks shows nothing until it returns, so in a kernel :func:`~.live.play`
must not wait for a browser or for the motion. It shows the live meshcat viewer in the cell's
output (an iframe on the local meshcat server, as Pinocchio's ``MeshcatVisualizer`` does with
``viewer.jupyter_cell()``) and returns a :class:`LivePlayback` at once; a background thread
waits until a viewer has connected to a server that ``play`` started (so the motion is not
played to nobody), then sends the frames. The handle replays, stops and reports.

:func:`inline_html` is the static alternative: it shows a file written by
:func:`~.html.export_html` in the cell's output, with no server, so it outlives the kernel.
"""

from __future__ import annotations

import html
import math
import sys
import threading
from pathlib import Path

import zmq

from ..errors import ConfigError, ResultError, RptcError
from .scene import Scene, one_line
from .stream import SERVER_TIMEOUT, stream_motion

__all__ = ["LivePlayback", "in_jupyter_kernel", "inline_html"]

VIEWER_HEIGHT = 450  # [px] of the viewer in the cell's output


def in_jupyter_kernel() -> bool:
    """True inside a Jupyter kernel (ipykernel), False in a terminal, a script or terminal IPython."""
    ipython = sys.modules.get("IPython")  # never imported here: a kernel has imported it
    shell = ipython.get_ipython() if ipython is not None else None
    if shell is None:
        return False
    return type(shell).__name__ == "ZMQInteractiveShell" or "IPKernelApp" in getattr(shell, "config", {})


def _await_viewer(sock: zmq.Socket, halt: threading.Event) -> bool:
    """Block until a browser shows the server's page (meshcat's "wait"); False if halted first."""
    sock.send(b"wait")
    while not halt.is_set():
        if sock.poll(200, zmq.POLLIN):  # [ms]
            sock.recv()
            return True
    return False


class LivePlayback:
    """A live playback in a Jupyter kernel, returned by :func:`~.live.play` there.

    The viewer is the iframe in the output of the cell that called ``play``. The motion plays
    on a background thread: once a browser shows the viewer (for a server that ``play``
    started; at once on your own ``zmq_url``), in real time × ``speed``. The server that
    ``play`` started stays up until :meth:`stop` or the end of the kernel (unless
    ``keep_alive=False``: then it stops after the motion).

    Attributes:
        url: the viewer's URL.
        speed: the playback speed of the current or next playback.
        error: the one-line reason the background thread stopped early, or None.
    """

    def __init__(
        self,
        scene: Scene,
        vis,
        server: object | None,  # live._Server (the server play started), or None
        *,
        speed: float,
        fps: float,
        loop: bool,
        keep_alive: bool,
    ) -> None:
        self.url: str = vis.url()
        self.speed = float(speed)
        self.error: str | None = None
        self._scene, self._vis, self._server = scene, vis, server
        self._fps, self._loop, self._keep_alive = float(fps), bool(loop), bool(keep_alive)
        self._viewer_seen = server is None  # your own server: its page is open already
        self._halt = threading.Event()
        self._lock = threading.Lock()
        self._released = False
        self._thread: threading.Thread | None = None

    def show(self, height: int = VIEWER_HEIGHT) -> None:
        """Display the live viewer (an iframe on the meshcat server) in the current cell's output.

        The HTML of meshcat's ``Visualizer.jupyter_cell``, built from the stored URL: asking the
        server for it would use the connection that the background thread owns.
        """
        from IPython.display import HTML, display

        display(
            HTML(
                f'<div style="height: {int(height)}px; width: 100%; resize: both; overflow: hidden">'
                f'<iframe src="{html.escape(self.url)}" style="width: 100%; height: 100%; border: none">'
                "</iframe></div>"
            )
        )

    def _run(self) -> None:
        try:
            if not self._viewer_seen:
                if not _await_viewer(self._vis.window.zmq_socket, self._halt):
                    return
                self._viewer_seen = True
            stream_motion(self._scene, self.speed, self._fps, self._loop, stop=self._halt)
        except zmq.Again:
            self.error = f"the meshcat server stopped answering (no reply in {SERVER_TIMEOUT:g} s)"
        except (zmq.ZMQError, RptcError) as exc:
            self.error = one_line(exc)
        if self.error is not None:
            print(f"rptc-pin: live playback stopped: {self.error}", file=sys.stderr, flush=True)
            self._release()
        elif not self._keep_alive and not self._halt.is_set():
            self._release()

    def _start(self) -> None:
        self._halt.clear()
        self._thread = threading.Thread(target=self._run, name="rptc-pin live playback", daemon=True)
        self._thread.start()

    def replay(self, speed: float | None = None) -> None:
        """Play the motion again from its start (at ``speed`` if given); returns at once.

        While the playback still waits for a viewer to connect, only the speed changes: the
        motion starts from the beginning when the viewer connects.
        """
        if speed is not None:
            if not (math.isfinite(speed) and speed > 0):
                raise ConfigError(f"speed must be > 0, got {speed}")
            self.speed = float(speed)
        if not self._viewer_seen and self.running:
            return
        self._halt.set()  # the current playback ends at its next frame
        if self._thread is not None:
            self._thread.join()  # (not under the lock: a failing thread takes it to release)
        if self._released:
            raise RptcError("this playback was stopped (its server is gone); call play() again")
        self._start()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the motion has played to its end (or ``timeout`` [s]); True if it has."""
        if self._thread is not None:
            self._thread.join(timeout)
        return not self.running

    def stop(self) -> None:
        """Stop the motion and the meshcat server that ``play`` started (idempotent)."""
        self._halt.set()
        if self._thread is not None:
            self._thread.join()
        self._release()

    def _release(self) -> None:
        """Close the connection and stop the server that ``play`` started (once)."""
        with self._lock:
            if self._released:
                return
            self._released = True
        self._vis.window.zmq_socket.close(linger=0)
        if self._server is not None:
            self._server.stop()

    @property
    def running(self) -> bool:
        """True while the background thread waits for a viewer or plays."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def state(self) -> str:
        """'waiting for a viewer', 'playing', 'finished' or 'stopped'."""
        if self._released:
            return "stopped"
        if self.running:
            return "playing" if self._viewer_seen else "waiting for a viewer"
        return "finished"

    def __repr__(self) -> str:
        return f"<LivePlayback {self.url} {self.state}, speed {self.speed:g}>"


def inline_html(path: str | Path, height: int = VIEWER_HEIGHT):
    """The file written by :func:`~.html.export_html`, for ``display()`` in a notebook cell.

    The page goes into the iframe's ``srcdoc``: it needs no server and no path the notebook
    server can reach, and it stays in the saved notebook's output. Best for small files (the
    paper's arm: a few MB); a file with large meshes is better opened on its own.

    Raises:
        ResultError: the file cannot be read.
    """
    from IPython.display import HTML

    try:
        page = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ResultError(f"cannot read the playback file {path}: {one_line(exc)}") from None
    return HTML(  # in a <div>: IPython warns about bare iframes
        f'<div style="height: {int(height)}px; width: 100%; resize: both; overflow: hidden">'
        f'<iframe srcdoc="{html.escape(page, quote=True)}" style="width: 100%; height: 100%; border: none">'
        "</iframe></div>"
    )
