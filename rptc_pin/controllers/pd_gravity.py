"""PD control with gravity compensation (textbook reference, not in the paper).

With e = q − q_d, ė = q̇ − q̇_d (the paper's eq. (5)) and the nominal gravity ĝ::

    u = −Kp e − Kd ė + ĝ(q) + τ̂_f(q̇)

where τ̂_f is the law's own friction estimate, zero unless ``friction_estimate`` is given.

For a constant q_d and an exact ĝ this is globally asymptotically stable for any Kp, Kd > 0;
with a wrong ĝ it leaves a steady-state error of about Kp⁻¹ (g − ĝ), and while q_d moves it
lags behind, since it has no feedforward.

With ``per_inertia = true`` the gains are given per unit of inertia and scaled per joint by
the joint's smallest effective inertia over sampled postures of the nominal model,
m_i = 1 / max_q (M̂⁻¹(q))_ii: Kp_i = kp·m_i, Kd_i = kd·m_i. One (kp [1/s²], kd [1/s]) pair then
suits every joint of an arm whose inertias span decades: a 1 ms sampled velocity loop needs
about Kd_i·dt·(M⁻¹)_ii < 2, which a shared Kd in N·m·s/rad breaks on light wrists and, near
postures where two joint axes align, a diagonal M̂_ii breaks on the shoulder.

The law's arithmetic is one compiled kernel (:func:`_law`) that :meth:`PDGravity.compute_torque`
and the simulator's fast path (:meth:`PDGravity.compiled_law`) both call, after ĝ(q):
``computeGeneralizedGravity`` for one state, ``rnea(q, 0, 0)`` of all states at once
(``rneaInParallel``) for a batch.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin
from numba import njit

from ..util.budget import MAX_POSTURES, check_count, check_seed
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

__all__ = ["PDGravity", "PDGravityParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class PDGravityParams(Params):
    """Gains of PD + gravity.

    Attributes:
        kp: stiffness Kp, > 0, scalar or per joint [N·m/rad].
        kd: damping Kd, > 0, scalar or per joint [N·m·s/rad].
        per_inertia: kp, kd are per unit inertia [1/s², 1/s], scaled by 1/max_q (M̂⁻¹)_ii.
        samples, seed: postures sampled for max_q (M̂⁻¹)_ii (with ``per_inertia``).
        friction_estimate: the law's own friction belief { viscous, coulomb, velocity_band }
            (:mod:`rptc_pin.controllers._friction`); its τ_f = b̂q̇ + F̂_c tanh(q̇/v_b) is added to u.
            None: no compensation.
    """

    kp: float | list[float] | tuple[float, ...] = 200.0
    kd: float | list[float] | tuple[float, ...] = 20.0
    per_inertia: bool = False
    samples: int = 200
    seed: int = 0
    friction_estimate: Mapping[str, Any] | None = None

    #: search space of ``rptc-pin tune`` [N·m/rad, N·m·s/rad] (per unit inertia with per_inertia)
    tunable: ClassVar[Mapping[str, tuple]] = {"kp": (1.0, 1e4, "log"), "kd": (0.1, 1000.0, "log")}

    def validate(self, n: int) -> None:
        """``kp`` and ``kd`` must be > 0 (scalar or n values)."""
        joint_vector(self.kp, n, "pd_gravity: kp")
        joint_vector(self.kd, n, "pd_gravity: kd")
        require(
            isinstance(self.per_inertia, bool),
            f"pd_gravity: per_inertia must be true or false, got {self.per_inertia!r}",
        )
        check_count(self.samples, "pd_gravity: samples", most=MAX_POSTURES)
        check_seed(self.seed, "pd_gravity: seed")
        friction_estimate(self.friction_estimate, n, "pd_gravity")


class PDGravity(Controller):
    """PD feedback plus the nominal gravity torque.

    Args:
        context: holds the nominal model used for ĝ.
        params: :class:`PDGravityParams`.
    """

    name = "pd_gravity"
    Params = PDGravityParams

    def __init__(self, context: ControllerContext, params: PDGravityParams) -> None:
        super().__init__(context, params)
        self.model = context.nominal
        self.data = self.model.createData()
        self.kp = joint_vector(params.kp, self.n, "pd_gravity: kp")  # (n,) [N·m/rad]
        self.kd = joint_vector(params.kd, self.n, "pd_gravity: kd")  # (n,) [N·m·s/rad]
        if params.per_inertia:
            m = _effective_inertia(self.model, params.samples, params.seed)  # (n,) [kg·m²]
            self.kp, self.kd = self.kp * m, self.kd * m
        self.friction = friction_estimate(params.friction_estimate, self.n, "pd_gravity")  # None: none
        self._P = _pack(self.kp, self.kd, self.friction)  # the kernel's parameters

    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """u = −Kp e − Kd ė + ĝ(q) (+ τ̂_f(q̇) with a friction estimate), (n,) [N·m]."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        v = np.ascontiguousarray(v, dtype=np.float64)
        ref_q, ref_v = (np.ascontiguousarray(x, dtype=np.float64) for x in ref[:2])
        u = np.empty(self.n)
        g = pin.computeGeneralizedGravity(self.model, self.data, q)  # (n,) [N·m]
        _law(q, v, g, ref_q, ref_v, self._P, u)
        return u

    @classmethod
    def has_batched_law(cls) -> bool:
        """True: :meth:`compiled_law` steps any number of states (unless a subclass overrides
        :meth:`compute_torque`)."""
        return cls.compute_torque is PDGravity.compute_torque

    def compiled_law(self, reference: SampledReference, state: StateViews) -> CompiledLaw | None:
        """The law bound to a sampled reference and to the simulator's state buffers (the
        protocol of :meth:`rptc_pin.controllers.rptc.RPTC.compiled_law`), the same kernel as
        :meth:`compute_torque`. One state: ``computeGeneralizedGravity`` and the kernel per
        sample; B states: ĝ of all of them as one ``rneaInParallel(q, 0, 0)``, then the kernel
        row by row (ĝ may differ from the single run's in the last bits).

        Returns None for a subclass that overrides :meth:`compute_torque`.

        Raises:
            ValueError: for one state, ``state.q[0]`` or ``state.v[0]`` is not an (n,)
                C-contiguous float64 array.
        """
        if type(self).compute_torque is not PDGravity.compute_torque:
            return None
        n = self.n
        Q, V = state.q, state.v
        B = Q.shape[0]
        R = np.ascontiguousarray(np.hstack([reference.q, reference.v]), dtype=np.float64)  # (T, 2n)
        U = np.empty((B, n))  # [N·m]
        P = self._P
        if B == 1:
            q, v, u = Q[0], V[0], U[0]
            check_state_buffers("pd_gravity", n, q, v)
            model, data, grav = self.model, self.model.createData(), pin.computeGeneralizedGravity
            # the kernel's buffers as one integer (BufferTable); ĝ read where
            # computeGeneralizedGravity writes it, the data's own g
            table = BufferTable([q, v, data.g, R, P, u], (n, R.shape[0]), owner=data)
            tab = table.address
            kernel = entry_point(_step_row, 0, tab)

            def step(k: int, m: int, _keep=table) -> int:  # _keep: the table's buffers live with the law
                grav(model, data, q)
                kernel(k, tab)
                return 0

        else:
            G, Z = np.empty((B, n)), np.zeros((B, n))  # ĝ [N·m]; q̇ = q̈ = 0
            threads = max(int(state.num_threads), 1)
            pool = pin.ModelPool(self.model, threads)
            rnea_par = pin.rneaInParallel
            strided = np.zeros((2, 2, 1))[:, 0]  # (m, n) views of any strides
            kernel = entry_point(_step_batch, 0, strided, strided, G, R, P, U)

            def step(k: int, m: int) -> int:
                q = Q[:m]
                rnea_par(threads, pool, q.T, Z[:m].T, Z[:m].T, G[:m].T)  # g(q) = rnea(q, 0, 0)
                kernel(k, q, V[:m], G, R, P, U)
                return 0

        return CompiledLaw(step=step, torque=U, failure=lambda i: None)


# --- the law, compiled (numba, no fast-math: IEEE arithmetic in the written order) -------------

_FRICTION = 0  # P[0]: 1.0 with a friction estimate; then Kp, Kd, b̂, F̂_c, v_b per joint (n each)


def _pack(kp: np.ndarray, kd: np.ndarray, friction) -> np.ndarray:
    n = kp.shape[0]
    f = (np.zeros(n), np.zeros(n), np.ones(n)) if friction is None else (
        friction.viscous, friction.coulomb, friction.velocity_band
    )
    return np.concatenate([[0.0 if friction is None else 1.0], kp, kd, *f]).astype(np.float64)


@njit(cache=True)
def _law(q, v, g, qd, vd, P, u) -> None:
    """u = ĝ − Kp e − Kd ė (+ b̂q̇ + F̂_c tanh(q̇/v_b)), (n,) [N·m], from g = ĝ(q) (n,)."""
    n = q.shape[0]
    fr = P[_FRICTION] != 0.0
    for i in range(n):
        x = g[i] - P[1 + i] * (q[i] - qd[i]) - P[1 + n + i] * (v[i] - vd[i])
        if fr:
            x = x + friction_compensation(v[i], P[1 + 2 * n + i], P[1 + 3 * n + i], P[1 + 4 * n + i])
        u[i] = x


@njit(cache=True)
def _step_row(k, tab) -> None:
    """_law at sample k of the bound reference R = [q_d | q̇_d], (T, 2n), on the buffers of a
    :class:`~rptc_pin.util.jit.BufferTable` [q, v, ĝ, R, P, u | n, T]."""
    n, T = table_int(tab, 6), table_int(tab, 7)
    R = f64_view(tab, 3, (T, 2 * n))
    P = f64_view(tab, 4, 1 + 5 * n)
    _law(f64_view(tab, 0, n), f64_view(tab, 1, n), f64_view(tab, 2, n), R[k, :n], R[k, n:], P, f64_view(tab, 5, n))


@njit(cache=True)
def _step_batch(k, Q, V, G, R, P, U) -> None:
    """_law at sample k for every row b of (Q, V), (m, n), ĝ in G[b], torque into U[b]."""
    n = Q.shape[1]
    for b in range(Q.shape[0]):
        _law(Q[b], V[b], G[b], R[k, :n], R[k, n:], P, U[b])


def _effective_inertia(model: pin.Model, samples: int, seed: int) -> np.ndarray:
    """1 / max over ``samples`` seeded postures (and the neutral one) of (M̂⁻¹(q))_ii, (n,) [kg·m²]."""
    from ..design.mismatch import joint_box

    lo, hi = joint_box(model)
    rng = np.random.default_rng(seed)
    qs = np.vstack([np.clip(np.zeros(model.nq), lo, hi), rng.uniform(lo, hi, (samples, len(lo)))])
    data = model.createData()
    worst = np.zeros(model.nv)  # max_q (M̂⁻¹)_ii [1/(kg·m²)]
    for q in qs:
        pin.computeMinverse(model, data, q)
        worst = np.maximum(worst, np.diag(data.Minv))  # the diagonal is filled
    return 1.0 / worst
