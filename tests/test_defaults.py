"""Issue 13 B and C: the default run's pieces, and results that tell the truth.

Fitting the default trajectory into the limits (checked with an independent inverse dynamics on a
finer grid), the torque scaling and the capped surface of rptc_acc, CTC's integral action, the
CLI overrides and the starter config, limit violations and the one verdict rule, figures and
playback of failed runs.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.analysis.metrics import LOST_EXCURSION, compute_metrics, limit_violations, run_verdict
from rptc_pin.analysis.report import render_report
from rptc_pin.cli import main, print_summary
from rptc_pin.controllers import ControllerContext, make_controller
from rptc_pin.controllers.base import Reference
from rptc_pin.errors import ConfigError, ResultError
from rptc_pin.scenario.config import load_config
from rptc_pin.scenario.runner import DEFAULT_RUNS, default_config
from rptc_pin.scenario.trajectories import Sinusoid, fit_to_limits
from rptc_pin.sim.log import SimLog


def _peak_ratios(model, traj, effort, vmax, t):
    """Independent check: max_i,k |rnea(q_d, q̇_d, q̈_d)|/τ_i and max |q̇_d|/q̇_max on the grid t."""
    data = model.createData()
    q, v, a = traj.evaluate(t)
    tau = np.array([pin.rnea(model, data, q[k], v[k], a[k]) for k in range(len(t))])
    return float(np.max(np.abs(tau) / effort)), float(np.max(np.abs(v) / vmax))


def test_fit_keeps_the_feedforward_torque_and_velocity_in_the_budget(ur5_robot):
    r = ur5_robot
    effort = np.asarray(r.effort_limit) * 0.25  # a weak UR5: the plain sinusoid does not fit
    base = Sinusoid.inside_limits(r.lower, r.upper, margin=0.15)
    t_fine = np.linspace(0.0, 10.0, 2001)  # 5x finer than the fit's grid
    before, _ = _peak_ratios(r.model, base, effort, r.velocity_limit, t_fine)
    assert before > 0.5
    traj, fit = fit_to_limits(
        base, r.model, r.lower, r.upper, effort, r.velocity_limit, fraction=0.5, duration=10.0, margin=0.15
    )
    tau_ratio, v_ratio = _peak_ratios(r.model, traj, effort, r.velocity_limit, t_fine)
    assert fit.fits and tau_ratio <= 0.5 * (1 + 1e-3) and v_ratio <= 0.5
    assert fit.peak_effort_ratio == pytest.approx(tau_ratio, rel=1e-2)
    assert np.all(traj.home - traj.amplitude >= r.lower + 0.15 - 1e-12)
    assert np.all(traj.home + traj.amplitude <= r.upper - 0.15 + 1e-12)
    if fit.amplitude_scale < 1.0:  # the largest amplitude found: 2 % more breaks the budget
        bigger = Sinusoid(home=traj.home, amplitude=traj.amplitude * 1.02, frequency=traj.frequency, phase=traj.phase)
        assert _peak_ratios(r.model, bigger, effort, r.velocity_limit, np.linspace(0, 10, 400))[0] > 0.5
    assert "fitted into 50 %" in fit.notice(r.joint_names)


def test_fit_leaves_a_fitting_trajectory_alone(paper_robot):
    r = paper_robot
    base = Sinusoid.inside_limits(r.lower, r.upper, margin=0.15)
    traj, fit = fit_to_limits(base, r.model, r.lower, r.upper, r.effort_limit, r.velocity_limit)
    assert fit.fits and fit.amplitude_scale == 1.0 and not fit.home_moved and fit.notice() is None
    np.testing.assert_array_equal(traj.amplitude, base.amplitude)
    with pytest.raises(ConfigError, match="effort_fraction"):
        fit_to_limits(base, r.model, r.lower, r.upper, r.effort_limit, r.velocity_limit, fraction=1.5)


def test_default_config_leads_with_rptc_acc_and_its_fit_is_recorded():
    cfg = default_config("ur5", duration=1.0)
    assert [r.label for r in cfg.runs] == ["rptc_acc", "rptc_paper", "ctc", "pd_gravity"]
    assert cfg.runs[0].controller == "rptc_acc" and cfg.runs[1].controller == "rptc"
    assert cfg.trajectory.to_dict()["effort_fraction"] == 0.5
    assert DEFAULT_RUNS[2]["params"]["ki"] > 0  # CTC with integral action


def _acc(robot, **params):
    ctx = ControllerContext(
        nominal=robot.model,
        effort_limit=np.asarray(robot.effort_limit),
        velocity_limit=np.asarray(robot.velocity_limit),
    )
    fixed = {"sigma": 0.2, "inertia_scale": 1.0, "a0": 1.0, "a1": 0.1, "surface_speed": "none"}  # the uncapped (21)
    return make_controller("rptc_acc", ctx, {**fixed, **params})


def test_rptc_acc_scales_its_feedback_into_the_effort_limits(ur5_robot):
    r = ur5_robot
    q = np.clip(np.array([0.3, -1.2, 1.0, -0.5, 0.4, 0.2]), r.lower, r.upper)
    v = np.array([0.5, -0.3, 0.2, 0.1, -0.4, 0.3])
    ref = Reference(q + 0.8, np.zeros(6), np.zeros(6))  # far: the law asks for more than the limits
    u_clip = _acc(r, lam=300.0, saturation="clip").compute_torque(0.0, q, v, ref)
    u_scale = _acc(r, lam=300.0, saturation="scale").compute_torque(0.0, q, v, ref)
    lim = np.asarray(r.effort_limit)
    assert np.any(np.abs(u_clip) > lim)
    n_hat = pin.nonLinearEffects(r.model, r.model.createData(), q, v)  # Ĉq̇ + ĝ, independently
    a_clip, a_scale = u_clip - n_hat, u_scale - n_hat
    s = float(a_scale @ a_clip / (a_clip @ a_clip))
    assert 0.0 < s < 1.0
    np.testing.assert_allclose(a_scale, s * a_clip, rtol=1e-9, atol=1e-9)  # same direction
    assert np.all(np.abs(u_scale) <= lim * (1 + 1e-12))
    assert np.isclose(np.max(np.abs(u_scale) / lim), 1.0)  # the largest such scale


def test_rptc_acc_capped_surface(ur5_robot):
    r = ur5_robot
    q = np.clip(np.zeros(6), r.lower, r.upper)
    v = np.array([0.1, 0.0, -0.2, 0.0, 0.0, 0.05])
    e = np.array([0.5, -0.3, 1e-4, 0.0, 2.0, -1e-3])  # far and near joints
    ref = Reference(q - e, np.zeros(6), np.zeros(6))
    c = _acc(r, lam=50.0, surface_speed=1.0)
    c.compute_torque(0.0, q, v, ref)
    chi = c.internals()["chi"]
    e_max = (1.0 / 50.0) ** (1 / 1.1)
    expect = np.where(np.abs(e) > e_max, v + 1.0 * np.sign(e), v + 50.0 * np.abs(e) ** 1.1 * np.sign(e))
    np.testing.assert_allclose(chi, expect, rtol=1e-12, atol=1e-15)
    with pytest.raises(ConfigError, match="surface_speed"):
        _acc(r, surface_speed="fast")


def test_ctc_integral_action_removes_a_gravity_error(paper_robot):
    from rptc_pin import simulate
    from rptc_pin.model.model_pair import scale_model
    from rptc_pin.scenario.trajectories import PointToPoint

    nominal = scale_model(paper_robot.model, 0.8)  # the paper's wrong nominal model
    hold = PointToPoint(start=np.array([0.5, 0.3]), goal=np.array([0.5, 0.3]), duration=1.0)
    final = {}
    for ki in (0.0, 1000.0):
        c = make_controller("ctc", ControllerContext(nominal=nominal), {"kp": 300.0, "kd": 30.0, "ki": ki})
        logs = [simulate(paper_robot.model, c, hold, q0=[0.5, 0.3], duration=4.0) for _ in range(2)]
        np.testing.assert_array_equal(logs[0].u, logs[1].u)  # reset() forgets the integral
        final[ki] = float(np.abs(logs[0].e[-1]).max())
    assert final[0.0] > 1e-3 and final[1000.0] < 1e-2 * final[0.0]


# --- limit violations and the verdict --------------------------------------------------------


def _log(q, *, dt=0.01, limits=None, names=None, diverged=False, t_fail=None):
    q = np.asarray(q, dtype=float)
    T, n = q.shape
    z = np.zeros((T, n))
    meta = {
        "label": "x",
        "controller": "c",
        "diverged": diverged,
        "t_fail": t_fail,
        "limits": limits,
        "joint_names": names,
    }
    return SimLog(
        t=np.arange(T) * dt,
        q=q,
        v=np.vstack([z[:1], np.diff(q, axis=0) / dt]),
        q_d=z.copy(),
        v_d=z.copy(),
        a_d=z.copy(),
        u=z.copy(),
        u_cmd=z.copy(),
        saturated=np.zeros((T, n), bool),
        d=z.copy(),
        meta=meta,
    )


def test_limit_violations_count_worst_and_first_time():
    q = np.zeros((10, 3))
    q[3:6, 0] = 1.2  # 0.2 beyond upper 1.0 on three samples
    q[7, 1] = -1.5  # 0.5 below lower -1.0 once
    q[:, 2] = 50.0  # a joint without a range: never a violation
    lim = {"lower": [-1.0, -1.0, None], "upper": [1.0, 1.0, None], "velocity": [100.0, 100.0, None]}
    v = limit_violations(_log(q, limits=lim, names=["a", "b", "c"]))
    assert v["position"] == {
        "count": 4,
        "worst_excursion": pytest.approx(0.5),
        "worst_joint": "b",
        "first_time": pytest.approx(0.03),
    }
    # q̇ = Δq/dt: ±120 rad/s on joint a at samples 3 and 6, ±150 rad/s on joint b at 7 and 8
    assert v["velocity"] == {
        "count": 4,
        "worst_excursion": pytest.approx(50.0),
        "worst_joint": "b",
        "first_time": pytest.approx(0.03),
    }
    assert limit_violations(_log(np.zeros((0, 3)), limits=lim)) is None


def test_a_run_far_outside_its_range_is_lost_and_the_cli_says_what_report_says(capsys):
    lim = {"lower": [-3.14, -3.14], "upper": [3.14, 3.14], "velocity": [None, None]}
    q = np.zeros((600, 2))
    q[100:, 0] = 3.14 + LOST_EXCURSION + 0.5  # beyond its range by more than LOST_EXCURSION
    met = compute_metrics(_log(q, limits=lim), t_ss=0.0)
    assert met["verdict"]["status"] == "lost" and met["verdict"]["failed"] and not met["diverged"]
    assert "left the joint limits by more than" in met["verdict"]["why"]
    ok_run = compute_metrics(_log(np.full((600, 2), 2e-3), limits=lim), t_ss=1.0)
    assert ok_run["settling_time"]["0.01"] is not None  # settled to 1e-2 but RMS 2e-3 > 1e-3
    assert ok_run["verdict"]["status"] == "misses target"
    result = {"config": {"name": "demo"}, "bounds": {}, "runs": [met, ok_run]}
    print_summary(result)
    out = capsys.readouterr().out
    assert " ok" not in out and "misses target" in out and "lost" in out
    text = render_report(result)
    assert "misses target" in text and "**lost** the trajectory" in text
    assert "q: 500 samples" in text  # the limits column


def test_verdict_is_one_rule():
    run = {
        "rms_error_ss": [2e-4, 8e-4],
        "max_abs_error_ss": [4e-4, 1e-3],
        "saturation_fraction": 0.0,
        "settling_time": {"0.01": 0.3},
        "diverged": False,
        "final_abs_error": 1e-4,
    }
    assert run_verdict(run)["status"] == "meets target"
    assert run_verdict({**run, "saturation_fraction": 0.6})["status"] == "saturated"
    assert run_verdict({**run, "final_abs_error": 2.0})["status"] == "lost"
    assert run_verdict({**run, "diverged": True, "t_fail": 0.1})["status"] == "diverged"
    assert run_verdict({**run, "rms_error_ss": None})["status"] == "no steady state"


# --- CLI: locks, --set, init -----------------------------------------------------------------


def _erd_robots():
    from rptc_pin.model.robot import _erd_share_dir

    return _erd_share_dir() / "robots"


def _cli(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_lock_adds_to_the_automatic_locks(capsys):
    rc, out, _ = _cli(capsys, ["info", "panda", "--json", "--lock", "panda_joint7"])
    d = json.loads(out)
    assert rc == 0 and d["dof"] == 6
    assert d["locked_joints"] == ["panda_finger_joint1", "panda_finger_joint2", "panda_joint7"]
    so101 = str(_erd_robots() / "so_arm_description/urdf/so101.urdf")  # its gripper: locked automatically
    rc, out, _ = _cli(capsys, ["info", so101, "--json"])
    assert json.loads(out)["locked_joints"] == ["gripper"] and json.loads(out)["dof"] == 5
    rc, out, _ = _cli(capsys, ["info", so101, "--json", "--no-auto-lock", "--lock", "wrist_roll"])
    assert json.loads(out)["locked_joints"] == ["wrist_roll"] and json.loads(out)["dof"] == 5


def test_set_is_validated_like_a_config_value():
    from rptc_pin.scenario.overrides import parse_set, with_locks, with_params

    cfg = default_config("paper_2dof", duration=1.0)
    out = with_params(cfg, ["rptc_acc.lam=80", "ctc.kp=[10, 20]", "rptc_acc.robust=sgn"])
    assert out.runs[0].params["lam"] == 80 and out.runs[0].params["robust"] == "sgn"
    assert out.runs[2].params_for("paper_2dof")["kp"] == [10, 20]
    assert "lam" not in cfg.runs[0].params  # the input is unchanged (the class's defaults)
    with pytest.raises(ConfigError, match=r"rptc_acc: lam must be > 0"):
        with_params(cfg, ["rptc_acc.lam=-1"])
    with pytest.raises(ConfigError, match=r"unknown parameter\(s\) lamda"):
        with_params(cfg, ["rptc_acc.lamda=1"])
    with pytest.raises(ConfigError, match="no run labelled 'nope'"):
        with_params(cfg, ["nope.kp=1"])
    with pytest.raises(ConfigError, match="LABEL.KEY=VALUE"):
        parse_set("kp=1")
    locked = with_locks(default_config("panda", duration=1.0), ["panda_joint7"])
    assert locked.robots[0].lock_joints == ("panda_finger_joint1", "panda_finger_joint2", "panda_joint7")


def test_init_writes_a_commented_starter_that_loads_into_the_default_run(tmp_path, capsys):
    path = tmp_path / "ur5.toml"
    rc, out, _ = _cli(capsys, ["init", "ur5", "--out", str(path)])
    assert rc == 0 and out.strip() == str(path)
    text = path.read_text(encoding="utf-8")
    assert "# 6 DOF" in text and "shoulder_pan_joint" in text and "[s]" in text and "[rad]" in text
    assert all(
        line.startswith("#") or "#" in line or not line.strip() or line.startswith("[") for line in text.splitlines()
    )  # every key carries a comment
    cfg, ref = load_config(path), default_config("ur5")
    assert cfg.runs == ref.runs and cfg.trajectory == ref.trajectory and cfg.plant == ref.plant
    assert cfg.model == ref.model and cfg.bounds == ref.bounds and cfg.duration == ref.duration
    before = path.read_bytes()
    rc, out, err = _cli(capsys, ["init", "ur5", "--out", str(path)])
    assert rc == 2 and "never overwrites" in err and path.read_bytes() == before


# --- figures and playback of failed runs -----------------------------------------------------


def test_many_joint_figures_are_capped_named_and_list_failed_runs():
    import matplotlib

    matplotlib.use("Agg")
    from rptc_pin.analysis.plots import MAX_ROWS, MAX_SIZE, plot_errors

    names = [f"arm_joint_{i}" for i in range(15)]
    good = _log(np.random.default_rng(0).normal(size=(50, 15)) * 1e-3, names=names)
    empty = _log(np.zeros((0, 15)), names=names, diverged=True, t_fail=0.0)
    empty.meta["label"] = "boom"
    fig = plot_errors([good, empty], t_ss=0.2, title="demo (arm)")
    w, h = fig.get_size_inches()
    assert w <= MAX_SIZE[0] and h <= MAX_SIZE[1]
    titles = [ax.get_title(loc="left") for ax in fig.axes if ax.get_visible()]
    assert set(names) <= set(titles)
    rows = {round(ax.get_position().y0, 3) for ax in fig.axes if ax.get_visible()}
    assert len(rows) <= MAX_ROWS
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("boom (diverged at t = 0 s, no samples)" in s for s in legend)
    assert "demo (arm)" in fig._suptitle.get_text()


def test_playback_skips_a_run_that_diverged_at_t0(tmp_path, capsys):
    from rptc_pin.playback import export_html, playback_title

    cfg_path = tmp_path / "div0.toml"
    cfg_path.write_text(
        'name = "div0"\nrobot = "paper_2dof"\nduration = 0.2\nt_ss = 0.1\nsaturation = false\n'
        '[trajectory]\nkind = "paper_sine"\n'
        '[[runs]]\nlabel = "ok"\ncontroller = "ctc"\n'
        '[[runs]]\nlabel = "boom"\ncontroller = "rptc"\nq0 = [1e30, 1e30]\n',
        encoding="utf-8",
    )
    out = tmp_path / "res"
    rc, _, err = _cli(capsys, ["run", str(cfg_path), "--out", str(out), "--html"])
    assert rc == 0 and (out / "playback.html").exists()
    assert len(SimLog.load(out / "boom.npz").t) == 0  # really diverged at t = 0
    assert "boom diverged at t = 0 (no finite sample): not shown" in err
    assert playback_title(out) == "rptc-pin playback: div0 (paper_2dof)"
    with pytest.raises(ResultError, match="boom diverged at t = 0"):
        export_html(out, runs=["boom"])
    assert math.isfinite(json.loads((out / "metrics.json").read_text())["runs"][0]["final_abs_error"])
