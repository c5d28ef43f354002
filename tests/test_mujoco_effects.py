"""Joint friction on the MuJoCo plant: viscous → dof_damping, Coulomb → dof_frictionloss.

References: the closed form of a damped free joint, the RK4 amplification factor of a linear
ODE, the Pinocchio plant with the same viscous friction, and Newton's law of a sliding joint.
"""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

from rptc_pin.errors import EngineError  # noqa: E402
from rptc_pin.model.robot import load_robot  # noqa: E402
from rptc_pin.plant.effects import PlantEffects  # noqa: E402
from rptc_pin.plant.mujoco import build_mujoco_plant  # noqa: E402
from rptc_pin.scenario.config import config_from_dict  # noqa: E402
from rptc_pin.scenario.crosscheck import MODELS_DIFFER, Tolerances, crosscheck  # noqa: E402

H = 1e-3  # RK4 step [s]


@pytest.fixture(scope="module")
def one_joint():
    """paper_2dof with joint2 locked and gravity off: one free joint of inertia J [kg·m²]."""
    robot = load_robot("paper_2dof", lock_joints=("joint2",))
    model = pin.Model(robot.model)
    model.gravity.linear[:] = 0.0
    J = float(pin.crba(model, model.createData(), np.zeros(1))[0, 0])
    return robot, model, J


def _free_run(plant, tau: float, seconds: float, v0: float = 0.0):
    """q, q̇ (steps + 1,) of the plant under a constant torque, one RK4 step of H per sample."""
    q, v = np.zeros(1), np.array([v0])
    steps = int(round(seconds / H))
    Q, V = np.zeros(steps + 1), np.zeros(steps + 1)
    Q[0], V[0] = q[0], v[0]
    held = np.full((1, 1), tau)
    for k in range(steps):
        q, v, ok = plant.step(q, v, held, H)
        assert ok
        Q[k + 1], V[k + 1] = q[0], v[0]
    return Q, V


def test_viscous_friction_is_dof_damping_and_explicit_in_mujocos_rk4(one_joint):
    robot, model, J = one_joint
    b = 20.0  # [N·m·s/rad]
    plant = build_mujoco_plant(robot, model, PlantEffects(viscous=[b]))
    _, V = _free_run(plant, 0.0, 1.0, v0=1.0)
    t = np.arange(len(V)) * H
    assert np.abs(V - np.exp(-b * t / J)).max() <= 1e-12  # q̇(t) = exp(−b t / J) (RK4 error ≈ 3e-14)
    # per step, explicit RK4 of q̈ = −(b/J) q̇ multiplies q̇ by 1 − x + x²/2 − x³/6 + x⁴/24 (x = b·h/J);
    # an implicit damping (MuJoCo's Euler) would give 1/(1 + x), 1.7e-6 away at this x
    x = b * H / J
    rk4, implicit = 1 - x + x**2 / 2 - x**3 / 6 + x**4 / 24, 1 / (1 + x)
    ratio = V[1:] / V[:-1]
    assert np.abs(ratio - rk4).max() <= 1e-13
    assert np.abs(ratio - implicit).min() >= 1e-7


def test_coulomb_friction_holds_within_its_soft_band_and_slides_beyond(one_joint):
    robot, model, J = one_joint
    fc = 10.0  # [N·m]
    plant = build_mujoco_plant(robot, model, PlantEffects(coulomb=[fc]))
    # inside the band MuJoCo's soft constraint creeps at q̇ = (1 − d)/d · τ/(J·b_s) (not Karnopp's
    # q̇ = 0), d = solimp's 0.9, b_s = 2/(d_max·timeconst) = 2/(0.95 · 0.02 s): measured within 0.1 %
    tau = 0.5 * fc
    Q, V = _free_run(plant, tau, 1.0)
    creep = (0.1 / 0.9) * tau / (J * 2.0 / (0.95 * 0.02))  # [rad/s]
    assert V[-1] == pytest.approx(creep, rel=0.01)
    assert 0.0 < Q[-1] <= 1.01 * creep * 1.0  # held to within a creep of ≈ 5e-4 rad/s
    # beyond the band the friction force is F_c exactly: q̈ = (τ − F_c)/J once sliding
    tau = 1.5 * fc
    _, V = _free_run(plant, tau, 1.0)
    accel = (V[-1] - V[500]) / 0.5
    assert accel == pytest.approx((tau - fc) / J, rel=1e-9)


def _cfg(robots=("paper_2dof", "panda"), **plant):
    runs = [
        {"label": "rptc_acc", "controller": "rptc_acc", "q0_offset": 0.1,
         "params": {"lam": 100.0, "Tc": 1.8, "bandwidth": 800.0, "robust": "unit", "uncertainty": 0.2}},
        {"label": "pd_gravity", "controller": "pd_gravity", "q0_offset": 0.1,
         "params": {"kp": 200.0, "kd": 20.0}},
    ]  # fmt: skip
    if "panda" in robots:  # Kd = 20 on Panda's light wrist is unstable at 1 ms
        runs[1]["robot_params"] = {"panda": {"kd": [20.0] * 4 + [2.0] * 3}}
    data = {
        "name": "xfric", "robots": list(robots), "duration": 0.3, "t_ss": 0.1,
        "model": {"uncertainty": 0.2, "seed": 0}, "bounds": {"samples": 500},
        "trajectory": {"kind": "sinusoid"}, "saturation": "auto", "plant": plant, "runs": runs,
    }  # fmt: skip
    return config_from_dict(data, name="xfric")


def test_viscous_closed_loops_agree_between_engines():
    res = crosscheck(_cfg(viscous="1%"), states=2, tolerances=Tolerances(q_abs=1e-10))
    assert len(res["runs"]) == 4
    for r in res["runs"]:
        assert r["models"] == "same" and r["judged"], r
        assert r["max_abs_q_diff"] <= 1e-10 and r["max_abs_v_diff"] <= 1e-8, r
    assert res["ok"]


def test_coulomb_runs_are_reported_as_different_models_not_judged():
    res = crosscheck(_cfg(viscous="1%", coulomb="1%"), states=2)
    for r in res["runs"]:
        assert r["models"] == MODELS_DIFFER and not r["judged"], r
        assert r["max_abs_q_diff"] < 0.01, r  # the models differ, the runs stay close
    # while every joint slides both apply F_c exactly; they part where a joint stops (Panda's
    # wrist, the paper arm's pd_gravity run: ≈ 1e-3, 6e-5 rad over 0.3 s)
    assert max(r["max_abs_q_diff"] for r in res["runs"]) >= 1e-4
    assert res["ok"]


def test_friction_with_engine_mujoco_builds_and_actuator_effects_are_one_line():
    from rptc_pin.scenario.runner import build_scenario

    cfg = _cfg(["paper_2dof"], engine="mujoco", viscous=2.0, coulomb=[3.0, 4.0])
    sc = build_scenario(cfg, cfg.robots[0])
    i = sc.plant.index
    np.testing.assert_array_equal(sc.plant.model.dof_damping[i], [2.0, 2.0])
    np.testing.assert_array_equal(sc.plant.model.dof_frictionloss[i], [3.0, 4.0])
    assert sc.plant.describe()["effects"]["coulomb"] == [3.0, 4.0]
    again = pickle.loads(pickle.dumps(sc.plant))  # process pools and Dask: the friction travels
    np.testing.assert_array_equal(again.model.dof_frictionloss[i], [3.0, 4.0])
    assert again.model.opt.disableflags == sc.plant.model.opt.disableflags
    ideal = sc.plant_for(dataclasses.replace(cfg.runs[0], ideal=True))  # an ideal run: no friction
    assert not ideal.model.dof_damping.any() and not ideal.model.dof_frictionloss.any()
    for key, value in (("actuator_lag", 0.01), ("torque_rate_limit", 100.0)):
        cfg = _cfg(["paper_2dof"], engine="mujoco", **{key: value})
        with pytest.raises(EngineError, match=r'^\[plant\] actuator_lag and torque_rate_limit need engine = "pinoc'):
            build_scenario(cfg, cfg.robots[0])
