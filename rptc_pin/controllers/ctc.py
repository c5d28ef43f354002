"""Computed-torque control (textbook reference, not in the paper).

With e = q − q_d, ė = q̇ − q̇_d (the paper's eq. (5)) and the nominal model M̂, Ĉ, ĝ::

    u = M̂(q) (q̈_d − Kd ė − Kp e − Ki ∫e dt) + Ĉ(q, q̇) q̇ + ĝ(q) + τ̂_f(q̇)

which is one RNEA call, ``rnea(q, q̇, a_cmd)``, plus the law's own friction estimate τ̂_f
(zero unless ``friction_estimate`` is given). On the exact model the error obeys
ë + Kd ė + Kp e + Ki ∫e = 0; the defaults Kp = 100 /s², Kd = 20 /s, Ki = 0 are the textbook law,
critically damped (ω = 10 rad/s). The integral action (Ki > 0) removes the steady error a wrong
nominal gravity leaves; Kd = 3ω, Kp = 3ω², Ki = ω³ puts the three poles at −ω. ∫e is the left
Riemann sum over the samples (the controller runs once per sample, zero-order hold).

The law's arithmetic is compiled (numba): :func:`_command` gives a_cmd (and advances ∫e),
:func:`_finish` adds τ̂_f to the RNEA torque; :meth:`ComputedTorque.compute_torque` and the
simulator's fast path (:meth:`ComputedTorque.compiled_law`, single and batched, ``rneaInParallel``)
call the same two kernels around the one RNEA.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin
from numba import njit

from ..util.jit import BufferTable, entry_point, f64_view, table_int
from ._friction import friction_estimate
from ._kernels import friction_compensation
from .base import (
    CompiledLaw,
    Controller,
    ControllerContext,
    Params,
    Reference,
    SampledReference,
    StateViews,
    check_state_buffers,
    joint_vector,
    require,
)

__all__ = ["ComputedTorque", "ComputedTorqueParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class ComputedTorqueParams(Params):
    """Gains of the computed-torque law.

    Attributes:
        kp: position gain Kp, > 0, scalar or per joint [1/s²].
        kd: velocity gain Kd, > 0, scalar or per joint [1/s].
        ki: integral gain Ki, ≥ 0, scalar or per joint [1/s³]; 0: no integral action.
        friction_estimate: the law's own friction belief { viscous, coulomb, velocity_band }
            (:mod:`rptc_pin.controllers._friction`); its τ_f = b̂q̇ + F̂_c tanh(q̇/v_b) is added to u.
            None: no compensation.
    """

    kp: float | list[float] | tuple[float, ...] = 100.0
    kd: float | list[float] | tuple[float, ...] = 20.0
    ki: float | list[float] | tuple[float, ...] = 0.0
    friction_estimate: Mapping[str, Any] | None = None

    #: search space of ``rptc-pin tune`` [1/s², 1/s]
    tunable: ClassVar[Mapping[str, tuple]] = {"kp": (1.0, 1e4, "log"), "kd": (1.0, 300.0, "log")}

    def validate(self, n: int) -> None:
        """``kp`` and ``kd`` must be > 0, ``ki`` ≥ 0 (scalar or n values)."""
        joint_vector(self.kp, n, "ctc: kp")
        joint_vector(self.kd, n, "ctc: kd")
        ki = joint_vector(self.ki, n, "ctc: ki", positive=False)
        require(bool(np.all(ki >= 0)), f"ctc: ki must be ≥ 0, got {ki.tolist()}")
        friction_estimate(self.friction_estimate, n, "ctc")


class ComputedTorque(Controller):
    """Computed-torque (inverse-dynamics) tracking on the nominal model.

    Args:
        context: holds the nominal model used for M̂, Ĉ, ĝ.
        params: :class:`ComputedTorqueParams`.
    """

    name = "ctc"
    Params = ComputedTorqueParams

    def __init__(self, context: ControllerContext, params: ComputedTorqueParams) -> None:
        super().__init__(context, params)
        self.model = context.nominal
        self.data = self.model.createData()
        self.kp = joint_vector(params.kp, self.n, "ctc: kp")  # (n,) [1/s²]
        self.kd = joint_vector(params.kd, self.n, "ctc: kd")  # (n,) [1/s]
        self.ki = joint_vector(params.ki, self.n, "ctc: ki", positive=False)  # (n,) [1/s³]
        self.friction = friction_estimate(params.friction_estimate, self.n, "ctc")  # None: none
        self._P = _pack(self.kp, self.kd, self.ki, self.friction)  # the kernels' parameters
        self.reset()

    def reset(self) -> None:
        """Forget the integral of the error and the last sample time."""
        self._X = _fresh_state(1, self.n)[0]  # [∫e dt | e of the last sample | its time (NaN: none)]

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """u = M̂ (q̈_d − Kd ė − Kp e − Ki ∫e) + Ĉ q̇ + ĝ (+ τ̂_f(q̇)), (n,) [N·m]."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        v = np.ascontiguousarray(v, dtype=np.float64)
        ref_q, ref_v, ref_a = (np.ascontiguousarray(x, dtype=np.float64) for x in ref)
        a_cmd, u = np.empty(self.n), np.empty(self.n)
        _command(float(t), q, v, ref_q, ref_v, ref_a, self._P, self._X, a_cmd)  # (n,) [rad/s²]
        _finish(v, pin.rnea(self.model, self.data, q, v, a_cmd), self._P, u)
        return u

    @classmethod
    def has_batched_law(cls) -> bool:
        """True: :meth:`compiled_law` steps any number of states (unless a subclass overrides
        :meth:`compute_torque`)."""
        return cls.compute_torque is ComputedTorque.compute_torque

    def compiled_law(self, reference: SampledReference, state: StateViews) -> CompiledLaw | None:
        """The law bound to a sampled reference and to the simulator's state buffers (the
        protocol of :meth:`rptc_pin.controllers.rptc.RPTC.compiled_law`), the kernels of
        :meth:`compute_torque` (the same bits). One state: a_cmd, one ``rnea`` (on a Data of its
        own, whose ``tau`` buffer is the law's torque when there is no τ̂_f to add), τ̂_f; B states:
        a_cmd of all, one ``rneaInParallel`` into the torque buffer, τ̂_f if there is one. ∫e
        is kept per run (log row).

        Returns None for a subclass that overrides :meth:`compute_torque`.

        Raises:
            ValueError: for one state, ``state.q[0]`` or ``state.v[0]`` is not an (n,)
                C-contiguous float64 array.
        """
        if type(self).compute_torque is not ComputedTorque.compute_torque:
            return None
        n = self.n
        Q, V, rows = state.q, state.v, state.rows
        B = Q.shape[0]
        t = np.ascontiguousarray(reference.t, dtype=np.float64)  # (T,) [s]
        R = reference.stacked()  # (T, 3n)
        U, A = np.empty((B, n)), np.empty((B, n))  # torque [N·m], a_cmd [rad/s²]
        X = _fresh_state(B, n)  # per log row: [∫e | e_last | t_last]
        P = self._P
        if B == 1:
            q, v = Q[0], V[0]
            check_state_buffers("ctc", n, q, v)
            # t as the last column of R, a_cmd after X, and the kernels' buffers as one integer
            # (BufferTable); τ read where rnea writes it, the data's own tau
            Rt = np.ascontiguousarray(np.hstack([R, t[:, None]]))  # (T, 3n + 1)
            xa = np.concatenate([X[0], np.zeros(n)])  # [∫e | e_last | t_last | a_cmd]
            a = xa[2 * n + 1 :]
            model, data, rnea = self.model, self.model.createData(), pin.rnea
            table = BufferTable([q, v, Rt, P, xa, data.tau, U[0]], (n, Rt.shape[0]), owner=data)
            tab = table.address
            command = entry_point(_command_row, 0, tab)
            if self.friction is None:  # the torque is rnea's own output buffer, data.tau
                U = data.tau[np.newaxis, :]

                def step(k: int, m: int, _keep=table) -> int:  # _keep: the table's buffers live with the law
                    command(k, tab)
                    rnea(model, data, q, v, a)
                    return 0

            else:
                finish = entry_point(_finish_row, tab)

                def step(k: int, m: int, _keep=table) -> int:
                    command(k, tab)
                    rnea(model, data, q, v, a)
                    finish(tab)
                    return 0

        else:
            threads = max(int(state.num_threads), 1)
            pool = pin.ModelPool(self.model, threads)
            rnea_par = pin.rneaInParallel
            strided = np.zeros((2, 2, 1))[:, 0]  # (m, n) views of any strides
            command = entry_point(_command_batch, 0, t, strided, strided, R, P, X, rows, A)
            finish = entry_point(_finish_batch, strided, U, P)
            friction = self.friction is not None

            def step(k: int, m: int) -> int:
                q, v = Q[:m], V[:m]
                command(k, t, q, v, R, P, X, rows, A)
                rnea_par(threads, pool, q.T, v.T, A[:m].T, U[:m].T)  # M̂ a_cmd + Ĉ q̇ + ĝ into U
                if friction:
                    finish(v, U, P)
                return 0

        return CompiledLaw(step=step, torque=U, failure=lambda i: None)


# --- the law, compiled (numba, no fast-math: IEEE arithmetic in the written order) -------------

_FRICTION = 0  # P[0]: 1.0 with a friction estimate; then Kp, Kd, Ki, b̂, F̂_c, v_b per joint (n each)


def _pack(kp, kd, ki, friction) -> np.ndarray:
    n = kp.shape[0]
    f = (np.zeros(n), np.zeros(n), np.ones(n)) if friction is None else (
        friction.viscous, friction.coulomb, friction.velocity_band
    )
    return np.concatenate([[0.0 if friction is None else 1.0], kp, kd, ki, *f]).astype(np.float64)


def _fresh_state(B: int, n: int) -> np.ndarray:
    """B integrator states [∫e dt (n) [rad·s] | e of the last sample (n) [rad] | its time [s]],
    no sample yet (time NaN)."""
    X = np.zeros((B, 2 * n + 1))
    X[:, 2 * n] = np.nan
    return X


@njit(cache=True)
def _command(t, q, v, qd, vd, ad, P, X, a) -> None:
    """a_cmd = q̈_d − Kd ė − Kp e − Ki ∫e into a (n,) [rad/s²]; ∫e (left Riemann sum) advanced
    in X = [∫e | e_last | t_last] first when t > t_last."""
    n = q.shape[0]
    t_last = X[2 * n]
    step = t > t_last  # False for the first sample (t_last NaN)
    for i in range(n):
        e = q[i] - qd[i]  # [rad], eq. (5)
        if step:
            X[i] = X[i] + (t - t_last) * X[n + i]
        X[n + i] = e
        a[i] = ad[i] - P[1 + n + i] * (v[i] - vd[i]) - P[1 + i] * e - P[1 + 2 * n + i] * X[i]
    X[2 * n] = t


# the single run's kernels take the buffers of a :class:`~rptc_pin.util.jit.BufferTable`
# [q, v, R = [q_d | q̇_d | q̈_d | t] (T, 3n + 1), P, Xa = [X | a_cmd], τ, u | n, T]
_TAB_N = 7  # the slot of n (T next)


@njit(cache=True)
def _command_row(k, tab) -> None:
    """_command at sample k of the bound reference, a_cmd into the end of Xa."""
    n, T = table_int(tab, _TAB_N), table_int(tab, _TAB_N + 1)
    q, v, R = f64_view(tab, 0, n), f64_view(tab, 1, n), f64_view(tab, 2, (T, 3 * n + 1))
    x = 2 * n + 1
    P, Xa = f64_view(tab, 3, 1 + 6 * n), f64_view(tab, 4, x + n)
    _command(R[k, 3 * n], q, v, R[k, :n], R[k, n : 2 * n], R[k, 2 * n : 3 * n], P, Xa[:x], Xa[x:])


@njit(cache=True)
def _finish_row(tab) -> None:
    """_finish of the table's τ (rnea's output) into its u."""
    n = table_int(tab, _TAB_N)
    _finish(f64_view(tab, 1, n), f64_view(tab, 5, n), f64_view(tab, 3, 1 + 6 * n), f64_view(tab, 6, n))


@njit(cache=True)
def _command_batch(k, t, Q, V, R, P, X, rows, A) -> None:
    """_command at sample k for every row b of (Q, V), (m, n), state X[rows[b]], into A[b]."""
    n = Q.shape[1]
    for b in range(Q.shape[0]):
        _command(t[k], Q[b], V[b], R[k, :n], R[k, n : 2 * n], R[k, 2 * n :], P, X[rows[b]], A[b])


@njit(cache=True)
def _finish(v, tau, P, u) -> None:
    """u = τ (+ b̂q̇ + F̂_c tanh(q̇/v_b) with a friction estimate), (n,) [N·m]."""
    n = v.shape[0]
    fr = P[_FRICTION] != 0.0
    for i in range(n):
        x = tau[i]
        if fr:
            x = x + friction_compensation(v[i], P[1 + 3 * n + i], P[1 + 4 * n + i], P[1 + 5 * n + i])
        u[i] = x


@njit(cache=True)
def _finish_batch(V, U, P) -> None:
    """_finish in place for every row b of V (m, n): U[b] += τ̂_f."""
    for b in range(V.shape[0]):
        _finish(V[b], U[b], P, U[b])
