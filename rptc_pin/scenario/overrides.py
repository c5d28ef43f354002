"""Command-line overrides of a config: joint locks (``--lock``, ``--no-auto-lock``) and controller
parameters (``--set LABEL.KEY=VALUE``).

Both return a new :class:`~rptc_pin.scenario.config.Config` validated as a loaded one is (the same
one-line :class:`~rptc_pin.errors.ConfigError` for a bad key or value); the input is not changed.

Locks: a robot's automatic locks are the loader's (the bundled robot's extra joints, or every
joint named like a hand's or a gripper's, :func:`rptc_pin.model.robot.is_hand_joint`), or the config's
``lock_joints`` when it names them; ``--lock`` *adds* joints to those, ``--no-auto-lock`` drops
the automatic ones (``--no-auto-lock --lock J`` locks exactly J).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from typing import Any

from ..errors import ConfigError
from .config import Config, FrozenTable, RobotSpec

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "automatic_locks", "lock_joints", "parse_lock_list", "parse_set", "with_locks", "with_params", "with_runs",
]  # fmt: skip


def parse_lock_list(text: str | None) -> tuple[str, ...]:
    """``"J1,J2"`` → ``("J1", "J2")``; None or ``""`` → ``()``."""
    return tuple(x.strip() for x in (text or "").split(",") if x.strip())


def automatic_locks(robot: str, srdf: str | None = None, **load_kwargs: Any) -> tuple[str, ...]:
    """The joints the loader locks by default for ``robot`` (a bundled name or a model path);
    ``load_kwargs``: the loader's other options (:func:`rptc_pin.model.robot.load_robot`)."""
    import warnings

    from ..errors import RobotLoadWarning
    from ..model.robot import load_robot

    with warnings.catch_warnings():  # a probe: the notices are the robot's as locked, issued when it loads
        warnings.simplefilter("ignore", RobotLoadWarning)
        return tuple(load_robot(robot, srdf=srdf, **load_kwargs).locked_joints)


def lock_joints(
    robot: str,
    given: Sequence[str] | None,
    extra: Sequence[str],
    *,
    auto: bool = True,
    srdf: str | None = None,
    load_kwargs: dict[str, Any] | None = None,
) -> tuple[str, ...] | None:
    """The lock list of one robot: ``given`` (the config's ``lock_joints``) or, when it is None,
    the automatic locks (unless ``auto`` is False), plus ``extra``, without duplicates.

    Returns None (the loader's default) when nothing changes.
    """
    if not extra and auto:
        return None if given is None else tuple(given)
    kw = {k: v for k, v in (load_kwargs or {}).items() if k != "srdf"}
    base: tuple[str, ...] = tuple(given) if given is not None else (automatic_locks(robot, srdf, **kw) if auto else ())
    return tuple(dict.fromkeys((*base, *extra)))


def with_locks(cfg: Config, extra: Sequence[str] = (), *, auto: bool = True) -> Config:
    """``cfg`` with ``extra`` joints locked on every robot, and without the automatic locks if
    ``auto`` is False (joints a config names in ``lock_joints`` stay locked)."""
    if not extra and auto:
        return cfg

    def spec(s: RobotSpec) -> RobotSpec:
        locks = lock_joints(s.name, s.lock_joints, extra, auto=auto, srdf=s.srdf, load_kwargs=s.load_kwargs())
        return dataclasses.replace(s, lock_joints=locks)

    robots = tuple(spec(s) for s in cfg.robots)
    runs = tuple(r if r.robot is None else dataclasses.replace(r, robot=spec(r.robot)) for r in cfg.runs)
    return _revalidated(dataclasses.replace(cfg, robots=robots, runs=runs))


def parse_set(text: str) -> tuple[str, str, Any]:
    """``"LABEL.KEY=VALUE"`` → ``(label, key, value)``; VALUE is read as a TOML value (``50``,
    ``1.5e-3``, ``true``, ``[1, 2]``, ``"unit"``) or, if it is none, as a bare string."""
    head, sep, raw = text.partition("=")
    label, dot, key = head.strip().rpartition(".")
    if not sep or not dot or not label or not key.strip() or not raw.strip():
        raise ConfigError(f"--set needs LABEL.KEY=VALUE (e.g. rptc_acc.lam=80), got {text!r}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return label, key.strip(), value


def with_params(cfg: Config, settings: Sequence[str]) -> Config:
    """``cfg`` with each ``LABEL.KEY=VALUE`` of ``settings`` set in run LABEL's ``params``,
    validated by that controller's parameter rules."""
    if not settings:
        return cfg
    runs = {r.label: r for r in cfg.runs}
    for text in settings:
        label, key, value = parse_set(text)
        if label not in runs:
            raise ConfigError(f"--set {text}: no run labelled {label!r} (runs: {', '.join(runs)})")
        run = runs[label]
        runs[label] = dataclasses.replace(run, params=FrozenTable({**run.params, key: value}))
    return _revalidated(dataclasses.replace(cfg, runs=tuple(runs[r.label] for r in cfg.runs)))


def _revalidated(cfg: Config) -> Config:
    """Run the config loader's checks again on a changed config (DOF, parameters, lengths)."""
    from .config import check_against_robots

    check_against_robots(cfg)
    return cfg


def with_runs(cfg: Config, labels: Sequence[str] | None) -> Config:
    """The config with only the runs labelled ``labels`` (``run --run LABEL``, repeatable), in the
    config's order; None, ``()`` or ``"all"`` among them: every run.

    Raises:
        ConfigError: a label names no run of the config (the message lists the runs).
    """
    if not labels or "all" in labels:
        return cfg
    known = [r.label for r in cfg.runs]
    missing = [lab for lab in labels if lab not in known]
    if missing:
        raise ConfigError(f"config {cfg.name}: no run labelled {missing[0]!r} (runs: {', '.join(known)}, or all)")
    return dataclasses.replace(cfg, runs=tuple(r for r in cfg.runs if r.label in labels))
