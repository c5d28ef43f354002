"""The simulator: zero-order hold, RK4 accuracy, divergence flags, saturation, logs."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from rptc_pin import simulate
from rptc_pin.analysis.metrics import compute_metrics
from rptc_pin.controllers.base import CompiledLaw, Controller, ControllerContext, Params, Reference
from rptc_pin.controllers.rptc import RPTC, RPTCParams
from rptc_pin.errors import SimulationError
from rptc_pin.model.model_pair import make_model_pair
from rptc_pin.plant.disturbances import PaperDisturbance
from rptc_pin.scenario.trajectories import PaperExp
from rptc_pin.sim.log import SimLog

PAPER = dict(lam=[5.0, 5.0], alpha=1.1, r=1.2, Tc=1.8, a0=12.0, a1=2.8, kappa=100.0, gamma1=0.09, gamma2=0.2)


@pytest.fixture(scope="module")
def pair(paper_robot):
    return make_model_pair(paper_robot, nominal_scale=0.8)


class Recorder(Controller):
    """Returns a torque that changes every call and records when it is called."""

    name = "recorder"
    Params = Params

    def __init__(self, context):
        super().__init__(context, Params())
        self.calls: list[float] = []

    def compute_torque(self, t, q, v, ref):
        self.calls.append(t)
        k = len(self.calls)
        return np.array([20.0 * np.sin(0.7 * k), 10.0 * np.cos(1.3 * k)])


class ReturnsNaN(Recorder):
    def compute_torque(self, t, q, v, ref):
        return np.full(2, np.nan) if t >= 0.005 - 1e-12 else np.zeros(2)


def test_zero_order_hold_against_an_independent_integrator(pair):
    """Torque is held constant over each sample: compare with scipy's adaptive RK45 (tight
    tolerances) integrating q̈ = ABA(q, q̇, u_k) piecewise, sample by sample."""
    ctrl = Recorder(ControllerContext(pair.nominal))
    dt, T = 1e-3, 0.05
    log = simulate(pair.true, ctrl, PaperExp(), q0=[0.3, -0.2], v0=[0.1, 0.0], duration=T, dt=dt, substeps=1)
    assert len(log.t) == 51
    np.testing.assert_allclose(ctrl.calls, log.t, atol=1e-15)  # one call per sample, at t_k
    data = pair.true.createData()
    x = np.array([0.3, -0.2, 0.1, 0.0])
    for k in range(50):
        u = log.u[k]

        def f(_t, x, u=u):
            return np.concatenate([x[2:], pin.aba(pair.true, data, x[:2], x[2:], u)])

        x = solve_ivp(f, (0, dt), x, rtol=1e-12, atol=1e-13, method="DOP853").y[:, -1]
        np.testing.assert_allclose(log.q[k + 1], x[:2], atol=1e-10)
        np.testing.assert_allclose(log.v[k + 1], x[2:], atol=1e-9)


def test_halving_the_rk4_step_changes_a_smooth_run_by_less_than_1e9(pair):
    logs = []
    for substeps in (2, 4):
        ctrl = RPTC(ControllerContext(pair.nominal), RPTCParams(**PAPER))
        logs.append(simulate(pair.true, ctrl, PaperExp(), q0=[-2.0, 2.5], duration=2.0, substeps=substeps))
    assert np.max(np.abs(logs[0].q - logs[1].q)) < 1e-9
    assert np.max(np.abs(logs[0].v - logs[1].v)) < 1e-9


def test_four_substeps_change_the_paper_metrics_negligibly(pair):
    mets = []
    for substeps in (1, 4):
        ctrl = RPTC(ControllerContext(pair.nominal), RPTCParams(**PAPER))
        log = simulate(pair.true, ctrl, PaperExp(), q0=[-2.0, 2.5], duration=10.0, substeps=substeps)
        mets.append(compute_metrics(log))
    a, b = mets
    for th in ("0.01", "0.001"):
        assert a["settling_time"][th] == pytest.approx(b["settling_time"][th], abs=1.01e-3)  # ≤ one sample
    np.testing.assert_allclose(a["rms_error_ss"], b["rms_error_ss"], rtol=1e-6)
    np.testing.assert_allclose(a["max_abs_torque"], b["max_abs_torque"], rtol=1e-6)


def test_rptc_converges_on_the_paper_case(pair):
    ctrl = RPTC(ControllerContext(pair.nominal), RPTCParams(**PAPER))
    log = simulate(pair.true, ctrl, PaperExp(), q0=[-2.0, 2.5], duration=4.0)
    after3 = log.t >= 3.0
    assert np.max(np.abs(log.e[after3])) < 1e-2
    assert not log.diverged and log.meta["steps"] == 4000
    assert "chi" in log.extras and log.extras["chi"].shape == (4001, 2)


def test_p3_overflow_is_flagged_not_raised(pair):
    ctrl = RPTC(ControllerContext(pair.nominal), RPTCParams(**{**PAPER, "r": 3.0}))
    log = simulate(pair.true, ctrl, PaperExp(), q0=[-2.0, 2.5], duration=1.0)
    assert log.diverged
    assert log.meta["t_fail"] == 0.0
    assert "eq. (23)" in log.meta["reason"]
    met = compute_metrics(log)
    assert met["diverged"] and met["settling_time"] == {"0.01": None, "0.001": None}
    json.dumps(met, allow_nan=False)  # valid JSON: no NaN sneaks in


def test_nonfinite_torque_is_flagged_with_the_time(pair):
    log = simulate(pair.true, ReturnsNaN(ControllerContext(pair.nominal)), PaperExp(), q0=[0.0, 0.0], duration=0.1)
    assert log.diverged and log.meta["t_fail"] == pytest.approx(0.005)
    assert len(log.t) == 5 and np.all(np.isfinite(log.q))
    assert "non-finite" in log.meta["reason"]


def test_saturation_clips_and_is_recorded(pair):
    ctrl = RPTC(ControllerContext(pair.nominal), RPTCParams(**PAPER))
    limit = np.array([50.0, 40.0])
    log = simulate(pair.true, ctrl, PaperExp(), q0=[-2.0, 2.5], duration=1.0, effort_limit=limit)
    assert np.all(np.abs(log.u) <= limit + 1e-12)
    assert log.saturated.any()
    np.testing.assert_array_equal(log.saturated, np.abs(log.u_cmd) > limit)
    assert 0 < compute_metrics(log)["saturation_fraction"] <= 1


def test_disturbance_is_evaluated_in_continuous_time(pair):
    """d_r has a 100 Hz term: the plant must see d(t) at every RK4 stage, not d(t_k) held.
    Compare with scipy integrating q̈ = ABA(q, q̇, d(t)) in continuous time (zero torque)."""

    class Zero(Recorder):
        def compute_torque(self, t, q, v, ref):
            return np.zeros(2)

    dist = PaperDisturbance()
    x0 = np.array([0.2, 1.0, 0.0, 0.0])
    log = simulate(
        pair.true, Zero(ControllerContext(pair.nominal)), PaperExp(), q0=x0[:2], duration=0.05, disturbance=dist
    )
    t = log.t
    np.testing.assert_allclose(log.d[:, 0], 2 * np.sin(t) + 0.5 * np.sin(200 * np.pi * t), atol=1e-12)
    np.testing.assert_allclose(log.d[:, 1], np.cos(2 * t) + 0.5 * np.sin(200 * np.pi * t), atol=1e-12)
    data = pair.true.createData()

    def f(tt, x, held=None):
        d = dist.evaluate(np.array([tt if held is None else held]), 2)[0]
        return np.concatenate([x[2:], pin.aba(pair.true, data, x[:2], x[2:], d)])

    exact = solve_ivp(f, (0, 0.05), x0, rtol=1e-12, atol=1e-14, method="DOP853", t_eval=t)
    err = np.max(np.abs(log.v - exact.y[2:].T))
    # the same plant with d held at d(t_k) over each sample (what a sampled disturbance would do)
    x, held = x0.copy(), []
    for k in range(50):
        x = solve_ivp(f, (t[k], t[k + 1]), x, rtol=1e-12, atol=1e-14, args=(t[k],)).y[:, -1]
        held.append(x[2:])
    err_held = np.max(np.abs(log.v[1:] - np.array(held)))
    assert err < 1e-7  # measured 1.1e-8
    assert err_held > 100 * err  # measured 3.5e-5


def test_log_roundtrip(tmp_path, pair):
    ctrl = RPTC(ControllerContext(pair.nominal), RPTCParams(**PAPER))
    meta = {"label": "x", "robot": "paper_2dof"}
    log = simulate(pair.true, ctrl, PaperExp(), q0=[-2.0, 2.5], duration=0.2, meta=meta)
    path = log.save(tmp_path / "x.npz")
    back = SimLog.load(path)
    for name in ("t", "q", "v", "q_d", "v_d", "a_d", "u", "u_cmd", "saturated", "d"):
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
    np.testing.assert_array_equal(back.extras["chi"], log.extras["chi"])
    assert back.meta == json.loads(json.dumps(log.meta))
    with pytest.raises(ValueError):
        back.q[0, 0] = 1.0  # read-only


def test_inconsistent_setup_is_an_error(pair):
    ctrl = RPTC(ControllerContext(pair.nominal), RPTCParams(**PAPER))
    with pytest.raises(SimulationError, match="2 positions"):
        simulate(pair.true, ctrl, PaperExp(), q0=[0.0, 0.0, 0.0])
    with pytest.raises(SimulationError, match="dt"):
        simulate(pair.true, ctrl, PaperExp(), q0=[0.0, 0.0], dt=0.0)
    with pytest.raises(SimulationError, match="substeps"):
        simulate(pair.true, ctrl, PaperExp(), q0=[0.0, 0.0], substeps=0)


def test_simulate_does_not_touch_its_inputs(pair):
    q0 = np.array([-2.0, 2.5])
    before = [pair.true.inertias[j].mass for j in (1, 2)]
    ctrl = RPTC(ControllerContext(pair.nominal), RPTCParams(**PAPER))
    simulate(pair.true, ctrl, PaperExp(), q0=q0, duration=0.05)
    np.testing.assert_array_equal(q0, [-2.0, 2.5])
    assert [pair.true.inertias[j].mass for j in (1, 2)] == before


def test_reference_is_what_the_controller_sees(pair):
    seen: list[Reference] = []

    class Spy(Recorder):
        def compute_torque(self, t, q, v, ref):
            seen.append(Reference(ref.q.copy(), ref.v.copy(), ref.a.copy()))
            return np.zeros(2)

    log = simulate(pair.true, Spy(ControllerContext(pair.nominal)), PaperExp(), q0=[0, 0], duration=0.01)
    qd, vd, ad = PaperExp().evaluate(log.t)
    np.testing.assert_allclose(np.array([r.q for r in seen]), qd, atol=1e-15)
    np.testing.assert_allclose(np.array([r.a for r in seen]), ad, atol=1e-15)


class Scripted(Controller):
    """A scripted torque u(k) with a compiled law (one state); the Plain subclass below is run
    through compute_torque with the same torques."""

    name = "scripted"
    Params = Params

    def __init__(self, context, script):
        super().__init__(context, Params())
        self.script = script  # k -> (n,) torque, or an exception to raise
        self.k = 0

    def reset(self):
        self.k = 0

    def _torque(self, k):
        out = self.script(k)
        if isinstance(out, Exception):
            raise out
        return np.asarray(out, dtype=float)

    def compute_torque(self, t, q, v, ref):
        self.k += 1
        return self._torque(self.k - 1)

    def compiled_law(self, reference, state):
        if type(self).compute_torque is not Scripted.compute_torque or state.q.shape[0] != 1:
            return None
        U = np.empty((1, self.n))
        error = [None]

        def step(k, m):
            try:
                U[0] = self._torque(k)
            except Exception as exc:  # noqa: BLE001 - the scripted DivergenceError
                error[0] = exc
                return 1
            return 0

        return CompiledLaw(step=step, torque=U, failure=lambda i: error[i])


class PlainScripted(Scripted):
    def compute_torque(self, t, q, v, ref):  # overriding it drops the compiled law
        return super().compute_torque(t, q, v, ref)


@pytest.mark.parametrize(
    "case",
    ["finite", "nan_torque", "divergence_error", "state_blows_up", "nan_at_the_last_sample"],
)
def test_a_compiled_law_and_the_plain_interface_end_runs_alike(pair, case):
    from rptc_pin.errors import DivergenceError

    steps = 40
    scripts = {
        "finite": lambda k: [5.0 * np.sin(0.3 * k), -3.0],
        "nan_torque": lambda k: [np.nan, 0.0] if k == 7 else [1.0, 1.0],
        "divergence_error": lambda k: DivergenceError("scripted overflow") if k == 9 else [0.0, 2.0],
        "state_blows_up": lambda k: [1e12, 0.0] if k >= 3 else [0.0, 0.0],
        "nan_at_the_last_sample": lambda k: [np.nan, 0.0] if k == steps else [0.5, 0.5],
    }
    ctx = ControllerContext(pair.nominal)
    logs = [
        simulate(pair.true, cls(ctx, scripts[case]), PaperExp(), q0=[0.3, -0.2], duration=steps * 1e-3)
        for cls in (Scripted, PlainScripted)
    ]
    compiled, plain = logs
    for key in ("diverged", "t_fail", "steps", "reason"):
        assert compiled.meta[key] == plain.meta[key], key
    assert len(compiled.t) == len(plain.t)
    # one loop, one ABA convention: the same torques and states to the bit
    np.testing.assert_array_equal(compiled.u, plain.u)
    np.testing.assert_array_equal(compiled.q, plain.q)
    expect = {
        "finite": (False, None, steps + 1),
        "nan_torque": (True, 0.007, 7),
        "divergence_error": (True, 0.009, 9),
        "state_blows_up": (True, 0.004, 4),  # the torque of sample 3 drives the state past 1e6
        "nan_at_the_last_sample": (True, 0.04, steps),
    }[case]
    assert (compiled.diverged, compiled.meta["t_fail"], len(compiled.t)) == pytest.approx(expect)
    if case == "divergence_error":
        assert compiled.meta["reason"] == "scripted overflow"


def test_a_plain_controller_returning_a_wrong_shape_is_a_one_line_error(pair):
    class Wrong(Recorder):
        def compute_torque(self, t, q, v, ref):
            return np.zeros(3)

    with pytest.raises(SimulationError, match=r"returned a torque of shape \(3,\), expected \(2,\)"):
        simulate(pair.true, Wrong(ControllerContext(pair.nominal)), PaperExp(), q0=[0.0, 0.0], duration=0.01)


def test_the_log_records_the_controllers_predefined_time(pair):
    rptc = RPTC(ControllerContext(pair.nominal), RPTCParams(**{**PAPER, "Tc": 1.3}))
    log = simulate(pair.true, rptc, PaperExp(), q0=[-2.0, 2.5], duration=0.01)
    assert log.meta["Tc"] == 1.3
    log = simulate(pair.true, Recorder(ControllerContext(pair.nominal)), PaperExp(), q0=[0.0, 0.0], duration=0.01)
    assert log.meta["Tc"] is None


def test_a_plant_plugged_in_through_the_seam_closes_the_same_loop(pair):
    """A plant of its own (the state advanced by scipy's DOP853, through HeldTorqueRun, which
    does the hold) gives the closed loop of the built-in RK4 plant: the same held, clipped and
    logged torques, states within the RK4 error."""
    from rptc_pin.controllers.pd_gravity import PDGravity, PDGravityParams
    from rptc_pin.plant.base import HeldTorqueRun, Plant

    class ScipyPlant(Plant):
        def __init__(self, model):
            self.model, self.n = model, model.nv

        def start(self, q0, v0, *, dt, steps, X, UU, rows, effort_limit, state_limit, **_):
            return ScipyRun(self.model, q0, v0, dt, steps, X, UU, rows, effort_limit, state_limit)

    class ScipyRun(HeldTorqueRun):
        def __init__(self, model, q0, v0, dt, steps, X, UU, rows, lim, limit):
            super().__init__(len(q0), model.nv, lim, UU, rows)
            self.model, self.data, self.dt = model, model.createData(), dt
            self.X, self.rows, self.limit = X, rows, limit
            self.q, self.v, self.d = np.array(q0), np.array(v0), np.zeros((steps + 1, model.nv))

        def held_stepper(self, m):
            n = self.model.nv

            def advance(k):
                beyond = 0
                for i in range(m):
                    u = self.torque[i].copy()

                    def f(_t, x, u=u):
                        return np.concatenate([x[n:], pin.aba(self.model, self.data, x[:n], x[n:], u)])

                    x0 = np.concatenate([self.q[i], self.v[i]])
                    x = solve_ivp(f, (0, self.dt), x0, rtol=1e-12, atol=1e-13, method="DOP853").y[:, -1]
                    self.q[i], self.v[i] = x[:n], x[n:]
                    self.X[self.rows[i], k + 1] = x
                    beyond += not np.all(np.abs(x) <= self.limit)
                return beyond

            return advance

        def compact(self, keep):
            super().compact(keep)
            self.q[: len(keep)], self.v[: len(keep)] = self.q[keep], self.v[keep]

    ctx = ControllerContext(pair.nominal)
    pd = PDGravityParams(kp=400.0, kd=40.0)
    kw = dict(q0=[0.3, -0.2], v0=[0.1, 0.0], duration=0.05, effort_limit=np.array([30.0, np.inf]))
    ours = simulate(ScipyPlant(pair.true), PDGravity(ctx, pd), PaperExp(), **kw)
    rk4 = simulate(pair.true, PDGravity(ctx, pd), PaperExp(), **kw)
    assert ours.saturated.any() and not ours.diverged and len(ours.t) == 51
    np.testing.assert_array_equal(ours.u, np.clip(ours.u_cmd, -kw["effort_limit"], kw["effort_limit"]))
    np.testing.assert_array_equal(ours.saturated, ours.u != ours.u_cmd)
    np.testing.assert_allclose(ours.q, rk4.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ours.v, rk4.v, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ours.u_cmd, rk4.u_cmd, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(ours.saturated, rk4.saturated)
