"""What ``rptc-pin run`` and its neighbours tell the user: --run LABEL, the files written, the
fallback to NAME-2, --force over an older result, export-html's --force, ``feasible``, the
plug-in helpers and ``dt`` in the controller context, strict JSON."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rptc_pin.cli import main
from rptc_pin.errors import ConfigError, ResultError

RUN = ["run", "paper_2dof", "--duration", "0.3", "--no-plots"]


def _cli(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_run_one_label_names_every_file_written(tmp_path, capsys):
    rc, out, err = _cli(capsys, [*RUN, "--run", "ctc", "--out", str(tmp_path / "r")])
    assert rc == 0, err
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert [r["label"] for r in metrics["runs"]] == ["ctc"]
    last = out.strip().splitlines()[-1]
    assert last == f"results in {tmp_path / 'r'}/: ctc.npz, metrics.json, report.md"
    rc, out, err = _cli(capsys, [*RUN, "--run", "ctc", "--run", "pd_gravity", "--out", str(tmp_path / "two")])
    assert rc == 0 and [r["label"] for r in json.loads((tmp_path / "two" / "metrics.json").read_text())["runs"]] == [
        "ctc", "pd_gravity"]  # fmt: skip
    rc, _, err = _cli(capsys, [*RUN, "--run", "nope", "--out", str(tmp_path / "x")])
    assert rc == 2 and "no run labelled 'nope'" in err and "or all" in err


def test_a_second_default_run_says_it_goes_to_name_2(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _cli(capsys, [*RUN, "--run", "ctc"])[0] == 0
    rc, out, err = _cli(capsys, [*RUN, "--run", "ctc"])
    assert rc == 0 and "writing to results/paper_2dof-2 instead" in err
    assert "results in results/paper_2dof-2/" in out


def test_two_default_runs_at_once_do_not_collide(tmp_path, monkeypatch):
    """While another process holds results/NAME (empty so far), the next run takes NAME-2."""
    import subprocess
    import sys

    from rptc_pin.scenario.run_files import claim_out_dir

    monkeypatch.chdir(tmp_path)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys; from rptc_pin.scenario.outdir import locked\n"
         "with locked('results/arm'):\n    print('ready', flush=True); sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "ready"
        with claim_out_dir("arm", None) as path:
            assert path.name == "arm-2"
        with pytest.raises(ResultError, match="in use"):  # an explicit --out in use is still an error
            with claim_out_dir("arm", tmp_path / "results" / "arm"):
                pass
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)


def test_force_removes_the_older_results_files(tmp_path, capsys):
    out = tmp_path / "r"
    assert _cli(capsys, [*RUN, "--out", str(out)])[0] == 0
    (out / "old_figure.png").write_bytes(b"")
    (out / "notes.txt").write_text("mine")
    rc, stdout, err = _cli(capsys, [*RUN, "--run", "ctc", "--out", str(out), "--force"])
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "ctc.npz", "metrics.json", "notes.txt", "report.md"]  # fmt: skip


def test_export_html_does_not_replace_a_file_without_force(tmp_path, capsys):
    from rptc_pin.playback import export_html

    target = tmp_path / "mine.html"
    target.write_text("precious")
    with pytest.raises(ResultError, match="--force"):
        export_html(tmp_path / "no-result", out=target)  # refused before reading anything
    assert target.read_text() == "precious"
    fifo = tmp_path / "fifo"
    import os

    os.mkfifo(fifo)
    with pytest.raises(ResultError, match="not a regular file"):
        export_html(tmp_path / "no-result", out=fifo, force=True)


def test_feasible_prints_the_box_per_tc(capsys):
    rc, out, err = _cli(capsys, ["feasible", "paper_2dof", "--tc", "1", "--tc", "2", "--samples", "40", "--json"])
    assert rc == 0, err
    boxes = json.loads(out)["boxes"]
    assert [b["Tc"] for b in boxes] == [1.0, 2.0] and 0 < boxes[0]["q_box"] < boxes[1]["q_box"]
    assert all(b["feasible"] for b in boxes)
    rc, _, err = _cli(capsys, ["feasible", "paper_2dof", "--tc", "-1"])
    assert rc == 2 and "--tc" in err


PLUGIN = """
import dataclasses
import numpy as np
from rptc_pin.controllers import Controller, Params, joint_vector, number, require, ConfigError

@dataclasses.dataclass(frozen=True, kw_only=True)
class ZeroParams(Params):
    k: float = 1.0
    def validate(self, n):
        require(number("zero", "k", self.k) > 0, "zero: k must be > 0")

class Zero(Controller):
    name = "zero"
    Params = ZeroParams
    seen_dt = []
    def __init__(self, context, params):
        super().__init__(context, params)
        Zero.seen_dt.append(context.dt)
    def compute_torque(self, t, q, v, ref):
        return np.zeros(self.n)
"""


def test_plugin_helpers_and_dt_come_from_rptc_pin_controllers(tmp_path):
    import rptc_pin.controllers as c
    from rptc_pin.scenario.config import config_from_dict
    from rptc_pin.scenario.runner import build_scenario, run_one

    assert c.ConfigError is ConfigError and {"joint_vector", "number", "require", "ConfigError"} <= set(c.__all__)
    (tmp_path / "zero.py").write_text(PLUGIN)
    spec = f"{tmp_path / 'zero.py'}:Zero"
    cfg = config_from_dict({"robot": "paper_2dof", "duration": 0.01, "dt": 0.002, "t_ss": 0.0,
                            "runs": [{"label": "z", "controller": spec}]})  # fmt: skip
    run_one(cfg, cfg.runs[0], build_scenario(cfg, cfg.robots[0]))
    assert c.controller_class(cfg.runs[0].controller).seen_dt[-1] == 0.002


def test_json_outputs_are_strict(tmp_path):
    from rptc_pin.scenario.outdir import write_json
    from rptc_pin.util.jsonutil import dumps

    obj = {"a": float("nan"), "b": [1.0, float("inf")], "c": np.array([np.nan, 2.0]), "d": np.float64("-inf")}
    text = dumps(obj)
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": [None, 2.0], "d": None}
    write_json(tmp_path / "m.json", obj)
    json.loads((tmp_path / "m.json").read_text(), parse_constant=lambda s: pytest.fail(f"non-strict {s}"))
    assert not math.isnan(json.loads(text)["b"][0])
