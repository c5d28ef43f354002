"""The alternative to the compiled kernels, measured: the best numpy-only loop we could write.

    python benchmarks/numpy_loop.py

Not used by rptc-pin. Same closed loop as :func:`rptc_pin.simulate` for RPTC (RK4,
zero-order hold, saturation as in the benchmark scenarios, no disturbance; q, q̇, u logged), but
every piece of elementwise work is numpy on preallocated buffers with ``out=`` (no allocation
beyond what Pinocchio returns): the RK4 stage states are rows of one (4, 3n) array
[q_j | q̇_j | q̈_j], so a stage is one multiply-add on the stacked [q | q̇] and the final update
one ``dot``. It prints µs per step of this loop, of the real simulator and the floor, all in the
same process. Results agree with the simulator to rounding (the final ``dot`` sums in another
order), which is checked over the first 0.1 s.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_step import floor_us, scenario  # noqa: E402

from rptc_pin import simulate  # noqa: E402
from rptc_pin.controllers import ControllerContext, make_controller  # noqa: E402
from rptc_pin.scenario.runner import initial_state  # noqa: E402


def numpy_loop(plant, ctrl, q_d, v_d, a_d, q0, v0, dt, lim=None):
    """RPTC (smooth sign) + RK4 in numpy only, u clipped at ±lim if given; (Q, U, µs/step)."""
    n = plant.nv
    T = len(q_d)
    M0, alpha, r, Tc, a0, a1 = ctrl.M0, ctrl.alpha, ctrl.r, ctrl.Tc, ctrl.a0, ctrl.a1
    sigma, hk, g = ctrl.sigma, ctrl.half_kappa, ctrl.u_r1_gain
    lam, lam_alpha = ctrl.lam, ctrl.lam * ctrl.alpha
    M0a = -M0 * a_d  # −M0 q̈_d, (T, n)
    model, mdata, zero = ctrl.context.nominal, ctrl.context.nominal.createData(), np.zeros(n)
    data = plant.createData()
    W = np.zeros((4, 3 * n))
    W[0, :n], W[0, n : 2 * n] = q0, v0
    X = [W[j, : 2 * n] for j in range(4)]  # stacked [q | q̇] of each stage
    K = [W[j, n:] for j in range(4)]  # stacked [q̇ | q̈]
    qs = [W[j, :n] for j in range(4)]
    vs = [W[j, n : 2 * n] for j in range(4)]
    acc = [W[j, 2 * n :] for j in range(4)]
    wts = np.array([1.0, 2.0, 2.0, 1.0]) * dt / 6.0
    Kall = W[:, n:]
    upd = np.empty(2 * n)
    e, ed, ae, pe, chi, sg, eta, ur0, u, t1 = (np.empty(n) for _ in range(10))
    Q, U = np.empty((T, n)), np.empty((T, n))
    hh, aba, rnea = 0.5 * dt, pin.aba, pin.rnea
    t0 = time.perf_counter()
    for k in range(T):
        q, v = qs[0], vs[0]
        Q[k] = q
        np.subtract(q, q_d[k], out=e)  # (5)
        np.subtract(v, v_d[k], out=ed)
        np.subtract(M0a[k], rnea(model, mdata, q, v, zero), out=eta)  # (20)
        np.abs(e, out=ae)
        np.power(ae, alpha - 1.0, out=pe)
        np.multiply(pe, ae, out=t1)
        np.copysign(t1, e, out=t1)
        np.multiply(lam, t1, out=chi)
        np.add(chi, ed, out=chi)  # (21)
        np.multiply(chi, hk, out=sg)
        np.tanh(sg, out=sg)  # (33)
        s = float(np.abs(chi).sum() + 0.5 * e.dot(e))
        reach = np.exp(s ** (r - 1.0)) / ((r - 1.0) * Tc)
        np.multiply(lam_alpha, pe, out=ur0)
        np.multiply(ur0, ed, out=ur0)
        np.multiply(sg, float(ed.dot(e)) + reach, out=t1)
        np.add(ur0, t1, out=ur0)
        np.multiply(ur0, -M0, out=ur0)  # (23)
        np.subtract(ur0, eta, out=t1)
        w = (a0 + a1 * float(v.dot(v)) + sigma * float(np.sqrt(t1.dot(t1)))) / (1.0 - sigma)  # (25)
        np.subtract(ur0, eta, out=u)
        np.multiply(sg, g * w, out=t1)
        np.subtract(u, t1, out=u)  # (22), (24)
        if lim is not None:
            np.clip(u, -lim, lim, out=u)
        U[k] = u
        if k == T - 1:
            break
        acc[0][:] = aba(plant, data, q, v, u)
        np.multiply(K[0], hh, out=X[1])
        np.add(X[1], X[0], out=X[1])
        acc[1][:] = aba(plant, data, qs[1], vs[1], u)
        np.multiply(K[1], hh, out=X[2])
        np.add(X[2], X[0], out=X[2])
        acc[2][:] = aba(plant, data, qs[2], vs[2], u)
        np.multiply(K[2], dt, out=X[3])
        np.add(X[3], X[0], out=X[3])
        acc[3][:] = aba(plant, data, qs[3], vs[3], u)
        np.dot(wts, Kall, out=upd)
        np.add(X[0], upd, out=X[0])
    return Q, U, (time.perf_counter() - t0) / (T - 1) * 1e6


def main() -> int:
    print(f"{'robot':12s} {'numpy loop':>10s} {'simulator':>10s} {'floor':>7s}   µs per step")
    for name in ("paper_2dof", "ur5", "panda"):
        cfg, sc = scenario(name, 2.0)
        run = cfg.runs[0]
        ctx = ControllerContext(nominal=sc.pair.nominal, bounds=sc.bounds)
        q0, v0 = initial_state(run, sc)
        t = np.arange(int(round(cfg.duration / cfg.dt)) + 1) * cfg.dt
        q_d, v_d, a_d = sc.trajectory.evaluate(t)
        res = {"numpy": [], "sim": [], "floor": []}
        for _ in range(5):
            ctrl = make_controller("rptc", ctx, run.params)
            lim = sc.effort_limit
            Q, U, us = numpy_loop(sc.pair.true, ctrl, q_d, v_d, a_d, q0, v0, cfg.dt, lim)
            res["numpy"].append(us)
            log = simulate(
                sc.pair.true,
                make_controller("rptc", ctx, run.params),
                sc.trajectory,
                q0=q0,
                v0=v0,
                duration=cfg.duration,
                dt=cfg.dt,
                effort_limit=sc.effort_limit,
            )
            res["sim"].append(log.meta["sim_wall_s"] / log.meta["steps"] * 1e6)
            res["floor"].append(floor_us(sc))
        # same loop: equal to rounding over the first 0.1 s (the saturated arms chatter, so
        # rounding differences grow later on)
        assert np.allclose(Q[:100], log.q[:100], rtol=0, atol=1e-8)
        assert np.allclose(U[:100], log.u[:100], rtol=1e-6, atol=1e-6)
        med = {k: float(np.median(v)) for k, v in res.items()}
        print(f"{name:12s} {med['numpy']:10.1f} {med['sim']:10.1f} {med['floor']:7.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
