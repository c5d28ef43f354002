"""docs/img/predefined_time_settling.png: settling time to 1e-3 rad vs ‖e(0)‖, PTTC against the
faithful RPTC, per robot, Tc drawn. Reads the sweeps of docs/predefined-time.md §6:

    MPLBACKEND=Agg python docs/img/predefined_time_figure.py results
"""

import json
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

root = Path(sys.argv[1] if len(sys.argv) > 1 else "results")
robots = ("paper_2dof", "ur5", "panda")
fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
for ax, robot in zip(axes, robots, strict=True):
    for run, color, marker in (("pttc", "C0", "o"), ("rptc", "C3", "s")):
        path = root / (f"pt_{robot}_tc1.0" if run == "pttc" else f"pt_{robot}_tc1.0_{run}") / "sweep.json"
        if not path.exists():
            continue
        d = json.loads(path.read_text())
        T = d["sweep"]["duration"]
        x = np.array([r["initial_error_norm"] for r in d["samples"]])
        ts = np.array([r["settling_time"]["0.001"] for r in d["samples"]], dtype=float)  # None → NaN
        ok = np.isfinite(ts)
        label = f"{run} (N = {len(x)}): {100 * d['fraction_settled_by_Tc']['0.001']:.1f} % by Tc"
        ax.scatter(x[ok], ts[ok], s=8, color=color, marker=marker, alpha=0.6, label=label)
        if (~ok).any():
            never = f"{run}: never (plotted at T = {T:g} s)"
            ax.scatter(x[~ok], np.full((~ok).sum(), T), s=14, color=color, marker="x", label=never)
    ax.axhline(1.0, color="k", ls="--", lw=1, label="Tc = 1 s")
    ax.axhline(0.8, color="k", ls=":", lw=1, label="t_s = 0.8 Tc")
    ax.set_title(f"{robot}: settling to 1e-3 rad (±20 % inertia, d_r)", fontsize=10)
    ax.set_xlabel("‖e(0)‖ [rad]")
    ax.set_ylabel("settling time [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center right")
fig.tight_layout()
out = Path(__file__).with_name("predefined_time_settling.png")
fig.savefig(out, dpi=100)
print(out)
