"""What the plant effects and sensors cost: the same law with every effect on against none.

    python benchmarks/bench_effects.py [--json] [--duration S] [--reps R] [--batch B ...]
                                       [--robots …] [--laws …] [--per-effect] [--plant]
                                       [--sweep [N]]

Per robot (paper_2dof, Panda) and law (rptc_acc, pd_gravity; ``--laws`` adds e.g. rptc, ctc):
µs of CPU per control step of ``rptc_pin.scenario.runner.run_one`` with no effect, and with every effect
on (Coulomb + viscous friction, actuator lag, torque rate limit, a 1-sample delay, a 2^16-count
encoder with position noise and a filtered-difference velocity); then the same per
trajectory-step for batches of B samples (``run_batch``, one thread: a sweep's worker; the
default 16, and 64 as a sweep's chunk). ``--per-effect`` adds each effect alone (friction,
actuator, delay, sensor), so that its own cost (on − off, µs per sample) can be read.
``--plant`` times the plant side alone (no law, a constant held command; µs per sample and
state, single and per trajectory-step of each batch size) per effect, with every joint sliding
and with every joint stuck: the absolute cost of each effect, which the ratios above hide
behind the law's own cost and the load. ``--sweep N`` runs real sweeps instead
(``rptc_pin.sweep``: N random initial states, the default process pool and chunks), effects off
and on alternated, and compares their throughput (``sweep.json``'s ``traj_steps_per_s``: wall
time of the chunks on every core, so the machine must be otherwise idle).

Off and the variants alternate in each repetition; the numbers are medians of CPU time per step
(this process's CPU seconds, not wall time: robust to other load on a shared machine), set-up
costs cancelled by subtracting a run a tenth as long; ``*_min`` are the smallest of the
repetitions (the least disturbed on a loaded machine). Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rptc_pin.scenario.config import config_from_dict  # noqa: E402
from rptc_pin.scenario.runner import build_scenario, initial_state, run_batch, run_one  # noqa: E402
from rptc_pin.sweeps.worker import keep_heap  # noqa: E402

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


def _cpu(fn, *args, **kwargs) -> np.ndarray:
    """(user, system) CPU seconds of this process spent in ``fn(*args, **kwargs)`` (robust to
    other processes on a shared machine, unlike wall time: one run's threads are this process's
    only). Apart, because system time is the kernel's page faults of fresh log memory, which
    depends on the allocator's history, not on the code measured."""
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    fn(*args, **kwargs)
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    return np.array([r1.ru_utime - r0.ru_utime, r1.ru_stime - r0.ru_stime])


def measure(robot: str, controller: str, duration: float, reps: int, batches: list[int], variants: list[str]) -> dict:
    """µs of CPU per step of each variant, alternated: the CPU time of a run of ``duration``
    minus that of a run of a tenth of it, over the steps between (set-up costs cancel)."""
    cfgs = {k: config(robot, controller, duration, k) for k in ["off", *variants]}
    scs = {k: build_scenario(c, c.robots[0]) for k, c in cfgs.items()}
    short = duration / 10
    steps = round((duration - short) / cfgs["off"].dt)
    # name → variant → [(user, system) µs per step of each repetition]
    times: dict[str, dict[str, list[np.ndarray]]] = {"single": {k: [] for k in cfgs}}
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
        user = {k: [float(x[0]) for x in v] for k, v in d.items()}
        system = {k: statistics.median(float(x[1]) for x in v) for k, v in d.items()}
        off, off_min = statistics.median(user["off"]), min(user["off"])
        out[name] = {"off": off, "off_min": off_min, "off_all": user["off"], "off_sys": system["off"]}
        for k in variants:
            on, on_min = statistics.median(user[k]), min(user[k])
            out[name][k] = {
                "us": on,
                "ratio": on / off,
                "cost_us": on - off,
                "us_min": on_min,
                "cost_min_us": on_min - off_min,
                "all": user[k],
                "sys_us": system[k],
            }
    return out


def plant_costs(robot_name: str, B: int, reps: int, steps: int = 1000) -> dict:
    """µs of CPU per sample and state of the plant side alone (no law: a constant held command,
    the sensor and delay where a run with them does them), per case, the cases alternated in each
    repetition; ``*_min`` the smallest of the repetitions. Two regimes: every joint sliding (the
    command pushes 5 N·m past gravity) and every joint stuck (the command is gravity at q0)."""
    import pinocchio as pin

    from rptc_pin.model.robot import load_robot
    from rptc_pin.plant.disturbances import NoDisturbance
    from rptc_pin.plant.effects import PlantEffects
    from rptc_pin.plant.pinocchio import PinocchioPlant  # noqa: F401  (the plant seam)
    from rptc_pin.sim.log import batch_buffer
    from rptc_pin.sim.loop import integrate  # noqa: F401
    from rptc_pin.sim.sensors import Sensor

    robot = load_robot(robot_name)
    model, n = robot.model, robot.n
    scale = 87.0 if robot_name == "panda" else 100.0
    q0 = pin.neutral(model) + 0.3
    g = pin.computeGeneralizedGravity(model, model.createData(), q0)  # (n,) [N·m]
    fric = {"viscous": np.full(n, PLANT["viscous"] * scale), "coulomb": np.full(n, PLANT["coulomb"] * scale)}
    act = {"actuator_lag": PLANT["actuator_lag"], "torque_rate_limit": PLANT["torque_rate_limit"]}
    sensor = Sensor(
        encoder_counts=SENSOR["encoder_counts"],
        position_noise=SENSOR["position_noise"],
        velocity="filter",
        filter_hz=SENSOR["velocity"]["filter"],
    )
    d = PLANT["delay_samples"]
    # case → (effects, sensor, delay, push [N·m])
    cases = {
        "off": (None, None, 0, 5.0),
        "all, sliding": (PlantEffects(**fric, **act), sensor, d, 5.0),
        "all, stuck": (PlantEffects(**fric, **act), sensor, d, 0.0),
        "friction, sliding": (PlantEffects(**fric), None, 0, 5.0),
        "friction, stuck": (PlantEffects(**fric), None, 0, 0.0),
        "actuator": (PlantEffects(**act), None, 0, 5.0),
        "sensor+delay, in the effects run": (PlantEffects(**act), sensor, d, 5.0),
        "sensor alone (loop)": (None, sensor, 0, 5.0),
        "delay alone (loop)": (None, None, d, 5.0),
    }

    def start(effects, sens, delay, push):
        T = steps + 1
        X, UU = batch_buffer(B, T, 2 * n), batch_buffer(B, T, 3 * n)
        rows = np.arange(B, dtype=np.int64)
        run = PinocchioPlant(model, effects).start(
            np.tile(q0, (B, 1)),
            np.zeros((B, n)),
            dt=1e-3,
            substeps=1,
            steps=steps,
            disturbance=NoDisturbance(),
            effort_limit=np.full(n, 1e4),
            X=X,
            UU=UU,
            rows=rows,
            state_limit=1e6,
            num_threads=1,
        )
        bound = None if sens is None else sens.bind(run.q, run.v, rows, dt=1e-3, T=T, seeds=list(range(B)))
        measure, loop_d = run.take_io(bound, delay)
        U = np.tile(g + push, (B, 1))
        if not loop_d:
            return run.stepper(B, U), measure
        from rptc_pin.sim.loop import _delay
        from rptc_pin.util.jit import entry_point

        R, L = np.zeros((loop_d + 2, B, n)), batch_buffer(B, T, n)  # the loop's delay line (integrate)
        shift = entry_point(_delay, 0, 0, U, rows, R, L)

        def io(k, m):
            if measure is not None:
                measure(k, m)
            shift(k, m, U, rows, R, L)

        return run.stepper(B, R[0]), io

    def cpu(case) -> float:
        advance, io = start(*case)
        t0 = time.process_time()
        if io is None:
            for k in range(steps):
                advance(k)
        else:
            for k in range(steps):
                io(k, B)
                advance(k)
        return 1e6 * (time.process_time() - t0) / (steps * B)

    times: dict[str, list[float]] = {k: [] for k in cases}
    for rep in range(reps + 1):  # the first repetition compiles/loads the kernels
        for k, case in cases.items():
            x = cpu(case)
            if rep:
                times[k].append(x)
    off, off_min = statistics.median(times["off"]), min(times["off"])
    return {
        k: {
            "us": statistics.median(v),
            "us_min": min(v),
            "cost_us": statistics.median(v) - off,
            "cost_min_us": min(v) - off_min,
        }
        for k, v in times.items()
    }


def sweep_rates(robot: str, controller: str, samples: int, duration: float, reps: int) -> dict:
    """``traj_steps_per_s`` of real sweeps (``rptc_pin.sweep``, default pool and chunks) of the
    config with no effect and with every effect on, alternated ``reps`` times each, into fresh
    directories; the ratio is off / on of the medians (the cost of the effects in a sweep), and
    ``paired_ratio`` the median of each repetition's off / on."""
    import tempfile

    from rptc_pin import sweep

    rates: dict[str, list[float]] = {"off": [], "on": []}
    for _ in range(reps):
        for k in rates:
            cfg = config(robot, controller, duration, k)
            with tempfile.TemporaryDirectory() as tmp:
                res = sweep(
                    cfg,
                    samples=samples,
                    duration=duration,
                    out_dir=Path(tmp) / "sweep",
                    plots=False,
                    progress=False,
                    echo=lambda _s: None,
                )
            rates[k].append(res["timing"]["traj_steps_per_s"])
    off, on = statistics.median(rates["off"]), statistics.median(rates["on"])
    # each repetition's pair (off, then on, minutes apart at most): the machine's drift cancels
    paired = statistics.median(a / b for a, b in zip(rates["off"], rates["on"], strict=True))
    return {
        "samples": samples,
        "duration": duration,
        "off": off,
        "on": on,
        "ratio": off / on,
        "paired_ratio": paired,
        "off_all": rates["off"],
        "on_all": rates["on"],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--batch", type=int, nargs="*", default=[16, 64], help="batch sizes (none: single runs only)")
    ap.add_argument("--robots", nargs="+", default=["paper_2dof", "panda"])
    ap.add_argument("--laws", nargs="+", default=["rptc_acc", "pd_gravity"])
    ap.add_argument("--per-effect", action="store_true", help="also each effect alone")
    ap.add_argument(
        "--plant",
        action="store_true",
        help="the plant side alone (no law), per effect and regime, single and --batch sizes",
    )
    ap.add_argument(
        "--sweep",
        type=int,
        nargs="?",
        const=256,
        default=0,
        metavar="N",
        help="real sweeps of N samples (default 256), effects off and on alternated",
    )
    args = ap.parse_args()
    keep_heap(0)  # freed log memory stays in the heap, as in a sweep's worker (page faults once, not per run)
    if args.sweep:
        res = {"load_average_start": os.getloadavg(), "sweep": {}}
        for robot in args.robots:
            for controller in args.laws:
                r = res["sweep"][f"{robot}/{controller}"] = sweep_rates(
                    robot, controller, args.sweep, args.duration, args.reps
                )
                each = {k: [round(x / 1e3, 1) for x in r[f"{k}_all"]] for k in ("off", "on")}
                print(
                    f"{robot:11s} {controller:10s} sweep {args.sweep} x {args.duration:g} s: off "
                    f"{r['off'] / 1e3:6.1f} k traj-steps/s, on {r['on'] / 1e3:6.1f} k: {r['ratio']:.2f}x, "
                    f"paired {r['paired_ratio']:.2f}x (off {each['off']}, on {each['on']})",
                    file=sys.stderr,
                )
        res["load_average_end"] = os.getloadavg()
        print(f"load average {res['load_average_start']} → {res['load_average_end']}", file=sys.stderr)
        if args.json:
            print(json.dumps(res, indent=2))
        return 0
    if args.plant:
        res = {"load_average_start": os.getloadavg(), "plant": {}}
        for robot in args.robots:
            for B in [1, *args.batch]:
                r = res["plant"][f"{robot}/B={B}"] = plant_costs(robot, B, args.reps)
                for k, v in r.items():
                    print(
                        f"{robot:11s} B={B:<3d} {k:34s} {v['us']:6.2f} µs  {v['cost_us']:+5.2f}"
                        f"  (min {v['us_min']:6.2f}, {v['cost_min_us']:+5.2f})",
                        file=sys.stderr,
                    )
        res["load_average_end"] = os.getloadavg()
        print(f"load average {res['load_average_start']} → {res['load_average_end']}", file=sys.stderr)
        if args.json:
            print(json.dumps(res, indent=2))
        return 0
    variants = list(VARIANTS) if args.per_effect else ["on"]
    res = {"load_average_start": os.getloadavg(), "cases": {}}
    for robot in args.robots:
        for controller in args.laws:
            r = measure(robot, controller, args.duration, args.reps, args.batch, variants)
            res["cases"][f"{robot}/{controller}"] = r
            for name, d in r.items():
                line = (
                    f"{robot:11s} {controller:10s} {name:8s} off {d['off']:6.2f} (min {d['off_min']:6.2f}) µs"
                    f" sys {d['off_sys']:4.2f}"
                )
                for k in variants:
                    v = d[k]
                    line += (
                        f" | {k} {v['ratio']:.2f}x {v['cost_us']:+5.2f} (min {v['cost_min_us']:+5.2f})"
                        f" sys {v['sys_us']:4.2f}"
                    )
                print(line, file=sys.stderr)
    res["load_average_end"] = os.getloadavg()
    print(f"load average {res['load_average_start']} → {res['load_average_end']}", file=sys.stderr)
    if args.json:
        print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
