"""The closed loop: a controller against the true plant, sampled, zero-order hold, RK4.

This is the only module (with its batched twin :mod:`rptc_pin.batch`) that touches the *true*
plant. Per sample k (t_k = k·dt):

1. the controller sees (t_k, q_k, q̇_k, reference at t_k) and returns u_k;
2. u_k is clipped at the effort limits when saturation is on (the clipped fraction is logged);
3. u_k is held constant over [t_k, t_k+1) (zero-order hold) while the plant
   q̈ = ABA(q, q̇, u_k + d(t)) of the true model is integrated with ``substeps`` classical RK4
   steps; the disturbance d(t) is evaluated in continuous time at every RK4 stage.

Non-finite values, an exp(·) overflow inside the controller (:class:`DivergenceError`) or a
state beyond :data:`STATE_LIMIT` stop the run cleanly: the log keeps every sample before the
failure and its meta says ``diverged``, ``t_fail`` and the reason.

How the loop is built (``docs/performance.md`` has the measurements): one sample costs one call
of the controller's nominal dynamics and four ABA calls of the plant, ≈ 1–4 µs each from Python,
while one numpy operation on a small array costs ≈ 0.5–1 µs. So the loop calls nothing but
Pinocchio and a few compiled kernels (numba, no fast-math, i.e. IEEE arithmetic in the written
order): every buffer is allocated before the loop, the RK4 stage states live in one (4, 3n) array
whose rows are handed to ``pinocchio.aba`` as views, and each kernel does all the elementwise
work between two Pinocchio calls (stage combination, final update with the divergence check,
hold with logging and saturation). A controller may offer an optional fast path,
``controller.fast_law(q_d, v_d, a_d, q, v) -> (step, internals)``: the law bound to the sampled
reference and to the simulator's state buffers q, q̇ ((n,) C-contiguous float64 views it
rewrites in place), with ``step(k) -> u`` the torque at sample k for the state they hold and
``internals`` a dict of (T, m) arrays that ``step`` fills at row k; RPTC does (a subclass that
overrides ``compute_torque`` does not inherit it). The kernels are called through their compiled
entry points (:func:`rptc_pin._jit.entry_point`), which skip numba's per-call type dispatch.
Controllers without a fast path are called through ``compute_torque(t, q, v, ref)`` with copies
of the state, and then the loop performs exactly the floating-point operations of the plain
numpy loop it replaced.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

from ._jit import entry_point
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
    q_init, v_init = _initial_state(q0, v0, n)
    sp = _prepare(plant, controller, trajectory, duration, dt, substeps, disturbance, effort_limit)
    T, steps, substeps, h = sp.T, sp.steps, sp.substeps, sp.h

    # --- buffers, allocated once; the loop below only calls Pinocchio and compiled kernels ---
    W = np.zeros((4, 3 * n))  # RK4 stages j = 0…3, row j = [q_j | q̇_j | q̈_j]; row 0 is the state
    W[0, :n], W[0, n : 2 * n] = q_init, v_init
    q, q1, q2, q3 = (W[j, :n] for j in range(4))  # (n,) views handed to the plant's ABA
    v, v1, v2, v3 = (W[j, n : 2 * n] for j in range(4))
    X = np.full((T, 2 * n), np.nan)  # logged [q | q̇] per sample
    X[0] = W[0, : 2 * n]
    UU = np.full((T, 3 * n), np.nan)  # logged [u_cmd | u | clipped (0/1)] per sample
    # u_k + d at the RK4 stage times t_k + i·h/2 of one sample, and per RK4 step (t, t+h/2, t+h)
    TAU = np.zeros((2 * substeps + 1, n))
    taus = [(TAU[2 * j], TAU[2 * j + 1], TAU[2 * j + 2]) for j in range(substeps)]
    plain = not sp.sat_on and not sp.has_d  # then u_k itself is the torque of every RK4 stage
    extras: dict[str, np.ndarray] = {}

    controller.reset()
    law = None
    fast_law = _fast_path(controller, "fast_law")
    if fast_law is not None:  # optional fast path: the law bound to the reference and to (q, q̇)
        law, fast_extras = fast_law(sp.q_d, sp.v_d, sp.a_d, q, v)
    q_d, v_d, a_d, t, lim, D = sp.q_d, sp.v_d, sp.a_d, sp.t, sp.lim_k, sp.D_k
    data = plant.createData()
    aba = pin.aba
    # the plant's ABA runs in the WORLD convention under a fast law: that is what
    # pinocchio.abaInParallel runs, so rptc_pin.batch reproduces these runs to the last bit;
    # plain controllers keep Pinocchio's default (LOCAL), as the loop always did, because some
    # (sliding-mode laws with a hard sign) amplify a one-ulp change into a different chattering
    # pattern, and their results would move at 1e-6 or more (docs/performance.md)
    conv = pin.Convention.WORLD if law is not None else pin.Convention.LOCAL
    half_h, sixth_h = 0.5 * h, h / 6.0
    # the kernels' compiled entry points for exactly the types passed below: W, UU, X, TAU, lim
    # and D are the buffers above, u and q̈ fresh float64 (n,) vectors (rptc_pin._jit)
    vec = np.zeros(n)
    hold = entry_point(_hold, 0, vec, lim, UU, D, 0, TAU)
    first = entry_point(_rk4_first, W, vec, half_h, vec, UU, 0)
    stage = entry_point(_rk4_stage, W, vec, 0, half_h)
    final = entry_point(_rk4_final, W, vec, sixth_h, X, 0)
    plain_internals = log_internals and law is None
    fail_t: float | None = None
    reason = ""
    last = -1  # index of the last complete sample

    t0 = time.perf_counter()
    if law is not None and plain and substeps == 1:
        # the common case (RPTC without saturation and disturbance): the loop below with its
        # branches taken out, the same calls in the same order
        last, fail_t, reason = _lean_loop(
            law, aba, plant, data, conv, W, UU, X, t, steps, h, (hold, first, stage, final), (lim, D, TAU)
        )
    else:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # plain controllers
            for k in range(T):
                try:
                    if law is not None:
                        u = law(k)
                    else:  # the plain interface: copies of the state, a Reference per sample
                        u = controller.compute_torque(
                            float(t[k]), q.copy(), v.copy(), Reference(q_d[k], v_d[k], a_d[k])
                        )
                        u = _as_torque(u, n)
                except DivergenceError as exc:
                    fail_t, reason = float(t[k]), str(exc)
                    break
                # zero-order hold: check u, log u_cmd, clip, log u, and the torque of every RK4 stage
                # of this sample; without saturation or disturbance that is u itself, and the first
                # stage kernel does the checking and logging (one compiled call fewer per sample)
                if plain and k < steps:
                    ok = first(W, aba(plant, data, q, v, u, conv), half_h, u, UU, k)
                else:
                    ok = hold(k, u, lim, UU, D, 2 * substeps * k, TAU)
                if not ok:
                    fail_t = float(t[k])
                    reason = _torque_failure(fail_t)
                    break
                if plain_internals:
                    _log_internals_at(extras, controller.internals(), k, T)
                last = k
                if k == steps:
                    break
                # `substeps` classical RK4 steps of the true plant
                if plain:  # stage 0 of the sample's first RK4 step ran above, with the hold
                    stage(W, aba(plant, data, q1, v1, u, conv), 1, half_h)
                    stage(W, aba(plant, data, q2, v2, u, conv), 2, h)
                    amax = final(W, aba(plant, data, q3, v3, u, conv), sixth_h, X, k + 1)
                    more = ((u, u, u),) * (substeps - 1) if substeps > 1 else ()
                else:
                    more = taus
                for ta, tb, tc in more:  # the sample's (other) RK4 steps
                    stage(W, aba(plant, data, q, v, ta, conv), 0, half_h)
                    stage(W, aba(plant, data, q1, v1, tb, conv), 1, half_h)
                    stage(W, aba(plant, data, q2, v2, tb, conv), 2, h)
                    amax = final(W, aba(plant, data, q3, v3, tc, conv), sixth_h, X, k + 1)
                if not amax <= STATE_LIMIT:  # catches NaN too
                    fail_t = float(t[k + 1])
                    reason = _state_failure(fail_t, amax)
                    break
    wall = time.perf_counter() - t0
    if log_internals and law is not None:
        extras = dict(fast_extras)

    return _make_log(
        sp, X, UU, extras, last + 1, fail_t, reason, wall, meta, controller.name, q0, v0
    )


# --- set-up and log, shared with rptc_pin.batch ----------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Prepared:
    """What a run needs besides the state: grids, reference, disturbance and limits."""

    n: int
    steps: int
    T: int
    substeps: int
    dt: float
    duration: float
    h: float  # RK4 step [s]
    t: np.ndarray  # (T,) [s]
    q_d: np.ndarray  # (T, n), also v_d and a_d
    v_d: np.ndarray
    a_d: np.ndarray
    disturbance: Disturbance
    has_d: bool
    D_k: np.ndarray  # d at every RK4 stage time, (2·substeps·steps + 1, n), or (0, n)
    sat_on: bool
    lim: np.ndarray | None  # (n,) [N·m] when saturation is on
    lim_k: np.ndarray  # lim, or (0,)
    trajectory: Trajectory


def _initial_state(q0, v0, n: int) -> tuple[np.ndarray, np.ndarray]:
    q = np.array(q0, dtype=float).reshape(-1)
    v = np.zeros(n) if v0 is None else np.array(v0, dtype=float).reshape(-1)
    if q.shape != (n,) or v.shape != (n,):
        raise SimulationError(
            f"initial state needs {n} positions and {n} velocities, got {q.size} and {v.size}"
        )
    return q, v


def _prepare(
    plant, controller, trajectory, duration, dt, substeps, disturbance, effort_limit
) -> _Prepared:
    """Check the set-up and evaluate everything known before the loop."""
    n = plant.nv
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
    # (T, n) each
    q_d, v_d, a_d = (np.ascontiguousarray(x, dtype=np.float64) for x in trajectory.evaluate(t))

    disturbance = disturbance or NoDisturbance()
    has_d = not isinstance(disturbance, NoDisturbance)
    h = dt / substeps  # RK4 step [s]
    # d(t) at every RK4 stage time t_k + j·h/2, j = 0 … 2·substeps·steps: (2·substeps·steps + 1, n)
    D = disturbance.evaluate(np.arange(2 * substeps * steps + 1) * (0.5 * h), n) if has_d else None

    sat_on = effort_limit is not None and bool(np.any(np.isfinite(effort_limit)))
    lim = np.asarray(effort_limit, dtype=float) if sat_on else None
    return _Prepared(
        n=n,
        steps=steps,
        T=T,
        substeps=substeps,
        dt=dt,
        duration=duration,
        h=h,
        t=t,
        q_d=q_d,
        v_d=v_d,
        a_d=a_d,
        disturbance=disturbance,
        has_d=has_d,
        D_k=np.ascontiguousarray(D, dtype=np.float64) if has_d else np.empty((0, n)),
        sat_on=sat_on,
        lim=lim,
        lim_k=np.ascontiguousarray(lim) if sat_on else np.empty(0),
        trajectory=trajectory,
    )


def _fast_path(controller: Controller, name: str):
    """The controller's optional fast-path method ``name`` (``fast_law``, ``batch_law``), or None.

    Only used when ``compute_torque`` is the one of the class that defines the fast path: a
    subclass that overrides the law without its fast path gets the plain interface.
    """
    method = getattr(controller, name, None)
    if not callable(method):
        return None
    cls = type(controller)
    owner = next((c for c in cls.__mro__ if name in c.__dict__), None)
    if owner is None or cls.compute_torque is not owner.compute_torque:
        return None
    return method


def _as_torque(u, n: int) -> np.ndarray:
    """A plain controller's torque as a contiguous float (n,) array (scalars broadcast)."""
    u = np.asarray(u, dtype=np.float64)
    if u.shape != (n,) or not (u.flags.c_contiguous and u.flags.aligned):  # kernels' entry points
        u = np.ascontiguousarray(np.broadcast_to(u, (n,)))
    return u


def _log_internals_at(
    extras: dict[str, np.ndarray], values: dict[str, Any], k: int, T: int
) -> None:
    """Store a plain controller's ``internals()`` at row k of (T, m) buffers (NaN elsewhere)."""
    for name, val in values.items():
        buf = extras.get(name)
        if buf is None:
            buf = extras[name] = np.full((T, np.size(val)), np.nan)
        buf[k] = val


def _lean_loop(law, aba, plant, data, conv, W, UU, X, t, steps, h, kernels, held):
    """The loop of :func:`simulate` for a bound fast law ``law(k) -> u``, no saturation, no
    disturbance and one RK4 step per sample; returns (last complete sample, t_fail, reason).

    Per sample: u = law(k), then ABA and a stage kernel four times, the first stage kernel also
    checking and logging u, the last one updating and logging the state. The general loop makes
    exactly these calls in this case; here its per-sample branches are gone (measured on the
    2-DOF arm: docs/performance.md).
    """
    hold, first, stage, final = kernels
    n = W.shape[1] // 3
    q, q1, q2, q3 = (W[j, :n] for j in range(4))
    v, v1, v2, v3 = (W[j, n : 2 * n] for j in range(4))
    half_h, sixth_h = 0.5 * h, h / 6.0
    k = 0
    try:
        for k in range(steps):
            u = law(k)
            if not first(W, aba(plant, data, q, v, u, conv), half_h, u, UU, k):
                return k - 1, float(t[k]), _torque_failure(float(t[k]))
            stage(W, aba(plant, data, q1, v1, u, conv), 1, half_h)
            stage(W, aba(plant, data, q2, v2, u, conv), 2, h)
            amax = final(W, aba(plant, data, q3, v3, u, conv), sixth_h, X, k + 1)
            if not amax <= STATE_LIMIT:  # catches NaN too
                return k, float(t[k + 1]), _state_failure(float(t[k + 1]), amax)
        k = steps
        u = law(k)  # the last sample: its torque is logged, nothing is integrated
    except DivergenceError as exc:
        return k - 1, float(t[k]), str(exc)
    lim, D, TAU = held
    if not hold(k, u, lim, UU, D, 2 * k, TAU):
        return k - 1, float(t[k]), _torque_failure(float(t[k]))
    return k, None, ""


def _torque_failure(fail_t: float) -> str:
    """The reason of a run stopped by a non-finite controller torque."""
    return f"controller returned a non-finite torque at t = {fail_t:.4g} s"


def _state_failure(fail_t: float, amax: float) -> str:
    """The reason of a run stopped by the state check."""
    if math.isfinite(amax):
        return f"state diverged at t = {fail_t:.4g} s (|q| or |q̇| = {amax:.3g} > {STATE_LIMIT:g})"
    return f"state became non-finite at t = {fail_t:.4g} s"


def _make_log(
    sp: _Prepared,
    X: np.ndarray,
    UU: np.ndarray,
    extras: dict[str, np.ndarray],
    keep: int,
    fail_t: float | None,
    reason: str,
    wall: float,
    meta: dict[str, Any] | None,
    controller_name: str,
    q0: Any,
    v0: Any,
    copy: bool = True,
) -> SimLog:
    """The :class:`SimLog` of the first ``keep`` samples of one run.

    X holds [q | q̇] and UU [u_cmd | u | clipped] per sample, (T, 2n) and (T, 3n). With
    ``copy=False`` the log's arrays are (read-only) views of X, UU, the extras and the shared
    reference: what :mod:`rptc_pin.batch` does, whose B logs would otherwise copy the whole
    batch's buffers once more.
    """
    own = (lambda x: x.copy()) if copy else (lambda x: x)
    n = sp.n
    info = dict(meta or {})
    info.update(
        {
            "controller": info.get("controller", controller_name),
            "dt": sp.dt,
            "substeps": sp.substeps,
            "duration": sp.duration,
            "n": n,
            "diverged": fail_t is not None,
            "t_fail": fail_t,
            "reason": reason,
            "sim_wall_s": wall,
            "steps": max(keep - 1, 0) if fail_t is None else keep,
            "saturation": bool(sp.sat_on),
            "effort_limit": None
            if sp.lim is None
            else [float(x) if math.isfinite(x) else None for x in sp.lim],
            "trajectory": sp.trajectory.describe(),
            "disturbance": sp.disturbance.describe(),
            "q0": q0 if isinstance(q0, list) else np.asarray(q0, dtype=float).tolist(),
            "v0": (np.zeros(n) if v0 is None else np.asarray(v0, dtype=float)).tolist(),
        }
    )
    stride = 2 * sp.substeps
    d_log = (
        own(sp.D_k[: stride * sp.steps + 1 : stride][:keep]) if sp.has_d else np.zeros((keep, n))
    )
    return SimLog(
        t=own(sp.t[:keep]),
        q=own(X[:keep, :n]),
        v=own(X[:keep, n:]),
        q_d=own(sp.q_d[:keep]),
        v_d=own(sp.v_d[:keep]),
        a_d=own(sp.a_d[:keep]),
        u=own(UU[:keep, n : 2 * n]),
        u_cmd=own(UU[:keep, :n]),
        saturated=UU[:keep, 2 * n :] != 0.0,
        d=d_log,
        meta=info,
        extras={name: own(buf[:keep]) for name, buf in extras.items()},
    )


# --- compiled pieces of the loop (numba, no fast-math: IEEE arithmetic in the written order) ---

@njit(cache=True)
def _hold(k, u, lim, UU, D, i0, TAU) -> bool:
    """The zero-order hold of sample k: False if u is not finite, else log and fill TAU.

    UU[k] = [u_cmd | u | clipped] with u = clip(u_cmd, −lim, lim) when ``lim`` is not empty;
    TAU[i] = u + D[i0 + i] (the disturbance at the RK4 stage times) or u when D is empty.
    """
    n = u.shape[0]
    for i in range(n):
        if not math.isfinite(u[i]):
            return False
    sat = lim.shape[0] > 0
    dist = D.shape[0] > 0
    for i in range(n):
        x = u[i]
        UU[k, i] = x
        if sat:
            y = min(max(x, -lim[i]), lim[i])  # as numpy.clip
            UU[k, 2 * n + i] = 1.0 if y != x else 0.0
            x = y
        else:
            UU[k, 2 * n + i] = 0.0
        UU[k, n + i] = x
        for j in range(TAU.shape[0]):
            TAU[j, i] = x + D[i0 + j, i] if dist else x
    return True


@njit(cache=True)
def _rk4_first(W, a, c, u, UU, k) -> bool:
    """Stage 0 (:func:`_rk4_stage`) of a sample whose torque is u itself, plus the hold's check
    and log: False if u is not finite, else UU[k] = [u | u | 0]."""
    n = u.shape[0]
    for i in range(n):
        if not math.isfinite(u[i]):
            return False
        UU[k, i] = UU[k, n + i] = u[i]
        UU[k, 2 * n + i] = 0.0
    _rk4_stage(W, a, 0, c)
    return True


@njit(cache=True)
def _rk4_stage(W, a, j, c) -> None:
    """Store q̈_j = a in W[j]; state of stage j+1: q_{j+1} = q + c·q̇_j, q̇_{j+1} = q̇ + c·q̈_j."""
    n = a.shape[0]
    for i in range(n):
        W[j, 2 * n + i] = a[i]
        W[j + 1, i] = W[0, i] + c * W[j, n + i]
        W[j + 1, n + i] = W[0, n + i] + c * a[i]


@njit(cache=True)
def _rk4_final(W, a, sixth_h, X, k) -> float:
    """Last RK4 stage: the new state into W[0] and X[k]; returns max(|q|, |q̇|) (NaN if any is NaN).

    q ← q + h/6 (q̇ + 2(q̇_2 + q̇_3) + q̇_4),  q̇ ← q̇ + h/6 (q̈_1 + 2(q̈_2 + q̈_3) + q̈_4).
    """
    n = a.shape[0]
    amax = 0.0
    nan = False
    for i in range(n):
        qi, vi = W[0, i], W[0, n + i]
        qn = qi + sixth_h * (vi + 2.0 * (W[1, n + i] + W[2, n + i]) + W[3, n + i])
        vn = vi + sixth_h * (W[0, 2 * n + i] + 2.0 * (W[1, 2 * n + i] + W[2, 2 * n + i]) + a[i])
        W[0, i], W[0, n + i] = qn, vn
        X[k, i], X[k, n + i] = qn, vn
        for x in (abs(qn), abs(vn)):
            if x != x:
                nan = True
            elif x > amax:
                amax = x
    return math.nan if nan else amax
