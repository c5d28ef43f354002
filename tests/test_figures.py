"""The figures show what matters (rptc_pin/analysis/plots.py): |e| on a log scale, torque panels
clipped to 1.2x the effort limit with the limit drawn and outliers marked, a chattering run thin
and behind, one line style per distinct Tc, small multiples beyond six runs."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rptc_pin.analysis.plots import MAX_OVERLAID, TORQUE_RANGE, plot_errors, plot_torques, save_figures  # noqa: E402
from rptc_pin.sim.log import SimLog  # noqa: E402

T, DT = 3000, 1e-3


def _log(label, u, e, tc=None):
    t = np.arange(T) * DT
    z = np.zeros((T, 1))
    meta = {"label": label, "controller": label, "effort_limit": [100.0], "joint_names": ["j"], "Tc": tc}
    return SimLog(t=t, q=e, v=z.copy(), q_d=z.copy(), v_d=z.copy(), a_d=z.copy(), u=u, u_cmd=u.copy(),
                  saturated=np.zeros((T, 1), bool), d=z.copy(), meta=meta)  # fmt: skip


def _runs():
    t = np.arange(T) * DT
    smooth_u = (30 * np.sin(2 * np.pi * t))[:, None]
    chatter_u = smooth_u + 90 * np.where(np.arange(T) % 2, 1.0, -1.0)[:, None]
    chatter_u[100] = 400.0  # an outlier far beyond the limit
    smooth = _log("smooth", smooth_u, (1e-6 + 0.1 * np.exp(-t / 0.1))[:, None], tc=1.0)
    hard = _log("hard", chatter_u, (1e-2 + 0.1 * np.exp(-t / 0.3))[:, None], tc=1.8)
    return smooth, hard


def test_torque_panels_are_clipped_with_the_limit_drawn_and_the_chattering_run_behind():
    smooth, hard = _runs()
    fig = plot_torques([smooth, hard], t_ss=1.0)
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    assert -TORQUE_RANGE * 100.0 - 1e-9 <= lo and hi <= TORQUE_RANGE * 100.0 + 1e-9
    ys = [tuple(line.get_ydata()) for line in ax.lines if len(line.get_ydata()) == 2]
    assert (100.0, 100.0) in ys and (-100.0, -100.0) in ys  # the effort limit, both signs
    marks = [line for line in ax.lines if line.get_marker() == "^"]
    assert marks and np.allclose(np.abs(marks[0].get_ydata()), 0.985 * TORQUE_RANGE * 100.0)  # the outlier
    by_label = {line.get_label(): line for line in ax.lines}
    assert by_label["hard"].get_linewidth() < by_label["smooth"].get_linewidth()
    assert by_label["hard"].get_zorder() < by_label["smooth"].get_zorder()
    plt.close(fig)


def test_errors_have_a_log_panel_and_one_style_per_tc():
    smooth, hard = _runs()
    fig = plot_errors([smooth, hard], t_ss=1.0)
    assert fig.axes[1].get_yscale() == "log" and fig.axes[0].get_yscale() == "linear"
    styles = {line.get_linestyle() for line in fig.axes[0].lines if len(line.get_xdata()) == 2}
    assert len(styles) == 2  # Tc = 1 s and Tc = 1.8 s do not look alike
    plt.close(fig)


def test_small_multiples_beyond_six_runs(tmp_path):
    smooth, _ = _runs()
    logs = [_log(f"r{k}", smooth.u.copy(), smooth.q * (k + 1)) for k in range(MAX_OVERLAID + 1)]
    names = {p.name for p in save_figures(logs, tmp_path, t_ss=1.0)}
    assert "errors_by_run.png" in names
    (tmp_path / "few").mkdir()
    assert "errors_by_run.png" not in {p.name for p in save_figures(logs[:MAX_OVERLAID], tmp_path / "few", t_ss=1.0)}
