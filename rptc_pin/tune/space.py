"""Search spaces of ``rptc-pin tune``: which parameters of a run are searched, and in which ranges.

A space is built in three layers, each replacing the ranges of the keys it names:

1. the law's own declaration, ``Params.tunable`` (:class:`rptc_pin.controllers.base.Params`):
   parameter → ``(low, high)`` or ``(low, high, "log")``; a plug-in declares it the same way;
2. the config's ``[tune.<label>]`` table, ``key = [low, high]`` or ``[low, high, "log"]``;
3. ``--space LABEL.KEY=LO:HI[:log]`` options.

Every searched parameter is one number (a per-joint gain takes the same value on all joints).
A range is checked here (LO < HI, LO > 0 on a log scale, a key the law's ``Params`` has); the
law's own rules (r > 1, β2·q2 < 1, …) are not: a point that breaks them is an infeasible trial
(:mod:`rptc_pin.tune.study`), not an error.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from ..errors import ConfigError
from ..scenario.config import Config, RunSpec

__all__ = ["Range", "Space", "parse_space_arg", "run_space"]


class Range(NamedTuple):
    """The range [low, high] a parameter is searched in, uniformly or on a log scale (low > 0)."""

    low: float
    high: float
    log: bool = False

    def to_list(self) -> list:
        return [self.low, self.high, "log"] if self.log else [self.low, self.high]


#: parameter name → its range, in the order the law declares them (then config, then options).
Space = dict[str, Range]


def _range(where: str, value: Any) -> Range:
    """A range from ``(low, high)`` / ``(low, high, "log")``, checked."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) not in (2, 3):
        raise ConfigError(f'{where}: a range is [low, high] or [low, high, "log"], got {value!r}')
    lo, hi = value[0], value[1]
    scale = value[2] if len(value) == 3 else "linear"
    for name, x in (("low", lo), ("high", hi)):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise ConfigError(f"{where}: {name} must be a finite number, got {x!r}")
    if scale not in ("log", "linear"):
        raise ConfigError(f'{where}: the scale must be "log" or "linear", got {scale!r}')
    if not lo < hi:
        raise ConfigError(f"{where}: low must be < high, got {lo:g} ≥ {hi:g}")
    if scale == "log" and lo <= 0:
        raise ConfigError(f"{where}: a log range needs low > 0, got {lo:g}")
    return Range(float(lo), float(hi), scale == "log")


def parse_space_arg(text: str) -> tuple[str, str, Range]:
    """``"LABEL.KEY=LO:HI[:log]"`` → ``(label, key, range)``.

    Raises:
        ConfigError: a malformed option, LO ≥ HI, or a log range with LO ≤ 0.
    """
    head, sep, raw = text.partition("=")
    label, dot, key = head.strip().rpartition(".")
    parts = raw.strip().split(":")
    if not sep or not dot or not label or not key.strip() or len(parts) not in (2, 3):
        raise ConfigError(f"--space needs LABEL.KEY=LO:HI[:log] (e.g. rptc_acc.lam=10:1000:log), got {text!r}")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(f"--space {text}: LO and HI must be numbers") from None
    if len(parts) == 3 and parts[2] != "log":
        raise ConfigError(f"--space {text}: the third field may only be 'log', got {parts[2]!r}")
    return label, key.strip(), _range(f"--space {text}", (lo, hi, *parts[2:]))


def run_space(cfg: Config, run: RunSpec, options: Sequence[str] = ()) -> Space:
    """The search space of ``run``: its law's ``tunable`` ranges, replaced by the config's
    ``[tune.<label>]`` table, then by the ``--space`` ``options`` (module docstring).

    Raises:
        ConfigError: an unknown run label in an option or in ``[tune]``, a key the law's
            ``Params`` does not have, a bad range, or nothing to tune.
    """
    from ..controllers import controller_class

    cls = controller_class(run.controller)
    fields = {f.name for f in dataclasses.fields(cls.Params)}
    labels = [r.label for r in cfg.runs]

    def known(where: str, key: str) -> None:
        if key not in fields:
            raise ConfigError(f"{where}: {cls.name} has no parameter {key!r} (parameters: {', '.join(sorted(fields))})")

    space: Space = {}
    for key, value in dict(getattr(cls.Params, "tunable", {}) or {}).items():
        known(f"{cls.name}.Params.tunable", key)
        space[key] = _range(f"{cls.name}.Params.tunable.{key}", value)
    for label, table in cfg.tune.items():
        if label not in labels:
            raise ConfigError(f"[tune.{label}]: no run labelled {label!r} (runs: {', '.join(labels)})")
        if not isinstance(table, Mapping):
            raise ConfigError(f'[tune.{label}] must be a table of key = [low, high(, "log")]')
        if label != run.label:
            continue
        for key, value in table.items():
            known(f"[tune.{label}]", key)
            space[key] = _range(f"[tune.{label}] {key}", value)
    for text in options:
        label, key, rng = parse_space_arg(text)
        if label not in labels:
            raise ConfigError(f"--space {text}: no run labelled {label!r} (runs: {', '.join(labels)})")
        if label != run.label:
            raise ConfigError(f"--space {text}: run {label!r} is not the run being tuned ({run.label!r})")
        known(f"--space {text}", key)
        space[key] = rng
    if not space:
        raise ConfigError(
            f"run {run.label} ({cls.name}): nothing to tune; its Params declare no tunable ranges: "
            f"give some with --space {run.label}.KEY=LO:HI[:log] or a [tune.{run.label}] table"
        )
    return space
