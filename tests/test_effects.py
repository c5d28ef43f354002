"""Plant effects and sensors against independent references: friction, actuator, delay, encoder."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rptc_pin import simulate
from rptc_pin.controllers import make_controller
from rptc_pin.controllers.base import Controller, ControllerContext, Params
from rptc_pin.model.robot import load_robot
from rptc_pin.plant.effects import PlantEffects
from rptc_pin.plant.pinocchio import PinocchioPlant
from rptc_pin.scenario.trajectories import PaperExp, PointToPoint
from rptc_pin.sim.sensors import Sensor


class Replay(Controller):
    """Returns a stored torque sequence, one row per call (the state is ignored)."""

    name = "replay"
    Params = Params

    def __init__(self, context, torques):
        super().__init__(context, Params())
        self.torques = np.asarray(torques)
        self.k = 0
        self.seen: list[tuple[np.ndarray, np.ndarray]] = []

    def reset(self):
        self.k = 0
        self.seen = []

    def compute_torque(self, t, q, v, ref):
        self.seen.append((q.copy(), v.copy()))
        u = self.torques[min(self.k, len(self.torques) - 1)]
        self.k += 1
        return u


@pytest.fixture(scope="module")
def free_joint():
    """joint1 of the paper arm alone (joint2 locked), no gravity: a constant inertia J."""
    robot = load_robot("paper_2dof", lock_joints=["joint2"], gravity=0.0)
    assert robot.n == 1
    return robot


def _hold(q, n):
    q = np.asarray(q, dtype=float)
    return PointToPoint(start=q, goal=q, duration=1.0)


def test_coulomb_friction_stops_pd_gravity_inside_the_stiction_band(paper_robot):
    """PD + exact gravity regulating a posture: at rest, −Kp e + τ_f = 0 with |τ_f,i| ≤ F_c,i, so
    every joint stops with |e_i| ≤ F_c,i / Kp,i (and stays exactly at rest); without friction e → 0."""
    model = paper_robot.model
    kp = np.array([60.0, 40.0])
    fc = np.array([3.0, 2.0])  # [N·m], band 0.05 and 0.05 rad
    goal = np.array([0.4, -0.3])
    ctx = ControllerContext(nominal=model)
    out = {}
    for label, eff in (("friction", PlantEffects(coulomb=fc)), ("none", None)):
        ctrl = make_controller("pd_gravity", ctx, {"kp": kp.tolist(), "kd": [50.0, 30.0]})
        out[label] = simulate(
            PinocchioPlant(model, eff), ctrl, _hold(goal, 2), q0=goal + [0.3, 0.25], duration=6.0, dt=1e-3
        )
    log = out["friction"]
    assert not log.diverged
    e_end = log.e[-1]
    assert np.all(np.abs(e_end) <= fc / kp * (1 + 1e-9)), (e_end, fc / kp)
    assert np.all(np.abs(e_end) > 1e-3)  # the band matters: friction stops it well away from 0
    last = log.t >= 5.0  # at rest over the last second: positions constant, velocities exactly 0
    assert np.all(log.v[last] == 0.0)
    assert np.ptp(log.q[last], axis=0).max() == 0.0
    # the logged friction torque is the holding torque: Kp e (exact gravity, q̇ = 0)
    np.testing.assert_allclose(log.extras["tau_friction"][-2:], np.tile(kp * e_end, (2, 1)), rtol=1e-6, atol=1e-9)
    assert np.max(np.abs(out["none"].e[-1])) < 1e-3 * np.min(fc / kp)  # still converging to 0


def test_coulomb_friction_releases_a_joint_beyond_its_band(paper_robot):
    """Gravity alone on the arm at rest: a joint whose holding torque exceeds F_c slides, one
    whose holding torque is inside stays put (the holding torque at rest is g(q))."""
    import pinocchio as pin

    model = paper_robot.model
    q0 = np.array([0.3, 0.0])
    g = pin.computeGeneralizedGravity(model, model.createData(), q0)
    fc = np.abs(g) * np.array([0.5, 2.0])  # joint 1 below its holding torque, joint 2 above
    zero = Replay(ControllerContext(nominal=model), np.zeros((1, 2)))
    log = simulate(PinocchioPlant(model, PlantEffects(coulomb=fc)), zero, _hold(q0, 2), q0=q0, duration=0.05)
    assert abs(log.q[-1, 0] - q0[0]) > 1e-6  # slid
    # joint 2 stays while its required holding torque (which moves as joint 1 falls) stays inside
    held = np.abs(log.extras["tau_friction"][:-1, 1]) <= fc[1] * (1 + 1e-12)
    assert held.all()
    assert np.all(log.v[:, 1] == 0.0)


def test_viscous_friction_decays_a_free_joint_exponentially(free_joint):
    """Zero torque, no gravity, one joint of inertia J: q̇(t) = q̇0 exp(−b t / J)."""
    import pinocchio as pin

    model = free_joint.model
    J = float(pin.crba(model, model.createData(), np.zeros(1))[0, 0])
    b = 0.5 * J  # a time constant of 2 s
    zero = Replay(ControllerContext(nominal=model), np.zeros((1, 1)))
    log = simulate(
        PinocchioPlant(model, PlantEffects(viscous=[b])),
        zero,
        _hold([0.0], 1),
        q0=[0.0],
        v0=[2.0],
        duration=3.0,
        dt=1e-3,
    )
    v_ref = 2.0 * np.exp(-b * log.t / J)
    q_ref = 2.0 * J / b * (1 - np.exp(-b * log.t / J))
    np.testing.assert_allclose(log.v[:, 0], v_ref, rtol=1e-12, atol=0)
    np.testing.assert_allclose(log.q[:, 0], q_ref, rtol=1e-11, atol=1e-14)


def test_actuator_lag_and_rate_limit_against_the_closed_form(free_joint):
    """A torque step c held from t = dt on a free joint: the applied torque is c(1 − e^(−s/T_a))
    (lag) or min(R s, c) (rate limit), s = t − dt; q̇ is its integral over J."""
    import pinocchio as pin

    model = free_joint.model
    J = float(pin.crba(model, model.createData(), np.zeros(1))[0, 0])
    c, dt = 2.0, 1e-3
    torques = np.vstack([np.zeros((1, 1)), np.full((1, 1), c)])
    for eff, a_ref, v_ref in (
        (
            PlantEffects(actuator_lag=0.02),
            lambda s: c * (1 - np.exp(-s / 0.02)),
            lambda s: c / J * (s - 0.02 * (1 - np.exp(-s / 0.02))),
        ),
        (
            PlantEffects(torque_rate_limit=40.0),
            lambda s: np.minimum(40.0 * s, c),
            lambda s: np.where(s < 0.05, 20.0 * s**2, 20.0 * 0.05**2 + c * (s - 0.05)) / J,
        ),
    ):
        ctrl = Replay(ControllerContext(nominal=model), torques)
        log = simulate(PinocchioPlant(model, eff), ctrl, _hold([0.0], 1), q0=[0.0], duration=0.2, dt=dt)
        s = np.maximum(log.t - dt, 0.0)
        np.testing.assert_allclose(log.extras["tau_applied"][:, 0], a_ref(s), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(log.v[:, 0], v_ref(s), rtol=1e-6, atol=1e-12)  # rate limit: a kink inside a sample


FRICTION = dict(viscous=[0.3, 0.2], coulomb=[2.0, 1.0])


def _plant(model, effects):
    """The true plant without effects (the loop delays and measures) or with friction (its run
    does both in its own kernels, ``PlantRun.take_io``)."""
    return model if effects is None else PinocchioPlant(model, PlantEffects(**effects))


@pytest.mark.parametrize("effects", [None, FRICTION], ids=["loop", "plant-kernels"])
@pytest.mark.parametrize("d", [1, 3])
def test_delay_equals_the_torque_sequence_shifted(paper_robot, d, effects):
    """A run with delay d equals a delay-free run of a controller replaying the first run's
    commands shifted by d samples (the first command before that)."""
    model = paper_robot.model
    plant = _plant(model, effects)
    ctx = ControllerContext(nominal=model)
    pd = make_controller("pd_gravity", ctx, {"kp": 80.0, "kd": 12.0})
    a = simulate(plant, pd, PaperExp(), q0=[0.2, -0.1], duration=0.5, delay_samples=d)
    law = a.extras["u_law"]  # the law's torque at every sample
    shifted = np.vstack([np.repeat(law[:1], d, axis=0), law[:-d]])
    np.testing.assert_array_equal(a.u_cmd, shifted)
    np.testing.assert_array_equal(a.u, shifted)
    b = simulate(plant, Replay(ctx, shifted), PaperExp(), q0=[0.2, -0.1], duration=0.5)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.v, b.v)


@pytest.mark.parametrize("effects", [None, FRICTION], ids=["loop", "plant-kernels"])
def test_encoder_quantization_and_difference_velocity(paper_robot, effects):
    """q_m is a multiple of 2π/counts, the rounding of the true q; the difference velocity is
    (q_m[k] − q_m[k−1]) / dt and the filtered one its first-order recursion; the controller
    sees exactly these."""
    model = paper_robot.model
    ctx = ControllerContext(nominal=model)
    counts, dt, fc = 2**12, 1e-3, 50.0
    delta = 2 * math.pi / counts
    for velocity in ("difference", "filter"):
        pd = make_controller("pd_gravity", ctx, {"kp": 80.0, "kd": 12.0})
        sensor = Sensor(encoder_counts=counts, velocity=velocity, filter_hz=fc if velocity == "filter" else None)
        log = simulate(
            _plant(model, effects), pd, PaperExp(), q0=[0.2, -0.1], v0=[0.5, 0.0], duration=0.5, dt=dt, sensor=sensor
        )
        qm, vm = log.extras["q_meas"], log.extras["v_meas"]
        steps = qm / delta
        np.testing.assert_allclose(steps, np.round(steps), rtol=0, atol=1e-9)
        np.testing.assert_array_equal(qm, delta * np.round(log.q / delta))
        diff = (qm[1:] - qm[:-1]) / dt
        if velocity == "difference":
            np.testing.assert_array_equal(vm[1:], diff)
        else:
            alpha = 1 - math.exp(-2 * math.pi * fc * dt)
            ref = [log.v[0]]
            for x in diff:
                ref.append(ref[-1] + alpha * (x - ref[-1]))
            np.testing.assert_allclose(vm, np.array(ref), rtol=1e-13, atol=1e-12)
        np.testing.assert_array_equal(vm[0], [0.5, 0.0])
        rec = Replay(ctx, np.zeros((1, 2)))
        log2 = simulate(_plant(model, effects), rec, PaperExp(), q0=[0.2, -0.1], duration=0.05, dt=dt, sensor=sensor)
        seen_q = np.array([s[0] for s in rec.seen])
        np.testing.assert_array_equal(seen_q, log2.extras["q_meas"])
        assert not np.array_equal(seen_q, log2.q)


def test_position_noise_is_seeded(paper_robot):
    model = paper_robot.model
    ctx = ControllerContext(nominal=model)
    sensor = Sensor(position_noise=1e-3)
    logs = [
        simulate(
            model, Replay(ctx, np.zeros((1, 2))), PaperExp(), q0=[0.2, -0.1], duration=0.1, sensor=sensor, sensor_seed=s
        )
        for s in (7, 7, 8)
    ]
    noise = logs[0].extras["q_meas"] - logs[0].q
    assert 0.7e-3 < noise.std() < 1.3e-3
    np.testing.assert_array_equal(logs[0].extras["q_meas"], logs[1].extras["q_meas"])
    assert not np.array_equal(logs[0].extras["q_meas"], logs[2].extras["q_meas"])


EVERYTHING = dict(
    viscous=[0.3, 0.2],
    coulomb=[2.0, 1.0],
    actuator_lag=0.005,
    torque_rate_limit=5e3,
)


@pytest.mark.parametrize("controller", ["rptc_acc", "pd_gravity"])
def test_a_batch_with_every_effect_equals_its_single_runs(paper_robot, controller):
    from rptc_pin.design.bounds import compute_bounds
    from rptc_pin.model.model_pair import make_model_pair

    pair = make_model_pair(paper_robot, nominal_scale=0.9)
    bounds = compute_bounds(pair.nominal, lower=paper_robot.lower, upper=paper_robot.upper, samples=2000, seed=0)
    ctx = ControllerContext(nominal=pair.nominal, bounds=bounds)
    params = {} if controller == "rptc_acc" else {"kp": 80.0, "kd": 12.0}
    plant = PinocchioPlant(pair.true, PlantEffects(**EVERYTHING))
    sensor = Sensor(encoder_counts=2**14, position_noise=1e-5, velocity="filter", filter_hz=80.0)
    Q0 = np.array([[0.2, -0.1], [-0.5, 0.4], [1.0, 0.0]])
    seeds = [3, 4, 5]
    kw = dict(duration=1.0, sensor=sensor, delay_samples=1, effort_limit=np.array([60.0, 30.0]))
    batch = simulate(plant, make_controller(controller, ctx, params), PaperExp(), q0=Q0, sensor_seed=seeds, **kw)
    for b in range(3):
        one = simulate(
            plant, make_controller(controller, ctx, params), PaperExp(), q0=Q0[b], sensor_seed=seeds[b], **kw
        )
        assert not one.diverged
        for name in ("q", "v", "u", "u_cmd"):
            np.testing.assert_allclose(getattr(batch[b], name), getattr(one, name), rtol=0, atol=1e-10)
        for name in ("q_meas", "v_meas", "tau_friction", "tau_applied"):
            assert np.isfinite(one.extras[name]).all(), name  # every sample logged, the last one too
            np.testing.assert_allclose(batch[b].extras[name], one.extras[name], rtol=0, atol=1e-10)


class FailsAt(Controller):
    """PD + gravity through ``compute_torque`` (so it reads the measured state it is given), and
    a non-finite torque from its ``k_fail``-th call on."""

    name = "fails_at"
    Params = Params

    def __init__(self, context, k_fail):
        super().__init__(context, Params())
        self.pd = make_controller("pd_gravity", context, {"kp": 80.0, "kd": 12.0})
        self.k_fail, self.k = k_fail, 0

    def reset(self):
        self.pd.reset()
        self.k = 0

    def compute_torque(self, t, q, v, ref):
        u = self.pd.compute_torque(t, q, v, ref)
        self.k += 1
        return np.full_like(u, np.nan) if self.k > self.k_fail else u


def test_a_batch_with_every_effect_frees_its_log_buffers_without_the_garbage_collector(paper_robot):
    """The logs' memory goes back when the last log goes, not at the collector's next pass (a
    reference cycle holding a batch's buffers makes the next batch fault in fresh memory)."""
    import gc
    import weakref

    def owner(x):
        while x.base is not None:
            x = x.base
        return x

    plant = PinocchioPlant(paper_robot.model, PlantEffects(**EVERYTHING))
    ctrl = make_controller("pd_gravity", ControllerContext(nominal=paper_robot.model), {"kp": 80.0, "kd": 12.0})
    sensor = Sensor(encoder_counts=2**14, velocity="filter", filter_hz=80.0)
    Q0 = np.array([[0.2, -0.1], [-0.5, 0.4]])
    gc.collect()
    gc.disable()
    try:
        logs = simulate(plant, ctrl, _hold(Q0[0], 2), q0=Q0, duration=0.05, sensor=sensor, delay_samples=1)
        refs = [
            weakref.ref(owner(logs[0].q)),
            weakref.ref(owner(logs[0].extras["tau_friction"])),
            weakref.ref(owner(logs[0].extras["q_meas"])),
        ]
        del logs
        alive = [r() is not None for r in refs]
    finally:
        gc.enable()
    assert alive == [False, False, False]


def test_a_batch_whose_middle_state_fails_keeps_the_others_equal_to_their_single_runs(paper_robot):
    """Every effect, sensor and delay on, state 1 of 3 returns NaN at sample 40: it stops there,
    the rows behind it move up (the plant's measured rows with them) and states 0 and 2 stay
    their single runs to the bit (their laws read the measured state)."""
    model = paper_robot.model
    ctx = ControllerContext(nominal=model)
    plant = PinocchioPlant(model, PlantEffects(**EVERYTHING))
    sensor = Sensor(encoder_counts=2**12, position_noise=1e-4, velocity="filter", filter_hz=60.0)
    kw = dict(duration=0.3, sensor=sensor, delay_samples=2)
    Q0 = np.array([[0.2, -0.1], [-0.5, 0.4], [1.0, 0.0]])
    seeds = [3, 4, 5]
    ctrls = [FailsAt(ctx, 10**9), FailsAt(ctx, 40), FailsAt(ctx, 10**9)]
    batch = simulate(plant, ctrls, PaperExp(), q0=Q0, sensor_seed=seeds, **kw)
    assert batch[1].diverged and batch[1].q.shape[0] == 40 and not batch[0].diverged and not batch[2].diverged
    for b in (0, 2):
        one = simulate(plant, FailsAt(ctx, 10**9), PaperExp(), q0=Q0[b], sensor_seed=seeds[b], **kw)
        for name in ("q", "v", "u", "u_cmd"):
            np.testing.assert_array_equal(getattr(batch[b], name), getattr(one, name))
        for name in ("q_meas", "v_meas", "tau_friction", "tau_applied", "u_law"):
            np.testing.assert_array_equal(batch[b].extras[name], one.extras[name])


def _held_reference(M, rhs, fc):
    """Karnopp holding torques of an arm at rest, solved independently of the plant's kernel: the
    KKT system [M −E_S; E_Sᵀ 0][q̈; τ_S] = [rhs + released; 0] by numpy, releasing the joint
    furthest beyond its band (|τ_i| / F_c,i > 1, at ±F_c,i along τ_i) until none is. Returns the
    friction torque per joint (holding or released) and q̈."""
    n = len(fc)
    stuck, fr = list(np.flatnonzero(fc > 0)), np.zeros(n)
    while True:
        k = len(stuck)
        E = np.zeros((n, k))
        E[stuck, range(k)] = 1.0
        K = np.block([[M, -E], [E.T, np.zeros((k, k))]])
        x = np.linalg.solve(K, np.concatenate([rhs + fr, np.zeros(k)]))
        ddq, y = x[:n], x[n:]
        ratio = np.abs(y) / fc[stuck] if k else np.zeros(0)
        if k == 0 or ratio.max() <= 1.0:
            fr[stuck] = y
            return fr, ddq
        w = int(np.argmax(ratio))
        fr[stuck[w]] = fc[stuck[w]] * np.sign(y[w])
        del stuck[w]


@pytest.mark.parametrize(
    "name, m_source", [("paper_2dof", "compiled"), ("ur5", "compiled"), ("panda", "compiled"), ("panda", "pinocchio")]
)
def test_holding_torques_solve_the_constrained_dynamics(name, m_source, monkeypatch):
    """An arm at rest under a constant torque: at the first step every joint with Coulomb friction
    is a stuck candidate, and the plant's holding torques (the logged friction torque) must be the
    KKT solution of M q̈ = τ − g + τ_f with q̈_S = 0 and |τ_f,i| ≤ F_c,i on the held joints S (the
    others released at ±F_c,i), as numpy solves it from ``pin.crba``; held joints stay exactly at
    rest over the step, released ones start along their q̈. M(q) comes from the compiled CRBA
    where rbd handles the model, else from Pinocchio's (forced here: ``pinocchio``)."""
    import pinocchio as pin

    from rptc_pin.model import rbd

    model = load_robot(name).model
    assert rbd.compile_model(model) is not None
    if m_source == "pinocchio":  # as for a model rbd does not handle (another joint type, mimic joints)
        monkeypatch.setattr(rbd, "compile_model", lambda _model: None)
    n, data = model.nv, model.createData()
    rng = np.random.default_rng(11)
    checked = set()
    for _ in range(6):
        q0 = pin.neutral(model) + rng.uniform(-1.0, 1.0, n)
        g = pin.computeGeneralizedGravity(model, data, q0)
        push = rng.uniform(-2.0, 2.0, n)  # [N·m] beyond gravity
        fc = rng.uniform(0.2, 2.0, n)
        tau = g + push
        fr_ref, ddq_ref = _held_reference(pin.crba(model, data, q0), tau - g, fc)
        ctrl = Replay(ControllerContext(nominal=model), tau[None, :])
        log = simulate(
            PinocchioPlant(model, PlantEffects(coulomb=fc)),
            ctrl,
            _hold(q0, n),
            q0=q0,
            duration=0.002,
            effort_limit=np.full(n, 1e6),
        )
        fr = log.extras["tau_friction"][0]
        np.testing.assert_allclose(fr, fr_ref, rtol=1e-9, atol=1e-9 * np.abs(fr_ref).max())
        held = np.abs(np.abs(fr_ref) - fc) > 1e-9 * fc  # strictly inside the band
        assert np.all(log.v[1, held] == 0.0) and np.all(log.q[1, held] == q0[held])
        # a released joint: v after one step of h = 1 ms is q̈·h to O(h²) when it moves against its
        # friction; one that the coupling drives along it is stopped at the step's end (v = 0)
        against = ~held & (ddq_ref * fr_ref < 0)
        np.testing.assert_allclose(log.v[1, against], 1e-3 * ddq_ref[against], rtol=0.02, atol=1e-9)
        assert np.all(log.v[1, ~held & ~against] == 0.0)
        checked.update({"held"} if held.any() else set(), {"released"} if (~held).any() else set())
    assert checked == {"held", "released"}  # both branches of the solve were exercised
