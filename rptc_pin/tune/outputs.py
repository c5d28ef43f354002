"""What ``rptc-pin tune`` writes into DIR: tune.json, tuned.toml, report.md and the figures.

* ``tune.json``: the study's settings, trial counts, best parameters, their train value and
  the held-out values of the tuned and of the shipped parameters (:func:`rptc_pin.tune.tune`).
* ``tuned.toml``: the config with the tuned parameters in the tuned run, runnable as is
  (``rptc-pin run DIR/tuned.toml``); written only when a feasible trial exists, and checked by
  loading it back.
* ``report.md`` and ``tune_history.png`` (objective per trial, best so far),
  ``tune_importance.png`` (PED-ANOVA importances of the parameters over the feasible trials),
  ``tune_pareto.png`` (two objectives), ``tune_tracking.png`` (default vs tuned tracking error
  and torque on the first held-out sample).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..errors import ResultError
from ..scenario.config import Config, config_from_dict
from ..scenario.outdir import write_json

__all__ = [
    "FIGURES",
    "REPORT_FILE",
    "RESULT_FILE",
    "TUNED_FILE",
    "config_toml",
    "write_outputs",
]

RESULT_FILE = "tune.json"
TUNED_FILE = "tuned.toml"
REPORT_FILE = "report.md"
FIGURES = {
    "history": "tune_history.png",
    "importance": "tune_importance.png",
    "pareto": "tune_pareto.png",
    "tracking": "tune_tracking.png",
}

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else '"' + k.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _value(x: Any) -> str:
    """A TOML value (inline tables for mappings)."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
        return repr(x)
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in x) + "]"
    if isinstance(x, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in x.items() if v is not None) + " }"
    raise TypeError(f"no TOML form for {x!r}")


def _drop_none(x):
    if isinstance(x, Mapping):
        return {k: _drop_none(v) for k, v in x.items() if v is not None}
    if isinstance(x, (list, tuple)):
        return [_drop_none(v) for v in x]
    return x


def _input_dict(cfg: Config) -> dict[str, Any]:
    """``cfg`` as the mapping a config file holds (what :func:`config_from_dict` reads)."""
    d = _drop_none(cfg.to_dict())
    d.pop("source", None)
    robots = [{k: v for k, v in r.items() if not (k == "strict_inertia" and v is False)} for r in d.pop("robots")]
    robots = [r["name"] if set(r) == {"name"} else r for r in robots]
    if len(robots) == 1:
        d["robot"] = robots[0]
    else:
        d["robots"] = robots
    for r in d["runs"]:
        for k in ("params", "robot_params"):
            if not r.get(k):
                r.pop(k, None)
    return d


def config_toml(cfg: Config, header: str = "") -> str:
    """The text of a config file that loads as ``cfg`` (scalars first, then one table per
    section, the runs as ``[[runs]]`` with inline parameter tables)."""
    d = _input_dict(cfg)
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    tables, runs = {}, d.pop("runs")
    for k, v in d.items():
        if isinstance(v, Mapping):
            tables[k] = v
        else:
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, table in tables.items():
        lines += ["", f"[{_key(k)}]"]
        lines += [f"{_key(kk)} = {_value(vv)}" for kk, vv in table.items()]
    for r in runs:
        lines += ["", "[[runs]]"]
        lines += [f"{_key(k)} = {_value(v)}" for k, v in r.items()]
    return "\n".join(lines) + "\n"


def _write_tuned(out_dir: Path, cfg: Config, result: dict[str, Any]) -> Path:
    """tuned.toml, loaded back and compared with ``cfg`` before it is kept."""
    from ..sweeps.plan import config_digest

    header = (f"rptc-pin tune: {result['config']}/{result['run']} on {result['robot']}, objective "
              f"{result['objective']}; best trial {result['best_trial']}\n"
              f"held-out ({result['heldout_samples']} samples): tuned {result['heldout_value']}, "
              f"shipped {result['default_heldout_value']}\n"
              f"run it with: rptc-pin run {out_dir / TUNED_FILE}")  # fmt: skip
    text = config_toml(cfg, header)
    import tomllib

    back = config_from_dict(tomllib.loads(text), name=cfg.name, source=str(out_dir / TUNED_FILE), base=out_dir)
    if config_digest(back) != config_digest(cfg):
        raise ResultError(f"'{out_dir / TUNED_FILE}': the written config does not load back as the tuned one")
    path = out_dir / TUNED_FILE
    path.write_text(text, encoding="utf-8")
    return path


def write_outputs(out_dir: Path, result: dict[str, Any], *, study, optuna, objectives, evaluator, best,
                  heldout_index: int, plots: bool = True) -> None:  # fmt: skip
    """Write tune.json, tuned.toml (when there is a best trial), report.md and the figures."""
    from .evaluate import with_run_params

    out_dir = Path(out_dir)
    figures: dict[str, str] = {}
    if best is not None:
        cfg, _ = with_run_params(evaluator.cfg, evaluator.run, evaluator.robot_name, dict(best.params))
        _write_tuned(out_dir, cfg, result)
        result["tuned_config"] = TUNED_FILE
    if plots:
        from . import figures as fig

        figures = fig.save_figures(out_dir, study=study, optuna=optuna, objectives=objectives, evaluator=evaluator,
                                   best=best, heldout_index=heldout_index, names=FIGURES)  # fmt: skip
    result["figures"] = figures
    write_json(out_dir / RESULT_FILE, result)
    (out_dir / REPORT_FILE).write_text(report_md(result), encoding="utf-8")


def _fmt(x) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, (list, tuple)):
        return ", ".join(_fmt(v) for v in x)
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def report_md(result: dict[str, Any]) -> str:
    """report.md: the study, the best parameters beside the shipped ones, held-out results."""
    r = result
    c = r["trials"]
    lines = [
        f"# Tuning {r['config']}/{r['run']} ({r['controller']}) on {r['robot']}",
        "",
        f"Objective **{_fmt(r['objective'])}** ({_fmt(r['direction'])}), sampler {r['sampler']}, "
        f"{r['samples']} samples per trial (seed {r['seed']}, "
        f"{'a random plant per sample' if r['random_plants'] else 'the config plant'}), duration {r['duration']:g} s.",
        "",
        f"Trials: {c['complete']} complete, {c['pruned']} pruned, {c['infeasible']} infeasible, "
        f"{c['failed']} interrupted and run again.",
        "A trial is infeasible when a sample diverged or was lost, its torques were clipped more than 5 % of the "
        "time on average, a sample left a joint or velocity limit, or the law rejects its parameters.",
        "",
    ]
    if r["best_params"] is None:
        lines += ["**No feasible trial**: no parameters in the space met the constraints; widen the space "
                  "(`--space`), or the law cannot meet them on this arm. No tuned.toml was written.", ""]  # fmt: skip
        least = r.get("least_infeasible")
        if least:
            bad = ", ".join(f"{k} {v:+.3g}" for k, v in least["constraints"].items() if v > 0)
            lines += [f"Least infeasible: trial {least['trial']} ({_fmt(list(least['params'].values()))} for "
                      f"{', '.join(least['params'])}) on {least['samples']} samples violates {bad} "
                      f"(constraint values > 0; saturation mean {_fmt(least['saturation_mean'])}, worst excursion "
                      f"beyond the velocity limits {_fmt(least['velocity_excursion'])} rad/s, beyond the joint "
                      f"limits {_fmt(least['position_excursion'])} rad).", ""]  # fmt: skip
    else:
        lines += [f"Best trial {r['best_trial']}, train value {_fmt(r['train_value'])}.", "",
                  "| parameter | range | shipped | tuned |", "|---|---|---|---|"]  # fmt: skip
        for k, rng in r["space"].items():
            lines.append(f"| {k} | {_fmt(rng)} | {_fmt(r['default_params'].get(k))} | {_fmt(r['best_params'][k])} |")
        lines.append("")
    lines += [f"## Held-out: {r['heldout_samples']} samples never seen while tuning", "",
              "| parameters | objective | feasible | failed | saturation mean | RMS e_ss q90 [rad] | meets target "
              "| worst beyond v limits [rad/s] |",
              "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for name in ("default", "tuned"):
        h = r["heldout"].get(name)
        if h is None:
            continue
        meets = "n/a" if h["meets_target"] is None else f"{100 * h['meets_target']:.0f} %"
        vex = h.get("velocity_excursion")
        sat = "n/a" if h["saturation_mean"] is None else f"{100 * h['saturation_mean']:.2f} %"
        who, ok = ("shipped" if name == "default" else "tuned"), ("yes" if h["feasible"] else "no")
        rms = _fmt(h["rms_ss_q90"])
        lines.append(f"| {who} | {_fmt(h['values'])} | {ok} | {h['failed']} | {sat} | {rms} | {meets} | {_fmt(vex)} |")
    lines.append("")
    figs = r.get("figures") or {}
    if figs:
        lines += ["## Figures", ""]
        for label, f in figs.items():
            lines.append(f"![{label}]({f})")
        lines.append("")
    if r.get("tuned_config"):
        lines += [f"Run the tuned config: `rptc-pin run {r['tuned_config']}` (from this folder).", ""]
    return "\n".join(lines)
