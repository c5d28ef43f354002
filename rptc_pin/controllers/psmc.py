"""PSMC: the predefined-time sliding mode control the paper compares against, eqs. (38)–(43).

The paper ports the sliding surface and controller of its Ref. [47] to robot arms::

    S   = ė + Sig^(1/2)(z)                                                       (38)
    z   = Sig²(ė) + 2 γ1² diag{exp(|e_i|^p1)} Sig^q1(e)                           (40)
    u_r = −γ1² (q1 + p1 diag{|e_i|^p1}) diag{|e_i|^(q1−1)} diag{exp(|e_i|^p1)} Sgn(S)
          − k Sgn(S) − γ2 diag{exp(α2 |S_i|^p2)} Sig^(β2 q2)(S)                  (39)
    k   = b0 + b1 ‖q‖ + b2 ‖q̇‖²                                                   (41)
    γ1  = 2^((1 − q1/2)/p1) Γ((1 − q1/2)/p1) / (p1 Tc1)                           (42)
    γ2  = α2^((β2 q2 − 1)/p2) Γ((1 − β2 q2)/p2) / (p2 Tc2)                        (43)

with e = q − q_d, ė = q̇ − q̇_d (5) and sig^r(x) = |x|^r sign(x) (4). Every diag{·} acts
elementwise, so the law is evaluated joint by joint, in one compiled kernel (:func:`_law`)
that :meth:`PSMC.compute_torque` and the simulator's fast path (:meth:`PSMC.compiled_law`,
single and batched) both call. The law calls no Pinocchio function.

Readings (see ``docs/paper-notes.md``):

* u_r of (39) is implemented exactly as printed: it *is* the joint torque, with no model
  compensation (no M̂, Ĉ, ĝ), so gravity is fought by the switching gain k alone.
* (43) is printed with ``· p2 Tc2``; it divides by p2·Tc2 like (42) divides by p1·Tc1
  (the same number for the paper's p2 = Tc2 = 1).
* Sgn is the hard signum (3), as printed (no smoothing).

All exponents are ≥ 0 under the rules of :class:`PSMCParams` (q1 ≥ 1, p1, p2 > 0,
β2 q2 > 0), so no 0^negative power can occur.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import ClassVar

import numpy as np
from numba import njit

from ..errors import DivergenceError
from ..sim.log import batch_buffer
from ..util.jit import BufferTable, entry_point, f64_view, table_int
from ._kernels import power, sign
from .base import (
    CompiledLaw,
    Controller,
    ControllerContext,
    Params,
    Reference,
    SampledReference,
    StateViews,
    check_state_buffers,
    require,
)
from .base import number as _number

__all__ = ["PSMC", "PSMCParams", "psmc_gains"]

#: Largest argument of exp(·) that stays finite in float64.
_EXP_MAX = 709.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class PSMCParams(Params):
    """Parameters of the PSMC (38)–(43); defaults are the paper's Table 1.

    Attributes:
        q1: exponent of the surface, 1 ≤ q1 < 2 [-].
        p1: exponent inside exp(|e|^p1), > 0 [-].
        Tc1: predefined time of the sliding phase in (42), > 0 [s].
        q2: exponent of the reaching law, > 0, with β2·q2 < 1 [-].
        p2: exponent inside exp(α2 |S|^p2), > 0 [-].
        Tc2: predefined time of the reaching phase in (43), > 0 [s].
        alpha2: weight inside exp(α2 |S|^p2), > 0 [-].
        beta2: exponent factor of Sig^(β2 q2)(S), > 0, with β2·q2 < 1 [-].
        b0, b1, b2: coefficients of the switching gain k of (41), > 0
            [N·m, N·m/rad, N·m·s²/rad²].
    """

    q1: float = 1.2
    p1: float = 1.0
    Tc1: float = 1.0
    q2: float = 0.5
    p2: float = 1.0
    Tc2: float = 1.0
    alpha2: float = 0.001
    beta2: float = 1.0
    b0: float = 12.0
    b1: float = 2.2
    b2: float = 2.8

    #: search space of ``rptc-pin tune`` (Tc1, Tc2 are the law's specification: fixed)
    tunable: ClassVar[Mapping[str, tuple]] = {
        "q1": (1.0, 1.95), "p1": (0.5, 2.0), "q2": (0.1, 0.95), "p2": (0.5, 2.0), "alpha2": (1e-4, 1.0, "log"),
        "beta2": (0.1, 1.5), "b0": (0.1, 100.0, "log"), "b1": (0.01, 30.0, "log"), "b2": (0.01, 30.0, "log"),
    }  # fmt: skip

    def validate(self, n: int) -> None:
        """Check the rules stated under (39)–(43); ``n`` is the DOF (unused: all scalars)."""
        w = "psmc"
        v = {f.name: _number(w, f.name, getattr(self, f.name)) for f in dataclasses.fields(self)}
        require(1.0 <= v["q1"] < 2.0, f"{w}: q1 must be in [1, 2), got {v['q1']:g}")
        for key in ("p1", "Tc1", "q2", "p2", "Tc2", "alpha2", "beta2", "b0", "b1", "b2"):
            require(v[key] > 0.0, f"{w}: {key} must be > 0, got {v[key]:g}")
        bq = v["beta2"] * v["q2"]
        require(bq < 1.0, f"{w}: beta2*q2 must be < 1, got {v['beta2']:g}*{v['q2']:g} = {bq:g}")


def psmc_gains(params: PSMCParams) -> tuple[float, float]:
    """γ1 of (42) and γ2 of (43) (the latter divided by p2·Tc2, see the module notes).

    Returns:
        ``(gamma1, gamma2)`` [-].
    """
    p = params
    a1 = (1.0 - p.q1 / 2.0) / p.p1  # Γ argument of (42), > 0 since q1 < 2
    gamma1 = 2.0**a1 * math.gamma(a1) / (p.p1 * p.Tc1)
    a2 = (1.0 - p.beta2 * p.q2) / p.p2  # Γ argument of (43), > 0 since β2 q2 < 1
    gamma2 = p.alpha2 ** (-a2) * math.gamma(a2) / (p.p2 * p.Tc2)
    return gamma1, gamma2


class PSMC(Controller):
    """Predefined-time sliding mode control (38)–(43), model-free, hard sign.

    Args:
        context: the nominal model is used only for the DOF n (the law has no model term).
        params: :class:`PSMCParams`.
    """

    name = "psmc"
    Params = PSMCParams

    def __init__(self, context: ControllerContext, params: PSMCParams) -> None:
        super().__init__(context, params)
        p = params
        self.gamma1, self.gamma2 = psmc_gains(p)  # (42), (43) [-]
        self._g1sq = self.gamma1**2
        self._P = np.array(
            [self._g1sq, self.gamma2, p.q1, p.p1, p.p2, p.alpha2, p.beta2 * p.q2, p.b0, p.b1, p.b2], dtype=np.float64
        )  # the kernel's parameters, layout _G1SQ … _B2
        self._S = np.zeros(self.n)

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """Torque u_r of (39), (n,) [N·m].

        Raises:
            DivergenceError: exp(|e|^p1) or exp(α2 |S|^p2) would overflow.
        """
        q = np.ascontiguousarray(q, dtype=np.float64)
        v = np.ascontiguousarray(v, dtype=np.float64)
        ref_q, ref_v = (np.ascontiguousarray(x, dtype=np.float64) for x in ref[:2])
        u, S, st = np.empty(self.n), np.empty(self.n), np.empty(2)
        if _law(q, v, ref_q, ref_v, self._P, u, S, st) != _OK:
            raise _overflow(st)
        self._S = S
        return u

    @classmethod
    def has_batched_law(cls) -> bool:
        """True: :meth:`compiled_law` steps any number of states (unless a subclass overrides
        :meth:`compute_torque`)."""
        return cls.compute_torque is PSMC.compute_torque

    def compiled_law(self, reference: SampledReference, state: StateViews) -> CompiledLaw | None:
        """The law bound to a sampled reference and to the simulator's state buffers (the
        protocol of :meth:`rptc_pin.controllers.rptc.RPTC.compiled_law`): the kernel of
        :meth:`compute_torque`, for one state or row by row for B, S logged per run.

        Returns None for a subclass that overrides :meth:`compute_torque`.

        Raises:
            ValueError: for one state, ``state.q[0]`` or ``state.v[0]`` is not an (n,)
                C-contiguous float64 array.
        """
        if type(self).compute_torque is not PSMC.compute_torque:
            return None
        n = self.n
        Q, V, rows = state.q, state.v, state.rows
        B = Q.shape[0]
        R = np.ascontiguousarray(np.hstack([reference.q, reference.v]), dtype=np.float64)  # (T, 2n)
        L = batch_buffer(B, R.shape[0], n)  # logged S per run and sample, (B, T, n)
        U = np.empty((B, n))  # [N·m]
        ST = np.zeros((B, 2))  # per running row: [status, the |e| or |S| that overflowed]
        P = self._P

        def failure(i: int) -> DivergenceError | None:
            return None if ST[i, 0] == _OK else _overflow(ST[i])

        if B == 1:
            q, v, u, L0, st = Q[0], V[0], U[0], L[0], ST[0]
            check_state_buffers("psmc", n, q, v)
            # the kernel's buffers as one integer (BufferTable)
            table = BufferTable([q, v, R, P, u, L0, st], (n, R.shape[0]))
            tab = table.address
            kernel = entry_point(_step_row, 0, tab)

            def step(k: int, m: int, _keep=table) -> int:  # _keep: the table's buffers live with the law
                return kernel(k, tab)

        else:
            strided = np.zeros((2, 2, 1))[:, 0]  # (m, n) views of any strides
            kernel = entry_point(_step_batch, 0, strided, strided, R, P, U, rows, L, ST)

            def step(k: int, m: int) -> int:
                return kernel(k, Q[:m], V[:m], R, P, U, rows, L, ST)

        return CompiledLaw(step=step, torque=U, failure=failure, internals={"S": L})

    def internals(self) -> dict[str, np.ndarray]:
        """The sliding variable S of (38) at the last call, (n,) [rad/s]."""
        return {"S": self._S.copy()}

    def reset(self) -> None:
        """Forget the last S."""
        self._S = np.zeros(self.n)


def _overflow(st: np.ndarray) -> DivergenceError:
    """The error of a kernel status [code, max |e| or max |S|]."""
    if st[0] == _EXP_E:
        return DivergenceError(f"psmc: exp(|e|^p1) overflows (max |e| = {st[1]:.3g} rad)")
    return DivergenceError(f"psmc: exp(α2 |S|^p2) overflows (max |S| = {st[1]:.3g})")


# --- the law, compiled (numba, no fast-math: IEEE arithmetic in the written order) -------------

_OK, _EXP_E, _EXP_S = 0, 1, 2  # kernel status: evaluated, exp(|e|^p1) or exp(α2|S|^p2) overflows
_G1SQ, _G2, _Q1, _P1, _P2, _ALPHA2, _BQ2, _B0, _B1, _B2 = range(10)  # layout of P


@njit(cache=True)
def _law(q, v, qd, vd, P, u, S, st) -> int:
    """u_r of (39) into u (n,) [N·m] and S of (38) into S (n,); returns _OK, or _EXP_E / _EXP_S
    with st = [status, max |e| or max |S|] (u, S then unspecified)."""
    n = q.shape[0]
    g1sq, q1, p1 = P[_G1SQ], P[_Q1], P[_P1]
    max_ae, max_p1 = 0.0, 0.0
    for i in range(n):
        ae = abs(q[i] - qd[i])
        x = power(ae, p1)  # |e_i|^p1
        max_ae, max_p1 = max(max_ae, ae), max(max_p1, x)
    if max_p1 > _EXP_MAX:
        st[0], st[1] = _EXP_E, max_ae
        return _EXP_E
    alpha2, p2 = P[_ALPHA2], P[_P2]
    max_aS, max_arg = 0.0, 0.0
    qq, vv = 0.0, 0.0
    for i in range(n):
        e = q[i] - qd[i]  # [rad], eq. (5)
        de = v[i] - vd[i]  # [rad/s]
        ae = abs(e)
        exp_e = math.exp(power(ae, p1))  # exp(|e_i|^p1)
        z = abs(de) * de + (2.0 * g1sq) * exp_e * (power(ae, q1) * sign(e))  # (40) [rad²/s²]
        s = de + math.sqrt(abs(z)) * sign(z)  # (38) [rad/s]
        S[i] = s
        aS = abs(s)
        max_aS, max_arg = max(max_aS, aS), max(max_arg, alpha2 * power(aS, p2))
        qq += q[i] * q[i]
        vv += v[i] * v[i]
    if max_arg > _EXP_MAX:
        st[0], st[1] = _EXP_S, max_aS
        return _EXP_S
    k = P[_B0] + P[_B1] * math.sqrt(qq) + P[_B2] * vv  # (41) [N·m]
    g2, bq2 = P[_G2], P[_BQ2]
    for i in range(n):
        ae = abs(q[i] - qd[i])
        ae_p1 = power(ae, p1)
        sg = sign(S[i])
        aS = abs(S[i])
        x = -g1sq * (q1 + p1 * ae_p1) * power(ae, q1 - 1.0) * math.exp(ae_p1) * sg  # (39), term by term
        x = x - k * sg
        u[i] = x - g2 * math.exp(alpha2 * power(aS, p2)) * (power(aS, bq2) * sg)
    st[0] = _OK
    return _OK


@njit(cache=True)
def _step_row(k, tab) -> int:
    """_law at sample k of the bound reference R = [q_d | q̇_d], (T, 2n), S into L[k], on the
    buffers of a :class:`~rptc_pin.util.jit.BufferTable` [q, v, R, P, u, L, st | n, T]: 0, or 1
    with the status in st."""
    n, T = table_int(tab, 7), table_int(tab, 8)
    q, v, u = f64_view(tab, 0, n), f64_view(tab, 1, n), f64_view(tab, 4, n)
    R, L = f64_view(tab, 2, (T, 2 * n)), f64_view(tab, 5, (T, n))
    st = _law(q, v, R[k, :n], R[k, n:], f64_view(tab, 3, _B2 + 1), u, L[k], f64_view(tab, 6, 2))
    return 0 if st == _OK else 1


@njit(cache=True)
def _step_batch(k, Q, V, R, P, U, rows, L, ST) -> int:
    """_law at sample k for every row b of (Q, V), (m, n): torque into U[b], S into
    L[rows[b], k] ((B, T, n)), status into ST[b]; returns how many failed."""
    n = Q.shape[1]
    failed = 0
    for b in range(Q.shape[0]):
        if _law(Q[b], V[b], R[k, :n], R[k, n:], P, U[b], L[rows[b], k], ST[b]) != _OK:
            failed += 1
    return failed
