"""Real URDFs load, or say exactly why not (issue 13 A): each class of defect, built in tmp_path
from the UR5 / Panda URDFs of example-robot-data (or a small chain) by one change.

References are independent of the loader: the unchanged URDF as loaded, closed-form projections
of principal moments, and Pinocchio's own models built from edited URDF text.
"""

from __future__ import annotations

import copy
import os
import re
import shutil
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.cli import main
from rptc_pin.errors import RobotLoadError, RobotLoadWarning, RptcError
from rptc_pin.model.inertia import judge_inertia, nearest_physical
from rptc_pin.model.robot import load_robot, resolve_robot_path
from rptc_pin.model.urdf_text import c_stderr_captured


def _sym(M):
    return np.triu(M) + np.triu(M, 1).T


def _M(robot, q):
    return _sym(pin.crba(robot.model, robot.model.createData(), q))


def _ur5() -> ET.Element:
    return ET.parse(resolve_robot_path("ur5")[0]).getroot()


def _write(tmp_path, root: ET.Element, stem: str = "robot"):
    p = tmp_path / f"{stem}.urdf"
    p.write_text(ET.tostring(root, encoding="unicode"))
    return p


def _cli(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def _link(root, name) -> ET.Element:
    return next(lk for lk in root.findall("link") if lk.get("name") == name)


def _joint(root, name) -> ET.Element:
    return next(j for j in root.findall("joint") if j.get("name") == name)


def _quiet_load(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RobotLoadWarning)  # no notice expected
        return load_robot(*args, **kwargs)


# --- a link and a joint sharing a name ---------------------------------------------------------


def test_a_link_named_like_its_joint_loads_and_locks(tmp_path, capsys):
    root = _ur5()
    # the tool link takes the name of the joint that moves it (as the SO-100 arm's "gripper")
    wrist3 = _joint(root, "wrist_3_joint")
    _link(root, "wrist_3_link").set("name", "wrist_3_joint")
    wrist3.find("child").set("link", "wrist_3_joint")
    for j in root.findall("joint"):
        if j.find("parent").get("link") == "wrist_3_link":
            j.find("parent").set("link", "wrist_3_joint")
    path = _write(tmp_path, root)
    ref = load_robot("ur5")
    for lock in ((), ("wrist_3_joint",), ("elbow_joint",)):  # locking used to crash
        r = _quiet_load(path, lock_joints=lock)
        full = load_robot("ur5", lock_joints=lock)
        assert r.joint_names == full.joint_names
        q = np.linspace(-0.9, 0.8, r.n)
        np.testing.assert_allclose(_M(r, q), _M(full, q), rtol=0, atol=1e-12)
    assert ref.n == 6
    rc, out, err = _cli(capsys, ["info", str(path), "--lock", "wrist_3_joint"])
    assert rc == 0 and err == "" and "DOF       5" in out
    # the meshes hang from the right frames (the link's, not the joint's of the same name)
    erd = resolve_robot_path("ur5")[0].parents[4]  # the folder holding example-robot-data/
    geom = _quiet_load(path).build_visual_model(package_dirs=[erd])
    ref_geom = ref.build_visual_model()
    assert [g.parentFrame for g in geom.geometryObjects] == [g.parentFrame for g in ref_geom.geometryObjects]


# --- non-finite numbers ------------------------------------------------------------------------

NON_FINITE = [
    ("link", "forearm_link", "inertial/origin", "xyz", "0 nan 0.25"),
    ("link", "forearm_link", "inertial/mass", "value", "inf"),
    ("link", "forearm_link", "inertial/inertia", "izz", "-inf"),
    ("joint", "elbow_joint", "origin", "rpy", "0 NaN 0"),
    ("joint", "elbow_joint", "axis", "xyz", "0 inf 0"),
    ("joint", "elbow_joint", "limit", "upper", "nan"),
    ("link", "forearm_link", "visual/geometry/mesh", "scale", "1 1 nan"),
]


@pytest.mark.parametrize("kind, name, path, attr, value", NON_FINITE)
def test_every_non_finite_number_is_an_error_naming_it(tmp_path, capsys, kind, name, path, attr, value):
    root = _ur5()
    owner = _link(root, name) if kind == "link" else _joint(root, name)
    el = owner.find(path)
    el.set(attr, value)
    p = _write(tmp_path, root)
    with pytest.raises(RobotLoadError) as e:
        load_robot(p)
    msg = str(e.value)
    assert f"{kind} '{name}' <{kind}/{path}> {attr}=\"{value}\" is not finite" in msg, msg
    rc, out, err = _cli(capsys, ["info", str(p)])
    assert rc == 2 and out == "" and len(err.splitlines()) == 1


# --- inertias ----------------------------------------------------------------------------------


def _forearm_izz(tmp_path, factor: float, **kwargs):
    """UR5 with the forearm's izz = factor · (ixx + iyy): factor > 1 breaks the triangle
    inequality by (factor − 1)/factor of the largest moment."""
    root = _ur5()
    el = _link(root, "forearm_link").find("inertial/inertia")
    a = float(el.get("ixx"))
    el.set("izz", repr(factor * 2 * a))
    return _write(tmp_path, root), a


def test_a_slightly_non_physical_moving_link_is_repaired_with_one_warning(tmp_path, capsys):
    path, a = _forearm_izz(tmp_path, 1.01)
    c = 1.01 * 2 * a
    with pytest.warns(RobotLoadWarning) as rec:
        r = load_robot(path)
    (w,) = [str(x.message) for x in rec]
    assert "\n" not in w
    assert "link 'forearm_link'" in w and "triangle inequality" in w
    assert "0.99 %" in w  # (c − 2a)/c = 0.01/1.01
    assert "repaired to the nearest physical inertia" in w and "--strict-inertia" in w
    # the repair is the Euclidean projection onto c = a + b: each moment moves by (c − 2a)/3
    t = (c - 2 * a) / 3
    body = r.model.inertias[3]  # the elbow joint carries the forearm
    ref_root = _ur5()
    el = _link(ref_root, "forearm_link").find("inertial/inertia")
    for k, v in (("ixx", a + t), ("iyy", a + t), ("izz", c - t)):
        el.set(k, repr(v))
    ref = _quiet_load(_write(tmp_path, ref_root, "ref"))
    np.testing.assert_allclose(body.inertia, ref.model.inertias[3].inertia, rtol=0, atol=1e-15)
    assert r.notices == (w,)
    # strict: refused, by the option, the CLI flag and the config key
    with pytest.raises(RobotLoadError, match=r"forearm_link.*strict inertia"):
        load_robot(path, strict_inertia=True)
    rc, out, err = _cli(capsys, ["info", str(path), "--strict-inertia"])
    assert rc == 2 and len(err.splitlines()) == 1 and "strict inertia" in err
    rc, out, err = _cli(capsys, ["info", str(path)])
    assert rc == 0 and err.startswith("rptc-pin: warning: ") and len(err.splitlines()) == 1

    from rptc_pin.scenario.config import config_from_dict, load_robot_spec

    runs = [{"label": "a", "controller": "ctc"}]
    cfg = config_from_dict({"robot": {"name": str(path)}, "runs": runs})
    assert cfg.robots[0].strict_inertia is False
    assert load_robot_spec(cfg.robots[0]).notices == (w,)
    with pytest.raises(RptcError, match="strict inertia"):  # the config's validation loads the robot
        config_from_dict({"robot": {"name": str(path), "strict_inertia": True}, "runs": runs})
    with pytest.raises(RptcError, match="strict_inertia must be true or false"):
        config_from_dict({"robot": {"name": str(path), "strict_inertia": "yes"}, "runs": runs})


def test_a_grossly_non_physical_moving_link_is_refused(tmp_path):
    path, _ = _forearm_izz(tmp_path, 2.0)  # a + b < c by 50 % of c
    with pytest.raises(RobotLoadError, match=r"link 'forearm_link'.*50 % of the largest.*fix the URDF"):
        load_robot(path)


def test_rounding_on_a_moving_link_passes_silently(tmp_path):
    root = _ur5()
    el = _link(root, "forearm_link").find("inertial/inertia")
    el.set("ixy", "1e-17")
    el.set("izz", "-2e-12")  # a negative moment at the 1e-10 level of the robot's inertia scale
    r = _quiet_load(_write(tmp_path, root))
    assert r.notices == ()


def test_welded_links_and_a_massless_base_are_ignored_with_one_warning(tmp_path):
    root = _ur5()
    # the base (welded) gets zero mass and an inertia; a welded sensor a negative moment
    base = _link(root, "base_link").find("inertial")
    base.find("mass").set("value", "0")
    ET.SubElement(root, "link", name="antenna").append(copy.deepcopy(_link(root, "forearm_link").find("inertial")))
    _link(root, "antenna").find("inertial/inertia").set("izz", "-3.5e-3")
    j = ET.SubElement(root, "joint", name="antenna_joint", type="fixed")
    ET.SubElement(j, "parent", link="base_link")
    ET.SubElement(j, "child", link="antenna")
    with pytest.warns(RobotLoadWarning) as rec:
        r = load_robot(_write(tmp_path, root))
    (w,) = [str(x.message) for x in rec]
    assert "welded to the base" in w and "'base_link' (zero mass" in w and "'antenna' (" in w
    ref = load_robot("ur5")
    q = np.linspace(-1, 1, 6)
    np.testing.assert_array_equal(_M(r, q), _M(ref, q))  # they cannot affect M(q)


def test_nearest_physical_against_closed_forms():
    # one active constraint: c = a + b, each moment moved by the excess / 3
    np.testing.assert_allclose(nearest_physical([1.0, 2.0, 3.3]), [1.1, 2.1, 3.2], rtol=1e-14)
    # a negative moment with the other two equal: b ≤ a + c and c ≤ a + b both active, a → 0
    np.testing.assert_allclose(nearest_physical([-0.3, 1.0, 1.0]), [0.0, 1.0, 1.0], atol=1e-15)
    # far from the cone: the apex
    np.testing.assert_array_equal(nearest_physical([-1.0, -1.0, -1.0]), np.zeros(3))
    # a physical inertia is its own projection, and every projection is physical and no farther
    rng = np.random.default_rng(5)
    for _ in range(200):
        p = rng.normal(size=3)
        x = nearest_physical(p)
        s = np.sort(x)
        assert s[2] <= s[0] + s[1] + 1e-12
        for _ in range(20):  # no random physical point is nearer
            y = np.abs(rng.normal(size=3))
            y = y if np.sort(y)[2] <= np.sort(y)[0] + np.sort(y)[1] else np.full(3, y.mean())
            assert np.linalg.norm(x - p) <= np.linalg.norm(y - p) + 1e-12


def test_judge_inertia_kinds():
    j_ref = 10.0
    assert judge_inertia(1.0, np.diag([1.0, 1.0, 1.5]), j_ref).kind == "physical"
    assert judge_inertia(1.0, np.diag([1.0, 1.0, 2.0 + 1e-9]), j_ref).kind == "rounding"  # 1e-10 of j_ref
    # as small, but the whole of the link's own inertia: repaired, whatever the robot's scale
    assert judge_inertia(1.0, np.diag([0.0, 0.0, 1e-9]), j_ref).kind == "slight"
    assert judge_inertia(1.0, np.diag([1.0, 1.0, 2.1]), j_ref).kind == "slight"  # 4.8 %
    assert judge_inertia(1.0, np.diag([1.0, 1.0, 2.3]), j_ref).kind == "gross"  # 13 %
    assert judge_inertia(0.0, np.diag([1e-6, 1e-6, 1e-6]), j_ref).kind == "slight"  # 1e-7 of j_ref: zeroed
    np.testing.assert_array_equal(judge_inertia(0.0, np.diag([1e-6] * 3), j_ref).repaired, np.zeros((3, 3)))
    assert judge_inertia(0.0, np.diag([0.1, 0.1, 0.1]), j_ref).kind == "gross"
    assert judge_inertia(-1.0, np.eye(3), j_ref).kind == "gross"


# --- mimic joints ------------------------------------------------------------------------------


def _ur5_with_mimic(tmp_path, multiplier=-2.0, offset=0.3):
    root = _ur5()
    ET.SubElement(
        _joint(root, "wrist_2_joint"), "mimic", joint="wrist_1_joint", multiplier=repr(multiplier), offset=repr(offset)
    )
    return _write(tmp_path, root)


def test_a_free_mimic_joint_is_refused_never_an_independent_dof(tmp_path, capsys):
    path = _ur5_with_mimic(tmp_path)
    rule = r"'wrist_2_joint' mimics 'wrist_1_joint' \(q = -2·q_wrist_1_joint \+ 0.3\)"
    with pytest.raises(RobotLoadError, match=rule):
        load_robot(path)
    with pytest.raises(RobotLoadError, match=r"is locked while 'wrist_1_joint' moves"):
        load_robot(path, lock_joints=["wrist_2_joint"])
    rc, out, err = _cli(capsys, ["info", str(path)])
    assert rc == 2 and len(err.splitlines()) == 1 and "mimic" in err


def test_locking_a_joint_locks_its_mimic_joint_where_the_rule_puts_it(tmp_path):
    path = _ur5_with_mimic(tmp_path)
    r = _quiet_load(path, lock_joints=["wrist_1_joint"])
    assert r.locked_joints == ("wrist_1_joint", "wrist_2_joint")
    assert r.locked_values == (0.0, -2.0 * 0.0 + 0.3)
    # reference: the plain UR5 with both joints locked at those values by Pinocchio itself
    ur5 = load_robot("ur5", lock_joints=())
    full = ur5.model
    q_ref = np.zeros(6)
    q_ref[full.joints[full.getJointId("wrist_2_joint")].idx_q] = 0.3
    ids = [full.getJointId("wrist_1_joint"), full.getJointId("wrist_2_joint")]
    red = pin.buildReducedModel(full, ids, q_ref)
    q = np.array([0.2, -0.7, 1.1, 0.4])
    ref_M = _sym(pin.crba(red, red.createData(), q))
    np.testing.assert_allclose(_M(r, q), ref_M, rtol=0, atol=1e-12)


# --- floating base and limbs -------------------------------------------------------------------


def test_a_floating_root_joint_is_fixed_with_a_notice(tmp_path):
    root = _ur5()  # its base_link hangs from a link "world" by a fixed joint: make it floating
    j = _joint(root, "world_joint")
    j.set("type", "floating")
    j.set("name", "world_float")
    with pytest.warns(RobotLoadWarning, match=r"floating joint 'world_float' made fixed: base link 'world'"):
        r = load_robot(_write(tmp_path, root))
    ref = load_robot("ur5")
    q = np.linspace(-1, 1, 6)
    np.testing.assert_allclose(_M(r, q), _M(ref, q), rtol=0, atol=1e-12)


def test_several_limbs_on_the_base_are_named_with_the_joints_to_lock(tmp_path, capsys):
    root = _ur5()
    # a second arm: a copy of the shoulder-pan joint and link, renamed, on the same base
    link = copy.deepcopy(_link(root, "shoulder_link"))
    link.set("name", "left_shoulder_link")
    joint = copy.deepcopy(_joint(root, "shoulder_pan_joint"))
    joint.set("name", "left_pan_joint")
    joint.find("child").set("link", "left_shoulder_link")
    root.extend([link, joint])
    path = _write(tmp_path, root)
    with pytest.warns(RobotLoadWarning, match=r"2 limbs hang from it") as rec:
        r = load_robot(path)
    assert "'shoulder_pan_joint' (6 joints)" in str(rec[0].message)
    assert "'left_pan_joint' (1 joint)" in str(rec[0].message)
    assert "to keep only the limb of 'shoulder_pan_joint', lock left_pan_joint " in str(rec[0].message)
    assert set(r.limbs) == {tuple(load_robot("ur5").joint_names), ("left_pan_joint",)}
    r1 = _quiet_load(path, lock_joints=["left_pan_joint"])  # one limb left: no notice
    assert r1.limbs == (r1.joint_names,)
    rc, out, err = _cli(capsys, ["info", str(path)])
    assert rc == 0 and re.search(r"limb \d    left_pan_joint\n", out)


# --- third-party parser noise ------------------------------------------------------------------


def test_c_level_stderr_is_captured_into_the_message(tmp_path, capfd):
    root = _ur5()
    lim = _joint(root, "elbow_joint").find("limit")
    _joint(root, "elbow_joint").remove(lim)  # yourdfpy accepts this, urdfdom refuses it
    path = _write(tmp_path, root)
    capfd.readouterr()
    with pytest.raises(RobotLoadError) as e:
        load_robot(path)
    out, err = capfd.readouterr()
    assert err == "" and out == ""
    msg = str(e.value)
    assert "\n" not in msg
    assert re.search(r"parser said: .*elbow_joint.*does not specify limits", msg), msg
    assert "/project/urdfdom" not in msg
    with c_stderr_captured() as said:
        os.write(2, b"Error:   first\n at line 3 in /x/y.cpp\nError: second\n")
    assert said == ["first; second"]
    assert capfd.readouterr().err == ""


# --- meshes ------------------------------------------------------------------------------------


def _panda_package(tmp_path, mesh_uri_of_link0: str | None = None, drop_meshes: bool = False):
    """A copy of Panda's URDF in tmp/pkg/robot.urdf whose link0 visual mesh is ``mesh_uri``."""
    urdf = resolve_robot_path("panda")[0]
    root = ET.parse(urdf).getroot()
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    meshes = urdf.parents[1] / "meshes"
    if not drop_meshes:
        shutil.copytree(meshes, pkg / "meshes")
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename")
        mesh.set("filename", "package://pkg/meshes/" + fn.split("/meshes/", 1)[1])
    if mesh_uri_of_link0 is not None:
        _link(root, "panda_link0").find("visual/geometry/mesh").set("filename", mesh_uri_of_link0)
    (pkg / "package.xml").write_text("<package><name>pkg</name></package>")
    return _write(pkg, root), pkg, meshes


def test_meshes_resolve_in_the_own_package_and_by_package_dir(tmp_path):
    path, pkg, meshes = _panda_package(tmp_path)
    g = load_robot(path).build_visual_model()
    assert g.ngeoms == load_robot("panda").build_visual_model().ngeoms
    # meshes elsewhere: found with --package-dir, and the error says so without it
    other = tmp_path / "elsewhere"
    other.mkdir()
    shutil.move(str(pkg / "meshes"), str(other / "pkg"))
    (other / "pkg" / "meshes").mkdir()
    for f in list((other / "pkg").iterdir()):
        if f.name != "meshes":
            shutil.move(str(f), str(other / "pkg" / "meshes" / f.name))
    robot = load_robot(path)
    with pytest.raises(RobotLoadError, match=r"visual mesh 'package://pkg/meshes/.*no such file.*--package-dir DIR"):
        robot.build_visual_model()
    assert robot.build_visual_model(package_dirs=[other]).ngeoms == g.ngeoms


def test_a_mesh_outside_the_package_roots_is_not_read_unless_allowed(tmp_path):
    secret = tmp_path / "secret.dae"
    shutil.copy(resolve_robot_path("panda")[0].parents[1] / "meshes" / "visual" / "link0.dae", secret)
    for uri in (str(secret), "package://pkg/../secret.dae", "../secret.dae"):
        d = tmp_path / f"case{abs(hash(uri))}"
        d.mkdir()
        path, _, _ = _panda_package(d, uri)
        shutil.copy(secret, d / "secret.dae")
        robot = load_robot(path)
        with pytest.raises(RobotLoadError, match=r"outside the robot's package roots.*--allow-outside-meshes"):
            robot.build_visual_model()
        assert robot.build_visual_model(allow_outside_meshes=True).ngeoms > 0


def test_run_html_checks_meshes_before_simulating(tmp_path, capsys):
    # a missing mesh is drawn from the kinematics (tests/test_models_playback.py); one outside the
    # package roots is refused, before anything is simulated
    shutil.copy(resolve_robot_path("panda")[0].parents[1] / "meshes" / "visual" / "link0.dae", tmp_path / "x.dae")
    path, pkg, _ = _panda_package(tmp_path, "../x.dae")
    out = tmp_path / "out"
    rc, stdout, err = _cli(capsys, ["run", str(path), "--html", "--out", str(out), "--duration", "0.01"])
    errors = [line for line in err.splitlines() if "error:" in line]  # (a note on --duration may precede it)
    assert rc == 2 and len(errors) == 1, err
    assert "x.dae" in errors[0] and "--allow-outside-meshes" in errors[0]
    assert not out.exists() or not any(out.iterdir())  # nothing simulated, nothing written


# --- bounds in chunks --------------------------------------------------------------------------


def test_bounds_in_tiny_chunks_equal_one_batch(monkeypatch, paper_robot, capsys):
    from rptc_pin.design import bounds as bmod
    from rptc_pin.model.model_pair import make_model_pair

    pair = make_model_pair(paper_robot, nominal_scale=0.8, uncertainty=0.1, seed=4)
    lo, hi = paper_robot.lower, paper_robot.upper
    # reference: the whole batch at once, as one array (the definition)
    N, seed = 3000, 9
    qs = bmod.sample_postures(lo, hi, N, seed)
    chunks = list(bmod.posture_chunks(lo, hi, N, seed, chunk=7))
    np.testing.assert_array_equal(np.vstack(chunks), qs)
    assert max(len(c) for c in chunks) <= 7
    lam = np.linalg.eigvalsh(bmod.mass_matrices(pair.nominal, qs))
    kw = {"lower": lo, "upper": hi, "samples": N, "seed": seed}
    ref = bmod.compute_bounds(pair.nominal, refine=0, **kw)
    assert 1.0 / ref.gamma2 == lam[:, 0].min() and 1.0 / ref.gamma1 == lam[:, -1].max()
    lam_t = np.linalg.eigvalsh(bmod.mass_matrices(pair.true, qs))
    E = np.max(np.abs(1.0 - ref.M0 / lam_t), axis=1)
    check = bmod.check_assumption(ref, pair.true)
    assert check.E_max_true == E.max()
    np.testing.assert_array_equal(check.q_E_max, qs[int(np.argmax(E))])
    # the same with chunks of 5 postures, and with refinement
    full = bmod.compute_bounds(pair.nominal, **kw)
    assert capsys.readouterr().err == ""  # short work: no estimate, no progress
    monkeypatch.setattr(bmod, "CHUNK_BYTES", 5 * 8 * 2 * 2)
    assert bmod.chunk_size(2) == 5
    assert bmod.compute_bounds(pair.nominal, refine=0, **kw).to_dict() == ref.to_dict()
    assert bmod.compute_bounds(pair.nominal, **kw).to_dict() == full.to_dict()
    assert bmod.check_assumption(ref, pair.true).to_dict() == check.to_dict()


def test_long_bounds_work_prints_an_estimate_and_progress(monkeypatch, paper_robot, capsys):
    from rptc_pin.design import bounds as bmod

    monkeypatch.setattr(bmod, "PROGRESS_AFTER", 0.0)
    bmod.compute_bounds(paper_robot, samples=2000, refine=1)
    err = capsys.readouterr().err
    assert re.search(r"rptc-pin: bounds: 2000 postures of a 2-DOF model, then refinement from 2, about \d+ s", err)
    assert "refining from 2 postures" in err


def test_automatic_gripper_locks_take_the_joint_a_finger_mimics(tmp_path):
    root = _ur5()
    # wrist_3 becomes "hand_joint"; a finger on it mimics it
    _joint(root, "wrist_3_joint").set("name", "hand_joint")
    finger = copy.deepcopy(_joint(root, "hand_joint"))
    finger.set("name", "finger_joint")
    finger.find("parent").set("link", "wrist_3_link")
    finger.find("child").set("link", "finger")
    ET.SubElement(finger, "mimic", joint="hand_joint", multiplier="0.5")
    root.append(finger)
    root.append(copy.deepcopy(_link(root, "wrist_3_link")))
    root[-1].set("name", "finger")
    path = _write(tmp_path, root)
    r = _quiet_load(path)
    assert r.joint_names == load_robot("ur5").joint_names[:5]
    assert set(r.locked_joints) == {"hand_joint", "finger_joint"}
    # a mimic rule naming no joint: refused unless the mimic joint is locked
    finger.find("mimic").set("joint", "nothing")
    path = _write(tmp_path, root, "broken")
    with pytest.raises(RobotLoadError, match=r"'finger_joint' mimics 'nothing', which is not a movable joint"):
        load_robot(path, lock_joints=())
    assert _quiet_load(path, lock_joints=["finger_joint"]).n == 6


def test_frame_lookups_say_which_kind(tmp_path):
    root = _ur5()
    _link(root, "wrist_3_link").set("name", "wrist_3_joint")
    for j in root.findall("joint"):
        for end in ("parent", "child"):
            if j.find(end).get("link") == "wrist_3_link":
                j.find(end).set("link", "wrist_3_joint")
    r = _quiet_load(_write(tmp_path, root))
    body, joint = r.frame_id("wrist_3_joint", "body"), r.frame_id("wrist_3_joint", "joint")
    assert body != joint
    assert r.model.frames[body].type == pin.FrameType.BODY and r.model.frames[joint].type == pin.FrameType.JOINT
    with pytest.raises(RobotLoadError, match=r"no op frame 'nope'"):
        r.frame_id("nope", "op")


def test_a_negative_armature_in_the_srdf_is_an_error(tmp_path):
    root = _ur5()
    path = _write(tmp_path, root)
    (tmp_path / "robot.srdf").write_text(
        '<?xml version="1.0"?><robot name="ur5"><rotor_params>'
        '<joint name="elbow_joint" mass="-1" gear_ratio="2.0"/></rotor_params></robot>'
    )
    with pytest.raises(RobotLoadError, match=r"non-finite or negative armature for joint\(s\) elbow_joint"):
        load_robot(path)


NEAR_SINGULAR_URDF = """<?xml version="1.0"?>
<robot name="near_singular">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="2.0"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0 0 0"/><mass value="1e-9"/>
    <inertia ixx="1e-13" ixy="0" ixz="0" iyy="1e-13" iyz="0" izz="1e-13"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.2 0 0"/><mass value="1.0"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="50" velocity="3"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="3"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="3"/></joint>
</robot>
"""


def test_a_nearly_singular_inertia_matrix_is_named_with_its_joints(tmp_path):
    """j2 and j3 turn about the same axis through the same point and j2's own link is nearly
    massless: M(q) has an eigenvalue ≈ 1e-13 along (j2, −j3) against ≈ 0.05. It loads (M is
    positive definite), with one notice naming the joints and the way out (lock or armature);
    the bundled arms load without it."""
    path = tmp_path / "near_singular.urdf"
    path.write_text(NEAR_SINGULAR_URDF)
    with pytest.warns(RobotLoadWarning, match=r"nearly singular .* along joint\(s\) j[23], j[23]: .* lock them"):
        robot = load_robot(str(path))
    assert any("nearly singular" in line for line in robot.notices)
    M = _M(robot, robot.neutral())
    w = np.linalg.eigvalsh(M)
    assert w[0] < 1e-9 * w[-1]  # the notice's premise, by numpy
    for name in ("paper_2dof", "ur5", "panda"):
        assert not any("nearly singular" in line for line in load_robot(name).notices)
