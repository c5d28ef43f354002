"""The fit: base parameters by weighted least squares, then physically consistent parameters and
a set of physically consistent models that carries the fit's uncertainty.

1. **Weighted least squares** on the base regressor (Gautier & Khalil): ordinary least squares
   first, then every joint's rows weighted by 1/σ_i, σ_i the RMS of its residual [N·m], so a
   wrist's small torques count as much as a shoulder's. The covariance of β̂ is
   c·(Y_bᵀ Σ⁻¹ Y_b)⁻¹, inflated by c = f_s / (2 f_c) ≥ 1: after the low-pass of
   :mod:`rptc_pin.ident.filtering` only about one sample in c is independent, and the textbook
   covariance, which assumes white residuals, would be c times too confident.
2. **Physically consistent parameters** (Wensing, Kim & Slotine, RA-L 2018): every body's
   pseudo-inertia

       J_k = [[Σ_k, h_k], [h_kᵀ, m_k]],  Σ_k = ½ tr(I_k)·1 − I_k,  h_k = m_k c_k

   is positive semidefinite, which is exactly "some mass distribution has these 10 numbers"
   (mass ≥ 0, the triangle inequalities, the COM inside the body's mass). Armature, viscous and
   Coulomb friction are ≥ 0. Among such π the one nearest the data is kept:

       min ‖Lᵀ(K π − β_t)‖² + Σ_j ((π_j − π_j⁰) / s_j)²    s.t. J_k ⪰ ε·1,  J, b, F_c ≥ 0

   with F = L Lᵀ the information matrix of the WLS (the first term equals the weighted residual
   of the data up to a constant), β_t = β̂, and a weak prior: the URDF's π⁰ with a standard
   deviation s_j as large as the parameter itself (floors in :func:`prior_scale`). The data decide
   every direction they see; the prior only picks, among the models the data cannot tell apart,
   the one nearest the URDF. ε (:data:`EPSILON`) keeps each J_k strictly inside the cone, so the
   result loads under ``--strict-inertia``. Solved by cvxpy with Clarabel (an interior-point
   conic solver; SCS when Clarabel is not installed).
3. **The uncertainty set**: N draws β_s ~ 𝒩(β̂, Cov), each projected the same way (β_t = β_s):
   N physically consistent models whose spread is the fit's.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from ..errors import DataError
from .filtering import States
from .regressor import ParameterSpace

__all__ = ["EPSILON", "Fit", "fit", "model_of"]

#: Smallest eigenvalue each pseudo-inertia keeps [kg·m², kg].
EPSILON = 1e-7


@dataclasses.dataclass(frozen=True, eq=False)
class Fit:
    """An identified model and its uncertainty. Arrays are read-only.

    Attributes:
        space: the parameters (:class:`~rptc_pin.ident.regressor.ParameterSpace`).
        beta: WLS base parameters β̂, (r,).
        cov: their covariance, (r, r).
        sigma: RMS residual of each joint's effort after the WLS, (n,) [N·m].
        pi: the physically consistent parameters, (p,).
        models: N physically consistent draws, (N, p).
        condition: condition number of the base regressor, its columns scaled to unit norm.
        samples: samples S of the fit (each gives n rows).
        correlation: the covariance's inflation c = f_s / (2 f_c).
    """

    space: ParameterSpace
    beta: np.ndarray
    cov: np.ndarray
    sigma: np.ndarray
    pi: np.ndarray
    models: np.ndarray
    condition: float
    samples: int
    correlation: float

    def __post_init__(self) -> None:
        for a in (self.beta, self.cov, self.sigma, self.pi, self.models):
            a.setflags(write=False)

    @property
    def beta_std(self) -> np.ndarray:
        """Standard deviation of β̂, (r,)."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    def std(self) -> np.ndarray:
        """Standard deviation of each of the p consistent parameters over the set, (p,)."""
        return self.models.std(axis=0) if len(self.models) > 1 else np.zeros(self.space.p)

    def predict(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, pi: np.ndarray | None = None) -> np.ndarray:
        """τ = Y π of the consistent model (or of ``pi``) at T states, (T, n) [N·m]."""
        return self.space.torque(self.pi if pi is None else pi, q, v, a)


def condition_number(Yb: np.ndarray) -> float:
    """cond of a regressor with its columns scaled to unit norm (independent of units)."""
    norms = np.linalg.norm(Yb, axis=0)
    s = np.linalg.svd(Yb / np.where(norms > 0, norms, 1.0), compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def prior_scale(space: ParameterSpace) -> np.ndarray:
    """s_j of the prior: |π_j⁰|, at least a tenth of the largest |π⁰| of its kind over the bodies
    (1 for armature and friction, which URDFs seldom give), (p,)."""
    n, p0 = space.n, np.abs(space.prior)
    s = np.empty(space.p)
    inertial = p0[: 10 * n].reshape(n, 10)
    floor = np.maximum(0.1 * inertial.max(axis=0), 1e-6)  # (10,)
    s[: 10 * n] = np.maximum(inertial, floor).ravel()
    s[10 * n :] = np.maximum(p0[10 * n :], 1.0)
    return s


def _pseudo_inertia_to_pi(J):
    """π_k (10 affine cvxpy expressions) of a symmetric 4×4 pseudo-inertia J."""
    sxx, syy, szz = J[0, 0], J[1, 1], J[2, 2]
    return [J[3, 3], J[0, 3], J[1, 3], J[2, 3], syy + szz, -J[0, 1], sxx + szz, -J[0, 2], -J[1, 2], sxx + syy]


class _Projector:
    """The consistent fit of step 2 as one parametrized cvxpy problem, solved for many β_t."""

    def __init__(self, space: ParameterSpace, info: np.ndarray) -> None:
        import cvxpy as cp

        n, r = space.n, space.r
        scale = np.sqrt(np.clip(np.diag(info), 1e-300, None))  # equilibrate the base parameters
        L = np.linalg.cholesky(info / np.outer(scale, scale) + 1e-12 * np.eye(r))
        self.P = [cp.Variable((4, 4), PSD=True) for _ in range(n)]
        self.extra = cp.Variable(3 * n, nonneg=True)  # armature, viscous, Coulomb
        pi = cp.hstack([e for P in self.P for e in _pseudo_inertia_to_pi(P + EPSILON * np.eye(4))] + [self.extra])
        self.target = cp.Parameter(r)
        Kf = space.to_base_matrix * scale[:, None]  # D K: x^T F x = (D x)^T F~ (D x)
        s = prior_scale(space)
        data = cp.sum_squares(L.T @ (Kf @ pi - self.target))
        prior = cp.sum_squares(cp.multiply(1.0 / s, pi - space.prior))
        self.scale = scale
        self.pi = pi
        self.problem = cp.Problem(cp.Minimize(data + prior))
        self.solver = "CLARABEL" if "CLARABEL" in cp.installed_solvers() else "SCS"

    def __call__(self, beta_t: np.ndarray) -> np.ndarray:
        import warnings

        import cvxpy as cp

        self.target.value = np.asarray(beta_t, dtype=float) * self.scale
        try:
            with warnings.catch_warnings():  # "optimal_inaccurate" is judged below, not printed
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=self.solver)
        except cp.error.SolverError as exc:
            raise DataError(f"the physically consistent fit failed: {' '.join(str(exc).split())}") from None
        if self.problem.status not in ("optimal", "optimal_inaccurate"):
            raise DataError(f"the physically consistent fit failed: solver status {self.problem.status}")
        return np.asarray(self.pi.value, dtype=float)


def fit(space: ParameterSpace, states: States, *, models: int = 20, seed: int = 0) -> Fit:
    """Identify β̂, its covariance, the consistent π and a set of ``models`` consistent draws.

    Raises:
        DataError: no effort, too few samples for the base parameters, a regressor that excites
            some base parameter not at all, or a solver failure.
    """
    if states.effort is None:
        raise DataError("identification needs effort samples")
    S, n = states.q.shape
    if S * n < 2 * space.r:
        raise DataError(f"{S} samples give {S * n} equations for {space.r} base parameters: record longer")
    Yb = space.base_regressor(space.regressor(states.q, states.v, states.a))  # (S n, r)
    tau = np.asarray(states.effort, dtype=float).ravel()  # (S n,) [N·m]
    cond = condition_number(Yb)
    if not np.isfinite(cond) or cond > 1e12:
        raise DataError(
            f"the log does not excite every base parameter (condition number {cond:.3g}): "
            "record an excitation trajectory (rptc-pin excite)"
        )
    beta0, *_ = np.linalg.lstsq(Yb, tau, rcond=None)
    res = (tau - Yb @ beta0).reshape(S, n)
    dof = max(S - space.r / n, 1.0)
    floor = 1e-9 * np.sqrt(np.mean(tau.reshape(S, n) ** 2, axis=0)) + 1e-300
    sigma = np.maximum(np.sqrt((res**2).sum(axis=0) / dof), floor)  # (n,) [N·m]
    w = np.tile(1.0 / sigma, S)  # (S n,)
    A = Yb * w[:, None]
    beta, *_ = np.linalg.lstsq(A, tau * w, rcond=None)
    sigma = np.maximum(np.sqrt((((tau - Yb @ beta).reshape(S, n)) ** 2).sum(axis=0) / dof), floor)
    info = A.T @ A  # (r, r)
    correlation = max(1.0, 1.0 / (2.0 * states.cutoff * states.dt))
    cov = correlation * np.linalg.inv(info)
    project = _Projector(space, info / correlation)
    pi = project(beta)
    draws = np.zeros((0, space.p))
    if models > 0:
        rng = np.random.default_rng(seed)
        C = np.linalg.cholesky(cov + 1e-15 * np.max(np.diag(cov)) * np.eye(space.r))
        draws = np.array([project(beta + C @ rng.standard_normal(space.r)) for _ in range(models)])
    return Fit(
        space=space,
        beta=beta,
        cov=cov,
        sigma=sigma,
        pi=pi,
        models=draws,
        condition=cond,
        samples=S,
        correlation=correlation,
    )


def model_of(space: ParameterSpace, pi: np.ndarray) -> pin.Model:
    """A new Pinocchio model: the space's kinematics with the inertias, armature, damping and
    friction of ``pi`` (the space's model is not modified)."""
    n = space.n
    pi = np.asarray(pi, dtype=float)
    model = space.model.copy()
    for k in range(n):
        model.inertias[k + 1] = pin.Inertia.FromDynamicParameters(pi[10 * k : 10 * k + 10])
    model.armature = pi[10 * n : 11 * n].copy()
    model.damping = pi[11 * n : 12 * n].copy()
    model.friction = pi[12 * n : 13 * n].copy()
    return model
