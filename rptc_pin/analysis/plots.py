"""Figures in the style of the paper's Figs. 2–11. Functions return figures; nothing is shown.

Each error/torque figure has one panel pair per joint: the whole run, and beside it, for the
errors, |e| on a log scale over the whole run (a 3e-6 rad and a 5e-2 rad run both visible, the
steady-state window t ≥ t_ss shaded), for the torques a zoom on [t_ss, T]. Torque panels are
clipped to :data:`TORQUE_RANGE` × the joint's effort limit, the limit drawn, samples beyond
the clip marked at the edge. A run that chatters (:func:`rptc_pin.analysis.metrics.is_chattering`)
is drawn thin and behind the others (its torque as its running mean over a faint band of its
range), so it does not hide them, when it chatters at least ten times more than the run that
chatters least (runs that chatter alike are drawn alike). Up to :data:`MAX_ROWS`
joints are stacked; more joints fill further columns, and the figure size is capped
(:data:`MAX_SIZE`), so a 15-DOF arm stays readable. Panels carry the joint names of the log
(``meta["joint_names"]``). Vertical lines mark the predefined times Tc the runs' controllers
declare (``log.meta["Tc"]``), one line style per distinct Tc. A run that diverged is drawn up to
its failure, marked with a cross there and "(diverged at t = … s)" in the legend; one with no
sample at all is still listed in the legend. Beyond :data:`MAX_OVERLAID` runs, a figure of small
multiples (one panel per run, the others grey behind it) is written too.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ..scenario.outdir import atomic_write
from ..sim.log import SimLog

__all__ = [
    "MAX_OVERLAID", "MAX_ROWS", "MAX_SIZE", "TORQUE_RANGE", "joint_name", "plot_error_multiples", "plot_errors",
    "plot_torques", "plot_tracking", "save_figures",
]  # fmt: skip

_COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


#: Line styles of the Tc markers, one per distinct Tc (then repeated).
_TC_STYLES = ("--", ":", "-.", (0, (6, 2, 1, 2, 1, 2)))


def _tc_lines(logs: Sequence[SimLog]) -> list[tuple[float, str, object, str]]:
    """(Tc [s], colour, line style, legend label) per distinct Tc of the runs (``meta["Tc"]``):
    a style of its own for each Tc; black for one several runs share, the run's colour for one
    only that run has."""
    by_tc: dict[float, list[int]] = {}
    for c, log in enumerate(logs):
        tc = log.meta.get("Tc")
        if tc is not None:
            by_tc.setdefault(float(tc), []).append(c)
    lines = []
    for j, (tc, runs) in enumerate(sorted(by_tc.items())):
        ls = _TC_STYLES[j % len(_TC_STYLES)]
        if len(runs) == 1 and len(logs) > 1:
            c = runs[0]
            lines.append((tc, _COLORS[c % len(_COLORS)], ls, f"Tc = {tc:g} s ({logs[c].label})"))
        else:
            lines.append((tc, "k", ls, f"Tc = {tc:g} s"))
    return lines


#: Torque panels show at most this multiple of the joint's effort limit (samples beyond are marked).
TORQUE_RANGE = 1.2

#: More runs than this are also drawn as small multiples (:func:`plot_error_multiples`).
MAX_OVERLAID = 6


def _chatter_severity(log: SimLog, t_ss: float) -> float:
    """max_i chatter_i / limit_i of a run (the peak torque where a joint has no limit): the
    metrics' chattering measure against the scale :func:`~rptc_pin.analysis.metrics.is_chattering`
    compares it with; 0 for a run too short to tell."""
    from .metrics import chatter, max_abs_torque

    if log.diverged or len(log.t) < 2:
        return 0.0
    ch, peak = chatter(log, t_ss), max_abs_torque(log) or []
    if not ch:
        return 0.0
    lim = log.meta.get("effort_limit") or [None] * len(ch)
    out = 0.0
    for c, L, p in zip(ch, lim, peak, strict=False):
        ref = L if isinstance(L, (int, float)) and np.isfinite(L) and L > 0 else p
        if ref and np.isfinite(c):
            out = max(out, float(c) / float(ref))
    return out


def _thin_runs(logs: Sequence[SimLog], t_ss: float) -> list[bool]:
    """Which runs to draw thin and behind: those that chatter (the metrics' CHATTER_FRACTION of
    the limit) at least 10× more than the run that chatters least, so that the worst never hide
    the rest, and runs that chatter alike are drawn alike."""
    from .metrics import CHATTER_FRACTION

    sev = [_chatter_severity(log, t_ss) for log in logs]
    least = min(sev, default=0.0)
    return [x > CHATTER_FRACTION and x >= 10.0 * least for x in sev]


def _effort_limit(log: SimLog, i: int) -> float | None:
    lim = log.meta.get("effort_limit") or ()
    x = lim[i] if i < len(lim) else None
    return float(x) if isinstance(x, (int, float)) and np.isfinite(x) and x > 0 else None


#: At most this many joints are stacked in one column of panels.
MAX_ROWS = 4

#: The largest figure, (width, height) [inches] (at the runner's 110 dpi: 1980 × 1100 px).
MAX_SIZE = (18.0, 10.0)


def _grid(n: int) -> tuple[int, int]:
    """(rows, joint columns) for n joints: ≤ MAX_ROWS rows, as few columns as that allows."""
    rows = min(n, MAX_ROWS)
    return rows, -(-n // rows)


def joint_name(log: SimLog, i: int) -> str:
    """Joint i's name from the log's meta (``j<i+1>`` when the log carries none)."""
    names = log.meta.get("joint_names") or ()
    return str(names[i]) if i < len(names) else f"j{i + 1}"


def _dash(k: int) -> object:
    """Line style of the k-th run: solid for the first len(_COLORS) runs, then (the colours
    repeat) dash-dotted and dotted, so that no two of 30 runs look alike."""
    return ("-", "-.", ":")[min(k // len(_COLORS), 2)]


def _failure_label(log: SimLog) -> str:
    if not log.diverged:
        return log.label
    t = log.meta.get("t_fail")
    when = f" at t = {t:.3g} s" if isinstance(t, (int, float)) else ""
    return f"{log.label} (diverged{when}" + (", no samples)" if len(log.t) == 0 else ")")


def _two_column(logs: Sequence[SimLog], series: str, symbol: str, unit: str, t_ss: float, title: str):
    n = max(log.n for log in logs)
    rows, jcols = _grid(n)
    width = min(MAX_SIZE[0], 11.0 if jcols == 1 else 4.6 * jcols)
    height = min(MAX_SIZE[1], 1.9 * rows + 1.2)
    fig, axes = plt.subplots(
        rows, 2 * jcols, figsize=(width, height), squeeze=False, gridspec_kw={"width_ratios": [1.2, 1.0] * jcols}
    )
    tc_lines = _tc_lines(logs)
    small = jcols > 1
    log_scale = series != "u"  # errors: |e| on a log scale beside the linear panel
    thin = _thin_runs(logs, t_ss)
    bands = sum(thin) <= _MAX_BANDS  # more bands than that would cover the panels again
    for i in range(rows * jcols):
        r, c = i % rows, i // rows
        ax_full, ax_zoom = axes[r, 2 * c], axes[r, 2 * c + 1]
        if i >= n:
            ax_full.set_visible(False)
            ax_zoom.set_visible(False)
            continue
        for k, log in enumerate(logs):
            if i >= log.n or len(log.t) == 0:
                continue
            y = getattr(log, series)[:, i]
            style = dict(
                color=_COLORS[k % len(_COLORS)],
                ls=_dash(k),
                lw=0.5 if thin[k] else 1.1,
                alpha=0.55 if thin[k] else 1.0,
                zorder=1 if thin[k] else 3,
                label=_failure_label(log),
            )
            if thin[k] and not log_scale:  # torque: its local mean over a faint band of its range
                _band(ax_full, log.t, y, style, bands)
            else:
                ax_full.plot(log.t, y, **style)
            if log.diverged and np.isfinite(y[-1]):
                ax_full.plot(log.t[-1], y[-1], "x", color=style["color"], ms=8, mew=2)
            if log_scale:
                ax_zoom.semilogy(log.t, np.maximum(np.abs(y), _LOG_FLOOR), **style)
            else:
                m = log.t >= t_ss
                if m.any():
                    if thin[k]:
                        _band(ax_zoom, log.t[m], y[m], style, bands)
                    else:
                        ax_zoom.plot(log.t[m], y[m], **style)
        if not log_scale:
            _clip_torque_panels(logs, i, (ax_full, ax_zoom), t_ss)
        for tc, color, ls, _ in tc_lines:
            ax_full.axvline(tc, color=color, ls=ls, lw=0.8)
            if log_scale:
                ax_zoom.axvline(tc, color=color, ls=ls, lw=0.8)
        name = joint_name(logs[0], i)
        ax_full.set_title(name, fontsize=8 if small else 9, loc="left")
        if c == 0:
            ax_full.set_ylabel(f"${symbol}$ [{unit}]")
        for ax in (ax_full, ax_zoom):
            ax.grid(alpha=0.3)
            if small:
                ax.tick_params(labelsize=7)
            if r == rows - 1 or i == n - 1:
                ax.set_xlabel("t [s]", fontsize=8 if small else None)
        if log_scale:
            ax_zoom.axvspan(t_ss, max(float(log.t[-1]) for log in logs if len(log.t)), color="0.9", zorder=0)
            ax_zoom.set_ylim(bottom=max(_LOG_FLOOR, ax_zoom.get_ylim()[0]))
            if r == 0:
                ax_zoom.set_title(
                    f"$|{symbol}|$ (log); shaded: t ≥ {t_ss:g} s", fontsize=8 if small else 9, loc="right"
                )
        else:
            ax_zoom.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
            if r == 0:
                ax_zoom.set_title(f"zoom: t ≥ {t_ss:g} s", fontsize=8 if small else 9, loc="right")
    fig.suptitle(title, y=0.995, fontsize=11)
    handles, labels = [], []
    for k, log in enumerate(logs):  # every run, also one without samples
        handles.append(
            plt.Line2D(
                [], [], color=_COLORS[k % len(_COLORS)], ls=_dash(k), lw=1.1, marker="x" if log.diverged else None
            )
        )
        labels.append(_failure_label(log))
    for _, color, ls, text in tc_lines:
        handles.append(plt.Line2D([], [], color=color, ls=ls, lw=0.8))
        labels.append(text)
    if any(thin):
        handles.append(plt.Line2D([], [], color="0.4", lw=0.5))
        mean = "chattering (thin): torque's mean" + (", band = range" if bands else "")
        labels.append(mean if series == "u" else "thin: chattering run")
    if series == "u" and any(_effort_limit(log, i) for log in logs for i in range(log.n)):
        handles.append(plt.Line2D([], [], color="0.35", ls=(0, (1, 1)), lw=0.8))
        labels.append("effort limit")
    # as many columns as fit the figure's width (≈ 5 pt per character of the longest label at 9 pt,
    # plus the handle and spacing), and room above the axes for as many rows as that makes
    width_in, height_in = fig.get_size_inches()
    fit = int(72.0 * width_in // (5.0 * max(len(x) for x in labels) + 45.0))
    ncol = max(1, min(len(labels), 6, fit))
    legend_rows = -(-len(labels) // ncol)
    fig.legend(
        handles,
        labels,
        loc="upper center",
        ncol=ncol,
        frameon=False,
        bbox_to_anchor=(0.5, 1.0 - 0.2 / height_in),
        fontsize=9,
    )
    fig.tight_layout(rect=(0, 0, 1, 1.0 - (0.25 + 0.19 * legend_rows) / height_in))
    return fig


#: At most this many chattering runs get the band of their range (more would cover the panels).
_MAX_BANDS = 2


def _band(ax, t: np.ndarray, y: np.ndarray, style: dict, band: bool = True) -> None:
    """A chattering signal as its running mean over the chattering window (1/CHATTER_CUTOFF_HZ),
    thin, over a faint band between its running min and max (``band``)."""
    from numpy.lib.stride_tricks import sliding_window_view

    from .metrics import CHATTER_CUTOFF_HZ

    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    w = max(3, int(round(1.0 / (CHATTER_CUTOFF_HZ * dt))) | 1)
    if len(y) < w or not np.all(np.isfinite(y)):
        ax.plot(t, y, **style)
        return
    win = sliding_window_view(np.pad(y, w // 2, mode="edge"), w)  # (T, w)
    if band:
        ax.fill_between(t, win.min(axis=1), win.max(axis=1), color=style["color"], alpha=0.12, lw=0, zorder=0.5)
    ax.plot(t, win.mean(axis=1), **style)


#: The smallest |e| drawn on a log scale [rad, rad/s] (an exact zero would have no place there).
_LOG_FLOOR = 1e-12


def _clip_torque_panels(logs: Sequence[SimLog], i: int, axes, t_ss: float) -> None:
    """Joint i's torque panels within ±TORQUE_RANGE × the effort limit (the largest of the runs'),
    samples beyond marked on the edge: the whole run shows the limit (drawn), the zoom only the
    window's own range (the limit drawn where it falls inside)."""
    lims = [x for x in (_effort_limit(log, i) for log in logs if i < log.n) if x is not None]
    if not lims:
        return
    lim = max(lims)
    edge = TORQUE_RANGE * lim
    for ax, zoom in zip(axes, (False, True), strict=True):
        lo, hi, outside = (np.inf, -np.inf, False) if zoom else (-lim, lim, False)
        for k, log in enumerate(logs):
            if i >= log.n or len(log.t) == 0:
                continue
            y = log.u[:, i]
            w = log.t >= t_ss if zoom else np.ones(len(y), dtype=bool)
            yw = y[w & np.isfinite(y)]
            if yw.size:
                lo, hi = min(lo, float(yw.min())), max(hi, float(yw.max()))
            m = w & (np.abs(y) > edge)
            if m.any():
                outside = True
                ax.plot(log.t[m], np.sign(y[m]) * edge * 0.985, ls="none", marker="^", ms=3,
                        color=_COLORS[k % len(_COLORS)], zorder=4)  # fmt: skip
        if not np.isfinite(lo):
            continue
        pad = 0.05 * max(hi - lo, 1e-9 * lim)
        bottom, top = max(lo - pad, -edge), min(hi + pad, edge)
        for sign in (1.0, -1.0):
            if bottom <= sign * lim <= top:
                ax.axhline(sign * lim, color="0.35", ls=(0, (1, 1)), lw=0.8, zorder=2)
        ax.set_ylim(bottom, top)
        if outside:
            ax.text(
                0.99,
                0.02,
                f"clipped at ±{TORQUE_RANGE:g}× limit; ▲: beyond",
                transform=ax.transAxes,
                ha="right",
                va="bottom",
                fontsize=6,
                color="0.3",
            )


def plot_errors(logs: Sequence[SimLog], *, t_ss: float = 3.0, velocity: bool = False, title: str | None = None):
    """Position (Figs. 3, 6, 9, 11) or velocity (Figs. 4, 7) tracking errors of several runs."""
    what = "velocity tracking errors" if velocity else "position tracking errors"
    head = f"{title}: {what}" if title else what
    if velocity:
        return _two_column(logs, "e_dot", r"\dot e", "rad/s", t_ss, head)
    return _two_column(logs, "e", "e", "rad", t_ss, head)


def plot_torques(logs: Sequence[SimLog], *, t_ss: float = 3.0, title: str | None = None):
    """Applied torques of several runs (Figs. 5, 8, 10)."""
    return _two_column(logs, "u", "u", "N·m", t_ss, f"{title}: input torques" if title else "input torques")


def plot_error_multiples(logs: Sequence[SimLog], *, t_ss: float = 3.0, title: str | None = None):
    """Small multiples: one panel per run of max_i |e_i| [rad] on a log scale, every other run
    in light grey behind it (for more runs than one overlaid figure can tell apart)."""
    logs = [log for log in logs if len(log.t) > 1]
    k = len(logs)
    cols = min(4, k)
    rows = -(-k // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(min(MAX_SIZE[0], 4.2 * cols), min(MAX_SIZE[1], 2.2 * rows + 0.9)),
                             squeeze=False, sharex=True, sharey=True)  # fmt: skip
    err = [np.maximum(np.abs(log.e).max(axis=1), _LOG_FLOOR) for log in logs]
    tc_lines = _tc_lines(logs)
    for j in range(rows * cols):
        ax = axes[j // cols, j % cols]
        if j >= k:
            ax.set_visible(False)
            continue
        for o in range(k):
            if o != j:
                ax.semilogy(logs[o].t, err[o], color="0.82", lw=0.6, zorder=1)
        ax.semilogy(logs[j].t, err[j], color=_COLORS[j % len(_COLORS)], lw=1.1, zorder=3)
        if logs[j].diverged:
            ax.plot(logs[j].t[-1], err[j][-1], "x", color=_COLORS[j % len(_COLORS)], ms=8, mew=2)
        tc = logs[j].meta.get("Tc")
        for value, _, ls, _ in tc_lines:
            if tc is not None and float(tc) == value:
                ax.axvline(value, color="k", ls=ls, lw=0.8)
        ax.axvspan(t_ss, float(logs[j].t[-1]), color="0.93", zorder=0)
        ax.set_title(_failure_label(logs[j]), fontsize=8, loc="left")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        if j % cols == 0:
            ax.set_ylabel("max$_i$ |e$_i$| [rad]", fontsize=8)
        if j // cols == rows - 1 or j + cols >= k:
            ax.set_xlabel("t [s]", fontsize=8)
    head = "max_i |e_i| per run (others grey; dashes: its Tc; shaded: t ≥ t_ss)"
    fig.suptitle(f"{title}: {head}" if title else head, fontsize=10)
    fig.tight_layout()
    return fig


def plot_tracking(log: SimLog, *, title: str | None = None):
    """Desired and actual joint positions of one run (Fig. 2), ≤ MAX_ROWS joints per column."""
    n = log.n
    rows, cols = _grid(n)
    fig, axes = plt.subplots(
        rows,
        cols,
        figsize=(min(MAX_SIZE[0], 8.0 if cols == 1 else 4.5 * cols), min(MAX_SIZE[1], 1.8 * rows + 1.0)),
        squeeze=False,
        sharex=True,
    )
    for i in range(rows * cols):
        ax = axes[i % rows, i // rows]
        if i >= n:
            ax.set_visible(False)
            continue
        ax.plot(log.t, log.q_d[:, i], "k--", lw=1.0, label="desired $q_d$")
        ax.plot(log.t, log.q[:, i], color=_COLORS[0], lw=1.1, label=f"{_failure_label(log)} $q$")
        ax.set_title(joint_name(log, i), fontsize=9, loc="left")
        if i // rows == 0:
            ax.set_ylabel("$q$ [rad]")
        ax.grid(alpha=0.3)
        if i % rows == rows - 1 or i == n - 1:
            ax.set_xlabel("t [s]")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(
        f"{title}: position tracking, {log.label}" if title else f"position tracking: {log.label}", fontsize=11
    )
    fig.tight_layout()
    return fig


def save_figures(
    logs: Sequence[SimLog], out_dir: Path, *, t_ss: float = 3.0, prefix: str = "", title: str | None = None
) -> list[Path]:
    """Write tracking, position-error, velocity-error and torque figures as PNG; return their paths.

    Runs with fewer than two samples (diverged at once) have no curve but stay in the legends;
    ``title`` (the config or robot name) heads every figure.
    """
    out_dir = Path(out_dir)
    written: list[Path] = []
    logs = list(logs)
    drawable = [log for log in logs if len(log.t) > 1]
    if not drawable:
        return written

    def _save(fig, name: str) -> None:
        path = out_dir / f"{prefix}{name}.png"
        with atomic_write(path, "wb") as fh:
            fig.savefig(fh, format="png", dpi=110)
        plt.close(fig)
        written.append(path)

    _save(plot_tracking(drawable[0], title=title), "tracking")
    _save(plot_errors(logs, t_ss=t_ss, title=title), "position_errors")
    _save(plot_errors(logs, t_ss=t_ss, velocity=True, title=title), "velocity_errors")
    _save(plot_torques(logs, t_ss=t_ss, title=title), "torques")
    if len(drawable) > MAX_OVERLAID:
        _save(plot_error_multiples(drawable, t_ss=t_ss, title=title), "errors_by_run")
    return written


def histogram_settling(times: np.ndarray, tc: float | None, threshold: float, ax=None):
    """Histogram of settling times (NaN = never settled) with the Tc marker; returns the axes."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 3.5))
    finite = times[np.isfinite(times)]
    if finite.size:
        ax.hist(finite, bins=30, color=_COLORS[0], alpha=0.8)
    if tc:
        ax.axvline(tc, color="k", ls="--", lw=1.0, label=f"Tc = {tc:g} s")
        ax.legend()
    never = int(np.sum(~np.isfinite(times)))
    ax.set_title(f"settling time to {threshold:g} rad ({never} never settled)")
    ax.set_xlabel("settling time [s]")
    ax.set_ylabel("samples")
    return ax
