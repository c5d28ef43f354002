"""``identify``: logs → the nominal model and its uncertainty, and ``predict``: a model's effort on a log.

The steps, in order: read each log (:mod:`.logs`) → filter and differentiate each
(:mod:`.filtering`) → the robot's parameters and base parameters (:mod:`.regressor`) → WLS,
physically consistent fit and uncertainty set (:mod:`.fit`) → residuals, held-out error → write
DIR (:mod:`.export`, :mod:`.report`).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import DataError, ResultError
from ..model.robot import Robot, load_robot
from . import DEFAULT_TOPIC
from .design import SetBounds, set_bounds
from .export import config_text, relative_rms, write_srdf, write_urdf
from .filtering import DEFAULT_CUTOFF, States, states_of
from .fit import Fit, fit
from .logs import read_log
from .regressor import parameter_space

__all__ = ["Identified", "identify", "predict_torque", "write_identified"]


@dataclasses.dataclass(frozen=True, eq=False)
class Identified:
    """What ``identify`` found.

    Attributes:
        robot: the robot as loaded from the URDF.
        fit: the fit (:class:`~rptc_pin.ident.fit.Fit`).
        states: the filtered data of the fit.
        bounds: the bounds over the identified set (:func:`~rptc_pin.ident.design.set_bounds`).
        sources: the logs read.
        notes: what the readers dropped, per log.
        validation: the held-out log's filtered data, or None.
    """

    robot: Robot
    fit: Fit
    states: States
    bounds: SetBounds
    sources: tuple[str, ...]
    notes: tuple[str, ...] = ()
    validation: States | None = None

    @property
    def uncertainty(self) -> float:
        """The set's ±p (:attr:`SetBounds.p`)."""
        return self.bounds.p

    def errors(self, states: States) -> dict:
        """Relative RMS error of the identified model and of the URDF on ``states``."""
        pred = self.fit.predict(states.q, states.v, states.a)
        urdf = self.fit.predict(states.q, states.v, states.a, pi=self.fit.space.prior)
        tot, per = relative_rms(pred, states.effort)
        tot_u, per_u = relative_rms(urdf, states.effort)
        names = self.robot.joint_names
        return {
            "relative_rms": tot,
            "relative_rms_per_joint": dict(zip(names, per.tolist(), strict=True)),
            "urdf_relative_rms": tot_u,
            "urdf_relative_rms_per_joint": dict(zip(names, per_u.tolist(), strict=True)),
            "residual_rms": dict(
                zip(names, np.sqrt(np.mean((pred - states.effort) ** 2, axis=0)).tolist(), strict=True)
            ),
            "samples": len(states),
        }


def _concat(parts: list[States]) -> States:
    offset, segs = 0, []
    for s in parts:
        segs.append(s.segment + offset)
        offset += int(s.segment.max()) + 1
    dt = parts[0].dt
    if any(abs(s.dt - dt) > 1e-6 * dt for s in parts):
        raise DataError("the logs have different sample rates: identify them one rate at a time")
    return States(
        t=np.concatenate([s.t for s in parts]),
        q=np.concatenate([s.q for s in parts]),
        v=np.concatenate([s.v for s in parts]),
        a=np.concatenate([s.a for s in parts]),
        effort=np.concatenate([s.effort for s in parts]),
        segment=np.concatenate(segs),
        dt=dt,
        cutoff=parts[0].cutoff,
    )


def identify(
    logs: Sequence[str | Path],
    robot: Robot,
    *,
    validate: str | Path | None = None,
    topic: str = DEFAULT_TOPIC,
    cutoff: float = DEFAULT_CUTOFF,
    models: int = 20,
    seed: int = 0,
) -> Identified:
    """Identify ``robot`` from ``logs`` (see the module docstring).

    Raises:
        DataError: a log cannot be read or cannot identify the model (:mod:`.logs`, :mod:`.fit`).
    """
    if not logs:
        raise DataError("identify needs at least one log")
    read = [read_log(p, robot.joint_names, topic=topic) for p in logs]
    states = _concat([states_of(log, cutoff=cutoff) for log in read])
    space = parameter_space(robot.model, robot.lower, robot.upper, seed=seed)
    result = fit(space, states, models=models, seed=seed)
    held = None
    if validate is not None:
        held = states_of(read_log(validate, robot.joint_names, topic=topic), cutoff=cutoff)
    notes = tuple(f"{log.source}: {n}" for log in read for n in log.notes)
    return Identified(
        robot=robot,
        fit=result,
        states=states,
        bounds=set_bounds(result, robot.lower, robot.upper, seed=seed),
        sources=tuple(str(p) for p in logs),
        notes=notes,
        validation=held,
    )


def fit_json(ident: Identified) -> dict:
    """Everything fit.json holds."""
    f, space = ident.fit, ident.fit.space
    std = f.std()
    out = {
        "robot": ident.robot.name,
        "urdf": str(ident.robot.urdf_path),
        "logs": list(ident.sources),
        "notes": list(ident.notes),
        "filter": {
            "kind": "Butterworth, forward-backward (zero phase)",
            "cutoff_hz": ident.states.cutoff,
            "dt": ident.states.dt,
        },
        "samples": f.samples,
        "base_parameter_count": space.r,
        "parameter_count": space.p,
        "condition_number": f.condition,
        "covariance_inflation": f.correlation,
        "uncertainty": ident.uncertainty,
        "set_bounds": ident.bounds.to_dict(),
        "models": len(f.models),
        "base_parameters": [
            {"name": nm, "value": float(b), "std": float(s)}
            for nm, b, s in zip(space.base_names(), f.beta, f.beta_std, strict=True)
        ],
        "parameters": [
            {"name": nm, "value": float(x), "std": float(s), "urdf": float(u)}
            for nm, x, s, u in zip(space.names, f.pi, std, space.prior, strict=True)
        ],
        "residual_rms_wls": dict(zip(ident.robot.joint_names, f.sigma.tolist(), strict=True)),
        "fit": ident.errors(ident.states),
    }
    if ident.validation is not None:
        out["held_out"] = ident.errors(ident.validation)
    return out


def write_identified(ident: Identified, out: str | Path, *, force: bool = False, figures: bool = True) -> Path:
    """Write DIR: identified.urdf/.srdf/.toml, fit.json, identified_set.npz (``names`` (p,), ``pi``
    (p,) and ``models`` (N, p): the parameters of the identified model and of its set), report.md
    and its figures.

    Raises:
        ResultError: DIR exists and is not empty (without ``force``), or cannot be written.
    """
    from ..scenario.outdir import atomic_write
    from .report import write_report

    out = Path(out)
    if out.exists() and any(out.iterdir()) and not force:
        raise ResultError(f"'{out}' is not empty (--force writes into it)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ResultError(f"cannot create '{out}': {' '.join(str(exc).split())}") from None
    write_urdf(out / "identified.urdf", ident.robot, ident.fit)
    write_srdf(out / "identified.srdf", ident.robot, ident.fit)
    with atomic_write(out / "identified.toml") as fh:
        fh.write(config_text(ident.robot, ident.fit, ident.bounds, list(ident.sources)))
    data = fit_json(ident)
    with atomic_write(out / "fit.json") as fh:
        json.dump(data, fh, indent=2)
    with atomic_write(out / "identified_set.npz", "wb") as fh:  # the set's models, for tools of one's own
        np.savez_compressed(fh, names=np.array(ident.fit.space.names), pi=ident.fit.pi, models=ident.fit.models)
    write_report(out, ident, data, figures=figures)
    return out


def predict_torque(directory: str | Path, log_path: str | Path, *, topic: str = DEFAULT_TOPIC):
    """The effort of DIR's identified model (identified.urdf + .srdf, loaded strictly) at the
    states of a log, filtered as the fit was: (States, effort (S, n) [N·m]).

    The effort is Pinocchio's RNEA of the loaded model (armature included) plus the URDF's
    viscous and Coulomb friction, b·q̇ + F_c·sign(q̇).

    Raises:
        ResultError: DIR has no identified.urdf or fit.json.
        DataError: the log cannot be read.
    """
    d = Path(directory)
    if not (d / "identified.urdf").is_file() or not (d / "fit.json").is_file():
        raise ResultError(f"'{d}' is not an identify result (identified.urdf, fit.json)")
    cutoff = json.loads((d / "fit.json").read_text(encoding="utf-8"))["filter"]["cutoff_hz"]
    robot = load_robot(d / "identified.urdf", strict_inertia=True)
    states = states_of(read_log(log_path, robot.joint_names, topic=topic, need_effort=False), cutoff=cutoff)
    model, data = robot.model, robot.model.createData()
    tau = np.array([pin.rnea(model, data, q, v, a) for q, v, a in zip(states.q, states.v, states.a, strict=True)])
    tau += model.damping * states.v + model.friction * np.sign(states.v)
    return robot.joint_names, states, tau
