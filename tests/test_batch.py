"""Batched runs (rptc_pin.batch) reproduce single runs (rptc_pin.simulate) sample by sample.

The reference is B independent calls of the single-run code path (``run_one`` /
``simulate``). Tolerance 1e-10 absolute on every logged array (the design makes them equal to
the last bit: same kernels per row, ABA in the WORLD convention in both, rnea in both), and the
meta must be identical except the wall time and the batch's own entry.
"""

from __future__ import annotations

import numpy as np
import pytest

from rptc_pin.batch import run_batch, simulate_batch
from rptc_pin.config import load_config
from rptc_pin.controllers import ControllerContext, Reference, make_controller
from rptc_pin.controllers.pd_gravity import PDGravity, PDGravityParams
from rptc_pin.disturbances import PaperDisturbance
from rptc_pin.errors import SimulationError
from rptc_pin.runner import build_scenario, run_one
from rptc_pin.simulate import simulate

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
    logs = run_batch(
        cfg, run, sc, q0s=q0s, v0s=v0s, duration=0.5, labels=[f"s{b}" for b in range(5)]
    )
    assert len(logs) == 5
    for b, log in enumerate(logs):
        assert not log.diverged
        assert log.meta["batch"]["size"] == 5
        assert_same_log(
            log, run_one(cfg, run, sc, label=f"s{b}", q0=q0s[b], v0=v0s[b], duration=0.5)
        )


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
            assert_same_log(
                log, run_one(cfg, run, sc, label=log.label, q0=q0s[b], v0=v0s[b], duration=0.2)
            )


def test_a_state_beyond_the_limit_stops_only_its_sample(fig9):
    cfg, sc = fig9
    q0s = np.array([[-2.0, 2.5], [0.5, 0.5], [1.0, 1.0]])
    v0s = np.array([[0.0, 0.0], [3e6, 0.0], [0.0, 0.0]])  # |q̇| > STATE_LIMIT after one step
    make = lambda: PDGravity(_context(sc), PDGravityParams(kp=100.0, kd=10.0))  # noqa: E731
    logs = simulate_batch(
        sc.pair.true, [make() for _ in range(3)], sc.trajectory, q0=q0s, v0=v0s, duration=0.1
    )
    assert [log.diverged for log in logs] == [False, True, False]
    assert logs[1].meta["reason"].startswith("state")
    assert logs[1].meta["t_fail"] == pytest.approx(1e-3)
    for b, log in enumerate(logs):
        assert_same_log(
            log, simulate(sc.pair.true, make(), sc.trajectory, q0=q0s[b], v0=v0s[b], duration=0.1)
        )


def _context(sc):
    return ControllerContext(
        nominal=sc.pair.nominal, bounds=sc.bounds, effort_limit=sc.robot.effort_limit
    )


@pytest.mark.parametrize(
    ("threads", "plain"),
    [(1, False), (2, False), (2, True)],
    ids=["1-thread", "2-threads", "plain"],
)
def test_saturation_disturbance_substeps_and_threads(fig9, threads, plain):
    """Two RK4 steps per sample, with saturation and the paper's d_r or without either (the
    single run's shortcut for u as the torque of every stage; the batch always holds)."""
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
    logs = simulate_batch(sc.pair.true, ctrl, sc.trajectory, q0=q0s, num_threads=threads, **kw)
    assert any(log.saturated.any() for log in logs) != plain
    for b, log in enumerate(logs):
        single = make_controller("rptc", _context(sc), cfg.runs[0].params)
        assert_same_log(log, simulate(sc.pair.true, single, sc.trajectory, q0=q0s[b], **kw))


def test_per_sample_controllers_through_compute_torque(fig9):
    """A list of controllers (one per sample) runs as single runs, with or without a fast law."""
    cfg, sc = fig9
    q0s = np.array([[-2.0, 2.5], [0.5, -1.5]])
    kw = dict(duration=0.2, effort_limit=np.array([80.0, 80.0]))
    for make in (
        lambda: make_controller("rptc", _context(sc), cfg.runs[0].params),
        lambda: PDGravity(_context(sc), PDGravityParams(kp=100.0, kd=10.0)),
    ):
        logs = simulate_batch(sc.pair.true, [make(), make()], sc.trajectory, q0=q0s, **kw)
        for b, log in enumerate(logs):
            assert_same_log(log, simulate(sc.pair.true, make(), sc.trajectory, q0=q0s[b], **kw))


def test_compute_torque_matches_the_fast_law(fig9):
    cfg, sc = fig9
    ctrl = make_controller("rptc", _context(sc), cfg.runs[0].params)
    t = np.arange(5) * 1e-3
    q_d, v_d, a_d = sc.trajectory.evaluate(t)
    state = np.zeros((2, 2))  # the bound buffers: rows q and q̇
    step, internals = ctrl.fast_law(q_d, v_d, a_d, state[0], state[1])
    rng = np.random.default_rng(3)
    for k in range(5):
        q, v = rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2)
        state[0], state[1] = q, v
        u_fast = step(k).copy()
        u = ctrl.compute_torque(float(t[k]), q, v, Reference(q_d[k], v_d[k], a_d[k]))
        np.testing.assert_array_equal(u, u_fast)
        np.testing.assert_array_equal(ctrl.internals()["chi"], internals["chi"][k])
        np.testing.assert_array_equal(ctrl.internals()["w"], internals["w"][k])


def test_the_fast_law_refuses_buffers_its_kernel_would_misread(fig9):
    cfg, sc = fig9
    ctrl = make_controller("rptc", _context(sc), cfg.runs[0].params)
    q_d, v_d, a_d = sc.trajectory.evaluate(np.arange(3) * 1e-3)
    ok = np.zeros(2)
    for bad in (np.zeros(4)[::2], np.zeros(2, dtype=np.float32), np.zeros(3), [0.0, 0.0]):
        with pytest.raises(ValueError, match="C-contiguous float64"):
            ctrl.fast_law(q_d, v_d, a_d, bad, ok)
        with pytest.raises(ValueError, match="C-contiguous float64"):
            ctrl.fast_law(q_d, v_d, a_d, ok, bad)


def test_bad_batches_are_rejected(fig9):
    cfg, sc = fig9
    ctx = _context(sc)
    rptc = make_controller("rptc", ctx, cfg.runs[0].params)
    pd = PDGravity(ctx, PDGravityParams())
    with pytest.raises(SimulationError, match="q0 must be"):
        simulate_batch(sc.pair.true, rptc, sc.trajectory, q0=np.zeros(2))
    with pytest.raises(SimulationError, match="v0 must be"):
        simulate_batch(sc.pair.true, rptc, sc.trajectory, q0=np.zeros((2, 2)), v0=np.zeros((3, 2)))
    with pytest.raises(SimulationError, match="no batched law"):
        simulate_batch(sc.pair.true, pd, sc.trajectory, q0=np.zeros((2, 2)))
    with pytest.raises(SimulationError, match="1 controllers for 2"):
        simulate_batch(sc.pair.true, [pd], sc.trajectory, q0=np.zeros((2, 2)))


def test_a_subclass_overriding_the_law_is_not_bypassed(fig9):
    """The fast paths belong to RPTC's law: a subclass with its own compute_torque is called."""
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
    with pytest.raises(SimulationError, match="no batched law"):
        simulate_batch(sc.pair.true, Halved(ctx, params), sc.trajectory, q0=np.zeros((2, 2)))


@pytest.mark.parametrize("B", [1, 3])
def test_no_kernel_is_compiled_or_loaded_inside_the_timed_loop(fig9, B):
    """The warm-ups before the timer cover every type the batched loop passes (time-major logs
    are strided arrays for B ≥ 2, C-ordered for B = 1): the loop adds no compiled variant."""
    from rptc_pin import batch as batch_mod
    from rptc_pin.controllers import rptc as rptc_mod

    cfg, sc = fig9
    kernels = (
        batch_mod._hold_batch,
        batch_mod._stage_batch,
        batch_mod._final_batch,
        rptc_mod._step_batch,
    )
    ctrl = make_controller("rptc", _context(sc), cfg.runs[0].params)
    q_d, v_d, a_d = sc.trajectory.evaluate(np.arange(5) * 1e-3)
    batch_mod._load_batch_kernels()
    ctrl.batch_law(q_d, v_d, a_d, B)  # what simulate_batch calls before its timer
    before = [len(k.overloads) for k in kernels]
    q0s = np.array([[-2.0, 2.5], [-1.0, 1.0], [0.5, -0.5]])[:B]
    simulate_batch(sc.pair.true, ctrl, sc.trajectory, q0=q0s, duration=0.02)
    assert [len(k.overloads) for k in kernels] == before


def test_batch_logs_are_read_only_views_that_save_and_load(fig9, tmp_path):
    from rptc_pin.log import SimLog

    cfg, sc = fig9
    ctrl = make_controller("rptc", _context(sc), cfg.runs[0].params)
    q0s = np.array([[-2.0, 2.5], [-1.0, 1.0]])
    logs = simulate_batch(sc.pair.true, ctrl, sc.trajectory, q0=q0s, duration=0.05)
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
    from rptc_pin._sweep.plan import has_batch_law
    from rptc_pin.config import config_from_dict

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
                    "params": {"lam": 60.0, "samples": 100, "r": 1.5},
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
