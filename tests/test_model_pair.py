"""The model pair (rptc_pin.model.model_pair): closed-form dynamics of the paper's arm, scaled models.

Part 1 checks Pinocchio's M(q), g(q) and C(q, q̇)q̇ of ``paper_2dof`` (the URDF + SRDF as loaded)
against the closed form of eqs. (34), (36), (37) and the Christoffel-symbol Coriolis matrix
(ERRATA: the printed (35) is garbled), for the true masses and for the ×0.8 nominal model.
Part 2 checks that perturbed models stay physical, are seeded, and never touch the robot.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.errors import ConfigError
from rptc_pin.model.model_pair import (
    link_names,
    make_model_pair,
    random_link_factors,
    scale_model,
)

# Paper parameters, Section IV: r1 = r2 = 1 m, J1 = J2 = 5 kg·m², g = 9.8 m/s².
R1 = R2 = 1.0
J1 = J2 = 5.0
G = 9.8
M_TRUE = (0.5, 1.5)  # [kg]
M_NOMINAL = (0.4, 1.2)  # [kg] = 0.8 × true
N_SAMPLES = 50
TOL = 1e-9  # point masses carry a 1e-12 kg·m² inertia in the URDF, negligible here


def _H(m1: float, m2: float) -> tuple[float, ...]:
    """H1..H6 of eq. (37)."""
    H1 = (m1 + m2) * R1**2 + m2 * R2**2 + J1
    H2 = m2 * R1 * R2
    H3 = m2 * R2**2
    H4 = H3 + J2
    H5 = (m1 + m2) * R1 * G
    H6 = m2 * R2 * G
    return H1, H2, H3, H4, H5, H6


def closed_form_M(m1, m2, q):
    """Eq. (34), (2, 2)."""
    H1, H2, H3, H4, _, _ = _H(m1, m2)
    c2 = np.cos(q[1])
    return np.array([[H1 + 2 * H2 * c2, H3 + H2 * c2], [H3 + H2 * c2, H4]])


def closed_form_dM(m1, m2, q):
    """∂M/∂q_k of eq. (34), (k, i, j): only q2 appears."""
    _, H2, _, _, _, _ = _H(m1, m2)
    s2 = np.sin(q[1])
    return np.array([np.zeros((2, 2)), [[-2 * H2 * s2, -H2 * s2], [-H2 * s2, 0.0]]])


def closed_form_g(m1, m2, q):
    """Eq. (36) as a column vector (ERRATA: the printed transpose is stray), (2,)."""
    _, _, _, _, H5, H6 = _H(m1, m2)
    return np.array([H5 * np.cos(q[0]) + H6 * np.cos(q[0] + q[1]), H6 * np.cos(q[0] + q[1])])


def christoffel_C(dM, v):
    """C_ij = Σ_k Γ_ijk v_k, Γ_ijk = ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i)."""
    n = len(v)
    C = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            for k in range(n):
                C[i, j] += 0.5 * (dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) * v[k]
    return C


def closed_form_C(m1, m2, q, v):
    """The Christoffel C of eq. (34) worked out by hand: h = H2 sin q2."""
    h = _H(m1, m2)[1] * np.sin(q[1])
    return np.array([[-h * v[1], -h * (v[0] + v[1])], [h * v[0], 0.0]])


def closed_form_Cv(m1, m2, q, v):
    """C(q, q̇)q̇ = [−H2 sin q2 (2 q̇1 q̇2 + q̇2²), H2 sin q2 q̇1²]."""
    h = _H(m1, m2)[1] * np.sin(q[1])
    return np.array([-h * (2 * v[0] * v[1] + v[1] ** 2), h * v[0] ** 2])


def printed_C35(m1, m2, q, v):
    """C of eq. (35) exactly as printed (garbled, see ERRATA)."""
    h = _H(m1, m2)[1] * np.sin(q[1])
    return np.array([[-h * v[0], -2 * h * v[0]], [0.0, h * v[1]]])


def _crba(model, data, q):
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def _samples(rng, n=N_SAMPLES):
    qs = rng.uniform(-np.pi, np.pi, size=(n, 2))
    vs = rng.uniform(-3.0, 3.0, size=(n, 2))  # [rad/s]
    return qs, vs


def _paper_models(robot):
    """(label, model, (m1, m2)) of every way rptc-pin builds the true and nominal paper models."""
    return [
        ("urdf (true)", robot.model, M_TRUE),
        ("pair.true", make_model_pair(robot, nominal_scale=0.8).true, M_TRUE),
        ("pair.nominal x0.8", make_model_pair(robot, nominal_scale=0.8).nominal, M_NOMINAL),
        ("scale_model x0.8", scale_model(robot.model, 0.8), M_NOMINAL),
        ("scale_model [0.8, 0.8]", scale_model(robot.model, [0.8, 0.8]), M_NOMINAL),
    ]


# --- part 1: the paper's dynamics --------------------------------------------------------------


def test_hand_derived_christoffel_matches_the_symbols_and_the_brief():
    """closed_form_C (by hand) = Christoffel symbols of (34) computed mechanically; C q̇ formula."""
    rng = np.random.default_rng(1)
    for m1, m2 in (M_TRUE, M_NOMINAL):
        for q, v in zip(*_samples(rng), strict=True):
            C = christoffel_C(closed_form_dM(m1, m2, q), v)
            np.testing.assert_allclose(C, closed_form_C(m1, m2, q, v), rtol=0, atol=1e-13)
            np.testing.assert_allclose(C @ v, closed_form_Cv(m1, m2, q, v), rtol=0, atol=1e-12)
            # Ṁ − 2C is skew (exactly, for the closed form).
            Mdot = np.einsum("kij,k->ij", closed_form_dM(m1, m2, q), v)
            N = Mdot - 2 * C
            np.testing.assert_allclose(N + N.T, 0.0, atol=1e-12)


@pytest.mark.parametrize("which", range(5))
def test_pinocchio_matches_closed_form(paper_robot, which):
    label, model, (m1, m2) = _paper_models(paper_robot)[which]
    data = model.createData()
    rng = np.random.default_rng(20200 + which)
    qs, vs = _samples(rng)
    for q, v in zip(qs, vs, strict=True):
        M = _crba(model, data, q)
        np.testing.assert_allclose(M, closed_form_M(m1, m2, q), rtol=0, atol=TOL, err_msg=label)
        g = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(g, closed_form_g(m1, m2, q), rtol=0, atol=TOL, err_msg=label)
        Cv_rnea = pin.nonLinearEffects(model, data, q, v) - g
        np.testing.assert_allclose(Cv_rnea, closed_form_Cv(m1, m2, q, v), rtol=0, atol=TOL, err_msg=label)
        C = pin.computeCoriolisMatrix(model, data, q, v)
        np.testing.assert_allclose(C, closed_form_C(m1, m2, q, v), rtol=0, atol=TOL, err_msg=label)
        np.testing.assert_allclose(C @ v, Cv_rnea, rtol=0, atol=TOL, err_msg=label)


def test_printed_eq35_is_not_what_pinocchio_computes(paper_robot):
    """ERRATA: the printed C of (35) swaps q̇1 and q̇2 in the squared terms."""
    model = paper_robot.model
    data = model.createData()
    q, v = np.array([0.3, 1.0]), np.array([2.0, -1.0])
    Cv_pin = pin.nonLinearEffects(model, data, q, v) - pin.computeGeneralizedGravity(model, data, q)
    Cv_printed = printed_C35(*M_TRUE, q, v) @ v
    assert np.max(np.abs(Cv_pin - Cv_printed)) > 1.0  # [N·m], a gross difference
    h = 1.5 * np.sin(q[1])
    np.testing.assert_allclose(Cv_printed, [-h * (v[0] ** 2 + 2 * v[0] * v[1]), h * v[1] ** 2])


@pytest.mark.parametrize("robot_fixture", ["paper_robot", "panda_robot"])
def test_mdot_minus_2c_is_skew(request, robot_fixture):
    """Ṁ − 2C skew-symmetric with Pinocchio's C and a central finite-difference Ṁ along q̇."""
    robot = request.getfixturevalue(robot_fixture)
    model = robot.model
    data = model.createData()
    rng = np.random.default_rng(7)
    h = 1e-6
    for _ in range(20):
        q = rng.uniform(robot.lower, robot.upper)
        v = rng.uniform(-2.0, 2.0, size=robot.n)
        Mdot = (_crba(model, data, q + h * v) - _crba(model, data, q - h * v)) / (2 * h)
        C = pin.computeCoriolisMatrix(model, data, q, v).copy()
        N = Mdot - 2 * C
        scale = max(1.0, np.abs(Mdot).max())
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-6 * scale)
        # and Pinocchio's C really is Ṁ = C + Cᵀ (the Christoffel property)
        np.testing.assert_allclose(C + C.T, Mdot, atol=1e-6 * scale)
        if robot_fixture == "paper_robot":
            np.testing.assert_allclose(Mdot, np.einsum("kij,k->ij", closed_form_dM(*M_TRUE, q), v), atol=1e-6)


# --- part 2: scaling and perturbation ----------------------------------------------------------


def _snapshot(model):
    return [
        (
            float(model.inertias[j].mass),
            model.inertias[j].lever.copy(),
            np.array(model.inertias[j].inertia),
        )
        for j in range(1, model.njoints)
    ] + [model.armature.copy(), model.gravity.linear.copy()]


def _assert_same_snapshot(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        if isinstance(x, tuple):
            assert x[0] == y[0]
            np.testing.assert_array_equal(x[1], y[1])
            np.testing.assert_array_equal(x[2], y[2])
        else:
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("robot_fixture", ["ur5_robot", "panda_robot"])
def test_perturbed_models_stay_physical(request, robot_fixture):
    robot = request.getfixturevalue(robot_fixture)
    before = _snapshot(robot.model)
    p = 0.3
    pair = make_model_pair(robot, uncertainty=p, seed=11)
    f = pair.true_factors
    nb = robot.model.njoints - 1
    assert f.shape == (nb,)
    assert np.all((f >= 1 - p) & (f <= 1 + p))
    assert np.ptp(f) > 0.05  # really random per link, not one factor
    np.testing.assert_array_equal(pair.nominal_factors, np.ones(nb))
    for j in range(1, robot.model.njoints):
        I0, It, In = robot.model.inertias[j], pair.true.inertias[j], pair.nominal.inertias[j]
        k = j - 1
        assert It.mass > 0
        eig = np.linalg.eigvalsh(np.array(It.inertia))  # rotational inertia about the COM
        assert eig[0] > 0
        assert eig[0] + eig[1] >= eig[2] * (1 - 1e-12)  # triangle inequality
        np.testing.assert_array_equal(It.lever, I0.lever)  # COM unchanged
        assert It.mass / I0.mass == pytest.approx(f[k], rel=1e-14)
        np.testing.assert_allclose(np.array(It.inertia), f[k] * np.array(I0.inertia), rtol=1e-14, atol=0)
        # the nominal model is the URDF model itself (nominal_scale = 1)
        assert In.mass == I0.mass
        np.testing.assert_array_equal(np.array(In.inertia), np.array(I0.inertia))
    np.testing.assert_array_equal(pair.true.armature, robot.model.armature)
    np.testing.assert_array_equal(pair.true.gravity.linear, robot.model.gravity.linear)
    _assert_same_snapshot(before, _snapshot(robot.model))  # the robot's model is untouched


@pytest.mark.parametrize("robot_fixture", ["ur5_robot", "panda_robot"])
def test_perturbation_seeds(request, robot_fixture):
    robot = request.getfixturevalue(robot_fixture)
    a = make_model_pair(robot, uncertainty=0.3, seed=3)
    b = make_model_pair(robot, uncertainty=0.3, seed=3)
    c = make_model_pair(robot, uncertainty=0.3, seed=4)
    np.testing.assert_array_equal(a.true_factors, b.true_factors)
    for j in range(1, robot.model.njoints):
        assert a.true.inertias[j].mass == b.true.inertias[j].mass
    assert np.all(a.true_factors != c.true_factors)
    assert a.true is not b.true and a.true is not robot.model
    assert not a.true_factors.flags.writeable and not a.nominal_factors.flags.writeable
    # independent of the library's draw: the documented U[1−p, 1+p] from default_rng(seed)
    expected = 1.0 + 0.3 * np.random.default_rng(3).uniform(-1.0, 1.0, size=robot.model.njoints - 1)
    np.testing.assert_allclose(a.true_factors, expected, rtol=1e-15)


def test_scaled_model_dynamics_are_f_times_denser(ur5_robot, paper_robot, rng):
    """M, g of a body f times as dense: M − A and g scale by f; per-body scaling is additive."""
    for robot in (ur5_robot, paper_robot):
        model = robot.model
        A = np.diag(model.armature)
        s = scale_model(model, 1.7)
        d0, d1 = model.createData(), s.createData()
        nb = model.njoints - 1
        fa = rng.uniform(0.5, 1.5, nb)
        fb = rng.uniform(0.5, 1.5, nb)
        ma, mb, mab = scale_model(model, fa), scale_model(model, fb), scale_model(model, fa + fb)
        da, db, dab = ma.createData(), mb.createData(), mab.createData()
        for _ in range(10):
            q = rng.uniform(robot.lower, robot.upper)
            M0 = _crba(model, d0, q)
            np.testing.assert_allclose(_crba(s, d1, q) - A, 1.7 * (M0 - A), rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(
                pin.computeGeneralizedGravity(s, d1, q),
                1.7 * pin.computeGeneralizedGravity(model, d0, q),
                rtol=1e-12,
                atol=1e-10,
            )
            # M(fa) + M(fb) − A = M(fa + fb): M is affine in the factors (why corners bound)
            np.testing.assert_allclose(
                _crba(ma, da, q) + _crba(mb, db, q) - A, _crba(mab, dab, q), rtol=1e-12, atol=1e-12
            )


def test_explicit_factors_by_list_and_by_name(paper_robot):
    model = paper_robot.model
    assert link_names(model) == ["joint1", "joint2"]
    s = scale_model(model, [0.9, 1.1])
    np.testing.assert_allclose([s.inertias[1].mass, s.inertias[2].mass], [0.45, 1.65], rtol=1e-15)
    s = scale_model(model, np.array([0.9, 1.1]))
    np.testing.assert_allclose([s.inertias[1].mass, s.inertias[2].mass], [0.45, 1.65], rtol=1e-15)
    s = scale_model(model, {"joint2": 1.2})  # unnamed links keep factor 1
    np.testing.assert_allclose([s.inertias[1].mass, s.inertias[2].mass], [0.5, 1.8], rtol=1e-15)
    pair = make_model_pair(paper_robot, nominal_scale={"joint1": 0.8, "joint2": 0.8}, true_scale=[1.0, 1.2])
    np.testing.assert_allclose(pair.describe()["nominal_masses"], [0.4, 1.2], rtol=1e-15)
    np.testing.assert_allclose(pair.describe()["true_masses"], [0.5, 1.8], rtol=1e-15)
    assert pair.describe()["links"] == ["joint1", "joint2"]
    # uncertainty multiplies the explicit true scale
    pu = make_model_pair(paper_robot, true_scale=[1.0, 1.2], uncertainty=0.1, seed=5)
    np.testing.assert_allclose(pu.true_factors, np.array([1.0, 1.2]) * random_link_factors(2, 0.1, 5))


def test_scale_model_by_name_on_panda(panda_robot):
    s = scale_model(panda_robot.model, {"panda_joint7": 2.0})
    for j in range(1, 8):
        factor = 2.0 if j == 7 else 1.0
        assert s.inertias[j].mass == pytest.approx(factor * panda_robot.model.inertias[j].mass, rel=1e-15)


BAD_FACTORS = [
    0.0,
    -0.5,
    [1.0, 0.0],
    [1.0, -1.0],
    [1.0, 1.0, 1.0],  # wrong length
    [1.0],  # wrong length
    {"joint3": 1.0},  # unknown name
    {"joint1": 0.0},
    float("nan"),
    float("inf"),
]


@pytest.mark.parametrize("bad", BAD_FACTORS, ids=repr)
def test_bad_factors_raise_config_error(paper_robot, bad):
    with pytest.raises(ConfigError) as e:
        scale_model(paper_robot.model, bad)
    assert "\n" not in str(e.value)
    with pytest.raises(ConfigError):
        make_model_pair(paper_robot, nominal_scale=bad)
    with pytest.raises(ConfigError):
        make_model_pair(paper_robot, true_scale=bad)


def test_unknown_name_is_named(paper_robot):
    with pytest.raises(ConfigError, match="elbow"):
        scale_model(paper_robot.model, {"elbow": 1.0})


@pytest.mark.parametrize("p", [1.0, 1.5, -0.1])
def test_bad_uncertainty_raises_config_error(paper_robot, p):
    with pytest.raises(ConfigError, match="uncertainty"):
        make_model_pair(paper_robot, uncertainty=p)


def test_armature_is_not_scaled_unless_asked(paper_robot):
    pair = make_model_pair(paper_robot, nominal_scale=0.8, true_scale=1.3, uncertainty=0.2, seed=1)
    np.testing.assert_array_equal(pair.nominal.armature, [5.0, 5.0])
    np.testing.assert_array_equal(pair.true.armature, [5.0, 5.0])
    np.testing.assert_array_equal(scale_model(paper_robot.model, 0.5).armature, [5.0, 5.0])
    s = scale_model(paper_robot.model, 1.0, armature_factor=[2.0, 0.5])
    np.testing.assert_array_equal(s.armature, [10.0, 2.5])
    np.testing.assert_array_equal(paper_robot.model.armature, [5.0, 5.0])
    for bad in (0.0, -1.0, [1.0, 0.0], [1.0, 1.0, 1.0]):
        with pytest.raises(ConfigError, match="armature"):
            scale_model(paper_robot.model, 1.0, armature_factor=bad)


def test_a_point_mass_link_with_rounding_below_zero_scales(tmp_path):
    """A URDF point mass whose principal moments are −5e-20 (rounding; icub's r_hip_roll) is
    accepted by the loader's tolerance; scaling it must not trip Pinocchio's stricter check, and
    the scaled bodies make M(q) − A exactly f·(M(q) − A) (A the unscaled armature)."""
    import xml.etree.ElementTree as ET

    from rptc_pin.model.robot import load_robot, resolve_robot_path

    root = ET.parse(resolve_robot_path("ur5")[0]).getroot()
    link = next(lk for lk in root.findall("link") if lk.get("name") == "forearm_link")
    el = link.find("inertial/inertia")
    for k, v in {"ixx": "-5.42101e-20", "iyy": "-5.42101e-20", "izz": "0", "ixy": "0", "ixz": "0", "iyz": "0"}.items():
        el.set(k, v)
    path = tmp_path / "point_mass.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    robot = load_robot(path)
    pair = make_model_pair(robot, nominal_scale=0.8)
    A = np.diag(robot.model.armature)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, robot.model.nq)
        Mn = pin.crba(pair.nominal, pair.nominal.createData(), q)
        Mt = pin.crba(pair.true, pair.true.createData(), q)
        np.testing.assert_allclose(np.triu(Mn) - A, 0.8 * (np.triu(Mt) - A), rtol=1e-12, atol=1e-14)
