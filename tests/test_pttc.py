"""Predefined-time tracking control (rptc_pin/controllers/pttc.py, docs/predefined-time.md).

The reference torque is transcribed from the note's (P1)–(P6) independently of the
implementation: the time-base generator h0, h1 comes from solving the quintic Hermite
conditions with numpy, M̂ from ``np.linalg`` on CRBA, n̂ from ``pin.nonLinearEffects`` (the
controller uses one RNEA call), the integral by an explicit rectangle sum.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.analysis.pttc_feasible import feasible_box, torque_bound
from rptc_pin.controllers import make_controller
from rptc_pin.controllers.base import ControllerContext, Reference
from rptc_pin.controllers.pttc import H0_DDOT_MAX, H1_DDOT_MAX, H1_MAX
from rptc_pin.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
FIXED = dict(sigma=0.2, inertia_scale=0.96, inertia_ref=3.0, a0=1.5, a1=0.3)  # no sampling


def _hermite(cond0, cond1):
    """Coefficients (ascending) of the quintic p with (p, p', p'')(0) = cond0, (1) = cond1."""
    rows = []
    for x in (0.0, 1.0):
        rows.append([x**k for k in range(6)])
        rows.append([k * x ** (k - 1) if k >= 1 else 0.0 for k in range(6)])
        rows.append([k * (k - 1) * x ** (k - 2) if k >= 2 else 0.0 for k in range(6)])
    A = np.array(rows)[[0, 1, 2, 3, 4, 5]]
    return np.linalg.solve(A, np.array([*cond0, *cond1], dtype=float))


H0 = np.polynomial.Polynomial(_hermite((1, 0, 0), (0, 0, 0)))
H1 = np.polynomial.Polynomial(_hermite((0, 1, 0), (0, 0, 0)))


def _hand_torque(model, ts, t, t0, e0, ed0, integ, q, v, ref, p):
    """(P1)–(P6) written out; returns u (n,) [N·m] and ε (n,) [rad]."""
    tau = (t - t0) / ts
    if tau < 1.0:
        es = H0(tau) * e0 + ts * H1(tau) * ed0
        eds = H0.deriv()(tau) / ts * e0 + H1.deriv()(tau) * ed0
        edds = H0.deriv(2)(tau) / ts**2 * e0 + H1.deriv(2)(tau) / ts * ed0
    else:
        es = eds = edds = np.zeros_like(e0)
    e, ed = q - ref.q, v - ref.v
    eps, epsd = e - es, ed - eds
    lam = p["lam"]
    s = epsd + 2 * lam * eps + lam**2 * integ
    nu_a = ref.a + edds - 2 * lam * epsd - lam**2 * eps
    M = pin.crba(model, model.createData(), q)
    M = np.triu(M) + np.triu(M, 1).T
    Mh = p["inertia_scale"] * M
    W = Mh / p["inertia_ref"]
    ns, na = math.sqrt(s @ W @ s), math.sqrt(nu_a @ W @ nu_a)
    w = (p["a0"] + p["a1"] * (v @ v) + p["sigma"] * na) / (1 - p["sigma"]) + p["eta"]
    sat = s / ns if ns > w / p["bandwidth"] else (p["bandwidth"] / w) * s
    nu = nu_a - w * sat
    nle = pin.nonLinearEffects(model, model.createData(), q, v)
    return Mh @ nu + nle, eps


@pytest.mark.parametrize("robot", ["paper_robot", "panda_robot"])
def test_torque_matches_the_derivation(robot, request, rng):
    """Five samples (latch at t0, the integral, the layer and outside it, τ ≥ 1) at rtol 1e-9."""
    model = request.getfixturevalue(robot).model
    n = model.nv
    p = dict(Tc=0.5, margin=0.1, lam=30.0, bandwidth=400.0, eta=0.7, **FIXED)
    ctrl = make_controller("pttc", ControllerContext(nominal=model), p)
    assert ctrl.predefined_time == 0.5
    ts = 0.4
    t0 = 0.25
    integ = np.zeros(n)
    eps_prev, t_prev = None, t0
    times = [t0, t0 + 0.001, t0 + 0.137, t0 + 0.3, t0 + 0.55]  # the last one after t_s
    for k, t in enumerate(times):
        q = rng.uniform(-1, 1, n)
        v = rng.uniform(-2, 2, n)
        ref = Reference(rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-3, 3, n))
        if k == 0:
            e0, ed0 = q - ref.q, v - ref.v
        else:
            integ = integ + (t - t_prev) * eps_prev
        u_ref, eps_prev = _hand_torque(model, ts, t, t0, e0, ed0, integ, q, v, ref, p)
        t_prev = t
        u = ctrl.compute_torque(t, q.copy(), v.copy(), ref)
        np.testing.assert_allclose(u, u_ref, rtol=1e-9, atol=1e-9 * np.abs(u_ref).max())
    # outside the layer on some sample and inside on another: both branches of (P6) were used
    ctrl.reset()
    q, v = rng.uniform(-1, 1, n), rng.uniform(-2, 2, n)
    ref = Reference(q - 0.3, v, np.zeros(n))  # e0 = 0.3, ė0 = 0: at t0 ε = ε̇ = 0, s = 0
    ctrl.compute_torque(0.0, q, v, ref)
    np.testing.assert_allclose(ctrl.internals()["s"], 0.0, atol=1e-15)


def test_generator_constants():
    """The bounds of |h0''|, |h1''|, |h1| used by the torque bound, against a dense grid."""
    x = np.linspace(0, 1, 400001)
    assert abs(np.abs(H0.deriv(2)(x)).max() - H0_DDOT_MAX) < 1e-9
    assert abs(np.abs(H1.deriv(2)(x)).max() - H1_DDOT_MAX) < 1e-9
    assert abs(np.abs(H1(x)).max() - H1_MAX) < 1e-9


def test_exact_model_follows_the_nominal_error(paper_robot):
    """No mismatch, no disturbance: e(t) = e*(t) up to the sampling, so e is 0 from t_s on."""
    from rptc_pin import simulate
    from rptc_pin.scenario.trajectories import make_trajectory

    model = paper_robot.model
    exact = dict(Tc=1.0, sigma=0.0, inertia_scale=1.0, inertia_ref=1.0, a0=0.0, a1=0.0)
    ctrl = make_controller("pttc", ControllerContext(nominal=model), exact)
    traj = make_trajectory({"kind": "paper_exp"}, paper_robot.lower, paper_robot.upper)
    q0 = traj.evaluate(np.zeros(1))[0][0] + np.array([1.0, -0.7])
    log = simulate(model, ctrl, traj, q0=q0, v0=np.array([0.3, 0.0]), duration=1.2, dt=0.001)
    late = log.t >= 0.8  # t_s = 0.8 Tc
    assert np.abs(log.e[late]).max() < 1e-5
    assert np.abs(log.e[log.t < 0.5]).max() > 0.5  # it did start far away


def test_torque_bound_covers_a_corner_run(ur5_robot):
    """The bound of the torque from a corner of the box is above the peak torque measured there."""
    from rptc_pin.scenario.config import load_config
    from rptc_pin.scenario.runner import build_scenario, run_one

    cfg = load_config(ROOT / "configs" / "predefined_time_ur5.toml").with_duration(1.2)
    sc = build_scenario(cfg, cfg.robots[0])
    run = cfg.runs[0]
    log = run_one(cfg, run, sc)
    q, v, a = sc.trajectory.evaluate(np.arange(0.0, 1.2, 0.001))
    box = float(run.q0_offset) if np.ndim(run.q0_offset) == 0 else float(np.max(run.q0_offset))
    tb = torque_bound(
        sc.pair.nominal, Tc=1.0, q_box=box, v_box=0.0, ref_lower=q.min(0), ref_upper=q.max(0),
        ref_v=np.abs(v).max(0), ref_a=np.abs(a).max(0), d_bar=2.5, samples=200,
    )  # fmt: skip
    peak = np.abs(log.u).max(axis=0)
    assert tb.feasible
    assert np.all(peak <= tb.demand), (peak, tb.demand)
    assert feasible_box(sc.pair.nominal, Tc=0.5, v_box=0.0, samples=50) < feasible_box(
        sc.pair.nominal, Tc=2.0, v_box=0.0, samples=50
    )


@pytest.mark.parametrize(
    "params, condition",
    [
        (dict(Tc=0.0), "Tc must be > 0"),
        (dict(Tc=-1.0), "Tc must be > 0"),
        (dict(Tc=1.0, margin=1.0), "margin must be in (0, Tc = 1)"),
        (dict(Tc=1.0, margin=0.0), "margin must be in (0, Tc = 1)"),
        (dict(lam=0.0), "lam must be > 0"),
        (dict(bandwidth=-5.0), "bandwidth must be > 0"),
        (dict(eta=0.0), "eta must be > 0"),
        (dict(sigma=1.0), "sigma must be in [0, 1)"),
        (dict(uncertainty=1.0), "uncertainty must be in [0, 1)"),
        (dict(d_bar=-0.1), "d_bar must be ≥ 0"),
        (dict(Tc=1.0, margin=0.2, gain=3.0), "unknown parameter(s) gain"),
    ],
)
def test_bad_parameters_name_the_condition(paper_robot, params, condition):
    with pytest.raises(ConfigError) as exc:
        make_controller("pttc", ControllerContext(nominal=paper_robot.model), {**FIXED, **params})
    msg = str(exc.value)
    assert condition in msg and "\n" not in msg


@pytest.mark.slow
def test_paper_arm_sweep_settles_by_tc(tmp_path):
    """N = 50 initial states of the config's box: every one below 1e-3 rad by Tc, none diverged."""
    from rptc_pin import sweep
    from rptc_pin.scenario.config import load_config

    cfg = load_config(ROOT / "configs" / "predefined_time_paper_2dof.toml")
    res = sweep(
        cfg, samples=50, out_dir=tmp_path / "s", duration=2.0, q_box=3.0, velocity_box=0.1,
        workers=1, progress=False, plots=False,
    )  # fmt: skip
    assert res["Tc"] == 1.0
    assert res["fraction_settled_by_Tc"]["0.001"] == 1.0
    assert res["diverged"]["count"] == 0
    assert res["settling_time_stats"]["0.001"]["max"] <= 1.0


def test_sweep_q_box_draws_initial_errors_around_the_reference(tmp_path):
    """``q_box``: q0 inside q_d(0) ± b ∩ joint limits; a rerun with another box is refused."""
    from rptc_pin import sweep
    from rptc_pin.errors import ResultError
    from rptc_pin.scenario.config import load_config

    cfg = load_config(ROOT / "configs" / "predefined_time_paper_2dof.toml")
    kw = dict(samples=6, duration=0.01, velocity_box=0.1, workers=1, progress=False, plots=False)
    res = sweep(cfg, out_dir=tmp_path / "s", q_box=2.5, **kw)
    q_d0 = np.array([0.2, 2.0])  # eq. (52) at t = 0
    e0 = np.array([r["e0"] for r in res["samples"]])
    q0 = np.array([r["q0"] for r in res["samples"]])
    assert np.all(np.abs(e0) <= 2.5 + 1e-12) and np.all(np.abs(q0) <= math.pi + 1e-12)
    assert np.abs(e0).max() > 0.5  # the samples spread over the box
    np.testing.assert_allclose(res["sweep"]["upper"], np.minimum(q_d0 + 2.5, math.pi), atol=1e-12)  # clipped
    with pytest.raises(ResultError, match="q_box"):
        sweep(cfg, out_dir=tmp_path / "s", q_box=1.0, **kw)


@pytest.mark.slow
def test_paper_arm_realistic_plant_settles_by_tc_to_two_encoder_counts():
    """Under the realistic profile of configs/robustness.toml (friction, actuator lag, 1-sample
    delay, 2^16-count encoder, filtered-difference velocity), five seeded initial states of the
    box (two at its corners) stay within 2 encoder counts (2·2π/2^16 = 1.9e-4 rad) from Tc on:
    the floor the note derives for this arm (docs/predefined-time.md, "Under the realistic plant")."""
    from rptc_pin.scenario.config import load_config
    from rptc_pin.scenario.runner import build_scenario, run_one

    cfg = load_config(ROOT / "configs" / "predefined_time_paper_2dof_realistic.toml")
    sc = build_scenario(cfg, cfg.robots[0])
    run = cfg.runs[0]
    assert run.controller == "pttc" and run.params["Tc"] == 1.0
    step = 2 * math.pi / 65536  # [rad] the encoder's resolution
    q_d0 = np.array([0.2, 2.0])  # eq. (52) at t = 0
    lo, hi = np.array([-2.8, -1.0]), np.full(2, math.pi)  # the sweep's joint box (sweep.json "lower"/"upper")
    rng = np.random.default_rng(7)
    q0s = [np.clip(q_d0 + 3.0 * rng.uniform(-1, 1, 2), lo, hi) for _ in range(3)]
    q0s += [np.clip(q_d0 + 3.0, lo, hi), np.clip(q_d0 - 3.0, lo, hi)]  # the box's corners
    for q0 in q0s:
        v0 = rng.uniform(-0.1, 0.1, 2)  # [rad/s]
        log = run_one(cfg, run, sc, label="pttc", q0=q0, v0=v0, duration=2.0)
        assert not log.diverged
        q_meas = np.asarray(log.extras["q_meas"])  # what the law read: on the encoder's grid
        np.testing.assert_allclose(q_meas / step, np.round(q_meas / step), atol=1e-6)
        after = log.t >= 1.0 - 1e-9
        assert np.abs(log.e[after]).max() < 2 * step, q0
        assert np.abs(log.e[log.t <= 0.5]).max() > 0.1  # a real transient, not a start at rest
