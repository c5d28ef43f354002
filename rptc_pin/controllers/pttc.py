"""PTTC: predefined-time tracking control. The tracking error itself reaches zero at
t0 + t_s, t_s = Tc − margin, from any initial state the actuators can afford. Derivation:
``docs/predefined-time.md`` (equation numbers (P·) are that note's).

Host: the acceleration-level form of ``docs/any-arm.md``. With M̂ = c·M_nom, n̂ = n_nom,

    u = M̂(q) ν + n̂(q, q̇)  =  rnea_nom(q, q̇, c·ν)                                   (P1)

leaves ë = ν − q̈_d + ρ, ρ = −Eν + M⁻¹δ, with ‖Eν‖_W ≤ σ‖ν‖_W and ‖M⁻¹δ‖_W ≤ ā0 + ā1‖q̇‖²
(W = M̂/m_ref; σ, c, m_ref, ā0, ā1 from :mod:`rptc_pin.design.mismatch`).

The law. At the first sample t0 after :meth:`PTTC.reset` the controller latches e0 = e(t0),
ė0 = ė(t0) (e = q − q_d, (5)) and fixes the nominal error trajectory, a time-base generator
of quintic Hermite polynomials in τ = (t − t0)/t_s::

    e*(t) = e0 h0(τ) + t_s ė0 h1(τ)  for τ < 1,   e*(t) = 0  for τ ≥ 1               (P2)
    h0 = 1 − 10τ³ + 15τ⁴ − 6τ⁵,   h1 = τ − 6τ³ + 8τ⁴ − 3τ⁵

so e*(t0) = e0, ė*(t0) = ė0, and e*, ė*, ë* are all 0 at τ = 1. With ε = e − e* and its
integral I = ∫_{t0}^t ε (rectangle rule over the samples), the integral sliding variable

    s = ε̇ + 2λ ε + λ² I                     (s(t0) = 0 exactly)                     (P3)

and the law

    ν_a = q̈_d + ë* − 2λ ε̇ − λ² ε                                                   (P4)
    w   = (ā0 + ā1‖q̇‖² + σ‖ν_a‖_W) / (1 − σ) + η                                    (P5)
    ν   = ν_a − w·sat(s),   sat(s) = s/‖s‖_W if ‖s‖_W > w/β, else (β/w)·s           (P6)

give ṡ = −w·sat(s) + ρ. In continuous time with the hard unit vector (β → ∞) s stays 0 for
all t ≥ t0 (P7), hence ε ≡ 0 and e = e*: e = 0 at every t ≥ t0 + t_s, whatever e0, ė0. With
the boundary layer (finite β, needed at 1 ms ZOH) the loop inside the layer is linear with
poles −λ, −λ, −β and ε stays small instead of zero (P9).

The torque the arm must supply grows with |e0|/t_s² (:func:`torque_bound`); the largest
initial-error box the effort limits allow at a given Tc is :func:`feasible_box`.

The law is one compiled row kernel (:func:`_kernel`, a :class:`~.kernel.KernelLaw`): it is given
M_nom(q) (the W-norms of (P5), (P6)) and returns c·ν; the base computes the RNEA of (P1) after
it and adds τ̂_f.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

from ..errors import ConfigError
from ._friction import friction_estimate
from .base import (
    ControllerContext,
    Params,
    check_mismatch_params,
    is_number,
    joint_vector,
    require,
    require_optional,
)
from .kernel import KernelLaw, record

__all__ = [
    "H0_DDOT_MAX",
    "H1_DDOT_MAX",
    "PTTC",
    "PTTCParams",
    "TorqueBound",
    "feasible_box",
    "nominal_error",
    "print_feasible_boxes",
    "torque_bound",
]

#: max_τ |h0''(τ)| on [0, 1] = 10/√3, at τ = (3 ± √3)/6.
H0_DDOT_MAX = 10.0 / math.sqrt(3.0)
#: max_τ |h0'(τ)| on [0, 1] = 15/8, at τ = 1/2.
H0_DOT_MAX = 15.0 / 8.0
#: max_τ |h1''(τ)| on [0, 1] (12·τ(1−τ)(3−5τ) at τ = (8 − √19)/15).
H1_DDOT_MAX = 12.0 * (lambda x: x * (1.0 - x) * (3.0 - 5.0 * x))((8.0 - math.sqrt(19.0)) / 15.0)
#: max_τ |h1'(τ)| on [0, 1] = 1, at τ = 0.
H1_DOT_MAX = 1.0
#: max_τ |h1(τ)| on [0, 1] = 16/81, at τ = 1/3 (|h0| ≤ 1: h0 falls monotonically from 1 to 0).
H1_MAX = 16.0 / 81.0


def nominal_error(tau: float) -> tuple[float, float, float, float, float, float]:
    """The time-base generator of (P2): (h0, h0', h0'', h1, h1', h1'') at τ, derivatives in τ;
    all zero for τ ≥ 1."""
    return _nominal_error(float(tau))


@njit(cache=True)
def _nominal_error(tau: float) -> tuple[float, float, float, float, float, float]:
    """:func:`nominal_error`, compiled (the law's kernel calls it)."""
    if tau >= 1.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    t2 = tau * tau
    t3 = t2 * tau
    return (
        1.0 - 10.0 * t3 + 15.0 * t3 * tau - 6.0 * t3 * t2,
        -30.0 * t2 + 60.0 * t3 - 30.0 * t2 * t2,
        -60.0 * tau + 180.0 * t2 - 120.0 * t3,
        tau - 6.0 * t3 + 8.0 * t3 * tau - 3.0 * t3 * t2,
        1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t2 * t2,
        -36.0 * tau + 96.0 * t2 - 60.0 * t3,
    )


@dataclasses.dataclass(frozen=True, kw_only=True)
class PTTCParams(Params):
    """Parameters of the predefined-time tracking control.

    Attributes:
        Tc: the predefined time Tc > 0 [s]: e = 0 (continuous time) from t0 + Tc − margin on.
        margin: 0 < margin < Tc [s]; the nominal error trajectory ends at t_s = Tc − margin,
            the rest of Tc is left to the sampled loop's residual. None: 0.2·Tc.
        lam: λ > 0 of (P3)–(P4), scalar or per joint [1/s]: the ε loop's double pole.
        bandwidth: β > 0 of (P6) [1/s]: the robust term's linear gain inside its boundary
            layer (keep β·dt ≲ 1 at the sampling period dt).
        eta: η > 0 of (P5) [rad/s²]: the margin by which w exceeds the mismatch bound.
        uncertainty: p ∈ [0, 1) of the per-link set the automatic σ, c, ā0, ā1 cover.
        sigma, inertia_scale, inertia_ref, a0, a1: σ ∈ [0, 1), c > 0, m_ref > 0 [kg·m²],
            ā0 ≥ 0 [rad/s²], ā1 ≥ 0 [1/rad] as in ``rptc_acc``; None: automatic
            (:func:`rptc_pin.design.mismatch.cached_mismatch_bounds`).
        d_bar: disturbance bound |d_i| ≤ d̄_i [N·m] used by the automatic ā0, ≥ 0.
        samples, seed: posture samples and seed of the automatic estimates.
        friction_estimate: the law's own friction belief { viscous, coulomb, velocity_band }
            (:mod:`rptc_pin.controllers._friction`); its τ̂_f = b̂q̇ + F̂_c tanh(q̇/v_b) is added to
            the torque of (P1). None: none. :func:`torque_bound` does not count it.
    """

    Tc: float = 1.0
    margin: float | None = None
    lam: float | tuple[float, ...] | list[float] = 80.0
    bandwidth: float = 800.0
    eta: float = 1.0
    uncertainty: float = 0.2
    sigma: float | None = None
    inertia_scale: float | None = None
    inertia_ref: float | None = None
    a0: float | None = None
    a1: float | None = None
    d_bar: float | tuple[float, ...] | list[float] = 0.0
    samples: int = 1000
    seed: int = 0
    friction_estimate: Mapping[str, Any] | None = None

    def validate(self, n: int) -> None:
        """The conditions of the derivation: Tc > 0, 0 < margin < Tc, λ, β, η > 0, σ < 1, …"""
        require(is_number(self.Tc) and self.Tc > 0, f"pttc: Tc must be > 0, got {self.Tc!r}")
        require_optional("pttc", self.margin, lambda x: 0 < x < self.Tc, "margin", f"in (0, Tc = {self.Tc:g})")
        joint_vector(self.lam, n, "pttc: lam")
        require(
            is_number(self.bandwidth) and self.bandwidth > 0,
            f"pttc: bandwidth must be > 0, got {self.bandwidth!r}",
        )
        require(is_number(self.eta) and self.eta > 0, f"pttc: eta must be > 0, got {self.eta!r}")
        check_mismatch_params("pttc", self, n)
        friction_estimate(self.friction_estimate, n, "pttc")

    @property
    def t_s(self) -> float:
        """The end of the nominal error trajectory, t_s = Tc − margin [s]."""
        return float(self.Tc) - (0.2 * float(self.Tc) if self.margin is None else float(self.margin))


class PTTC(KernelLaw):
    """Predefined-time tracking control (module docstring, ``docs/predefined-time.md``).

    Attributes (after construction):
        sigma, inertia_scale, inertia_ref, a0, a1: the bounds in use (given or automatic).
        t_s: end of the nominal error trajectory [s] (relative to the first sample).
    """

    name = "pttc"
    Params = PTTCParams
    logged = (("s", "n"), ("e_star", "n"), ("w", 1))  # s of (P3), e* of (P2), w of (P5)
    nominal = "mass"  # M_nom(q), for the W-norms
    torque_by_rnea = True  # (P1): u = rnea_nom(q, q̇, c·ν)

    def __init__(self, context: ControllerContext, params: PTTCParams) -> None:
        super().__init__(context, params)
        p = params
        n = self.n
        if any(x is None for x in (p.sigma, p.inertia_scale, p.inertia_ref, p.a0, p.a1)):
            from ..design.mismatch import cached_mismatch_bounds

            mb = cached_mismatch_bounds(
                context.nominal,
                uncertainty=float(p.uncertainty),
                inertia_scale=p.inertia_scale,
                disturbance=tuple(np.broadcast_to(np.asarray(p.d_bar, dtype=float), (n,)).tolist()),
                samples=int(p.samples),
                seed=int(p.seed),
            )
            auto = mb.controller_params("unit")
        else:
            auto = {}
        pick = lambda key: float(auto[key] if getattr(p, key) is None else getattr(p, key))  # noqa: E731
        self.sigma, self.inertia_scale, self.inertia_ref = pick("sigma"), pick("inertia_scale"), pick("inertia_ref")
        self.a0, self.a1 = pick("a0"), pick("a1")  # [rad/s²], [1/rad]
        if not self.sigma < 1.0:
            raise ConfigError(f"pttc: σ = {self.sigma:.4g} ≥ 1: the robust gain (P5) does not exist")
        self.Tc = float(p.Tc)  # [s]
        self.t_s = p.t_s  # [s]
        self.lam = np.array(joint_vector(p.lam, n, "pttc: lam"))  # (n,) [1/s]
        self.k1 = 2.0 * self.lam  # (n,) [1/s]
        self.k0 = self.lam * self.lam  # (n,) [1/s²]
        self.beta = float(p.bandwidth)  # [1/s]
        self.eta = float(p.eta)  # [rad/s²]
        self.friction = friction_estimate(p.friction_estimate, n, "pttc")  # None: none
        self.reset()

    @property
    def predefined_time(self) -> float:
        """Tc [s]: the tracking error is zero from t0 + Tc − margin on (continuous time, no
        saturation, bounds valid); sweeps measure the sampled loop against it."""
        return self.Tc

    def kernel_params(self) -> np.ndarray:
        """t_s [s], t_s², σ, ā0 [rad/s²], ā1 [1/rad], η [rad/s²], β [1/s], c, c/m_ref; k1 = 2λ [1/s],
        k0 = λ² [1/s²] (n,) each."""
        return record(
            ts=self.t_s, ts2=self.t_s**2, sigma=self.sigma, a0=self.a0, a1=self.a1, eta=self.eta, beta=self.beta,
            c=self.inertia_scale, ws=self.inertia_scale / self.inertia_ref, k1=self.k1, k0=self.k0,
        )  # fmt: skip

    def initial_state(self) -> np.ndarray:
        """t0 (NaN: no sample yet: the next is t0), the previous sample's time [s], e0 [rad],
        ė0 [rad/s], ∫ε [rad·s], the previous ε [rad], then scratch (ν_a, one row), (n,) each."""
        z = np.zeros(self.n)
        return record(t0=math.nan, t_prev=0.0, e0=z, ed0=z, ie=z, eps_prev=z, nu_a=z, work=z)


# --- the law, compiled (numba, no fast-math: IEEE arithmetic in the written order) -------------


@njit(cache=True)
def _error(t, q, v, ref, p, x, s, nu_a, e_star) -> None:
    """(P2)–(P4) at time t [s]: latches e0, ė0 at the first sample, advances ∫ε (rectangle
    rule) in the state x; s (P3) [rad/s], ν_a (P4) [rad/s²] and e* (P2) [rad] into their (n,) rows."""
    n = q.shape[0]
    if x.t0 != x.t0:  # the first sample: latch e0, ė0 (P2)
        x.t0, x.t_prev = t, t
        for i in range(n):
            x.e0[i], x.ed0[i] = q[i] - ref[0, i], v[i] - ref[1, i]
    ts = p.ts
    h0, h0d, h0dd, h1, h1d, h1dd = _nominal_error((t - x.t0) / ts)
    c_ed, c_edd0, c_edd1 = h0d / ts, h0dd / p.ts2, h1dd / ts  # of ė* and ë*
    dt = t - x.t_prev
    x.t_prev = t
    for i in range(n):
        e = q[i] - ref[0, i]  # [rad], (5)
        ed = v[i] - ref[1, i]  # [rad/s]
        es = h0 * x.e0[i] + (ts * h1) * x.ed0[i]  # e*, (P2)
        eds = c_ed * x.e0[i] + h1d * x.ed0[i]  # ė*
        edds = c_edd0 * x.e0[i] + c_edd1 * x.ed0[i]  # ë*
        eps = e - es
        epsd = ed - eds
        x.ie[i] = x.ie[i] + dt * x.eps_prev[i]  # ∫ε up to t
        x.eps_prev[i] = eps
        s[i] = epsd + p.k1[i] * eps + p.k0[i] * x.ie[i]  # (P3)
        nu_a[i] = ref[2, i] + edds - p.k1[i] * epsd - p.k0[i] * eps  # (P4)
        e_star[i] = es


@njit(cache=True)
def _robust(v, s, nu_a, qa, qs, p, a) -> float:
    """(P5), (P6) from the quadratic forms qa = ν_aᵀ M ν_a, qs = sᵀ M s of M_nom: a = c·ν
    (n,) [rad/s²] (what the RNEA of (P1) takes); returns w."""
    n = v.shape[0]
    ws = p.ws
    norm_a = math.sqrt(max(ws * qa, 0.0))  # ‖ν_a‖_W [rad/s²]
    norm_s = math.sqrt(max(ws * qs, 0.0))  # ‖s‖_W [rad/s]
    vv = 0.0
    for i in range(n):
        vv += v[i] * v[i]
    sigma = p.sigma
    w = (p.a0 + p.a1 * vv + sigma * norm_a) / (1.0 - sigma) + p.eta  # (P5)
    beta = p.beta
    f = beta if norm_s * beta <= w else w / norm_s  # w·sat(s) = f·s, (P6) [1/s]
    c = p.c
    for i in range(n):
        a[i] = c * (nu_a[i] - f * s[i])
    return w


@njit(cache=True)
def _quadratic(x, M, Wk) -> float:
    """(xᵀM)x for the symmetric M whose upper triangle is M; Wk (n,) scratch."""
    n = x.shape[0]
    for j in range(n):
        y = 0.0
        for i in range(n):
            y += x[i] * (M[i, j] if i <= j else M[j, i])
        Wk[j] = y
    out = 0.0
    for j in range(n):
        out += Wk[j] * x[j]
    return out


@njit(cache=True)
def _kernel(t, q, v, ref, nominal, p, x, out, log) -> float:
    """c·ν of (P1)–(P6) into out (n,) [rad/s²] from ``nominal`` = M_nom(q) (upper triangle);
    log = [s | e* | w] (2n + 1,)."""
    n = q.shape[0]
    s, e_star = log[:n], log[n : 2 * n]
    _error(t, q, v, ref, p, x, s, x.nu_a, e_star)
    qa = _quadratic(x.nu_a, nominal, x.work)
    qs = _quadratic(s, nominal, x.work)
    log[2 * n] = _robust(v, s, x.nu_a, qa, qs, p, out)
    return 0.0


PTTC.kernel = _kernel



# --- the torque the law asks for ----------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TorqueBound:
    """Per-joint torque demand of PTTC from an initial-error box, against the effort limit.

    Attributes:
        Tc, t_s: predefined time and end of the nominal error trajectory [s].
        q_box, v_box: half-widths of the box of e(0) [rad] and ė(0) [rad/s], (n,) each.
        accel: the acceleration the law may ask per joint, max|q̈_d| + max|ë*| [rad/s²], (n,).
        demand: the torque bound per joint [N·m], (n,).
        limit: effort limit per joint [N·m], (n,).
    """

    Tc: float
    t_s: float
    q_box: np.ndarray
    v_box: np.ndarray
    accel: np.ndarray
    demand: np.ndarray
    limit: np.ndarray

    @property
    def feasible(self) -> bool:
        """Whether the demand is within the limit on every joint."""
        return bool(np.all(self.demand <= self.limit))

    def describe(self) -> str:
        """One line per joint: demand / limit."""
        rows = [
            f"  joint {i + 1}: {d:8.2f} / {lim:8.2f} N·m ({100 * d / lim:5.1f} %), accel ≤ {a:.3g} rad/s²"
            for i, (d, lim, a) in enumerate(zip(self.demand, self.limit, self.accel, strict=True))
        ]
        head = (
            f"PTTC torque demand, Tc = {self.Tc:g} s (t_s = {self.t_s:g} s), |e_i(0)| ≤ "
            f"{_fmt(self.q_box)} rad, |ė_i(0)| ≤ {_fmt(self.v_box)} rad/s: "
            + ("feasible" if self.feasible else "NOT feasible")
        )
        return "\n".join([head, *rows])


def _fmt(x: np.ndarray) -> str:
    return f"{x[0]:.4g}" if np.all(x == x[0]) else "[" + ", ".join(f"{v:.4g}" for v in x) + "]"


def _rows(model: pin.Model, lo: np.ndarray, hi: np.ndarray, samples: int, seed: int, uncertainty: float):
    """At sampled postures q_k in [lo, hi], of the heaviest corner (every body × (1 + p),
    armature fixed): |M_ij(q_k)| (S, n, n), |g_i(q_k)| (S, n) and the Coriolis coefficient
    max_u |(C(q_k, u)u)_i| over unit velocity directions u (S, n)."""
    from ..model.model_pair import scale_model

    heavy = scale_model(model, 1.0 + uncertainty) if uncertainty else model
    data = heavy.createData()
    rng = np.random.default_rng(seed)
    n = model.nv
    Q = rng.uniform(lo, hi, size=(samples, n))
    Mabs = np.zeros((samples, n, n))
    grav = np.zeros((samples, n))
    cor = np.zeros((samples, n))
    dirs = np.vstack([np.eye(n), rng.normal(size=(4 * n, n))])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    zero = np.zeros(n)
    for k, q in enumerate(Q):
        M = pin.crba(heavy, data, q)
        Mabs[k] = np.abs(np.triu(M) + np.triu(M, 1).T)
        g = pin.computeGeneralizedGravity(heavy, data, q)
        grav[k] = np.abs(g)
        for u in dirs:
            cor[k] = np.maximum(cor[k], np.abs(pin.rnea(heavy, data, q, u, zero) - g))
    return Mabs, grav, cor


_ROWS_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def torque_bound(
    model: pin.Model,
    *,
    Tc: float,
    q_box: float | Sequence[float],
    v_box: float | Sequence[float] = 0.0,
    margin: float | None = None,
    ref_lower: Sequence[float] | None = None,
    ref_upper: Sequence[float] | None = None,
    ref_v: float | Sequence[float] = 0.0,
    ref_a: float | Sequence[float] = 0.0,
    d_bar: float | Sequence[float] = 0.0,
    uncertainty: float = 0.2,
    effort_limit: Sequence[float] | None = None,
    reserve: float = 0.1,
    samples: int = 500,
    seed: int = 0,
) -> TorqueBound:
    """The torque PTTC asks for from |e_i(0)| ≤ q_box_i, |ė_i(0)| ≤ v_box_i (P10).

    The law's acceleration is at most A_j = max|q̈_d,j| + q_box_j·H0''/t_s² + v_box_j·H1''/t_s
    (the feedback terms are small when ε is) and its velocity at most
    V_j = max|q̇_d,j| + q_box_j·H0'/t_s + v_box_j·H1'. The torque of the heaviest plant of the
    ±p set (which the loop ends up supplying) is then bounded per joint by

        |τ_i| ≤ (1 + reserve)·max_q (Σ_j |M_ij(q)| A_j + |g_i(q)| + κ_i(q) ‖V‖²) + d̄_i

    with the maxima sampled over ``samples`` postures of the region the motion visits (the range
    of q_d widened by |e*| ≤ q_box + H1·t_s·v_box, inside the joint limits) and κ_i the Coriolis
    coefficient over unit directions (sampled, not proven); ``reserve`` covers the feedback.

    Args:
        model: the nominal model.
        Tc, margin: as :class:`PTTCParams` (margin None: 0.2·Tc).
        q_box, v_box: half-widths of the initial-error box [rad], [rad/s], scalar or (n,).
        ref_lower, ref_upper: range of q_d over the run, (n,) [rad]; None: the joint limits
            (the whole range is then sampled).
        ref_v, ref_a: bounds of |q̇_d|, |q̈_d| of the trajectory [rad/s], [rad/s²].
        d_bar: disturbance bound [N·m]; uncertainty: p of the inertia set.
        effort_limit: (n,) [N·m]; default the model's ``effortLimit``.
    """
    n = model.nv
    t_s = PTTCParams(Tc=Tc, margin=margin).t_s
    vec = lambda x: np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()  # noqa: E731
    qb, vb, rv, ra, db = vec(q_box), vec(v_box), vec(ref_v), vec(ref_a), vec(d_bar)
    from ..design.mismatch import joint_box, model_key

    lo, hi = joint_box(model)
    reach = qb + H1_MAX * t_s * vb  # (n,) [rad]: |e*(t)| ≤ |e0| + t_s|ė0|·max|h1|
    if ref_lower is not None:
        lo = np.maximum(lo, np.asarray(ref_lower, dtype=float) - reach)
    if ref_upper is not None:
        hi = np.minimum(hi, np.asarray(ref_upper, dtype=float) + reach)
    key = (model_key(model), tuple(lo), tuple(hi), samples, seed, float(uncertainty))
    if key not in _ROWS_CACHE:
        if len(_ROWS_CACHE) > 256:
            _ROWS_CACHE.clear()
        _ROWS_CACHE[key] = _rows(model, lo, hi, samples, seed, uncertainty)
    Mabs, grav, cor = _ROWS_CACHE[key]
    A = ra + qb * H0_DDOT_MAX / t_s**2 + vb * H1_DDOT_MAX / t_s  # (n,) [rad/s²]
    V = rv + qb * H0_DOT_MAX / t_s + vb * H1_DOT_MAX  # (n,) [rad/s]
    per_q = Mabs @ A + grav + cor * float(V @ V)  # (S, n) [N·m]
    demand = (1.0 + reserve) * per_q.max(axis=0) + db  # (n,) [N·m]
    lim = vec(model.effortLimit if effort_limit is None else effort_limit)
    return TorqueBound(float(Tc), t_s, qb, vb, A, demand, lim)


def feasible_box(model: pin.Model, *, Tc: float, v_box: float = 0.0, **kw) -> float:
    """The largest half-width b [rad] of the box |e_i(0)| ≤ b (all joints) for which
    :func:`torque_bound` is within the effort limits at this Tc (bisection; 0 if none)."""
    lo, hi = 0.0, 2.0 * math.pi
    if not torque_bound(model, Tc=Tc, q_box=0.0, v_box=v_box, **kw).feasible:
        return 0.0
    if torque_bound(model, Tc=Tc, q_box=hi, v_box=v_box, **kw).feasible:
        return hi
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if torque_bound(model, Tc=Tc, q_box=mid, v_box=v_box, **kw).feasible else (lo, mid)
    return lo


def print_feasible_boxes(
    robot: str,
    trajectory: str = "sinusoid",
    *,
    Tcs: Sequence[float] = (0.5, 1.0, 2.0),
    v_box: float = 0.1,
    d_bar: float = 2.5,
    uncertainty: float = 0.2,
    samples: int = 300,
) -> dict[float, float]:
    """Print, and return by Tc, the largest box |e_i(0)| ≤ b [rad] (with |ė_i(0)| ≤ v_box) that
    :func:`feasible_box` allows for ``robot`` (a bundled name or URDF) on the trajectory of kind
    ``trajectory`` (its range, speed and acceleration over its first 10 s), and the demand per
    joint at that box."""
    from ..model.robot import load_robot
    from ..scenario.trajectories import make_trajectory

    rob = load_robot(robot)
    q, v, a = make_trajectory({"kind": trajectory}, rob.lower, rob.upper).evaluate(np.arange(0.0, 10.0, 1e-3))
    kw = dict(
        ref_lower=q.min(0), ref_upper=q.max(0), ref_v=np.abs(v).max(0), ref_a=np.abs(a).max(0),
        d_bar=d_bar, uncertainty=uncertainty, effort_limit=rob.effort_limit, samples=samples,
    )  # fmt: skip
    out = {}
    for tc in Tcs:
        b = feasible_box(rob.model, Tc=tc, v_box=v_box, **kw)
        out[float(tc)] = b
        print(f"{rob.name}: largest feasible box at Tc = {tc:g} s: |e_i(0)| ≤ {b:.3f} rad")
        print(torque_bound(rob.model, Tc=tc, q_box=b, v_box=v_box, **kw).describe())
    return out
