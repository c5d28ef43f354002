"""The MuJoCo plant against the Pinocchio true plant: models, closed loops, one-line errors.

Pinocchio (CRBA, RNEA, ABA) is the independent reference for MuJoCo (CRB, RNE, its own RK4): the
two engines share only the URDF and the perturbed inertial parameters.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

from rptc_pin import simulate  # noqa: E402
from rptc_pin.cli import main  # noqa: E402
from rptc_pin.controllers import make_controller  # noqa: E402
from rptc_pin.controllers.base import Controller, ControllerContext, Params  # noqa: E402
from rptc_pin.errors import EngineError  # noqa: E402
from rptc_pin.model.model_pair import make_model_pair, scale_model  # noqa: E402
from rptc_pin.model.robot import _erd_share_dir, load_robot  # noqa: E402
from rptc_pin.plant.mujoco import build_mujoco_plant, model_differences  # noqa: E402
from rptc_pin.scenario.config import config_from_dict  # noqa: E402
from rptc_pin.scenario.crosscheck import Tolerances, crosscheck  # noqa: E402
from rptc_pin.scenario.trajectories import PaperExp, make_trajectory  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

#: Relative difference of M(q) and of C q̇ + g accepted between the engines (measured ≈ 3e-15).
MODEL_TOL = 1e-12


@pytest.mark.parametrize("name", ["paper_2dof", "ur3", "ur5", "ur10", "panda"])
def test_models_agree_at_random_states(name):
    robot = load_robot(name)
    pair = make_model_pair(robot, nominal_scale=0.8, uncertainty=0.2, seed=3)  # a perturbed true plant
    plant = build_mujoco_plant(robot, pair.true)
    d = model_differences(plant, pair.true, robot.lower, robot.upper, states=25, seed=1)
    assert d["mass_matrix_rel_diff"] <= MODEL_TOL
    assert d["bias_rel_diff"] <= MODEL_TOL
    # MuJoCo's own reading of the URDF inertias, before the overwrite, is Pinocchio's
    assert plant.urdf_inertia_rel_diff <= MODEL_TOL


def test_armature_and_gravity_reach_mujoco(paper_robot):
    # paper_2dof: rotor inertia 5 kg·m² per joint (SRDF), g = 9.8 m/s²; M(0) and g(0) by hand,
    # eqs. (34)-(36) with m1 = 0.5, m2 = 1.5 kg, r1 = r2 = 1 m, J = 5 kg·m²
    plant = build_mujoco_plant(paper_robot, paper_robot.model)
    M = plant.mass_matrix(np.zeros(2))
    m1, m2, J = 0.5, 1.5, 5.0
    M_ref = np.array([[(m1 + m2) + m2 * (1 + 2) + J, m2 * (1 + 1)], [m2 * (1 + 1), m2 + J]])
    np.testing.assert_allclose(M, M_ref, rtol=1e-11)
    g = plant.bias(np.zeros(2), np.zeros(2))
    # joint angles upwards from +x, axis -y: g(0) = ((m1 + m2)·1 + m2·1, m2·1)·9.8, positive
    np.testing.assert_allclose(g, [((m1 + m2) + m2) * 9.8, m2 * 9.8], rtol=1e-11)


def test_a_wrong_model_is_caught(paper_robot):
    # the check can fail: 1 % more armature on one side shows in M, a moved joint is refused
    plant = build_mujoco_plant(paper_robot, paper_robot.model)
    heavier = scale_model(paper_robot.model, 1.0, armature_factor=1.01)
    d = model_differences(plant, heavier, paper_robot.lower, paper_robot.upper, states=5)
    assert d["mass_matrix_rel_diff"] >= 1e-3 and d["bias_rel_diff"] <= MODEL_TOL
    moved = pin.Model(paper_robot.model)
    moved.jointPlacements[2] = pin.SE3(np.eye(3), np.array([1.0, 0.0, 0.01]))  # URDF: (1, 0, 0)
    with pytest.raises(EngineError, match=r"^robot 'paper_2dof': joint 'joint2' sits differently"):
        build_mujoco_plant(paper_robot, moved)


def test_locked_joint_away_from_zero_is_welded_where_pinocchio_locks_it():
    # panda_joint4's range [-3.07, -0.07] excludes 0: it is locked at -0.0698 rad
    robot = load_robot("panda", lock_joints=("panda_joint4", "panda_finger_joint1", "panda_finger_joint2"))
    assert robot.locked_values[0] != 0.0
    pair = make_model_pair(robot, uncertainty=0.2, seed=0)
    plant = build_mujoco_plant(robot, pair.true)
    d = model_differences(plant, pair.true, robot.lower, robot.upper, states=10)
    assert d["mass_matrix_rel_diff"] <= MODEL_TOL and d["bias_rel_diff"] <= MODEL_TOL


def test_mujoco_compile_warnings_stay_quiet(tmp_path, monkeypatch, capfd):
    # double_pendulum.urdf: MuJoCo warns that it ignores two empty joint ranges; the plant must
    # neither print that (crosscheck --json owns stdout) nor write MUJOCO_LOG.TXT where it runs
    monkeypatch.chdir(tmp_path)
    robot = load_robot(_erd_share_dir() / "robots/double_pendulum_description/urdf/double_pendulum.urdf")
    capfd.readouterr()
    build_mujoco_plant(robot, robot.model)
    out, err = capfd.readouterr()
    assert "limit" not in out + err and not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_branched_tree_joint_order_is_mapped_by_name():
    # baxter: head and two arms; MuJoCo orders the joints of its tree unlike Pinocchio
    robot = load_robot(_erd_share_dir() / "robots/baxter_description/urdf/baxter.urdf")
    pair = make_model_pair(robot, uncertainty=0.2, seed=0)
    plant = build_mujoco_plant(robot, pair.true)
    assert [plant.model.joint(int(j)).name for j in plant.index] == list(robot.joint_names)
    d = model_differences(plant, pair.true, robot.lower, robot.upper, states=5)
    assert d["mass_matrix_rel_diff"] <= MODEL_TOL and d["bias_rel_diff"] <= MODEL_TOL


def _cfg(**over):
    data = {
        "name": "xcheck",
        "robots": ["paper_2dof", "panda"],
        "duration": 0.5,
        "t_ss": 0.1,
        "model": {"uncertainty": 0.2, "seed": 0},
        "bounds": {"samples": 500},
        "trajectory": {"kind": "sinusoid"},
        "saturation": "auto",
        "runs": [
            {"label": "rptc_acc", "controller": "rptc_acc", "q0_offset": 0.1,
             "params": {"lam": 100.0, "Tc": 1.8, "bandwidth": 800.0, "robust": "unit", "uncertainty": 0.2}},
            {"label": "ctc", "controller": "ctc", "q0_offset": 0.1, "params": {"kp": 100.0, "kd": 20.0}},
        ],
    }  # fmt: skip
    data.update(over)
    return config_from_dict(data, name="xcheck")


def test_closed_loops_agree_on_the_paper_arm():
    # no disturbance: both plants see the same held torque, the runs differ by rounding only
    res = crosscheck(_cfg(robots=["paper_2dof"]), states=5, tolerances=Tolerances(q_abs=1e-10))
    assert [r["label"] for r in res["runs"]] == ["rptc_acc", "ctc"]
    for r in res["runs"]:
        assert r["judged"], r
        assert r["max_abs_q_diff"] <= 1e-10 and r["max_abs_v_diff"] <= 1e-8, r
    assert res["ok"]


@pytest.mark.parametrize("law", ["rptc_acc", "ctc"])
def test_closed_loops_agree_on_panda(panda_robot, law):
    pair = make_model_pair(panda_robot, uncertainty=0.2, seed=0)
    plant = build_mujoco_plant(panda_robot, pair.true)
    traj = make_trajectory({"kind": "sinusoid"}, panda_robot.lower, panda_robot.upper)
    ctx = ControllerContext(nominal=pair.nominal, effort_limit=panda_robot.effort_limit)
    params = {"rptc_acc": {"lam": 100.0, "samples": 200}, "ctc": {"kp": 400.0, "kd": 40.0}}[law]
    q0 = traj.evaluate(np.zeros(1))[0][0] + 0.1
    kw = dict(q0=q0, duration=0.5, dt=1e-3, effort_limit=np.array(panda_robot.effort_limit))
    a = simulate(pair.true, make_controller(law, ctx, params), traj, **kw)
    b = simulate(plant, make_controller(law, ctx, params), traj, **kw)
    assert b.meta["plant"]["engine"] == "mujoco"
    assert not a.diverged and not b.diverged and len(a.t) == len(b.t) == 501
    assert np.abs(a.q - b.q).max() <= 1e-10 and np.abs(a.v - b.v).max() <= 1e-8


def test_plant_engine_mujoco_routes_a_config_run_to_mujoco():
    from rptc_pin.scenario.runner import build_scenario, run_batch, run_one

    runs = [{"label": "ctc", "controller": "ctc", "q0_offset": 0.1, "params": {"kp": 100.0, "kd": 20.0}}]
    logs = {}
    for engine in ("pinocchio", "mujoco"):
        cfg = _cfg(robots=["paper_2dof"], duration=0.3, runs=runs, plant={"engine": engine})
        sc = build_scenario(cfg, cfg.robots[0])
        logs[engine] = run_one(cfg, cfg.runs[0], sc)
        assert logs[engine].meta["plant"]["engine"] == engine
    assert np.abs(logs["mujoco"].q - logs["pinocchio"].q).max() <= 1e-12
    (one,) = run_batch(cfg, cfg.runs[0], sc, q0s=logs["mujoco"].q[:1])  # the batched path too
    assert one.meta["plant"]["engine"] == "mujoco"
    np.testing.assert_array_equal(one.q, logs["mujoco"].q)


def test_a_smooth_disturbance_is_held_as_the_rk4_stages_mean(paper_robot):
    # d(t) at 5 Hz: the MuJoCo plant holds Simpson's mean of the three RK4 stage values over a
    # step. Holding d(t) instead separates the runs by ≈ 4e-6 rad, 1e-4 rad/s; holding the
    # midpoint value d(t + h/2) by ≈ 3e-8 rad, 3e-7 rad/s; Simpson's mean by ≈ 3e-8, 8e-8.
    cfg = _cfg(
        robots=["paper_2dof"], duration=1.0,
        disturbance={"kind": "sinusoids", "amplitude": [2.0], "frequency": [5.0], "phase": [0.0]},
        runs=[{"label": "ctc", "controller": "ctc", "q0_offset": 0.1, "params": {"kp": 100.0, "kd": 20.0}}],
    )  # fmt: skip
    (run,) = crosscheck(cfg, states=2)["runs"]
    assert run["max_abs_q_diff"] <= 1e-7 and run["max_abs_v_diff"] <= 2e-7


def test_advance_holds_the_rk4_stages_mean(paper_robot, rng):
    # advance() takes the stage torques the Pinocchio plant takes: (2·substeps + 1, n)
    plant = build_mujoco_plant(paper_robot, paper_robot.model)
    q, v = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
    stage_tau = rng.uniform(-5, 5, (5, 2))  # two RK4 steps
    held = np.array([(stage_tau[0] + 4 * stage_tau[1] + stage_tau[2]) / 6,
                     (stage_tau[2] + 4 * stage_tau[3] + stage_tau[4]) / 6])  # fmt: skip
    a = plant.advance(q, v, stage_tau, 5e-4)
    b = plant.step(q, v, held, 5e-4)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


class _Push(Controller):
    """A constant huge torque: the state leaves STATE_LIMIT within a few samples."""

    name = "push"
    Params = Params

    def __init__(self, context):
        super().__init__(context, Params())

    def compute_torque(self, t, q, v, ref):
        return np.full(self.n, 1e9)


class _NanLeft(_Push):
    """No torque for a state with q₁ < 0 (NaN), the constant push otherwise."""

    def compute_torque(self, t, q, v, ref):
        return np.full(self.n, np.nan) if q[0] < 0 else super().compute_torque(t, q, v, ref)


def test_divergence_and_saturation_are_handled_as_in_simulate(paper_robot):
    pair = make_model_pair(paper_robot, nominal_scale=0.8)
    plant = build_mujoco_plant(paper_robot, pair.true)
    traj = PaperExp()
    ctx = ControllerContext(nominal=pair.nominal)
    kw = dict(q0=np.array([-2.0, 2.5]), duration=0.1, dt=1e-3)
    a = simulate(pair.true, _Push(ctx), traj, **kw)
    b = simulate(plant, _Push(ctx), traj, **kw)
    assert a.diverged and b.diverged
    assert b.meta["t_fail"] == a.meta["t_fail"] and len(b.t) == len(a.t) and b.meta["steps"] == a.meta["steps"]
    np.testing.assert_allclose(b.q, a.q, rtol=1e-12)
    # saturated at 50 N·m: the clipped torque and the flags are logged as simulate logs them
    lim = np.array([50.0, 50.0])
    a = simulate(pair.true, _Push(ctx), traj, effort_limit=lim, **kw)
    b = simulate(plant, _Push(ctx), traj, effort_limit=lim, **kw)
    assert not a.diverged and not b.diverged
    np.testing.assert_array_equal(b.u, a.u)
    np.testing.assert_array_equal(b.saturated, a.saturated)
    assert np.abs(b.q - a.q).max() <= 1e-12
    # a batch of initial states: one log each, the same as run one by one (and picklable, for pools)
    plant = pickle.loads(pickle.dumps(plant))
    q0s = np.array([[-2.0, 2.5], [0.5, -0.5]])
    logs = simulate(plant, _Push(ctx), traj, q0=q0s, duration=0.1, dt=1e-3, effort_limit=lim,
                    meta=[{"label": "a"}, {"label": "b"}])  # fmt: skip
    assert [lg.label for lg in logs] == ["a", "b"]
    np.testing.assert_array_equal(logs[0].q, b.q)
    one = simulate(plant, _Push(ctx), traj, q0=q0s[1], duration=0.1, dt=1e-3, effort_limit=lim)
    np.testing.assert_array_equal(logs[1].q, one.q)
    # a batch where the first run stops at t = 0 (non-finite torque): the other goes on unchanged
    logs = simulate(plant, _NanLeft(ctx), traj, q0=q0s, duration=0.1, dt=1e-3, effort_limit=lim)
    assert logs[0].diverged and logs[0].meta["t_fail"] == 0.0 and len(logs[0].t) == 0
    assert not logs[1].diverged
    np.testing.assert_array_equal(logs[1].q, one.q)


def _cli(*args, prelude=""):
    code = f"import sys\n{prelude}\nfrom rptc_pin.cli import main\nsys.exit(main({list(args)!r}))"
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)


def test_missing_mujoco_is_one_line():
    p = _cli("crosscheck", "paper_2dof", "--duration", "0.01", prelude="sys.modules['mujoco'] = None")
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'rptc-pin[mujoco]'" in lines[0], p.stderr


def test_a_urdf_mujoco_cannot_compile_is_one_line(tmp_path, capsys):
    # a child link named "world": Pinocchio takes it, MuJoCo cannot (its world body has no joint)
    text = (REPO / "urdf" / "paper_2dof.urdf").read_text().replace('"link2"', '"world"')
    urdf = tmp_path / "world_child.urdf"
    urdf.write_text(text)
    robot = load_robot(urdf)
    with pytest.raises(EngineError, match=r"^robot 'world_child': MuJoCo cannot compile the URDF: .*world body"):
        build_mujoco_plant(robot, robot.model)
    capsys.readouterr()
    assert main(["crosscheck", str(urdf), "--duration", "0.01", "--states", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("rptc-pin: error: robot 'world_child': MuJoCo cannot compile the URDF: ")
    assert not any("Traceback" in line for line in err)


def test_cli_json_and_exit_code_on_an_exceeded_tolerance(tmp_path, capsys):
    toml = tmp_path / "x.toml"
    toml.write_text(
        'name = "x"\nrobot = "paper_2dof"\nduration = 0.05\nt_ss = 0.01\n[bounds]\nsamples = 200\n'
        '[[runs]]\nlabel = "ctc"\ncontroller = "ctc"\nq0_offset = 0.1\n'
    )
    assert main(["crosscheck", str(toml), "--states", "3", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert {"mass_matrix_rel_diff", "bias_rel_diff", "runs"} <= set(res)
    (run,) = res["runs"]
    assert {"label", "max_abs_q_diff", "max_abs_v_diff", "us_per_step_pinocchio", "us_per_step_mujoco"} <= set(run)
    # the models agree to ≈ 1e-16, not to 1e-30: a stated tolerance exceeded is exit 1
    assert main(["crosscheck", str(toml), "--states", "3", "--model-tol", "1e-30"]) == 1
    assert "TOLERANCE EXCEEDED" in capsys.readouterr().out
    assert main(["crosscheck", str(toml), "--states", "0"]) == 2
    assert capsys.readouterr().err.strip() == "rptc-pin: error: crosscheck: states must be an integer ≥ 1, got 0"


@pytest.mark.slow
def test_the_bundled_crosscheck_config_passes(capsys):
    # configs/crosscheck_arms.toml, shortened: what docs/engines.md tells a user to run
    assert main(["crosscheck", "crosscheck_arms", "--duration", "0.5", "--states", "5", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert len(res["runs"]) == 12 and res["ok"]
    for r in res["runs"]:
        if r["controller"] != "rptc":  # the smooth laws: rounding only
            assert r["judged"] and r["max_abs_q_diff"] <= 1e-10, r
