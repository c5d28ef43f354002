"""A link's mass and inertia from its geometry at a uniform density, as MuJoCo's ``inertiafromgeom``.

For a URDF that gives no ``<inertial>`` (kinematics-only packages): each link's ``<collision>``
geometry (its ``<visual>`` where it has no collision) is taken as a solid of density ρ [kg/m³]:

* box (a, b, c): m = ρabc, I_xx = m(b² + c²)/12, …
* cylinder (r, ℓ) about z: m = ρπr²ℓ, I_xx = I_yy = m(3r² + ℓ²)/12, I_zz = mr²/2
* sphere r: m = ρ(4/3)πr³, I = (2/5)mr²
* capsule (r, ℓ) about z: a cylinder and two hemispheres (the closed form below)
* mesh: trimesh's volume integrals of the (scaled) mesh when it is watertight, else of its convex
  hull (the mesh's own volume is meaningless then), the notice says which.

Several geometries of one link add (their overlap counted twice, as MuJoCo does). The result
describes a solid uniform body the size of the geometry: an estimate, never a robot's real
inertia (motors are dense, shells are hollow); the loader says so loudly.

:func:`link_geometry_points` gives the farthest extent of a link's geometry, for the check that an
inertia is possible for the link (no mass may sit outside its geometry: I_max ≤ m·r_max²).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadError

__all__ = ["GeometryBody", "link_geometry_body", "link_geometry_points"]


@dataclass(frozen=True)
class GeometryBody:
    """A solid body in a link frame: mass [kg], COM (3,) [m], inertia about the COM (3, 3) [kg·m²],
    and what it was made of (``"collision"`` or ``"visual"``, and whether a mesh's convex hull)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    source: str
    hull: bool = False


def _origin(el: ET.Element) -> pin.SE3:
    o = el.find("origin")
    xyz = [float(x) for x in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
    rpy = [float(x) for x in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
    return pin.SE3(pin.rpy.rpyToMatrix(np.array(rpy)), np.array(xyz))


def _primitive(shape: ET.Element, rho: float) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(mass, COM, inertia about the COM) of a primitive in its own frame, or None for a mesh."""
    tag = shape.tag
    if tag == "box":
        a, b, c = (float(x) for x in shape.get("size", "0 0 0").split())
        m = rho * a * b * c
        return m, np.zeros(3), np.diag([m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b)]) / 12.0
    if tag == "cylinder":
        r, h = float(shape.get("radius", 0)), float(shape.get("length", 0))
        m = rho * math.pi * r * r * h
        ixx = m * (3 * r * r + h * h) / 12.0
        return m, np.zeros(3), np.diag([ixx, ixx, m * r * r / 2.0])
    if tag == "sphere":
        r = float(shape.get("radius", 0))
        m = rho * 4.0 / 3.0 * math.pi * r**3
        return m, np.zeros(3), np.eye(3) * 0.4 * m * r * r
    if tag == "capsule":
        r, h = float(shape.get("radius", 0)), float(shape.get("length", 0))
        mc = rho * math.pi * r * r * h  # the cylinder
        mh = rho * 2.0 / 3.0 * math.pi * r**3  # one hemisphere
        izz = mc * r * r / 2.0 + 2 * mh * 0.4 * r * r
        # a hemisphere about its own COM (3r/8 from the flat face) is 83/320·m r² across; moved to the
        # capsule's centre by h/2 + 3r/8
        d = h / 2.0 + 3.0 * r / 8.0
        ixx = mc * (3 * r * r + h * h) / 12.0 + 2 * (mh * 83.0 / 320.0 * r * r + mh * d * d)
        return mc + 2 * mh, np.zeros(3), np.diag([ixx, ixx, izz])
    return None


def _mesh_body(path: Path, scale: np.ndarray, rho: float) -> tuple[float, np.ndarray, np.ndarray, bool]:
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh", process=True)
    except Exception as exc:  # trimesh raises many kinds
        raise RobotLoadError(f"cannot read mesh '{path}': {' '.join(str(exc).split())}") from None
    mesh.apply_scale(scale)
    hull = not mesh.is_watertight
    solid = mesh.convex_hull if hull else mesh
    if solid.volume <= 0:
        raise RobotLoadError(f"mesh '{path}' encloses no volume")
    solid.density = rho
    return float(solid.mass), np.asarray(solid.center_mass, dtype=float), np.asarray(solid.moment_inertia), hull


def _shapes(link: ET.Element) -> tuple[str, list[ET.Element]]:
    for source in ("collision", "visual"):
        els = [e for e in link.findall(source) if e.find("geometry") is not None and len(e.find("geometry"))]
        if els:
            return source, els
    return "", []


def link_geometry_body(link: ET.Element, rho: float, mesh_path: Callable[[str], Path]) -> GeometryBody | None:
    """The solid body of a link's collision (else visual) geometry at density ``rho`` [kg/m³], in
    the link frame; None when the link has no geometry. ``mesh_path`` maps a mesh URI to its file."""
    source, els = _shapes(link)
    if not els:
        return None
    S = np.zeros((6, 6))  # spatial inertia at the link frame origin (linear block first)
    hull = False
    for el in els:
        shape = el.find("geometry")[0]
        got = _primitive(shape, rho)
        if got is None:
            if shape.tag != "mesh":
                continue
            scale = np.array([float(x) for x in shape.get("scale", "1 1 1").split()])
            m, c, inertia, h = _mesh_body(mesh_path(shape.get("filename", "")), scale, rho)
            hull = hull or h
        else:
            m, c, inertia = got
        X = _origin(el)
        S += _spatial(m, X.rotation @ c + X.translation, X.rotation @ inertia @ X.rotation.T)
    m = S[0, 0]
    if m <= 0:
        return None
    com = np.array([S[5, 1], S[3, 2], S[4, 0]]) / m
    Sk = _skew(com)
    inertia = S[3:, 3:] + m * Sk @ Sk  # about the COM
    return GeometryBody(float(m), com, 0.5 * (inertia + inertia.T), source, hull)


def link_geometry_points(link: ET.Element, mesh_path: Callable[[str], Path] | None) -> np.ndarray | None:
    """Points (k, 3) [m] in the link frame that bound its geometry (box corners, sphere and
    cylinder extremes, mesh vertices), or None when it has none, a mesh cannot be read, or it has
    a mesh and ``mesh_path`` is None (primitives only)."""
    source, els = _shapes(link)
    if not els:
        return None
    pts = []
    for el in els:
        shape = el.find("geometry")[0]
        X = _origin(el)
        if shape.tag == "box":
            half = np.array([float(x) for x in shape.get("size", "0 0 0").split()]) / 2
            local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        elif shape.tag in ("cylinder", "capsule"):
            r, h = float(shape.get("radius", 0)), float(shape.get("length", 0))
            top = h / 2 + (r if shape.tag == "capsule" else 0.0)
            ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
            ring = np.stack([r * np.cos(ang), r * np.sin(ang), np.zeros_like(ang)], axis=1)
            local = np.concatenate([ring + [0, 0, top], ring - [0, 0, top]])
        elif shape.tag == "sphere":
            r = float(shape.get("radius", 0))
            local = np.concatenate([np.eye(3) * r, -np.eye(3) * r])
        elif shape.tag == "mesh":
            if mesh_path is None:
                return None
            try:
                import trimesh

                mesh = trimesh.load(str(mesh_path(shape.get("filename", ""))), force="mesh", process=False)
            except Exception:
                return None
            scale = np.array([float(x) for x in shape.get("scale", "1 1 1").split()])
            local = np.asarray(mesh.vertices, dtype=float) * scale
        else:
            continue
        pts.append(local @ X.rotation.T + X.translation)
    return np.concatenate(pts) if pts else None


def _skew(c: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def _spatial(mass: float, com: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    S = _skew(com)
    return np.block([[mass * np.eye(3), -mass * S], [mass * S, inertia - mass * S @ S]])
