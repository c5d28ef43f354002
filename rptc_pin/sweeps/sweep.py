"""``sweep()``: one run of a config from N random initial states, through any executor.

Data flow (the same as ``run``, repeated per sample)::

    config, run, seed → plan (initial states (q0, v0)_i, fingerprint) → lock DIR, header, records
    already there → scenario (built once, here) → chunks of ``batch`` tasks (each carrying the
    scenario) → executor → worker: run_batch / run_one → compute_metrics → one record per sample
    → DIR/sweep_samples.jsonl (one line per finished sample, fsync'ed as its chunk completes)
    → DIR/sweep.json (summary and verdict, pure functions of the records) and two figures

``traj_steps_per_s`` is the simulated 1-ms steps of the samples run now over the wall time from
the first chunk submitted to the last record written. The one-off start is timed apart in
``timing``: ``setup_s`` (the parent's scenario build) and, for the default process pool, which is
started before that build so that its workers import the simulator and load their compiled
kernels meanwhile, ``pool_start_s``; ``total_s`` is the whole sweep, start to end.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import ConfigError, ResultError, RptcError, SimulationError
from ..scenario.config import Config, RobotSpec, RunSpec, load_robot_spec
from ..scenario.outdir import locked, write_json
from ..util.budget import check_run_size, check_samples
from . import store
from .executors import execute, start_pool, stop_pool
from .figures import save_sweep_figures
from .plan import (
    DEFAULT_VELOCITY_BOX,
    VELOCITY_BOX_RULE,
    built_digest,
    chunk_size,
    chunks,
    config_digest,
    default_velocity_box,
    fingerprint,
    make_tasks,
    pick_robot,
    pick_run,
    sample_state,
    velocity_box_of,
)
from .summary import summarize, tc_of, vbox_text

__all__ = ["sweep"]

#: sweep.json["sweep"]: the header keys that describe the sweep.
_DESCRIBE = (
    "config", "source", "config_digest", "fingerprint", "run", "controller", "robot", "seed", "duration",
    "dt", "t_ss", "plant", "velocity_box", "velocity_box_rule", "q_box", "random_plants", "lower", "upper",
)  # fmt: skip


def sweep(
    cfg: Config,
    *,
    samples: int,
    out_dir: str | Path,
    run_label: str | None = None,
    robot: str | None = None,
    executor: cf.Executor | None = None,
    workers: int | None = None,
    seed: int = 0,
    duration: float | None = None,
    velocity_box: float | Sequence[float] | None = DEFAULT_VELOCITY_BOX,
    q_box: float | Sequence[float] | None = None,
    progress: bool = True,
    plots: bool = True,
    executor_name: str | None = None,
    echo: Callable[[str], None] | None = None,
    batch: int | None = None,
    random_plants: bool = False,
) -> dict[str, Any]:
    """Run one run of ``cfg`` from ``samples`` random initial states; write and return sweep.json.

    With ``random_plants`` every sample also runs against its own true plant
    (:func:`rptc_pin.plant.draw.draw_plant` from (seed, index): inertias in the ``[model]``
    uncertainty box, friction within ``[plant] random_friction``, its own sensor-noise seed),
    recorded in its record's ``plant_draw``; such samples run one per task.

    Args:
        cfg: the validated config.
        samples: number of initial states N (sample indices 0 … N−1).
        out_dir: result directory; an existing sweep there with the same settings is resumed.
        run_label: which run of the config (default the first).
        robot: which robot when the run has several (default the first).
        executor: any :class:`concurrent.futures.Executor` (e.g. a Dask client's
            ``get_executor()``); by default a process pool of ``workers`` processes is made
            here, or the samples run serially in this process when ``workers == 1``.
        workers: size of the default process pool (default ``os.cpu_count()``).
        seed: sweep seed (integer ≥ 0); sample i's state depends on (seed, i) only.
        duration: override of the run duration [s].
        velocity_box: half-width of the uniform v0 box, scalar or (n,) [rad/s]; 0 → v0 = 0;
            None (default): per joint min(1, 0.5·v_max) of the URDF velocity limits
            (:func:`~rptc_pin.sweeps.plan.default_velocity_box`; the rule is recorded in
            sweep_meta.json as ``velocity_box_rule``).
        q_box: half-width b of the q0 box around q_d(0), scalar or (n,) [rad]: q0 uniform in
            [q_d(0) − b, q_d(0) + b] ∩ joint limits; None: the whole joint limits.
        progress: show a tqdm bar when stderr is a terminal (never when RPTC_HEADLESS=1).
        plots: write the two figures.
        executor_name: how to describe ``executor`` in sweep.json (default its class name).
        echo: where to print notes (default stderr).
        batch: samples per task, stepped together by :func:`rptc_pin.scenario.runner.run_batch` (one
            thread per task); the samples still to do are cut into chunks of this size. Default:
            :data:`DEFAULT_BATCH` when the run's controller has a batched law (rptc, rptc_acc), else 1 (one
            :func:`~rptc_pin.scenario.runner.run_one` per task); with the default process pool and no
            explicit ``batch``, chunks are made smaller when there would be fewer chunks than
            processes. The per-sample records do not depend on it (but ``sim_wall_s``, which is
            the batch's wall time over its size), nor does resuming: a sample's record is
            written when its chunk completes, and a rerun re-chunks the samples left.

    Returns:
        The content of DIR/sweep.json.

    Raises:
        ConfigError: bad samples/seed/velocity box, unknown run or robot, unbounded limits, or a
            size that cannot fit (see :mod:`rptc_pin.util.budget`).
        ResultError: ``out_dir`` holds other results or a sweep with other settings, is in use
            by another process, or cannot be written.
        SimulationError: a worker died or the executor failed (the records completed are kept).
        KeyboardInterrupt: Ctrl-C (the records completed are kept; the pool is stopped).
    """

    _check_counts(samples=samples, seed=seed, workers=workers, batch=batch)
    echo = echo or (lambda s: print(s, file=sys.stderr))
    if duration is not None:
        cfg = cfg.with_duration(duration)
    run = pick_run(cfg, run_label)
    spec = pick_robot(cfg, run, robot)
    batch = 1 if random_plants else batch  # every sample has its own model: no batch
    header, limits = _plan(cfg, run, spec, seed, velocity_box, q_box, samples, batch, random_plants)
    out_dir = Path(out_dir)
    with locked(out_dir):
        done = _resume(out_dir, header, limits, samples, echo)
        todo = [i for i in range(samples) if i not in done]
        t_start = time.perf_counter()
        pool, nproc, size, setup_s, scenario, memo = _start(cfg, spec, run, todo, executor, workers, batch,
                                                            n=len(limits[0]))  # fmt: skip
        timing = {"setup_s": setup_s, "pool_start_s": time.perf_counter() - t_start if pool is not None else None}
        tasks = make_tasks(cfg, run, spec, todo, seed=seed, lower=limits[0], upper=limits[1],
                           velocity_box=header["velocity_box"], scenario=scenario,
                           random_plants=random_plants, memo=memo)  # fmt: skip
        parts = chunks(tasks, size)
        ex = executor if executor is not None else pool
        t0 = time.perf_counter()
        new = _run_chunks(parts, ex, pool, 4 * nproc if executor is None else 1024, samples - len(todo),
                          out_dir / store.SAMPLES_FILE, header["fingerprint"], desc=f"sweep {cfg.name}/{run.label}",
                          total=samples, progress=progress, owned=executor is None)  # fmt: skip
        timing.update(
            executor=executor_name or _describe(ex, nproc),
            batch=size, chunks=len(parts), wall_s=time.perf_counter() - t0, total_s=time.perf_counter() - t_start,
        )  # fmt: skip
        by_index = {**done, **{r["index"]: r for r in new}}
        recs = [by_index[i] for i in range(samples)]
        result = _result(header, recs, new, timing)
        write_json(out_dir / store.RESULT_FILE, result)
        if plots:
            title = f"{cfg.name}/{run.label}: {samples} initial states, {vbox_text(header['velocity_box'])}"
            save_sweep_figures(recs, out_dir, tc=tc_of(recs), duration=cfg.duration, title=title)
    return result


def _describe(ex, nproc: int) -> str:
    if ex is None:
        return "serial"
    return f"ProcessPoolExecutor({nproc})" if isinstance(ex, cf.ProcessPoolExecutor) else type(ex).__name__


def _resume(out_dir: Path, header: dict[str, Any], limits, samples: int, echo) -> dict[int, dict[str, Any]]:
    """Write or check the header, and return the records of this sweep already on disk (every
    one starting where this sweep's seed puts its sample)."""
    store.check_header(out_dir, header)
    path = out_dir / store.SAMPLES_FILE
    done = store.load_records(path, header["fingerprint"])
    for i, rec in done.items():
        q0, v0 = sample_state(header["seed"], i, limits[0], limits[1], header["velocity_box"])
        if rec.get("q0") != q0.tolist() or rec.get("v0") != v0.tolist():
            raise ResultError(
                f"'{path}': sample {i} does not start where seed {header['seed']} puts it; "
                "the file was not written by this sweep"
            )
    echo(f"rptc-pin: sweep {header['config']}/{header['run']}: {samples} initial states → {out_dir}")
    if done:
        echo(f"rptc-pin: resuming {out_dir}: {sum(i < samples for i in done)}/{samples} samples already done")
    return done


def _result(header: dict[str, Any], recs: list[dict], new: list[dict], timing: dict[str, Any]) -> dict[str, Any]:
    """The content of sweep.json: the sweep, its records, their summary and the timing."""
    steps_now = sum(int(r["steps"] or 0) for r in new)
    sim_wall = sum(float(r["sim_wall_s"] or 0.0) for r in new)
    wall = timing["wall_s"]
    rate = steps_now / wall if new and wall > 0 else None
    return {
        "sweep": {k: header[k] for k in _DESCRIBE},
        "samples": recs,
        **summarize(recs, tc=tc_of(recs)),
        "traj_steps_per_s": rate,
        "timing": {
            "executor": timing["executor"],
            "samples_run": len(new),
            "samples_resumed": len(recs) - len(new),
            "batch": timing["batch"],
            "chunks": timing["chunks"],
            "setup_s": timing["setup_s"],
            "pool_start_s": timing["pool_start_s"],
            "wall_s": wall,
            "total_s": timing["total_s"],
            "steps": steps_now,
            "traj_steps_per_s": rate,
            "steps_per_s_per_worker": steps_now / sim_wall if sim_wall > 0 else None,
        },
    }


def _check_counts(*, samples, seed, workers, batch) -> None:
    for name, value, least in (("samples", samples, 1), ("seed", seed, 0), ("workers", workers, 1),
                               ("batch", batch, 1)):  # fmt: skip
        if value is None and name in ("workers", "batch"):
            continue
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ConfigError(f"{name} must be an integer ≥ {least}, got {value!r}")
    check_samples(samples)


def _plan(cfg: Config, run: RunSpec, spec: RobotSpec, seed: int, velocity_box, q_box, samples: int,
          batch: int | None, random_plants: bool = False):  # fmt: skip
    """The sweep's header (what its samples depend on, with their fingerprint) and the joint
    limits the initial states are drawn in, after checking that one chunk fits in memory."""
    rob = load_robot_spec(spec)
    lower, upper = np.asarray(rob.lower, dtype=float), np.asarray(rob.upper, dtype=float)
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise ConfigError(f"{rob.name}: joint limits must be finite to sample initial states")
    if velocity_box is None:
        vb, rule = default_velocity_box(rob.velocity_limit), VELOCITY_BOX_RULE
    else:
        vb, rule = velocity_box_of(velocity_box, rob.n), "given"
    qb = None if q_box is None else velocity_box_of(q_box, rob.n, "q_box", "rad")
    if qb is not None:  # the box of initial errors around q_d(0), inside the joint limits
        from ..scenario.trajectories import make_trajectory

        traj = make_trajectory(cfg.trajectory.to_dict(), rob.lower, rob.upper, joint_names=rob.joint_names)
        q_d0 = traj.evaluate(np.zeros(1))[0][0]
        lower, upper = np.maximum(lower, q_d0 - np.asarray(qb)), np.minimum(upper, q_d0 + np.asarray(qb))
    check_run_size(duration=cfg.duration, dt=cfg.dt, substeps=cfg.substeps, n=rob.n,
                   disturbance=cfg.disturbance.kind != "none",
                   batch=min(batch or 1, samples))  # fmt: skip
    header = {
        "format": store.FORMAT,
        "rptc_pin_version": __version__,
        "config": cfg.name,
        "source": cfg.source,
        "config_digest": config_digest(cfg),
        "fingerprint": fingerprint(cfg, run, spec, seed, vb, qb, random_plants, built_digest(rob, run)),
        "run": run.label,
        "controller": run.controller,
        "robot": spec.name,
        "seed": seed,
        "duration": cfg.duration,
        "dt": cfg.dt,
        "t_ss": cfg.t_ss,
        "plant": cfg.plant.to_dict(),  # which engine integrates the true plant ([plant] engine)
        "velocity_box": vb,
        "velocity_box_rule": rule,
        "q_box": qb,
        "random_plants": True if random_plants else None,
        "lower": lower.tolist(),
        "upper": upper.tolist(),
    }
    return header, (lower, upper)


#: Most memory a pool worker faults in at start-up for its chunks' log buffers [bytes].
_MAX_HEAP_WARMUP = 1 << 30


def _log_columns(cfg, run, n: int) -> int:
    """Columns per sample of a chunk's log buffers: [q | q̇], [u_cmd | u | clipped] and about
    n + 1 of the law's internals, then with plant effects or a delay their log (applied and
    friction torque, the law's torque), with a sensor its log ([q_m | v̂], noise): at most 3n each."""
    cols = 6 * n + 1
    if not run.ideal:
        cols += (3 * n if cfg.plant.any_effect else 0) + (0 if cfg.sensor.ideal else 3 * n)
    return cols


def _start(cfg, spec, run, todo: list[int], executor, workers, batch, *, n: int):
    """Start the default process pool (unless an executor is given or one process does), then
    build the scenario and the run's controller here while the workers start (the controller
    once, for its automatic estimates, e.g. rptc_acc's mismatch bounds, which the workers then
    get with their chunks instead of each making them again, and for a bad parameter to fail
    here, before any chunk). Returns (pool or None, its processes, chunk size, setup_s, scenario
    or None, the estimates' memo). ``n``: the robot's DOF (the size of a chunk's log buffers,
    [q | q̇], [u_cmd | u | clipped] and about n + 1 columns of the law's internals, which each
    worker faults in while it starts)."""
    controller = run.controller
    pool = None
    ready: list[cf.Future] = []
    nproc = 1
    if executor is None and len(todo) > 1 and (workers is None or workers > 1):
        nproc = min(workers or os.cpu_count() or 1, len(todo))
    size = chunk_size(batch, controller, len(todo), nproc)
    nproc = min(nproc, -(-len(todo) // size)) if todo else 1
    if nproc > 1:  # started now: the workers import and load their kernels while the scenario is built
        heap = 8 * size * (round(cfg.duration / cfg.dt) + 1) * _log_columns(cfg, run, n)
        pool, ready = start_pool(nproc, controller, min(heap, _MAX_HEAP_WARMUP))
    try:
        from ..scenario.runner import build_scenario

        t_setup = time.perf_counter()
        scenario = build_scenario(cfg, spec) if todo else None  # once, here, for every worker
        memo: tuple = ()
        if scenario is not None:
            from ..design.mismatch import export_cache
            from ..scenario.runner import build_controller

            build_controller(run, scenario, cfg.dt)
            memo = export_cache()
        setup_s = time.perf_counter() - t_setup
        for f in ready:
            f.result()  # a worker that cannot start fails here, before any chunk
    except BaseException as exc:
        if pool is not None:
            stop_pool(pool)
        if isinstance(exc, cf.BrokenExecutor):
            raise SimulationError(f"a worker process of the sweep could not start: {exc}") from None
        raise
    return pool, nproc, size, setup_s, scenario, memo


def _run_chunks(parts, ex, pool, window, resumed: int, samples_path: Path, fp: str, *, desc, total, progress, owned):
    """Run the chunks, appending each record to the JSONL file as its chunk completes; returns
    the new records. On any failure the records completed are on disk and the pool is stopped."""
    from tqdm.auto import tqdm

    bar = tqdm(total=total, initial=resumed, desc=desc, unit="run", file=sys.stderr,
               disable=not _show_progress(progress), dynamic_ncols=True)  # fmt: skip
    new: list[dict[str, Any]] = []
    ok = False
    try:
        with open(samples_path, "a", encoding="utf-8") as fh:

            def on_done(recs: list[dict[str, Any]]) -> None:  # the records of one chunk
                store.append_records(fh, recs)
                new.extend(recs)
                bar.update(len(recs))
                if any(map(_failed, recs)):
                    div = sum(r["diverged"] for r in new)
                    bar.set_postfix_str(f"{div} diverged, {sum(map(_failed, new)) - div} lost")

            try:
                execute(parts, ex, window, on_done, fingerprint=fp, cancel=pool is None)
            except cf.BrokenExecutor as exc:
                raise SimulationError(
                    f"a worker process died during the sweep ({exc}; killed, out of memory?); "
                    f"the {len(new)} records it completed are kept in '{samples_path}': "
                    "run the same sweep again to resume"
                ) from None
            except (RptcError, KeyboardInterrupt):
                raise
            except Exception as exc:
                if owned:  # our own code failed: the traceback is a bug report
                    raise
                msg, kind = " ".join(str(exc).split()), type(exc).__name__
                raise SimulationError(
                    f"the executor failed during the sweep ({kind if msg in ('', kind) else f'{kind}: {msg}'}); "
                    f"the {len(new)} records completed are kept in '{samples_path}': run the same sweep again "
                    "to resume"
                ) from None
        ok = True
    finally:
        bar.close()
        if pool is not None:
            if ok:
                pool.shutdown(wait=True)
            else:  # Ctrl-C or an error: what completed is on disk; the running chunks are lost
                stop_pool(pool)
    return new


def _failed(rec: dict[str, Any]) -> bool:
    """Diverged or lost (:func:`rptc_pin.analysis.metrics.run_verdict`'s ``failed``)."""
    verdict = rec.get("verdict")
    return bool(rec["diverged"] or (isinstance(verdict, dict) and verdict.get("failed")))


def _show_progress(progress: bool) -> bool:
    if not progress or os.environ.get("RPTC_HEADLESS", "") not in ("", "0"):
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False
