"""URDFs as urdfdom reads them (issue 24 A, audit 1, 7, 18 of issue 25): hand-written files in
tmp_path, each one defect; references are closed forms and Pinocchio models built from clean text."""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.cli import main
from rptc_pin.errors import RobotLoadError, RobotLoadWarning
from rptc_pin.model.robot import load_robot
from rptc_pin.model.urdf_grammar import check_built_inertias, urdf_number

INERTIA = '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'


def chain(n: int = 2, *, mass: str = "1.0", limit_extra: str = "", extra: str = "", head: str = "") -> str:
    """A serial chain base -> l1 -> ... -> ln of revolute joints about z, 0.2 m apart along x."""
    links = ['<link name="base"/>']
    joints = []
    for k in range(1, n + 1):
        m = mass if k == 1 else "1.0"
        links.append(
            f'<link name="l{k}"><inertial><origin xyz="0.1 0 0"/><mass value="{m}"/>{INERTIA}</inertial></link>'
        )
        parent = "base" if k == 1 else f"l{k - 1}"
        joints.append(
            f'<joint name="j{k}" type="revolute"><parent link="{parent}"/><child link="l{k}"/>'
            f'<origin xyz="0.2 0 0.1"/><axis xyz="0 0 1"/>'
            f'<limit lower="-2" upper="2" effort="10" velocity="2" {limit_extra if k == 1 else ""}/></joint>'
        )
    return f'<?xml version="1.0"?>\n<robot name="arm"{head}>' + "".join(links + joints) + extra + "</robot>\n"


def write(tmp_path, text: str, stem: str = "arm"):
    p = tmp_path / f"{stem}.urdf"
    p.write_text(text, encoding="utf-8")
    return p


def quiet(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RobotLoadWarning)
        return load_robot(path, **kw)


def M(robot, q):
    Mq = pin.crba(robot.model, robot.model.createData(), q)
    return np.triu(Mq) + np.triu(Mq, 1).T


# --- numbers by urdfdom's grammar -------------------------------------------------------------


@pytest.mark.parametrize(
    "text, value",
    [
        ("0.5", 0.5),
        ("+.5", 0.5),
        ("5.", 5.0),
        ("1e3", 1000.0),
        (" 0.5", 0.5),
        ("-2.5E-3", -2.5e-3),
        (" 0.5 ", None),
        ("0.5 ", None),
        ("1_000", None),
        ("\u0661.5", None),
        ("0x10", None),
        ("inf", None),
        ("nan", None),
        (".5e", None),
        ("", None),
        ("1e", None),
        ("\uff11", None),
    ],
)
def test_urdf_number_is_urdfdoms_grammar(text, value):
    assert urdf_number(text) == value


@pytest.mark.parametrize("mass", [" 0.5 ", "1_000", "\u0661.5", "0.5\u00a0"])
def test_a_number_urdfdom_does_not_read_is_refused_not_mass_zero(tmp_path, capsys, mass):
    # Pinocchio's own reader makes this link massless without a word
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert pin.buildModelFromXML(chain(mass=mass)).inertias[1].mass == 0.0
    p = write(tmp_path, chain(mass=mass))
    with pytest.raises(RobotLoadError) as e:
        load_robot(p)
    assert f"link 'l1' <link/inertial/mass> value=\"{mass}\" is not a number as urdfdom reads it" in str(e.value)
    assert main(["info", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "urdfdom" in err


def test_a_vector_with_a_tab_or_two_numbers_is_refused(tmp_path):
    for xyz in ("0.1&#9;0 0", "0.1 0"):  # a tab that survives XML attribute normalization
        p = write(tmp_path, chain().replace('<origin xyz="0.1 0 0"/>', f'<origin xyz="{xyz}"/>', 1))
        with pytest.raises(RobotLoadError, match="is not 3 numbers separated by spaces"):
            load_robot(p)


def test_a_leading_space_urdfdom_reads_loads_the_same_model(tmp_path):
    ref = quiet(write(tmp_path, chain(), "ref"))
    got = quiet(write(tmp_path, chain(mass=" 1.0"), "padded"))
    q = np.array([0.3, -0.7])
    np.testing.assert_allclose(M(got, q), M(ref, q), rtol=0, atol=1e-15)


def test_the_built_model_is_checked_against_the_numbers_read(tmp_path):
    text = chain()
    model = pin.buildModelFromXML(text)
    check_built_inertias("arm", model, ET.fromstring(text))  # the same numbers: passes
    other = ET.fromstring(chain(mass="1.5"))
    with pytest.raises(RobotLoadError, match="joint 'j1'.*mass 1 kg.*mass 1.5 kg"):
        check_built_inertias("arm", model, other)
    moved = ET.fromstring(text.replace('<origin xyz="0.1 0 0"/>', '<origin xyz="0.1 0.02 0"/>', 1))
    with pytest.raises(RobotLoadError, match=r"COM \[0.1, 0.02, 0.0\]"):
        check_built_inertias("arm", model, moved)


# --- vendor extensions ------------------------------------------------------------------------


def test_an_undeclared_namespace_prefix_loads_as_urdfdom_reads_it(tmp_path):
    ref = quiet(write(tmp_path, chain(), "ref"))
    text = chain(
        limit_extra='drake:acceleration="2.5"',
        extra='<drake:collision_filter_group name="g"><drake:member link="l1"/></drake:collision_filter_group>',
    )
    with pytest.warns(RobotLoadWarning) as rec:
        got = load_robot(write(tmp_path, text))
    msgs = [str(w.message) for w in rec]
    assert len(msgs) == 1 and "joint 'j1' <limit> drake:acceleration=\"2.5\"" in msgs[0], msgs
    q = np.array([0.4, 1.1])
    np.testing.assert_allclose(M(got, q), M(ref, q), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(got.effort_limit, ref.effort_limit)


def test_gazebo_and_transmission_are_ignored_with_a_notice_only_where_they_carry_dynamics(tmp_path):
    plain = (
        '<gazebo reference="l1"><material>Gazebo/Grey</material><mu1>0.2</mu1></gazebo>'
        '<transmission name="t1"><type>transmission_interface/SimpleTransmission</type>'
        '<joint name="j1"/><actuator name="m1"><mechanicalReduction>1</mechanicalReduction></actuator>'
        "</transmission>"
    )
    quiet(write(tmp_path, chain(extra=plain), "plain"))  # no notice: nothing dynamic
    geared = plain.replace("<mechanicalReduction>1<", "<mechanicalReduction>100<")
    damped = '<gazebo reference="j2"><implicitSpringDamper>1</implicitSpringDamper><damping>0.7</damping></gazebo>'
    with pytest.warns(RobotLoadWarning, match=r"<transmission 't1'>; <gazebo 'j2'>"):
        load_robot(write(tmp_path, chain(extra=geared + damped), "geared"))


# --- graphs that are not trees, deep XML, files that are not files ----------------------------


def test_a_joint_whose_child_is_its_parent_is_one_line(tmp_path, capsys):
    text = chain().replace('<parent link="l1"/><child link="l2"/>', '<parent link="l2"/><child link="l2"/>')
    p = write(tmp_path, text)
    assert main(["info", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "joint 'j2' has link 'l2' as its own parent" in err


def test_a_joint_whose_child_is_an_ancestor_of_its_parent_is_refused(tmp_path):
    extra = (
        '<joint name="back" type="revolute"><parent link="l2"/><child link="l1"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
    )
    with pytest.raises(RobotLoadError, match="link 'l1' is the child of two joints"):
        load_robot(write(tmp_path, chain(extra=extra), "two"))
    # a loop with no root: base -> l1 -> l2 -> l1 is broken into l1 <-> l2 with no link from base
    text = chain().replace('<parent link="base"/><child link="l1"/>', '<parent link="l2"/><child link="l1"/>')
    with pytest.raises(RobotLoadError, match=r"form a cycle \(link 'l\d' is its own ancestor\)"):
        load_robot(write(tmp_path, text, "loop"))


def test_xml_nested_a_thousand_deep_is_one_line(tmp_path, capsys):
    deep = "<a>" * 1000 + "</a>" * 1000
    p = write(tmp_path, chain(extra=f'<gazebo reference="l1">{deep}</gazebo>'))
    assert main(["info", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nests elements more than 64 deep" in err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this OS")
def test_info_on_a_fifo_is_refused_without_blocking(tmp_path, capsys):
    fifo = tmp_path / "arm.urdf"
    os.mkfifo(fifo)
    assert main(["info", str(fifo)]) == 2  # would block forever in open() for reading
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a regular file" in err
    assert main(["info", "/dev/null"]) == 2
    assert "not a regular file" in capsys.readouterr().err


# --- xacro ---------------------------------------------------------------------------------------


def _xacro_packages(tmp_path):
    """my_arm/ (package.xml, urdf/arm.urdf.xacro including its own macros by $(find my_arm)) and,
    elsewhere, vendor/other_pkg/ holding the link macro, found only through --package-dir."""
    pkg = tmp_path / "ws" / "my_arm"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "package.xml").write_text("<package><name>my_arm</name></package>")
    other = tmp_path / "vendor" / "other_pkg"
    other.mkdir(parents=True)
    (other / "link.xacro").write_text(
        '<robot xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:macro name="arm_link" params="name">'
        '<link name="${name}"><inertial><origin xyz="0.1 0 0"/><mass value="1.0"/>'
        f"{INERTIA}</inertial></link></xacro:macro></robot>"
    )
    (pkg / "urdf" / "joints.xacro").write_text(
        '<robot xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:macro name="arm_joint" params="k parent">'
        '<joint name="j${k}" type="revolute"><parent link="${parent}"/><child link="l${k}"/>'
        '<origin xyz="$(arg reach) 0 0.1"/><axis xyz="0 0 1"/>'
        '<limit lower="-2" upper="2" effort="10" velocity="2"/></joint></xacro:macro></robot>'
    )
    (pkg / "urdf" / "arm.urdf.xacro").write_text(
        '<?xml version="1.0"?><robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:arg name="reach" default="0.5"/>'
        '<xacro:include filename="$(find my_arm)/urdf/joints.xacro"/>'
        '<xacro:include filename="$(find other_pkg)/link.xacro"/>'
        '<link name="base"/><xacro:arm_link name="l1"/><xacro:arm_link name="l2"/>'
        '<xacro:arm_joint k="1" parent="base"/><xacro:arm_joint k="2" parent="l1"/></robot>'
    )
    return pkg / "urdf" / "arm.urdf.xacro", tmp_path / "vendor"


def test_a_xacro_with_find_and_args_expands_to_the_same_model(tmp_path, capsys):
    path, vendor = _xacro_packages(tmp_path)
    with pytest.raises(RobotLoadError, match=r"package 'other_pkg' not found.*--package-dir"):
        load_robot(path)
    assert main(["info", str(path)]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    got = quiet(path, package_dirs=[vendor], xacro_args={"reach": "0.2"})
    assert got.name == "arm" and got.joint_names == ("j1", "j2")
    ref = quiet(write(tmp_path, chain(), "ref"))  # the same chain written out: joints 0.2 m apart
    q = np.array([0.3, -1.1])
    np.testing.assert_allclose(M(got, q), M(ref, q), rtol=0, atol=1e-15)
    other = quiet(path, package_dirs=[vendor])  # the default reach, 0.5 m
    assert not np.allclose(M(other, q), M(ref, q))
    assert main(["info", str(path), "--package-dir", str(vendor), "--xacro-arg", "reach=0.2"]) == 0
    assert "j2" in capsys.readouterr().out


# --- mesh package names --------------------------------------------------------------------------


def test_a_package_name_that_climbs_out_is_refused(tmp_path):
    from rptc_pin.model.meshes import resolve_meshes

    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "package.xml").write_text("<package><name>pkg</name></package>")
    (tmp_path / "secret.stl").write_text("solid x\nendsolid x\n")
    for uri in ("package://../secret.stl", "package://./../secret.stl", "package://%2E%2E/secret.stl"):
        text = chain().replace(
            '<link name="l1">', f'<link name="l1"><visual><geometry><mesh filename="{uri}"/></geometry></visual>'
        )
        urdf = pkg / "arm.urdf"
        urdf.write_text(text)
        with pytest.raises(RobotLoadError, match="is not a package name|outside the robot's package roots"):
            resolve_meshes(text, urdf)


def test_a_xacro_in_a_config_robot_table(tmp_path):
    from rptc_pin.scenario.config import config_from_dict, load_robot_spec

    path, vendor = _xacro_packages(tmp_path)
    table = {"name": str(path), "package_dirs": [str(vendor)], "xacro_args": {"reach": 0.2}}
    cfg = config_from_dict({"robot": table, "runs": [{"label": "ctc", "controller": "ctc"}]})
    spec = cfg.robots[0]
    assert spec.xacro_args == (("reach", "0.2"),) and spec.package_dirs == (str(vendor),)
    robot = load_robot_spec(spec)
    ref = quiet(write(tmp_path, chain(), "ref"))
    q = np.array([0.3, -1.1])
    np.testing.assert_allclose(M(robot, q), M(ref, q), rtol=0, atol=1e-15)
