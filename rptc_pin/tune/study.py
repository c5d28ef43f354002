"""``tune()``: an Optuna study of one run's parameters, each trial a Monte Carlo evaluation.

Data flow::

    config, run, robot → search space (space.py) and objectives (objective.py) → the study's
    settings and their fingerprint → lock DIR, open the study in its database (SQLite
    DIR/study.db, or any Optuna RDB URL) → scenario and workers, once (evaluate.py) → until N
    trials are done: ask → evaluate S samples chunk by chunk (report, prune) → constraints →
    tell → best feasible trial → held-out evaluation of it and of the shipped parameters on
    samples S … 5S − 1 → tune.json, tuned.toml, report.md, figures (outputs.py)

Reproducible and resumable: trial k (the k-th done, counting complete and pruned trials) is
sampled by a sampler seeded from (seed, k, trials running elsewhere: 0 in one process), so the
same command gives the same trials, and a
study stopped by SIGTERM or Ctrl-C resumes where it stopped when the command is run again: the
trial that was running is marked failed and its parameters are queued again, so it is neither
lost nor counted twice. A process killed outright (SIGKILL, a lost machine) leaves its trial
running; with the default database the next run repairs it the same way (DIR is locked: no
other process can be using it), on a shared database Optuna's heartbeat does after
:data:`GRACE_S` seconds.

Samplers: TPE (default with one objective), CMA-ES (``cmaes``) or, with several objectives,
NSGA-II. TPE and NSGA-II receive the constraints; CMA-ES cannot, so an infeasible trial is told
as pruned there (it ignores those) and counted as infeasible all the same. Pruning (one
objective): the median rule on the objective of the samples done so far, after every chunk,
against the feasible complete trials only (:func:`_worse_than_median`).
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import math
import os
import re
import sys
import threading
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import __version__
from ..errors import BoundsError, ConfigError, DivergenceError, ResultError
from ..scenario.config import Config, FrozenTable
from ..scenario.outdir import locked
from ..sweeps.plan import config_digest, pick_robot, pick_run
from .objective import (
    CONSTRAINTS,
    Objective,
    constraints,
    invalid_constraints,
    parse_objective,
)
from .space import Space, run_space
from .trials import best_trials, constraints_of, counts, feasible

if TYPE_CHECKING:
    from .evaluate import Evaluator

__all__ = ["GRACE_S", "HEARTBEAT_S", "SAMPLERS", "STUDY_FILE", "heldout_indices", "tune"]

STUDY_FILE = "study.db"
SAMPLERS = ("auto", "tpe", "cmaes", "nsga2")
HEARTBEAT_S = 30  # [s] a running trial's heartbeat in the database
GRACE_S = 120  # [s] a trial without heartbeat for this long is failed and retried (shared databases)
#: Random trials before TPE models the results (TPE's own default).
STARTUP_TRIALS = 10
#: Held-out samples per tuning sample (at least 4, as the issue asks).
HELDOUT_FACTOR = 4


def heldout_indices(samples: int, factor: int = HELDOUT_FACTOR) -> range:
    """The held-out samples: indices S … (1 + factor)·S − 1 of the same seed, never run while
    tuning (which uses 0 … S − 1); their initial states and plants are other draws."""
    return range(samples, samples + factor * samples)


def _optuna():
    try:
        import optuna
    except ImportError:
        raise ConfigError("rptc-pin tune needs Optuna: pip install rptc-pin[tune]") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _digest(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _check_counts(**checks) -> None:
    for name, (value, least) in checks.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ConfigError(f"{name} must be an integer ≥ {least}, got {value!r}")


def _sampler_kind(sampler: str, n_objectives: int) -> str:
    if sampler not in SAMPLERS:
        raise ConfigError(f"unknown sampler {sampler!r} (known: {', '.join(SAMPLERS)})")
    if sampler == "auto":
        return "tpe" if n_objectives == 1 else "nsga2"
    if sampler == "cmaes" and n_objectives > 1:
        raise ConfigError("CMA-ES optimises one objective; with several use the default (NSGA-II)")
    return sampler


def _record(trial, summary: dict[str, Any]) -> None:
    """A trial's summary (its constraints among them, :data:`CONSTRAINTS`) for us, and its
    constraints for the samplers, as the list Optuna reads from the system attribute
    ``"constraints"``: two writes (one per ``Trial.set_constraint`` would cost four reads more)."""
    trial.storage.set_trial_system_attr(trial._trial_id, "constraints", [float(c) for c in summary["constraint"]])
    trial.set_user_attr("summary", summary)


def _make_sampler(optuna, kind: str, seed: int, k: int, running: int, trials: int):
    """The sampler of the k-th trial done while ``running`` others run (0 in one process),
    seeded from (seed, k, running): the same trials serially, and other draws on machines that
    ask at once (module docstring)."""
    s = int(np.random.SeedSequence([seed, k, running]).generate_state(1)[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if kind == "tpe":
            return optuna.samplers.TPESampler(seed=s, multivariate=True, n_startup_trials=STARTUP_TRIALS)
        if kind == "cmaes":
            return optuna.samplers.CmaEsSampler(seed=s, n_startup_trials=1, warn_independent_sampling=False)
        pop = max(8, min(50, trials // 4))
        return optuna.samplers.NSGAIISampler(seed=s, population_size=pop)


def _open_study(optuna, url: str, name: str, objectives: list[Objective], settings: dict, prune: bool):
    """Create or load the study ``name`` in the database ``url`` (one line on any failure)."""
    try:
        with warnings.catch_warnings():  # the heartbeat's arguments are "experimental" since Optuna 2.8
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            storage = optuna.storages.RDBStorage(
                url, heartbeat_interval=HEARTBEAT_S, grace_period=GRACE_S,
                heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=3),
            )  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - sqlalchemy's parse/connect/driver errors, one line each
        msg = " ".join(str(exc).split())[:300] or type(exc).__name__
        raise ResultError(
            f"cannot open the study database {_masked(url)!r}: {type(exc).__name__}: {_masked(msg)}"
        ) from None
    if url.startswith("sqlite"):
        _fast_sqlite(storage)
    study = optuna.create_study(storage=storage, study_name=name, load_if_exists=True,
                                pruner=optuna.pruners.NopPruner(),  # the rule is ours: _worse_than_median
                                directions=[o.direction for o in objectives])  # fmt: skip
    stored = study.user_attrs.get("settings")
    if stored is None:
        study.set_user_attr("settings", settings)
    elif stored != json.loads(json.dumps(settings)):
        raise ResultError(f"study {name!r} in {url!r} was made with other settings")
    return study, storage


def _fast_sqlite(storage) -> None:
    """Write-ahead logging without a sync per commit (a crash of the process loses nothing; a
    power cut may lose the last trials, never corrupt the file): each of a trial's writes then
    costs about half."""
    from sqlalchemy import event

    @event.listens_for(storage.engine, "connect")
    def _pragmas(conn, _record) -> None:
        cur = conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=NORMAL")
        cur.close()

    storage.engine.dispose()  # the connections opened so far: reopened with the pragmas


def _masked(text: str) -> str:
    """A database URL (or a message quoting one) without its password."""
    return re.sub(r"(://[^:/@\s]*):[^@\s]*@", r"\1:***@", text)


def _done(optuna, study) -> int:
    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    return len(study.get_trials(deepcopy=False, states=states))


def _retry(optuna, study, storage, trial) -> None:
    """Mark a trial that did not finish failed and queue its parameters again."""
    storage.set_trial_state_values(trial._trial_id, state=optuna.trial.TrialState.FAIL)
    if trial.params:
        study.enqueue_trial(dict(trial.params), user_attrs={"retry_of": trial.number}, skip_if_exists=False)


def _repair_running(optuna, study, storage) -> int:
    """Trials left running by a killed process (the default database only: DIR is locked)."""
    stale = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))
    for t in stale:
        _retry(optuna, study, storage, t)
    return len(stale)


class _Stop(Exception):
    """A sample failed: the trial is infeasible, its other samples need not run."""


def _heartbeat(storage, trial_id: int, stop: threading.Event) -> None:
    while not stop.wait(HEARTBEAT_S):
        try:
            storage.record_heartbeat(trial_id)
        except Exception:  # noqa: BLE001 - a missed heartbeat only risks a retry of this trial
            pass


def _summary(objectives: list[Objective], records: list[dict[str, Any]]) -> dict[str, Any]:
    """What a trial's (or a held-out set's) samples say, beside the objectives."""
    from .objective import METRICS

    sat = [float(r.get("saturation_fraction") or 0.0) for r in records]
    rms = [METRICS["rms_ss"].of(r) for r in records]
    meets = [bool((r.get("verdict") or {}).get("meets_target")) for r in records]
    cons = constraints(records)

    def excursion(kind: str) -> float:  # the worst, over the samples, beyond a limit [rad] / [rad/s]
        return max((float(((r.get("limits") or {}).get(kind) or {}).get("worst_excursion") or 0.0)
                    for r in records), default=0.0)  # fmt: skip

    return {
        "samples": len(records),
        "values": [o.value(records) for o in objectives],
        "constraint": cons,
        "feasible": all(c <= 0 for c in cons),
        "failed": int(cons[1]),
        "saturation_mean": float(np.mean(sat)) if sat else None,
        "saturation_max": float(np.max(sat)) if sat else None,
        "rms_ss_q90": Objective("rms_ss:q90", "rms_ss", "q90", 90.0).value(records),
        "rms_ss_max": max((x for x in rms if x is not None), default=None),
        "meets_target": float(np.mean(meets)) if meets else None,
        "position_excursion": excursion("position"),
        "velocity_excursion": excursion("velocity"),
    }


#: Feasible complete trials needed before any trial is pruned.
PRUNE_STARTUP = 5


def _worse_than_median(optuna, study, objective: Objective, step: int, value: float) -> bool:
    """The median rule against the *feasible* complete trials only: a trial is pruned when the
    objective of its first ``step`` samples is worse than the median, at that step, of the
    feasible complete trials (at least :data:`PRUNE_STARTUP` of them). Optuna's MedianPruner
    would also count the infeasible trials, whose small errors (high gains that saturate or
    leave the limits) would prune the feasible ones."""
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    ref = [t.intermediate_values[step] for t in done if step in t.intermediate_values and feasible(t)]
    if len(ref) < PRUNE_STARTUP:
        return False
    med = float(np.median(ref))
    return value > med if objective.direction == "minimize" else value < med


def _run_trial(optuna, study, storage, trial, ev: Evaluator, objectives, train: range, kind: str, prune: bool):
    """Evaluate one asked trial and tell the study; returns the frozen trial."""
    TS = optuna.trial.TrialState
    try:
        prepared = ev.prepare(dict(trial.params))
    except (ConfigError, BoundsError, DivergenceError) as exc:  # the law rejects them: infeasible, nothing runs
        _record(trial, {"constraint": invalid_constraints(), "feasible": False, "invalid": str(exc)})
        if kind == "cmaes":
            return study.tell(trial, state=TS.PRUNED)
        return study.tell(trial, [math.inf] * len(objectives))
    last: list[dict[str, Any]] = []
    can_prune = prune and len(objectives) == 1

    def on_chunk(recs: list[dict[str, Any]]) -> None:
        last[:] = recs
        if constraints(recs)[1] > 0:
            raise _Stop
        if can_prune and len(recs) < len(train):
            v = objectives[0].value(recs)
            if v is not None:
                trial.report(v, len(recs))
                if _worse_than_median(optuna, study, objectives[0], len(recs), v):
                    raise optuna.TrialPruned

    stop = threading.Event()
    storage.record_heartbeat(trial._trial_id)  # at once: a trial without one is never found stale
    beat = threading.Thread(target=_heartbeat, args=(storage, trial._trial_id, stop), daemon=True)
    beat.start()
    pruned = False
    try:
        records = ev.evaluate(prepared, train, on_chunk)
    except _Stop:
        records = list(last)
    except optuna.TrialPruned:
        records, pruned = list(last), True
    finally:
        stop.set()
    summ = _summary(objectives, records)
    _record(trial, summ)
    if pruned and summ["feasible"]:
        return study.tell(trial, state=TS.PRUNED)
    if not summ["feasible"] and kind == "cmaes":
        return study.tell(trial, state=TS.PRUNED)
    values = [math.inf if v is None else v for v in summ["values"]]
    if not summ["feasible"]:
        values = [math.inf if o.direction == "minimize" else -math.inf for o in objectives]
    return study.tell(trial, values)


def _show_progress(progress: bool) -> bool:
    if not progress or os.environ.get("RPTC_HEADLESS", "") not in ("", "0"):
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _optimize(optuna, study, storage, ev, objectives, space: Space, trials: int, kind: str, seed: int,
              prune: bool, train: range, progress: bool) -> None:  # fmt: skip
    """Ask, evaluate and tell until ``trials`` trials are done (complete or pruned)."""
    from tqdm.auto import tqdm

    dists = {k: optuna.distributions.FloatDistribution(r.low, r.high, log=r.log) for k, r in space.items()}
    done = _done(optuna, study)
    bar = tqdm(total=trials, initial=min(done, trials), desc=f"tune {ev.cfg.name}/{ev.run.label}", unit="trial",
               file=sys.stderr, disable=not _show_progress(progress), dynamic_ncols=True)  # fmt: skip
    try:
        while done < trials:
            with warnings.catch_warnings():  # heartbeats with ask/tell, and the stale-trial check, are ours
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                warnings.filterwarnings("ignore", "Heartbeat of storage", UserWarning)
                optuna.storages.fail_stale_trials(study)
                running = sum(t.state == optuna.trial.TrialState.RUNNING for t in study.get_trials(deepcopy=False))
                study.sampler = _make_sampler(optuna, kind, seed, done, running, trials)
                trial = study.ask(dists)
            try:
                with warnings.catch_warnings():  # CMA-ES ignores constraints by design (module docstring)
                    warnings.filterwarnings("ignore", "Constraints have been set, but CmaEsSampler", UserWarning)
                    _run_trial(optuna, study, storage, trial, ev, objectives, train, kind, prune)
            except BaseException:  # Ctrl-C, SIGTERM, a worker lost: this trial runs again next time
                frozen = storage.get_trial(trial._trial_id)
                if frozen.state == optuna.trial.TrialState.RUNNING:
                    _retry(optuna, study, storage, frozen)
                raise
            done = _done(optuna, study)
            bar.update(min(done, trials) - bar.n)
            best = best_trials(optuna, study, objectives)[0] if not bar.disable else None
            if best is not None:
                bar.set_postfix_str(f"best {objectives[0].name} {best.values[0]:.4g} (trial {best.number})")
    finally:
        bar.close()


def tune(
    cfg: Config,
    *,
    trials: int,
    samples: int,
    out_dir: str | Path,
    run_label: str | None = None,
    robot: str | None = None,
    space: Sequence[str] = (),
    objectives: Sequence[str] | None = None,
    random_plants: bool = False,
    seed: int = 0,
    storage: str | None = None,
    executor: cf.Executor | None = None,
    workers: int | None = None,
    executor_name: str | None = None,
    sampler: str = "auto",
    prune: bool = True,
    q_box: float | Sequence[float] | None = None,
    velocity_box: float | Sequence[float] | None = None,
    progress: bool = True,
    plots: bool = True,
    echo=None,
) -> dict[str, Any]:
    """Tune the parameters of one run of ``cfg``; write the outputs into ``out_dir`` and return
    the content of tune.json.

    Args:
        cfg: the validated config (its duration is the trials' duration).
        trials: trials to have done (complete or pruned; infeasible ones count); a study that
            has them already only re-runs the held-out evaluation and rewrites the outputs.
        samples: S, samples per trial (initial states 0 … S − 1 of ``seed``).
        out_dir: DIR: the outputs and, without ``storage``, the study's SQLite database.
        run_label, robot: the run tuned (default the first) and its robot (default its first).
        space: ``LABEL.KEY=LO:HI[:log]`` overrides of the search space (:mod:`.space`).
        objectives: ``METRIC:AGGREGATE`` names (:mod:`.objective`); several → NSGA-II.
        random_plants: every sample on its own true plant (:mod:`rptc_pin.plant.draw`).
        seed: seed of the samples and of the samplers.
        storage: an Optuna RDB URL (default ``sqlite:///DIR/study.db``).
        executor, workers: where the samples run (see :class:`.evaluate.Evaluator`).
        executor_name: how to describe ``executor`` in tune.json.
        sampler: ``auto`` (TPE, or NSGA-II with several objectives), ``tpe``, ``cmaes``, ``nsga2``.
        prune: prune unpromising trials on their partial samples (one objective).
        q_box, velocity_box: the boxes the initial states are drawn in, as for a sweep
            (:class:`.evaluate.Evaluator`; default the whole joint limits and the sweep's v0 box).
        progress: a progress bar on a terminal.
        plots: write the figures.
        echo: where to print notes (default stderr).

    Raises:
        ConfigError: bad counts, run, space, objective or sampler.
        ResultError: DIR in use or unwritable; the database cannot be opened or holds this
            study with other settings.
        KeyboardInterrupt: Ctrl-C or SIGTERM (the trials done are in the database).
    """
    _check_counts(trials=(trials, 1), samples=(samples, 1), seed=(seed, 0))
    if workers is not None:
        _check_counts(workers=(workers, 1))
    echo = echo or (lambda s: print(s, file=sys.stderr))
    run = pick_run(cfg, run_label)
    spec = pick_robot(cfg, run, robot)
    sp = run_space(cfg, run, space)
    objs = [parse_objective(o) for o in (objectives or [None])]
    if len({o.name for o in objs}) != len(objs):
        raise ConfigError(f"an objective is given twice: {', '.join(o.name for o in objs)}")
    kind = _sampler_kind(sampler, len(objs))
    optuna = _optuna()
    out_dir = Path(out_dir)
    settings = {
        "config_digest": config_digest(_without_tune(cfg)),
        "run": run.label,
        "robot": spec.to_dict(),
        "space": {k: r.to_list() for k, r in sp.items()},
        "objectives": [o.name for o in objs],
        "samples": samples,
        "seed": seed,
        "random_plants": bool(random_plants),
        "sampler": kind,
        "prune": bool(prune),
    }
    if q_box is not None:
        settings["q_box"] = q_box
    if velocity_box is not None:
        settings["velocity_box"] = velocity_box
    name = f"{cfg.name}.{run.label}.{_digest(settings)}"
    train = range(samples)
    from .evaluate import Evaluator
    from .outputs import write_outputs

    with locked(out_dir):
        url = storage or f"sqlite:///{(out_dir / STUDY_FILE).resolve()}"
        study, store = _open_study(optuna, url, name, objs, settings, prune)
        if storage is None:
            repaired = _repair_running(optuna, study, store)
            if repaired:
                echo(f"rptc-pin: {repaired} trial(s) left running by a killed run are queued again")
        done = _done(optuna, study)
        echo(
            f"rptc-pin: tune {cfg.name}/{run.label} on {spec.name}: {trials} trials × {samples} samples, "
            f"{', '.join(o.name for o in objs)}, {kind} → {out_dir}" + (f" (resuming: {done} done)" if done else "")
        )
        with Evaluator(cfg, run, spec, seed=seed, random_plants=random_plants, executor=executor,
                       workers=workers, q_box=q_box, velocity_box=velocity_box) as ev:  # fmt: skip
            _optimize(optuna, study, store, ev, objs, sp, trials, kind, seed, prune, train, progress)
            best, front = best_trials(optuna, study, objs)
            held = heldout_indices(samples)
            heldout = {"default": _summary(objs, ev.evaluate(ev.prepare({}), held))}
            if best is not None:
                heldout["tuned"] = _summary(objs, ev.evaluate(ev.prepare(dict(best.params)), held))
            result = {
                **_describe(cfg, run, spec, settings, objs, trials),
                "least_infeasible": _least_infeasible(optuna, study) if best is None else None,
                "trials": counts(optuna, study),
                "heldout_samples": len(held),
                "velocity_box": ev.velocity_box,
                "storage": _masked(url) if storage is not None else STUDY_FILE,
                "study_name": name,
                "executor": executor_name or ("serial" if ev.executor is None else type(ev.executor).__name__),
                "best_trial": None if best is None else best.number,
                "best_params": None if best is None else dict(best.params),
                "default_params": _shipped(run, ev.robot_name, sp),
                "train_value": None if best is None else _one(best.values),
                "heldout_value": None if best is None else _one(heldout["tuned"]["values"]),
                "default_heldout_value": _one(heldout["default"]["values"]),
                "heldout": heldout,
                "pareto_front": None if len(objs) == 1 else [
                    {"trial": t.number, "values": list(t.values), "params": dict(t.params)} for t in front
                ],
            }  # fmt: skip
            write_outputs(out_dir, result, study=study, optuna=optuna, objectives=objs, evaluator=ev,
                          best=best, heldout_index=held[0], plots=plots)  # fmt: skip
    return result


def _describe(cfg: Config, run, spec, settings: dict[str, Any], objs: list[Objective], trials: int) -> dict[str, Any]:
    """The head of tune.json: what was tuned, how, against what."""
    one = len(objs) == 1
    return {
        "format": "rptc-pin tune 1",
        "rptc_pin_version": __version__,
        "config": cfg.name,
        "source": cfg.source,
        "run": run.label,
        "controller": run.controller,
        "robot": spec.name,
        "objective": objs[0].name if one else [o.name for o in objs],
        "direction": objs[0].direction if one else [o.direction for o in objs],
        "constraints": list(CONSTRAINTS),
        "space": settings["space"],
        "sampler": settings["sampler"],
        "trials_requested": trials,
        "samples": settings["samples"],
        "seed": settings["seed"],
        "random_plants": settings["random_plants"],
        "q_box": settings.get("q_box"),
        "duration": cfg.duration,
    }


def _least_infeasible(optuna, study) -> dict[str, Any] | None:
    """Without a feasible trial: the one that violates its constraints least (their positive
    parts summed), with what it violates, so that a report can say why."""
    TS = optuna.trial.TrialState
    cands = [t for t in study.get_trials(deepcopy=False, states=(TS.COMPLETE, TS.PRUNED))
             if (t.user_attrs.get("summary") or {}).get("samples") and not feasible(t)]  # fmt: skip
    if not cands:
        return None
    t = min(cands, key=lambda t: (sum(max(c, 0.0) for c in constraints_of(t)), t.number))
    summ = t.user_attrs["summary"]
    keys = ("samples", "failed", "saturation_mean", "position_excursion", "velocity_excursion", "rms_ss_q90")
    return {"trial": t.number, "params": dict(t.params), "constraints": dict(zip(CONSTRAINTS, constraints_of(t),
            strict=True)), **{k: summ.get(k) for k in keys}}  # fmt: skip


def _shipped(run, robot_name: str, space: Space) -> dict[str, Any]:
    """The run's own value of each searched parameter (the law's default where the config gives none)."""
    import dataclasses

    from ..controllers import controller_class

    given = run.params_for(robot_name)
    defaults = {f.name: f.default for f in dataclasses.fields(controller_class(run.controller).Params)}
    return {k: given.get(k, defaults.get(k)) for k in space}


def _one(values):
    values = list(values)
    return values[0] if len(values) == 1 else values


def _without_tune(cfg: Config) -> Config:
    import dataclasses

    return dataclasses.replace(cfg, tune=FrozenTable())
