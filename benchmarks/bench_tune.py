"""What ``rptc-pin tune`` adds to the sweeps it runs: the optimiser's and the database's share.

    python benchmarks/bench_tune.py [--json] [--robot paper_2dof] [--run rptc_acc] [--trials 30]
                                    [--samples 16] [--duration 2] [--workers 1] [--sampler tpe] [--q-box B]

One study (the default config of ``--robot``, run ``--run``, SQLite in a temporary folder) is
timed in two parts: the wall time of the optimisation loop (ask → evaluate → tell, for every
trial) and, inside it, the wall time of the trials' evaluations through the sweep engine
(:meth:`rptc_pin.tune.evaluate.Evaluator.evaluate`, summed). The overhead is their difference
over the evaluations' time: what sampling, pruning checks, constraints and the SQLite writes
cost on top of the sweeps (the issue's target: ≤ 10 %). The one-off start (scenario, pool) and
the held-out evaluation are outside both. A measurement, not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rptc_pin.scenario.runner import default_config  # noqa: E402
from rptc_pin.tune import evaluate as tune_evaluate  # noqa: E402
from rptc_pin.tune import study as tune_study  # noqa: E402


def bench(
    robot: str,
    run: str,
    trials: int,
    samples: int,
    duration: float,
    workers: int,
    sampler: str,
    q_box: float | None = None,
) -> dict:
    cfg = default_config(robot, duration=duration)
    eval_s = [0.0]
    loop_s = [0.0]
    evaluate, optimize = tune_evaluate.Evaluator.evaluate, tune_study._optimize
    in_loop = [False]

    def timed_evaluate(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return evaluate(self, *args, **kwargs)
        finally:
            if in_loop[0]:
                eval_s[0] += time.perf_counter() - t0

    def timed_optimize(*args, **kwargs):
        in_loop[0] = True
        t0 = time.perf_counter()
        try:
            return optimize(*args, **kwargs)
        finally:
            loop_s[0] += time.perf_counter() - t0
            in_loop[0] = False

    tune_evaluate.Evaluator.evaluate, tune_study._optimize = timed_evaluate, timed_optimize
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            result = tune_study.tune(cfg, trials=trials, samples=samples, out_dir=tmp, run_label=run,
                                     workers=workers, sampler=sampler, q_box=q_box, plots=False, progress=False,
                                     echo=lambda s: None)  # fmt: skip
            total = time.perf_counter() - t0
    finally:
        tune_evaluate.Evaluator.evaluate, tune_study._optimize = evaluate, optimize
    over = loop_s[0] - eval_s[0]
    return {
        "robot": robot, "run": run, "trials": trials, "samples": samples, "duration": duration, "q_box": q_box,
        "workers": workers,
        "sampler": result["sampler"], "trial_counts": result["trials"], "loop_s": loop_s[0], "evaluate_s": eval_s[0],
        "overhead_s": over, "overhead_fraction": over / eval_s[0] if eval_s[0] > 0 else None,
        "overhead_ms_per_trial": 1e3 * over / trials, "total_s": total, "load_average": os.getloadavg()[0],
    }  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robot", default="paper_2dof")
    p.add_argument("--run", default="rptc_acc")
    p.add_argument("--trials", type=int, default=30)
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--duration", type=float, default=2.0)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--sampler", default="tpe")
    p.add_argument("--q-box", type=float, default=None, help="q0 within q_d(0) ± B rad (default the whole limits)")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    r = bench(a.robot, a.run, a.trials, a.samples, a.duration, a.workers, a.sampler, a.q_box)
    if a.json:
        print(json.dumps(r, indent=2))
        return
    print(f"{r['robot']}/{r['run']}: {r['trials']} trials × {r['samples']} samples of {r['duration']:g} s, "
          f"{r['sampler']}, workers {r['workers']} (load {r['load_average']:.2f})")  # fmt: skip
    print(f"trials: {r['trial_counts']}")
    print(f"loop {r['loop_s']:.2f} s, of which evaluations {r['evaluate_s']:.2f} s: optimiser + storage "
          f"{r['overhead_s']:.2f} s = {100 * r['overhead_fraction']:.1f} % of the sweeps "
          f"({r['overhead_ms_per_trial']:.1f} ms per trial)")  # fmt: skip


if __name__ == "__main__":
    main()
