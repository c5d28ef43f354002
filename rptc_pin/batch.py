"""Batched closed loops: B initial states of one run stepped together.

Everything but the initial state is shared (plant, controller parameters, reference,
disturbance, limits), so each sample k is, for the whole batch at once:

1. the controller's batched law (RPTC: :meth:`~rptc_pin.controllers.rptc.RPTC.batch_law`, one
   ``pinocchio.rneaInParallel`` for C0 q̇ + g0 of every sample, then the compiled law row by row);
2. the zero-order hold, saturation and logging of every sample (one compiled kernel);
3. the RK4 stages: one ``pinocchio.abaInParallel`` per stage on a ``ModelPool`` of the true plant
   (OpenMP threads, ``num_threads``), and one compiled kernel for the stage combination.

Each sample goes through the same floating-point operations as :func:`rptc_pin.simulate.simulate`
(the same compiled kernels applied per row; ``abaInParallel`` runs ABA in the WORLD convention,
as the single run does under a fast law; ``rneaInParallel`` is ``rnea``, as RPTC's single law),
so a batched run reproduces the single runs to the last bit (``tests/test_batch.py``). A sample
that diverges is flagged exactly as in a single run and dropped from the batch; the others go on.

Controllers without a batched law (given as one instance per sample) are run one after the
other through :func:`~rptc_pin.simulate.simulate`: the same results, no speed-up.

Pinocchio's batched calls take (n, B) column-major arrays: the (B, n) C-ordered arrays used here
are passed as their transposes, which are exactly that, without a copy.

Memory: the logs of a batch hold B·T·5n doubles plus the controller's internals (RPTC: n + 1
more); split long, wide sweeps into several batches. The B logs returned are read-only views
of these buffers (no copy): keeping any one of them keeps the whole batch's buffers alive.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

from .controllers.base import Controller
from .disturbances import Disturbance
from .errors import SimulationError
from .log import SimLog, batch_buffer
from .simulate import (
    STATE_LIMIT,
    _fast_path,
    _hold,
    _make_log,
    _prepare,
    _rk4_final,
    _rk4_stage,
    _state_failure,
    simulate,
)
from .trajectories import Trajectory

__all__ = ["default_threads", "run_batch", "simulate_batch"]


def default_threads() -> int:
    """The cores this process may use (what ``num_threads=None`` means)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def simulate_batch(
    plant: pin.Model,
    controllers: Controller | Sequence[Controller],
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
) -> list[SimLog]:
    """Run B closed loops that differ only in their initial state; one log per sample.

    Args:
        plant: the TRUE Pinocchio model.
        controllers: one controller with a batched law (``batch_law``, e.g. RPTC), used for every
            sample; or B controllers, one per sample, which are simply run one after the other
            through :func:`~rptc_pin.simulate.simulate` (the fallback for plain controllers).
        trajectory: desired motion, n DOF.
        q0, v0: initial states, (B, n) [rad] and (B, n) [rad/s] (v0 defaults to 0).
        duration, dt, substeps, disturbance, effort_limit, log_internals: as in
            :func:`rptc_pin.simulate.simulate`.
        meta: extra meta entries, shared (a dict) or per sample (B dicts).
        num_threads: threads of Pinocchio's batched calls; default :func:`default_threads`.

    Returns:
        B :class:`~rptc_pin.log.SimLog`, each equal to what :func:`~rptc_pin.simulate.simulate`
        returns for that initial state, except ``meta["sim_wall_s"]`` (here the batch's wall
        time divided by B) and ``meta["batch"]`` (``size``, ``wall_s``, ``num_threads``).

    Raises:
        SimulationError: inconsistent set-up.
    """
    n = plant.nv
    Q0 = np.array(q0, dtype=float)
    if Q0.ndim != 2 or Q0.shape[1] != n or Q0.shape[0] < 1:
        raise SimulationError(f"q0 must be (B, {n}) with B ≥ 1, got shape {Q0.shape}")
    B = Q0.shape[0]
    V0 = np.zeros((B, n)) if v0 is None else np.array(v0, dtype=float)
    if V0.shape != (B, n):
        raise SimulationError(f"v0 must be ({B}, {n}) like q0, got shape {V0.shape}")
    if meta is None or isinstance(meta, dict):
        metas = [dict(meta or {}) for _ in range(B)]
    else:
        metas = [dict(m) for m in meta]
    if len(metas) != B:
        raise SimulationError(f"{len(metas)} meta dicts for {B} initial states")
    common = dict(
        duration=duration,
        dt=dt,
        substeps=substeps,
        disturbance=disturbance,
        effort_limit=effort_limit,
        log_internals=log_internals,
    )
    if isinstance(controllers, Sequence):  # plain controllers: one single run each
        ctrls = list(controllers)
        if len(ctrls) != B:
            raise SimulationError(f"{len(ctrls)} controllers for {B} initial states")
        t0 = time.perf_counter()
        logs = [
            simulate(plant, c, trajectory, q0=Q0[b], v0=V0[b], meta=metas[b], **common)
            for b, c in enumerate(ctrls)
        ]
        wall = time.perf_counter() - t0
        for log in logs:
            log.meta["batch"] = {"size": B, "wall_s": wall, "num_threads": 1}
        return logs
    if _fast_path(controllers, "batch_law") is None:
        raise SimulationError(
            f"controller {controllers.name!r} has no batched law: give one per sample"
        )
    threads = max(1, int(num_threads or default_threads()))
    return _run_batched(plant, controllers, trajectory, Q0, V0, metas, threads, **common)


def _run_batched(
    plant, ctrl, trajectory, Q0, V0, metas, threads, *, log_internals, **setup
) -> list[SimLog]:
    """The batched loop proper (see the module docstring)."""
    B, n = Q0.shape
    sp = _prepare(plant, ctrl, trajectory, **setup)
    T, steps, substeps, h, t = sp.T, sp.steps, sp.substeps, sp.h, sp.t

    # --- buffers: sample b of the running set is row b; rows[b] is its log row (0 … B−1) ---
    WB = np.zeros((B, 4, 3 * n))  # per sample, the (4, 3n) RK4 stage rows of simulate()
    WB[:, 0, :n], WB[:, 0, n : 2 * n] = Q0, V0
    X = batch_buffer(B, T, 2 * n)  # logged [q | q̇], (B, T, 2n) view of time-major memory
    X[:, 0] = WB[:, 0, : 2 * n]
    UU = batch_buffer(B, T, 3 * n)  # logged [u_cmd | u | clipped], (B, T, 3n), as X
    TAU = np.zeros((2 * substeps + 1, B, n))  # stage torques, one (B, n) slab per stage time
    A = np.zeros((B, n))  # q̈ of one stage
    amax, ok = np.zeros(B), np.zeros(B, dtype=bool)
    rows = np.arange(B, dtype=np.int64)

    _load_batch_kernels()
    ctrl.reset()
    law, law_extras = ctrl.batch_law(sp.q_d, sp.v_d, sp.a_d, B, threads)
    pool = pin.ModelPool(plant, threads)
    aba_par = pin.abaInParallel  # ABA in the WORLD convention, as simulate() under a fast law
    half_h, sixth_h = 0.5 * h, h / 6.0
    fail_t: list[float | None] = [None] * B
    reason = [""] * B
    last = np.full(B, -1)

    def views(m: int) -> tuple:
        """Views of the buffers on the m running rows, made once per change of m: the (n, m)
        column-major q, q̇ of each RK4 stage and torques of each stage time for the batched
        ABA, the (m, n) q̈ and its transpose, the state (q, q̇), and the per-row flags."""
        stages = [(WB[:m, j, :n].T, WB[:m, j, n : 2 * n].T) for j in range(4)]
        taus = [TAU[i, :m].T for i in range(2 * substeps + 1)]
        a = A[:m]
        return stages, taus, a, a.T, WB[:m, 0, :n], WB[:m, 0, n : 2 * n], ok[:m], amax[:m]

    m = B
    (qv0, qv1, qv2, qv3), tau, a, aT, Qk, Vk, ok_m, amax_m = views(m)
    t0 = time.perf_counter()
    for k in range(T):
        dead: list[int] = []  # running rows that fail at this sample
        U, failed = law(k, Qk, Vk, rows)
        for i, exc in failed:
            fail_t[rows[i]], reason[rows[i]] = float(t[k]), str(exc)
            dead.append(i)
        if _hold_batch(k, U, sp.lim_k, UU, rows, sp.D_k, 2 * substeps * k, TAU, ok_m):
            for i in np.flatnonzero(~ok_m):
                if fail_t[rows[i]] is None:
                    fail_t[rows[i]] = float(t[k])
                    reason[rows[i]] = f"controller returned a non-finite torque at t = {t[k]:.4g} s"
                    dead.append(int(i))
        if dead:
            last[rows[dead]] = k - 1
            m = _drop(dead, m, rows, WB, TAU)
            if m == 0:
                break
            (qv0, qv1, qv2, qv3), tau, a, aT, Qk, Vk, ok_m, amax_m = views(m)
        if k == steps:
            last[rows[:m]] = k
            break
        for j in range(substeps):
            i0 = 2 * j
            aba_par(threads, pool, *qv0, tau[i0], aT)
            _stage_batch(WB, a, 0, half_h)
            aba_par(threads, pool, *qv1, tau[i0 + 1], aT)
            _stage_batch(WB, a, 1, half_h)
            aba_par(threads, pool, *qv2, tau[i0 + 1], aT)
            _stage_batch(WB, a, 2, h)
            aba_par(threads, pool, *qv3, tau[i0 + 2], aT)
            beyond = _final_batch(WB, a, sixth_h, X, rows, k + 1, amax_m)
        if beyond:
            bad = np.flatnonzero(~(amax_m <= STATE_LIMIT))  # catches NaN too
            for i in bad:
                fail_t[rows[i]] = float(t[k + 1])
                reason[rows[i]] = _state_failure(float(t[k + 1]), float(amax_m[i]))
            last[rows[bad]] = k
            m = _drop([int(i) for i in bad], m, rows, WB, TAU)
            if m == 0:
                break
            (qv0, qv1, qv2, qv3), tau, a, aT, Qk, Vk, ok_m, amax_m = views(m)
    wall = time.perf_counter() - t0

    logs = []
    for b in range(B):
        extras = {name: buf[b] for name, buf in law_extras.items()} if log_internals else {}
        info = dict(metas[b], batch={"size": B, "wall_s": wall, "num_threads": threads})
        keep = int(last[b]) + 1
        logs.append(
            _make_log(
                sp,
                X[b],
                UU[b],
                extras,
                keep,
                fail_t[b],
                reason[b],
                wall / B,
                info,
                ctrl.name,
                Q0[b],
                V0[b],
                copy=False,  # views of the batch's buffers (read-only), no second copy
            )
        )
    return logs


def _drop(dead: list[int], m: int, rows: np.ndarray, WB: np.ndarray, TAU: np.ndarray) -> int:
    """Remove the running rows ``dead``: compact rows, the stage states WB and the stage torques
    TAU (already filled for this sample) in place; returns the new number of running rows."""
    keep = np.setdiff1d(np.arange(m), np.asarray(dead, dtype=np.int64))
    mk = len(keep)
    rows[:mk] = rows[keep]
    WB[:mk] = WB[keep]
    TAU[:, :mk] = TAU[:, keep]
    return mk


def run_batch(
    cfg,
    run,
    sc,
    *,
    q0s: np.ndarray,
    v0s: np.ndarray | None = None,
    labels: Sequence[str] | None = None,
    duration: float | None = None,
    num_threads: int | None = None,
) -> list[SimLog]:
    """:func:`rptc_pin.runner.run_one` for B initial states of one run, stepped together.

    Args:
        cfg: the :class:`~rptc_pin.config.Config`.
        run: the :class:`~rptc_pin.config.RunSpec` (controller and parameters).
        sc: the :class:`~rptc_pin.runner.Scenario` of the robot.
        q0s, v0s: initial states, (B, n) [rad] and (B, n) [rad/s] (v0s defaults to the run's v0).
        labels: one label per sample (default ``<run label>-<b>``).
        duration: overrides ``cfg.duration``.
        num_threads: threads of Pinocchio's batched calls (default: the usable cores).

    Returns:
        B logs with the meta of ``run_one`` (plus ``meta["batch"]``); sample b equals
        ``run_one(cfg, run, sc, label=labels[b], q0=q0s[b], v0=v0s[b], duration=duration)``.
    """
    from .controllers import make_controller
    from .runner import build_controller, initial_state, simulation_settings

    Q0 = np.atleast_2d(np.asarray(q0s, dtype=float))
    B = Q0.shape[0]
    if v0s is None:
        V0 = np.tile(initial_state(run, sc)[1], (B, 1))
    else:
        V0 = np.atleast_2d(np.asarray(v0s, dtype=float))
    labels = list(labels) if labels is not None else [f"{run.label}-{b}" for b in range(B)]
    if len(labels) != B:
        raise SimulationError(f"{len(labels)} labels for {B} initial states")
    first, base = build_controller(run, sc)  # exactly what run_one builds
    if _fast_path(first, "batch_law") is not None:
        controllers: Controller | list[Controller] = first
    else:
        ctx, params = first.context, run.params_for(sc.robot.name)
        controllers = [first] + [make_controller(run.controller, ctx, params) for _ in range(B - 1)]
    metas = [{"label": lab, **base} for lab in labels]
    return simulate_batch(
        sc.pair.true, controllers, sc.trajectory, q0=Q0, v0=V0, meta=metas,
        num_threads=num_threads, **simulation_settings(cfg, sc, duration),
    )  # fmt: skip


# --- the kernels of rptc_pin.simulate, row by row ---------------------------------------------

_loaded = False


def _load_batch_kernels() -> None:
    """Compile or load the batched kernels outside the timed loop."""
    global _loaded
    if _loaded:
        return
    # the logs are time-major views (rptc_pin.log.batch_buffer): numba types them as C-ordered
    # for B = 1 and as strided ("A") arrays for B ≥ 2 and T ≥ 2, two compiled variants: warm both
    for B in (1, 2):
        WB, A, X, UU = np.zeros((B, 4, 3)), np.zeros((B, 1)), batch_buffer(B, 2, 2), batch_buffer(B, 2, 3)
        rows, out, ok = np.zeros(B, dtype=np.int64), np.zeros(B), np.zeros(B, dtype=bool)
        TAU = np.zeros((3, B, 1))
        _hold_batch(0, A, np.ones(1), UU, rows, np.zeros((3, 1)), 0, TAU, ok)
        _hold_batch(0, A, np.empty(0), UU, rows, np.empty((0, 1)), 0, TAU, ok)
        _stage_batch(WB, A, 0, 0.5)
        _final_batch(WB, A, 1.0 / 6.0, X, rows, 1, out)
    _loaded = True


@njit(cache=True)
def _hold_batch(k, U, lim, UU, rows, D, i0, TAU, ok) -> int:
    """:func:`rptc_pin.simulate._hold` for every running row b (TAU is (2·substeps + 1, B, n));
    returns the number of rows whose torque is not finite."""
    bad = 0
    for b in range(U.shape[0]):
        ok[b] = _hold(k, U[b], lim, UU[rows[b]], D, i0, TAU[:, b])
        if not ok[b]:
            bad += 1
    return bad


@njit(cache=True)
def _stage_batch(WB, A, j, c) -> None:
    """:func:`rptc_pin.simulate._rk4_stage` for every running row b (A is (m, n))."""
    for b in range(A.shape[0]):
        _rk4_stage(WB[b], A[b], j, c)


@njit(cache=True)
def _final_batch(WB, A, sixth_h, X, rows, k, amax) -> int:
    """:func:`rptc_pin.simulate._rk4_final` for every running row b; max(|q|, |q̇|) into amax[b];
    returns the number of rows beyond STATE_LIMIT (or NaN)."""
    beyond = 0
    for b in range(A.shape[0]):
        amax[b] = _rk4_final(WB[b], A[b], sixth_h, X[rows[b]], k)
        if not amax[b] <= STATE_LIMIT:
            beyond += 1
    return beyond
