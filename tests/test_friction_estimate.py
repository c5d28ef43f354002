"""A controller's own friction estimate (controllers/_friction.py) against hand computations and
the plant's true friction (rptc_pin.plant.effects)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rptc_pin import simulate
from rptc_pin.controllers import make_controller
from rptc_pin.controllers.base import ControllerContext, Reference
from rptc_pin.controllers.rptc_acc import RPTCAcc
from rptc_pin.errors import ConfigError
from rptc_pin.plant.effects import PlantEffects
from rptc_pin.plant.pinocchio import PinocchioPlant
from rptc_pin.scenario.trajectories import PointToPoint, Sinusoid

ESTIMATE = {"viscous": [0.7, 0.3], "coulomb": [1.5, 0.4], "velocity_band": [0.02, 0.05]}
LAWS = {
    "pd_gravity": {"kp": 200.0, "kd": 20.0},
    "ctc": {"kp": 100.0, "kd": 20.0, "ki": 5.0},
    "rptc_acc": {"lam": 50.0, "uncertainty": 0.2, "samples": 200},
    "pttc": {"Tc": 1.0, "uncertainty": 0.2, "samples": 200},
}


def _hand_torque(v):
    """b̂q̇ + F̂_c tanh(q̇/v_b), joint by joint with math.tanh."""
    b, fc, vb = ESTIMATE["viscous"], ESTIMATE["coulomb"], ESTIMATE["velocity_band"]
    return np.array([b[i] * v[i] + fc[i] * math.tanh(v[i] / vb[i]) for i in range(len(v))])


@pytest.mark.parametrize("law", sorted(LAWS))
def test_compensation_is_the_hand_torque_at_fixed_states(paper_robot, law):
    """At fixed states (sticking, inside the band, far outside it), u with the estimate minus u
    without it is b̂q̇ + F̂_c tanh(q̇/v_b), to rtol 1e-12 of u."""
    ctx = ControllerContext(nominal=paper_robot.model)
    ref = Reference(np.array([0.3, -0.2]), np.array([0.1, 0.05]), np.array([-0.4, 0.2]))
    states = [([0.31, -0.18], [0.0, 0.0]), ([0.25, -0.3], [0.01, -0.03]), ([0.5, 0.1], [-1.2, 2.5])]
    for q, v in states:
        q, v = np.array(q), np.array(v)
        plain = make_controller(law, ctx, LAWS[law])
        comp = make_controller(law, ctx, {**LAWS[law], "friction_estimate": ESTIMATE})
        u0 = plain.compute_torque(0.0, q, v, ref)
        u1 = comp.compute_torque(0.0, q, v, ref)
        np.testing.assert_allclose(u1, u0 + _hand_torque(v), rtol=1e-12, atol=1e-12 * np.max(np.abs(u0)))
        if not v.any():
            np.testing.assert_array_equal(u1, u0)  # at rest: nothing to compensate


def test_rptc_acc_compiled_path_with_estimate_equals_compute_torque(paper_robot):
    """The compiled law (single and batched) with an estimate gives the bits of compute_torque
    (forced by a subclass that overrides it, which disables the compiled law)."""

    class Plain(RPTCAcc):
        def compute_torque(self, t, q, v, ref):
            return super().compute_torque(t, q, v, ref)

    model = paper_robot.model
    ctx = ControllerContext(nominal=model)
    params = {**LAWS["rptc_acc"], "friction_estimate": ESTIMATE}
    traj = Sinusoid(home=np.zeros(2), amplitude=np.array([0.3, 0.2]), frequency=np.array([0.5, 0.7]), phase=np.zeros(2))
    eff = PlantEffects(viscous=np.array([0.5, 0.25]), coulomb=np.array([1.0, 0.5]))
    q0 = np.array([[0.1, 0.05], [-0.1, 0.1]])
    run = dict(duration=0.5, dt=1e-3)
    fast = make_controller("rptc_acc", ctx, params)
    assert fast.compiled_law is not None and Plain.has_batched_law() is False
    batch = simulate(PinocchioPlant(model, eff), fast, traj, q0=q0, **run)
    single = simulate(PinocchioPlant(model, eff), fast, traj, q0=q0[0], **run)
    slow = Plain(ctx, fast.params)
    ref = simulate(PinocchioPlant(model, eff), slow, traj, q0=q0[0], **run)
    np.testing.assert_array_equal(single.u, ref.u)
    np.testing.assert_array_equal(batch[0].u, ref.u)


def _pd(model, estimate=None):
    ctx = ControllerContext(nominal=model)
    params = {"kp": [60.0, 40.0], "kd": [50.0, 30.0]}
    if estimate is not None:
        params["friction_estimate"] = estimate
    return make_controller("pd_gravity", ctx, params)


def test_matching_viscous_estimate_recovers_the_frictionless_tracking_error(paper_robot):
    """PD + gravity tracking a slow sinusoid: viscous friction b·q̇ adds a steady lag; an estimate
    b̂ = b cancels it up to the zero-order hold (the compensation uses q̇ at the sample, held for
    one sample: |Δτ| ≤ b·|q̈|·dt). Over the last 2 s (steady), the compensated error stays within
    0.2 % of the frictionless error's amplitude from it (measured ≈ 0.05 %), while the uncompensated
    one is off by more than 20 % of it (measured ≈ 30–45 %)."""
    model = paper_robot.model
    b = np.array([8.0, 4.0])  # [N·m·s/rad], large against Kd so that the lag is visible
    traj = Sinusoid(
        home=np.array([0.2, -0.1]), amplitude=np.array([0.4, 0.3]), frequency=np.array([0.3, 0.4]), phase=np.zeros(2)
    )
    run = dict(q0=np.array([0.2, -0.1]), duration=8.0, dt=1e-3)
    est = {"viscous": b.tolist(), "coulomb": 0.0}
    ideal = simulate(model, _pd(model), traj, **run)
    plain = simulate(PinocchioPlant(model, PlantEffects(viscous=b)), _pd(model), traj, **run)
    comp = simulate(PinocchioPlant(model, PlantEffects(viscous=b)), _pd(model, est), traj, **run)
    late = ideal.t >= 6.0
    amplitude = np.max(np.abs(ideal.e[late]), axis=0)  # (n,) [rad]

    def off(log):
        return np.max(np.abs(log.e[late] - ideal.e[late]), axis=0)  # (n,) [rad]

    assert np.all(off(comp) <= 2e-3 * amplitude), (off(comp), amplitude)
    assert np.all(off(plain) > 0.2 * amplitude), (off(plain), amplitude)


def test_coulomb_estimate_ends_inside_a_smaller_band(paper_robot):
    """PD + exact gravity regulating a posture against Coulomb friction: without compensation the
    joints stick with |e_i| ≤ F_c,i/Kp,i (the stiction band); with a matching estimate
    (v_b = 0.01 rad/s) the friction is cancelled while the joint moves faster than v_b, so it
    sticks much nearer the goal: below a quarter of that band, and below the uncompensated error."""
    model = paper_robot.model
    kp = np.array([60.0, 40.0])
    fc = np.array([3.0, 2.0])  # [N·m]: bands 0.05 rad each
    goal = np.array([0.4, -0.3])
    hold = PointToPoint(start=goal, goal=goal, duration=1.0)
    run = dict(q0=goal + [0.3, 0.25], duration=6.0, dt=1e-3)
    est = {"coulomb": fc.tolist(), "velocity_band": 0.01}
    plain = simulate(PinocchioPlant(model, PlantEffects(coulomb=fc)), _pd(model), hold, **run)
    comp = simulate(PinocchioPlant(model, PlantEffects(coulomb=fc)), _pd(model, est), hold, **run)
    assert not plain.diverged and not comp.diverged
    e_plain, e_comp = np.abs(plain.e[-1]), np.abs(comp.e[-1])
    assert np.all(e_plain <= fc / kp * (1 + 1e-9))
    assert np.all(e_comp < 0.25 * fc / kp), (e_comp, fc / kp)
    assert np.all(e_comp < e_plain), (e_comp, e_plain)


@pytest.mark.parametrize(
    ("estimate", "needle"),
    [
        ({"viscous": -0.1}, "friction_estimate.viscous must be ≥ 0"),
        ({"coulomb": [1.0, -2.0]}, "friction_estimate.coulomb must be ≥ 0"),
        ({"coulomb": [1.0, 2.0, 3.0]}, "friction_estimate.coulomb must be a number or a list of 2 numbers"),
        ({"velocity_band": 0.0}, "friction_estimate.velocity_band must be > 0"),
        ({"viscous": 0.1, "stribeck": 1.0}, "friction_estimate: unknown key(s) stribeck"),
        ({"viscous": True}, "friction_estimate.viscous must be a number"),
        (0.5, "friction_estimate must be a table"),
        ({"coulomb": "lots"}, "friction_estimate.coulomb must be a number or a list"),
    ],
)
@pytest.mark.parametrize("law", sorted(LAWS))
def test_bad_estimates_are_one_line_errors(paper_robot, law, estimate, needle):
    ctx = ControllerContext(nominal=paper_robot.model)
    with pytest.raises(ConfigError) as info:
        make_controller(law, ctx, {**LAWS[law], "friction_estimate": estimate})
    msg = str(info.value)
    assert "\n" not in msg and needle in msg and msg.startswith(f"{law}: "), msg


def test_a_config_with_a_bad_per_robot_estimate_fails_at_load():
    """A run's ``robot_params`` estimate is validated when the config loads, with the run's label."""
    from rptc_pin.scenario.config import config_from_dict

    run = {
        "label": "pd-fric",
        "controller": "pd_gravity",
        "params": {"kp": 100.0},
        "robot_params": {"paper_2dof": {"friction_estimate": {"coulomb": [1.0, 1.0, 1.0]}}},
    }
    data = {"robot": "paper_2dof", "trajectory": {"kind": "paper_exp"}, "runs": [run]}
    with pytest.raises(ConfigError) as info:
        config_from_dict(data)
    msg = str(info.value)
    assert "\n" not in msg and "pd-fric" in msg and "friction_estimate.coulomb" in msg, msg
