"""The one closed loop: B ≥ 1 states, zero-order hold, and the plant behind a small seam.

Per sample k (t_k = k·dt), for every running state at once:

1. the law gives the torques u_k of all running states (:class:`~rptc_pin.controllers.base.CompiledLaw`,
   compiled or the simulator's adapter of plain controllers);
2. the hold (:func:`_hold`) checks them, logs u_cmd, clips them at the effort limits when
   saturation is on, logs u and the clipped flags, and hands u to the plant;
3. the plant advances every running state from t_k to t_k+1 under its held u
   (:meth:`PlantRun.stepper`) and logs the new state.

A state whose law cannot be evaluated (:class:`~rptc_pin.errors.DivergenceError`), whose torque
is not finite, or whose |q| or |q̇| passes :data:`STATE_LIMIT` (or turns NaN) stops there: its
log keeps every sample before the failure, the others go on (its row is removed, the rows behind
it move up; ``rows[i]`` always names the log row of running row i).

**The plant seam.** :class:`Plant` is what the simulator needs of the true plant: start B
states, advance the running ones over one sample under held torques, drop failed ones. Only
the simulator calls it. :class:`PinocchioPlant` is the implementation: ``substeps`` classical RK4
steps of q̈ = ABA(q, q̇, u_k + d(t)) of the true model per sample, with the external torque d(t)
evaluated in continuous time at every RK4 stage. Everything that acts between the held command
and the rigid-body dynamics belongs behind this seam (friction, actuator lag, delays, a second
engine such as MuJoCo): one place, the same loop.

**How the RK4 plant is built** (``docs/performance.md`` has the measurements): one sample costs
four ABA calls, ≈ 1–4 µs each from Python, while one numpy operation on a small array costs
≈ 0.5–1 µs; so the sample calls nothing but Pinocchio and compiled kernels (numba, no fast-math:
IEEE arithmetic in the written order) through their compiled entry points
(:func:`rptc_pin._jit.entry_point`). The RK4 stage states of all B states live in one
(B, 4, 3n) array whose rows Pinocchio reads as views. One RK4 call sequence serves every B:
for one state, ``pinocchio.aba`` on (n,) views, its q̈ read from the plant data's own ``ddq``
buffer; for B states, ``pinocchio.abaInParallel`` on (n, m) column-major views. ABA runs in the
WORLD convention in both, the one ``abaInParallel`` runs, so that a state gives the same bits
alone and in a batch.
"""

from __future__ import annotations

import math
import os
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

from ._jit import entry_point
from .controllers.base import CompiledLaw
from .disturbances import Disturbance, NoDisturbance
from .log import batch_buffer

__all__ = [
    "STATE_LIMIT",
    "LoopResult",
    "PinocchioPlant",
    "Plant",
    "PlantRun",
    "default_threads",
    "integrate",
    "load_kernels",
]

#: A run whose |q| [rad] or |q̇| [rad/s] exceeds this is declared diverged.
STATE_LIMIT = 1e6


def default_threads() -> int:
    """The cores this process may use (what ``num_threads=None`` means)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


# --- the plant seam --------------------------------------------------------------------------


class PlantRun(ABC):
    """B states of a plant being simulated (made by :meth:`Plant.start`).

    Attributes:
        q, v: (B, n) views of the current states [rad], [rad/s]; rows 0 … m−1 are the running
            states. Laws read them (:class:`~rptc_pin.controllers.base.StateViews`).
        torque: (B, n) [N·m], the held torque of running row i in row i, written by the
            simulator's hold before every :meth:`stepper` call.
        d: the external torque at the sample times, (steps + 1, n) [N·m], for the log.
        extras: signals of the plant worth logging, name → (B, T, m) array filled at
            ``[rows[i], k]`` (e.g. the applied and the friction torque); empty by default.
    """

    q: np.ndarray
    v: np.ndarray
    torque: np.ndarray
    d: np.ndarray
    extras: dict[str, np.ndarray] = {}

    @abstractmethod
    def stepper(self, m: int) -> Callable[[int], int]:
        """``advance(k) -> beyond`` for the m running rows: their states from t_k to t_k+1 under
        the held ``torque``, the new state of row i into ``X[rows[i], k + 1]`` and max(|q|, |q̇|)
        into ``amax[i]`` (the arrays given to :meth:`Plant.start`); returns how many rows are
        beyond the state limit (or NaN). Made again whenever m changes."""

    @abstractmethod
    def compact(self, keep: np.ndarray) -> None:
        """Keep the running rows ``keep`` (ascending indices), moved up to rows 0 … len(keep)−1:
        their states and their held ``torque`` (a row may be dropped after the hold)."""


class Plant(ABC):
    """The true plant: what the simulator advances under the controller's held torques."""

    #: Degrees of freedom (velocity dimension).
    n: int

    @abstractmethod
    def start(
        self,
        q0: np.ndarray,
        v0: np.ndarray,
        *,
        dt: float,
        substeps: int,
        steps: int,
        disturbance: Disturbance,
        X: np.ndarray,
        rows: np.ndarray,
        amax: np.ndarray,
        state_limit: float,
        num_threads: int,
    ) -> PlantRun:
        """Start B states (q0, v0: (B, n)) for ``steps`` samples of ``dt`` [s], ``substeps``
        integration steps each, under the external torque ``disturbance``; the run logs into
        ``X`` ((B, T, 2n) [q | q̇]) at the log rows ``rows`` and reports into ``amax`` ((B,))."""

    def describe(self) -> dict[str, Any]:
        """What the log's meta records about the plant."""
        return {}


class PinocchioPlant(Plant):
    """A Pinocchio model integrated with classical RK4, ABA in the WORLD convention.

    Args:
        model: the TRUE model (only the simulator sees it).
        effects: joint friction and actuator dynamics of the true plant
            (:class:`~rptc_pin.plant_effects.PlantEffects`), or None. An inactive set (all
            off) runs the effect-free stepper, unchanged to the bit.
    """

    def __init__(self, model: pin.Model, effects: Any = None) -> None:
        self.model = model
        self.n = model.nv
        self.effects = effects if effects is not None and effects.active else None

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"engine": "pinocchio", "integrator": "rk4"}
        if self.effects is not None:
            out["effects"] = self.effects.describe()
        return out

    def start(self, q0, v0, *, dt, substeps, steps, disturbance, X, rows, amax, state_limit, num_threads):
        args = (q0, v0, dt, substeps, steps, disturbance, X, rows, amax, state_limit, num_threads)
        if self.effects is None:
            return _RK4Run(self.model, *args)
        from .plant_effects import make_effects_run

        return make_effects_run(_RK4Run, self.model, self.effects, *args)


class _RK4Run(PlantRun):
    """B states of a :class:`PinocchioPlant` (see the module docstring)."""

    def __init__(self, model, q0, v0, dt, substeps, steps, disturbance, X, rows, amax, state_limit, num_threads):
        B, n = q0.shape
        self.B, self.n, self.model = B, n, model
        self.h = dt / substeps  # RK4 step [s]
        self.substeps = substeps
        self.WB = np.zeros((B, 4, 3 * n))  # per state, RK4 stages j = 0…3, row j = [q_j | q̇_j | q̈_j]
        self.WB[:, 0, :n], self.WB[:, 0, n : 2 * n] = q0, v0  # stage 0 is the state
        self.q, self.v = self.WB[:, 0, :n], self.WB[:, 0, n : 2 * n]
        self.torque = np.zeros((B, n))  # held torque per running row [N·m]
        self.X, self.rows, self.amax, self.limit = X, rows, amax, float(state_limit)
        self.has_d = not isinstance(disturbance, NoDisturbance)
        # d(t) at every RK4 stage time t_k + j·h/2, j = 0 … 2·substeps·steps, (2·substeps·steps + 1, n)
        stride = 2 * substeps
        if self.has_d:
            self.D = np.ascontiguousarray(disturbance.evaluate(np.arange(stride * steps + 1) * (0.5 * self.h), n))
            self.d = self.D[::stride]
        else:
            self.D = np.empty((0, n))
            self.d = np.zeros((steps + 1, n))
        self.TAU = np.zeros((B, stride + 1, n))  # u + d at the RK4 stage times of one sample
        self.A = np.zeros((B, n))  # q̈ of one stage, B > 1
        if B == 1:
            self.data = model.createData()
            self.ddq = self.data.ddq.reshape(1, n)  # a view of the buffer pinocchio.aba writes q̈ into
        else:
            self.threads = max(int(num_threads), 1)
            self.pool = pin.ModelPool(model, self.threads)
        load_kernels()
        A = self.ddq if B == 1 else self.A
        # compiled entry points for exactly these buffers' types (every slice [:m] keeps them)
        self.kernels = (
            entry_point(_stage, self.WB, A, 0, 0.5),
            entry_point(_final, self.WB, A, 1.0, X, rows, 0, amax, 1.0),
            entry_point(_add_disturbance, 0, self.torque, self.D, 0, self.TAU),
        )

    def stepper(self, m: int) -> Callable[[int], int]:
        n, h, WB, TAU, U = self.n, self.h, self.WB, self.TAU, self.torque
        half_h, sixth_h = 0.5 * h, h / 6.0
        stage, final, add_d = self.kernels
        X, rows, amax, limit = self.X, self.rows, self.amax, self.limit
        D, has_d, stride = self.D, self.has_d, 2 * self.substeps
        if self.B == 1:  # pinocchio.aba on (n,) views, q̈ into data.ddq
            aba, p1, p2, out, A = pin.aba, self.model, self.data, pin.Convention.WORLD, self.ddq
            qv = [(WB[0, j, :n], WB[0, j, n : 2 * n]) for j in range(4)]
            u = U[0]
            stage_tau = [TAU[0, i] for i in range(stride + 1)]
        else:  # pinocchio.abaInParallel on (n, m) column-major views, q̈ into A
            A = self.A[:m]
            aba, p1, p2, out = pin.abaInParallel, self.threads, self.pool, A.T
            qv = [(WB[:m, j, :n].T, WB[:m, j, n : 2 * n].T) for j in range(4)]
            u = U[:m].T
            stage_tau = [TAU[:m, i].T for i in range(stride + 1)]
        (q0, v0), (q1, v1), (q2, v2), (q3, v3) = qv
        if has_d:  # torques at the stage times t, t + h/2, t + h of each RK4 step
            taus = tuple(tuple(stage_tau[2 * j + i] for i in range(3)) for j in range(self.substeps))
        else:
            taus = ((u, u, u),) * self.substeps

        def advance(k: int) -> int:
            if has_d:
                add_d(m, U, D, stride * k, TAU)
            beyond = 0
            for ta, tb, tc in taus:  # the sample's RK4 steps, q̈ = ABA(q, q̇, τ) of each stage
                aba(p1, p2, q0, v0, ta, out)
                stage(WB, A, 0, half_h)
                aba(p1, p2, q1, v1, tb, out)
                stage(WB, A, 1, half_h)
                aba(p1, p2, q2, v2, tb, out)
                stage(WB, A, 2, h)
                aba(p1, p2, q3, v3, tc, out)
                beyond = final(WB, A, sixth_h, X, rows, k + 1, amax, limit)
            return beyond

        return advance

    def compact(self, keep: np.ndarray) -> None:
        mk = len(keep)
        self.WB[:mk] = self.WB[keep]
        self.torque[:mk] = self.torque[keep]  # already held for this sample


# --- the loop ----------------------------------------------------------------------------------


class LoopResult:
    """How each of the B runs of :func:`integrate` ended (indexed by log row)."""

    def __init__(self, B: int) -> None:
        self.last = np.full(B, -1)  # index of the last complete sample
        self.t_fail: list[float | None] = [None] * B
        self.reason = [""] * B
        self.wall = 0.0  # [s] of the loop


def integrate(
    law: CompiledLaw,
    run: PlantRun,
    *,
    t: np.ndarray,
    lim: np.ndarray,
    UU: np.ndarray,
    rows: np.ndarray,
    amax: np.ndarray,
    state_limit: float = STATE_LIMIT,
    measure: Callable[[int, int], Any] | None = None,
    delay: int = 0,
) -> LoopResult:
    """Step ``law`` and the plant ``run`` together over the samples ``t`` (see the module docstring).

    The loop side between plant and law, chosen once per run (the effect-free loop is the same
    code with neither): ``measure(k, m)`` fills the buffers the law reads (the sensors,
    :mod:`rptc_pin.sensors`) from the plant's true state before the law's step; ``delay`` = d
    samples between the measurement a torque is computed from and the sample it is held over:
    u held over [t_k, t_k+1) is clip(u_cmd[k − d]) (u_cmd[0] before the first d samples, the
    loop having run on its first command), while the log's u_cmd[k] stays what the law gave at t_k.

    Args:
        law: the law bound to the reference and to ``run``'s state views.
        run: the plant's B states.
        t: (T,) sample times [s].
        lim: (n,) [N·m] effort limits, or an empty array for no saturation.
        UU: (B, T, 3n) log of [u_cmd | u | clipped (0/1)].
        rows: (B,) int64 log rows of the running rows (0 … B−1 at the start; compacted here).
        amax: (B,) the plant's max(|q|, |q̇|) per running row.
        state_limit: the limit the plant was started with (for the failure reason).
    """
    T = len(t)
    steps = T - 1
    B = rows.shape[0]
    res = LoopResult(B)
    ok = np.zeros(B, dtype=bool)
    U, Ua, step, failure = law.torque, run.torque, law.step, law.failure
    hold = entry_point(_hold, 0, 0, U, lim, UU, rows, Ua, ok)
    if delay > 0:  # a ring of the last d + 1 commands per log row
        ring = np.zeros((B, int(delay) + 1, U.shape[1]))
        held = entry_point(_hold_delayed, 0, 0, U, lim, UU, rows, Ua, ok, ring)

        def hold(k, m, U, lim, UU, rows, Ua, ok):
            return held(k, m, U, lim, UU, rows, Ua, ok, ring)

    if measure is not None:
        law_step = step

        def step(k: int, m: int) -> int:
            measure(k, m)
            return law_step(k, m)

    m = B
    advance = run.stepper(m)

    def stop(dead: list[int], m: int, last: int) -> int:
        """Remove the running rows ``dead`` (their logs end at sample ``last``); the new m."""
        res.last[rows[dead]] = last
        keep = np.setdiff1d(np.arange(m), np.asarray(dead, dtype=np.int64))
        rows[: len(keep)] = rows[keep]
        run.compact(keep)
        return len(keep)

    t0 = time.perf_counter()
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # plain Python laws
        for k in range(T):
            failed = step(k, m)
            bad = hold(k, m, U, lim, UU, rows, Ua, ok)
            if failed or bad:
                dead = []
                for i in range(m):
                    exc = failure(i) if failed else None
                    if exc is not None or not ok[i]:
                        b = rows[i]
                        res.t_fail[b] = float(t[k])
                        res.reason[b] = str(exc) if exc is not None else _torque_failure(float(t[k]))
                        dead.append(i)
                m = stop(dead, m, k - 1)
                if m == 0:
                    break
                advance = run.stepper(m)
            if k == steps:  # the last sample: its torque is logged, nothing is integrated
                res.last[rows[:m]] = k
                break
            if advance(k):
                dead = [i for i in range(m) if not amax[i] <= state_limit]  # catches NaN too
                for i in dead:
                    b = rows[i]
                    res.t_fail[b] = float(t[k + 1])
                    res.reason[b] = _state_failure(float(t[k + 1]), float(amax[i]), state_limit)
                m = stop(dead, m, k)
                if m == 0:
                    break
                advance = run.stepper(m)
    res.wall = time.perf_counter() - t0
    return res


def _torque_failure(fail_t: float) -> str:
    """The reason of a run stopped by a non-finite controller torque."""
    return f"controller returned a non-finite torque at t = {fail_t:.4g} s"


def _state_failure(fail_t: float, amax: float, limit: float) -> str:
    """The reason of a run stopped by the state check."""
    if math.isfinite(amax):
        return f"state diverged at t = {fail_t:.4g} s (|q| or |q̇| = {amax:.3g} > {limit:g})"
    return f"state became non-finite at t = {fail_t:.4g} s"


# --- compiled pieces (numba, no fast-math: IEEE arithmetic in the written order) ----------------

_loaded = False


def load_kernels() -> None:
    """Compile the kernels of this module, or load them from numba's cache, for the array
    layouts a run passes (time-major logs are C-ordered for B = 1, strided for B ≥ 2): outside
    any timed loop. Sweep workers call it when they start."""
    global _loaded
    if _loaded:
        return
    for B in (1, 2):
        WB, A, X, UU = np.zeros((B, 4, 3)), np.zeros((B, 1)), batch_buffer(B, 2, 2), batch_buffer(B, 2, 3)
        rows, amax, ok = np.zeros(B, dtype=np.int64), np.zeros(B), np.zeros(B, dtype=bool)
        entry_point(_hold, 0, 0, A, np.ones(1), UU, rows, A, ok)
        entry_point(_hold, 0, 0, A, np.empty(0), UU, rows, A, ok)
        entry_point(_stage, WB, A, 0, 0.5)
        entry_point(_final, WB, A, 1.0, X, rows, 0, amax, 1.0)
        entry_point(_add_disturbance, 0, A, np.zeros((3, 1)), 0, np.zeros((B, 3, 1)))
    _loaded = True


@njit(cache=True)
def _hold(k, m, U, lim, UU, rows, Ua, ok) -> int:
    """The zero-order hold of sample k for the m running rows; returns how many are not finite.

    Row b: ok[b] = u_cmd = U[b] is finite; then UU[rows[b], k] = [u_cmd | u | clipped] with
    u = clip(u_cmd, −lim, lim) when ``lim`` is not empty (else u = u_cmd), and Ua[b] = u, the
    torque the plant holds over [t_k, t_k+1).
    """
    n = U.shape[1]
    sat = lim.shape[0] > 0
    bad = 0
    for b in range(m):
        ok[b] = True
        for i in range(n):
            if not math.isfinite(U[b, i]):
                ok[b] = False
        if not ok[b]:
            bad += 1
            continue
        log = UU[rows[b], k]
        for i in range(n):
            x = U[b, i]
            log[i] = x
            if sat:
                y = min(max(x, -lim[i]), lim[i])  # as numpy.clip
                log[2 * n + i] = 1.0 if y != x else 0.0
                x = y
            else:
                log[2 * n + i] = 0.0
            log[n + i] = x
            Ua[b, i] = x
    return bad


@njit(cache=True)
def _hold_delayed(k, m, U, lim, UU, rows, Ua, ok, ring) -> int:
    """:func:`_hold` with a computation delay of d = ring.shape[1] − 1 samples: u_cmd[k] = U[b]
    is checked and logged, pushed into the ring of log row rows[b] (filled with it at k = 0),
    and the command of sample k − d is clipped, logged as u and held."""
    n = U.shape[1]
    slots = ring.shape[1]
    sat = lim.shape[0] > 0
    bad = 0
    for b in range(m):
        ok[b] = True
        for i in range(n):
            if not math.isfinite(U[b, i]):
                ok[b] = False
        if not ok[b]:
            bad += 1
            continue
        r = rows[b]
        log = UU[r, k]
        w = k % slots
        for i in range(n):
            log[i] = U[b, i]
            if k == 0:
                for j in range(slots):
                    ring[r, j, i] = U[b, i]
            ring[r, w, i] = U[b, i]
        old = (k + 1) % slots  # the slot of sample k − d
        for i in range(n):
            x = ring[r, old, i]
            if sat:
                y = min(max(x, -lim[i]), lim[i])
                log[2 * n + i] = 1.0 if y != x else 0.0
                x = y
            else:
                log[2 * n + i] = 0.0
            log[n + i] = x
            Ua[b, i] = x
    return bad


@njit(cache=True)
def _add_disturbance(m, Ua, D, i0, TAU) -> None:
    """The torque of every RK4 stage of one sample: TAU[b, j] = Ua[b] + D[i0 + j] (the held
    torque plus the external torque at the stage times), for the m running rows."""
    for b in range(m):
        for j in range(TAU.shape[1]):
            for i in range(Ua.shape[1]):
                TAU[b, j, i] = Ua[b, i] + D[i0 + j, i]


@njit(cache=True)
def _stage(WB, A, j, c) -> None:
    """For every row b of A (the m running rows): store q̈_j = A[b] in WB[b, j] and the state
    of stage j+1: q_{j+1} = q + c·q̇_j, q̇_{j+1} = q̇ + c·q̈_j."""
    n = A.shape[1]
    for b in range(A.shape[0]):
        W, a = WB[b], A[b]
        for i in range(n):
            W[j, 2 * n + i] = a[i]
            W[j + 1, i] = W[0, i] + c * W[j, n + i]
            W[j + 1, n + i] = W[0, n + i] + c * a[i]


@njit(cache=True)
def _final(WB, A, sixth_h, X, rows, k, amax, limit) -> int:
    """The last RK4 stage of every row b of A: the new state into WB[b, 0] and X[rows[b], k],
    max(|q|, |q̇|) into amax[b] (NaN if any is NaN); returns how many rows are beyond ``limit``.

    q ← q + h/6 (q̇ + 2(q̇_2 + q̇_3) + q̇_4),  q̇ ← q̇ + h/6 (q̈_1 + 2(q̈_2 + q̈_3) + q̈_4).
    """
    n = A.shape[1]
    beyond = 0
    for b in range(A.shape[0]):
        W, a, x_log = WB[b], A[b], X[rows[b], k]
        top = 0.0
        nan = False
        for i in range(n):
            qi, vi = W[0, i], W[0, n + i]
            qn = qi + sixth_h * (vi + 2.0 * (W[1, n + i] + W[2, n + i]) + W[3, n + i])
            vn = vi + sixth_h * (W[0, 2 * n + i] + 2.0 * (W[1, 2 * n + i] + W[2, 2 * n + i]) + a[i])
            W[0, i], W[0, n + i] = qn, vn
            x_log[i], x_log[n + i] = qn, vn
            for x in (abs(qn), abs(vn)):
                if x != x:
                    nan = True
                elif x > top:
                    top = x
        amax[b] = math.nan if nan else top
        if not amax[b] <= limit:
            beyond += 1
    return beyond
