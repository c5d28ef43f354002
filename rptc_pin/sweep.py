"""Sweeps: one run of a config from N random initial states, through any executor.

Data flow (the same as ``run``, repeated per sample)::

    config, run, seed → scenario (built once, here) → initial states (q0, v0)_i → chunks of
    ``batch`` tasks (each carrying the scenario) → executor →
    worker: run_batch (one thread; run_one for a chunk of one) → compute_metrics → one record
        per sample
    → DIR/sweep_samples.jsonl (one line per finished sample, fsync'ed as its chunk completes)
    → DIR/sweep.json (fractions settled by Tc, settling-time statistics, correlation with the
      initial error, worst cases, traj_steps_per_s) and two figures

``traj_steps_per_s`` is the simulated 1-ms steps of the samples run now over the wall time from
the first chunk submitted to the last record written. The one-off start is timed apart in
``timing``: ``setup_s`` (the parent's scenario build) and, for the default process pool, which is
started before that build so that its workers import the simulator and load their compiled
kernels meanwhile, ``pool_start_s``; ``total_s`` is the whole sweep, start to end.

Sample i's initial state depends on (seed, i) alone: q0 is uniform in the robot's joint limits
and v0 uniform in the velocity box [−v_box, v_box] [rad/s], both drawn from
``numpy.random.default_rng([seed, i])`` (q0 first, so a sweep with ``v_box = 0`` starts from the
same postures as one with a velocity box). That makes a sweep reproducible on any executor and
resumable: a rerun with the same settings and output directory skips the samples already in
``sweep_samples.jsonl``.

The predefined-time claim of RPTC (eq. (23) drives V = Σ|χ_i| + ½|e|² to zero before Tc from
*any* initial state) is what a sweep of the paper case checks: ``sweep.json["verdict"]`` says, at
each settling threshold, whether every sample settled by Tc and whether the settling time
depends on the initial error (Spearman rank correlation).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import hashlib
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from . import __version__
from .config import Config, RobotSpec, RunSpec, load_robot_spec
from .errors import ConfigError, ResultError, SimulationError
from .jsonutil import json_default
from .metrics import SETTLING_THRESHOLDS, by_joint, compute_metrics, first_time_below, performance_metrics, settled_by
from .runner import Scenario, build_scenario, run_one, write_json

__all__ = [
    "DEFAULT_BATCH",
    "DEFAULT_VELOCITY_BOX",
    "SweepTask",
    "add_sweep_parser",
    "cmd_sweep",
    "has_batch_law",
    "make_tasks",
    "run_chunk",
    "run_sample",
    "sample_state",
    "summarize",
    "sweep",
]

#: Half-width of the default initial-velocity box [rad/s].
DEFAULT_VELOCITY_BOX = 1.0
#: Samples per task by default when the run's controller has a batched law (see ``sweep``).
DEFAULT_BATCH = 64
#: How many worst cases ``sweep.json`` lists.
N_WORST = 5
#: Format version of sweep_meta.json / sweep_samples.jsonl.
FORMAT = 1

META_FILE = "sweep_meta.json"
SAMPLES_FILE = "sweep_samples.jsonl"
RESULT_FILE = "sweep.json"
HIST_FILE = "sweep_settling_hist.png"
SCATTER_FILE = "sweep_settling_vs_error.png"

_KEYS = tuple(f"{th:g}" for th in SETTLING_THRESHOLDS)  # ("0.01", "0.001")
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
    "saturation_fraction",
    "diverged",
    "t_fail",
    "reason",
    "sim_wall_s",
    "steps",
)


# ---------------------------------------------------------------------------------------------
# initial states and tasks


def sample_state(
    seed: int,
    index: int,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity_box: float | Sequence[float],
) -> tuple[np.ndarray, np.ndarray]:
    """Initial state of sample ``index``: a function of (seed, index) alone.

    Args:
        seed: sweep seed, integer ≥ 0.
        index: sample index, integer ≥ 0.
        lower, upper: joint limits, (n,) [rad].
        velocity_box: half-width of the velocity box, scalar or (n,) [rad/s]; 0 gives v0 = 0.

    Returns:
        q0 ~ U[lower, upper], (n,) [rad], and v0 ~ U[−v_box, v_box], (n,) [rad/s].
    """
    rng = np.random.default_rng([int(seed), int(index)])
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    q0 = rng.uniform(lower, upper)  # (n,) [rad]
    v0 = (
        np.asarray(velocity_box, dtype=float) * rng.uniform(-1.0, 1.0, lower.shape) + 0.0
    )  # (n,); +0.0: no −0.0
    return q0, v0


class SweepTask(NamedTuple):
    """One sample, as sent to a worker.

    ``scenario`` is the scenario the parent built once for the whole sweep (robot, model pair,
    sampled bounds, …; Pinocchio models pickle exactly, ~0.1 MB for Panda, sent once per chunk):
    a worker then loads no URDF and samples no bounds, and a remote worker needs no URDF on its
    disk. Without it (None) the worker builds the scenario from ``cfg`` and ``robot`` itself, once
    per ``key``.
    """

    cfg: Config
    robot: RobotSpec
    run_label: str
    index: int
    q0: tuple[float, ...]  # (n,) [rad]
    v0: tuple[float, ...]  # (n,) [rad/s]
    key: str  # digest of what the scenario depends on: the worker's cache key
    scenario: Scenario | None = None
    plant_seed: int | None = None  # --random-plants: the sample's plant is draw_plant(…, (plant_seed, index))


def _scenario_key(cfg: Config, spec: RobotSpec) -> str:
    d = cfg.to_dict()
    keys = ("model", "bounds", "trajectory", "disturbance", "saturation", "plant")
    data = {"robot": spec.to_dict(), **{k: d[k] for k in keys}}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _config_digest(cfg: Config) -> str:
    """What the results depend on: the whole config except where it was read from. Keys whose
    value is None (not given) are left out, so a new optional config key does not invalidate
    the sweeps already on disk."""
    d = _drop_none(cfg.to_dict())
    d.pop("source", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _drop_none(x):
    if isinstance(x, dict):
        return {k: _drop_none(v) for k, v in x.items() if v is not None}
    if isinstance(x, (list, tuple)):
        return [_drop_none(v) for v in x]
    return x


def make_tasks(
    cfg: Config,
    run: RunSpec,
    spec: RobotSpec,
    indices: Iterable[int],
    *,
    seed: int,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity_box: float | Sequence[float],
    scenario: Scenario | None = None,
    random_plants: bool = False,
) -> list[SweepTask]:
    """The tasks of the given sample indices (initial states from :func:`sample_state`), each
    carrying ``scenario`` when given (``build_scenario(cfg, spec)``, see :class:`SweepTask`)."""
    key = _scenario_key(cfg, spec)
    tasks = []
    for i in indices:
        q0, v0 = sample_state(seed, i, lower, upper, velocity_box)
        tasks.append(
            SweepTask(
                cfg, spec, run.label, int(i), tuple(q0.tolist()), tuple(v0.tolist()), key, scenario,
                seed if random_plants else None,
            )
        )
    return tasks


# ---------------------------------------------------------------------------------------------
# worker side

#: Scenarios used in this process, by :func:`_scenario_key` (a worker builds each at most once).
_SCENARIOS: dict[str, Scenario] = {}
_MAX_CACHED = 4


def _cached_scenario(task: SweepTask) -> Scenario:
    if task.scenario is not None:
        return task.scenario
    sc = _SCENARIOS.get(task.key)
    if sc is None:
        sc = build_scenario(task.cfg, task.robot)
        while len(_SCENARIOS) >= _MAX_CACHED:
            _SCENARIOS.pop(next(iter(_SCENARIOS)))
        _SCENARIOS[task.key] = sc
    return sc


def _task_run(task: SweepTask) -> tuple[Config, Scenario, RunSpec]:
    """The config, scenario and run that ``task`` is a sample of."""
    cfg = task.cfg
    return cfg, _cached_scenario(task), next(r for r in cfg.runs if r.label == task.run_label)


def run_sample(task: SweepTask) -> dict[str, Any]:
    """Run one sample and return its JSON-ready record (the function the executor calls for
    chunks of one sample; :func:`run_chunk` for larger ones).

    The record holds the initial state, the initial errors e(0) = q0 − q_d(0) and
    ė(0) = v0 − q̇_d(0) with their norms, the metrics of :func:`~rptc_pin.metrics.compute_metrics`
    and, for controllers that log χ (RPTC): V = Σ|χ_i| + ½|e|², the argument of exp(·) in
    eq. (23), at t = 0, and the times after which max_i |χ_i| (χ of eq. (21)) and V stay below
    each threshold (``chi_settling_time``, ``V_settling_time``; None = never).
    """
    cfg, sc, run = _task_run(task)
    draw = None
    if task.plant_seed is not None:  # its own true plant, friction and noise seed
        from .plant_draw import draw_plant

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
    rec = _record(task, sc, log)
    if draw is not None:
        rec["plant_draw"] = draw.describe()
    return rec


def run_chunk(tasks: Sequence[SweepTask]) -> list[dict[str, Any]]:
    """Run a chunk of samples of one sweep together and return their records, in order.

    A chunk of one is :func:`run_sample`; a larger one goes through
    :func:`rptc_pin.runner.run_batch` with one thread (the parallelism is across processes),
    whose samples equal their single runs to the last bit, so the records are those of
    :func:`run_sample` (only ``sim_wall_s`` differs: the batch's wall time divided by its size).
    """
    tasks = list(tasks)
    if len(tasks) == 1 or tasks[0].plant_seed is not None:  # one true plant per sample: run alone
        return [run_sample(t) for t in tasks]
    from .runner import run_batch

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
    return [_record(t, sc, log) for t, log in zip(tasks, logs, strict=True)]


def _label(run: RunSpec, task: SweepTask) -> str:
    return f"{run.label}[{task.index}]"


def _record(task: SweepTask, sc: Scenario, log) -> dict[str, Any]:
    """The JSON-ready record of sample ``task`` from its log (see :func:`run_sample`)."""
    cfg = task.cfg
    q0 = np.array(task.q0)
    v0 = np.array(task.v0)
    met = compute_metrics(log, cfg.t_ss)
    q_d0, v_d0, _ = sc.trajectory.evaluate(np.zeros(1))
    e0 = q0 - q_d0[0]  # (n,) [rad]
    ed0 = v0 - v_d0[0]  # (n,) [rad/s]
    rec: dict[str, Any] = {
        "index": task.index,
        "q0": list(task.q0),
        "v0": list(task.v0),
        "e0": e0.tolist(),
        "e_dot0": ed0.tolist(),
        "initial_error_norm": float(np.linalg.norm(e0)),
        "initial_velocity_error_norm": float(np.linalg.norm(ed0)),
        "initial_state_error_norm": float(math.sqrt(float(e0 @ e0 + ed0 @ ed0))),
    }
    rec.update({k: met[k] for k in _METRICS})
    perf = performance_metrics(log, cfg.t_ss)
    rec.update({k: perf[k] for k in ("iae", "energy", "torque_tv_rate_ss", "hf_power_share_ss")})
    chi = log.extras.get("chi")
    if chi is not None and len(chi):
        chi_j = np.abs(by_joint(chi))  # (n, T), see metrics.by_joint
        V = chi_j.sum(axis=0) + 0.5 * (by_joint(log.e) ** 2).sum(axis=0)  # (T,)
        chi_max = chi_j.max(axis=0)  # (T,)
        rec["V0"] = float(V[0])
        for name, x in (("chi_settling_time", chi_max), ("V_settling_time", V)):
            rec[name] = {
                k: (None if log.diverged else first_time_below(log.t, x, th))
                for k, th in zip(_KEYS, SETTLING_THRESHOLDS, strict=True)
            }
    else:
        rec["V0"] = None
        rec["chi_settling_time"] = {k: None for k in _KEYS}
        rec["V_settling_time"] = {k: None for k in _KEYS}
    return rec


def has_batch_law(controller: str) -> bool:
    """Whether the controller ``controller`` (a registered name or a plug-in spec) has a batched
    compiled law (:meth:`~rptc_pin.controllers.base.Controller.has_batched_law`): only then do
    chunks of more than one sample run faster than single runs."""
    from .controllers import controller_class

    try:
        cls = controller_class(controller)
    except ConfigError:
        return False
    return cls.has_batched_law()


# ---------------------------------------------------------------------------------------------
# results on disk


def _fsync_append(fh, rec: dict[str, Any]) -> None:
    fh.write(json.dumps(rec, default=json_default, allow_nan=True) + "\n")
    fh.flush()
    os.fsync(fh.fileno())


def _load_records(path: Path) -> dict[int, dict[str, Any]]:
    """Records already written; a torn last line (a crash mid-write) is dropped and the file
    rewritten without it, so new lines are never glued to half a record."""
    if not path.exists():
        return {}
    records: dict[int, dict[str, Any]] = {}
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    bad = 0
    for line in lines:
        try:
            rec = json.loads(line)
            i = int(rec["index"])
        except (ValueError, KeyError, TypeError):
            bad += 1
            continue
        if not line.endswith("\n"):  # complete JSON but no newline: keep it, fix the file
            bad += 1
        records.setdefault(i, rec)
    if bad:
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "w", encoding="utf-8") as fh:
            for rec in records.values():
                fh.write(json.dumps(rec) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    return records


def _check_header(out_dir: Path, header: dict[str, Any]) -> None:
    """Write DIR/sweep_meta.json, or check that the sweep already there has the same settings."""
    meta_path = out_dir / META_FILE
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ResultError(f"'{meta_path}' is not a sweep header: {exc}") from None
        keys = ("format", "run", "robot", "seed", "duration", "velocity_box", "q_box", "config_digest", "random_plants")
        for key in keys:
            if key == "q_box" and key not in old and header[key] is None:
                continue
            if old.get(key) == header[key]:
                continue
            if key == "config_digest":
                raise ResultError(
                    f"'{out_dir}' holds a sweep of another version of config "
                    f"{old.get('config')!r}; "
                    "rerun with the same config to resume, or choose another --out"
                )
            raise ResultError(
                f"'{out_dir}' holds a sweep with {key} = {old.get(key)!r}, "
                f"this one has {header[key]!r}; rerun with the same settings to resume, "
                "or choose another --out"
            )
        return
    if out_dir.exists() and any(p.name != META_FILE + ".tmp" for p in out_dir.iterdir()):
        raise ResultError(
            f"'{out_dir}' already holds other results (no {META_FILE}); choose another --out"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(meta_path, header)


# ---------------------------------------------------------------------------------------------
# summary


def _nan(x) -> float:
    return float("nan") if x is None else float(x)


def _stats(x: np.ndarray) -> dict[str, float | None]:
    if x.size == 0:
        return {"min": None, "median": None, "mean": None, "p95": None, "max": None, "std": None}
    return {
        "min": float(np.min(x)),
        "median": float(np.median(x)),
        "mean": float(np.mean(x)),
        "p95": float(np.percentile(x, 95)),
        "max": float(np.max(x)),
        "std": float(np.std(x)),
    }


def _correlation(x: np.ndarray, y: np.ndarray) -> dict[str, float | int | None]:
    """Pearson r and Spearman ρ (with p-values) of finite pairs; None when undefined."""
    import warnings

    from scipy import stats

    m = np.isfinite(x) & np.isfinite(y)
    x, y = x[m], y[m]
    out: dict[str, float | int | None] = {
        "n": int(m.sum()),
        "pearson_r": None,
        "pearson_p": None,
        "spearman_rho": None,
        "spearman_p": None,
    }
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pr = stats.pearsonr(x, y)
        sr = stats.spearmanr(x, y)
    out.update(
        {
            "pearson_r": float(pr[0]),
            "pearson_p": float(pr[1]),
            "spearman_rho": float(sr[0]),
            "spearman_p": float(sr[1]),
        }
    )
    return out


def _worst_key(rec: dict[str, Any]):
    ts = [_nan(rec["settling_time"][k]) for k in reversed(_KEYS)]  # finest threshold first
    return (
        not rec["diverged"],
        *(-(t if math.isfinite(t) else math.inf) for t in ts),
        rec["index"],
    )


def _worst_entry(rec: dict[str, Any]) -> dict[str, Any]:
    keys = (
        "index",
        "q0",
        "v0",
        "initial_error_norm",
        "initial_velocity_error_norm",
        "V0",
        "settling_time",
        "chi_settling_time",
        "V_settling_time",
        "diverged",
        "t_fail",
        "reason",
        "max_abs_torque",
    )
    return {k: rec.get(k) for k in keys}


def summarize(records: Sequence[dict[str, Any]], *, tc: float | None) -> dict[str, Any]:
    """Sweep-wide statistics of per-sample records (sorted by index or not).

    A sample that diverged or never settled counts as *not* settled by Tc. Settling-time
    statistics are over the settled samples; correlations are over the settled samples too.
    """
    recs = sorted(records, key=lambda r: r["index"])
    n = len(recs)
    e_norm = np.array([r["initial_error_norm"] for r in recs])
    s_norm = np.array([r["initial_state_error_norm"] for r in recs])
    v0_lyap = np.array([_nan(r.get("V0")) for r in recs])
    out: dict[str, Any] = {
        "n_samples": n,
        "Tc": tc,
        "fraction_settled_by_Tc": {},
        "fraction_settled": {},
        "settling_time_stats": {},
        "correlation": {},
        "chi_settling_time_stats": {},
        "V_settling_time_stats": {},
    }
    for k in _KEYS:
        ts = np.array([_nan(r["settling_time"][k]) for r in recs])  # (N,) [s], NaN = never
        settled = np.isfinite(ts)
        out["fraction_settled"][k] = float(np.mean(settled)) if n else None
        out["fraction_settled_by_Tc"][k] = _fraction_by(tc, [r["settling_time"][k] for r in recs])
        out["settling_time_stats"][k] = {
            "settled": int(settled.sum()),
            "never": int(n - settled.sum()),
            **_stats(ts[settled]),
        }
        out["correlation"][k] = {
            "initial_error_norm": _correlation(e_norm, ts),
            "initial_state_error_norm": _correlation(s_norm, ts),
            "V0": _correlation(v0_lyap, ts),
        }
        for name in ("chi_settling_time", "V_settling_time"):
            x = np.array([_nan(r.get(name, {}).get(k)) for r in recs])
            ok = np.isfinite(x)
            out[f"{name}_stats"][k] = {
                "settled": int(ok.sum()),
                "fraction_by_Tc": _fraction_by(tc, [r.get(name, {}).get(k) for r in recs]),
                **_stats(x[ok]),
                "correlation_initial_error_norm": _correlation(e_norm, x),
            }
    div = [r for r in recs if r["diverged"]]
    reasons: dict[str, int] = {}
    for r in div:
        head = r["reason"].split(":")[0]
        reasons[head] = reasons.get(head, 0) + 1
    out["diverged"] = {
        "count": len(div),
        "fraction": len(div) / n if n else None,
        "indices": [r["index"] for r in div],
        "reasons": reasons,
        "max_initial_error_norm_not_diverged": float(
            np.max(e_norm[[not r["diverged"] for r in recs]])
        )
        if n > len(div)
        else None,
        "min_initial_error_norm_diverged": min(r["initial_error_norm"] for r in div)
        if div
        else None,
    }
    out["initial_error_norm_range"] = [float(e_norm.min()), float(e_norm.max())] if n else None
    out["worst_cases"] = [_worst_entry(r) for r in sorted(recs, key=_worst_key)[:N_WORST]]
    out["verdict"] = _verdict(out)
    return out


def _fraction_by(tc: float | None, times: Sequence[float | None]) -> float | None:
    """Fraction of the settling times settled by Tc (:func:`~rptc_pin.metrics.settled_by`)."""
    flags = [settled_by(ts, tc) for ts in times]
    return None if not flags or tc is None else sum(flags) / len(flags)


def _tc_of(records: Sequence[dict[str, Any]]) -> float | None:
    """The predefined time the samples were judged against: the runs' ``meta["Tc"]``."""
    return next((r["Tc"] for r in records if r.get("Tc") is not None), None)


def _verdict(s: dict[str, Any]) -> dict[str, Any]:
    """The predefined-time verdict at each threshold, in numbers and one sentence."""
    tc = s["Tc"]
    n = s["n_samples"]
    v: dict[str, Any] = {}
    for k in _KEYS:
        st = s["settling_time_stats"][k]
        frac = s["fraction_settled_by_Tc"][k]
        corr = s["correlation"][k]["initial_error_norm"]
        rho, p = corr["spearman_rho"], corr["spearman_p"]
        below = tc is not None and frac == 1.0
        dependent = rho is not None and p is not None and p < 0.01 and abs(rho) >= 0.3
        if tc is None:
            bound = "no Tc for this controller"
        elif below:
            bound = f"all {n} samples settled by Tc = {tc:g} s (max {st['max']:.3f} s)"
        else:
            late = st["settled"] - round(frac * n)
            bound = (
                f"{round(frac * n)}/{n} settled by Tc = {tc:g} s ({late} later, "
                f"{st['never']} never, of which {s['diverged']['count']} diverged)"
            )
        dep = (
            "no rank correlation measurable"
            if rho is None
            else f"Spearman ρ = {rho:.2f} with ‖e(0)‖ (p = {p:.2g}): "
            + (
                "depends on the initial state"
                if dependent
                else "no significant dependence on the initial state"
            )
        )
        cs = s["chi_settling_time_stats"][k]
        chi_frac = cs["fraction_by_Tc"]
        chi_txt = (
            ""
            if chi_frac is None or not cs["settled"]
            else f"; max|χ_i| below {float(k):g} by Tc in {round(chi_frac * n)}/{n} "
            f"(max {cs['max']:.3f} s)"
        )
        v[k] = {
            "bound_holds": bool(below),
            "chi_bound_holds": chi_frac == 1.0,
            "chi_max_settling_time": cs["max"],
            "depends_on_initial_error": bool(dependent),
            "max_settling_time": st["max"],
            "median_settling_time": st["median"],
            "spread": None if st["max"] is None else st["max"] - st["min"],
            "spearman_rho": rho,
            "summary": f"{float(k):g} rad: {bound}; {dep}{chi_txt}",
        }
    return v


# ---------------------------------------------------------------------------------------------
# figures


def save_sweep_figures(
    records: Sequence[dict[str, Any]],
    out_dir: Path,
    *,
    tc: float | None,
    duration: float,
    title: str = "",
) -> list[Path]:
    """Write DIR/sweep_settling_hist.png (both thresholds, against Tc) and
    DIR/sweep_settling_vs_error.png (against the initial error norm); return their paths."""
    import matplotlib.pyplot as plt

    from .plots import histogram_settling

    out_dir = Path(out_dir)
    recs = sorted(records, key=lambda r: r["index"])
    written = []
    fig, axes = plt.subplots(1, len(_KEYS), figsize=(6 * len(_KEYS), 3.8), squeeze=False)
    for ax, k, th in zip(axes[0], _KEYS, SETTLING_THRESHOLDS, strict=True):
        ts = np.array([_nan(r["settling_time"][k]) for r in recs])
        histogram_settling(ts, tc, th, ax=ax)
        finite = ts[np.isfinite(ts)]
        ax.set_xlim(0.0, 1.1 * max(float(finite.max()) if finite.size else duration, tc or 0.0))
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = out_dir / HIST_FILE
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    x = np.array([r["initial_error_norm"] for r in recs])
    markers = {"0.01": "o", "0.001": "s"}
    for c, k in enumerate(_KEYS):
        ts = np.array([_nan(r["settling_time"][k]) for r in recs])
        ok = np.isfinite(ts)
        ax.scatter(
            x[ok],
            ts[ok],
            s=14,
            marker=markers.get(k, "o"),
            color=f"C{c}",
            alpha=0.7,
            label=f"to {float(k):g} rad",
        )
        if (~ok).any():
            ax.scatter(
                x[~ok],
                np.full((~ok).sum(), duration),
                marker="x",
                color=f"C{c}",
                label=f"never to {float(k):g} rad (at T = {duration:g} s)",
            )
    if tc:
        ax.axhline(tc, color="k", ls="--", lw=1.0, label=f"Tc = {tc:g} s")
    ax.set_xlabel("initial error norm ‖q0 − q_d(0)‖ [rad]")
    ax.set_ylabel("settling time [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    path = out_dir / SCATTER_FILE
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written


# ---------------------------------------------------------------------------------------------
# the sweep


def _pick_run(cfg: Config, run_label: str | None) -> RunSpec:
    if run_label is None:
        return cfg.runs[0]
    for r in cfg.runs:
        if r.label == run_label:
            return r
    raise ConfigError(
        f"config {cfg.name}: no run labelled {run_label!r} "
        f"(runs: {', '.join(r.label for r in cfg.runs)})"
    )


def _pick_robot(cfg: Config, run: RunSpec, robot: str | None) -> RobotSpec:
    specs = (run.robot,) if run.robot is not None else cfg.robots
    if robot is None:
        return specs[0]
    for s in specs:
        if s.name == robot or Path(s.name).stem == robot:
            return s
    raise ConfigError(
        f"run {run.label}: no robot {robot!r} (robots: {', '.join(s.name for s in specs)})"
    )


def _velocity_box(velocity_box, n: int, key: str = "velocity_box", unit: str = "rad/s") -> float | list[float]:
    vb = np.asarray(velocity_box, dtype=float)
    if vb.ndim > 1 or (vb.ndim == 1 and vb.shape != (n,)):
        raise ConfigError(f"{key} must be a number or {n} numbers [{unit}], got {velocity_box!r}")
    if not np.all(np.isfinite(vb)) or np.any(vb < 0):
        raise ConfigError(f"{key} must be finite and ≥ 0 [{unit}], got {velocity_box!r}")
    return float(vb) if vb.ndim == 0 else vb.tolist()


def _show_progress(progress: bool) -> bool:
    if not progress or os.environ.get("RPTC_HEADLESS", "") not in ("", "0"):
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _pool_context():
    """forkserver where available (no fork of a parent with threads, e.g. Dask's or tqdm's)."""
    methods = mp.get_all_start_methods()
    return mp.get_context("forkserver" if "forkserver" in methods else "spawn")


def _stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Stop a process pool now: terminate its workers (a chunk they were running is lost; every
    record of a completed chunk is already on disk) and wait for its manager thread, which then
    fails the chunks not started (BrokenProcessPool) and releases the queue's pipe.

    ``shutdown(wait=False)`` alone lets the workers finish the chunks already queued to them and
    the interpreter wait for that at exit (seconds after a Ctrl-C); cancelling the futures
    before terminating the workers makes Python 3.11's pool raise InvalidStateError in its
    thread; neither happens in this order."""
    terminate = getattr(pool, "terminate_workers", None)  # Python ≥ 3.14
    if terminate is not None:
        terminate()
    else:  # before 3.14 there is no public way to reach the workers
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            if proc.is_alive():
                proc.terminate()
    pool.shutdown(wait=True)


def _worker_init(controller: str) -> None:
    """Start-up of a process of the default pool: import the simulator and load the compiled
    kernels its chunks will call (numba's cache), which the first chunk would otherwise load
    inside the measured run. The pool is started before the parent builds the scenario, so this
    overlaps that build (``timing.pool_start_s`` in sweep.json).

    A worker ignores Ctrl-C (SIGINT): the terminal sends it to the whole process group, and the
    parent answers it by stopping the pool (:func:`_stop_pool`) after saving what completed."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        from ._simulate import load_kernels

        load_kernels()
        if controller == "rptc":
            from .controllers.rptc import load_batch_kernel

            load_batch_kernel()
    except Exception:  # noqa: BLE001 - only a warm-up: a real fault fails the first chunk, with its message
        # (raising here would break the pool and print the initializer's traceback instead)
        pass


def _worker_ready() -> int:
    return os.getpid()


def _chunks(tasks: Sequence[SweepTask], size: int) -> list[list[SweepTask]]:
    """Consecutive chunks of ``size`` tasks (the last one may be shorter)."""
    return [list(tasks[i : i + size]) for i in range(0, len(tasks), size)]


def _execute(
    chunks: list[list[SweepTask]],
    executor: cf.Executor | None,
    window: int,
    on_done: Callable[[dict[str, Any]], None],
    *,
    cancel: bool = True,
) -> None:
    """Run chunks of tasks (serially when executor is None), calling on_done for each record of
    a chunk as the chunk completes; keeps at most ``window`` chunks in flight. Every record that
    completed is passed to on_done before a failure is re-raised; the chunks still in flight
    are then cancelled, unless ``cancel`` is False (the caller stops the executor itself)."""
    if executor is None:
        for c in chunks:
            for rec in run_chunk(c):
                on_done(rec)
        return
    it = iter(chunks)
    pending: set[cf.Future] = set()

    def fill() -> None:
        while len(pending) < window:
            c = next(it, None)
            if c is None:
                return
            pending.add(executor.submit(run_chunk, c))

    fill()
    try:
        while pending:
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            error: BaseException | None = None
            for f in done:
                pending.discard(f)
                try:
                    recs = f.result()
                except BaseException as exc:  # noqa: BLE001 - re-raised below, after the others are saved
                    error = error or exc
                    continue
                for rec in recs:
                    on_done(rec)
            if error is not None:
                raise error
            fill()
    finally:
        if cancel:
            for f in pending:
                f.cancel()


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
    velocity_box: float | Sequence[float] = DEFAULT_VELOCITY_BOX,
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
    (:func:`rptc_pin.plant_draw.draw_plant` from (seed, index): inertias in the ``[model]``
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
        velocity_box: half-width of the uniform v0 box, scalar or (n,) [rad/s]; 0 → v0 = 0.
        q_box: half-width b of the q0 box around q_d(0), scalar or (n,) [rad]: q0 uniform in
            [q_d(0) − b, q_d(0) + b] ∩ joint limits; None: the whole joint limits.
        progress: show a tqdm bar when stderr is a terminal (never when RPTC_HEADLESS=1).
        plots: write the two figures.
        executor_name: how to describe ``executor`` in sweep.json (default its class name).
        echo: where to print notes (default stderr).
        batch: samples per task, stepped together by :func:`rptc_pin.runner.run_batch` (one
            thread per task); the samples still to do are cut into chunks of this size. Default:
            :data:`DEFAULT_BATCH` when the run's controller has a batched law (rptc, rptc_acc), else 1 (one
            :func:`~rptc_pin.runner.run_one` per task); with the default process pool and no
            explicit ``batch``, chunks are made smaller when there would be fewer chunks than
            processes. The per-sample records do not depend on it (but ``sim_wall_s``, which is
            the batch's wall time over its size), nor does resuming: a sample's record is
            written when its chunk completes, and a rerun re-chunks the samples left.

    Returns:
        The content of DIR/sweep.json.

    Raises:
        ConfigError: bad samples/seed/velocity box, unknown run or robot, unbounded limits.
        ResultError: ``out_dir`` holds other results or a sweep with other settings.
    """
    echo = echo or (lambda s: print(s, file=sys.stderr))
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError(f"samples must be an integer ≥ 1, got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be an integer ≥ 0, got {seed!r}")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ConfigError(f"workers must be an integer ≥ 1, got {workers!r}")
    if batch is not None and (isinstance(batch, bool) or not isinstance(batch, int) or batch < 1):
        raise ConfigError(f"batch must be an integer ≥ 1, got {batch!r}")
    if duration is not None:
        cfg = cfg.with_duration(duration)
    run = _pick_run(cfg, run_label)
    spec = _pick_robot(cfg, run, robot)
    rob = load_robot_spec(spec)
    lower, upper = np.asarray(rob.lower, dtype=float), np.asarray(rob.upper, dtype=float)
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise ConfigError(f"{rob.name}: joint limits must be finite to sample initial states")
    vb = _velocity_box(velocity_box, rob.n)
    qb = None if q_box is None else _velocity_box(q_box, rob.n, "q_box", "rad")
    if qb is not None:  # the box of initial errors around q_d(0), inside the joint limits
        from .trajectories import make_trajectory

        q_d0 = make_trajectory(cfg.trajectory.to_dict(), rob.lower, rob.upper).evaluate(np.zeros(1))[0][0]
        lower, upper = np.maximum(lower, q_d0 - np.asarray(qb)), np.minimum(upper, q_d0 + np.asarray(qb))
    out_dir = Path(out_dir)

    header = {
        "format": FORMAT,
        "rptc_pin_version": __version__,
        "config": cfg.name,
        "source": cfg.source,
        "config_digest": _config_digest(cfg),
        "run": run.label,
        "controller": run.controller,
        "robot": spec.name,
        "seed": seed,
        "duration": cfg.duration,
        "dt": cfg.dt,
        "t_ss": cfg.t_ss,
        "velocity_box": vb,
        "q_box": qb,
        "lower": lower.tolist(),
        "upper": upper.tolist(),
        "random_plants": True if random_plants else None,
    }
    _check_header(out_dir, header)
    samples_path = out_dir / SAMPLES_FILE
    done = _load_records(samples_path)
    for i, rec in done.items():
        q0, v0 = sample_state(seed, i, lower, upper, vb)
        if rec.get("q0") != q0.tolist() or rec.get("v0") != v0.tolist():
            raise ResultError(
                f"'{samples_path}': sample {i} does not start where seed {seed} puts it; "
                "the file was not written by this sweep"
            )
    todo = [i for i in range(samples) if i not in done]
    resumed = samples - len(todo)
    if resumed:
        echo(f"rptc-pin: resuming {out_dir}: {resumed}/{samples} samples already done")

    size = batch if batch is not None else (DEFAULT_BATCH if has_batch_law(run.controller) else 1)
    size = 1 if random_plants else size
    own_pool = None
    nproc = 1
    ready: list[cf.Future] = []
    t_start = time.perf_counter()
    if executor is None and len(todo) > 1 and (workers is None or workers > 1):
        nproc = min(workers or os.cpu_count() or 1, len(todo))
        if batch is None and size > 1:  # no fewer chunks than processes
            size = max(1, min(size, -(-len(todo) // nproc)))
        nproc = min(nproc, -(-len(todo) // size))
        if nproc > 1:
            # started now: the workers import and load their kernels while the scenario is built
            own_pool = cf.ProcessPoolExecutor(
                max_workers=nproc,
                mp_context=_pool_context(),
                initializer=_worker_init,
                initargs=(run.controller,),
            )
            ready = [own_pool.submit(_worker_ready) for _ in range(nproc)]
            executor_name = executor_name or f"ProcessPoolExecutor({nproc})"
    try:
        # the scenario (URDF, model pair, sampled bounds) once, here, for every worker (SweepTask)
        t_setup = time.perf_counter()
        scenario = build_scenario(cfg, spec) if todo else None
        setup_s = time.perf_counter() - t_setup
        for f in ready:
            f.result()  # a worker that cannot start fails here, before any chunk
    except BaseException as exc:
        if own_pool is not None:
            _stop_pool(own_pool)
        if isinstance(exc, cf.BrokenExecutor):
            raise SimulationError(f"a worker process of the sweep could not start: {exc}") from None
        raise
    pool_start_s = time.perf_counter() - t_start if ready else None
    tasks = make_tasks(
        cfg, run, spec, todo, seed=seed, lower=lower, upper=upper, velocity_box=vb, scenario=scenario,
        random_plants=random_plants,
    )
    chunks = _chunks(tasks, size)
    ex = executor if executor is not None else own_pool
    executor_name = executor_name or ("serial" if ex is None else type(ex).__name__)
    window = 4 * nproc if executor is None else 1024  # chunks in flight

    from tqdm.auto import tqdm

    bar = tqdm(
        total=samples,
        initial=resumed,
        desc=f"sweep {cfg.name}/{run.label}",
        unit="run",
        file=sys.stderr,
        disable=not _show_progress(progress),
        dynamic_ncols=True,
    )
    new: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    ok = False
    try:
        with open(samples_path, "a", encoding="utf-8") as fh:

            def on_done(rec: dict[str, Any]) -> None:
                _fsync_append(fh, rec)
                new.append(rec)
                done[rec["index"]] = rec
                bar.update(1)
                if rec["diverged"]:
                    bar.set_postfix_str(f"{sum(r['diverged'] for r in new)} diverged")

            try:
                _execute(chunks, ex, window, on_done, cancel=own_pool is None)
            except cf.BrokenExecutor as exc:
                raise SimulationError(
                    f"a worker process died during the sweep ({exc}; killed, out of memory?); "
                    f"the {len(new)} records it completed are kept in '{samples_path}': "
                    "run the same sweep again to resume"
                ) from None
        ok = True
    finally:
        wall = time.perf_counter() - t0
        bar.close()
        if own_pool is not None:
            if ok:
                own_pool.shutdown(wait=True)
            else:  # Ctrl-C or an error: what completed is on disk; the running chunks are lost
                _stop_pool(own_pool)

    recs = [done[i] for i in range(samples)]
    tc = _tc_of(recs)
    steps_now = sum(int(r["steps"] or 0) for r in new)
    sim_wall = sum(float(r["sim_wall_s"] or 0.0) for r in new)
    result: dict[str, Any] = {
        "sweep": {
            k: header[k]
            for k in (
                "config",
                "source",
                "config_digest",
                "run",
                "controller",
                "robot",
                "seed",
                "duration",
                "dt",
                "t_ss",
                "velocity_box",
                "q_box",
                "lower",
                "upper",
            )
        },
        "samples": recs,
        **summarize(recs, tc=tc),
        "traj_steps_per_s": steps_now / wall if new and wall > 0 else None,
        "timing": {
            "executor": executor_name,
            "samples_run": len(new),
            "samples_resumed": resumed,
            "batch": size,
            "chunks": len(chunks),
            "setup_s": setup_s,
            "pool_start_s": pool_start_s,
            "wall_s": wall,
            "total_s": time.perf_counter() - t_start,
            "steps": steps_now,
            "traj_steps_per_s": steps_now / wall if new and wall > 0 else None,
            "steps_per_s_per_worker": steps_now / sim_wall if sim_wall > 0 else None,
        },
    }
    write_json(out_dir / RESULT_FILE, result)
    if plots:
        save_sweep_figures(
            recs,
            out_dir,
            tc=tc,
            duration=cfg.duration,
            title=f"{cfg.name}/{run.label}: {samples} initial states, {_vbox_text(vb)}",
        )
    return result


# ---------------------------------------------------------------------------------------------
# command line


def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``rptc-pin sweep`` to an argparse sub-parser collection; returns the sub-parser."""
    sp = subparsers.add_parser(
        "sweep", help="run one run of a config from N random initial states (process pool or Dask)"
    )
    sp.add_argument(
        "target",
        metavar="CONFIG_OR_ROBOT",
        help="config.toml, a bundled config (paper_fig11, …) or a robot (name or URDF)",
    )
    sp.add_argument(
        "--samples", type=int, required=True, metavar="N", help="number of initial states"
    )
    sp.add_argument(
        "--run", default=None, metavar="LABEL", help="which run of the config (default the first)"
    )
    sp.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="W",
        help="processes of the local pool (default: all CPUs; 1 = serial in this process)",
    )
    sp.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on an existing Dask cluster, e.g. tcp://host:8786 (pip install rptc-pin[dask])",
    )
    sp.add_argument(
        "--duration", type=float, default=None, metavar="T", help="override the duration [s]"
    )
    sp.add_argument(
        "--seed", type=int, default=0, metavar="S", help="seed of the initial states (default 0)"
    )
    sp.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="result directory (default results/<config>-sweep-<run>/); rerun to resume",
    )
    sp.add_argument(
        "--velocity-box",
        type=float,
        default=DEFAULT_VELOCITY_BOX,
        metavar="V",
        help=f"v0 uniform in [-V, V] rad/s (default {DEFAULT_VELOCITY_BOX:g}; 0 = at rest)",
    )
    sp.add_argument(
        "--batch",
        type=int,
        default=None,
        metavar="B",
        help=f"samples stepped together per task (default {DEFAULT_BATCH} when the controller "
        "has a batched law, e.g. rptc, else 1; results do not depend on it)",
    )
    sp.add_argument(
        "--robot", default=None, metavar="NAME", help="which robot of a multi-robot config (default the first)"
    )
    sp.add_argument(
        "--random-plants",
        action="store_true",
        help="each sample also draws its own true plant ([model] uncertainty box), friction "
        "([plant] random_friction) and sensor-noise seed, recorded in its record",
    )
    sp.add_argument(
        "--q-box",
        type=float,
        default=None,
        metavar="B",
        help="q0 uniform in q_d(0) ± B rad, inside the joint limits (default: the whole limits)",
    )
    sp.add_argument("--no-plots", action="store_true", help="skip the figures")
    return sp


def _dask_executor(address: str):
    try:
        import distributed
    except ImportError:
        raise SimulationError(
            "--scheduler needs Dask's distributed: pip install rptc-pin[dask]"
        ) from None
    try:
        client = distributed.Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise SimulationError(f"cannot connect to the Dask scheduler at {address}: {exc}") from None
    return client, client.get_executor()


def _vbox_text(vb) -> str:
    if isinstance(vb, (int, float)):
        return "v0 = 0" if vb == 0 else f"|v0_i| ≤ {vb:g} rad/s"
    return f"|v0_i| ≤ {vb} rad/s"


def print_verdict(result: dict[str, Any]) -> None:
    """Print a short summary of a sweep: fractions settled by Tc, settling times, correlation."""
    s = result["sweep"]
    tc = result["Tc"]
    print(
        f"{s['config']}/{s['run']} on {s['robot']}: {result['n_samples']} initial states "
        f"(seed {s['seed']}, {_vbox_text(s['velocity_box'])}), T = {s['duration']:g} s"
        + (f", Tc = {tc:g} s" if tc is not None else "")
    )
    hdr = (
        f"{'':<6}{'threshold':>10}{'by Tc':>8}{'settled':>9}{'min':>8}{'median':>8}{'p95':>8}"
        f"{'max':>8}{'ρ(‖e0‖)':>9}"
    )
    print(hdr)
    print("-" * len(hdr))
    g = lambda x: "n/a" if x is None else f"{x:.3f}"  # noqa: E731
    pct = lambda x: "n/a" if x is None else f"{100 * x:.1f}%"  # noqa: E731
    n = result["n_samples"]
    for what in ("e", "χ"):
        for k in _KEYS:
            if what == "e":
                st = result["settling_time_stats"][k]
                by_tc = result["fraction_settled_by_Tc"][k]
                rho = result["correlation"][k]["initial_error_norm"]["spearman_rho"]
            else:
                st = result["chi_settling_time_stats"][k]
                if not st["settled"]:
                    continue
                by_tc = st["fraction_by_Tc"]
                rho = st["correlation_initial_error_norm"]["spearman_rho"]
            print(
                f"{what:<6}{float(k):>10g}{pct(by_tc):>8}{pct(st['settled'] / n if n else None):>9}"
                f"{g(st['min']):>8}{g(st['median']):>8}{g(st['p95']):>8}{g(st['max']):>8}"
                f"{'n/a' if rho is None else f'{rho:.2f}':>9}"
            )
    d = result["diverged"]
    if d["count"]:
        print(
            f"diverged: {d['count']} sample(s) {d['indices'][:10]}"
            f"{' …' if d['count'] > 10 else ''}: "
            + "; ".join(f"{n}× {r}" for r, n in d["reasons"].items())
        )
    for k in _KEYS:
        print("verdict  " + result["verdict"][k]["summary"])
    t = result["timing"]
    rate = t["traj_steps_per_s"]
    print(
        f"{t['samples_run']} run now, {t['samples_resumed']} resumed; {t['executor']}, "
        f"{t['wall_s']:.1f} s" + ("" if rate is None else f", {rate:.0f} trajectory steps/s")
        + ("" if t.get("total_s") is None else f" ({t['total_s']:.1f} s with the start-up)")
    )
    print(
        "settling times in s: max_i |e_i| [rad] (e) or max_i |χ_i| of eq. (21) (χ) below the "
        "threshold until the end; ρ: Spearman rank correlation with ‖e(0)‖"
    )


def cmd_sweep(args: argparse.Namespace) -> int:
    """``rptc-pin sweep``: resolve the config as ``run`` does, sweep, print the verdict."""
    from .cli import _resolve_config

    if args.samples < 1:
        raise ConfigError(f"samples must be an integer ≥ 1, got {args.samples}")
    cfg = _resolve_config(args.target, args.duration)
    run = _pick_run(cfg, args.run)
    out = (
        Path(args.out)
        if args.out is not None
        else Path("results") / f"{cfg.name}-sweep-{run.label}"
    )
    client = None
    executor = None
    name = None
    if args.scheduler:
        if args.workers is not None:
            print(
                "rptc-pin: note: --workers is ignored with --scheduler (the cluster has its own)",
                file=sys.stderr,
            )
        client, executor = _dask_executor(args.scheduler)
        name = f"dask {args.scheduler}"
    print(
        f"rptc-pin: sweep {cfg.name}/{run.label}: {args.samples} initial states → {out}",
        file=sys.stderr,
    )
    try:
        result = sweep(
            cfg,
            samples=args.samples,
            run_label=run.label,
            robot=args.robot,
            executor=executor,
            workers=args.workers,
            seed=args.seed,
            out_dir=out,
            velocity_box=args.velocity_box,
            q_box=args.q_box,
            plots=not args.no_plots,
            executor_name=name,
            batch=args.batch,
            random_plants=args.random_plants,
        )
    except KeyboardInterrupt:
        path = out / SAMPLES_FILE
        kept = 0
        if path.exists():
            with open(path, encoding="utf-8") as fh:
                kept = sum(1 for line in fh if line.endswith("\n"))  # whole lines: records kept
        print(
            f"rptc-pin: interrupted; {kept} finished sample(s) are kept in '{path}': "
            "run the same command again to resume",
            file=sys.stderr,
        )
        return 130
    finally:
        if client is not None:
            client.close()
    print_verdict(result)
    print(
        f"\nresults in {out}/ ({RESULT_FILE}, {SAMPLES_FILE}"
        + ("" if args.no_plots else f", {HIST_FILE}, {SCATTER_FILE}")
        + ")"
    )
    return 0

