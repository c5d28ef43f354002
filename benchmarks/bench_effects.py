"""What the plant effects and sensors cost: the same law with every effect on against none.

    python benchmarks/bench_effects.py [--json] [--duration S] [--reps R] [--batch B]

Per robot (paper_2dof, Panda) and law (rptc_acc, pd_gravity): µs per control step of
``rptc_pin.runner.run_one`` (the run's own ``sim_wall_s / steps``) with no effect, and with every
effect on (Coulomb + viscous friction, actuator lag, torque rate limit, a 1-sample delay, a
2^16-count encoder with position noise and a filtered-difference velocity); then the same for a
batch of B samples (``run_batch``, one thread, what a sweep's worker runs). Off and on alternate
in each repetition; the numbers are medians of CPU time per step (this process's CPU seconds,
not wall time: robust to other load on a shared machine), set-up costs cancelled by subtracting
a run a tenth as long. Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rptc_pin.config import config_from_dict  # noqa: E402
from rptc_pin.runner import build_scenario, initial_state, run_batch, run_one  # noqa: E402

EFFECTS = {
    "plant": {"coulomb": 0.02, "viscous": 0.01, "actuator_lag": 0.002, "torque_rate_limit": 2e4, "delay_samples": 1},
    "sensor": {"encoder_counts": 2**16, "position_noise": 1e-5, "velocity": {"filter": 100.0}},
}


def config(robot: str, controller: str, duration: float, effects: bool):
    data = {
        "name": "bench_effects",
        "robot": robot,
        "duration": duration,
        "t_ss": 0.3 * duration,
        "model": {"uncertainty": 0.2, "seed": 0},
        "bounds": {"samples": 2000},
        "trajectory": {"kind": "sinusoid"},
        "saturation": "auto",
        "runs": [{"label": controller, "controller": controller, "q0_offset": 0.1}],
    }
    if effects:
        scale = 87.0 if robot == "panda" else 100.0  # friction as a share of a typical effort limit
        data["plant"] = {**EFFECTS["plant"], "coulomb": EFFECTS["plant"]["coulomb"] * scale,
                         "viscous": EFFECTS["plant"]["viscous"] * scale}
        data["sensor"] = EFFECTS["sensor"]
    return config_from_dict(data)


def _cpu(fn, *args, **kwargs) -> float:
    """CPU seconds of this process spent in ``fn(*args, **kwargs)`` (robust to other processes
    on a shared machine, unlike wall time: one run's threads are this process's only)."""
    t0 = time.process_time()
    fn(*args, **kwargs)
    return time.process_time() - t0


def measure(robot: str, controller: str, duration: float, reps: int, batch: int) -> dict:
    """µs of CPU per step, effects off and on, alternated: the CPU time of a run of ``duration``
    minus that of a run of a tenth of it, over the steps between (set-up costs cancel)."""
    cfgs = {k: config(robot, controller, duration, k == "on") for k in ("off", "on")}
    scs = {k: build_scenario(c, c.robots[0]) for k, c in cfgs.items()}
    short = duration / 10
    steps = round((duration - short) / cfgs["off"].dt)
    single: dict[str, list[float]] = {"off": [], "on": []}
    batched: dict[str, list[float]] = {"off": [], "on": []}
    rng = np.random.default_rng(0)
    for rep in range(reps + 1):  # the first repetition compiles/loads the kernels
        for k in ("off", "on"):
            cfg, sc = cfgs[k], scs[k]
            run = cfg.runs[0]
            long_ = _cpu(run_one, cfg, run, sc, duration=duration)
            short_ = _cpu(run_one, cfg, run, sc, duration=short)
            q0 = initial_state(run, sc)[0] + 0.05 * rng.standard_normal((batch, sc.robot.n))
            blong = _cpu(run_batch, cfg, run, sc, q0s=q0, num_threads=1, duration=duration)
            bshort = _cpu(run_batch, cfg, run, sc, q0s=q0, num_threads=1, duration=short)
            if rep:
                single[k].append(1e6 * (long_ - short_) / steps)
                batched[k].append(1e6 * (blong - bshort) / (batch * steps))
    out = {}
    for name, d in (("single_us_per_step", single), ("batch_us_per_traj_step", batched)):
        off, on = statistics.median(d["off"]), statistics.median(d["on"])
        out[name] = {"off": off, "on": on, "ratio": on / off, "off_all": d["off"], "on_all": d["on"]}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--batch", type=int, default=16)
    args = ap.parse_args()
    res = {"load_average": os.getloadavg(), "cases": {}}
    for robot in ("paper_2dof", "panda"):
        for controller in ("rptc_acc", "pd_gravity"):
            r = measure(robot, controller, args.duration, args.reps, args.batch)
            res["cases"][f"{robot}/{controller}"] = r
            s, b = r["single_us_per_step"], r["batch_us_per_traj_step"]
            print(f"{robot:11s} {controller:10s} single {s['off']:7.2f} → {s['on']:7.2f} µs/step ({s['ratio']:.2f}x)"
                  f"   batch({args.batch}) {b['off']:7.2f} → {b['on']:7.2f} µs/traj-step ({b['ratio']:.2f}x)",
                  file=sys.stderr)
    print(f"load average {res['load_average']}", file=sys.stderr)
    if args.json:
        print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
