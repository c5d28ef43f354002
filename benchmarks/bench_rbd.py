"""What the nominal terms of ``rptc_acc`` cost per state: Pinocchio's three calls from Python
against the compiled rigid-body module, and one batched RNEA (the faithful law's only term).

    python benchmarks/bench_rbd.py [--robot panda] [--reps 5]

Per state, CPU time (``time.process_time``), the variants alternated ``reps`` times in one
process on the same 64 random states, medians printed with the load average:

* ``pinocchio``: ``crba`` + ``computeCoriolisMatrix`` + ``computeGeneralizedGravity`` from
  Python, what the fallback (and the law before the compiled module) calls per state and sample;
* ``compiled``: :func:`rptc_pin.model.rbd.terms` (M, n = Cq̇ + g) + :func:`rptc_pin.model.rbd.mdot_chi` (Ṁχ),
  inside one compiled loop over the states, as the batched law calls them;
* ``rneaInParallel``: one batched call for the 64 states, one thread (the faithful RPTC's term).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from numba import njit

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rptc_pin.model import rbd  # noqa: E402
from rptc_pin.model.robot import load_robot  # noqa: E402


@njit(cache=True)
def _compiled(Q, V, ints, reals, grav, W, M, nle, md, reps):
    for _ in range(reps):
        for b in range(Q.shape[0]):
            rbd.terms(Q[b], V[b], ints, reals, grav, W, M, nle)
            rbd.mdot_chi(V[b], ints, W, md)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args(argv)
    model = load_robot(args.robot).model
    rb = rbd.compile_model(model)
    if rb is None:
        raise SystemExit(f"not compiled: {rbd.unsupported_reason(model)}")
    n, B = model.nv, 64
    rng = np.random.default_rng(0)
    Q, V = rng.uniform(-2, 2, (B, n)), rng.normal(size=(B, n))
    W, M, nle, md = rb.workspace(), np.empty((n, n)), np.empty(n), np.empty(n)
    data = model.createData()
    pool = pin.ModelPool(model, 1)
    Qf, Vf, Zf, Nf = (np.asfortranarray(x.T) for x in (Q, V, np.zeros_like(Q), np.zeros_like(Q)))
    _compiled(Q, V, rb.ints, rb.reals, rb.gravity, W, M, nle, md, 1)  # compiled or loaded now
    times: dict[str, list[float]] = {"pinocchio": [], "compiled": [], "rneaInParallel": []}
    for _ in range(args.reps):
        reps = 40
        t = time.process_time()
        for _ in range(reps):
            for b in range(B):
                q, v = Q[b], V[b]
                pin.crba(model, data, q)
                pin.computeCoriolisMatrix(model, data, q, v)
                pin.computeGeneralizedGravity(model, data, q)
        times["pinocchio"].append((time.process_time() - t) / (reps * B) * 1e6)
        reps = 400
        t = time.process_time()
        _compiled(Q, V, rb.ints, rb.reals, rb.gravity, W, M, nle, md, reps)
        times["compiled"].append((time.process_time() - t) / (reps * B) * 1e6)
        t = time.process_time()
        for _ in range(reps):
            pin.rneaInParallel(1, pool, Qf, Vf, Zf, Nf)
        times["rneaInParallel"].append((time.process_time() - t) / (reps * B) * 1e6)
    print(f"{args.robot} ({n} DOF), µs per state, median of {args.reps} (load average {os.getloadavg()[0]:.2f}):")
    for name, ts in times.items():
        print(f"  {name:15s} {np.median(ts):6.2f}  (all: {', '.join(f'{x:.2f}' for x in ts)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
