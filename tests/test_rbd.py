"""The compiled rigid-body dynamics (rptc_pin/rbd.py) against Pinocchio, and rptc_acc on top of it.

References: ``pin.crba`` (symmetrized), ``pin.nonLinearEffects``, ``pin.computeGeneralizedGravity``,
``(C + Cᵀ)χ`` from ``pin.computeCoriolisMatrix``, and a central finite difference of ``pin.crba``
along q̇ (looser: its truncation error is O(h²)); random seeded states on the bundled arms and
on a small hand-written URDF (prismatic and unaligned joints, a branching tree).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.controllers.base import ControllerContext, Reference, SampledReference, StateViews
from rptc_pin.controllers.rptc_acc import RPTCAcc, RPTCAccParams
from rptc_pin.model import rbd

TREE_URDF = """<?xml version="1.0"?>
<robot name="tree">
  <link name="base"/>
  {links}
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2" rpy="0.1 0 0.3"/><axis xyz="0 0 1"/>
      <limit lower="-3" upper="3" effort="50" velocity="3"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.1 0 0.3" rpy="0 0.2 0"/><axis xyz="0.6 0 0.8"/>
      <limit lower="-0.5" upper="0.5" effort="50" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0.2 0.1" rpy="0.3 -0.2 0.1"/><axis xyz="0.48 0.6 0.64"/>
      <limit lower="-3" upper="3" effort="50" velocity="3"/></joint>
  <joint name="j4" type="revolute"><parent link="l1"/><child link="l4"/>
    <origin xyz="-0.1 0.05 0.25" rpy="0 0 1.0"/><axis xyz="1 0 0"/>
      <limit lower="-3" upper="3" effort="50" velocity="3"/></joint>
  <joint name="j5" type="prismatic"><parent link="l4"/><child link="l5"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/>
      <limit lower="-0.5" upper="0.5" effort="50" velocity="1"/></joint>
  <joint name="j6" type="revolute"><parent link="l4"/><child link="l6"/>
    <origin xyz="0.2 0 0" rpy="0.5 0 0"/><axis xyz="0 1 0"/>
      <limit lower="-3" upper="3" effort="50" velocity="3"/></joint>
</robot>
"""
LINK = """<link name="{name}"><inertial><origin xyz="{com}" rpy="{rpy}"/><mass value="{mass}"/>
    <inertia ixx="{ixx}" ixy="0.001" ixz="-0.002" iyy="{iyy}" iyz="0.0015" izz="{izz}"/></inertial></link>"""


@pytest.fixture(scope="module")
def tree_model(tmp_path_factory):
    """Six joints on two branches from l1 (j2–j3 and j4–j5, j4–j6): prismatic along an unaligned
    axis and along y, revolute about z, x, y and an unaligned axis, off-diagonal inertias."""
    links = "\n".join(
        LINK.format(
            name=f"l{i}",
            com=f"{0.02 * i} {-0.01 * i} {0.05 + 0.01 * i}",
            rpy=f"0 {0.1 * i} 0",
            mass=1.0 + 0.3 * i,
            ixx=0.02 + 0.003 * i,
            iyy=0.03 + 0.002 * i,
            izz=0.025 + 0.001 * i,
        )
        for i in range(1, 7)
    )
    path = tmp_path_factory.mktemp("urdf") / "tree.urdf"
    path.write_text(TREE_URDF.format(links=links), encoding="utf-8")
    model = pin.buildModelFromUrdf(str(path))
    model.armature[:] = np.linspace(0.0, 0.5, model.nv)
    return model


def _models(request, tree_model):
    from rptc_pin.model.robot import load_robot

    return tree_model if request == "tree" else load_robot(request).model


@pytest.fixture(params=["paper_2dof", "ur5", "panda", "tree"])
def model(request, tree_model):
    return _models(request.param, tree_model)


def _states(model, seed, count=5):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-2, 2, model.nq), rng.normal(scale=2.0, size=model.nv), rng.normal(size=model.nv)


def _crba(model, q):
    M = pin.crba(model, model.createData(), q)
    return np.triu(M) + np.triu(M, 1).T


def test_the_tree_has_every_joint_kind(tree_model):
    kinds = {tree_model.joints[i].shortname() for i in range(1, tree_model.njoints)}
    assert {"JointModelRZ", "JointModelRX", "JointModelRY", "JointModelPY"} <= kinds
    assert {"JointModelPrismaticUnaligned", "JointModelRevoluteUnaligned"} <= kinds
    assert list(tree_model.parents) == [0, 0, 1, 2, 1, 4, 4]  # two branches from j1, two from j4


def test_terms_equal_pinocchio(model):
    """M(q), n(q, q̇), g(q) to rounding: 1e-12 relative to the largest entry."""
    rb = rbd.compile_model(model)
    assert rb is not None and rbd.unsupported_reason(model) is None
    d = model.createData()
    for q, v, _ in _states(model, 1):
        M_ref = _crba(model, q)
        M = rbd.mass_matrix(rb, q)
        np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-12 * np.abs(M_ref).max())
        np.testing.assert_array_equal(M, M.T)
        # and as a linear operator: M⁻¹ of both agree (np.linalg on the reference)
        np.testing.assert_allclose(np.linalg.solve(M, v), np.linalg.solve(M_ref, v), rtol=1e-9, atol=1e-12)
        nle_ref = pin.nonLinearEffects(model, d, q, v)
        np.testing.assert_allclose(
            rbd.nonlinear_effects(rb, q, v), nle_ref, rtol=0, atol=1e-12 * (1 + np.abs(nle_ref).max())
        )
        g_ref = pin.computeGeneralizedGravity(model, d, q)
        np.testing.assert_allclose(rbd.gravity(rb, q), g_ref, rtol=0, atol=1e-12 * (1 + np.abs(g_ref).max()))


def test_crba_local_equals_pinocchio(model):
    """M(q) of the joint-frame CRBA (the true plant's stick phase) to rounding, 1e-12 relative to
    the largest entry, both triangles, armature included (the tree has armature on every joint)."""
    rb = rbd.compile_model(model)
    Z, M = np.full((model.nv, rbd.LOCAL_COLUMNS), np.nan), np.full((model.nv, model.nv), np.nan)
    for q, _, _ in _states(model, 3, count=20):
        M_ref = _crba(model, q)
        rbd.crba_local(q, rb.ints, rb.reals, Z, M)
        np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-12 * np.abs(M_ref).max())
        np.testing.assert_array_equal(M, M.T)


def test_mdot_chi_equals_c_plus_ct_and_finite_differences(model):
    """Ṁχ against (C + Cᵀ)χ of Pinocchio's Coriolis matrix (1e-12 relative) and against a central
    difference of pin.crba along q̇, h = 1e-6 (1e-6 relative: truncation h²‖M'''‖ and rounding
    ε‖M‖/h)."""
    rb = rbd.compile_model(model)
    d = model.createData()
    for q, v, chi in _states(model, 2):
        md = rbd.mdot_times(rb, q, v, chi)
        C = pin.computeCoriolisMatrix(model, d, q, v)
        ref = (C + C.T) @ chi
        scale = 1 + np.abs(ref).max()
        np.testing.assert_allclose(md, ref, rtol=0, atol=1e-12 * scale)
        h = 1e-6
        fd = (_crba(model, q + h * v) - _crba(model, q - h * v)) / (2 * h) @ chi
        np.testing.assert_allclose(md, fd, rtol=0, atol=1e-6 * scale)


def _translation_arm():
    """A 3-DOF translation joint (nq = nv = 3) carrying a revolute link: not a 1-DOF tree."""
    m = pin.Model()
    j = m.addJoint(0, pin.JointModelTranslation(), pin.SE3.Identity(), "slide")
    m.appendBodyToJoint(j, pin.Inertia.FromBox(2.0, 0.2, 0.2, 0.2), pin.SE3.Identity())
    k = m.addJoint(j, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.3])), "elbow")
    m.appendBodyToJoint(k, pin.Inertia(1.0, np.array([0.2, 0.0, 0.0]), np.diag([0.01, 0.02, 0.02])), pin.SE3.Identity())
    return m


FIXED = dict(sigma=0.2, inertia_scale=0.96, inertia_ref=2.0, a0=1.0, a1=0.1, lam=20.0)


def test_unsupported_model_takes_pinocchio_and_says_so():
    m = _translation_arm()
    reason = rbd.unsupported_reason(m)
    assert reason is not None and "'slide'" in reason and "JointModelTranslation" in reason
    assert rbd.compile_model(m) is None
    ctrl = RPTCAcc(ControllerContext(nominal=m), RPTCAccParams(**FIXED))
    assert ctrl.nominal_dynamics == f"pinocchio ({reason})"
    # the fallback's law: single and batched compiled paths equal compute_torque to the bit
    rng = np.random.default_rng(3)
    T, n = 4, m.nv
    qd, vd, ad = rng.uniform(-0.5, 0.5, (T, n)), rng.normal(size=(T, n)), rng.normal(size=(T, n))
    ref = SampledReference(np.arange(T) * 1e-3, qd, vd, ad)
    for B in (1, 3):
        X = np.zeros((B, 2, n))
        law = ctrl.compiled_law(ref, StateViews(X[:, 0], X[:, 1], np.arange(B, dtype=np.int64)))
        for k in range(T):
            X[:, 0], X[:, 1] = qd[k] + rng.normal(scale=0.05, size=(B, n)), rng.normal(size=(B, n))
            assert law.step(k, B) == 0
            for b in range(B):
                u = ctrl.compute_torque(0.0, X[b, 0].copy(), X[b, 1].copy(), Reference(qd[k], vd[k], ad[k]))
                np.testing.assert_array_equal(u, law.torque[b])


@pytest.mark.parametrize("robust", ["unit", "sgn"])
def test_compiled_dynamics_give_the_pinocchio_law_to_rounding(model, robust):
    """The same law on the compiled terms and on Pinocchio's (the fallback's kernel, fed with
    pin.crba, computeCoriolisMatrix, computeGeneralizedGravity): torques equal to 1e-9 relative."""
    from rptc_pin.controllers import rptc_acc as mod

    ctrl = RPTCAcc(ControllerContext(nominal=model), RPTCAccParams(robust=robust, **FIXED))
    assert ctrl.nominal_dynamics == "compiled"
    n, d = model.nv, model.createData()
    S, D = np.empty((n + 4, n)), np.empty((n + 2, n))
    for q, v, w in _states(model, 4):
        qd, vd, ad = q - 0.05 * w, v + 0.1 * w, w
        u = ctrl.compute_torque(0.0, q, v, Reference(qd, vd, ad))
        Mu, C = pin.crba(model, d, q), pin.computeCoriolisMatrix(model, d, q, v)
        g = pin.computeGeneralizedGravity(model, d, q)
        u_pin, L = np.empty(n), np.empty(n + 2)
        assert mod._row_pinocchio(q, v, Mu, C, g.copy(), qd, vd, ad, ctrl._P, u_pin, L, S, D) == mod._OK
        np.testing.assert_allclose(u, u_pin, rtol=0, atol=1e-9 * (1 + np.abs(u_pin).max()))


def test_rptc_acc_single_equals_batched_on_panda(panda_robot):
    """One compiled call per sample for B states and the single run's kernel: the same closed
    loop, ≤ 1e-10 (to the bit, in fact, on this machine: the same row kernel)."""
    from rptc_pin import simulate
    from rptc_pin.scenario.trajectories import make_trajectory

    ctx = ControllerContext(nominal=panda_robot.model)
    ctrl = RPTCAcc(ctx, RPTCAccParams(**{**FIXED, "lam": 60.0, "inertia_ref": 3.0}))
    traj = make_trajectory({"kind": "sinusoid"}, panda_robot.lower, panda_robot.upper)
    q_d0 = traj.evaluate(np.zeros(1))[0][0]
    Q0 = q_d0 + np.random.default_rng(7).uniform(-0.05, 0.05, (3, panda_robot.n))
    logs = simulate(panda_robot.model, ctrl, traj, q0=Q0, duration=0.2)
    for b in range(3):
        one = simulate(panda_robot.model, ctrl, traj, q0=Q0[b], duration=0.2)
        assert not one.diverged and not logs[b].diverged
        for name in ("q", "v", "u"):
            np.testing.assert_allclose(getattr(logs[b], name), getattr(one, name), rtol=0, atol=1e-10, err_msg=name)
