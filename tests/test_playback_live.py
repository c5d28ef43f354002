"""Live playback: a meshcat server on loopback, the motion streamed, the server stopped.

A websocket client stands in for the browser (it is what the viewer page opens): it sees the
scene and then the streamed transforms. No server or process may outlive ``play``.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import io
import os
import re
import socket
import threading
import time
from pathlib import Path

import meshcat
import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from test_playback import write_result_dir

from rptc_pin import playback
from rptc_pin.errors import ConfigError, ResultError, RptcError
from rptc_pin.playback import live
from rptc_pin.sim.log import SimLog


@pytest.fixture(scope="module")
def paper_dir(tmp_path_factory, paper_robot):
    return write_result_dir(
        tmp_path_factory.mktemp("live"),
        [(paper_robot, "RPTC", 0.3), (paper_robot, "PSMC", 0.6)],
        T=2.0,
    )


@pytest.fixture
def servers(monkeypatch):
    """Every meshcat server that play() starts, with the addresses it listened on."""
    started = []

    class Recorded(live._Server):
        def __init__(self):
            super().__init__()
            ports = {int(u.rsplit(":", 1)[1].split("/")[0]) for u in (self.zmq_url, self.web_url)}
            self.listening = {p: listen_addresses(p) for p in ports}
            started.append(self)

    monkeypatch.setattr(live, "_Server", Recorded)
    return started


def listen_addresses(port: int) -> set[str]:
    """Local addresses of the sockets listening on TCP ``port`` (from /proc/net/tcp*)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with contextlib.suppress(OSError):
            for line in Path(table).read_text().splitlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                addr, hexport = local.rsplit(":", 1)
                if state == "0A" and int(hexport, 16) == port:  # 0A = LISTEN
                    found.add(addr)
    return found


def children(word: str) -> list[int]:
    """Live child processes of this test process whose command line contains ``word``."""
    me, out = os.getpid(), []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == me and word in cmd:
            out.append(int(d.name))
    return out


def port_open(url: str) -> bool:
    host, port = re.match(r"\w+://([\d.]+):(\d+)", url).groups()
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex((host, int(port))) == 0


def final_pose(robot, log: SimLog, name: str) -> np.ndarray:
    geom = robot.build_visual_model()
    data, gdata = robot.model.createData(), geom.createData()
    pin.forwardKinematics(robot.model, data, log.q[-1])
    pin.updateGeometryPlacements(robot.model, data, geom, gdata)
    return gdata.oMg[geom.getGeometryId(name)].homogeneous


def transforms(commands: list[dict]) -> dict[str, np.ndarray]:
    """The last transform sent to each path, (4, 4)."""
    return {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in commands if c["type"] == "set_transform"}


def test_headless_play_starts_a_loopback_server_and_stops_it(paper_dir, servers, monkeypatch):
    monkeypatch.setenv("RPTC_HEADLESS", "1")
    out = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out):
        url = playback.play(paper_dir, speed=50.0, loop=True)  # headless: loop is ignored
    assert time.perf_counter() - t0 < 30
    assert re.fullmatch(r"http://127\.0\.0\.1:\d+/static/", url)
    assert f"meshcat viewer: {url}" in out.getvalue()
    (server,) = servers
    for port, addresses in server.listening.items():
        assert addresses == {"0100007F"}, f"port {port} listened on {addresses}, not 127.0.0.1"
    assert server.proc.poll() is not None, "the meshcat server is still running"
    assert children("meshcat") == []
    assert not port_open(url)


def test_play_waits_for_a_browser_then_streams_the_motion(paper_dir, servers, monkeypatch, paper_robot):
    monkeypatch.delenv("RPTC_HEADLESS", raising=False)
    received: list[bytes] = []

    def browser():
        while not servers:
            time.sleep(0.05)
        ws_url = servers[0].web_url.replace("http://", "ws://").replace("/static/", "/")
        from tornado.websocket import websocket_connect

        async def view():
            ws = await websocket_connect(ws_url, max_message_size=1 << 28)
            while (msg := await ws.read_message()) is not None:  # None: the server stopped
                received.append(msg)

        asyncio.run(view())

    thread = threading.Thread(target=browser, daemon=True)
    thread.start()
    with contextlib.redirect_stdout(io.StringIO()):
        url = playback.play(paper_dir, speed=4.0, keep_alive=False)  # 2 s of log in 0.5 s
    thread.join(timeout=10)
    assert not thread.is_alive(), "the websocket was not closed when play() stopped its server"

    commands = [umsgpack.unpackb(m) for m in received]
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    for label in ("RPTC", "PSMC"):
        assert f"/meshcat/rptc/{label}/visuals/link2_1" in objects
        assert f"/meshcat/rptc/{label}/ee_trace" in objects
    streamed = [c for c in commands if c["path"] == "/meshcat/rptc/PSMC/visuals/link2_1"]
    assert len(streamed) >= 3  # the scene's pose, then one per frame (about 15 here)
    log = SimLog.load(paper_dir / "PSMC.npz")
    np.testing.assert_allclose(
        transforms(commands)["/meshcat/rptc/PSMC/visuals/link2_1"],
        final_pose(paper_robot, log, "link2_1"),
        atol=1e-6,
    )  # the motion was played to its end
    assert servers[0].proc.poll() is not None
    assert children("meshcat") == [] and not port_open(url)


def test_play_into_a_running_meshcat_server(paper_dir, monkeypatch, paper_robot):
    monkeypatch.setenv("RPTC_HEADLESS", "1")
    with contextlib.redirect_stdout(io.StringIO()):
        vis = meshcat.Visualizer()  # meshcat's own server, as a user would start it
    proc = vis.window.server_proc
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            url = playback.play(paper_dir, runs=["RPTC"], speed=50.0, zmq_url=vis.window.zmq_url)
        assert url == vis.url()
        assert proc.poll() is None, "play() must leave a server it did not start running"
        # What the server now holds, as its own static page: base64 msgpack commands.
        page = vis.static_html()
        blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', page)
        commands = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
        paths = {c["path"] for c in commands}
        assert "/meshcat/rptc/RPTC/visuals/link2_1" in paths
        assert not any(p.startswith("/meshcat/rptc/PSMC") for p in paths)
        log = SimLog.load(paper_dir / "RPTC.npz")
        np.testing.assert_allclose(
            transforms(commands)["/meshcat/rptc/RPTC/visuals/link2_1"],
            final_pose(paper_robot, log, "link2_1"),
            atol=1e-6,
        )
    finally:
        vis.window.zmq_socket.close(linger=0)
        proc.kill()
        proc.wait(timeout=10)
        for stream in (proc.stdout, proc.stderr):
            stream.close()
    assert proc.poll() is not None
    assert children("meshcat") == []


def test_play_user_errors(tmp_path, paper_dir, servers, monkeypatch):
    monkeypatch.setenv("RPTC_HEADLESS", "1")
    with pytest.raises(ResultError, match="does not exist"):
        playback.play(tmp_path / "nowhere")
    with pytest.raises(ResultError, match=r"unknown run label\(s\) X"):
        playback.play(paper_dir, runs=["X"])
    with pytest.raises(ConfigError, match="speed must be > 0"):
        playback.play(paper_dir, speed=0)
    assert servers == []  # nothing was started for a bad request
    monkeypatch.setattr(live, "SERVER_TIMEOUT", 0.3)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        free = s.getsockname()[1]
    with pytest.raises(RptcError, match="no meshcat server answers"):
        playback.play(paper_dir, zmq_url=f"tcp://127.0.0.1:{free}")
    assert children("meshcat") == []
