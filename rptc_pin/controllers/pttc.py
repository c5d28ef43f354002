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

The torque the arm must supply grows with |e0|/t_s²; the largest initial-error box the effort
limits allow at a given Tc is an analysis of its own (:mod:`rptc_pin.analysis.pttc_feasible`,
``rptc-pin feasible ROBOT --tc T``).

The law is one compiled row kernel (:func:`_kernel`, a :class:`~.kernel.KernelLaw`): it is given
M_nom(q) (the W-norms of (P5), (P6)) and returns c·ν; the base computes the RNEA of (P1) after
it and adds τ̂_f.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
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
    "H0_DOT_MAX",
    "H1_DDOT_MAX",
    "H1_DOT_MAX",
    "H1_MAX",
    "PTTC",
    "PTTCParams",
    "nominal_error",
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
            the torque of (P1). None: none. :func:`rptc_pin.analysis.pttc_feasible.torque_bound` does not count it.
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

    #: search space of ``rptc-pin tune`` (Tc, the predefined time, is the specification: fixed)
    tunable: ClassVar[Mapping[str, tuple]] = {
        "lam": (5.0, 500.0, "log"),
        "bandwidth": (50.0, 1000.0, "log"),
        "eta": (0.1, 20.0, "log"),
    }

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
