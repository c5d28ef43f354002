"""A sweep's two figures: settling-time histograms against Tc, and settling time against the
initial error norm."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.metrics import SETTLING_THRESHOLDS
from ..scenario.outdir import atomic_write
from .store import HIST_FILE, SCATTER_FILE
from .worker import KEYS

__all__ = ["save_sweep_figures"]


def _nan(x) -> float:
    return float("nan") if x is None else float(x)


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

    from ..analysis.plots import histogram_settling

    out_dir = Path(out_dir)
    recs = sorted(records, key=lambda r: r["index"])
    written = []
    fig, axes = plt.subplots(1, len(KEYS), figsize=(6 * len(KEYS), 3.8), squeeze=False)
    for ax, k, th in zip(axes[0], KEYS, SETTLING_THRESHOLDS, strict=True):
        ts = np.array([_nan(r["settling_time"][k]) for r in recs])
        histogram_settling(ts, tc, th, ax=ax)
        finite = ts[np.isfinite(ts)]
        ax.set_xlim(0.0, 1.1 * max(float(finite.max()) if finite.size else duration, tc or 0.0))
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = out_dir / HIST_FILE
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
    written.append(path)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    x = np.array([r["initial_error_norm"] for r in recs])
    markers = {"0.01": "o", "0.001": "s"}
    for c, k in enumerate(KEYS):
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
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
    written.append(path)
    return written
