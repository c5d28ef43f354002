"""The ``excite``, ``identify`` and ``predict-torque`` commands: their parsers and handlers."""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_parsers", "run_excite", "run_identify", "run_predict"]


def add_parsers(sub) -> None:
    """Add the three sub-parsers to the CLI's subparsers."""
    from . import DEFAULT_CUTOFF, DEFAULT_TOPIC  # the parser is built for every command: nothing heavy here

    sp = sub.add_parser(
        "excite",
        help="an excitation trajectory (CSV) that makes identification well conditioned",
        description="A finite Fourier series inside the position, velocity, acceleration and "
        "(nominal) effort limits, at rest at both ends, with the smallest condition number of the "
        'base regressor found. The CSV is also a trajectory: [trajectory] kind = "file".',
    )
    sp.add_argument("robot", help="bundled name or URDF path")
    sp.add_argument("--out", required=True, metavar="CSV", help="the trajectory file to write")
    sp.add_argument("--duration", type=float, default=20.0, metavar="T", help="[s], whole periods (default 20)")
    sp.add_argument("--harmonics", type=int, default=5, metavar="K", help="harmonics per joint (default 5)")
    sp.add_argument("--base-frequency", type=float, default=0.1, metavar="F", help="f_0 [Hz] (default 0.1)")
    sp.add_argument(
        "--acceleration-limit",
        type=float,
        default=None,
        metavar="A",
        help="|q̈| bound [rad/s²] (URDFs give none; default rptc_pin.ident.excitation.DEFAULT_ACCELERATION)",
    )
    sp.add_argument("--rate", type=float, default=1000.0, metavar="HZ", help="samples per second (default 1000)")
    sp.add_argument(
        "--evaluations",
        type=int,
        default=None,
        metavar="N",
        help="candidates tried (default rptc_pin.ident.excitation.DEFAULT_EVALUATIONS)",
    )
    sp.add_argument("--seed", type=int, default=0, help="search seed (default 0)")

    sp = sub.add_parser(
        "identify",
        help="the nominal model and its uncertainty from logs (CSV, ROS 2 bag, npz)",
        description="Writes DIR/identified.urdf (+ .srdf: armature), identified.toml (a config "
        "that runs), fit.json and report.md. See docs/identification.md.",
    )
    sp.add_argument("logs", nargs="+", metavar="LOG", help="CSV files, ROS 2 bag directories or rptc-pin npz logs")
    sp.add_argument("--robot", required=True, help="bundled name or URDF path (its kinematics)")
    sp.add_argument("--out", required=True, metavar="DIR", help="result directory")
    sp.add_argument("--validate", default=None, metavar="LOG", help="a held-out log to measure the prediction on")
    sp.add_argument("--topic", default=DEFAULT_TOPIC, help=f"JointState topic of a bag (default {DEFAULT_TOPIC})")
    sp.add_argument(
        "--cutoff",
        type=float,
        default=None,
        metavar="HZ",
        help=f"low-pass cut-off [Hz] (default {DEFAULT_CUTOFF:g})",
    )
    sp.add_argument("--models", type=int, default=20, metavar="N", help="models of the uncertainty set (default 20)")
    sp.add_argument("--seed", type=int, default=0, help="seed of the uncertainty set (default 0)")
    sp.add_argument("--no-plots", action="store_true", help="skip the figures")
    sp.add_argument("--force", action="store_true", help="allow writing into a non-empty DIR")

    sp = sub.add_parser("predict-torque", help="an identified model's effort at a log's states (CSV)")
    sp.add_argument("dir", help="an identify result directory")
    sp.add_argument("log", help="a CSV, ROS 2 bag or npz log")
    sp.add_argument("--out", required=True, metavar="CSV", help="time, effort/<joint>")
    sp.add_argument("--topic", default=DEFAULT_TOPIC, help=f"JointState topic of a bag (default {DEFAULT_TOPIC})")


def run_excite(args: argparse.Namespace) -> int:
    import numpy as np

    from ..errors import ConfigError
    from .excitation import design_excitation
    from .logs import write_csv
    from .regressor import parameter_space
    from .robots import for_identification

    periods = args.duration * args.base_frequency
    if not args.duration > 0 or abs(periods - round(periods)) > 1e-6 or round(periods) < 1:
        raise ConfigError(
            f"excite: --duration ({args.duration:g} s) must be a whole number of periods "
            f"1/f_0 = {1 / args.base_frequency:g} s (to end at rest)"
        )
    if not args.rate > 0:
        raise ConfigError(f"excite: --rate must be > 0 Hz, got {args.rate:g}")
    robot = for_identification(args.robot)
    space = parameter_space(robot.model, robot.lower, robot.upper, seed=args.seed)
    ex = design_excitation(
        space,
        robot.lower,
        robot.upper,
        velocity_limit=robot.velocity_limit,
        effort_limit=robot.effort_limit,
        **({} if args.acceleration_limit is None else {"acceleration_limit": args.acceleration_limit}),
        harmonics=args.harmonics,
        base_frequency=args.base_frequency,
        **({} if args.evaluations is None else {"evaluations": args.evaluations}),
        seed=args.seed,
    )
    t = np.arange(int(round(args.duration * args.rate)) + 1) / args.rate
    q, v, a = ex.evaluate(t)
    names = robot.joint_names
    write_csv(args.out, t, {"position": (names, q), "velocity": (names, v), "acceleration": (names, a)})
    tau = space.torque(space.prior, q, v, a)
    print(
        f"excitation of {robot.name}: {args.harmonics} harmonics of {args.base_frequency:g} Hz, "
        f"{args.duration:g} s, {len(t)} samples -> {args.out}"
    )
    print(f"condition number of the base regressor ({space.r} base parameters, unit columns): {ex.condition:.4g}")
    print(f"{'joint':<24}{'|q-q0|/range':>13}{'|v|/limit':>11}{'|a| [rad/s²]':>14}{'|tau|/limit':>13}")
    rng = robot.upper - robot.lower
    for i, nm in enumerate(names):
        vl, el = robot.velocity_limit[i], robot.effort_limit[i]
        print(
            f"{nm:<24}{np.abs(q[:, i] - ex.q0[i]).max() / rng[i]:>13.3f}"
            f"{(np.abs(v[:, i]).max() / vl if np.isfinite(vl) else float('nan')):>11.3f}"
            f"{np.abs(a[:, i]).max():>14.3g}"
            f"{(np.abs(tau[:, i]).max() / el if np.isfinite(el) else float('nan')):>13.3f}"
        )
    return 0


def run_identify(args: argparse.Namespace) -> int:
    from .identify import identify, write_identified
    from .robots import for_identification

    robot = for_identification(args.robot)
    ident = identify(
        args.logs,
        robot,
        validate=args.validate,
        topic=args.topic,
        **({} if args.cutoff is None else {"cutoff": args.cutoff}),
        models=args.models,
        seed=args.seed,
    )
    out = write_identified(ident, args.out, force=args.force, figures=not args.no_plots)
    for note in ident.notes:
        print(f"rptc-pin: note: {note}", file=sys.stderr)
    f = ident.fit
    e = ident.errors(ident.states)
    print(
        f"identified {robot.name} from {len(args.logs)} log(s), {f.samples} samples: "
        f"{f.space.r} base parameters, condition number {f.condition:.4g}"
    )
    print(
        f"  relative RMS effort error: identified {100 * e['relative_rms']:.3g} %, "
        f"URDF {100 * e['urdf_relative_rms']:.3g} %"
    )
    if ident.validation is not None:
        h = ident.errors(ident.validation)
        print(
            f"  held out ({args.validate}): identified {100 * h['relative_rms']:.3g} %, "
            f"URDF {100 * h['urdf_relative_rms']:.3g} %"
        )
    b = ident.bounds
    print(
        f"  uncertainty: M(q) of {len(f.models)} consistent models within ±{ident.uncertainty:.3g}; over the set "
        f"γ1 = {b.gamma1:.4g}, γ2 = {b.gamma2:.4g} (σ = {b.sigma:.4g}), rptc_acc σ = {b.mismatch_sigma:.4g}"
    )
    print(f"  wrote {out}/identified.urdf, identified.srdf, identified.toml, fit.json, report.md")
    return 0


def run_predict(args: argparse.Namespace) -> int:
    from .identify import predict_torque
    from .logs import write_csv

    names, states, tau = predict_torque(args.dir, args.log, topic=args.topic)
    write_csv(args.out, states.t, {"effort": (names, tau)})
    print(f"predicted effort at {len(states)} samples -> {args.out}")
    return 0
