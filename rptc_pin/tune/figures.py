"""The figures of ``rptc-pin tune`` (each a function of the study or of two runs; none calls show()).

* history: the objective of every trial (feasible complete, pruned at their last report,
  infeasible where they have a value) and the best feasible value so far;
* importance: PED-ANOVA importances of the parameters for the objective (how much each one's
  distribution among the best 10 % of the feasible trials differs from all of them; needs no
  scikit-learn, which fANOVA would), over the feasible trials;
* Pareto front (two objectives): the feasible trials and their front;
* tracking: max_i |e_i|(t) and ‖u(t)‖ of the shipped and of the tuned parameters on the first
  held-out sample.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..scenario.outdir import atomic_write
from .trials import best_trials, feasible

__all__ = ["save_figures"]


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)


def _feasible(t) -> bool:
    return feasible(t)


def plot_history(study, optuna, objectives):
    """Objective per trial and the best feasible value so far (first objective)."""
    import matplotlib.pyplot as plt

    TS = optuna.trial.TrialState
    obj = objectives[0]
    better = min if obj.direction == "minimize" else max
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    groups: dict[str, list[tuple[int, float]]] = {"feasible": [], "pruned": [], "infeasible": []}
    best, best_line = None, []
    for t in study.get_trials(deepcopy=False, states=(TS.COMPLETE, TS.PRUNED)):
        summ = t.user_attrs.get("summary") or {}
        v = (summ.get("values") or [None])[0]
        if t.state == TS.COMPLETE and _feasible(t) and t.values and math.isfinite(t.values[0]):
            v = t.values[0]
            groups["feasible"].append((t.number, v))
            best = v if best is None else better(best, v)
        elif not _feasible(t):
            if v is not None and math.isfinite(v):
                groups["infeasible"].append((t.number, v))
        elif t.intermediate_values:
            groups["pruned"].append((t.number, t.intermediate_values[max(t.intermediate_values)]))
        if best is not None:
            best_line.append((t.number, best))
    style = {"feasible": ("o", "C0"), "pruned": ("s", "0.6"), "infeasible": ("x", "C3")}
    for name, pts in groups.items():
        if pts:
            x, y = zip(*pts, strict=True)
            ax.plot(x, y, style[name][0], color=style[name][1], ms=4, ls="none", label=f"{name} ({len(pts)})")
    if best_line:
        x, y = zip(*best_line, strict=True)
        ax.step(x, y, where="post", color="k", lw=1.2, label="best feasible so far")
    ys = [v for pts in groups.values() for _, v in pts]
    if ys and min(ys) > 0 and max(ys) / min(ys) > 20:
        ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel(obj.name)
    ax.set_title("optimisation history (infeasible: sample values, not compared)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_importance(study, optuna, objectives):
    """PED-ANOVA importances over the feasible complete trials (None with fewer than 4 of them)."""
    import matplotlib.pyplot as plt

    TS = optuna.trial.TrialState
    good = [t for t in study.get_trials(deepcopy=False, states=(TS.COMPLETE,))
            if _feasible(t) and t.values and all(math.isfinite(v) for v in t.values)]  # fmt: skip
    if len(good) < 4 or len(good[0].params) < 1:
        return None
    tmp = optuna.create_study(directions=study.directions)
    tmp.add_trials(good)
    sign = 1.0 if objectives[0].direction == "minimize" else -1.0  # PED-ANOVA looks for low targets
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "PedAnovaImportanceEvaluator computes", UserWarning)
            imp = optuna.importance.get_param_importances(
                tmp, evaluator=optuna.importance.PedAnovaImportanceEvaluator(), target=lambda t: sign * t.values[0]
            )
    except (RuntimeError, ValueError, ImportError):
        return None
    names = list(imp)[::-1]
    fig, ax = plt.subplots(figsize=(6.5, 0.4 * len(names) + 1.5))
    ax.barh(names, [imp[k] for k in names], color="C0")
    ax.set_xlabel(f"importance for {objectives[0].name} (PED-ANOVA, {len(good)} feasible trials)")
    ax.set_xlim(0, 1)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return fig


def plot_pareto(study, optuna, objectives, front):
    """The feasible trials and their Pareto front in the plane of the first two objectives."""
    import matplotlib.pyplot as plt

    TS = optuna.trial.TrialState
    good = [t for t in study.get_trials(deepcopy=False, states=(TS.COMPLETE,))
            if _feasible(t) and all(math.isfinite(v) for v in t.values)]  # fmt: skip
    if not good:
        return None
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    ax.plot([t.values[0] for t in good], [t.values[1] for t in good], "o", color="0.6", ms=4, label="feasible")
    f = sorted(front, key=lambda t: t.values[0])
    ax.plot([t.values[0] for t in f], [t.values[1] for t in f], "o-", color="C3", ms=5, label="Pareto front")
    ax.set_xlabel(f"{objectives[0].name} ({objectives[0].direction})")
    ax.set_ylabel(f"{objectives[1].name} ({objectives[1].direction})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _sample_log(evaluator, values: dict[str, Any], index: int):
    """One run of sample ``index`` with ``values`` set (the sweep's initial state and plant)."""
    from ..scenario.runner import run_one
    from ..sweeps.plan import sample_state

    cfg, run, _ = evaluator.prepare(values)
    q0, v0 = sample_state(evaluator.seed, index, evaluator.lower, evaluator.upper, evaluator.velocity_box)
    draw = None
    if evaluator.random_plants:
        from ..plant.draw import draw_plant

        sc = evaluator.scenario
        draw = draw_plant(sc.robot, cfg.model, cfg.plant, (evaluator.seed, index))
    return run_one(cfg, run, evaluator.scenario, label=run.label, q0=q0, v0=v0, duration=cfg.duration, draw=draw)


def plot_tracking(evaluator, best_params: dict[str, Any], index: int):
    """max_i |e_i|(t) and ‖u(t)‖ of the shipped and the tuned parameters on held-out sample ``index``."""
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    for name, values, color in (("shipped", {}, "C1"), ("tuned", best_params, "C0")):
        log = _sample_log(evaluator, values, index)
        err = np.abs(np.asarray(log.e)).max(axis=1)  # (T,) [rad]
        ax1.semilogy(
            log.t, np.maximum(err, 1e-12), color=color, lw=1.0, label=name + (" (diverged)" if log.diverged else "")
        )
        ax2.plot(log.t, np.linalg.norm(np.asarray(log.u), axis=1), color=color, lw=0.8, label=name)
    ax1.axhline(1e-3, color="k", ls=":", lw=0.8, label="1e-3 rad")
    ax1.set_ylabel("max_i |e_i| [rad]")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.set_ylabel("‖u‖ [N·m]")
    ax2.set_xlabel("t [s]")
    ax2.grid(alpha=0.3)
    ax1.set_title(f"held-out sample {index}: shipped vs tuned parameters")
    fig.tight_layout()
    return fig


def save_figures(out_dir: Path, *, study, optuna, objectives, evaluator, best, heldout_index: int,
                 names: dict[str, str]) -> dict[str, str]:  # fmt: skip
    """Write the figures that apply; returns figure label → file name."""

    out: dict[str, str] = {}
    figs = {
        "history": plot_history(study, optuna, objectives),
        "importance": plot_importance(study, optuna, objectives),
    }
    if len(objectives) >= 2:
        figs["pareto"] = plot_pareto(study, optuna, objectives, best_trials(optuna, study, objectives)[1])
    if best is not None:
        figs["tracking"] = plot_tracking(evaluator, dict(best.params), heldout_index)
    for label, fig in figs.items():
        if fig is not None:
            _save(fig, Path(out_dir) / names[label])
            out[label] = names[label]
    return out
