"""What acts between the held command and the rigid-body dynamics: joint friction and the actuator.

:class:`PlantEffects` is an option of :class:`~rptc_pin._integrate.PinocchioPlant` (the plant
seam): the controller never sees it. Another engine maps the same description onto its own
mechanisms (MuJoCo: ``frictionloss``, ``damping``, actuator ``dyntype = "filter"``).

**Joint friction, a Karnopp-type stick–slip model** (Karnopp 1985, "Computer simulation of
stick-slip friction in mechanical dynamic systems"; the hybrid stuck/sliding form of Leine et al.
1998), joint i with Coulomb level F_c,i [N·m] and viscous coefficient b_i [N·m·s/rad]:

* a *sliding* joint gets τ_f,i = −F_c,i·s_i − b_i·q̇_i, where s_i is its direction of motion,
  held fixed over one RK4 step (so the stage function is smooth and RK4 keeps its order); the
  viscous part is evaluated at every RK4 stage;
* at the start of every RK4 step, a joint with F_c,i > 0 and |q̇_i| < :data:`STICK_VELOCITY`
  is a *stuck candidate*: its velocity is set to 0 and the constrained dynamics with q̈_S = 0
  are solved for the holding torques, τ_S = −((M⁻¹)_SS)⁻¹ q̈⁰_S (q̈⁰: the ABA acceleration with
  zero friction on S, M⁻¹ of the true plant at q). While some |τ_i| > F_c,i, the joint with the
  largest ratio |τ_i|/F_c,i is released (it slides with τ_f,i = F_c,i·sign(τ_i), s_i = −sign(τ_i))
  and the rest is solved again. The holding torques are held over the step and the stuck joints'
  q, q̇ are projected back to (q_i at the step's start, 0) at its end;
* a sliding joint whose velocity changes sign against s_i within a step is stopped at zero
  velocity at the step's end (it is then a stuck candidate for the next step).

Why this model: it holds a joint at rest exactly while the needed torque is inside the friction
band (a regularised tanh model creeps under any constant load) and it needs one
``computeMinverse`` of the true plant per RK4 step only while some joint is at rest, nothing
while all joints slide. Its errors (``docs/robustness.md``): the sign-change stop lands at the
step's end, not at the exact zero crossing (a position error of at most |q̇|·h/2 per stop), and
the holding torque is frozen at the step's start (the free joints see an O(h) error of the
constraint force over one step while others stick).

**Actuator**: the applied torque a follows the held command c (after saturation) with the
first-order lag T_a and the rate limit R, ȧ = clip((c − a)/T_a, −R, R), solved exactly within a
sample (a ramp at rate R while |c − a| > R·T_a, then the exponential). T_a = 0 and R = ∞ give
a = c. The actuator starts at rest on the first command (a(0) = c_0: the loop was running before
t = 0), so that an effect-free and an effect-on run start alike.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

from ._jit import entry_point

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
    """A :class:`~rptc_pin._integrate.PlantRun` of ``model`` with ``effects`` (``base_cls`` is
    the effect-free RK4 run it extends; ``args`` are its constructor's)."""

    class _EffectsRun(base_cls):
        def __init__(self) -> None:
            super().__init__(model, *args)
            _setup(self, effects)

        def stepper(self, m: int) -> Callable[[int], int]:
            return _stepper(self, m)

    return _EffectsRun()


def _setup(run, effects: PlantEffects) -> None:
    """Buffers of the effects (on top of the RK4 run's)."""
    B, n, model = run.B, run.n, run.model
    run.visc, run.fc = effects.vectors(n)  # (n,) [N·m·s/rad], [N·m]
    run.has_coulomb = bool(np.any(run.fc > 0))
    run.lag = float(effects.actuator_lag)
    run.rate = float(effects.torque_rate_limit)
    run.dt = run.h * run.substeps
    stride = 2 * run.substeps
    run.S = np.arange(stride + 1) * (0.5 * run.h)  # stage time offsets within a sample [s]
    run.ACT = np.zeros((B, n))  # actuator output per LOG row at the sample start [N·m]
    run.FR = np.zeros((B, n))  # Coulomb/holding torque of the current RK4 step per running row [N·m]
    run.SG = np.zeros((B, n))  # 1.0 where the joint is stuck over the current RK4 step
    run.TS = np.zeros((B, n))  # the torque of one RK4 stage [N·m]
    T = run.X.shape[1]
    from .log import batch_buffer

    run.extras = {"tau_applied": batch_buffer(B, T, n), "tau_friction": batch_buffer(B, T, n)}
    run.minv_data = model.createData()
    A = run.ddq if B == 1 else run.A
    Dz = run.D if run.has_d else np.zeros((1, n))
    run.Dz = Dz
    run.fx = (
        entry_point(_actuate, 0, 0, run.torque, run.ACT, run.rows, run.lag, run.rate, run.S, run.TAU, Dz, 0,
                    run.has_d, run.extras["tau_applied"]),
        entry_point(_fric_start, 0, run.WB, run.fc, run.FR, run.SG, STICK_VELOCITY),
        entry_point(_stage_torque, 0, run.WB, 0, run.TAU, 0, run.FR, run.visc, run.TS),
        entry_point(_stick, 0, np.zeros((n, n)), A, run.FR, run.SG, run.fc),
        entry_point(_final_fric, run.WB, A, 1.0, run.X, run.rows, 0, run.amax, 1.0, run.SG, run.FR),
        entry_point(_log_friction, 0, 0, run.FR, run.SG, run.visc, run.WB, run.rows, run.extras["tau_friction"]),
    )


def _stepper(run, m: int) -> Callable[[int], int]:
    """``advance(k)`` of an effects run (see the module docstring), for the m running rows."""
    n, h, WB, TAU, U, TS = run.n, run.h, run.WB, run.TAU, run.torque, run.TS
    half_h, sixth_h = 0.5 * h, h / 6.0
    stage, _final_plain, _add_d = run.kernels
    actuate, fric_start, stage_torque, stick, final, log_fric = run.fx
    X, rows, amax, limit = run.X, run.rows, run.amax, run.limit
    ACT, FR, SG, visc, fc = run.ACT, run.FR, run.SG, run.visc, run.fc
    lag, rate, S, Dz = run.lag, run.rate, run.S, run.Dz
    has_d, stride, substeps, has_coulomb = run.has_d, 2 * run.substeps, run.substeps, run.has_coulomb
    app, frl = run.extras["tau_applied"], run.extras["tau_friction"]
    model, mdata, minverse = run.model, run.minv_data, pin.computeMinverse
    if run.B == 1:
        aba, p1, p2, out, A = pin.aba, run.model, run.data, pin.Convention.WORLD, run.ddq
        qv = [(WB[0, j, :n], WB[0, j, n : 2 * n]) for j in range(4)]
        ts = TS[0]
    else:
        A = run.A[:m]
        aba, p1, p2, out = pin.abaInParallel, run.threads, run.pool, A.T
        qv = [(WB[:m, j, :n].T, WB[:m, j, n : 2 * n].T) for j in range(4)]
        ts = TS[:m].T
    (q0, v0), (q1, v1), (q2, v2), (q3, v3) = qv
    Q0 = WB[:, 0, :n]

    def advance(k: int) -> int:
        actuate(m, k, U, ACT, rows, lag, rate, S, TAU, Dz, stride * k, has_d, app)
        beyond = 0
        for s in range(substeps):
            j0 = 2 * s
            cand = fric_start(m, WB, fc, FR, SG, STICK_VELOCITY) if has_coulomb else 0
            stage_torque(m, WB, 0, TAU, j0, FR, visc, TS)
            aba(p1, p2, q0, v0, ts, out)
            if cand:
                for i in range(m):
                    if SG[i].any():
                        stick(i, minverse(model, mdata, Q0[i]), A, FR, SG, fc)
            if s == 0:
                log_fric(m, k, FR, SG, visc, WB, rows, frl)
            stage(WB, A, 0, half_h)
            stage_torque(m, WB, 1, TAU, j0 + 1, FR, visc, TS)
            aba(p1, p2, q1, v1, ts, out)
            stage(WB, A, 1, half_h)
            stage_torque(m, WB, 2, TAU, j0 + 1, FR, visc, TS)
            aba(p1, p2, q2, v2, ts, out)
            stage(WB, A, 2, h)
            stage_torque(m, WB, 3, TAU, j0 + 2, FR, visc, TS)
            aba(p1, p2, q3, v3, ts, out)
            beyond = final(WB, A, sixth_h, X, rows, k + 1, amax, limit, SG, FR)
        return beyond

    return advance


# --- compiled pieces (numba, no fast-math) ------------------------------------------------------


@njit(cache=True)
def _actuator_at(a0, c, s, lag, rate) -> float:
    """The applied torque s [s] into a sample from a0 under the held command c: the exact
    solution of ȧ = clip((c − a)/T_a, −R, R) (T_a = lag, R = rate; T_a = 0: a pure ramp)."""
    e0 = c - a0
    if lag <= 0.0:
        if rate == math.inf:
            return c
        step = rate * s
        return a0 + min(max(e0, -step), step)
    if rate == math.inf:
        return c + (a0 - c) * math.exp(-s / lag)
    band = rate * lag  # |c − a| above which the rate limit binds [N·m]
    ae = abs(e0)
    sg = 1.0 if e0 > 0 else -1.0
    if ae > band:
        s1 = (ae - band) / rate  # end of the ramp [s]
        if s <= s1:
            return a0 + sg * rate * s
        return c - sg * band * math.exp(-(s - s1) / lag)
    return c + (a0 - c) * math.exp(-s / lag)


@njit(cache=True)
def _actuate(m, k, U, ACT, rows, lag, rate, S, TAU, D, i0, has_d, app) -> None:
    """The applied torque (+ the external torque) of the m running rows at the stage times S of
    sample k into TAU[b, j]; the actuator state of log row rows[b] moves to the sample's end; its
    value at t_k is logged in app[rows[b], k]. At k = 0 the actuator starts on the command."""
    n = U.shape[1]
    dt = S[S.shape[0] - 1]
    for b in range(m):
        r = rows[b]
        for i in range(n):
            c = U[b, i]
            if k == 0:
                ACT[r, i] = c
            a0 = ACT[r, i]
            app[r, k, i] = a0
            for j in range(S.shape[0]):
                x = _actuator_at(a0, c, S[j], lag, rate)
                if has_d:
                    x += D[i0 + j, i]
                TAU[b, j, i] = x
            ACT[r, i] = _actuator_at(a0, c, dt, lag, rate)


@njit(cache=True)
def _fric_start(m, WB, fc, FR, SG, eps) -> int:
    """Start of an RK4 step: joints with F_c > 0 and |q̇| < eps become stuck candidates (q̇ := 0,
    SG = 1, FR = 0); sliding joints get FR = −F_c·sign(q̇). Returns how many rows have a candidate."""
    n = fc.shape[0]
    rows_c = 0
    for b in range(m):
        W = WB[b]
        any_c = False
        for i in range(n):
            v = W[0, n + i]
            if fc[i] > 0.0 and abs(v) < eps:
                W[0, n + i] = 0.0
                SG[b, i] = 1.0
                FR[b, i] = 0.0
                any_c = True
            else:
                SG[b, i] = 0.0
                FR[b, i] = -fc[i] if v > 0 else (fc[i] if v < 0 else 0.0)
        if any_c:
            rows_c += 1
    return rows_c


@njit(cache=True)
def _stage_torque(m, WB, j, TAU, jt, FR, visc, TS) -> None:
    """TS[b] = TAU[b, jt] + FR[b] − b ⊙ q̇_j: the joint torque at RK4 stage j."""
    n = visc.shape[0]
    for b in range(m):
        for i in range(n):
            TS[b, i] = TAU[b, jt, i] + FR[b, i] - visc[i] * WB[b, j, n + i]


@njit(cache=True)
def _stick(b, Minv, A, FR, SG, fc) -> None:
    """Resolve the stuck candidates (SG[b] = 1) of row b: holding torques within the friction
    band, releasing the worst joint until they are (see the module docstring). A[b] is the
    stage-0 acceleration computed with FR[b] = 0 on the candidates; it becomes the constrained
    one (exactly 0 on the stuck joints). Minv: M⁻¹ of the true plant (its upper triangle is read)."""
    n = fc.shape[0]
    a = A[b]
    idx = np.empty(n, dtype=np.int64)
    L = np.empty((n, n))
    y = np.empty(n)
    for _ in range(n + 1):
        ns = 0
        for i in range(n):
            if SG[b, i] != 0.0:
                idx[ns] = i
                ns += 1
        if ns == 0:
            return
        # Cholesky of (M⁻¹)_SS, then solve (M⁻¹)_SS τ = −a_S
        for r in range(ns):
            for c in range(r + 1):
                i, j = idx[r], idx[c]
                x = Minv[min(i, j), max(i, j)]
                for p in range(c):
                    x -= L[r, p] * L[c, p]
                if r == c:
                    L[r, r] = math.sqrt(x)
                else:
                    L[r, c] = x / L[c, c]
        for r in range(ns):
            x = -a[idx[r]]
            for p in range(r):
                x -= L[r, p] * y[p]
            y[r] = x / L[r, r]
        for r in range(ns - 1, -1, -1):
            x = y[r]
            for p in range(r + 1, ns):
                x -= L[p, r] * y[p]
            y[r] = x / L[r, r]
        worst, wr = -1, 1.0
        for r in range(ns):
            ratio = abs(y[r]) / fc[idx[r]]
            if ratio > wr:
                worst, wr = r, ratio
        if worst < 0:  # every holding torque inside its band: hold
            for r in range(ns):
                i = idx[r]
                FR[b, i] = y[r]
                for p in range(n):
                    a[p] += Minv[min(p, i), max(p, i)] * y[r]
            for r in range(ns):
                a[idx[r]] = 0.0
            return
        i = idx[worst]  # release: it slides against its holding torque's direction of motion
        f = fc[i] if y[worst] > 0 else -fc[i]
        SG[b, i] = 0.0
        FR[b, i] = f
        for p in range(n):
            a[p] += Minv[min(p, i), max(p, i)] * f


@njit(cache=True)
def _log_friction(m, k, FR, SG, visc, WB, rows, out) -> None:
    """The friction torque at t_k (Coulomb or holding, plus viscous) into out[rows[b], k]."""
    n = visc.shape[0]
    for b in range(m):
        for i in range(n):
            out[rows[b], k, i] = FR[b, i] - visc[i] * WB[b, 0, n + i]


@njit(cache=True)
def _final_fric(WB, A, sixth_h, X, rows, k, amax, limit, SG, FR) -> int:
    """The last RK4 stage (as ``_integrate._final``) with the friction events: stuck joints are
    put back to (q at the step's start, 0), a sliding joint whose velocity turned against its
    direction of motion (−sign FR) stops at 0."""
    n = A.shape[1]
    beyond = 0
    for b in range(A.shape[0]):
        W, a, x_log = WB[b], A[b], X[rows[b], k]
        top = 0.0
        nan = False
        for i in range(n):
            qi, vi = W[0, i], W[0, n + i]
            if SG[b, i] != 0.0:
                qn, vn = qi, 0.0
            else:
                qn = qi + sixth_h * (vi + 2.0 * (W[1, n + i] + W[2, n + i]) + W[3, n + i])
                vn = vi + sixth_h * (W[0, 2 * n + i] + 2.0 * (W[1, 2 * n + i] + W[2, 2 * n + i]) + a[i])
                if vn * FR[b, i] > 0.0:  # moved against its sliding direction s = −sign(FR)
                    vn = 0.0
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
