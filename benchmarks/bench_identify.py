"""What ``rptc-pin identify`` costs on 7 DOF: 20 s of Panda data at 500 Hz (issue 23's target: ≤ 30 s).

    python benchmarks/bench_identify.py [--duration 20] [--rate 500] [--models 20] [--reps 1] [--json]

The data: a Panda perturbed as in docs/scripts/identify_panda.py (±25 % bodies, COM shifts, a tool,
rotor inertia, friction), along a Fourier excitation with seeded coefficients (no search: the
excitation's design is ``rptc-pin excite``'s cost, not identify's), 2^16-count positions and 1 %
effort noise, written as a CSV. Timed (wall clock, ``time.perf_counter``) is the command as a
user runs it, in this process: ``rptc-pin identify LOG --robot panda --out DIR`` with figures,
split into its steps (read, filter, regressor + WLS + consistent fit + N consistent models,
uncertainty, write). Run with ``OPENBLAS_NUM_THREADS=1`` on a shared machine: OpenBLAS's threads
spin against the other processes' (docs/performance.md).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rptc_pin.ident.excitation import Excitation  # noqa: E402
from rptc_pin.ident.logs import write_csv  # noqa: E402
from rptc_pin.model.robot import load_robot  # noqa: E402


def _demo():
    spec = importlib.util.spec_from_file_location("identify_panda", ROOT / "docs" / "scripts" / "identify_panda.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def make_log(path: Path, duration: float, rate: float) -> Path:
    demo = _demo()
    robot = load_robot("panda")
    rng = np.random.default_rng(0)
    n, K, f0 = robot.n, 5, 2.0 / duration
    a, b = rng.standard_normal((n, K)), rng.standard_normal((n, K))
    w = np.arange(1, K + 1)
    a -= a.mean(axis=1, keepdims=True)
    b -= np.outer(b @ w, w) / (w @ w)
    t = np.linspace(0, 1 / f0, 2000)
    ex = Excitation(q0=0.5 * (robot.lower + robot.upper), a=a, b=b, base_frequency=f0)
    q, v, _ = ex.evaluate(t)
    half = 0.4 * (robot.upper - robot.lower)
    s = 1.0 / np.maximum(np.abs(q - ex.q0).max(axis=0) / half, np.abs(v).max(axis=0) / (0.8 * robot.velocity_limit))
    ex = Excitation(q0=ex.q0.copy(), a=a * s[:, None], b=b * s[:, None], base_frequency=f0)
    t, qm, tau = demo.measured(demo.true_arm(robot), ex, duration, rate, rng)
    return write_csv(path, t, {"position": (robot.joint_names, qm), "effort": (robot.joint_names, tau)})


def run(log: Path, out: Path, models: int) -> dict:
    from rptc_pin.ident import fit as fit_mod
    from rptc_pin.ident.design import set_bounds
    from rptc_pin.ident.filtering import states_of
    from rptc_pin.ident.identify import Identified, write_identified
    from rptc_pin.ident.logs import read_log
    from rptc_pin.ident.regressor import parameter_space

    times = {}
    t0 = time.perf_counter()
    robot = load_robot("panda")
    times["load"] = time.perf_counter() - t0
    t = time.perf_counter()
    raw = read_log(log, robot.joint_names)
    times["read"] = time.perf_counter() - t
    t = time.perf_counter()
    states = states_of(raw)
    times["filter"] = time.perf_counter() - t
    t = time.perf_counter()
    space = parameter_space(robot.model, robot.lower, robot.upper)
    result = fit_mod.fit(space, states, models=models)
    times["fit"] = time.perf_counter() - t
    t = time.perf_counter()
    bounds = set_bounds(result, robot.lower, robot.upper)
    times["uncertainty"] = time.perf_counter() - t
    t = time.perf_counter()
    ident = Identified(robot=robot, fit=result, states=states, bounds=bounds, sources=(str(log),))
    write_identified(ident, out, force=True)
    times["write"] = time.perf_counter() - t
    times["total"] = time.perf_counter() - t0
    return {"samples": result.samples, "relative_rms": ident.errors(states)["relative_rms"], "s": times}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--models", type=int, default=20)
    ap.add_argument("--reps", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        log = make_log(Path(tmp) / "log.csv", args.duration, args.rate)
        runs = [run(log, Path(tmp) / f"out{k}", args.models) for k in range(args.reps)]
    out = {
        "robot": "panda",
        "dof": 7,
        "duration_s": args.duration,
        "rate_hz": args.rate,
        "models": args.models,
        "load_avg": os.getloadavg(),
        "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "runs": runs,
    }
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for r in runs:
            steps = ", ".join(f"{k} {v:.2f}" for k, v in r["s"].items())
            print(f"identify panda, {r['samples']} samples: {steps} s (fit rel. RMS {100 * r['relative_rms']:.2f} %)")
        print(f"load average {out['load_avg'][0]:.2f}; target total <= 30 s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
