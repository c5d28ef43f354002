"""Run configurations: TOML files parsed into validated, frozen dataclasses.

A config is one scenario (robot(s), trajectory, disturbance, model pair, bounds, sampling) and
several labelled runs (controller + parameters + initial state). Unknown keys and values that
break a rule raise :class:`~rptc_pin.errors.ConfigError` naming the key, e.g.
``runs[0] (rptc): rptc: r must be > 1, got 0.8``. Controller parameters are checked by the
controller's own ``Params`` when the config is loaded, before anything runs.

Every key is checked when the config is loaded, before anything runs or any folder is made:
the robots are loaded (once: :func:`load_robot_spec` keeps them), and the model pair,
trajectory, disturbance, effort limits and every run's parameters are checked against each
robot they will be used with. Each table is a frozen, keyword-only spec below; a default is
written once, in its spec's field.

Keys (units in brackets; the defaults are the specs' fields)::

    name = <file stem>            description = ""
    duration [s]  dt [s]  substeps  t_ss [s] (start of the steady-state window of the metrics)
    robot = "paper_2dof"          (or a table: name, lock_joints, gravity [m/s²], srdf, strict_inertia)
    robots = [...]                (instead of robot: every run is repeated on each robot)
    [model]       nominal_scale, true_scale, uncertainty, seed      (ModelSpec)
    [bounds]      samples, seed, margin, uncertainty                 (BoundsSpec)
    [trajectory]  kind = "sinusoid" | "paper_exp" | "paper_sine" | "quintic" | "file", + its keys
    [disturbance] kind = "none" | "paper" | "sinusoids" | "noise", + its keys
    [plant]       engine = "pinocchio" | "mujoco", viscous [N·m·s/rad], coulomb [N·m] (one number,
                  one per joint, "urdf" / "model": the model file's <dynamics> or MJCF damping and frictionloss, or "p%"
                  of the effort limit), actuator_lag [s], torque_rate_limit [N·m/s], delay_samples,
                  random_friction, [plant.robots.<name>] viscous/coulomb    (PlantSpec)
    [sensor]      encoder_counts, position_noise [rad],
                  velocity = "true" | "difference" | { filter = <Hz> }, seed    (SensorSpec)
    saturation = "auto" | true | false   (auto: on where the URDF gives effort limits)
    effort_limit = [...] [N·m]           (override the URDF's effort limits, one per joint)
    [[runs]]      label, controller, params = {...}, q0 [rad], v0 [rad/s],
                  q0_offset = 0.0 [rad] (q0 = q_d(0) + offset when q0 is not given),
                  robot_params = { <robot> = {...} } (per-robot overrides of params),
                  ideal = false (true: this run ignores [plant] effects and [sensor])
    [tune.<label>] <key> = [lo, hi] or [lo, hi, "log"]   (search space of `rptc-pin tune`,
                  read by :mod:`rptc_pin.tune.space`; ignored by every other command)

The module is longer than most (about 700 lines) on purpose: each spec's fields (types,
defaults) and the parsing rules of its table sit side by side, so one key reads in one place.

``controller`` is a registered name (:data:`rptc_pin.controllers.CONTROLLERS`) or a plug-in,
``"package.module:ClassName"`` or ``"path/to/file.py:ClassName"`` (relative to the config's
folder); the run carries the resolved spec string (:mod:`rptc_pin.controllers.plugin`).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..design.bounds import DEFAULT_SAMPLES
from ..errors import ConfigError
from ..model.payload import Payload
from ..util.budget import MAX_POSTURES, check_count, check_seed

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "ENGINES",
    "BoundsSpec",
    "Config",
    "DisturbanceSpec",
    "FrozenTable",
    "ModelSpec",
    "PlantSpec",
    "RobotSpec",
    "RunSpec",
    "SensorSpec",
    "TrajectorySpec",
    "bundled_config_dir",
    "config_from_dict",
    "effort_limit_for",
    "load_config",
    "load_robot_spec",
    "robot_key",
]

#: Physics engines a ``[plant]`` table may name.
ENGINES = ("pinocchio", "mujoco")


def _freeze(x):
    """Lists → tuples and tables → :class:`FrozenTable`, recursively (TOML values only)."""
    if isinstance(x, Mapping):
        return FrozenTable(x)
    if isinstance(x, (list, tuple)):
        return tuple(_freeze(v) for v in x)
    return x


def _plain(x):
    """The JSON-friendly view of a frozen value: tuples → lists, tables → dicts."""
    if isinstance(x, Mapping):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


class FrozenTable(Mapping):
    """A read-only, hashable, picklable table of a config (keys in the order given)."""

    __slots__ = ("_items",)

    def __init__(self, items: Mapping[str, Any] | None = None) -> None:
        object.__setattr__(self, "_items", tuple((str(k), _freeze(v)) for k, v in (items or {}).items()))

    def __getitem__(self, key: str) -> Any:
        for k, v in self._items:
            if k == key:
                return v
        raise KeyError(key)

    def __iter__(self):
        return (k for k, _ in self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(self._items)

    def __eq__(self, other) -> bool:
        return isinstance(other, Mapping) and dict(self.items()) == dict(other.items())

    def __setattr__(self, name, value):
        raise AttributeError("FrozenTable is read-only")

    def __reduce__(self):
        return (FrozenTable, (dict(self._items),))

    def __repr__(self) -> str:
        return f"FrozenTable({dict(self._items)!r})"


@dataclasses.dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """Which robot to load: a bundled name or a URDF path, plus loader options."""

    name: str
    lock_joints: tuple[str, ...] | None = None
    gravity: float | None = None
    srdf: str | None = None
    strict_inertia: bool = False  # refuse a slightly non-physical link inertia (default: repair it)
    repair_inertia: bool = False  # repair any non-physical link inertia (default: refuse a gross one)
    inertia_from_geometry: float | None = None  # [kg/m³] inertias of links without <inertial> from geometry
    package_dirs: tuple[str, ...] = ()  # folders D holding packages D/NAME (package://, $(find NAME))
    xacro_args: tuple[tuple[str, str], ...] = ()  # NAME=VALUE arguments of a .xacro file

    def load_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`rptc_pin.model.robot.load_robot` besides the name and the locks."""
        return {
            "gravity": self.gravity,
            "srdf": self.srdf,
            "strict_inertia": self.strict_inertia,
            "repair_inertia": self.repair_inertia,
            "inertia_from_geometry": self.inertia_from_geometry,
            "package_dirs": self.package_dirs,
            "xacro_args": dict(self.xacro_args),
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "lock_joints": None if self.lock_joints is None else list(self.lock_joints),
            "gravity": self.gravity,
            "srdf": self.srdf,
            "strict_inertia": self.strict_inertia,
            "repair_inertia": self.repair_inertia,
            "inertia_from_geometry": self.inertia_from_geometry,
            "package_dirs": list(self.package_dirs),
            "xacro_args": dict(self.xacro_args),
        }


Scale = float | tuple[float, ...] | FrozenTable  # one factor, one per body, or by link name


@dataclasses.dataclass(frozen=True, kw_only=True)
class ModelSpec:
    """``[model]``: the nominal model and the true plant made from the URDF
    (:func:`rptc_pin.model.model_pair.make_model_pair`).

    Attributes:
        nominal_scale: mass/inertia factor(s) of the nominal model, > 0 (one, one per body, or
            a table link name → factor).
        true_scale: the same for the true plant.
        uncertainty: p ∈ [0, 1): the true plant's bodies are further scaled by seeded random
            factors in [1 − p, 1 + p].
        seed: seed of those factors.
        payload: an unmodelled tool fixed to a link of the true plant only
            (:class:`~rptc_pin.model.payload.Payload`: ``{ link, mass [kg], com [m], inertia
            [kg·m²] }``), or None.
    """

    nominal_scale: Scale = 1.0
    true_scale: Scale = 1.0
    uncertainty: float = 0.0
    seed: int = 0
    payload: Payload | None = None

    def kwargs(self) -> dict[str, Any]:
        """The keywords of :func:`~rptc_pin.model.model_pair.make_model_pair`."""
        return {
            "nominal_scale": _plain(self.nominal_scale),
            "true_scale": _plain(self.true_scale),
            "uncertainty": self.uncertainty,
            "seed": self.seed,
            "payload": self.payload,
        }

    def to_dict(self) -> dict[str, Any]:
        out = self.kwargs()
        if self.payload is None:  # left out, so that digests of configs without one stay
            del out["payload"]
        else:
            out["payload"] = self.payload.to_dict()
        return out


@dataclasses.dataclass(frozen=True, kw_only=True)
class BoundsSpec:
    """``[bounds]``: how the bounds γ1, γ2 of M⁻¹ of the nominal model are sampled
    (:func:`rptc_pin.design.bounds.compute_bounds`).

    Attributes:
        samples: uniform postures, ≥ 1.
        seed: seed of the postures.
        margin: relative widening of γ1, γ2, in [0, 1).
        uncertainty: p ∈ [0, 1) of the per-link box the bounds cover.
        refine: how many worst samples each extreme is refined from (0: none, the sampled
            extremes as they are: for a long chain the refinement dominates); None: the
            default of :func:`~rptc_pin.bounds.compute_bounds`.
    """

    samples: int = DEFAULT_SAMPLES
    seed: int = 0
    margin: float = 0.0
    uncertainty: float = 0.0
    refine: int | None = None

    def kwargs(self) -> dict[str, Any]:
        """The keywords of :func:`~rptc_pin.design.bounds.compute_bounds`."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    def to_dict(self) -> dict[str, Any]:
        return self.kwargs()


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrajectorySpec:
    """``[trajectory]``: a kind and that kind's keys (rules: :func:`rptc_pin.scenario.trajectories.make_trajectory`,
    checked against every robot when the config is loaded)."""

    kind: str = "sinusoid"
    options: FrozenTable = dataclasses.field(default_factory=FrozenTable)

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": ..., <the keys given>}``, what make_trajectory takes."""
        return {"kind": self.kind, **_plain(self.options)}


@dataclasses.dataclass(frozen=True, kw_only=True)
class DisturbanceSpec:
    """``[disturbance]``: a kind and that kind's keys (rules: :func:`rptc_pin.plant.disturbances.make_disturbance`,
    checked against every robot when the config is loaded)."""

    kind: str = "none"
    options: FrozenTable = dataclasses.field(default_factory=FrozenTable)

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": ..., <the keys given>}``, what make_disturbance takes."""
        return {"kind": self.kind, **_plain(self.options)}


JointValues = float | tuple[float, ...] | str  # one for every joint, one per joint, "urdf" or "p%"


@dataclasses.dataclass(frozen=True, kw_only=True)
class PlantSpec:
    """``[plant]``: what integrates the true plant and what acts on it besides the rigid body
    (the controller never sees any of it; :mod:`rptc_pin.plant.effects`).

    Attributes:
        engine: ``"pinocchio"`` (ABA + RK4) or ``"mujoco"`` (one of :data:`ENGINES`).
        viscous: b ≥ 0 [N·m·s/rad]: one number, one per joint, ``"urdf"`` (the URDF's
            ``<dynamics damping>``, 0 where absent) or ``"p%"`` (p % of each joint's effort
            limit per rad/s).
        coulomb: F_c ≥ 0 [N·m], the same forms (``"urdf"``: ``<dynamics friction>``).
        actuator_lag: T_a ≥ 0 [s] of the applied torque.
        torque_rate_limit: > 0 [N·m/s], or None for none.
        delay_samples: ≥ 0 samples between a measurement and the torque computed from it.
        random_friction: r ∈ [0, 1): ``sweep --random-plants`` draws every joint's b and F_c
            per sample uniformly in [1 − r, 1 + r] times the values above.
        robots: per-robot ``viscous``/``coulomb`` (``[plant.robots.<name>]``).
    """

    engine: str = "pinocchio"
    viscous: JointValues = 0.0
    coulomb: JointValues = 0.0
    actuator_lag: float = 0.0
    torque_rate_limit: float | None = None
    delay_samples: int = 0
    random_friction: float = 0.0
    robots: FrozenTable = dataclasses.field(default_factory=FrozenTable)

    def friction(self, robot) -> tuple[np.ndarray, np.ndarray]:
        """(b, F_c) of ``robot``, each (n,) [N·m·s/rad], [N·m].

        Raises:
            ConfigError: a list of the wrong length, or a percentage without effort limits.
        """
        n = robot.n
        over = self.robots.get(robot_key_of(robot), {})
        out = []
        for key, urdf in (("viscous", robot.model.damping), ("coulomb", robot.model.friction)):
            x = over.get(key, getattr(self, key))
            if x == "urdf":
                vals = np.array(urdf, dtype=float)
                if not np.all(np.isfinite(vals) & (vals >= 0)):
                    tag = "damping" if key == "viscous" else "friction"
                    raise ConfigError(
                        f'[plant] {key} = "urdf": {robot.name}\'s URDF gives <dynamics {tag}> '
                        f"{vals.tolist()}, which must be ≥ 0 on every joint"
                    )
                out.append(vals)
            elif isinstance(x, str):  # "p%" of the effort limit
                limit = np.asarray(robot.effort_limit, dtype=float)
                if not np.all(np.isfinite(limit)):
                    raise ConfigError(f"[plant] {key} = {x!r} needs effort limits, {robot.name}'s URDF lacks some")
                out.append(float(x[:-1]) / 100.0 * limit)
            else:
                arr = np.asarray(x, dtype=float).reshape(-1)
                arr = np.full(n, arr[0]) if arr.size == 1 else arr
                if arr.shape != (n,):
                    raise ConfigError(f"[plant] {key} needs 1 or {n} values for {robot.name}, got {arr.size}")
                out.append(arr.copy())
        return out[0], out[1]

    @property
    def any_effect(self) -> bool:
        """Whether some robot may get friction, an actuator or a delay from this table (a
        friction value that is not the default 0 counts, whatever it resolves to)."""
        return (
            self.viscous != 0.0
            or self.coulomb != 0.0
            or bool(self.robots)
            or self.actuator_lag > 0
            or self.torque_rate_limit is not None
            or self.delay_samples > 0
        )

    def effects(self, robot, *, friction: tuple[np.ndarray, np.ndarray] | None = None):
        """The :class:`~rptc_pin.plant.effects.PlantEffects` of ``robot`` (``friction``: (b, F_c)
        to use instead of :meth:`friction`, e.g. a random plant's draw)."""
        from ..plant.effects import PlantEffects

        b, fc = self.friction(robot) if friction is None else friction
        rate = math.inf if self.torque_rate_limit is None else self.torque_rate_limit
        return PlantEffects(viscous=b, coulomb=fc, actuator_lag=self.actuator_lag, torque_rate_limit=rate)

    def to_dict(self) -> dict[str, Any]:
        out = {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}
        # the keys at their defaults are left out, so digests of configs without them stay
        return {k: v for k, v in out.items() if k == "engine" or v != _plain(getattr(PlantSpec(), k))}


@dataclasses.dataclass(frozen=True, kw_only=True)
class SensorSpec:
    """``[sensor]``: what the controller measures (:mod:`rptc_pin.sim.sensors`).

    Attributes:
        encoder_counts: counts per revolution, integer ≥ 0 (0: no quantization).
        position_noise: σ ≥ 0 [rad] of Gaussian position noise.
        velocity: ``"true"``, ``"difference"`` or ``"filter"`` (TOML ``{ filter = <Hz> }``).
        filter_hz: cut-off > 0 [Hz] of the ``"filter"`` estimate.
        seed: noise seed.
    """

    encoder_counts: int = 0
    position_noise: float = 0.0
    velocity: str = "true"
    filter_hz: float | None = None
    seed: int = 0

    @property
    def ideal(self) -> bool:
        """Whether the controller reads the exact state (no quantization, noise or estimate)."""
        return not (self.encoder_counts or self.position_noise > 0 or self.velocity != "true")

    def sensor(self):
        """The :class:`~rptc_pin.sim.sensors.Sensor`."""
        from ..sim.sensors import Sensor

        return Sensor(
            encoder_counts=self.encoder_counts,
            position_noise=self.position_noise,
            velocity=self.velocity,
            filter_hz=self.filter_hz,
        )

    def to_dict(self) -> dict[str, Any]:
        v: Any = {"filter": self.filter_hz} if self.velocity == "filter" else self.velocity
        return {
            "encoder_counts": self.encoder_counts,
            "position_noise": self.position_noise,
            "velocity": v,
            "seed": self.seed,
        }


def robot_key_of(robot) -> str:
    """The name ``[plant.robots.<name>]`` and ``robot_params`` use for a loaded robot."""
    return Path(robot.name).stem if str(robot.name).endswith(".urdf") else robot.name


@dataclasses.dataclass(frozen=True, kw_only=True)
class RunSpec:
    """One labelled run: a controller, its parameters and an initial state.

    ``controller`` is a registry name or a resolved plug-in spec (``module:Class``,
    ``/abs/file.py:Class``); ``params`` and each ``robot_params`` entry were validated by the
    controller's ``Params`` for every robot the run is used on when the config was loaded.
    """

    label: str
    controller: str
    params: FrozenTable = dataclasses.field(default_factory=FrozenTable)
    q0: tuple[float, ...] | None = None
    v0: tuple[float, ...] | None = None
    q0_offset: float | tuple[float, ...] = 0.0
    robot: RobotSpec | None = None  # set when the run names its own robot
    robot_params: FrozenTable = dataclasses.field(default_factory=FrozenTable)
    ideal: bool = False  # ignore [plant] effects and [sensor]: the rigid true plant, exact state

    def params_for(self, robot_name: str) -> dict[str, Any]:
        """``params`` updated with the overrides for ``robot_name`` (its bundled name or URDF
        stem), as plain TOML values (lists, dicts): a new mapping the caller may keep."""
        return _plain({**self.params, **self.robot_params.get(robot_name, {})})

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "controller": self.controller,
            "params": _plain(self.params),
            "robot_params": _plain(self.robot_params),
            "q0": None if self.q0 is None else list(self.q0),
            "v0": None if self.v0 is None else list(self.v0),
            "q0_offset": self.q0_offset if isinstance(self.q0_offset, float) else list(self.q0_offset),
            "robot": None if self.robot is None else self.robot.name,
            "ideal": self.ideal or None,
        }


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """A validated scenario with its runs. Build with :func:`load_config` or :func:`config_from_dict`."""

    name: str
    description: str = ""
    robots: tuple[RobotSpec, ...]
    runs: tuple[RunSpec, ...]
    duration: float = 10.0  # [s]
    dt: float = 1e-3  # [s]
    substeps: int = 1
    t_ss: float = 3.0  # [s]
    model: ModelSpec = ModelSpec()
    bounds: BoundsSpec = BoundsSpec()
    trajectory: TrajectorySpec = TrajectorySpec()
    disturbance: DisturbanceSpec = DisturbanceSpec()
    plant: PlantSpec = PlantSpec()
    sensor: SensorSpec = SensorSpec()
    saturation: str | bool = "auto"
    effort_limit: tuple[float, ...] | None = None
    tune: FrozenTable = dataclasses.field(default_factory=FrozenTable)  # [tune]: rptc_pin.tune.space reads it
    source: str | None = None

    def with_duration(self, duration: float) -> Config:
        """A copy with another duration (t_ss clipped so the window is not empty)."""
        _positive(duration, "duration")
        return dataclasses.replace(self, duration=float(duration), t_ss=min(self.t_ss, 0.3 * float(duration)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly view (what ``metrics.json["config"]`` holds)."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "robots": [r.to_dict() for r in self.robots],
            "duration": self.duration,
            "dt": self.dt,
            "substeps": self.substeps,
            "t_ss": self.t_ss,
            "model": self.model.to_dict(),
            "bounds": self.bounds.to_dict(),
            "trajectory": self.trajectory.to_dict(),
            "disturbance": self.disturbance.to_dict(),
            "plant": self.plant.to_dict(),
            "sensor": None if self.sensor == SensorSpec() else self.sensor.to_dict(),
            "saturation": self.saturation,
            "effort_limit": None if self.effort_limit is None else list(self.effort_limit),
            "tune": _plain(self.tune) or None,
            "runs": [r.to_dict() for r in self.runs],
        }


def _keys(cls) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


_TOP = {
    "name", "description", "robot", "robots", "duration", "dt", "substeps", "t_ss", "model",
    "bounds", "trajectory", "disturbance", "plant", "sensor", "saturation", "effort_limit", "runs", "tune",
}  # fmt: skip
_ROBOT = _keys(RobotSpec)
_RUN = _keys(RunSpec)


def _unknown(where: str, table: Mapping[str, Any], allowed: set[str]) -> None:
    bad = sorted(set(table) - allowed)
    if bad:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(bad)} (known: {', '.join(sorted(allowed))})")


def _positive(x, key: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
        raise ConfigError(f"{key} must be a number > 0, got {x!r}")
    return float(x)


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _fraction(x, key: str) -> float:
    """A number in [0, 1)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not 0 <= x < 1:
        raise ConfigError(f"{key} must be in [0, 1), got {x!r}")
    return float(x)


def _table(x, key: str) -> dict[str, Any]:
    if not isinstance(x, Mapping):
        raise ConfigError(f"[{key}] must be a table, got {type(x).__name__}")
    return dict(x)


def _robot_spec(x, where: str, base: Path | None, options: Mapping[str, Any] | None = None) -> RobotSpec:
    if isinstance(x, str):
        x = {"name": x}
    x = {**_table(x, where), **(options or {})}  # the command line's loader flags win
    _unknown(where, x, _ROBOT)
    if "name" not in x or not isinstance(x["name"], str) or not x["name"]:
        raise ConfigError(f"{where}: needs a robot name (bundled name or URDF path)")
    name = x["name"]
    from ..model.robot import BUNDLED_ROBOTS

    if name not in BUNDLED_ROBOTS and base is not None and not Path(name).is_absolute():
        cand = (base / name).resolve()
        if cand.exists():
            name = str(cand)
    lock = x.get("lock_joints")
    if lock is not None and (not isinstance(lock, list) or not all(isinstance(j, str) for j in lock)):
        raise ConfigError(f"{where}: lock_joints must be a list of joint names")
    gravity = x.get("gravity")
    if gravity is not None and (not isinstance(gravity, (int, float)) or gravity < 0):
        raise ConfigError(f"{where}: gravity must be a magnitude ≥ 0 [m/s²], got {gravity!r}")
    srdf = x.get("srdf")
    if srdf is not None and not isinstance(srdf, str):
        raise ConfigError(f"{where}: srdf must be a path, got {srdf!r}")
    flags = {k: x.get(k, False) for k in ("strict_inertia", "repair_inertia")}
    for k, v in flags.items():
        if not isinstance(v, bool):
            raise ConfigError(f"{where}: {k} must be true or false, got {v!r}")
    if flags["strict_inertia"] and flags["repair_inertia"]:
        raise ConfigError(f"{where}: strict_inertia and repair_inertia contradict each other: give one")
    rho = x.get("inertia_from_geometry")
    if rho is not None and (
        isinstance(rho, bool) or not isinstance(rho, (int, float)) or not math.isfinite(rho) or rho <= 0
    ):
        raise ConfigError(f"{where}: inertia_from_geometry must be a density > 0 [kg/m³], got {rho!r}")
    dirs = x.get("package_dirs", [])
    if not isinstance(dirs, list) or not all(isinstance(d, str) and d for d in dirs):
        raise ConfigError(f"{where}: package_dirs must be a list of folders, got {dirs!r}")
    dirs = [str((base / d).resolve()) if base is not None and not Path(d).is_absolute() else d for d in dirs]
    xargs = x.get("xacro_args", {})
    if not isinstance(xargs, Mapping) or not all(isinstance(v, (str, int, float, bool)) for v in xargs.values()):
        raise ConfigError(f"{where}: xacro_args must be a table of NAME = VALUE, got {xargs!r}")
    return RobotSpec(
        name=name,
        lock_joints=None if lock is None else tuple(lock),
        gravity=None if gravity is None else float(gravity),
        srdf=srdf,
        inertia_from_geometry=None if rho is None else float(rho),
        package_dirs=tuple(dirs),
        xacro_args=tuple((str(k), _xacro_value(v)) for k, v in sorted(xargs.items())),
        **flags,
    )


def _xacro_value(v) -> str:
    return ("true" if v else "false") if isinstance(v, bool) else str(v)


def _vector(x, key: str) -> tuple[float, ...]:
    if not isinstance(x, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in x):
        raise ConfigError(f"{key} must be a list of numbers, got {x!r}")
    if not all(math.isfinite(v) for v in x):
        raise ConfigError(f"{key} must be finite, got {x!r}")
    return tuple(float(v) for v in x)


def _scale(x, key: str) -> Scale:
    """A factor > 0, a list of factors, or a table link name → factor."""
    if isinstance(x, Mapping):
        for k, v in x.items():
            _positive(v, f"{key}.{k}")
        return FrozenTable({k: float(v) for k, v in x.items()})
    if isinstance(x, list):
        vec = _vector(x, key)
        if any(v <= 0 for v in vec):
            raise ConfigError(f"{key} must be > 0, got {list(vec)}")
        return vec
    return _positive(x, key)


def _model_spec(x) -> ModelSpec:
    m = _table(x, "model")
    _unknown("[model]", m, _keys(ModelSpec))
    d = ModelSpec()
    seed = m.get("seed", d.seed)
    check_seed(seed, "[model] seed")
    return ModelSpec(
        nominal_scale=_scale(m.get("nominal_scale", d.nominal_scale), "[model] nominal_scale"),
        true_scale=_scale(m.get("true_scale", d.true_scale), "[model] true_scale"),
        uncertainty=_fraction(m.get("uncertainty", d.uncertainty), "[model] uncertainty"),
        seed=seed,
        payload=None if m.get("payload") is None else Payload.from_table(m["payload"]),
    )


def _bounds_spec(x) -> BoundsSpec:
    b = _table(x, "bounds")
    _unknown("[bounds]", b, _keys(BoundsSpec))
    d = BoundsSpec()
    samples, seed = b.get("samples", d.samples), b.get("seed", d.seed)
    check_count(samples, "[bounds] samples", most=MAX_POSTURES)
    check_seed(seed, "[bounds] seed")
    return BoundsSpec(
        samples=samples,
        seed=seed,
        margin=_fraction(b.get("margin", d.margin), "[bounds] margin"),
        uncertainty=_fraction(b.get("uncertainty", d.uncertainty), "[bounds] uncertainty"),
        refine=None if b.get("refine") is None else check_count(b["refine"], "[bounds] refine", least=0, most=1000),
    )


def _kind_spec(cls, x, key: str):
    """A TrajectorySpec or DisturbanceSpec from its table (the kind's keys are checked per robot)."""
    t = _table(x, key)
    kind = t.pop("kind", cls().kind)
    if not isinstance(kind, str):
        raise ConfigError(f"[{key}] kind must be a string, got {kind!r}")
    return cls(kind=kind, options=FrozenTable(t))


def _with_base_path(spec: TrajectorySpec, base: Path | None) -> TrajectorySpec:
    """A ``file`` trajectory's relative ``path`` resolved against the config's folder."""
    path = spec.options.get("path")
    if spec.kind != "file" or not isinstance(path, str) or base is None or Path(path).is_absolute():
        return spec
    return dataclasses.replace(spec, options=FrozenTable({**spec.options, "path": str(Path(base) / path)}))


def _nonneg(x, key: str, *, integer: bool = False) -> Any:
    ok = not isinstance(x, bool) and isinstance(x, int if integer else (int, float)) and math.isfinite(x) and x >= 0
    if not ok:
        raise ConfigError(f"{key} must be {'an integer' if integer else 'a number'} ≥ 0, got {x!r}")
    return int(x) if integer else float(x)


def _joint_values(v, key: str) -> JointValues:
    """A friction value: a number ≥ 0, a list of them, "urdf" or a percentage "p%" (p ≥ 0)."""
    unit = "[N·m·s/rad]" if key.endswith("viscous") else "[N·m]"
    if v in ("urdf", "model"):  # the model file's own values: URDF <dynamics>, MJCF damping / frictionloss
        return "urdf"
    if isinstance(v, str):
        try:
            ok = v.endswith("%") and math.isfinite(float(v[:-1])) and float(v[:-1]) >= 0
        except ValueError:
            ok = False
        if not ok:
            raise ConfigError(f'{key} must be a number, a list, "urdf" or a percentage like "2%", got {v!r}')
        return v
    if isinstance(v, list):
        return tuple(_nonneg(e, f"{key}[{i}]") for i, e in enumerate(v))
    return _nonneg(v, f"{key} {unit}")


def _plant_spec(x) -> PlantSpec:
    p = _table(x, "plant")
    _unknown("[plant]", p, _keys(PlantSpec))
    engine = p.get("engine", PlantSpec().engine)
    if engine not in ENGINES:
        raise ConfigError(f"[plant] engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    friction: dict[str, Any] = {k: _joint_values(p[k], f"[plant] {k}") for k in ("viscous", "coulomb") if k in p}
    robots = _table(p.get("robots", {}), "plant.robots")
    for name, over in robots.items():
        over = _table(over, f"plant.robots.{name}")
        _unknown(f"[plant.robots.{name}]", over, {"viscous", "coulomb"})
        robots[name] = {k: _joint_values(v, f"[plant.robots.{name}] {k}") for k, v in over.items()}
    rate = p.get("torque_rate_limit")
    if rate is not None:
        rate = _positive(rate, "[plant] torque_rate_limit [N·m/s]")
    rf = _nonneg(p.get("random_friction", 0.0), "[plant] random_friction")
    if rf >= 1:
        raise ConfigError(f"[plant] random_friction must be in [0, 1), got {rf!r}")
    return PlantSpec(
        engine=engine,
        **friction,
        actuator_lag=_nonneg(p.get("actuator_lag", 0.0), "[plant] actuator_lag [s]"),
        torque_rate_limit=rate,
        delay_samples=check_count(p.get("delay_samples", 0), "[plant] delay_samples", least=0, most=10**6),
        random_friction=rf,
        robots=FrozenTable(robots),
    )


def _sensor_spec(x) -> SensorSpec:
    s = _table(x, "sensor")
    _unknown("[sensor]", s, {"encoder_counts", "position_noise", "velocity", "seed"})
    vel, hz = s.get("velocity", "true"), None
    if isinstance(vel, Mapping):
        _unknown("[sensor] velocity", vel, {"filter"})
        if "filter" not in vel:
            raise ConfigError("[sensor] velocity table needs filter = <cut-off in Hz>")
        hz = _positive(vel["filter"], "[sensor] velocity filter [Hz]")
        vel = "filter"
    elif vel not in ("true", "difference"):
        raise ConfigError(f'[sensor] velocity must be "true", "difference" or {{ filter = <Hz> }}, got {vel!r}')
    seed = s.get("seed", 0)
    check_seed(seed, "[sensor] seed")
    return SensorSpec(
        encoder_counts=_nonneg(s.get("encoder_counts", 0), "[sensor] encoder_counts", integer=True),
        position_noise=_nonneg(s.get("position_noise", 0.0), "[sensor] position_noise [rad]"),
        velocity=vel,
        filter_hz=hz,
        seed=seed,
    )


#: The longest config name or run label [characters] (each names files and folders).
MAX_NAME = 100


def safe_name(x, key: str) -> str:
    """The rule for a config ``name`` and a run ``label``, which name a folder (results/NAME)
    and files (LABEL.npz): a non-empty string of at most :data:`MAX_NAME` printable characters,
    none of ``/ \\ : * ? " < > |``, not starting with ``.`` (so never ``..`` or an absolute path).

    Raises:
        ConfigError: ``<key> must be a plain file name …, got …``.
    """
    ok = (isinstance(x, str) and 0 < len(x) <= MAX_NAME and x.isprintable() and not x.startswith(".")
          and x.strip() == x and not any(c in x for c in "/\\:*?\"<>|"))  # fmt: skip
    if not ok:
        raise ConfigError(
            f'{key} must be a plain file name (≤ {MAX_NAME} printable characters, no / \\ : * ? " '
            f"< > |, not starting with '.'), got {x!r}"
        )
    return x


def _run_spec(i: int, r, labels: set[str], base: Path | None, options: Mapping[str, Any] | None = None) -> RunSpec:
    from ..controllers import controller_class
    from ..controllers.plugin import canonical_spec, is_plugin_spec

    where = f"runs[{i}]"
    r = _table(r, where)
    _unknown(where, r, _RUN)
    ctrl = r.get("controller")
    if not isinstance(ctrl, str) or not ctrl:
        raise ConfigError(f"{where}: needs a controller (a registered name or 'package.module:ClassName')")
    try:
        if is_plugin_spec(ctrl):
            ctrl = canonical_spec(ctrl, base)
        cls = controller_class(ctrl)  # imported and checked now: a bad plug-in fails the load
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    label = safe_name(r.get("label", cls.name), f"{where}: label")
    if label in labels:
        raise ConfigError(f"{where}: duplicate label {label!r}")
    labels.add(label)
    where = f"runs[{i}] ({label})"
    params = _table(r.get("params", {}), f"{where} params")
    robot_params = _table(r.get("robot_params", {}), f"{where} robot_params")
    for rname, over in robot_params.items():
        robot_params[rname] = _table(over, f"{where} robot_params.{rname}")
    q0 = _vector(r["q0"], f"{where} q0") if "q0" in r else None
    v0 = _vector(r["v0"], f"{where} v0") if "v0" in r else None
    off = r.get("q0_offset", 0.0)
    if isinstance(off, list):
        off = _vector(off, f"{where} q0_offset")
    elif isinstance(off, bool) or not isinstance(off, (int, float)) or not math.isfinite(off):
        raise ConfigError(f"{where}: q0_offset must be a number or a list of numbers, got {off!r}")
    else:
        off = float(off)
    run_robot = _robot_spec(r["robot"], f"{where} robot", base, options) if "robot" in r else None
    ideal = r.get("ideal", False)
    if not isinstance(ideal, bool):
        raise ConfigError(f"{where}: ideal must be true or false, got {ideal!r}")
    return RunSpec(
        label=label,
        controller=ctrl,
        params=FrozenTable(params),
        q0=q0,
        v0=v0,
        q0_offset=off,
        robot=run_robot,
        robot_params=FrozenTable(robot_params),
        ideal=ideal,
    )


def config_from_dict(
    data: Mapping[str, Any],
    *,
    name: str = "config",
    source: str | None = None,
    base: Path | None = None,
    robot_options: Mapping[str, Any] | None = None,
) -> Config:
    """Validate a config mapping (as parsed from TOML) into a :class:`Config`.

    Every key is checked here, against every robot it is used with (module docstring).

    Args:
        data: the parsed TOML (not modified).
        name: default name (the file stem).
        source: where it came from (for messages and metrics.json).
        base: folder that relative URDF and plug-in paths are resolved against.
    """
    data = dict(data)
    _unknown("config", data, _TOP)
    if "robot" in data and "robots" in data:
        raise ConfigError("config: give either 'robot' or 'robots', not both")
    if "robots" in data:
        if not isinstance(data["robots"], list) or not data["robots"]:
            raise ConfigError("config: robots must be a non-empty list")
        robots = tuple(_robot_spec(r, f"robots[{i}]", base, robot_options) for i, r in enumerate(data["robots"]))
    else:
        robots = (_robot_spec(data.get("robot", "paper_2dof"), "robot", base, robot_options),)

    d = {f.name: f.default for f in dataclasses.fields(Config)}
    duration = _positive(data.get("duration", d["duration"]), "duration")
    dt = _positive(data.get("dt", d["dt"]), "dt")
    if dt > duration:
        raise ConfigError(f"dt ({dt} s) is longer than the duration ({duration} s)")
    substeps = data.get("substeps", d["substeps"])
    if not _is_int(substeps) or substeps < 1:
        raise ConfigError(f"substeps must be an integer ≥ 1, got {substeps!r}")
    t_ss = data.get("t_ss", d["t_ss"])
    if isinstance(t_ss, bool) or not isinstance(t_ss, (int, float)) or not 0 <= t_ss < duration:
        raise ConfigError(f"t_ss must be in [0, duration) = [0, {duration}) s, got {t_ss!r}")
    saturation = data.get("saturation", d["saturation"])
    if saturation not in ("auto", True, False):
        raise ConfigError(f'saturation must be "auto", true or false, got {saturation!r}')
    effort_limit = None
    if "effort_limit" in data:
        effort_limit = _vector(data["effort_limit"], "effort_limit")
        if any(x <= 0 for x in effort_limit):
            raise ConfigError(f"effort_limit must be > 0 N·m per joint, got {list(effort_limit)}")
        if saturation is False:
            raise ConfigError("effort_limit is given but saturation = false")

    runs_in = data.get("runs")
    if not isinstance(runs_in, list) or not runs_in:
        raise ConfigError("config: needs at least one [[runs]] entry")
    labels: set[str] = set()
    runs = tuple(_run_spec(i, r, labels, base, robot_options) for i, r in enumerate(runs_in))

    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise ConfigError(f"{key} must be a string, got {data[key]!r}")
    cfg = Config(
        name=safe_name(data.get("name", name), "name"),
        description=data.get("description", d["description"]),
        robots=robots,
        runs=runs,
        duration=duration,
        dt=dt,
        substeps=substeps,
        t_ss=float(t_ss),
        model=_model_spec(data.get("model", {})),
        bounds=_bounds_spec(data.get("bounds", {})),
        trajectory=_with_base_path(_kind_spec(TrajectorySpec, data.get("trajectory", {}), "trajectory"), base),
        disturbance=_kind_spec(DisturbanceSpec, data.get("disturbance", {}), "disturbance"),
        plant=_plant_spec(data.get("plant", {})),
        sensor=_sensor_spec(data.get("sensor", {})),
        saturation=saturation,
        effort_limit=effort_limit,
        tune=FrozenTable(_table(data.get("tune", {}), "tune")),
        source=source,
    )
    check_against_robots(cfg)
    return cfg


def check_against_robots(cfg: Config) -> None:
    """Load each robot (a bad one → one-line error) and check, for each, what depends on it:
    the model pair's factors, the trajectory, the disturbance, the effort limits, and every
    run's parameters, q0 and v0 for its DOF."""
    from ..controllers import controller_class
    from ..controllers.base import parse_params
    from ..model.model_pair import make_model_pair
    from ..plant.disturbances import make_disturbance
    from .trajectories import make_trajectory

    specs = list(dict.fromkeys([*cfg.robots, *(r.robot for r in cfg.runs if r.robot is not None)]))
    dof: dict[RobotSpec, int] = {}
    plant_keys: set[str] = set()  # the names [plant.robots.<name>] may use
    for spec in specs:
        robot = load_robot_spec(spec)
        try:
            make_model_pair(robot, **cfg.model.kwargs())
        except ConfigError as exc:
            raise ConfigError(f"[model] on {robot.name}: {exc}") from None
        make_trajectory(cfg.trajectory.to_dict(), robot.lower, robot.upper, joint_names=robot.joint_names)
        make_disturbance(cfg.disturbance.to_dict()).evaluate(np.zeros(1), robot.n)
        effort_limit_for(cfg, robot)
        cfg.plant.friction(robot)  # lengths, percentages of effort limits
        dof[spec] = robot.n
        plant_keys.add(robot_key_of(robot))

    for i, run in enumerate(cfg.runs):
        where = f"runs[{i}] ({run.label})"
        used = (run.robot,) if run.robot is not None else cfg.robots
        names = {robot_key(s) for s in used}
        unknown = sorted(set(run.robot_params) - names)
        if unknown:
            raise ConfigError(
                f"{where}: robot_params for unknown robot(s) {', '.join(unknown)} (robots: {', '.join(sorted(names))})"
            )
        cls = controller_class(run.controller)
        for spec in used:
            n = dof[spec]
            p = parse_params(cls.Params, run.params_for(robot_key(spec)), where)
            try:
                p.validate(n)
            except ConfigError as exc:
                raise ConfigError(f"{where}: {exc}") from None
            except Exception as exc:  # a plug-in's own bug: one line naming it (--debug: the traceback)
                raise ConfigError(
                    f"{where}: {run.controller}: validate raised {type(exc).__name__}: {' '.join(str(exc).split())}"
                ) from exc
            for key, vec in (("q0", run.q0), ("v0", run.v0)):
                if vec is not None and len(vec) != n:
                    raise ConfigError(f"{where}: {key} needs {n} values for {spec.name}, got {len(vec)}")
            if isinstance(run.q0_offset, tuple) and len(run.q0_offset) not in (1, n):
                raise ConfigError(f"{where}: q0_offset needs 1 or {n} values for {spec.name}, got {len(run.q0_offset)}")
    names = plant_keys | {robot_key(s) for s in specs}
    ghosts = sorted(set(cfg.plant.robots) - names)
    if ghosts:
        raise ConfigError(
            f"[plant.robots.{ghosts[0]}]: no such robot in the config (robots: {', '.join(sorted(names))})"
        )


def effort_limit_for(cfg: Config, robot) -> np.ndarray | None:
    """The torque limits the simulator clips at for ``robot``, (n,) [N·m], or None (no
    saturation): the config's ``effort_limit``, else the URDF's (``inf`` where it gives none).

    Raises:
        ConfigError: ``effort_limit`` has the wrong length, or ``saturation = true`` on a URDF
            without effort limits.
    """
    if cfg.saturation is False:
        return None
    if cfg.effort_limit is not None:
        if len(cfg.effort_limit) != robot.n:
            raise ConfigError(f"effort_limit needs {robot.n} values for {robot.name}, got {len(cfg.effort_limit)}")
        return np.array(cfg.effort_limit)
    limit = np.array(robot.effort_limit)
    if cfg.saturation is True and not np.any(np.isfinite(limit)):
        raise ConfigError(f"saturation = true but {robot.name}'s URDF gives no effort limits")
    return limit


def robot_key(spec: RobotSpec) -> str:
    """The name ``robot_params`` tables use: the bundled name, or the URDF file's stem."""
    return Path(spec.name).stem if spec.name.endswith(".urdf") else spec.name


#: Robots loaded in this process, by spec and the files' modification stamps (a frozen Robot is
#: never modified, so one load serves the config check, the scenario and the sweep's set-up).
_ROBOTS: dict[tuple, Any] = {}
_MAX_ROBOTS = 8


def _stamp(path: str | None) -> tuple[int, int] | None:
    try:
        st = Path(path).stat() if path else None
    except OSError:
        return None
    return None if st is None else (st.st_mtime_ns, st.st_size)


def load_robot_spec(spec: RobotSpec):
    """The robot a :class:`RobotSpec` names, loaded once per process (again only when its URDF
    or SRDF file changed on disk)."""
    from ..model.robot import load_robot

    key = (spec, _stamp(spec.name), _stamp(spec.srdf))
    robot = _ROBOTS.get(key)
    if robot is None:
        robot = load_robot(spec.name, lock_joints=spec.lock_joints, **spec.load_kwargs())
        while len(_ROBOTS) >= _MAX_ROBOTS:
            _ROBOTS.pop(next(iter(_ROBOTS)))
        _ROBOTS[key] = robot
    return robot


def bundled_config_dir() -> Path:
    """The shipped ``configs/`` folder (the checkout's, or the copy inside an installed wheel)."""
    here = Path(__file__).resolve().parents[1]  # the package folder
    for cand in (here / "_data" / "configs", here.parent / "configs"):
        if cand.is_dir():
            return cand
    return here / "_data" / "configs"


def load_config(path: str | Path, *, robot_options: Mapping[str, Any] | None = None) -> Config:
    """Read and validate a TOML config file; ``robot_options`` (the command line's loader flags,
    e.g. ``{"repair_inertia": True}``) are set in every robot table it names."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"config '{path}' does not exist")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config '{path}' is not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config '{path}': {exc}") from None
    return config_from_dict(data, name=path.stem, source=str(path), base=path.parent, robot_options=robot_options)
