"""What ``rptc-pin tune`` optimises: a metric per sample, an aggregate over the samples, and the
feasibility constraints a trial must meet.

An objective is ``METRIC:AGGREGATE`` (e.g. ``itae:q90``). The metric is read from a sweep
record (:mod:`rptc_pin.sweeps.worker`, the numbers of :mod:`rptc_pin.analysis.metrics`), one number per
sample; the aggregate reduces the S samples of a trial to one number. The default,
:data:`DEFAULT_OBJECTIVE` = ``itae:q90``, is the 90 % quantile over the samples of
ITAE = Σ_i ∫ t·|e_i| dt: the time weight makes the error late in the run cost most (steady-state
error, slow convergence) and the error of the transient that every law has from a random start
cost little; the quantile judges the gains by their bad starts without letting the single worst
sample decide, as ``worst`` does.

Constraints are not mixed into the objective (:func:`constraints`): a trial is feasible when
every value is ≤ 0, and the samplers compare infeasible trials by how much they violate them:

* ``failed``: samples that diverged or were lost (:func:`rptc_pin.analysis.metrics.run_verdict`);
* ``saturation``: mean over the samples of the fraction of time a torque was clipped, minus
  :data:`MAX_SATURATION` (the target of :data:`rptc_pin.analysis.metrics.TARGET`);
* ``limits``: fraction of the samples that left a joint-position or velocity limit.

A trial whose parameters break the law's own rules gets ``invalid`` = 1 (and no simulation).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..analysis.metrics import TARGET
from ..errors import ConfigError

__all__ = [
    "AGGREGATES",
    "CONSTRAINTS",
    "DEFAULT_OBJECTIVE",
    "MAX_SATURATION",
    "METRICS",
    "Metric",
    "Objective",
    "constraints",
    "invalid_constraints",
    "parse_objective",
]


class Metric(NamedTuple):
    """One number per sample from its record; None when it has none (a diverged run)."""

    of: Callable[[dict[str, Any]], float | None]
    direction: str  # "minimize" or "maximize"
    unit: str
    text: str


def _sum(key: str) -> Callable[[dict[str, Any]], float | None]:
    def of(rec: dict[str, Any]) -> float | None:
        x = rec.get(key)
        return None if x is None else float(np.sum(x))

    return of


def _max(key: str) -> Callable[[dict[str, Any]], float | None]:
    def of(rec: dict[str, Any]) -> float | None:
        x = rec.get(key)
        return None if not x else float(np.max(x))

    return of


def _energy(rec: dict[str, Any]) -> float | None:
    x = rec.get("energy")
    return None if x is None else float(x)


def _settled(rec: dict[str, Any]) -> float | None:
    by = (rec.get("settled_by_Tc") or {}).get("0.001")
    return None if by is None else float(bool(by))


def _settling(rec: dict[str, Any]) -> float | None:
    ts = (rec.get("settling_time") or {}).get("0.001")
    return None if ts is None else float(ts)


#: The metrics an objective can name (per sample; joints summed or their worst taken).
METRICS: dict[str, Metric] = {
    "itae": Metric(_sum("itae"), "minimize", "rad·s²", "Σ_i ∫ t|e_i| dt over the run"),
    "iae": Metric(_sum("iae"), "minimize", "rad·s", "Σ_i ∫ |e_i| dt over the run"),
    "ise": Metric(_sum("ise"), "minimize", "rad²·s", "Σ_i ∫ e_i² dt over the run"),
    "rms_ss": Metric(_max("rms_error_ss"), "minimize", "rad", "max_i RMS e_i over [t_ss, T]"),
    "max_ss": Metric(_max("max_abs_error_ss"), "minimize", "rad", "max_i max |e_i| over [t_ss, T]"),
    "settling": Metric(_settling, "minimize", "s", "time after which max_i |e_i| < 1e-3 rad (None: never)"),
    "settled": Metric(_settled, "maximize", "-", "1 if max_i |e_i| < 1e-3 rad from Tc on, else 0 (laws with a Tc)"),
    "energy": Metric(_energy, "minimize", "N²·m²·s", "∫ ‖u‖² dt over the run"),
    "chatter": Metric(_sum("torque_tv_rate_ss"), "minimize", "N·m/s", "Σ_i total variation of u_i per s, [t_ss, T]"),
}  # fmt: skip

#: The aggregates over samples: mean, median, ``qNN`` (the NN % quantile, towards the bad side
#: for a maximised metric: q90 of a maximised metric is its 10 % quantile), worst.
AGGREGATES = ("mean", "median", "worst", "qNN")

DEFAULT_OBJECTIVE = "itae:q90"
#: Largest mean fraction of the time a feasible trial's torques are clipped.
MAX_SATURATION = TARGET["saturation_fraction"]
#: The names of :func:`constraints`' values, in order.
CONSTRAINTS = ("invalid", "failed", "saturation", "limits")


class Objective(NamedTuple):
    """``METRIC:AGGREGATE``; ``quantile`` in (0, 100) for ``qNN``."""

    name: str
    metric: str
    aggregate: str
    quantile: float | None = None

    @property
    def direction(self) -> str:
        return METRICS[self.metric].direction

    def value(self, records: Sequence[dict[str, Any]]) -> float | None:
        """The aggregate of the metric over ``records`` that have it; None if none has."""
        xs = [x for x in (METRICS[self.metric].of(r) for r in records) if x is not None and math.isfinite(x)]
        if not xs:
            return None
        arr = np.asarray(xs, dtype=float)
        bad_high = self.direction == "minimize"
        if self.aggregate == "mean":
            return float(arr.mean())
        if self.aggregate == "median":
            return float(np.median(arr))
        if self.aggregate == "worst":
            return float(arr.max() if bad_high else arr.min())
        q = self.quantile if bad_high else 100.0 - self.quantile  # type: ignore[operator]
        return float(np.percentile(arr, q))


def parse_objective(text: str | None) -> Objective:
    """``"METRIC[:AGGREGATE]"`` (aggregate default ``q90``) → :class:`Objective`.

    Raises:
        ConfigError: an unknown metric or aggregate.
    """
    text = DEFAULT_OBJECTIVE if text is None else text.strip()
    metric, _, agg = text.partition(":")
    agg = agg or "q90"
    if metric not in METRICS:
        raise ConfigError(f"unknown objective metric {metric!r} (known: {', '.join(METRICS)})")
    quantile = None
    if agg.startswith("q") and agg not in ("mean", "median", "worst"):
        try:
            quantile = float(agg[1:])
        except ValueError:
            quantile = None
        if quantile is None or not 0 < quantile < 100:
            raise ConfigError(f"objective {text!r}: a quantile aggregate is qNN with 0 < NN < 100, e.g. q90")
    elif agg not in ("mean", "median", "worst"):
        raise ConfigError(f"objective {text!r}: unknown aggregate {agg!r} (known: mean, median, worst, qNN)")
    return Objective(f"{metric}:{agg}", metric, agg, quantile)


def _failed(rec: dict[str, Any]) -> bool:
    verdict = rec.get("verdict")
    return bool(rec.get("diverged") or (isinstance(verdict, dict) and verdict.get("failed")))


def _left_limits(rec: dict[str, Any]) -> bool:
    lim = rec.get("limits") or {}
    return any((lim.get(k) or {}).get("count") for k in ("position", "velocity"))


def constraints(records: Sequence[dict[str, Any]]) -> list[float]:
    """The constraint values of a trial from its samples' records (module docstring), in the
    order of :data:`CONSTRAINTS`; feasible when all are ≤ 0."""
    n = max(len(records), 1)
    sat = float(np.mean([float(r.get("saturation_fraction") or 0.0) for r in records])) if records else 0.0
    return [
        0.0,
        float(sum(map(_failed, records))),
        sat - MAX_SATURATION,
        sum(map(_left_limits, records)) / n,
    ]


def invalid_constraints() -> list[float]:
    """The constraint values of a trial whose parameters the law rejects."""
    return [1.0, 0.0, 0.0, 0.0]
