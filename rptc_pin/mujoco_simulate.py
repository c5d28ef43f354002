"""The closed loop against the MuJoCo plant: same sampling, hold, saturation and failure handling
as :func:`rptc_pin.simulate`, and the same :class:`~rptc_pin.log.SimLog`.

Per sample k (t_k = k·dt): the controller sees (t_k, q_k, q̇_k, reference at t_k) through its
plain interface ``compute_torque``; u_k is checked, logged, clipped at the effort limits when
saturation is on, and held over [t_k, t_k+1) while :meth:`MujocoPlant.step` runs ``substeps``
MuJoCo RK4 steps of length h = dt/substeps.

One difference from the Pinocchio plant: MuJoCo holds the applied force over a whole RK4 step, so
the disturbance enters once per RK4 step, where the Pinocchio plant evaluates it at every RK4
stage time (t, t + h/2, t + h). The force held over the step is the mean those stages apply,
Simpson's (d(t) + 4 d(t + h/2) + d(t + h))/6: the same velocity increment as the Pinocchio RK4
while M(q) barely changes within the step; the position increment still differs by
h³·(d(t) − d(t + h))/12 per step, one order better than holding d(t). ``docs/engines.md``
measures what that costs.

A run stops cleanly, with ``meta["diverged"]``, ``t_fail`` and ``reason``, on a non-finite
torque, an exp(·) overflow inside the controller (:class:`DivergenceError`), a state beyond
:data:`STATE_LIMIT`, or a bad position, velocity or acceleration reported by MuJoCo.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from .controllers.base import Controller, Reference
from .disturbances import Disturbance, NoDisturbance
from .errors import DivergenceError, SimulationError
from .log import SimLog
from .mujoco_plant import MujocoPlant, simpson_hold
from .simulate import STATE_LIMIT
from .trajectories import Trajectory

__all__ = ["simulate_mujoco"]

def simulate_mujoco(
    plant: MujocoPlant,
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
    meta: dict[str, Any] | Sequence[dict[str, Any]] | None = None,
    log_internals: bool = True,
) -> SimLog | list[SimLog]:
    """Run closed loops on the MuJoCo plant; the arguments are those of :func:`rptc_pin.simulate`.

    ``q0`` (n,) runs one loop and returns its log; ``q0`` (B, n) runs B loops one after the other
    (``v0`` then (B, n) or None, ``meta`` one dict or B of them) and returns B logs. The controller
    is reset before each run.

    Returns:
        The :class:`~rptc_pin.log.SimLog` (or the list of them); ``meta["engine"]`` is
        ``"mujoco"`` and ``meta["plant_wall_s"]`` the time spent inside the plant [s].

    Raises:
        SimulationError: inconsistent set-up (shapes, dt, duration, substeps).
    """
    if np.ndim(q0) == 2:
        B = len(q0)
        metas = [meta] * B if meta is None or isinstance(meta, dict) else list(meta)
        v0s = [None] * B if v0 is None else list(np.asarray(v0, dtype=float).reshape(B, -1))
        if len(metas) != B:
            raise SimulationError(f"{B} initial states but {len(metas)} meta entries")
        kw = dict(duration=duration, dt=dt, substeps=substeps, disturbance=disturbance,
                  effort_limit=effort_limit, log_internals=log_internals)  # fmt: skip
        return [
            simulate_mujoco(plant, controller, trajectory, q0=q0[b], v0=v0s[b], meta=metas[b], **kw)
            for b in range(B)
        ]
    n = plant.n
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
    q_d, v_d, a_d = (np.asarray(x, dtype=float) for x in trajectory.evaluate(t))  # (T, n) each
    disturbance = disturbance or NoDisturbance()
    has_d = not isinstance(disturbance, NoDisturbance)
    h = dt / substeps  # RK4 step [s]
    # d at every RK4 stage time t_k + i·h/2 (the Pinocchio plant's grid), (2·substeps·steps + 1, n) [N·m];
    # held over RK4 step j: the Simpson mean (d(t) + 4 d(t + h/2) + d(t + h))/6 that step's RK4 applies
    if has_d:
        Ds = disturbance.evaluate(np.arange(2 * substeps * steps + 1) * (0.5 * h), n)
        D = simpson_hold(Ds)  # (substeps·steps, n)
        D_log = Ds[:: 2 * substeps]  # d at the sample times, (T, n)
    else:
        D = D_log = np.zeros((T, n))
    sat_on = effort_limit is not None and bool(np.any(np.isfinite(effort_limit)))
    lim = np.asarray(effort_limit, dtype=float) if sat_on else None

    X = np.full((T, 2 * n), np.nan)  # logged [q | q̇]
    X[0, :n], X[0, n:] = q, v
    U_cmd = np.full((T, n), np.nan)  # (T, n) [N·m]
    U = np.full((T, n), np.nan)
    SAT = np.zeros((T, n), dtype=bool)
    extras: dict[str, np.ndarray] = {}
    controller.reset()
    fail_t: float | None = None
    reason = ""
    last = -1
    plant_wall = 0.0
    t0 = time.perf_counter()
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for k in range(T):
            try:
                u = controller.compute_torque(float(t[k]), q.copy(), v.copy(), Reference(q_d[k], v_d[k], a_d[k]))
            except DivergenceError as exc:
                fail_t, reason = float(t[k]), str(exc)
                break
            u = np.broadcast_to(np.asarray(u, dtype=float), (n,))
            if not np.all(np.isfinite(u)):
                fail_t = float(t[k])
                reason = f"controller returned a non-finite torque at t = {fail_t:.4g} s"
                break
            U_cmd[k] = u
            if sat_on:
                u = np.clip(u, -lim, lim)
                SAT[k] = u != U_cmd[k]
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
            tau = u + D[k * substeps : (k + 1) * substeps] if has_d else np.broadcast_to(u, (substeps, n))
            s0 = time.perf_counter()
            q, v, ok = plant.step(q, v, tau, h)
            plant_wall += time.perf_counter() - s0
            amax = float(np.abs(np.concatenate((q, v))).max())  # NaN if any is NaN
            if not ok or not amax <= STATE_LIMIT:  # catches NaN too
                fail_t = float(t[k + 1])
                if not ok:
                    reason = f"MuJoCo reported a bad position, velocity or acceleration at t = {fail_t:.4g} s"
                elif math.isfinite(amax):
                    reason = f"state diverged at t = {fail_t:.4g} s (|q| or |q̇| = {amax:.3g} > {STATE_LIMIT:g})"
                else:
                    reason = f"state became non-finite at t = {fail_t:.4g} s"
                break
            X[k + 1, :n], X[k + 1, n:] = q, v
    wall = time.perf_counter() - t0
    keep = last + 1

    info = dict(meta or {})
    tc = info.get("Tc", getattr(controller, "predefined_time", None))
    info.update(
        {
            "controller": info.get("controller", controller.name),
            "engine": "mujoco",
            "dt": dt,
            "substeps": substeps,
            "duration": duration,
            "n": n,
            "diverged": fail_t is not None,
            "t_fail": fail_t,
            "reason": reason,
            "sim_wall_s": wall,
            "plant_wall_s": plant_wall,
            "steps": max(keep - 1, 0) if fail_t is None else keep,
            "saturation": bool(sat_on),
            "effort_limit": None if lim is None else [float(x) if math.isfinite(x) else None for x in lim],
            "trajectory": trajectory.describe(),
            "disturbance": disturbance.describe(),
            "q0": np.asarray(q0, dtype=float).tolist(),
            "v0": (np.zeros(n) if v0 is None else np.asarray(v0, dtype=float)).tolist(),
            "Tc": tc,
        }
    )
    return SimLog(
        t=t[:keep].copy(),
        q=X[:keep, :n].copy(),
        v=X[:keep, n:].copy(),
        q_d=q_d[:keep].copy(),
        v_d=v_d[:keep].copy(),
        a_d=a_d[:keep].copy(),
        u=U[:keep].copy(),
        u_cmd=U_cmd[:keep].copy(),
        saturated=SAT[:keep].copy(),
        d=D_log[:keep].copy(),
        meta=info,
        extras={name: buf[:keep].copy() for name, buf in extras.items()},
    )
