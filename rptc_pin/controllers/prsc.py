"""PRSC: the predefined-time robust stabilization control compared against, eqs. (44)–(50).

With e = q − q_d, ė = q̇ − q̇_d (5)::

    q̇_m = q̇_d − α e,   q̈_m = q̈_d − α ė                                         (45)
    S    = q̇ − q̇_m                                                              (44)
    u_r  = u_r1 + u_r2 + Ŷ_r                                                     (46)
    u_r1 = −π/(η Tc) (γ^(1−η/2) ‖S‖^(−η) + γ^(1+η/2) ‖S‖^η) S      if ‖S‖ ≥ δ   (47), (50)
           −π/(η Tc) (γ^(1−η/2) δ^(−η)   + γ^(1+η/2) δ^η)   S      if ‖S‖ < δ
    u_r2 = −k S/‖S‖   if ‖S‖ ≥ δ,    −(k/δ) S   if ‖S‖ < δ                         (48)
    Ŷ_r  = M̂(q) q̈_m + Ĉ(q, q̇) q̇_m + ĝ(q)                                         (49)

Readings (see ``docs/paper-notes.md``): (48) is printed ``−k‖S‖/‖S‖``, which is a scalar; it
means the unit vector −k S/‖S‖ (the only reading that is continuous at ‖S‖ = δ with the inner
branch −(k/δ) S). M̂, Ĉ, ĝ are the nominal model, Ĉ the Christoffel Coriolis matrix that
Pinocchio computes. Both branches of (47) and (48) meet continuously at ‖S‖ = δ, and ‖S‖^(−η)
is only evaluated for ‖S‖ ≥ δ > 0.

Ŷ_r is computed in two Pinocchio passes: ``rnea(q, 0, q̈_m) = M̂ q̈_m + ĝ`` and
``computeCoriolisMatrix(q, q̇) @ q̇_m``. A batch of B states takes the first of all states at
once (``rneaInParallel``) and the Coriolis matrix state by state (it has no batched twin; the
polarisation Ĉ(q, q̇)q̇_m = ¼(n₀(q, q̇ + q̇_m) − n₀(q, q̇ − q̇_m)) with two batched RNEAs of a
gravity-free model would do, but its rounding, ≈ 1e-14 relative, grows past 1e-10 within
0.1 s in PRSC's stiff saturated loop on UR5, so batched runs would no longer be single runs).

The arithmetic is compiled (numba): :func:`_reference` gives q̈_m (and q̇ ± q̇_m) before the
Pinocchio passes, :func:`_law` the rest; :meth:`PRSC.compute_torque` and the simulator's fast
path (:meth:`PRSC.compiled_law`) call the same two kernels.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import ClassVar

import numpy as np
import pinocchio as pin
from numba import njit

from ..sim.log import batch_buffer
from ..util.jit import BufferTable, entry_point, f64_view, table_int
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
from .base import number as _number

__all__ = ["PRSC", "PRSCParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class PRSCParams(Params):
    """Parameters of the PRSC (44)–(50); defaults are the paper's Table 1.

    Attributes:
        alpha: gain of the reference velocity q̇_m of (45), > 0, scalar or per joint [1/s].
        gamma: weight γ of (47)/(50), > 0 [-].
        eta: exponent η of (47)/(50), > 0 [-].
        Tc: predefined time of (47)/(50), > 0 [s].
        k: switching gain of (48), > 0 [N·m].
        delta: boundary-layer width δ of (47)/(48), > 0 [rad/s].
    """

    alpha: float | list[float] | tuple[float, ...] = 5.0
    gamma: float = 0.03
    eta: float = 0.5
    Tc: float = 1.0
    k: float = 150.0
    delta: float = 0.2

    #: search space of ``rptc-pin tune`` (Tc is the law's specification: fixed)
    tunable: ClassVar[Mapping[str, tuple]] = {
        "alpha": (0.5, 50.0, "log"), "gamma": (1e-3, 1.0, "log"), "eta": (0.1, 1.0), "k": (1.0, 500.0, "log"),
        "delta": (0.01, 1.0, "log"),
    }  # fmt: skip

    def validate(self, n: int) -> None:
        """Every parameter must be > 0 (text under (50)); ``alpha`` may be per joint."""
        w = "prsc"
        joint_vector(self.alpha, n, f"{w}: alpha")
        for key in ("gamma", "eta", "Tc", "k", "delta"):
            x = _number(w, key, getattr(self, key))
            require(x > 0.0, f"{w}: {key} must be > 0, got {x:g}")


class PRSC(Controller):
    """Predefined-time robust stabilization control (44)–(50) on the nominal model.

    Args:
        context: holds the nominal model used for M̂, Ĉ, ĝ of (49).
        params: :class:`PRSCParams`.
    """

    name = "prsc"
    Params = PRSCParams

    def __init__(self, context: ControllerContext, params: PRSCParams) -> None:
        super().__init__(context, params)
        p = params
        self.model = context.nominal
        self.data = self.model.createData()
        self.alpha = joint_vector(p.alpha, self.n, "prsc: alpha")  # (n,) [1/s]
        c = math.pi / (p.eta * p.Tc)  # [1/s]
        self._c_lo = p.gamma ** (1.0 - p.eta / 2.0)  # γ^(1−η/2)
        self._c_hi = p.gamma ** (1.0 + p.eta / 2.0)  # γ^(1+η/2)
        self._c = c
        # inner-branch gain of (47) + (48), ‖S‖ < δ  [N·m·s/rad]
        self._k_in = c * (self._c_lo * p.delta ** (-p.eta) + self._c_hi * p.delta**p.eta)
        self._k_in += p.k / p.delta
        self._zero = np.zeros(self.n)
        self._zero.setflags(write=False)
        self._P = np.concatenate([[self._c, self._c_lo, self._c_hi, p.eta, p.k, p.delta, self._k_in], self.alpha])
        self._S = np.zeros(self.n)

    @property
    def predefined_time(self) -> float:
        """Tc of (47)/(50) [s]: the sliding variable S of (44) reaches 0 within it. On S = 0 the
        error obeys ė = −α e (45) and decays only exponentially, so "e settled by Tc" is a
        stricter test than the law's own promise."""
        return float(self.params.Tc)

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """Torque u_r of (46), (n,) [N·m]."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        v = np.ascontiguousarray(v, dtype=np.float64)
        ref_q, ref_v, ref_a = (np.ascontiguousarray(x, dtype=np.float64) for x in ref)
        n = self.n
        qdd_m, u, S = np.empty(n), np.empty(n), np.empty(n)
        _reference(q, v, ref_q, ref_v, ref_a, self._P, qdd_m)  # (45)
        Y = pin.rnea(self.model, self.data, q, self._zero, qdd_m)  # M̂ q̈_m + ĝ, (49)
        C = pin.computeCoriolisMatrix(self.model, self.data, q, v)  # Ĉ(q, q̇), (n, n)
        _law(q, v, Y, C, ref_q, ref_v, self._P, u, S)
        self._S = S
        return u

    @classmethod
    def has_batched_law(cls) -> bool:
        """True: :meth:`compiled_law` steps any number of states (unless a subclass overrides
        :meth:`compute_torque`)."""
        return cls.compute_torque is PRSC.compute_torque

    def compiled_law(self, reference: SampledReference, state: StateViews) -> CompiledLaw | None:
        """The law bound to a sampled reference and to the simulator's state buffers (the
        protocol of :meth:`rptc_pin.controllers.rptc.RPTC.compiled_law`), the kernels of
        :meth:`compute_torque` (the same bits). One state: its two Pinocchio passes; B
        states: M̂ q̈_m + ĝ of all as one ``rneaInParallel``, Ĉ per state (module docstring).
        S is logged per run.

        Returns None for a subclass that overrides :meth:`compute_torque`.

        Raises:
            ValueError: for one state, ``state.q[0]`` or ``state.v[0]`` is not an (n,)
                C-contiguous float64 array.
        """
        if type(self).compute_torque is not PRSC.compute_torque:
            return None
        n = self.n
        Q, V, rows = state.q, state.v, state.rows
        B = Q.shape[0]
        R = reference.stacked()  # (T, 3n)
        L = batch_buffer(B, R.shape[0], n)  # logged S per run and sample, (B, T, n)
        U = np.empty((B, n))  # [N·m]
        P = self._P
        model, data = self.model, self.data
        rnea, coriolis = pin.rnea, pin.computeCoriolisMatrix
        if B == 1:
            q, v, u, L0 = Q[0], V[0], U[0], L[0]
            check_state_buffers("prsc", n, q, v)
            qdd_m, zero = np.empty(n), self._zero
            # the kernels' buffers as one integer (BufferTable): M̂ q̈_m + ĝ and Ĉ read where rnea
            # and computeCoriolisMatrix write them, the data's own tau and C (column-major: its
            # transpose is the C-ordered buffer; computeCoriolisMatrix leaves tau as rnea wrote it)
            table = BufferTable([q, v, R, P, qdd_m, data.tau, data.C.T, u, L0], (n, R.shape[0]), owner=data)
            tab = table.address
            pre, law = entry_point(_reference_row, 0, tab), entry_point(_law_row1, 0, tab)

            def step(k: int, m: int, _keep=table) -> int:  # _keep: the table's buffers live with the law
                pre(k, tab)  # q̈_m, what rnea reads
                rnea(model, data, q, zero, qdd_m)
                coriolis(model, data, q, v)
                law(k, tab)
                return 0

        else:
            threads = max(int(state.num_threads), 1)
            pool = pin.ModelPool(model, threads)
            A, Y0, Z = np.empty((B, n)), np.empty((B, n)), np.zeros((B, n))  # q̈_m; M̂ q̈_m + ĝ; 0
            rnea_par = pin.rneaInParallel
            qs, vs = [Q[b] for b in range(B)], [V[b] for b in range(B)]  # running row b, views that stay valid
            strided = np.zeros((2, 2, 1))[:, 0]  # (m, n) views of any strides
            pre = entry_point(_reference_batch, 0, strided, strided, R, P, A)
            C = coriolis(model, data, qs[0], vs[0])  # its type
            law = entry_point(_law_row, 0, 0, strided, strided, Y0, C, R, P, U, rows, L)

            def step(k: int, m: int) -> int:
                q = Q[:m]
                pre(k, q, V[:m], R, P, A)
                rnea_par(threads, pool, q.T, Z[:m].T, A[:m].T, Y0[:m].T)
                for b in range(m):
                    law(k, b, Q, V, Y0, coriolis(model, data, qs[b], vs[b]), R, P, U, rows, L)
                return 0

        return CompiledLaw(step=step, torque=U, failure=lambda i: None, internals={"S": L})

    def internals(self) -> dict[str, np.ndarray]:
        """The sliding variable S of (44) at the last call, (n,) [rad/s]."""
        return {"S": self._S.copy()}

    def reset(self) -> None:
        """Forget the last S."""
        self._S = np.zeros(self.n)


# --- the law, compiled (numba, no fast-math: IEEE arithmetic in the written order) -------------

_C, _C_LO, _C_HI, _ETA, _K, _DELTA, _K_IN, _ALPHA = range(8)  # layout of P (α per joint last)


@njit(cache=True)
def _reference(q, v, qd, vd, ad, P, qdd_m) -> None:
    """q̈_m = q̈_d − α ė of (45) into qdd_m (n,) [rad/s²]."""
    for i in range(q.shape[0]):
        qdd_m[i] = ad[i] - P[_ALPHA + i] * (v[i] - vd[i])


@njit(cache=True)
def _finish(q, v, Y, qd, vd, P, u, S) -> None:
    """u_r = Ŷ − gain·S of (46)–(48) from Ŷ (n,) [N·m]; S of (44) into S."""
    n = q.shape[0]
    ss = 0.0
    for i in range(n):
        s = v[i] - (vd[i] - P[_ALPHA + i] * (q[i] - qd[i]))  # (44) [rad/s]
        S[i] = s
        ss += s * s
    nS = math.sqrt(ss)
    eta = P[_ETA]
    if nS >= P[_DELTA]:  # (50) + (48), outer branches: u_r0 − k S/‖S‖
        gain = P[_C] * (P[_C_LO] * nS ** (-eta) + P[_C_HI] * nS**eta) + P[_K] / nS
    else:
        gain = P[_K_IN]  # (47) + (48), inner branches
    for i in range(n):
        u[i] = Y[i] - gain * S[i]


@njit(cache=True)
def _law(q, v, Y0, C, qd, vd, P, u, S) -> None:
    """u_r of (46) from Y0 = M̂ q̈_m + ĝ (n,) and Ĉ(q, q̇) (n, n): Ŷ = Y0 + Ĉ q̇_m (49) into u
    first, then :func:`_finish`."""
    n = q.shape[0]
    for i in range(n):
        x = 0.0
        for j in range(n):
            x += C[i, j] * (vd[j] - P[_ALPHA + j] * (q[j] - qd[j]))
        u[i] = Y0[i] + x
    _finish(q, v, u, qd, vd, P, u, S)


# the single run's kernels take the buffers of a :class:`~rptc_pin.util.jit.BufferTable`
# [q, v, R = [q_d | q̇_d | q̈_d] (T, 3n), P, q̈_m, Y0 = M̂ q̈_m + ĝ, Ĉᵀ (n, n), u, L | n, T]
_TAB_N = 9  # the slot of n (T next)


@njit(cache=True)
def _reference_row(k, tab) -> None:
    """_reference at sample k of the bound reference, q̈_m into its slot of the table."""
    n, T = table_int(tab, _TAB_N), table_int(tab, _TAB_N + 1)
    q, v, R = f64_view(tab, 0, n), f64_view(tab, 1, n), f64_view(tab, 2, (T, 3 * n))
    _reference(q, v, R[k, :n], R[k, n : 2 * n], R[k, 2 * n :], f64_view(tab, 3, _ALPHA + n), f64_view(tab, 4, n))


@njit(cache=True)
def _law_row1(k, tab) -> None:
    """_law at sample k of the bound reference from the table's Y0 and Ĉ (Ĉᵀ's transpose);
    torque into u, S into L[k]."""
    n, T = table_int(tab, _TAB_N), table_int(tab, _TAB_N + 1)
    q, v, R = f64_view(tab, 0, n), f64_view(tab, 1, n), f64_view(tab, 2, (T, 3 * n))
    Y0, C = f64_view(tab, 5, n), f64_view(tab, 6, (n, n)).T
    L = f64_view(tab, 8, (T, n))
    _law(q, v, Y0, C, R[k, :n], R[k, n : 2 * n], f64_view(tab, 3, _ALPHA + n), f64_view(tab, 7, n), L[k])


@njit(cache=True)
def _reference_batch(k, Q, V, R, P, A) -> None:
    """_reference at sample k for every row b of (Q, V), (m, n), into A[b]."""
    n = Q.shape[1]
    for b in range(Q.shape[0]):
        _reference(Q[b], V[b], R[k, :n], R[k, n : 2 * n], R[k, 2 * n :], P, A[b])


@njit(cache=True)
def _law_row(k, b, Q, V, Y0, C, R, P, U, rows, L) -> None:
    """_law at sample k for running row b from Y0[b] = M̂ q̈_m + ĝ and its Ĉ: torque into U[b],
    S into L[rows[b], k]."""
    n = Q.shape[1]
    _law(Q[b], V[b], Y0[b], C, R[k, :n], R[k, n : 2 * n], P, U[b], L[rows[b], k])
