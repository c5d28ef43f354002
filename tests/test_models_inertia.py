"""Inertias a URDF gets wrong or leaves out (issue 24 A, audit 11 of issue 25): hand-written files
in tmp_path; references are closed forms, MuJoCo's own ``inertiafromgeom`` and Pinocchio models
built from clean text."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.cli import main
from rptc_pin.errors import ConfigError, RobotLoadError, RobotLoadWarning
from rptc_pin.model.geometry_inertia import link_geometry_body
from rptc_pin.model.robot import load_robot

GOOD = '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/>'


def arm(inertials: list[str | None], *, extra: str = "", geometry: list[str] | None = None, effort="10") -> str:
    """A chain base -> l1 -> ... of revolute joints about z (then y, alternating), 0.3 m apart;
    ``inertials[k]`` is link k+1's <inertial> body (None: none)."""
    links, joints = ['<link name="base"/>'], []
    for k, body in enumerate(inertials, start=1):
        geom = (geometry or [""] * len(inertials))[k - 1]
        inertial = "" if body is None else f'<inertial><origin xyz="0 0 0.15"/>{body}</inertial>'
        links.append(f'<link name="l{k}">{inertial}{geom}</link>')
        parent = "base" if k == 1 else f"l{k - 1}"
        axis = "0 0 1" if k % 2 else "0 1 0"
        joints.append(
            f'<joint name="j{k}" type="revolute"><parent link="{parent}"/><child link="l{k}"/>'
            f'<origin xyz="0 0 0.3"/><axis xyz="{axis}"/>'
            f'<limit lower="-2" upper="2" effort="{effort}" velocity="2"/></joint>'
        )
    return '<robot name="arm">' + "".join(links + joints) + extra + "</robot>"


def mass(m, ixx=0.02, iyy=0.02, izz=0.01) -> str:
    return f'<mass value="{m}"/><inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>'


def write(tmp_path, text, stem="arm"):
    p = tmp_path / f"{stem}.urdf"
    p.write_text(text)
    return p


def notices(fn, *a, **kw):
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always", RobotLoadWarning)
        out = fn(*a, **kw)
    return out, [str(w.message) for w in rec if issubclass(w.category, RobotLoadWarning)]


def M(robot, q):
    Mq = pin.crba(robot.model, robot.model.createData(), q)
    return np.triu(Mq) + np.triu(Mq, 1).T


# --- --repair-inertia ---------------------------------------------------------------------------


def test_a_link_13_5_percent_past_the_triangle_inequality_is_refused_naming_the_flag(tmp_path, capsys):
    # principal moments 0.02, 0.02, 0.0454: c - a - b = 0.0054 = 11.9 % of c ... take 13.5 % of c exactly
    c = 0.04 / (1 - 0.135)  # c - 0.04 = 0.135 c
    p = write(tmp_path, arm([mass(2.0, izz=c), mass(1.0)]))
    with pytest.raises(RobotLoadError) as e:
        load_robot(p)
    assert "13.5 % of the largest" in str(e.value) and "--repair-inertia" in str(e.value)
    assert "repair_inertia = true" in str(e.value)
    assert main(["info", str(p)]) == 2 and capsys.readouterr().err.count("\n") == 1
    robot, lines = notices(load_robot, p, repair_inertia=True)
    assert len(lines) == 1 and "link 'l1'" in lines[0] and "as --repair-inertia asks" in lines[0]
    # the reference: Pinocchio's model of the URDF with the closed-form projection written in
    # (moments (a, b, c) -> the face c = a + b: each moved by the excess / 3, c down, a and b up)
    e3 = (c - 0.04) / 3
    ref = pin.buildModelFromXML(arm([mass(2.0, ixx=0.02 + e3, iyy=0.02 + e3, izz=c - e3), mass(1.0)]))
    q = np.array([0.3, -0.8])
    Mr = pin.crba(ref, ref.createData(), q)
    np.testing.assert_allclose(M(robot, q), np.triu(Mr) + np.triu(Mr, 1).T, rtol=1e-12, atol=1e-15)
    assert main(["info", str(p), "--repair-inertia"]) == 0
    assert "warning: " in capsys.readouterr().err


def test_strict_and_repair_contradict(tmp_path, capsys):
    p = write(tmp_path, arm([mass(1.0), mass(1.0)]))
    with pytest.raises(RobotLoadError, match="contradict"):
        load_robot(p, strict_inertia=True, repair_inertia=True)
    assert main(["info", str(p), "--strict-inertia", "--repair-inertia"]) == 2
    assert "contradict" in capsys.readouterr().err


def test_pybullets_massless_link_with_a_dummy_inertia_is_dropped_on_request(tmp_path):
    # PyBullet's convention: a massless tool link on a fixed joint, with inertia 0.1·I
    tool = (
        '<link name="tool"><inertial><mass value="0"/>'
        '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>'
        '<joint name="tool_joint" type="fixed"><parent link="l2"/><child link="tool"/>'
        '<origin xyz="0 0 0.3"/></joint>'
    )
    p = write(tmp_path, arm([mass(1.0), mass(1.0)], extra=tool))
    with pytest.raises(RobotLoadError, match="link 'tool' .*zero mass but a non-zero inertia.*--repair-inertia"):
        load_robot(p)
    robot, lines = notices(load_robot, p, repair_inertia=True)
    assert len(lines) == 1 and "link 'tool'" in lines[0] and "inertia dropped" in lines[0]
    ref = pin.buildModelFromXML(arm([mass(1.0), mass(1.0)]))
    q = np.array([0.5, 1.0])
    Mr = pin.crba(ref, ref.createData(), q)
    np.testing.assert_allclose(M(robot, q), np.triu(Mr) + np.triu(Mr, 1).T, rtol=1e-12, atol=1e-15)


def test_a_far_away_empty_frame_does_not_switch_off_the_refusal(tmp_path):
    bad = mass(1.0, izz=0.08)  # 0.08 > 0.02 + 0.02: 50 % past the inequality
    far = (
        '<link name="marker"/><joint name="marker_joint" type="fixed"><parent link="base"/>'
        '<child link="marker"/><origin xyz="1000000 0 0"/></joint>'
    )
    p = write(tmp_path, arm([mass(1.0), bad], extra=far))
    with pytest.raises(RobotLoadError, match="link 'l2' has a non-physical inertia"):
        load_robot(p)


def test_repair_inertia_in_the_robot_table(tmp_path):
    from rptc_pin.scenario.config import config_from_dict

    p = write(tmp_path, arm([mass(1.0, izz=0.08), mass(1.0)]))
    runs = [{"label": "ctc", "controller": "ctc"}]
    with pytest.raises(RobotLoadError, match="repair_inertia = true"):
        config_from_dict({"robot": str(p), "runs": runs})
    cfg = config_from_dict({"robot": {"name": str(p), "repair_inertia": True}, "runs": runs})
    assert cfg.robots[0].repair_inertia
    with pytest.raises(ConfigError, match="contradict"):
        config_from_dict({"robot": {"name": str(p), "repair_inertia": True, "strict_inertia": True}, "runs": runs})


# --- kinematics-only URDFs ---------------------------------------------------------------------

BOX = '<collision><origin xyz="0 0 0.15"/><geometry><box size="0.1 0.08 0.3"/></geometry></collision>'
CYL = '<collision><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.05" length="0.3"/></geometry></collision>'


def test_a_kinematics_only_urdf_names_its_links_and_both_ways_on(tmp_path, capsys):
    p = write(tmp_path, arm([None, None], geometry=[BOX, CYL]))
    with pytest.raises(RobotLoadError) as e:
        load_robot(p)
    msg = str(e.value)
    assert "no moving link has an <inertial> (l1, l2)" in msg
    assert "rptc-pin identify" in msg and "--inertia-from-geometry DENSITY" in msg
    # one link without: the singular joint's message names it
    p2 = write(tmp_path, arm([mass(1.0), None]), "half")
    with pytest.raises(RobotLoadError, match=r"joint 'j2' moves no mass.*link\(s\) l2 have no <inertial>"):
        load_robot(p2)


def test_inertia_from_geometry_is_the_uniform_solid_with_a_loud_notice(tmp_path, capsys):
    rho = 2700.0
    p = write(tmp_path, arm([None, None], geometry=[BOX, CYL]))
    robot, lines = notices(load_robot, p, inertia_from_geometry=rho)
    assert len(lines) == 1 and "INERTIAS ESTIMATED FROM THE GEOMETRY at 2700 kg/m³" in lines[0]
    m_box, m_cyl = rho * 0.1 * 0.08 * 0.3, rho * np.pi * 0.05**2 * 0.3
    box = mass(
        m_box,
        ixx=m_box * (0.08**2 + 0.3**2) / 12,
        iyy=m_box * (0.1**2 + 0.3**2) / 12,
        izz=m_box * (0.1**2 + 0.08**2) / 12,
    )
    cyl = mass(
        m_cyl, ixx=m_cyl * (3 * 0.05**2 + 0.3**2) / 12, iyy=m_cyl * (3 * 0.05**2 + 0.3**2) / 12, izz=m_cyl * 0.05**2 / 2
    )
    ref = pin.buildModelFromXML(arm([box, cyl]))
    np.testing.assert_allclose(robot.link_masses, [m_box, m_cyl], rtol=1e-12)
    q = np.array([0.4, -0.6])
    Mr = pin.crba(ref, ref.createData(), q)
    np.testing.assert_allclose(M(robot, q), np.triu(Mr) + np.triu(Mr, 1).T, rtol=1e-12)
    assert main(["info", str(p), "--inertia-from-geometry", "2700"]) == 0
    assert "INERTIAS ESTIMATED" in capsys.readouterr().err


@pytest.mark.parametrize(
    "urdf_geom, mjcf_geom",
    [
        ('<box size="0.1 0.2 0.3"/>', 'type="box" size="0.05 0.1 0.15"'),
        ('<cylinder radius="0.04" length="0.25"/>', 'type="cylinder" size="0.04 0.125"'),
        ('<sphere radius="0.07"/>', 'type="sphere" size="0.07"'),
        ('<capsule radius="0.03" length="0.2"/>', 'type="capsule" size="0.03 0.1"'),
    ],
)
def test_primitive_inertias_match_mujocos_inertiafromgeom(urdf_geom, mjcf_geom):
    import xml.etree.ElementTree as ET

    mujoco = pytest.importorskip("mujoco")
    rho = 1234.0
    link = ET.fromstring(
        f'<link name="a"><collision><origin xyz="0.1 0 0" rpy="0.3 0 0.2"/>'
        f"<geometry>{urdf_geom}</geometry></collision></link>"
    )
    body = link_geometry_body(link, rho, lambda uri: None)
    m = mujoco.MjModel.from_xml_string(
        f'<mujoco><worldbody><body><freejoint/><geom {mjcf_geom} density="{rho}" pos="0.1 0 0" '
        f'euler="0.3 0 0.2"/></body></worldbody></mujoco>'
    )
    assert body.mass == pytest.approx(m.body_mass[1], rel=1e-12)
    np.testing.assert_allclose(body.com, m.body_ipos[1], atol=1e-14)
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(body.inertia)), np.sort(m.body_inertia[1]), rtol=1e-9)


def test_a_mesh_inertia_is_its_volume_integral(tmp_path):
    import xml.etree.ElementTree as ET

    import trimesh

    trimesh.creation.box(extents=(0.1, 0.2, 0.4)).export(tmp_path / "part.stl")
    link = ET.fromstring(
        '<link name="a"><visual><geometry><mesh filename="part.stl" scale="2 1 1"/></geometry></visual></link>'
    )
    body = link_geometry_body(link, 1000.0, lambda uri: tmp_path / uri)
    m = 1000.0 * 0.2 * 0.2 * 0.4
    # STL stores float32 vertices: 1e-6
    assert body.mass == pytest.approx(m, rel=1e-6) and body.source == "visual" and not body.hull
    np.testing.assert_allclose(
        np.diag(body.inertia),
        [m * (0.2**2 + 0.4**2) / 12, m * (0.2**2 + 0.4**2) / 12, m * (0.2**2 + 0.2**2) / 12],
        rtol=1e-6,
    )


# --- placeholders and missing effort limits ----------------------------------------------------


def test_identical_placeholder_inertials_get_one_notice(tmp_path):
    p = write(tmp_path, arm([mass(2.0, 0.01, 0.01, 0.01)] * 4))
    _, lines = notices(load_robot, p)
    assert len(lines) == 1 and "every moving link has the same inertial (mass 2 kg" in lines[0]
    _, lines = notices(load_robot, write(tmp_path, arm([mass(2.0), mass(1.5), mass(1.0)]), "real"))
    assert lines == []


def test_an_inertia_impossible_for_the_geometry_gets_a_notice(tmp_path):
    # a 1 kg link inside a 0.1 m box cannot have a 0.5 kg·m² moment (m·r² ≤ 1·0.17²)
    p = write(tmp_path, arm([mass(1.0, 0.5, 0.5, 0.5), mass(1.0)], geometry=[BOX, ""]))
    _, lines = notices(load_robot, p)
    assert len(lines) == 1 and "inertia larger than any mass inside the link's geometry" in lines[0]
    assert "'l1'" in lines[0]


def test_missing_effort_limits_get_a_notice_and_no_limit_in_info(tmp_path, capsys):
    p = write(tmp_path, arm([mass(1.0), mass(1.5)], effort="0"))
    robot, lines = notices(load_robot, p)
    assert np.all(np.isinf(robot.effort_limit))
    assert len(lines) == 1 and "no effort limit for joint(s) j1, j2" in lines[0] and "effort_limit" in lines[0]
    assert main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    assert out.count("no limit") >= 2
