"""The initial-error box PTTC (:mod:`rptc_pin.controllers.pttc`) can handle within the effort
limits at a predefined time Tc: the torque bound of the law from a box of initial errors
(:func:`torque_bound`), the largest such box (:func:`feasible_box`), and the ``rptc-pin feasible
ROBOT --tc T`` command that prints them (docs/predefined-time.md §5).

An analysis of the law, not the law: it reads PTTC's parameters and the bounds of its nominal
error trajectory (H0_*, H1_* of the quintic blend) and samples the model; the controller never
calls it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError

if TYPE_CHECKING:  # the law (numba) and Pinocchio load on first use: `rptc-pin --help` stays light
    import pinocchio as pin

__all__ = ["TorqueBound", "add_feasible_parser", "feasible_box", "feasible_boxes", "run_feasible", "torque_bound"]


@dataclasses.dataclass(frozen=True)
class TorqueBound:
    """Per-joint torque demand of PTTC from an initial-error box, against the effort limit.

    Attributes:
        Tc, t_s: predefined time and end of the nominal error trajectory [s].
        q_box, v_box: half-widths of the box of e(0) [rad] and ė(0) [rad/s], (n,) each.
        accel: the acceleration the law may ask per joint, max|q̈_d| + max|ë*| [rad/s²], (n,).
        demand: the torque bound per joint [N·m], (n,).
        limit: effort limit per joint [N·m], (n,).
    """

    Tc: float
    t_s: float
    q_box: np.ndarray
    v_box: np.ndarray
    accel: np.ndarray
    demand: np.ndarray
    limit: np.ndarray

    @property
    def feasible(self) -> bool:
        """Whether the demand is within the limit on every joint."""
        return bool(np.all(self.demand <= self.limit))

    def describe(self) -> str:
        """One line per joint: demand / limit."""
        rows = [
            f"  joint {i + 1}: {d:8.2f} / {lim:8.2f} N·m ({100 * d / lim:5.1f} %), accel ≤ {a:.3g} rad/s²"
            for i, (d, lim, a) in enumerate(zip(self.demand, self.limit, self.accel, strict=True))
        ]
        head = (
            f"PTTC torque demand, Tc = {self.Tc:g} s (t_s = {self.t_s:g} s), |e_i(0)| ≤ "
            f"{_fmt(self.q_box)} rad, |ė_i(0)| ≤ {_fmt(self.v_box)} rad/s: "
            + ("feasible" if self.feasible else "NOT feasible")
        )
        return "\n".join([head, *rows])


def _fmt(x: np.ndarray) -> str:
    return f"{x[0]:.4g}" if np.all(x == x[0]) else "[" + ", ".join(f"{v:.4g}" for v in x) + "]"


def _rows(model: pin.Model, lo: np.ndarray, hi: np.ndarray, samples: int, seed: int, uncertainty: float):
    """At sampled postures q_k in [lo, hi], of the heaviest corner (every body × (1 + p),
    armature fixed): |M_ij(q_k)| (S, n, n), |g_i(q_k)| (S, n) and the Coriolis coefficient
    max_u |(C(q_k, u)u)_i| over unit velocity directions u (S, n)."""
    import pinocchio as pin

    from ..model.model_pair import scale_model

    heavy = scale_model(model, 1.0 + uncertainty) if uncertainty else model
    data = heavy.createData()
    rng = np.random.default_rng(seed)
    n = model.nv
    Q = rng.uniform(lo, hi, size=(samples, n))
    Mabs = np.zeros((samples, n, n))
    grav = np.zeros((samples, n))
    cor = np.zeros((samples, n))
    dirs = np.vstack([np.eye(n), rng.normal(size=(4 * n, n))])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    zero = np.zeros(n)
    for k, q in enumerate(Q):
        M = pin.crba(heavy, data, q)
        Mabs[k] = np.abs(np.triu(M) + np.triu(M, 1).T)
        g = pin.computeGeneralizedGravity(heavy, data, q)
        grav[k] = np.abs(g)
        for u in dirs:
            cor[k] = np.maximum(cor[k], np.abs(pin.rnea(heavy, data, q, u, zero) - g))
    return Mabs, grav, cor


_ROWS_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def torque_bound(
    model: pin.Model,
    *,
    Tc: float,
    q_box: float | Sequence[float],
    v_box: float | Sequence[float] = 0.0,
    margin: float | None = None,
    ref_lower: Sequence[float] | None = None,
    ref_upper: Sequence[float] | None = None,
    ref_v: float | Sequence[float] = 0.0,
    ref_a: float | Sequence[float] = 0.0,
    d_bar: float | Sequence[float] = 0.0,
    uncertainty: float = 0.2,
    effort_limit: Sequence[float] | None = None,
    reserve: float = 0.1,
    samples: int = 500,
    seed: int = 0,
) -> TorqueBound:
    """The torque PTTC asks for from |e_i(0)| ≤ q_box_i, |ė_i(0)| ≤ v_box_i (P10).

    The law's acceleration is at most A_j = max|q̈_d,j| + q_box_j·H0''/t_s² + v_box_j·H1''/t_s
    (the feedback terms are small when ε is) and its velocity at most
    V_j = max|q̇_d,j| + q_box_j·H0'/t_s + v_box_j·H1'. The torque of the heaviest plant of the
    ±p set (which the loop ends up supplying) is then bounded per joint by

        |τ_i| ≤ (1 + reserve)·max_q (Σ_j |M_ij(q)| A_j + |g_i(q)| + κ_i(q) ‖V‖²) + d̄_i

    with the maxima sampled over ``samples`` postures of the region the motion visits (the range
    of q_d widened by |e*| ≤ q_box + H1·t_s·v_box, inside the joint limits) and κ_i the Coriolis
    coefficient over unit directions (sampled, not proven); ``reserve`` covers the feedback.

    Args:
        model: the nominal model.
        Tc, margin: as :class:`PTTCParams` (margin None: 0.2·Tc).
        q_box, v_box: half-widths of the initial-error box [rad], [rad/s], scalar or (n,).
        ref_lower, ref_upper: range of q_d over the run, (n,) [rad]; None: the joint limits
            (the whole range is then sampled).
        ref_v, ref_a: bounds of |q̇_d|, |q̈_d| of the trajectory [rad/s], [rad/s²].
        d_bar: disturbance bound [N·m]; uncertainty: p of the inertia set.
        effort_limit: (n,) [N·m]; default the model's ``effortLimit``.
    """
    from ..controllers.pttc import H0_DDOT_MAX, H0_DOT_MAX, H1_DDOT_MAX, H1_DOT_MAX, H1_MAX, PTTCParams

    n = model.nv
    t_s = PTTCParams(Tc=Tc, margin=margin).t_s
    vec = lambda x: np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()  # noqa: E731
    qb, vb, rv, ra, db = vec(q_box), vec(v_box), vec(ref_v), vec(ref_a), vec(d_bar)
    from ..design.mismatch import joint_box, model_key

    lo, hi = joint_box(model)
    reach = qb + H1_MAX * t_s * vb  # (n,) [rad]: |e*(t)| ≤ |e0| + t_s|ė0|·max|h1|
    if ref_lower is not None:
        lo = np.maximum(lo, np.asarray(ref_lower, dtype=float) - reach)
    if ref_upper is not None:
        hi = np.minimum(hi, np.asarray(ref_upper, dtype=float) + reach)
    key = (model_key(model), tuple(lo), tuple(hi), samples, seed, float(uncertainty))
    if key not in _ROWS_CACHE:
        if len(_ROWS_CACHE) > 256:
            _ROWS_CACHE.clear()
        _ROWS_CACHE[key] = _rows(model, lo, hi, samples, seed, uncertainty)
    Mabs, grav, cor = _ROWS_CACHE[key]
    A = ra + qb * H0_DDOT_MAX / t_s**2 + vb * H1_DDOT_MAX / t_s  # (n,) [rad/s²]
    V = rv + qb * H0_DOT_MAX / t_s + vb * H1_DOT_MAX  # (n,) [rad/s]
    per_q = Mabs @ A + grav + cor * float(V @ V)  # (S, n) [N·m]
    demand = (1.0 + reserve) * per_q.max(axis=0) + db  # (n,) [N·m]
    lim = vec(model.effortLimit if effort_limit is None else effort_limit)
    return TorqueBound(float(Tc), t_s, qb, vb, A, demand, lim)


def feasible_box(model: pin.Model, *, Tc: float, v_box: float = 0.0, **kw) -> float:
    """The largest half-width b [rad] of the box |e_i(0)| ≤ b (all joints) for which
    :func:`torque_bound` is within the effort limits at this Tc (bisection; 0 if none)."""
    lo, hi = 0.0, 2.0 * math.pi
    if not torque_bound(model, Tc=Tc, q_box=0.0, v_box=v_box, **kw).feasible:
        return 0.0
    if torque_bound(model, Tc=Tc, q_box=hi, v_box=v_box, **kw).feasible:
        return hi
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if torque_bound(model, Tc=Tc, q_box=mid, v_box=v_box, **kw).feasible else (lo, mid)
    return lo


def feasible_boxes(
    robot: str,
    trajectory: str = "sinusoid",
    *,
    Tcs: Sequence[float] = (0.5, 1.0, 2.0),
    v_box: float = 0.1,
    d_bar: float = 2.5,
    uncertainty: float = 0.2,
    samples: int = 300,
) -> list[tuple[float, float, TorqueBound]]:
    """For each Tc [s], the largest box |e_i(0)| ≤ b [rad] (with |ė_i(0)| ≤ v_box [rad/s]) that
    :func:`feasible_box` allows for ``robot`` (a bundled name or URDF) on the trajectory of kind
    ``trajectory`` (its range, speed and acceleration over its first 10 s), and the torque bound
    at that box: ``[(Tc, b, bound), …]``."""
    from ..model.robot import load_robot
    from ..scenario.trajectories import make_trajectory

    rob = load_robot(robot)
    q, v, a = make_trajectory({"kind": trajectory}, rob.lower, rob.upper).evaluate(np.arange(0.0, 10.0, 1e-3))
    kw = dict(
        ref_lower=q.min(0), ref_upper=q.max(0), ref_v=np.abs(v).max(0), ref_a=np.abs(a).max(0),
        d_bar=d_bar, uncertainty=uncertainty, effort_limit=rob.effort_limit, samples=samples,
    )  # fmt: skip
    out = []
    for tc in Tcs:
        b = feasible_box(rob.model, Tc=tc, v_box=v_box, **kw)
        out.append((float(tc), b, torque_bound(rob.model, Tc=tc, q_box=b, v_box=v_box, **kw)))
    return out


def add_feasible_parser(sub) -> None:
    """``rptc-pin feasible ROBOT --tc T``: the CLI's sub-parser."""
    sp = sub.add_parser(
        "feasible", help="the largest initial-error box PTTC handles within the effort limits at Tc",
        description="The largest box |e_i(0)| <= b [rad] (with |de_i(0)| <= V) whose torque bound of PTTC "
        "stays within the URDF effort limits at each predefined time Tc, and the demand per joint at it "
        "(docs/predefined-time.md).",
    )  # fmt: skip
    sp.add_argument("robot", help="bundled name (paper_2dof, ur5, panda, …) or URDF path")
    sp.add_argument(
        "--tc", type=float, action="append", required=True, metavar="T", help="predefined time Tc [s] (repeatable)"
    )
    sp.add_argument(
        "--trajectory",
        default=None,
        metavar="KIND",
        help="reference trajectory kind (default paper_exp for paper_2dof, else sinusoid)",
    )
    sp.add_argument("--v-box", type=float, default=0.1, metavar="V", help="|de_i(0)| <= V rad/s (default 0.1)")
    sp.add_argument("--d-bar", type=float, default=2.5, metavar="D", help="disturbance bound [N·m] (default 2.5)")
    sp.add_argument(
        "--uncertainty",
        type=float,
        default=0.2,
        metavar="P",
        help="the inertia set ±P the heaviest plant is drawn from (default 0.2)",
    )
    sp.add_argument("--samples", type=int, default=300, metavar="N", help="sampled postures (default 300)")
    sp.add_argument("--json", action="store_true", help="print one JSON object")  # fmt: skip


def run_feasible(args: argparse.Namespace) -> int:
    """Run ``rptc-pin feasible``: print the box and the demand per Tc."""
    for name, x, ok in (("--tc", min(args.tc), lambda x: x > 0), ("--v-box", args.v_box, lambda x: x >= 0),
                        ("--d-bar", args.d_bar, lambda x: x >= 0),
                        ("--uncertainty", args.uncertainty, lambda x: 0 <= x < 1)):  # fmt: skip
        if not (math.isfinite(x) and ok(x)):
            raise ConfigError(f"feasible: {name} out of range, got {x:g}")
    if not 1 <= args.samples <= 100_000:
        raise ConfigError(f"feasible: --samples must be in [1, 100000], got {args.samples}")
    traj = args.trajectory or ("paper_exp" if args.robot == "paper_2dof" else "sinusoid")
    rows = feasible_boxes(args.robot, traj, Tcs=args.tc, v_box=args.v_box, d_bar=args.d_bar,
                          uncertainty=args.uncertainty, samples=args.samples)  # fmt: skip
    if args.json:
        from ..util.jsonutil import dumps

        print(dumps({"robot": args.robot, "trajectory": traj, "v_box": args.v_box, "boxes": [
            {"Tc": tc, "q_box": b, "demand": tb.demand, "limit": tb.limit, "feasible": tb.feasible}
            for tc, b, tb in rows]}, indent=2))  # fmt: skip
        return 0
    for tc, b, tb in rows:
        print(f"{args.robot}: largest feasible box at Tc = {tc:g} s ({traj}): |e_i(0)| ≤ {b:.3f} rad")
        print(tb.describe())
    return 0
