"""Planning a sweep: which run and robot, the initial states, the tasks and their chunks.

Sample i's initial state depends on (seed, i) alone: q0 is uniform in the robot's joint limits
and v0 uniform in the velocity box [−v_box, v_box] [rad/s], both drawn from
``numpy.random.default_rng([seed, i])`` (q0 first, so a sweep with ``v_box = 0`` starts from the
same postures as one with a velocity box). That makes a sweep reproducible on any executor and
resumable.

Nothing here imports the simulator: the CLI reads the defaults from this module to build its
parser.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..errors import ConfigError
from ..scenario.config import Config, RobotSpec, RunSpec

if TYPE_CHECKING:
    from ..scenario.runner import Scenario

__all__ = [
    "DEFAULT_BATCH",
    "DEFAULT_VELOCITY_BOX",
    "MAX_SAMPLES",
    "SweepTask",
    "chunk_size",
    "chunks",
    "config_digest",
    "built_digest",
    "fingerprint",
    "has_batch_law",
    "make_tasks",
    "pick_robot",
    "pick_run",
    "sample_state",
    "default_velocity_box",
    "velocity_box_of",
]

#: The default initial-velocity box (``velocity_box=None``): per joint the half-width
#: min(VELOCITY_BOX_CAP, VELOCITY_BOX_FRACTION · v_max) [rad/s], so that no sample starts beyond
#: (or at) a joint's URDF velocity limit v_max; VELOCITY_BOX_CAP where the URDF gives none.
DEFAULT_VELOCITY_BOX = None
VELOCITY_BOX_CAP = 1.0  # [rad/s]
VELOCITY_BOX_FRACTION = 0.5
#: sweep_meta.json["velocity_box_rule"] of the default box.
VELOCITY_BOX_RULE = f"min({VELOCITY_BOX_CAP:g}, {VELOCITY_BOX_FRACTION:g}·v_max) per joint"
#: Samples per task by default when the run's controller has a batched law (see ``sweep``).
DEFAULT_BATCH = 64
#: The most samples one sweep takes: its records and summary are held in memory (≈ 2 kB each).
MAX_SAMPLES = 10_000_000


def sample_state(
    seed: int,
    index: int,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity_box: float | Sequence[float],
) -> tuple[np.ndarray, np.ndarray]:
    """Initial state of sample ``index``: a function of (seed, index) alone.

    Args:
        seed: sweep seed, integer ≥ 0.
        index: sample index, integer ≥ 0.
        lower, upper: joint limits, (n,) [rad].
        velocity_box: half-width of the velocity box, scalar or (n,) [rad/s]; 0 gives v0 = 0.

    Returns:
        q0 ~ U[lower, upper], (n,) [rad], and v0 ~ U[−v_box, v_box], (n,) [rad/s].
    """
    rng = np.random.default_rng([int(seed), int(index)])
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    q0 = rng.uniform(lower, upper)  # (n,) [rad]
    v0 = np.asarray(velocity_box, dtype=float) * rng.uniform(-1.0, 1.0, lower.shape) + 0.0  # (n,); +0.0: no −0.0
    return q0, v0


class SweepTask(NamedTuple):
    """One sample, as sent to a worker.

    ``scenario`` is the scenario the parent built once for the whole sweep (robot, model pair,
    sampled bounds, …; Pinocchio models pickle exactly, ~0.1 MB for Panda, sent once per chunk):
    a worker then loads no URDF and samples no bounds, and a remote worker needs no URDF on its
    disk. Without it (None) the worker builds the scenario from ``cfg`` and ``robot`` itself, once
    per ``key``.
    """

    cfg: Config
    robot: RobotSpec
    run_label: str
    index: int
    q0: tuple[float, ...]  # (n,) [rad]
    v0: tuple[float, ...]  # (n,) [rad/s]
    key: str  # digest of what the scenario depends on: the worker's cache key
    scenario: Scenario | None = None
    plant_seed: int | None = None  # --random-plants: the sample's plant is draw_plant(…, (plant_seed, index))
    memo: tuple = ()  # the parent's automatic controller estimates (mismatch.export_cache), one per chunk


def _digest(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


def scenario_key(cfg: Config, spec: RobotSpec) -> str:
    """Digest of what a scenario depends on (a worker's cache key)."""
    d = cfg.to_dict()
    keys = ("model", "bounds", "trajectory", "disturbance", "saturation", "plant")
    return _digest({"robot": spec.to_dict(), **{k: d[k] for k in keys}})


def config_digest(cfg: Config) -> str:
    """What the results depend on: the whole config except where it was read from. Keys whose
    value is None (not given) are left out, so a new optional config key does not invalidate
    the sweeps already on disk."""
    d = _drop_none(cfg.to_dict())
    d.pop("source", None)
    return _digest(d)


def _file_digest(path: Any) -> str | None:
    """sha256 of a file's bytes (None: no file, or unreadable: then its absence is what is hashed)."""
    if path is None:
        return None
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _model_digest(model: Any) -> str:
    """sha256 of what the dynamics depend on in a Pinocchio model: every body's mass, COM and
    inertia, every joint's placement, the limits, armature, damping and friction."""
    h = hashlib.sha256()
    for inertia in model.inertias:
        h.update(np.array([inertia.mass, *inertia.lever, *np.asarray(inertia.inertia).ravel()]).tobytes())
    for placement in model.jointPlacements:
        h.update(np.asarray(placement.homogeneous).tobytes())
    for attr in ("lowerPositionLimit", "upperPositionLimit", "effortLimit", "velocityLimit", "armature",
                 "damping", "friction"):  # fmt: skip
        h.update(np.asarray(getattr(model, attr, ()), dtype=float).tobytes())
    h.update(np.asarray(model.gravity.linear).tobytes())
    return h.hexdigest()


def _plugin_file(controller: str) -> str | None:
    """The source file a plug-in controller spec names (``path.py:Class`` or ``module:Class``)."""
    if ":" not in controller:
        return None
    where = controller.rsplit(":", 1)[0]
    if where.endswith(".py"):
        return where
    import importlib.util

    try:
        found = importlib.util.find_spec(where)
    except (ImportError, ValueError):
        return None
    return None if found is None else found.origin


def built_digest(robot: Any, run: RunSpec) -> str:
    """What a sweep's samples were built from, by content (not by the config's text): the URDF,
    SRDF and plug-in files' bytes and the loaded model. Editing a mass in the URDF between an
    interrupted sweep and its rerun changes it, so the rerun does not resume on another robot."""
    return _digest({
        "urdf": _file_digest(getattr(robot, "urdf_path", None)),
        "srdf": _file_digest(getattr(robot, "srdf_path", None)),
        "plugin": _file_digest(_plugin_file(run.controller)),
        "model": _model_digest(robot.model),
    })  # fmt: skip


def fingerprint(
    cfg: Config,
    run: RunSpec,
    spec: RobotSpec,
    seed: int,
    velocity_box: Any,
    q_box: Any = None,
    random_plants: bool = False,
    built: str | None = None,
) -> str:
    """The identity of a sweep's samples: config digest, run, robot and seed (and the boxes the
    initial states are drawn in, which move every q0 and v0), and ``built``
    (:func:`built_digest`: the files and the model they were built from). Written into
    sweep_meta.json and every record; resuming keeps only the records with the same fingerprint."""
    data = {"config": config_digest(cfg), "run": run.label, "robot": spec.to_dict(), "seed": seed,
            "velocity_box": velocity_box, "built": built}  # fmt: skip
    if q_box is not None:
        data["q_box"] = q_box
    if random_plants:  # every sample on its own true plant (rptc_pin.plant.draw)
        data["random_plants"] = True
    return _digest(data)


def _drop_none(x):
    if isinstance(x, dict):
        return {k: _drop_none(v) for k, v in x.items() if v is not None}
    if isinstance(x, (list, tuple)):
        return [_drop_none(v) for v in x]
    return x


def make_tasks(
    cfg: Config,
    run: RunSpec,
    spec: RobotSpec,
    indices: Iterable[int],
    *,
    seed: int,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity_box: float | Sequence[float],
    scenario: Scenario | None = None,
    random_plants: bool = False,
    memo: tuple = (),
) -> list[SweepTask]:
    """The tasks of the given sample indices (initial states from :func:`sample_state`), each
    carrying ``scenario`` when given (``build_scenario(cfg, spec)``, see :class:`SweepTask`) and,
    with ``random_plants``, the seed its own true plant is drawn from, and ``memo``, the automatic
    controller estimates the parent already made (:func:`rptc_pin.design.mismatch.export_cache`)."""
    key = scenario_key(cfg, spec)
    tasks = []
    for i in indices:
        q0, v0 = sample_state(seed, i, lower, upper, velocity_box)
        tasks.append(
            SweepTask(
                cfg,
                spec,
                run.label,
                int(i),
                tuple(q0.tolist()),
                tuple(v0.tolist()),
                key,
                scenario,
                seed if random_plants else None,
                memo,
            )
        )
    return tasks


def pick_run(cfg: Config, run_label: str | None) -> RunSpec:
    """The run labelled ``run_label`` (default the first)."""
    if run_label is None:
        return cfg.runs[0]
    for r in cfg.runs:
        if r.label == run_label:
            return r
    raise ConfigError(
        f"config {cfg.name}: no run labelled {run_label!r} (runs: {', '.join(r.label for r in cfg.runs)})"
    )


def pick_robot(cfg: Config, run: RunSpec, robot: str | None) -> RobotSpec:
    """The robot ``robot`` of ``run`` (default its first)."""
    specs = (run.robot,) if run.robot is not None else cfg.robots
    if robot is None:
        return specs[0]
    for s in specs:
        if s.name == robot or Path(s.name).stem == robot:
            return s
    raise ConfigError(f"run {run.label}: no robot {robot!r} (robots: {', '.join(s.name for s in specs)})")


def default_velocity_box(velocity_limit) -> float | list[float]:
    """The default v0 box of a robot with URDF velocity limits ``velocity_limit`` (n,) [rad/s]
    (``inf`` where none): min(VELOCITY_BOX_CAP, VELOCITY_BOX_FRACTION · v_max) per joint; one
    number when every joint gets the same."""
    vmax = np.asarray(velocity_limit, dtype=float)  # (n,) [rad/s]
    vb = np.where(np.isfinite(vmax) & (vmax > 0), np.minimum(VELOCITY_BOX_CAP, VELOCITY_BOX_FRACTION * vmax),
                  VELOCITY_BOX_CAP)  # fmt: skip
    return float(vb[0]) if vb.size and np.all(vb == vb[0]) else vb.tolist()


def velocity_box_of(velocity_box, n: int, key: str = "velocity_box", unit: str = "rad/s") -> float | list[float]:
    """A box half-width as JSON (a number or n numbers [unit]), checked (also for ``q_box``)."""
    try:
        vb = np.asarray(velocity_box, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{key} must be a number or {n} numbers [{unit}], got {velocity_box!r}") from None
    if vb.ndim > 1 or (vb.ndim == 1 and vb.shape != (n,)):
        raise ConfigError(f"{key} must be a number or {n} numbers [{unit}], got {velocity_box!r}")
    if not np.all(np.isfinite(vb)) or np.any(vb < 0):
        raise ConfigError(f"{key} must be finite and ≥ 0 [{unit}], got {velocity_box!r}")
    return float(vb) if vb.ndim == 0 else vb.tolist()


def has_batch_law(controller: str) -> bool:
    """Whether the controller ``controller`` (a registered name or a plug-in spec) has a batched
    compiled law (:meth:`~rptc_pin.controllers.base.Controller.has_batched_law`): only then do
    chunks of more than one sample run faster than single runs."""
    from ..controllers import controller_class

    try:
        cls = controller_class(controller)
    except ConfigError:
        return False
    return cls.has_batched_law()


def chunk_size(batch: int | None, controller: str, todo: int, processes: int) -> int:
    """Samples per task: ``batch`` when given; else :data:`DEFAULT_BATCH` for a controller with
    a batched law (1 otherwise), made smaller so that there are no fewer chunks than processes."""
    if batch is not None:
        return batch
    size = DEFAULT_BATCH if has_batch_law(controller) else 1
    if processes > 1 and size > 1:
        size = max(1, min(size, -(-todo // processes)))
    return size


def chunks(tasks: Sequence[SweepTask], size: int) -> list[list[SweepTask]]:
    """Consecutive chunks of ``size`` tasks (the last one may be shorter)."""
    return [list(tasks[i : i + size]) for i in range(0, len(tasks), size)]
