"""A Markdown report of a result directory: one table per robot × controller, figures, verdicts.

:func:`write_report` turns the ``metrics.json`` content (:func:`rptc_pin.scenario.runner.run_config`'s
return value) into ``report.md`` beside it. It is a pure function of that content plus the
list of figure files present in the directory; nothing is recomputed.

Per robot it writes

* the bounds the runs used (γ1, γ2, M0, σ of (14)–(17) from ``result["bounds"]``, and the
  check ‖E‖ ≤ σ on the true plant when it was made);
* a table, one row per run: settling times ts(1e-2), ts(1e-3) against Tc, the worst joint's
  steady-state RMS and max |e|, the torque peak against the effort limit, the saturated
  fraction, σ and bounds used, and the failure (diverged at t_fail, reason);
* a per-joint table of the steady-state RMS error;
* the figures the runner wrote (``<robot>_position_errors.png`` … or unprefixed for a
  one-robot config);
* a verdict line against :data:`TARGET` that names every RPTC run (controller ``rptc*``) that
  meets it and every one that misses it, with why: steady-state RMS ≤ 1e-3 rad on every joint,
  saturated less than 5 % of the time, not diverged.

Text that comes from the user (config name and description, labels, joint names, reasons) is
escaped (:func:`rptc_pin.analysis.table.escape_markdown`): it never becomes HTML or table syntax.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .metrics import LOST_TRACKING, TARGET, is_chattering, run_verdict, settled_by
from .run_table import saturation_cell
from .table import Column, escape_markdown, markdown_table

__all__ = ["FIGURES", "LOST_TRACKING", "TARGET", "meets_target", "render_report", "robot_key", "write_report"]

#: Figure stems the runner writes per robot (prefixed ``<robot>_`` in multi-robot configs).
FIGURES = ("tracking", "position_errors", "velocity_errors", "torques", "errors_by_run")


def robot_key(run: Mapping[str, Any]) -> str:
    """The robot name a run belongs to: the bundled name, or a URDF path's file stem."""
    robot = str(run.get("robot", "") or "")
    if robot.endswith(".urdf") or "/" in robot or "\\" in robot:
        return Path(robot).stem
    return robot


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _max(xs: Sequence[float] | None) -> float | None:
    if not xs:
        return None
    vals = [x for x in xs if _finite(x)]
    return max(vals) if len(vals) == len(xs) else math.inf


def _argmax(xs: Sequence[float]) -> int:
    return max(range(len(xs)), key=lambda i: xs[i] if _finite(xs[i]) else math.inf)


def meets_target(run: Mapping[str, Any]) -> tuple[bool, str]:
    """(ok, why): whether a run meets :data:`TARGET`, by :func:`rptc_pin.analysis.metrics.run_verdict`."""
    v = run_verdict(dict(run))
    return v["meets_target"], v["why"]


def _e(x) -> str:
    if x is None:
        return "—"
    if not _finite(x):
        return "∞" if isinstance(x, (int, float)) else str(x)
    return f"{x:.2e}"


def _t(run: Mapping[str, Any], key: str) -> str:
    """Settling time at threshold ``key`` and whether it is within the run's Tc (the flag
    metrics.json holds, or the same rule applied to an older file)."""
    x = (run.get("settling_time") or {}).get(key)
    if x is None:
        return "never"
    by = (run.get("settled_by_Tc") or {}).get(key)
    if by is None and _finite(run.get("Tc")):
        by = settled_by(x, run["Tc"])
    return f"{x:.3f}" + ("" if by is None else " ≤ Tc" if by else " > Tc")


def _g(x, digits: int = 4) -> str:
    return "—" if x is None or not _finite(x) else f"{x:.{digits}g}"


def _joint(run: Mapping[str, Any], k: int) -> str:
    """Joint k (0-based) of a run by its robot's name (``joint_names``), else ``j<k+1>``."""
    names = run.get("joint_names") or ()
    return escape_markdown(names[k]) if k < len(names) else f"j{k + 1}"


def _torque(run: Mapping[str, Any]) -> str:
    peaks = run.get("max_abs_torque")
    if not peaks:
        return "—"
    lim = run.get("effort_limit") or [None] * len(peaks)
    ratios = [p / L if _finite(p) and _finite(L) and L > 0 else None for p, L in zip(peaks, lim, strict=False)]
    if any(r is not None for r in ratios):
        k = max((i for i, r in enumerate(ratios) if r is not None), key=lambda i: ratios[i])
        return f"{peaks[k]:.3g} / {lim[k]:.3g} ({_joint(run, k)}, {100 * ratios[k]:.0f} %)"
    k = _argmax(peaks)
    return f"{_g(peaks[k], 3)} ({_joint(run, k)}, no limit)"


def _bounds_used(run: Mapping[str, Any]) -> str:
    parts = []
    if run.get("gamma1") is not None:
        parts.append(f"γ1 {_g(run['gamma1'])}, γ2 {_g(run['gamma2'])}")
    if run.get("M0") is not None:
        parts.append(f"M0 {_g(run['M0'])}")
    for key, sym in (("inertia_scale", "c"), ("inertia_ref", "m_ref"), ("a0", "ā0"), ("a1", "ā1")):
        if run.get(key) is not None:
            parts.append(f"{sym} {_g(run[key])}")
    return ", ".join(parts) or "—"


def _status(run: Mapping[str, Any]) -> str:
    """The status cell: :func:`rptc_pin.analysis.metrics.run_verdict`'s status (failures in bold), and
    the failure's cause for a diverged run."""
    v = run_verdict(dict(run))
    if v["status"] == "diverged":
        reason = escape_markdown(run.get("reason", ""))
        t = run.get("t_fail")
        return f"**diverged** at {_g(t)} s: {reason}" if reason else f"**diverged** at {_g(t)} s"
    if v["status"] in ("lost", "saturated"):
        return f"**{v['status']}**" + (" the trajectory" if v["status"] == "lost" else "")
    return v["status"]


def _limits_cell(run: Mapping[str, Any]) -> str:
    """Joint-limit and velocity-limit violations: samples, worst excursion, joint, first time."""
    lim = run.get("limits")
    if not lim:
        return "—"
    parts = []
    for key, sym, unit in (("position", "q", "rad"), ("velocity", "q̇", "rad/s")):
        d = lim.get(key) or {}
        if d.get("count"):
            parts.append(
                f"{sym}: {d['count']} samples, {_g(d['worst_excursion'], 3)} {unit} beyond "
                f"({escape_markdown(d['worst_joint'])}), "
                f"from {_g(d['first_time'], 3)} s"
            )
    return "; ".join(parts) or "inside"


def _short_label(run: Mapping[str, Any], robot: str) -> str:
    label = str(run.get("label", ""))
    return escape_markdown(label[len(robot) + 1 :] if label.startswith(robot + "-") else label)


def _robot_section(
    robot: str,
    runs: list[Mapping[str, Any]],
    bounds: Mapping[str, Any] | None,
    figures: Sequence[str],
) -> list[str]:
    out = [f"## {escape_markdown(robot)}", ""]
    if bounds:
        line = (
            f"Bounds of M⁻¹ ({bounds.get('samples', '?')} samples"
            + (f", uncertainty ±{bounds['uncertainty']:g}" if bounds.get("uncertainty") else "")
            + f"): γ1 = {_g(bounds.get('gamma1'))}, γ2 = {_g(bounds.get('gamma2'))}, "
            f"M0 = {_g(bounds.get('M0'))}, σ = {_g(bounds.get('sigma'))} of (17)"
        )
        if bounds.get("sigma") is not None and _finite(bounds["sigma"]) and bounds["sigma"] < 1:
            line += f", 1/(1 − σ) = {1.0 / (1.0 - bounds['sigma']):.3g}"
        if bounds.get("E_max_true") is not None:
            holds = bounds.get("assumption_holds")
            line += f"; on the true plant max ‖I − M0·M⁻¹‖ = {_g(bounds['E_max_true'])} " + (
                "≤ σ (assumption holds)" if holds else "> σ (assumption **violated**)"
            )
        out += [line + ".", ""]
    rows = []
    for run in runs:
        tc = run.get("Tc")
        rms = run.get("rms_error_ss")
        worst = _max(rms)
        joint = f" ({_joint(run, _argmax(rms))})" if rms else ""
        rows.append([
            _short_label(run, robot),
            escape_markdown(run.get("controller", "")),
            _t(run, "0.01"),
            _t(run, "0.001"),
            _g(tc),
            _e(worst) + joint,
            _e(_max(run.get("max_abs_error_ss"))),
            _torque(run),
            saturation_cell(run),
            _limits_cell(run),
            _g(run.get("sigma")),
            _bounds_used(run),
            _status(run),
        ])  # fmt: skip
    out += markdown_table(_MAIN_COLUMNS, rows)
    n = max((len(r.get("rms_error_ss") or []) for r in runs), default=0)
    if n:
        named = max(runs, key=lambda r: len(r.get("joint_names") or ()))  # the robot's names, j1… without
        out += ["", "Steady-state RMS error per joint [rad]:", ""]
        cols = [_NAME, *(Column(header=_joint(named, i), align=">") for i in range(n))]
        rows = []
        for run in runs:
            rms = run.get("rms_error_ss") or []
            rows.append([_short_label(run, robot), *[_e(x) for x in rms], *["—"] * (n - len(rms))])
        out += markdown_table(cols, rows)
    if any("energy" in r for r in runs):
        out += _ranking(robot, runs)
    if figures:
        out += ["", "Figures: " + ", ".join(f"[{Path(f).stem}]({f})" for f in figures), ""]
        pos = [f for f in figures if Path(f).stem.endswith("position_errors")]
        if pos:
            out += [f"![{escape_markdown(robot)} position errors]({pos[0]})", ""]
    rptc = [r for r in runs if str(r.get("controller", "")).startswith("rptc")]
    if rptc:
        out += ["", _verdict_line(robot, rptc)]
    out.append("")
    return out


def _verdict_line(robot: str, rptc: list[Mapping[str, Any]]) -> str:
    """The robot's verdict: how many RPTC runs meet the target, and by name which meet it and
    which miss it, each with why (never "target met" while some run misses it)."""
    meet, miss = [], []
    for r in rptc:
        ok, why = meets_target(r)
        (meet if ok else miss).append(f"{_short_label(r, robot)} ({escape_markdown(why)})")
    rule = (
        f"RMS ≤ {TARGET['rms_error_ss']:g} rad per joint, saturated < "
        f"{100 * TARGET['saturation_fraction']:g} %, not diverged"
    )
    head = (
        "target met by every RPTC run" if not miss else
        "target NOT met by any RPTC run" if not meet else
        f"target met by {len(meet)} of {len(rptc)} RPTC runs"
    )  # fmt: skip
    parts = ([f"meet: {'; '.join(meet)}"] if meet else []) + ([f"miss: {'; '.join(miss)}"] if miss else [])
    return f"**Verdict ({escape_markdown(robot)})**: {head} ({rule}) — " + " — ".join(parts) + "."


_NAME = Column(header="run", max_width=40)
_MAIN_COLUMNS = (
    _NAME, Column(header="controller", max_width=40), Column(header="ts(1e-2) [s]", align=">"),
    Column(header="ts(1e-3) [s]", align=">"), Column(header="Tc [s]", align=">"),
    Column(header="max RMS e_ss [rad]", align=">"), Column(header="max \\|e\\|_ss [rad]", align=">"),
    Column(header="peak \\|τ\\| / limit [N·m]", align=">"), Column(header="saturated (by)", align=">"),
    Column(header="limits"), Column(header="σ", align=">"), Column(header="bounds used"), Column(header="status"),
)  # fmt: skip
_RANK_COLUMNS = (
    _NAME, Column(header="max RMS e_ss [rad]", align=">"), Column(header="#", align=">"),
    Column(header="ts(1e-2) [s]", align=">"), Column(header="#", align=">"), Column(header="IAE [rad·s]", align=">"),
    Column(header="energy [N²m²s]", align=">"), Column(header="#", align=">"),
    Column(header="chatter [N·m]", align=">"), Column(header="#", align=">"),
    Column(header="TV/s [N·m/s]", align=">"), Column(header="HF share", align=">"),
    Column(header="saturated (by)", align=">"),
)  # fmt: skip


def _ranking(robot: str, runs: list[Mapping[str, Any]]) -> list[str]:
    """Runs ranked by steady-state error, with their ranks by settling time, energy and chattering
    (:func:`rptc_pin.analysis.metrics.performance_metrics`; unavailable values rank last)."""

    def key(x):
        return x if _finite(x) else math.inf

    crit = {
        "e_ss": lambda r: key(_max(r.get("rms_error_ss"))),
        "ts": lambda r: key((r.get("settling_time") or {}).get("0.01")),
        "energy": lambda r: key(r.get("energy")),
        "chatter": lambda r: key(_max(r.get("chatter_ss") or r.get("torque_tv_rate_ss"))),
    }
    # competition ranking: equal values (e.g. two runs that never settle) share the better rank
    rank = {c: {id(r): 1 + sum(f(o) < f(r) for o in runs) for r in runs} for c, f in crit.items()}
    out = [
        "",
        f"Ranking ({escape_markdown(robot)}), by max RMS e_ss; # = rank by that column (1 = best). IAE: Σ_i over"
        " the run; energy ∫‖u‖² dt; chatter: max_i RMS of the applied torque beyond its local cubic fit over"
        f" 1/{_g(runs[0].get('chatter_cutoff_hz'))} Hz in the steady state (the chattering rule; ~0 for a smooth"
        " torque); TV/s and HF share: the torque's variation per second and its power share above that"
        " frequency, which include the reference's own torque:",
        "",
    ]
    rows = []
    for r in sorted(runs, key=crit["e_ss"]):
        i = id(r)
        iae = r.get("iae")
        ch = r.get("chatter_ss")
        rows.append([
            _short_label(r, robot), _e(_max(r.get("rms_error_ss"))), str(rank["e_ss"][i]),
            _t(r, "0.01"), str(rank["ts"][i]),
            _e(sum(iae)) if iae else "—", _e(r.get("energy")), str(rank["energy"][i]),
            (_g(_max(ch), 3) if ch else "—") + (" (chatters)" if is_chattering(r) else ""), str(rank["chatter"][i]),
            _e(_max(r.get("torque_tv_rate_ss"))), _g(_max(r.get("hf_power_share_ss")), 2),
            saturation_cell(r),
        ])  # fmt: skip
    out += markdown_table(_RANK_COLUMNS, rows)
    return out


def render_report(result: Mapping[str, Any], figures: Mapping[str, Sequence[str]] | None = None) -> str:
    """The report's Markdown text.

    Args:
        result: the ``metrics.json`` content (``config``, ``bounds``, ``runs``).
        figures: robot name → figure file names (relative to the report) to link.
    """
    figures = figures or {}
    cfg = result.get("config") or {}
    runs = list(result.get("runs") or [])
    bounds = result.get("bounds") or {}
    order: list[str] = []
    for r in runs:
        k = robot_key(r)
        if k not in order:
            order.append(k)
    for k in bounds:
        if k not in order:
            order.append(k)
    title = cfg.get("name") or "results"
    lines = [f"# Report: {escape_markdown(title)}", ""]
    if cfg.get("description"):
        lines += [escape_markdown(cfg["description"]), ""]
    facts = []
    if cfg.get("duration") is not None:
        facts.append(f"{_g(cfg['duration'])} s at dt = {_g(cfg.get('dt'))} s")
    if cfg.get("t_ss") is not None:
        facts.append(f"steady state from t = {_g(cfg['t_ss'])} s")
    model = cfg.get("model") or {}
    if model.get("uncertainty"):
        facts.append(f"true plant ±{100 * model['uncertainty']:g} % per link (seed {model.get('seed', 0)})")
    if cfg.get("saturation") is not None:
        facts.append(f"saturation {cfg['saturation']}")
    dist = cfg.get("disturbance") or {}
    if dist:
        facts.append("disturbance " + ", ".join(f"{k} = {v}" for k, v in dist.items()))
    traj = cfg.get("trajectory") or {}
    if traj:
        facts.append("trajectory " + ", ".join(f"{k} = {v}" for k, v in traj.items()))
    if facts:
        lines += [escape_markdown("; ".join(facts)) + ".", ""]
    lines += [
        f"Target for the RPTC runs: steady-state RMS error ≤ {TARGET['rms_error_ss']:g} rad on "
        f"every joint, saturated < {100 * TARGET['saturation_fraction']:g} % of the samples, "
        "not diverged. ts(θ) is the first time after which max_i |e_i| stays below θ; "
        "'never' means not within the run.",
        "",
    ]
    summary = []
    for robot in order:
        rr = [r for r in runs if robot_key(r) == robot]
        lines += _robot_section(robot, rr, bounds.get(robot), figures.get(robot, ()))
        rptc = [r for r in rr if str(r.get("controller", "")).startswith("rptc")]
        if rptc:
            met = [_short_label(r, robot) for r in rptc if meets_target(r)[0]]
            missed = [_short_label(r, robot) for r in rptc if not meets_target(r)[0]]
            summary.append(
                [escape_markdown(robot), ", ".join(met) if met else "**none**", ", ".join(missed) if missed else "none"]
            )
    if summary:
        lines += [
            "## Summary",
            "",
            *markdown_table(
                (
                    Column(header="robot"),
                    Column(header="RPTC runs meeting the target"),
                    Column(header="RPTC runs missing it"),
                ),
                summary,
            ),
            "",
        ]
    return "\n".join(lines)


def _find_figures(out_dir: Path, robots: Sequence[str]) -> dict[str, list[str]]:
    found: dict[str, list[str]] = {}
    for robot in robots:
        names = [f"{robot}_{stem}.png" for stem in FIGURES]
        have = [n for n in names if (out_dir / n).exists()]
        if not have and len(robots) == 1:
            have = [f"{stem}.png" for stem in FIGURES if (out_dir / f"{stem}.png").exists()]
        found[robot] = have
    return found


def write_report(result: Mapping[str, Any], out_dir: str | Path) -> Path:
    """Write ``out_dir/report.md`` from the ``metrics.json`` content; return its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    robots = []
    for r in result.get("runs") or []:
        k = robot_key(r)
        if k not in robots:
            robots.append(k)
    text = render_report(result, _find_figures(out_dir, robots))
    path = out_dir / "report.md"
    from ..scenario.outdir import atomic_write

    with atomic_write(path) as fh:
        fh.write(text)
    return path
