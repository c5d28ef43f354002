"""Automatic bounds γ1, γ2 of M⁻¹(q), eqs. (14)–(17).

The paper needs constants with γ1 ≤ λmin(M⁻¹(q)) and λmax(M⁻¹(q)) ≤ γ2 for every posture q
(eq. (15) prints a norm; the bound on ‖E‖ of (16)–(17) needs the eigenvalue bounds, see
``docs/paper-notes.md``). Then

    M0 = 2/(γ1 + γ2) · I        (14)
    σ  = (γ2 − γ1)/(γ1 + γ2)    (17)

and ‖E‖ = ‖I − M0·M⁻¹(q)‖ ≤ σ (16) for every q whose M⁻¹ eigenvalues lie in [γ1, γ2].

Since λ(M⁻¹) = 1/λ(M): γ1 = 1 / max_q λmax(M(q)) and γ2 = 1 / min_q λmin(M(q)).

How they are found:

1. uniform samples of q inside the joint limits (continuous joints over one turn), M(q) from
   Pinocchio's CRBA, batched ``eigvalsh``, in chunks of postures: memory is one chunk of mass
   matrices (:data:`CHUNK_BYTES`) and only the running extremes and the worst postures are
   kept, whatever the number of samples. The first chunks are timed; when the whole work is
   estimated above :data:`PROGRESS_AFTER` the estimate is printed on stderr and a progress bar
   follows;
2. local refinement (bounded L-BFGS-B) from the few worst samples of each extreme, so the
   extremes are found, not just approximated;
3. over the uncertainty set (every body's mass and inertia scaled within [1 − p, 1 + p]):
   M(q) = A + Σ_k s_k M_k(q) with the armature A fixed and each body's contribution M_k(q)
   positive semi-definite, so M grows monotonically (Loewner order) with every s_k. The
   extremes over the box are therefore at its two corners: λmax at all s_k = 1 + p, λmin at
   all s_k = 1 − p. No sampling of the factors is needed.

The bounds come from the nominal model alone (what the controller believes); whether the
assumption ‖E‖ ≤ σ (16) holds on the true plant is a separate check, :func:`check_assumption`,
made by the runner, so that only the simulator and that check ever read the true plant.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import BoundsError, ConfigError
from ..model.model_pair import ModelPair, scale_model
from ..model.robot import Robot

__all__ = [
    "CHUNK_BYTES",
    "DEFAULT_SAMPLES",
    "PROGRESS_AFTER",
    "AssumptionCheck",
    "InertiaBounds",
    "check_assumption",
    "chunk_size",
    "compute_bounds",
    "mass_matrices",
    "posture_chunks",
    "sample_postures",
    "sampled_mismatch",
]


#: Postures sampled by default for the bounds (and by a config's ``[bounds] samples``).
DEFAULT_SAMPLES = 20000
#: Memory for the mass matrices of one chunk of postures [bytes]: sampling runs in chunks, so a
#: 200-DOF chain costs this much whatever the number of samples.
CHUNK_BYTES = 64 * 2**20
_PROBE = 32  # postures in the first chunk, timed for the estimate
PROGRESS_AFTER = 2.0  #: [s] estimated work above which the estimate and a progress bar go to stderr
_REFINE_ITERATIONS = 10  # L-BFGS-B iterations per start assumed by the estimate


def sample_postures(lower: np.ndarray, upper: np.ndarray, samples: int, seed: int | None) -> np.ndarray:
    """Uniform postures inside [lower, upper], (samples, n): the concatenation of
    :func:`posture_chunks` (same seed, same numbers)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(lower, upper, size=(samples, len(lower)))


def chunk_size(n: int) -> int:
    """Postures per chunk for an n-DOF model: their mass matrices fit in :data:`CHUNK_BYTES`."""
    return max(1, CHUNK_BYTES // (8 * n * n))


def posture_chunks(
    lower: np.ndarray, upper: np.ndarray, samples: int, seed: int | None, chunk: int | None = None
) -> Iterator[np.ndarray]:
    """The postures of :func:`sample_postures` in consecutive chunks, (≤ chunk, n) each.

    The first two chunks are small (``_PROBE`` postures to warm up, then ``8 · _PROBE``, timed
    for the estimate); the generator draws the same numbers in the same order whatever the
    chunk sizes."""
    rng = np.random.default_rng(seed)
    n = len(lower)
    chunk = chunk or chunk_size(n)
    start, k = 0, 0
    while start < samples:
        c = min((_PROBE, 8 * _PROBE)[k] if k < 2 else chunk, chunk, samples - start)
        yield rng.uniform(lower, upper, size=(c, n))
        start, k = start + c, k + 1


class _Progress:
    """A tqdm bar on stderr, shown only when the estimated work exceeds ``PROGRESS_AFTER``."""

    def __init__(self) -> None:
        self.bar = None

    def start(self, estimate: float, total: int, what: str) -> None:
        if estimate <= PROGRESS_AFTER or self.bar is not None:
            return
        from tqdm import tqdm

        about = f", about {estimate:.0f} s estimated" if np.isfinite(estimate) else ""
        print(f"rptc-pin: bounds: {what}{about}", file=sys.stderr, flush=True)
        self.bar = tqdm(total=total, file=sys.stderr, leave=False, mininterval=1.0)

    def update(self, k: int) -> None:
        if self.bar is not None:
            self.bar.update(k)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


@dataclass
class _Worst:
    """The ``keep`` most extreme values seen so far, with their sample index and posture."""

    keep: int
    sense: float  # +1 keeps the smallest values, −1 the largest
    values: np.ndarray = field(default_factory=lambda: np.empty(0))
    index: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    postures: np.ndarray | None = None

    def add(self, values: np.ndarray, qs: np.ndarray, offset: int) -> None:
        vals = np.concatenate([self.values, values])
        idx = np.concatenate([self.index, offset + np.arange(len(values))])
        q = qs if self.postures is None else np.vstack([self.postures, qs])
        order = np.lexsort((idx, self.sense * vals))[: self.keep]  # ties: the earlier sample first
        self.values, self.index, self.postures = vals[order], idx[order], q[order]


def _scan_extremes(
    light: pin.Model,
    heavy: pin.Model,
    lower: np.ndarray,
    upper: np.ndarray,
    samples: int,
    seed: int | None,
    keep: int,
    progress: _Progress,
    passes: int,
) -> tuple[_Worst, _Worst]:
    """The ``keep`` smallest λmin(M_light(q)) and largest λmax(M_heavy(q)) over the sampled
    postures, in chunks (memory: one chunk of mass matrices).

    Raises:
        BoundsError: M_light(q) is not positive definite (or not finite) at some sample.
    """
    low, high = _Worst(keep, 1.0), _Worst(keep, -1.0)
    n = len(lower)
    done = 0
    for k, qs in enumerate(posture_chunks(lower, upper, samples, seed)):
        t0 = time.perf_counter()
        lam_light = np.linalg.eigvalsh(mass_matrices(light, qs))  # (c, n), ascending
        lam_heavy = lam_light if heavy is light else np.linalg.eigvalsh(mass_matrices(heavy, qs))
        if np.any(lam_light[:, 0] <= 0) or not np.all(np.isfinite(lam_light)):
            k = int(np.argmin(lam_light[:, 0]))
            raise BoundsError(f"M(q) is not positive definite at q = {np.round(qs[k], 4).tolist()}")
        low.add(lam_light[:, 0], qs, done)
        high.add(lam_heavy[:, -1], qs, done)
        if k == 1:  # the timed probe: estimate the whole work from it
            per = (time.perf_counter() - t0) / len(qs) / (1 if heavy is light else 2)  # [s] per M(q)
            work = samples * passes + 2 * keep * _REFINE_ITERATIONS * (n + 1)
            progress.start(
                per * work, samples, f"{samples} postures of a {n}-DOF model, then refinement from {2 * keep}"
            )
        done += len(qs)
        progress.update(len(qs))
    return low, high


def sampled_mismatch(
    model: pin.Model, M0: float, lower: np.ndarray, upper: np.ndarray, samples: int, seed: int | None
) -> tuple[float, np.ndarray]:
    """max over the sampled postures of ‖I − M0·M⁻¹(q)‖ = max_i |1 − M0/λ_i(M(q))|, and where.

    Same postures as :func:`sample_postures` (same seed), in chunks; the first posture with
    the largest value is returned, (value, posture (n,))."""
    best, best_q = -np.inf, None
    for qs in posture_chunks(lower, upper, samples, seed):
        lam = np.linalg.eigvalsh(mass_matrices(model, qs))
        E = np.max(np.abs(1.0 - M0 / lam), axis=1)
        k = int(np.argmax(E))
        if E[k] > best:
            best, best_q = float(E[k]), qs[k].copy()
    return best, best_q


def mass_matrices(model: pin.Model, qs: np.ndarray) -> np.ndarray:
    """M(q) for each row of ``qs`` (CRBA, symmetrised), (N, n, n)."""
    data = model.createData()
    n = model.nv
    out = np.empty((qs.shape[0], n, n))
    crba = pin.crba
    for k in range(qs.shape[0]):
        out[k] = crba(model, data, qs[k])
    iu = np.triu_indices(n, 1)
    out[:, iu[1], iu[0]] = out[:, iu[0], iu[1]]  # CRBA fills the upper triangle
    return out


def _eig_extreme(model: pin.Model, data: pin.Data, q: np.ndarray, which: int) -> float:
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    return float(np.linalg.eigvalsh(M)[which])


def _refine(
    model: pin.Model,
    starts: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    which: int,
    sense: float,
    progress: _Progress | None = None,
) -> tuple[float, np.ndarray]:
    """Minimise ``sense · λ_which(M(q))`` from each start; best (value, q) in the original sense."""
    from scipy.optimize import minimize

    data = model.createData()
    best_val, best_q = np.inf, starts[0]
    for q0 in starts:
        if progress is not None:
            progress.update(1)
        res = minimize(
            lambda q: sense * _eig_extreme(model, data, q, which),
            q0,
            method="L-BFGS-B",
            bounds=list(zip(lower, upper, strict=True)),
            options={"maxiter": 200, "ftol": 1e-14, "gtol": 1e-10},
        )
        val = sense * _eig_extreme(model, data, res.x, which)
        val0 = sense * _eig_extreme(model, data, q0, which)
        if val0 < val:  # never worse than the sample itself
            val, res.x = val0, q0
        if val < best_val:
            best_val, best_q = val, np.array(res.x)
    return sense * best_val, best_q


@dataclass(frozen=True)
class InertiaBounds:
    """Eigenvalue bounds of M⁻¹ over the joint space and what follows from them. Computed from
    the nominal model (and the uncertainty box) only: what a controller may be given.

    Attributes:
        gamma1: sampled and refined min over q of λmin(M⁻¹(q)), no margin [1/(kg·m²)].
        gamma2: sampled and refined max over q of λmax(M⁻¹(q)), no margin [1/(kg·m²)].
        q_gamma1, q_gamma2: postures where those extremes were found, (n,).
        samples: number of sampled postures.
        uncertainty: p of the uncertainty set the bounds cover (0: the model alone).
        margin: relative safety margin: the bounds used are γ1(1 − margin), γ2(1 + margin).
        lower, upper: the sampling box, (n,) [rad] (None when not recorded).
        seed: seed of the posture sampler (with ``lower``, ``upper``, ``samples``: the postures).
    """

    gamma1: float
    gamma2: float
    q_gamma1: np.ndarray
    q_gamma2: np.ndarray
    samples: int
    uncertainty: float = 0.0
    margin: float = 0.0
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    seed: int | None = None

    @property
    def gamma1_used(self) -> float:
        """γ1 widened by the margin: what M0 and σ are computed from."""
        return self.gamma1 * (1.0 - self.margin)

    @property
    def gamma2_used(self) -> float:
        """γ2 widened by the margin."""
        return self.gamma2 * (1.0 + self.margin)

    @property
    def M0(self) -> float:
        """Scalar of M0 = 2/(γ1 + γ2)·I, eq. (14) [kg·m²]."""
        return 2.0 / (self.gamma1_used + self.gamma2_used)

    @property
    def sigma(self) -> float:
        """σ = (γ2 − γ1)/(γ1 + γ2), eq. (17); ‖E‖ ≤ σ (16) within the bounds."""
        g1, g2 = self.gamma1_used, self.gamma2_used
        return (g2 - g1) / (g1 + g2)

    def to_dict(self) -> dict:
        """JSON-friendly view: the sampled extremes, M0, σ and the postures."""
        d = {
            "gamma1": self.gamma1,
            "gamma2": self.gamma2,
            "M0": self.M0,
            "sigma": self.sigma,
            "samples": self.samples,
            "q_gamma1": [float(x) for x in self.q_gamma1],
            "q_gamma2": [float(x) for x in self.q_gamma2],
            "uncertainty": self.uncertainty,
            "margin": self.margin,
        }
        if self.margin:
            d["gamma1_with_margin"] = self.gamma1_used
            d["gamma2_with_margin"] = self.gamma2_used
        return d


@dataclass(frozen=True)
class AssumptionCheck:
    """The assumption ‖E(q)‖ = ‖I − M0·M_true⁻¹(q)‖ ≤ σ < 1 of (16) checked on a true plant.

    Attributes:
        E_max_true: max over the bounds' postures of ‖I − M0·M_true⁻¹(q)‖ [-].
        q_E_max: the posture where it is attained, (n,) [rad].
        sigma: σ of the bounds checked, eq. (17).
    """

    E_max_true: float
    q_E_max: np.ndarray
    sigma: float

    @property
    def holds(self) -> bool:
        """Whether ‖E‖ ≤ σ < 1 on every checked posture (1e-12 of rounding allowed)."""
        return bool(self.E_max_true <= self.sigma + 1e-12 and self.sigma < 1.0)

    def to_dict(self) -> dict:
        """The keys metrics.json's ``bounds`` entry carries beside the bounds."""
        return {
            "E_max_true": self.E_max_true,
            "q_E_max": [float(x) for x in self.q_E_max],
            "assumption_holds": self.holds,
        }


def compute_bounds(
    source: Robot | pin.Model,
    *,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    samples: int = DEFAULT_SAMPLES,
    seed: int | None = 0,
    uncertainty: float = 0.0,
    margin: float = 0.0,
    refine: int = 6,
) -> InertiaBounds:
    """Sample the eigenvalue bounds γ1, γ2 of M⁻¹ of a model (the controller's nominal one)
    over the joint space and the uncertainty box. It never sees a true plant: that check is
    :func:`check_assumption`.

    Args:
        source: a :class:`Robot` (its URDF model and joint limits) or a Pinocchio model, e.g.
            ``pair.nominal`` (then ``lower``/``upper`` are required).
        lower, upper: sampling box, (n,); by default the robot's joint limits.
        samples: number of uniform postures (≥ 1).
        seed: seed of the posture sampler.
        uncertainty: p ≥ 0: bound over every model whose bodies are scaled within [1 − p, 1 + p].
        margin: relative widening of the bounds used for M0 and σ (reported separately).
        refine: number of worst samples each extreme is refined from (0: no refinement).

    Returns:
        The :class:`InertiaBounds`.

    Raises:
        ConfigError: bad ``samples``, ``uncertainty`` or ``margin``.
        BoundsError: M(q) is not positive definite at some sample.
        TypeError: ``source`` is a :class:`ModelPair` (pass ``pair.nominal``).
    """
    from ..util.budget import MAX_POSTURES, check_count, check_seed

    check_count(samples, "samples", most=MAX_POSTURES)
    if seed is not None:
        check_seed(seed, "seed")
    check_count(refine, "refine", least=0, most=1000)
    if not (0.0 <= uncertainty < 1.0):
        raise ConfigError(f"uncertainty must be in [0, 1), got {uncertainty}")
    if not (0.0 <= margin < 1.0):
        raise ConfigError(f"margin must be in [0, 1), got {margin}")
    if isinstance(source, ModelPair):
        raise TypeError(
            "compute_bounds takes the nominal model (pair.nominal, with lower/upper), not a ModelPair; "
            "check the true plant with check_assumption(bounds, pair.true)"
        )
    if isinstance(source, Robot):
        model, robot = source.model, source
    else:
        model, robot = source, None
    if lower is None or upper is None:
        if robot is None:
            raise ConfigError("compute_bounds on a bare model needs lower and upper")
        lower = robot.lower if lower is None else lower
        upper = robot.upper if upper is None else upper
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)

    heavy = scale_model(model, 1.0 + uncertainty) if uncertainty else model  # λmax(M) corner
    light = scale_model(model, 1.0 - uncertainty) if uncertainty else model  # λmin(M) corner

    keep = max(refine, 1)
    progress = _Progress()
    try:
        low, high = _scan_extremes(
            light, heavy, lower, upper, int(samples), seed, keep, progress, passes=1 if heavy is light else 2
        )
    finally:
        shown = progress.bar is not None
        progress.close()
    if refine > 0:
        try:
            if shown:
                progress.start(np.inf, 2 * len(low.postures), f"refining from {2 * len(low.postures)} postures")
            lam_min, q2 = _refine(light, low.postures, lower, upper, which=0, sense=1.0, progress=progress)
            lam_max, q1 = _refine(heavy, high.postures, lower, upper, which=-1, sense=-1.0, progress=progress)
        finally:
            progress.close()
    else:
        lam_min, q2 = float(low.values[0]), low.postures[0]
        lam_max, q1 = float(high.values[0]), high.postures[0]

    return InertiaBounds(
        gamma1=1.0 / lam_max,
        gamma2=1.0 / lam_min,
        q_gamma1=np.array(q1),
        q_gamma2=np.array(q2),
        samples=int(samples),
        uncertainty=float(uncertainty),
        margin=float(margin),
        lower=lower.copy(),
        upper=upper.copy(),
        seed=seed,
    )


def check_assumption(bounds: InertiaBounds, true_model: pin.Model) -> AssumptionCheck:
    """Check ‖I − M0·M_true⁻¹(q)‖ ≤ σ (16) on a true plant, at the postures the bounds were
    sampled at (same box, count and seed). The runner calls it and reports the result; no
    controller ever sees it.

    ‖I − M0·M_true⁻¹(q)‖ = max_i |1 − M0/λ_i(M_true(q))| since M0 is a scalar times I.

    Raises:
        ValueError: ``bounds`` does not record its sampling box (built by hand).
    """
    if bounds.lower is None or bounds.upper is None:
        raise ValueError("check_assumption needs bounds that record their sampling box (from compute_bounds)")
    E_max, q_E = sampled_mismatch(true_model, bounds.M0, bounds.lower, bounds.upper, bounds.samples, bounds.seed)
    return AssumptionCheck(E_max_true=E_max, q_E_max=q_E, sigma=bounds.sigma)
