"""Identification against independent references: noise-free data from a known model (Pinocchio's
RNEA, not the regressor), and data from the MuJoCo plant (another engine) with friction."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.ident.excitation import Excitation, design_excitation
from rptc_pin.ident.filtering import States
from rptc_pin.ident.fit import fit, model_of
from rptc_pin.ident.regressor import parameter_space, urdf_parameters


def _known_model(robot, rng):
    """The URDF's bodies scaled and shifted (still physical), armature, viscous and Coulomb friction."""
    model = robot.model.copy()
    for j in range(1, model.njoints):
        body = model.inertias[j]
        model.inertias[j] = pin.Inertia(
            body.mass * rng.uniform(0.8, 1.2),
            body.lever + rng.uniform(-0.01, 0.01, 3),
            body.inertia * rng.uniform(0.8, 1.2),
        )
    n = model.nv
    model.armature = rng.uniform(0.05, 0.3, n)
    model.damping = rng.uniform(0.1, 0.8, n)
    model.friction = rng.uniform(0.2, 1.5, n)
    return model


def _effort(model, q, v, a):
    """RNEA (armature included) + b q̇ + F_c sign(q̇): the reference, independent of the regressor."""
    data = model.createData()
    tau = np.array([pin.rnea(model, data, *x) for x in zip(q, v, a, strict=True)])
    return tau + model.damping * v + model.friction * np.sign(v)


def _pseudo_inertia(p10):
    m, h, (ixx, ixy, iyy, ixz, iyz, izz) = p10[0], p10[1:4], p10[4:]
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    J[:3, 3] = J[3, :3] = h
    J[3, 3] = m
    return J


@pytest.mark.parametrize("name", ["paper_2dof", "ur5", "panda"])
def test_base_parameter_count_is_the_regressor_rank(name, request):
    robot = {"paper_2dof": "paper_robot", "ur5": "ur5_robot", "panda": "panda_robot"}[name]
    robot = request.getfixturevalue(robot)
    space = parameter_space(robot.model, robot.lower, robot.upper)
    rng = np.random.default_rng(5)
    T = 300
    q = robot.lower + (robot.upper - robot.lower) * rng.random((T, robot.n))
    Y = space.regressor(q, rng.standard_normal((T, robot.n)), rng.standard_normal((T, robot.n)))
    assert space.r == np.linalg.matrix_rank(Y)
    pi = rng.standard_normal(space.p)
    np.testing.assert_allclose(space.base_regressor(Y) @ space.to_base(pi), Y @ pi, atol=1e-9 * np.abs(Y @ pi).max())
    # the regressor's rigid-body part against Pinocchio's RNEA of the URDF model
    tau = space.torque(urdf_parameters(robot.model), q[:5], q[:5] * 0.3, q[:5] * 0.1)
    ref = _effort(robot.model, q[:5], q[:5] * 0.3, q[:5] * 0.1)
    np.testing.assert_allclose(tau, ref, atol=1e-10 * np.abs(ref).max())


def test_noise_free_data_recover_the_base_parameters(panda_robot, tmp_path):
    robot = panda_robot
    rng = np.random.default_rng(11)
    true = _known_model(robot, rng)
    space = parameter_space(robot.model, robot.lower, robot.upper)
    ex = design_excitation(
        space,
        robot.lower,
        robot.upper,
        velocity_limit=robot.velocity_limit,
        effort_limit=robot.effort_limit,
        base_frequency=0.2,
        evaluations=30,
    )
    t = np.arange(2500) * 0.002  # one period at 500 Hz
    q, v, a = ex.evaluate(t)
    states = States(
        t=t, q=q, v=v, a=a, effort=_effort(true, q, v, a), segment=np.zeros(len(t), int), dt=0.002, cutoff=10.0
    )
    result = fit(space, states, models=3)
    beta_true = space.to_base(urdf_parameters(true))
    scale = np.abs(beta_true).max()
    np.testing.assert_allclose(result.beta, beta_true, rtol=1e-6, atol=1e-6 * scale)
    np.testing.assert_allclose(space.to_base(result.pi), beta_true, rtol=1e-6, atol=1e-6 * scale)
    for pi in (result.pi, *result.models):  # physically consistent: every pseudo-inertia PSD
        for k in range(robot.n):
            assert np.linalg.eigvalsh(_pseudo_inertia(pi[10 * k : 10 * k + 10])).min() > 0
        assert np.all(pi[10 * robot.n :] >= 0)

    # the identified URDF loads strictly and is the fitted model
    from rptc_pin.ident.export import write_srdf, write_urdf
    from rptc_pin.model.robot import load_robot

    write_urdf(tmp_path / "identified.urdf", robot, result)
    write_srdf(tmp_path / "identified.srdf", robot, result)
    loaded = load_robot(tmp_path / "identified.urdf", strict_inertia=True)
    assert loaded.joint_names == robot.joint_names and not loaded.notices
    np.testing.assert_allclose(urdf_parameters(loaded.model), result.pi, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(urdf_parameters(model_of(space, result.pi)), result.pi, atol=1e-12)


def _ctc_on_mujoco(robot, true, effects, ex, duration, dt=1e-3):
    """A computed-torque loop on the nominal (URDF) model driving the MuJoCo plant along ``ex``:
    (t, q, applied torque) at every step."""
    from rptc_pin.plant.mujoco import build_mujoco_plant

    plant = build_mujoco_plant(robot, true, effects)
    nominal, data = robot.model, robot.model.createData()
    steps = int(round(duration / dt))
    t = dt * np.arange(steps)
    qd, vd, ad = ex.evaluate(t)
    q, v = qd[0].copy(), np.zeros(robot.n)
    Q, U = np.zeros((steps, robot.n)), np.zeros((steps, robot.n))
    for k in range(steps):
        a_cmd = ad[k] - 40.0 * (v - vd[k]) - 400.0 * (q - qd[k])  # [rad/s²]
        tau = pin.rnea(nominal, data, q, v, a_cmd)
        Q[k], U[k] = q, tau
        q, v, ok = plant.step(q, v, tau[None, :], dt)  # one RK4 step, the torque held
        assert ok
    return t, Q, U


def test_mujoco_plant_with_friction_is_predicted_on_a_held_out_trajectory(ur5_robot):
    pytest.importorskip("mujoco")
    from rptc_pin.ident.export import relative_rms
    from rptc_pin.ident.filtering import states_of
    from rptc_pin.ident.logs import JointLog
    from rptc_pin.plant.effects import PlantEffects

    robot = ur5_robot
    rng = np.random.default_rng(2)
    true = _known_model(robot, rng)
    true.damping[:] = 0.0
    true.friction[:] = 0.0
    b, fc = rng.uniform(0.5, 2.0, robot.n), rng.uniform(0.5, 2.0, robot.n)  # [N·m·s/rad], [N·m]
    effects = PlantEffects(viscous=b, coulomb=fc, actuator_lag=0.0, torque_rate_limit=np.inf)
    space = parameter_space(robot.model, robot.lower, robot.upper)
    kw = dict(velocity_limit=robot.velocity_limit, effort_limit=robot.effort_limit, evaluations=40)
    fit_ex = design_excitation(space, robot.lower, robot.upper, base_frequency=0.1, seed=0, **kw)
    held_ex = design_excitation(space, robot.lower, robot.upper, base_frequency=0.15, seed=1, **kw)
    logs = []
    for ex, dur in ((fit_ex, 20.0), (held_ex, 1 / 0.15 * 2)):
        t, Q, U = _ctc_on_mujoco(robot, true, effects, ex, dur)
        logs.append(states_of(JointLog(t=t, q=Q, v=None, effort=U, joint_names=robot.joint_names)))
    result = fit(space, logs[0], models=0)
    held = logs[1]
    err, _ = relative_rms(result.predict(held.q, held.v, held.a), held.effort)
    err_urdf, _ = relative_rms(result.predict(held.q, held.v, held.a, pi=space.prior), held.effort)
    assert err < 0.03 and err_urdf > 3 * err
    n = robot.n
    np.testing.assert_allclose(result.pi[11 * n : 12 * n], b, rtol=0.25, atol=0.1)
    np.testing.assert_allclose(result.pi[12 * n :], fc, rtol=0.25, atol=0.1)
    # M(q) (armature included) of the identified model against MuJoCo's own mass matrix
    from rptc_pin.plant.mujoco import build_mujoco_plant

    plant, ident = build_mujoco_plant(robot, true), model_of(space, result.pi)
    data = ident.createData()
    for q in robot.lower + (robot.upper - robot.lower) * rng.random((10, n)):
        M = pin.crba(ident, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        ref = plant.mass_matrix(q)
        assert np.linalg.norm(M - ref, 2) <= 0.10 * np.linalg.norm(ref, 2)


def test_excitation_starts_and_ends_at_rest_inside_the_limits(ur5_robot):
    robot = ur5_robot
    space = parameter_space(robot.model, robot.lower, robot.upper)
    ex = design_excitation(
        space,
        robot.lower,
        robot.upper,
        velocity_limit=robot.velocity_limit,
        effort_limit=robot.effort_limit,
        acceleration_limit=5.0,
        harmonics=4,
        base_frequency=0.2,
        evaluations=30,
    )
    assert isinstance(ex, Excitation) and np.isfinite(ex.condition)
    t = np.linspace(0, 10, 5001)  # two periods
    q, v, a = ex.evaluate(t)
    for k in (0, 2500, -1):  # at rest at t = 0, after one period, after two
        np.testing.assert_allclose(q[k], ex.q0, atol=1e-12)
        np.testing.assert_allclose(v[k], 0.0, atol=1e-12)
        np.testing.assert_allclose(a[k], 0.0, atol=1e-12)
    margin = 0.1 * (robot.upper - robot.lower)
    assert np.all(q >= robot.lower + margin - 1e-9) and np.all(q <= robot.upper - margin + 1e-9)
    assert np.all(np.abs(v) <= 0.8 * robot.velocity_limit + 1e-9)
    assert np.abs(a).max() <= 5.0 + 1e-9
    # the derivatives are the derivatives (central differences of the closed forms)
    h = 1e-5
    qp, vp, _ = ex.evaluate(t[1:-1] + h)
    qm, vm, _ = ex.evaluate(t[1:-1] - h)
    np.testing.assert_allclose((qp - qm) / (2 * h), v[1:-1], atol=1e-6)
    np.testing.assert_allclose((vp - vm) / (2 * h), a[1:-1], atol=1e-5)


def test_set_bounds_of_a_scaled_set(ur5_robot):
    # a set of the model and the model with every inertial parameter and armature × 1.1 (M × 1.1
    # exactly) and × 0.95: μ ∈ [0.95, 1.1], p = 0.1, and γ1, γ2 from those scalings of M's eigenvalues
    import dataclasses

    from rptc_pin.ident.design import check_on, set_bounds
    from rptc_pin.ident.fit import Fit

    robot = ur5_robot
    space = parameter_space(robot.model, robot.lower, robot.upper)
    pi = urdf_parameters(robot.model).copy()
    pi[10 * robot.n : 11 * robot.n] = 0.05  # armature
    n10 = 11 * robot.n  # inertial + armature
    hi, lo = pi.copy(), pi.copy()
    hi[:n10] *= 1.1
    lo[:n10] *= 0.95
    f = Fit(
        space=space,
        beta=np.zeros(space.r),
        cov=np.eye(space.r),
        sigma=np.ones(robot.n),
        pi=pi,
        models=np.array([hi, lo]),
        condition=1.0,
        samples=1,
        correlation=1.0,
    )
    b = set_bounds(f, robot.lower, robot.upper, postures=200)
    assert b.mu_lo == pytest.approx(0.95, rel=1e-9) and b.mu_hi == pytest.approx(1.1, rel=1e-9)
    assert b.p == pytest.approx(0.1, rel=1e-9)
    base = set_bounds(dataclasses.replace(f, models=np.zeros((0, space.p))), robot.lower, robot.upper, postures=200)
    assert b.gamma1 == pytest.approx(base.gamma1 / 1.1, rel=1e-9)
    assert b.gamma2 == pytest.approx(base.gamma2 / 0.95, rel=1e-9)
    # a plant inside the set satisfies ‖I − M0 M⁻¹‖ ≤ σ; one 30 % heavier does not
    assert check_on(b, model_of(space, pi), robot.lower, robot.upper, postures=200)[1]
    heavy = pi.copy()
    heavy[:n10] *= 1.3
    assert not check_on(b, model_of(space, heavy), robot.lower, robot.upper, postures=200)[1]
