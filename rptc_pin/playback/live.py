"""The live playback: the scene in a meshcat viewer, the motion streamed in real time.

:func:`play` starts a meshcat server on 127.0.0.1 (or connects to a running one) and streams
the logged motion to it in real time (or ``speed`` times faster), decimated to ``fps`` frames
per second. With the environment variable ``RPTC_HEADLESS=1`` nothing opens a browser or waits
for one. In a Jupyter kernel it hands the playback to :mod:`.jupyter` (the viewer in the cell,
the motion in the background) and returns at once.
"""

from __future__ import annotations

import contextlib
import io
import os
import selectors
import subprocess
import sys
import time
import webbrowser
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import meshcat
import numpy as np
import zmq

from ..errors import ConfigError, RptcError
from .scene import build_scene, group_runs, load_runs, one_line
from .stream import SERVER_TIMEOUT, stream_motion

if TYPE_CHECKING:
    from .jupyter import LivePlayback

__all__ = ["play"]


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
        deadline = time.monotonic() + SERVER_TIMEOUT
        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            while len(found) < 2:
                left = deadline - time.monotonic()
                if left <= 0 or not sel.select(left):
                    raise RptcError(f"the meshcat server did not start within {SERVER_TIMEOUT:g} s")
                line = self.proc.stdout.readline().decode("utf-8", "replace").strip()
                if not line and self.proc.poll() is not None:
                    raise RptcError(f"the meshcat server exited at start (code {self.proc.returncode})")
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
    sock.setsockopt(zmq.RCVTIMEO, int(SERVER_TIMEOUT * 1000))
    try:
        sock.connect(zmq_url)
        sock.send(b"url")
        sock.recv()
    except zmq.ZMQError as exc:
        raise RptcError(f"no meshcat server answers at {zmq_url}: {one_line(exc)}") from None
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
    no_meshes: bool = False,
) -> str | LivePlayback:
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

    In a Jupyter kernel (unless ``RPTC_HEADLESS=1``) it never blocks the cell: it shows the
    viewer in the cell's output and returns a :class:`~.jupyter.LivePlayback` at once, which
    plays the motion in the background as soon as the viewer has connected and offers
    ``replay()``, ``stop()`` and ``wait()``; the server stays up until ``stop()`` or the end
    of the kernel (``keep_alive=False``: until the end of the motion).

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
        package_dirs: extra folders holding the robots' packages (see :mod:`rptc_pin.model.meshes`).
        allow_outside_meshes: read meshes outside the robots' package roots too.
        no_meshes: draw every robot from its kinematics, reading no mesh
            (:mod:`rptc_pin.playback.fallback`; a missing mesh is drawn so anyway, with a notice).

    Returns:
        The viewer's URL; in a Jupyter kernel, the :class:`~.jupyter.LivePlayback` (its
        ``url`` is the viewer's URL).

    Raises:
        ResultError: the directory, its metrics.json or a log is missing, or a run label is
            unknown.
        RobotLoadError: a run's robot cannot be loaded.
        ConfigError: ``speed`` or ``fps`` is out of range.
        RptcError: the meshcat server cannot be started or reached.
        KeyboardInterrupt: Ctrl-C (the usual end of a live playback), after the server that
            ``play`` started is stopped; the CLI exits with 130.
    """
    if not (np.isfinite(speed) and speed > 0):
        raise ConfigError(f"speed must be > 0, got {speed}")
    if not (np.isfinite(fps) and 1 <= fps <= 120):
        raise ConfigError(f"fps must be in [1, 120], got {fps}")
    headless = _headless()
    groups = group_runs(load_runs(result_dir, runs), package_dirs, allow_outside_meshes, no_meshes)
    from .jupyter import LivePlayback, in_jupyter_kernel  # here: jupyter.py imports this module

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
        sock.setsockopt(zmq.RCVTIMEO, int(SERVER_TIMEOUT * 1000))
        sock.setsockopt(zmq.LINGER, 0)
        url = vis.url()
        print(f"meshcat viewer: {url}", flush=True)
        scene = build_scene(vis, groups)
        for g in groups:
            for i, run in enumerate(g.runs):
                how = "solid robot" if i == 0 else "ghost"
                mark = f", {run.note}" if run.note else ""
                print(f"  {run.label}: {g.robot.name}, {how}{mark}, trace #{run.color:06x}", flush=True)
        if not headless and in_jupyter_kernel():
            if open_browser:
                webbrowser.open(url, new=2)
            handle = LivePlayback(
                scene, vis, server, speed=speed, fps=fps, loop=loop, keep_alive=keep_alive is not False
            )
            handle.show()
            server = vis = None  # the handle owns them now: not closed below
            handle.replay()  # starts the background thread
            return handle
        if not headless and server is not None:
            if open_browser:
                webbrowser.open(url, new=2)
            print("waiting for a browser to connect (Ctrl-C to stop) ...", flush=True)
            _wait_for_browser(sock)
        elif not headless and open_browser:
            webbrowser.open(url, new=2)
        stream_motion(scene, float(speed), float(fps), loop and not headless)
        if keep_alive is None:
            keep_alive = not headless
        if server is not None and keep_alive and not headless:
            print("playback finished; the viewer stays up until Ctrl-C", flush=True)
            while server.proc.poll() is None:
                time.sleep(0.5)
    except zmq.Again:
        raise RptcError(
            f"the meshcat server at {zmq_url} stopped answering (no reply in {SERVER_TIMEOUT:g} s)"
        ) from None
    finally:
        if vis is not None:
            vis.window.zmq_socket.close(linger=0)
        if server is not None:
            server.stop()
    return url
