"""The ``rptc-pin`` command line.

Every :class:`~rptc_pin.errors.RptcError` ends as one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Callable, Sequence

from .errors import ConfigError, RptcError, RptcWarning
from .model.load_flags import add_load_flags, load_kwargs, robot_options

__all__ = ["main"]

_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {}


def _command(name: str):
    def deco(fn):
        _COMMANDS[name] = fn
        return fn

    return deco


def _fmt_vec(v, digits: int = 4) -> str:
    return "[" + ", ".join(f"{x:.{digits}g}" for x in v) + "]"


@_command("crosscheck")
def _cmd_crosscheck(args: argparse.Namespace) -> int:
    from .scenario.crosscheck import Tolerances, crosscheck, format_table

    cfg = _resolve_config(args.target, args.duration, args)
    tol = Tolerances(model_rel=args.model_tol, q_abs=args.q_tol)
    result = crosscheck(
        cfg, states=args.states, tolerances=tol, echo=None if args.json else (lambda s: print(s, file=sys.stderr))
    )
    from .util.jsonutil import dumps

    print(dumps(result, indent=2) if args.json else format_table(result))  # strict JSON: non-finite → null
    return 0 if result["ok"] else 1


def _add_crosscheck_parser(sub) -> None:
    sp = sub.add_parser(
        "crosscheck", help="check the Pinocchio plant against MuJoCo: models and closed loops",
        description="Model check (M(q), C q̇ + g at random states) and closed-loop check (every run on both "
        "engines). Exit 0 within the tolerances, 1 when one is exceeded, 2 on an error. See docs/engines.md.",
    )  # fmt: skip
    sp.add_argument("target", help="config.toml, a bundled config or a robot (name or URDF)")
    sp.add_argument("--duration", type=float, default=None, metavar="S", help="override the duration [s]")
    sp.add_argument("--states", type=int, default=100, metavar="N", help="random states of the model check (100)")
    sp.add_argument(
        "--model-tol",
        type=float,
        default=1e-9,
        metavar="R",
        help="largest relative difference of M(q), C q̇ + g and the URDF inertias (default 1e-9)",
    )
    sp.add_argument(
        "--q-tol",
        type=float,
        default=1e-6,
        metavar="RAD",
        help="largest |q_pin − q_mujoco| over a run (default 1e-6 rad)",
    )
    sp.add_argument("--json", action="store_true", help="print one JSON object")
    add_load_flags(sp)


@_command("info")
def _cmd_info(args: argparse.Namespace) -> int:
    import numpy as np

    from .model.robot import load_robot
    from .scenario.overrides import automatic_locks

    locks = _lock_arg(args)
    robot = load_robot(args.robot, lock_joints=locks, **load_kwargs(args))
    if locks is None:  # the loader's default: every lock is automatic
        auto = robot.locked_joints
    else:
        auto = () if args.no_auto_lock else automatic_locks(args.robot, **load_kwargs(args))
    auto_locked = [j for j in robot.locked_joints if j in auto]
    given = [j for j in robot.locked_joints if j not in auto]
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
                    "units": ["m" if p else "rad" for p in robot.prismatic],  # of lower/upper; effort N or N·m
                    "format": robot.model_format,
                    "masses": robot.link_masses.tolist(),
                    "armature": robot.armature.tolist(),
                    "locked_joints": list(robot.locked_joints),
                    "auto_locked_joints": auto_locked,
                    "gravity": robot.gravity,
                    "limbs": [list(lb) for lb in robot.limbs],
                    "notices": list(robot.notices),
                },
                indent=2,
            )
        )
        return 0
    print(f"robot     {robot.name}  ({robot.urdf_path})")
    print(f"DOF       {robot.n}   gravity {robot.gravity:g} m/s² along -z")
    if auto_locked:
        print(
            f"auto-lock {len(auto_locked)} joint(s), hand/gripper by name or the bundled robot's extra "
            f"(--no-auto-lock keeps them): {', '.join(auto_locked)}"
        )
    if given:
        print(f"locked    {', '.join(given)}")
    if len(robot.limbs) > 1:
        for k, limb in enumerate(robot.limbs, start=1):
            print(f"limb {k:<4} {','.join(limb)}")
    print()
    _print_joint_table(robot)
    return 0


def _print_joint_table(robot) -> None:
    """One row per joint: range, effort and velocity limits in the joint's own units."""
    import numpy as np

    w = max(24, max(len(n) for n in robot.joint_names) + 2)
    hdr = f"{'joint':<{w}}{'unit':<5}{'lower':>9}{'upper':>9}{'effort':>10}{'vel':>9}{'mass[kg]':>10}{'armature':>10}"
    print(hdr)
    print("-" * len(hdr))
    for i, name in enumerate(robot.joint_names):
        unit = "m" if robot.prismatic[i] else "rad"
        cont = " (continuous)" if robot.continuous[i] else ""
        eff = f"{robot.effort_limit[i]:.4g}" if np.isfinite(robot.effort_limit[i]) else "no limit"
        vel = f"{robot.velocity_limit[i]:.3g}" if np.isfinite(robot.velocity_limit[i]) else "none"
        print(
            f"{name:<{w}}{unit:<5}{robot.lower[i]:>9.4g}{robot.upper[i]:>9.4g}{eff:>10}{vel:>9}"
            f"{robot.link_masses[i]:>10.4g}{robot.armature[i]:>10.4g}{cont}"
        )
    print(
        "\nlower/upper in the unit shown; effort in N·m (N for a joint in m), velocity in rad/s (m/s); mass of "
        "the body each joint moves; 'no limit': the model gives no effort limit (effort_limit in a config clips)"
    )


@_command("bounds")
def _cmd_bounds(args: argparse.Namespace) -> int:
    import time

    from .design.bounds import check_assumption, compute_bounds
    from .model.model_pair import make_model_pair, scale_model
    from .model.robot import load_robot

    robot = load_robot(args.robot, lock_joints=_lock_arg(args), **load_kwargs(args))
    t0 = time.perf_counter()
    true_model = None
    if args.true_uncertainty is not None:
        pair = make_model_pair(robot, nominal_scale=args.mass_scale, uncertainty=args.true_uncertainty, seed=args.seed)
        nominal, true_model = pair.nominal, pair.true
    elif args.mass_scale != 1.0:
        nominal = scale_model(robot.model, args.mass_scale)
    else:
        nominal = robot.model
    given = {} if args.samples is None else {"samples": args.samples}
    if args.refine is not None:
        given["refine"] = args.refine
    b = compute_bounds(
        nominal,
        lower=robot.lower,
        upper=robot.upper,
        seed=args.seed,
        uncertainty=args.uncertainty,
        margin=args.margin,
        **given,
    )
    check = None if true_model is None else check_assumption(b, true_model)
    elapsed = time.perf_counter() - t0
    if args.json:
        d = {
            "robot": robot.name,
            "mass_scale": args.mass_scale,
            **b.to_dict(),
            **({} if check is None else check.to_dict()),
            "wall_s": elapsed,
        }
        from .util.jsonutil import dumps

        print(dumps(d, indent=2))
        return 0
    print(
        f"robot {robot.name}: bounds of M⁻¹(q) over the joint limits (mass scale {args.mass_scale:g}"
        + (f", uncertainty ±{args.uncertainty:g}" if args.uncertainty else "")
        + ")"
    )
    refined = "no refinement" if args.refine == 0 else "+ local refinement"
    print(f"  samples        {b.samples} ({refined}), {elapsed:.2f} s")
    print(f"  gamma1         {b.gamma1:.6g}   = min_q λmin(M⁻¹)   at q = {_fmt_vec(b.q_gamma1)}")
    print(f"  gamma2         {b.gamma2:.6g}   = max_q λmax(M⁻¹)   at q = {_fmt_vec(b.q_gamma2)}")
    if b.margin:
        print(f"  with margin    gamma1 {b.gamma1_used:.6g}, gamma2 {b.gamma2_used:.6g} (±{b.margin:g})")
    print(f"  M0             {b.M0:.6g}   = 2/(γ1+γ2), eq. (14)  [kg·m²] · I")
    print(f"  sigma          {b.sigma:.6g}   = (γ2−γ1)/(γ1+γ2), eq. (17)")
    if b.sigma > 0.9:
        print(f"  note: σ close to 1 makes w of eq. (25) carry 1/(1−σ) = {1 / (1 - b.sigma):.0f}")
    if check is not None:
        verdict = "holds" if check.holds else "is VIOLATED"
        print(f"  true plant     max‖I − M0·M_true⁻¹‖ = {check.E_max_true:.6g}: ‖E‖ ≤ σ {verdict}")
    return 0


def _resolve_config(target: str, duration: float | None, args: argparse.Namespace | None = None):
    """A TOML path, a bundled config name (configs/NAME.toml), or a robot for the default run;
    with the ``--lock``/``--no-auto-lock``/``--set`` overrides of ``args`` applied."""
    relocked = args is not None and (getattr(args, "lock", None) or getattr(args, "no_auto_lock", False))
    with warnings.catch_warnings():
        if relocked:  # the robots as the config locks them, about to be locked otherwise: their notices are stale
            from .errors import RobotLoadWarning

            warnings.simplefilter("ignore", RobotLoadWarning)
        cfg = _resolve_target(target, duration, robot_options(args) if args is not None else None)
    if args is None:
        return cfg
    from .scenario.overrides import parse_lock_list, with_locks, with_params

    cfg = with_locks(cfg, parse_lock_list(getattr(args, "lock", None)), auto=not getattr(args, "no_auto_lock", False))
    return with_params(cfg, getattr(args, "set", None) or ())


def _resolve_target(target: str, duration: float | None, options: dict | None = None):
    """A TOML path, a bundled config name (configs/NAME.toml), or a robot for the default run;
    ``options``: the loader flags' keys, set in every robot table (:mod:`rptc_pin.model.load_flags`)."""
    from pathlib import Path

    from .scenario.config import bundled_config_dir, load_config
    from .scenario.runner import default_config
    from .util.budget import check_run_size

    path = Path(target)
    if target.endswith(".toml") or path.is_file() and path.suffix == ".toml":
        cfg = load_config(path, robot_options=options)
    else:
        bundled = bundled_config_dir() / f"{target}.toml"
        cfg = (
            load_config(bundled, robot_options=options)
            if bundled.exists()
            else default_config(target, robot_options=options)
        )
    if duration is not None:
        before, cfg = cfg, cfg.with_duration(duration)
        if cfg.t_ss != before.t_ss:
            _note(f"--duration {duration:g} moves the steady-state window from t_ss = {before.t_ss:g} s to "
                  f"{cfg.t_ss:g} s (0.3 × the duration), maybe before the controllers' Tc")  # fmt: skip
    # the least any run needs (one joint): absurd sizes fail here, before any robot or folder
    check_run_size(duration=cfg.duration, dt=cfg.dt, substeps=cfg.substeps, n=1,
                   disturbance=cfg.disturbance.kind != "none")  # fmt: skip
    return cfg


def print_summary(result: dict) -> None:
    """The metrics of every run as a table on stdout (:mod:`rptc_pin.analysis.table`: columns never run
    together); every figure of merit is :mod:`rptc_pin.analysis.metrics`' rule, the status its run_verdict."""
    from .analysis.run_table import summary_lines

    print("\n".join(summary_lines(result)))


def _mesh_kwargs(args: argparse.Namespace) -> dict:
    return {
        "package_dirs": args.package_dir or (),
        "allow_outside_meshes": args.allow_outside_meshes,
        "no_meshes": args.no_meshes,
    }


def _check_meshes(cfg, args: argparse.Namespace) -> None:
    """Build every robot's visual geometry once: its meshes are found and readable."""
    from .playback.fallback import visual_model
    from .scenario.config import load_robot_spec

    for spec in dict.fromkeys([*cfg.robots, *(r.robot for r in cfg.runs if r.robot is not None)]):
        visual_model(load_robot_spec(spec), **_mesh_kwargs(args))


_PENDING_NOTES: list[str] = []


def _note(message: str) -> None:
    """A note about what a command will do, printed once its work starts (:func:`_flush_notes`)
    or when it ends, never before an error: an error stays one line."""
    _PENDING_NOTES.append(message)


def _flush_notes() -> None:
    for message in _PENDING_NOTES:
        print(f"rptc-pin: note: {message}", file=sys.stderr)
    _PENDING_NOTES.clear()


def _compile_notice(cfg) -> None:
    """One line before the first simulation of a fresh installation, which compiles the numba
    kernels (there is no progress to show while it does, and without it a silent pause); the
    plant effects' and sensors' kernels count when ``cfg`` uses them."""
    from .plant import pinocchio
    from .util.jit import cache_is_cold

    kernels = [*pinocchio.cache_probes()]
    if any(not run.ideal for run in cfg.runs) and (cfg.plant.any_effect or not cfg.sensor.ideal):
        from .plant import effects
        from .sim import sensors

        kernels += [*effects.cache_probes(), *sensors.cache_probes()]
    if cache_is_cold(*kernels):
        print(
            "rptc-pin: first run after installing: compiling the simulator's kernels (once, about half a "
            "minute; cached for every later run)",
            file=sys.stderr,
        )


@_command("run")
def _cmd_run(args: argparse.Namespace) -> int:
    from .analysis.report import write_report
    from .scenario.overrides import with_runs
    from .scenario.run_files import claim_out_dir, clear_previous_result, default_out_note, files_line
    from .scenario.runner import run_config

    cfg = with_runs(_resolve_config(args.target, args.duration, args), args.run)
    if args.html:
        _check_meshes(cfg, args)  # before any simulation: a missing mesh costs nothing
    # one writer per folder: a second run into the same --out fails at once, a default one moves on
    with claim_out_dir(cfg.name, args.out, force=args.force) as out:
        note = default_out_note(cfg.name, args.out, out)
        if note:
            print(f"rptc-pin: {note}", file=sys.stderr)
        if args.force:
            clear_previous_result(out)  # no npz or figure of an older result beside the new metrics.json
        print(f"rptc-pin: {cfg.name}: {len(cfg.runs)} run(s) → {out}", file=sys.stderr)
        _flush_notes()
        _compile_notice(cfg)
        result = run_config(cfg, out, plots=not args.no_plots)
        write_report(result, out)
        if args.html:
            from .playback import export_html

            path = export_html(out, force=True, **_mesh_kwargs(args))
            print(f"rptc-pin: playback written to {path}", file=sys.stderr)
    print_summary(result)
    print("\n" + files_line(out))
    return 1 if any(r["diverged"] for r in result["runs"]) and args.strict else 0


@_command("play")
def _cmd_play(args: argparse.Namespace) -> int:
    from .playback import play

    play(
        args.dir,
        runs=args.run,
        speed=args.speed,
        zmq_url=args.zmq_url,
        loop=args.loop,
        open_browser=args.open,
        **_mesh_kwargs(args),
    )
    return 0


@_command("export-html")
def _cmd_export_html(args: argparse.Namespace) -> int:
    from .playback import export_html

    path = export_html(args.dir, runs=args.run, out=args.out, fps=args.fps, force=args.force, **_mesh_kwargs(args))
    print(path)
    return 0


# --------------------------------------------------------------------------- sweep


def _count(text: str) -> int:
    """An integer option that may be written as ``1e9`` (its value must be integral)."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not x.is_integer():
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}")
    return int(x)


def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``rptc-pin sweep`` to an argparse sub-parser collection; returns the sub-parser."""
    from .sweeps.plan import DEFAULT_BATCH, DEFAULT_VELOCITY_BOX, VELOCITY_BOX_RULE

    sp = subparsers.add_parser(
        "sweep", help="run one run of a config from N random initial states (process pool or Dask)"
    )
    sp.add_argument(
        "target",
        metavar="CONFIG_OR_ROBOT",
        help="config.toml, a bundled config (paper_fig11, …) or a robot (name or URDF)",
    )
    sp.add_argument("--samples", type=_count, required=True, metavar="N", help="number of initial states")
    sp.add_argument(
        "--run",
        default=None,
        metavar="LABEL",
        help="which run of the config (default the first); 'all': every run, one after the other, "
        "each into its own sub-folder DIR/<label>/",
    )
    sp.add_argument(
        "--workers",
        type=_count,
        default=None,
        metavar="W",
        help="processes of the local pool (default: all CPUs; 1 = serial in this process)",
    )
    sp.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on an existing Dask cluster, e.g. tcp://host:8786 (pip install rptc-pin[dask])",
    )
    sp.add_argument("--duration", type=float, default=None, metavar="T", help="override the duration [s]")
    sp.add_argument("--seed", type=_count, default=0, metavar="S", help="seed of the initial states (default 0)")
    sp.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="result directory (default results/<config>-sweep-<run>/, with --run all "
        "results/<config>-sweep-all/); rerun to resume",
    )
    sp.add_argument(
        "--velocity-box",
        type=float,
        default=DEFAULT_VELOCITY_BOX,
        metavar="V",
        help=f"v0 uniform in [-V, V] rad/s (default per joint {VELOCITY_BOX_RULE} of the URDF "
        "velocity limits; 0 = at rest)",
    )
    sp.add_argument(
        "--batch",
        type=_count,
        default=None,
        metavar="B",
        help=f"samples stepped together per task (default {DEFAULT_BATCH} when the controller "
        "has a batched law, e.g. rptc, else 1; results do not depend on it)",
    )
    sp.add_argument(
        "--q-box",
        type=float,
        default=None,
        metavar="B",
        help="q0 uniform in q_d(0) ± B rad, inside the joint limits (default: the whole limits)",
    )
    sp.add_argument(
        "--robot", default=None, metavar="NAME", help="which robot of a multi-robot config (default the first)"
    )
    sp.add_argument(
        "--random-plants",
        action="store_true",
        help="each sample also draws its own true plant ([model] uncertainty box), friction "
        "([plant] random_friction) and sensor-noise seed, recorded in its record",
    )
    sp.add_argument("--no-plots", action="store_true", help="skip the figures")
    add_override_options(sp)  # --lock, --no-auto-lock, --set
    add_load_flags(sp)
    return sp


@_command("sweep")
def _cmd_sweep(args: argparse.Namespace) -> int:
    """``rptc-pin sweep``: resolve the config as ``run`` does, sweep, print the verdict."""
    from pathlib import Path

    from .sweeps import store
    from .sweeps.executors import dask_executor
    from .sweeps.plan import pick_run
    from .sweeps.summary import verdict_lines
    from .sweeps.sweep import sweep
    from .util.budget import check_samples

    if args.samples < 1:
        raise ConfigError(f"samples must be an integer ≥ 1, got {args.samples}")
    check_samples(args.samples)
    cfg = _resolve_config(args.target, args.duration, args)
    if args.run == "all":  # every run, one after the other, each into DIR/<label>/
        runs = list(cfg.runs)
        base = Path(args.out) if args.out is not None else Path("results") / f"{cfg.name}-sweep-all"
        outs = [base / run.label for run in runs]
    else:
        runs = [pick_run(cfg, args.run)]
        outs = [Path(args.out) if args.out is not None else Path("results") / f"{cfg.name}-sweep-{runs[0].label}"]
    client = executor = name = None
    if args.scheduler:
        if args.workers is not None:
            print("rptc-pin: note: --workers is ignored with --scheduler (the cluster has its own)", file=sys.stderr)
        client, executor = dask_executor(args.scheduler, quiet=True)
        name = f"dask {args.scheduler}"
    _compile_notice(cfg)
    try:
        for i, (run, out) in enumerate(zip(runs, outs, strict=True)):
            try:
                result = sweep(cfg, samples=args.samples, run_label=run.label, executor=executor,
                               workers=args.workers, seed=args.seed, out_dir=out, velocity_box=args.velocity_box,
                               q_box=args.q_box, plots=not args.no_plots, executor_name=name,
                               batch=args.batch, robot=args.robot, random_plants=args.random_plants)  # fmt: skip
            except KeyboardInterrupt as exc:
                path = out / store.SAMPLES_FILE
                print(f"rptc-pin: {_interruption(exc)}; {store.count_records(path)} finished sample(s) are kept in "
                      f"'{path}': run the same command again to resume", file=sys.stderr)  # fmt: skip
                return _exit_code(exc)
            print(("\n" if i else "") + "\n".join(verdict_lines(result)))
            print(
                f"\nresults in {out}/ ({store.RESULT_FILE}, {store.SAMPLES_FILE}"
                + ("" if args.no_plots else f", {store.HIST_FILE}, {store.SCATTER_FILE}")
                + ")"
            )
    finally:
        if client is not None:
            client.close()
    return 0


def _lock_arg(args: argparse.Namespace):
    """The lock list of ``info``/``bounds``: the automatic locks (unless --no-auto-lock) plus --lock."""
    from .scenario.overrides import lock_joints, parse_lock_list

    return lock_joints(
        args.robot, None, parse_lock_list(args.lock), auto=not args.no_auto_lock, load_kwargs=load_kwargs(args)
    )


def add_override_options(sp: argparse.ArgumentParser) -> None:
    """``--lock``, ``--no-auto-lock`` and ``--set`` of ``run`` and ``sweep`` (:mod:`rptc_pin.scenario.overrides`)."""
    sp.add_argument(
        "--lock",
        default=None,
        metavar="J1,J2",
        help="joints to lock at 0, in addition to the automatic (gripper) locks",
    )
    sp.add_argument("--no-auto-lock", action="store_true", help="do not lock the gripper joints automatically")
    sp.add_argument(
        "--set",
        action="append",
        default=None,
        metavar="LABEL.KEY=VALUE",
        help="set a controller parameter of run LABEL, e.g. rptc_acc.lam=80 (repeatable)",
    )


@_command("excite")
def _cmd_excite(args: argparse.Namespace) -> int:
    from .ident.commands import run_excite

    return run_excite(args)


@_command("identify")
def _cmd_identify(args: argparse.Namespace) -> int:
    from .ident.commands import run_identify

    return run_identify(args)


@_command("predict-torque")
def _cmd_predict_torque(args: argparse.Namespace) -> int:
    from .ident.commands import run_predict

    return run_predict(args)


@_command("tune")
def _cmd_tune(args: argparse.Namespace) -> int:
    from .tune.commands import run_tune

    return run_tune(args, lambda target, duration: _resolve_config(target, duration, _load_flags_only(args)))


def _load_flags_only(args: argparse.Namespace) -> argparse.Namespace:
    """``args`` reduced to the loader's flags (:mod:`rptc_pin.model.load_flags`), for a resolver
    that applies no --lock/--set."""
    keep = ("strict_inertia", "repair_inertia", "inertia_from_geometry", "package_dir", "xacro_arg")
    return argparse.Namespace(**{k: getattr(args, k) for k in keep if hasattr(args, k)})


@_command("feasible")
def _cmd_feasible(args: argparse.Namespace) -> int:
    from .analysis.pttc_feasible import run_feasible

    return run_feasible(args)


@_command("init")
def _cmd_init(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .scenario.starter import write_starter

    path = write_starter(args.robot, Path(args.out) if args.out else None, lock_joints=_lock_arg(args))
    print(path)
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rptc-pin",
        description="Robust predefined-time tracking control on any URDF arm (Pinocchio dynamics).",
    )
    p.add_argument("--debug", action="store_true", help="print the traceback of an error too (anywhere on the line)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def robot_args(sp):
        sp.add_argument("robot", help="bundled name (paper_2dof, ur3, ur5, ur10, panda) or URDF path")
        sp.add_argument(
            "--lock",
            default=None,
            metavar="J1,J2",
            help="joints to lock at 0, in addition to the automatic (gripper) locks",
        )
        sp.add_argument("--no-auto-lock", action="store_true", help="do not lock the gripper joints automatically")
        add_load_flags(sp)

    def mesh_args(sp):
        sp.add_argument(
            "--package-dir",
            action="append",
            default=None,
            metavar="DIR",
            help="a folder holding packages for package://NAME mesh URIs (DIR/NAME; repeatable)",
        )
        sp.add_argument(
            "--allow-outside-meshes",
            action="store_true",
            help="let playback read mesh files outside the robot's package roots",
        )
        sp.add_argument(
            "--no-meshes",
            action="store_true",
            help="draw the robots from their kinematics (capsules between the joints), reading no mesh",
        )

    sp = sub.add_parser("info", help="DOF, joints, limits, masses, armature of a robot")
    robot_args(sp)
    sp.add_argument("--json", action="store_true", help="print one JSON object")

    sp = sub.add_parser("bounds", help="sample the bounds γ1, γ2 of M⁻¹ and M0, σ of eqs. (14)-(17)")
    robot_args(sp)
    sp.add_argument(
        "--samples", type=int, default=None, help="uniform postures (default: rptc_pin.design.bounds.DEFAULT_SAMPLES)"
    )
    sp.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    sp.add_argument(
        "--mass-scale",
        type=float,
        default=1.0,
        metavar="F",
        help="scale every link's mass and inertia by F first (0.8: the paper's nominal model)",
    )
    sp.add_argument(
        "--uncertainty", type=float, default=0.0, metavar="P", help="bound over all models with links scaled within ±P"
    )
    sp.add_argument("--margin", type=float, default=0.0, help="relative safety margin on the bounds")
    sp.add_argument(
        "--refine",
        type=int,
        default=None,
        metavar="K",
        help="refine each extreme from its K worst samples (default 6; 0: no refinement, much faster on long chains)",
    )
    sp.add_argument(
        "--true-uncertainty",
        type=float,
        default=None,
        metavar="P",
        help="also check ‖I − M0·M_true⁻¹‖ ≤ σ on a true plant perturbed by ±P (seeded)",
    )
    sp.add_argument("--json", action="store_true", help="print one JSON object")

    _add_crosscheck_parser(sub)

    sp = sub.add_parser("run", help="run a config (TOML path or bundled name) or the default run of a robot")
    sp.add_argument("target", help="config.toml, a bundled config (paper_fig2_5, …) or a robot (name or URDF)")
    sp.add_argument("--out", default=None, help="result directory (default results/<config name>/)")
    sp.add_argument("--force", action="store_true", help="allow writing into a non-empty --out")
    sp.add_argument("--no-plots", action="store_true", help="skip the figures")
    sp.add_argument("--duration", type=float, default=None, metavar="T", help="override the duration [s]")
    sp.add_argument("--html", action="store_true", help="also write DIR/playback.html (meshcat animation)")
    sp.add_argument("--strict", action="store_true", help="exit 1 when a run diverged")
    add_load_flags(sp, package_dir=False)
    sp.add_argument(
        "--run",
        action="append",
        default=None,
        metavar="LABEL",
        help="run only the run(s) labelled LABEL (repeatable; 'all': every run, the default)",
    )
    mesh_args(sp)
    add_override_options(sp)

    sp = sub.add_parser("init", help="write a commented starter config (TOML) for a robot")
    sp.add_argument("robot", help="bundled name or URDF path")
    sp.add_argument(
        "--out", default=None, metavar="FILE", help="the file to write (default ./<robot>.toml; never overwritten)"
    )
    sp.add_argument(
        "--lock",
        default=None,
        metavar="J1,J2",
        help="joints to lock at 0, in addition to the automatic (gripper) locks",
    )
    sp.add_argument("--no-auto-lock", action="store_true", help="do not lock the gripper joints automatically")

    sp = sub.add_parser("play", help="play a result live in meshcat")
    sp.add_argument("dir", help="result directory")
    sp.add_argument("--run", action="append", default=None, metavar="LABEL", help="run(s) to show (default all)")
    sp.add_argument("--speed", type=float, default=1.0, help="playback speed factor")
    sp.add_argument("--zmq-url", default=None, help="connect to a running meshcat-server")
    sp.add_argument("--loop", action="store_true", help="replay until interrupted")
    sp.add_argument("--open", action="store_true", help="open the viewer in a browser")
    mesh_args(sp)

    sp = sub.add_parser("export-html", help="write DIR/playback.html, a self-contained meshcat animation")
    sp.add_argument("dir", help="result directory")
    sp.add_argument("--run", action="append", default=None, metavar="LABEL", help="run(s) to include")
    sp.add_argument("--out", default=None, help="output file (default DIR/playback.html)")
    sp.add_argument("--fps", type=int, default=30, help="animation frames per second")
    sp.add_argument("--force", action="store_true", help="replace an existing --out file")
    mesh_args(sp)

    add_sweep_parser(sub)
    from .ident.commands import add_parsers as add_identification_parsers

    add_identification_parsers(sub)  # excite, identify, predict-torque (rptc_pin/ident/commands.py)
    from .tune.commands import add_tune_parser

    add_load_flags(add_tune_parser(sub))
    from .analysis.pttc_feasible import add_feasible_parser

    add_feasible_parser(sub)
    return p


def _show_warning(message, category, filename, lineno, file=None, line=None, _default=warnings.showwarning):
    """rptc-pin's own notices as one line on stderr; any other warning as Python prints it."""
    if issubclass(category, RptcWarning):
        print(f"rptc-pin: warning: {message}", file=sys.stderr if file is None else file)
    else:
        _default(message, category, filename, lineno, file, line)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread like Ctrl-C's KeyboardInterrupt, so that every
    command stops the same way: what completed is kept, workers and servers are stopped, one
    line is printed, and the exit code is 128 + the signal number (143, 129; Ctrl-C: 130)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _on_signal(signum, frame) -> None:
    import signal

    for sig in (signal.SIGTERM, signal.SIGHUP):  # one is enough: the clean-up must not be cut short
        signal.signal(sig, signal.SIG_IGN)
    raise Terminated(signum)


def _install_signal_handlers() -> dict:
    """SIGTERM and SIGHUP raise :class:`Terminated` (where they have their default action);
    returns the previous handlers, which ``main`` puts back when it returns."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    old = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) is signal.SIG_DFL:
            old[sig] = signal.signal(sig, _on_signal)
    return old


def _interruption(exc: BaseException) -> str:
    """How a command was stopped, in words: "interrupted" (Ctrl-C) or "terminated by SIGTERM"."""
    if isinstance(exc, Terminated):
        import signal

        return f"terminated by {signal.Signals(exc.signum).name}"
    return "interrupted"


def _exit_code(exc: BaseException) -> int:
    return 128 + exc.signum if isinstance(exc, Terminated) else 130


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rptc-pin`` console script.

    Exit codes: 0 success, 1 ``run --strict`` with a diverged run, 2 an error (one line on
    stderr), 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP.
    """
    warnings.showwarning = _show_warning
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # anywhere on the line: before or after the command
    argv = [a for a in argv if a != "--debug"]
    previous = _install_signal_handlers()
    try:
        # inside the handlers: the heavy modules (numba, Pinocchio) load there (a Ctrl-C there too)
        args = _parser().parse_args(argv)
        import matplotlib

        matplotlib.use("Agg")  # the CLI only writes figures to files
        rc = _COMMANDS[args.command](args)
        if rc in (0, 1):  # a command that stopped on a signal ends with its own line
            _flush_notes()
        return rc
    except RptcError as exc:
        _PENDING_NOTES.clear()
        if debug:
            import traceback

            traceback.print_exc()
        print(f"rptc-pin: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        _PENDING_NOTES.clear()
        print(f"rptc-pin: {_interruption(exc)}", file=sys.stderr)
        return _exit_code(exc)
    except BrokenPipeError:
        return 0
    finally:
        _PENDING_NOTES.clear()  # a note is about this command only
        import signal

        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
