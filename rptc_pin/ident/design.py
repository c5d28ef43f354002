"""Robust design from data: the bounds the laws need, over the identified set of models.

The set S is the identified model M̂ and the N physically consistent draws of
:mod:`rptc_pin.ident.fit`. Over S and P uniform postures q:

* the bounds of M⁻¹ of eq. (14) for the paper's RPTC: γ1 = min λmin(M_s⁻¹(q)) = 1 / max λmax(M_s),
  γ2 = 1 / min λmin(M_s), hence M0 = 2/(γ1 + γ2) and σ = (γ2 − γ1)/(γ2 + γ1) of eq. (17);
* the mismatch of rptc_acc's nominal model M̂ = c·M_id: μ ∈ [μ_lo, μ_hi], the range of the
  generalized eigenvalues λ(M_id⁻¹(q), M_s(q)); the σ-optimal c = 2/(μ_lo + μ_hi) and
  σ = (μ_hi − μ_lo)/(μ_hi + μ_lo) (what :mod:`rptc_pin.design.mismatch` computes over a ±p box);
* the ±p that ``[model]``/``[bounds]`` and rptc_acc's automatic ā0, ā1 read: p = max(1 − μ_lo, μ_hi − 1).

Unlike the ±p box of :func:`rptc_pin.design.bounds.compute_bounds` (which scales the bodies and
keeps the armature), the set moves the armature too, as the data do. The postures are sampled, not
refined: the extremes are those of P postures (a true plant is checked on the same footing by
:func:`check_on`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from .fit import Fit, model_of

__all__ = ["POSTURES", "SetBounds", "set_bounds"]

#: Uniform postures the set's bounds are sampled at.
POSTURES = 1000


def _mass_matrices(model: pin.Model, Q: np.ndarray) -> np.ndarray:
    data = model.createData()
    out = np.empty((len(Q), model.nv, model.nv))
    for k, q in enumerate(Q):
        M = pin.crba(model, data, q)
        out[k] = np.triu(M) + np.triu(M, 1).T
    return out


@dataclasses.dataclass(frozen=True)
class SetBounds:
    """The bounds over the identified set (module docstring)."""

    gamma1: float  # [1/(kg·m²)] min λ(M⁻¹)
    gamma2: float  # [1/(kg·m²)] max λ(M⁻¹)
    mu_lo: float  # min λ(M_id⁻¹ M_s)
    mu_hi: float  # max λ(M_id⁻¹ M_s)
    postures: int
    models: int

    @property
    def M0(self) -> float:
        """M0 = 2/(γ1 + γ2), eq. (14) [kg·m²]."""
        return 2.0 / (self.gamma1 + self.gamma2)

    @property
    def sigma(self) -> float:
        """σ = (γ2 − γ1)/(γ2 + γ1), eq. (17)."""
        return (self.gamma2 - self.gamma1) / (self.gamma2 + self.gamma1)

    @property
    def inertia_scale(self) -> float:
        """rptc_acc's c = 2/(μ_lo + μ_hi)."""
        return 2.0 / (self.mu_lo + self.mu_hi)

    @property
    def mismatch_sigma(self) -> float:
        """rptc_acc's σ = (μ_hi − μ_lo)/(μ_hi + μ_lo)."""
        return (self.mu_hi - self.mu_lo) / (self.mu_hi + self.mu_lo)

    @property
    def p(self) -> float:
        """The ±p of the set: max(1 − μ_lo, μ_hi − 1)."""
        return max(1.0 - self.mu_lo, self.mu_hi - 1.0)

    def to_dict(self) -> dict:
        return {
            **dataclasses.asdict(self),
            "M0": self.M0,
            "sigma": self.sigma,
            "inertia_scale": self.inertia_scale,
            "mismatch_sigma": self.mismatch_sigma,
            "p": self.p,
        }


def set_bounds(fit: Fit, lower: np.ndarray, upper: np.ndarray, *, postures: int = POSTURES, seed: int = 0) -> SetBounds:
    """The bounds of the identified model and its set at ``postures`` uniform postures in [lower, upper]."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    Q = lo + (hi - lo) * rng.random((postures, len(lo)))
    M_id = _mass_matrices(model_of(fit.space, fit.pi), Q)  # (P, n, n)
    w, V = np.linalg.eigh(M_id)
    S = V / np.sqrt(w)[:, None, :]  # M_id^{-1/2} up to a rotation, (P, n, n)
    lam_lo, lam_hi, mu_lo, mu_hi = w[:, 0].min(), w[:, -1].max(), 1.0, 1.0
    for pi in fit.models:
        M = _mass_matrices(model_of(fit.space, pi), Q)
        lam = np.linalg.eigvalsh(M)
        lam_lo, lam_hi = min(lam_lo, lam[:, 0].min()), max(lam_hi, lam[:, -1].max())
        mu = np.linalg.eigvalsh(np.transpose(S, (0, 2, 1)) @ M @ S)
        mu_lo, mu_hi = min(mu_lo, mu.min()), max(mu_hi, mu.max())
    return SetBounds(
        gamma1=float(1.0 / lam_hi),
        gamma2=float(1.0 / lam_lo),
        mu_lo=float(mu_lo),
        mu_hi=float(mu_hi),
        postures=int(postures),
        models=len(fit.models),
    )


def check_on(bounds: SetBounds, true_model: pin.Model, lower, upper, *, postures: int = POSTURES, seed: int = 1):
    """‖I − M0·M_true⁻¹(q)‖ of eq. (16) at fresh uniform postures, and whether it is ≤ σ:
    (max over the postures, holds)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    lam = np.linalg.eigvalsh(_mass_matrices(true_model, lo + (hi - lo) * rng.random((postures, len(lo)))))
    E = float(np.abs(1.0 - bounds.M0 / lam).max())
    return E, E <= bounds.sigma
