"""One trial's Monte Carlo evaluation, through the sweep engine (:mod:`rptc_pin.sweeps`).

The scenario (robot, model pair, bounds, trajectory, plant effects) is built once for the whole
study; a trial only changes the run's parameters. Its samples are the sweep's: sample i starts
at :func:`rptc_pin.sweeps.plan.sample_state` ``(seed, i)`` and, with ``random_plants``, runs on
its own true plant ``draw_plant(…, (seed, i))``; the tasks, chunks, workers and executors are the
sweep's own (:func:`~rptc_pin.sweeps.plan.make_tasks`, :func:`~rptc_pin.sweeps.executors.execute`),
so a trial's records are those ``rptc-pin sweep`` writes for the same run and parameters.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import ConfigError, SimulationError
from ..scenario.config import Config, FrozenTable, RobotSpec, RunSpec, load_robot_spec
from ..sweeps.executors import execute, start_pool, stop_pool
from ..sweeps.plan import chunks, default_velocity_box, has_batch_law, make_tasks, velocity_box_of

__all__ = ["Evaluator", "with_run_params"]

#: Chunks a trial's samples are cut into at least: the steps at which a trial can be pruned.
MIN_CHUNKS = 4


def with_run_params(cfg: Config, run: RunSpec, robot_name: str, values: Mapping[str, Any]) -> tuple[Config, RunSpec]:
    """``cfg`` and ``run`` with ``values`` set in the run's parameters (also in its
    ``robot_params`` entry for ``robot_name`` when it has one, which would otherwise win)."""
    params = FrozenTable({**run.params, **values})
    robot_params = run.robot_params
    if robot_name in robot_params:
        robot_params = FrozenTable({**robot_params, robot_name: {**robot_params[robot_name], **values}})
    new = dataclasses.replace(run, params=params, robot_params=robot_params)
    runs = tuple(new if r.label == run.label else r for r in cfg.runs)
    return dataclasses.replace(cfg, runs=runs), new


class Evaluator:
    """Runs samples of one run of ``cfg`` on robot ``spec`` with given parameters.

    Args:
        cfg, run, spec: the config, the run tuned and its robot.
        seed: the samples' seed (initial states and, with ``random_plants``, plants).
        random_plants: every sample on its own true plant (:mod:`rptc_pin.plant.draw`).
        executor: any :class:`concurrent.futures.Executor` (a Dask client's); None: a process
            pool of ``workers`` processes, started here, or serially when ``workers == 1``.
        workers: size of the default pool (default ``os.cpu_count()``).
        q_box: half-width b of the q0 box around q_d(0), scalar or (n,) [rad] (q0 uniform in
            [q_d(0) − b, q_d(0) + b] ∩ joint limits); None: the whole joint limits, as a sweep.
        velocity_box: half-width of the v0 box, scalar or (n,) [rad/s]; None: the sweep's
            default, per joint min(1, 0.5·v_max).
    """

    def __init__(self, cfg: Config, run: RunSpec, spec: RobotSpec, *, seed: int, random_plants: bool = False,
                 executor: cf.Executor | None = None, workers: int | None = None, q_box=None,
                 velocity_box=None) -> None:  # fmt: skip
        from ..scenario.runner import build_scenario

        self.cfg, self.run, self.spec = cfg, run, spec
        self.seed, self.random_plants = seed, random_plants
        rob = load_robot_spec(spec)
        self.lower = np.asarray(rob.lower, dtype=float)  # (n,) [rad]
        self.upper = np.asarray(rob.upper, dtype=float)  # (n,) [rad]
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))):
            raise ConfigError(f"{rob.name}: joint limits must be finite to sample initial states")
        if velocity_box is None:
            self.velocity_box = default_velocity_box(rob.velocity_limit)  # [rad/s], the sweep's default
        else:
            self.velocity_box = velocity_box_of(velocity_box, rob.n)
        self.scenario = build_scenario(cfg, spec)
        if q_box is not None:  # the sweep's q0 box around q_d(0), inside the joint limits
            b = np.asarray(velocity_box_of(q_box, rob.n, "q_box", "rad"), dtype=float)
            q_d0 = self.scenario.trajectory.evaluate(np.zeros(1))[0][0]  # (n,) [rad]
            self.lower, self.upper = np.maximum(self.lower, q_d0 - b), np.minimum(self.upper, q_d0 + b)
        self.robot_name = self.scenario.robot.name
        self._own_pool = None
        self.executor = executor
        self.processes = 1
        if executor is None and (workers is None or workers > 1):
            self.processes = workers or os.cpu_count() or 1
            if self.processes > 1:
                pool, ready = start_pool(self.processes, run.controller)
                try:
                    for f in ready:
                        f.result()
                except BaseException as exc:
                    stop_pool(pool)
                    if isinstance(exc, cf.BrokenExecutor):
                        raise SimulationError(f"a worker process of the study could not start: {exc}") from None
                    raise
                self._own_pool = self.executor = pool
        self.batch_law = has_batch_law(run.controller)
        self.prepare({})  # once, before any trial: the law's automatic estimates (e.g. rptc_acc's bounds)

    def close(self) -> None:
        """Stop the pool started here (at once: a chunk still running is lost)."""
        if self._own_pool is not None:
            stop_pool(self._own_pool)
            self._own_pool = None

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def prepare(self, values: Mapping[str, Any]) -> tuple[Config, RunSpec, tuple]:
        """The config and run with ``values``, and the controller's automatic estimates for the
        workers (its ``memo``); the controller is built once here, so that parameters the law
        rejects raise its :class:`ConfigError` before any sample runs."""
        from ..design.mismatch import export_cache
        from ..scenario.runner import build_controller

        cfg, run = with_run_params(self.cfg, self.run, self.robot_name, values)
        build_controller(run, self.scenario)
        return cfg, run, export_cache()

    def evaluate(
        self,
        prepared: tuple[Config, RunSpec, tuple],
        indices: Sequence[int],
        on_chunk: Callable[[list[dict[str, Any]]], None] | None = None,
    ) -> list[dict[str, Any]]:
        """The records of samples ``indices`` (in index order) of the prepared run.

        ``on_chunk(records_so_far)`` is called as each chunk completes; an exception it raises
        stops the evaluation (the chunks not started are cancelled) and propagates.
        """
        cfg, run, memo = prepared
        tasks = make_tasks(cfg, run, self.spec, indices, seed=self.seed, lower=self.lower, upper=self.upper,
                           velocity_box=self.velocity_box, scenario=self.scenario, random_plants=self.random_plants,
                           memo=memo)  # fmt: skip
        parts = max(MIN_CHUNKS, 2 * self.processes) if (self.batch_law and not self.random_plants) else len(tasks)
        size = max(1, math.ceil(len(tasks) / max(1, parts)))
        done: list[dict[str, Any]] = []

        def on_done(recs: list[dict[str, Any]]) -> None:
            done.extend(recs)
            if on_chunk is not None:
                on_chunk(sorted(done, key=lambda r: r["index"]))

        try:
            execute(chunks(tasks, size), self.executor, 2 * self.processes if self._own_pool else 1024, on_done)
        except cf.BrokenExecutor as exc:
            raise SimulationError(f"a worker process died during the study ({exc}; killed, out of memory?)") from None
        return sorted(done, key=lambda r: r["index"])
