"""What acts between the held command and the rigid-body dynamics: joint friction and the actuator.

:class:`PlantEffects` is an option of :class:`~rptc_pin.plant.pinocchio.PinocchioPlant` (the plant
seam): the controller never sees it. Another engine maps the same description onto its own
mechanisms (MuJoCo: ``damping`` and ``frictionloss``, :func:`rptc_pin.plant.mujoco.apply_effects`).

**Joint friction, a Karnopp-type stick–slip model** (Karnopp 1985, "Computer simulation of
stick-slip friction in mechanical dynamic systems"; the hybrid stuck/sliding form of Leine et al.
1998), joint i with Coulomb level F_c,i [N·m] and viscous coefficient b_i [N·m·s/rad]:

* a *sliding* joint gets τ_f,i = −F_c,i·s_i − b_i·q̇_i, where s_i is its direction of motion,
  held fixed over one RK4 step (so the stage function is smooth and RK4 keeps its order); the
  viscous part is evaluated at every RK4 stage;
* at the start of every RK4 step, a joint with F_c,i > 0 and |q̇_i| < :data:`STICK_VELOCITY`
  is a *stuck candidate*: its velocity is set to 0 and the constrained dynamics with q̈_S = 0
  are solved for the holding torques: with q̈⁰ the ABA acceleration with zero friction on S and
  r = M q̈⁰, the free joints F follow M_FF q̈_F = r_F and τ_S = M_SF q̈_F − r_S (M of the true
  plant at q). While some |τ_i| > F_c,i, the joint with the largest ratio |τ_i|/F_c,i is released
  (it slides with τ_f,i = F_c,i·sign(τ_i), s_i = −sign(τ_i), added to r_i) and the rest is solved
  again. The holding torques are held over the step and the stuck joints' q, q̇ are projected
  back to (q_i at the step's start, 0) at its end;
* a sliding joint whose velocity changes sign against s_i within a step is stopped at zero
  velocity at the step's end (it is then a stuck candidate for the next step).

Why this model: it holds a joint at rest exactly while the needed torque is inside the friction
band (a regularised tanh model creeps under any constant load) and it needs one M(q) of the
true plant per RK4 step only while some joint is at rest, nothing while all joints slide. The
stage-0 ABA stays the batch's own (``abaInParallel``: the same bits as a single state's ``aba``;
the plant's accelerations are always Pinocchio's); M(q) of each row with a candidate comes from
the compiled CRBA :func:`rptc_pin.model.rbd.crba_local` inside the stick kernel (one compiled call for
all rows; ``pin.crba`` to rounding, ``tests/test_rbd.py``), or, for a model that
:mod:`rptc_pin.model.rbd` does not handle, from Pinocchio's ``crba`` on a data of the row's own, whose
``M`` the kernel reads in place. M, not M⁻¹: after a batched ABA there is no per-row ABA data to
take M⁻¹ from, and ``computeMinverse`` at q is a dearer pass than a CRBA; the compiled CRBA
saves a Python call per row.
Its errors (``docs/robustness.md``): the sign-change stop lands at the step's end, not at the
exact zero crossing (a position error of at most |q̇|·h/2 per stop), and
the holding torque is frozen at the step's start (the free joints see an O(h) error of the
constraint force over one step while others stick).

**Actuator**: the applied torque a follows the held command c (after saturation) with the
first-order lag T_a and the rate limit R, ȧ = clip((c − a)/T_a, −R, R), solved exactly within a
sample (a ramp at rate R while |c − a| > R·T_a, then the exponential). T_a = 0 and R = ∞ give
a = c. The actuator starts at rest on the first command (a(0) = c_0: the loop was running before
t = 0), so that an effect-free and an effect-on run start alike.

**Sensor and delay in the run's kernels** (:meth:`~rptc_pin.plant.base.PlantRun.take_io`): an
effects run takes the loop's measurement and delay line, so that a sample costs as many
compiled calls as an effect-free one (each call costs about as much as its work here). The
measurement of sample k + 1 rides on the final kernel of sample k, which writes that state
(``sensors.measure_row``, the loop's own row kernel: the same numbers); the delay reads the
law's torque of sample k − d back from the run's log ``u_law`` in the hold kernel; the friction
start of a sample's first RK4 step rides on the hold too. The loop then only steps the law.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

from ..model import rbd
from ..sim.sensors import measure_row
from ..util.jit import BufferTable, entry_point, f64_view, i64_view, table_int
from .base import hold_row

__all__ = ["STICK_VELOCITY", "PlantEffects"]

#: |q̇_i| [rad/s] below which a joint with Coulomb friction is a stuck candidate.
STICK_VELOCITY = 1e-6


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class PlantEffects:
    """Friction and actuator of the true plant (all off by default).

    Attributes:
        viscous: (n,) b_i ≥ 0 [N·m·s/rad], or None for none.
        coulomb: (n,) F_c,i ≥ 0 [N·m], or None for none.
        actuator_lag: T_a ≥ 0 [s], first-order lag of the applied torque (0: none).
        torque_rate_limit: R > 0 [N·m/s] on the applied torque (inf: none).
    """

    viscous: np.ndarray | None = None
    coulomb: np.ndarray | None = None
    actuator_lag: float = 0.0
    torque_rate_limit: float = math.inf

    def __post_init__(self) -> None:
        for name in ("viscous", "coulomb"):
            x = getattr(self, name)
            if x is not None:
                x = np.array(x, dtype=np.float64)
                if x.ndim != 1 or not np.all(np.isfinite(x)) or np.any(x < 0):
                    raise ValueError(f"{name} must be an (n,) array of finite values ≥ 0, got {x!r}")
                x.setflags(write=False)
                object.__setattr__(self, name, x)
        if not (math.isfinite(self.actuator_lag) and self.actuator_lag >= 0):
            raise ValueError(f"actuator_lag must be ≥ 0 s, got {self.actuator_lag}")
        if not self.torque_rate_limit > 0:
            raise ValueError(f"torque_rate_limit must be > 0 N·m/s, got {self.torque_rate_limit}")

    @property
    def friction(self) -> bool:
        """Whether any joint has friction."""
        return any(x is not None and bool(np.any(x > 0)) for x in (self.viscous, self.coulomb))

    @property
    def actuator(self) -> bool:
        """Whether the actuator has a lag or a rate limit."""
        return self.actuator_lag > 0 or math.isfinite(self.torque_rate_limit)

    @property
    def active(self) -> bool:
        """Whether any effect is on (an inactive set leaves the plant as it is, to the bit)."""
        return self.friction or self.actuator

    def vectors(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(b, F_c), each (n,) [N·m·s/rad], [N·m] (zeros where not given)."""
        out = []
        for x in (self.viscous, self.coulomb):
            x = np.zeros(n) if x is None else np.asarray(x, dtype=np.float64)
            if x.shape != (n,):
                raise ValueError(f"friction needs {n} values per joint, got {x.shape}")
            out.append(np.ascontiguousarray(x))
        return out[0], out[1]

    def make_run(self, base_cls, model, *args):
        """The :class:`~rptc_pin.plant.base.PlantRun` of ``model`` with these effects: ``base_cls``
        (the effect-free RK4 run) extended, ``args`` its constructor's (what
        :meth:`~rptc_pin.plant.pinocchio.PinocchioPlant.start` calls)."""
        return make_effects_run(base_cls, model, self, *args)

    def describe(self) -> dict[str, Any]:
        """JSON-friendly record (the log's ``meta["plant"]["effects"]``)."""
        return {
            "viscous": None if self.viscous is None else self.viscous.tolist(),
            "coulomb": None if self.coulomb is None else self.coulomb.tolist(),
            "actuator_lag": self.actuator_lag,
            "torque_rate_limit": None if math.isinf(self.torque_rate_limit) else self.torque_rate_limit,
            "stick_velocity": STICK_VELOCITY,
        }


def make_effects_run(base_cls, model, effects: PlantEffects, *args):
    """A :class:`~rptc_pin.plant.base.PlantRun` of ``model`` with ``effects`` (``base_cls`` is
    the effect-free RK4 run it extends, whose buffers and compaction it keeps; ``args`` are
    its constructor's). It takes the loop's sensor and delay line into its own kernels
    (:meth:`~rptc_pin.plant.base.PlantRun.take_io`)."""
    return _effects_class(base_cls)(model, effects, *args)


@functools.cache
def _effects_class(base_cls):
    """The effects run class on ``base_cls``, made once: a class is a reference cycle, so one
    made per run would keep that run's arguments (its log buffers X, UU, tens of MB for a batch)
    alive until the garbage collector's next pass, and the next run would fault in fresh memory."""

    class _EffectsRun(base_cls):
        def __init__(self, model, effects: PlantEffects, *args) -> None:
            super().__init__(model, *args)
            _setup(self, effects)

        @property
        def extras(self) -> dict[str, np.ndarray]:
            _ensure_logs(self)
            return self.log_extras

        def take_io(self, sensor, delay_samples: int):
            return _take_io(self, sensor, int(delay_samples))

        def stepper(self, m: int, command: np.ndarray) -> Callable[[int], int]:
            _ensure_logs(self)
            return _stepper(self, m, command)

        def hold(self, k: int, m: int, command: np.ndarray) -> int:
            _ensure_logs(self)
            hold_begin = entry_point(_hold_begin, k, m, command, self.UU, self.WP, self.Dz, self.E, -1.0, True)
            return hold_begin(k, m, command, self.UU, self.WP, self.Dz, self.E, -1.0, True)

        def compact(self, keep: np.ndarray) -> None:
            super().compact(keep)
            if self.sensor is not None:
                self.sensor.compact(keep)

    return _EffectsRun


# rows of an effects run's per-state array W (B, _TAU + 2·substeps + 1, 3n), besides the RK4
# stages 0 … 3: the friction torque of the current RK4 step (Coulomb or holding) [N·m], the stuck
# flags (and in column n the row's flag, in column n + 1 its log row, the loop's ``rows[b]``, moved
# with the row), the torque of the current stage [N·m], b [N·m·s/rad], F_c [N·m], the held (clipped)
# command of the sample [N·m], the actuator's output at the sample start [N·m] (first n columns;
# rows of running states, moved with them when the run compacts), then from _TAU on the applied
# (+ external) torque at each stage time of the sample [N·m]. One array, so that every compiled
# call between two ABA calls takes few arguments (each one costs, as does each call).
_FR, _SG, _TS, _VISC, _FC, _UA, _ACT, _TAU = 4, 5, 6, 7, 8, 9, 10, 11
# W's last block P = W[B]: column 0 the actuator parameters T_a [s], R [N·m/s], then the stage
# time offsets within a sample [s]; column 2 beside them the lag's decay over each offset;
# column 1 the sample's count of non-finite commands (the hold counts them, the sample's first
# final kernel returns it) and the delay d [samples] (when the run took it); its last row the
# effort limits [N·m] (inf: none, the same numbers as no saturation)
_BAD, _DELAY = 0, 1


def _setup(run, effects: PlantEffects) -> None:
    """The effects' buffers on top of the RK4 run's (its stage array is widened to W)."""
    B, n, model = run.B, run.n, run.model
    stride = 2 * run.substeps
    visc, fc = effects.vectors(n)  # (n,) [N·m·s/rad], [N·m]
    run.has_coulomb = bool(np.any(fc > 0))
    WP = np.zeros((B + 1, _TAU + stride + 1, 3 * n))  # the B states' rows, then the block P
    WP[B, : stride + 3, 0] = [effects.actuator_lag, effects.torque_rate_limit, *(np.arange(stride + 1) * (0.5 * run.h))]
    _decays(WP[B, : stride + 3])
    W = WP[:B]
    W[:, :4] = run.WB
    W[:, _VISC, :n], W[:, _FC, :n] = visc, fc
    W[:, _SG, n + 1] = run.rows  # the log rows (0 … B−1 at the start)
    WP[B, -1, :n] = run.lim if run.lim.shape[0] else np.inf
    run.WB, run.WP = W, WP
    run.q, run.v = W[:, 0, :n], W[:, 0, n : 2 * n]
    # M(q) of the true plant for the stick solve, in one table for the kernel (slots 0, 1: the
    # solve's scratch, float64 (n² + 2n,) and int64 (n,)): compiled (rbd.crba_local on the model's
    # arrays: slot 2 M, 3 its scratch, 4 and 5 the model) when rbd handles the model, else one
    # Pinocchio data per row, whose crba writes data.M in place (slot 2 + b: row b's Mᵀ, C-ordered)
    scratch = [np.empty(n * n + 2 * n), np.empty(n, dtype=np.int64)]
    rb = rbd.compile_model(model) if run.has_coulomb else None
    run.crba_data = [model.createData() for _ in range(B if run.has_coulomb and rb is None else 0)]
    if rb is not None:
        bufs = [np.empty((n, n)), np.zeros((n, rbd.LOCAL_COLUMNS)), rb.ints, rb.reals]
        run.M_table = BufferTable(scratch + bufs, owner=rb)
    else:
        run.M_table = BufferTable(scratch + [d.M.T for d in run.crba_data], owner=run.crba_data)
    run.compiled_m = rb is not None
    run.A1 = run.data.ddq.reshape(1, n) if B == 1 else run.A  # q̈ of one stage (a view of data.ddq for B = 1)
    run.Dz = run.D if run.has_d else np.zeros((0, n))
    run.sensor = None
    # the log E is allocated once its width is known (take_io: with u_law when it takes a delay):
    # a (B, T, ·) NaN-filled log is written page by page, and a first one thrown away would cost
    # as much again (the kernel's page faults: system time of the run)
    run.E = None


def _ensure_logs(run) -> None:
    """The log without u_law (:func:`_logs`), for a run that was not given the loop's io."""
    if run.E is None:
        _logs(run, 2)


def _logs(run, blocks: int) -> None:
    """The run's log E (B, T, blocks·n) [tau_applied | tau_friction | u_law] and its extras,
    then the kernels (:func:`_kernels`)."""
    from ..sim.log import batch_buffer

    B, n = run.B, run.n
    run.E = batch_buffer(B, run.X.shape[1], blocks * n)
    names = ("tau_applied", "tau_friction", "u_law")[:blocks]
    run.log_extras = {name: run.E[..., j * n : (j + 1) * n] for j, name in enumerate(names)}
    _kernels(run)


def _kernels(run) -> None:
    """The kernels' entry points, compiled for exactly the arrays the run passes them (the
    sensor's, once taken; the hold's for the command array, in :func:`_stepper`)."""
    n, E, sensor, W = run.n, run.E, run.sensor, run.WB
    S, L = (np.zeros((1, 5, n)), E) if sensor is None else (sensor.S, sensor.L)
    run.fx = (
        entry_point(_fric_begin, 0, W, 1.0, 0),
        entry_point(_stage_next, W, run.A1, 0, 0.5, 0),
        entry_point(_stick_stage_rbd if run.compiled_m else _stick_stage, 0, 0, run.A1, W, 0.5, 0),
        entry_point(_final_fric, run.WP, run.A1, 1.0, run.X, 0, 1.0, E, 0, S, L, 0),
    )
    run.SL = S, L


def _take_io(run, sensor, d: int):
    """:meth:`~rptc_pin.plant.base.PlantRun.take_io` of an effects run: it takes both. The
    measurement of sample k + 1 rides on the final kernel of sample k (the state it writes is
    the one measured), sample 0 is measured now; the delay reads the law's torque of sample
    k − d back from its own log ``u_law`` in the hold kernel (no ring: the log is one)."""
    run.sensor = sensor
    run.WP[run.B, _DELAY, 1] = d
    if run.E is None or run.E.shape[2] != (3 if d else 2) * run.n:
        _logs(run, 3 if d else 2)  # with u_law when it takes the delay
    else:
        _kernels(run)  # for the sensor's arrays
    if sensor is not None:
        sensor.measure(0, run.B)
    return None, 0


def _stepper(run, m: int, command: np.ndarray) -> Callable[[int], int]:
    """``advance(k)`` of an effects run (see the module docstring), for the m running rows: the
    zero-order hold of ``command`` (delay, check, clip, log), the actuator, then RK4 with
    friction; the measurement of the new state."""
    n, h, W, WP = run.n, run.h, run.WB, run.WP
    half_h, sixth_h = 0.5 * h, h / 6.0
    begin, stage, stick_stage, final = run.fx
    X, UU, limit, Dz, E = run.X, run.UU, run.limit, run.Dz, run.E
    S, L = run.SL
    hold_begin = entry_point(_hold_begin, 0, m, command, UU, WP, Dz, E, 1.0, False)
    measured = run.sensor is not None
    eps = STICK_VELOCITY if run.has_coulomb else -1.0  # no joint is ever a candidate without Coulomb friction
    if run.B == 1:
        aba, p1, p2, out, A = pin.aba, run.model, run.data, pin.Convention.WORLD, run.A1
        qv = [(W[0, j, :n], W[0, j, n : 2 * n]) for j in range(4)]
        ts = W[0, _TS, :n]
    else:
        A = run.A[:m]
        aba, p1, p2, out = pin.abaInParallel, run.threads, run.pool, A.T
        qv = [(W[:m, j, :n].T, W[:m, j, n : 2 * n].T) for j in range(4)]
        ts = W[:m, _TS, :n].T
    (q0, v0), (q1, v1), (q2, v2), (q3, v3) = qv
    one, flag = run.B == 1, W[:, _SG, n]
    # the stick solve's M(q) per row with a candidate: (n,) views of each running row's q at stage 0
    crba, model, cdata, mtab, compiled_m = pin.crba, run.model, run.crba_data, run.M_table.address, run.compiled_m
    q_rows = [] if compiled_m else [W[i, 0, :n] for i in range(m)]  # (pin.crba's argument per row)
    last = run.substeps - 1
    # per RK4 step: the W rows of its stage torques at t, t + h/2, t + h, and its index s
    plan = [(_TAU + 2 * s, _TAU + 2 * s + 1, _TAU + 2 * s + 2, s) for s in range(run.substeps)]

    def stuck(c: int, tb: int) -> None:
        """Stage 0 with stuck candidates in c rows: the ABA, M(q) of each such row, the holding
        torques, then stage 1's state."""
        aba(p1, p2, q0, v0, ts, out)
        if not compiled_m:
            for i in range(m) if c == m else np.flatnonzero(flag[:m]).tolist():
                crba(model, cdata[i], q_rows[i])
        stick_stage(mtab, m, A, W, half_h, tb)

    if run.substeps == 1 and one:  # a single run, one RK4 step per sample: advance() unrolled, stuck() inlined
        tb, tc = _TAU + 1, _TAU + 2
        km = 1 if measured else -(1 << 62)  # k + km: the sample the final kernel measures (< 0: none)

        # the same kernels on one BufferTable address (no array argument to unbox per call), the
        # sample's constants in the table too (each scalar argument costs its unboxing per call)
        consts = np.array([eps, half_h, half_h, h, sixth_h, limit])
        iconsts = np.array([tb, tb, tc, km, int(compiled_m), mtab], dtype=np.int64)
        table = _one_table(run, command, UU, WP, Dz, E, A, X, S, L, consts, iconsts)
        tab = table.address
        cdata0 = cdata[0] if cdata else None
        begin1 = entry_point(_one_hold_begin, 0, tab)
        stage1 = entry_point(_one_stage, tab, 0)
        stick1 = entry_point(_one_stick_stage, tab)
        final1 = entry_point(_one_final, tab, 0)

        def advance_one(k: int) -> int:
            if begin1(k, tab):
                aba(p1, p2, q0, v0, ts, out)
                if not compiled_m:
                    crba(model, cdata0, q0)
                stick1(tab)
            else:
                aba(p1, p2, q0, v0, ts, out)
                stage1(tab, 0)
            aba(p1, p2, q1, v1, ts, out)
            stage1(tab, 1)
            aba(p1, p2, q2, v2, ts, out)
            stage1(tab, 2)
            aba(p1, p2, q3, v3, ts, out)
            return final1(tab, k)

        advance_one.tables = table, run.M_table  # the tables (and the buffers they name) live as long as the stepper
        return advance_one

    def advance(k: int) -> int:  # (the per-step Python work is shared by the m rows)
        bad = 0
        for ta, tb, tc, s in plan:  # the sample's RK4 steps with friction (module docstring)
            # the first step's friction start rides on the hold (and the actuator), later ones on their own
            c = hold_begin(k, m, command, UU, WP, Dz, E, eps, False) if s == 0 else begin(m, W, eps, ta)
            if c:
                stuck(c, tb)
            else:
                aba(p1, p2, q0, v0, ts, out)
                stage(W, A, 0, half_h, tb)
            aba(p1, p2, q1, v1, ts, out)
            stage(W, A, 1, half_h, tb)
            aba(p1, p2, q2, v2, ts, out)
            stage(W, A, 2, h, tc)
            aba(p1, p2, q3, v3, ts, out)
            bad += final(
                WP, A, sixth_h, X, k + 1, limit, E, k if s == 0 else -1, S, L, k + 1 if measured and s == last else -1
            )
        return bad

    advance.tables = (run.M_table,)  # the kernels hold only its address
    return advance


def _one_table(run, command, UU, WP, Dz, E, A, X, S, L, consts, iconsts) -> BufferTable:
    """The buffers of a single run's sample (B = 1) in one :class:`~rptc_pin.util.jit.BufferTable`,
    slot i = the i-th buffer argument, followed by the three dimensions of each (:func:`_dims`);
    A is a view of the plant data's ``ddq``, so the table holds that data. The last two slots
    hold the sample's constants: float64 [eps, c of stages 0, 1, 2, h/6, state limit] and int64
    [torque row of stages 0, 1, 2, the measured sample's offset, compiled M, the M table's
    address] (see :func:`_stepper`)."""
    bufs = [command, UU, WP, Dz, E, A, X, S, L, consts, iconsts]
    dims = []
    for x in bufs:
        dims.extend((tuple(x.shape) + (1,) * (3 - x.ndim))[:3])
    return BufferTable(bufs, tuple(dims), owner=run.data)


_NB = 11  # buffers in a single run's table (_one_table)


@njit(cache=True, inline="always")
def _dims(tab, i):
    """The three dimensions of slot i of a :func:`_one_table` table."""
    j = _NB + 3 * i
    return table_int(tab, j), table_int(tab, j + 1), table_int(tab, j + 2)


@njit(cache=True)
def _one_hold_begin(k, tab) -> int:
    """:func:`_hold_begin` of a single run (m = 1), its arrays read from the table ``tab``."""
    a, b, _ = _dims(tab, 0)
    U = f64_view(tab, 0, (a, b))
    UU = f64_view(tab, 1, _dims(tab, 1))
    WP = f64_view(tab, 2, _dims(tab, 2))
    a, b, _ = _dims(tab, 3)
    D = f64_view(tab, 3, (a, b))
    E = f64_view(tab, 4, _dims(tab, 4))
    return _hold_begin(k, 1, U, UU, WP, D, E, f64_view(tab, 9, 6)[0], False)


@njit(cache=True)
def _one_stage(tab, j) -> None:
    """:func:`_stage_next` of stage j of a single run's row, its arrays and constants read from
    the table ``tab``."""
    w0, w1, w2 = _dims(tab, 2)
    W = f64_view(tab, 2, (w0, w1, w2))[: w0 - 1]
    a, b, _ = _dims(tab, 5)
    _stage_next(W, f64_view(tab, 5, (a, b)), j, f64_view(tab, 9, 6)[1 + j], i64_view(tab, 10, 6)[j])


@njit(cache=True)
def _one_final(tab, k) -> int:
    """:func:`_final_fric` of sample k of a single run (to sample k + 1, logged at k, measured
    at k + the table's offset), its arrays and constants read from the table ``tab``."""
    a, b, _ = _dims(tab, 5)
    C, IC = f64_view(tab, 9, 6), i64_view(tab, 10, 6)
    return _final_fric(
        f64_view(tab, 2, _dims(tab, 2)),
        f64_view(tab, 5, (a, b)),
        C[4],
        f64_view(tab, 6, _dims(tab, 6)),
        k + 1,
        C[5],
        f64_view(tab, 4, _dims(tab, 4)),
        k,
        f64_view(tab, 7, _dims(tab, 7)),
        f64_view(tab, 8, _dims(tab, 8)),
        k + IC[3],
    )


# --- compiled pieces (numba, no fast-math) ------------------------------------------------------


@njit(cache=True)
def _actuator_at(a0, c, s, lag, rate, decay) -> float:
    """The applied torque s [s] into a sample from a0 under the held command c: the exact
    solution of ȧ = clip((c − a)/T_a, −R, R) (T_a = lag, R = rate; T_a = 0: a pure ramp);
    decay = exp(−s/T_a) (:func:`_decays`: the same number, computed once per run)."""
    e0 = c - a0
    if lag <= 0.0:
        if rate == math.inf:
            return c
        step = rate * s
        return a0 + min(max(e0, -step), step)
    if rate == math.inf:
        return c + (a0 - c) * decay
    band = rate * lag  # |c − a| above which the rate limit binds [N·m]
    ae = abs(e0)
    sg = 1.0 if e0 > 0 else -1.0
    if ae > band:
        s1 = (ae - band) / rate  # end of the ramp [s]
        if s <= s1:
            return a0 + sg * rate * s
        return c - sg * band * math.exp(-(s - s1) / lag)
    return c + (a0 - c) * decay


@njit(cache=True)
def _decays(P) -> None:
    """P[2 + j, 2] = exp(−s_j/T_a) of the stage time offsets s_j = P[2 + j, 0] (T_a = P[0, 0] > 0;
    rows 2 … 2·substeps + 2), the lag's decay over each, for :func:`_actuator_at`."""
    lag = P[0, 0]
    if lag > 0.0:
        for j in range(2, P.shape[0]):
            P[j, 2] = math.exp(-P[j, 0] / lag)


@njit(cache=True)
def _hold_begin(k, m, U, UU, W, D, E, eps, last) -> int:
    """The zero-order hold of sample k for the m running rows, then the actuator and the
    friction start of the sample's first RK4 step (``last``: the hold alone, nothing integrated).
    Row b's log row is r = W[b, _SG, n + 1]; P is W's last block (see _setup).

    Delay (d = P[_DELAY, 1] > 0, taken from the loop): the law's torque U[b] is logged in
    E[r, k, 2n:] (``u_law``) and the command held is the one logged at k − d (at 0 before that),
    or U[b] itself when that is not finite (the run then stops at k). Hold
    (:func:`~rptc_pin.plant.base.hold_row`): check, clip at the effort limits P[−1], log into UU[r, k], held
    torque W[b, _UA]; the count of non-finite commands goes to P[_BAD, 1] (returned by the
    sample's final kernel). Actuator: the applied torque (+ the external torque D, if any) at the
    stage times P[2:, 0] into W[b, _TAU + j], its state W[b, _ACT] moved to the sample's end, its
    value at t_k logged in E[r, k, :n] (``tau_applied``); at k = 0 it starts on the held command.
    Then :func:`_fric_begin` with the stage-0 torque W[b, _TAU]. Returns how many rows have a
    stuck candidate (with ``last``: how many commands are not finite; the last sample's
    ``tau_applied`` is the actuator's output at t_k and its ``tau_friction`` the last RK4 step's
    friction with the viscous part at the final q̇, so that no logged sample is NaN)."""
    n = U.shape[1]
    P = W[W.shape[0] - 1]
    lag, rate = P[0, 0], P[1, 0]
    d = int(P[_DELAY, 1])
    J = W.shape[1] - _TAU  # stage times per sample: 2·substeps + 1
    dt = P[J + 1, 0]
    has_d = D.shape[0] > 0
    i0 = (J - 1) * k  # the first stage-time row of sample k in D
    kd = max(k - d, 0)
    lim = P[P.shape[0] - 1, :n]
    bad = 0
    for b in range(m):
        Wb = W[b]
        r = int(Wb[_SG, n + 1])
        if d > 0:
            u, ul = U[b], E[r, k]
            finite = True
            for i in range(n):
                ul[2 * n + i] = u[i]
                if not math.isfinite(u[i]):
                    finite = False
            if finite:
                bad += hold_row(k, 1, E[r, kd, 2 * n :], lim, UU[r], 0, Wb[_UA])
            else:
                bad += hold_row(k, 1, U[b], lim, UU[r], 0, Wb[_UA])
        else:
            bad += hold_row(k, 1, U[b], lim, UU[r], 0, Wb[_UA])
        if last:  # nothing integrated: the actuator's output at t_k, the last step's friction at q̇(t_k)
            for i in range(n):
                E[r, k, i] = Wb[_UA, i] if k == 0 else Wb[_ACT, i]
                E[r, k, n + i] = Wb[_FR, i] - Wb[_VISC, i] * Wb[0, n + i]
            continue
        for i in range(n):
            c = Wb[_UA, i]
            if k == 0:
                Wb[_ACT, i] = c
            a0 = Wb[_ACT, i]
            E[r, k, i] = a0
            for j in range(J):
                x = _actuator_at(a0, c, P[2 + j, 0], lag, rate, P[2 + j, 2])
                if has_d:
                    x += D[i0 + j, i]
                Wb[_TAU + j, i] = x
            Wb[_ACT, i] = _actuator_at(a0, c, dt, lag, rate, P[J + 1, 2])
    if last:
        return bad
    P[_BAD, 1] = bad
    return _fric_begin(m, W, eps, _TAU)


@njit(cache=True)
def _fric_begin(m, W, eps, jt) -> int:
    """Start of an RK4 step: joints with F_c > 0 and |q̇| < eps become stuck candidates (q̇ := 0,
    stuck, friction 0 for now); sliding joints get −F_c·sign(q̇). The stage-0 torque
    W[b, jt] + friction − b ⊙ q̇ into the stage-torque row; W[b, _SG, n] = 1 when row b has a
    candidate. Returns how many rows have one."""
    n = W.shape[2] // 3
    rows_c = 0
    for b in range(m):
        Wb = W[b]
        any_c = False
        for i in range(n):
            v = Wb[0, n + i]
            fc = Wb[_FC, i]
            if abs(v) < eps and fc > 0.0:
                Wb[0, n + i] = 0.0
                Wb[_SG, i] = 1.0
                Wb[_FR, i] = 0.0
                any_c = True
            else:
                Wb[_SG, i] = 0.0
                Wb[_FR, i] = -fc if v > 0 else (fc if v < 0 else 0.0)
            Wb[_TS, i] = Wb[jt, i] + Wb[_FR, i] - Wb[_VISC, i] * Wb[0, n + i]
        Wb[_SG, n] = 1.0 if any_c else 0.0  # the row's flag (a spare column of the row)
        if any_c:
            rows_c += 1
    return rows_c


@njit(cache=True)
def _stage_next(W, A, j, c, jt) -> None:
    """``pinocchio._stage`` (store q̈_j = A[b], build stage j+1), then the joint torque of stage
    j+1 into the stage-torque row: W[b, jt] + friction − b ⊙ q̇_{j+1}."""
    n = A.shape[1]
    for b in range(A.shape[0]):
        Wb, a = W[b], A[b]
        for i in range(n):
            Wb[j, 2 * n + i] = a[i]
            Wb[j + 1, i] = Wb[0, i] + c * Wb[j, n + i]
            vn = Wb[0, n + i] + c * a[i]
            Wb[j + 1, n + i] = vn
            Wb[_TS, i] = Wb[jt, i] + Wb[_FR, i] - Wb[_VISC, i] * vn


@njit(cache=True, inline="always")
def _m(Mt, i, j) -> float:
    """M[i, j] of the true plant from Mt, the C-ordered transpose of Pinocchio's ``data.M`` after
    ``crba`` (only its upper triangle is read: M[min, max] = Mt[max, min])."""
    return Mt[j, i] if i <= j else Mt[i, j]


@njit(cache=True, inline="always")
def _stick(b, Mt, A, W, r, idx, L, y) -> None:
    """Resolve the stuck candidates (SG[b] = 1) of row b: holding torques within the friction
    band, releasing the worst joint until they are (see the module docstring). A[b] is the
    stage-0 acceleration q̈⁰ computed with FR[b] = 0 on the candidates; it becomes the
    constrained one (exactly 0 on the stuck joints S, the free joints F from M_FF q̈_F = r_F with
    r = M q̈⁰ plus the released joints' friction; the holding torques τ_S = M_SF q̈_F − r_S).
    Mt: M(q) of the true plant (:func:`_m`); r, idx, L, y: scratch of n, n, (n, n), n."""
    n = A.shape[1]
    a = A[b]
    FR, SG, fc = W[b, _FR], W[b, _SG], W[b, _FC]
    for i in range(n):  # r = M q̈⁰: the joint force the unconstrained acceleration answers
        x = 0.0
        for j in range(n):
            x += _m(Mt, i, j) * a[j]
        r[i] = x
    for _ in range(n + 1):
        nf = 0
        for i in range(n):
            if SG[i] == 0.0:
                idx[nf] = i
                nf += 1
        # Cholesky of M_FF, then M_FF y_F = r_F (y holds q̈_F)
        for p in range(nf):
            for c in range(p + 1):
                x = _m(Mt, idx[p], idx[c])
                for k in range(c):
                    x -= L[p, k] * L[c, k]
                if p == c:
                    L[p, p] = math.sqrt(x)
                else:
                    L[p, c] = x / L[c, c]
        for p in range(nf):
            x = r[idx[p]]
            for k in range(p):
                x -= L[p, k] * y[k]
            y[p] = x / L[p, p]
        for p in range(nf - 1, -1, -1):
            x = y[p]
            for k in range(p + 1, nf):
                x -= L[k, p] * y[k]
            y[p] = x / L[p, p]
        worst, wr, tw = -1, 1.0, 0.0
        for i in range(n):  # the holding torque of each stuck joint, and the one furthest out of its band
            if SG[i] != 0.0:
                x = -r[i]
                for p in range(nf):
                    x += _m(Mt, i, idx[p]) * y[p]
                FR[i] = x
                ratio = abs(x) / fc[i]
                if ratio > wr:
                    worst, wr, tw = i, ratio, x
        if worst < 0:  # every holding torque inside its band: hold
            for i in range(n):
                a[i] = 0.0
            for p in range(nf):
                a[idx[p]] = y[p]
            return
        # release: it slides against its holding torque's direction of motion
        f = fc[worst] if tw > 0 else -fc[worst]
        SG[worst] = 0.0
        FR[worst] = f
        r[worst] += f


@njit(cache=True, inline="always")
def _stick_scratch(tab, n):
    """The stick solve's scratch in slots 0, 1 of an M table: r, y (n,), L (n, n), idx (n,) int64."""
    x = f64_view(tab, 0, n * n + 2 * n)
    return x[:n], x[n : 2 * n], x[2 * n :].reshape((n, n)), i64_view(tab, 1, n)


@njit(cache=True)
def _stick_stage(tab, m, A, W, c, jt) -> None:
    """:func:`_stick` of each of the m rows with a candidate (W[b, _SG, n] = 1; M of row b in
    slot 2 + b of the table ``tab`` (``run.M_table``), scratch in slots 0, 1), then
    :func:`_stage_next` of stage 0 for all rows."""
    n = A.shape[1]
    r, y, L, idx = _stick_scratch(tab, n)
    for b in range(m):
        if W[b, _SG, n] != 0.0:
            _stick(b, f64_view(tab, 2 + b, (n, n)), A, W, r, idx, L, y)
    _stage_next(W, A, 0, c, jt)


@njit(cache=True)
def _stick_stage_rbd(tab, m, A, W, c, jt) -> None:
    """:func:`_stick_stage` with M of each row computed here (``rbd.crba_local`` at the row's q,
    the model's arrays in slots 4, 5 of ``tab``, M in slot 2, its scratch in slot 3)."""
    n = A.shape[1]
    r, y, L, idx = _stick_scratch(tab, n)
    M, Z = f64_view(tab, 2, (n, n)), f64_view(tab, 3, (n, rbd.LOCAL_COLUMNS))
    ints, reals = i64_view(tab, 4, (n, 2)), f64_view(tab, 5, (n, rbd.REAL_COLUMNS))
    for b in range(m):
        if W[b, _SG, n] != 0.0:
            rbd.crba_local(W[b, 0, :n], ints, reals, Z, M)
            _stick(b, M, A, W, r, idx, L, y)  # (M symmetric: as its own transpose)
    _stage_next(W, A, 0, c, jt)


@njit(cache=True)
def _one_stick_stage(tab) -> None:
    """:func:`_stick_stage` (or, with compiled M, :func:`_stick_stage_rbd`) of a single run, its
    A, W, constants and M table read from its table ``tab``."""
    w0, w1, w2 = _dims(tab, 2)
    a, b, _ = _dims(tab, 5)
    A, W = f64_view(tab, 5, (a, b)), f64_view(tab, 2, (w0, w1, w2))[: w0 - 1]
    c, IC = f64_view(tab, 9, 6)[1], i64_view(tab, 10, 6)
    if IC[4] != 0:
        _stick_stage_rbd(IC[5], 1, A, W, c, IC[0])
    else:
        _stick_stage(IC[5], 1, A, W, c, IC[0])


@njit(cache=True)
def _final_fric(WB, A, sixth_h, X, k, limit, E, klog, S, L, kmeas) -> int:
    """The last RK4 stage (as ``pinocchio._final``) with the friction events: stuck joints are
    put back to (q at the step's start, 0), a sliding joint whose velocity turned against its
    direction of motion (−sign of its friction) stops at 0. With klog ≥ 0 the friction torque at
    the step's start (friction − b ⊙ q̇) goes into E[r, klog, n:2n] (``tau_friction``; r the log row,
    W[b, _SG, n + 1]);
    with kmeas ≥ 0 the new state is measured as sample kmeas (``sensors.measure_row`` into the
    bound sensor's S, L). Returns how many rows are beyond ``limit`` or NaN, plus the sample's
    count of non-finite commands (P[_BAD, 1] of WB's last block, reset)."""
    n = A.shape[1]
    P = WB[WB.shape[0] - 1]
    beyond = int(P[_BAD, 1])
    P[_BAD, 1] = 0.0
    for b in range(A.shape[0]):
        W, a = WB[b], A[b]
        r = int(W[_SG, n + 1])
        x_log = X[r, k]
        FR, SG = W[_FR], W[_SG]
        out = False
        for i in range(n):
            qi, vi = W[0, i], W[0, n + i]
            if klog >= 0:
                E[r, klog, n + i] = FR[i] - W[_VISC, i] * vi
            if SG[i] != 0.0:
                qn, vn = qi, 0.0
            else:
                qn = qi + sixth_h * (vi + 2.0 * (W[1, n + i] + W[2, n + i]) + W[3, n + i])
                vn = vi + sixth_h * (W[0, 2 * n + i] + 2.0 * (W[1, 2 * n + i] + W[2, 2 * n + i]) + a[i])
                if vn * FR[i] > 0.0:  # moved against its sliding direction s = −sign(FR)
                    vn = 0.0
            W[0, i], W[0, n + i] = qn, vn
            x_log[i], x_log[n + i] = qn, vn
            if not (abs(qn) <= limit and abs(vn) <= limit):  # catches NaN too
                out = True
        if out:
            beyond += 1
        if kmeas >= 0:
            measure_row(kmeas, b, r, W[0, :n], W[0, n : 2 * n], S, L)
    return beyond


def cache_probes() -> tuple:
    """Kernels of this module whose numba cache tells whether it has been compiled yet."""
    return (_hold_begin, _final_fric)
