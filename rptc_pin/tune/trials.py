"""Reading a study's finished trials: their constraints, the best feasible ones, the counts.

A trial's constraint values live in its ``summary`` user attribute (:mod:`rptc_pin.tune.study`
writes it, with the values Optuna's samplers read); a trial without one is infeasible.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .objective import Objective, invalid_constraints

__all__ = ["best_trials", "constraints_of", "counts", "feasible"]


def constraints_of(t) -> list[float]:
    """The constraint values of a finished trial (a trial without a summary: infeasible)."""
    return (t.user_attrs.get("summary") or {}).get("constraint") or invalid_constraints()


def feasible(t) -> bool:
    """All of a trial's constraint values are ≤ 0."""
    return all(c <= 0 for c in constraints_of(t))


def best_trials(optuna, study, objectives: list[Objective]) -> tuple[Any, list[Any]]:
    """The best feasible complete trial and the feasible Pareto front (one trial for one
    objective); with several objectives the best is the front's best on the first. (None, [])
    when no trial is feasible."""
    trials = [t for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
              if feasible(t) and all(math.isfinite(v) for v in t.values)]  # fmt: skip
    if not trials:
        return None, []
    sign = np.array([1.0 if o.direction == "minimize" else -1.0 for o in objectives])
    if len(objectives) == 1:
        best = min(trials, key=lambda t: (sign[0] * t.values[0], t.number))
        return best, [best]
    key = {t.number: sign * np.asarray(t.values, dtype=float) for t in trials}
    front = [t for t in trials
             if not any(np.all(key[u.number] <= key[t.number]) and np.any(key[u.number] < key[t.number])
                        for u in trials)]  # fmt: skip
    best = min(front, key=lambda t: (key[t.number][0], t.number))
    return best, sorted(front, key=lambda t: key[t.number][0])


def counts(optuna, study) -> dict[str, int]:
    """Trials by outcome: complete (feasible), pruned, infeasible, failed (interrupted, retried)."""
    TS = optuna.trial.TrialState
    out = {"complete": 0, "pruned": 0, "infeasible": 0, "failed": 0}
    for t in study.get_trials(deepcopy=False):
        if t.state == TS.FAIL:
            out["failed"] += 1
        elif t.state in (TS.COMPLETE, TS.PRUNED):
            if not feasible(t):
                out["infeasible"] += 1
            else:
                out["complete" if t.state == TS.COMPLETE else "pruned"] += 1
    return out
