"""The worker side of a sweep: run a chunk of samples and turn each log into a JSON record.

A chunk of one is one :func:`~rptc_pin.scenario.runner.run_one`; a larger one one
:func:`~rptc_pin.scenario.runner.run_batch` with one thread (the parallelism is across processes), whose
samples equal their single runs to the last bit. The process-pool start-up
(:func:`init_pool_worker`) also makes sure that a worker never outlives the sweep that started it.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..analysis.metrics import SETTLING_THRESHOLDS, batch_metrics, by_joint, first_times_below, over_joints
from ..scenario.config import Config, RunSpec
from .plan import SweepTask

if TYPE_CHECKING:
    from ..scenario.runner import Scenario

__all__ = ["init_pool_worker", "keep_heap", "run_chunk", "run_sample", "worker_ready"]

KEYS = tuple(f"{th:g}" for th in SETTLING_THRESHOLDS)  # ("0.01", "0.001")
# metrics of compute_metrics kept per sample (label/robot/controller/t_ss are sweep-wide)
_METRICS = (
    "settling_time",
    "Tc",
    "settled_by_Tc",
    "rms_error_ss",
    "max_abs_error_ss",
    "rms_velocity_error_ss",
    "torque_tv_ss",
    "max_abs_torque",
    "saturation_fraction",  # metrics.saturation: at the limit, whoever put it there
    "saturation_by",  # ... split into the plant's clip and the law's own scaling
    "chatter_ss",  # metrics.chatter
    "diverged",
    "t_fail",
    "reason",
    "sim_wall_s",
    "steps",
    "limits",  # joint- and velocity-limit violations (metrics.limit_violations)
    "verdict",  # metrics.run_verdict: "failed" also counts a run that left its joint range (lost)
)

#: Scenarios used in this process, by :func:`plan.scenario_key` (a worker builds each at most once).
_SCENARIOS: dict[str, Scenario] = {}
_MAX_CACHED = 4


def _cached_scenario(task: SweepTask) -> Scenario:
    if task.scenario is not None:
        return task.scenario
    sc = _SCENARIOS.get(task.key)
    if sc is None:
        from ..scenario.runner import build_scenario

        sc = build_scenario(task.cfg, task.robot)
        while len(_SCENARIOS) >= _MAX_CACHED:
            _SCENARIOS.pop(next(iter(_SCENARIOS)))
        _SCENARIOS[task.key] = sc
    return sc


def _task_run(task: SweepTask) -> tuple[Config, Scenario, RunSpec]:
    """The config, scenario and run that ``task`` is a sample of (the parent's controller
    estimates, if it sent any, taken into this process's memo first)."""
    cfg = task.cfg
    if task.memo:
        from ..design.mismatch import import_cache

        import_cache(task.memo)
    return cfg, _cached_scenario(task), next(r for r in cfg.runs if r.label == task.run_label)


def run_sample(task: SweepTask, fingerprint: str | None = None) -> dict[str, Any]:
    """Run one sample and return its JSON-ready record (the function the executor calls for
    chunks of one sample; :func:`run_chunk` for larger ones).

    The record holds the sweep's ``fingerprint``, the initial state, the initial errors
    e(0) = q0 − q_d(0) and ė(0) = v0 − q̇_d(0) with their norms, the metrics of
    :func:`~rptc_pin.analysis.metrics.compute_metrics` and, for controllers that log χ (RPTC):
    V = Σ|χ_i| + ½|e|², the argument of exp(·) in eq. (23), at t = 0, and the times after which
    max_i |χ_i| (χ of eq. (21)) and V stay below each threshold (``chi_settling_time``,
    ``V_settling_time``; None = never).
    """
    from ..scenario.runner import run_one

    cfg, sc, run = _task_run(task)
    draw = None
    if task.plant_seed is not None:  # its own true plant, friction and noise seed
        from ..plant.draw import draw_plant

        draw = draw_plant(sc.robot, cfg.model, cfg.plant, (task.plant_seed, task.index))
    log = run_one(
        cfg,
        run,
        sc,
        label=_label(run, task),
        q0=np.array(task.q0),
        v0=np.array(task.v0),
        duration=cfg.duration,
        draw=draw,
    )
    rec = _records([task], sc, [log], fingerprint)[0]
    if draw is not None:
        rec["plant_draw"] = draw.describe()
    return rec


def run_chunk(tasks: Sequence[SweepTask], fingerprint: str | None = None) -> list[dict[str, Any]]:
    """Run a chunk of samples of one sweep together and return their records, in order.

    A chunk of one is :func:`run_sample`; a larger one goes through
    :func:`rptc_pin.scenario.runner.run_batch` with one thread, whose samples equal their single runs to
    the last bit, so the records are those of :func:`run_sample` (only ``sim_wall_s`` differs:
    the batch's wall time divided by its size).
    """
    tasks = list(tasks)
    if len(tasks) == 1 or tasks[0].plant_seed is not None:  # one true plant per sample: run alone
        return [run_sample(t, fingerprint) for t in tasks]
    from ..scenario.runner import run_batch

    cfg, sc, run = _task_run(tasks[0])  # one run of one sweep: the same for every task
    logs = run_batch(
        cfg,
        run,
        sc,
        q0s=np.array([t.q0 for t in tasks]),
        v0s=np.array([t.v0 for t in tasks]),
        labels=[_label(run, t) for t in tasks],
        duration=cfg.duration,
        num_threads=1,
    )
    return _records(tasks, sc, logs, fingerprint)


def _label(run: RunSpec, task: SweepTask) -> str:
    return f"{run.label}[{task.index}]"


def _records(tasks: Sequence[SweepTask], sc: Scenario, logs: Sequence, fingerprint: str | None) -> list[dict[str, Any]]:
    """The JSON-ready records of samples ``tasks`` from their logs (see :func:`run_sample`).

    The metrics come from :func:`~rptc_pin.analysis.metrics.batch_metrics`, and the χ / V settling times
    of the logs of one length from one (B, m, T) array (the others one by one, the same rule),
    so that a batch's logs, rows of its time-major buffers, are each read once.
    """
    cfg = tasks[0].cfg
    mets = batch_metrics(list(logs), cfg.t_ss)
    q_d0, v_d0, _ = sc.trajectory.evaluate(np.zeros(1))
    recs = []
    for task, met in zip(tasks, mets, strict=True):
        q0 = np.array(task.q0)
        v0 = np.array(task.v0)
        e0 = q0 - q_d0[0]  # (n,) [rad]
        ed0 = v0 - v_d0[0]  # (n,) [rad/s]
        rec: dict[str, Any] = {
            "index": task.index,
            "fingerprint": fingerprint,
            "q0": list(task.q0),
            "v0": list(task.v0),
            "e0": e0.tolist(),
            "e_dot0": ed0.tolist(),
            "initial_error_norm": float(np.linalg.norm(e0)),
            "initial_velocity_error_norm": float(np.linalg.norm(ed0)),
            "initial_state_error_norm": float(math.sqrt(float(e0 @ e0 + ed0 @ ed0))),
        }
        rec.update({k: met[k] for k in _METRICS})
        # the ones of metrics.performance_metrics a record keeps (batch_metrics: the same functions' numbers)
        rec["iae"], rec["ise"], rec["itae"], rec["energy"] = met["iae"], met["ise"], met["itae"], met["energy"]
        rec["torque_tv_rate_ss"], rec["hf_power_share_ss"] = met["torque_tv_rate_ss"], met["hf_power_share_ss"]
        rec["V0"] = None
        rec["chi_settling_time"] = {k: None for k in KEYS}
        rec["V_settling_time"] = {k: None for k in KEYS}
        recs.append(rec)
    _chi_settling(logs, recs)
    return recs


#: Runs whose χ / V are reduced together (as metrics.batch_metrics's blocks: arrays that stay in cache).
_BLOCK = 8


def _chi_settling(logs: Sequence, recs: list[dict[str, Any]]) -> None:
    """Fill in ``V0`` and the χ / V settling times of the records of logs that hold χ:
    V = Σ|χ_i| + ½|e|² (T,), the argument of exp(·) in eq. (23), and max_i |χ_i| (T,), χ of
    eq. (21), by :func:`~rptc_pin.analysis.metrics.first_time_below` (None for a diverged run)."""
    has = [b for b, lg in enumerate(logs) if lg.extras.get("chi") is not None and len(lg.extras["chi"])]
    while has:  # the logs of one time grid and one q_d together
        ref = logs[has[0]]
        group = [b for b in has if len(logs[b].t) == len(ref.t) and np.array_equal(logs[b].t, ref.t)
                 and np.array_equal(logs[b].q_d, ref.q_d)]  # fmt: skip
        has = [b for b in has if b not in group]
        for i in range(0, len(group), _BLOCK):
            _chi_block(logs, recs, group[i : i + _BLOCK])


def _chi_block(logs: Sequence, recs: list[dict[str, Any]], group: list[int]) -> None:
    """_chi_settling of the logs ``group`` of one time grid and one q_d (a few: their arrays stay in cache)."""
    ref = logs[group[0]]
    chi_j = np.abs(np.stack([logs[b].extras["chi"].T for b in group]))  # (B, m, T), rows of by_joint
    E = np.stack([logs[b].q.T for b in group]) - by_joint(ref.q_d)  # (B, n, T) [rad]
    V = over_joints(np.add, chi_j) + 0.5 * over_joints(np.add, E**2)  # (B, T)
    chi_max = over_joints(np.maximum, chi_j)  # (B, T)
    for name, x in (("chi_settling_time", chi_max), ("V_settling_time", V)):
        times = {k: first_times_below(ref.t, x, th) for k, th in zip(KEYS, SETTLING_THRESHOLDS, strict=True)}
        for i, b in enumerate(group):
            recs[b][name] = {k: None if logs[b].diverged else times[k][i] for k in KEYS}
    for i, b in enumerate(group):
        recs[b]["V0"] = float(V[i, 0])


# ---------------------------------------------------------------------------------------------
# process-pool workers

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _die_with_parent() -> None:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux ``prctl``; a no-op
    elsewhere). A pool worker's parent is the forkserver, which exits as soon as the sweep's
    process is gone, however that went (SIGKILL included)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the watch thread below still ends us
        pass


def _watch(pids: tuple[int, ...]) -> None:
    """Exit this process as soon as one of ``pids`` (its parent, the sweep's process) is gone."""
    while True:
        for pid in pids:
            if not _alive(pid):
                os._exit(1)
        time.sleep(0.5)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie (dead, not yet reaped) is gone too
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return True


_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # <malloc.h>


def keep_heap(nbytes: int) -> None:
    """Make this process keep the memory its chunks allocate, and fault ``nbytes`` of it in now.

    A chunk's log buffers are tens of MB; by default glibc maps each one afresh and unmaps it
    when freed, so every chunk pays the page faults again (docs/performance.md). Raised thresholds (glibc
    ``mallopt``; a no-op elsewhere) keep them in the heap, and the first chunk finds them
    there, faulted in while the sweep's parent builds the scenario."""
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        libc.mallopt(_M_MMAP_THRESHOLD, 1 << 30)
        libc.mallopt(_M_TRIM_THRESHOLD, (1 << 31) - 1)
    except (OSError, AttributeError):
        return
    if nbytes > 0:
        np.ones(nbytes // 8)  # allocated, touched, freed: kept in the heap


_READY: Any = None  # the pool's start-up barrier (init_pool_worker), awaited by worker_ready


def init_pool_worker(controller: str, sweep_pid: int, heap_bytes: int = 0, ready: Any = None) -> None:
    """Start-up of a process of the default pool.

    * It cannot outlive the sweep: the kernel kills it when its parent (the forkserver) dies,
      and a watch thread ends it when the sweep's process ``sweep_pid`` or its parent is gone.
    * It ignores Ctrl-C (SIGINT), SIGTERM and SIGHUP: a terminal sends them to the whole
      process group, and the sweep answers them by stopping the pool (SIGKILL) after saving
      what completed.
    * It imports the simulator and loads the compiled kernels its chunks will call (numba's
      cache), which the first chunk would otherwise load inside the measured run, and keeps
      ``heap_bytes`` of memory faulted in for its chunks' buffers (:func:`keep_heap`). The pool
      is started before the parent builds the scenario, so this overlaps that build.
    """
    global _READY
    _READY = ready
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)
    parent = os.getppid()
    _die_with_parent()
    threading.Thread(target=_watch, args=((parent, sweep_pid),), daemon=True, name="rptc-watch").start()
    if not _alive(parent):  # it died before the kernel was told
        os._exit(1)
    try:
        from ..sim.simulate import load_kernels

        load_kernels()
        from ..controllers import CONTROLLERS

        if controller in CONTROLLERS:  # a built-in law whose module loads its batched kernel up front
            load_batch_kernel = getattr(sys.modules[CONTROLLERS[controller].__module__], "load_batch_kernel", None)
            if load_batch_kernel is not None:
                load_batch_kernel()
        keep_heap(heap_bytes)
    except Exception:  # noqa: BLE001 - only a warm-up: a real fault fails the first chunk, with its message
        # (raising here would break the pool and print the initializer's traceback instead)
        pass


def worker_ready() -> int:
    """The start-up task, one per process: it waits at the pool's barrier (``ready`` of
    :func:`init_pool_worker`, one party per process) until as many of these tasks run at once
    as there are processes, which only happens once every process has started (a process runs
    one task at a time; without the barrier, a process that started first could answer them
    all while another one still loads its kernels, and the sweep's clock would start before it).
    Returns this process's id."""
    if _READY is not None:
        try:
            _READY.wait(timeout=600.0)
        except threading.BrokenBarrierError:  # a process did not start: the pool reports it
            pass
    return os.getpid()
