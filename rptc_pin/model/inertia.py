"""Is a link's (mass, inertia) physical, and if it is only slightly not, its nearest physical one.

A rigid body is physical when its mass m ≥ 0 and the principal moments a ≤ b ≤ c of its
inertia about the centre of mass satisfy the triangle inequality c ≤ a + b (which implies
a ≥ 0: a real mass distribution). A massless body must have no inertia. What a URDF gives is
judged by its *excess*, the amount by which it breaks that rule [kg·m²]:

    excess = c − a − b   (m > 0),        excess = c   (m = 0: the whole inertia)

and the tolerances below are documented in ``docs/urdf-loading.md``:

* **rounding**: excess ≤ ``ROUNDING`` · J_ref, with J_ref = (total mass) · (robot size)² the
  robot's inertia scale, and excess ≤ ``SLIGHT`` · c (a per-link test: a robot's scale never
  passes a link grossly wrong for its own size). Accepted as is, silently (e.g. principal moments
  −2e-22 against 3e-06 on a 20 kg robot).
* **slight**: excess ≤ ``SLIGHT`` · c (10 % of the link's own largest moment), or
  excess ≤ ``NEGLIGIBLE`` · J_ref (too small to matter at the robot's scale). The link is
  *repaired* to the nearest physical inertia (:func:`nearest_physical`: principal axes, mass and
  centre of mass kept, principal moments projected onto the triangle-inequality cone in the
  Euclidean norm), and the loader warns in one line with the size of the violation and of the
  change. Repair, not use as is, because a body that breaks the triangle inequality has no mass
  distribution, and MuJoCo refuses such a body: repairing gives one physical body that every
  plant (Pinocchio, MuJoCo) and every bound of M(q) agree on, changed by at most the violation.
  It changes less than MuJoCo's ``balanceinertia``, which sets all three moments to their mean.
* **gross**: anything else (or a negative mass). Refused, naming the link, unless the user asks
  for the repair of any non-physical inertia (``repair_inertia``): then the nearest physical one
  too (:attr:`InertiaVerdict.repaired` is given for every non-physical verdict with m ≥ 0; for a
  massless link it is no inertia at all, PyBullet's dummy inertia on a massless link dropped).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

__all__ = ["InertiaVerdict", "ROUNDING", "SLIGHT", "NEGLIGIBLE", "judge_inertia", "nearest_physical"]

ROUNDING = 1e-9  #: excess below this fraction of J_ref is rounding: accepted as is
SLIGHT = 0.10  #: excess up to this fraction of the link's largest principal moment is repaired
NEGLIGIBLE = 1e-6  #: excess up to this fraction of J_ref is repaired whatever its relative size

# The triangle inequalities as A x ≤ 0 on the principal moments x = (a, b, c), any order.
_A = np.array([[1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])


def nearest_physical(moments: np.ndarray) -> np.ndarray:
    """The physical principal moments nearest (Euclidean norm) to ``moments``, (3,) [kg·m²].

    The physical set {x : x_i ≤ x_j + x_k for all i} is a convex polyhedral cone, so the
    projection is the feasible candidate of least distance among the projections onto the
    faces spanned by each subset of the three constraints (exact, no iteration)."""
    p = np.asarray(moments, dtype=float)
    if np.all(_A @ p <= 0.0):
        return p.copy()
    best, best_d = np.zeros(3), float(np.linalg.norm(p))  # the apex (all constraints active)
    for k in (1, 2):
        for rows in itertools.combinations(range(3), k):
            A = _A[list(rows)]
            lam = np.linalg.solve(A @ A.T, A @ p)  # multipliers of the active constraints
            if np.any(lam < 0.0):
                continue
            x = p - A.T @ lam
            if np.all(_A @ x <= 1e-12 * max(1.0, float(np.abs(p).max()))):
                d = float(np.linalg.norm(x - p))
                if d < best_d:
                    best, best_d = x, d
    return best


@dataclass(frozen=True)
class InertiaVerdict:
    """How a link's inertia fares against the rules of this module.

    Attributes:
        kind: ``"physical"``, ``"rounding"``, ``"slight"`` or ``"gross"``.
        moments: principal moments as given, ascending, (3,) [kg·m²].
        excess: c − a − b, or c for a massless link [kg·m²] (≤ 0 when physical).
        relative: excess / c (1 for a massless link with inertia).
        repaired: the nearest physical inertia about the COM, (3, 3) [kg·m²] (a ``"slight"`` or
            ``"gross"`` verdict of a link with m ≥ 0; None otherwise).
    """

    kind: str
    moments: np.ndarray
    excess: float
    relative: float
    repaired: np.ndarray | None = None

    def describe(self, mass: float) -> str:
        """The violation in words: what is broken and by how much."""
        m = ", ".join(f"{x:.4g}" for x in self.moments)
        if mass == 0.0:
            return f"zero mass but a non-zero inertia (principal moments {m} kg·m²)"
        neg = " (not positive semi-definite)" if self.moments[0] < 0 else ""
        return (
            f"principal moments {m} kg·m²{neg} break the triangle inequality a + b ≥ c by "
            f"{self.excess:.3g} kg·m² ({100 * self.relative:.3g} % of the largest)"
        )

    def change(self, inertia: np.ndarray) -> str:
        """The size of the repair, relative to the given inertia (Frobenius norm)."""
        d = np.linalg.norm(self.repaired - inertia) / max(float(np.linalg.norm(inertia)), 1e-300)
        return f"{100 * d:.3g} %"


def judge_inertia(mass: float, inertia: np.ndarray, j_ref: float) -> InertiaVerdict:
    """Judge one link's (finite) mass [kg] and inertia about its COM (3, 3) [kg·m²].

    Args:
        mass: the link's mass [kg].
        inertia: the symmetric inertia tensor about the COM, (3, 3) [kg·m²].
        j_ref: the robot's inertia scale, (total mass)·(size)² [kg·m²].
    """
    sym = 0.5 * (np.asarray(inertia, dtype=float) + np.asarray(inertia, dtype=float).T)
    lam, vec = np.linalg.eigh(sym)  # ascending principal moments, principal axes as columns
    if mass < 0.0:
        return InertiaVerdict("gross", lam, float("inf"), float("inf"))
    c = float(np.abs(lam).max())
    if mass == 0.0:
        excess, target = c, np.zeros(3)
    else:
        excess = float(lam[2] - lam[0] - lam[1])
        target = nearest_physical(lam)
    if excess <= 0.0:
        return InertiaVerdict("physical", lam, excess, 0.0)
    relative = excess / c if c > 0 else float("inf")
    if excess <= ROUNDING * j_ref and relative <= SLIGHT:
        return InertiaVerdict("rounding", lam, excess, relative)
    repaired = vec @ np.diag(target) @ vec.T
    repaired = 0.5 * (repaired + repaired.T)
    if (mass > 0.0 and relative <= SLIGHT) or excess <= NEGLIGIBLE * j_ref:
        return InertiaVerdict("slight", lam, excess, relative, repaired)
    return InertiaVerdict("gross", lam, excess, relative, repaired)
