"""Sensors: what the controller measures of the true state (between plant and law).

At every sample t_k, for each joint i (true state q_i, q̇_i of the plant):

* position: q_m = Δ·round((q_i + σ·ν_k,i) / Δ) with Δ = 2π / ``encoder_counts`` (no rounding
  for 0 counts) and ν a seeded standard normal (σ = ``position_noise`` [rad], 0: none);
* velocity, by ``velocity``:
  ``"true"`` q̇_i itself; ``"difference"`` the backward difference (q_m[k] − q_m[k−1]) / dt;
  ``"filter"`` that difference through a first-order low-pass of cut-off f_c [Hz], discretised
  exactly for a held input: v̂[k] = v̂[k−1] + α (Δq_m/dt − v̂[k−1]), α = 1 − exp(−2π f_c dt).
  At k = 0 the estimate is the true initial velocity (the estimator starts on the known state).

Controllers receive only (q_m, v̂); metrics use the true state; the log keeps both (extras
``q_meas``, ``v_meas``). The noise of run b is ``numpy.random.default_rng(seed_b)``'s standard
normals, (T, n) in sample order, so a run gives the same measurements alone and in a batch.

Who measures: the loop, before each law step (:attr:`BoundSensor.measure`), or a plant run that
takes the measurement into its own last kernel of each sample
(:meth:`~rptc_pin.plant.base.PlantRun.take_io`; the effects run of
:mod:`rptc_pin.plant.effects`), with the same row kernel :func:`measure_row`: the same numbers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numba import njit

from ..util.jit import entry_point
from .log import batch_buffer

__all__ = ["VELOCITY_MODES", "BoundSensor", "Sensor", "measure_row"]

VELOCITY_MODES = ("true", "difference", "filter")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Sensor:
    """Encoder, noise and velocity estimate (ideal by default).

    Attributes:
        encoder_counts: counts per revolution, ≥ 0 (0: ideal, no quantization).
        position_noise: σ ≥ 0 [rad] of the additive Gaussian noise on the position.
        velocity: "true" | "difference" | "filter".
        filter_hz: f_c > 0 [Hz] of the "filter" estimate.
    """

    encoder_counts: int = 0
    position_noise: float = 0.0
    velocity: str = "true"
    filter_hz: float | None = None

    def __post_init__(self) -> None:
        c = self.encoder_counts
        if isinstance(c, bool) or int(c) != c or c < 0:
            raise ValueError(f"encoder_counts must be an integer ≥ 0, got {self.encoder_counts!r}")
        if not (math.isfinite(self.position_noise) and self.position_noise >= 0):
            raise ValueError(f"position_noise must be ≥ 0 rad, got {self.position_noise!r}")
        if self.velocity not in VELOCITY_MODES:
            raise ValueError(f"velocity must be one of {', '.join(VELOCITY_MODES)}, got {self.velocity!r}")
        f = self.filter_hz
        if self.velocity == "filter" and not (f is not None and math.isfinite(f) and f > 0):
            raise ValueError(f"velocity filter needs a cut-off > 0 Hz, got {self.filter_hz!r}")

    @property
    def ideal(self) -> bool:
        """The controller reads the true state (the loop binds it to the plant's buffers)."""
        return self.encoder_counts == 0 and self.position_noise == 0 and self.velocity == "true"

    def describe(self) -> dict[str, Any]:
        return {
            "encoder_counts": int(self.encoder_counts),
            "position_noise": float(self.position_noise),
            "velocity": self.velocity,
            "filter_hz": self.filter_hz,
        }

    def bind(
        self,
        q: np.ndarray,
        v: np.ndarray,
        rows: np.ndarray,
        *,
        dt: float,
        T: int,
        seeds: Sequence[int],
    ) -> BoundSensor:
        """The measured buffers of B states and the ``measure(k, m)`` that fills them.

        Args:
            q, v: (B, n) the plant's true state views [rad], [rad/s].
            rows: (B,) the log rows of the running rows (compacted by the loop).
            dt: sampling period [s]; T: samples per run.
            seeds: B noise seeds, one per log row.

        Returns:
            the :class:`BoundSensor` (its views, ``measure`` and logs).
        """
        B, n = q.shape
        if len(seeds) != B:
            raise ValueError(f"{len(seeds)} sensor seeds for {B} states")
        # one array of the kernel's own numbers, so that it takes few arguments (each one costs):
        # S[b, 0:2] the measured [q_m, v̂] of running row b (the views the law reads); S[r, 2:4]
        # the last measured position [rad] and estimate [rad/s] of log row r (S[·, 4] unused); the
        # extra block S[B, :, 0] the parameters [σ, Δ, velocity mode, α, dt] (its first column: n ≥ 1)
        S = np.zeros((B + 1, 5, n))
        delta = 2.0 * math.pi / self.encoder_counts if self.encoder_counts else 0.0  # [rad]
        sigma = float(self.position_noise)
        # per run and sample: the logged [q_m | v̂], then (with noise) its standard normals ν
        L = batch_buffer(B, T, 3 * n if sigma > 0 else 2 * n)
        if sigma > 0:
            for b, seed in enumerate(seeds):
                L[b, :, 2 * n :] = np.random.default_rng(int(seed)).standard_normal((T, n))
        mode = VELOCITY_MODES.index(self.velocity)
        alpha = 1.0 - math.exp(-2.0 * math.pi * self.filter_hz * dt) if mode == 2 else 1.0
        S[B, :, 0] = [sigma, delta, float(mode), alpha, dt]
        kernel = entry_point(_measure, 0, 0, q, v, S, rows, L)

        def measure(k: int, m: int) -> None:
            kernel(k, m, q, v, S, rows, L)

        return BoundSensor(S, L, measure)


class BoundSensor:
    """A :class:`Sensor` bound to B states (:meth:`Sensor.bind`).

    Attributes:
        q, v: (B, n) the measured position [rad] and velocity estimate [rad/s] of running row
            i in row i: the views the law reads.
        measure: ``measure(k, m)``, the measurements of sample k of the m running rows from the
            plant's true state (what the loop calls before the law's step).
        S, L: the kernel's arrays (see :func:`_measure`), for a plant that measures in its own
            kernels (:func:`measure_row`; :meth:`~rptc_pin.plant.base.PlantRun.take_io`).
        extras: the logs ``q_meas``, ``v_meas``, (B, T, n) views of L.
    """

    def __init__(self, S: np.ndarray, L: np.ndarray, measure: Callable[[int, int], None]) -> None:
        B, n = S.shape[0] - 1, S.shape[2]
        self.S, self.L, self.measure = S, L, measure
        self.q, self.v = S[:B, 0], S[:B, 1]
        self.extras = {"q_meas": L[..., :n], "v_meas": L[..., n : 2 * n]}

    def compact(self, keep: np.ndarray) -> None:
        """Move the measured rows ``keep`` up (a plant that measured the next sample before the
        loop removed some running rows)."""
        self.S[: len(keep), :2] = self.S[keep, :2]


@njit(cache=True)
def measure_row(k, b, r, q, v, S, L) -> None:
    """The measurement of sample k of running row b (log row r) from its true state q, v (n,)
    into S[b, 0:2] and L[r, k] (see :func:`_measure`): one row, for the loop's kernel and for a
    plant's own."""
    n = q.shape[0]
    P = S[S.shape[0] - 1, :, 0]
    sigma, delta, mode, alpha, dt = P[0], P[1], int(P[2]), P[3], P[4]
    prev, vf, log = S[r, 2], S[r, 3], L[r, k]
    for i in range(n):
        x = q[i]
        if sigma > 0.0:
            x += sigma * log[2 * n + i]
        if delta > 0.0:
            x = delta * np.rint(x / delta)
        if mode == 0 or k == 0:
            w = v[i]
        else:
            w = (x - prev[i]) / dt
            if mode == 2:
                w = vf[i] + alpha * (w - vf[i])
        prev[i] = x
        vf[i] = w
        S[b, 0, i] = x
        S[b, 1, i] = w
        log[i] = x
        log[n + i] = w


@njit(cache=True)
def _measure(k, m, q, v, S, rows, L) -> None:
    """The measurements of sample k for the m running rows into S[b, 0:2] = [q_m, v̂] and
    L[rows[b], k, :2n] (see the module docstring; the noise ν_k in L[rows[b], k, 2n:]), the
    sensor state of log row r in S[r, 2:4]; the parameters S[B, :, 0] = [σ, Δ, velocity mode,
    α, dt] (B = S.shape[0] − 1)."""
    for b in range(m):
        measure_row(k, b, rows[b], q[b], v[b], S, L)


def cache_probes() -> tuple:
    """Kernels of this module whose numba cache tells whether it has been compiled yet."""
    return (_measure,)
