"""Playback of robots whose meshes are missing, MJCF robots, and robots loaded with options
(issue 24 A): the kinematic figure against forward kinematics, the notices, the refusals kept."""

from __future__ import annotations

import shutil
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.cli import main
from rptc_pin.errors import RobotLoadError, RobotLoadWarning
from rptc_pin.model.robot import load_robot, resolve_robot_path
from rptc_pin.playback import export_html
from rptc_pin.playback.fallback import kinematic_figure, visual_model
from rptc_pin.sim.log import SimLog
from tests.test_playback import embedded, write_result_dir


def _panda_without_meshes(tmp_path):
    """Panda's URDF in tmp/pkg/ whose meshes (package://pkg/meshes/...) are not there."""
    root = ET.parse(resolve_robot_path("panda")[0]).getroot()
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    for mesh in root.iter("mesh"):
        mesh.set("filename", "package://pkg/meshes/" + mesh.get("filename").split("/meshes/", 1)[1])
    (pkg / "package.xml").write_text("<package><name>pkg</name></package>")
    path = pkg / "arm.urdf"  # not "panda": a bundled name
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


def test_the_kinematic_figure_joins_the_joint_origins(panda_robot):
    geom = kinematic_figure(panda_robot)
    model = panda_robot.model
    data, gdata = model.createData(), geom.createData()
    q = np.random.default_rng(0).uniform(panda_robot.lower, panda_robot.upper)
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geom, gdata)
    for k, obj in enumerate(geom.geometryObjects):
        M = gdata.oMg[k]
        if obj.name.startswith("joint_"):  # a sphere at the joint origin
            j = int(obj.name.split("_")[1])
            np.testing.assert_allclose(M.translation, data.oMi[j].translation, atol=1e-12)
        elif obj.name.startswith("link_"):  # a capsule from the parent joint to the joint
            j = int(obj.name.split("_")[1])
            a, b = data.oMi[model.parents[j]].translation, data.oMi[j].translation
            half = obj.geometry.halfLength
            ends = [M.act(np.array([0.0, 0.0, s * half])) for s in (-1, 1)]
            np.testing.assert_allclose(ends[0], a, atol=1e-12)
            np.testing.assert_allclose(ends[1], b, atol=1e-12)
    assert sum(o.name.startswith("joint_") for o in geom.geometryObjects) == panda_robot.n


def test_missing_meshes_are_drawn_from_the_kinematics_with_a_notice(tmp_path):
    path = _panda_without_meshes(tmp_path)
    robot = load_robot(path)
    with pytest.raises(RobotLoadError, match="no such file|not found"):
        robot.build_visual_model()
    with pytest.warns(RobotLoadWarning, match="drawn from its kinematics instead"):
        geom = visual_model(robot)
    assert geom.ngeoms == kinematic_figure(robot).ngeoms
    d = write_result_dir(tmp_path / "res", [(robot, "ctc", 0.1)], T=0.2)
    with pytest.warns(RobotLoadWarning, match="drawn from its kinematics"):
        out = export_html(d)
    data = embedded(out.read_text(encoding="utf-8"))
    assert data  # the scene was written
    with warnings.catch_warnings():
        warnings.simplefilter("error", RobotLoadWarning)  # --no-meshes: no mesh looked for, no notice
        export_html(d, out=tmp_path / "again.html", no_meshes=True)


def test_no_meshes_on_the_command_line(tmp_path, capsys, panda_robot):
    d = write_result_dir(tmp_path / "res", [(panda_robot, "ctc", 0.1)], T=0.2)
    assert main(["export-html", str(d), "--no-meshes", "--out", str(tmp_path / "p.html")]) == 0
    full = tmp_path / "full.html"
    assert main(["export-html", str(d), "--out", str(full)]) == 0
    assert (tmp_path / "p.html").stat().st_size < full.stat().st_size / 3  # no mesh embedded


def test_a_mesh_outside_the_package_roots_is_still_refused(tmp_path):
    path = _panda_without_meshes(tmp_path)
    text = path.read_text().replace("package://pkg/meshes/visual/link0.dae", "../secret.dae", 1)
    shutil.copy(resolve_robot_path("panda")[0].parents[1] / "meshes" / "visual" / "link0.dae", tmp_path / "secret.dae")
    path.write_text(text)
    with pytest.raises(RobotLoadError, match="outside the robot's package roots"):
        visual_model(load_robot(path))


def test_a_log_of_a_robot_loaded_with_options_plays_back(tmp_path):
    # a link 50 % past the triangle inequality: loads only with repair_inertia, which the log records
    text = resolve_robot_path("ur5")[0].read_text()
    root = ET.fromstring(text)
    link = next(lk for lk in root.findall("link") if lk.get("name") == "forearm_link")
    el = link.find("inertial/inertia")
    el.set("izz", repr(3 * float(el.get("ixx"))))
    p = tmp_path / "ur5_bad.urdf"
    p.write_text(ET.tostring(root, encoding="unicode"))
    with pytest.raises(RobotLoadError, match="--repair-inertia"):
        load_robot(p)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotLoadWarning)
        robot = load_robot(p, repair_inertia=True)
    assert dict(robot.load_options) == {"repair_inertia": True}
    d = write_result_dir(tmp_path / "res", [(robot, "ctc", 0.1)], T=0.2)
    log = SimLog.load(d / "ctc.npz")
    meta = {**log.meta, "robot_options": dict(robot.load_options)}
    SimLog(
        **{f: getattr(log, f) for f in ("t", "q", "v", "q_d", "v_d", "a_d", "u", "u_cmd", "saturated", "d")}, meta=meta
    ).save(d / "ctc.npz")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotLoadWarning)
        assert export_html(d, no_meshes=True).exists()
