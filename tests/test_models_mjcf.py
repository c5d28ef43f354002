"""MJCF arms (issue 24 A): hand-written MuJoCo files in tmp_path. References: the URDF the MJCF was
converted from (by the independent writer below, numbers in full precision), MuJoCo's own model of
the same file, and closed forms of actuator limits."""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.cli import main
from rptc_pin.errors import RobotLoadError, RobotLoadWarning
from rptc_pin.model.robot import load_robot, resolve_robot_path

mujoco = pytest.importorskip("mujoco")


def _f(v) -> str:
    return " ".join(repr(float(x)) for x in np.atleast_1d(v))


def urdf_to_mjcf(urdf_text: str) -> str:
    """An MJCF of a URDF chain or tree (revolute/prismatic/fixed joints), every number in full
    precision: a joint's origin becomes its child body's pos/quat, an <inertial> a fullinertia."""
    root = ET.fromstring(urdf_text)
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}
    children: dict[str, list[str]] = {}
    for child, j in joints.items():
        children.setdefault(j.find("parent").get("link"), []).append(child)
    links = {lk.get("name"): lk for lk in root.findall("link")}
    base = next(n for n in links if n not in joints)

    def quat(rpy) -> np.ndarray:
        q = pin.Quaternion(pin.rpy.rpyToMatrix(np.array(rpy)))
        return np.array([q.w, q.x, q.y, q.z])

    def body(name: str) -> str:
        link = links[name]
        j = joints[name]
        o = j.find("origin")
        xyz = [float(x) for x in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        rpy = [float(x) for x in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
        out = f'<body name="{name}" pos="{_f(xyz)}" quat="{_f(quat(rpy))}">'
        inertial = link.find("inertial")
        if inertial is not None and float(inertial.find("mass").get("value")) == 0:  # as MuJoCo takes it
            out += '<inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>'
        elif inertial is not None:
            io = inertial.find("origin")
            ixyz = [float(x) for x in (io.get("xyz", "0 0 0") if io is not None else "0 0 0").split()]
            irpy = [float(x) for x in (io.get("rpy", "0 0 0") if io is not None else "0 0 0").split()]
            el = inertial.find("inertia")
            v = {k: float(el.get(k, 0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
            R = pin.rpy.rpyToMatrix(np.array(irpy))
            inertia = (
                R
                @ np.array(
                    [[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]]
                )
                @ R.T
            )
            full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
            out += (
                f'<inertial pos="{_f(ixyz)}" mass="{float(inertial.find("mass").get("value"))!r}" '
                f'fullinertia="{_f(full)}"/>'
            )
        kind = j.get("type")
        if kind in ("revolute", "continuous", "prismatic"):
            ax = j.find("axis")
            axis = ax.get("xyz") if ax is not None else "1 0 0"
            lim = j.find("limit")
            rng = ""
            if kind != "continuous" and lim is not None:
                rng = f' range="{_f([float(lim.get("lower")), float(lim.get("upper"))])}"'
            typ = "slide" if kind == "prismatic" else "hinge"
            eff = float(lim.get("effort", 0)) if lim is not None else 0.0
            frc = f' actuatorfrcrange="{_f([-eff, eff])}"' if eff > 0 else ""
            out += f'<joint name="{j.get("name")}" type="{typ}" axis="{axis}"{rng}{frc}/>'
        for c in children.get(name, []):
            out += body(c)
        return out + "</body>"

    inner = "".join(body(c) for c in children.get(base, []))
    return (
        f'<mujoco model="{root.get("name")}"><compiler angle="radian" inertiafromgeom="false" '
        f'autolimits="true"/><worldbody>{inner}</worldbody></mujoco>'
    )


def M(robot, q):
    Mq = pin.crba(robot.model, robot.model.createData(), q)
    return np.triu(Mq) + np.triu(Mq, 1).T


def quiet_urdf(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotLoadWarning)
        return load_robot(path)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_an_mjcf_conversion_of_a_urdf_arm_has_the_same_mass_matrix(tmp_path, name):
    ref = quiet_urdf(name)
    text = ET.fromstring(resolve_robot_path(name)[0].read_text())
    for link in text.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    p = tmp_path / f"{name}.xml"
    p.write_text(urdf_to_mjcf(ET.tostring(text, encoding="unicode")))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotLoadWarning)
        got = load_robot(p, lock_joints=ref.locked_joints)
    assert got.model_format == "mjcf" and got.joint_names == ref.joint_names
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(ref.lower, ref.upper)
        np.testing.assert_allclose(M(got, q), M(ref, q), rtol=0, atol=1e-12 * np.abs(M(ref, q)).max())
        g_ref = pin.computeGeneralizedGravity(ref.model, ref.model.createData(), q)
        g_got = pin.computeGeneralizedGravity(got.model, got.model.createData(), q)
        np.testing.assert_allclose(g_got, g_ref, rtol=0, atol=1e-12 * np.abs(g_ref).max())
    np.testing.assert_array_equal(got.effort_limit, ref.effort_limit)  # actuatorfrcrange
    np.testing.assert_allclose(got.lower, ref.lower, rtol=1e-15)


ARM_WITH_PROP = """<mujoco model="arm2">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81"/>
  <default><joint damping="0.5" armature="0.02"/><geom density="1000"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="upper" pos="0 0 0.5">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-2 2" frictionloss="0.3"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.04"/>
      <body name="lower" pos="0.4 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0"/>
        <geom type="box" pos="0.15 0 0" size="0.15 0.03 0.03"/>
        <body name="tip" pos="0.3 0 0"><geom type="sphere" size="0.05"/></body>
      </body>
    </body>
    <body name="ball" pos="0.6 0.5 0.1"><freejoint name="ball_free"/><geom type="sphere" size="0.1"/></body>
    <body name="goal" pos="0.2 0.2 0.0">
      <joint name="goal_x" type="slide" axis="1 0 0" range="-1 1"/>
      <geom type="sphere" size="0.02" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="shoulder" gear="50" ctrlrange="-1 1"/>
    <motor joint="elbow" gear="20" ctrlrange="-2 2" forcelimited="true" forcerange="-1.5 1.5"/>
  </actuator>
</mujoco>
"""


def test_an_mjcf_arm_with_a_free_prop_and_a_goal_marker(tmp_path, capsys):
    p = tmp_path / "arm2.xml"
    p.write_text(ARM_WITH_PROP)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always", RobotLoadWarning)
        robot = load_robot(p)
    lines = [str(w.message) for w in rec]
    assert robot.joint_names == ("shoulder", "elbow") and robot.n == 2
    assert any(
        "left out 2 bodies" in s and "'ball' (free: ball_free)" in s and "'goal' (sliding: goal_x)" in s for s in lines
    ), lines
    assert any(
        "damping [0.5, 0.5]" in s and "frictionloss [0.3, 0.0]" in s and 'viscous = "model"' in s for s in lines
    ), lines
    # effort limits: motor 1 × gear 50; a force-limited actuator 1.5 × gear 20 (ctrlrange × gear would be 40)
    np.testing.assert_allclose(robot.effort_limit, [50.0, 30.0], rtol=1e-15)
    assert robot.continuous.tolist() == [False, True]
    np.testing.assert_allclose(robot.lower, [-2.0, -np.pi])
    np.testing.assert_allclose(robot.armature, [0.02, 0.02])
    np.testing.assert_allclose(robot.model.damping, [0.5, 0.5])
    np.testing.assert_allclose(robot.model.friction, [0.3, 0.0])
    assert robot.gravity == pytest.approx(9.81)
    # against MuJoCo's own model of the file, the prop's and the goal's joints where the file puts them
    mj = mujoco.MjModel.from_xml_path(str(p))
    d = mujoco.MjData(mj)
    dof = [int(mj.jnt_dofadr[mj.joint(n).id]) for n in robot.joint_names]
    q = np.array([0.7, -1.2])
    d.qpos[[int(mj.jnt_qposadr[mj.joint(n).id]) for n in robot.joint_names]] = q
    mujoco.mj_forward(mj, d)
    Mfull = np.zeros((mj.nv, mj.nv))
    if hasattr(d, "qM"):
        mujoco.mj_fullM(mj, Mfull, d.qM)
    else:
        mujoco.mj_fullM(mj, d, Mfull)
    np.testing.assert_allclose(M(robot, q), Mfull[np.ix_(dof, dof)], rtol=1e-12)
    g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    np.testing.assert_allclose(g, d.qfrc_bias[dof], rtol=1e-12)
    assert main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "shoulder" in out and "ball_free" not in out


def test_the_mujoco_plant_compiles_the_same_mjcf_and_agrees(tmp_path):
    from rptc_pin.model.model_pair import make_model_pair
    from rptc_pin.plant.mujoco import build_mujoco_plant, model_differences

    p = tmp_path / "arm2.xml"
    p.write_text(ARM_WITH_PROP)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotLoadWarning)
        robot = load_robot(p)
    pair = make_model_pair(robot, uncertainty=0.2, seed=1)
    plant = build_mujoco_plant(robot, pair.true)
    assert plant.urdf_inertia_rel_diff <= 1e-12  # MuJoCo's reading of the file against Pinocchio's
    diffs = model_differences(plant, pair.true, robot.lower, robot.upper, states=20)
    assert diffs["mass_matrix_rel_diff"] <= 1e-9 and diffs["bias_rel_diff"] <= 1e-9


def test_locking_an_mjcf_joint_welds_it_in_both_readings(tmp_path):
    from rptc_pin.model.model_pair import make_model_pair
    from rptc_pin.plant.mujoco import build_mujoco_plant, model_differences

    text = ARM_WITH_PROP.replace('range="-2 2" frictionloss', 'range="0.3 2" frictionloss')  # locked at 0.3
    p = tmp_path / "arm2.xml"
    p.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotLoadWarning)
        robot = load_robot(p, lock_joints=["shoulder"])
    assert robot.joint_names == ("elbow",) and robot.locked_values == (0.3,)
    pair = make_model_pair(robot)
    plant = build_mujoco_plant(robot, pair.true)
    diffs = model_differences(plant, pair.true, robot.lower, robot.upper, states=10)
    assert diffs["mass_matrix_rel_diff"] <= 1e-9 and diffs["bias_rel_diff"] <= 1e-9


def test_an_mjcf_pinocchio_misreads_is_refused(tmp_path):
    # Pinocchio's reader takes no inertia from geoms that collide with nothing; MuJoCo's does
    text = ARM_WITH_PROP.replace('<geom density="1000"/>', '<geom density="1000" contype="0" conaffinity="0"/>')
    p = tmp_path / "arm2.xml"
    p.write_text(text)
    m = pin.buildModelFromMJCF(str(p))
    mj = mujoco.MjModel.from_xml_path(str(p))
    if abs(m.inertias[1].mass - mj.body_mass[mj.body("upper").id]) < 1e-9:
        pytest.skip("this Pinocchio reads such geoms as MuJoCo does")
    with pytest.raises(RobotLoadError, match="Pinocchio's and MuJoCo's readings of the MJCF differ"):
        load_robot(p)


def test_playback_draws_the_mjcfs_own_geoms_without_the_floor(tmp_path):
    import coal

    from rptc_pin.playback import export_html
    from rptc_pin.playback.fallback import visual_model
    from tests.test_playback import write_result_dir

    text = ARM_WITH_PROP.replace('<geom type="capsule"', '<geom name="upper_geom" type="capsule"')
    p = tmp_path / "arm2.xml"
    p.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotLoadWarning)
        robot = load_robot(p)
        geom = visual_model(robot)
    names = [o.name for o in geom.geometryObjects]
    assert "upper_geom" in names
    assert not any(isinstance(o.geometry, (coal.Plane, coal.Halfspace)) for o in geom.geometryObjects)
    assert any(o.parentJoint == robot.model.getJointId("elbow") for o in geom.geometryObjects)
    d = write_result_dir(tmp_path / "res", [(robot, "ctc", 0.1)], T=0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotLoadWarning)
        assert export_html(d).stat().st_size > 0


def test_a_free_joint_at_the_arms_root_is_fixed_with_a_notice(tmp_path):
    from rptc_pin.model.model_pair import make_model_pair
    from rptc_pin.plant.mujoco import build_mujoco_plant, model_differences

    text = ARM_WITH_PROP.replace(
        '<body name="upper" pos="0 0 0.5">',
        '<body name="torso" pos="0 0 0.5"><freejoint/>'
        '<geom type="box" size="0.1 0.1 0.1"/><body name="upper" pos="0 0 0.2">',
    )
    text = text.replace('<body name="ball"', '</body><body name="ball"')
    p = tmp_path / "floating.xml"
    p.write_text(text)
    with pytest.warns(RobotLoadWarning, match="free joint\\(s\\) at the root made fixed: base body 'torso'"):
        robot = load_robot(p)
    assert robot.joint_names == ("shoulder", "elbow")
    pair = make_model_pair(robot)
    plant = build_mujoco_plant(robot, pair.true)
    diffs = model_differences(plant, pair.true, robot.lower, robot.upper, states=10)
    assert diffs["mass_matrix_rel_diff"] <= 1e-9 and diffs["bias_rel_diff"] <= 1e-9
