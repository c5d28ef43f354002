"""The controller interface: one method, ``compute_torque(t, q, v, ref) -> tau``.

A controller is built from the *nominal* model (what it believes), its parameters and, where it
needs them, the bounds of M⁻¹. It never sees the true plant: only :func:`rptc_pin.simulate.simulate`
does. Parameters are frozen, keyword-only dataclasses validated on construction; unknown keys
and broken rules raise :class:`~rptc_pin.errors.ConfigError` naming the key and the rule.

Adding a controller means adding one file under ``rptc_pin/controllers/`` and one line in the
registry of ``rptc_pin/controllers/__init__.py``.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar, NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import ConfigError

__all__ = [
    "Controller",
    "check_state_buffers",
    "ControllerContext",
    "Params",
    "Reference",
    "joint_vector",
    "is_number",
    "number",
    "parse_params",
    "require",
]


def check_state_buffers(who: str, n: int, q: Any, v: Any) -> None:
    """Check the state buffers a simulator binds to a controller's fast law (``fast_law``): (n,)
    C-contiguous, aligned float64 arrays, the only kind its compiled kernel reads correctly.

    Raises:
        ValueError: naming the buffer and what it must be.
    """
    for name, x in (("q", q), ("v", v)):
        if not (
            isinstance(x, np.ndarray)
            and x.dtype == np.float64
            and x.shape == (n,)
            and x.flags.c_contiguous
            and x.flags.aligned
        ):
            raise ValueError(f"{who} fast law: {name} must be an ({n},) C-contiguous float64 array")


class Reference(NamedTuple):
    """Desired trajectory at one instant: position (n,) [rad], velocity (n,) [rad/s], acceleration (n,) [rad/s²]."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray


@dataclasses.dataclass(frozen=True)
class ControllerContext:
    """What a controller may know besides its parameters.

    Attributes:
        nominal: the nominal Pinocchio model (never the true plant).
        bounds: the :class:`~rptc_pin.bounds.InertiaBounds` of the nominal model, or None.
        effort_limit: (n,) [N·m], ``inf`` where unknown (for information; saturation is the
            simulator's job).
        velocity_limit: (n,) [rad/s] of the URDF, ``inf`` where none, or None (for information).
    """

    nominal: pin.Model
    bounds: Any = None
    effort_limit: np.ndarray | None = None
    velocity_limit: np.ndarray | None = None


@dataclasses.dataclass(frozen=True, kw_only=True)
class Params:
    """Base of every controller's parameter set: frozen, keyword-only, validated."""

    def validate(self, n: int) -> None:  # pragma: no cover - overridden
        """Raise :class:`ConfigError` when a value breaks its rule; ``n`` is the DOF."""


def parse_params(cls: type[Params], values: Mapping[str, Any] | None, where: str) -> Params:
    """Build ``cls`` from a mapping, rejecting unknown keys with a message naming them."""
    values = dict(values or {})
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ConfigError(
            f"{where}: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(sorted(names))})"
        )
    try:
        return cls(**values)
    except TypeError as exc:  # wrong type that the dataclass itself rejects
        raise ConfigError(f"{where}: {exc}") from None


def joint_vector(value: float | list | tuple | np.ndarray, n: int, key: str, *, positive: bool = True) -> np.ndarray:
    """A scalar or per-joint value as an (n,) float array (read-only), checked > 0 if asked."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{key} must be a number or a list of {n} numbers, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ConfigError(f"{key} must be a number or a list of {n} numbers, got {arr.size} values")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{key} must be finite, got {arr.tolist()}")
    if positive and np.any(arr <= 0):
        raise ConfigError(f"{key} must be > 0, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def number(where: str, key: str, value: object) -> float:
    """``value`` as a finite float, or a :class:`ConfigError` naming ``where`` and ``key``."""
    if isinstance(value, bool):
        raise ConfigError(f"{where}: {key} must be a number, got {value!r}")
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: {key} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ConfigError(f"{where}: {key} must be finite, got {x}")
    return x


def is_number(x: object) -> bool:
    """True for a finite int or float that is not a bool."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def require(cond: bool, message: str) -> None:
    """Raise :class:`ConfigError` with ``message`` unless ``cond``."""
    if not cond:
        raise ConfigError(message)


class Controller(ABC):
    """A tracking controller: maps (t, q, q̇, reference) to a joint torque.

    Subclasses set ``name`` and ``Params``, build everything they need in ``__init__`` (data of
    the nominal model, preallocated buffers) and implement :meth:`compute_torque`.
    """

    name: ClassVar[str]
    Params: ClassVar[type[Params]]

    def __init__(self, context: ControllerContext, params: Params) -> None:
        self.context = context
        self.params = params
        self.n = context.nominal.nv
        params.validate(self.n)

    @abstractmethod
    def compute_torque(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference) -> np.ndarray:
        """Torque to apply over the next sample, (n,) [N·m].

        Args:
            t: time [s].
            q: measured joint positions, (n,) [rad].
            v: measured joint velocities, (n,) [rad/s].
            ref: desired (q_d, q̇_d, q̈_d) at ``t``.

        Raises:
            rptc_pin.errors.DivergenceError: the law cannot be evaluated (e.g. exp overflow);
                the simulator flags the run as diverged.
        """

    def internals(self) -> dict[str, np.ndarray]:
        """Internal signals of the last :meth:`compute_torque` call worth logging (e.g. χ)."""
        return {}

    def reset(self) -> None:  # noqa: B027  (optional hook, not abstract)
        """Forget any internal state before a new run (stateless controllers do nothing)."""
