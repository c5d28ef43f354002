"""Sweeps of the laws on ``KernelLaw`` against the batched ceiling, on Panda.

    python benchmarks/bench_kernel_laws.py [--samples 128] [--duration 1] [--reps 2]

Per run label: the sweep's own ``traj_steps_per_s`` (``rptc_pin.sweep``, default process pool
and chunks) of Panda's default scenario (``rptc_pin.scenario.runner.default_config``) with these
runs: ``ctc`` (its default gains), ``pttc`` (Tc = 1 s, automatic bounds), ``smc_compiled`` (the
compiled plug-in, examples/my_compiled_controller.py) and ``smc_plain`` (the plain plug-in,
examples/my_controller.py, same gains), the labels alternated over ``reps`` rounds; after each
round, the ceiling of ``bench_step.py`` (the Pinocchio calls of a batched RPTC step, alone, on
every core). Reported: the median rate, its fraction of the median ceiling, and each law's
µs per traj-step over ctc's. The machine may be shared: the load average is printed.
Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_step import _bare_batched  # noqa: E402

from rptc_pin import sweep  # noqa: E402
from rptc_pin.scenario.config import config_from_dict  # noqa: E402
from rptc_pin.scenario.runner import DEFAULT_RUNS, default_config  # noqa: E402
from rptc_pin.sweeps.plan import DEFAULT_BATCH  # noqa: E402

SMC = {"lam": 10.0, "k": 15.0, "phi": 0.1}
RUNS = (
    next(dict(r) for r in DEFAULT_RUNS if r["label"] == "ctc"),
    {"label": "pttc", "controller": "pttc", "q0_offset": 0.1, "params": {"Tc": 1.0}},
    {
        "label": "smc_compiled",
        "controller": f"{ROOT / 'examples' / 'my_compiled_controller.py'}:CompiledSMC",
        "q0_offset": 0.1,
        "params": SMC,
    },  # fmt: skip
    {
        "label": "smc_plain",
        "controller": f"{ROOT / 'examples' / 'my_controller.py'}:BoundaryLayerSMC",
        "q0_offset": 0.1,
        "params": SMC,
    },  # fmt: skip
)


def config():
    """Panda's default scenario (:func:`default_config`) with :data:`RUNS`."""
    import dataclasses

    runs = config_from_dict({"robot": "panda", "runs": [dict(r) for r in RUNS]}, name="panda").runs
    return dataclasses.replace(default_config("panda"), runs=runs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=128)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--labels", default=",".join(r["label"] for r in RUNS))
    args = ap.parse_args(argv)
    labels = args.labels.split(",")
    cfg = config()
    rates: dict[str, list[float]] = {label: [] for label in labels}
    ceilings = []
    workers = os.cpu_count() or 1
    print(f"load average {os.getloadavg()[0]:.2f}; {args.samples} samples of {args.duration:g} s, {args.reps} rounds")
    with cf.ProcessPoolExecutor(workers) as ex:
        list(ex.map(_bare_batched, [(2, 2)] * workers))  # start-up
        for rep in range(args.reps):
            order = labels if rep % 2 == 0 else labels[::-1]
            for label in order:
                with tempfile.TemporaryDirectory() as tmp:
                    res = sweep(
                        cfg, samples=args.samples, duration=args.duration, out_dir=Path(tmp) / "s",
                        run_label=label, plots=False, progress=False, echo=lambda _s: None,
                    )  # fmt: skip
                rates[label].append(res["timing"]["traj_steps_per_s"])
                print(f"  {label}: {rates[label][-1] / 1e3:.1f} k traj-steps/s (batch {res['timing']['batch']})")
            t0 = time.perf_counter()
            done = list(ex.map(_bare_batched, [(DEFAULT_BATCH, 1000)] * workers))
            ceilings.append(sum(d[0] for d in done) / (time.perf_counter() - t0))
            print(f"  ceiling: {ceilings[-1] / 1e3:.1f} k traj-steps/s")
    ceiling = float(np.median(ceilings))
    ctc = float(np.median(rates["ctc"])) if "ctc" in rates else None
    print(f"load average {os.getloadavg()[0]:.2f}; ceiling median {ceiling / 1e3:.1f} k traj-steps/s")
    for label, r in rates.items():
        rate = float(np.median(r))
        vs = f", {ctc / rate:.2f}x ctc's us per traj-step" if ctc else ""
        print(f"{label}: {rate / 1e3:.1f} k traj-steps/s = {rate / ceiling:.2f} of the ceiling{vs}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
