"""Reproducers of the defects of issue 25's audit (items 2, 4, 5, 6, 8, 12, 14, 16, 17, 19; 9, 10
and 13 are in test_run_cli.py): each fails without its fix, each a class of inputs, not one."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rptc_pin.errors import ConfigError, ResultError, SimulationError
from rptc_pin.scenario.config import config_from_dict

ROOT = Path(__file__).resolve().parents[1]
URDF = (ROOT / "urdf" / "paper_2dof.urdf").read_text()


def _cfg(**over):
    data = {"robot": "paper_2dof", "duration": 0.05, "t_ss": 0.0, "runs": [{"label": "ctc", "controller": "ctc"}]}
    data.update(over)
    return config_from_dict(data)


# --- item 2: a sweep resumes only on the robot it was built from --------------------------------


def test_resume_refuses_samples_of_an_edited_urdf(tmp_path):
    from rptc_pin import sweep

    urdf = tmp_path / "arm.urdf"
    urdf.write_text(URDF)
    cfg = config_from_dict({"robot": str(urdf), "duration": 0.05, "t_ss": 0.0,
                            "runs": [{"label": "ctc", "controller": "ctc"}]})  # fmt: skip
    out = tmp_path / "sweep"
    kw = dict(samples=2, out_dir=out, workers=1, progress=False, plots=False, echo=lambda s: None)
    sweep(cfg, **kw)
    urdf.write_text(URDF.replace('<mass value="1.5"/>', '<mass value="1.6"/>'))  # the same config text
    with pytest.raises(ResultError, match="another"):
        sweep(cfg, **{**kw, "samples": 4})
    assert sum(1 for _ in open(out / "sweep_samples.jsonl")) == 2  # nothing mixed in


# --- item 4 and 17: names and labels name files ---------------------------------------------------


@pytest.mark.parametrize("name", ["../../x", "/abs/x", "a\x00b", "a\nb", ".hidden", "", "x" * 200, "a/b"])
def test_a_config_name_is_a_plain_file_name(name):
    with pytest.raises(ConfigError, match="name must be a plain file name"):
        _cfg(name=name)


@pytest.mark.parametrize("label", ["a\x00b", "two\nlines", "../up", " padded"])
def test_a_label_is_a_plain_file_name(label):
    with pytest.raises(ConfigError, match="label must be a plain file name"):
        _cfg(runs=[{"label": label, "controller": "ctc"}])


# --- item 5 and 17: values that escaped validation ---------------------------------------------


@pytest.mark.parametrize(
    "over, match",
    [
        ({"trajectory": {"kind": "sinusoid", "frequency": float("nan")}}, "frequency"),
        ({"trajectory": {"kind": "sinusoid", "amplitude": [[0.1, 0.1]]}}, "flat list"),
        ({"trajectory": {"kind": "sinusoid", "home": "0.1"}}, "home"),
        ({"trajectory": {"kind": "quintic", "start": [0, 0], "goal": [1, 1], "duration": "2"}}, "duration"),
        ({"disturbance": {"kind": "noise", "components": 0}}, "components"),
        ({"disturbance": {"kind": "noise", "cutoff": float("inf")}}, "cutoff"),
        ({"disturbance": {"kind": "noise", "seed": 1.7}}, "seed"),
        ({"disturbance": {"kind": "noise", "seed": -1}}, "seed"),
        ({"disturbance": {"kind": "sinusoids", "frequency": [1.0], "amplitude": [[[1.0]]]}}, "up to 2 levels"),
        ({"disturbance": {"kind": "sinusoids", "frequency": [[1.0]]}}, "flat list"),
        ({"model": {"uncertainty": 0.1, "seed": -3}}, r"\[model\] seed"),
        ({"bounds": {"seed": -1}}, r"\[bounds\] seed"),
        ({"sensor": {"seed": -1}}, r"\[sensor\] seed"),
        ({"plant": {"robots": {"ghost": {"viscous": 1.0}}}}, "ghost"),
        ({"runs": [{"controller": "rptc_acc", "params": {"seed": -1}}]}, "rptc_acc: seed"),
        ({"runs": [{"controller": "pd_gravity", "params": {"seed": -2}}]}, "pd_gravity: seed"),
        ({"runs": [{"controller": "rptc_acc", "params": {"lam": True}}]}, "lam must be a number"),
        ({"runs": [{"controller": "ctc", "q0_offset": [0.1, 0.2, 0.3]}]}, "q0_offset needs 1 or 2"),
    ],
)
def test_bad_values_are_one_line_config_errors(over, match):
    with pytest.raises(ConfigError, match=match):
        _cfg(**over)


def test_set_true_is_no_number():
    from rptc_pin.scenario.overrides import with_params
    from rptc_pin.scenario.runner import default_config

    with pytest.raises(ConfigError, match="lam must be a number"):
        with_params(default_config("paper_2dof", duration=1.0), ["rptc_acc.lam=true"])


def test_negative_urdf_damping_with_viscous_urdf_is_refused(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(URDF.replace("</joint>", '<dynamics damping="-0.5" friction="0"/></joint>', 1))
    with pytest.raises(ConfigError, match="must be ≥ 0"):
        config_from_dict({"robot": str(urdf), "duration": 0.05, "t_ss": 0.0, "plant": {"viscous": "urdf"},
                          "runs": [{"controller": "ctc"}]})  # fmt: skip


# --- item 6: sizes outside the budget -------------------------------------------------------------


@pytest.mark.parametrize(
    "over, match",
    [
        ({"plant": {"delay_samples": 10**12}}, "delay_samples"),
        ({"plant": {"delay_samples": 1e12}}, "delay_samples"),
        ({"disturbance": {"kind": "noise", "components": 200_000_000}}, "components"),
        ({"runs": [{"controller": "rptc_acc", "params": {"samples": 10**12}}]}, "samples"),
        ({"bounds": {"samples": 10**11}}, "samples"),
    ],
)
def test_sizes_beyond_the_budget_are_refused(over, match):
    with pytest.raises(ConfigError, match=match):
        _cfg(**over)


def test_bounds_cli_refuses_absurd_samples_and_negative_seeds(capsys):
    from rptc_pin.cli import main

    assert main(["bounds", "paper_2dof", "--samples", "100000000000"]) == 2
    assert "samples must be an integer" in capsys.readouterr().err
    assert main(["bounds", "paper_2dof", "--seed", "-1"]) == 2
    assert "seed must be an integer ≥ 0" in capsys.readouterr().err


# --- item 16: bounds without refinement ------------------------------------------------------------


def test_bounds_refinement_can_be_skipped(paper_robot):
    from rptc_pin.design.bounds import compute_bounds

    plain = compute_bounds(paper_robot.model, lower=paper_robot.lower, upper=paper_robot.upper, samples=200,
                           refine=0)  # fmt: skip
    refined = compute_bounds(paper_robot.model, lower=paper_robot.lower, upper=paper_robot.upper, samples=200)
    assert refined.gamma1 <= plain.gamma1 and refined.gamma2 >= plain.gamma2  # refinement only widens
    assert _cfg(bounds={"refine": 0}).bounds.kwargs()["refine"] == 0
    assert "refine" not in _cfg().bounds.to_dict()  # not given: the config's digest is unchanged


# --- item 8 and 19: the sweep's record file ------------------------------------------------------


def test_a_full_file_system_is_one_line_and_keeps_the_records(tmp_path):
    code = f"""
import resource, sys
sys.path.insert(0, {str(ROOT)!r})
from rptc_pin.sweeps import store
from rptc_pin.errors import ResultError
path = {str(tmp_path / "s.jsonl")!r}
rec = {{"index": 0, "pad": "x" * 300}}
with open(path, "a") as fh:
    store.append_records(fh, [rec, dict(rec, index=1)])
    resource.setrlimit(resource.RLIMIT_FSIZE, (1024, 1024))
    try:
        store.append_records(fh, [dict(rec, index=k) for k in range(2, 10)])
    except ResultError as exc:
        print("ERR", exc)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "ERR cannot append to" in out.stdout and "kept" in out.stdout, out.stderr
    lines = (tmp_path / "s.jsonl").read_text().splitlines()
    assert [json.loads(x)["index"] for x in lines] == [0, 1]  # the earlier records, whole


def _record(i, fp="f"):
    return {"index": i, "fingerprint": fp, "q0": [0.0], "v0": [0.0], "settling_time": {}, "diverged": False}


def test_a_record_file_ending_in_nul_bytes_keeps_its_records(tmp_path):
    from rptc_pin.sweeps import store

    path = tmp_path / "s.jsonl"
    path.write_text("".join(json.dumps(_record(i)) + "\n" for i in range(3)) + '{"index": 3, "fi' + "\x00" * 4096)
    assert sorted(store.load_records(path, "f")) == [0, 1, 2]
    assert "\x00" not in path.read_text()
    path.write_text(json.dumps(_record(0)) + "\n" + "garbage\n" + json.dumps(_record(2)) + "\n")
    with pytest.raises(ResultError, match="the 1 record line.* before it are intact: delete line 2"):
        store.load_records(path, "f")


# --- item 12: a plug-in's own bug is one line -----------------------------------------------------

PLUGIN = """
import dataclasses
import numpy as np
from rptc_pin.controllers import Controller, Params

@dataclasses.dataclass(frozen=True, kw_only=True)
class P(Params):
    where: str = "torque"
    def validate(self, n):
        if self.where == "validate":
            raise KeyError("oops in validate")

class Bad(Controller):
    name = "bad"
    Params = P
    def __init__(self, context, params):
        super().__init__(context, params)
        if params.where == "init":
            raise ZeroDivisionError("oops in init")
    def compute_torque(self, t, q, v, ref):
        if self.params.where == "string":
            return "torque"
        if t >= 0.01:
            raise RuntimeError("oops at run time")
        return np.zeros(self.n)
"""


@pytest.mark.parametrize(
    "where, err, match",
    [
        ("validate", ConfigError, r"validate raised KeyError: 'oops in validate'"),
        ("init", ConfigError, r"__init__ raised ZeroDivisionError: oops in init"),
        ("torque", SimulationError, r"controller 'bad' raised RuntimeError at t = 0.01 s: oops at run time"),
        ("string", SimulationError, r"controller 'bad' returned str 'torque'"),
    ],
)
def test_a_plugin_that_raises_is_one_line_naming_it(tmp_path, where, err, match):
    from rptc_pin.scenario.runner import build_scenario, run_one

    (tmp_path / "bad.py").write_text(PLUGIN)
    with pytest.raises(err, match=match):
        cfg = _cfg(runs=[{"label": "b", "controller": f"{tmp_path / 'bad.py'}:Bad", "params": {"where": where}}])
        run_one(cfg, cfg.runs[0], build_scenario(cfg, cfg.robots[0]))


def test_debug_prints_the_traceback(tmp_path, capsys):
    from rptc_pin.cli import main

    (tmp_path / "bad.py").write_text(PLUGIN)
    (tmp_path / "c.toml").write_text(
        f'robot = "paper_2dof"\nduration = 0.05\nt_ss = 0.0\n[[runs]]\nlabel = "b"\n'
        f'controller = "{tmp_path / "bad.py"}:Bad"\nparams = {{ where = "init" }}\n'
    )
    args = ["run", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), "--no-plots"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("rptc-pin: error: ") and "ZeroDivisionError: oops in init" in err[-1]
    assert not any("Traceback" in line for line in err)
    assert main([*args, "--force", "--debug"]) == 2
    assert "Traceback" in capsys.readouterr().err


# --- item 14: report.md carries no raw HTML or table syntax from user text -----------------------


def test_report_escapes_user_text():
    from rptc_pin.analysis.report import render_report

    run = {"label": "r|x", "robot": "arm", "controller": "c<b>", "joint_names": ["j<img src=x onerror=alert(1)>",
           "a|b\nc"], "rms_error_ss": [1e-4, 2e-4], "settling_time": {"0.01": 0.1, "0.001": 0.2}}  # fmt: skip
    text = render_report({"config": {"name": "<script>x</script>", "description": "two\nlines | <b>"},
                          "runs": [run]})  # fmt: skip
    assert "<img" not in text and "<script>" not in text and "<b>" not in text
    row = next(line for line in text.splitlines() if line.startswith("| run |") and "j&lt;img" in line)
    assert row.replace("\\|", "").count("|") == 4  # run + 2 joints: the cells stay cells
