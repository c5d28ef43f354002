"""The exported playback page in a real browser: headless Chromium, WebGL through SwiftShader.

Each page is opened from ``file://`` with the network features of Chromium turned off; the
test takes a screenshot and reads the browser's console log (``--enable-logging=stderr``):

* the page's own boot script logs ``RPTC-PLAYBACK-READY … remote_loads=0`` once the scene is
  drawn (so a missing line means the log scan itself would be blind: the test fails), any
  uncaught error shows as ``Uncaught …`` (Chromium's wording) and ``RPTC-PLAYBACK-ERROR``, and
  every ``console.error`` is tagged ``RPTC-CONSOLE-ERROR``;
* the screenshot is compared with that of the same page with the robots removed (same camera,
  grid and background): the robot must change a good share of the pixels, spread over the
  view, and its solid parts (not only the 1-pixel lines) must show in their colours.

Chromium is required: without it the test fails (it is not skipped). Debian's package is
``chromium``; ``.ci/run`` installs it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
import umsgpack
from test_playback import embedded, write_result_dir

from rptc_pin.html_export import render_html
from rptc_pin.playback import export_html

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
    "--enable-logging=stderr",
    "--v=0",
    "--window-size=800,600",
    "--virtual-time-budget=100",  # [ms] of page time: a few frames after load
)
TIMEOUT = 120  # [s] per browser run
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
    keep = [
        umsgpack.packb(c) for c in data["commands"] if not c["path"].startswith("/meshcat/rptc/")
    ]
    assert any(c["path"] == "/Cameras/default/rotated/<object>" for c in data["commands"])
    out.write_text(render_html(keep), encoding="utf-8")
    return out


def screenshots(chromium: str, pages: dict[str, Path], tmp: Path) -> dict[str, tuple]:
    """Open every page in its own headless Chromium, in parallel: {name: (image, log)}."""
    procs = {}
    env = dict(os.environ, LANG="C")
    for name, page in pages.items():
        png = tmp / f"{name}.png"
        cmd = [
            chromium,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={tmp / ('profile-' + name)}",
            f"--screenshot={png}",
            page.resolve().as_uri(),
        ]
        procs[name] = (
            subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                errors="replace",
                env=env,
            ),
            png,
        )
    out = {}
    for name, (proc, png) in procs.items():
        try:
            log, _ = proc.communicate(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            log, _ = proc.communicate()
            pytest.fail(f"chromium did not finish {name} within {TIMEOUT} s:\n{log[-3000:]}")
        assert proc.returncode == 0, f"chromium failed on {name}:\n{log[-3000:]}"
        assert png.exists(), f"chromium wrote no screenshot of {name}:\n{log[-3000:]}"
        out[name] = (matplotlib.image.imread(png)[..., :3], log)
    return out


def console(log: str) -> list[str]:
    return [line for line in log.splitlines() if ":CONSOLE" in line]


def assert_no_js_error(log: str, name: str) -> None:
    lines = console(log)
    ready = [line for line in lines if "RPTC-PLAYBACK-READY" in line]
    assert ready, f"{name}: the page never reported ready:\n" + "\n".join(lines[-20:])
    assert "remote_loads=0" in ready[0], ready[0]
    bad = [
        line
        for line in lines
        if any(s in line for s in ("Uncaught", "RPTC-PLAYBACK-ERROR", "RPTC-CONSOLE-ERROR"))
    ]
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
