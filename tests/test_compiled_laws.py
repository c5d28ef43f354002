"""The compiled laws of ctc, pd_gravity, psmc, prsc, ftsmc and pttc.

* The compiled path (``compiled_law``, what ``simulate`` takes) and the plain path (a subclass
  that overrides ``compute_torque``, run by the simulator's adapter) give the same closed loop:
  ≤ 1e-12 on every logged array (they call the same kernels, so in fact the same bits).
* A batch (B > 1, Pinocchio's batched calls, formulas that may differ in the last bits: ĝ as
  ``rnea(q, 0, 0)``, PRSC's Ĉq̇_m by polarisation) equals the B single runs to ≤ 1e-10, also
  when a state leaves the batch early (the KernelLaw laws to the bit: tests/test_kernel_laws.py).
* At given states, the compiled law's torque (one state and a batch) equals ``compute_torque``,
  whose values ``tests/test_baselines.py`` checks against the printed equations; PTTC's is
  checked here against a numpy transcription of (P1)–(P6) with the full CRBA matrix.
* :func:`~rptc_pin.controllers._kernels.min_eigenvalue` against ``numpy.linalg.eigvalsh``.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin import simulate
from rptc_pin.controllers import make_controller
from rptc_pin.controllers._kernels import min_eigenvalue
from rptc_pin.controllers.base import ControllerContext, Reference, SampledReference, StateViews
from rptc_pin.model.model_pair import make_model_pair
from rptc_pin.scenario.trajectories import make_trajectory

FRICTION = {"viscous": 0.3, "coulomb": [0.5, 0.2], "velocity_band": 0.05}
PTTC = {"Tc": 1.0, "sigma": 0.3, "inertia_scale": 1.1, "inertia_ref": 2.0, "a0": 1.0, "a1": 0.5}

# (law, params) on the paper's 2-DOF arm; the friction estimates (n = 2) only here
CASES_2DOF = [
    ("ctc", {"kp": 100.0, "kd": 20.0, "ki": 50.0}),
    ("ctc", {"kp": 100.0, "kd": 20.0, "friction_estimate": FRICTION}),
    ("pd_gravity", {"kp": 200.0, "kd": 20.0}),
    ("pd_gravity", {"kp": 200.0, "kd": 20.0, "friction_estimate": FRICTION}),
    ("psmc", {}),
    ("prsc", {}),
    ("ftsmc", {}),
    ("pttc", PTTC),
    ("pttc", {**PTTC, "friction_estimate": FRICTION}),
]
CASES_UR5 = [
    ("ctc", {"kp": 100.0, "kd": 20.0, "ki": 50.0}),
    ("pd_gravity", {"kp": 200.0, "kd": 20.0, "per_inertia": True, "samples": 20}),
    ("psmc", {}),
    ("prsc", {}),
    ("ftsmc", {}),
    ("pttc", PTTC),
]
IDS_2DOF = [law + ("-friction" if "friction_estimate" in p else "-ki" if p.get("ki") else "") for law, p in CASES_2DOF]
IDS_UR5 = [law for law, _ in CASES_UR5]
ARRAYS = ("q", "v", "u", "u_cmd")


@pytest.fixture(scope="module")
def paper(paper_robot):
    pair = make_model_pair(paper_robot, nominal_scale=0.8)
    traj = make_trajectory({"kind": "paper_exp"}, paper_robot.lower, paper_robot.upper)
    return pair, traj, np.array([0.5, 2.3]), None


@pytest.fixture(scope="module")
def ur5(ur5_robot):
    pair = make_model_pair(ur5_robot, uncertainty=0.2, seed=0)
    traj = make_trajectory({"kind": "sinusoid"}, ur5_robot.lower, ur5_robot.upper)
    return pair, traj, traj.evaluate(np.zeros(1))[0][0] + 0.1, ur5_robot.effort_limit  # PSMC needs the limits


def _controller(pair, law, params):
    return make_controller(law, ControllerContext(nominal=pair.nominal), params)


def _plain(ctrl):
    """The same controller, but of a subclass that overrides compute_torque: it has no compiled
    law, so the simulator calls it through its adapter of plain controllers."""
    base = type(ctrl)
    law = {"compute_torque": lambda self, t, q, v, ref: base.compute_torque(self, t, q, v, ref)}
    cls = type(f"Plain{base.__name__}", (base,), law)
    plain = cls.__new__(cls)
    plain.__dict__.update(ctrl.__dict__)
    return plain


def _assert_close(a, b, tol):
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        np.testing.assert_allclose(x, y, rtol=0, atol=tol, err_msg=name)
    assert set(a.extras) == set(b.extras)
    for name in b.extras:
        np.testing.assert_allclose(a.extras[name], b.extras[name], rtol=0, atol=tol, err_msg=name)
    assert a.meta["diverged"] == b.meta["diverged"] and a.meta["reason"] == b.meta["reason"]


def _closed_loops(setup, law, params, duration=0.3):
    pair, traj, q0, limit = setup
    ctrl = _controller(pair, law, params)
    assert type(ctrl).has_batched_law() and not type(_plain(ctrl)).has_batched_law()
    kw = {"duration": duration, "effort_limit": limit}
    compiled = simulate(pair.true, ctrl, traj, q0=q0, **kw)
    plain = simulate(pair.true, _plain(_controller(pair, law, params)), traj, q0=q0, **kw)
    assert not compiled.meta["diverged"]
    _assert_close(compiled, plain, 1e-12)
    rng = np.random.default_rng(5)
    q0s = q0 + rng.uniform(-0.2, 0.2, (3, len(q0)))
    v0s = rng.uniform(-0.5, 0.5, (3, len(q0)))
    batch = simulate(pair.true, _controller(pair, law, params), traj, q0=q0s, v0=v0s, num_threads=2, **kw)
    for b, log in enumerate(batch):
        single = simulate(pair.true, _controller(pair, law, params), traj, q0=q0s[b], v0=v0s[b], **kw)
        _assert_close(log, single, 1e-10)


@pytest.mark.parametrize(("law", "params"), CASES_2DOF, ids=IDS_2DOF)
def test_compiled_plain_and_batched_runs_agree_2dof(paper, law, params):
    _closed_loops(paper, law, params)


@pytest.mark.parametrize(("law", "params"), CASES_UR5, ids=IDS_UR5)
def test_compiled_plain_and_batched_runs_agree_ur5(ur5, law, params):
    _closed_loops(ur5, law, params, duration=0.2)


def _law_torques(ctrl, traj, states):
    """The compiled law of ``ctrl`` stepped over len(states) samples of ``traj`` with the given
    (B, n) positions and velocities per sample: its torques, (K, B, n)."""
    K, B, n = len(states), states[0][0].shape[0], ctrl.n
    t = np.arange(K) * 1e-3
    ref = SampledReference(t, *(np.ascontiguousarray(x) for x in traj.evaluate(t)))
    W = np.zeros((B, 4, 2 * n))  # the simulator's layout: rows of a wider array
    views = StateViews(W[:, 0, :n], W[:, 0, n:], np.arange(B, dtype=np.int64), 2)
    law = ctrl.compiled_law(ref, views)
    out = []
    for k, (Q, V) in enumerate(states):
        views.q[:], views.v[:] = Q, V
        assert law.step(k, B) == 0
        out.append(law.torque.copy())
    return np.array(out), ref


@pytest.mark.parametrize(("law", "params"), CASES_UR5, ids=IDS_UR5)
@pytest.mark.parametrize("B", [1, 4])
def test_the_compiled_law_at_given_states_is_compute_torque(ur5, law, params, B):
    pair, traj, q0, _ = ur5
    rng = np.random.default_rng(11)
    states = [(q0 + rng.uniform(-0.3, 0.3, (B, 6)), rng.uniform(-1, 1, (B, 6))) for _ in range(4)]
    U, ref = _law_torques(_controller(pair, law, params), traj, states)
    for b in range(B):
        ctrl = _controller(pair, law, params)  # one fresh controller per state: per-run state
        for k, (Q, V) in enumerate(states):
            u = ctrl.compute_torque(float(ref.t[k]), Q[b], V[b], Reference(ref.q[k], ref.v[k], ref.a[k]))
            tol = 1e-12 if B == 1 else 1e-10 * max(1.0, float(np.abs(u).max()))
            np.testing.assert_allclose(U[k, b], u, rtol=0, atol=tol, err_msg=f"sample {k}, state {b}")


def test_pttc_torque_is_the_equations_by_hand(ur5):
    """Three samples of (P1)–(P6) with numpy: latched e0, ė0 at the first, the rectangle-rule
    integral, the full symmetric CRBA matrix for the W-norms, M̂ν + n̂ from CRBA and nonLinearEffects."""
    pair, traj, q0, _ = ur5
    model, data = pair.nominal, pair.nominal.createData()
    ctrl = _controller(pair, "pttc", PTTC)
    rng = np.random.default_rng(2)
    dt, n = 1e-3, 6
    t = np.arange(3) * dt
    qd, vd, ad = traj.evaluate(t)
    lam = 80.0
    ts = PTTC["Tc"] * 0.8
    c, w_scale = PTTC["inertia_scale"], PTTC["inertia_scale"] / PTTC["inertia_ref"]
    integral, eps_prev = np.zeros(n), np.zeros(n)
    for k in range(3):
        q, v = q0 + rng.uniform(-0.2, 0.2, n), rng.uniform(-1, 1, n)
        e, ed = q - qd[k], v - vd[k]
        if k == 0:
            e0, ed0 = e, ed
        tau = t[k] / ts
        h0, h1 = 1 - 10 * tau**3 + 15 * tau**4 - 6 * tau**5, tau - 6 * tau**3 + 8 * tau**4 - 3 * tau**5
        dh0, dh1 = -30 * tau**2 + 60 * tau**3 - 30 * tau**4, 1 - 18 * tau**2 + 32 * tau**3 - 15 * tau**4
        ddh0, ddh1 = -60 * tau + 180 * tau**2 - 120 * tau**3, -36 * tau + 96 * tau**2 - 60 * tau**3
        eps = e - (h0 * e0 + ts * h1 * ed0)
        epsd = ed - (dh0 / ts * e0 + dh1 * ed0)
        if k > 0:
            integral = integral + dt * eps_prev
        eps_prev = eps
        s = epsd + 2 * lam * eps + lam**2 * integral
        nu_a = ad[k] + (ddh0 / ts**2 * e0 + ddh1 / ts * ed0) - 2 * lam * epsd - lam**2 * eps
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        norm_a, norm_s = math.sqrt(w_scale * nu_a @ M @ nu_a), math.sqrt(w_scale * s @ M @ s)
        w = (PTTC["a0"] + PTTC["a1"] * v @ v + PTTC["sigma"] * norm_a) / (1 - PTTC["sigma"]) + 1.0
        sat = s / norm_s if norm_s > w / 800.0 else 800.0 / w * s
        u = c * M @ (nu_a - w * sat) + pin.nonLinearEffects(model, data, q, v)
        got = ctrl.compute_torque(float(t[k]), q, v, Reference(qd[k], vd[k], ad[k]))
        np.testing.assert_allclose(got, u, rtol=1e-9, atol=1e-9 * np.abs(u).max())
        np.testing.assert_allclose(ctrl.internals()["s"], s, rtol=1e-9, atol=1e-12)


def test_a_ctc_batch_keeps_each_runs_integral_when_a_state_leaves(paper):
    """Row 1 leaves the batch after one sample (|q̇| beyond the state limit): the rows behind it
    move up, and the integral of the error each keeps still follows its own run."""
    pair, traj, q0, _ = paper
    params = {"kp": 100.0, "kd": 20.0, "ki": 50.0}
    q0s = np.array([q0, q0 + 0.1, q0 - 0.1, q0 + 0.2])
    v0s = np.zeros((4, 2))
    v0s[1, 0] = 3e6
    logs = simulate(pair.true, _controller(pair, "ctc", params), traj, q0=q0s, v0=v0s, duration=0.2)
    assert [log.meta["diverged"] for log in logs] == [False, True, False, False]
    for b in (0, 2, 3):
        single = simulate(pair.true, _controller(pair, "ctc", params), traj, q0=q0s[b], v0=v0s[b], duration=0.2)
        _assert_close(logs[b], single, 1e-10)


def test_psmc_overflow_ends_the_run_alike_on_both_paths(paper):
    """With p1 = 3, exp(|e|^p1) overflows for |e| > 8.9 rad: both paths stop at t = 0 with the
    same reason, one state or in a batch with a state that runs on."""
    pair, traj, q0, _ = paper
    params = {"p1": 3.0}
    far = q0 + np.array([9.5, 0.0])
    compiled = simulate(pair.true, _controller(pair, "psmc", params), traj, q0=far, duration=0.05)
    plain = simulate(pair.true, _plain(_controller(pair, "psmc", params)), traj, q0=far, duration=0.05)
    assert compiled.meta["diverged"] and compiled.meta["t_fail"] == 0.0
    e0 = np.abs(far - traj.evaluate(np.zeros(1))[0][0]).max()  # [rad]
    assert f"exp(|e|^p1) overflows (max |e| = {e0:.3g} rad)" in compiled.meta["reason"]
    assert compiled.meta["reason"] == plain.meta["reason"]
    logs = simulate(pair.true, _controller(pair, "psmc", params), traj, q0=np.array([far, q0]), duration=0.05)
    assert [log.meta["diverged"] for log in logs] == [True, False]
    _assert_close(logs[1], simulate(pair.true, _controller(pair, "psmc", params), traj, q0=q0, duration=0.05), 1e-10)


@pytest.mark.parametrize("n", [1, 2, 3, 6, 7, 12])
def test_min_eigenvalue_is_numpys(n):
    rng = np.random.default_rng(n)
    for trial in range(50):
        Qm = np.linalg.qr(rng.normal(size=(n, n)))[0]
        lam = 10.0 ** rng.uniform(-4, 1, n) if trial % 2 else rng.uniform(0.1, 3.0, n)
        A = (Qm * lam) @ Qm.T  # symmetric positive definite, condition up to 1e5
        upper = np.triu(A) + np.tril(rng.normal(size=(n, n)), -1)  # the lower triangle is not read
        got = min_eigenvalue(upper, np.empty((n + 2, n)))
        assert abs(got - np.linalg.eigvalsh(A)[0]) <= 1e-14 * np.abs(lam).max()
    assert min_eigenvalue(np.diag([3.0, 1.0, 2.0]), np.empty((5, 3))) == 1.0
