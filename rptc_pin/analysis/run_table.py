"""The run table of ``rptc-pin run``: one row per run of a ``metrics.json``, in words a reader
cannot misread (every number is :mod:`rptc_pin.analysis.metrics`' rule; the layout is
:mod:`rptc_pin.analysis.table`'s)."""

from __future__ import annotations

import math
from typing import Any

from .metrics import is_chattering, run_verdict
from .table import Column, text_table

__all__ = ["saturation_cell", "summary_lines"]

#: The longest label or controller name shown whole [characters]; longer ones are elided with a legend.
NAME_WIDTH = 30


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _time(x) -> str:
    return "never" if x is None else f"{x:.3f}"


def _worst(v) -> str:
    if not v:
        return "n/a"
    return f"{max(float(x) if _finite(x) else math.inf for x in v):.2e}"


def _peak(r: dict[str, Any]) -> str:
    """The torque peak [N·m] and, where the joint has a limit, its share of it (the worst joint's)."""
    peaks = r.get("max_abs_torque")
    if not peaks:
        return "n/a"
    lim = r.get("effort_limit") or [None] * len(peaks)
    ratios = [p / L if _finite(p) and _finite(L) and L > 0 else None for p, L in zip(peaks, lim, strict=False)]
    if any(x is not None for x in ratios):
        k = max((i for i, x in enumerate(ratios) if x is not None), key=lambda i: ratios[i])
        return f"{peaks[k]:.3g} ({100 * ratios[k]:.0f}%)"
    return f"{max(peaks):.3g}"


def saturation_cell(r: dict[str, Any]) -> str:
    """The saturated share of the samples and who put the torque at the limit: ``clip`` (the
    plant), ``law`` (the law's own scaling) or both (:func:`rptc_pin.metrics.saturation`)."""
    frac = r.get("saturation_fraction")
    if frac is None:
        return "n/a"
    by = r.get("saturation_by") or {}
    who = [name for key, name in (("plant_clip", "clip"), ("law_scaling", "law")) if (by.get(key) or 0) > 0]
    share = "<0.1%" if 0 < frac < 5e-4 else f"{100 * frac:.1f}%"  # a few samples at the limit are not "0.0%"
    return share + (f" {'+'.join(who)}" if who else "")


def _chatter(r: dict[str, Any]) -> str:
    ch = r.get("chatter_ss")
    if not ch:
        return "n/a"
    worst = max(float(x) for x in ch)
    return f"{worst:.2g}" + (" !" if is_chattering(r) else "")


def _status(r: dict[str, Any]) -> str:
    if r.get("diverged"):
        t = r.get("t_fail")
        return f"diverged t={t:.3g}s" if _finite(t) else "diverged"
    return run_verdict(r)["status"]


COLUMNS = (
    Column(header="run", max_width=NAME_WIDTH),
    Column(header="ctrl", max_width=NAME_WIDTH),
    Column(header="ts(1e-2)", align=">"),
    Column(header="ts(1e-3)", align=">"),
    Column(header="rms e_ss", align=">"),
    Column(header="max e_ss", align=">"),
    Column(header="max|u| (of limit)", align=">"),
    Column(header="sat", align=">"),
    Column(header="chatter", align=">"),
    Column(header="limits", align=">"),
    Column(header="status"),
)


def summary_lines(result: dict[str, Any]) -> list[str]:
    """The table of every run of ``result`` (the ``metrics.json`` content) and its key, as lines."""
    rows = []
    for r in result["runs"]:
        ts = r["settling_time"]
        rows.append(
            [
                str(r["label"]), str(r["controller"]), _time(ts.get("0.01")), _time(ts.get("0.001")),
                _worst(r.get("rms_error_ss")), _worst(r.get("max_abs_error_ss")), _peak(r), saturation_cell(r),
                _chatter(r), _limits(r), _status(r),
            ]
        )  # fmt: skip
    t_ss = {r.get("t_ss") for r in result["runs"]}
    window = f"from t_ss = {t_ss.pop():g} s" if len(t_ss) == 1 and None not in t_ss else "from t_ss"
    return [
        *text_table(COLUMNS, rows),
        "settling times in s (max_i |e_i| below the threshold until the end), errors in rad (steady state "
        f"{window}), torque in N·m;",
        "sat: samples with some joint's torque at its effort limit (clip: the plant clipped it; law: the law "
        "scaled its command into it);",
        "chatter: max_i RMS of u_i beyond its local cubic fit in the steady state [N·m] (! : chattering);",
        "limits: samples outside the joint (q) / velocity (v) limits; status: the verdict of report.md",
    ]


def _limits(r: dict[str, Any]) -> str:
    """Limit violations of a run in a few characters: samples outside the position / velocity limits."""
    lim = r.get("limits")
    if not lim:
        return "n/a"
    q, v = (lim.get(k) or {} for k in ("position", "velocity"))
    if not q.get("count") and not v.get("count"):
        return "inside"
    return f"q{q.get('count', 0)}/v{v.get('count', 0)}"
