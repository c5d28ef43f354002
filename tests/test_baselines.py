"""The baseline controllers (PSMC, PRSC, FTSMC) and the textbook references (computed torque,
PD + gravity) against independent references.

* Torques at fixed random states equal a plain-numpy transcription of the printed equations
  (with the errata of ``/work/shared/paper/ERRATA.md``), written with explicit diag{·} matrices
  and matrix inverses. For n = 2 the model terms come from the paper's closed form (34), (36),
  (37) with the nominal masses and the Christoffel Coriolis matrix; for n = 3 (a spatial RRR arm
  with joint armature, defined below) from separate Pinocchio calls (CRBA, Coriolis matrix,
  gravity) on a fresh Data, never the path the controller takes.
* Parameter rules (one test per rule), γ1/γ2 of (42)/(43) against hand-computed numbers, sign
  conventions, input immutability, and a short closed loop on the true paper plant.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.controllers.base import ControllerContext, Reference, parse_params
from rptc_pin.controllers.ctc import ComputedTorque
from rptc_pin.controllers.ftsmc import FTSMC
from rptc_pin.controllers.pd_gravity import PDGravity
from rptc_pin.controllers.prsc import PRSC
from rptc_pin.controllers.psmc import PSMC, psmc_gains
from rptc_pin.errors import ConfigError, DivergenceError
from rptc_pin.model.model_pair import make_model_pair
from rptc_pin.model.robot import load_robot

RTOL = 1e-9  # relative tolerance of every torque comparison

ALL = (PSMC, PRSC, FTSMC, ComputedTorque, PDGravity)

# A spatial RRR arm: base yaw (z), shoulder and elbow pitch (y); COM offsets, products of
# inertia, and joint armature from the SRDF beside it (rotor inertia × gear ratio²).
URDF_3DOF = """<?xml version="1.0"?>
<robot name="rrr3">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="100" velocity="5"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0.01 0 0.15" rpy="0 0 0"/><mass value="2.0"/>
      <inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.02" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="100" velocity="5"/>
  </joint>
  <link name="l2">
    <inertial>
      <origin xyz="0.25 0 0.02" rpy="0 0 0"/><mass value="1.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0.001" iyy="0.03" iyz="0" izz="0.03"/>
    </inertial>
  </link>
  <joint name="j3" type="revolute">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="50" velocity="5"/>
  </joint>
  <link name="l3">
    <inertial>
      <origin xyz="0.2 0.01 0" rpy="0 0 0"/><mass value="0.8"/>
      <inertia ixx="0.001" ixy="0.0005" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
</robot>
"""

SRDF_3DOF = """<?xml version="1.0"?>
<robot name="rrr3">
  <rotor_params>
    <joint name="j1" mass="0.1" gear_ratio="2.0"/>
    <joint name="j2" mass="0.05" gear_ratio="3.0"/>
    <joint name="j3" mass="0.02" gear_ratio="2.0"/>
  </rotor_params>
</robot>
"""


# --------------------------------------------------------------------------- model terms


def paper_terms(q, v):
    """M (34), Christoffel C, g (36) of the paper arm with the NOMINAL masses, H of (37)."""
    m1, m2, r1, r2, J1, J2, g0 = 0.4, 1.2, 1.0, 1.0, 5.0, 5.0, 9.8
    H1 = (m1 + m2) * r1**2 + m2 * r2**2 + J1
    H2 = m2 * r1 * r2
    H3 = m2 * r2**2
    H4 = H3 + J2
    H5 = (m1 + m2) * r1 * g0
    H6 = m2 * r2 * g0
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
    M = np.array([[H1 + 2 * H2 * c2, H3 + H2 * c2], [H3 + H2 * c2, H4]])
    C = np.array([[-H2 * s2 * v[1], -H2 * s2 * (v[0] + v[1])], [H2 * s2 * v[0], 0.0]])
    g = np.array([H5 * c1 + H6 * c12, H6 * c12])
    # the Christoffel C·q̇ written out (not the garbled (35))
    Cv = np.array([-H2 * s2 * (2 * v[0] * v[1] + v[1] ** 2), H2 * s2 * v[0] ** 2])
    np.testing.assert_allclose(C @ v, Cv, rtol=1e-14, atol=1e-14)
    return M, C, g


def pin_terms(model):
    """A (q, v) -> (M, C, g) function from separate Pinocchio calls on a fresh Data."""
    data = model.createData()

    def terms(q, v):
        M = pin.crba(model, data, q).copy()
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(model, data, q, v).copy()
        g = pin.computeGeneralizedGravity(model, data, q).copy()
        return M, C, g

    return terms


def sig(x, r):
    """sig^r(x) = |x|^r sign(x), elementwise (eq. (4)); r may be a vector."""
    return np.abs(x) ** r * np.sign(x)


# --------------------------------------------------------------------------- references


def psmc_reference(p, q, v, qd, vd):
    """(39)-(43) transcribed with diag matrices; (43) divided by p2·Tc2 (errata)."""
    n = len(q)
    e, de = q - qd, v - vd
    a1 = (1 - p.q1 / 2) / p.p1
    g1 = 2**a1 * math.gamma(a1) / (p.p1 * p.Tc1)
    bq = p.beta2 * p.q2
    g2 = p.alpha2 ** ((bq - 1) / p.p2) * math.gamma((1 - bq) / p.p2) / (p.p2 * p.Tc2)
    Dexp = np.diag(np.exp(np.abs(e) ** p.p1))
    z = sig(de, 2.0) + 2 * g1**2 * Dexp @ sig(e, p.q1)
    S = de + sig(z, 0.5)
    k = p.b0 + p.b1 * np.linalg.norm(q) + p.b2 * np.linalg.norm(v) ** 2
    u = (
        -(g1**2)
        * (p.q1 * np.eye(n) + p.p1 * np.diag(np.abs(e) ** p.p1))
        @ np.diag(np.abs(e) ** (p.q1 - 1))
        @ Dexp
        @ np.sign(S)
        - k * np.sign(S)
        - g2 * np.diag(np.exp(p.alpha2 * np.abs(S) ** p.p2)) @ sig(S, bq)
    )
    return u, S


def prsc_reference(p, terms, q, v, qd, vd, ad):
    """(44)-(50): (48) as −k S/‖S‖ (errata), Ŷ = M̂ q̈m + Ĉ q̇m + ĝ with q̈m = q̈d − α ė."""
    n = len(q)
    alpha = np.diag(np.broadcast_to(np.asarray(p.alpha, float), (n,)))
    e, de = q - qd, v - vd
    qdm = vd - alpha @ e
    qddm = ad - alpha @ de
    S = v - qdm
    nS = np.linalg.norm(S)
    gam, eta, Tc, k, delta = p.gamma, p.eta, p.Tc, p.k, p.delta
    if nS >= delta:
        u1 = -math.pi / (eta * Tc) * (gam ** (1 - eta / 2) * nS**-eta + gam ** (1 + eta / 2) * nS**eta) * S
        u2 = -k * S / nS
    else:
        u1 = -math.pi * (gam ** (1 - eta / 2) * delta**-eta + gam ** (1 + eta / 2) * delta**eta) / (eta * Tc) * S
        u2 = -k / delta * S
    M, C, g = terms(q, v)
    Y = M @ qddm + C @ qdm + g
    return u1 + u2 + Y, S


def ftsmc_reference(p, terms, q, v, qd, vd, ad):
    """(53)-(57) literally, with diag{|e|^(Γ1−1)} (errata) and the full nominal M0(q)."""
    n = len(q)
    G1v = np.broadcast_to(np.asarray(p.Gamma1, float), (n,))
    G2v = np.broadcast_to(np.asarray(p.Gamma2, float), (n,))
    G1, G2 = np.diag(G1v), np.diag(G2v)
    e, de = q - qd, v - vd
    S = e + sig(e, G1v) + sig(de, G2v)
    M0, C0, g0 = terms(q, v)
    M0inv = np.linalg.inv(M0)
    zeta = np.linalg.norm(M0inv, 2) * (p.c0 + p.c1 * np.linalg.norm(q) + p.c2 * np.linalg.norm(v) ** 2)
    F2 = -M0inv @ (C0 @ v + g0) - ad
    nS = np.linalg.norm(S)
    b = S / nS if nS != 0 else np.zeros(n)
    bracket = (
        p.M2 * S
        + (zeta + p.M1) * b
        + F2
        + np.linalg.inv(G2) @ (np.eye(n) + G1 @ np.diag(np.abs(e) ** (G1v - 1))) @ sig(de, 2 - G2v)
    )
    return -M0 @ bracket, S


def ctc_reference(p, terms, q, v, qd, vd, ad):
    M, C, g = terms(q, v)
    n = len(q)
    Kp = np.diag(np.broadcast_to(np.asarray(p.kp, float), (n,)))
    Kd = np.diag(np.broadcast_to(np.asarray(p.kd, float), (n,)))
    return M @ (ad - Kd @ (v - vd) - Kp @ (q - qd)) + C @ v + g, None


def pd_gravity_reference(p, terms, q, v, qd, vd, ad):
    _, _, g = terms(q, v)
    n = len(q)
    Kp = np.diag(np.broadcast_to(np.asarray(p.kp, float), (n,)))
    Kd = np.diag(np.broadcast_to(np.asarray(p.kd, float), (n,)))
    return -Kp @ (q - qd) - Kd @ (v - vd) + g, None


def reference(cls, p, terms, q, v, qd, vd, ad):
    if cls is PSMC:
        return psmc_reference(p, q, v, qd, vd)
    fn = {
        PRSC: prsc_reference,
        FTSMC: ftsmc_reference,
        ComputedTorque: ctc_reference,
        PDGravity: pd_gravity_reference,
    }[cls]
    return fn(p, terms, q, v, qd, vd, ad)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def paper_nominal(paper_robot):
    return make_model_pair(paper_robot, nominal_scale=0.8).nominal


@pytest.fixture(scope="module")
def arm3_nominal(tmp_path_factory):
    d = tmp_path_factory.mktemp("rrr3")
    (d / "rrr3.urdf").write_text(URDF_3DOF)
    (d / "rrr3.srdf").write_text(SRDF_3DOF)  # found beside the URDF by load_robot
    robot = load_robot(d / "rrr3.urdf")
    np.testing.assert_allclose(robot.armature, [0.4, 0.45, 0.08], rtol=1e-12)
    return make_model_pair(robot, nominal_scale=[0.9, 0.8, 1.1]).nominal


def random_states(n, seed, count=4):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (
            rng.uniform(-np.pi, np.pi, n),  # q
            rng.uniform(-2.0, 2.0, n),  # v
            rng.uniform(-np.pi, np.pi, n),  # q_d
            rng.uniform(-2.0, 2.0, n),  # q̇_d
            rng.uniform(-5.0, 5.0, n),  # q̈_d
        )


def special_states(n, seed):
    """States that reach the branches random states miss."""
    rng = np.random.default_rng(seed)
    q, qd = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    vd, ad = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    out = []
    # PRSC inner branch: ‖S‖ = 0.05 < δ = 0.2 (S = q̇ − q̇_d + α e with α = 5)
    s = rng.normal(size=n)
    out.append((q, vd - 5.0 * (q - qd) + 0.05 * s / np.linalg.norm(s), qd, vd, ad))
    # one joint exactly on its reference (e_0 = ė_0 = 0): 0^r terms, sign(0) = 0
    q2, v2 = q.copy(), rng.uniform(-1, 1, n)
    q2[0], v2[0] = qd[0], vd[0]
    out.append((q2, v2, qd, vd, ad))
    # on the reference: e = ė = 0, S = 0, b(S) = 0
    out.append((qd.copy(), vd.copy(), qd, vd, ad))
    return out


# per-joint / non-default parameters, exercised besides the defaults
VARIANTS = {
    PSMC: dict(q1=1.5, p1=0.8, Tc1=0.5, q2=1.0, p2=2.0, Tc2=3.0, alpha2=1e-4, beta2=0.8),
    PRSC: dict(alpha=5.0, gamma=0.1, eta=0.7, Tc=2.0, k=50.0, delta=0.2),
    FTSMC: dict(Gamma1=(2.0, 1.5, 3.0), Gamma2=(5 / 3, 1.2, 1.9), M1=1.5, M2=3.0, c0=5.0, c1=1.0, c2=0.5),
    ComputedTorque: dict(kp=(100.0, 50.0, 80.0), kd=(20.0, 14.0, 18.0)),
    PDGravity: dict(kp=(200.0, 150.0, 120.0), kd=(20.0, 10.0, 15.0)),
}


def variant(cls, n):
    kw = dict(VARIANTS[cls])
    for key, val in kw.items():
        if isinstance(val, tuple):
            kw[key] = list(val[:n])
    return cls.Params(**kw)


def check_against_reference(cls, params, model, terms, states):
    ctrl = cls(ControllerContext(nominal=model), params)
    for q, v, qd, vd, ad in states:
        tau = ctrl.compute_torque(0.5, q, v, Reference(qd, vd, ad))
        ref, S = reference(cls, params, terms, q, v, qd, vd, ad)
        assert tau.shape == (len(q),) and tau.dtype == float
        np.testing.assert_allclose(tau, ref, rtol=RTOL, atol=RTOL * max(1.0, np.abs(ref).max()))
        if S is not None:
            np.testing.assert_allclose(ctrl.internals()["S"], S, rtol=RTOL, atol=RTOL * max(1.0, np.abs(S).max()))


# --------------------------------------------------------------------------- torque values


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.name)
@pytest.mark.parametrize("which", ["default", "variant"])
def test_torque_matches_closed_form_paper_arm(cls, which, paper_nominal):
    params = cls.Params() if which == "default" else variant(cls, 2)
    states = list(random_states(2, seed=1)) + special_states(2, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no 0^negative, no overflow, no 0/0
        check_against_reference(cls, params, paper_nominal, paper_terms, states)


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.name)
@pytest.mark.parametrize("which", ["default", "variant"])
def test_torque_matches_reference_3dof(cls, which, arm3_nominal):
    params = cls.Params() if which == "default" else variant(cls, 3)
    states = list(random_states(3, seed=3)) + special_states(3, seed=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_against_reference(cls, params, arm3_nominal, pin_terms(arm3_nominal), states)


def test_paper_closed_form_is_the_nominal_pinocchio_model(paper_nominal):
    """The n = 2 reference terms are those of the nominal paper model (M, C, g)."""
    terms = pin_terms(paper_nominal)
    for q, v, *_ in random_states(2, seed=5):
        for a, b in zip(paper_terms(q, v), terms(q, v), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)


# --------------------------------------------------------------------------- PSMC gains


def test_psmc_gamma_defaults_by_hand():
    # (42): q1 = 1.2, p1 = Tc1 = 1 → γ1 = 2^0.4 Γ(0.4), Γ(0.4) = 2.2181595437576882
    # (43): α2 = 0.001, β2 q2 = 0.5, p2 = Tc2 = 1 → γ2 = 0.001^−0.5 Γ(0.5) = √1000 √π
    g1, g2 = psmc_gains(PSMC.Params())
    assert g1 == pytest.approx(2**0.4 * 2.2181595437576882, rel=1e-12)
    assert g1 == pytest.approx(2.926879, rel=1e-6)
    assert g2 == pytest.approx(math.sqrt(1000.0) * math.sqrt(math.pi), rel=1e-12)
    assert g2 == pytest.approx(56.049912, rel=1e-6)


def test_psmc_gamma2_divides_by_p2_tc2():
    # errata of (43): γ2 = α2^((β2q2−1)/p2) Γ((1−β2q2)/p2) / (p2 Tc2); here β2 q2 = 0.5,
    # p2 = 2, Tc2 = 3 → 0.01^−0.25 Γ(0.25) / 6, Γ(0.25) = 3.6256099082219083
    p = PSMC.Params(alpha2=0.01, p2=2.0, Tc2=3.0, p1=2.0, Tc1=0.5, q1=1.0)
    g1, g2 = psmc_gains(p)
    assert g2 == pytest.approx(0.01**-0.25 * 3.6256099082219083 / 6.0, rel=1e-12)
    # (42) with q1 = 1, p1 = 2, Tc1 = 0.5 → 2^0.25 Γ(0.25) / 1
    assert g1 == pytest.approx(2**0.25 * 3.6256099082219083, rel=1e-12)


def test_psmc_reports_exp_overflow(paper_nominal):
    ctrl = PSMC(ControllerContext(nominal=paper_nominal), PSMC.Params())
    z = np.zeros(2)
    with pytest.raises(DivergenceError, match="psmc"):
        ctrl.compute_torque(0.0, np.array([800.0, 0.0]), z, Reference(z, z, z))


# --------------------------------------------------------------------------- validation

BAD = [
    (PSMC, {"q1": 2.5}, "psmc: q1 must be in [1, 2), got 2.5"),
    (PSMC, {"q1": 0.9}, "psmc: q1 must be in [1, 2)"),
    (PSMC, {"p1": 0.0}, "psmc: p1 must be > 0"),
    (PSMC, {"Tc1": -1.0}, "psmc: Tc1 must be > 0"),
    (PSMC, {"q2": 0.0}, "psmc: q2 must be > 0"),
    (PSMC, {"p2": 0.0}, "psmc: p2 must be > 0"),
    (PSMC, {"Tc2": 0.0}, "psmc: Tc2 must be > 0"),
    (PSMC, {"alpha2": 0.0}, "psmc: alpha2 must be > 0"),
    (PSMC, {"beta2": -1.0}, "psmc: beta2 must be > 0"),
    (PSMC, {"beta2": 2.0, "q2": 0.6}, "psmc: beta2*q2 must be < 1"),
    (PSMC, {"b0": 0.0}, "psmc: b0 must be > 0"),
    (PSMC, {"b1": -2.2}, "psmc: b1 must be > 0"),
    (PSMC, {"b2": 0.0}, "psmc: b2 must be > 0"),
    (PSMC, {"q1": "a"}, "psmc: q1 must be a number"),
    (PSMC, {"Tc1": float("nan")}, "psmc: Tc1 must be finite"),
    (PRSC, {"alpha": 0.0}, "prsc: alpha must be > 0"),
    (PRSC, {"alpha": [1.0, 2.0, 3.0]}, "prsc: alpha must be a number or a list of 2 numbers"),
    (PRSC, {"gamma": 0.0}, "prsc: gamma must be > 0"),
    (PRSC, {"eta": -0.5}, "prsc: eta must be > 0"),
    (PRSC, {"Tc": 0.0}, "prsc: Tc must be > 0"),
    (PRSC, {"k": 0.0}, "prsc: k must be > 0"),
    (PRSC, {"delta": 0.0}, "prsc: delta must be > 0"),
    (FTSMC, {"Gamma1": 1.0}, "ftsmc: Gamma1 must be > 1"),
    (FTSMC, {"Gamma1": [2.0, 0.5]}, "ftsmc: Gamma1 must be > 1"),
    (FTSMC, {"Gamma1": -2.0}, "ftsmc: Gamma1 must be > 0"),
    (FTSMC, {"Gamma2": 1.0}, "ftsmc: Gamma2 must be in (1, 2)"),
    (FTSMC, {"Gamma2": [1.5, 2.0]}, "ftsmc: Gamma2 must be in (1, 2)"),
    (FTSMC, {"M1": 0.0}, "ftsmc: M1 must be > 0"),
    (FTSMC, {"M2": -2.0}, "ftsmc: M2 must be > 0"),
    (FTSMC, {"c0": 0.0}, "ftsmc: c0 must be > 0"),
    (FTSMC, {"c1": 0.0}, "ftsmc: c1 must be > 0"),
    (FTSMC, {"c2": 0.0}, "ftsmc: c2 must be > 0"),
    (ComputedTorque, {"kp": 0.0}, "ctc: kp must be > 0"),
    (ComputedTorque, {"kd": [20.0, -1.0]}, "ctc: kd must be > 0"),
    (ComputedTorque, {"kp": [1.0, 2.0, 3.0]}, "ctc: kp must be a number or a list of 2 numbers"),
    (PDGravity, {"kp": -200.0}, "pd_gravity: kp must be > 0"),
    (PDGravity, {"kd": 0.0}, "pd_gravity: kd must be > 0"),
]


@pytest.mark.parametrize(("cls", "kw", "message"), BAD, ids=[f"{c.name}-{m}" for c, _, m in BAD])
def test_bad_parameter_is_rejected_naming_the_key(cls, kw, message, paper_nominal):
    with pytest.raises(ConfigError, match=re.escape(message)):
        cls(ControllerContext(nominal=paper_nominal), cls.Params(**kw))


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.name)
def test_defaults_are_valid_and_unknown_keys_rejected(cls, paper_nominal):
    cls(ControllerContext(nominal=paper_nominal), parse_params(cls.Params, {}, cls.name))
    with pytest.raises(ConfigError, match="unknown parameter"):
        parse_params(cls.Params, {"not_a_gain": 1.0}, cls.name)


def test_table1_defaults():
    assert PSMC.Params() == PSMC.Params(
        q1=1.2, p1=1, Tc1=1, q2=0.5, p2=1, Tc2=1, alpha2=0.001, beta2=1, b0=12, b1=2.2, b2=2.8
    )
    assert PRSC.Params() == PRSC.Params(alpha=5, gamma=0.03, eta=0.5, Tc=1, k=150, delta=0.2)
    assert FTSMC.Params() == FTSMC.Params(Gamma1=2, Gamma2=5 / 3, M1=2, M2=2, c0=12, c1=2.2, c2=2.8)
    assert [c.name for c in ALL] == ["psmc", "prsc", "ftsmc", "ctc", "pd_gravity"]


# --------------------------------------------------------------------------- conventions


def test_signs(paper_nominal):
    """e = q − q_d > 0 at zero velocity error pushes back (negative torque beyond the model)."""
    ctx = ControllerContext(nominal=paper_nominal)
    data = paper_nominal.createData()
    qd = np.array([0.4, -0.3])
    z = np.zeros(2)
    ref = Reference(qd, z, z)
    e = np.array([0.01, 0.02])
    q = qd + e
    g = pin.computeGeneralizedGravity(paper_nominal, data, q)
    M = pin.crba(paper_nominal, data, q)

    tau = PDGravity(ctx, PDGravity.Params()).compute_torque(0.0, q, z, ref)
    assert np.all(tau - g < 0)
    np.testing.assert_allclose(tau - g, -200.0 * e, rtol=1e-12)

    tau = ComputedTorque(ctx, ComputedTorque.Params()).compute_torque(0.0, q, z, ref)
    np.testing.assert_allclose(np.linalg.solve(M, tau - g), -100.0 * e, rtol=1e-9)

    # PSMC: e > 0, ė = 0 → z > 0 → S > 0 → u < 0; and the mirror image
    psmc = PSMC(ctx, PSMC.Params())
    assert np.all(psmc.compute_torque(0.0, q, z, ref) < 0) and np.all(psmc.internals()["S"] > 0)
    assert np.all(psmc.compute_torque(0.0, qd - e, z, ref) > 0)

    # PRSC: S = ė + α e > 0 → u − Ŷ ∝ −S; here ė = 0, q̈m = 0 so Ŷ = ĝ
    tau = PRSC(ctx, PRSC.Params()).compute_torque(0.0, q, z, ref)
    assert np.all(tau - g < 0)

    # FTSMC: S > 0 → commanded acceleration M0⁻¹(u − ĝ) < 0
    ft = FTSMC(ctx, FTSMC.Params())
    tau = ft.compute_torque(0.0, q, z, ref)
    assert np.all(ft.internals()["S"] > 0) and np.all(np.linalg.solve(M, tau - g) < 0)


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.name)
def test_inputs_untouched_and_output_fresh(cls, arm3_nominal):
    ctrl = cls(ControllerContext(nominal=arm3_nominal), cls.Params())
    (q, v, qd, vd, ad), (q2, v2, *_) = list(random_states(3, seed=7, count=2))
    args = [a.copy() for a in (q, v, qd, vd, ad)]
    for a in args:
        a.setflags(write=False)  # any in-place write raises
    tau = ctrl.compute_torque(1.0, args[0], args[1], Reference(*args[2:]))
    for a, b in zip(args, (q, v, qd, vd, ad), strict=True):
        np.testing.assert_array_equal(a, b)
    assert tau.flags.writeable and not any(np.shares_memory(tau, a) for a in args)
    first = tau.copy()
    tau2 = ctrl.compute_torque(1.0, q2, v2, Reference(*args[2:]))  # must not overwrite `tau`
    np.testing.assert_array_equal(tau, first)
    assert not np.shares_memory(tau, tau2)
    internals = ctrl.internals()
    for val in internals.values():
        val[:] = np.nan  # a logger scribbling on what it got must not reach the controller
    for val in ctrl.internals().values():
        assert np.all(np.isfinite(val))


# --------------------------------------------------------------------------- closed loop


def ref_52(t):
    """Eq. (52) and its derivatives."""
    a, b = math.exp(-t), math.exp(-4 * t)
    return Reference(
        np.array([1.25 - 1.4 * a + 0.35 * b, 1.25 + a - 0.25 * b]),
        np.array([1.4 * a - 1.4 * b, -a + b]),
        np.array([-1.4 * a + 5.6 * b, a - 4 * b]),
    )


def ref_58(t):
    """Eq. (58) and its derivatives."""
    s, c = math.sin(2 * t + math.pi / 4), math.cos(2 * t + math.pi / 4)
    return Reference(
        np.array([1.25 + math.pi / 3 * s, 0.5 * c]),
        np.array([2 * math.pi / 3 * c, -s]),
        np.array([-4 * math.pi / 3 * s, -2 * c]),
    )


def closed_loop(ctrl, true_model, ref, x0, T=3.0, dt=1e-3):
    """RK4 on the TRUE plant (pin.aba), torque held over each 1 ms sample.

    Returns (E, U): position errors (N+1, n) at t = 0, dt, ..., T and torques (N, n).
    """
    data = true_model.createData()
    n = true_model.nv
    q, v = np.array(x0[:n], float), np.array(x0[n:], float)
    N = int(round(T / dt))
    E, U = np.empty((N + 1, n)), np.empty((N, n))
    E[0] = q - ref(0.0).q

    def f(q, v, u):
        return pin.aba(true_model, data, q, v, u)

    for k in range(N):
        u = ctrl.compute_torque(k * dt, q, v, ref(k * dt))
        U[k] = u
        k1q, k1v = v, f(q, v, u)
        k2q, k2v = v + dt / 2 * k1v, f(q + dt / 2 * k1q, v + dt / 2 * k1v, u)
        k3q, k3v = v + dt / 2 * k2v, f(q + dt / 2 * k2q, v + dt / 2 * k2v, u)
        k4q, k4v = v + dt * k3v, f(q + dt * k3q, v + dt * k3v, u)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        v = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        E[k + 1] = q - ref((k + 1) * dt).q
    assert np.all(np.isfinite(E)) and np.all(np.isfinite(U))
    return E, U


X0_51 = [-2.0, 2.5, 0.0, 0.0]  # eq. (51)
X0_58 = [0.5, -1.5, 0.0, 0.0]  # text before eq. (58)


@pytest.fixture(scope="module")
def paper_loop(paper_robot, paper_nominal):
    ctx = ControllerContext(nominal=paper_nominal)

    def run(cls, ref, x0):
        return closed_loop(cls(ctx, cls.Params()), paper_robot.model, ref, x0)

    return run


def test_closed_loop_psmc(paper_loop):
    # Observed (Table 1, 3 s): |e| < 1e-2 from 0.82 s, < 1e-3 from 0.90 s, max |e| on
    # [2.5, 3] s = 9e-6 (hard-sign chattering floor). Peak |u| = 582 N·m at t = 0:
    # joint 1 has e = −2.2, so 307 (γ1² term) + 19 (k) + 256 (γ2 term).
    E, U = paper_loop(PSMC, ref_52, X0_51)
    assert np.abs(E[2500:]).max() < 1e-3
    assert np.abs(U).max() == pytest.approx(np.abs(U[0]).max()) and np.abs(U[0]).max() < 600.0


def test_closed_loop_prsc(paper_loop):
    # Observed: |e| < 1e-2 from 1.34 s, < 1e-3 from 1.79 s, max |e| on [2.5, 3] s = 6.2e-4
    # (the model error left over inside the boundary layer ‖S‖ < δ); peak |u| = 178 N·m.
    E, U = paper_loop(PRSC, ref_52, X0_51)
    assert np.abs(E[2500:]).max() < 5e-3
    assert np.abs(U).max() < 250.0


def test_closed_loop_ctc(paper_robot, paper_nominal, paper_loop):
    # Observed: max |e| on [2.5, 3] s = 3.7e-3, peak |u| = 1309 N·m at t = 0 (Kp e with
    # e(0) = (−2.2, 0.5) times M̂). The floor is the static offset of the 20 % mass error:
    # M_true q̈ + g = M̂(−Kp e) + ĝ at rest gives e = −M̂⁻¹(g − ĝ)/Kp at q_d(∞) = (1.25, 1.25).
    E, U = paper_loop(ComputedTorque, ref_52, X0_51)
    assert np.abs(E[2500:]).max() < 1e-2
    q_inf = np.array([1.25, 1.25])
    dn, dt_ = paper_nominal.createData(), paper_robot.model.createData()
    dg = pin.computeGeneralizedGravity(paper_robot.model, dt_, q_inf) - pin.computeGeneralizedGravity(
        paper_nominal, dn, q_inf
    )
    e_pred = -np.linalg.solve(pin.crba(paper_nominal, dn, q_inf), dg) / 100.0  # (6.4e-4, 3.6e-3)
    # q_d still moves at 0.07 rad/s at 3 s, hence 5e-4 (observed gap 3.2e-4 on joint 1)
    np.testing.assert_allclose(E[-1], e_pred, atol=5e-4)


def test_closed_loop_pd_gravity(paper_loop):
    # No feedforward: it lags. Observed |e(3 s)| = 0.032 (→ the static offset
    # −(g − ĝ)/Kp = (0.0056, 0.0118) rad by 8 s); peak |u| = 444 N·m at t = 0.
    E, U = paper_loop(PDGravity, ref_52, X0_51)
    assert np.abs(E[-1]).max() < 0.05
    assert np.abs(E[-1]).max() < 0.1 * np.abs(E[0]).max()


def test_closed_loop_ftsmc(paper_loop):
    # Eq. (58) from (0.5, −1.5, 0, 0): e(0) = (−1.49, −1.85). Observed: |e| < 1e-2 from 2.34 s,
    # < 1e-3 from 2.58 s, max |e| on [2.75, 3] s = 3.8e-5. Peak |u| = 148 N·m; the hard b(S)
    # chatters (|u| up to 106 N·m on [2, 3] s, jumps of up to 150 N·m from one sample to the
    # next in steady state), as the unsmoothed law of (54)/(57) does.
    E, U = paper_loop(FTSMC, ref_58, X0_58)
    assert np.abs(E[2750:]).max() < 1e-3
    assert np.abs(E[1000]).max() > 0.1  # not yet converged at 1 s (observed 0.48)
    assert np.abs(U).max() < 200.0
