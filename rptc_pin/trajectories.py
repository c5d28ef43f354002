"""Desired trajectories with analytic q_d, q̇_d, q̈_d, evaluated on whole time grids at once.

Every trajectory is a frozen object with ``evaluate(t) -> (q, v, a)`` where ``t`` is (T,) [s]
and each output is (T, n) [rad, rad/s, rad/s²].
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from .errors import ConfigError
from .jsonutil import describe

__all__ = [
    "PaperExp",
    "PaperSine",
    "PointToPoint",
    "Sinusoid",
    "Trajectory",
    "make_trajectory",
]


class Trajectory:
    """Base of the trajectories: a desired motion with analytic derivatives."""

    kind: ClassVar[str]
    n: int

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, q̇_d, q̈_d at the times ``t``, each (T, n)."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """JSON-friendly description (kind and parameters)."""
        return describe(self)


@dataclasses.dataclass(frozen=True)
class PaperExp(Trajectory):
    """Eq. (52): q_d = [1.25 − 7/5 e^−t + 7/20 e^−4t,  1.25 + e^−t − 1/4 e^−4t] (2 DOF)."""

    kind: ClassVar[str] = "paper_exp"
    n: int = 2

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        e1, e4 = np.exp(-t), np.exp(-4.0 * t)
        q = np.stack([1.25 - 1.4 * e1 + 0.35 * e4, 1.25 + e1 - 0.25 * e4], axis=1)
        v = np.stack([1.4 * e1 - 1.4 * e4, -e1 + e4], axis=1)
        a = np.stack([-1.4 * e1 + 5.6 * e4, e1 - 4.0 * e4], axis=1)
        return q, v, a


@dataclasses.dataclass(frozen=True)
class PaperSine(Trajectory):
    """Eq. (58): q_d = [1.25 + (π/3) sin(2t + π/4),  0.5 cos(2t + π/4)] (2 DOF)."""

    kind: ClassVar[str] = "paper_sine"
    n: int = 2

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        ph = 2.0 * t + np.pi / 4.0
        s, c = np.sin(ph), np.cos(ph)
        k = np.pi / 3.0
        q = np.stack([1.25 + k * s, 0.5 * c], axis=1)
        v = np.stack([2.0 * k * c, -1.0 * s], axis=1)
        a = np.stack([-4.0 * k * s, -2.0 * c], axis=1)
        return q, v, a


@dataclasses.dataclass(frozen=True)
class Sinusoid(Trajectory):
    """Per-joint sinusoid around a home posture: q_d,i = home_i + A_i sin(2π f_i t + φ_i).

    Attributes:
        home: (n,) [rad]. amplitude: (n,) [rad]. frequency: (n,) [Hz]. phase: (n,) [rad].
    """

    kind: ClassVar[str] = "sinusoid"
    home: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray

    @property
    def n(self) -> int:  # type: ignore[override]
        return len(self.home)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)[:, None]
        w = 2.0 * np.pi * self.frequency
        ph = w * t + self.phase
        s, c = np.sin(ph), np.cos(ph)
        return self.home + self.amplitude * s, self.amplitude * w * c, -self.amplitude * w**2 * s

    @classmethod
    def inside_limits(
        cls,
        lower: np.ndarray,
        upper: np.ndarray,
        *,
        home: np.ndarray | None = None,
        amplitude: float | np.ndarray = 0.3,
        frequency: float | np.ndarray = 0.25,
        phase: float | np.ndarray | None = None,
        margin: float = 0.05,
    ) -> Sinusoid:
        """A sinusoid kept inside [lower + margin, upper − margin].

        The home posture defaults to the middle of each joint's range (0 for joints whose range
        is one turn or more, i.e. contains 0 with room); each amplitude is clipped so that
        home ± A stays inside the limits. Phases default to staggered values (joint i gets
        π/4 + i·π/3) so that the joints do not all move in lockstep.
        """
        lower = np.asarray(lower, dtype=float)
        upper = np.asarray(upper, dtype=float)
        n = len(lower)
        lo, hi = lower + margin, upper - margin
        if np.any(lo >= hi):
            raise ConfigError("trajectory: a joint range is narrower than twice the margin")
        if home is None:
            home = np.where((lower < -1.0) & (upper > 1.0), 0.0, 0.5 * (lower + upper))
        home = np.clip(np.asarray(home, dtype=float), lo, hi)
        room = np.minimum(home - lo, hi - home)
        amp = np.minimum(np.broadcast_to(np.asarray(amplitude, dtype=float), (n,)), room)
        freq = np.broadcast_to(np.asarray(frequency, dtype=float), (n,)).copy()
        ph = (np.pi / 4.0 + np.arange(n) * np.pi / 3.0) if phase is None else np.broadcast_to(
            np.asarray(phase, dtype=float), (n,)
        ).copy()
        return cls(home=home, amplitude=amp, frequency=freq, phase=ph)


@dataclasses.dataclass(frozen=True)
class PointToPoint(Trajectory):
    """Quintic point-to-point from ``start`` to ``goal`` in ``duration`` seconds, then hold.

    s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ with τ = t/duration ∈ [0, 1]: zero velocity and acceleration at both ends.
    """

    kind: ClassVar[str] = "quintic"
    start: np.ndarray
    goal: np.ndarray
    duration: float

    @property
    def n(self) -> int:  # type: ignore[override]
        return len(self.start)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        T = float(self.duration)
        tau = np.clip(t / T, 0.0, 1.0)[:, None]
        inside = ((t > 0) & (t < T))[:, None]
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / T
        dds = 60 * tau * (1 - 3 * tau + 2 * tau**2) / T**2
        delta = self.goal - self.start
        return self.start + s * delta, np.where(inside, ds * delta, 0.0), np.where(inside, dds * delta, 0.0)


def make_trajectory(spec: dict[str, Any], lower: np.ndarray, upper: np.ndarray) -> Trajectory:
    """Build a trajectory from a config table (``kind`` plus that kind's keys).

    Kinds: ``paper_exp`` (52), ``paper_sine`` (58), ``sinusoid`` (keys home, amplitude,
    frequency [Hz], phase, margin; defaults keep it inside the joint limits), ``quintic``
    (keys start, goal, duration [s]).
    """
    spec = dict(spec)
    kind = spec.pop("kind", "sinusoid")
    n = len(lower)

    def _check(allowed: set[str]) -> None:
        unknown = sorted(set(spec) - allowed)
        if unknown:
            raise ConfigError(f"trajectory '{kind}': unknown key(s) {', '.join(unknown)}")

    if kind in ("paper_exp", "paper_sine"):
        _check(set())
        if n != 2:
            raise ConfigError(f"trajectory '{kind}' is the paper's 2-DOF trajectory; the robot has {n} DOF")
        return PaperExp() if kind == "paper_exp" else PaperSine()
    if kind == "sinusoid":
        _check({"home", "amplitude", "frequency", "phase", "margin"})
        try:
            return Sinusoid.inside_limits(lower, upper, **{k: _vec(v, n, k) for k, v in spec.items()})
        except ValueError as exc:
            raise ConfigError(f"trajectory 'sinusoid': {exc}") from None
    if kind == "quintic":
        _check({"start", "goal", "duration"})
        for k in ("start", "goal"):
            if k not in spec:
                raise ConfigError(f"trajectory 'quintic' needs '{k}'")
        dur = float(spec.get("duration", 2.0))
        if not dur > 0:
            raise ConfigError(f"trajectory 'quintic': duration must be > 0, got {dur}")
        return PointToPoint(start=_vec(spec["start"], n, "start"), goal=_vec(spec["goal"], n, "goal"), duration=dur)
    raise ConfigError(f"unknown trajectory kind '{kind}' (paper_exp, paper_sine, sinusoid, quintic)")


def _vec(value, n: int, key: str):
    if key == "margin":
        return float(value)
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return float(arr)
    if arr.shape != (n,):
        raise ConfigError(f"trajectory key '{key}' needs 1 or {n} values, got {arr.size}")
    return arr
