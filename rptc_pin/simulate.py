"""The closed loop: a controller against the true plant, sampled, zero-order hold, RK4.

This is the only module that touches the *true* plant. Per sample k (t_k = k·dt):

1. the controller sees (t_k, q_k, q̇_k, reference at t_k) and returns u_k;
2. u_k is clipped at the effort limits when saturation is on (the clipped fraction is logged);
3. u_k is held constant over [t_k, t_k+1) (zero-order hold) while the plant
   q̈ = ABA(q, q̇, u_k + d(t)) of the true model is integrated with ``substeps`` classical RK4
   steps; the disturbance d(t) is evaluated in continuous time at every RK4 stage.

Non-finite values, an exp(·) overflow inside the controller (:class:`DivergenceError`) or a
state beyond :data:`STATE_LIMIT` stop the run cleanly: the log keeps every sample before the
failure and its meta says ``diverged``, ``t_fail`` and the reason.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pinocchio as pin

from .controllers.base import Controller, Reference
from .disturbances import Disturbance, NoDisturbance
from .errors import DivergenceError, SimulationError
from .log import SimLog
from .trajectories import Trajectory

__all__ = ["STATE_LIMIT", "simulate"]

#: A run whose |q| [rad] or |q̇| [rad/s] exceeds this is declared diverged.
STATE_LIMIT = 1e6


def simulate(
    plant: pin.Model,
    controller: Controller,
    trajectory: Trajectory,
    *,
    q0: np.ndarray,
    v0: np.ndarray | None = None,
    duration: float = 10.0,
    dt: float = 1e-3,
    substeps: int = 1,
    disturbance: Disturbance | None = None,
    effort_limit: np.ndarray | None = None,
    meta: dict[str, Any] | None = None,
    log_internals: bool = True,
) -> SimLog:
    """Run one closed loop and return its log.

    Args:
        plant: the TRUE Pinocchio model (only the simulator sees it).
        controller: a :class:`~rptc_pin.controllers.base.Controller` built on the nominal model.
        trajectory: desired motion, n DOF.
        q0, v0: initial state, (n,) [rad], (n,) [rad/s] (v0 defaults to 0).
        duration: simulated time [s]; the log has round(duration/dt) + 1 samples.
        dt: sampling period [s] (the paper's 1 ms).
        substeps: RK4 steps per sample (≥ 1).
        disturbance: external torque d(t), default none.
        effort_limit: (n,) [N·m] saturation levels (``inf`` = none), or None for no saturation.
        meta: extra entries for the log's meta (label, robot, controller, …).
        log_internals: also log the controller's internals (e.g. χ) at every sample.

    Returns:
        The :class:`~rptc_pin.log.SimLog`; ``meta["diverged"]`` tells whether it stopped early.

    Raises:
        SimulationError: inconsistent set-up (shapes, dt, duration, substeps).
    """
    n = plant.nv
    q = np.array(q0, dtype=float).reshape(-1)
    v = np.zeros(n) if v0 is None else np.array(v0, dtype=float).reshape(-1)
    if q.shape != (n,) or v.shape != (n,):
        raise SimulationError(f"initial state needs {n} positions and {n} velocities, got {q.size} and {v.size}")
    if not (dt > 0 and math.isfinite(dt)):
        raise SimulationError(f"dt must be > 0 s, got {dt}")
    if not (duration > 0 and math.isfinite(duration)):
        raise SimulationError(f"duration must be > 0 s, got {duration}")
    if int(substeps) != substeps or substeps < 1:
        raise SimulationError(f"substeps must be an integer ≥ 1, got {substeps}")
    if trajectory.n != n:
        raise SimulationError(f"trajectory has {trajectory.n} joints, the plant {n}")
    if controller.n != n:
        raise SimulationError(f"controller is built for {controller.n} joints, the plant has {n}")
    substeps = int(substeps)
    steps = int(round(duration / dt))
    T = steps + 1
    t = np.arange(T) * dt  # (T,) [s]
    q_d, v_d, a_d = (np.ascontiguousarray(x) for x in trajectory.evaluate(t))  # (T, n) each

    disturbance = disturbance or NoDisturbance()
    has_d = not isinstance(disturbance, NoDisturbance)
    h = dt / substeps  # RK4 step [s]
    # d(t) at every RK4 stage time t_k + j·h/2, j = 0 … 2·substeps·steps: (2·substeps·steps + 1, n)
    D = disturbance.evaluate(np.arange(2 * substeps * steps + 1) * (0.5 * h), n) if has_d else None

    sat_on = effort_limit is not None and bool(np.any(np.isfinite(effort_limit)))
    lim = np.asarray(effort_limit, dtype=float) if sat_on else None

    Q = np.full((T, n), np.nan)
    V = np.full((T, n), np.nan)
    U = np.full((T, n), np.nan)
    Ucmd = np.full((T, n), np.nan)
    SAT = np.zeros((T, n), dtype=bool)
    extras: dict[str, np.ndarray] = {}

    data = plant.createData()
    aba = pin.aba
    half_h, sixth_h = 0.5 * h, h / 6.0
    controller.reset()
    fail_t: float | None = None
    reason = ""
    last = -1  # index of the last complete sample

    t0 = time.perf_counter()
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for k in range(T):
            tk = float(t[k])
            Q[k] = q
            V[k] = v
            try:
                u = controller.compute_torque(tk, q, v, Reference(q_d[k], v_d[k], a_d[k]))
            except DivergenceError as exc:
                fail_t, reason = tk, str(exc)
                break
            if not np.all(np.isfinite(u)):
                fail_t, reason = tk, f"controller returned a non-finite torque at t = {tk:.4g} s"
                break
            Ucmd[k] = u
            if sat_on:
                ua = np.clip(u, -lim, lim)
                SAT[k] = ua != u
                u = ua
            U[k] = u
            if log_internals:
                for name, val in controller.internals().items():
                    buf = extras.get(name)
                    if buf is None:
                        buf = extras[name] = np.full((T, np.size(val)), np.nan)
                    buf[k] = val
            last = k
            if k == steps:
                break
            # zero-order hold: u constant over the sample; `substeps` RK4 steps of the true plant
            base = 2 * substeps * k
            for j in range(substeps):
                if has_d:
                    i0 = base + 2 * j
                    tau1, tau2, tau3 = u + D[i0], u + D[i0 + 1], u + D[i0 + 2]
                else:
                    tau1 = tau2 = tau3 = u
                a1 = aba(plant, data, q, v, tau1)
                v2 = v + half_h * a1
                a2 = aba(plant, data, q + half_h * v, v2, tau2)
                v3 = v + half_h * a2
                a3 = aba(plant, data, q + half_h * v2, v3, tau2)
                v4 = v + h * a3
                a4 = aba(plant, data, q + h * v3, v4, tau3)
                q = q + sixth_h * (v + 2.0 * (v2 + v3) + v4)
                v = v + sixth_h * (a1 + 2.0 * (a2 + a3) + a4)
            amax = max(float(np.max(np.abs(q))), float(np.max(np.abs(v))))
            if not amax <= STATE_LIMIT:  # catches NaN too
                fail_t = float(t[k + 1])
                reason = (
                    f"state diverged at t = {fail_t:.4g} s (|q| or |q̇| = {amax:.3g} > {STATE_LIMIT:g})"
                    if math.isfinite(amax)
                    else f"state became non-finite at t = {fail_t:.4g} s"
                )
                break
    wall = time.perf_counter() - t0

    keep = last + 1
    info = dict(meta or {})
    info.update(
        {
            "controller": info.get("controller", controller.name),
            "dt": dt,
            "substeps": substeps,
            "duration": duration,
            "n": n,
            "diverged": fail_t is not None,
            "t_fail": fail_t,
            "reason": reason,
            "sim_wall_s": wall,
            "steps": max(keep - 1, 0) if fail_t is None else keep,
            "saturation": bool(sat_on),
            "effort_limit": None if lim is None else [float(x) if math.isfinite(x) else None for x in lim],
            "trajectory": trajectory.describe(),
            "disturbance": disturbance.describe(),
            "q0": q0 if isinstance(q0, list) else np.asarray(q0, dtype=float).tolist(),
            "v0": (np.zeros(n) if v0 is None else np.asarray(v0, dtype=float)).tolist(),
        }
    )
    d_log = D[: 2 * substeps * steps + 1 : 2 * substeps][:keep] if has_d else np.zeros((keep, n))
    return SimLog(
        t=t[:keep].copy(),
        q=Q[:keep],
        v=V[:keep],
        q_d=q_d[:keep].copy(),
        v_d=v_d[:keep].copy(),
        a_d=a_d[:keep].copy(),
        u=U[:keep],
        u_cmd=Ucmd[:keep],
        saturated=SAT[:keep],
        d=d_log,
        meta=info,
        extras={k_: v_[:keep] for k_, v_ in extras.items()},
    )
