"""RPTC, eqs. (20)-(25) with (33): torque at fixed states against a hand computation.

The reference is written here from the printed equations, term by term, with the model terms
from independent sources: the paper's closed form (34), (36) and the Christoffel Coriolis for
n = 2, and np.linalg / a separate Pinocchio RNEA for n = 3.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.controllers.base import ControllerContext, Reference
from rptc_pin.controllers.rptc import RPTC, RPTCParams
from rptc_pin.errors import ConfigError, DivergenceError
from rptc_pin.model.model_pair import make_model_pair
from rptc_pin.model.robot import load_robot

PAPER = dict(lam=[5.0, 5.0], alpha=1.1, r=1.2, Tc=1.8, a0=12.0, a1=2.8, kappa=100.0, gamma1=0.09, gamma2=0.2)


def closed_form_nle(q, v, m1=0.4, m2=1.2, r1=1.0, r2=1.0, g=9.8):
    """C(q, q̇)q̇ + g(q) of the nominal paper model: Christoffel Coriolis and eq. (36)."""
    H2 = m2 * r1 * r2
    H5 = (m1 + m2) * r1 * g
    H6 = m2 * r2 * g
    s2 = math.sin(q[1])
    Cv = np.array([-H2 * s2 * (2 * v[0] * v[1] + v[1] ** 2), H2 * s2 * v[0] ** 2])
    gv = np.array([H5 * math.cos(q[0]) + H6 * math.cos(q[0] + q[1]), H6 * math.cos(q[0] + q[1])])
    return Cv + gv


def hand_rptc(q, v, qd, vd, ad, nle, *, lam, alpha, r, Tc, a0, a1, kappa, gamma1, gamma2, hard=False):
    """Eqs. (20)-(25), (33), written out literally."""
    n = len(q)
    lam = np.broadcast_to(np.asarray(lam, float), (n,))
    M0 = 2.0 / (gamma1 + gamma2)  # (14)
    sigma = (gamma2 - gamma1) / (gamma1 + gamma2)  # (17)
    e, ed = q - qd, v - vd  # (5)
    eta = -nle - M0 * ad  # (20)
    sig_alpha = np.array([abs(x) ** alpha * np.sign(x) for x in e])  # (4)
    chi = ed + lam * sig_alpha  # (21)
    if hard:
        sgn = np.sign(chi)
    else:
        sgn = np.array([(math.exp(kappa * c) - 1) / (math.exp(kappa * c) + 1) for c in chi])  # (33)
    S = sum(abs(chi[i]) + 0.5 * abs(e[i]) ** 2 for i in range(n))
    D = np.diag([abs(x) ** (alpha - 1) for x in e])
    u_r0 = (
        -lam * alpha * M0 * (D @ ed) - M0 * sgn * (ed @ e) - M0 * sgn * (1.0 / ((r - 1) * Tc)) * math.exp(S ** (r - 1))
    )  # (23)
    w = (a0 + a1 * np.linalg.norm(v) ** 2 + sigma * np.linalg.norm(u_r0 - eta)) / (1 - sigma)  # (25)
    u_r1 = -(gamma1 + gamma2) / 2 * M0 * sgn * w  # (24)
    return -eta + u_r0 + u_r1  # (22)


@pytest.fixture(scope="module")
def paper_nominal():
    return make_model_pair(load_robot("paper_2dof"), nominal_scale=0.8).nominal


@pytest.mark.parametrize("hard", [False, True])
def test_rptc_2dof_matches_hand_computation(paper_nominal, hard):
    rng = np.random.default_rng(3)
    ctrl = RPTC(ControllerContext(paper_nominal), RPTCParams(**PAPER, sign="hard" if hard else "smooth"))
    for _ in range(20):
        # moderate states so that κχ stays inside exp's range in the literal (33)
        q, v = rng.uniform(-1.5, 1.5, 2), rng.uniform(-1, 1, 2)
        qd, vd, ad = rng.uniform(-1.5, 1.5, 2), rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
        q, qd = qd + rng.uniform(-0.05, 0.05, 2), qd  # small errors: χ within a few /κ of 0
        v = vd + rng.uniform(-0.05, 0.05, 2)
        u = ctrl.compute_torque(0.0, q, v, Reference(qd, vd, ad))
        ref = hand_rptc(q, v, qd, vd, ad, closed_form_nle(q, v), **PAPER, hard=hard)
        np.testing.assert_allclose(u, ref, rtol=1e-9, atol=1e-9)


def _three_link_urdf(tmp_path):
    links, joints = [], []
    masses = [1.2, 0.8, 0.5]
    parent = "base"
    for i, m in enumerate(masses, 1):
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="0.2 0 0"/><mass value="{m}"/>'
            f'<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>'
        )
        axis = "0 0 1" if i == 1 else "0 1 0"
        joints.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{0.4 if i > 1 else 0} 0 0"/><axis xyz="{axis}"/>'
            f'<limit lower="-3" upper="3" effort="100" velocity="5"/></joint>'
        )
        parent = f"l{i}"
    path = tmp_path / "three.urdf"
    path.write_text(f'<robot name="three"><link name="base"/>{"".join(links)}{"".join(joints)}</robot>')
    return path


def test_rptc_3dof_matches_hand_computation(tmp_path):
    robot = load_robot(_three_link_urdf(tmp_path))
    assert robot.n == 3
    nominal = make_model_pair(robot, nominal_scale=[0.9, 1.1, 0.8]).nominal
    params = dict(lam=[4.0, 5.0, 6.0], alpha=1.3, r=1.5, Tc=2.0, a0=3.0, a1=1.5, kappa=40.0, gamma1=0.5, gamma2=3.0)
    ctrl = RPTC(ControllerContext(nominal), RPTCParams(**params))
    rng = np.random.default_rng(7)
    data = nominal.createData()
    for _ in range(10):
        qd, vd, ad = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        q, v = qd + rng.uniform(-0.1, 0.1, 3), vd + rng.uniform(-0.1, 0.1, 3)
        # C q̇ + g from a different Pinocchio algorithm than the controller's nonLinearEffects:
        # RNEA at zero acceleration.
        nle = pin.rnea(nominal, data, q, v, np.zeros(3))
        u = ctrl.compute_torque(0.0, q, v, Reference(qd, vd, ad))
        np.testing.assert_allclose(u, hand_rptc(q, v, qd, vd, ad, nle, **params), rtol=1e-9, atol=1e-9)


def test_rptc_constants_are_exact(paper_nominal):
    ctrl = RPTC(ControllerContext(paper_nominal), RPTCParams(**PAPER))
    assert ctrl.M0 == pytest.approx(2 / 0.29, rel=1e-15)  # 6.8966, not the printed 6.89
    assert ctrl.sigma == pytest.approx(0.11 / 0.29, rel=1e-15)
    assert ctrl.u_r1_gain == pytest.approx(1.0, rel=1e-15)


def test_rptc_takes_automatic_bounds(paper_nominal):
    from rptc_pin.design.bounds import compute_bounds

    b = compute_bounds(paper_nominal, lower=[-np.pi] * 2, upper=[np.pi] * 2, samples=2000)
    p = {k: v for k, v in PAPER.items() if not k.startswith("gamma")}
    ctrl = RPTC(ControllerContext(paper_nominal, bounds=b), RPTCParams(**p))
    assert ctrl.gamma1 == b.gamma1 and ctrl.gamma2 == b.gamma2
    with pytest.raises(ConfigError, match="no automatic bounds"):
        RPTC(ControllerContext(paper_nominal), RPTCParams(**p))


@pytest.mark.parametrize(
    "override, message",
    [
        ({"r": 1.0}, "r must be > 1"),
        ({"r": 0.8}, "r must be > 1"),
        ({"alpha": 1.0}, "alpha must be > 1"),
        ({"Tc": 0.0}, "Tc must be > 0"),
        ({"Tc": -1.0}, "Tc must be > 0"),
        ({"kappa": 0.0}, "kappa must be > 0"),
        ({"lam": [5.0, -1.0]}, "lam must be > 0"),
        ({"lam": [5.0, 5.0, 5.0]}, "lam must be a number or a list of 2"),
        ({"gamma1": 0.3}, "0 < gamma1 < gamma2"),
        ({"sign": "soft"}, "sign must be"),
        ({"a0": -1.0}, "a0 must be"),
    ],
)
def test_rptc_rejects_bad_parameters(paper_nominal, override, message):
    with pytest.raises(ConfigError, match=message):
        RPTC(ControllerContext(paper_nominal), RPTCParams(**{**PAPER, **override}))


def test_rptc_overflow_raises_divergence_not_inf(paper_nominal):
    # P3 of (59): r = 3 at the initial state (51) gives exp(≈282) in eq. (23)
    ctrl = RPTC(ControllerContext(paper_nominal), RPTCParams(**{**PAPER, "r": 3.0}))
    q0 = np.array([-2.0, 2.5])
    qd = np.array([1.25 - 1.4 + 0.35, 1.25 + 1 - 0.25])
    with pytest.raises(DivergenceError, match=r"exp\(·\) of eq. \(23\)"):
        ctrl.compute_torque(0.0, q0, np.zeros(2), Reference(qd, np.zeros(2), np.array([4.2, -3.0])))


def test_rptc_does_not_modify_inputs(paper_nominal):
    ctrl = RPTC(ControllerContext(paper_nominal), RPTCParams(**PAPER))
    q, v = np.array([0.1, 0.2]), np.array([0.3, -0.1])
    ref = Reference(np.array([0.0, 0.1]), np.array([0.2, 0.0]), np.array([0.5, 0.5]))
    copies = [x.copy() for x in (q, v, *ref)]
    ctrl.compute_torque(0.0, q, v, ref)
    for a, b in zip((q, v, *ref), copies, strict=True):
        np.testing.assert_array_equal(a, b)
