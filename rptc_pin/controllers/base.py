"""The controller interface: one required method, ``compute_torque(t, q, v, ref) -> tau``.

A controller is built from the *nominal* model (what it believes), its parameters and, where it
needs them, the bounds of M⁻¹. It never sees the true plant: only :func:`rptc_pin.simulate`
does. Parameters are frozen, keyword-only dataclasses validated on construction; unknown keys
and broken rules raise :class:`~rptc_pin.errors.ConfigError` naming the key and the rule.

What the simulator asks of a controller, and nothing else:

* ``compute_torque(t, q, v, ref)`` — required: the law at one sample, for one state. Any plain
  Python controller runs with only this, in single and batched runs (the simulator calls it
  once per running state and sample; one instance per state, so per-run state stays per run).
* ``reset()`` — optional: forget per-run state before a run.
* ``internals()`` — optional: signals worth logging after the last ``compute_torque`` (χ, …).
* ``predefined_time`` — optional: the predefined or prescribed time Tc [s] the law guarantees,
  None for laws without one; the simulator records it as ``log.meta["Tc"]``.
* ``compiled_law(reference, state)`` — optional capability, the fast path: the same law bound
  to the whole sampled reference and to the simulator's state buffers, returned as a
  :class:`CompiledLaw` (or None: then ``compute_torque`` is called). The simulator then calls
  ``law.step(k, m)`` once per sample for all running states, with no Python object per state
  and sample. ``has_batched_law()`` (a classmethod) tells, from the class alone, whether its
  compiled law steps B > 1 states at once (what makes a batch faster than B single runs; the
  sweep sizes its chunks by it).

A compiled law must compute what ``compute_torque`` computes (the tests hold RPTC's to the
bit). A subclass that overrides ``compute_torque`` must not inherit a compiled law of another
law: the laws below check it explicitly (``type(self).compute_torque is RPTC.compute_torque``).

Adding a built-in controller means adding one file under ``rptc_pin/controllers/`` and one
line in the registry of ``rptc_pin/controllers/__init__.py``; a controller outside the package
is named by a config as ``"module:Class"`` or ``"file.py:Class"``
(:mod:`rptc_pin.controllers.plugin`). Either way the class follows this interface.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, NamedTuple

import numpy as np
import pinocchio as pin

from ..design.bounds import InertiaBounds
from ..errors import ConfigError, DivergenceError

__all__ = [
    "CompiledLaw",
    "Controller",
    "check_state_buffers",
    "ControllerContext",
    "SampledReference",
    "StateViews",
    "Params",
    "Reference",
    "joint_vector",
    "is_number",
    "number",
    "parse_params",
    "check_mismatch_params",
    "require",
    "require_optional",
]


def check_state_buffers(who: str, n: int, q: Any, v: Any) -> None:
    """Check one state's buffers a simulator binds to a compiled law (``q[0]``, ``v[0]`` of a
    :class:`StateViews` of one state): (n,) C-contiguous, aligned float64 arrays, the only kind
    a compiled kernel typed for them reads correctly.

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
            raise ValueError(f"{who} compiled law: {name} must be an ({n},) C-contiguous float64 array")


class Reference(NamedTuple):
    """Desired trajectory at one instant: position (n,) [rad], velocity (n,) [rad/s], acceleration (n,) [rad/s²]."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray


class SampledReference(NamedTuple):
    """The desired trajectory at every sample of a run, what a compiled law is bound to.

    Attributes:
        t: sample times, (T,) [s].
        q, v, a: desired position, velocity, acceleration, (T, n) each, C-contiguous float64.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray

    def stacked(self) -> np.ndarray:
        """[q_d | q̇_d | q̈_d] per sample, (T, 3n) C-contiguous float64: the one array the compiled
        laws index by sample (a new array; the reference is not changed)."""
        return np.ascontiguousarray(np.hstack([self.q, self.v, self.a]), dtype=np.float64)


class StateViews(NamedTuple):
    """The simulator's state buffers a compiled law reads, for B states stepped together.

    Attributes:
        q, v: (B, n) float64 views [rad], [rad/s] that the simulator rewrites in place before
            every ``step``; rows 0 … m−1 are the m states still running (a state that fails is
            removed and the rows behind it move up). For B = 1, ``q[0]`` and ``v[0]`` are
            C-contiguous (n,) vectors.
        rows: (B,) int64, ``rows[i]`` the log row (0 … B−1) of running row i, compacted with
            q and v. Whatever a law keeps per run (logs, integrator states) it indexes by
            ``rows[i]``, never by i.
        num_threads: threads the law may use for batched calls (e.g. ``rneaInParallel``).
    """

    q: np.ndarray
    v: np.ndarray
    rows: np.ndarray
    num_threads: int = 1


@dataclasses.dataclass(frozen=True, eq=False)
class CompiledLaw:
    """A controller's law bound to a sampled reference and to the simulator's state buffers.

    Attributes:
        step: ``step(k, m) -> failed``: the torques of the m running states at sample k, from
            the states in the bound :class:`StateViews`, into rows 0 … m−1 of ``torque``;
            returns how many of them could not be evaluated (0 normally).
        torque: (B, n) [N·m], the buffer ``step`` writes (running row i in row i).
        failure: ``failure(i)``, after a ``step`` that returned > 0: the
            :class:`~rptc_pin.errors.DivergenceError` of running row i, or None if row i is fine.
        internals: logged signals, name → (B, T, m) array that ``step`` fills at
            ``[rows[i], k]`` (NaN where never called); the log of run b gets ``internals[name][b]``.
    """

    step: Callable[[int, int], int]
    torque: np.ndarray
    failure: Callable[[int], DivergenceError | None]
    internals: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class ControllerContext:
    """What a controller may know besides its parameters.

    Attributes:
        nominal: the nominal Pinocchio model (never the true plant).
        bounds: the :class:`~rptc_pin.design.bounds.InertiaBounds` of the nominal model (and the
            uncertainty box it covers), or None; it holds nothing about the true plant.
        effort_limit: (n,) [N·m], ``inf`` where unknown (for information; saturation is the
            simulator's job).
        velocity_limit: (n,) [rad/s] of the URDF, ``inf`` where none, or None (for information).
        dt: the sampling period [s] the controller is called at (zero-order hold), or None
            when unknown (a controller built outside a run).

    Raises:
        TypeError: a field of another type (the context is what a plug-in controller sees).
    """

    nominal: pin.Model
    bounds: InertiaBounds | None = None
    effort_limit: np.ndarray | None = None
    velocity_limit: np.ndarray | None = None
    dt: float | None = None  # [s]

    def __post_init__(self) -> None:
        if not isinstance(self.nominal, pin.Model):
            raise TypeError(f"ControllerContext.nominal must be a pinocchio.Model, got {type(self.nominal).__name__}")
        if self.bounds is not None and not isinstance(self.bounds, InertiaBounds):
            raise TypeError(f"ControllerContext.bounds must be InertiaBounds or None, got {type(self.bounds).__name__}")
        if self.effort_limit is not None and not isinstance(self.effort_limit, np.ndarray):
            raise TypeError("ControllerContext.effort_limit must be an (n,) numpy array or None")
        if self.velocity_limit is not None and not isinstance(self.velocity_limit, np.ndarray):
            raise TypeError("ControllerContext.velocity_limit must be an (n,) numpy array or None")
        dt = self.dt
        if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float)) or not dt > 0):
            raise TypeError(f"ControllerContext.dt must be a number > 0 [s] or None, got {self.dt!r}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Params:
    """Base of every controller's parameter set: frozen, keyword-only, validated.

    ``tunable`` declares the default search space of ``rptc-pin tune`` (:mod:`rptc_pin.tune`):
    parameter name → ``(low, high)`` or ``(low, high, "log")``, each a scalar parameter tuned as
    one number (a per-joint gain gets the same value on every joint). The ranges are where
    search starts, not the law's rules: a point that breaks ``validate`` is an infeasible trial.
    Empty (the base): nothing to tune unless a config's ``[tune]`` table or ``--space`` says what.
    """

    tunable: ClassVar[Mapping[str, tuple]] = {}

    def validate(self, n: int) -> None:  # pragma: no cover - overridden
        """Raise :class:`ConfigError` when a value breaks its rule; ``n`` is the DOF."""


def parse_params(cls: type[Params], values: Mapping[str, Any] | None, where: str) -> Params:
    """Build ``cls`` from a mapping, rejecting unknown keys with a message naming them."""
    values = dict(values or {})
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ConfigError(f"{where}: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(sorted(names))})")
    try:
        return cls(**values)
    except TypeError as exc:  # wrong type that the dataclass itself rejects
        raise ConfigError(f"{where}: {exc}") from None


def joint_vector(value: float | list | tuple | np.ndarray, n: int, key: str, *, positive: bool = True) -> np.ndarray:
    """A scalar or per-joint value as an (n,) float array (read-only), checked > 0 if asked;
    a boolean is no number here (``true`` is not 1.0)."""
    if (
        isinstance(value, (bool, np.bool_))
        or (isinstance(value, (list, tuple)) and any(isinstance(x, (bool, np.bool_)) for x in value))
        or (isinstance(value, np.ndarray) and value.dtype == bool)
    ):
        raise ConfigError(f"{key} must be a number or a list of {n} numbers, got {value!r}")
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


def require_optional(law: str, x: object, rule: Callable[[float], bool], key: str, what: str) -> None:
    """Unless ``x`` is None (an automatic value): require a finite number obeying ``rule``, else a
    :class:`ConfigError` ``"<law>: <key> must be <what>, got <x>"``."""
    if x is not None:
        require(is_number(x) and rule(x), f"{law}: {key} must be {what}, got {x!r}")


def check_mismatch_params(law: str, p: Params, n: int) -> None:
    """The checks of the mismatch-bound parameters that the acceleration-level laws share
    (``uncertainty``, ``sigma``, ``inertia_scale``, ``inertia_ref``, ``a0``, ``a1``, ``d_bar``,
    ``samples``, ``seed``; :func:`rptc_pin.design.mismatch.mismatch_bounds` computes those left None).

    Raises:
        ConfigError: ``"<law>: <key> must be …, got …"``.
    """
    u = p.uncertainty  # type: ignore[attr-defined]
    require(is_number(u) and 0 <= u < 1, f"{law}: uncertainty must be in [0, 1), got {u!r}")
    require_optional(law, p.sigma, lambda x: 0 <= x < 1, "sigma", "in [0, 1)")  # type: ignore[attr-defined]
    for key in ("inertia_scale", "inertia_ref"):
        require_optional(law, getattr(p, key), lambda x: x > 0, key, "> 0")
    for key in ("a0", "a1"):
        require_optional(law, getattr(p, key), lambda x: x >= 0, key, "≥ 0")
    d = joint_vector(p.d_bar, n, f"{law}: d_bar", positive=False)  # type: ignore[attr-defined]
    require(bool(np.all(d >= 0)), f"{law}: d_bar must be ≥ 0, got {p.d_bar!r}")  # type: ignore[attr-defined]
    from ..util.budget import MAX_POSTURES, check_count, check_seed

    check_count(p.samples, f"{law}: samples", most=MAX_POSTURES)  # type: ignore[attr-defined]
    check_seed(p.seed, f"{law}: seed")  # type: ignore[attr-defined]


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

    @property
    def predefined_time(self) -> float | None:
        """The predefined (or prescribed) time Tc [s] the law guarantees, None if it has none.

        The simulator records it as ``log.meta["Tc"]``; metrics, report, plots and sweeps judge
        settling against that value only.
        """
        return None

    def compiled_law(self, reference: SampledReference, state: StateViews) -> CompiledLaw | None:
        """The optional fast path: this law bound to ``reference`` and to the simulator's
        ``state`` buffers (see :class:`CompiledLaw`), or None to be called through
        :meth:`compute_torque`. The base class has none.

        Called once per run, before the timed loop (compile or load kernels here). A law may
        bind only some batch sizes (e.g. B = 1) and return None for the others.
        """
        return None

    @classmethod
    def has_batched_law(cls) -> bool:
        """Whether :meth:`compiled_law` of this class binds B > 1 states at once (a batch of
        this controller is then faster than B single runs). The base class: False."""
        return False

    def reset(self) -> None:  # noqa: B027  (optional hook, not abstract)
        """Forget any internal state before a new run (stateless controllers do nothing)."""
