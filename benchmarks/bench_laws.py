"""What one control step of each built-in law costs, against the Pinocchio calls that law needs.

    python benchmarks/bench_laws.py [--quick] [--json] [--robots paper_2dof,ur5] [--laws ctc,psmc]

Per robot (paper_2dof, ur5, panda) and law (rptc, rptc_acc, psmc, prsc, ftsmc, ctc, pd_gravity,
pttc): µs per control step of the real simulator (``rptc_pin.scenario.runner.run_one``, RK4 plant at
1 ms; the run's own ``sim_wall_s / steps``), the law's OWN floor measured right before and after
each run in the same process, and their ratio (median over repetitions). The scenarios are those
of ``bench_step.py`` (:func:`bench_step.robot_configs`): the paper's 2-DOF arm with the Figs. 2-5
trajectory and a 0.8 nominal, UR5 and Panda with the sinusoid in their limits, ±20 % link
inertia, saturation at the URDF effort limits, q0 = q_d(0) + 0.1 rad.

The floor of a law is what no Python simulator of that law can beat: the Pinocchio calls the law
needs per sample on its nominal model, plus the four ``aba`` of the true plant of one RK4 step in
the WORLD convention (the convention the simulator uses), called back to back on preallocated
arrays (:data:`FLOORS`):

* rptc:       rnea(q, q̇, 0)                                  (C0 q̇ + g0 of eq. (20))
* rptc_acc:   crba + computeCoriolisMatrix + computeGeneralizedGravity (what its nominal terms
              M̂, Ĉ, ĝ cost from Pinocchio; on a model :mod:`rptc_pin.model.rbd` supports the law
              computes them in its own compiled kernel and calls none of the three, so the
              table also gives every law's ratio to the plant alone, the ``x plant`` column)
* psmc:       nothing (the law is model-free)
* prsc:       rnea(q, 0, q̈_m) + computeCoriolisMatrix        (Ŷ of eq. (49))
* ftsmc:      crba (ζ of eq. (55)) + rnea(q, q̇, a)           (u of eq. (54))
* ctc:        rnea(q, q̇, a_cmd)
* pd_gravity: computeGeneralizedGravity
* pttc:       crba (the W-norms of (P5), (P6)) + rnea(q, q̇, c·ν)  (P1)

Every pair runs with its law's defaults except where a default config does not suit the robot
(:func:`law_runs`: the paper's gains for rptc on paper_2dof; ctc and pd_gravity take the
``compare_arms`` gains on Panda). A run that diverges is reported as such (its µs/step is then
over fewer steps). The machine may be shared: the floor is re-measured around every run, the
ratio is the median of the per-run ratios, and the load average is printed with the results.
Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_step import TABLE1, robot_configs  # noqa: E402

from rptc_pin.scenario.config import config_from_dict  # noqa: E402
from rptc_pin.scenario.runner import build_scenario, run_one  # noqa: E402

ROBOTS = ("paper_2dof", "ur5", "panda")
LAWS = ("rptc", "rptc_acc", "psmc", "prsc", "ftsmc", "ctc", "pd_gravity", "pttc")

#: The Pinocchio calls of each law per sample, on its nominal model (module docstring).
FLOORS = {
    "rptc": "rnea(q, v, 0)",
    "rptc_acc": "crba + computeCoriolisMatrix + computeGeneralizedGravity",
    "psmc": "(none)",
    "prsc": "rnea(q, 0, a) + computeCoriolisMatrix",
    "ftsmc": "crba + rnea(q, v, a)",
    "ctc": "rnea(q, v, a)",
    "pd_gravity": "computeGeneralizedGravity",
    "pttc": "crba + rnea(q, v, a)",
}


def law_runs(robot: str) -> list[dict]:
    """The runs of one robot, one per law (labels = law names)."""
    runs = {law: {"label": law, "controller": law, "q0_offset": 0.1} for law in LAWS}
    if robot == "paper_2dof":
        for r in runs.values():
            del r["q0_offset"]
            r["q0"] = [-2.0, 2.5]  # eq. (51)
        runs["rptc"]["params"] = {**TABLE1, "gamma1": 0.09, "gamma2": 0.2}
    else:
        runs["rptc"]["params"] = {k: v for k, v in TABLE1.items() if k != "lam"}
    if robot == "panda":  # configs/compare_arms.toml: the light Panda wrist needs other gains
        runs["ctc"]["params"] = {"kp": 400.0, "kd": 40.0}
        runs["pd_gravity"]["params"] = {"kp": 200.0, "kd": [20.0, 20.0, 20.0, 20.0, 2.0, 2.0, 2.0]}
    return [runs[law] for law in LAWS]


def scenario(robot: str, duration: float, laws: tuple[str, ...]):
    data = dict(robot_configs()[robot], duration=duration, t_ss=min(3.0, 0.3 * duration))
    data["runs"] = [r for r in law_runs(robot) if r["label"] in laws]
    cfg = config_from_dict(data, name=f"bench_laws_{robot}", source="benchmark")
    return cfg, build_scenario(cfg, cfg.robots[0])


def floor_us(sc, law: str, calls: int = 2000) -> float:
    """µs of the law's Pinocchio calls (nominal model, :data:`FLOORS`) + four WORLD-convention
    aba (true plant), back to back on preallocated arrays: one loop written out per law."""
    m, mn = sc.pair.true, sc.pair.nominal
    d, dn = m.createData(), mn.createData()
    rng = np.random.default_rng(0)
    q = rng.uniform(sc.robot.lower, sc.robot.upper)
    q = np.where(np.isfinite(q), q, 0.0)
    v, a, tau = rng.uniform(-1, 1, m.nv), rng.uniform(-1, 1, m.nv), rng.uniform(-1, 1, m.nv)
    zero = np.zeros(m.nv)
    aba, w = pin.aba, pin.Convention.WORLD
    rnea, crba, cor, grav = pin.rnea, pin.crba, pin.computeCoriolisMatrix, pin.computeGeneralizedGravity
    t0 = time.perf_counter()
    if law == "rptc":
        for _ in range(calls):
            rnea(mn, dn, q, v, zero)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
    elif law == "rptc_acc":
        for _ in range(calls):
            crba(mn, dn, q)
            cor(mn, dn, q, v)
            grav(mn, dn, q)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
    elif law == "psmc":
        for _ in range(calls):
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
    elif law == "prsc":
        for _ in range(calls):
            rnea(mn, dn, q, zero, a)
            cor(mn, dn, q, v)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
    elif law in ("ftsmc", "pttc"):
        for _ in range(calls):
            crba(mn, dn, q)
            rnea(mn, dn, q, v, a)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
    elif law == "ctc":
        for _ in range(calls):
            rnea(mn, dn, q, v, a)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
    elif law == "pd_gravity":
        for _ in range(calls):
            grav(mn, dn, q)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
            aba(m, d, q, v, tau, w)
    else:
        raise ValueError(f"no floor for law {law!r}")
    return (time.perf_counter() - t0) / calls * 1e6


def bench_pair(cfg, sc, run, reps: int) -> dict:
    """Median µs/step of run_one for one law, its floor around each run, the median ratio."""
    law = run.controller
    run_one(cfg, run, sc, duration=0.01)  # compile or load the kernels outside the measurement
    sims, floors, ratios, plant = [], [], [], []
    for _ in range(reps):
        f1, p1 = floor_us(sc, law), floor_us(sc, "psmc")
        log = run_one(cfg, run, sc)
        f2, p2 = floor_us(sc, law), floor_us(sc, "psmc")
        us = log.meta["sim_wall_s"] / max(log.meta["steps"], 1) * 1e6
        sims.append(us)
        floors.append(0.5 * (f1 + f2))
        ratios.append(us / floors[-1])
        plant.append(us / (0.5 * (p1 + p2)))  # against the four aba of the plant alone
    return {
        "robot": sc.robot.name,
        "law": law,
        "us_per_step": float(np.median(sims)),
        "floor_us": float(np.median(floors)),
        "ratio": float(np.median(ratios)),
        "ratio_min": float(np.min(ratios)),
        "ratio_plant": float(np.median(plant)),
        "nominal_dynamics": log.meta.get("nominal_dynamics", ""),
        "steps": int(log.meta["steps"]),
        "diverged": bool(log.diverged),
        "reps": reps,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 s runs, 3 repetitions (default 10 s, 5)")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON on stdout")
    ap.add_argument("--robots", default=",".join(ROBOTS))
    ap.add_argument("--laws", default=",".join(LAWS))
    args = ap.parse_args(argv)
    duration, reps = (2.0, 3) if args.quick else (10.0, 5)
    laws = tuple(x for x in args.laws.split(",") if x)
    out = sys.stderr if args.json else sys.stdout
    print(f"load average before: {os.getloadavg()}", file=out)
    head = f"{'robot':<11} {'law':<11} {'µs/step':>8} {'floor µs':>9} {'ratio':>6} {'min':>6} {'x plant':>7}  note"
    print(head, file=out)
    rows = []
    for robot in (x for x in args.robots.split(",") if x):
        cfg, sc = scenario(robot, duration, laws)
        for run in cfg.runs:
            r = bench_pair(cfg, sc, run, reps)
            rows.append(r)
            note = f"diverged after {r['steps']} steps" if r["diverged"] else ""
            if r["nominal_dynamics"]:
                note = f"nominal terms: {r['nominal_dynamics']} {note}".strip()
            print(
                f"{robot:<11} {r['law']:<11} {r['us_per_step']:8.2f} {r['floor_us']:9.2f} "
                f"{r['ratio']:6.3f} {r['ratio_min']:6.3f} {r['ratio_plant']:7.3f}  {note}",
                file=out,
                flush=True,
            )
    print(f"load average after: {os.getloadavg()}", file=out)
    if args.json:
        json.dump({"duration": duration, "reps": reps, "rows": rows, "loadavg": os.getloadavg()}, sys.stdout, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
