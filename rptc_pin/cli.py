"""The ``rptc-pin`` command line.

Every :class:`~rptc_pin.errors.RptcError` ends as one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence

import numpy as np

from .errors import RptcError

__all__ = ["main"]

_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {}


def _command(name: str):
    def deco(fn):
        _COMMANDS[name] = fn
        return fn

    return deco


def _fmt_vec(v, digits: int = 4) -> str:
    return "[" + ", ".join(f"{x:.{digits}g}" for x in v) + "]"


@_command("info")
def _cmd_info(args: argparse.Namespace) -> int:
    from .robot import load_robot

    robot = load_robot(args.robot, lock_joints=_lock_arg(args))
    if args.json:
        print(
            json.dumps(
                {
                    "name": robot.name,
                    "urdf": str(robot.urdf_path),
                    "dof": robot.n,
                    "joints": list(robot.joint_names),
                    "lower": robot.lower.tolist(),
                    "upper": robot.upper.tolist(),
                    "effort_limit": [None if not np.isfinite(x) else x for x in robot.effort_limit],
                    "velocity_limit": [None if not np.isfinite(x) else x for x in robot.velocity_limit],
                    "continuous": robot.continuous.tolist(),
                    "masses": robot.link_masses.tolist(),
                    "armature": robot.armature.tolist(),
                    "locked_joints": list(robot.locked_joints),
                    "gravity": robot.gravity,
                },
                indent=2,
            )
        )
        return 0
    print(f"robot     {robot.name}  ({robot.urdf_path})")
    print(f"DOF       {robot.n}   gravity {robot.gravity:g} m/s² along -z")
    if robot.locked_joints:
        print(f"locked    {', '.join(robot.locked_joints)}")
    print()
    hdr = f"{'joint':<24}{'lower':>9}{'upper':>9}{'effort':>9}{'vel':>8}{'mass[kg]':>10}{'armature':>10}"
    print(hdr)
    print("-" * len(hdr))
    for i, name in enumerate(robot.joint_names):
        cont = " (continuous)" if robot.continuous[i] else ""
        print(
            f"{name:<24}{robot.lower[i]:>9.4g}{robot.upper[i]:>9.4g}{robot.effort_limit[i]:>9.4g}"
            f"{robot.velocity_limit[i]:>8.3g}{robot.link_masses[i]:>10.4g}{robot.armature[i]:>10.4g}{cont}"
        )
    print("\nlimits in rad (m for prismatic), effort in N·m (N), velocity in rad/s, mass of the body each joint moves")
    return 0


@_command("bounds")
def _cmd_bounds(args: argparse.Namespace) -> int:
    import time

    from .bounds import compute_bounds
    from .model_pair import make_model_pair, scale_model
    from .robot import load_robot

    robot = load_robot(args.robot, lock_joints=_lock_arg(args))
    t0 = time.perf_counter()
    if args.true_uncertainty is not None:
        source = make_model_pair(
            robot, nominal_scale=args.mass_scale, uncertainty=args.true_uncertainty, seed=args.seed
        )
    elif args.mass_scale != 1.0:
        source = scale_model(robot.model, args.mass_scale)
    else:
        source = robot
    b = compute_bounds(
        source,
        lower=robot.lower,
        upper=robot.upper,
        samples=args.samples,
        seed=args.seed,
        uncertainty=args.uncertainty,
        margin=args.margin,
    )
    elapsed = time.perf_counter() - t0
    if args.json:
        d = {"robot": robot.name, "mass_scale": args.mass_scale, **b.to_dict(), "wall_s": elapsed}
        print(json.dumps(d, indent=2))
        return 0
    print(f"robot {robot.name}: bounds of M⁻¹(q) over the joint limits (mass scale {args.mass_scale:g}"
          + (f", uncertainty ±{args.uncertainty:g}" if args.uncertainty else "") + ")")
    print(f"  samples        {b.samples} (+ local refinement), {elapsed:.2f} s")
    print(f"  gamma1         {b.gamma1:.6g}   = min_q λmin(M⁻¹)   at q = {_fmt_vec(b.q_gamma1)}")
    print(f"  gamma2         {b.gamma2:.6g}   = max_q λmax(M⁻¹)   at q = {_fmt_vec(b.q_gamma2)}")
    if b.margin:
        print(f"  with margin    gamma1 {b.gamma1_used:.6g}, gamma2 {b.gamma2_used:.6g} (±{b.margin:g})")
    print(f"  M0             {b.M0:.6g}   = 2/(γ1+γ2), eq. (14)  [kg·m²] · I")
    print(f"  sigma          {b.sigma:.6g}   = (γ2−γ1)/(γ1+γ2), eq. (17)")
    if b.sigma > 0.9:
        print(f"  note: σ close to 1 makes w of eq. (25) carry 1/(1−σ) = {1 / (1 - b.sigma):.0f}")
    if b.E_max_true is not None:
        verdict = "holds" if b.assumption_holds else "is VIOLATED"
        print(f"  true plant     max‖I − M0·M_true⁻¹‖ = {b.E_max_true:.6g}: ‖E‖ ≤ σ {verdict}")
    return 0


def _lock_arg(args: argparse.Namespace):
    if getattr(args, "lock", None) is None:
        return None
    return tuple(x for x in args.lock.split(",") if x)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rptc-pin",
        description="Robust predefined-time tracking control on any URDF arm (Pinocchio dynamics).",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def robot_args(sp):
        sp.add_argument("robot", help="bundled name (paper_2dof, ur3, ur5, ur10, panda) or URDF path")
        sp.add_argument("--lock", default=None, metavar="J1,J2", help="joints to lock at 0 ('' locks none)")

    sp = sub.add_parser("info", help="DOF, joints, limits, masses, armature of a robot")
    robot_args(sp)
    sp.add_argument("--json", action="store_true", help="print one JSON object")

    sp = sub.add_parser("bounds", help="sample the bounds γ1, γ2 of M⁻¹ and M0, σ of eqs. (14)-(17)")
    robot_args(sp)
    sp.add_argument("--samples", type=int, default=20000, help="uniform postures (default 20000)")
    sp.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    sp.add_argument("--mass-scale", type=float, default=1.0, metavar="F",
                    help="scale every link's mass and inertia by F first (0.8: the paper's nominal model)")
    sp.add_argument("--uncertainty", type=float, default=0.0, metavar="P",
                    help="bound over all models with links scaled within ±P")
    sp.add_argument("--margin", type=float, default=0.0, help="relative safety margin on the bounds")
    sp.add_argument("--true-uncertainty", type=float, default=None, metavar="P",
                    help="also check ‖I − M0·M_true⁻¹‖ ≤ σ on a true plant perturbed by ±P (seeded)")
    sp.add_argument("--json", action="store_true", help="print one JSON object")

    for name, fn in _EXTRA_PARSERS:
        fn(sub)
    return p


#: Later modules register their sub-commands here: (name, add_parser(sub)).
_EXTRA_PARSERS: list[tuple[str, Callable]] = []


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rptc-pin`` console script."""
    args = _parser().parse_args(argv)
    try:
        return _COMMANDS[args.command](args)
    except RptcError as exc:
        print(f"rptc-pin: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rptc-pin: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
