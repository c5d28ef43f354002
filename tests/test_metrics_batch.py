"""metrics.batch_metrics and first_times_below against the single-run functions they batch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rptc_pin.analysis.metrics import (
    batch_metrics,
    chattering,
    compute_metrics,
    control_energy,
    error_integrals,
    first_time_below,
    first_times_below,
)
from rptc_pin.sim.log import SimLog

REL = 1e-12  # sums may add in another order; observed: bitwise equal


def _close(a, b, path="") -> None:
    """a == b, floats to REL (relative, or absolute below 1), NaN == NaN, recursively."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _close(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=REL, abs_tol=REL), (path, a, b)
    else:
        assert a == b, (path, a, b)


def _reference(log: SimLog, t_ss: float) -> dict:
    out = compute_metrics(log, t_ss)
    chat = chattering(log, t_ss)
    ints = error_integrals(log)
    out["iae"], out["ise"], out["itae"], out["energy"] = ints["iae"], ints["ise"], ints["itae"], control_energy(log)
    out["torque_tv_rate_ss"], out["hf_power_share_ss"] = chat["torque_tv_rate"], chat["hf_power_share"]
    return out


def test_first_times_below_is_first_time_below_row_by_row():
    rng = np.random.default_rng(3)
    t = np.arange(400) * 1e-3
    X = np.abs(rng.normal(size=(40, 400))) * np.exp(-t / rng.uniform(0.02, 0.3, size=(40, 1)))
    X[3, -1] = 1.0  # above at the end: never
    X[4] = 0.0  # below from the start
    X[5, 100] = np.nan  # NaN counts as above
    X[6, -1] = np.nan
    for th in (1e-2, 1e-3):
        assert first_times_below(t, X, th) == [first_time_below(t, x, th) for x in X]
    assert first_times_below(t[:0], X[:, :0], 1e-2) == [None] * 40


def _random_logs(rng, B: int, T: int, n: int) -> list[SimLog]:
    t = np.arange(T) * 1e-3
    q_d = rng.normal(size=(T, n))
    v_d = rng.normal(size=(T, n))
    limits = {"lower": [-2.0] * (n - 1) + [None], "upper": [2.0] * (n - 1) + [None], "velocity": [3.0] * n}
    logs = []
    for b in range(B):
        q = q_d + rng.normal(size=(T, n)) * np.exp(-t / 0.05)[:, None] * rng.uniform(0.1, 3.0)
        u = rng.normal(size=(T, n)) * 10.0
        names = [f"j{i}" for i in range(n)]
        meta = {"label": f"r{b}", "controller": "syn", "Tc": 0.2, "limits": limits, "joint_names": names}
        keep = T
        if b == 2:  # a diverged run: shorter, through the single-run functions
            keep, meta = T // 2, {**meta, "diverged": True, "t_fail": float(t[T // 2])}
        logs.append(
            SimLog(
                t=t[:keep],
                q=q[:keep],
                v=(v_d + rng.normal(size=(T, n)))[:keep],
                q_d=q_d[:keep],
                v_d=v_d[:keep],
                a_d=np.zeros((keep, n)),
                u=u[:keep],
                u_cmd=u[:keep],
                saturated=(np.abs(u) > 15.0)[:keep],
                d=np.zeros((keep, n)),
                meta=meta,
            )  # fmt: skip
        )
    return logs


@pytest.mark.parametrize(("B", "T", "t_ss"), [(11, 700, 0.3), (3, 300, 0.5), (1, 50, 0.01)])
def test_batch_metrics_are_the_single_run_metrics_on_random_logs(B, T, t_ss):
    logs = _random_logs(np.random.default_rng(B), B, T, 4)
    for log, got in zip(logs, batch_metrics(logs, t_ss), strict=True):
        _close(got, _reference(log, t_ss))


def test_batch_metrics_are_the_single_run_metrics_on_a_batch_of_panda_runs():
    from rptc_pin.scenario.runner import build_scenario, default_config, run_batch

    cfg = default_config("panda", duration=1.0)
    sc = build_scenario(cfg, cfg.robots[0])
    run = next(r for r in cfg.runs if r.label == "rptc_paper")
    q0s = sc.trajectory.evaluate(np.zeros(1))[0][0] + 0.3 * np.random.default_rng(0).normal(size=(10, 7))
    logs = run_batch(cfg, run, sc, q0s=q0s, duration=1.0, num_threads=1)
    for log, got in zip(logs, batch_metrics(logs, cfg.t_ss), strict=True):
        assert got == _reference(log, cfg.t_ss)  # the same floats
