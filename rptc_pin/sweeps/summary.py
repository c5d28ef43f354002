"""A sweep's statistics and verdict: pure functions of its per-sample records.

The predefined-time claim of RPTC (eq. (23) drives V = Σ|χ_i| + ½|e|² to zero before Tc from
*any* initial state) is what a sweep of the paper case checks: ``verdict`` says, at each settling
threshold, whether every sample settled by Tc and whether the settling time depends on the
initial error (Spearman rank correlation). A sample that diverged or never settled counts as
*not* settled by Tc.

``diverged`` counts the samples whose simulation stopped; ``failed`` counts those and, beside
them, the ``lost`` ones (:func:`rptc_pin.analysis.metrics.run_verdict`: the simulation went on, but the
arm left its joint range or never came back to the trajectory), so a sweep that only lost its
samples is never read as a success.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..analysis.metrics import counts_as_settled, settled_by
from .worker import KEYS

__all__ = ["N_WORST", "summarize", "tc_of", "vbox_text", "verdict_lines"]

#: How many worst cases ``sweep.json`` lists.
N_WORST = 5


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
    ts = [_nan(rec["settling_time"][k]) for k in reversed(KEYS)]  # finest threshold first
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

    A sample that failed (diverged or lost) or never settled counts as *not* settled
    (:func:`rptc_pin.metrics.counts_as_settled`), and every fraction is over all the samples.
    Settling-time statistics are over the settled samples; correlations are over the settled
    samples too.
    """
    recs = [_settled_only(r) for r in sorted(records, key=lambda r: r["index"])]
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
    for k in KEYS:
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
        "max_initial_error_norm_not_diverged": float(np.max(e_norm[[not r["diverged"] for r in recs]]))
        if n > len(div)
        else None,
        "min_initial_error_norm_diverged": min(r["initial_error_norm"] for r in div) if div else None,
    }
    out["failed"] = _failed_summary(recs)
    out["initial_error_norm_range"] = [float(e_norm.min()), float(e_norm.max())] if n else None
    out["worst_cases"] = [_worst_entry(r) for r in sorted(recs, key=_worst_key)[:N_WORST]]
    out["verdict"] = _verdict(out)
    return out


def _failed(rec: dict[str, Any]) -> bool:
    return bool(rec["diverged"]) or _status(rec) == "lost"


def _settled_only(rec: dict[str, Any]) -> dict[str, Any]:
    """The record with the settling times of a failed sample as None (:func:`counts_as_settled`);
    the record itself is not modified."""
    if not _failed(rec):
        return rec
    out = dict(rec)
    for key in ("settling_time", "chi_settling_time", "V_settling_time"):
        if isinstance(rec.get(key), dict):
            out[key] = {k: ts if counts_as_settled(ts, True) else None for k, ts in rec[key].items()}
    return out


def _status(rec: dict[str, Any]) -> str | None:
    verdict = rec.get("verdict")
    return verdict.get("status") if isinstance(verdict, dict) else None


#: "Depends on the initial state" needs both: a Spearman p-value below DEPENDENCE_P and |ρ| ≥
#: DEPENDENCE_RHO (a weak but significant trend over many samples is not called a dependence).
DEPENDENCE_P = 0.01
DEPENDENCE_RHO = 0.3


def _failed_summary(recs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The samples whose run failed (:func:`rptc_pin.analysis.metrics.run_verdict`): diverged, or lost (the
    simulation went on but the arm left its joint range or never came back to the trajectory).
    ``diverged`` alone misses the lost ones; this counts both and says which is which."""
    div = [r["index"] for r in recs if r["diverged"]]
    lost = [r["index"] for r in recs if not r["diverged"] and _status(r) == "lost"]
    n = len(recs)
    failed = sorted(div + lost)
    return {
        "count": len(failed),
        "fraction": len(failed) / n if n else None,
        "indices": failed,
        "diverged": len(div),
        "lost": len(lost),
        "lost_indices": lost,
    }


def _fraction_by(tc: float | None, times: Sequence[float | None]) -> float | None:
    """Fraction of the settling times settled by Tc (:func:`~rptc_pin.analysis.metrics.settled_by`)."""
    flags = [settled_by(ts, tc) for ts in times]
    return None if not flags or tc is None else sum(flags) / len(flags)


def tc_of(records: Sequence[dict[str, Any]]) -> float | None:
    """The predefined time the samples were judged against: the runs' ``meta["Tc"]``."""
    return next((r["Tc"] for r in records if r.get("Tc") is not None), None)


def _verdict(s: dict[str, Any]) -> dict[str, Any]:
    """The predefined-time verdict at each threshold, in numbers and one sentence."""
    tc = s["Tc"]
    n = s["n_samples"]
    v: dict[str, Any] = {}
    for k in KEYS:
        st = s["settling_time_stats"][k]
        frac = s["fraction_settled_by_Tc"][k]
        corr = s["correlation"][k]["initial_error_norm"]
        rho, p = corr["spearman_rho"], corr["spearman_p"]
        below = tc is not None and frac == 1.0
        dependent = rho is not None and p is not None and p < DEPENDENCE_P and abs(rho) >= DEPENDENCE_RHO
        if tc is None:
            bound = "no Tc for this controller"
        elif below:
            bound = f"all {n} samples settled by Tc = {tc:g} s (max {st['max']:.3f} s)"
        else:
            late = st["settled"] - round(frac * n)
            bound = (
                f"{round(frac * n)}/{n} settled by Tc = {tc:g} s ({late} later, "
                f"{st['never']} never, of which {s['diverged']['count']} diverged"
                + (f", {s['failed']['lost']} lost" if s.get("failed", {}).get("lost") else "")
                + ")"
            )
        dep = (
            "no rank correlation measurable"
            if rho is None
            else f"Spearman ρ = {rho:.2f} with ‖e(0)‖ (p = {p:.2g}): "
            + (
                "depends on the initial state"
                if dependent
                else "no significant dependence on the initial state "
                f"(rule: p < {DEPENDENCE_P:g} and |ρ| ≥ {DEPENDENCE_RHO:g})"
            )
        )
        cs = s["chi_settling_time_stats"][k]
        chi_frac = cs["fraction_by_Tc"]
        chi_txt = (
            ""
            if chi_frac is None or not cs["settled"]
            else f"; max|χ_i| below {float(k):g} by Tc in {round(chi_frac * n)}/{n} (max {cs['max']:.3f} s)"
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


def vbox_text(vb) -> str:
    """The velocity box in words (for titles and the verdict)."""
    if isinstance(vb, (int, float)):
        return "v0 = 0" if vb == 0 else f"|v0_i| ≤ {vb:g} rad/s"
    return f"|v0_i| ≤ [{', '.join(f'{float(v):.3g}' for v in vb)}] rad/s"


def verdict_lines(result: dict[str, Any]) -> list[str]:
    """A short text summary of a sweep (its sweep.json): fractions settled by Tc, settling times,
    correlation, divergences, the verdict and the timing, one string per line."""
    lines: list[str] = []
    s = result["sweep"]
    tc = result["Tc"]
    lines.append(
        f"{s['config']}/{s['run']} on {s['robot']}: {result['n_samples']} initial states "
        f"(seed {s['seed']}, {vbox_text(s['velocity_box'])}), T = {s['duration']:g} s"
        + (f", Tc = {tc:g} s" if tc is not None else "")
        + (f", plant {s['plant']['engine']}" if isinstance(s.get("plant"), dict) else "")
    )
    hdr = f"{'':<6}{'threshold':>10}{'by Tc':>8}{'settled':>9}{'min':>8}{'median':>8}{'p95':>8}{'max':>8}{'ρ(‖e0‖)':>9}"
    lines.append(hdr)
    lines.append("-" * len(hdr))
    g = lambda x: "n/a" if x is None else f"{x:.3f}"  # noqa: E731
    pct = lambda x: "n/a" if x is None else f"{100 * x:.1f}%"  # noqa: E731
    n = result["n_samples"]
    for what in ("e", "χ"):
        for k in KEYS:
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
            lines.append(
                f"{what:<6}{float(k):>10g}{pct(by_tc):>8}{pct(st['settled'] / n if n else None):>9}"
                f"{g(st['min']):>8}{g(st['median']):>8}{g(st['p95']):>8}{g(st['max']):>8}"
                f"{'n/a' if rho is None else f'{rho:.2f}':>9}"
            )
    d = result["diverged"]
    if d["count"]:
        lines.append(
            f"diverged: {d['count']} sample(s) {d['indices'][:10]}"
            f"{' …' if d['count'] > 10 else ''}: " + "; ".join(f"{n}× {r}" for r, n in d["reasons"].items())
        )
    f = result.get("failed") or {}
    if f.get("lost"):
        lines.append(
            f"lost: {f['lost']} sample(s) {f['lost_indices'][:10]}{' …' if f['lost'] > 10 else ''} "
            "(the run went on but left the joint range or never came back to the trajectory); "
            f"failed (diverged or lost): {f['count']}/{n}"
        )
    for k in KEYS:
        lines.append("verdict  " + result["verdict"][k]["summary"])
    t = result["timing"]
    rate = t["traj_steps_per_s"]
    lines.append(
        f"{t['samples_run']} run now, {t['samples_resumed']} resumed; {t['executor']}, "
        f"{t['wall_s']:.1f} s"
        + ("" if rate is None else f", {rate:.0f} trajectory steps/s")
        + ("" if t.get("total_s") is None else f" ({t['total_s']:.1f} s with the start-up)")
    )
    lines.append(
        "settling times in s: max_i |e_i| [rad] (e) or max_i |χ_i| of eq. (21) (χ) below the "
        "threshold until the end; ρ: Spearman rank correlation with ‖e(0)‖"
    )
    return lines
