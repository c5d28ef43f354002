"""The RK4 plant: a Pinocchio model integrated with classical RK4, ABA in the WORLD convention.

:class:`PinocchioPlant` is the default true plant behind the seam (:mod:`rptc_pin.plant.base`):
``substeps`` classical RK4 steps of q̈ = ABA(q, q̇, u + d(t)) of the true model per sample, with
the external torque d(t) evaluated in continuous time at every RK4 stage.

**How the RK4 plant is built** (``docs/performance.md`` has the measurements): one sample costs
four ABA calls, and one numpy operation on a small array costs a good fraction of one; so the
sample calls nothing but Pinocchio and compiled kernels (numba, no fast-math: IEEE arithmetic in
the written order) through their compiled entry points (:func:`rptc_pin.util.jit.entry_point`),
with as few array arguments as possible (unboxing each costs about as much as a small kernel's
work); without saturation and disturbance the hold's
check and log ride on the first RK4 stage's kernel. The RK4 stage states of all B states live
in one (B, 4, 3n) array whose rows Pinocchio reads as views. The same RK4 call sequence, in two
forms: for one state, ``pinocchio.aba`` on (n,) views, its q̈ read from the plant data's own
``ddq`` buffer, and row kernels that take all their buffers as ONE integer (a
:class:`~rptc_pin.util.jit.BufferTable`: the run's rows of WB and of the logs, ``ddq``, the command,
…), since a single run pays the unboxing of every array argument at every sample; for B states,
``pinocchio.abaInParallel`` on (n, m) column-major views and batched kernels on the arrays
themselves (unboxed once per batch step). Both forms run the same row arithmetic (the batched
kernels call the row kernels' bodies per row), and ABA in the WORLD convention, the one
``abaInParallel`` runs, so that a state gives the same bits alone and in a batch.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

from ..sim.log import batch_buffer
from ..util.jit import BufferTable, entry_point, f64_view, table_int
from .base import Plant, PlantRun, hold, hold_row, load_hold_kernels
from .disturbances import NoDisturbance

__all__ = ["PinocchioPlant", "load_kernels"]


class PinocchioPlant(Plant):
    """A Pinocchio model integrated with classical RK4, ABA in the WORLD convention.

    Args:
        model: the TRUE model (only the simulator sees it).
        effects: joint friction and actuator dynamics of the true plant
            (:class:`~rptc_pin.plant.effects.PlantEffects`), or None. An inactive set (all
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

    def start(self, q0, v0, *, dt, substeps, steps, disturbance, effort_limit, X, UU, rows, state_limit, num_threads):
        args = (q0, v0, dt, substeps, steps, disturbance, effort_limit, X, UU, rows, state_limit, num_threads)
        if self.effects is None:
            return _RK4Run(self.model, *args)
        return self.effects.make_run(_RK4Run, self.model, *args)  # the RK4 run with friction and actuator


class _RK4Run(PlantRun):
    """B states of a :class:`PinocchioPlant` (see the module docstring)."""

    def __init__(self, model, q0, v0, dt, substeps, steps, disturbance, lim, X, UU, rows, state_limit, num_threads):
        B, n = q0.shape
        self.B, self.n, self.model = B, n, model
        self.h = dt / substeps  # RK4 step [s]
        self.substeps = substeps
        self.WB = np.zeros((B, 4, 3 * n))  # per state, RK4 stages j = 0…3, row j = [q_j | q̇_j | q̈_j]
        self.WB[:, 0, :n], self.WB[:, 0, n : 2 * n] = q0, v0  # stage 0 is the state
        self.q, self.v = self.WB[:, 0, :n], self.WB[:, 0, n : 2 * n]
        self.lim = lim
        self.X, self.UU, self.rows, self.limit = X, UU, rows, float(state_limit)
        self.has_d = not isinstance(disturbance, NoDisturbance)
        # d(t) at every RK4 stage time t_k + j·h/2, j = 0 … 2·substeps·steps, (2·substeps·steps + 1, n)
        stride = 2 * substeps
        if self.has_d:
            self.D = np.ascontiguousarray(disturbance.evaluate(np.arange(stride * steps + 1) * (0.5 * self.h), n))
            self.d = self.D[::stride]
        else:
            self.D = np.empty((0, n))
            self.d = np.zeros((steps + 1, n))
        # without saturation and disturbance the command itself is the torque of every stage, and
        # the hold's check and log ride on stage 0 (_first); else the hold runs first (base.hold)
        self.plain = not self.has_d and lim.shape[0] == 0
        self.applied = np.zeros((B, n))  # the held (clipped) torque per running row [N·m]
        self.TAU = np.zeros((B, stride + 1, n))  # applied + d at the RK4 stage times of one sample
        self.A = np.zeros((B, n))  # q̈ of one stage, B > 1
        if B == 1:
            self.data = model.createData()  # pinocchio.aba writes q̈ into its ddq, read as a view
        else:
            self.threads = max(int(num_threads), 1)
            self.pool = pin.ModelPool(model, self.threads)
        load_kernels()
        # the hold of the last sample (also of subclasses with their own stepper)
        if B == 1:
            self._hold_last = entry_point(hold_row, 0, 0, self.applied[0], lim, UU[0], 0, self.applied[0])
        else:
            self._hold_last = entry_point(hold, 0, 0, self.applied, lim, UU, rows, self.applied)

    def _row_table(self, command: np.ndarray) -> BufferTable:
        """One state's buffers and numbers for the row kernels (slots ``_W`` … ``_NLIM``)."""
        n, T = self.n, self.X.shape[1]
        S = np.array([0.5 * self.h, self.h, self.h / 6.0, self.limit])  # h/2, h, h/6 [s], state limit
        buffers = [None] * _S + [S]
        buffers[_W], buffers[_A], buffers[_U] = self.WB[0], self.data.ddq, command[0]  # ddq: what aba writes
        buffers[_UU], buffers[_X], buffers[_LIM] = self.UU[0], self.X[0], np.ascontiguousarray(self.lim)
        buffers[_UA], buffers[_D], buffers[_TAU] = self.applied[0], self.D, self.TAU[0]
        return BufferTable(buffers, (n, T, self.D.shape[0], self.TAU.shape[1], self.lim.shape[0]), owner=self.data)

    def _bind(self, m: int, command: np.ndarray) -> tuple:
        """What one sample's call sequence passes for B > 1 states, for the m running rows: the
        batched kernels on (m, ·) views and pinocchio.abaInParallel on their (n, m) transposes.
        Entry points compiled for exactly these types (every slice [:m] keeps them)."""
        n, WB, TAU, Ua, X, UU = self.n, self.WB, self.TAU, self.applied, self.X, self.UU
        W, A, U, r = WB, self.A[:m], command, self.rows
        aba = (pin.abaInParallel, self.threads, self.pool, A.T)  # q̈ into A
        qv = [(WB[:m, j, :n].T, WB[:m, j, n : 2 * n].T) for j in range(4)]
        u = U[:m].T if self.plain else Ua[:m].T
        stage_tau = [TAU[:m, i].T for i in range(TAU.shape[1])]
        entries = (
            entry_point(_first if self.plain else _first_held, W, A, 0.5, U, UU, r, 0),
            entry_point(_stage, W, A, 0, 0.5),
            entry_point(_final, W, A, 1.0, X, r, 0, 1.0),
            entry_point(hold, 0, 0, U, self.lim, UU, r, Ua),
            entry_point(_add_disturbance, 0, Ua, self.D, 0, TAU),
        )
        return W, A, U, X, UU, r, Ua, TAU, aba, qv, u, stage_tau, entries

    def _stage_torques(self, u: np.ndarray, stage_tau: list) -> tuple:
        """Per RK4 step of a sample, the torque views ABA reads at t, t + h/2, t + h."""
        if self.has_d:
            return tuple(tuple(stage_tau[2 * j + i] for i in range(3)) for j in range(self.substeps))
        return ((u, u, u),) * self.substeps

    def stepper(self, m: int, command: np.ndarray) -> Callable[[int], int]:
        if self.B == 1:
            return self._row_stepper(command)
        h, lim, D, stride, limit = self.h, self.lim, self.D, 2 * self.substeps, self.limit
        half_h, sixth_h = 0.5 * h, h / 6.0
        held, has_d = not self.plain, self.has_d
        W, A, U, X, UU, rows, ua, tau, (aba, p1, p2, out), qv, u, stage_tau, kernels = self._bind(m, command)
        first, stage, final, hold_k, add_d = kernels
        (q0, v0), (q1, v1), (q2, v2), (q3, v3) = qv
        taus = self._stage_torques(u, stage_tau)
        (ta0, tb0, tc0) = taus[0]

        def rk4(k: int, ta=ta0, tb=tb0, tc=tc0, hold_now=held) -> int:
            """One RK4 step of the sample k, q̈ = ABA(q, q̇, τ) at each stage, with the stage
            torques ta, tb, tc at t, t + h/2, t + h; first, if ``hold_now``, the hold."""
            bad = 0
            if hold_now:  # check, clip, log the commands; with d(t), the stage torques
                bad = hold_k(k, m, U, lim, UU, rows, ua)
                if has_d:
                    add_d(m, ua, D, stride * k, tau)
            aba(p1, p2, q0, v0, ta, out)
            bad += first(W, A, half_h, U, UU, rows, k)  # stage 0 (and, without a hold, its check and log)
            aba(p1, p2, q1, v1, tb, out)
            stage(W, A, 1, half_h)
            aba(p1, p2, q2, v2, tb, out)
            stage(W, A, 2, h)
            aba(p1, p2, q3, v3, tc, out)
            return bad + final(W, A, sixth_h, X, rows, k + 1, limit)

        return rk4 if self.substeps == 1 else _substepper(rk4, taus, held)

    def _row_stepper(self, command: np.ndarray) -> Callable[[int], int]:
        """``advance(k)`` of one state: pinocchio.aba on (n,) views (q̈ read from the data's own
        ``ddq``), the row kernels taking their buffers from one :class:`BufferTable` (one integer
        argument instead of two to four arrays each)."""
        n, WB, TAU = self.n, self.WB, self.TAU
        table = self._row_table(command)
        tab = table.address
        aba, model, data, world = pin.aba, self.model, self.data, pin.Convention.WORLD
        first = entry_point(_first_row if self.plain else _first_held_row, 0, tab)
        stage, final = entry_point(_stage_row, tab, 0), entry_point(_final_row, 0, tab)
        hold_k = entry_point(_hold_row, 0, tab)
        (q0, v0), (q1, v1), (q2, v2), (q3, v3) = [(WB[0, j, :n], WB[0, j, n : 2 * n]) for j in range(4)]
        u = command[0] if self.plain else self.applied[0]
        taus = self._stage_torques(u, [TAU[0, i] for i in range(TAU.shape[1])])
        held = not self.plain

        if not held and self.substeps == 1:  # the common case, nothing but the calls

            def advance(k: int) -> int:
                aba(model, data, q0, v0, u, world)
                bad = first(k, tab)  # stage 0, the hold's check and log
                aba(model, data, q1, v1, u, world)
                stage(tab, 1)
                aba(model, data, q2, v2, u, world)
                stage(tab, 2)
                aba(model, data, q3, v3, u, world)
                return bad + final(k + 1, tab)

            advance.table = table  # the buffers live as long as the stepper
            return advance

        (ta0, tb0, tc0) = taus[0]

        def rk4(k: int, ta=ta0, tb=tb0, tc=tc0, hold_now=held) -> int:
            """As the batched ``rk4`` of :meth:`stepper`, for one state."""
            bad = hold_k(k, tab) if hold_now else 0  # check, clip, log the command; with d(t), the stage torques
            aba(model, data, q0, v0, ta, world)
            bad += first(k, tab)
            aba(model, data, q1, v1, tb, world)
            stage(tab, 1)
            aba(model, data, q2, v2, tb, world)
            stage(tab, 2)
            aba(model, data, q3, v3, tc, world)
            return bad + final(k + 1, tab)

        rk4.table = table
        return rk4 if self.substeps == 1 else _substepper(rk4, taus, held)

    def hold(self, k: int, m: int, command: np.ndarray) -> int:
        if self.B == 1:
            return self._hold_last(k, 1, command[0], self.lim, self.UU[0], 0, self.applied[0])
        return self._hold_last(k, m, command, self.lim, self.UU, self.rows, self.applied)

    def compact(self, keep: np.ndarray) -> None:
        self.WB[: len(keep)] = self.WB[keep]


def _substepper(rk4: Callable[..., int], taus: tuple, held: bool) -> Callable[[int], int]:
    """``advance(k)`` of a sample of several RK4 steps ``rk4(k, ta, tb, tc, hold_now)``, the
    hold before the first."""

    def advance(k: int) -> int:
        bad = 0
        for j, (ta, tb, tc) in enumerate(taus):  # the sample's RK4 steps, the hold before the first
            bad += rk4(k, ta, tb, tc, held and j == 0)
        return bad

    return advance


# --- compiled pieces (numba, no fast-math: IEEE arithmetic in the written order) ----------------

_loaded = False


def load_kernels() -> None:
    """Compile the kernels of this module, or load them from numba's cache, for the array
    layouts a run passes (time-major logs are C-ordered for B = 1, strided for B ≥ 2): outside
    any timed loop. Sweep workers call it when they start."""
    global _loaded
    if _loaded:
        return
    load_hold_kernels()
    for B in (1, 2):
        WB, A, X, UU = np.zeros((B, 4, 3)), np.zeros((B, 1)), batch_buffer(B, 2, 2), batch_buffer(B, 2, 3)
        rows, TAU, D = np.zeros(B, dtype=np.int64), np.zeros((B, 3, 1)), np.zeros((3, 1))
        for first, first1 in ((_first, _first1), (_first_held, _first_held1)):
            entry_point(first, WB, A, 0.5, A, UU, rows, 0)
            entry_point(first1, WB[0], A[0], 0.5, A[0], UU[0], 0, 0)
        entry_point(_stage, WB, A, 0, 0.5)
        entry_point(_stage1, WB[0], A[0], 0, 0.5)
        entry_point(_final, WB, A, 1.0, X, rows, 0, 1.0)
        entry_point(_final1, WB[0], A[0], 1.0, X[0], 0, 0, 1.0)
        entry_point(_add_disturbance, 0, A, D, 0, TAU)
        entry_point(_add_disturbance1, 0, A[0], D, 0, TAU[0])
    for row_kernel in (_first_row, _first_held_row, _final_row, _hold_row):
        entry_point(row_kernel, 0, 0)
    entry_point(_stage_row, 0, 0)
    _loaded = True


# Each kernel has a row form (one state's arithmetic on its (n,), (4, 3n) and (T, ·) rows) and a
# batched form that calls the row form for each of the m running rows; a single run calls the
# row forms through the table kernels at the end of the module (_first_row, …). ``r`` of a row
# form is the log row (0: its logs are passed as the run's own (T, ·) rows).


@njit(cache=True)
def _add_disturbance1(m, ua, D, i0, TAU) -> None:
    """The torque of every RK4 stage of one sample: TAU[j] = ua + D[i0 + j] (the held torque
    plus the external torque at the stage times)."""
    for j in range(TAU.shape[0]):
        for i in range(ua.shape[0]):
            TAU[j, i] = ua[i] + D[i0 + j, i]


@njit(cache=True)
def _add_disturbance(m, Ua, D, i0, TAU) -> None:
    """:func:`_add_disturbance1` of the m running rows (TAU is (B, 2·substeps + 1, n))."""
    for b in range(m):
        _add_disturbance1(1, Ua[b], D, i0, TAU[b])


@njit(cache=True)
def _stage1(W, a, j, c) -> None:
    """Store q̈_j = a in W[j] ((4, 3n) rows [q_j | q̇_j | q̈_j]); the state of stage j+1:
    q_{j+1} = q + c·q̇_j, q̇_{j+1} = q̇ + c·q̈_j."""
    n = a.shape[0]
    for i in range(n):
        W[j, 2 * n + i] = a[i]
        W[j + 1, i] = W[0, i] + c * W[j, n + i]
        W[j + 1, n + i] = W[0, n + i] + c * a[i]


@njit(cache=True)
def _stage(WB, A, j, c) -> None:
    """:func:`_stage1` of every row b of A (the m running rows), WB (B, 4, 3n)."""
    for b in range(A.shape[0]):
        _stage1(WB[b], A[b], j, c)


@njit(cache=True)
def _first1(W, a, c, u, UU, r, k) -> int:
    """Stage 0 (:func:`_stage1`) of a sample whose command u is the stage torque (no
    saturation, no disturbance), with the hold's check and log: 1 if u is not finite, else 0
    with UU[k] = [u | u | 0]."""
    n = u.shape[0]
    for i in range(n):
        if not math.isfinite(u[i]):
            return 1
        UU[k, i] = UU[k, n + i] = u[i]
        UU[k, 2 * n + i] = 0.0
    _stage1(W, a, 0, c)
    return 0


@njit(cache=True)
def _first(WB, A, c, U, UU, rows, k) -> int:
    """:func:`_first1` of every row b of A; returns how many commands are not finite."""
    bad = 0
    for b in range(A.shape[0]):
        bad += _first1(WB[b], A[b], c, U[b], UU[rows[b]], 0, k)
    return bad


@njit(cache=True)
def _first_held1(W, a, c, u, UU, r, k) -> int:
    """Stage 0 of a sample whose command was held before (:func:`~rptc_pin.plant.base.hold_row`): :func:`_stage1`
    with the arguments of :func:`_first1`, so that the plant's call sequence is one."""
    _stage1(W, a, 0, c)
    return 0


@njit(cache=True)
def _first_held(WB, A, c, U, UU, rows, k) -> int:
    """:func:`_first_held1` of every row b of A."""
    _stage(WB, A, 0, c)
    return 0


@njit(cache=True)
def _final1(W, a, sixth_h, X, r, k, limit) -> int:
    """The last RK4 stage: the new state into W[0] and X[k]; 1 if max(|q|, |q̇|) is beyond
    ``limit`` or NaN, else 0.

    q ← q + h/6 (q̇ + 2(q̇_2 + q̇_3) + q̇_4),  q̇ ← q̇ + h/6 (q̈_1 + 2(q̈_2 + q̈_3) + q̈_4).
    """
    n = a.shape[0]
    out = 0
    for i in range(n):
        qi, vi = W[0, i], W[0, n + i]
        qn = qi + sixth_h * (vi + 2.0 * (W[1, n + i] + W[2, n + i]) + W[3, n + i])
        vn = vi + sixth_h * (W[0, 2 * n + i] + 2.0 * (W[1, 2 * n + i] + W[2, 2 * n + i]) + a[i])
        W[0, i], W[0, n + i] = qn, vn
        X[k, i], X[k, n + i] = qn, vn
        if not (abs(qn) <= limit and abs(vn) <= limit):  # catches NaN too
            out = 1
    return out


@njit(cache=True)
def _final(WB, A, sixth_h, X, rows, k, limit) -> int:
    """:func:`_final1` of every row b of A (X (B, T, 2n) at the log rows); returns how many
    rows are beyond ``limit`` or NaN."""
    beyond = 0
    for b in range(A.shape[0]):
        beyond += _final1(WB[b], A[b], sixth_h, X[rows[b]], 0, k, limit)
    return beyond


# One state's row kernels with their buffers in a BufferTable (the single run's call sequence):
# the slots of _RK4Run._row_table, then its integers.
_W, _A, _U, _UU, _X, _LIM, _UA, _D, _TAU, _S = range(10)  # (4, 3n), (n,) q̈, (n,) command, logs, …, scalars
_N, _T, _ND, _J, _NLIM = range(10, 15)  # n, T, rows of D, stage times per sample, len(lim)


@njit(cache=True, inline="always")
def _row_views(tab):
    """The stage rows W (4, 3n), q̈ a (n,), the command u (n,), the logs UU (T, 3n) and X (T, 2n)
    and the scalars S = [h/2, h, h/6, state limit] of the table ``tab``."""
    n, T = table_int(tab, _N), table_int(tab, _T)
    W = f64_view(tab, _W, (4, 3 * n))
    a = f64_view(tab, _A, n)
    u = f64_view(tab, _U, n)
    UU = f64_view(tab, _UU, (T, 3 * n))
    X = f64_view(tab, _X, (T, 2 * n))
    S = f64_view(tab, _S, 4)
    return W, a, u, UU, X, S


@njit(cache=True)
def _first_row(k, tab) -> int:
    """:func:`_first1` of the table's state (c = h/2)."""
    W, a, u, UU, X, S = _row_views(tab)
    return _first1(W, a, S[0], u, UU, 0, k)


@njit(cache=True)
def _first_held_row(k, tab) -> int:
    """:func:`_first_held1` of the table's state (c = h/2)."""
    W, a, u, UU, X, S = _row_views(tab)
    return _first_held1(W, a, S[0], u, UU, 0, k)


@njit(cache=True)
def _stage_row(tab, j) -> None:
    """:func:`_stage1` of the table's state, stage j = 1 (c = h/2) or 2 (c = h)."""
    W, a, u, UU, X, S = _row_views(tab)
    _stage1(W, a, j, S[j - 1])


@njit(cache=True)
def _final_row(k, tab) -> int:
    """:func:`_final1` of the table's state into X[k] (h/6 and the limit from S)."""
    W, a, u, UU, X, S = _row_views(tab)
    return _final1(W, a, S[2], X, 0, k, S[3])


@njit(cache=True)
def _hold_row(k, tab) -> int:
    """:func:`~rptc_pin.plant.base.hold_row` of the table's command at sample k, then, with d(t), the stage torques of
    the sample (:func:`_add_disturbance1`)."""
    W, a, u, UU, X, S = _row_views(tab)
    n, nd, J = table_int(tab, _N), table_int(tab, _ND), table_int(tab, _J)
    ua = f64_view(tab, _UA, n)
    bad = hold_row(k, 1, u, f64_view(tab, _LIM, table_int(tab, _NLIM)), UU, 0, ua)
    if nd > 0:
        _add_disturbance1(1, ua, f64_view(tab, _D, (nd, n)), (J - 1) * k, f64_view(tab, _TAU, (J, n)))
    return bad


def cache_probes() -> tuple:
    """Kernels of this module whose numba cache tells whether it has been compiled yet."""
    return (_final_row, _final)
