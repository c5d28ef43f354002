"""IAE/ISE/ITAE, control energy and chattering on synthetic logs with closed-form answers."""

from __future__ import annotations

import math

import numpy as np

from rptc_pin.analysis.metrics import chattering, control_energy, error_integrals, performance_metrics
from tests.test_metrics import make_log

T_END, DT = 5.0, 1e-3
t = np.arange(round(T_END / DT) + 1) * DT


def test_error_integrals_of_an_exponential():
    a, tau = np.array([0.3, -0.1]), 0.5
    log = make_log(t, a * np.exp(-t / tau)[:, None])
    got = error_integrals(log)  # trapezoidal rule: relative error ≈ (k·dt)²/12 for exp(−k t), k ≤ 4/s
    x = np.exp(-T_END / tau)
    np.testing.assert_allclose(got["iae"], np.abs(a) * tau * (1 - x), rtol=2e-6)
    np.testing.assert_allclose(got["ise"], a**2 * tau / 2 * (1 - x**2), rtol=2e-6)
    np.testing.assert_allclose(got["itae"], np.abs(a) * tau**2 * (1 - (1 + T_END / tau) * x), rtol=2e-6)
    ss = error_integrals(log, 2.0)  # the window [2, 5] s, t absolute
    y = np.exp(-2.0 / tau)
    np.testing.assert_allclose(ss["iae"], np.abs(a) * tau * (y - x), rtol=2e-6)
    np.testing.assert_allclose(ss["itae"], np.abs(a) * tau * ((2.0 + tau) * y - (T_END + tau) * x), rtol=2e-6)


def test_control_energy_of_a_held_torque_is_exact():
    u = np.tile([[3.0, -4.0]], (len(t), 1))  # ‖u‖² = 25
    log = make_log(t, np.zeros((len(t), 2)), u=u)
    assert math.isclose(control_energy(log), 25.0 * T_END, rel_tol=1e-12)
    assert math.isclose(control_energy(log, 3.0), 25.0 * 2.0, rel_tol=1e-12)


def test_chattering_of_a_slow_sine_with_a_fast_ripple():
    """u = sin(2π·5 t) + 0.1 sin(2π·100 t) on whole periods: 1 % of the power is above 50 Hz;
    total variation per second of A sin(2πft) is 4Af."""
    tt = t[:-1]  # 5000 samples, an integer number of periods of both
    u1 = np.sin(2 * np.pi * 5 * tt) + 0.1 * np.sin(2 * np.pi * 100 * tt)
    u = np.stack([u1, np.sin(2 * np.pi * 5 * tt)], axis=1)
    log = make_log(tt, np.zeros_like(u), u=u)
    ch = chattering(log)
    np.testing.assert_allclose(ch["hf_power_share"], [0.01 / 1.01, 0.0], atol=1e-9)
    np.testing.assert_allclose(ch["torque_tv_rate"][1], 4 * 1 * 5, rtol=2e-3)
    assert ch["torque_tv_rate"][0] > 4 * 0.1 * 100  # the ripple dominates the variation


def test_performance_metrics_of_a_diverged_log_are_none():
    log = make_log(t, np.zeros((len(t), 2)), meta={"diverged": True})
    met = performance_metrics(log, 3.0)
    assert met["iae"] is None and met["energy_ss"] is None and met["hf_power_share"] is None
