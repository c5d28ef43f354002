"""The error after Tc of every sample of a sweep (docs/predefined-time.md §7): reruns each
record's (q0, v0) of DIR/sweep_samples.jsonl with the config's run LABEL (default the first, as
the sweep's --run; the sweep's own run, bit for bit) and prints max over Tc <= t <= T of
max_i |e_i| as median / p95 / p99.5 / max, the joint that sets it and when; writes DIR/post_tc.json.
A --random-plants record's plant is redrawn from its recorded seed, as the sweep's worker does.

    python docs/img/predefined_time_post_tc.py configs/predefined_time_ur5_realistic.toml results/pt_ur5_tc1.0_realistic
    python docs/img/predefined_time_post_tc.py CONFIG DIR pttc-fric80   # the sweep's --run pttc-fric80
"""

import json
import sys
from pathlib import Path

import numpy as np

from rptc_pin.plant.draw import draw_plant
from rptc_pin.scenario.config import load_config
from rptc_pin.scenario.runner import build_scenario, run_one

config, out = sys.argv[1], Path(sys.argv[2])
records = [json.loads(line) for line in (out / "sweep_samples.jsonl").read_text().splitlines()]
cfg = load_config(config).with_duration(2.0)  # the sweep's --duration 2
sc = build_scenario(cfg, cfg.robots[0])
labels = [r.label for r in cfg.runs]
if len(sys.argv) > 3 and sys.argv[3] not in labels:
    sys.exit(f"error: no run {sys.argv[3]!r} in {config} (runs: {', '.join(labels)})")
run = cfg.runs[0] if len(sys.argv) <= 3 else cfg.runs[labels.index(sys.argv[3])]
tc = float(run.params["Tc"])  # [s]
post, t_peak = [], []
for r in records:
    draw = None if "plant_draw" not in r else draw_plant(sc.robot, cfg.model, cfg.plant, tuple(r["plant_draw"]["seed"]))
    log = run_one(
        cfg,
        run,
        sc,
        label=run.label,
        q0=np.array(r["q0"]),
        v0=np.array(r["v0"]),
        duration=cfg.duration,
        draw=draw,
    )
    k = int(np.searchsorted(log.t, tc - 1e-9))
    err = np.abs(log.e[k:])  # (T - k, n) [rad]
    post.append(err.max(axis=0).tolist())  # (n,) [rad]
    t_peak.append(float(log.t[k + int(np.argmax(err.max(axis=1)))]))
P = np.array(post)  # (N, n) [rad]
m = P.max(axis=1)  # (N,) [rad]
res = {
    "N": len(m), "median": float(np.median(m)), "p95": float(np.percentile(m, 95)),
    "p99.5": float(np.percentile(m, 99.5)), "max": float(m.max()),
    "worst_joint_counts": np.bincount(P.argmax(axis=1), minlength=P.shape[1]).tolist(),
    "t_of_peak_range": [min(t_peak), max(t_peak)], "per_joint_p99.5": np.percentile(P, 99.5, axis=0).tolist(),
}  # fmt: skip
print(json.dumps(res))
(out / "post_tc.json").write_text(json.dumps({"post_tc_max_abs_error": post, **res}))
