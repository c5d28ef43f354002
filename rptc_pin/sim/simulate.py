"""``simulate``: a controller against the true plant, one initial state or B of them.

The one entry point of the closed loop (the shape of diffrax's ``diffeqsolve``): q0 (n,) gives
one :class:`~rptc_pin.sim.log.SimLog`, q0 (B, n) a list of B, stepped together by the one loop of
:mod:`rptc_pin.sim.loop`. The sample-by-sample semantics (zero-order hold, RK4 plant,
continuous-time disturbance, divergence flags) are described there; this module checks the
set-up, samples the reference, binds the controller's law and writes the logs.

A controller with a compiled law (:meth:`~rptc_pin.controllers.base.Controller.compiled_law`)
is bound once to all B states. Any other controller is called through ``compute_torque`` with
copies of each state: given once for B > 1 states it is deep-copied per state (so that per-run
state stays per run), or the caller gives B of them. Either way a state gives the same log alone
and in a batch, to the last bit: the same kernels per row, ABA in the same convention.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from ..controllers.base import CompiledLaw, Controller, Reference, SampledReference, StateViews
from ..errors import DivergenceError, RptcError, SimulationError
from ..plant.base import STATE_LIMIT, Plant
from ..plant.disturbances import Disturbance, NoDisturbance
from ..plant.pinocchio import PinocchioPlant, load_kernels
from ..scenario.trajectories import Trajectory
from .log import SimLog, batch_buffer
from .loop import default_threads, integrate
from .sensors import Sensor

__all__ = ["STATE_LIMIT", "default_threads", "load_kernels", "simulate"]


def simulate(
    plant: pin.Model | Plant,
    controller: Controller | Sequence[Controller],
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
    num_threads: int | None = None,
    sensor: Sensor | None = None,
    sensor_seed: int | Sequence[int] = 0,
    delay_samples: int = 0,
) -> SimLog | list[SimLog]:
    """Run the closed loop from one initial state, or from B of them at once.

    Args:
        plant: the TRUE plant: a Pinocchio model (integrated by :class:`~rptc_pin.plant.pinocchio.PinocchioPlant`)
            or any :class:`~rptc_pin.plant.base.Plant`. Only the simulator sees it.
        controller: a :class:`~rptc_pin.controllers.base.Controller` built on the nominal model,
            used for every state; or B of them, one per state (called through ``compute_torque``).
        trajectory: desired motion, n DOF.
        q0: initial positions [rad], (n,) for one run or (B, n) for B runs.
        v0: initial velocities [rad/s], the shape of q0 (default 0).
        duration: simulated time [s]; each log has round(duration/dt) + 1 samples.
        dt: sampling period [s] (the paper's 1 ms).
        substeps: RK4 steps per sample (≥ 1).
        disturbance: external torque d(t), default none.
        effort_limit: (n,) [N·m] saturation levels (``inf`` = none), or None for no saturation.
        meta: extra entries for the logs' meta (label, robot, …): one dict, or B dicts.
        log_internals: also log the controller's internals (e.g. χ) at every sample.
        num_threads: threads of Pinocchio's batched calls for B > 1 (default: the usable cores).
        sensor: what the controller measures (:class:`~rptc_pin.sim.sensors.Sensor`); None or an
            ideal one: the true state. Metrics and the log's q, v stay the true state; a
            non-ideal sensor adds extras ``q_meas``, ``v_meas``.
        sensor_seed: noise seed of the sensor, one for all states or B of them (state b of a
            batch measures what a single run with seed ``sensor_seed[b]`` measures).
        delay_samples: samples d between the measurement a torque is computed from and the
            sample it is commanded at (0: over the sample that follows the measurement). With
            d > 0 the log's u_cmd[k] is the law's torque of sample k − d and the extra
            ``u_law`` the law's own torque at every sample.

    Returns:
        For q0 (n,): the :class:`~rptc_pin.sim.log.SimLog` (``meta["diverged"]`` tells whether it
        stopped early). For q0 (B, n): B logs, log b equal to the single run from state b except
        ``meta["sim_wall_s"]`` (the batch's wall time over B) and ``meta["batch"]`` (``size``,
        ``wall_s``, ``num_threads``); their arrays are read-only views of the batch's buffers.

    Raises:
        SimulationError: inconsistent set-up (shapes, dt, duration, substeps, controllers).
    """
    plant = plant if isinstance(plant, Plant) else PinocchioPlant(plant)
    n = plant.n
    Q0, V0, single = _initial_states(q0, v0, n)
    B = Q0.shape[0]
    ctrls = list(controller) if isinstance(controller, Sequence) else [controller]
    if len(ctrls) not in (1, B):
        raise SimulationError(f"{len(ctrls)} controllers for {B} initial states")
    metas = _metas(meta, B)
    _check(n, ctrls, trajectory, duration, dt, substeps)
    substeps = int(substeps)
    steps = int(round(duration / dt))
    T = steps + 1
    t = np.arange(T) * dt  # (T,) [s]
    ref = SampledReference(t, *(np.ascontiguousarray(x, dtype=np.float64) for x in trajectory.evaluate(t)))
    disturbance = disturbance or NoDisturbance()
    sat_on = effort_limit is not None and bool(np.any(np.isfinite(effort_limit)))
    lim = np.ascontiguousarray(effort_limit, dtype=np.float64) if sat_on else np.empty(0)  # (n,) [N·m]
    threads = 1 if B == 1 else max(1, int(num_threads or default_threads()))
    if isinstance(delay_samples, bool) or int(delay_samples) != delay_samples or delay_samples < 0:
        raise SimulationError(f"delay_samples must be an integer ≥ 0, got {delay_samples!r}")
    seeds = [int(sensor_seed)] * B if isinstance(sensor_seed, (int, np.integer)) else [int(s) for s in sensor_seed]
    if len(seeds) != B:
        raise SimulationError(f"{len(seeds)} sensor seeds for {B} initial states")

    # --- buffers, allocated once: per log row b and sample k ---
    X = batch_buffer(B, T, 2 * n)  # [q | q̇], (B, T, 2n)
    X[:, 0, :n], X[:, 0, n:] = Q0, V0
    UU = batch_buffer(B, T, 3 * n)  # [u_cmd | u | clipped (0/1)], (B, T, 3n)
    rows = np.arange(B, dtype=np.int64)  # log row of each running row
    run = plant.start(
        Q0, V0, dt=dt, substeps=substeps, steps=steps, disturbance=disturbance, effort_limit=lim,
        X=X, UU=UU, rows=rows, state_limit=STATE_LIMIT, num_threads=threads,
    )  # fmt: skip
    bound = None if sensor is None or sensor.ideal else sensor.bind(run.q, run.v, rows, dt=dt, T=T, seeds=seeds)
    measure, loop_delay = run.take_io(bound, int(delay_samples))  # what the plant leaves to the loop
    io_extras = dict(run.extras)
    if bound is None:  # the law reads the plant's own state buffers, through read-only views
        state = StateViews(_read_only(run.q), _read_only(run.v), rows, threads)
    else:
        state = StateViews(_read_only(bound.q), _read_only(bound.v), rows, threads)
        io_extras.update(bound.extras)

    for c in ctrls:
        c.reset()
    law = ctrls[0].compiled_law(ref, state) if len(ctrls) == 1 else None
    if law is None:
        if len(ctrls) < B:
            ctrls = ctrls + [_copy(ctrls[0]) for _ in range(B - 1)]
        law = _python_law(ctrls, ref, state, log_internals)
    delay = None
    if loop_delay:  # the law's own torques, the commands delayed
        io_extras["u_law"] = batch_buffer(B, T, n)
        delay = (loop_delay, io_extras["u_law"])
    res = integrate(law, run, t=t, X=X, rows=rows, state_limit=STATE_LIMIT, measure=measure, delay=delay)

    common = {
        "dt": dt,
        "substeps": substeps,
        "duration": duration,
        "n": n,
        "saturation": sat_on,
        "effort_limit": None if not sat_on else [float(x) if math.isfinite(x) else None for x in lim],
        "trajectory": trajectory.describe(),
        "disturbance": disturbance.describe(),
        "plant": plant.describe(),
    }
    if bound is not None:
        common["sensor"] = sensor.describe()
    if delay_samples:
        common["delay_samples"] = int(delay_samples)
    logs = []
    for b in range(B):
        c = ctrls[b] if len(ctrls) == B else ctrls[0]
        keep = int(res.last[b]) + 1
        fail_t = res.t_fail[b]
        info = dict(metas[b])
        info.update(common)
        info.update(
            {
                "controller": info.get("controller", c.name),
                "Tc": c.predefined_time,
                "diverged": fail_t is not None,
                "t_fail": fail_t,
                "reason": res.reason[b],
                "sim_wall_s": res.wall if single else res.wall / B,
                "steps": max(keep - 1, 0) if fail_t is None else keep,
                "q0": Q0[b].tolist(),
                "v0": V0[b].tolist(),
            }
        )
        if bound is not None:
            info["sensor_seed"] = seeds[b]
        if not single:
            info["batch"] = {"size": B, "wall_s": res.wall, "num_threads": threads}
        extras = {name: buf[b] for name, buf in law.internals.items()} if log_internals else {}
        extras.update({name: buf[b] for name, buf in io_extras.items()})
        logs.append(_log(ref, X[b], UU[b], run.d, extras, keep, info, n, copy=single))
    return logs[0] if single else logs


def _initial_states(q0, v0, n: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """(B, n) initial positions and velocities, and whether q0 was one state."""
    Q = np.array(q0, dtype=float)
    single = Q.ndim <= 1
    if single:
        Q = Q.reshape(1, -1)
        V = np.zeros((1, n)) if v0 is None else np.array(v0, dtype=float).reshape(1, -1)
        if Q.shape != (1, n) or V.shape != (1, n):
            raise SimulationError(f"initial state needs {n} positions and {n} velocities, got {Q.size} and {V.size}")
        return Q, V, True
    if Q.ndim != 2 or Q.shape[1] != n or Q.shape[0] < 1:
        raise SimulationError(f"q0 must be ({n},) or (B, {n}) with B ≥ 1, got shape {Q.shape}")
    V = np.zeros(Q.shape) if v0 is None else np.array(v0, dtype=float)
    if V.shape != Q.shape:
        raise SimulationError(f"v0 must be {Q.shape} like q0, got shape {V.shape}")
    return Q, V, False


def _metas(meta, B: int) -> list[dict[str, Any]]:
    if meta is None or isinstance(meta, dict):
        return [dict(meta or {}) for _ in range(B)]
    metas = [dict(m) for m in meta]
    if len(metas) != B:
        raise SimulationError(f"{len(metas)} meta dicts for {B} initial states")
    return metas


def _check(n: int, ctrls: list[Controller], trajectory: Trajectory, duration, dt, substeps) -> None:
    """Check the set-up: sampling, substeps, and that everything has the plant's n DOF."""
    if not (dt > 0 and math.isfinite(dt)):
        raise SimulationError(f"dt must be > 0 s, got {dt}")
    if not (duration > 0 and math.isfinite(duration)):
        raise SimulationError(f"duration must be > 0 s, got {duration}")
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise SimulationError(f"substeps must be an integer ≥ 1, got {substeps}")
    if trajectory.n != n:
        raise SimulationError(f"trajectory has {trajectory.n} joints, the plant {n}")
    for c in ctrls:
        if not isinstance(c, Controller):
            raise SimulationError(f"a controller must be a rptc_pin Controller, got {type(c).__name__}")
        if c.n != n:
            raise SimulationError(f"controller is built for {c.n} joints, the plant has {n}")


def _copy(controller: Controller) -> Controller:
    """An independent instance of a plain controller for one more state of a batch."""
    try:
        return copy.deepcopy(controller)
    except Exception as exc:  # noqa: BLE001 - any reason a controller cannot be copied
        raise SimulationError(
            f"controller {controller.name!r} has no compiled law and cannot be copied for a batch "
            f"({type(exc).__name__}: {exc}): give one controller per initial state"
        ) from None


def _read_only(x: np.ndarray) -> np.ndarray:
    """A read-only view of ``x`` (the same memory: the owner's writes show through)."""
    view = x.view()
    view.setflags(write=False)
    return view


def _python_law(ctrls: list[Controller], ref: SampledReference, state: StateViews, log_internals: bool) -> CompiledLaw:
    """The law of B plain controllers, one per log row, called through ``compute_torque`` with
    copies of each running state (and a fresh :class:`Reference` per call)."""
    Q, V, rows = state.q, state.v, state.rows
    B, n = Q.shape
    T = len(ref.t)
    U = np.zeros((B, n))  # [N·m], running row i in row i
    errors: list[DivergenceError | None] = [None] * B  # per running row, of the last step
    internals: dict[str, np.ndarray] = {}  # name → (B, T, m), created on first sight
    t, q_d, v_d, a_d = ref

    def step(k: int, m: int) -> int:
        tk = float(t[k])
        failed = 0
        for i in range(m):
            c = ctrls[rows[i]]
            errors[i] = None
            try:
                u = c.compute_torque(tk, Q[i].copy(), V[i].copy(), Reference(q_d[k], v_d[k], a_d[k]))
            except DivergenceError as exc:
                errors[i] = exc
                failed += 1
                continue
            except RptcError:
                raise
            except (Exception, SystemExit) as exc:  # a plug-in's own bug (or sys.exit): one line, the exception, t
                raise SimulationError(
                    f"controller {c.name!r} raised {type(exc).__name__} at t = {tk:g} s: {' '.join(str(exc).split())}"
                ) from exc
            U[i] = _as_torque(u, n, c.name)
            if log_internals:
                for name, val in c.internals().items():
                    buf = internals.get(name)
                    if buf is None:
                        buf = internals[name] = batch_buffer(B, T, np.size(val))
                    buf[rows[i], k] = val
        return failed

    return CompiledLaw(step=step, torque=U, failure=errors.__getitem__, internals=internals)


def _as_torque(u: Any, n: int, who: str) -> np.ndarray:
    """A plain controller's torque as (n,) floats (a scalar broadcasts)."""
    try:
        u = np.asarray(u, dtype=np.float64)
    except (TypeError, ValueError):
        raise SimulationError(
            f"controller {who!r} returned {type(u).__name__} {u!r:.60}, not a torque of numbers"
        ) from None
    if u.shape != (n,):
        try:
            u = np.broadcast_to(u, (n,))
        except ValueError:
            raise SimulationError(f"controller {who!r} returned a torque of shape {u.shape}, expected ({n},)") from None
    return u


def _log(ref, X, UU, d, extras, keep: int, meta: dict[str, Any], n: int, *, copy: bool) -> SimLog:
    """The :class:`SimLog` of the first ``keep`` samples of one run from its rows of the batch's
    buffers (X: (T, 2n) [q | q̇]; UU: (T, 3n) [u_cmd | u | clipped]); ``copy=False`` keeps
    (read-only) views of them, which the B logs of a batch share instead of copying."""
    own = (lambda x: x.copy()) if copy else (lambda x: x)
    return SimLog(
        t=own(ref.t[:keep]),
        q=own(X[:keep, :n]),
        v=own(X[:keep, n:]),
        q_d=own(ref.q[:keep]),
        v_d=own(ref.v[:keep]),
        a_d=own(ref.a[:keep]),
        u=own(UU[:keep, n : 2 * n]),
        u_cmd=own(UU[:keep, :n]),
        saturated=UU[:keep, 2 * n :] != 0.0,
        d=own(d[:keep]),
        meta=meta,
        extras={name: own(buf[:keep]) for name, buf in extras.items()},
    )
