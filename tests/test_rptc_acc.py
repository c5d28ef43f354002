"""Acceleration-level RPTC (rptc_pin/controllers/rptc_acc.py) and its bounds (rptc_pin/mismatch.py).

References are independent of the implementation: the torque is written out term by term from
docs/any-arm.md with M⁻¹ from ``np.linalg.inv(pin.crba(...))``, dM/dt from finite differences
of M along q̇, C q̇ + g from a separate RNEA; σ and ā0 against dense direct computations of
I − M(s)⁻¹M̂ over postures and factor vectors s of the uncertainty box.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg as sla

from rptc_pin.controllers import CONTROLLERS
from rptc_pin.controllers.base import ControllerContext, Reference, SampledReference, StateViews
from rptc_pin.controllers.rptc_acc import RPTCAcc, RPTCAccParams
from rptc_pin.design.bounds import mass_matrices, sample_postures
from rptc_pin.design.mismatch import (
    cached_mismatch_bounds,
    generalized_eig_range,
    mismatch_bounds,
    mismatch_on_plant,
)
from rptc_pin.errors import ConfigError
from rptc_pin.model.model_pair import make_model_pair, scale_model

CONTROLLERS.setdefault(RPTCAcc.name, RPTCAcc)  # until the registry line lands


def _M(model, q):
    M = pin.crba(model, model.createData(), np.asarray(q, dtype=float))
    return np.triu(M) + np.triu(M, 1).T


def _Mdot_fd(model, q, v, h=1e-6):
    """dM/dt along q̇ by central differences."""
    return (_M(model, q + h * v) - _M(model, q - h * v)) / (2 * h)


def hand_rptc_acc(
    model,
    q,
    v,
    qd,
    vd,
    ad,
    *,
    lam,
    alpha,
    r,
    Tc,
    kappa,
    bandwidth,
    sigma,
    c,
    m_ref,
    a0,
    a1,
    robust="unit",
    sign="smooth",
):
    """docs/any-arm.md, eqs. (A1)–(A6), written out with independent model terms."""
    n = len(q)
    lam = np.broadcast_to(np.asarray(lam, float), (n,))
    M = _M(model, q)
    Minv = np.linalg.inv(M)
    nle = pin.rnea(model, model.createData(), q, v, np.zeros(n))  # C q̇ + g
    e, ed = q - qd, v - vd
    chi = ed + lam * np.abs(e) ** alpha * np.sign(e)
    D = np.diag(np.abs(e) ** (alpha - 1))
    a_b = ad - lam * alpha * (D @ ed)
    if robust == "unit":
        W = c * M / m_ref
        nrm = math.sqrt(chi @ W @ chi)
        S = nrm + 0.5 * e @ e
        reach = math.exp(S ** (r - 1)) / ((r - 1) * Tc)

        def phi(k):
            if sign == "hard":
                return chi / nrm
            return math.tanh(k / 2 * nrm) / nrm * chi

        nu_a = a_b - 0.5 * Minv @ _Mdot_fd(model, q, v) @ chi - (ed @ e + reach) * phi(kappa)
        norm_nu_a = math.sqrt(nu_a @ W @ nu_a)
        w = (a0 + a1 * v @ v + sigma * norm_nu_a) / (1 - sigma)
        nu = nu_a - w * phi(2 * bandwidth / w)
    else:
        S = np.sum(np.abs(chi)) + 0.5 * e @ e
        reach = math.exp(S ** (r - 1)) / ((r - 1) * Tc)

        def sgn(k):
            return np.sign(chi) if sign == "hard" else np.tanh(k / 2 * chi)

        nu_a = a_b - (ed @ e + reach) * sgn(kappa)
        w = (a0 + a1 * v @ v + sigma * np.linalg.norm(nu_a)) / (1 - sigma)
        nu = nu_a - w * sgn(2 * bandwidth / w)
    return c * M @ nu + nle


GAINS = dict(
    lam=[20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0],
    alpha=1.1,
    r=1.2,
    Tc=1.8,
    kappa=100.0,
    bandwidth=800.0,
)


@pytest.mark.parametrize("sign", ["smooth", "hard"])
@pytest.mark.parametrize("robust", ["unit", "sgn"])
def test_torque_at_fixed_states_equals_hand_computation(panda_robot, rng, robust, sign):
    model = scale_model(panda_robot.model, 0.9)
    fixed = dict(sigma=0.2, inertia_scale=0.96, inertia_ref=3.0, a0=4.0, a1=0.5)
    params = RPTCAccParams(robust=robust, sign=sign, **GAINS, **fixed)
    ctrl = RPTCAcc(ControllerContext(nominal=model), params)
    for _ in range(5):
        q = rng.uniform(panda_robot.lower, panda_robot.upper)
        qd = q - rng.normal(scale=0.05, size=7)
        v, vd, ad = rng.normal(size=7), rng.normal(size=7), rng.normal(size=7)
        u = ctrl.compute_torque(0.0, q.copy(), v.copy(), Reference(qd, vd, ad))
        ref = hand_rptc_acc(
            model,
            q,
            v,
            qd,
            vd,
            ad,
            **{k: GAINS[k] for k in ("lam", "alpha", "r", "Tc", "kappa", "bandwidth")},
            sigma=0.2,
            c=0.96,
            m_ref=3.0,
            a0=4.0,
            a1=0.5,
            robust=robust,
            sign=sign,
        )
        np.testing.assert_allclose(u, ref, rtol=1e-7, atol=1e-7 * (1 + np.abs(ref).max()))


@pytest.mark.parametrize("sign", ["smooth", "hard"])
@pytest.mark.parametrize("robust", ["unit", "sgn"])
def test_compiled_law_equals_compute_torque_to_the_bit(ur5_robot, rng, robust, sign):
    """The simulator's fast path (the law bound to the reference and the state buffers, one
    state and three) and the plain interface run the same compiled law: the same torques and
    internals, bit for bit."""
    fixed = dict(sigma=0.2, inertia_scale=0.96, inertia_ref=3.0, a0=4.0, a1=0.5)
    ctrl = RPTCAcc(
        ControllerContext(nominal=ur5_robot.model),
        RPTCAccParams(robust=robust, sign=sign, lam=40.0, **fixed),
    )
    T = 6
    q_d, v_d, a_d = rng.uniform(-1, 1, (T, 6)), rng.normal(size=(T, 6)), rng.normal(size=(T, 6))
    ref = SampledReference(np.arange(T) * 1e-3, q_d, v_d, a_d)
    for B in (1, 3):
        W = np.zeros((B, 2, 6))  # rows q, q̇ per state
        law = ctrl.compiled_law(ref, StateViews(W[:, 0], W[:, 1], np.arange(B, dtype=np.int64)))
        for k in range(T):
            W[:, 0], W[:, 1] = q_d[k] + rng.normal(scale=0.05, size=(B, 6)), rng.normal(size=(B, 6))
            assert law.step(k, B) == 0
            for b in range(B):
                u = ctrl.compute_torque(0.0, W[b, 0].copy(), W[b, 1].copy(), Reference(q_d[k], v_d[k], a_d[k]))
                np.testing.assert_array_equal(u, law.torque[b])
                for name in ("chi", "w", "kappa_w"):
                    np.testing.assert_array_equal(ctrl.internals()[name], law.internals[name][b, k])
    bad = np.zeros((1, 12))[:, ::2]
    with pytest.raises(ValueError, match="C-contiguous float64"):
        ctrl.compiled_law(ref, StateViews(bad, np.zeros((1, 6)), np.zeros(1, dtype=np.int64)))


@pytest.mark.parametrize("robust", ["unit", "sgn"])
def test_exp_overflow_is_a_divergence_error_on_both_paths(paper_robot, robust):
    from rptc_pin.errors import DivergenceError

    fixed = dict(sigma=0.2, inertia_scale=1.0, inertia_ref=1.0, a0=1.0, a1=0.1)
    ctrl = RPTCAcc(
        ControllerContext(nominal=paper_robot.model),
        RPTCAccParams(robust=robust, r=3.0, **fixed),  # S^(r−1) = S² of a 40 rad error: 1e6
    )
    q, z = np.array([40.0, -40.0]), np.zeros(2)
    with pytest.raises(DivergenceError, match=r"exp\(·\) of eq. \(23\) overflows"):
        ctrl.compute_torque(0.0, q, z, Reference(z, z, z))
    state = StateViews(q[None].copy(), z[None].copy(), np.zeros(1, dtype=np.int64))
    law = ctrl.compiled_law(SampledReference(np.zeros(1), z[None], z[None], z[None]), state)
    assert law.step(0, 1) == 1
    with pytest.raises(DivergenceError, match=r"exp\(·\) of eq. \(23\) overflows"):
        raise law.failure(0)


def test_closed_loop_fast_path_matches_the_plain_interface(ur5_robot):
    """simulate() takes the compiled law for rptc_acc; a subclass that overrides compute_torque
    (same law) is run through the plain interface: one loop, the same logs to the bit."""
    from rptc_pin import simulate
    from rptc_pin.scenario.trajectories import make_trajectory

    class Plain(RPTCAcc):
        def compute_torque(self, t, q, v, ref):
            return super().compute_torque(t, q, v, ref)

    fixed = dict(sigma=0.2, inertia_scale=1.0, inertia_ref=3.0, a0=2.0, a1=0.2, lam=60.0)
    ctx = ControllerContext(nominal=ur5_robot.model)
    traj = make_trajectory({"kind": "sinusoid"}, ur5_robot.lower, ur5_robot.upper)
    q0 = traj.evaluate(np.zeros(1))[0][0] + 0.05
    logs = [
        simulate(ur5_robot.model, cls(ctx, RPTCAccParams(**fixed)), traj, q0=q0, duration=0.5)
        for cls in (RPTCAcc, Plain)
    ]
    assert not logs[0].diverged and not logs[1].diverged
    for name in ("q", "v", "u"):
        np.testing.assert_array_equal(getattr(logs[0], name), getattr(logs[1], name), err_msg=name)
    np.testing.assert_array_equal(logs[0].extras["chi"], logs[1].extras["chi"])


def test_mdot_is_c_plus_ct(ur5_robot, rng):
    """The weight term uses dM/dt = C + Cᵀ (Pinocchio's Christoffel C), checked by differences."""
    m = ur5_robot.model
    d = m.createData()
    q, v = rng.uniform(-2, 2, 6), rng.normal(size=6)
    C = pin.computeCoriolisMatrix(m, d, q, v)
    np.testing.assert_allclose(C + C.T, _Mdot_fd(m, q, v), atol=1e-6)


def test_sigma_closed_form_without_armature(ur5_robot, rng):
    """No armature: λ(M_nom, M(s)) ∈ [1/(1+p), 1/(1−p)], attained at the corners; σ(1 − p²) = p."""
    p = 0.2
    m = ur5_robot.model
    mb = mismatch_bounds(m, ur5_robot.lower, ur5_robot.upper, uncertainty=p, samples=20)
    assert mb.inertia_scale == pytest.approx(1 - p**2, abs=1e-12)
    assert mb.sigma == pytest.approx(p, abs=1e-12)
    c1 = mismatch_bounds(m, ur5_robot.lower, ur5_robot.upper, uncertainty=p, inertia_scale=1.0, samples=20)
    assert c1.sigma == pytest.approx(p / (1 - p), abs=1e-12)
    # dense direct computation: random postures, random factor vectors (corners and interior)
    qs = sample_postures(ur5_robot.lower, ur5_robot.upper, 200, 3)
    Mn = mass_matrices(m, qs)
    worst = 0.0
    for k, q in enumerate(qs):
        for s in (1 + p * rng.choice([-1.0, 1.0], 6), 1 + p * rng.uniform(-1, 1, 6)):
            Ms = _M(scale_model(m, s), q)
            E = np.eye(6) - np.linalg.solve(Ms, mb.inertia_scale * Mn[k])
            mu = np.linalg.eigvals(np.eye(6) - E)
            assert np.all(np.abs(mu.imag) < 1e-8)  # similar to a symmetric matrix
            worst = max(worst, float(np.max(np.abs(1 - mu.real))))
            # the M̂-weighted norm of E equals its spectral radius
            R = sla.sqrtm(mb.inertia_scale * Mn[k]).real
            assert np.linalg.norm(R @ E @ np.linalg.inv(R), 2) == pytest.approx(np.max(np.abs(1 - mu.real)), rel=1e-6)
    assert worst <= mb.sigma + 1e-9
    # the all-light corner attains σ exactly
    Ml = _M(scale_model(m, 1 - p), qs[0])
    mu = sla.eigh(mb.inertia_scale * Mn[0], Ml, eigvals_only=True)
    assert np.max(np.abs(1 - mu)) == pytest.approx(mb.sigma, abs=1e-9)


def test_sigma_with_armature_against_dense_scan(paper_robot):
    """The paper arm (armature 5 kg·m²): M depends on q2 only; compare with a dense q2 scan."""
    p = 0.2
    m = paper_robot.model
    lo, hi = paper_robot.lower, paper_robot.upper
    mu_lo, mu_hi, _, _ = generalized_eig_range(m, lo, hi, p, samples=500, seed=0)
    light, heavy = scale_model(m, 1 - p), scale_model(m, 1 + p)
    grid = np.linspace(lo[1], hi[1], 4001)
    dense_hi = max(sla.eigh(_M(m, [0, x]), _M(light, [0, x]), eigvals_only=True)[-1] for x in grid)
    dense_lo = min(sla.eigh(_M(m, [0, x]), _M(heavy, [0, x]), eigvals_only=True)[0] for x in grid)
    assert mu_hi == pytest.approx(dense_hi, rel=1e-7)
    assert mu_lo == pytest.approx(dense_lo, rel=1e-7)
    assert 1 / (1 + p) < mu_lo < 1 < mu_hi < 1 / (1 - p)  # armature tightens the closed form


def test_mismatch_bounds_cover_sampled_plants(ur5_robot, rng):
    """σ and ā0, ā1 (W-weighted) hold on random plants of the box at random states."""
    p, dbar = 0.2, 0.3
    m = ur5_robot.model
    mb = mismatch_bounds(m, ur5_robot.lower, ur5_robot.upper, uncertainty=p, disturbance=dbar, samples=300)
    c, mref = mb.inertia_scale, mb.inertia_ref
    d = m.createData()
    for _ in range(60):
        s = 1 + p * (rng.choice([-1.0, 1.0], 6) if rng.random() < 0.5 else rng.uniform(-1, 1, 6))
        plant = scale_model(m, s)
        q = rng.uniform(ur5_robot.lower, ur5_robot.upper)
        v = rng.normal(size=6)
        dist = dbar * rng.choice([-1.0, 1.0], 6)
        delta = pin.rnea(m, d, q, v, np.zeros(6)) - pin.rnea(plant, plant.createData(), q, v, np.zeros(6)) + dist
        x = np.linalg.solve(_M(plant, q), delta)
        assert math.sqrt(x @ (c * _M(m, q) / mref) @ x) <= mb.a0 + mb.a1 * (v @ v)


def test_true_plant_within_sigma(panda_robot):
    pair = make_model_pair(panda_robot, uncertainty=0.2, seed=0)
    mb = cached_mismatch_bounds(pair.nominal, uncertainty=0.2, samples=50)
    diag = mismatch_on_plant(
        pair.nominal,
        pair.true,
        panda_robot.lower,
        panda_robot.upper,
        inertia_scale=mb.inertia_scale,
        samples=500,
    )
    assert diag["sigma_weighted"] <= mb.sigma
    assert diag["E_norm2"] > 1.0  # the unweighted 2-norm is useless on the Panda (the 1.3)


@pytest.mark.parametrize(
    "bad, msg",
    [
        ({"alpha": 1.0}, "alpha must be > 1"),
        ({"robust": "norm"}, "robust must be"),
        ({"sigma": 1.0, "inertia_scale": 1.0, "a0": 1.0, "a1": 0.0}, "sigma must be in [0, 1)"),
        ({"uncertainty": 1.0}, "uncertainty must be in [0, 1)"),
        ({"bandwidth": -1.0}, "bandwidth must be ≥ 0"),
        ({"d_bar": -0.1}, "d_bar"),
    ],
)
def test_params_are_validated(bad, msg):
    with pytest.raises(ConfigError, match=msg.replace("[", r"\[").replace(")", r"\)").replace("(", r"\(")):
        RPTCAccParams(**bad).validate(2)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_closed_loop_converges_on_perturbed_arm(robot):
    """2.5 s on the ±20 % plant with saturation at the URDF limits: below 1e-3 rad within Tc."""
    from rptc_pin.analysis.metrics import compute_metrics
    from rptc_pin.scenario.config import config_from_dict
    from rptc_pin.scenario.runner import build_scenario, run_one

    cfg = config_from_dict(
        {
            "robot": robot,
            "duration": 2.5,
            "t_ss": 1.8,
            "model": {"uncertainty": 0.2, "seed": 0},
            "trajectory": {"kind": "sinusoid"},
            "saturation": "auto",
            "runs": [
                {
                    "label": "acc",
                    "controller": "rptc_acc",
                    "q0_offset": 0.1,
                    "params": {"lam": 100.0, "bandwidth": 800.0, "samples": 300},
                }
            ],
        }
    )
    sc = build_scenario(cfg, cfg.robots[0])
    log = run_one(cfg, cfg.runs[0], sc)
    met = compute_metrics(log, cfg.t_ss)
    assert not met["diverged"]
    assert max(met["rms_error_ss"]) < 1e-3
    assert met["settling_time"]["0.01"] is not None and met["settling_time"]["0.01"] < 1.8
    assert met["saturation_fraction"] < 0.05


def test_explicit_params_from_the_bounds_equal_the_automatic_ones(ur5_robot, rng):
    """What a runner passes (MismatchBounds.controller_params) gives the automatic controller."""
    m = ur5_robot.model
    mb = cached_mismatch_bounds(m, uncertainty=0.2, disturbance=0.1, samples=50)
    auto = RPTCAcc(ControllerContext(nominal=m), RPTCAccParams(d_bar=0.1, samples=50))
    given = RPTCAcc(ControllerContext(nominal=m), RPTCAccParams(**mb.controller_params()))
    assert given.mismatch is None and auto.mismatch is mb
    q, v = rng.uniform(-1, 1, 6), rng.normal(size=6)
    ref = Reference(q + 0.01, rng.normal(size=6), rng.normal(size=6))
    u_given, u_auto = given.compute_torque(0, q, v, ref), auto.compute_torque(0, q, v, ref)
    np.testing.assert_allclose(u_given, u_auto)
