"""The predefined time belongs to the controller: every consumer judges a run against the Tc
the run was simulated with (``log.meta["Tc"]``), including a per-robot override.

Two robots (the bundled ``paper_2dof`` and its URDF copied as ``arm2.urdf``, without the
bundled arm's armature) run the same RPTC, Tc = 3.0 s by default and Tc = 1.8 s on paper_2dof
(``robot_params``). With Tc = 1.8
the paper case, run for 2.5 s, settles to 1e-3 rad at about 2.38 s: after its own Tc, before
the default's, so judging it against the wrong Tc gives the opposite answer.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from rptc_pin import sweep
from rptc_pin.analysis.metrics import first_time_below, settled_by
from rptc_pin.analysis.report import render_report
from rptc_pin.scenario.config import config_from_dict
from rptc_pin.scenario.runner import run_config

ROOT = Path(__file__).resolve().parents[1]
TC_DEFAULT, TC_OWN = 3.0, 1.8  # [s]


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    d = tmp_path_factory.mktemp("arms")
    shutil.copy(ROOT / "urdf" / "paper_2dof.urdf", d / "arm2.urdf")
    return config_from_dict(
        {
            "robots": ["paper_2dof", "arm2.urdf"],
            "duration": 2.5,
            "t_ss": 2.0,
            "model": {"nominal_scale": 0.8},
            "trajectory": {"kind": "paper_exp"},
            "saturation": False,
            "runs": [
                {
                    "label": "rptc",
                    "controller": "rptc",
                    "q0": [-2.0, 2.5],
                    "params": {"gamma1": 0.09, "gamma2": 0.2, "Tc": TC_DEFAULT},
                    "robot_params": {"paper_2dof": {"Tc": TC_OWN}},
                },
                {"label": "ctc", "controller": "ctc", "q0": [-2.0, 2.5]},
            ],
        },
        base=d,
    )


@pytest.fixture(scope="module")
def result(cfg, tmp_path_factory):
    return run_config(cfg, tmp_path_factory.mktemp("run"), plots=False, echo=lambda s: None)


def test_run_metrics_use_each_robots_own_tc(result):
    runs = {r["label"]: r for r in result["runs"]}
    assert runs["arm2-rptc"]["Tc"] == TC_DEFAULT
    own = runs["paper_2dof-rptc"]
    assert own["Tc"] == TC_OWN
    ts = own["settling_time"]["0.001"]
    assert TC_OWN < ts <= TC_DEFAULT  # the case where the wrong Tc flips the verdict
    assert own["settled_by_Tc"] == {"0.01": True, "0.001": False}
    for r in runs.values():
        for k, t in r["settling_time"].items():
            assert r["settled_by_Tc"][k] == (None if r["Tc"] is None else t is not None and t <= r["Tc"])
    assert runs["paper_2dof-ctc"]["Tc"] is None


def test_report_judges_each_row_against_its_own_tc(result):
    text = render_report(result)
    row = next(line for line in text.splitlines() if line.startswith("| rptc |") and "| 1.8 |" in line)
    cells = [c.strip() for c in row.split("|")]
    assert cells[4].endswith("> Tc") and cells[3].endswith("≤ Tc")  # ts(1e-3) > 1.8, ts(1e-2) ≤ 1.8
    assert any(line.startswith("| rptc |") and "| 3 |" in line for line in text.splitlines())  # arm2's Tc


def test_sweep_judges_against_the_overridden_tc(cfg, tmp_path):
    res = sweep(
        cfg,
        samples=3,
        out_dir=tmp_path / "s",
        run_label="rptc",
        robot="paper_2dof",
        duration=2.5,
        workers=1,
        plots=False,
        progress=False,
        echo=lambda s: None,
    )
    assert res["Tc"] == TC_OWN
    for k in ("0.01", "0.001"):
        ts = [r["settling_time"][k] for r in res["samples"]]
        assert res["fraction_settled_by_Tc"][k] == sum(t is not None and t <= TC_OWN for t in ts) / 3
        assert [r["settled_by_Tc"][k] for r in res["samples"]] == [t is not None and t <= TC_OWN for t in ts]


def test_the_settling_rule_and_the_settled_by_rule():
    t = np.arange(11) * 0.1  # 0.0 … 1.0 s, the product k·0.1 carries rounding (0.30000000000000004)
    x = np.array([5, 4, 3, 0.5, 0.2, 0.1, 2.0, 0.1, 0.0, 0.0, 0.0])
    assert first_time_below(t, x, 1.0) == 0.7  # after the last excursion, rounded to 1 ns
    assert first_time_below(t, x, 3.0) == 0.3
    assert first_time_below(t, x, 10.0) == 0.0
    assert first_time_below(t, np.append(x[:-1], np.nan), 1.0) is None  # NaN at the end: never
    assert first_time_below(t[:0], x[:0], 1.0) is None
    assert settled_by(0.3, 0.3) is True and settled_by(0.30000001, 0.3) is False
    assert settled_by(None, 1.8) is False and settled_by(0.1, None) is None
