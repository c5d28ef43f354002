"""The offline playback export: one self-contained HTML file holding the meshcat animation.

Result directories are synthetic (smooth sinusoids inside the joint limits, T = 10 s at
dt = 1 ms). The exported page is read back independently of rptc-pin: the embedded commands
are base64'd msgpack (decoded with ``umsgpack``, which meshcat itself uses), and the
animation keys are checked against Pinocchio's forward kinematics of the logged motion.
"""

from __future__ import annotations

import base64
import json
import re
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from rptc_pin.errors import ConfigError, ResultError
from rptc_pin.model.robot import BUNDLED_ROBOTS, load_robot
from rptc_pin.playback import export_html
from rptc_pin.sim.log import SimLog

T_END = 10.0  # [s]
DT = 1e-3  # [s]
FPS = 30


# --------------------------------------------------------------------------- helpers


PENDULUM_URDF = """<?xml version="1.0"?>
<robot name="pendulum">
  <link name="base"/>
  <joint name="hinge" type="revolute">
    <parent link="base"/>
    <child link="rod"/>
    <origin xyz="0 0 0.5"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="5"/>
  </joint>
  <link name="rod">
    <inertial>
      <origin xyz="0 0 -0.25"/>
      <mass value="1"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.25"/>
      <geometry><box size="0.04 0.04 0.5"/></geometry>
    </visual>
  </link>
</robot>
"""


def robot_key(robot) -> str:
    """What a log's meta["robot"] holds: the bundled name, or the URDF path."""
    return robot.name if robot.name in BUNDLED_ROBOTS else str(robot.urdf_path)


def synthetic_log(robot, label: str, err: float, *, T: float = T_END, dt: float = DT) -> SimLog:
    """A smooth run: q_d a sinusoid inside the limits, q = q_d + a decaying error of size err."""
    t = np.arange(int(round(T / dt)) + 1) * dt  # (T,) [s]
    n = robot.n
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    mid, amp = 0.5 * (lo + hi), 0.35 * (hi - lo)  # (n,) [rad]
    w = 2 * np.pi / T * (1 + np.arange(n) % 3)  # (n,) [rad/s]
    phase = w * t[:, None] + np.arange(n)  # (T, n)
    q_d = mid + amp * np.sin(phase)
    v_d = amp * w * np.cos(phase)
    a_d = -amp * w**2 * np.sin(phase)
    q = q_d + err * np.exp(-t / 1.5)[:, None] * np.cos(3 * t[:, None] + np.arange(n))
    zero = np.zeros_like(q)
    return SimLog(
        t=t, q=q, v=v_d, q_d=q_d, v_d=v_d, a_d=a_d, u=zero, u_cmd=zero,
        saturated=np.zeros(q.shape, dtype=bool), d=zero,
        meta={"label": label, "robot": robot_key(robot), "lock_joints": None, "dt": dt},
    )  # fmt: skip


def write_result_dir(path: Path, runs: list[tuple], **kwargs) -> Path:
    """A result directory like ``rptc-pin run`` writes: metrics.json and <label>.npz per run.

    Args:
        path: the directory to create.
        runs: (robot, label, error size) per run.
    """
    path.mkdir(parents=True, exist_ok=True)
    entries = []
    for robot, label, err in runs:
        synthetic_log(robot, label, err, **kwargs).save(path / f"{label}.npz")
        entries.append({"label": label, "robot": robot_key(robot), "controller": label.lower()})
    (path / "metrics.json").write_text(json.dumps({"config": {}, "runs": entries}))
    return path


def embedded(html: str) -> dict:
    """The page's embedded data: commands, instances and animation, decoded."""

    def block(name: str):
        m = re.search(rf'<script type="application/json" id="{name}">(.*?)</script>', html, re.S)
        assert m, f"no {name} block in the page"
        return json.loads(m.group(1))

    def unpack(b64: str) -> dict:
        return umsgpack.unpackb(base64.b64decode(b64))

    anim = block("rptc-animation")
    return {
        "commands": [unpack(c) for c in block("rptc-commands")],
        "instances": block("rptc-instances"),
        "animation": None if anim is None else unpack(anim),
    }


class _Refs(HTMLParser):
    """Every src/href attribute and every <script>/<link> tag of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.refs: list[tuple[str, str, str]] = []
        self.tags: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        for key, value in attrs:
            if key in ("src", "href", "srcset", "data", "poster") and value:
                self.refs.append((tag, key, value))


def assert_self_contained(html: str) -> None:
    parser = _Refs()
    parser.feed(html)
    assert parser.refs == [], f"the page loads external resources: {parser.refs}"
    assert not [t for t, _ in parser.tags if t in ("link", "iframe", "img", "object", "embed")]
    scripts = [a for t, a in parser.tags if t == "script"]
    assert scripts and all("src" not in a for a in scripts)
    # The only URLs anywhere in the file are an XML namespace name inside three.js (never
    # fetched) and the websocket meshcat's Viewer.connect() would open (the page never calls
    # it); the payloads are base64, which cannot hold "://".
    urls = set()
    for m in re.finditer("://", html):  # (a regex with a leading [A-Za-z]* is quadratic here)
        scheme = re.search(r"[A-Za-z][A-Za-z0-9+.-]{0,15}$", html[max(0, m.start() - 16) : m.start()])
        rest = re.match(r"[^\s\"'()<>]*", html[m.end() : m.end() + 200])
        urls.add((scheme.group(0) if scheme else "") + "://" + rest.group(0))
    assert urls <= {"http://www.w3.org/1999/xhtml", "ws://${location.host}`"}, urls
    assert ".connect(" not in html.split("MeshCat.Viewer(", 1)[1]
    assert "@import" not in html
    assert not re.search(r"url\(\s*['\"]?(https?:)?//", html)


def by_type(cmds: list[dict], kind: str) -> dict[str, dict]:
    return {c["path"]: c for c in cmds if c["type"] == kind}


def last_key(track: dict) -> dict:
    return max(track["keys"], key=lambda k: k["time"])


def geometry_poses(robot, geom, q: np.ndarray) -> dict[str, pin.SE3]:
    """Reference: each visual geometry's world pose at q, by Pinocchio."""
    data, gdata = robot.model.createData(), geom.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, geom, gdata)
    return {o.name: gdata.oMg[i] for i, o in enumerate(geom.geometryObjects)}


def check_animation(anim_cmd: dict, robot, logs: dict[str, SimLog], fps: float) -> None:
    """Every visual of every run is keyed at every frame, and the last keys are the FK pose."""
    assert anim_cmd["options"]["play"] is True
    clips = {a["path"]: a["clip"] for a in anim_cmd["animations"]}
    geom = robot.build_visual_model()
    for label, log in logs.items():
        duration = float(log.t[-1] - log.t[0])
        n_frames = int(np.floor(duration * fps + 1e-9)) + 1
        n_frames += duration * fps - (n_frames - 1) > 1e-6  # the last frame at the duration
        for name, pose in geometry_poses(robot, geom, log.q[-1]).items():
            clip = clips[f"/meshcat/rptc/{label}/visuals/{name}"]
            assert clip["fps"] == fps
            tracks = {t["name"]: t for t in clip["tracks"]}
            assert set(tracks) == {".position", ".quaternion"}
            for track in tracks.values():
                times = [k["time"] for k in track["keys"]]
                assert len(times) == n_frames
                assert times == sorted(times) and times[0] == 0
                assert times[-1] / fps == pytest.approx(duration, abs=1e-9)
            np.testing.assert_allclose(last_key(tracks[".position"])["value"], pose.translation, atol=1e-9)
            x, y, z, w = last_key(tracks[".quaternion"])["value"]
            R = pin.Quaternion(w, x, y, z).toRotationMatrix()
            np.testing.assert_allclose(R, pose.rotation, atol=1e-9)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def paper_export(tmp_path_factory, paper_robot):
    d = write_result_dir(tmp_path_factory.mktemp("paper"), [(paper_robot, "RPTC", 0.3), (paper_robot, "PSMC", 0.6)])
    t0 = time.perf_counter()
    out = export_html(d)
    elapsed = time.perf_counter() - t0
    print(f"\npaper_2dof export: {out.stat().st_size / 1e6:.2f} MB in {elapsed:.2f} s")
    html = out.read_text(encoding="utf-8")
    return d, out, html, embedded(html)


@pytest.fixture(scope="module")
def panda_export(tmp_path_factory, panda_robot):
    d = write_result_dir(tmp_path_factory.mktemp("panda"), [(panda_robot, "RPTC", 0.3), (panda_robot, "PSMC", 0.6)])
    t0 = time.perf_counter()
    out = export_html(d)
    elapsed = time.perf_counter() - t0
    print(f"\npanda export: {out.stat().st_size / 1e6:.2f} MB in {elapsed:.2f} s")
    html = out.read_text(encoding="utf-8")
    return d, out, html, embedded(html)


# --------------------------------------------------------------------------- paper_2dof


def test_paper_export_is_one_small_self_contained_file(paper_export):
    d, out, html, _ = paper_export
    assert out == d / "playback.html"
    assert out.stat().st_size < 8e6
    assert_self_contained(html)
    assert "MeshCat.Viewer" in html  # meshcat's viewer is inlined


def test_paper_export_draws_primitives_traces_and_ghost(paper_export, paper_robot):
    data = paper_export[3]
    objects = by_type(data["commands"], "set_object")
    geom = paper_robot.build_visual_model()
    names = [o.name for o in geom.geometryObjects]
    for label in ("RPTC", "PSMC"):
        for name in names:
            obj = objects[f"/meshcat/rptc/{label}/visuals/{name}"]["object"]
            kind = obj["geometries"][0]["type"]
            assert kind in ("CylinderGeometry", "SphereGeometry"), kind
        trace = objects[f"/meshcat/rptc/{label}/ee_trace"]["object"]
        assert trace["object"]["type"] == "Line"
    assert set(objects) >= {"/meshcat/rptc/desired/RPTC"}  # one desired path: both share q_d
    assert "/meshcat/rptc/desired/PSMC" not in objects
    # The first run keeps the URDF colours; the second is a translucent ghost.
    solid = objects["/meshcat/rptc/RPTC/visuals/link1_0"]["object"]["materials"][0]
    ghost = objects["/meshcat/rptc/PSMC/visuals/link1_0"]["object"]["materials"][0]
    assert solid["color"] == int(0.2 * 255) * 65536 + int(0.4 * 255) * 256 + int(0.8 * 255)
    assert ghost["transparent"] is True and ghost["opacity"] == pytest.approx(0.35)
    assert ghost["depthWrite"] is False and ghost["polygonOffset"] is True  # solid shows first
    assert ghost["color"] != solid["color"]
    assert data["instances"] == []  # primitives are tiny: nothing to share
    camera = by_type(data["commands"], "set_property")["/Cameras/default/rotated/<object>"]
    assert camera["property"] == "position"


def test_paper_trace_is_the_tip_path(paper_export, paper_robot):
    """paper_2dof's tool point is the tip mass: (r1 cos q1 + r2 cos(q1+q2), r1 sin q1 + …)."""
    d, _, _, data = paper_export
    log = SimLog.load(d / "RPTC.npz")
    objects = by_type(data["commands"], "set_object")
    attrs = objects["/meshcat/rptc/RPTC/ee_trace"]["object"]["geometries"][0]["data"]
    raw = attrs["attributes"]["position"]
    pts = np.frombuffer(raw["array"].data, dtype=np.float32).reshape(-1, 3)
    assert 1000 <= len(pts) <= 2000
    q1, q2 = log.q[-1]
    tip = [np.cos(q1) + np.cos(q1 + q2), 0.0, np.sin(q1) + np.sin(q1 + q2)]  # [m], x-z plane
    np.testing.assert_allclose(pts[-1], tip, atol=1e-5)


def test_paper_animation_frames_and_duration(paper_export, paper_robot):
    d, _, _, data = paper_export
    logs = {label: SimLog.load(d / f"{label}.npz") for label in ("RPTC", "PSMC")}
    anim = data["animation"]
    assert anim["type"] == "set_animation"
    check_animation(anim, paper_robot, logs, FPS)


def test_fps_and_odd_duration_keep_the_real_duration(tmp_path, paper_robot):
    d = write_result_dir(tmp_path / "short", [(paper_robot, "A", 0.1)], T=0.99)
    out = export_html(d, out=tmp_path / "short.html", fps=50)
    assert out == tmp_path / "short.html"
    anim = embedded(out.read_text(encoding="utf-8"))["animation"]
    check_animation(anim, paper_robot, {"A": SimLog.load(d / "A.npz")}, 50)  # 0…49 and 49.5


def test_a_diverged_run_stops_where_its_log_stops(tmp_path, paper_robot):
    d = write_result_dir(tmp_path / "div", [(paper_robot, "ok", 0.1), (paper_robot, "bad", 0.1)])
    full = SimLog.load(d / "bad.npz")
    k = 4001  # samples kept: t = 0 … 4 s
    arrays = {n: getattr(full, n)[:k].copy() for n in ("t", "q", "v", "q_d", "v_d", "a_d", "u")}
    arrays["q"][-1] = np.nan  # a non-finite last sample is not shown
    rest = {n: getattr(full, n)[:k] for n in ("u_cmd", "saturated", "d")}
    meta = dict(full.meta, diverged=True, t_fail=4.0)
    SimLog(**arrays, **rest, meta=meta).save(d / "bad.npz")
    anim = embedded(export_html(d).read_text(encoding="utf-8"))["animation"]
    durations = {}
    for a in anim["animations"]:
        label = a["path"].split("/")[3]
        times = [key["time"] for t in a["clip"]["tracks"] for key in t["keys"]]
        durations[label] = max(durations.get(label, 0), max(times) / FPS)
    assert durations["ok"] == pytest.approx(T_END)
    assert durations["bad"] == pytest.approx(3.999)


def test_run_selection(paper_export, tmp_path):
    d = paper_export[0]
    out = export_html(d, runs=["PSMC"], out=tmp_path / "psmc.html")
    objects = by_type(embedded(out.read_text(encoding="utf-8"))["commands"], "set_object")
    assert not any(p.startswith("/meshcat/rptc/RPTC/") for p in objects)
    material = objects["/meshcat/rptc/PSMC/visuals/link1_0"]["object"]["materials"][0]
    assert not material.get("transparent", False)  # alone, PSMC is the solid robot


def test_two_robots_side_by_side(tmp_path, paper_robot):
    """A comparison of arms: a bundled robot and one given by URDF path, side by side."""
    urdf = tmp_path / "pendulum.urdf"
    urdf.write_text(PENDULUM_URDF)
    pendulum = load_robot(urdf)
    d = write_result_dir(
        tmp_path / "mixed",
        [(paper_robot, "arm2", 0.2), (pendulum, "pend", 0.2), (paper_robot, "arm2b", 0.4)],
        T=1.0,
    )
    html = export_html(d).read_text(encoding="utf-8")
    data = embedded(html)
    shifts = {
        p: np.array(c["matrix"][12:15])
        for p, c in by_type(data["commands"], "set_transform").items()
        if p in ("/meshcat/rptc/arm2", "/meshcat/rptc/arm2b", "/meshcat/rptc/pend")
    }
    np.testing.assert_allclose(shifts["/meshcat/rptc/arm2"], shifts["/meshcat/rptc/arm2b"])
    assert np.linalg.norm(shifts["/meshcat/rptc/pend"] - shifts["/meshcat/rptc/arm2"]) > 1.0
    objects = by_type(data["commands"], "set_object")
    box = objects["/meshcat/rptc/pend/visuals/rod_0"]["object"]["geometries"][0]
    assert box["type"] == "BoxGeometry"
    assert {"/meshcat/rptc/desired/arm2", "/meshcat/rptc/desired/pend"} <= set(objects)
    assert "robots side by side: paper_2dof, pendulum" in html
    check_animation(data["animation"], pendulum, {"pend": SimLog.load(d / "pend.npz")}, FPS)


# --------------------------------------------------------------------------- panda (meshes)


@pytest.mark.slow
def test_panda_export_embeds_each_mesh_once(panda_export, panda_robot):
    _, out, html, data = panda_export
    assert out.stat().st_size < 40e6
    assert_self_contained(html)
    geom = panda_robot.build_visual_model()
    dae = [o for o in geom.geometryObjects if o.meshPath.endswith(".dae")]
    assert len(dae) == len(geom.geometryObjects) == 11
    objects = by_type(data["commands"], "set_object")
    for o in dae:
        cmd = objects[f"/meshcat/rptc/RPTC/visuals/{o.name}"]["object"]["object"]
        assert cmd["type"] == "_meshfile_object" and cmd["format"] == "dae"
        assert cmd["data"] == Path(o.meshPath).read_text()
        assert f"/meshcat/rptc/PSMC/visuals/{o.name}" not in objects
    meshes = [c for c in objects.values() if c["object"]["object"].get("format") == "dae"]
    assert len(meshes) == len(dae)  # the ghost's meshes are not embedded a second time
    assert {i["dst"]: i["src"] for i in data["instances"]} == {
        f"/meshcat/rptc/PSMC/visuals/{o.name}": f"/meshcat/rptc/RPTC/visuals/{o.name}" for o in dae
    }
    assert all(i["opacity"] == pytest.approx(0.35) for i in data["instances"])
    assert not any(p.split("/")[4] == "collisions" for p in objects)  # no collision geometry


@pytest.mark.slow
def test_panda_animation_frames_and_duration(panda_export, panda_robot):
    d, _, _, data = panda_export
    logs = {label: SimLog.load(d / f"{label}.npz") for label in ("RPTC", "PSMC")}
    check_animation(data["animation"], panda_robot, logs, FPS)


# --------------------------------------------------------------------------- user errors


def test_user_errors_are_one_line_result_errors(tmp_path, paper_export):
    d = paper_export[0]
    with pytest.raises(ResultError, match="does not exist"):
        export_html(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ResultError, match="no metrics.json"):
        export_html(tmp_path / "empty")
    with pytest.raises(ResultError, match=r"unknown run label\(s\) LQR .*runs: RPTC, PSMC"):
        export_html(d, runs=["LQR"], out=tmp_path / "x.html")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "metrics.json").write_text("{not json")
    with pytest.raises(ResultError, match="unreadable"):
        export_html(bad)
    (bad / "metrics.json").write_text(json.dumps({"runs": [{"label": "gone"}]}))
    with pytest.raises(ResultError, match="gone.npz' does not exist"):
        export_html(bad)
    with pytest.raises(ConfigError, match="fps"):
        export_html(d, fps=0)
    with pytest.raises(ResultError) as info:
        export_html(tmp_path / "nowhere")
    assert "\n" not in str(info.value)
