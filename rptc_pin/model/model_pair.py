"""The model pair: the *true* plant the simulator integrates and the *nominal* model the controller believes.

Uncertainty is per link: the mass and the rotational inertia about the centre of mass of each
rigid body are scaled by the same factor f > 0 (the COM stays put). That keeps every body
physical (positive mass, positive-definite inertia, triangle inequality) and makes M(q), C and
g of the scaled model what a body f times as dense would have. A "link" here is the rigid body a
joint moves: URDF links joined by fixed joints are one body in Pinocchio.

Joint armature (rotor inertia) is not scaled unless asked.

The paper's pair (Section IV): the true plant is the URDF, the nominal model has every mass × 0.8.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, RobotLoadError
from .payload import Payload, add_payload
from .robot import Robot

__all__ = ["ModelPair", "link_names", "make_model_pair", "random_link_factors", "scale_model"]


def link_names(model: pin.Model) -> list[str]:
    """Name of each scalable body: the name of the joint that moves it, in joint order."""
    return [model.names[j] for j in range(1, model.njoints)]


def factor_vector(
    model: pin.Model, factors: float | Sequence[float] | Mapping[str, float] | np.ndarray, what: str
) -> np.ndarray:
    nb = model.njoints - 1
    if isinstance(factors, Mapping):
        names = link_names(model)
        unknown = sorted(set(factors) - set(names))
        if unknown:
            raise ConfigError(f"{what}: unknown link/joint name(s) {', '.join(unknown)}")
        try:
            f = np.array([float(factors.get(n, 1.0)) for n in names])
        except (TypeError, ValueError):
            raise ConfigError(f"{what}: factors must be numbers, got {dict(factors)!r}") from None
    else:
        try:
            arr = np.asarray(factors, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{what}: factors must be numbers, got {factors!r}") from None
        f = np.full(nb, float(arr)) if arr.ndim == 0 else arr.reshape(-1).copy()
        if f.shape != (nb,):
            raise ConfigError(f"{what}: expected 1 or {nb} factors, got {f.size}")
    if not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ConfigError(f"{what}: every factor must be finite and > 0, got {f.tolist()}")
    return f


def scale_model(
    model: pin.Model,
    factors: float | Sequence[float] | Mapping[str, float] | np.ndarray,
    *,
    armature_factor: float | Sequence[float] | None = None,
) -> pin.Model:
    """A new model whose bodies have mass and COM-inertia scaled by ``factors``.

    Args:
        model: the model to copy; it is not modified.
        factors: one factor for all bodies, one per body (joint order), or ``{joint_name: f}``.
        armature_factor: optional factor(s) for the joint armature; ``None`` keeps it.

    The bodies are scaled in place of a copy, not rebuilt through ``pin.Inertia(mass, lever,
    inertia)``: that constructor refuses any principal moment below 0, even −5e-20 of rounding
    on a point mass, which :mod:`rptc_pin.model.inertia` accepts by its documented tolerance when the
    robot is loaded; a factor f > 0 keeps what was accepted there.

    Returns:
        A new :class:`pinocchio.Model`.

    Raises:
        RobotLoadError: Pinocchio refuses a scaled body (one line naming the link and the cause).
    """
    f = factor_vector(model, factors, "mass scale")
    out = pin.Model(model)
    for j in range(1, model.njoints):
        body = model.inertias[j]  # mass [kg], COM lever (3,) [m], inertia about the COM (3, 3) [kg·m²]
        try:
            scaled = pin.Inertia(body)  # a copy
            scaled.mass = body.mass * f[j - 1]
            scaled.inertia = np.asarray(body.inertia, dtype=float) * f[j - 1]
            out.inertias[j] = scaled
        except Exception as exc:  # Pinocchio's own checks: a one-line error naming the link
            raise RobotLoadError(
                f"link of joint {model.names[j]!r}: its inertia cannot be scaled by {f[j - 1]:g} "
                f"(mass {body.mass:g} kg): {' '.join(str(exc).split())}"
            ) from None
    if armature_factor is not None:
        a = np.asarray(armature_factor, dtype=float)
        if a.ndim > 1 or a.size not in (1, model.nv):
            raise ConfigError(f"armature scale: expected 1 or {model.nv} factors, got {a.size}")
        a = np.broadcast_to(a.reshape(-1), (model.nv,))
        if np.any(a <= 0) or not np.all(np.isfinite(a)):
            raise ConfigError(f"armature scale must be > 0, got {a.tolist()}")
        out.armature = model.armature * a
    out.gravity = model.gravity
    return out


def random_link_factors(nbodies: int, p: float, seed: int | None) -> np.ndarray:
    """Factors drawn uniformly in [1 − p, 1 + p], one per body, from a seeded generator."""
    if not (0.0 <= p < 1.0):
        raise ConfigError(f"uncertainty p must be in [0, 1), got {p}")
    rng = np.random.default_rng(seed)
    return 1.0 + p * rng.uniform(-1.0, 1.0, size=nbodies)


@dataclass(frozen=True, eq=False)
class ModelPair:
    """The nominal model the controller uses and the true plant only the simulator touches.

    Attributes:
        robot: the loaded robot both are derived from.
        nominal: Pinocchio model the controller believes.
        true: Pinocchio model the simulator integrates.
        nominal_factors, true_factors: per-body mass/inertia factors applied to the robot's
            URDF model, (n_bodies,).
    """

    robot: Robot
    nominal: pin.Model
    true: pin.Model
    nominal_factors: np.ndarray
    true_factors: np.ndarray

    def describe(self) -> dict:
        """JSON-friendly summary of the pair."""
        names = link_names(self.robot.model)
        return {
            "robot": self.robot.name,
            "links": names,
            "nominal_factors": [float(x) for x in self.nominal_factors],
            "true_factors": [float(x) for x in self.true_factors],
            "true_masses": [float(self.true.inertias[j].mass) for j in range(1, self.true.njoints)],
            "nominal_masses": [float(self.nominal.inertias[j].mass) for j in range(1, self.nominal.njoints)],
        }


def make_model_pair(
    robot: Robot,
    *,
    nominal_scale: float | Sequence[float] | Mapping[str, float] = 1.0,
    true_scale: float | Sequence[float] | Mapping[str, float] = 1.0,
    uncertainty: float = 0.0,
    seed: int | None = 0,
    payload: Payload | None = None,
) -> ModelPair:
    """Build the (nominal, true) pair from a robot's URDF model.

    The URDF is taken as the reference. ``nominal_scale`` and ``true_scale`` scale it
    explicitly; ``uncertainty = p > 0`` additionally multiplies the true plant's bodies by
    random factors in [1 − p, 1 + p] (seeded), so the controller never sees the exact plant.
    ``payload`` (:class:`~rptc_pin.model.payload.Payload`) is fixed to the true plant only: an
    unmodelled tool.

    The paper's pair is ``make_model_pair(load_robot("paper_2dof"), nominal_scale=0.8)``.
    """
    nb = robot.model.njoints - 1
    fn = factor_vector(robot.model, nominal_scale, "nominal_scale")
    ft = factor_vector(robot.model, true_scale, "true_scale")
    if uncertainty:
        ft = ft * random_link_factors(nb, uncertainty, seed)
    for a in (fn, ft):
        a.setflags(write=False)
    return ModelPair(
        robot=robot,
        nominal=scale_model(robot.model, fn),
        true=_with_payload(scale_model(robot.model, ft), payload),
        nominal_factors=fn,
        true_factors=ft,
    )


def _with_payload(model: pin.Model, payload: Payload | None) -> pin.Model:
    """``model`` carrying ``payload`` (a new model), or ``model`` itself without one."""
    return model if payload is None else add_payload(model, payload)
