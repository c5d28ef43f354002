"""Nominal model vs. an uncertainty set: σ, ā0, ā1 of the acceleration-level RPTC.

The acceleration-level RPTC (:mod:`rptc_pin.controllers.rptc_acc`, derivation in
``docs/any-arm.md``) applies u = M̂(q)ν + n̂(q, q̇) with M̂ = c·M_nom and n̂ = n_nom (Coriolis,
centrifugal and gravity of the nominal model). On the true plant M(q)q̈ + n = u + d that gives

    ë = ν − q̈_d − Eν + M⁻¹δ,     E = I − M⁻¹M̂,     δ = n̂ − n + d

and the robust term needs, in the M̂-weighted norm ‖x‖_M̂ = √(xᵀM̂x),

    ‖Eν‖_M̂ ≤ σ‖ν‖_M̂                  (the analogue of (16)–(17))
    ‖M⁻¹δ‖_M̂ ≤ ā0 + ā1‖q̇‖²           (the analogue of (18), additive part)

The uncertainty set: every body's mass and rotational inertia scaled by s_k ∈ [1 − p, 1 + p]
relative to the nominal (what :func:`rptc_pin.model.model_pair.make_model_pair` draws the true plant
from), joint armature A fixed. Then M(s, q) = A + Σ_k s_k M_k(q) with M_k ⪰ 0, so M is
Loewner-monotone in s and lies between the two corners M_light = M(1 − p) and M_heavy = M(1 + p).

σ. In z = M̂^½x the map M̂^½M⁻¹M̂^½ is symmetric with the eigenvalues μ_i of M⁻¹M̂, i.e. the
generalised eigenvalues of (M̂, M). Hence ‖E‖_M̂ = max_i |1 − μ_i| and

    μ ∈ [c·μ_lo, c·μ_hi],   μ_hi = max_q λmax(M_nom, M_light(q)),
                            μ_lo = min_q λmin(M_nom, M_heavy(q))

(the extremes over the box are at its corners by monotonicity). Without armature M_light =
(1 − p)M_nom exactly, so μ_lo = 1/(1 + p), μ_hi = 1/(1 − p) at every posture; the best c is
2/(μ_lo + μ_hi) = 1 − p² and σ = (μ_hi − μ_lo)/(μ_hi + μ_lo) = p. Armature only tightens both
(so σ = p is a rigorous bound for any arm); with armature the range is sampled over the joint
limits and refined locally, like γ1, γ2 of :mod:`rptc_pin.design.bounds`.

The weight. The norm the controller uses is ‖x‖_W = √(xᵀWx) with W = M̂/m_ref for a constant
m_ref > 0 (any constant: σ is a ratio and does not change); m_ref = max_q λmax(M̂(q)) (sampled)
makes W ⪯ I, so ‖x‖_W ≤ ‖x‖ and ā0, ā1 are in rad/s² like the paper's unit-inertia quantities.

ā0, ā1. With x = M⁻¹δ: ‖x‖²_M̂ ≤ λmax(M̂, M)·δᵀM⁻¹δ ≤ c·μ_hi(q)·δᵀM_light⁻¹δ, and δ is affine
in s (δ_g = −Σ(s_k − 1)g_k(q), δ_C = −Σ(s_k − 1)C_k(q, q̇)q̇), so the convex quadratic δᵀM_light⁻¹δ
is largest at a corner of the box: per posture the bound is exact over s (corners enumerated up
to 2¹² of them, else the triangle inequality). The Coriolis part is homogeneous of degree 2 in
q̇, so ā1 is a maximum over unit directions (sampled). A disturbance |d_i| ≤ d̄_i adds
√(c μ_hi)·max_signs ‖d̄∘sign‖_{M_light⁻¹} to ā0. The maximum over postures is sampled, so the
sampled values are widened by ``margin``.

For the componentwise variant (``robust = "sgn"``, the paper's structure with Sgn(χ)) the
Euclidean ‖M⁻¹δ‖ is sampled over postures and factors (corners and interior); that is an
estimate, not a bound. :func:`torque_level_bounds` samples ā0, ā1 of the paper's (18) for the
faithful controller with its scalar M0.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import BoundsError, ConfigError
from ..model.model_pair import scale_model
from .bounds import mass_matrices, sample_postures

__all__ = [
    "MismatchBounds",
    "cached_mismatch_bounds",
    "export_cache",
    "import_cache",
    "corner_matrix",
    "generalized_eig_range",
    "joint_box",
    "max_inertia_eig",
    "mismatch_bounds",
    "mismatch_on_plant",
    "torque_level_bounds",
]

#: Enumerate the 2^k corners of a box up to this many factors; beyond, use a triangle bound.
MAX_CORNER_FACTORS = 12


def joint_box(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """Sampling box of a model's joints: its position limits, one turn where they are missing.

    Mirrors :class:`rptc_pin.model.robot.Robot`'s ``lower``/``upper`` (non-finite or empty ranges
    become [−π, π]); used when a controller has only the nominal model.
    """
    lo = np.array(model.lowerPositionLimit, dtype=float)
    hi = np.array(model.upperPositionLimit, dtype=float)
    bad = ~(np.isfinite(lo) & np.isfinite(hi)) | (lo >= hi)
    lo[bad], hi[bad] = -np.pi, np.pi
    return lo, hi


def max_inertia_eig(model: pin.Model, samples: int = 500, seed: int | None = 0) -> float:
    """Sampled max over :func:`joint_box` of λmax(M(q)) [kg·m²] (m_ref / c of the weight)."""
    lo, hi = joint_box(model)
    return float(np.max(np.linalg.eigvalsh(mass_matrices(model, sample_postures(lo, hi, int(samples), seed)))))


def corner_matrix(k: int, half_width: float | np.ndarray) -> np.ndarray:
    """The 2^k corners of the box [−h, h]^k as columns, (k, 2^k)."""
    h = np.broadcast_to(np.asarray(half_width, dtype=float), (k,))
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=k))).T  # (k, 2^k)
    return signs * h[:, None]


def _sym(M: np.ndarray) -> np.ndarray:
    return np.triu(M) + np.triu(M, 1).T


def _gen_eigs(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Generalised eigenvalues of A x = μ B x (B ≻ 0), batched over leading axes, ascending."""
    L = np.linalg.cholesky(B)
    Li = np.linalg.inv(L)
    S = Li @ A @ np.swapaxes(Li, -1, -2)
    return np.linalg.eigvalsh(0.5 * (S + np.swapaxes(S, -1, -2)))


def _refine_gen(
    Ma: pin.Model,
    Mb: pin.Model,
    starts: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    which: int,
    sense: float,
) -> tuple[float, np.ndarray]:
    """Minimise sense·μ_which(M_a(q), M_b(q)) from each start (bounded L-BFGS-B)."""
    from scipy.optimize import minimize

    da, db = Ma.createData(), Mb.createData()

    def f(q):
        A = _sym(pin.crba(Ma, da, q))
        B = _sym(pin.crba(Mb, db, q))
        return sense * float(_gen_eigs(A, B)[which])

    best, best_q = np.inf, starts[0]
    for q0 in starts:
        res = minimize(
            f,
            q0,
            method="L-BFGS-B",
            bounds=list(zip(lower, upper, strict=True)),
            options={"maxiter": 200, "ftol": 1e-14, "gtol": 1e-10},
        )
        for cand in (res.x, q0):
            val = f(cand)
            if val < best:
                best, best_q = val, np.array(cand)
    return sense * best, best_q


def generalized_eig_range(
    nominal: pin.Model,
    lower: np.ndarray,
    upper: np.ndarray,
    uncertainty: float,
    *,
    samples: int = 2000,
    seed: int | None = 0,
    refine: int = 4,
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """(μ_lo, μ_hi, q_lo, q_hi): range of λ(M_nom(q), M(s, q)) over the joint box and s ∈ [1 ± p].

    Without armature the range is exactly [1/(1 + p), 1/(1 − p)] at every posture (returned
    without sampling); with armature it is sampled and refined.
    """
    p = float(uncertainty)
    n = nominal.nv
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    q_mid = 0.5 * (lower + upper)
    if p == 0.0:
        return 1.0, 1.0, q_mid, q_mid
    if not np.any(np.asarray(nominal.armature) > 0):
        return 1.0 / (1.0 + p), 1.0 / (1.0 - p), q_mid, q_mid
    light, heavy = scale_model(nominal, 1.0 - p), scale_model(nominal, 1.0 + p)
    qs = sample_postures(lower, upper, int(samples), seed)
    Mn = mass_matrices(nominal, qs)
    hi = _gen_eigs(Mn, mass_matrices(light, qs))[:, -1]  # (N,)
    lo = _gen_eigs(Mn, mass_matrices(heavy, qs))[:, 0]
    k_hi = np.argsort(-hi)[: max(refine, 1)]
    k_lo = np.argsort(lo)[: max(refine, 1)]
    if refine > 0:
        mu_hi, q_hi = _refine_gen(nominal, light, qs[k_hi], lower, upper, n - 1, -1.0)
        mu_lo, q_lo = _refine_gen(nominal, heavy, qs[k_lo], lower, upper, 0, 1.0)
    else:
        mu_hi, q_hi = float(hi[k_hi[0]]), qs[k_hi[0]]
        mu_lo, q_lo = float(lo[k_lo[0]]), qs[k_lo[0]]
    # monotonicity: never outside the closed-form range
    return max(mu_lo, 1.0 / (1.0 + p)), min(mu_hi, 1.0 / (1.0 - p)), q_lo, q_hi


@dataclass(frozen=True)
class MismatchBounds:
    """σ, ā0, ā1 of the acceleration-level RPTC for a nominal model and an uncertainty set.

    Attributes:
        uncertainty: p: per-body factors in [1 − p, 1 + p] relative to the nominal model.
        mu_lo, mu_hi: range of the generalised eigenvalues λ(M_nom, M(s, q)) (c = 1).
        inertia_scale: c of M̂ = c·M_nom (the optimum 2/(μ_lo + μ_hi) unless given).
        sigma: max |1 − c·μ| = ‖I − M⁻¹M̂‖ in the M̂-weighted norm, the σ of (25).
        sigma_closed_form: the arm-independent bound for this c: max(c/(1 − p) − 1, 1 − c/(1 + p)).
        inertia_ref: m_ref of the weight W = M̂/m_ref: the sampled max_q λmax(M̂(q)) [kg·m²].
        a0, a1: ‖M⁻¹δ‖_W ≤ a0 + a1‖q̇‖² [rad/s², 1/rad], sampled postures, exact over the
            factor box, widened by ``margin``.
        a0_sgn, a1_sgn: sampled Euclidean ‖M⁻¹δ‖ ≤ a0 + a1‖q̇‖² [rad/s², 1/rad]
            (``robust = "sgn"``).
        disturbance: d̄ per joint covered by a0 [N·m], (n,).
        samples: postures sampled; margin: relative widening of the sampled a0, a1.
        q_mu_lo, q_mu_hi: postures of the generalised-eigenvalue extremes.
    """

    uncertainty: float
    mu_lo: float
    mu_hi: float
    inertia_scale: float
    sigma: float
    sigma_closed_form: float
    inertia_ref: float
    a0: float
    a1: float
    a0_sgn: float
    a1_sgn: float
    disturbance: np.ndarray
    samples: int
    margin: float
    q_mu_lo: np.ndarray = field(repr=False)
    q_mu_hi: np.ndarray = field(repr=False)

    def controller_params(self, robust: str = "unit") -> dict[str, float]:
        """The :class:`~rptc_pin.controllers.rptc_acc.RPTCAcc` parameters these bounds give.

        ``robust = "unit"`` takes the W-weighted ā0, ā1, ``"sgn"`` the Euclidean estimates.
        """
        unit = robust == "unit"
        return {
            "sigma": self.sigma,
            "inertia_scale": self.inertia_scale,
            "inertia_ref": self.inertia_ref,
            "a0": self.a0 if unit else self.a0_sgn,
            "a1": self.a1 if unit else self.a1_sgn,
        }

    def to_dict(self) -> dict:
        """JSON-friendly view."""
        return {
            "uncertainty": self.uncertainty,
            "mu_lo": self.mu_lo,
            "mu_hi": self.mu_hi,
            "inertia_scale": self.inertia_scale,
            "sigma": self.sigma,
            "sigma_closed_form": self.sigma_closed_form,
            "inertia_ref": self.inertia_ref,
            "a0": self.a0,
            "a1": self.a1,
            "a0_sgn": self.a0_sgn,
            "a1_sgn": self.a1_sgn,
            "disturbance": [float(x) for x in self.disturbance],
            "samples": self.samples,
            "margin": self.margin,
            "q_mu_lo": [float(x) for x in self.q_mu_lo],
            "q_mu_hi": [float(x) for x in self.q_mu_hi],
        }


class _BodyTerms:
    """Per-body gravity, Coriolis and inertia terms of a model, from the joint-torque regressor.

    RNEA is linear in the dynamic parameters, and scaling a body's mass and COM-inertia by s_k
    scales its 10 dynamic parameters by s_k: τ(s) = A q̈ + Σ_k s_k Y_k(q, q̇, q̈) π_k.
    """

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.data = model.createData()
        self.n = model.nv
        self.nb = model.njoints - 1
        self.pi = np.stack([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])  # (nb, 10)
        self.A = np.diag(np.asarray(model.armature, dtype=float))  # (n, n) [kg·m²]
        self._z = np.zeros(self.n)

    def _split(self, Y: np.ndarray) -> np.ndarray:
        """(n, 10·nb) regressor → (n, nb) per-body torques."""
        return np.einsum("ikp,kp->ik", Y.reshape(self.n, self.nb, 10), self.pi)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g_k(q) as columns, (n, nb) [N·m]."""
        return self._split(pin.computeJointTorqueRegressor(self.model, self.data, q, self._z, self._z))

    def coriolis(self, q: np.ndarray, v: np.ndarray, G: np.ndarray) -> np.ndarray:
        """C_k(q, v)v as columns, (n, nb) [N·m], given the gravity columns G."""
        return self._split(pin.computeJointTorqueRegressor(self.model, self.data, q, v, self._z)) - G

    def inertia(self, q: np.ndarray, G: np.ndarray) -> np.ndarray:
        """M_k(q), (nb, n, n) [kg·m²] (armature excluded)."""
        out = np.empty((self.nb, self.n, self.n))
        for j in range(self.n):
            a = np.zeros(self.n)
            a[j] = 1.0
            out[:, :, j] = (self._split(pin.computeJointTorqueRegressor(self.model, self.data, q, self._z, a)) - G).T
        return out


def _max_quad_over_box(X: np.ndarray, P: np.ndarray, corners: np.ndarray | None, p: float) -> float:
    """max over s̃ = s − 1 ∈ [−p, p]^k of √((X s̃)ᵀ P (X s̃)): corners, else triangle bound."""
    if corners is not None:
        D = X @ corners  # (n, 2^k)
        return float(np.sqrt(np.max(np.einsum("ij,ik,kj->j", D, P, D))))
    return float(p * np.sum(np.sqrt(np.maximum(np.einsum("ik,ij,jk->k", X, P, X), 0.0))))


def mismatch_bounds(
    nominal: pin.Model,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    *,
    uncertainty: float,
    inertia_scale: float | None = None,
    disturbance: float | np.ndarray = 0.0,
    samples: int = 2000,
    seed: int | None = 0,
    refine: int = 4,
    directions: int = 4,
    margin: float = 0.1,
) -> MismatchBounds:
    """σ, c, ā0, ā1 of the acceleration-level RPTC (see the module docstring).

    Args:
        nominal: the nominal model (M̂ = c·M_nom, n̂ = n_nom).
        lower, upper: joint sampling box (n,); default :func:`joint_box` of ``nominal``.
        uncertainty: p ∈ [0, 1): every body's mass/inertia within [1 − p, 1 + p] × nominal.
        inertia_scale: c > 0 of M̂ = c·M_nom; None takes the optimum 2/(μ_lo + μ_hi).
        disturbance: d̄ ≥ 0, scalar or per joint [N·m]: |d_i(t)| ≤ d̄_i.
        samples: postures sampled (≥ 1); ``directions`` unit velocity directions per posture.
        seed: seed of the samplers.
        refine: local refinements of each generalised-eigenvalue extreme (armature only).
        margin: relative widening of the sampled ā0, ā1 (≥ 0).

    Raises:
        ConfigError: bad ``uncertainty``, ``inertia_scale``, ``disturbance``, ``samples``.
        BoundsError: c makes σ ≥ 1 (no robust design possible), or M is not positive definite.
    """
    p = float(uncertainty)
    if not 0.0 <= p < 1.0:
        raise ConfigError(f"uncertainty must be in [0, 1), got {uncertainty}")
    if int(samples) < 1 or int(directions) < 1:
        raise ConfigError(f"samples and directions must be ≥ 1, got {samples}, {directions}")
    if margin < 0:
        raise ConfigError(f"margin must be ≥ 0, got {margin}")
    n = nominal.nv
    dbar = np.broadcast_to(np.asarray(disturbance, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(dbar)) or np.any(dbar < 0):
        raise ConfigError(f"disturbance bound must be ≥ 0 (scalar or {n} values), got {disturbance!r}")
    if lower is None or upper is None:
        lo, hi = joint_box(nominal)
        lower = lo if lower is None else lower
        upper = hi if upper is None else upper
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)

    mu_lo, mu_hi, q_lo, q_hi = generalized_eig_range(
        nominal, lower, upper, p, samples=samples, seed=seed, refine=refine
    )
    q_lo, q_hi = np.array(q_lo, dtype=float), np.array(q_hi, dtype=float)
    c = 2.0 / (mu_lo + mu_hi) if inertia_scale is None else float(inertia_scale)
    if not (np.isfinite(c) and c > 0):
        raise ConfigError(f"inertia_scale must be > 0, got {inertia_scale}")
    sigma = max(c * mu_hi - 1.0, 1.0 - c * mu_lo)
    sigma_cf = max(c / (1.0 - p) - 1.0, 1.0 - c / (1.0 + p))
    if sigma >= 1.0:
        raise BoundsError(f"inertia_scale c = {c:g} gives σ = {sigma:.3g} ≥ 1: no robust gain exists")

    terms = _BodyTerms(nominal)
    nb = terms.nb
    corners = corner_matrix(nb, p) if nb <= MAX_CORNER_FACTORS else None
    dcorners = corner_matrix(n, dbar) if (n <= MAX_CORNER_FACTORS and np.any(dbar > 0)) else None
    light = scale_model(nominal, 1.0 - p) if p else nominal
    dl, dn = light.createData(), nominal.createData()
    rng = np.random.default_rng(None if seed is None else int(seed) + 1)
    qs = sample_postures(lower, upper, int(samples), seed)
    a0w = a1w = a0e = a1e = 0.0
    lam_max_nom = 0.0
    for q in qs:
        Ml = _sym(pin.crba(light, dl, q))
        Mn = _sym(pin.crba(nominal, dn, q))
        lam_max_nom = max(lam_max_nom, float(np.linalg.eigvalsh(Mn)[-1]))
        try:
            P = np.linalg.inv(Ml)  # M_light⁻¹ (n, n)
        except np.linalg.LinAlgError:
            raise BoundsError(f"M(q) is singular at q = {np.round(q, 4).tolist()}") from None
        lam_P = np.linalg.eigvalsh(P)
        if lam_P[0] <= 0:
            raise BoundsError(f"M(q) is not positive definite at q = {np.round(q, 4).tolist()}")
        mu_q = c * float(_gen_eigs(Mn, Ml)[-1]) if p else c  # λmax(M̂, M(s)) at this posture
        G = terms.gravity(q)
        if dcorners is not None:
            dterm = float(np.sqrt(np.max(np.einsum("ij,ik,kj->j", dcorners, P, dcorners))))
        else:
            dterm = float(np.sqrt(lam_P[-1]) * np.linalg.norm(dbar))
        a0w = max(a0w, np.sqrt(mu_q) * (_max_quad_over_box(G, P, corners, p) + dterm))
        Mk = terms.inertia(q, G) if p else None  # (nb, n, n)
        ss = _factor_draws(nb, p, rng, 4)  # (nb, m) factors s for the Euclidean estimate
        for jdir in range(int(directions)):
            u = rng.normal(size=n)
            u /= np.linalg.norm(u)
            H = terms.coriolis(q, u, G)
            a1w = max(a1w, np.sqrt(mu_q) * _max_quad_over_box(H, P, corners, p))
            if p:
                for s in ss.T:
                    Ms = terms.A + np.tensordot(s, Mk, axes=1)
                    y = np.linalg.solve(Ms, H @ (s - 1.0))
                    a1e = max(a1e, float(np.linalg.norm(y)))
                    if jdir == 0:
                        x = np.linalg.solve(Ms, G @ (s - 1.0))
                        dmax = float(np.linalg.norm(dbar)) / float(np.linalg.eigvalsh(Ms)[0])
                        a0e = max(a0e, float(np.linalg.norm(x)) + dmax)
        if not p:
            a0e = max(a0e, float(np.linalg.norm(dbar)) * float(lam_P[-1]))
    m_ref = c * lam_max_nom  # [kg·m²]
    k = (1.0 + float(margin)) / np.sqrt(m_ref)  # W-norm = M̂-norm / √m_ref
    for arr in (dbar, q_lo, q_hi):
        np.asarray(arr).setflags(write=False)
    return MismatchBounds(
        uncertainty=p,
        mu_lo=float(mu_lo),
        mu_hi=float(mu_hi),
        inertia_scale=float(c),
        sigma=float(sigma),
        sigma_closed_form=float(sigma_cf),
        inertia_ref=float(m_ref),
        a0=float(k * a0w),
        a1=float(k * a1w),
        a0_sgn=(1.0 + float(margin)) * a0e,
        a1_sgn=(1.0 + float(margin)) * a1e,
        disturbance=dbar,
        samples=int(samples),
        margin=float(margin),
        q_mu_lo=np.asarray(q_lo, dtype=float),
        q_mu_hi=np.asarray(q_hi, dtype=float),
    )


def _factor_draws(nb: int, p: float, rng: np.random.Generator, m: int) -> np.ndarray:
    """m factor vectors in [1 − p, 1 + p]^nb: half random corners, half uniform, (nb, m)."""
    half = m // 2
    corners = 1.0 + p * rng.choice((-1.0, 1.0), size=(nb, half))
    inner = 1.0 + p * rng.uniform(-1.0, 1.0, size=(nb, m - half))
    return np.concatenate([corners, inner], axis=1)


def mismatch_on_plant(
    nominal: pin.Model,
    true: pin.Model,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    inertia_scale: float = 1.0,
    samples: int = 2000,
    seed: int | None = 0,
) -> dict[str, float]:
    """Diagnostics of E(q) = I − M_true⁻¹(q)·c·M_nom(q) on one true plant, over sampled postures.

    Returns the largest weighted norm max |1 − c·λ(M_nom, M_true)| (what σ must cover), the
    Euclidean ‖E‖₂ and the induced ∞-norm ‖E‖_∞ (max row sum), and the largest condition
    number of M_nom (these last show why an unweighted σ is useless on real arms).
    """
    qs = sample_postures(np.asarray(lower, float), np.asarray(upper, float), int(samples), seed)
    Mn = mass_matrices(nominal, qs)
    Mt = mass_matrices(true, qs)
    mu = _gen_eigs(Mn, Mt)  # (N, n)
    E = np.eye(nominal.nv) - np.linalg.solve(Mt, inertia_scale * Mn)  # (N, n, n)
    return {
        "sigma_weighted": float(np.max(np.abs(1.0 - inertia_scale * mu))),
        "E_norm2": float(np.max(np.linalg.norm(E, 2, axis=(1, 2)))),
        "E_norm_inf": float(np.max(np.sum(np.abs(E), axis=2))),
        "cond_M_nominal": float(np.max(np.linalg.cond(Mn))),
        "samples": int(samples),
    }


def torque_level_bounds(
    nominal: pin.Model,
    M0: float,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    uncertainty: float,
    disturbance: float | np.ndarray = 0.0,
    samples: int = 1000,
    seed: int | None = 0,
    directions: int = 4,
    margin: float = 0.1,
) -> tuple[float, float]:
    """Sampled ā0, ā1 of (18) for the faithful RPTC with the scalar M0 of (14) [N·m, N·m·s²/rad²].

    From (10)–(13) with M0 = m0·I: ρ = −E u + n0 − M0·M⁻¹(n − d), E = I − M0·M⁻¹, so
    ‖ρ‖ ≤ σ‖u‖ + ā0 + ā1‖q̇‖² with ā0 ≥ ‖g0 − M0 M⁻¹g‖ + M0‖M⁻¹‖‖d̄‖ and
    ā1 ≥ ‖h0(û) − M0 M⁻¹h(û)‖ (h = C(q, û)û, ‖û‖ = 1), sampled over postures, unit directions
    and factors s ∈ [1 ± p] (corners and interior). An estimate, widened by ``margin``.
    """
    p = float(uncertainty)
    n = nominal.nv
    dbar = np.broadcast_to(np.asarray(disturbance, dtype=float), (n,))
    terms = _BodyTerms(nominal)
    rng = np.random.default_rng(None if seed is None else int(seed) + 2)
    qs = sample_postures(np.asarray(lower, float), np.asarray(upper, float), int(samples), seed)
    a0 = a1 = 0.0
    for q in qs:
        G = terms.gravity(q)
        Mk = terms.inertia(q, G)
        g0 = G.sum(axis=1)
        for s in _factor_draws(terms.nb, p, rng, 4).T if p else [np.ones(terms.nb)]:
            Ms = terms.A + np.tensordot(s, Mk, axes=1)
            lam_min = float(np.linalg.eigvalsh(Ms)[0])
            r0 = g0 - M0 * np.linalg.solve(Ms, G @ s)
            a0 = max(a0, float(np.linalg.norm(r0)) + M0 * float(np.linalg.norm(dbar)) / lam_min)
            for _ in range(int(directions)):
                u = rng.normal(size=n)
                u /= np.linalg.norm(u)
                H = terms.coriolis(q, u, G)
                r1 = H.sum(axis=1) - M0 * np.linalg.solve(Ms, H @ s)
                a1 = max(a1, float(np.linalg.norm(r1)))
    k = 1.0 + float(margin)
    return k * a0, k * a1


def model_key(model: pin.Model) -> bytes:
    """A digest of what the bounds depend on: inertias, armature, limits, gravity, structure."""
    import hashlib

    h = hashlib.sha1()
    for j in range(1, model.njoints):
        h.update(np.asarray(model.inertias[j].toDynamicParameters(), dtype=float).tobytes())
        h.update(np.asarray(model.jointPlacements[j].homogeneous, dtype=float).tobytes())
        h.update(model.joints[j].shortname().encode())
    for arr in (
        model.armature,
        model.lowerPositionLimit,
        model.upperPositionLimit,
        model.gravity.linear,
    ):
        h.update(np.asarray(arr, dtype=float).tobytes())
    h.update(np.asarray(model.parents, dtype=np.int64).tobytes())
    return h.digest()


_CACHE: dict[tuple, MismatchBounds] = {}


def cached_mismatch_bounds(
    nominal: pin.Model,
    *,
    uncertainty: float,
    inertia_scale: float | None = None,
    disturbance: tuple[float, ...] | float = 0.0,
    samples: int = 1000,
    seed: int | None = 0,
) -> MismatchBounds:
    """:func:`mismatch_bounds` over :func:`joint_box`, memoised on the model's content.

    Several runs of one robot (and the tests) share one estimate; the cache holds immutable
    results only.
    """
    n = nominal.nv
    dist = tuple(np.broadcast_to(np.asarray(disturbance, dtype=float), (n,)).tolist())
    key = (model_key(nominal), float(uncertainty), inertia_scale, dist, int(samples), seed)
    hit = _CACHE.get(key)
    if hit is None:
        hit = mismatch_bounds(
            nominal,
            uncertainty=uncertainty,
            inertia_scale=inertia_scale,
            disturbance=np.asarray(dist),
            samples=samples,
            seed=seed,
        )
        if len(_CACHE) > 64:
            _CACHE.clear()
        _CACHE[key] = hit
    return hit


def export_cache() -> tuple[tuple[tuple, MismatchBounds], ...]:
    """The memo of :func:`cached_mismatch_bounds` as picklable (key, bounds) pairs: what a sweep
    sends its workers with their chunks, so that the estimate the parent made when it built the
    controller is not made again in every worker."""
    return tuple(_CACHE.items())


def import_cache(entries: tuple[tuple[tuple, MismatchBounds], ...]) -> None:
    """Add :func:`export_cache`'s pairs to this process's memo (the results are immutable, the
    keys name the model's content and every parameter of the estimate)."""
    for key, value in entries:
        _CACHE.setdefault(key, value)
