"""The ``rptc-pin tune`` command: its sub-parser and what it runs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import ConfigError

__all__ = ["add_tune_parser", "run_tune"]


def _count(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def add_tune_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``rptc-pin tune`` to an argparse sub-parser collection; returns the sub-parser."""
    from .objective import DEFAULT_OBJECTIVE, METRICS
    from .study import SAMPLERS, STUDY_FILE

    sp = subparsers.add_parser(
        "tune", help="tune a run's parameters: an Optuna study, each trial a Monte Carlo sweep",
        description="Search the parameters of one run (TPE, CMA-ES or, with several objectives, NSGA-II); each "
        "trial runs S samples through the sweep engine. The study lives in DIR/study.db (or --storage): run the "
        "same command again to resume. Writes DIR/tune.json, tuned.toml, report.md and figures. See docs/tuning.md.",
    )  # fmt: skip
    sp.add_argument("target", metavar="CONFIG_OR_ROBOT", help="config.toml, a bundled config or a robot")
    sp.add_argument("--run", default=None, metavar="LABEL", help="the run to tune (default the first)")
    sp.add_argument("--trials", type=_count, required=True, metavar="N", help="trials to have done")
    sp.add_argument("--samples", type=_count, required=True, metavar="S", help="samples per trial")
    sp.add_argument(
        "--space",
        action="append",
        default=None,
        metavar="LABEL.KEY=LO:HI[:log]",
        help="search KEY of run LABEL in [LO, HI] (log scale with :log); repeatable; replaces the "
        "law's default range and the config's [tune] table",
    )
    sp.add_argument(
        "--objective",
        action="append",
        default=None,
        metavar="METRIC[:AGG]",
        help=f"what to optimise (default {DEFAULT_OBJECTIVE}); METRIC one of {', '.join(METRICS)}; "
        "AGG mean, median, worst or qNN (quantile); repeat for a Pareto front (NSGA-II)",
    )
    sp.add_argument(
        "--sampler",
        default="auto",
        choices=SAMPLERS,
        help="auto: TPE with one objective, NSGA-II with several; cmaes: CMA-ES",
    )
    sp.add_argument(
        "--random-plants",
        action="store_true",
        help="each sample on its own true plant (inertia, friction, sensor noise) as in sweep",
    )
    sp.add_argument("--seed", type=_count, default=0, metavar="K", help="seed of samples and samplers (0)")
    sp.add_argument(
        "--storage",
        default=None,
        metavar="URL",
        help=f"an Optuna RDB URL (default sqlite:///DIR/{STUDY_FILE}), e.g. postgresql://host/db",
    )
    sp.add_argument(
        "--workers",
        type=_count,
        default=None,
        metavar="W",
        help="processes of the local pool (default all CPUs; 1 = serial)",
    )
    sp.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run the samples on a Dask cluster")
    sp.add_argument("--duration", type=float, default=None, metavar="T", help="override the duration [s]")
    sp.add_argument(
        "--q-box",
        type=float,
        default=None,
        metavar="B",
        help="q0 uniform in q_d(0) ± B rad, inside the joint limits (default: the whole limits, as sweep)",
    )
    sp.add_argument(
        "--velocity-box",
        type=float,
        default=None,
        metavar="V",
        help="v0 uniform in [-V, V] rad/s (default per joint min(1, 0.5·v_max), as sweep)",
    )
    sp.add_argument("--robot", default=None, metavar="NAME", help="which robot of a multi-robot config")
    sp.add_argument("--no-prune", action="store_true", help="evaluate every trial on all its samples")
    sp.add_argument("--no-plots", action="store_true", help="skip the figures")
    sp.add_argument(
        "--out", default=None, metavar="DIR", help="result directory (default results/<config>-tune-<run>/)"
    )
    return sp


def run_tune(args: argparse.Namespace, resolve_config) -> int:
    """Run ``rptc-pin tune``; ``resolve_config(target, duration)`` is the CLI's config resolver.
    Exit 0 with a feasible best trial, 1 without one."""
    from ..sweeps.executors import dask_executor
    from ..sweeps.plan import pick_run
    from .study import STUDY_FILE, tune

    if args.trials < 1:
        raise ConfigError(f"trials must be an integer ≥ 1, got {args.trials}")
    if args.samples < 1:
        raise ConfigError(f"samples must be an integer ≥ 1, got {args.samples}")
    cfg = resolve_config(args.target, args.duration)
    run = pick_run(cfg, args.run)
    out = Path(args.out) if args.out is not None else Path("results") / f"{cfg.name}-tune-{run.label}"
    client = executor = name = None
    if args.scheduler:
        client, executor = dask_executor(args.scheduler, quiet=True)
        name = f"dask {args.scheduler}"
    try:
        result = tune(cfg, trials=args.trials, samples=args.samples, out_dir=out, run_label=run.label,
                      robot=args.robot, space=args.space or (), objectives=args.objective,
                      random_plants=args.random_plants, seed=args.seed, storage=args.storage, executor=executor,
                      workers=args.workers, executor_name=name, sampler=args.sampler, prune=not args.no_prune,
                      q_box=args.q_box, velocity_box=args.velocity_box,
                      plots=not args.no_plots)  # fmt: skip
    except KeyboardInterrupt:
        where = args.storage or str(out / STUDY_FILE)
        print(f"rptc-pin: the trials done are kept in {where}: run the same command again to resume", file=sys.stderr)
        raise
    finally:
        if client is not None:
            client.close()
    c = result["trials"]
    print(f"{result['config']}/{result['run']} on {result['robot']}: {c['complete']} complete, {c['pruned']} pruned, "
          f"{c['infeasible']} infeasible trials; objective {result['objective']}")  # fmt: skip
    if result["best_params"] is None:
        print("no feasible trial: nothing tuned (see report.md)")
        print(f"held-out ({result['heldout_samples']} samples): shipped {result['default_heldout_value']}")
        return 1
    print("best: " + ", ".join(f"{k} = {v:.6g}" for k, v in result["best_params"].items()))
    print(f"train {result['train_value']}; held-out ({result['heldout_samples']} samples): tuned "
          f"{result['heldout_value']}, shipped {result['default_heldout_value']}")  # fmt: skip
    print(f"\nresults in {out}/ (tune.json, tuned.toml, report.md, figures)")
    return 0
