"""What the plant effects and sensors cost: the same law with every effect on against none.

    python benchmarks/bench_effects.py [--json] [--duration S] [--reps R] [--batch B ...]
                                       [--robots …] [--laws …] [--per-effect]

Per robot (paper_2dof, Panda) and law (rptc_acc, pd_gravity; ``--laws`` adds e.g. rptc, ctc):
µs of CPU per control step of ``rptc_pin.runner.run_one`` with no effect, and with every effect
on (Coulomb + viscous friction, actuator lag, torque rate limit, a 1-sample delay, a 2^16-count
encoder with position noise and a filtered-difference velocity); then the same per
trajectory-step for batches of B samples (``run_batch``, one thread: a sweep's worker; the
default 16, and 64 as a sweep's chunk). ``--per-effect`` adds each effect alone (friction,
actuator, delay, sensor), so that its own cost (on − off, µs per sample) can be read.

Off and the variants alternate in each repetition; the numbers are medians of CPU time per step
(this process's CPU seconds, not wall time: robust to other load on a shared machine), set-up
costs cancelled by subtracting a run a tenth as long; ``*_min`` are the smallest of the
repetitions (the least disturbed on a loaded machine). Nothing here asserts a time.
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

PLANT = {"coulomb": 0.02, "viscous": 0.01, "actuator_lag": 0.002, "torque_rate_limit": 2e4, "delay_samples": 1}
SENSOR = {"encoder_counts": 2**16, "position_noise": 1e-5, "velocity": {"filter": 100.0}}
#: variant → ([plant] keys, whether the [sensor] table is on); friction is a share of the effort limit
VARIANTS = {
    "on": (tuple(PLANT), True),
    "friction": (("coulomb", "viscous"), False),
    "actuator": (("actuator_lag", "torque_rate_limit"), False),
    "delay": (("delay_samples",), False),
    "sensor": ((), True),
}


def config(robot: str, controller: str, duration: float, variant: str):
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
    if variant != "off":
        keys, sensor = VARIANTS[variant]
        scale = 87.0 if robot == "panda" else 100.0  # friction as a share of a typical effort limit
        plant = {k: PLANT[k] * (scale if k in ("coulomb", "viscous") else 1) for k in keys}
        if plant:
            data["plant"] = plant
        if sensor:
            data["sensor"] = SENSOR
    return config_from_dict(data)


def _cpu(fn, *args, **kwargs) -> float:
    """CPU seconds of this process spent in ``fn(*args, **kwargs)`` (robust to other processes
    on a shared machine, unlike wall time: one run's threads are this process's only)."""
    t0 = time.process_time()
    fn(*args, **kwargs)
    return time.process_time() - t0


def measure(robot: str, controller: str, duration: float, reps: int, batches: list[int], variants: list[str]) -> dict:
    """µs of CPU per step of each variant, alternated: the CPU time of a run of ``duration``
    minus that of a run of a tenth of it, over the steps between (set-up costs cancel)."""
    cfgs = {k: config(robot, controller, duration, k) for k in ["off", *variants]}
    scs = {k: build_scenario(c, c.robots[0]) for k, c in cfgs.items()}
    short = duration / 10
    steps = round((duration - short) / cfgs["off"].dt)
    times: dict[str, dict[str, list[float]]] = {"single": {k: [] for k in cfgs}}
    times.update({f"batch{B}": {k: [] for k in cfgs} for B in batches})
    for rep in range(reps + 1):  # the first repetition compiles/loads the kernels
        for k, cfg in cfgs.items():
            sc, run = scs[k], cfg.runs[0]
            long_ = _cpu(run_one, cfg, run, sc, duration=duration)
            short_ = _cpu(run_one, cfg, run, sc, duration=short)
            if rep:
                times["single"][k].append(1e6 * (long_ - short_) / steps)
            for B in batches:
                rng = np.random.default_rng(0)  # the same initial states for every variant
                q0 = initial_state(run, sc)[0] + 0.05 * rng.standard_normal((B, sc.robot.n))
                blong = _cpu(run_batch, cfg, run, sc, q0s=q0, num_threads=1, duration=duration)
                bshort = _cpu(run_batch, cfg, run, sc, q0s=q0, num_threads=1, duration=short)
                if rep:
                    times[f"batch{B}"][k].append(1e6 * (blong - bshort) / (B * steps))
    out = {}
    for name, d in times.items():
        off, off_min = statistics.median(d["off"]), min(d["off"])
        out[name] = {"off": off, "off_min": off_min, "off_all": d["off"]}
        for k in variants:
            on, on_min = statistics.median(d[k]), min(d[k])
            out[name][k] = {"us": on, "ratio": on / off, "cost_us": on - off, "us_min": on_min,
                            "cost_min_us": on_min - off_min, "all": d[k]}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--batch", type=int, nargs="*", default=[16, 64], help="batch sizes (none: single runs only)")
    ap.add_argument("--robots", nargs="+", default=["paper_2dof", "panda"])
    ap.add_argument("--laws", nargs="+", default=["rptc_acc", "pd_gravity"])
    ap.add_argument("--per-effect", action="store_true", help="also each effect alone")
    args = ap.parse_args()
    variants = list(VARIANTS) if args.per_effect else ["on"]
    res = {"load_average_start": os.getloadavg(), "cases": {}}
    for robot in args.robots:
        for controller in args.laws:
            r = measure(robot, controller, args.duration, args.reps, args.batch, variants)
            res["cases"][f"{robot}/{controller}"] = r
            for name, d in r.items():
                line = f"{robot:11s} {controller:10s} {name:8s} off {d['off']:6.2f} (min {d['off_min']:6.2f}) µs"
                for k in variants:
                    v = d[k]
                    line += f" | {k} {v['ratio']:.2f}x {v['cost_us']:+5.2f} (min {v['cost_min_us']:+5.2f})"
                print(line, file=sys.stderr)
    res["load_average_end"] = os.getloadavg()
    print(f"load average {res['load_average_start']} → {res['load_average_end']}", file=sys.stderr)
    if args.json:
        print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
