"""A payload on the true plant: M(q) and g(q) equal those of a URDF carrying it as a fixed link."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.errors import ConfigError
from rptc_pin.model.payload import Payload, add_payload
from rptc_pin.model.robot import load_robot

PAYLOAD = {"link": "link2", "mass": 0.8, "com": [0.05, -0.02, 0.01], "inertia": [3e-3, 1e-4, -2e-4, 4e-3, 3e-4, 5e-3]}


def _urdf(with_tool: bool) -> str:
    tool = ""
    if with_tool:
        c, (ixx, ixy, ixz, iyy, iyz, izz) = PAYLOAD["com"], PAYLOAD["inertia"]
        tool = f"""
  <link name="tool"><inertial><origin xyz="{c[0]} {c[1]} {c[2]}"/><mass value="{PAYLOAD["mass"]}"/>
    <inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial></link>
  <joint name="tool_mount" type="fixed"><parent link="link2"/><child link="tool"/></joint>"""
    return f"""<robot name="arm">
  <link name="base"/>
  <link name="link1"><inertial><origin xyz="0.2 0 0"/><mass value="2.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial></link>
  <link name="link2"><inertial><origin xyz="0.15 0.01 0"/><mass value="1.2"/>
    <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="3"/></joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0.4 0 0" rpy="0.3 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="30" velocity="3"/></joint>{tool}
</robot>
"""


def test_a_payload_is_the_urdf_with_the_tool_as_a_fixed_link(tmp_path):
    bare, tooled = tmp_path / "bare.urdf", tmp_path / "tooled.urdf"
    bare.write_text(_urdf(False))
    tooled.write_text(_urdf(True))
    model = add_payload(load_robot(bare).model, Payload(**PAYLOAD))
    ref = load_robot(tooled).model
    d, dr = model.createData(), ref.createData()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, v = rng.uniform(-3, 3, 2), rng.uniform(-2, 2, 2)
        np.testing.assert_allclose(pin.crba(model, d, q), pin.crba(ref, dr, q), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(
            pin.rnea(model, d, q, v, np.zeros(2)), pin.rnea(ref, dr, q, v, np.zeros(2)), rtol=1e-12, atol=1e-12
        )
    assert sum(model.inertias[j].mass for j in range(1, 3)) == pytest.approx(3.2 + 0.8, rel=1e-14)


def test_the_input_model_is_not_changed(tmp_path):
    f = tmp_path / "bare.urdf"
    f.write_text(_urdf(False))
    model = load_robot(f).model
    before = model.inertias[2].mass
    add_payload(model, Payload(**PAYLOAD))
    assert model.inertias[2].mass == before


@pytest.mark.parametrize(
    "table, words",
    [
        ({**PAYLOAD, "mass": 0}, "mass must be a number > 0"),
        ({**PAYLOAD, "mass": True}, "mass must be a number > 0"),
        ({**PAYLOAD, "com": [0, 0]}, "com must be 3 finite numbers"),
        ({**PAYLOAD, "inertia": [1.0, 1.0, 5.0]}, "is not physical"),
        ({**PAYLOAD, "inertia": [[1, 2, 0], [0, 1, 0], [0, 0, 1]]}, "symmetric 3 × 3"),
        ({**PAYLOAD, "colour": "red"}, "unknown key(s) colour"),
        ({"link": "link2"}, "needs at least link and mass"),
    ],
)
def test_a_bad_payload_is_one_line_naming_the_rule(table, words):
    with pytest.raises(ConfigError, match=None) as exc:
        Payload.from_table(table)
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_an_unknown_link_lists_the_links(tmp_path):
    f = tmp_path / "bare.urdf"
    f.write_text(_urdf(False))
    with pytest.raises(ConfigError, match=r"no link 'flange' .*links: .*link2"):
        add_payload(load_robot(f).model, Payload(**{**PAYLOAD, "link": "flange"}))


def test_a_config_payload_loads_the_true_plant_only(tmp_path):
    from rptc_pin.scenario.config import config_from_dict
    from rptc_pin.scenario.runner import build_scenario

    f = tmp_path / "bare.urdf"
    f.write_text(_urdf(False))
    cfg = config_from_dict(
        {"robot": str(f), "model": {"payload": PAYLOAD}, "runs": [{"label": "c", "controller": "ctc"}]}
    )
    assert cfg.to_dict()["model"]["payload"]["mass"] == 0.8
    sc = build_scenario(cfg, cfg.robots[0])
    true_mass = sum(sc.pair.true.inertias[j].mass for j in range(1, 3))
    nominal_mass = sum(sc.pair.nominal.inertias[j].mass for j in range(1, 3))
    assert true_mass - nominal_mass == pytest.approx(0.8, rel=1e-12)
    with pytest.raises(ConfigError, match="no link 'flange'"):
        config_from_dict(
            {
                "robot": str(f),
                "model": {"payload": {**PAYLOAD, "link": "flange"}},
                "runs": [{"label": "c", "controller": "ctc"}],
            }
        )
