"""From a config to results on disk, in the order of the data flow:

    config → Robot → ModelPair → bounds of M⁻¹ → controller → simulate(true plant) → log
           → metrics.json, <label>.npz, figures

Everything a run writes goes into one result directory; ``metrics.json`` is rewritten
(atomically) after every run, so a crash or a diverging run loses nothing already done.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..analysis.metrics import compute_metrics, performance_metrics
from ..controllers import Controller, ControllerContext, make_controller
from ..design.bounds import AssumptionCheck, InertiaBounds, check_assumption, compute_bounds
from ..errors import ConfigError, ResultError, SimulationError
from ..model.model_pair import ModelPair, make_model_pair
from ..model.robot import Robot
from ..plant.base import Plant
from ..plant.disturbances import Disturbance, make_disturbance
from ..plant.pinocchio import PinocchioPlant
from ..sim.log import SimLog
from ..sim.simulate import simulate
from .config import Config, RobotSpec, RunSpec, effort_limit_for, load_robot_spec
from .outdir import check_writable, is_empty, locked, write_json
from .trajectories import LimitFit, Sinusoid, Trajectory, fit_to_limits, joint_offsets, make_trajectory

__all__ = [
    "Scenario",
    "build_controller",
    "build_scenario",
    "default_config",
    "prepare_out_dir",
    "run_batch",
    "run_config",
    "run_one",
    "write_json",
]


@dataclasses.dataclass(frozen=True, eq=False)
class Scenario:
    """Everything shared by the runs of one robot in a config.

    Attributes:
        robot: the loaded robot.
        pair: the nominal model (the controllers') and the true plant (the simulator's).
        bounds: bounds of M⁻¹ of the nominal model, the only bounds a controller is given.
        assumption: the check of ‖E‖ ≤ σ (16) on the true plant, reported, never given to a
            controller.
        trajectory, disturbance: the reference and d(t).
        effort_limit: (n,) [N·m] the simulator clips at, or None.
        plant: the true plant of another engine (``[plant] engine``: a
            :class:`~rptc_pin.plant.mujoco.MujocoPlant` of ``pair.true``), or None for Pinocchio's.
        trajectory_fit: how the trajectory was fitted into the limits (``effort_fraction``), or None.
    """

    robot: Robot
    pair: ModelPair
    bounds: InertiaBounds
    assumption: AssumptionCheck
    trajectory: Trajectory
    disturbance: Disturbance
    effort_limit: np.ndarray | None
    plant: Plant | None = None
    effects: Any = None  # PlantEffects of the Pinocchio true plant (friction, actuator), or None
    trajectory_fit: LimitFit | None = None  # how the trajectory was fitted into the limits, if asked

    @property
    def true_plant(self) -> pin.Model | Plant:
        """What the simulator integrates: ``plant``, or the Pinocchio true model ``pair.true``
        (with the scenario's effects, if any)."""
        if self.plant is not None:
            return self.plant
        return self.pair.true if self.effects is None else PinocchioPlant(self.pair.true, self.effects)

    def plant_for(self, run: RunSpec, draw: Any = None) -> pin.Model | Plant:
        """The true plant of ``run``: :attr:`true_plant`; an ``ideal`` run's without the effects;
        a random plant's ``draw`` (:class:`~rptc_pin.plant.draw.PlantDraw`) replaces the model
        and the effects."""
        if draw is not None:
            if self.plant is not None:
                raise ConfigError('sweep --random-plants needs [plant] engine = "pinocchio"')
            return PinocchioPlant(draw.model, draw.effects)
        if run.ideal:
            if self.plant is not None:
                return self.plant if self.plant.effects is None else self.plant.with_effects(None)
            return self.pair.true
        return self.true_plant


def build_scenario(cfg: Config, spec: RobotSpec) -> Scenario:
    """The robot (loaded once per process, :func:`~rptc_pin.scenario.config.load_robot_spec`), the model
    pair, the bounds of the nominal model, the assumption checked on the true plant, the
    trajectory, the disturbance and the effort limits."""
    robot = load_robot_spec(spec)
    pair = make_model_pair(robot, **cfg.model.kwargs())
    bounds = compute_bounds(pair.nominal, lower=robot.lower, upper=robot.upper, **cfg.bounds.kwargs())
    assumption = check_assumption(bounds, pair.true)
    trajectory, fit = _fitted_trajectory(cfg, robot, pair)
    disturbance = make_disturbance(cfg.disturbance.to_dict())
    plant = None
    effects = _active(cfg.plant.effects(robot))
    if cfg.plant.engine == "mujoco":  # the same true model and friction, integrated by MuJoCo (docs/engines.md)
        from ..plant.mujoco import build_mujoco_plant

        plant = build_mujoco_plant(robot, pair.true, effects)
    return Scenario(
        robot=robot,
        pair=pair,
        bounds=bounds,
        assumption=assumption,
        trajectory=trajectory,
        disturbance=disturbance,
        effort_limit=effort_limit_for(cfg, robot),
        plant=plant,
        effects=effects,
        trajectory_fit=fit,
    )


def _active(effects):
    """The effects if any is on, else None (the effect-free plant)."""
    return effects if effects.active else None


def _fitted_trajectory(cfg: Config, robot: Robot, pair: ModelPair):
    """The config's trajectory; with ``effort_fraction`` (a sinusoid only) fitted into that
    fraction of the effort and velocity limits on the nominal model (:func:`fit_to_limits`)."""
    spec = cfg.trajectory.to_dict()
    fraction = spec.pop("effort_fraction", None)
    trajectory = make_trajectory(spec, robot.lower, robot.upper, joint_names=robot.joint_names)
    if fraction is None:
        return trajectory, None
    if not isinstance(trajectory, Sinusoid):
        raise ConfigError(f"trajectory: effort_fraction applies to kind 'sinusoid' only, not '{trajectory.kind}'")
    return fit_to_limits(
        trajectory, pair.nominal, robot.lower, robot.upper, robot.effort_limit, robot.velocity_limit,
        fraction=fraction, duration=cfg.duration, margin=float(spec.get("margin", 0.05)),
    )  # fmt: skip


def initial_state(run: RunSpec, sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """q0 as given, or q_d(0) + q0_offset; v0 as given or 0."""
    n = sc.robot.n
    lower, upper = np.asarray(sc.robot.lower), np.asarray(sc.robot.upper)
    if run.q0 is not None:
        q0 = np.array(run.q0)
    else:
        if isinstance(run.q0_offset, float):  # one number: scaled to each joint's range
            offset = joint_offsets(lower, upper, run.q0_offset)
        else:
            offset = np.asarray(run.q0_offset, dtype=float)
            if offset.shape != (n,):
                raise ConfigError(f"run '{run.label}': q0_offset needs 1 or {n} values, got {offset.size}")
        q0 = sc.trajectory.evaluate(np.zeros(1))[0][0] + offset
    v0 = np.zeros(n) if run.v0 is None else np.array(run.v0)
    return q0, v0


def build_controller(run: RunSpec, sc: Scenario, dt: float | None = None) -> tuple[Controller, dict[str, Any]]:
    """The run's controller on the scenario's nominal model (``dt`` [s]: the sampling period it
    is called at, in its context), and the log meta describing it (robot, controller name, the
    plug-in spec it was imported from, parameters used, and the bounds/gains the controller
    derived; the simulator adds its predefined time as ``Tc``)."""
    # the limits the simulator applies (None: saturation off), which rptc_acc's scaling respects
    ctx = ControllerContext(
        nominal=sc.pair.nominal, bounds=sc.bounds, effort_limit=sc.effort_limit,
        velocity_limit=np.asarray(sc.robot.velocity_limit, dtype=float), dt=dt,
    )  # fmt: skip
    params = run.params_for(sc.robot.name)
    controller = make_controller(run.controller, ctx, params)
    meta: dict[str, Any] = {
        "robot": _robot_key(sc.robot),
        "robot_name": sc.robot.name,
        "lock_joints": list(sc.robot.locked_joints),
        "robot_options": dict(sc.robot.load_options),
        "controller": controller.name,
        **({} if run.controller == controller.name else {"controller_spec": run.controller}),
        "params": params,
        "joint_names": list(sc.robot.joint_names),
        "limits": joint_limits(sc.robot),
    }
    if sc.trajectory_fit is not None:
        meta["trajectory_fit"] = sc.trajectory_fit.to_dict()
    for attr in _REPORTED:
        if hasattr(controller, attr):
            meta[attr] = float(getattr(controller, attr))
    if isinstance(getattr(controller, "nominal_dynamics", None), str):  # rptc_acc: compiled, or the fallback
        meta["nominal_dynamics"] = controller.nominal_dynamics
    return controller, meta


def run_one(
    cfg: Config,
    run: RunSpec,
    sc: Scenario,
    *,
    label: str | None = None,
    q0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    duration: float | None = None,
    draw: Any = None,
) -> SimLog:
    """One closed-loop run of ``run`` in scenario ``sc`` (initial state overridable for sweeps;
    ``draw``: a :class:`~rptc_pin.plant.draw.PlantDraw` replacing the true plant, its effects and
    the sensor's noise seed)."""
    controller, meta = build_controller(run, sc, cfg.dt)
    meta = {"label": label or run.label, **meta}
    q0_, v0_ = initial_state(run, sc)
    q0 = q0_ if q0 is None else q0
    v0 = v0_ if v0 is None else v0
    settings = simulation_settings(cfg, sc, duration, run)
    if draw is not None:  # a random plant of a sweep sample (rptc_pin.plant.draw)
        settings["sensor_seed"] = draw.noise_seed
        meta["plant_draw"] = draw.describe()
    return simulate(sc.plant_for(run, draw), controller, sc.trajectory, q0=q0, v0=v0, meta=meta, **settings)


def simulation_settings(
    cfg: Config, sc: Scenario, duration: float | None = None, run: RunSpec | None = None
) -> dict[str, Any]:
    """The simulator keywords of a run of ``cfg`` in scenario ``sc`` (for :func:`simulate`, one
    initial state or many): duration [s] (default ``cfg.duration``), dt [s], RK4 substeps, the
    disturbance, the effort limits, the sensor (and its noise seed) and the computation delay
    (none for an ``ideal`` run)."""
    ideal = run is not None and run.ideal
    return {
        "duration": duration or cfg.duration,
        "dt": cfg.dt,
        "substeps": cfg.substeps,
        "disturbance": sc.disturbance,
        "effort_limit": sc.effort_limit,
        "sensor": None if ideal else cfg.sensor.sensor(),
        "sensor_seed": cfg.sensor.seed,
        "delay_samples": 0 if ideal else cfg.plant.delay_samples,
    }


def joint_limits(robot: Robot) -> dict[str, list[float | None]]:
    """The limits a run is checked against (:func:`rptc_pin.analysis.metrics.limit_violations`): ``lower``,
    ``upper`` [rad or m] from the URDF (None for a continuous joint or one without a range: the
    one-turn sampling range is no limit) and ``velocity`` [rad/s or m/s] (None where none)."""
    has_range = (
        ~np.asarray(robot.continuous, dtype=bool)
        & np.isclose(robot.model.lowerPositionLimit, robot.lower)
        & np.isclose(robot.model.upperPositionLimit, robot.upper)
    )

    def vec(x: np.ndarray, keep: np.ndarray) -> list[float | None]:
        return [float(v) if k and np.isfinite(v) else None for v, k in zip(x, keep, strict=True)]

    return {
        "lower": vec(robot.lower, has_range),
        "upper": vec(robot.upper, has_range),
        "velocity": vec(robot.velocity_limit, np.ones(robot.n, dtype=bool)),
    }


def run_batch(
    cfg: Config,
    run: RunSpec,
    sc: Scenario,
    *,
    q0s: np.ndarray,
    v0s: np.ndarray | None = None,
    labels: Sequence[str] | None = None,
    duration: float | None = None,
    num_threads: int | None = None,
) -> list[SimLog]:
    """:func:`run_one` for B initial states of one run, stepped together.

    Args:
        cfg: the :class:`~rptc_pin.scenario.config.Config`.
        run: the :class:`~rptc_pin.scenario.config.RunSpec` (controller and parameters).
        sc: the :class:`Scenario` of the robot.
        q0s, v0s: initial states, (B, n) [rad] and (B, n) [rad/s] (v0s defaults to the run's v0).
        labels: one label per sample (default ``<run label>-<b>``).
        duration: overrides ``cfg.duration``.
        num_threads: threads of Pinocchio's batched calls (default: the usable cores).

    Returns:
        B logs with the meta of ``run_one`` (plus ``meta["batch"]``); sample b equals
        ``run_one(cfg, run, sc, label=labels[b], q0=q0s[b], v0=v0s[b], duration=duration)``.
    """
    Q0 = np.atleast_2d(np.asarray(q0s, dtype=float))
    B = Q0.shape[0]
    if v0s is None:
        V0 = np.tile(initial_state(run, sc)[1], (B, 1))
    else:
        V0 = np.atleast_2d(np.asarray(v0s, dtype=float))
    labels = list(labels) if labels is not None else [f"{run.label}-{b}" for b in range(B)]
    if len(labels) != B:
        raise SimulationError(f"{len(labels)} labels for {B} initial states")
    first, base = build_controller(run, sc, cfg.dt)  # exactly what run_one builds
    if type(first).has_batched_law():
        controllers: Controller | list[Controller] = first
    else:
        ctx, params = first.context, run.params_for(sc.robot.name)
        controllers = [first] + [make_controller(run.controller, ctx, params) for _ in range(B - 1)]
    metas = [{"label": lab, **base} for lab in labels]
    return simulate(
        sc.plant_for(run), controllers, sc.trajectory, q0=Q0, v0=V0, meta=metas,
        num_threads=num_threads, **simulation_settings(cfg, sc, duration, run),
    )  # fmt: skip


#: Controller attributes copied into each run's meta and metrics (bounds and gains actually used).
_REPORTED = ("gamma1", "gamma2", "M0", "sigma", "inertia_scale", "inertia_ref", "a0", "a1")


def _robot_key(robot) -> str:
    """How a log names its robot: the bundled name when it was loaded by it, else the model file's
    path (a file named like a bundled robot, ``panda.urdf``, is that file)."""
    from ..model.robot import resolve_robot_path

    if robot.name in _bundled() and resolve_robot_path(robot.name)[0] == Path(robot.urdf_path):
        return robot.name
    return str(Path(robot.urdf_path).resolve())


def _bundled() -> set[str]:
    from ..model.robot import BUNDLED_ROBOTS

    return set(BUNDLED_ROBOTS)


def prepare_out_dir(
    name: str, out: str | Path | None, *, force: bool = False, root: Path = Path("results"), skip=frozenset()
) -> Path:
    """The result directory: ``--out`` as given, or ``results/<name>/`` (never silently overwritten).

    An explicit ``out`` that already holds results needs ``force``; the default location gets
    a numbered suffix (``results/<name>-2/``) instead of overwriting (and skips the folders in
    ``skip``: in use by another process). The folder is created and checked for writability
    here, before any work (ResultError otherwise).
    """
    if out is not None:
        path = Path(out)
        if path.exists() and not path.is_dir():
            raise ResultError(f"--out '{path}' is a file, not a folder")
        if not is_empty(path) and not force:
            raise ResultError(f"'{path}' already holds results; choose another --out or pass --force")
        return check_writable(path)
    path = root / name
    k = 2
    while path in skip or path.exists() and not (path.is_dir() and is_empty(path)):
        path = root / f"{name}-{k}"
        k += 1
    return check_writable(path)


def run_config(
    cfg: Config,
    out_dir: Path,
    *,
    plots: bool = True,
    echo: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run every run of ``cfg``; write logs, ``metrics.json`` and figures into ``out_dir``.

    Returns the ``metrics.json`` content. Runs that diverge are flagged and saved; the other
    runs still run. ``out_dir`` is locked meanwhile (:func:`rptc_pin.scenario.outdir.locked`): another
    process that wants to write there gets a one-line ResultError.
    """
    with locked(out_dir):
        return _run_all(cfg, Path(out_dir), plots=plots, echo=echo or (lambda s: print(s, file=sys.stderr)))


def _run_all(cfg: Config, out_dir: Path, *, plots: bool, echo: Callable[[str], None]) -> dict[str, Any]:
    multi = len(cfg.robots) > 1 or any(r.robot is not None for r in cfg.runs)
    scenarios: dict[RobotSpec, Scenario] = {}
    result: dict[str, Any] = {"config": cfg.to_dict(), "bounds": {}, "model_pair": {}, "runs": []}
    logs_by_robot: dict[str, list[SimLog]] = {}

    jobs: list[tuple[RunSpec, RobotSpec]] = []
    for run in cfg.runs:
        for spec in (run.robot,) if run.robot is not None else cfg.robots:
            jobs.append((run, spec))
    for i, (run, spec) in enumerate(jobs):
        if spec not in scenarios:
            echo(f"[{spec.name}] loading, model pair, bounds of M⁻¹ …")
            sc = scenarios[spec] = build_scenario(cfg, spec)
            result["bounds"][sc.robot.name] = {**sc.bounds.to_dict(), **sc.assumption.to_dict()}
            result["model_pair"][sc.robot.name] = sc.pair.describe()
            notice = sc.trajectory_fit.notice(sc.robot.joint_names) if sc.trajectory_fit else None
            if notice:
                echo(f"[{spec.name}] note: {notice}")
        sc = scenarios[spec]
        label = f"{sc.robot.name}-{run.label}" if multi else run.label
        log = run_one(cfg, run, sc, label=label)
        log.save(out_dir / f"{label}.npz")
        met = compute_metrics(log, cfg.t_ss)
        met.update(performance_metrics(log, cfg.t_ss))
        met["effort_limit"] = log.meta.get("effort_limit")
        for attr in (*_REPORTED, "trajectory_fit", "nominal_dynamics"):
            if log.meta.get(attr) is not None:
                met[attr] = log.meta[attr]
        result["runs"].append(met)
        write_json(out_dir / "metrics.json", result)
        logs_by_robot.setdefault(sc.robot.name, []).append(log)
        status = (
            f"DIVERGED at t = {log.meta['t_fail']:.4g} s: {log.meta['reason']}"
            if log.diverged
            else (
                f"settled(1e-2) {_s(met['settling_time']['0.01'])}, rms e_ss max {_maxs(met['rms_error_ss'])} rad"
                f" — {met['verdict']['status']}"
            )
        )
        echo(f"[{i + 1}/{len(jobs)}] {label}: {status}  ({log.meta['sim_wall_s']:.2f} s)")

    if plots:
        for robot_name, logs in logs_by_robot.items():
            prefix = f"{robot_name}_" if len(logs_by_robot) > 1 else ""
            from ..analysis.plots import save_figures

            title = robot_name if cfg.name == robot_name else f"{cfg.name} ({robot_name})"
            save_figures(logs, out_dir, t_ss=cfg.t_ss, prefix=prefix, title=title)
    return result


def _s(x) -> str:
    return "never" if x is None else f"{x:.3f} s"


def _maxs(x) -> str:
    return "n/a" if x is None else f"{max(x):.2e}"


#: The default run's trajectory budget: its nominal feed-forward torque and its velocity stay
#: within this fraction of each joint's effort and velocity limits (:func:`fit_to_limits`).
DEFAULT_EFFORT_FRACTION = 0.5

#: The default run's runs, in order: the practical RPTC first (what ``sweep ROBOT`` judges; a
#: steep surface, λ = 200, for light servo wrists, whose approach speed is capped at half the
#: velocity limits so that far initial states stay sane), the paper's law as printed beside
#: it, then the two references with gains from the nominal model (CTC: three poles at −10 rad/s
#: with integral action; PD+g: ω = 20 rad/s, ζ = 1 per unit of each joint's smallest effective
#: nominal inertia).
DEFAULT_RUNS = (
    {"label": "rptc_acc", "controller": "rptc_acc", "q0_offset": 0.1},  # the class's defaults, nothing else
    {"label": "rptc_paper", "controller": "rptc", "q0_offset": 0.1},
    {"label": "ctc", "controller": "ctc", "q0_offset": 0.1, "params": {"kp": 300.0, "kd": 30.0, "ki": 1000.0}},
    {
        "label": "pd_gravity",
        "controller": "pd_gravity",
        "q0_offset": 0.1,
        "params": {"kp": 400.0, "kd": 40.0, "per_inertia": True},
    },
)


def default_config(
    robot: str,
    *,
    duration: float = 10.0,
    lock_joints: tuple[str, ...] | None = None,
    robot_options: dict[str, Any] | None = None,
) -> Config:
    """The "point at a URDF and run" config.

    Runs (:data:`DEFAULT_RUNS`): ``rptc_acc``, the acceleration-level RPTC of docs/any-arm.md
    (automatic σ, c, ā0, ā1); ``rptc_paper``, the faithful RPTC of the paper (automatic bounds);
    computed torque with integral action and PD + gravity with inertia-scaled gains as
    references. Scenario: a sinusoid inside the joint limits fitted into
    :data:`DEFAULT_EFFORT_FRACTION` of the effort and velocity limits on the nominal model,
    ±20 % per-link inertia perturbation of the true plant, saturation at the URDF effort limits.
    ``lock_joints`` (None: the loader's automatic locks) and ``robot_options`` (other keys of the
    robot table, e.g. ``{"repair_inertia": True}``) are passed to the robot loader.
    """
    from ..model.robot import model_stem
    from .config import config_from_dict

    name = model_stem(robot) if Path(robot).suffix else robot
    if Path(robot).is_file():  # an absolute path, so that logs and remote workers find it anywhere
        robot = str(Path(robot).resolve())
    robot_entry: Any = robot if lock_joints is None else {"name": robot, "lock_joints": list(lock_joints)}
    data = {
        "name": name,
        "description": f"default run of {name}: practical RPTC (rptc_acc), the paper's RPTC, CTC and PD+g references",
        "robot": robot_entry,
        "duration": duration,
        "t_ss": min(3.0, 0.3 * duration),
        "model": {"uncertainty": 0.2, "seed": 0},
        # margin 0.15 rad: q0 = q_d(0) + 0.1 rad stays inside the joint limits
        "trajectory": {"kind": "sinusoid", "effort_fraction": DEFAULT_EFFORT_FRACTION, "margin": 0.15},
        "disturbance": {"kind": "none"},
        "saturation": "auto",
        "runs": [dict(r) for r in DEFAULT_RUNS],
    }
    return config_from_dict(data, name=name, source=f"default for {robot}", robot_options=robot_options)
