"""What one control step costs, against what Pinocchio alone costs, in the same process.

    python benchmarks/bench_step.py [--json] [--quick] [--plots DIR] [--skip-scaling] [--sweep-only]

Per robot (paper_2dof, ur5, panda): µs per control step of the real simulator
(``rptc_pin.scenario.runner.run_one``, RPTC, RK4 plant at 1 ms, 10 s; the number is the run's own
``sim_wall_s / steps``), the *floor* measured right before and after it in the same process, and
their ratio (median over repetitions). The floor is what no Python simulator can beat: one
``nonLinearEffects`` of the nominal model (the controller) plus four ``aba`` of the true plant (one
RK4 step, in the WORLD convention the simulator uses), called back to back on preallocated
arrays. Then the batched throughput (``rptc_pin.scenario.runner.run_batch``: trajectory-steps per
second, against the one-core floor 1/floor), the throughput of real Panda sweeps
(``rptc_pin.sweep``, its own ``traj_steps_per_s``) of the faithful and the practical RPTC, each
against the ceiling measured after it, the scaling with the DOF and with the batch size B, and
the bounds sampling of 10⁵ Panda postures.

The machine may be shared: each number is a median over repetitions, the floor is re-measured
around every run, and the load average is printed with the results.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rptc_pin.design.bounds import mass_matrices, sample_postures  # noqa: E402
from rptc_pin.model.robot import load_robot, resolve_robot_path  # noqa: E402
from rptc_pin.scenario.config import config_from_dict  # noqa: E402
from rptc_pin.scenario.runner import build_scenario, initial_state, run_batch, run_one  # noqa: E402
from rptc_pin.sim.simulate import default_threads  # noqa: E402
from rptc_pin.sweeps.plan import DEFAULT_BATCH  # noqa: E402

TABLE1 = {
    "lam": [5.0, 5.0],
    "alpha": 1.1,
    "r": 1.2,
    "Tc": 1.8,
    "a0": 12.0,
    "a1": 2.8,
    "kappa": 100.0,
}


def _erd(rel: str) -> str:
    """A file of example-robot-data (found through the bundled UR5)."""
    ur5 = resolve_robot_path("ur5")[0]  # …/robots/ur_description/urdf/ur5_robot.urdf
    return str(ur5.parents[3] / rel)


def robot_configs() -> dict[str, dict]:
    """The benchmarked scenarios: the paper's Figs. 2-5 RPTC run, and for every other robot the
    "point at a URDF" scenario (sinusoid in the limits, ±20 % link inertia, saturation at the
    URDF effort limits, automatic bounds), RPTC from q_d(0) + 0.1 rad."""
    paper = {
        "name": "paper_2dof",
        "robot": "paper_2dof",
        "model": {"nominal_scale": 0.8},
        "trajectory": {"kind": "paper_exp"},
        "saturation": False,
        "runs": [
            {
                "label": "rptc",
                "controller": "rptc",
                "q0": [-2.0, 2.5],
                "params": {**TABLE1, "gamma1": 0.09, "gamma2": 0.2},
            }
        ],
    }

    def arm(name, robot):
        return {
            "name": name,
            "robot": robot,
            "model": {"uncertainty": 0.2, "seed": 0},
            "bounds": {"samples": 5000},
            "trajectory": {"kind": "sinusoid"},
            "saturation": "auto",
            "runs": [{"label": "rptc", "controller": "rptc", "q0_offset": 0.1}],
        }

    baxter_lock = ["head_pan"] + [f"{s}_gripper_{f}_finger_joint" for s in "lr" for f in "lr"]
    talos_lock = [f"leg_{s}_{i}_joint" for s in ("left", "right") for i in range(1, 7)]
    talos_lock += ["gripper_left_joint", "gripper_right_joint", "head_1_joint", "head_2_joint"]
    return {
        "paper_2dof": paper,
        "ur5": arm("ur5", "ur5"),
        "panda": arm("panda", "panda"),
        "baxter (2 arms)": arm(
            "baxter",
            {
                "name": _erd("robots/baxter_description/urdf/baxter.urdf"),
                "lock_joints": baxter_lock,
            },
        ),
        "talos upper body": arm(
            "talos_upper",
            {
                "name": _erd("robots/talos_data/robots/talos_reduced.urdf"),
                "lock_joints": talos_lock,
            },
        ),
        "talos, all joints": arm(
            "talos_all",
            {"name": _erd("robots/talos_data/robots/talos_reduced.urdf"), "lock_joints": []},
        ),
    }


def scenario(name: str, duration: float):
    data = dict(robot_configs()[name], duration=duration, t_ss=min(3.0, 0.3 * duration))
    cfg = config_from_dict(data, name=data["name"], source="benchmark")
    return cfg, build_scenario(cfg, cfg.robots[0])


def floor_us(sc, calls: int = 2000) -> float:
    """µs of one nonLinearEffects (nominal) + four aba (true plant), ABA in the WORLD convention:
    the one the simulator runs (for single runs and batches alike) and the only one
    ``abaInParallel`` (the ceiling's) runs; it is a few % cheaper than the default LOCAL one."""
    m, mn = sc.pair.true, sc.pair.nominal
    d, dn = m.createData(), mn.createData()
    rng = np.random.default_rng(0)
    q = rng.uniform(sc.robot.lower, sc.robot.upper)
    q = np.where(np.isfinite(q), q, 0.0)
    v, tau = rng.uniform(-1, 1, m.nv), rng.uniform(-1, 1, m.nv)
    aba, nle, world = pin.aba, pin.nonLinearEffects, pin.Convention.WORLD
    t0 = time.perf_counter()
    for _ in range(calls):
        nle(mn, dn, q, v)
        aba(m, d, q, v, tau, world)
        aba(m, d, q, v, tau, world)
        aba(m, d, q, v, tau, world)
        aba(m, d, q, v, tau, world)
    return (time.perf_counter() - t0) / calls * 1e6


def bench_single(name: str, reps: int, duration: float) -> dict:
    """Median µs/step of run_one, the floor around it, and the median ratio."""
    cfg, sc = scenario(name, duration)
    run = cfg.runs[0]
    run_one(cfg, run, sc, duration=0.01)  # load the compiled kernels outside the measurement
    sims, floors, ratios = [], [], []
    for _ in range(reps):
        f1 = floor_us(sc)
        log = run_one(cfg, run, sc)
        f2 = floor_us(sc)
        us = log.meta["sim_wall_s"] / max(log.meta["steps"], 1) * 1e6
        sims.append(us)
        floors.append(0.5 * (f1 + f2))
        ratios.append(us / floors[-1])
    return {
        "robot": name,
        "dof": sc.robot.n,
        "us_per_step": float(np.median(sims)),
        "floor_us": float(np.median(floors)),
        "ratio": float(np.median(ratios)),
        "ratio_min": float(np.min(ratios)),
        "steps": int(log.meta["steps"]),
        "diverged": bool(log.diverged),
        "realtime_factor": float(cfg.dt * 1e6 / np.median(sims)),
        "reps": reps,
    }


def _q0s(cfg, sc, B: int, seed: int = 0) -> np.ndarray:
    q0 = initial_state(cfg.runs[0], sc)[0]
    return q0 + np.random.default_rng(seed).uniform(-0.1, 0.1, (B, sc.robot.n))


def _batch_rate(cfg, sc, q0s, duration, threads) -> float:
    logs = run_batch(cfg, cfg.runs[0], sc, q0s=q0s, duration=duration, num_threads=threads)
    wall = logs[0].meta["batch"]["wall_s"]
    return sum(log.meta["steps"] for log in logs) / wall


def _worker_rate(args) -> tuple[int, float]:
    """One process of a process-parallel batch: (trajectory-steps, wall [s])."""
    name, q0s, duration = args
    cfg, sc = _worker_scenario(name, duration)
    logs = run_batch(cfg, cfg.runs[0], sc, q0s=q0s, duration=duration, num_threads=1)
    return sum(log.meta["steps"] for log in logs), logs[0].meta["batch"]["wall_s"]


_WORKER: dict = {}


def _worker_scenario(name, duration):
    """The scenario, built once per worker process (the duration is passed to run_batch)."""
    if name not in _WORKER:
        _WORKER[name] = scenario(name, 1.0)
    return _WORKER[name]


def bench_batch(name: str, sizes: list[int], threads: list[int], reps: int, traj_steps: float) -> dict:
    """Throughput of run_batch [trajectory-steps/s] for each batch size B and thread count."""
    cfg, sc = scenario(name, 1.0)
    run_batch(cfg, cfg.runs[0], sc, q0s=_q0s(cfg, sc, 2), duration=0.01, num_threads=1)  # load kernels
    floors = [floor_us(sc) for _ in range(3)]
    out = {"robot": name, "dof": sc.robot.n, "floor_us": float(np.median(floors)), "rows": []}
    for B in sizes:
        steps = int(max(50, min(2000, traj_steps / B)))
        duration = steps * cfg.dt
        q0s = _q0s(cfg, sc, B)
        for th in threads:
            rates = [_batch_rate(cfg, sc, q0s, duration, th) for _ in range(reps)]
            out["rows"].append(
                {
                    "B": B,
                    "threads": th,
                    "mode": "openmp",
                    "steps": steps,
                    "traj_steps_per_s": float(np.median(rates)),
                }
            )
    out["floor_us"] = float(np.median(floors + [floor_us(sc) for _ in range(3)]))
    return out


def bench_processes(name: str, B: int, workers: int, reps: int, traj_steps: float) -> dict:
    """B samples split over ``workers`` processes, each a one-thread batch."""
    cfg, sc = scenario(name, 1.0)
    steps = int(max(50, min(2000, traj_steps / B)))
    duration = steps * cfg.dt
    q0s = _q0s(cfg, sc, B)
    chunks = np.array_split(q0s, workers)
    rates = []
    with cf.ProcessPoolExecutor(workers) as ex:
        list(ex.map(_worker_rate, [(name, c[:1], 0.01) for c in chunks]))  # start-up, kernels
        for _ in range(reps):
            t0 = time.perf_counter()
            res = list(ex.map(_worker_rate, [(name, c, duration) for c in chunks]))
            wall = time.perf_counter() - t0
            rates.append(sum(r[0] for r in res) / wall)  # includes sending the work and results
    return {
        "B": B,
        "threads": workers,
        "mode": "processes",
        "steps": steps,
        "traj_steps_per_s": float(np.median(rates)),
    }


def _bare_batched(args) -> tuple[int, float]:
    """One process of the ceiling: the Pinocchio calls of ``steps`` batched RPTC steps of B
    Panda samples (one ``rneaInParallel`` of the nominal model, four ``abaInParallel`` of the
    true plant, one thread) on fixed random states, nothing else: (trajectory-steps, wall [s])."""
    B, steps = args
    _, sc = _worker_scenario("panda", 1.0)
    m, mn = sc.pair.true, sc.pair.nominal
    pool, pool_n = pin.ModelPool(m, 1), pin.ModelPool(mn, 1)
    rng = np.random.default_rng(0)
    q, v, tau = (np.asfortranarray(rng.uniform(-1, 1, (m.nv, B))) for _ in range(3))
    a, zero, nle = (np.zeros((m.nv, B), order="F") for _ in range(3))
    aba, rnea = pin.abaInParallel, pin.rneaInParallel
    t0 = time.perf_counter()
    for _ in range(steps):
        rnea(1, pool_n, q, v, zero, nle)
        aba(1, pool, q, v, tau, a)
        aba(1, pool, q, v, tau, a)
        aba(1, pool, q, v, tau, a)
        aba(1, pool, q, v, tau, a)
    return B * steps, time.perf_counter() - t0


#: The runs of Panda's default config whose sweeps are measured: the faithful RPTC and the
#: practical one (rptc_pin.scenario.runner.DEFAULT_RUNS labels).
SWEEP_RUNS = ("rptc_paper", "rptc_acc")


def bench_sweep(samples: int, duration: float, reps: int, run_label: str = "rptc_paper") -> dict:
    """``sweep.json``'s ``traj_steps_per_s`` of the real sweep: ``rptc-pin sweep panda --run
    RUN_LABEL --samples N --duration T`` (default process pool, default chunks), median of
    ``reps`` sweeps into fresh directories, the ceiling measured right after each. The rate is
    the sweep's own: wall time from the first chunk submitted to the last record written. The
    one-off start (the parent's scenario build, ``setup_s``, overlapped by the pool's start-up,
    ``pool_start_s``) is not in it; ``total_s`` is the whole sweep, start to end."""
    import tempfile

    from rptc_pin import sweep
    from rptc_pin.scenario.runner import default_config

    cfg = default_config("panda")
    _, sc = scenario("panda", 1.0)
    rows, floors, ceilings = [], [floor_us(sc)], []
    workers = os.cpu_count() or 1
    with cf.ProcessPoolExecutor(workers) as ex:
        list(ex.map(_bare_batched, [(2, 2)] * workers))  # start-up
        for _ in range(reps):
            with tempfile.TemporaryDirectory() as tmp:
                res = sweep(
                    cfg, samples=samples, duration=duration, out_dir=Path(tmp) / "sweep",
                    run_label=run_label, plots=False, progress=False, echo=lambda _s: None,
                )  # fmt: skip
            rows.append(res["timing"])
            # the ceiling right after: the same Pinocchio calls, batched, on every core, alone
            t0 = time.perf_counter()
            done = list(ex.map(_bare_batched, [(DEFAULT_BATCH, 1000)] * workers))
            ceilings.append(sum(d[0] for d in done) / (time.perf_counter() - t0))
            floors.append(floor_us(sc))  # the machine's speed drifts: the floor around every sweep
    rates = [r["traj_steps_per_s"] for r in rows]
    return {
        "robot": "panda",
        "run": run_label,
        "samples": samples,
        "duration": duration,
        "executor": rows[0]["executor"],
        "batch": rows[0]["batch"],
        "traj_steps_per_s": float(np.median(rates)),
        "traj_steps_per_s_all": rates,
        "steps_per_s_per_worker": float(np.median([r["steps_per_s_per_worker"] for r in rows])),
        "wall_s": float(np.median([r["wall_s"] for r in rows])),
        "setup_s": float(np.median([r["setup_s"] for r in rows])),
        "pool_start_s": float(np.median([r["pool_start_s"] for r in rows])),
        "total_s": float(np.median([r["total_s"] for r in rows])),
        "traj_steps_per_s_total": float(np.median([r["steps"] / r["total_s"] for r in rows])),
        "floor_us": float(np.median(floors)),
        "x_own_floor": [
            rate * 0.5 * (f0 + f1) * 1e-6 for rate, f0, f1 in zip(rates, floors[:-1], floors[1:], strict=True)
        ],
        "ceiling_traj_steps_per_s": ceilings,
        "ceiling_x_own_floor": [
            c * 0.5 * (f0 + f1) * 1e-6 for c, f0, f1 in zip(ceilings, floors[:-1], floors[1:], strict=True)
        ],
        "x_ceiling": [rate / c for rate, c in zip(rates, ceilings, strict=True)],
    }


def bench_bounds(samples: int = 100_000, reps: int = 3) -> dict:
    """Seconds to sample Panda postures, compute M(q) (CRBA) and all eigenvalues."""
    robot = load_robot("panda")
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        qs = sample_postures(robot.lower, robot.upper, samples, 0)
        lam = np.linalg.eigvalsh(mass_matrices(robot.model, qs))
        times.append(time.perf_counter() - t0)
    assert lam.shape == (samples, robot.n) and np.all(lam > 0)
    return {"robot": "panda", "samples": samples, "seconds": float(np.median(times))}


def plots(result: dict, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    written = []
    dof = sorted(result["scaling_dof"], key=lambda r: r["dof"])
    if dof:
        fig, ax = plt.subplots(figsize=(5.2, 3.4), dpi=110)
        x = [r["dof"] for r in dof]
        ax.plot(x, [r["us_per_step"] for r in dof], "o-", label="simulator (single run)")
        ax.plot(x, [r["floor_us"] for r in dof], "s--", label="floor: nle + 4 aba from Python")
        bat = [r.get("batched_us_per_traj_step") for r in dof]
        if all(b is not None for b in bat):
            ax.plot(x, bat, "^-", label=f"batched, B = {dof[0]['batched_B']}, per trajectory")
        for i, r in enumerate(dof):
            ax.annotate(
                r["robot"],
                (r["dof"], r["us_per_step"]),
                fontsize=7,
                xytext=(6, -12) if i % 2 else (-4, 7),
                ha="left" if i % 2 else "right",
                textcoords="offset points",
            )
        ax.set_xlabel("degrees of freedom")
        ax.set_ylabel("µs per control step")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        p = out / "perf_dof.png"
        fig.savefig(p)
        plt.close(fig)
        written.append(str(p))
    rows = result["batch"]["rows"]
    if rows:
        from matplotlib.ticker import ScalarFormatter

        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8.4, 3.4), dpi=110)
        series = sorted({(r["mode"], r["threads"]) for r in rows})
        for mode, th in series:
            rr = sorted((r for r in rows if (r["mode"], r["threads"]) == (mode, th)), key=lambda r: r["B"])
            B = np.array([r["B"] for r in rr], dtype=float)
            us = np.array([1e6 / r["traj_steps_per_s"] for r in rr])
            label = f"{th} OpenMP thread(s)" if mode == "openmp" else f"{th} processes × 1 thread"
            style = "o-" if mode == "openmp" else "D"
            ax1.loglog(B, us * B / 1e3, style, label=label)
            ax2.semilogx(B, us, style, label=label)
        f = result["batch"]["floor_us"]
        Bs = np.array([1, max(r["B"] for r in rows)], dtype=float)
        ax1.loglog(Bs, f * Bs / 1e3, "--", color="gray", label="B single runs at the floor")
        ax2.axhline(f, ls="--", color="gray", label="one-core floor (single run)")
        ax2.axhline(f / 2.5, ls=":", color="k", label="floor / 2.5")
        ax1.set_xlabel("batch size B")
        ax1.set_ylabel("ms per batch step (all B samples)")
        ax2.set_xlabel("batch size B")
        ax2.set_ylabel("µs per trajectory-step")
        ax2.set_ylim(bottom=0)
        for ax in (ax1, ax2):
            ax.xaxis.set_major_formatter(ScalarFormatter())
            ax.grid(alpha=0.3, which="both")
        ax1.legend(fontsize=7)
        ax2.legend(fontsize=7)
        fig.suptitle(f"batched {result['batch']['robot']} ({result['batch']['dof']} DOF)", fontsize=9)
        fig.tight_layout()
        p = out / "perf_batch.png"
        fig.savefig(p)
        plt.close(fig)
        written.append(str(p))
    return written


def log_sweep(log, sw: dict) -> None:
    """Print one sweep measurement of :func:`bench_sweep` (its x_ceiling line last)."""
    sw["x_one_core_floor"] = sw["traj_steps_per_s"] * sw["floor_us"] * 1e-6
    log(
        f"\nsweep (rptc-pin sweep panda --run {sw['run']} --samples {sw['samples']} --duration "
        f"{sw['duration']:g}; {sw['executor']}, chunks of {sw['batch']}): sweep.json "
        f"traj_steps_per_s {sw['traj_steps_per_s'] / 1e3:.1f} k (median of "
        f"{len(sw['traj_steps_per_s_all'])}: "
        + ", ".join(f"{x / 1e3:.1f}" for x in sw["traj_steps_per_s_all"])
        + f" k), {sw['x_one_core_floor']:.2f}x the one-core floor measured around the sweeps "
        f"({sw['floor_us']:.1f} µs; per sweep " + ", ".join(f"{x:.2f}" for x in sw["x_own_floor"]) + "x); "
        f"{sw['steps_per_s_per_worker'] / 1e3:.1f} k per worker, wall {sw['wall_s']:.1f} s "
        f"(whole sweep {sw['total_s']:.1f} s: setup {sw['setup_s']:.2f} s while the pool starts "
        f"in {sw['pool_start_s']:.2f} s; {sw['traj_steps_per_s_total'] / 1e3:.1f} k over it)\n"
        "ceiling (the same Pinocchio calls batched, alone, on every core, after each sweep): "
        + ", ".join(f"{x / 1e3:.1f}" for x in sw["ceiling_traj_steps_per_s"])
        + " k = "
        + ", ".join(f"{x:.2f}" for x in sw["ceiling_x_own_floor"])
        + "x the floor\n"
        f"x_ceiling {sw['run']}: "
        + ", ".join(f"{x:.2f}" for x in sw["x_ceiling"])
        + f" (median {float(np.median(sw['x_ceiling'])):.2f}; load average {os.getloadavg()[0]:.2f})"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, shorter runs")
    ap.add_argument(
        "--skip-scaling",
        action="store_true",
        help="only the three robots, the Panda batch and the bounds",
    )
    ap.add_argument("--plots", type=Path, default=None, help="write perf_dof.png and perf_batch.png here")
    ap.add_argument("--sweep-only", action="store_true", help="only the Panda sweeps and their ceilings")
    args = ap.parse_args(argv)
    quick = args.quick
    reps = 3 if quick else 5
    duration = 2.0 if quick else 10.0
    log = (lambda *a: print(*a, file=sys.stderr, flush=True)) if args.json else print

    result: dict = {
        "machine": {
            "cpus": os.cpu_count(),
            "usable_cores": default_threads(),
            "load_avg_start": os.getloadavg(),
            "python": platform.python_version(),
            "pinocchio": pin.__version__,
            "numpy": np.__version__,
        },
        "single": [],
    }
    log(f"load average {os.getloadavg()[0]:.2f} on {default_threads()} core(s); medians of {reps} repetitions")
    if args.sweep_only:
        result["sweep"] = {}
        for label in SWEEP_RUNS:
            sw = bench_sweep(128 if quick else 512, 2.0 if quick else 5.0, 1 if quick else 3, label)
            result["sweep"][label] = sw
            log_sweep(log, sw)
        result["machine"]["load_avg_end"] = os.getloadavg()
        if args.json:
            print(json.dumps(result, indent=2))
        return 0
    log(f"{'robot':18s} {'DOF':>3s} {'µs/step':>8s} {'floor µs':>8s} {'ratio':>6s} {'x real time':>11s}")
    for name in ("paper_2dof", "ur5", "panda"):
        r = bench_single(name, reps, duration)
        result["single"].append(r)
        log(
            f"{name:18s} {r['dof']:3d} {r['us_per_step']:8.1f} {r['floor_us']:8.1f} "
            f"{r['ratio']:6.2f} {r['realtime_factor']:11.1f}"
        )

    sizes = [4, 64, 256] if quick else [1, 4, 16, 64, 256, 1024]
    threads = sorted({1, default_threads()})
    traj_steps = 1e5 if quick else 4e5
    bat = bench_batch("panda", sizes, threads, 2 if quick else 3, traj_steps)
    if default_threads() > 1:
        bat["rows"].append(bench_processes("panda", 256, default_threads(), 2 if quick else 3, traj_steps))
    result["batch"] = bat
    one_core = 1e6 / bat["floor_us"]
    log(f"\nbatched Panda (run_batch), one-core floor {one_core / 1e3:.1f} k steps/s (1 / {bat['floor_us']:.1f} µs)")
    log(f"{'B':>5s} {'threads':>7s} {'mode':>9s} {'k traj-steps/s':>14s} {'x one-core floor':>16s}")
    for r in bat["rows"]:
        r["x_one_core_floor"] = r["traj_steps_per_s"] / one_core
        log(
            f"{r['B']:5d} {r['threads']:7d} {r['mode']:>9s} "
            f"{r['traj_steps_per_s'] / 1e3:14.1f} {r['x_one_core_floor']:16.2f}"
        )

    result["sweep"] = {}
    for label in SWEEP_RUNS:
        sw = bench_sweep(128 if quick else 512, 2.0 if quick else 5.0, 1 if quick else 3, label)
        result["sweep"][label] = sw
        log_sweep(log, sw)

    result["scaling_dof"] = []
    if not args.skip_scaling:
        log("\nscaling with the DOF (single run; batched B = 256 with all cores)")
        for name in robot_configs():
            s = next((r for r in result["single"] if r["robot"] == name), None) or bench_single(name, 3, 2.0)
            cfg, sc = scenario(name, 1.0)
            run_batch(cfg, cfg.runs[0], sc, q0s=_q0s(cfg, sc, 2), duration=0.01)
            rate = float(
                np.median([_batch_rate(cfg, sc, _q0s(cfg, sc, 256), 0.2, default_threads()) for _ in range(2)])
            )
            row = {**s, "batched_B": 256, "batched_us_per_traj_step": 1e6 / rate}
            result["scaling_dof"].append(row)
            log(
                f"{name:18s} {row['dof']:3d} DOF: {row['us_per_step']:7.1f} µs/step, "
                f"floor {row['floor_us']:6.1f}, ratio {row['ratio']:.2f}, "
                f"batched {row['batched_us_per_traj_step']:6.2f} µs/traj-step"
            )

    result["bounds"] = bench_bounds(20_000 if quick else 100_000)
    log(
        f"\nbounds: {result['bounds']['samples']} Panda postures (CRBA + eigvalsh) in "
        f"{result['bounds']['seconds']:.2f} s"
    )
    result["machine"]["load_avg_end"] = os.getloadavg()
    if args.plots:
        result["plots"] = plots(result, args.plots)
        log("plots:", ", ".join(result["plots"]))
    if args.json:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
