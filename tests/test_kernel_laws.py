"""The laws on :class:`rptc_pin.controllers.KernelLaw` (ctc, pd_gravity, pttc, psmc and the
compiled plug-in example), through public seams:

* a batch equals its single runs to the bit (one kernel, one Pinocchio algorithm for every B);
* ``compute_torque`` equals the compiled law to the bit at given states, one state and a batch;
* the compiled plug-in (examples/my_compiled_controller.py) equals the plain plug-in
  (examples/my_controller.py, numpy and one ``pin.rnea``) to 1e-12, at given states and over a
  closed loop, and batches in a sweep;
* the base's contract: a subclass overriding ``compute_torque`` has no compiled law, a kernel's
  nonzero code stops only its state with the law's message, laws see read-only state views.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numba import njit

from rptc_pin import simulate
from rptc_pin.controllers import KernelLaw, make_controller, record
from rptc_pin.controllers.base import ControllerContext, Params, Reference, SampledReference, StateViews
from rptc_pin.controllers.plugin import load_plugin
from rptc_pin.errors import DivergenceError
from rptc_pin.model.model_pair import make_model_pair
from rptc_pin.scenario.trajectories import make_trajectory

ROOT = Path(__file__).resolve().parents[1]
COMPILED = f"{ROOT / 'examples' / 'my_compiled_controller.py'}:CompiledSMC"
PLAIN = f"{ROOT / 'examples' / 'my_controller.py'}:BoundaryLayerSMC"
FRICTION = {"viscous": 0.3, "coulomb": 0.4, "velocity_band": 0.05}
PTTC = {"Tc": 1.0, "sigma": 0.3, "inertia_scale": 1.1, "inertia_ref": 2.0, "a0": 1.0, "a1": 0.5}
SMC = {"lam": 10.0, "k": 15.0, "phi": 0.1}
CASES = [
    ("ctc", {"kp": 100.0, "kd": 20.0, "ki": 50.0}),
    ("ctc", {"kp": 100.0, "kd": 20.0, "friction_estimate": FRICTION}),
    ("pd_gravity", {"kp": 200.0, "kd": 20.0}),
    ("pd_gravity", {"kp": 200.0, "kd": 20.0, "friction_estimate": FRICTION}),
    ("pttc", PTTC),
    ("pttc", {**PTTC, "friction_estimate": FRICTION}),
    ("psmc", {}),
    (COMPILED, SMC),
]
IDS = ["ctc-ki", "ctc-friction", "pd_gravity", "pd_gravity-friction", "pttc", "pttc-friction", "psmc", "plugin"]
ARRAYS = ("q", "v", "u", "u_cmd")


@pytest.fixture(scope="module")
def ur5(ur5_robot):
    pair = make_model_pair(ur5_robot, uncertainty=0.2, seed=0)
    traj = make_trajectory({"kind": "sinusoid"}, ur5_robot.lower, ur5_robot.upper)
    return pair, traj, traj.evaluate(np.zeros(1))[0][0] + 0.1, ur5_robot.effort_limit


def _make(pair, law, params):
    return make_controller(law, ControllerContext(nominal=pair.nominal), params)


def _assert_same(a, b):
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert set(a.extras) == set(b.extras)
    for name in a.extras:
        np.testing.assert_array_equal(a.extras[name], b.extras[name], err_msg=name)


@pytest.mark.parametrize(("law", "params"), CASES, ids=IDS)
def test_a_batch_is_its_single_runs_to_the_bit(ur5, law, params):
    pair, traj, q0, limit = ur5
    rng = np.random.default_rng(5)
    q0s = q0 + rng.uniform(-0.2, 0.2, (3, len(q0)))
    v0s = rng.uniform(-0.5, 0.5, (3, len(q0)))
    kw = {"duration": 0.2, "effort_limit": limit}
    batch = simulate(pair.true, _make(pair, law, params), traj, q0=q0s, v0=v0s, num_threads=2, **kw)
    assert type(_make(pair, law, params)).has_batched_law()
    for b, log in enumerate(batch):
        assert not log.meta["diverged"]
        _assert_same(log, simulate(pair.true, _make(pair, law, params), traj, q0=q0s[b], v0=v0s[b], **kw))


@pytest.mark.parametrize(("law", "params"), CASES, ids=IDS)
@pytest.mark.parametrize("B", [1, 3])
def test_compute_torque_is_the_compiled_law_to_the_bit(ur5, law, params, B):
    pair, traj, q0, _ = ur5
    rng = np.random.default_rng(11)
    K, n = 4, len(q0)
    t = np.arange(K) * 1e-3
    ref = SampledReference(t, *(np.ascontiguousarray(x) for x in traj.evaluate(t)))
    W = np.zeros((B, 4, 2 * n))  # the simulator's layout: rows of a wider array
    views = StateViews(W[:, 0, :n], W[:, 0, n:], np.arange(B, dtype=np.int64), 2)
    compiled = _make(pair, law, params).compiled_law(ref, views)
    plain = [_make(pair, law, params) for _ in range(B)]  # one per state: per-run state
    for k in range(K):
        views.q[:], views.v[:] = q0 + rng.uniform(-0.3, 0.3, (B, n)), rng.uniform(-1, 1, (B, n))
        assert compiled.step(k, B) == 0
        for b, ctrl in enumerate(plain):
            u = ctrl.compute_torque(float(t[k]), views.q[b], views.v[b], Reference(ref.q[k], ref.v[k], ref.a[k]))
            np.testing.assert_array_equal(compiled.torque[b], u, err_msg=f"sample {k}, state {b}")
            for name, x in ctrl.internals().items():
                np.testing.assert_array_equal(compiled.internals[name][b, k], x, err_msg=name)


def test_the_compiled_plugin_is_the_plain_plugin(ur5):
    pair, traj, q0, limit = ur5
    rng = np.random.default_rng(2)
    compiled, plain = _make(pair, COMPILED, SMC), _make(pair, PLAIN, SMC)
    assert type(compiled).has_batched_law() and not type(plain).has_batched_law()
    for _ in range(5):
        q, v = q0 + rng.uniform(-0.3, 0.3, len(q0)), rng.uniform(-1, 1, len(q0))
        ref = Reference(*(x[0] for x in traj.evaluate(rng.uniform(0, 1, 1))))
        u = plain.compute_torque(0.0, q, v, ref)
        np.testing.assert_allclose(compiled.compute_torque(0.0, q, v, ref), u, rtol=0, atol=1e-12 * np.abs(u).max())
    kw = {"q0": q0, "duration": 0.3, "effort_limit": limit}
    a = simulate(pair.true, compiled, traj, **kw)
    b = simulate(pair.true, plain, traj, **kw)
    for name in ARRAYS:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12, err_msg=name)


def test_the_compiled_plugin_batches_in_a_sweep(tmp_path):
    from rptc_pin import sweep
    from rptc_pin.scenario.config import load_config
    from rptc_pin.sweeps.plan import has_batch_law

    assert has_batch_law(COMPILED)
    cfg = load_config(ROOT / "configs" / "my_compiled_controller.toml").with_duration(0.3)
    quiet = {"plots": False, "progress": False, "echo": lambda s: None, "run_label": "smc_bl_compiled"}
    batched = sweep(cfg, samples=3, out_dir=tmp_path / "b", workers=1, **quiet)
    single = sweep(cfg, samples=3, out_dir=tmp_path / "s", workers=1, batch=1, **quiet)
    assert batched["timing"]["batch"] > 1 and single["timing"]["batch"] == 1
    strip = lambda r: [{k: v for k, v in s.items() if k != "sim_wall_s"} for s in r["samples"]]  # noqa: E731
    assert strip(batched) == strip(single)


# --- the base's contract, on a law of this file -----------------------------------------------


@njit(cache=True)
def _capped_kernel(t, q, v, ref, nominal, p, s, out, log) -> float:
    """u = −K(q − q_d); code 7 once |q_0| passes the cap (logged: |q_0|)."""
    log[0] = abs(q[0])
    if abs(q[0]) > p.cap:
        return 7.0
    for i in range(q.shape[0]):
        out[i] = -p.k * (q[i] - ref[0, i])
    s.calls = s.calls + 1.0
    return 0.0


class Capped(KernelLaw):
    name = "capped"
    Params = Params
    kernel = _capped_kernel
    logged = (("abs_q0", 1),)
    seen: list[bool] = []

    def kernel_params(self):
        return record(k=50.0, cap=1.0)

    def initial_state(self):
        return record(calls=0.0)

    def describe_failure(self, code, logged, state):
        return f"capped: |q_0| = {logged['abs_q0'][0]:.3g} passed the cap (code {code:g})"

    def compiled_law(self, reference, state):
        Capped.seen.append(state.q.flags.writeable or state.v.flags.writeable)
        return super().compiled_law(reference, state)


def test_a_nonzero_code_stops_only_its_state_with_the_laws_message(ur5):
    pair, traj, q0, _ = ur5
    ctx = ControllerContext(nominal=pair.nominal)
    q0s = np.array([q0, q0]) * 0.0
    q0s[1, 0] = 0.99  # the second state starts next to the cap and is pushed over it
    v0s = np.zeros_like(q0s)
    v0s[1, 0] = 5.0
    logs = simulate(pair.true, Capped(ctx, Params()), traj, q0=q0s, v0=v0s, duration=0.1)
    assert not logs[0].meta["diverged"]
    assert logs[1].meta["diverged"] and logs[1].meta["reason"].startswith("capped: |q_0| = 1")
    assert Capped.seen and not any(Capped.seen)  # the law was given read-only views
    ctrl = Capped(ctx, Params())
    ref = Reference(*(x[0] for x in traj.evaluate(np.zeros(1))))
    with pytest.raises(DivergenceError, match="passed the cap"):
        ctrl.compute_torque(0.0, np.full(len(q0), 2.0), np.zeros(len(q0)), ref)


def test_a_subclass_overriding_compute_torque_has_no_compiled_law(ur5):
    pair, traj, q0, _ = ur5
    base = type(_make(pair, "ctc", {}))
    halved = type("Halved", (base,), {"compute_torque": lambda self, t, q, v, ref: 0.5 * base.compute_torque(
        self, t, q, v, ref)})  # fmt: skip
    ctrl = halved(ControllerContext(nominal=pair.nominal), base.Params())
    t = np.zeros(1)
    ref = SampledReference(t, *traj.evaluate(t))
    n = len(q0)
    assert ctrl.compiled_law(ref, StateViews(np.zeros((1, n)), np.zeros((1, n)), np.zeros(1, np.int64))) is None
    assert base.has_batched_law() and not halved.has_batched_law()
    log = simulate(pair.true, ctrl, traj, q0=q0, duration=0.01)
    full = simulate(pair.true, base(ControllerContext(nominal=pair.nominal), base.Params()), traj, q0=q0, duration=0.01)
    np.testing.assert_allclose(log.u_cmd[0], 0.5 * full.u_cmd[0], rtol=1e-12)


def test_the_plugin_loads_as_a_kernel_law():
    cls = load_plugin(COMPILED)
    assert issubclass(cls, KernelLaw) and cls.has_batched_law()
