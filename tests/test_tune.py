"""rptc-pin tune: search spaces, objectives, bad input, reproducibility and resuming after SIGTERM."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rptc_pin.cli import main
from rptc_pin.errors import ConfigError
from rptc_pin.scenario.config import config_from_dict, load_config
from rptc_pin.tune.objective import Objective, constraints, parse_objective
from rptc_pin.tune.space import Range, parse_space_arg, run_space

optuna = pytest.importorskip("optuna")

REPO = Path(__file__).resolve().parents[1]
# the study of the slow tests: paper_2dof's CTC for 2 s without saturation, a kd range partly
# below the law's kd > 0 (infeasible trials)
STUDY_TOML = """
robot = "paper_2dof"
duration = 2.0
t_ss = 1.0
saturation = false
[model]
uncertainty = 0.2
[[runs]]
label = "ctc"
controller = "ctc"
"""
TUNE_ARGS = ["--run", "ctc", "--trials", "13", "--samples", "3", "--workers", "1", "--seed", "3",
             "--space", "ctc.kd=-100:300", "--space", "ctc.kp=10:2000:log", "--no-plots"]  # fmt: skip


def _cfg(tune=None):
    data = {"robot": "paper_2dof", "runs": [{"label": "a", "controller": "ctc"}, {"label": "b", "controller": "rptc"}]}
    if tune is not None:
        data["tune"] = tune
    return config_from_dict(data)


# --------------------------------------------------------------------------- spaces


def test_the_law_declares_the_space_and_the_config_then_the_options_replace_ranges():
    cfg = _cfg({"a": {"kp": [10.0, 20.0], "ki": [0.5, 5.0, "log"]}})
    run = cfg.runs[0]
    space = run_space(cfg, run)
    assert space["kp"] == Range(10.0, 20.0, False)  # the [tune] table replaced the law's range
    assert space["kd"] == Range(1.0, 300.0, True)  # the law's own (ComputedTorqueParams.tunable)
    assert space["ki"] == Range(0.5, 5.0, True)  # added by the table
    space = run_space(cfg, run, ["a.kp=1:2:log"])
    assert space["kp"] == Range(1.0, 2.0, True)


@pytest.mark.parametrize(
    "option, message",
    [
        ("a.kp=5:1", "low must be < high"),
        ("a.kp=3:3", "low must be < high"),
        ("a.kp=0:10:log", "log range needs low > 0"),
        ("a.kp=1:10:lin", "may only be 'log'"),
        ("a.kp", "LABEL.KEY=LO:HI"),
        ("a.kp=x:2", "must be numbers"),
        ("a.nokey=1:2", "has no parameter 'nokey'"),
        ("zz.kp=1:2", "no run labelled 'zz'"),
        ("b.lam=1:2", "not the run being tuned"),
    ],
)
def test_bad_space_options_are_one_config_error(option, message):
    cfg = _cfg()
    with pytest.raises(ConfigError, match=message):
        run_space(cfg, cfg.runs[0], [option])


def test_bad_tune_tables_are_config_errors():
    with pytest.raises(ConfigError, match="no run labelled 'zz'"):
        run_space(_cfg({"zz": {"kp": [1, 2]}}), _cfg().runs[0])
    with pytest.raises(ConfigError, match="low must be < high"):
        cfg = _cfg({"a": {"kp": [3, 1]}})
        run_space(cfg, cfg.runs[0])


def test_a_plugin_without_tunable_ranges_has_nothing_to_tune_unless_told():
    cfg = load_config(REPO / "configs" / "my_controller.toml")
    run = next(r for r in cfg.runs if ":" in r.controller)
    with pytest.raises(ConfigError, match="nothing to tune"):
        run_space(cfg, run)
    assert run_space(cfg, run, [f"{run.label}.phi=0.01:1:log"]) == {"phi": Range(0.01, 1.0, True)}


def test_parse_space_arg():
    assert parse_space_arg("rptc_acc.lam=10:1000:log") == ("rptc_acc", "lam", Range(10.0, 1000.0, True))


# --------------------------------------------------------------------------- objectives


def _rec(itae, rms, sat=0.0, failed=False, limit=0):
    lim = {"position": {"count": limit}, "velocity": {"count": 0}}
    return {"itae": itae, "rms_error_ss": rms, "saturation_fraction": sat, "diverged": failed,
            "verdict": {"failed": failed}, "limits": lim}  # fmt: skip


def test_aggregates_against_a_hand_computation():
    recs = [_rec([1.0, 2.0], [1e-3, 3e-3]), _rec([3.0, 1.0], [2e-3, 1e-3]), _rec([0.5, 0.5], [5e-4, 5e-4])]
    # itae per sample: Σ_i = 3, 4, 1; rms_ss per sample: max_i = 3e-3, 2e-3, 5e-4
    assert parse_objective("itae:mean").value(recs) == pytest.approx(8.0 / 3.0, rel=1e-15)
    assert parse_objective("itae:worst").value(recs) == 4.0
    assert parse_objective("itae:median").value(recs) == 3.0
    # numpy's linear percentile of (1, 3, 4) at 75 %: 3 + 0.5·(4 − 3)
    assert parse_objective("itae:q75").value(recs) == pytest.approx(3.5, rel=1e-15)
    assert parse_objective("rms_ss:worst").value(recs) == 3e-3
    assert parse_objective(None) == Objective("itae:q90", "itae", "q90", 90.0)  # the default
    # a maximised metric: its worst is the least, its q90 the 10 % quantile
    settled = [{"settled_by_Tc": {"0.001": b}} for b in (True, False, True, True)]
    assert parse_objective("settled:worst").value(settled) == 0.0
    assert parse_objective("settled:mean").value(settled) == 0.75


@pytest.mark.parametrize("text, message", [("nope", "unknown objective metric"), ("itae:q0", "quantile"),
                                           ("itae:q100", "quantile"), ("itae:best", "unknown aggregate")])  # fmt: skip
def test_bad_objectives(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_objective(text)


def test_constraints_count_failures_saturation_and_limits_apart_from_the_objective():
    ok = [_rec([1.0], [1e-4], sat=0.02), _rec([1.0], [1e-4], sat=0.04)]
    assert constraints(ok) == pytest.approx([0.0, 0.0, 0.03 - 0.05, 0.0], abs=1e-15)
    bad = [_rec([1.0], [1e-4], sat=0.2, failed=True), _rec([1.0], [1e-4], limit=3)]
    c = constraints(bad)
    assert c[1] == 1.0 and c[2] == pytest.approx(0.1 - 0.05, abs=1e-15) and c[3] == 0.5


# --------------------------------------------------------------------------- bad input at the CLI


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--run", "nope"], "no run labelled 'nope'"),
        (["--space", "ctc.nokey=1:2"], "has no parameter 'nokey'"),
        (["--space", "ctc.kp=5:1"], "low must be < high"),
        (["--space", "ctc.kp=-1:1:log"], "log range needs low > 0"),
        (["--objective", "speed"], "unknown objective metric"),
        (["--trials", "0"], "trials must be"),
        (["--storage", "not a url"], "cannot open the study database"),
        (["--storage", "sqlite:////nonexistent/dir/study.db"], "cannot open the study database"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, extra, message):
    args = ["tune", "paper_2dof", "--run", "ctc", "--trials", "3", "--samples", "2", "--workers", "1",
            "--out", str(tmp_path / "t")]  # fmt: skip
    for i in range(0, len(extra), 2):  # an option given twice: the test's value wins
        if extra[i] in args and extra[i] != "--space":
            args[args.index(extra[i]) + 1] = extra[i + 1]
        else:
            args += extra[i : i + 2]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_a_law_with_nothing_to_tune_exits_2(tmp_path, capsys):
    cfg = REPO / "configs" / "my_controller.toml"
    label = next(r.label for r in load_config(cfg).runs if ":" in r.controller)
    assert main(["tune", str(cfg), "--run", label, "--trials", "2", "--samples", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing to tune" in err[0]


# --------------------------------------------------------------------------- studies (slow)


def _trials(db: Path) -> list[tuple[dict, list, str]]:
    """(params, values, state) of the trials done (complete or pruned), in trial order."""
    studies = optuna.get_all_study_names(f"sqlite:///{db}")
    study = optuna.load_study(study_name=studies[0], storage=f"sqlite:///{db}")
    done = study.get_trials(states=(optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED))
    return [(t.params, t.values, t.state.name) for t in done]


def _done_count(db: Path) -> int:
    try:
        with sqlite3.connect(db, timeout=5) as con:
            return con.execute("SELECT COUNT(*) FROM trials WHERE state IN ('COMPLETE', 'PRUNED')").fetchone()[0]
    except sqlite3.Error:
        return 0


@pytest.mark.slow
def test_same_seed_same_study_and_a_study_killed_by_sigterm_resumes_to_the_same_trials(tmp_path):
    env = {**os.environ, "RPTC_HEADLESS": "1", "MPLBACKEND": "Agg", "PYTHONPATH": str(REPO)}
    config = tmp_path / "study.toml"
    config.write_text(STUDY_TOML, encoding="utf-8")
    args = [str(config), *TUNE_ARGS]
    # two uninterrupted studies, in this process
    for name in ("a", "b"):
        assert main(["tune", *args, "--out", str(tmp_path / name)]) == 0
    ra, rb = (json.loads((tmp_path / n / "tune.json").read_text()) for n in ("a", "b"))
    assert ra["best_params"] == rb["best_params"] and ra["heldout_value"] == rb["heldout_value"]
    assert _trials(tmp_path / "a" / "study.db") == _trials(tmp_path / "b" / "study.db")
    assert sum(ra["trials"].values()) == 13 and ra["trials"]["infeasible"] >= 1  # kd ≤ 0: infeasible, no crash
    assert ra["heldout_samples"] == 12

    # the same study, stopped by SIGTERM after 4 trials, then run again with the same command
    cmd = [sys.executable, "-m", "rptc_pin.cli", "tune", *args, "--out", str(tmp_path / "c")]
    db = tmp_path / "c" / "study.db"
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while _done_count(db) < 4 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "run the same command again to resume" in err
    stopped = _done_count(db)
    assert 4 <= stopped < 13
    rerun = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    assert "resuming" in rerun.stderr
    rc = json.loads((tmp_path / "c" / "tune.json").read_text())
    assert _trials(db) == _trials(tmp_path / "a" / "study.db")  # none lost, none counted twice
    assert rc["best_params"] == ra["best_params"]
    tuned = load_config(tmp_path / "c" / "tuned.toml")  # runnable as is: it loads, with the tuned gains
    ctc = next(r for r in tuned.runs if r.label == "ctc")
    assert {k: ctc.params[k] for k in rc["best_params"]} == rc["best_params"]
    assert np.isfinite(rc["heldout_value"]) and np.isfinite(rc["default_heldout_value"])


# --------------------------------------------------------------------------- tuned.toml


@pytest.mark.parametrize("target", ["robustness", "paper_2dof"])
def test_a_config_written_as_toml_loads_back_as_the_same_config(target):
    import tomllib

    from rptc_pin.scenario.config import bundled_config_dir
    from rptc_pin.scenario.runner import default_config
    from rptc_pin.sweeps.plan import config_digest
    from rptc_pin.tune.outputs import config_toml

    cfg = load_config(bundled_config_dir() / "robustness.toml") if target == "robustness" else default_config(target)
    back = config_from_dict(tomllib.loads(config_toml(cfg, "a header\nof two lines")), name=cfg.name)
    assert config_digest(back) == config_digest(cfg)


def test_tuned_values_win_over_the_robot_params_of_the_robot_tuned():
    from rptc_pin.tune.evaluate import with_run_params

    cfg = load_config(REPO / "configs" / "robustness.toml")
    run = next(r for r in cfg.runs if r.label == "rptc_acc-fric80")
    new_cfg, new = with_run_params(cfg, run, "ur5", {"lam": 42.0, "friction_estimate": None})
    assert new.params_for("ur5")["lam"] == 42.0 and new.params_for("ur5")["friction_estimate"] is None
    assert new.params_for("panda")["friction_estimate"] == run.params_for("panda")["friction_estimate"]  # untouched
    assert next(r for r in new_cfg.runs if r.label == run.label) is new
    assert run.params["lam"] == 100.0  # the input is not changed


@pytest.mark.slow
def test_two_objectives_give_a_feasible_pareto_front_and_cmaes_runs(tmp_path):
    config = tmp_path / "study.toml"
    config.write_text(STUDY_TOML, encoding="utf-8")
    base = [str(config), "--run", "ctc", "--trials", "8", "--samples", "2", "--workers", "1",
            "--space", "ctc.kp=10:2000:log"]  # fmt: skip
    out = tmp_path / "pareto"
    assert main(["tune", *base, "--objective", "itae:mean", "--objective", "energy:mean", "--out", str(out)]) == 0
    r = json.loads((out / "tune.json").read_text())
    assert r["sampler"] == "nsga2" and r["direction"] == ["minimize", "minimize"]
    front = r["pareto_front"]
    assert front and r["best_trial"] == front[0]["trial"]
    for a in front:  # no point of the front dominates another
        assert not any(b is not a and all(x <= y for x, y in zip(b["values"], a["values"], strict=True))
                       and b["values"] != a["values"] for b in front)  # fmt: skip
    assert (out / "tune_pareto.png").is_file() and (out / "tune_tracking.png").is_file()
    out = tmp_path / "cma"
    assert main(["tune", *base, "--space", "ctc.kd=5:300:log", "--sampler", "cmaes", "--no-plots",
                 "--out", str(out)]) in (0, 1)  # fmt: skip
    r = json.loads((out / "tune.json").read_text())
    assert r["sampler"] == "cmaes" and sum(r["trials"].values()) - r["trials"]["failed"] == 8
