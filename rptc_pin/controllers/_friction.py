"""A controller's own estimate of the joint friction, and the torque that compensates it.

A controller that opts in takes a ``friction_estimate`` parameter (one table, each value one
number for all joints or one per joint)::

    friction_estimate = { viscous = b̂ [N·m·s/rad], coulomb = F̂_c [N·m], velocity_band = v_b [rad/s] }

and adds to its torque the compensation of the friction it believes in::

    τ_f(q̇) = b̂·q̇ + F̂_c·tanh(q̇ / v_b)        (componentwise)

The estimate is the controller's belief only: the true plant's friction (``[plant]``) stays
invisible to it, and the two may differ (a campaign sets the estimate at a fraction of the truth).

Why tanh and not sign(q̇): the velocity a controller sees is a differentiated, quantized (and
delayed) position; around q̇ = 0 its sign flips from sample to sample, and F̂_c·sign(q̇) would then
inject a ±F̂_c square wave, which chatters the joint and excites the loop. tanh(q̇/v_b) is linear
(slope F̂_c/v_b) inside the band |q̇| ≲ v_b, so measurement noise smaller than v_b passes as a
small torque; v_b should exceed the velocity noise. The price: at rest (q̇ = 0) it compensates
nothing, so stiction is left to the feedback (the law still ends inside a smaller band than
without compensation once the joint moves).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from ..errors import ConfigError
from .base import joint_vector

__all__ = ["FrictionEstimate", "friction_estimate"]

#: Velocity band v_b [rad/s] when the table does not give one.
DEFAULT_VELOCITY_BAND = 0.01

_KEYS = ("viscous", "coulomb", "velocity_band")


@dataclasses.dataclass(frozen=True, eq=False)
class FrictionEstimate:
    """A parsed estimate: b̂, F̂_c (n,) ≥ 0 and v_b (n,) > 0, read-only arrays."""

    viscous: np.ndarray  # (n,) [N·m·s/rad]
    coulomb: np.ndarray  # (n,) [N·m]
    velocity_band: np.ndarray  # (n,) [rad/s]

    def torque(self, v: np.ndarray) -> np.ndarray:
        """τ_f = b̂·q̇ + F̂_c·tanh(q̇/v_b), (n,) [N·m], for the measured velocity ``v`` (n,) [rad/s]."""
        return self.viscous * v + self.coulomb * np.tanh(v / self.velocity_band)


def friction_estimate(value: object, n: int, who: str) -> FrictionEstimate | None:
    """Parse a controller's ``friction_estimate`` parameter (None: no compensation).

    Raises:
        ConfigError: one line naming ``who``, the key and the rule (not a table, unknown key,
            wrong length, negative friction, velocity band ≤ 0).
    """
    if value is None:
        return None
    where = f"{who}: friction_estimate"
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where} must be a table {{ viscous, coulomb, velocity_band }}, got {value!r}")
    unknown = sorted(set(value) - set(_KEYS))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(map(str, unknown))} (known: {', '.join(_KEYS)})")
    for key in _KEYS:
        x = value.get(key)
        if isinstance(x, bool) or (isinstance(x, (list, tuple)) and any(isinstance(y, bool) for y in x)):
            raise ConfigError(f"{where}.{key} must be a number or a list of {n} numbers, got {x!r}")
    b = joint_vector(value.get("viscous", 0.0), n, f"{where}.viscous", positive=False)
    fc = joint_vector(value.get("coulomb", 0.0), n, f"{where}.coulomb", positive=False)
    band = joint_vector(value.get("velocity_band", DEFAULT_VELOCITY_BAND), n, f"{where}.velocity_band")
    for key, arr in (("viscous", b), ("coulomb", fc)):
        if np.any(arr < 0):
            raise ConfigError(f"{where}.{key} must be ≥ 0, got {arr.tolist()}")
    return FrictionEstimate(viscous=b, coulomb=fc, velocity_band=band)
