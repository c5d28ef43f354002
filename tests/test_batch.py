"""Batched runs (``simulate`` with q0 (B, n), ``run_batch``) reproduce single runs sample by sample.

The reference is B independent single runs (``run_one`` / ``simulate`` with q0 (n,)).
Tolerance 1e-10 absolute on every logged array (the design makes them equal to the last bit:
one loop, the same kernels per row, ABA in the WORLD convention in both, rnea in both), and the
meta must be identical except the wall time and the batch's own entry.
"""

from __future__ import annotations

import numpy as np
import pytest

from rptc_pin import simulate
from rptc_pin.controllers import ControllerContext, Reference, make_controller
from rptc_pin.controllers.base import Controller, Params, SampledReference, StateViews
from rptc_pin.controllers.pd_gravity import PDGravity, PDGravityParams
from rptc_pin.errors import SimulationError
from rptc_pin.plant.disturbances import PaperDisturbance
from rptc_pin.scenario.config import load_config
from rptc_pin.scenario.runner import build_scenario, run_batch, run_one

TOL = 1e-10
ARRAYS = ("t", "q", "v", "q_d", "v_d", "a_d", "u", "u_cmd", "saturated", "d")
TIMING = ("sim_wall_s", "batch")


def assert_same_log(batched, single):
    for name in ARRAYS:
        x, y = getattr(batched, name), getattr(single, name)
        assert x.shape == y.shape, name
        np.testing.assert_allclose(x.astype(float), y.astype(float), rtol=0, atol=TOL, err_msg=name)
    assert set(batched.extras) == set(single.extras)
    for name, y in single.extras.items():
        np.testing.assert_allclose(batched.extras[name], y, rtol=0, atol=TOL, err_msg=name)
    strip = lambda m: {k: v for k, v in m.items() if k not in TIMING}  # noqa: E731
    assert strip(batched.meta) == strip(single.meta)


@pytest.fixture(scope="module")
def fig11():
    cfg = load_config("configs/paper_fig11.toml")
    return cfg, build_scenario(cfg, cfg.robots[0])


@pytest.fixture(scope="module")
def fig9():
    cfg = load_config("configs/paper_fig9_10.toml")
    return cfg, build_scenario(cfg, cfg.robots[0])


def test_rptc_batch_equals_single_runs(fig11):
    cfg, sc = fig11
    run = cfg.runs[0]
    rng = np.random.default_rng(7)
    q0s = rng.uniform(-2.5, 2.5, (5, 2))
    v0s = rng.uniform(-1.0, 1.0, (5, 2))
    logs = run_batch(cfg, run, sc, q0s=q0s, v0s=v0s, duration=0.5, labels=[f"s{b}" for b in range(5)])
    assert len(logs) == 5
    for b, log in enumerate(logs):
        assert not log.diverged
        assert log.meta["batch"]["size"] == 5
        assert_same_log(log, run_one(cfg, run, sc, label=f"s{b}", q0=q0s[b], v0=v0s[b], duration=0.5))


def test_samples_that_diverge_are_flagged_and_dropped(fig9):
    """With r = 3 (P3 of (59)) exp(·) of (23) overflows at t = 0 from (51) but not from near
    q_d(0): the failing samples are flagged exactly as their single runs, the others go on."""
    cfg, sc = fig9
    q0s = np.array([[-2.0, 2.5], [0.25, 1.95], [-2.0, 2.5], [0.1, 2.1]])  # q_d(0) = [0.2, 2.0]
    v0s = np.zeros((4, 2))
    for run, expect in ((cfg.runs[2], [True, False, True, False]), (cfg.runs[0], [False] * 4)):
        logs = run_batch(cfg, run, sc, q0s=q0s, v0s=v0s, duration=0.2)
        assert [log.diverged for log in logs] == expect
        for b, log in enumerate(logs):
            assert_same_log(log, run_one(cfg, run, sc, label=log.label, q0=q0s[b], v0=v0s[b], duration=0.2))


def test_a_state_beyond_the_limit_stops_only_its_sample(fig9):
    cfg, sc = fig9
    q0s = np.array([[-2.0, 2.5], [0.5, 0.5], [1.0, 1.0]])
    v0s = np.array([[0.0, 0.0], [3e6, 0.0], [0.0, 0.0]])  # |q̇| > STATE_LIMIT after one step
    make = lambda: PDGravity(_context(sc), PDGravityParams(kp=100.0, kd=10.0))  # noqa: E731
    logs = simulate(sc.pair.true, [make() for _ in range(3)], sc.trajectory, q0=q0s, v0=v0s, duration=0.1)
    assert [log.diverged for log in logs] == [False, True, False]
    assert logs[1].meta["reason"].startswith("state")
    assert logs[1].meta["t_fail"] == pytest.approx(1e-3)
    for b, log in enumerate(logs):
        assert_same_log(log, simulate(sc.pair.true, make(), sc.trajectory, q0=q0s[b], v0=v0s[b], duration=0.1))


def _context(sc):
    return ControllerContext(nominal=sc.pair.nominal, bounds=sc.bounds, effort_limit=sc.robot.effort_limit)


@pytest.mark.parametrize(
    ("threads", "plain"),
    [(1, False), (2, False), (2, True)],
    ids=["1-thread", "2-threads", "plain"],
)
def test_saturation_disturbance_substeps_and_threads(fig9, threads, plain):
    """Two RK4 steps per sample, with saturation and the paper's d_r or without either."""
    cfg, sc = fig9
    ctrl = make_controller("rptc", _context(sc), cfg.runs[0].params)
    kw = dict(
        duration=0.3,
        dt=1e-3,
        substeps=2,
        disturbance=None if plain else PaperDisturbance(),
        effort_limit=None if plain else np.array([60.0, np.inf]),
        meta={"label": "x"},
    )
    q0s = np.array([[-2.0, 2.5], [0.3, -1.0], [1.5, 1.8]])
    logs = simulate(sc.pair.true, ctrl, sc.trajectory, q0=q0s, num_threads=threads, **kw)
    assert any(log.saturated.any() for log in logs) != plain
    for b, log in enumerate(logs):
        single = make_controller("rptc", _context(sc), cfg.runs[0].params)
        assert_same_log(log, simulate(sc.pair.true, single, sc.trajectory, q0=q0s[b], **kw))


def test_per_sample_controllers_through_compute_torque(fig9):
    """A list of controllers (one per sample) runs through compute_torque, with or without a
    compiled law, and gives the single runs."""
    cfg, sc = fig9
    q0s = np.array([[-2.0, 2.5], [0.5, -1.5]])
    kw = dict(duration=0.2, effort_limit=np.array([80.0, 80.0]))
    for make in (
        lambda: make_controller("rptc", _context(sc), cfg.runs[0].params),
        lambda: PDGravity(_context(sc), PDGravityParams(kp=100.0, kd=10.0)),
    ):
        logs = simulate(sc.pair.true, [make(), make()], sc.trajectory, q0=q0s, **kw)
        for b, log in enumerate(logs):
            assert_same_log(log, simulate(sc.pair.true, make(), sc.trajectory, q0=q0s[b], **kw))


def _bind(ctrl, traj, T, B):
    """ctrl's compiled law for B states on the first T samples of traj, and its state buffers."""
    t = np.arange(T) * 1e-3
    ref = SampledReference(t, *traj.evaluate(t))
    W = np.zeros((B, 4, 2 * ctrl.n))  # as a simulator lays its states out: rows of a wider array
    views = StateViews(W[:, 0, : ctrl.n], W[:, 0, ctrl.n :], np.arange(B, dtype=np.int64))
    return ctrl.compiled_law(ref, views), ref, views


@pytest.mark.parametrize("B", [1, 3])
def test_compute_torque_matches_the_compiled_law(fig9, B):
    cfg, sc = fig9
    ctrl = make_controller("rptc", _context(sc), cfg.runs[0].params)
    law, ref, state = _bind(ctrl, sc.trajectory, 5, B)
    rng = np.random.default_rng(3)
    for k in range(5):
        state.q[:], state.v[:] = rng.uniform(-2, 2, (B, 2)), rng.uniform(-1, 1, (B, 2))
        assert law.step(k, B) == 0
        for b in range(B):
            u = ctrl.compute_torque(float(ref.t[k]), state.q[b], state.v[b], Reference(ref.q[k], ref.v[k], ref.a[k]))
            np.testing.assert_array_equal(u, law.torque[b])
            np.testing.assert_array_equal(ctrl.internals()["chi"], law.internals["chi"][b, k])
            np.testing.assert_array_equal(ctrl.internals()["w"], law.internals["w"][b, k])


def test_the_compiled_law_refuses_buffers_its_kernel_would_misread(fig9):
    cfg, sc = fig9
    ctrl = make_controller("rptc", _context(sc), cfg.runs[0].params)
    t = np.arange(3) * 1e-3
    ref = SampledReference(t, *sc.trajectory.evaluate(t))
    ok = np.zeros((1, 2))
    for bad in (np.zeros((1, 4))[:, ::2], np.zeros((1, 2), dtype=np.float32), np.zeros((1, 3))):
        with pytest.raises(ValueError, match="C-contiguous float64"):
            ctrl.compiled_law(ref, StateViews(bad, ok, np.zeros(1, dtype=np.int64)))
        with pytest.raises(ValueError, match="C-contiguous float64"):
            ctrl.compiled_law(ref, StateViews(ok, bad, np.zeros(1, dtype=np.int64)))


def test_bad_batches_are_rejected(fig9):
    cfg, sc = fig9
    ctx = _context(sc)
    rptc = make_controller("rptc", ctx, cfg.runs[0].params)
    pd = PDGravity(ctx, PDGravityParams())
    with pytest.raises(SimulationError, match="q0 must be"):
        simulate(sc.pair.true, rptc, sc.trajectory, q0=np.zeros((2, 3)))
    with pytest.raises(SimulationError, match="v0 must be"):
        simulate(sc.pair.true, rptc, sc.trajectory, q0=np.zeros((2, 2)), v0=np.zeros((3, 2)))
    with pytest.raises(SimulationError, match="2 controllers for 3"):
        simulate(sc.pair.true, [pd, pd], sc.trajectory, q0=np.zeros((3, 2)))
    with pytest.raises(SimulationError, match="1 meta dicts for 2"):
        simulate(sc.pair.true, rptc, sc.trajectory, q0=np.zeros((2, 2)), meta=[{}])


def test_a_subclass_overriding_the_law_is_not_bypassed(fig9):
    """The compiled law belongs to RPTC's law: a subclass with its own compute_torque is called,
    single and batched, and its class says it has no batched law."""
    cfg, sc = fig9
    from rptc_pin.controllers.rptc import RPTC

    class Halved(RPTC):
        calls = 0

        def compute_torque(self, t, q, v, ref):
            Halved.calls += 1
            return 0.5 * super().compute_torque(t, q, v, ref)

    ctx = _context(sc)
    params = RPTC.Params(**cfg.runs[0].params)
    log = simulate(sc.pair.true, Halved(ctx, params), sc.trajectory, q0=[-2.0, 2.5], duration=0.01)
    assert Halved.calls == 11
    ref = simulate(sc.pair.true, RPTC(ctx, params), sc.trajectory, q0=[-2.0, 2.5], duration=0.01)
    np.testing.assert_allclose(log.u_cmd[0], 0.5 * ref.u_cmd[0], rtol=1e-12)
    assert RPTC.has_batched_law() and not Halved.has_batched_law()
    logs = simulate(sc.pair.true, Halved(ctx, params), sc.trajectory, q0=np.array([[-2.0, 2.5]] * 2), duration=0.01)
    assert Halved.calls == 11 + 2 * 11
    np.testing.assert_array_equal(logs[1].u_cmd, log.u_cmd)


class Integrating(Controller):
    """A stateful plain controller: PD plus an integral of the error that it keeps itself."""

    name = "pid"
    Params = Params

    def __init__(self, context):
        super().__init__(context, Params())
        self.z = np.zeros(self.n)

    def reset(self):
        self.z = np.zeros(self.n)

    def compute_torque(self, t, q, v, ref):
        e = q - ref.q
        self.z = self.z + 1e-3 * e  # its own state, advanced once per call
        return -80.0 * e - 8.0 * (v - ref.v) - 200.0 * self.z

    def internals(self):
        return {"z": self.z}


def test_a_stateful_plain_controller_given_once_runs_batched_like_single_runs(fig9):
    """A plain controller given once for B states is copied per state: each copy keeps its own
    integral, so the batch equals B single runs, and the caller's instance is used for row 0."""
    cfg, sc = fig9
    q0s = np.array([[-2.0, 2.5], [0.5, -1.5], [1.0, 1.0]])
    ctrl = Integrating(_context(sc))
    logs = simulate(sc.pair.true, ctrl, sc.trajectory, q0=q0s, duration=0.3)
    for b, log in enumerate(logs):
        single = simulate(sc.pair.true, Integrating(_context(sc)), sc.trajectory, q0=q0s[b], duration=0.3)
        assert_same_log(log, single)
        assert np.all(np.isfinite(log.extras["z"])) and np.any(log.extras["z"] != 0.0)
    np.testing.assert_array_equal(ctrl.z, logs[0].extras["z"][-1])


def test_batch_logs_are_read_only_views_that_save_and_load(fig9, tmp_path):
    from rptc_pin.sim.log import SimLog

    cfg, sc = fig9
    ctrl = make_controller("rptc", _context(sc), cfg.runs[0].params)
    q0s = np.array([[-2.0, 2.5], [-1.0, 1.0]])
    logs = simulate(sc.pair.true, ctrl, sc.trajectory, q0=q0s, duration=0.05)
    for b, log in enumerate(logs):
        assert not log.q.flags.writeable and not log.u.flags.writeable
        with pytest.raises(ValueError):
            log.q[0, 0] = 1.0
        path = log.save(tmp_path / f"b{b}.npz")
        back = SimLog.load(path)
        for name in ("t", "q", "v", "u", "u_cmd", "saturated", "q_d"):
            np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
        np.testing.assert_array_equal(back.extras["chi"], log.extras["chi"])
    assert logs[0].q[0].tolist() == q0s[0].tolist() and logs[1].q[0].tolist() == q0s[1].tolist()


@pytest.mark.parametrize("saturate", [False, True], ids=["plain", "saturated"])
def test_rptc_acc_batch_equals_single_runs(saturate):
    """The acceleration-level RPTC's batched law (nominal terms row by row, the plant's ABA
    batched) reproduces its single runs; one sample overflows exp(·) at t = 0 and is dropped."""
    from rptc_pin.scenario.config import config_from_dict
    from rptc_pin.sweeps.plan import has_batch_law

    assert has_batch_law("rptc_acc")
    cfg = config_from_dict(
        {
            "robot": "ur5",
            "duration": 0.3,
            "t_ss": 0.2,
            "model": {"uncertainty": 0.2, "seed": 0},
            "trajectory": {"kind": "sinusoid"},
            "saturation": "auto" if saturate else False,
            "runs": [
                {
                    "label": "acc",
                    "controller": "rptc_acc",
                    # "clip": the actuator clips u (with "scale" the law keeps u at the limits,
                    # and the plant's clip would act only by rounding)
                    "params": {"lam": 60.0, "samples": 100, "r": 1.5, "saturation": "clip", "surface_speed": "none"},
                }
            ],
        }
    )
    sc = build_scenario(cfg, cfg.robots[0])
    run = cfg.runs[0]
    q_d0 = sc.trajectory.evaluate(np.zeros(1))[0][0]
    rng = np.random.default_rng(5)
    q0s = q_d0 + rng.uniform(-0.3, 0.3, (4, 6))
    q0s[2] = q_d0 + 40.0  # ½‖e‖² = 4800: exp(S^0.5) ≈ 1e30, beyond the reaching-term limit
    v0s = rng.uniform(-0.5, 0.5, (4, 6))
    logs = run_batch(cfg, run, sc, q0s=q0s, v0s=v0s, labels=[f"s{b}" for b in range(4)])
    assert [log.diverged for log in logs] == [False, False, True, False]
    assert any(log.saturated.any() for log in logs) == saturate
    for b, log in enumerate(logs):
        assert_same_log(log, run_one(cfg, run, sc, label=f"s{b}", q0=q0s[b], v0=v0s[b]))
