"""Excitation trajectories: finite Fourier series that make the base regressor well conditioned.

Joint i follows K harmonics of the base frequency f_0 (Swevers et al., 1997), ω_k = 2π f_0 k::

    q̇_i(t) = Σ_k a_ik cos(ω_k t) + b_ik sin(ω_k t)                                   [rad/s]
    q_i(t)  = q0_i + Σ_k (a_ik sin(ω_k t) − b_ik cos(ω_k t) + b_ik) / ω_k             [rad]
    q̈_i(t) = Σ_k ω_k (b_ik cos(ω_k t) − a_ik sin(ω_k t))                             [rad/s²]

periodic with period 1/f_0; it starts (and, after a whole number of periods, ends) at q0 at rest:
q̇(0) = Σ_k a_ik = 0 and q̈(0) = Σ_k ω_k b_ik = 0, which the coefficients satisfy by construction
(the free coefficients are projected onto those two planes).

Limits: q0 is the middle of each joint's range; every candidate is scaled joint by joint so that
q stays inside the range less :data:`POSITION_MARGIN` at each end, |q̇| ≤ :data:`VELOCITY_FRACTION`
of the URDF's velocity limit and |q̈| ≤ the acceleration limit (URDFs give none: an argument);
the nominal model's effort along it (rigid body, URDF armature and friction) must stay below
:data:`EFFORT_FRACTION` of the effort limits, a penalty during the search and a final uniform
scaling if needed.

The search: CMA-ES (``cmaes``) over the 2nK coefficients, minimizing the condition number of the
base regressor (columns scaled to unit norm, :func:`rptc_pin.ident.fit.condition_number`) on
:data:`GRID` samples of one period; seeded, so the same arguments give the same trajectory.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import ConfigError
from .fit import condition_number
from .regressor import ParameterSpace

__all__ = ["Excitation", "design_excitation"]

POSITION_MARGIN = 0.1  #: fraction of each joint's range kept free at each end
VELOCITY_FRACTION = 0.8  #: of the URDF velocity limit
EFFORT_FRACTION = 0.8  #: of the URDF effort limit, on the nominal model
DEFAULT_ACCELERATION = 8.0  #: [rad/s²] acceleration limit when none is given
DEFAULT_VELOCITY = 2.0  #: [rad/s] velocity limit of a joint whose URDF gives none
DEFAULT_EVALUATIONS = 600  #: candidates the search tries
GRID = 240  #: samples of one period for the search
FINE = 50  #: the final limits are checked on GRID·FINE samples of a period
SAFETY = 0.999  #: the final trajectory's peak as a fraction of the binding limit (peaks between samples)


@dataclasses.dataclass(frozen=True, eq=False)
class Excitation:
    """A finite Fourier series (module docstring). Arrays are read-only.

    Attributes:
        q0: start (and centre) posture, (n,) [rad].
        a, b: velocity coefficients of the harmonics, (n, K) [rad/s].
        base_frequency: f_0 [Hz].
        condition: condition number of the base regressor along it (one period).
    """

    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    base_frequency: float
    condition: float = float("nan")

    def __post_init__(self) -> None:
        for x in (self.q0, self.a, self.b):
            x.setflags(write=False)

    @property
    def n(self) -> int:
        return len(self.q0)

    @property
    def harmonics(self) -> int:
        return self.a.shape[1]

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈ at the times ``t`` (T,) [s], each (T, n)."""
        t = np.asarray(t, dtype=float)
        w = 2 * np.pi * self.base_frequency * np.arange(1, self.harmonics + 1)  # (K,) [rad/s]
        s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))  # (T, K)
        q = self.q0 + (s @ (self.a / w).T) - (c @ (self.b / w).T) + (self.b / w).sum(axis=1)
        v = c @ self.a.T + s @ self.b.T
        acc = c @ (self.b * w).T - s @ (self.a * w).T
        return q, v, acc


def _project(x: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) on the planes Σ_k a_k = 0 and Σ_k ω_k b_k = 0 from free (2, n, K) coefficients."""
    a = x[0] - x[0].mean(axis=1, keepdims=True)
    b = x[1] - np.outer(x[1] @ w, w) / (w @ w)
    return a, b


def design_excitation(
    space: ParameterSpace,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    velocity_limit: np.ndarray,
    effort_limit: np.ndarray,
    acceleration_limit: float = DEFAULT_ACCELERATION,
    harmonics: int = 5,
    base_frequency: float = 0.1,
    evaluations: int = DEFAULT_EVALUATIONS,
    seed: int = 0,
) -> Excitation:
    """The excitation of ``harmonics`` harmonics of ``base_frequency`` with the smallest condition
    number the search finds, inside the limits (module docstring).

    Raises:
        ConfigError: a bad argument (harmonics < 1, frequencies ≤ 0, a limit ≤ 0).
    """
    if harmonics < 1:
        raise ConfigError(f"excite: harmonics must be ≥ 1, got {harmonics}")
    if not base_frequency > 0:
        raise ConfigError(f"excite: base frequency must be > 0 Hz, got {base_frequency}")
    if not acceleration_limit > 0:
        raise ConfigError(f"excite: acceleration limit must be > 0 rad/s², got {acceleration_limit}")
    from cmaes import CMA

    n, K = space.n, harmonics
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    half = 0.5 * (hi - lo) * (1 - 2 * POSITION_MARGIN)  # (n,) [rad]
    q0 = 0.5 * (lo + hi)
    vmax = VELOCITY_FRACTION * np.where(np.isfinite(velocity_limit), velocity_limit, DEFAULT_VELOCITY)
    tau_max = EFFORT_FRACTION * np.asarray(effort_limit, dtype=float)  # inf where none
    w = 2 * np.pi * base_frequency * np.arange(1, K + 1)
    t = np.arange(GRID) / (GRID * base_frequency)  # one period

    def feasible(a, b, grid=t, safety=1.0) -> Excitation:
        ex = Excitation(q0=q0.copy(), a=a, b=b, base_frequency=base_frequency)
        q, v, acc = ex.evaluate(grid)
        ratio = np.max(
            np.stack(
                [
                    np.abs(q - q0).max(axis=0) / half,
                    np.abs(v).max(axis=0) / vmax,
                    np.abs(acc).max(axis=0) / acceleration_limit,
                ]
            ),
            axis=0,
        )  # (n,)
        scale = safety / np.maximum(ratio, 1e-12)
        return Excitation(q0=q0.copy(), a=a * scale[:, None], b=b * scale[:, None], base_frequency=base_frequency)

    def cost(ex: Excitation) -> tuple[float, float]:
        q, v, acc = ex.evaluate(t)
        Y = space.regressor(q, v, acc)
        effort = np.abs((Y @ space.prior).reshape(GRID, n)).max(axis=0)
        over = float(np.max(effort / tau_max))
        return np.log(condition_number(space.base_regressor(Y))) + 10.0 * max(0.0, over - 1.0), over

    rng = np.random.default_rng(seed)
    opt = CMA(mean=rng.standard_normal(2 * n * K), sigma=0.5, seed=seed)
    best, best_cost = None, np.inf
    while opt.generation * opt.population_size < evaluations:
        told = []
        for _ in range(opt.population_size):
            x = opt.ask()
            ex = feasible(*_project(x.reshape(2, n, K), w))
            c, _ = cost(ex)
            told.append((x, c))
            if c < best_cost:
                best, best_cost = ex, c
        opt.tell(told)
    # the limits between the search's samples: on a grid FINE times finer, with a margin of SAFETY
    best = feasible(np.array(best.a), np.array(best.b), np.arange(GRID * FINE) / (GRID * FINE * base_frequency), SAFETY)
    # the effort limit, if the search left it broken: shrink every joint alike
    _, over = cost(best)
    f = 1.0
    while over > 1.0 and f > 1e-3:
        f *= 0.9
        best = Excitation(q0=q0.copy(), a=best.a * 0.9, b=best.b * 0.9, base_frequency=base_frequency)
        _, over = cost(best)
    q, v, acc = best.evaluate(t)
    cond = condition_number(space.base_regressor(space.regressor(q, v, acc)))
    return dataclasses.replace(best, condition=cond)
