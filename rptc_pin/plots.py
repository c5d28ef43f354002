"""Figures in the style of the paper's Figs. 2–11. Functions return figures; nothing is shown.

Each error/torque figure has one row per joint and two columns: the whole run, and a zoom on
the steady-state window [t_ss, T]. Dashed vertical lines mark the predefined times Tc the runs'
controllers declare (``log.meta["Tc"]``): black for a Tc several runs share, in the run's colour
for one that only that run has.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from .log import SimLog

__all__ = ["plot_errors", "plot_torques", "plot_tracking", "save_figures"]

_COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def _tc_lines(logs: Sequence[SimLog]) -> list[tuple[float, str, str]]:
    """(Tc [s], colour, legend label) per distinct Tc of the runs (``meta["Tc"]``)."""
    by_tc: dict[float, list[int]] = {}
    for c, log in enumerate(logs):
        tc = log.meta.get("Tc")
        if tc is not None:
            by_tc.setdefault(float(tc), []).append(c)
    lines = []
    for tc, runs in by_tc.items():
        if len(runs) == 1 and len(logs) > 1:
            c = runs[0]
            lines.append((tc, _COLORS[c % len(_COLORS)], f"Tc = {tc:g} s ({logs[c].label})"))
        else:
            lines.append((tc, "k", f"Tc = {tc:g} s"))
    return lines


def _two_column(logs: Sequence[SimLog], series: str, symbol: str, unit: str, t_ss: float, title: str):
    n = max(log.n for log in logs)
    fig, axes = plt.subplots(n, 2, figsize=(11, 1.9 * n + 1.0), squeeze=False, sharex="col",
                             gridspec_kw={"width_ratios": [1.2, 1.0]})
    tc_lines = _tc_lines(logs)
    for i in range(n):
        ax_full, ax_zoom = axes[i]
        for c, log in enumerate(logs):
            if i >= log.n or len(log.t) == 0:
                continue
            y = getattr(log, series)[:, i]
            label = log.label + (" (diverged)" if log.diverged else "")
            style = dict(color=_COLORS[c % len(_COLORS)], lw=1.1, label=label)
            ax_full.plot(log.t, y, **style)
            m = log.t >= t_ss
            if m.any():
                ax_zoom.plot(log.t[m], y[m], **style)
        for tc, color, _ in tc_lines:
            ax_full.axvline(tc, color=color, ls="--", lw=0.8)
        ax_full.set_ylabel(f"${symbol}_{{{i + 1}}}$ [{unit}]")
        ax_full.grid(alpha=0.3)
        ax_zoom.grid(alpha=0.3)
        ax_zoom.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    axes[0, 0].set_title(title)
    axes[0, 1].set_title(f"zoom: t ≥ {t_ss:g} s")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    for _, color, text in tc_lines:
        handles.append(plt.Line2D([], [], color=color, ls="--", lw=0.8))
        labels.append(text)
    fig.legend(handles, labels, loc="upper center", ncol=min(len(labels), 6), frameon=False,
               bbox_to_anchor=(0.5, 1.0))
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return fig


def plot_errors(logs: Sequence[SimLog], *, t_ss: float = 3.0, velocity: bool = False):
    """Position (Figs. 3, 6, 9, 11) or velocity (Figs. 4, 7) tracking errors of several runs."""
    if velocity:
        return _two_column(logs, "e_dot", r"\dot e", "rad/s", t_ss, "velocity tracking errors")
    return _two_column(logs, "e", "e", "rad", t_ss, "position tracking errors")


def plot_torques(logs: Sequence[SimLog], *, t_ss: float = 3.0):
    """Applied torques of several runs (Figs. 5, 8, 10)."""
    return _two_column(logs, "u", "u", "N·m", t_ss, "input torques")


def plot_tracking(log: SimLog):
    """Desired and actual joint positions of one run (Fig. 2)."""
    n = log.n
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.8 * n + 0.8), squeeze=False, sharex=True)
    for i in range(n):
        ax = axes[i, 0]
        ax.plot(log.t, log.q_d[:, i], "k--", lw=1.0, label="desired $q_d$")
        ax.plot(log.t, log.q[:, i], color=_COLORS[0], lw=1.1, label=f"{log.label} $q$")
        ax.set_ylabel(f"$q_{{{i + 1}}}$ [rad]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[0, 0].set_title(f"position tracking: {log.label}")
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def save_figures(logs: Sequence[SimLog], out_dir: Path, *, t_ss: float = 3.0, prefix: str = "") -> list[Path]:
    """Write tracking, position-error, velocity-error and torque figures as PNG; return their paths."""
    out_dir = Path(out_dir)
    written: list[Path] = []
    logs = [log for log in logs if len(log.t) > 1]
    if not logs:
        return written

    def _save(fig, name: str) -> None:
        path = out_dir / f"{prefix}{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    _save(plot_tracking(logs[0]), "tracking")
    _save(plot_errors(logs, t_ss=t_ss), "position_errors")
    _save(plot_errors(logs, t_ss=t_ss, velocity=True), "velocity_errors")
    _save(plot_torques(logs, t_ss=t_ss), "torques")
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
