"""Prismatic joints and narrow ranges (issue 24 A): a telescoping arm with 0.13 m slides runs its
default scenario inside its limits, in m and N; --lock gives the notice of the robot as locked;
init --lock writes the locks."""

from __future__ import annotations

import numpy as np
import pytest
import tomllib

from rptc_pin.cli import main
from rptc_pin.errors import RobotLoadWarning
from rptc_pin.model.robot import load_robot
from rptc_pin.scenario.runner import build_scenario, default_config, initial_state
from rptc_pin.scenario.trajectories import joint_margins, joint_offsets

INERTIA = '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/>'


def telescope() -> str:
    """base -> yaw (revolute z) -> slide1 (prismatic x, 0.13 m) -> slide2 (prismatic x, 0.13 m)."""
    joints = [
        ("yaw", "revolute", "0 0 1", "-2.5", "2.5", "80"),
        ("slide1", "prismatic", "1 0 0", "0", "0.13", "200"),
        ("slide2", "prismatic", "1 0 0", "0", "0.13", "150"),
    ]
    links, js = ['<link name="base"/>'], []
    for k, (name, kind, axis, lo, hi, eff) in enumerate(joints, start=1):
        links.append(
            f'<link name="l{k}"><inertial><origin xyz="0.1 0 0"/><mass value="{4 - k}.5"/>{INERTIA}</inertial></link>'
        )
        parent = "base" if k == 1 else f"l{k - 1}"
        js.append(
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="l{k}"/>'
            f'<origin xyz="0.2 0 0.1"/><axis xyz="{axis}"/>'
            f'<limit lower="{lo}" upper="{hi}" effort="{eff}" velocity="0.5"/></joint>'
        )
    return '<robot name="telescope">' + "".join(links + js) + "</robot>"


def test_margins_and_offsets_scale_to_each_joints_range():
    lower, upper = np.array([-2.5, 0.0]), np.array([2.5, 0.13])
    np.testing.assert_allclose(joint_margins(lower, upper, 0.15), [0.15, 0.0325])
    np.testing.assert_allclose(joint_offsets(lower, upper, 0.1), [0.1, 0.01625])
    np.testing.assert_allclose(joint_offsets(lower, upper, -0.1), [-0.1, -0.01625])


def test_a_telescoping_arm_gets_a_default_scenario_inside_its_limits(tmp_path):
    p = tmp_path / "telescope.urdf"
    p.write_text(telescope())
    robot = load_robot(p)
    assert robot.prismatic.tolist() == [False, True, True]
    cfg = default_config(str(p))
    sc = build_scenario(cfg, cfg.robots[0])
    t = np.linspace(0.0, cfg.duration, 2001)
    q, _, _ = sc.trajectory.evaluate(t)
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    for run in cfg.runs:
        q0, _ = initial_state(run, sc)
        assert np.all(q0 >= robot.lower) and np.all(q0 <= robot.upper), (run.label, q0)


def test_info_prints_prismatic_joints_in_metres(tmp_path, capsys):
    p = tmp_path / "telescope.urdf"
    p.write_text(telescope())
    assert main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.startswith(("yaw", "slide"))}
    assert rows["yaw"][1] == "rad" and rows["slide1"][1] == "m" and rows["slide2"][1] == "m"


def _two_limbs() -> str:
    INER = '<inertial><mass value="1"/>' + INERTIA + "</inertial>"
    links = ['<link name="base"/>'] + [f'<link name="{n}">{INER}</link>' for n in ("a1", "a2", "b1")]
    js = []
    for name, parent, child in (("a_j1", "base", "a1"), ("a_j2", "a1", "a2"), ("b_j1", "base", "b1")):
        js.append(
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            '<origin xyz="0.2 0 0.1"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10" '
            'velocity="2"/></joint>'
        )
    return '<robot name="two">' + "".join(links + js) + "</robot>"


def test_lock_as_the_limb_notice_says_gives_no_stale_notice(tmp_path, capsys):
    p = tmp_path / "two.urdf"
    p.write_text(_two_limbs())
    with pytest.warns(RobotLoadWarning, match="lock b_j1"):
        load_robot(p)
    out = tmp_path / "res"
    argv = ["run", str(p), "--lock", "b_j1", "--duration", "0.002", "--no-plots", "--out", str(out)]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "limbs hang" not in err and "lock b_j1" not in err, err


def test_init_lock_writes_the_locks(tmp_path, capsys):
    p = tmp_path / "two.urdf"
    p.write_text(_two_limbs())
    out = tmp_path / "two.toml"
    assert main(["init", str(p), "--lock", "b_j1", "--out", str(out)]) == 0
    data = tomllib.loads(out.read_text())
    assert data["robot"]["lock_joints"] == ["b_j1"]
    assert "limbs hang" not in capsys.readouterr().err


def test_the_telescoping_arm_runs_its_default(tmp_path, capsys):
    p = tmp_path / "telescope.urdf"
    p.write_text(telescope())
    assert main(["run", str(p), "--duration", "0.3", "--no-plots", "--out", str(tmp_path / "res")]) == 0
    assert "narrower than twice the margin" not in capsys.readouterr().err


def test_info_json_names_each_joints_unit(tmp_path, capsys):
    import json

    p = tmp_path / "telescope.urdf"
    p.write_text(telescope())
    assert main(["info", str(p), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["units"] == ["rad", "m", "m"] and data["format"] == "urdf"
