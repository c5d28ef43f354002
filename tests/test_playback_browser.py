"""The exported playback page in a real browser: headless Chromium, WebGL through SwiftShader.

Each page is opened from ``file://`` with the network features of Chromium turned off, and
driven through the DevTools protocol (``--remote-debugging-pipe``): the test waits for the
page's own marker, not for a time budget, so that it holds on a loaded machine:

* the page's boot script logs ``RPTC-PLAYBACK-READY … remote_loads=0`` once the scene is
  drawn (so a missing line means the log scan itself would be blind: the test fails); the
  screenshot is taken after that line. Any uncaught error shows as ``Uncaught …`` and
  ``RPTC-PLAYBACK-ERROR``, and every ``console.error`` is tagged ``RPTC-CONSOLE-ERROR``;
* the screenshot is compared with that of the same page with the robots removed (same camera,
  grid and background): the robot must change a good share of the pixels, spread over the
  view, and its solid parts (not only the 1-pixel lines) must show in their colours.

Chromium is required: without it the test fails (it is not skipped). Debian's package is
``chromium``; ``.ci/run`` installs it.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
import umsgpack
from test_playback import embedded, write_result_dir

from rptc_pin.playback import export_html
from rptc_pin.playback.html_export import render_html

pytestmark = pytest.mark.browser

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
# Software WebGL (SwiftShader through ANGLE): no GPU or display needed. Networking, sync and
# component updates off: the page must not need the network, and nothing else may use it.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--no-first-run",
    "--hide-scrollbars",
    "--mute-audio",
    "--window-size=800,600",
    "--remote-debugging-pipe",  # the DevTools protocol on fds 3 (in) and 4 (out)
)
# Pause the animation at t = 0 and resolve once that frame is drawn (two animation frames).
FIRST_FRAME_JS = """
new Promise(function (done) {
  var a = window.viewer.animator;
  if (a) { a.pause(); a.seek(0); }
  window.viewer.set_dirty();
  requestAnimationFrame(function () { requestAnimationFrame(function () { done(true); }); });
})
"""
TIMEOUT = 180  # [s] per page, until its ready marker: generous, it is a deadline, not a wait
LEGEND = (slice(0, 150), slice(0, 320))  # rows, columns of the legend box (masked)


@pytest.fixture(scope="module")
def chromium() -> str:
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    pytest.fail(
        "headless Chromium is required for the playback browser test and none was found "
        f"({', '.join(CHROMIUM_NAMES)}): install it with `apt-get install chromium` "
        "(.ci/run does so)",
        pytrace=False,
    )


def empty_twin(page: Path, out: Path) -> Path:
    """The same page without the robots: same camera, grid, axes and background."""
    data = embedded(page.read_text(encoding="utf-8"))
    keep = [umsgpack.packb(c) for c in data["commands"] if not c["path"].startswith("/meshcat/rptc/")]
    assert any(c["path"] == "/Cameras/default/rotated/<object>" for c in data["commands"])
    out.write_text(render_html(keep), encoding="utf-8")
    return out


class DevTools:
    """A minimal client of Chromium's DevTools protocol over ``--remote-debugging-pipe``
    (NUL-terminated JSON messages; fd 3 carries commands to the browser, fd 4 its replies)."""

    def __init__(self, chromium: str, profile: Path) -> None:
        to_browser_r, self._w = os.pipe()
        self._r, from_browser_w = os.pipe()

        def fds() -> None:  # in the child: the pipes on fds 3 and 4 (inheritable; the others
            os.dup2(to_browser_r, 3)  # are close-on-exec, as every fd Python opens)
            os.dup2(from_browser_w, 4)

        self.proc = subprocess.Popen(
            [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            preexec_fn=fds, close_fds=False, env=dict(os.environ, LANG="C"),
        )  # fmt: skip
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buf = b""
        self._id = 0
        self.events: list[dict] = []

    def _message(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._r], [], [], left)[0]:
                raise TimeoutError("no message from chromium")
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the DevTools pipe")
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float = TIMEOUT) -> dict:  # fmt: skip
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._message(deadline)
            if reply.get("id") == self._id:
                assert "error" not in reply, (method, reply["error"])
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, accept, timeout: float = TIMEOUT) -> dict:
        """The first event (seen or to come) for which ``accept(event)`` is true."""
        for e in self.events:
            if accept(e):
                return e
        deadline = time.monotonic() + timeout
        while True:
            e = self._message(deadline)
            self.events.append(e)
            if accept(e):
                return e

    def close(self) -> str:
        """Stop the browser; returns its stderr."""
        with contextlib.suppress(OSError):
            os.close(self._w)
        os.close(self._r)
        self.proc.terminate()
        try:
            _, err = self.proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        return err.decode(errors="replace")


def _console_lines(events: list[dict]) -> list[str]:
    """The page's console and uncaught errors as ``:CONSOLE`` lines (Chromium's log wording)."""
    lines = []
    for e in events:
        if e.get("method") == "Runtime.consoleAPICalled":
            args = e["params"]["args"]
            lines.append(":CONSOLE " + " ".join(str(a.get("value", a.get("description", ""))) for a in args))
        elif e.get("method") == "Runtime.exceptionThrown":
            d = e["params"]["exceptionDetails"]
            lines.append(":CONSOLE Uncaught " + str(d.get("exception", {}).get("description", d.get("text"))))
    return lines


def _is_ready(e: dict) -> bool:
    if e.get("method") == "Runtime.exceptionThrown":
        return True  # fail fast: the marker will not come
    if e.get("method") != "Runtime.consoleAPICalled":
        return False
    return any("RPTC-PLAYBACK-READY" in str(a.get("value", "")) for a in e["params"]["args"])


def screenshot(chromium: str, page: Path, tmp: Path, name: str) -> tuple[np.ndarray, str]:
    """Open ``page``, wait for its ready marker, take a screenshot: (image (H, W, 3), console log)."""
    cdp = DevTools(chromium, tmp / f"profile-{name}")
    try:
        target = cdp.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = cdp.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        cdp.call("Emulation.setDeviceMetricsOverride",
                 {"width": 800, "height": 600, "deviceScaleFactor": 1, "mobile": False}, session)  # fmt: skip
        cdp.call("Runtime.enable", {}, session)
        cdp.call("Page.enable", {}, session)
        cdp.call("Page.navigate", {"url": page.resolve().as_uri()}, session)
        try:
            cdp.wait_event(_is_ready)
        except TimeoutError:
            pytest.fail(f"{name}: no ready marker within {TIMEOUT} s:\n" + "\n".join(_console_lines(cdp.events)))
        # the animation plays on in real time: show its first frame, whatever the machine's load
        cdp.call("Runtime.evaluate", {"expression": FIRST_FRAME_JS, "awaitPromise": True}, session)
        png = base64.b64decode(cdp.call("Page.captureScreenshot", {"format": "png"}, session)["data"])
    finally:
        err = cdp.close()
    path = tmp / f"{name}.png"
    path.write_bytes(png)
    log = "\n".join(_console_lines(cdp.events))
    assert png, f"chromium took no screenshot of {name}:\n{err[-3000:]}"
    return matplotlib.image.imread(path)[..., :3], log


def screenshots(chromium: str, pages: dict[str, Path], tmp: Path) -> dict[str, tuple]:
    """Every page in its own headless Chromium, one after the other: {name: (image, log)}."""
    return {name: screenshot(chromium, page, tmp, name) for name, page in pages.items()}


def console(log: str) -> list[str]:
    return [line for line in log.splitlines() if ":CONSOLE" in line]


def assert_no_js_error(log: str, name: str) -> None:
    lines = console(log)
    ready = [line for line in lines if "RPTC-PLAYBACK-READY" in line]
    assert ready, f"{name}: the page never reported ready:\n" + "\n".join(lines[-20:])
    assert "remote_loads=0" in ready[0], ready[0]
    bad = [line for line in lines if any(s in line for s in ("Uncaught", "RPTC-PLAYBACK-ERROR", "RPTC-CONSOLE-ERROR"))]
    assert not bad, f"{name}: JavaScript errors:\n" + "\n".join(bad)


def changed(scene: np.ndarray, empty: np.ndarray) -> np.ndarray:
    """Pixels the robots changed, legend box masked, (H, W) bool."""
    mask = np.abs(scene - empty).max(axis=2) > 0.08
    mask[LEGEND] = False
    return mask


def solid(mask: np.ndarray) -> np.ndarray:
    """Pixels whose 4 neighbours are in the mask too: drops the 1-pixel lines."""
    core = mask[1:-1, 1:-1] & mask[:-2, 1:-1] & mask[2:, 1:-1] & mask[1:-1, :-2] & mask[1:-1, 2:]
    return np.pad(core, 1)


def assert_robot_drawn(scene: np.ndarray, empty: np.ndarray, name: str, min_share: float):
    diff = changed(scene, empty)
    share = float(diff.mean())
    rows, cols = np.nonzero(diff)
    assert share > min_share, f"{name}: only {share:.2%} of the pixels differ from the empty scene"
    h, w = diff.shape
    span_x, span_y = np.ptp(cols) / w, np.ptp(rows) / h
    print(f"\n{name}: {share:.1%} of the pixels changed, span {span_x:.0%} × {span_y:.0%}")
    assert span_x > 0.3 and span_y > 0.3, f"{name}: the robot fills too little of the view"


@pytest.fixture(scope="module")
def paper_shots(chromium, tmp_path_factory, paper_robot):
    tmp = tmp_path_factory.mktemp("browser-paper")
    d = write_result_dir(tmp / "run", [(paper_robot, "RPTC", 0.3), (paper_robot, "PSMC", 0.6)])
    page = export_html(d)
    return screenshots(chromium, {"paper": page, "empty": empty_twin(page, tmp / "e.html")}, tmp)


@pytest.fixture(scope="module")
def panda_shots(chromium, tmp_path_factory, panda_robot):
    tmp = tmp_path_factory.mktemp("browser-panda")
    d = write_result_dir(tmp / "run", [(panda_robot, "RPTC", 0.3), (panda_robot, "PSMC", 0.6)])
    page = export_html(d)
    return screenshots(chromium, {"panda": page, "empty": empty_twin(page, tmp / "e.html")}, tmp)


def test_paper_page_runs_without_js_error(paper_shots):
    for name, (_, log) in paper_shots.items():
        assert_no_js_error(log, name)


def test_paper_robot_is_drawn(paper_shots):
    (scene, _), (empty, _) = paper_shots["paper"], paper_shots["empty"]
    assert_robot_drawn(scene, empty, "paper_2dof", min_share=0.005)
    # The URDF's orange spheres (joints, tip mass) as solid blobs, not just lines.
    r, g, b = scene[..., 0], scene[..., 1], scene[..., 2]
    orange = (r > 0.6) & (g > 0.2) & (g < 0.75) & (b < 0.35) & (r - b > 0.4)
    assert solid(orange).sum() > 50, "no orange sphere of paper_2dof on screen"


@pytest.mark.slow
def test_panda_page_runs_without_js_error(panda_shots):
    for name, (_, log) in panda_shots.items():
        assert_no_js_error(log, name)


@pytest.mark.slow
def test_panda_robot_and_ghost_are_drawn(panda_shots):
    (scene, _), (empty, _) = panda_shots["panda"], panda_shots["empty"]
    assert_robot_drawn(scene, empty, "panda", min_share=0.005)
    # The PSMC ghost (red, translucent, its meshes instanced from RPTC's) shows as areas.
    r, g, b = scene[..., 0], scene[..., 1], scene[..., 2]
    reddish = (r - g > 0.15) & (r - b > 0.15)
    assert solid(reddish).sum() > 100, "the red PSMC ghost of the Panda is not on screen"
    # The solid robot's own DAE materials: light grey/white and dark parts on the mesh.
    diff = solid(changed(scene, empty))
    dark = diff & (scene.max(axis=2) < 0.35)
    assert dark.sum() > 20, "the Panda's dark DAE parts are not on screen"
