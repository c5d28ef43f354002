"""Configs: validation with one-line errors, and `rptc-pin run` end to end on short runs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from rptc_pin.cli import main
from rptc_pin.errors import ConfigError, RobotLoadError
from rptc_pin.scenario.config import config_from_dict, load_config

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
RPTC_RUN = {"label": "rptc", "controller": "rptc", "q0": [-2.0, 2.5], "params": {"gamma1": 0.09, "gamma2": 0.2}}


def base(**over):
    d = {
        "robot": "paper_2dof",
        "model": {"nominal_scale": 0.8},
        "trajectory": {"kind": "paper_exp"},
        "runs": [dict(RPTC_RUN)],
    }
    d.update(over)
    return d


@pytest.mark.parametrize(
    "data, message",
    [
        (base(durration=3.0), r"config: unknown key\(s\) durration"),
        (base(model={"nominal_scal": 0.8}), r"\[model\]: unknown key\(s\) nominal_scal"),
        (base(runs=[{**RPTC_RUN, "params": {"r": 1.0, "gamma1": 0.09, "gamma2": 0.2}}]), "r must be > 1, got 1.0"),
        (base(runs=[{**RPTC_RUN, "params": {"r": 0.8}}]), "r must be > 1, got 0.8"),
        (base(runs=[{**RPTC_RUN, "params": {"alpha": 0.9}}]), "alpha must be > 1, got 0.9"),
        (base(runs=[{**RPTC_RUN, "params": {"Tc": 0}}]), "Tc must be > 0, got 0"),
        (base(runs=[{**RPTC_RUN, "params": {"Tc": -1.8}}]), "Tc must be > 0, got -1.8"),
        (base(runs=[{**RPTC_RUN, "params": {"lamda": 5}}]), r"unknown parameter\(s\) lamda"),
        (base(runs=[{**RPTC_RUN, "controller": "mpc"}]), "unknown controller 'mpc'"),
        (base(runs=[{**RPTC_RUN, "q0": [1.0, 2.0, 3.0]}]), "q0 needs 2 values"),
        (base(runs=[RPTC_RUN, RPTC_RUN]), "duplicate label 'rptc'"),
        (base(runs=[{**RPTC_RUN, "label": "a/b"}]), "label must be a plain"),
        (base(runs=[]), r"at least one \[\[runs\]\]"),
        (base(duration=-1.0), "duration must be a number > 0"),
        (base(dt=0.0), "dt must be a number > 0"),
        (base(substeps=0), "substeps must be an integer"),
        (base(t_ss=20.0), r"t_ss must be in \[0, duration\)"),
        (base(saturation="maybe"), "saturation must be"),
        (base(bounds={"samples": 0}), r"\[bounds\] samples must be"),
        (base(model={"uncertainty": 1.2}), r"\[model\] uncertainty must be in \[0, 1\)"),
    ],
)
def test_bad_configs_give_one_line_errors(data, message):
    with pytest.raises(ConfigError, match=message) as info:
        config_from_dict(data)
    assert "\n" not in str(info.value)


def test_bad_robot_in_a_config():
    with pytest.raises(RobotLoadError, match="no such URDF"):
        config_from_dict(base(robot="no_such_robot"))


@pytest.mark.parametrize(
    "over, message",
    [
        ({"trajectory": {"kind": "spiral"}}, "unknown trajectory kind 'spiral'"),
        ({"trajectory": {"kind": "sinusoid", "amplitud": 0.1}}, r"trajectory 'sinusoid': unknown key\(s\) amplitud"),
        ({"trajectory": {"kind": "sinusoid", "home": [0.0, 0.0, 0.0]}}, "'home' needs 1 or 2 values"),
        ({"disturbance": {"kind": "paper", "amplitude": 1.0}}, r"disturbance 'paper': unknown key\(s\) amplitude"),
        ({"disturbance": {"kind": "wind"}}, "unknown disturbance kind 'wind'"),
        ({"robot": "ur5", "runs": [{"controller": "ctc"}]}, "2-DOF"),  # paper_exp on a 6-DOF arm
        ({"model": {"nominal_scale": [0.8, 0.8, 0.8]}}, r"\[model\] on paper_2dof: nominal_scale: expected 1 or 2"),
        ({"effort_limit": [1.0, 2.0, 3.0]}, "effort_limit needs 2 values"),
        ({"plant": {"engine": "bullet"}}, r"\[plant\] engine must be one of pinocchio, mujoco"),
        ({"plant": {"engin": "mujoco"}}, r"\[plant\]: unknown key\(s\) engin"),
        ({"bounds": {"samples": 1.5}}, r"\[bounds\] samples must be an integer"),
    ],
)
def test_every_key_is_checked_when_loaded_before_any_folder_exists(tmp_path, over, message):
    with pytest.raises(ConfigError, match=message) as info:
        config_from_dict(base(**over))
    assert "\n" not in str(info.value)


def test_cli_run_with_a_bad_disturbance_key_makes_no_folder(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'robot = "paper_2dof"\n[disturbance]\nkind = "sinusoids"\nfrequncy = [1.0]\n[[runs]]\ncontroller = "ctc"\n'
    )
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["rptc-pin: error: disturbance 'sinusoids': unknown key(s) frequncy"]
    assert not (tmp_path / "out").exists()


def test_config_specs_are_frozen_typed_and_json_as_before():
    cfg = load_config(CONFIGS / "compare_arms.toml")
    assert cfg.bounds.samples == 20000 and cfg.bounds.uncertainty == 0.2
    assert cfg.model.uncertainty == 0.2 and cfg.plant.engine == "pinocchio"
    assert cfg.disturbance.kind == "sinusoids" and cfg.disturbance.options["amplitude"] == (0.15, 0.05)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.bounds.samples = 5  # type: ignore[misc]
    with pytest.raises(TypeError):
        type(cfg.bounds)(1000)  # keyword-only
    with pytest.raises((TypeError, AttributeError)):
        cfg.runs[2].robot_params["panda"]["kp"] = 1.0  # type: ignore[index]
    d = cfg.to_dict()
    assert json.loads(json.dumps(d)) == d  # plain JSON types only
    assert d["disturbance"] == {
        "kind": "sinusoids",
        "amplitude": [0.15, 0.05],
        "frequency": [0.5, 5.0],
        "phase": [0.0, 1.0],
    }
    assert d["runs"][3]["robot_params"] == {"panda": {"kd": [20.0, 20.0, 20.0, 20.0, 2.0, 2.0, 2.0]}}
    assert d["bounds"] == {"samples": 20000, "seed": 0, "margin": 0.0, "uncertainty": 0.2}
    assert d["plant"] == {"engine": "pinocchio"}


def test_a_run_loads_each_robot_once(tmp_path, monkeypatch):
    import rptc_pin.model.robot as robot_mod
    from rptc_pin.scenario.runner import run_config

    calls = []
    real = robot_mod.load_robot
    monkeypatch.setattr(robot_mod, "load_robot", lambda *a, **k: calls.append(a[0]) or real(*a, **k))
    arm = tmp_path / "arm.urdf"
    arm.write_text((CONFIGS.parent / "urdf" / "paper_2dof.urdf").read_text())
    cfg = config_from_dict(
        {"robot": "arm.urdf", "duration": 0.05, "t_ss": 0.0, "runs": [{"controller": "ctc"}]}, base=tmp_path
    )
    run_config(cfg, tmp_path / "out", plots=False, echo=lambda s: None)
    assert calls == [str(arm)]


@pytest.mark.parametrize("name", ["paper_fig2_5", "paper_fig6_8", "paper_fig9_10", "paper_fig11"])
def test_shipped_paper_configs_load(name):
    cfg = load_config(CONFIGS / f"{name}.toml")
    assert cfg.name == name and cfg.duration == 10.0 and cfg.dt == 1e-3
    assert cfg.robots[0].name == "paper_2dof"


def test_cli_bad_config_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('robot = "paper_2dof"\n[[runs]]\ncontroller = "rptc"\nparams = { r = 0.5 }\n')
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["rptc-pin: error: runs[0] (rptc): rptc: r must be > 1, got 0.5"]
    broken = tmp_path / "broken.toml"
    broken.write_text("robot = [\n")
    assert main(["run", str(broken)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_cli_run_fig9_10_flags_p3_and_keeps_the_others(tmp_path, capsys):
    out = tmp_path / "f910"
    assert main(["run", str(CONFIGS / "paper_fig9_10.toml"), "--out", str(out), "--duration", "2", "--no-plots"]) == 0
    met = json.loads((out / "metrics.json").read_text())
    runs = {r["label"]: r for r in met["runs"]}
    assert set(runs) == {"p1", "p2", "p3", "p4"}
    assert runs["p3"]["diverged"] and runs["p3"]["t_fail"] == 0.0 and "eq. (23)" in runs["p3"]["reason"]
    assert not runs["p1"]["diverged"] and runs["p1"]["steps"] == 2000
    for label in runs:
        assert (out / f"{label}.npz").exists()
    assert met["config"]["duration"] == 2.0
    # never overwrite silently
    assert main(["run", str(CONFIGS / "paper_fig9_10.toml"), "--out", str(out), "--duration", "2"]) == 2
    assert "already holds results" in capsys.readouterr().err
    assert json.loads((out / "metrics.json").read_text()) == met


def test_cli_default_out_never_overwrites(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = ["run", str(CONFIGS / "paper_fig11.toml"), "--duration", "0.5", "--no-plots"]
    assert main(args) == 0
    assert main(args) == 0
    assert (tmp_path / "results" / "paper_fig11" / "metrics.json").exists()
    assert (tmp_path / "results" / "paper_fig11-2" / "metrics.json").exists()


def test_cli_run_writes_figures(tmp_path):
    out = tmp_path / "f11"
    assert main(["run", str(CONFIGS / "paper_fig11.toml"), "--out", str(out), "--duration", "1"]) == 0
    for name in ("tracking", "position_errors", "velocity_errors", "torques"):
        assert (out / f"{name}.png").stat().st_size > 10_000


def test_configured_effort_limits_saturate(tmp_path):
    from rptc_pin.scenario.runner import run_config

    cfg = config_from_dict(base(duration=0.5, t_ss=0.2, effort_limit=[60.0, 50.0]))
    res = run_config(cfg, tmp_path, plots=False, echo=lambda s: None)
    run = res["runs"][0]
    assert run["saturation_fraction"] > 0
    assert max(run["max_abs_torque"]) <= 60.0
    with pytest.raises(ConfigError, match="effort_limit must be > 0"):
        config_from_dict(base(effort_limit=[60.0, 0.0]))
    with pytest.raises(ConfigError, match="saturation = false"):
        config_from_dict(base(effort_limit=[60.0, 50.0], saturation=False))


def test_robot_params_override_per_robot():
    from rptc_pin.scenario.runner import build_scenario, run_one

    data = {
        "robots": ["paper_2dof", "ur5"],
        "duration": 0.05,
        "t_ss": 0.0,
        "runs": [
            {
                "label": "pd",
                "controller": "pd_gravity",
                "params": {"kp": 100.0, "kd": 10.0},
                "robot_params": {"ur5": {"kd": 2.0}},
            }
        ],
    }
    cfg = config_from_dict(data)
    run = cfg.runs[0]
    assert run.params_for("ur5") == {"kp": 100.0, "kd": 2.0}
    assert run.params_for("paper_2dof") == {"kp": 100.0, "kd": 10.0}
    log = run_one(cfg, run, build_scenario(cfg, cfg.robots[1]))
    assert log.meta["params"] == {"kp": 100.0, "kd": 2.0}
    with pytest.raises(ConfigError, match=r"robot_params for unknown robot\(s\) panda"):
        config_from_dict({**data, "runs": [{**data["runs"][0], "robot_params": {"panda": {"kd": 1.0}}}]})
    with pytest.raises(ConfigError, match="kd must be > 0|kd"):
        config_from_dict({**data, "runs": [{**data["runs"][0], "robot_params": {"ur5": {"kd": -1.0}}}]})


def test_default_run_of_a_relative_urdf_path_records_an_absolute_path(tmp_path, monkeypatch):
    import shutil

    from rptc_pin.scenario.runner import default_config, run_config
    from rptc_pin.sim.log import SimLog

    shutil.copy(CONFIGS.parent / "urdf" / "paper_2dof.urdf", tmp_path / "arm.urdf")
    monkeypatch.chdir(tmp_path)
    cfg = default_config("arm.urdf", duration=0.2)
    assert Path(cfg.robots[0].name).is_absolute()
    relative = config_from_dict({"robot": "arm.urdf", "duration": 0.2, "t_ss": 0.1, "runs": [{"controller": "ctc"}]})
    run_config(relative, tmp_path / "out", plots=False, echo=lambda s: None)
    log = SimLog.load(tmp_path / "out" / "ctc.npz")
    assert Path(log.meta["robot"]).is_absolute() and Path(log.meta["robot"]).exists()
