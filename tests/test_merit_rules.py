"""One rule per figure of merit (rptc_pin/metrics.py), read the same by the CLI table, report.md
and sweep.json: saturation whoever put the torque at the limit, "settled" over all samples,
per-run verdicts, and a chattering measure that tells a smooth torque from a switching one."""

from __future__ import annotations

import numpy as np
import pytest

from rptc_pin.analysis.metrics import batch_metrics, chatter, compute_metrics, is_chattering, saturation
from rptc_pin.analysis.run_table import summary_lines
from rptc_pin.scenario.config import config_from_dict
from rptc_pin.scenario.runner import build_scenario, run_one
from rptc_pin.sim.log import SimLog
from rptc_pin.sweeps.summary import summarize

DT = 1e-3  # [s]


def _log(u, *, saturated=None, limit=None, e=None):
    T, n = u.shape
    t = np.arange(T) * DT
    z = np.zeros((T, n))
    meta = {"label": "x", "controller": "c", "effort_limit": limit}
    return SimLog(
        t=t, q=z.copy() if e is None else e, v=z.copy(), q_d=z.copy(), v_d=z.copy(), a_d=z.copy(), u=u,
        u_cmd=u.copy(), saturated=np.zeros((T, n), bool) if saturated is None else saturated, d=z.copy(), meta=meta,
    )  # fmt: skip


def test_saturation_counts_the_laws_own_scaling_and_the_plants_clip_and_names_both():
    T = 1000
    u = np.zeros((T, 2))
    u[:100, 0] = 10.0  # the law scaled itself onto joint 1's limit: never clipped
    u[100:150, 1] = -5.0  # joint 2 clipped by the plant
    sat = np.zeros((T, 2), bool)
    sat[100:150, 1] = True
    s = saturation(_log(u, saturated=sat, limit=[10.0, 5.0]))
    assert s == pytest.approx({"fraction": 0.15, "plant_clip": 0.05, "law_scaling": 0.10}, abs=1e-12)
    # a torque just below the limit is not at it; no limit: only the plant's clip counts
    u2 = u.copy()
    u2[:100, 0] = 10.0 * (1 - 1e-6)
    assert saturation(_log(u2, saturated=sat, limit=[10.0, 5.0]))["fraction"] == pytest.approx(0.05)
    assert saturation(_log(u, saturated=sat, limit=None))["fraction"] == pytest.approx(0.05)


def test_a_run_at_its_limit_does_not_read_saturated_zero(tmp_path):
    """The table's sat cell and the verdict read the same rule: peak = 100 % of the limit and
    "0.0 %" never appear together."""
    T = 1000
    u = np.zeros((T, 1))
    u[:600] = 7.0
    log = _log(u, limit=[7.0])
    met = compute_metrics(log, t_ss=0.5)
    met["effort_limit"] = [7.0]
    assert met["saturation_fraction"] == pytest.approx(0.6)
    assert met["saturation_by"] == pytest.approx({"plant_clip": 0.0, "law_scaling": 0.6})
    assert met["verdict"]["status"] == "saturated"
    row = summary_lines({"runs": [met]})[2]
    assert "60.0% law" in row and "(100%)" in row
    # the batched metrics (sweeps) apply the same rule
    assert batch_metrics([log, log], t_ss=0.5)[0]["saturation_by"] == met["saturation_by"]


def _record(index, ts, status, diverged=False):
    return {
        "index": index, "diverged": diverged, "reason": "boom" if diverged else "", "t_fail": None,
        "initial_error_norm": 0.1 * (index + 1), "initial_state_error_norm": 0.1 * (index + 1), "V0": None,
        "settling_time": {"0.01": ts, "0.001": ts}, "Tc": 1.0, "max_abs_torque": [1.0],
        "verdict": {"status": status, "failed": status in ("lost", "diverged")},
        "rms_error_ss": [1e-4], "max_abs_error_ss": [1e-4],
    }  # fmt: skip


def test_settled_fractions_count_over_all_samples_and_a_lost_sample_is_not_settled():
    recs = [_record(0, 0.5, "meets target"), _record(1, 0.6, "meets target"),
            _record(2, 0.4, "lost"),  # came back below the threshold, but it left its joint range
            _record(3, None, "diverged", diverged=True)]  # fmt: skip
    s = summarize(recs, tc=1.0)
    assert s["fraction_settled"]["0.01"] == pytest.approx(0.5)
    assert s["fraction_settled_by_Tc"]["0.01"] == pytest.approx(0.5)
    assert s["settling_time_stats"]["0.01"]["settled"] == 2
    assert s["failed"]["count"] == 2
    assert not s["verdict"]["0.01"]["bound_holds"]
    assert recs[2]["settling_time"]["0.01"] == 0.4  # the records are not modified


def test_a_lost_run_is_not_settled_by_tc():
    T = 2000
    e = np.zeros((T, 1))
    e[:500] = 3.0  # far outside its joint range, then back on the trajectory
    log = _log(np.zeros((T, 1)), e=e)
    log.meta.update({"Tc": 1.8, "limits": {"lower": [-1.0], "upper": [1.0], "velocity": [None]}})
    met = compute_metrics(log, t_ss=1.0)
    assert met["settling_time"]["0.01"] == pytest.approx(0.5)
    assert met["verdict"]["status"] == "lost"
    assert met["settled_by_Tc"] == {"0.01": False, "0.001": False}


def test_chatter_is_zero_for_a_smooth_torque_and_the_amplitude_for_a_switch():
    t = np.arange(4000) * DT
    ff = 80 * np.sin(2 * np.pi * 0.5 * t) + 20 * np.sin(2 * np.pi * 3.0 * t)  # a smooth feed-forward [N·m]
    smooth = _log(np.stack([ff, 0.3 * ff], axis=1))
    assert max(chatter(smooth, t_ss=1.0)) < 1e-3  # [N·m]: ~0 whatever the reference's own torque
    switch = 40.0 * np.where(np.arange(4000) % 2 == 0, 1.0, -1.0)  # a hard sign at the sample rate
    hard = _log(np.stack([ff + switch, 0.3 * ff], axis=1))
    ch = chatter(hard, t_ss=1.0)
    assert ch[0] == pytest.approx(40.0, rel=0.1) and ch[1] < 1e-3
    slow = 40.0 * np.sign(np.sin(2 * np.pi * 25 * t))  # a 25 Hz limit cycle of a boundary layer
    assert chatter(_log(np.stack([ff + slow, ff], axis=1)), t_ss=1.0)[0] > 10.0
    assert is_chattering({"chatter_ss": ch, "effort_limit": [100.0, 100.0], "max_abs_torque": [140.0, 30.0]})
    assert not is_chattering({"chatter_ss": chatter(smooth, 1.0), "effort_limit": [100.0, None],
                              "max_abs_torque": [100.0, 30.0]})  # fmt: skip


def test_chatter_of_a_smooth_law_and_of_a_hard_switching_law_in_closed_loop():
    """CTC tracking the paper arm's sinusoid is smooth; the paper's RPTC with the hard sign of
    its robust term switches at the sample rate (docs/paper-notes.md)."""
    cfg = config_from_dict(
        {
            "name": "chatter", "robot": "paper_2dof", "duration": 1.5, "t_ss": 1.0,
            "model": {"uncertainty": 0.2, "seed": 0}, "saturation": False,
            "trajectory": {"kind": "paper_sine"}, "disturbance": {"kind": "none"},
            "runs": [
                {"label": "ctc", "controller": "ctc", "params": {"kp": 300.0, "kd": 30.0}},
                {"label": "hard", "controller": "rptc_acc", "params": {"sign": "hard", "bandwidth": 0.0}},
            ],
        }
    )  # fmt: skip
    sc = build_scenario(cfg, cfg.robots[0])
    smooth, hard = (compute_metrics(run_one(cfg, run, sc), cfg.t_ss) for run in cfg.runs)
    assert max(smooth["chatter_ss"]) < 1e-2  # [N·m]
    assert max(hard["chatter_ss"]) > 100 * max(smooth["chatter_ss"])


def test_the_run_table_never_runs_columns_together_and_elides_long_names_with_a_legend():
    long_label = "paper_2dof-rptc_acc-ideal-with-a-very-long-profile-name"
    run = {
        "label": long_label, "controller": "my_package.controllers:AVeryLongControllerClassName",
        "settling_time": {"0.01": 0.5, "0.001": None}, "rms_error_ss": [1e-4], "max_abs_error_ss": [2e-4],
        "max_abs_torque": [150.0], "effort_limit": [150.0], "saturation_fraction": 1.0,
        "saturation_by": {"plant_clip": 1.0, "law_scaling": 0.0}, "chatter_ss": [0.1],
        "limits": {k: {"count": c, "worst_excursion": 0.1, "worst_joint": "j1", "first_time": 0.2}
                   for k, c in (("position", 1808), ("velocity", 4932))}, "diverged": False,
        "final_abs_error": 1e-4,
    }  # fmt: skip
    lines = summary_lines({"runs": [run, {**run, "label": "short"}]})
    header, row = lines[0], lines[2]
    starts = [header.index(h) for h in ("run", "ctrl", "ts(1e-2)", "sat", "limits", "status")]
    assert starts == sorted(starts)
    assert "100.0% clip  " in row and "  q1808/v4932  " in row  # at least two spaces between cells
    assert "…[1]" in row and "…[2]" in row and long_label not in row
    assert f"[1] {long_label}" in lines and "[2] my_package.controllers:AVeryLongControllerClassName" in lines
    assert "short  " in lines[3]


def test_the_saturation_cell_never_reads_zero_when_samples_were_at_the_limit():
    from rptc_pin.analysis.run_table import saturation_cell

    by = {"plant_clip": 0.0, "law_scaling": 1e-4}
    assert saturation_cell({"saturation_fraction": 1e-4, "saturation_by": by}) == "<0.1% law"
    assert saturation_cell({"saturation_fraction": 0.0, "saturation_by": {}}) == "0.0%"
    assert saturation_cell({"saturation_fraction": 0.5, "saturation_by": {"plant_clip": 0.5}}) == "50.0% clip"
