"""sweep --random-plants: every sample's own plant, recorded, reproducible from its seed, resumable."""

from __future__ import annotations

import json

import numpy as np

from rptc_pin.model.robot import load_robot
from rptc_pin.plant.draw import draw_plant
from rptc_pin.scenario.config import config_from_dict
from rptc_pin.scenario.runner import build_scenario, run_one
from rptc_pin.sweeps.store import SAMPLES_FILE
from rptc_pin.sweeps.sweep import sweep

CFG = {
    "robot": "paper_2dof",
    "duration": 0.3,
    "t_ss": 0.1,
    "model": {"uncertainty": 0.2, "seed": 0},
    "bounds": {"samples": 500, "uncertainty": 0.2},
    "trajectory": {"kind": "paper_exp"},
    "saturation": False,
    "plant": {"coulomb": [1.0, 0.5], "viscous": 0.2, "random_friction": 0.5, "delay_samples": 1},
    "sensor": {"encoder_counts": 65536, "position_noise": 1e-5, "velocity": {"filter": 100.0}},
    "runs": [{"label": "pd", "controller": "pd_gravity", "params": {"kp": 80.0, "kd": 12.0}}],
}


def _records(out):
    with open(out / SAMPLES_FILE, encoding="utf-8") as fh:
        return {r["index"]: r for r in map(json.loads, fh)}


def test_random_plant_sweep_records_reproducible_draws_and_resumes(tmp_path):
    cfg = config_from_dict(CFG)
    out = tmp_path / "sw"
    sweep(cfg, samples=3, out_dir=out, workers=1, seed=4, progress=False, plots=False, random_plants=True)
    recs = _records(out)
    assert sorted(recs) == [0, 1, 2]
    robot = load_robot("paper_2dof")
    draws = [recs[i]["plant_draw"] for i in range(3)]
    assert len({json.dumps(d) for d in draws}) == 3  # three different plants
    sc = build_scenario(cfg, cfg.robots[0])
    for i in (0, 2):
        d = draw_plant(robot, cfg.model, cfg.plant, (4, i))
        assert d.describe() == draws[i]
        log = run_one(cfg, cfg.runs[0], sc, q0=np.array(recs[i]["q0"]), v0=np.array(recs[i]["v0"]), draw=d)
        from rptc_pin.analysis.metrics import compute_metrics

        assert compute_metrics(log, cfg.t_ss)["rms_error_ss"] == recs[i]["rms_error_ss"]
    # resume: only the new sample runs, the old records stay as they were
    sweep(cfg, samples=4, out_dir=out, workers=1, seed=4, progress=False, plots=False, random_plants=True)
    again = _records(out)
    assert sorted(again) == [0, 1, 2, 3]
    assert all(again[i] == recs[i] for i in range(3))
    import pytest

    from rptc_pin.errors import ResultError

    with pytest.raises(ResultError, match="random_plants|fingerprint"):
        sweep(cfg, samples=4, out_dir=out, workers=1, seed=4, progress=False, plots=False)
