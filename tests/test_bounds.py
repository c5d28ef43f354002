"""Bounds γ1, γ2 of M⁻¹(q) (rptc_pin.design.bounds), eqs. (14)–(17).

For ``paper_2dof`` M depends on q2 only, so a dense 1-D scan of the closed form (34) is an
independent reference for the extremes. For Panda the reference is a fresh random sample:
the refined extremes must bound every sampled eigenvalue, and must be attained where reported.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.design.bounds import InertiaBounds, check_assumption, compute_bounds, mass_matrices, sample_postures
from rptc_pin.errors import BoundsError, ConfigError
from rptc_pin.model.model_pair import make_model_pair, scale_model

J = 5.0  # J1 = J2 [kg·m²], armature, never scaled
M_TRUE = np.array([0.5, 1.5])  # [kg]
SCAN = np.linspace(-np.pi, np.pi, 200001)  # q2 grid [rad]
REL = 1e-3  # 0.1 %


def scan_bounds(m1: float, m2: float) -> tuple[float, float]:
    """(min λmin(M⁻¹), max λmax(M⁻¹)) of the closed-form M of eq. (34) over the q2 grid."""
    H1 = (m1 + m2) + m2 + J  # r1 = r2 = 1
    H2 = H3 = m2
    H4 = H3 + J
    c = np.cos(SCAN)
    a, b, d = H1 + 2 * H2 * c, H3 + H2 * c, H4  # M = [[a, b], [b, d]]
    mid, rad = 0.5 * (a + d), np.sqrt(0.25 * (a - d) ** 2 + b**2)  # eigenvalues mid ± rad
    return 1.0 / (mid + rad).max(), 1.0 / (mid - rad).min()


def _sym(M):
    return np.triu(M) + np.triu(M, 1).T


def _inv_eigs(model, qs):
    """Eigenvalues of inv(M(q)) from per-sample CRBA (not the library's batch), (N, n)."""
    data = model.createData()
    return np.array([np.linalg.eigvalsh(np.linalg.inv(_sym(pin.crba(model, data, q)))) for q in qs])


@pytest.fixture(scope="module")
def paper_pair(paper_robot):
    return make_model_pair(paper_robot, nominal_scale=0.8)


# --- paper_2dof against the dense scan ---------------------------------------------------------


@pytest.mark.parametrize("scale", [1.0, 0.8])
def test_paper_bounds_match_dense_scan(paper_robot, scale):
    g1_ref, g2_ref = scan_bounds(*(scale * M_TRUE))
    if scale == 1.0:
        sources = [(paper_robot, paper_robot.model)]
    else:
        pair = make_model_pair(paper_robot, nominal_scale=0.8)
        scaled = scale_model(paper_robot.model, 0.8)
        sources = [(pair, pair.nominal), (scaled, scaled)]
    for src, model in sources:
        src = src.nominal if hasattr(src, "nominal") else src
        b = compute_bounds(src, lower=paper_robot.lower, upper=paper_robot.upper, samples=5000, seed=2)
        assert b.gamma1 == pytest.approx(g1_ref, rel=REL)
        assert b.gamma2 == pytest.approx(g2_ref, rel=REL)
        assert b.M0 == pytest.approx(2.0 / (b.gamma1 + b.gamma2), rel=1e-14)
        assert b.sigma == pytest.approx((b.gamma2 - b.gamma1) / (b.gamma1 + b.gamma2), rel=1e-14)
        assert b.M0 == pytest.approx(2.0 / (g1_ref + g2_ref), rel=REL)
        assert b.sigma == pytest.approx((g2_ref - g1_ref) / (g1_ref + g2_ref), rel=REL)
        # the reported postures attain the reported values
        d = model.createData()
        lam1 = np.linalg.eigvalsh(_sym(pin.crba(model, d, b.q_gamma1)))
        lam2 = np.linalg.eigvalsh(_sym(pin.crba(model, d, b.q_gamma2)))
        assert 1.0 / lam1[-1] == pytest.approx(b.gamma1, rel=1e-12)
        assert 1.0 / lam2[0] == pytest.approx(b.gamma2, rel=1e-12)


def _nominal_bounds(pair, **kwargs):
    return compute_bounds(pair.nominal, lower=pair.robot.lower, upper=pair.robot.upper, **kwargs)


def test_paper_nominal_bounds_are_the_printed_ones(paper_pair):
    """Section IV: γ̄1 = 0.09, γ̄2 = 0.2 (rounded), M̄0 = 6.89 I, σ̄ = 0.38 — of the nominal model."""
    b = _nominal_bounds(paper_pair, samples=5000)
    assert round(b.gamma1, 2) == 0.09
    assert round(b.gamma2, 1) == 0.2
    assert round(b.gamma2, 2) == 0.20
    assert round(b.sigma, 2) == 0.38
    # ERRATA: from the rounded values, M0 = 2/0.29 = 6.8966 (printed 6.89), σ = 0.3793 (0.38).
    printed = InertiaBounds(0.09, 0.2, np.zeros(2), np.zeros(2), samples=0)
    assert printed.M0 == pytest.approx(6.8966, abs=5e-5)
    assert printed.sigma == pytest.approx(0.3793, abs=5e-5)
    # ERRATA: the true plant's λmin(M⁻¹) dips below the nominal γ1: the assumption is violated.
    g1_true, g2_true = scan_bounds(*M_TRUE)
    assert g1_true < b.gamma1
    E_ref = max(1.0 - b.M0 * g1_true, b.M0 * g2_true - 1.0)  # ‖I − M0 M⁻¹‖ = max |1 − M0 λ|
    check = check_assumption(b, paper_pair.true)
    assert check.E_max_true == pytest.approx(E_ref, rel=REL)
    assert check.E_max_true > b.sigma
    assert check.holds is False


def test_E_max_true_is_the_direct_norm_on_the_same_samples(paper_pair, paper_robot):
    N, seed = 3000, 17
    b = _nominal_bounds(paper_pair, samples=N, seed=seed)
    check = check_assumption(b, paper_pair.true)
    qs = sample_postures(paper_robot.lower, paper_robot.upper, N, seed)
    data = paper_pair.true.createData()
    I2 = np.eye(2)
    E = np.array([np.linalg.norm(I2 - b.M0 * np.linalg.inv(_sym(pin.crba(paper_pair.true, data, q))), 2) for q in qs])
    assert check.E_max_true == pytest.approx(E.max(), abs=1e-9)
    np.testing.assert_array_equal(check.q_E_max, qs[int(np.argmax(E))])
    # A pair whose true plant is the nominal model satisfies the assumption.
    pair = make_model_pair(paper_robot)
    same = check_assumption(_nominal_bounds(pair, samples=N, seed=seed), pair.true)
    assert same.E_max_true <= same.sigma + 1e-12
    assert same.holds is True
    # the bounds themselves know nothing of a true plant, and refuse to be given one
    assert not hasattr(b, "E_max_true")
    with pytest.raises(TypeError, match="pair.nominal"):
        compute_bounds(paper_pair, samples=100)


@pytest.mark.parametrize("p", [0.1, 0.25])
def test_uncertainty_bounds_are_the_corners_and_cover_random_models(paper_robot, p):
    b = compute_bounds(paper_robot, uncertainty=p, samples=5000, seed=3)
    assert b.uncertainty == p
    # corners against the dense scan: λmax(M) at all factors 1 + p, λmin(M) at all 1 − p
    g1_heavy, _ = scan_bounds(*((1 + p) * M_TRUE))
    _, g2_light = scan_bounds(*((1 - p) * M_TRUE))
    assert b.gamma1 == pytest.approx(g1_heavy, rel=REL)
    assert b.gamma2 == pytest.approx(g2_light, rel=REL)
    # and against the library on the corner models themselves (same samples)
    lo, hi = paper_robot.lower, paper_robot.upper
    heavy = compute_bounds(scale_model(paper_robot.model, 1 + p), lower=lo, upper=hi, samples=5000, seed=3)
    light = compute_bounds(scale_model(paper_robot.model, 1 - p), lower=lo, upper=hi, samples=5000, seed=3)
    assert b.gamma1 == pytest.approx(heavy.gamma1, rel=1e-9)
    assert b.gamma2 == pytest.approx(light.gamma2, rel=1e-9)
    # wider than the model alone
    b0 = compute_bounds(paper_robot, samples=5000, seed=3)
    assert b.gamma1 < b0.gamma1 and b.gamma2 > b0.gamma2
    # no narrower than any model with per-link factors inside ±p (dense scan on scale_model)
    rng = np.random.default_rng(99)
    q2 = np.linspace(-np.pi, np.pi, 2001)
    qs = np.column_stack([np.full_like(q2, 0.7), q2])  # M does not depend on q1
    for _ in range(5):
        f = rng.uniform(1 - p, 1 + p, size=2)
        lam = _inv_eigs(scale_model(paper_robot.model, f), qs)
        assert b.gamma1 <= lam[:, 0].min() * (1 + 1e-12)
        assert b.gamma2 >= lam[:, -1].max() * (1 - 1e-12)
        g1_f, g2_f = scan_bounds(*(f * M_TRUE))  # the same model in closed form
        assert b.gamma1 <= g1_f and b.gamma2 >= g2_f


def test_margin_widens_the_used_bounds(paper_robot):
    b = compute_bounds(paper_robot, samples=2000, margin=0.1)
    assert b.gamma1_used == pytest.approx(0.9 * b.gamma1, rel=1e-15)
    assert b.gamma2_used == pytest.approx(1.1 * b.gamma2, rel=1e-15)
    assert b.M0 == pytest.approx(2.0 / (0.9 * b.gamma1 + 1.1 * b.gamma2), rel=1e-14)
    d = b.to_dict()
    assert d["gamma1_with_margin"] == b.gamma1_used and d["gamma2_with_margin"] == b.gamma2_used


# --- Panda against random samples --------------------------------------------------------------


def test_mass_matrices_equal_per_sample_crba(panda_robot, rng):
    qs = rng.uniform(panda_robot.lower, panda_robot.upper, size=(50, 7))
    Ms = mass_matrices(panda_robot.model, qs)
    assert Ms.shape == (50, 7, 7)
    data = panda_robot.model.createData()
    for q, M in zip(qs, Ms, strict=True):
        np.testing.assert_allclose(M, _sym(pin.crba(panda_robot.model, data, q)), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(M, M.T)


@pytest.fixture(scope="module")
def panda_bounds(panda_robot):
    return compute_bounds(panda_robot, samples=5000, seed=0)


def test_panda_refined_extremes_bound_random_samples(panda_robot, panda_bounds):
    b = panda_bounds
    qs = np.random.default_rng(2024).uniform(panda_robot.lower, panda_robot.upper, size=(2000, 7))
    lam = _inv_eigs(panda_robot.model, qs)  # (2000, 7) eigenvalues of inv(M)
    assert b.gamma1 <= lam[:, 0].min()
    assert b.gamma2 >= lam[:, -1].max()
    # attained at the reported postures, which lie inside the joint limits
    for q, val, k in ((b.q_gamma1, b.gamma1, 0), (b.q_gamma2, b.gamma2, -1)):
        assert np.all(q >= panda_robot.lower) and np.all(q <= panda_robot.upper)
        assert _inv_eigs(panda_robot.model, q[None])[0, k] == pytest.approx(val, rel=1e-9)
    assert b.gamma1 == pytest.approx(0.2147, abs=5e-4)


def test_panda_uncertainty_scales_exactly_without_armature(panda_robot, panda_bounds):
    """Zero armature: all bodies × (1 ± p) scales M by (1 ± p), so γ scale by 1/(1 ± p)."""
    assert np.all(panda_robot.armature == 0)
    p = 0.3
    b = compute_bounds(panda_robot, samples=5000, seed=0, uncertainty=p)
    assert b.gamma1 == pytest.approx(panda_bounds.gamma1 / (1 + p), rel=1e-4)
    assert b.gamma2 == pytest.approx(panda_bounds.gamma2 / (1 - p), rel=1e-4)
    rng = np.random.default_rng(5)
    qs = rng.uniform(panda_robot.lower, panda_robot.upper, size=(300, 7))
    for _ in range(3):
        lam = _inv_eigs(scale_model(panda_robot.model, rng.uniform(1 - p, 1 + p, size=7)), qs)
        assert b.gamma1 <= lam[:, 0].min() and b.gamma2 >= lam[:, -1].max()


# --- errors ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"samples": 0}, "samples"),
        ({"samples": -3}, "samples"),
        ({"uncertainty": 1.0}, "uncertainty"),
        ({"uncertainty": -0.1}, "uncertainty"),
        ({"margin": 1.0}, "margin"),
    ],
)
def test_bad_arguments_raise_config_error(paper_robot, kwargs, key):
    with pytest.raises(ConfigError, match=key):
        compute_bounds(paper_robot, **kwargs)


def test_bare_model_needs_limits(paper_robot):
    with pytest.raises(ConfigError, match="lower and upper"):
        compute_bounds(paper_robot.model)
    b = compute_bounds(paper_robot.model, lower=paper_robot.lower, upper=paper_robot.upper, samples=500)
    assert b.gamma1 > 0


def test_singular_mass_matrix_raises_bounds_error():
    """A joint whose only body is a point mass on its own axis moves nothing: M = 0."""
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j")
    model.appendBodyToJoint(jid, pin.Inertia(1.0, np.array([0.0, 0.0, 0.3]), np.zeros((3, 3))), pin.SE3.Identity())
    with pytest.raises(BoundsError, match="positive definite"):
        compute_bounds(model, lower=np.array([-1.0]), upper=np.array([1.0]), samples=10)
