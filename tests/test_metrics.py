"""Metrics on synthetic logs whose answers are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from rptc_pin.analysis.metrics import compute_metrics, saturation_fraction, settling_time, steady_state
from rptc_pin.sim.log import SimLog


def make_log(t, e, *, u=None, saturated=None, meta=None, v=None):
    T, n = e.shape
    zeros = np.zeros((T, n))
    u = zeros if u is None else u
    return SimLog(
        t=t,
        q=e.copy(),
        v=zeros.copy() if v is None else v,
        q_d=zeros.copy(),
        v_d=zeros.copy(),
        a_d=zeros.copy(),
        u=u,
        u_cmd=u.copy(),
        saturated=np.zeros((T, n), bool) if saturated is None else saturated,
        d=zeros.copy(),
        meta=meta or {"label": "syn", "controller": "none"},
    )


def test_settling_time_of_an_exponential():
    t = np.arange(10001) * 1e-3
    tau = 0.5
    e = np.stack([np.exp(-t / tau), -0.5 * np.exp(-t / tau)], axis=1)
    log = make_log(t, e)
    for th in (1e-2, 1e-3):
        exact = tau * np.log(1 / th)  # first time max|e| < th
        ts = settling_time(log, th)
        assert exact <= ts <= exact + 1e-3 + 1e-12


def test_settling_time_needs_the_error_to_stay_below():
    t = np.arange(1001) * 1e-2  # 10 s
    e = np.full((1001, 1), 1e-4)
    e[500] = 0.5  # one excursion at t = 5 s
    log = make_log(t, e)
    assert settling_time(log, 1e-2) == pytest.approx(5.01)
    e[-1] = 0.5
    assert settling_time(make_log(t, e), 1e-2) is None  # above at the end: never settled
    assert settling_time(make_log(t, np.zeros((1001, 1))), 1e-2) == 0.0


def test_steady_state_values_of_a_sine():
    t = np.arange(10001) * 1e-3
    A, f = 2e-3, 5.0
    e = np.stack([A * np.sin(2 * np.pi * f * t), np.full_like(t, 1e-4)], axis=1)
    u = np.stack([np.sign(np.sin(2 * np.pi * t)), np.zeros_like(t)], axis=1)  # square wave, 1 Hz
    log = make_log(t, e, u=u)
    ss = steady_state(log, t_ss=3.0)
    assert ss["rms_error_ss"][0] == pytest.approx(A / np.sqrt(2), rel=1e-3)
    assert ss["rms_error_ss"][1] == pytest.approx(1e-4, rel=1e-12)
    assert ss["max_abs_error_ss"][0] == pytest.approx(A, rel=1e-4)
    # a unit square wave jumps by 2 twice a second: 7 s → ~28 of total variation
    assert ss["torque_tv_ss"][0] == pytest.approx(28.0, abs=2.0)
    assert ss["torque_tv_ss"][1] == 0.0


def test_saturation_fraction_counts_samples_with_any_joint_clipped():
    t = np.arange(100) * 1e-3
    sat = np.zeros((100, 2), bool)
    sat[:10, 0] = True
    sat[5:25, 1] = True
    log = make_log(t, np.zeros((100, 2)), saturated=sat)
    assert saturation_fraction(log) == pytest.approx(0.25)


def test_compute_metrics_of_a_diverged_log():
    t = np.arange(50) * 1e-3
    log = make_log(
        t, np.ones((50, 2)), meta={"label": "x", "controller": "c", "diverged": True, "t_fail": 0.05, "reason": "boom"}
    )
    m = compute_metrics(log)
    assert m["diverged"] and m["t_fail"] == 0.05 and m["reason"] == "boom"
    assert m["settling_time"] == {"0.01": None, "0.001": None}
    assert m["rms_error_ss"] is None  # the run never reached the window
    assert m["max_abs_torque"] == [0.0, 0.0]
