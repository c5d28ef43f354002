"""What one control step costs on each engine: the Pinocchio plant against the MuJoCo plant.

    python benchmarks/bench_engines.py [--json] [--duration S] [--repeat N]

Per robot (paper_2dof, ur5, panda), in one process, medians over ``--repeat`` repetitions:

- the same closed loop (:func:`rptc_pin.simulate`) on both plants: computed torque, RK4 at 1 ms,
  ``--duration`` seconds; µs per control step from each run's own ``sim_wall_s / steps``;
- the plant alone, per control step: Pinocchio's floor (four ``aba`` calls back to back, one RK4
  step, no state update) and :meth:`rptc_pin.plant.mujoco.MujocoPlant.step` (state in, one
  MuJoCo RK4 step under a held torque, state out), and MuJoCo's bare ``mj_step``.

These are measurements, not tests: on a shared machine compare the columns of one row (they are
measured side by side), not rows of different runs. The load average is printed with the results.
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

from rptc_pin import simulate  # noqa: E402
from rptc_pin.plant.mujoco import build_mujoco_plant, import_mujoco  # noqa: E402
from rptc_pin.scenario.config import config_from_dict  # noqa: E402
from rptc_pin.scenario.runner import build_controller, build_scenario, initial_state, run_one, simulation_settings  # noqa: E402

ROBOTS = ("paper_2dof", "ur5", "panda")


def _per_call_us(fn, calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    return 1e6 * (time.perf_counter() - t0) / calls


def bench_robot(name: str, duration: float, repeat: int) -> dict:
    mujoco = import_mujoco()
    cfg = config_from_dict(
        {
            "name": "bench_engines",
            "robot": name,
            "duration": duration,
            "t_ss": 0.3 * duration,
            "model": {"uncertainty": 0.2, "seed": 0},
            "bounds": {"samples": 200},
            "saturation": False,
            "runs": [{"label": "ctc", "controller": "ctc", "q0_offset": 0.1, "params": {"kp": 100.0, "kd": 20.0}}],
        },
        name="bench_engines",
    )
    (spec,), (run,) = cfg.robots, cfg.runs
    sc = build_scenario(cfg, spec)
    plant = build_mujoco_plant(sc.robot, sc.pair.true)
    q0, v0 = initial_state(run, sc)
    pin_loop, mj_loop, pin_plant, mj_plant, mj_raw = [], [], [], [], []
    model, data = sc.pair.true, sc.pair.true.createData()
    q = np.ascontiguousarray(q0)
    v = np.zeros(sc.robot.n)
    u = np.zeros(sc.robot.n)
    tau = np.zeros((1, sc.robot.n))
    calls = 2000
    aba = pin.aba

    def four_aba():
        aba(model, data, q, v, u)
        aba(model, data, q, v, u)
        aba(model, data, q, v, u)
        aba(model, data, q, v, u)

    for _ in range(repeat):
        log = run_one(cfg, run, sc)
        pin_loop.append(1e6 * log.meta["sim_wall_s"] / log.meta["steps"])
        controller, meta = build_controller(run, sc)
        log = simulate(plant, controller, sc.trajectory, q0=q0, v0=v0, meta=meta,
                              **simulation_settings(cfg, sc))  # fmt: skip
        mj_loop.append(1e6 * log.meta["sim_wall_s"] / log.meta["steps"])
        pin_plant.append(_per_call_us(four_aba, calls))
        mj_plant.append(_per_call_us(lambda: plant.step(q, v, tau, 1e-3), calls))
        plant.model.opt.timestep = 1e-3
        mj_raw.append(_per_call_us(lambda: mujoco.mj_step(plant.model, plant.data), calls))
    med = lambda xs: float(np.median(xs))  # noqa: E731
    return {
        "robot": name,
        "dof": sc.robot.n,
        "us_per_step_loop_pinocchio": med(pin_loop),
        "us_per_step_loop_mujoco": med(mj_loop),
        "us_per_step_plant_pinocchio_4aba": med(pin_plant),
        "us_per_step_plant_mujoco": med(mj_plant),
        "us_per_mj_step": med(mj_raw),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    ap.add_argument("--duration", type=float, default=2.0, help="closed-loop duration [s] (2)")
    ap.add_argument("--repeat", type=int, default=3, help="repetitions, medians reported (3)")
    args = ap.parse_args()
    rows = [bench_robot(name, args.duration, args.repeat) for name in ROBOTS]
    out = {"loadavg": os.getloadavg(), "duration": args.duration, "repeat": args.repeat, "robots": rows}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    hdr = f"{'robot':<12}{'dof':>4}{'loop pin':>10}{'loop mj':>9}{'plant pin':>11}{'plant mj':>10}{'mj_step':>9}"
    print(hdr + "\n" + "-" * len(hdr))
    for r in rows:
        print(
            f"{r['robot']:<12}{r['dof']:>4}{r['us_per_step_loop_pinocchio']:>10.1f}{r['us_per_step_loop_mujoco']:>9.1f}"
            f"{r['us_per_step_plant_pinocchio_4aba']:>11.1f}{r['us_per_step_plant_mujoco']:>10.1f}"
            f"{r['us_per_mj_step']:>9.1f}"
        )
    print(f"µs per control step (1 ms, RK4); computed torque on both loops; load average {out['loadavg']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
