"""An unmodelled tool: a rigid payload fixed to one link of the true plant only.

The commonest real uncertainty of an arm is what it carries. ``[model] payload = { link, mass,
com, inertia }`` adds a rigid body to the TRUE plant (the controllers keep the nominal model and
never learn of it): mass m [kg] with its centre of mass c [m] in the link's frame and its
rotational inertia I_c [kg·m²] about c, in the link's frame axes. The body is rigidly attached to
the joint that moves the link (:meth:`pinocchio.Model.appendBodyToJoint` at the link frame's
placement), which is exactly what a URDF with the payload as a fixed child link of that link
gives (``tests/test_payload.py`` checks M(q) and g(q) against such a URDF).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import ConfigError

__all__ = ["Payload", "add_payload"]


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Payload:
    """A rigid body fixed to a link of the true plant.

    Attributes:
        link: the URDF link it is fixed to (a body frame of the model).
        mass: m > 0 [kg].
        com: (3,) its centre of mass in the link frame [m].
        inertia: (3, 3) symmetric rotational inertia about the centre of mass, link axes [kg·m²];
            given as 3 principal values (a diagonal), 6 values (ixx, ixy, ixz, iyy, iyz, izz)
            or a 3 × 3 matrix; physical (a triangle inequality of its principal moments).
    """

    link: str
    mass: float
    com: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((3, 3)))

    def __post_init__(self) -> None:
        if not isinstance(self.link, str) or not self.link:
            raise ConfigError(f"[model] payload: link must be a link name, got {self.link!r}")
        m = self.mass
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not (math.isfinite(m) and m > 0):
            raise ConfigError(f"[model] payload: mass must be a number > 0 [kg], got {m!r}")
        com = _finite_array(self.com, "com", (3,))
        inertia = _inertia_matrix(self.inertia)
        if not _physical(inertia):
            raise ConfigError(
                f"[model] payload: the inertia {inertia.tolist()} kg·m² is not physical (symmetric, principal "
                "moments ≥ 0 that satisfy the triangle inequality)"
            )
        for name, x in (("com", com), ("inertia", inertia)):
            x.setflags(write=False)
            object.__setattr__(self, name, x)
        object.__setattr__(self, "mass", float(m))

    @classmethod
    def from_table(cls, table: Any) -> Payload:
        """A payload from a config's ``[model] payload`` table (unknown keys refused)."""
        if not isinstance(table, Mapping):
            raise ConfigError(f"[model] payload must be a table {{ link, mass, com, inertia }}, got {table!r}")
        unknown = sorted(set(table) - {"link", "mass", "com", "inertia"})
        if unknown:
            raise ConfigError(f"[model] payload: unknown key(s) {', '.join(unknown)} (valid: link, mass, com, inertia)")
        if "link" not in table or "mass" not in table:
            raise ConfigError("[model] payload needs at least link and mass")
        return cls(**{k: table[k] for k in table})

    def spatial_inertia(self) -> pin.Inertia:
        """The payload's spatial inertia in the link frame."""
        return pin.Inertia(self.mass, np.array(self.com), np.array(self.inertia))

    def to_dict(self) -> dict[str, Any]:
        return {"link": self.link, "mass": self.mass, "com": self.com.tolist(), "inertia": self.inertia.tolist()}


def add_payload(model: pin.Model, payload: Payload | None) -> pin.Model:
    """A copy of ``model`` carrying ``payload`` (``model`` itself is not changed); None: the copy alone.

    Raises:
        ConfigError: the link is not a body of the model (the message lists them).
    """
    out = pin.Model(model)
    if payload is None:
        return out
    if not out.existFrame(payload.link) or out.frames[out.getFrameId(payload.link)].type != pin.FrameType.BODY:
        bodies = [f.name for f in out.frames if f.type == pin.FrameType.BODY]
        raise ConfigError(f"[model] payload: no link {payload.link!r} in the model (links: {', '.join(bodies)})")
    frame = out.frames[out.getFrameId(payload.link, pin.FrameType.BODY)]
    if frame.parentJoint == 0:
        raise ConfigError(
            f"[model] payload: link {payload.link!r} is fixed to the world: a payload there moves nothing"
        )
    out.appendBodyToJoint(frame.parentJoint, payload.spatial_inertia(), frame.placement)
    return out


def _physical(inertia: np.ndarray) -> bool:
    """Principal moments a ≤ b ≤ c ≥ 0 with c ≤ a + b (to rounding of the largest)."""
    lam = np.linalg.eigvalsh(inertia)
    tol = 1e-12 * max(float(np.abs(lam).max()), 1e-300)
    return bool(lam[0] >= -tol and lam[2] <= lam[0] + lam[1] + tol)


def _finite_array(x: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.array(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"[model] payload: {name} must be {shape[0]} numbers, got {x!r}") from None
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ConfigError(f"[model] payload: {name} must be {shape[0]} finite numbers, got {x!r}")
    return a


def _inertia_matrix(x: Any) -> np.ndarray:
    try:
        a = np.array(x, dtype=np.float64)
    except (TypeError, ValueError):
        a = np.array([np.nan])
    if a.shape == (3,):
        a = np.diag(a)
    elif a.shape == (6,):
        ixx, ixy, ixz, iyy, iyz, izz = a
        a = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if a.shape != (3, 3) or not np.all(np.isfinite(a)) or not np.allclose(a, a.T, rtol=0, atol=1e-12):
        raise ConfigError(
            "[model] payload: inertia must be 3 principal values, 6 values (ixx, ixy, ixz, iyy, iyz, izz) or a "
            f"symmetric 3 × 3 matrix of finite numbers [kg·m²], got {x!r}"
        )
    return a
