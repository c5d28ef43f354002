"""Robot loading (rptc_pin.model.robot.load_robot): DOF, joint names, limits, locking, continuous joints.

References are independent of the loader: limits and masses are read back from the URDF text with
ElementTree, and the model's dynamics are compared with what the URDF says.
"""

from __future__ import annotations

import os
import time
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.errors import RobotLoadError, RobotLoadWarning, RptcError
from rptc_pin.model.robot import bundled_robot_names, load_robot

PI = np.pi


# --- helpers -----------------------------------------------------------------------------------


def _urdf(joints: list[tuple[str, str, str | None]], *, name: str = "arm") -> str:
    """A serial chain base -> l1 -> l2 ... with one joint per entry (name, type, limit xml | None).

    Each joint sits 0.2 m along x (and 0.1 m up) from its parent's frame, so M(q) depends on
    the angles; every moving link has mass 1 kg, its COM 0.1 m along x of its frame (off the
    z axes used here) and a small valid inertia, so every joint moves mass.
    """
    links = ['<link name="base"/>']
    js = []
    for k, (jname, jtype, limit) in enumerate(joints, start=1):
        links.append(
            f'<link name="l{k}"><inertial><origin xyz="0.1 0 0"/><mass value="1.0"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
        )
        parent = "base" if k == 1 else f"l{k - 1}"
        js.append(
            f'<joint name="{jname}" type="{jtype}"><parent link="{parent}"/><child link="l{k}"/>'
            f'<origin xyz="0.2 0 0.1"/><axis xyz="0 0 1"/>{limit or ""}</joint>'
        )
    return f'<?xml version="1.0"?>\n<robot name="{name}">' + "".join(links + js) + "</robot>\n"


def _lim(lo: float, hi: float, effort: float = 10.0, vel: float = 2.0) -> str:
    return f'<limit lower="{lo!r}" upper="{hi!r}" effort="{effort!r}" velocity="{vel!r}"/>'


def _write(tmp_path, text: str, stem: str = "arm"):
    p = tmp_path / f"{stem}.urdf"
    p.write_text(text)
    return p


def _urdf_joints(path) -> dict[str, ET.Element]:
    return {j.get("name"): j for j in ET.parse(path).getroot().findall("joint")}


def _world_fixed_links(path) -> set[str]:
    """Links rigidly attached to the root (only fixed joints between them and the root)."""
    root = ET.parse(path).getroot()
    children = {j.find("child").get("link") for j in root.findall("joint")}
    fixed = {lk.get("name") for lk in root.findall("link")} - children  # the root link(s)
    grew = True
    while grew:
        grew = False
        for j in root.findall("joint"):
            if j.get("type") == "fixed" and j.find("parent").get("link") in fixed:
                c = j.find("child").get("link")
                if c not in fixed:
                    fixed.add(c)
                    grew = True
    return fixed


def _urdf_masses(path) -> dict[str, float]:
    out = {}
    for lk in ET.parse(path).getroot().findall("link"):
        m = lk.find("inertial/mass")
        out[lk.get("name")] = float(m.get("value")) if m is not None else 0.0
    return out


# --- bundled robots ----------------------------------------------------------------------------

EXPECTED_DOF = {"paper_2dof": 2, "ur3": 6, "ur5": 6, "ur10": 6, "panda": 7}


def test_bundled_names_are_the_documented_ones():
    assert bundled_robot_names() == sorted(EXPECTED_DOF)


@pytest.mark.parametrize("name", sorted(EXPECTED_DOF))
def test_bundled_robot_dof_names_and_limits_match_the_urdf(name):
    robot = load_robot(name)
    n = EXPECTED_DOF[name]
    assert robot.n == n
    assert robot.model.nq == robot.model.nv == n
    assert len(robot.joint_names) == n
    assert robot.joint_names == tuple(robot.model.names[j] for j in range(1, robot.model.njoints))
    for arr in (robot.lower, robot.upper, robot.effort_limit, robot.velocity_limit, robot.armature):
        assert arr.shape == (n,)
        assert not arr.flags.writeable

    # Limits read back from the URDF file itself (none of these robots has a continuous joint).
    joints = _urdf_joints(robot.urdf_path)
    for i, jn in enumerate(robot.joint_names):
        j = joints[jn]
        assert j.get("type") in ("revolute", "prismatic")
        lim = j.find("limit")
        assert robot.lower[i] == pytest.approx(float(lim.get("lower")), abs=1e-12)
        assert robot.upper[i] == pytest.approx(float(lim.get("upper")), abs=1e-12)
        assert robot.effort_limit[i] == pytest.approx(float(lim.get("effort")), abs=1e-12)
        assert robot.velocity_limit[i] == pytest.approx(float(lim.get("velocity")), abs=1e-12)
    assert not robot.continuous.any()
    assert np.all(robot.lower < robot.upper)
    assert np.all((robot.neutral() >= robot.lower) & (robot.neutral() <= robot.upper))

    # Locking fingers / merging fixed links must keep every kilogram that moves.
    masses = _urdf_masses(robot.urdf_path)
    moving = sum(m for lk, m in masses.items() if lk not in _world_fixed_links(robot.urdf_path))
    assert robot.link_masses.sum() == pytest.approx(moving, rel=1e-12)
    assert np.all(robot.link_masses > 0)


def test_ur5_joint_names_and_limits(ur5_robot):
    assert ur5_robot.joint_names == (
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    )
    np.testing.assert_allclose(ur5_robot.upper, [2 * PI, 2 * PI, PI, 2 * PI, 2 * PI, 2 * PI], atol=1e-6)
    np.testing.assert_allclose(ur5_robot.lower, -ur5_robot.upper, atol=0)
    assert ur5_robot.gravity == 9.81
    np.testing.assert_array_equal(ur5_robot.armature, np.zeros(6))


def test_panda_fingers_are_locked(panda_robot):
    assert panda_robot.joint_names == tuple(f"panda_joint{k}" for k in range(1, 8))
    assert panda_robot.locked_joints == ("panda_finger_joint1", "panda_finger_joint2")
    assert panda_robot.locked_values == (0.0, 0.0)  # 0 is inside the fingers' [0, 0.04] m
    joints = _urdf_joints(panda_robot.urdf_path)
    assert joints["panda_finger_joint1"].get("type") == "prismatic"
    # joint 4 has an all-negative range: the home posture is clipped into it
    i4 = panda_robot.joint_names.index("panda_joint4")
    assert panda_robot.upper[i4] < 0
    assert panda_robot.neutral()[i4] == panda_robot.upper[i4]

    # panda_finger_joint2 mimics panda_finger_joint1: never two independent fingers
    with pytest.raises(RobotLoadError, match="'panda_finger_joint2' mimics 'panda_finger_joint1'") as e:
        load_robot("panda", lock_joints=())
    assert "\n" not in str(e.value)
    one = load_robot("panda", lock_joints=("panda_finger_joint1",))  # its mimic joint follows it
    assert one.locked_joints == ("panda_finger_joint1", "panda_finger_joint2")
    assert one.n == 7
    assert one.link_masses.sum() == pytest.approx(panda_robot.link_masses.sum(), rel=1e-12)


def test_paper_robot_parameters(paper_robot):
    assert paper_robot.joint_names == ("joint1", "joint2")
    np.testing.assert_array_equal(paper_robot.armature, [5.0, 5.0])  # J1 = J2 = 5 kg·m² (SRDF)
    np.testing.assert_allclose(paper_robot.link_masses, [0.5, 1.5], rtol=0, atol=0)
    assert paper_robot.gravity == 9.8
    np.testing.assert_array_equal(paper_robot.model.gravity.linear, [0.0, 0.0, -9.8])
    np.testing.assert_allclose(paper_robot.lower, [-PI, -PI], atol=1e-13)
    np.testing.assert_allclose(paper_robot.upper, [PI, PI], atol=1e-13)


def test_gravity_override_and_rejection():
    r = load_robot("paper_2dof", gravity=0.0)
    assert r.gravity == 0.0
    q = np.array([0.3, -1.1])
    np.testing.assert_allclose(pin.computeGeneralizedGravity(r.model, r.model.createData(), q), 0.0, atol=1e-15)
    with pytest.raises(RobotLoadError, match="gravity"):
        load_robot("paper_2dof", gravity=-1.0)


def test_loading_does_not_share_models():
    a, b = load_robot("paper_2dof"), load_robot("paper_2dof")
    assert a.model is not b.model
    assert issubclass(RobotLoadError, RptcError)


# --- URDF paths --------------------------------------------------------------------------------


def test_continuous_joint_becomes_one_angle_in_one_turn(tmp_path):
    path = _write(
        tmp_path,
        _urdf(
            [
                ("j1", "continuous", None),  # no <limit> at all
                ("j2", "continuous", '<limit effort="7" velocity="3"/>'),
                ("j3", "revolute", _lim(-1.0, 0.5)),
            ]
        ),
    )
    r = load_robot(path)
    assert r.name == "arm"
    assert r.n == 3
    assert r.model.nq == r.model.nv == 3  # not the (cos, sin) pair of a RUBY joint
    for j in range(1, r.model.njoints):
        assert r.model.joints[j].nq == 1
    np.testing.assert_array_equal(r.continuous, [True, True, False])
    np.testing.assert_allclose(r.lower, [-PI, -PI, -1.0], atol=1e-15)
    np.testing.assert_allclose(r.upper, [PI, PI, 0.5], atol=1e-15)
    assert r.effort_limit[0] == np.inf and r.velocity_limit[0] == np.inf
    assert r.effort_limit[1] == 7.0 and r.velocity_limit[1] == 3.0
    assert r.effort_limit[2] == 10.0 and r.velocity_limit[2] == 2.0
    # The angle really is a rotation about z: rotating j1 by a full turn gives the same pose.
    data = r.model.createData()
    q = np.array([0.4, -0.2, 0.1])
    pin.forwardKinematics(r.model, data, q)
    p0 = data.oMi[3].translation.copy()
    pin.forwardKinematics(r.model, data, q + np.array([2 * PI, 0.0, 0.0]))
    np.testing.assert_allclose(data.oMi[3].translation, p0, atol=1e-12)


def test_lock_joints_by_name(tmp_path):
    path = _write(
        tmp_path,
        _urdf(
            [
                ("j1", "revolute", _lim(-1, 1)),
                ("j2", "revolute", _lim(0.5, 1.0)),
                ("j3", "prismatic", _lim(-0.1, 0.1)),
            ]
        ),
    )
    full = load_robot(path, lock_joints=())
    assert full.joint_names == ("j1", "j2", "j3")
    r = load_robot(path, lock_joints=["j2"])
    assert r.n == 2
    assert r.joint_names == ("j1", "j3")
    assert r.locked_joints == ("j2",)
    assert r.locked_values == (0.5,)  # 0 clipped into [0.5, 1.0]
    np.testing.assert_allclose(r.lower, [-1.0, -0.1])
    np.testing.assert_allclose(r.upper, [1.0, 0.1])
    # The locked body is merged, not dropped.
    assert r.link_masses.sum() == pytest.approx(3.0, rel=1e-12)
    # With j2 locked at 0.5, M of the reduced model is the full model's M with j2 at 0.5.
    Mf = pin.crba(full.model, full.model.createData(), np.array([0.3, 0.5, 0.05]))
    Mr = pin.crba(r.model, r.model.createData(), np.array([0.3, 0.05]))
    Mf, Mr = np.triu(Mf) + np.triu(Mf, 1).T, np.triu(Mr) + np.triu(Mr, 1).T
    np.testing.assert_allclose(Mr, Mf[np.ix_([0, 2], [0, 2])], atol=1e-12)


def test_prismatic_joint_without_a_range_is_an_error_unless_locked(tmp_path):
    # a revolute joint without a range gets one turn; a slider has no such default [m]
    path = _write(
        tmp_path,
        _urdf(
            [
                ("j1", "revolute", '<limit effort="5" velocity="1"/>'),  # lower = upper = 0
                ("slide", "prismatic", '<limit effort="5" velocity="1"/>'),
            ]
        ),
    )
    with pytest.raises(RobotLoadError, match=r"prismatic joint 'slide' has no position range") as e:
        load_robot(path, lock_joints=())
    assert "\n" not in str(e.value)
    r = load_robot(path, lock_joints=["slide"])
    np.testing.assert_allclose(r.lower, [-PI], atol=1e-15)
    np.testing.assert_allclose(r.upper, [PI], atol=1e-15)


def test_a_ctrl_c_while_yourdfpy_loads_is_raised_after_it_not_swallowed(tmp_path, monkeypatch):
    # trimesh (imported by yourdfpy) catches BaseException around its optional imports, which
    # used to eat a Ctrl-C: stand in for that with a loader that swallows KeyboardInterrupt
    import signal

    import yourdfpy

    from rptc_pin.model import robot as robot_mod

    real_load = yourdfpy.URDF.load
    seen = []

    def swallowing_load(*args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)  # the user's Ctrl-C, during the load
            time.sleep(0.05)
        except BaseException as exc:  # noqa: BLE001 - what trimesh does
            seen.append(type(exc).__name__)
        return real_load(*args, **kwargs)

    monkeypatch.setattr(yourdfpy.URDF, "load", staticmethod(swallowing_load))
    path = _write(tmp_path, _urdf([("j1", "revolute", _lim(-1, 1))]))
    with pytest.raises(KeyboardInterrupt):
        robot_mod.load_robot(path)
    assert seen == []  # held back during the load, raised after it
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored


def test_lock_unknown_or_all_joints_errors(tmp_path):
    path = _write(tmp_path, _urdf([("j1", "revolute", _lim(-1, 1)), ("j2", "revolute", _lim(-1, 1))]))
    with pytest.raises(RobotLoadError, match="nope") as e:
        load_robot(path, lock_joints=["nope"])
    assert "\n" not in str(e.value)
    with pytest.raises(RobotLoadError, match="no movable joint"):
        load_robot(path, lock_joints=["j1", "j2"])
    with pytest.raises(RobotLoadError, match="nope"):
        load_robot("panda", lock_joints=["panda_joint1", "nope"])


def test_gripper_like_joints_are_locked_by_default(tmp_path):
    path = _write(
        tmp_path,
        _urdf([("j1", "revolute", _lim(-1, 1)), ("left_finger_joint", "prismatic", _lim(0, 0.04))]),
    )
    r = load_robot(path)
    assert r.joint_names == ("j1",)
    assert r.locked_joints == ("left_finger_joint",)
    assert load_robot(path, lock_joints=()).n == 2


def test_srdf_beside_the_urdf_sets_armature(tmp_path):
    path = _write(tmp_path, _urdf([("j1", "revolute", _lim(-1, 1)), ("j2", "revolute", _lim(-1, 1))]))
    assert np.all(load_robot(path).armature == 0.0)
    (tmp_path / "arm.srdf").write_text(
        '<?xml version="1.0"?><robot name="arm"><rotor_params>'
        '<joint name="j1" mass="0.5" gear_ratio="2.0"/>'
        '<joint name="j2" mass="0.1" gear_ratio="10"/>'
        "</rotor_params></robot>"
    )
    r = load_robot(path)
    np.testing.assert_allclose(r.armature, [0.5 * 2.0**2, 0.1 * 10.0**2], rtol=1e-12)
    np.testing.assert_allclose(r.model.armature, r.armature, rtol=0)
    with pytest.raises(RobotLoadError, match="SRDF"):
        load_robot(path, srdf=tmp_path / "missing.srdf")


_ERD_ARMS = {  # URDF under example-robot-data/robots → the joints the automatic locks must take
    "ur_description/urdf/ur3_robot.urdf": [],
    "ur_description/urdf/ur5_robot.urdf": [],
    "ur_description/urdf/ur10_robot.urdf": [],
    "panda_description/urdf/panda.urdf": ["panda_finger_joint1", "panda_finger_joint2"],
    "kinova_description/robots/kinova.urdf": [],
    "xarm_description/urdf/xarm7.urdf": [],
    "z1_description/urdf/z1.urdf": ["jointGripper"],
    "so_arm_description/urdf/so100.urdf": ["gripper"],
    "so_arm_description/urdf/so101.urdf": ["gripper"],
    "talos_data/robots/talos_left_arm.urdf": ["gripper_left_joint"],
    "baxter_description/urdf/baxter.urdf": [
        "l_gripper_l_finger_joint",
        "l_gripper_r_finger_joint",
        "r_gripper_l_finger_joint",
        "r_gripper_r_finger_joint",
    ],
    # a human model's spine joints named "middle_…" are not a hand's middle finger
    "human_description/robots/human.urdf": [],
}


@pytest.mark.parametrize("rel", sorted(_ERD_ARMS))
def test_automatic_locks_keep_every_arm_joint_of_the_wheel_arms(rel):
    """The names come from Pinocchio's own model of the wheel's URDF; only the gripper's joints go."""
    from rptc_pin.model.robot import is_hand_joint, resolve_robot_path

    root = resolve_robot_path("ur5")[0].parents[2]  # .../example-robot-data/robots
    model = pin.buildModelFromUrdf(str(root / rel))
    names = [model.names[j] for j in range(1, model.njoints)]
    assert [n for n in names if is_hand_joint(n)] == _ERD_ARMS[rel]


def test_hand_joints_are_locked_by_default_and_info_lists_them(capsys):
    """TIAGo with its hand loads with the DOF of TIAGo without it (the same joints), and ``info``
    says which joints the automatic locks took."""
    import json

    from rptc_pin.cli import main
    from rptc_pin.model.robot import is_hand_joint, resolve_robot_path

    robots = resolve_robot_path("ur5")[0].parents[2] / "tiago_description" / "robots"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotLoadWarning)  # the base fixed, welded antennas
        no_hand = load_robot(robots / "tiago_no_hand.urdf")
    assert main(["info", str(robots / "tiago.urdf"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["joints"] == list(no_hand.joint_names) and d["dof"] == 12
    assert d["auto_locked_joints"] == d["locked_joints"] and len(d["locked_joints"]) == 36
    assert all(j.startswith("hand_") for j in d["locked_joints"])
    for name in ("Left_index_q1", "LThumb2", "RHand", "hand_right_mrl_joint", "left_hand_palm_joint"):
        assert is_hand_joint(name), name
    for name in ("arm_7_joint", "LWristYaw", "middle_thoracic_X", "hand_wrist_joint", "ring_gear_joint"):
        assert not is_hand_joint(name), name
