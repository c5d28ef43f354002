"""The [plant] and [sensor] tables: validation at load, and the run path with effects on/off."""

from __future__ import annotations

import numpy as np
import pytest

from rptc_pin.errors import ConfigError
from rptc_pin.model.robot import load_robot
from rptc_pin.plant.draw import draw_plant
from rptc_pin.scenario.config import config_from_dict

BASE = {"robot": "paper_2dof", "duration": 0.2, "t_ss": 0.1, "runs": [{"controller": "pd_gravity"}]}


def _cfg(**tables):
    return config_from_dict({**BASE, **tables})


@pytest.mark.parametrize(
    ("tables", "message"),
    [
        ({"plant": {"viscoys": 1.0}}, "unknown key(s) viscoys"),
        ({"plant": {"coulomb": -1.0}}, "coulomb [N·m] must be a number ≥ 0"),
        ({"plant": {"viscous": [0.1, 0.2, 0.3]}}, "viscous needs 1 or 2 values"),
        ({"plant": {"coulomb": [0.1, -0.2]}}, "coulomb[1] must be a number ≥ 0"),
        ({"plant": {"actuator_lag": -0.01}}, "actuator_lag [s] must be a number ≥ 0"),
        ({"plant": {"torque_rate_limit": 0}}, "torque_rate_limit [N·m/s] must be a number > 0"),
        ({"plant": {"delay_samples": 1.5}}, "delay_samples must be an integer ≥ 0"),
        ({"plant": {"random_friction": 1.0}}, "random_friction must be in [0, 1)"),
        ({"plant": {"coulomb": "two"}}, "or a percentage like"),
        ({"plant": {"robots": {"paper_2dof": {"coulomb": [1.0, 2.0, 3.0]}}}}, "coulomb needs 1 or 2 values"),
        ({"plant": {"robots": {"paper_2dof": {"lag": 1.0}}}}, "unknown key(s) lag"),
        ({"sensor": {"encoder_counts": -4}}, "encoder_counts must be an integer ≥ 0"),
        ({"sensor": {"position_noise": -1e-3}}, "position_noise [rad] must be a number ≥ 0"),
        ({"sensor": {"velocity": "kalman"}}, "velocity must be"),
        ({"sensor": {"velocity": {"filter": 0}}}, "velocity filter [Hz] must be a number > 0"),
        ({"sensor": {"velocity": {"cutoff": 50}}}, "unknown key(s) cutoff"),
        ({"sensor": {"seed": "x"}}, "seed must be an integer"),
    ],
)
def test_bad_keys_are_one_line_errors(tables, message):
    with pytest.raises(ConfigError) as exc:
        _cfg(**tables)
    assert message in str(exc.value)
    assert "\n" not in str(exc.value)


def test_effects_off_by_default_and_urdf_friction_on_request(panda_robot):
    cfg = _cfg()
    assert not cfg.plant.effects(load_robot("paper_2dof")).active
    assert cfg.sensor.sensor().ideal
    spec = config_from_dict({**BASE, "robot": "panda", "plant": {"viscous": "urdf", "coulomb": 0.5}}).plant
    b, fc = spec.friction(panda_robot)
    np.testing.assert_array_equal(b, panda_robot.model.damping)  # the URDF's <dynamics damping>
    np.testing.assert_array_equal(fc, np.full(7, 0.5))
    plant = {"coulomb": "2%", "robots": {"panda": {"viscous": 0.1}}}
    spec = config_from_dict({**BASE, "robot": "panda", "plant": plant}).plant
    b, fc = spec.friction(panda_robot)
    np.testing.assert_allclose(fc, 0.02 * panda_robot.effort_limit)
    np.testing.assert_array_equal(b, np.full(7, 0.1))


def test_a_random_plant_is_a_function_of_its_seed(paper_robot):
    spec = _cfg(plant={"coulomb": [2.0, 1.0], "viscous": 0.1, "random_friction": 0.3}).plant
    model = {"uncertainty": 0.2}
    a, b, c = (draw_plant(paper_robot, model, spec, s) for s in ((0, 5), (0, 5), (0, 6)))
    assert a.describe() == b.describe()
    assert a.describe() != c.describe()
    for d in (a, c):
        assert np.all(np.abs(d.true_factors - 1) <= 0.2)
        assert np.all(np.abs(d.coulomb / [2.0, 1.0] - 1) <= 0.3)
    np.testing.assert_allclose(a.model.inertias[1].mass, paper_robot.model.inertias[1].mass * a.true_factors[0])


def test_a_bad_plant_key_is_one_line_and_exit_2_from_the_cli(tmp_path, capsys):
    from rptc_pin.cli import main

    cfg = tmp_path / "bad.toml"
    cfg.write_text('robot = "paper_2dof"\n[plant]\ncoulomb = [1.0, -0.5]\n[[runs]]\ncontroller = "ctc"\n')
    assert main(["run", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rptc-pin: error:") and "coulomb[1]" in err[0]
    assert not (tmp_path / "out").exists()
