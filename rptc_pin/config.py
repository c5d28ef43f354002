"""Run configurations: TOML files parsed into validated, frozen dataclasses.

A config is one scenario (robot(s), trajectory, disturbance, model pair, bounds, sampling) and
several labelled runs (controller + parameters + initial state). Unknown keys and values that
break a rule raise :class:`~rptc_pin.errors.ConfigError` naming the key, e.g.
``runs[0] (rptc): rptc: r must be > 1, got 0.8``. Controller parameters are checked by the
controller's own ``Params`` when the config is loaded, before anything runs.

Keys (units in brackets; defaults after ``=``)::

    name = <file stem>            description = ""
    duration = 10.0 [s]           dt = 0.001 [s]          substeps = 1
    t_ss = 3.0 [s]                (start of the steady-state window of the metrics)
    robot = "paper_2dof"          (or a table: name, lock_joints, gravity [m/s²], srdf)
    robots = [...]                (instead of robot: every run is repeated on each robot)
    [model]       nominal_scale = 1.0, true_scale = 1.0, uncertainty = 0.0, seed = 0
    [bounds]      samples = 20000, seed = 0, margin = 0.0, uncertainty = 0.0
    [trajectory]  kind = "sinusoid" | "paper_exp" | "paper_sine" | "quintic", + its keys
    [disturbance] kind = "none" | "paper" | "sinusoids" | "noise", + its keys
    saturation = "auto" | true | false   (auto: on where the URDF gives effort limits)
    effort_limit = [...] [N·m]           (override the URDF's effort limits, one per joint)
    [plant]       engine = "pinocchio", viscous = 0 [N·m·s/rad], coulomb = 0 [N·m]
                  (one number, one per joint, or "urdf": the URDF's <dynamics damping friction>),
                  actuator_lag = 0 [s], torque_rate_limit [N·m/s] (none), delay_samples = 0,
                  random_friction = 0 (± fraction per joint drawn by ``sweep --random-plants``)
    [sensor]      encoder_counts = 0 (per revolution; 0 ideal), position_noise = 0 [rad],
                  velocity = "true" | "difference" | { filter = <Hz> }, seed = 0
    [[runs]]      label, controller, params = {...}, q0 [rad], v0 [rad/s],
                  q0_offset = 0.0 [rad] (q0 = q_d(0) + offset when q0 is not given),
                  robot_params = { <robot> = {...} } (per-robot overrides of params),
                  ideal = false (true: this run ignores [plant] effects and [sensor])
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "Config",
    "PlantSpec",
    "SensorSpec",
    "RobotSpec",
    "RunSpec",
    "bundled_config_dir",
    "config_from_dict",
    "load_config",
    "load_robot_spec",
]


@dataclasses.dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """Which robot to load: a bundled name or a URDF path, plus loader options."""

    name: str
    lock_joints: tuple[str, ...] | None = None
    gravity: float | None = None
    srdf: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "lock_joints": None if self.lock_joints is None else list(self.lock_joints),
            "gravity": self.gravity,
            "srdf": self.srdf,
        }


@dataclasses.dataclass(frozen=True, kw_only=True)
class RunSpec:
    """One labelled run: a controller, its parameters and an initial state."""

    label: str
    controller: str
    params: Mapping[str, Any]
    q0: tuple[float, ...] | None = None
    v0: tuple[float, ...] | None = None
    q0_offset: float | tuple[float, ...] = 0.0
    robot: RobotSpec | None = None  # set when the config has `robots = [...]`
    robot_params: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)
    ideal: bool = False  # ignore [plant] effects and [sensor]: the rigid true plant, exact state

    def params_for(self, robot_name: str) -> dict[str, Any]:
        """``params`` updated with the overrides for ``robot_name`` (its bundled name or URDF stem)."""
        return {**self.params, **self.robot_params.get(robot_name, {})}

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "controller": self.controller,
            "params": dict(self.params),
            "robot_params": {k: dict(v) for k, v in self.robot_params.items()},
            "q0": None if self.q0 is None else list(self.q0),
            "v0": None if self.v0 is None else list(self.v0),
            "q0_offset": self.q0_offset if isinstance(self.q0_offset, float) else list(self.q0_offset),
            "robot": None if self.robot is None else self.robot.name,
            "ideal": self.ideal or None,
        }


JointValues = float | tuple[float, ...] | str  # one for every joint, one per joint, or "urdf"


@dataclasses.dataclass(frozen=True, kw_only=True)
class PlantSpec:
    """``[plant]``: what integrates the true plant and what acts on it besides the rigid body
    (the controller never sees any of it; :mod:`rptc_pin.plant_effects`).

    Attributes:
        engine: ``"pinocchio"`` (ABA + RK4).
        viscous: b ≥ 0 [N·m·s/rad], one number, one per joint, or ``"urdf"`` (the URDF's
            ``<dynamics damping>``, 0 where absent).
        coulomb: F_c ≥ 0 [N·m], the same forms (``"urdf"``: ``<dynamics friction>``).
        actuator_lag: T_a ≥ 0 [s] of the applied torque.
        torque_rate_limit: > 0 [N·m/s], or None for none.
        delay_samples: ≥ 0 samples between a measurement and the torque computed from it.
        random_friction: p ∈ [0, 1): ``sweep --random-plants`` draws every joint's b and F_c
            per sample uniformly in [1 − p, 1 + p] times the values above.
        robots: per-robot overrides of ``viscous``/``coulomb`` (``[plant.robots.<name>]``).

    ``viscous``/``coulomb`` may also be a percentage string, ``"2%"``: that share of each
    joint's URDF effort limit (per rad/s for ``viscous``).
    """

    engine: str = "pinocchio"
    viscous: JointValues = 0.0
    coulomb: JointValues = 0.0
    actuator_lag: float = 0.0
    torque_rate_limit: float | None = None
    delay_samples: int = 0
    random_friction: float = 0.0
    robots: Mapping[str, Mapping[str, JointValues]] = dataclasses.field(default_factory=dict)

    def friction(self, robot) -> tuple[Any, Any]:
        """(b, F_c) of ``robot``, each (n,) [N·m·s/rad], [N·m]."""
        import numpy as np

        n = robot.n
        out = []
        over = self.robots.get(robot.name, {})
        for key, urdf in (("viscous", robot.model.damping), ("coulomb", robot.model.friction)):
            x = over.get(key, getattr(self, key))
            if x == "urdf":
                out.append(np.array(urdf, dtype=float))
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

    def effects(self, robot, *, friction: tuple[Any, Any] | None = None):
        """The :class:`~rptc_pin.plant_effects.PlantEffects` of ``robot`` (``friction``: (b, F_c)
        to use instead of :meth:`friction`, e.g. a random plant's draw)."""
        from .plant_effects import PlantEffects

        b, fc = self.friction(robot) if friction is None else friction
        rate = math.inf if self.torque_rate_limit is None else self.torque_rate_limit
        return PlantEffects(viscous=b, coulomb=fc, actuator_lag=self.actuator_lag, torque_rate_limit=rate)

    def to_dict(self) -> dict[str, Any]:
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


@dataclasses.dataclass(frozen=True, kw_only=True)
class SensorSpec:
    """``[sensor]``: what the controller measures (:mod:`rptc_pin.sensors`).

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

    def sensor(self):
        """The :class:`~rptc_pin.sensors.Sensor`."""
        from .sensors import Sensor

        return Sensor(encoder_counts=self.encoder_counts, position_noise=self.position_noise,
                      velocity=self.velocity, filter_hz=self.filter_hz)

    def to_dict(self) -> dict[str, Any]:
        v: Any = {"filter": self.filter_hz} if self.velocity == "filter" else self.velocity
        return {"encoder_counts": self.encoder_counts, "position_noise": self.position_noise, "velocity": v,
                "seed": self.seed}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config:
    """A validated scenario with its runs. Build with :func:`load_config` or :func:`config_from_dict`."""

    name: str
    description: str
    robots: tuple[RobotSpec, ...]
    runs: tuple[RunSpec, ...]
    duration: float = 10.0
    dt: float = 1e-3
    substeps: int = 1
    t_ss: float = 3.0
    model: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    bounds: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    trajectory: Mapping[str, Any] = dataclasses.field(default_factory=lambda: {"kind": "sinusoid"})
    disturbance: Mapping[str, Any] = dataclasses.field(default_factory=lambda: {"kind": "none"})
    saturation: str | bool = "auto"
    effort_limit: tuple[float, ...] | None = None
    plant: PlantSpec = PlantSpec()
    sensor: SensorSpec = SensorSpec()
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
            "model": _plain(self.model),
            "bounds": _plain(self.bounds),
            "trajectory": _plain(self.trajectory),
            "disturbance": _plain(self.disturbance),
            "saturation": self.saturation,
            "effort_limit": None if self.effort_limit is None else list(self.effort_limit),
            # None when all default, so that digests of configs without them stay what they were
            "plant": None if self.plant == PlantSpec() else self.plant.to_dict(),
            "sensor": None if self.sensor == SensorSpec() else self.sensor.to_dict(),
            "runs": [r.to_dict() for r in self.runs],
        }


_TOP = {
    "name", "description", "robot", "robots", "duration", "dt", "substeps", "t_ss", "model",
    "bounds", "trajectory", "disturbance", "saturation", "effort_limit", "runs", "plant", "sensor",
}
_MODEL = {"nominal_scale", "true_scale", "uncertainty", "seed"}
_BOUNDS = {"samples", "seed", "margin", "uncertainty"}
_ROBOT = {"name", "lock_joints", "gravity", "srdf"}
_RUN = {"label", "controller", "params", "robot_params", "q0", "v0", "q0_offset", "robot", "ideal"}


def _plain(x):
    if isinstance(x, Mapping):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _unknown(where: str, table: Mapping[str, Any], allowed: set[str]) -> None:
    bad = sorted(set(table) - allowed)
    if bad:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(bad)} (known: {', '.join(sorted(allowed))})")


def _positive(x, key: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
        raise ConfigError(f"{key} must be a number > 0, got {x!r}")
    return float(x)


def _table(x, key: str) -> dict[str, Any]:
    if not isinstance(x, Mapping):
        raise ConfigError(f"[{key}] must be a table, got {type(x).__name__}")
    return dict(x)


def _robot_spec(x, where: str, base: Path | None) -> RobotSpec:
    if isinstance(x, str):
        x = {"name": x}
    x = _table(x, where)
    _unknown(where, x, _ROBOT)
    if "name" not in x or not isinstance(x["name"], str) or not x["name"]:
        raise ConfigError(f"{where}: needs a robot name (bundled name or URDF path)")
    name = x["name"]
    from .robot import BUNDLED_ROBOTS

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
    return RobotSpec(
        name=name,
        lock_joints=None if lock is None else tuple(lock),
        gravity=None if gravity is None else float(gravity),
        srdf=x.get("srdf"),
    )


def _vector(x, key: str) -> tuple[float, ...]:
    if not isinstance(x, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in x):
        raise ConfigError(f"{key} must be a list of numbers, got {x!r}")
    if not all(math.isfinite(v) for v in x):
        raise ConfigError(f"{key} must be finite, got {x!r}")
    return tuple(float(v) for v in x)


def _nonneg(x, key: str, *, integer: bool = False) -> float:
    ok = not isinstance(x, bool) and isinstance(x, int if integer else (int, float)) and math.isfinite(x) and x >= 0
    if not ok:
        raise ConfigError(f"{key} must be {'an integer' if integer else 'a number'} ≥ 0, got {x!r}")
    return int(x) if integer else float(x)


def _joint_values(v, key: str) -> JointValues:
    """A friction value: a number ≥ 0, a list of them, "urdf" or a percentage "p%" (p ≥ 0)."""
    unit = "[N·m·s/rad]" if key.endswith("viscous") else "[N·m]"
    if v == "urdf":
        return "urdf"
    if isinstance(v, str):
        try:
            ok = v.endswith("%") and math.isfinite(float(v[:-1])) and float(v[:-1]) >= 0
        except ValueError:
            ok = False
        if not ok:
            raise ConfigError(f"{key} must be a number, a list, \"urdf\" or a percentage like \"2%\", got {v!r}")
        return v
    if isinstance(v, list):
        return tuple(_nonneg(e, f"{key}[{i}]") for i, e in enumerate(v))
    return _nonneg(v, f"{key} {unit}")


def _plant_spec(x) -> PlantSpec:
    p = _table(x, "plant")
    _unknown("[plant]", p, {f.name for f in dataclasses.fields(PlantSpec)})
    d = PlantSpec()
    engine = p.get("engine", d.engine)
    if engine != "pinocchio":
        raise ConfigError(f"[plant] engine must be \"pinocchio\", got {engine!r}")
    friction: dict[str, Any] = {k: _joint_values(p.get(k, 0.0), f"[plant] {k}") for k in ("viscous", "coulomb")}
    robots = _table(p.get("robots", {}), "plant.robots")
    for name, over in robots.items():
        over = _table(over, f"plant.robots.{name}")
        _unknown(f"[plant.robots.{name}]", over, {"viscous", "coulomb"})
        robots[name] = {k: _joint_values(v, f"[plant.robots.{name}] {k}") for k, v in over.items()}
    friction["robots"] = robots
    rate = p.get("torque_rate_limit")
    if rate is not None:
        rate = _positive(rate, "[plant] torque_rate_limit [N·m/s]")
    rf = _nonneg(p.get("random_friction", 0.0), "[plant] random_friction")
    if rf >= 1:
        raise ConfigError(f"[plant] random_friction must be in [0, 1), got {rf!r}")
    return PlantSpec(
        engine=engine, **friction, actuator_lag=_nonneg(p.get("actuator_lag", 0.0), "[plant] actuator_lag [s]"),
        torque_rate_limit=rate, delay_samples=_nonneg(p.get("delay_samples", 0), "[plant] delay_samples", integer=True),
        random_friction=rf,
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
        raise ConfigError(f"[sensor] velocity must be \"true\", \"difference\" or {{ filter = <Hz> }}, got {vel!r}")
    seed = s.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ConfigError(f"[sensor] seed must be an integer, got {seed!r}")
    return SensorSpec(
        encoder_counts=_nonneg(s.get("encoder_counts", 0), "[sensor] encoder_counts", integer=True),
        position_noise=_nonneg(s.get("position_noise", 0.0), "[sensor] position_noise [rad]"),
        velocity=vel, filter_hz=hz, seed=seed,
    )


def config_from_dict(data: Mapping[str, Any], *, name: str = "config", source: str | None = None,
                     base: Path | None = None) -> Config:
    """Validate a config mapping (as parsed from TOML) into a :class:`Config`.

    Args:
        data: the parsed TOML.
        name: default name (the file stem).
        source: where it came from (for messages and metrics.json).
        base: folder that relative URDF paths are resolved against.
    """
    data = dict(data)
    _unknown("config", data, _TOP)
    if "robot" in data and "robots" in data:
        raise ConfigError("config: give either 'robot' or 'robots', not both")
    if "robots" in data:
        if not isinstance(data["robots"], list) or not data["robots"]:
            raise ConfigError("config: robots must be a non-empty list")
        robots = tuple(_robot_spec(r, f"robots[{i}]", base) for i, r in enumerate(data["robots"]))
    else:
        robots = (_robot_spec(data.get("robot", "paper_2dof"), "robot", base),)

    duration = _positive(data.get("duration", 10.0), "duration")
    dt = _positive(data.get("dt", 1e-3), "dt")
    if dt > duration:
        raise ConfigError(f"dt ({dt} s) is longer than the duration ({duration} s)")
    substeps = data.get("substeps", 1)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ConfigError(f"substeps must be an integer ≥ 1, got {substeps!r}")
    t_ss = data.get("t_ss", 3.0)
    if isinstance(t_ss, bool) or not isinstance(t_ss, (int, float)) or not 0 <= t_ss < duration:
        raise ConfigError(f"t_ss must be in [0, duration) = [0, {duration}) s, got {t_ss!r}")

    model = _table(data.get("model", {}), "model")
    _unknown("[model]", model, _MODEL)
    unc = model.get("uncertainty", 0.0)
    if isinstance(unc, bool) or not isinstance(unc, (int, float)) or not 0 <= unc < 1:
        raise ConfigError(f"[model] uncertainty must be in [0, 1), got {unc!r}")
    bounds = _table(data.get("bounds", {}), "bounds")
    _unknown("[bounds]", bounds, _BOUNDS)
    if "samples" in bounds and (not isinstance(bounds["samples"], int) or bounds["samples"] < 1):
        raise ConfigError(f"[bounds] samples must be an integer ≥ 1, got {bounds['samples']!r}")
    for k in ("margin", "uncertainty"):
        v = bounds.get(k, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v < 1:
            raise ConfigError(f"[bounds] {k} must be in [0, 1), got {v!r}")
    trajectory = _table(data.get("trajectory", {"kind": "sinusoid"}), "trajectory")
    disturbance = _table(data.get("disturbance", {"kind": "none"}), "disturbance")
    saturation = data.get("saturation", "auto")
    if saturation not in ("auto", True, False):
        raise ConfigError(f"saturation must be \"auto\", true or false, got {saturation!r}")

    effort_limit = None
    if "effort_limit" in data:
        effort_limit = _vector(data["effort_limit"], "effort_limit")
        if any(x <= 0 for x in effort_limit):
            raise ConfigError(f"effort_limit must be > 0 N·m per joint, got {list(effort_limit)}")
        if saturation is False:
            raise ConfigError("effort_limit is given but saturation = false")

    from .controllers import CONTROLLERS

    runs_in = data.get("runs")
    if not isinstance(runs_in, list) or not runs_in:
        raise ConfigError("config: needs at least one [[runs]] entry")
    runs: list[RunSpec] = []
    labels: set[str] = set()
    for i, r in enumerate(runs_in):
        where = f"runs[{i}]"
        r = _table(r, where)
        _unknown(where, r, _RUN)
        ctrl = r.get("controller")
        if ctrl not in CONTROLLERS:
            raise ConfigError(f"{where}: unknown controller {ctrl!r} (known: {', '.join(sorted(CONTROLLERS))})")
        label = r.get("label", ctrl)
        if not isinstance(label, str) or not label or any(c in label for c in "/\\:*?\"<>|") or label.startswith("."):
            raise ConfigError(f"{where}: label must be a plain file-name-safe string, got {label!r}")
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
        off = _vector(off, f"{where} q0_offset") if isinstance(off, list) else float(off)
        run_robot = _robot_spec(r["robot"], f"{where} robot", base) if "robot" in r else None
        ideal = r.get("ideal", False)
        if not isinstance(ideal, bool):
            raise ConfigError(f"{where}: ideal must be true or false, got {ideal!r}")
        runs.append(RunSpec(label=label, controller=ctrl, params=params, q0=q0, v0=v0, q0_offset=off,
                            robot=run_robot, robot_params=robot_params, ideal=ideal))

    cfg = Config(
        name=str(data.get("name", name)),
        description=str(data.get("description", "")),
        robots=robots,
        runs=tuple(runs),
        duration=duration,
        dt=dt,
        substeps=substeps,
        t_ss=float(t_ss),
        model=model,
        bounds=bounds,
        trajectory=trajectory,
        disturbance=disturbance,
        saturation=saturation,
        effort_limit=effort_limit,
        plant=_plant_spec(data.get("plant", {})),
        sensor=_sensor_spec(data.get("sensor", {})),
        source=source,
    )
    _check_params(cfg)
    return cfg


def _check_params(cfg: Config) -> None:
    """Load each robot (bad robot → one-line error) and validate every run's parameters for its DOF."""
    from .controllers import CONTROLLERS
    from .controllers.base import parse_params

    dof: dict[RobotSpec, int] = {}
    for i, run in enumerate(cfg.runs):
        where = f"runs[{i}] ({run.label})"
        specs = (run.robot,) if run.robot is not None else cfg.robots
        names = {robot_key(s) for s in specs}
        unknown = sorted(set(run.robot_params) - names)
        if unknown:
            raise ConfigError(f"{where}: robot_params for unknown robot(s) {', '.join(unknown)} "
                              f"(robots: {', '.join(sorted(names))})")
        for spec in specs:
            p = parse_params(CONTROLLERS[run.controller].Params, run.params_for(robot_key(spec)), where)
            if spec not in dof:
                dof[spec] = load_robot_spec(spec).n
            n = dof[spec]
            try:
                p.validate(n)
            except ConfigError as exc:
                raise ConfigError(f"{where}: {exc}") from None
            for key in ("viscous", "coulomb"):
                vec = cfg.plant.robots.get(robot_key(spec), {}).get(key, getattr(cfg.plant, key))
                if isinstance(vec, tuple) and len(vec) not in (1, n):
                    raise ConfigError(f"[plant] {key} needs 1 or {n} values for {spec.name}, got {len(vec)}")
            for key, vec in (("q0", run.q0), ("v0", run.v0)):
                if vec is not None and len(vec) != n:
                    raise ConfigError(f"{where}: {key} needs {n} values for {spec.name}, got {len(vec)}")


def robot_key(spec: RobotSpec) -> str:
    """The name ``robot_params`` tables use: the bundled name, or the URDF file's stem."""
    return Path(spec.name).stem if spec.name.endswith(".urdf") else spec.name


def load_robot_spec(spec: RobotSpec):
    """Load the robot a :class:`RobotSpec` names."""
    from .robot import load_robot

    return load_robot(spec.name, lock_joints=spec.lock_joints, gravity=spec.gravity, srdf=spec.srdf)


def bundled_config_dir() -> Path:
    """The shipped ``configs/`` folder (the checkout's, or the copy inside an installed wheel)."""
    here = Path(__file__).resolve().parent
    for cand in (here / "_data" / "configs", here.parent / "configs"):
        if cand.is_dir():
            return cand
    return here / "_data" / "configs"


def load_config(path: str | Path) -> Config:
    """Read and validate a TOML config file."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"config '{path}' does not exist")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config '{path}' is not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config '{path}': {exc}") from None
    return config_from_dict(data, name=path.stem, source=str(path), base=path.parent)
