"""Monte Carlo over plants: one true plant per sweep sample, drawn from its seed alone.

Sample i of ``rptc-pin sweep --random-plants`` runs against its own true plant: the URDF's
bodies scaled by ``[model] true_scale`` and by per-body factors drawn uniformly in the
uncertainty box [1 − p, 1 + p] (p = ``[model] uncertainty``, the box the bounds are meant to
cover), its own joint friction (the ``[plant]`` values times per-joint factors uniform in
[1 − r, 1 + r], r = ``[plant] random_friction``) and its own sensor-noise seed. The controller
keeps the scenario's nominal model. Everything is a function of the draw seed
``numpy.random.SeedSequence([seed, i])`` alone, so a sample is reproducible from its record.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin

from ..model.model_pair import factor_vector, random_link_factors, scale_model
from ..model.payload import add_payload

__all__ = ["PlantDraw", "draw_plant"]


@dataclasses.dataclass(frozen=True, eq=False)
class PlantDraw:
    """One sample's true plant.

    Attributes:
        model: the true Pinocchio model.
        effects: its :class:`~rptc_pin.plant.effects.PlantEffects` (friction drawn, actuator as
            configured), or None when no effect is on.
        noise_seed: the sensor's noise seed.
        true_factors: (n_bodies,) mass/inertia factors of the true plant.
        viscous, coulomb: (n,) the drawn friction [N·m·s/rad], [N·m].
        seed: the draw seed entropy ([sweep seed, sample index]).
    """

    model: pin.Model
    effects: Any
    noise_seed: int
    true_factors: np.ndarray
    viscous: np.ndarray
    coulomb: np.ndarray
    seed: tuple[int, ...]

    def describe(self) -> dict[str, Any]:
        """What the sample's record keeps of the draw (enough to check it against its seed)."""
        return {
            "seed": list(self.seed),
            "true_factors": self.true_factors.tolist(),
            "viscous": self.viscous.tolist(),
            "coulomb": self.coulomb.tolist(),
            "noise_seed": self.noise_seed,
        }


def draw_plant(robot, model_spec: Any, plant_spec: Any, seed: tuple[int, ...] | list[int]) -> PlantDraw:
    """The true plant of one sample.

    Args:
        robot: the loaded :class:`~rptc_pin.model.robot.Robot`.
        model_spec: the ``[model]`` table (``true_scale``, ``uncertainty``, ``payload``), a
            mapping or an object with those attributes.
        plant_spec: the :class:`~rptc_pin.scenario.config.PlantSpec` (friction, its ± range, actuator).
        seed: the draw's entropy, e.g. (sweep seed, sample index).
    """
    get = (
        model_spec.get
        if isinstance(model_spec, dict) or hasattr(model_spec, "get")
        else (lambda k, d: getattr(model_spec, k, d))
    )
    true_scale, p = get("true_scale", 1.0), float(get("uncertainty", 0.0))
    seed = tuple(int(s) for s in seed)
    body_seed, friction_seed, noise_seq = np.random.SeedSequence(list(seed)).spawn(3)
    nb = robot.model.njoints - 1
    factors = factor_vector(robot.model, true_scale, "true_scale")
    if p > 0:
        factors = factors * random_link_factors(nb, p, int(body_seed.generate_state(1)[0]))
    b, fc = plant_spec.friction(robot)
    r = float(plant_spec.random_friction)
    if r > 0:
        rng = np.random.default_rng(friction_seed)
        b = b * (1.0 + r * rng.uniform(-1.0, 1.0, robot.n))
        fc = fc * (1.0 + r * rng.uniform(-1.0, 1.0, robot.n))
    effects = plant_spec.effects(robot, friction=(b, fc))
    return PlantDraw(
        model=add_payload(scale_model(robot.model, factors), get("payload", None)),
        effects=effects if effects.active else None,
        noise_seed=int(noise_seq.generate_state(1)[0]),
        true_factors=np.asarray(factors, dtype=float),
        viscous=b,
        coulomb=fc,
        seed=seed,
    )
