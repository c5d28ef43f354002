"""FTSMC: the nonsingular fast terminal sliding mode control compared against, eqs. (53)–(57).

With e = q − q_d, ė = q̇ − q̇_d (5) and the nominal model M0, C0, g0::

    S   = e + Sig^Γ1(e) + Sig^Γ2(ė)                                             (53)
    u   = −M0(q) [ M2 S + (ζ + M1) b(S) + F2
                   + Γ2⁻¹ (I + Γ1 diag{|e|^(Γ1−1)}) Sig^(2−Γ2)(ė) ]              (54)
    ζ   = ‖M0⁻¹(q)‖ (c0 + c1 ‖q‖ + c2 ‖q̇‖²)                                     (55)
    F2  = −M0⁻¹(q) (C0(q, q̇) q̇ + g0(q)) − q̈_d                                   (56)
    b(S) = S/‖S‖ if S ≠ 0, else 0                                                (57)

Γ1, Γ2 are diagonal (scalars or per joint here) and act elementwise.

Why diag{|e|^(Γ1−1)} and not the printed diag{|ė|^(Γ1−I)}: on the nominal model
ë = M0⁻¹u + F2, so

    Ṡ = (I + Γ1 |e|^(Γ1−1)) ė + Γ2 |ė|^(Γ2−1) (M0⁻¹u + F2).

Putting (54) in, Γ2 |ė|^(Γ2−1) · Γ2⁻¹ (I + Γ1 |e|^(Γ1−1)) |ė|^(2−Γ2) sign(ė)
= (I + Γ1 |e|^(Γ1−1)) ė cancels the first term exactly, leaving
Ṡ = −Γ2 |ė|^(Γ2−1) (M2 S + (ζ + M1) b(S)) (+ the model error). That cancellation needs |e|,
the derivative of Sig^Γ1(e); with |ė| it does not happen.

Other readings (see ``docs/paper-notes.md``): c̄0, c̄1, c̄2 of (55) are the b̄0 = 12, b̄1 = 2.2,
b̄2 = 2.8 of the text; M0(q) is the full nominal M(q) (CRBA, joint armature included), not
the constant 6.9·I of the RPTC; ‖M0⁻¹‖ is the spectral norm, 1/λmin(M0); b(S) is the hard unit
vector, as printed.

Expanding (54) with (56), u = M0 a + C0 q̇ + g0 with
a = q̈_d − M2 S − (ζ + M1) b(S) − Γ2⁻¹ (1 + Γ1 |e|^(Γ1−1)) Sig^(2−Γ2)(ė), which is one RNEA
call; M0 itself (CRBA) is only needed for ζ. With Γ1 > 1 and 1 < Γ2 < 2 every exponent is > 0.

The arithmetic between the CRBA and the RNEA (S, λmin(M0) by
:func:`~rptc_pin.controllers._kernels.min_eigenvalue`, ζ, a) is one compiled kernel
(:func:`_law`) that :meth:`FTSMC.compute_torque` and the simulator's fast path
(:meth:`FTSMC.compiled_law`) both call. Pinocchio has no batched CRBA: a batch calls it per
state, then one ``rneaInParallel`` for all.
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
from ._kernels import min_eigenvalue, power, sign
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

__all__ = ["FTSMC", "FTSMCParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class FTSMCParams(Params):
    """Parameters of the FTSMC (53)–(57); defaults are the paper's (text under (58)).

    Attributes:
        Gamma1: exponent and weight Γ1 of Sig^Γ1(e), > 1, scalar or per joint [-].
        Gamma2: exponent and weight Γ2 of Sig^Γ2(ė), 1 < Γ2 < 2, scalar or per joint [-].
        M1: extra switching gain of (54), > 0 [rad/s²].
        M2: linear gain of (54), > 0 [1/s² per unit of S].
        c0, c1, c2: coefficients of the uncertainty bound in (55), > 0
            [N·m, N·m/rad, N·m·s²/rad²] (the text's b̄0, b̄1, b̄2).
    """

    Gamma1: float | list[float] | tuple[float, ...] = 2.0
    Gamma2: float | list[float] | tuple[float, ...] = 5.0 / 3.0
    M1: float = 2.0
    M2: float = 2.0
    c0: float = 12.0
    c1: float = 2.2
    c2: float = 2.8

    #: search space of ``rptc-pin tune``
    tunable: ClassVar[Mapping[str, tuple]] = {
        "Gamma1": (1.05, 4.0), "Gamma2": (1.05, 1.95), "M1": (0.1, 100.0, "log"), "M2": (0.1, 100.0, "log"),
        "c0": (0.1, 100.0, "log"), "c1": (0.01, 30.0, "log"), "c2": (0.01, 30.0, "log"),
    }  # fmt: skip

    def validate(self, n: int) -> None:
        """Γ1 > 1 (no 0^negative in |e|^(Γ1−1)), 1 < Γ2 < 2 (Sig^(2−Γ2), |ė|^(Γ2−1)), rest > 0."""
        w = "ftsmc"
        g1 = joint_vector(self.Gamma1, n, f"{w}: Gamma1")
        require(bool(np.all(g1 > 1.0)), f"{w}: Gamma1 must be > 1, got {g1.tolist()}")
        g2 = joint_vector(self.Gamma2, n, f"{w}: Gamma2")
        require(
            bool(np.all((g2 > 1.0) & (g2 < 2.0))),
            f"{w}: Gamma2 must be in (1, 2), got {g2.tolist()}",
        )
        for key in ("M1", "M2", "c0", "c1", "c2"):
            x = _number(w, key, getattr(self, key))
            require(x > 0.0, f"{w}: {key} must be > 0, got {x:g}")


class FTSMC(Controller):
    """Nonsingular fast terminal sliding mode control (53)–(57) on the nominal model.

    Args:
        context: holds the nominal model used for M0, C0, g0.
        params: :class:`FTSMCParams`.
    """

    name = "ftsmc"
    Params = FTSMCParams

    def __init__(self, context: ControllerContext, params: FTSMCParams) -> None:
        super().__init__(context, params)
        self.model = context.nominal
        self.data = self.model.createData()
        self.Gamma1 = joint_vector(params.Gamma1, self.n, "ftsmc: Gamma1")  # (n,) [-]
        self.Gamma2 = joint_vector(params.Gamma2, self.n, "ftsmc: Gamma2")  # (n,) [-]
        self._g1m1 = self.Gamma1 - 1.0  # Γ1 − 1 > 0
        self._2mg2 = 2.0 - self.Gamma2  # 2 − Γ2 > 0
        self._inv_g2 = 1.0 / self.Gamma2  # Γ2⁻¹
        p = params
        self._P = np.concatenate(
            [[p.M1, p.M2, p.c0, p.c1, p.c2], self.Gamma1, self.Gamma2, self._g1m1, self._2mg2, self._inv_g2]
        ).astype(np.float64)  # the kernel's parameters
        self._W = np.empty((self.n + 2, self.n))  # scratch of min_eigenvalue
        self._S = np.zeros(self.n)

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """Torque u_ft of (54), (n,) [N·m]."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        v = np.ascontiguousarray(v, dtype=np.float64)
        ref_q, ref_v, ref_a = (np.ascontiguousarray(x, dtype=np.float64) for x in ref)
        a, S = np.empty(self.n), np.empty(self.n)
        M0 = pin.crba(self.model, self.data, q)  # (n, n) [kg·m²], upper triangle
        _law(q, v, M0, ref_q, ref_v, ref_a, self._P, a, S, self._W)
        self._S = S
        return pin.rnea(self.model, self.data, q, v, a)  # u = M0 a + C0 q̇ + g0, (n,) [N·m]

    @classmethod
    def has_batched_law(cls) -> bool:
        """True: :meth:`compiled_law` steps any number of states (unless a subclass overrides
        :meth:`compute_torque`)."""
        return cls.compute_torque is FTSMC.compute_torque

    def compiled_law(self, reference: SampledReference, state: StateViews) -> CompiledLaw | None:
        """The law bound to a sampled reference and to the simulator's state buffers (the
        protocol of :meth:`rptc_pin.controllers.rptc.RPTC.compiled_law`), the kernel of
        :meth:`compute_torque`: one state, ``crba``, the kernel, ``rnea`` (on a Data of its own,
        whose ``tau`` buffer is the law's torque); B states, ``crba``
        and the kernel per state, then one ``rneaInParallel`` into the torque buffer. S is
        logged per run.

        Returns None for a subclass that overrides :meth:`compute_torque`.

        Raises:
            ValueError: for one state, ``state.q[0]`` or ``state.v[0]`` is not an (n,)
                C-contiguous float64 array.
        """
        if type(self).compute_torque is not FTSMC.compute_torque:
            return None
        n = self.n
        Q, V, rows = state.q, state.v, state.rows
        B = Q.shape[0]
        R = reference.stacked()  # (T, 3n)
        L = batch_buffer(B, R.shape[0], n)  # logged S per run and sample, (B, T, n)
        U, A = np.empty((B, n)), np.empty((B, n))  # torque [N·m], commanded q̈ [rad/s²]
        P, W, model, data, crba = self._P, self._W, self.model, self.data, pin.crba
        if B == 1:
            q, v, L0 = Q[0], V[0], L[0]
            check_state_buffers("ftsmc", n, q, v)
            Wa = np.empty((n + 3, n))  # [a | scratch of min_eigenvalue]: one kernel argument
            a = Wa[0]
            rnea, data = pin.rnea, model.createData()
            U = data.tau[np.newaxis, :]  # the torque is rnea's own output buffer
            # the kernel's buffers as one integer (BufferTable): M0 read where crba writes it, the
            # data's own M (column-major: its transpose is the C-ordered buffer)
            table = BufferTable([q, v, data.M.T, R, P, Wa, L0], (n, R.shape[0]), owner=data)
            tab = table.address
            law = entry_point(_law_row1, 0, tab)

            def step(k: int, m: int, _keep=table) -> int:  # _keep: the table's buffers live with the law
                crba(model, data, q)
                law(k, tab)
                rnea(model, data, q, v, a)
                return 0

        else:
            threads = max(int(state.num_threads), 1)
            pool = pin.ModelPool(model, threads)
            rnea_par = pin.rneaInParallel
            qs = [Q[b] for b in range(B)]  # running row b's state, views that stay valid
            strided = np.zeros((2, 2, 1))[:, 0]  # (m, n) views of any strides
            law = entry_point(_law_row, 0, 0, strided, strided, crba(model, data, qs[0]), R, P, A, rows, L, W)

            def step(k: int, m: int) -> int:
                for b in range(m):
                    law(k, b, Q, V, crba(model, data, qs[b]), R, P, A, rows, L, W)
                rnea_par(threads, pool, Q[:m].T, V[:m].T, A[:m].T, U[:m].T)  # M0 a + C0 q̇ + g0
                return 0

        return CompiledLaw(step=step, torque=U, failure=lambda i: None, internals={"S": L})

    def internals(self) -> dict[str, np.ndarray]:
        """The sliding variable S of (53) at the last call, (n,)."""
        return {"S": self._S.copy()}

    def reset(self) -> None:
        """Forget the last S."""
        self._S = np.zeros(self.n)


# --- the law, compiled (numba, no fast-math: IEEE arithmetic in the written order) -------------

# layout of P: M1, M2, c0, c1, c2, then per joint Γ1, Γ2, Γ1 − 1, 2 − Γ2, Γ2⁻¹ (n each)
_M1, _M2, _C0, _C1, _C2, _JOINT = range(6)


@njit(cache=True)
def _law(q, v, M0, qd, vd, ad, P, a, S, W) -> None:
    """The commanded q̈ a of (54) + (56), (n,) [rad/s²], from M0 = CRBA(q) (upper triangle used);
    S of (53) into S. W: (n + 2, n) scratch."""
    n = q.shape[0]
    g1, g2, g1m1, tmg2, ig2 = _JOINT, _JOINT + n, _JOINT + 2 * n, _JOINT + 3 * n, _JOINT + 4 * n
    ss, qq, vv = 0.0, 0.0, 0.0
    for i in range(n):
        e = q[i] - qd[i]  # [rad], eq. (5)
        de = v[i] - vd[i]  # [rad/s]
        s = e + power(abs(e), P[g1 + i]) * sign(e) + power(abs(de), P[g2 + i]) * sign(de)  # (53)
        S[i] = s
        ss += s * s
        qq += q[i] * q[i]
        vv += v[i] * v[i]
    nS = math.sqrt(ss)
    lam_min = min_eigenvalue(M0, W)  # ‖M0⁻¹‖₂ = 1/λmin(M0)
    zeta = (P[_C0] + P[_C1] * math.sqrt(qq) + P[_C2] * vv) / lam_min  # (55)
    b = (zeta + P[_M1]) / nS if nS > 0.0 else 0.0  # (ζ + M1)/‖S‖ of (ζ + M1) b(S), (57)
    for i in range(n):
        e = q[i] - qd[i]
        de = v[i] - vd[i]
        x = ad[i] - P[_M2] * S[i]
        if nS > 0.0:
            x = x - b * S[i]
        corr = P[ig2 + i] * (1.0 + P[g1 + i] * power(abs(e), P[g1m1 + i]))
        a[i] = x - corr * (power(abs(de), P[tmg2 + i]) * sign(de))


@njit(cache=True)
def _law_row1(k, tab) -> None:
    """_law at sample k of the bound reference R = [q_d | q̇_d | q̈_d], (T, 3n), on the buffers of
    a :class:`~rptc_pin.util.jit.BufferTable` [q, v, M0ᵀ (n, n), R, P, Wa, L | n, T] (M0ᵀ: the
    C-ordered transpose of CRBA(q)'s column-major M): a into Wa[0] (the rest of Wa, (n + 3, n),
    is scratch); S into L[k]."""
    n, T = table_int(tab, 7), table_int(tab, 8)
    q, v, M0 = f64_view(tab, 0, n), f64_view(tab, 1, n), f64_view(tab, 2, (n, n)).T
    R, P = f64_view(tab, 3, (T, 3 * n)), f64_view(tab, 4, _JOINT + 5 * n)
    Wa, L = f64_view(tab, 5, (n + 3, n)), f64_view(tab, 6, (T, n))
    _law(q, v, M0, R[k, :n], R[k, n : 2 * n], R[k, 2 * n :], P, Wa[0], L[k], Wa[1:])


@njit(cache=True)
def _law_row(k, b, Q, V, M0, R, P, A, rows, L, W) -> None:
    """_law at sample k for running row b of (Q, V) (m, n), into A[b]; S into L[rows[b], k]."""
    n = Q.shape[1]
    _law(Q[b], V[b], M0, R[k, :n], R[k, n : 2 * n], R[k, 2 * n :], P, A[b], L[rows[b], k], W)
