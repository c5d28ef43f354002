"""The engine cross-check: the Pinocchio true plant against its MuJoCo twin, model and closed loop.

For every robot of a config (or the default run of one robot):

(a) the model check: M(q) and C(q, q̇)q̇ + g(q) of both engines at N random states, largest
    relative difference (:func:`rptc_pin.plant.mujoco.model_differences`), plus MuJoCo's own
    reading of the URDF inertias against Pinocchio's;
(b) the closed-loop check: every run simulated on both plants with the same controller, sampling,
    saturation and disturbance; largest |q_pin − q_mujoco| [rad] and |q̇_pin − q̇_mujoco| [rad/s]
    over the samples both runs have, and the cost per control step of each engine.

A closed loop can amplify a rounding-level difference without bound (a hard sign, a saturated
chattering law): then two engines that agree to 1e-15 per step still separate, and the distance
says nothing about the models. So each run is also repeated on the Pinocchio plant from
q0 + :data:`PROBE` and the separation of those two Pinocchio runs is reported as the run's
``sensitivity``. The closed-loop tolerance is judged only on runs whose sensitivity is within it;
the others are reported as sensitive, not as failures.

The plant effects of ``[plant]`` act on both engines: viscous friction is the same −b·q̇ on both
(judged as without friction); Coulomb friction is Karnopp stick–slip on Pinocchio and MuJoCo's
soft-constraint ``frictionloss`` (:mod:`rptc_pin.plant.mujoco`), two different models, so such a
run's difference is reported (``models`` = :data:`MODELS_DIFFER`) and not judged.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..sim.log import SimLog
from .config import Config

__all__ = ["MODELS_DIFFER", "PROBE", "Tolerances", "crosscheck", "format_table"]

#: Offset added to every joint of q0 [rad] for the sensitivity run.
PROBE = 1e-12

#: A run's ``models`` when Coulomb friction is on: the engines integrate different friction models.
MODELS_DIFFER = "differ: Karnopp vs MuJoCo frictionloss"


@dataclasses.dataclass(frozen=True, kw_only=True)
class Tolerances:
    """What the cross-check accepts.

    Attributes:
        model_rel: largest relative difference of M(q) and of C q̇ + g between the engines, and
            of the two engines' readings of the URDF inertias.
        q_abs: largest |q_pin − q_mujoco| over a run [rad].
    """

    model_rel: float = 1e-9
    q_abs: float = 1e-6


def _separation(a: SimLog, b: SimLog) -> tuple[float, float]:
    """max |Δq| [rad] and max |Δq̇| [rad/s] over the samples both logs have."""
    k = min(len(a.t), len(b.t))
    if k == 0:
        return 0.0, 0.0
    return float(np.abs(a.q[:k] - b.q[:k]).max()), float(np.abs(a.v[:k] - b.v[:k]).max())


def _us_per_step(log: SimLog) -> float:
    return 1e6 * float(log.meta["sim_wall_s"]) / max(int(log.meta["steps"]), 1)


def crosscheck(cfg: Config, *, states: int = 100, tolerances: Tolerances | None = None, echo=None) -> dict[str, Any]:
    """Run the model check and the closed-loop check of every run of ``cfg`` on both engines.

    Args:
        cfg: the config (its duration is the closed-loop duration).
        states: random states of the model check, per robot.
        tolerances: what is accepted (default :class:`Tolerances`).
        echo: progress callback taking one line, or None.

    Returns:
        A JSON-friendly dict: ``mass_matrix_rel_diff``, ``bias_rel_diff`` (largest over the
        robots), ``robots`` (per robot), ``runs`` (per run: ``label``, ``models`` (``"same"`` or
        :data:`MODELS_DIFFER`), ``max_abs_q_diff``, ``max_abs_v_diff``, ``sensitivity``, costs
        per step), ``ok``.

    Raises:
        ConfigError: ``states`` < 1 or a tolerance that is not finite and > 0.
        EngineError: MuJoCo is not installed or cannot build a robot's plant.
    """
    from ..plant.mujoco import build_mujoco_plant, import_mujoco
    from .runner import build_scenario

    tol = tolerances or Tolerances()
    _check_arguments(states, tol)
    import_mujoco()
    echo = echo or (lambda s: None)
    multi = len(cfg.robots) > 1 or any(r.robot is not None for r in cfg.runs)
    robots: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    scenarios: dict[Any, Any] = {}
    for run in cfg.runs:
        for spec in (run.robot,) if run.robot is not None else cfg.robots:
            if spec not in scenarios:
                echo(f"[{spec.name}] model pair, bounds, MuJoCo plant, model check at {states} states …")
                sc = build_scenario(cfg, spec)
                plant = build_mujoco_plant(sc.robot, sc.pair.true)  # frictionless: the model check
                robots.append(_model_check(sc, plant, states))
                scenarios[spec] = (sc, plant)
            sc, plant = scenarios[spec]
            label = f"{sc.robot.name}-{run.label}" if multi else run.label
            echo(f"  {label}: Pinocchio, Pinocchio from q0 + {PROBE:g} rad, MuJoCo …")
            runs.append(_closed_loop_check(cfg, run, sc, plant, label, tol))
    model_ok = all(
        max(r["mass_matrix_rel_diff"], r["bias_rel_diff"], r["urdf_inertia_rel_diff"]) <= tol.model_rel for r in robots
    )
    return {
        "config": cfg.name,
        "duration": cfg.duration,
        "dt": cfg.dt,
        "substeps": cfg.substeps,
        "tolerances": dataclasses.asdict(tol),
        "probe": PROBE,
        "mass_matrix_rel_diff": max(r["mass_matrix_rel_diff"] for r in robots),
        "bias_rel_diff": max(r["bias_rel_diff"] for r in robots),
        "robots": robots,
        "runs": runs,
        "ok": model_ok and all(r["ok"] for r in runs),
    }


def _check_arguments(states: int, tol: Tolerances) -> None:
    if isinstance(states, bool) or int(states) != states or states < 1:
        raise ConfigError(f"crosscheck: states must be an integer ≥ 1, got {states}")
    for name, value in dataclasses.asdict(tol).items():
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"crosscheck: tolerance {name} must be finite and > 0, got {value}")


def _model_check(sc, plant, states: int) -> dict[str, Any]:
    """(a) for one robot: M(q) and C q̇ + g of both engines, and their readings of the URDF inertias."""
    from ..plant.mujoco import model_differences

    diffs = model_differences(plant, sc.pair.true, sc.robot.lower, sc.robot.upper, states=states)
    return {"robot": sc.robot.name, "dof": sc.robot.n, **diffs, "urdf_inertia_rel_diff": plant.urdf_inertia_rel_diff}


def _closed_loop_check(cfg: Config, run, sc, plant, label: str, tol: Tolerances) -> dict[str, Any]:
    """(b) for one run: on Pinocchio, on Pinocchio from q0 + PROBE (the sensitivity), on MuJoCo."""
    from ..plant.pinocchio import PinocchioPlant
    from ..sim.simulate import simulate
    from .runner import build_controller, initial_state, simulation_settings

    effects = None if run.ideal else sc.effects  # the same friction on both engines
    pin_plant = sc.pair.true if effects is None else PinocchioPlant(sc.pair.true, effects)
    mj_plant = plant if effects is None else plant.with_effects(effects)
    coulomb = effects is not None and effects.coulomb is not None and bool(np.any(effects.coulomb > 0))

    def on(true_plant, q0):  # the run's own controller, state and settings; whatever [plant] engine says
        controller, meta = build_controller(run, sc, cfg.dt)
        return simulate(true_plant, controller, sc.trajectory, q0=q0, v0=v0, meta={"label": label, **meta},
                        **simulation_settings(cfg, sc, run=run))  # fmt: skip

    q0, v0 = initial_state(run, sc)
    log_pin, log_probe, log_mj = on(pin_plant, q0), on(pin_plant, q0 + PROBE), on(mj_plant, q0)
    dq, dv = _separation(log_pin, log_mj)
    sens, _ = _separation(log_pin, log_probe)
    judged = sens <= tol.q_abs and log_pin.diverged == log_probe.diverged and not coulomb
    same_end = log_pin.diverged == log_mj.diverged
    return {
        "label": label,
        "robot": sc.robot.name,
        "controller": run.controller,
        "models": MODELS_DIFFER if coulomb else "same",
        "max_abs_q_diff": dq,
        "max_abs_v_diff": dv,
        "sensitivity": sens,
        "judged": judged,
        "ok": (not judged) or (dq <= tol.q_abs and same_end),
        "diverged_pinocchio": log_pin.diverged,
        "diverged_mujoco": log_mj.diverged,
        "saturation_fraction": float(log_pin.saturated.mean()),
        "us_per_step_pinocchio": min(_us_per_step(log_pin), _us_per_step(log_probe)),
        "us_per_step_mujoco": _us_per_step(log_mj),
    }


def format_table(result: dict[str, Any]) -> str:
    """The cross-check as a readable table (one block for the models, one for the runs)."""
    tol = result["tolerances"]
    lines = [
        f"crosscheck {result['config']}: Pinocchio vs MuJoCo, {result['duration']:g} s, dt {result['dt']:g} s, "
        f"{result['substeps']} RK4 step(s) per sample",
        "",
        f"{'robot':<14}{'dof':>4}{'states':>8}{'M rel diff':>13}{'bias rel diff':>15}{'URDF inertia':>14}",
    ]
    lines.append("-" * len(lines[-1]))
    for r in result["robots"]:
        lines.append(
            f"{r['robot']:<14}{r['dof']:>4}{r['states']:>8}{r['mass_matrix_rel_diff']:>13.2e}"
            f"{r['bias_rel_diff']:>15.2e}{r['urdf_inertia_rel_diff']:>14.2e}"
        )
    hdr = (
        f"{'run':<24}{'max|Δq|':>10}{'max|Δq̇|':>10}{'sensitiv.':>11}{'sat':>6}"
        f"{'µs/step pin':>13}{'µs/step mj':>12}  verdict"
    )
    lines += ["", hdr, "-" * len(hdr)]
    for r in result["runs"]:
        if r.get("models", "same") != "same":
            verdict = f"models {r['models']} (not judged)"
        elif not r["judged"]:
            verdict = "sensitive (not judged)"
        elif r["ok"]:
            verdict = "ok"
        elif r["diverged_pinocchio"] != r["diverged_mujoco"]:
            verdict = "EXCEEDS (only one engine diverged)"
        else:
            verdict = "EXCEEDS"
        lines.append(
            f"{r['label']:<24}{r['max_abs_q_diff']:>10.2e}{r['max_abs_v_diff']:>10.2e}{r['sensitivity']:>11.2e}"
            f"{100 * r['saturation_fraction']:>5.0f}%{r['us_per_step_pinocchio']:>13.1f}"
            f"{r['us_per_step_mujoco']:>12.1f}  {verdict}"
        )
    lines += [
        "",
        f"tolerances: model {tol['model_rel']:g} (relative), closed loop {tol['q_abs']:g} rad; Δ in rad and rad/s; "
        f"sensitivity = max|Δq| of the Pinocchio run repeated from q0 + {result['probe']:g} rad "
        "(a run more sensitive than the tolerance is not judged); µs/step include the controller",
        "result: " + ("ok" if result["ok"] else "TOLERANCE EXCEEDED"),
    ]
    return "\n".join(lines)
