"""Playback in a Jupyter notebook: the live viewer and the exported file in a cell's output.

For the live playback, the notebook is run cell by cell with nbclient on the ``python3`` kernel, without
``RPTC_HEADLESS``. A websocket client stands in for the browser that would render the
cell's iframe; it connects only after ``play``'s cell has returned, so a ``play`` that waited
for a browser (or for the motion) would never let that cell finish.
"""

from __future__ import annotations

import asyncio
import re
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from nbformat.v4 import new_code_cell, new_notebook
from test_playback import write_result_dir
from test_playback_live import final_pose, port_open, transforms

from rptc_pin.playback import export_html, inline_html
from rptc_pin.sim.log import SimLog

# For the browser test's first-frame script (which pauses ``window.viewer``): the viewer inside the cell's iframe.
VIEWER_OF_THE_IFRAME = (
    "<script>Object.defineProperty(window, 'viewer', "
    "{get: () => document.querySelector('iframe').contentWindow.viewer});</script>"
)
PLAY_CELL_BUDGET = 30.0  # [s] for play()'s cell on a loaded machine; a blocking play never returns


def stdout(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.get("name") == "stdout")


def html_outputs(cell) -> list[str]:
    return [o["data"]["text/html"] for o in cell.outputs if "text/html" in o.get("data", {})]


def pose(robot, q: np.ndarray, name: str) -> np.ndarray:
    """The placement of visual ``name`` at configuration q, (4, 4)."""
    geom = robot.build_visual_model()
    data, gdata = robot.model.createData(), geom.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, geom, gdata)
    return gdata.oMg[geom.getGeometryId(name)].homogeneous


def browser(ws_url: str, received: list[bytes]) -> threading.Thread:
    """A websocket client on the viewer's server, as the page in the iframe opens one."""
    from tornado.websocket import websocket_connect

    async def view():
        ws = await websocket_connect(ws_url, max_message_size=1 << 28)
        while (msg := await ws.read_message()) is not None:  # None: the server stopped
            received.append(msg)

    thread = threading.Thread(target=lambda: asyncio.run(view()), daemon=True)
    thread.start()
    return thread


@pytest.mark.slow
def test_play_in_a_kernel_returns_at_once_and_plays_once_the_viewer_connects(tmp_path, monkeypatch, paper_robot):
    result = write_result_dir(tmp_path / "result", [(paper_robot, "RPTC", 0.3), (paper_robot, "PSMC", 0.6)], T=2.0)
    monkeypatch.delenv("RPTC_HEADLESS", raising=False)  # the kernel inherits this environment
    nb = new_notebook(
        cells=[
            new_code_cell("import time\nfrom rptc_pin.playback import play"),
            new_code_cell(
                "t0 = time.perf_counter()\n"
                f"live = play({str(result)!r}, speed=4.0)\n"  # 2 s of log in 0.5 s
                "print(f'play returned in {time.perf_counter() - t0:.2f} s:', live.state)"
            ),
            new_code_cell("print(live.wait(timeout=60), live.state, live.error)"),
            new_code_cell("live.replay(speed=8.0)\nprint(live.wait(timeout=60), live.state, live.speed)"),
            new_code_cell("live.stop()\nprint(live.state)"),
        ],
        metadata={"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}},
    )
    from nbclient import NotebookClient

    client = NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    received: list[bytes] = []
    with client.setup_kernel():
        client.execute_cell(nb.cells[0], 0)
        t0 = time.perf_counter()
        client.execute_cell(nb.cells[1], 1)
        wall = time.perf_counter() - t0
        out = stdout(nb.cells[1])
        assert wall < PLAY_CELL_BUDGET, f"play()'s cell took {wall:.1f} s: {out}"
        assert "waiting for a viewer" in out, out  # returned before any browser connected
        url = re.search(r"meshcat viewer: (http://127\.0\.0\.1:\d+/static/)", out).group(1)
        (viewer,) = html_outputs(nb.cells[1])
        assert f'<iframe src="{url}"' in viewer  # the live viewer, inline

        page = browser(url.replace("http://", "ws://").replace("/static/", "/"), received)
        client.execute_cell(nb.cells[2], 2)
        assert stdout(nb.cells[2]).split() == ["True", "finished", "None"], stdout(nb.cells[2])
        client.execute_cell(nb.cells[3], 3)
        assert stdout(nb.cells[3]).split() == ["True", "finished", "8.0"], stdout(nb.cells[3])
        client.execute_cell(nb.cells[4], 4)
        assert stdout(nb.cells[4]).strip() == "stopped"
    page.join(timeout=10)
    assert not page.is_alive(), "stop() did not close the viewer's server"
    assert not port_open(url)

    commands = [umsgpack.unpackb(m) for m in received]
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert "/meshcat/rptc/PSMC/visuals/link2_1" in objects  # the scene reached the viewer
    path = "/meshcat/rptc/PSMC/visuals/link2_1"
    streamed = [c for c in commands if c["path"] == path and c["type"] == "set_transform"]
    assert len(streamed) >= 3  # the scene's pose, then one per frame (about 15 here)
    log = SimLog.load(result / "PSMC.npz")
    np.testing.assert_allclose(
        transforms(commands)[path], final_pose(paper_robot, log, "link2_1"), atol=1e-6
    )  # the motion was played to its end, after the viewer connected
    poses = [np.array(c["matrix"]).reshape(4, 4).T for c in streamed]
    start, end = pose(paper_robot, log.q[0], "link2_1"), final_pose(paper_robot, log, "link2_1")
    first_end = next(i for i, m in enumerate(poses) if np.allclose(m, end, atol=1e-6))
    assert any(np.allclose(m, start, atol=1e-6) for m in poses[first_end + 1 :]), (
        "replay() did not play the motion again from its start"
    )


@pytest.mark.browser
def test_inline_html_draws_the_exported_page_in_a_cell_output(tmp_path, paper_robot):
    """The HTML that ``inline_html`` gives a notebook, in headless Chromium: the page inside the
    iframe's ``srcdoc`` loads nothing remote, runs without error and draws the robot."""
    import test_playback_browser as browser_test

    chromium = next(filter(None, map(shutil.which, browser_test.CHROMIUM_NAMES)), None)
    assert chromium, "headless Chromium is required (apt-get install chromium; .ci/run does so)"
    page = export_html(write_result_dir(tmp_path / "run", [(paper_robot, "RPTC", 0.3)]))
    empty = browser_test.empty_twin(page, tmp_path / "empty.html")

    def cell_output(path: Path) -> Path:  # the cell's HTML output as the notebook page holds it
        out = tmp_path / f"cell-{path.stem}.html"
        body = inline_html(path, height=600).data  # the window is 800 × 600
        out.write_text(f"<!DOCTYPE html><html><body style='margin: 0'>{body}{VIEWER_OF_THE_IFRAME}</body></html>",
                       encoding="utf-8")  # fmt: skip
        return out

    shots = browser_test.screenshots(
        chromium, {"inline": cell_output(page), "inline-empty": cell_output(empty)}, tmp_path
    )
    for name, (_, log) in shots.items():
        browser_test.assert_no_js_error(log, name)  # includes remote_loads=0
    browser_test.assert_robot_drawn(shots["inline"][0], shots["inline-empty"][0], "inline", min_share=0.005)


@pytest.mark.browser
def test_the_live_viewer_in_a_cell_output_plays_in_chromium_from_loopback_only(tmp_path, monkeypatch, paper_robot):
    """The cell output of ``play`` in a kernel, rendered by headless Chromium as the notebook
    page would: the viewer inside it connects, so the motion plays to its end, and every
    request the page makes goes to the meshcat server on 127.0.0.1."""
    import test_playback_browser as browser_test

    chromium = next(filter(None, map(shutil.which, browser_test.CHROMIUM_NAMES)), None)
    assert chromium, "headless Chromium is required (apt-get install chromium; .ci/run does so)"
    result = write_result_dir(tmp_path / "result", [(paper_robot, "RPTC", 0.3)], T=2.0)
    monkeypatch.delenv("RPTC_HEADLESS", raising=False)  # the kernel inherits this environment
    nb = new_notebook(
        cells=[
            new_code_cell(f"from rptc_pin.playback import play\nlive = play({str(result)!r}, speed=2.0)"),
            new_code_cell("print(live.wait(timeout=120), live.state, live.error)\nlive.stop()"),
        ],
    )
    from nbclient import NotebookClient

    client = NotebookClient(nb, timeout=180, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    with client.setup_kernel():
        client.execute_cell(nb.cells[0], 0)
        (viewer,) = html_outputs(nb.cells[0])
        page = tmp_path / "cell.html"
        page.write_text(f"<!DOCTYPE html><html><body style='margin: 0'>{viewer}</body></html>", encoding="utf-8")
        cdp = browser_test.DevTools(chromium, tmp_path / "profile")
        try:
            target = cdp.call("Target.createTarget", {"url": "about:blank"})["targetId"]
            session = cdp.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
            cdp.call("Network.enable", {}, session)
            # the iframe (another origin) is a target of its own: paused at its start until its
            # requests are watched too
            auto = {"autoAttach": True, "waitForDebuggerOnStart": True, "flatten": True}
            cdp.call("Target.setAutoAttach", auto, session)
            cdp.call("Page.navigate", {"url": page.as_uri()}, session)
            iframe = cdp.wait_event(
                lambda e: e.get("method") == "Target.attachedToTarget" and e.get("sessionId") == session
            )
            frame = iframe["params"]["sessionId"]
            cdp.call("Network.enable", {}, frame)
            cdp.call("Runtime.runIfWaitingForDebugger", {}, frame)
            client.execute_cell(nb.cells[1], 1)  # returns once the motion has played in the browser
            cdp.call("Runtime.evaluate", {"expression": "1"}, session)  # collects the pending events
        finally:
            cdp.close()
    assert stdout(nb.cells[1]).split() == ["True", "finished", "None"], stdout(nb.cells[1])
    urls = [
        e["params"]["request"]["url"] if "request" in e["params"] else e["params"]["url"]
        for e in cdp.events
        if e.get("method") in ("Network.requestWillBeSent", "Network.webSocketCreated")
    ]
    assert any(u.startswith("ws://127.0.0.1:") for u in urls), urls  # the viewer's websocket
    remote = [u for u in urls if not re.match(r"(https?|wss?)://127\.0\.0\.1:\d+/|file:|data:|blob:", u)]
    assert not remote, f"the live viewer reached beyond the loopback: {remote}"
