"""External disturbance torques d(t), evaluated in continuous time on whole time grids.

Every disturbance is a frozen object with ``evaluate(t) -> d`` where ``t`` is (T,) [s] and
``d`` is (T, n) [N·m]. The simulator evaluates it at every RK4 stage time, so fast content
(the 100 Hz term of the paper's d_r) is seen between samples, not only at them.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from ..errors import ConfigError
from ..util.jsonutil import describe

__all__ = ["BandLimitedNoise", "Disturbance", "NoDisturbance", "PaperDisturbance", "Sinusoids", "make_disturbance"]


class Disturbance:
    """Base class: d(t) on a time grid."""

    kind: ClassVar[str]

    def evaluate(self, t: np.ndarray, n: int) -> np.ndarray:
        """d at the times ``t``, (T, n) [N·m]."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """JSON-friendly description (kind and parameters)."""
        return describe(self)


@dataclasses.dataclass(frozen=True)
class NoDisturbance(Disturbance):
    """d(t) = 0."""

    kind: ClassVar[str] = "none"

    def evaluate(self, t, n):
        return np.zeros((len(t), n))


@dataclasses.dataclass(frozen=True)
class PaperDisturbance(Disturbance):
    """Section IV-A: d_r = [2 sin t + 0.5 sin(200πt),  cos 2t + 0.5 sin(200πt)] (2 DOF)."""

    kind: ClassVar[str] = "paper"

    def evaluate(self, t, n):
        if n != 2:
            raise ConfigError(f"disturbance 'paper' is the paper's 2-DOF d_r; the robot has {n} DOF")
        t = np.asarray(t, dtype=float)
        hf = 0.5 * np.sin(200.0 * np.pi * t)
        return np.stack([2.0 * np.sin(t) + hf, np.cos(2.0 * t) + hf], axis=1)


@dataclasses.dataclass(frozen=True)
class Sinusoids(Disturbance):
    """A sum of sinusoids per joint: d_i(t) = Σ_k A_ki sin(2π f_k t + φ_ki).

    Attributes:
        amplitude: (K, n) or (K,) [N·m]. frequency: (K,) [Hz]. phase: (K, n) or (K,) [rad].
    """

    kind: ClassVar[str] = "sinusoids"
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray

    def evaluate(self, t, n):
        t = np.asarray(t, dtype=float)
        K = len(self.frequency)
        A = np.broadcast_to(self.amplitude.reshape(K, -1), (K, n))
        P = np.broadcast_to(self.phase.reshape(K, -1), (K, n))
        ph = 2.0 * np.pi * self.frequency[None, :, None] * t[:, None, None] + P[None]
        return np.sum(A[None] * np.sin(ph), axis=1)


@dataclasses.dataclass(frozen=True)
class BandLimitedNoise(Disturbance):
    """Seeded band-limited noise: a sum of ``components`` sinusoids with random frequencies in
    (0, ``cutoff``] Hz and random phases, scaled so each joint's RMS is ``std`` [N·m].

    Being a finite sum of sinusoids it is defined in continuous time, reproducible from the
    seed, and exactly band-limited.
    """

    kind: ClassVar[str] = "noise"
    std: float
    cutoff: float = 20.0
    seed: int = 0
    components: int = 64

    def evaluate(self, t, n):
        rng = np.random.default_rng(self.seed)
        f = rng.uniform(0.0, self.cutoff, size=(self.components, n))
        ph = rng.uniform(0.0, 2 * np.pi, size=(self.components, n))
        amp = self.std * np.sqrt(2.0 / self.components)  # RMS of Σ of K unit sines = sqrt(K/2)
        t = np.asarray(t, dtype=float)
        return amp * np.sum(np.sin(2 * np.pi * f[None] * t[:, None, None] + ph[None]), axis=1)


#: The most sinusoids a band-limited noise sums (each costs one sine per joint and sample).
MAX_COMPONENTS = 4096


def make_disturbance(spec: dict[str, Any] | None) -> Disturbance:
    """Build a disturbance from a config table: ``kind`` = none | paper | sinusoids | noise."""
    spec = dict(spec or {"kind": "none"})
    kind = spec.pop("kind", "none")

    def _check(allowed: set[str]) -> None:
        unknown = sorted(set(spec) - allowed)
        if unknown:
            raise ConfigError(f"disturbance '{kind}': unknown key(s) {', '.join(unknown)}")

    if kind == "none":
        _check(set())
        return NoDisturbance()
    if kind == "paper":
        _check(set())
        return PaperDisturbance()
    from ..util.budget import check_count, check_seed
    from ..util.values import finite_number, finite_numbers

    if kind == "sinusoids":
        _check({"amplitude", "frequency", "phase"})
        freq = np.atleast_1d(finite_numbers(spec.get("frequency", [1.0]), "disturbance 'sinusoids': frequency"))
        amp = finite_numbers(spec.get("amplitude", 1.0), "disturbance 'sinusoids': amplitude", max_ndim=2)
        amp = np.broadcast_to(amp, (len(freq),)).copy() if amp.ndim == 0 else amp
        phase = finite_numbers(spec.get("phase", 0.0), "disturbance 'sinusoids': phase", max_ndim=2)
        phase = np.broadcast_to(phase, (len(freq),)).copy() if phase.ndim == 0 else phase
        if amp.shape[0] != len(freq) or phase.shape[0] != len(freq):
            raise ConfigError("disturbance 'sinusoids': amplitude/phase need one row per frequency")
        return Sinusoids(amplitude=amp, frequency=freq, phase=phase)
    if kind == "noise":
        _check({"std", "cutoff", "seed", "components"})
        std = finite_number(spec.get("std", 1.0), "disturbance 'noise': std")
        cutoff = finite_number(spec.get("cutoff", 20.0), "disturbance 'noise': cutoff")
        if std < 0 or cutoff <= 0:
            raise ConfigError(f"disturbance 'noise': need std ≥ 0 and cutoff > 0, got {std}, {cutoff}")
        seed = check_seed(spec.get("seed", 0), "disturbance 'noise': seed")
        components = check_count(spec.get("components", 64), "disturbance 'noise': components", most=MAX_COMPONENTS)
        return BandLimitedNoise(std=std, cutoff=cutoff, seed=seed, components=components)
    raise ConfigError(f"unknown disturbance kind '{kind}' (none, paper, sinusoids, noise)")
