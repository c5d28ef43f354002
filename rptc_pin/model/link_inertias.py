"""Every link's inertia in the URDF text: judged, repaired or dropped, estimated from the geometry
where the URDF gives none, and doubted where it looks like a placeholder.

Step 4 of :func:`rptc_pin.model.robot.load_robot` (``docs/urdf-loading.md``), on the XML tree before the
final Pinocchio model is built:

* :func:`inertia_scale`: J_ref = (moving mass) · (size)², the size the farthest joint origin or
  centre of mass of a body with mass from the base, so an empty frame far away (a world marker
  at x = 10⁶ m) does not inflate the rounding tolerance;
* :func:`check_inertials`: the verdicts of :mod:`rptc_pin.model.inertia` acted on (rounding passes,
  slight is repaired, gross is refused, or repaired too with ``repair_inertia``; ``strict``
  refuses anything non-physical); links no joint moves are ignored;
* :func:`fill_from_geometry`: ``<inertial>`` elements made from each link's geometry at a
  density (:mod:`rptc_pin.model.geometry_inertia`), for a kinematics-only URDF;
* :func:`doubtful_inertials`: one notice for placeholder inertials (the same mass and inertia on
  every moving link, or an inertia no mass inside the link's geometry can have).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadError
from .geometry_inertia import link_geometry_body, link_geometry_points
from .inertia import SLIGHT, judge_inertia

__all__ = [
    "GEOMETRY_HINT",
    "REPAIR_HINT",
    "check_inertials",
    "doubtful_inertials",
    "fill_from_geometry",
    "inertia_scale",
    "links_without_inertial",
]

#: How to go on with a URDF that gives no inertias (named in every such message).
GEOMETRY_HINT = (
    "identify them from a log of the arm moving (rptc-pin identify LOG --robot URDF, docs/identification.md), "
    "or estimate them from each link's geometry "
    "with --inertia-from-geometry DENSITY [kg/m³] (inertia_from_geometry = DENSITY in the robot table)"
)
#: How to go on with a non-physical inertia (named in every refusal).
REPAIR_HINT = "--repair-inertia (repair_inertia = true in the robot table) repairs it to the nearest physical inertia"

_KEYS = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2)}


def inertia_scale(model: pin.Model) -> float:
    """J_ref = (moving mass) · (size)² [kg·m²]: the size is the farthest joint origin or centre of
    mass of a body with mass from the root at the reference posture (0 clipped into the limits) [m]."""
    q = np.clip(np.zeros(model.nq), model.lowerPositionLimit, model.upperPositionLimit)
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pts = [data.oMi[j].translation for j in range(model.njoints)]
    pts += [data.oMi[j].act(model.inertias[j].lever) for j in range(1, model.njoints) if model.inertias[j].mass > 0]
    size = max(float(np.linalg.norm(p)) for p in pts)
    total = sum(max(float(model.inertias[j].mass), 0.0) for j in range(1, model.njoints))
    return total * size**2


def _read(link: ET.Element) -> tuple[float, np.ndarray] | None:
    inertial = link.find("inertial")
    if inertial is None:
        return None
    mass_el = inertial.find("mass")
    mass = float(mass_el.get("value", 0.0)) if mass_el is not None else 0.0
    el = inertial.find("inertia")
    inertia = np.zeros((3, 3))  # (3, 3) [kg·m²] about the COM, in the inertial frame
    for key, (i, j) in _KEYS.items():
        inertia[i, j] = inertia[j, i] = float(el.get(key, 0.0)) if el is not None else 0.0
    return mass, inertia


def _write(link: ET.Element, R: np.ndarray) -> None:
    el = link.find("inertial/inertia")
    if el is None:
        el = ET.SubElement(link.find("inertial"), "inertia")
    for key, (i, j) in _KEYS.items():
        el.set(key, repr(float(R[i, j])))


def check_inertials(
    urdf_label: str, xml_root: ET.Element, welded: set[str], j_ref: float, *, strict: bool, repair: bool
) -> list[str]:
    """Judge every link's inertia (:mod:`rptc_pin.model.inertia`); repair or drop in the XML.

    Links no joint moves cannot affect M(q): a non-physical one is ignored (its <inertial>
    removed) with one warning for all of them. A moving link: rounding passes; a slight violation
    is repaired to the nearest physical inertia with a warning; a gross one is refused, or
    repaired too when ``repair`` (a massless link's inertia dropped); ``strict`` refuses any.

    Returns:
        the notices (warning texts) to issue.
    """
    if strict and repair:
        raise RobotLoadError(f"{urdf_label}: strict_inertia and repair_inertia contradict each other: give one")
    notices: list[str] = []
    ignored: list[str] = []
    for link in xml_root.findall("link"):
        name = link.get("name", "?")
        got = _read(link)
        if got is None:
            continue
        mass, inertia = got
        verdict = judge_inertia(mass, inertia, j_ref)
        if verdict.kind in ("physical", "rounding"):
            continue
        what = f"negative mass {mass:g} kg" if mass < 0 else verdict.describe(mass)
        if name in welded:
            ignored.append(f"'{name}' ({what})")
            link.remove(link.find("inertial"))
            continue
        if mass < 0:
            raise RobotLoadError(
                f"{urdf_label}: link '{name}' has a negative mass {mass:g} kg: fix the URDF (--repair-inertia "
                "repairs inertias, not masses)"
            )
        change = verdict.change(inertia)
        if strict:
            raise RobotLoadError(
                f"{urdf_label}: link '{name}' has a non-physical inertia: {what} (refused: strict inertia; "
                f"without it, {'it is repaired' if verdict.kind == 'slight' else REPAIR_HINT}, a {change} change)"
            )
        if verdict.kind == "gross" and not repair:
            raise RobotLoadError(
                f"{urdf_label}: link '{name}' has a non-physical inertia: {what}; beyond what rptc-pin repairs by "
                f"default ({100 * SLIGHT:g} % of the largest moment, see docs/urdf-loading.md): fix the URDF, or "
                f"{REPAIR_HINT} (a {change} change)"
            )
        _write(link, verdict.repaired)
        asked = " as --repair-inertia asks" if verdict.kind == "gross" else ""
        if mass == 0.0:
            notices.append(
                f"{urdf_label}: link '{name}': {what}; the inertia dropped (a massless link carries none){asked}"
            )
        else:
            notices.append(
                f"{urdf_label}: link '{name}': {what}; repaired to the nearest physical inertia (a {change} change)"
                f"{asked}{'' if asked else '; strict_inertia / --strict-inertia refuses instead'}"
            )
    if ignored:
        notices.insert(
            0,
            f"{urdf_label}: ignored the non-physical inertia of link(s) welded to the base, which "
            f"cannot affect M(q): {'; '.join(ignored)}",
        )
    return notices


def links_without_inertial(xml_root: ET.Element, welded: set[str]) -> list[str]:
    """The moving links (not welded to the base) that have no ``<inertial>``, in document order."""
    return [
        lk.get("name", "?")
        for lk in xml_root.findall("link")
        if lk.get("name") not in welded and lk.find("inertial") is None
    ]


def fill_from_geometry(
    urdf_label: str, xml_root: ET.Element, welded: set[str], density: float, mesh_path: Callable[[str], Path]
) -> list[str]:
    """Give every moving link without ``<inertial>`` the solid body of its geometry at ``density``
    [kg/m³] (:mod:`rptc_pin.model.geometry_inertia`), in the XML. Returns the loud notice."""
    if not (np.isfinite(density) and density > 0):
        raise RobotLoadError(f"inertia_from_geometry must be a density > 0 kg/m³, got {density!r}")
    made: list[str] = []
    bare: list[str] = []
    hulls: list[str] = []
    total = 0.0
    for link in xml_root.findall("link"):
        name = link.get("name", "?")
        if name in welded or link.find("inertial") is not None:
            continue
        body = link_geometry_body(link, density, mesh_path)
        if body is None:
            bare.append(name)
            continue
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", {"xyz": " ".join(repr(float(x)) for x in body.com), "rpy": "0 0 0"})
        ET.SubElement(inertial, "mass", {"value": repr(body.mass)})
        ET.SubElement(inertial, "inertia", {k: repr(float(body.inertia[i, j])) for k, (i, j) in _KEYS.items()})
        made.append(f"'{name}' {body.mass:.3g} kg ({body.source})")
        if body.hull:
            hulls.append(name)
        total += body.mass
    if not made:
        return []
    line = (
        f"{urdf_label}: INERTIAS ESTIMATED FROM THE GEOMETRY at {density:g} kg/m³ (--inertia-from-geometry) for "
        f"{len(made)} link(s), {total:.4g} kg in all: {', '.join(made)}; each a uniform solid the size of its "
        "geometry, not the robot's real inertia: results describe that solid robot"
    )
    if hulls:
        line += f"; the convex hull of the open mesh(es) of {', '.join(hulls)}"
    if bare:
        line += f"; no geometry, so no inertia, on {', '.join(bare)}"
    return [line]


def doubtful_inertials(urdf_label: str, xml_root: ET.Element, welded: set[str]) -> list[str]:
    """One notice for inertials that look like placeholders: the same mass and inertia on every
    moving link (three or more), or links whose largest principal moment exceeds m·r² with r the
    farthest point of the link's primitive geometry (boxes, cylinders, capsules, spheres; meshes
    are not read for this) from its COM: no mass inside the geometry has such an inertia."""
    moving = [lk for lk in xml_root.findall("link") if lk.get("name") not in welded and lk.find("inertial") is not None]
    read = [(lk, _read(lk)) for lk in moving]
    out: list[str] = []
    if len(read) >= 3:
        m0, I0 = read[0][1]
        if all(m == m0 and np.array_equal(J, I0) for _, (m, J) in read):
            diag = ", ".join(f"{x:g}" for x in np.diag(I0))
            out.append(
                f"{urdf_label}: every moving link has the same inertial (mass {m0:g} kg, inertia diagonal {diag} "
                f"kg·m²): placeholder values, which describe no real robot; {GEOMETRY_HINT}"
            )
    impossible: list[str] = []
    for lk, (m, J) in read:
        if m <= 0:
            continue
        pts = link_geometry_points(lk, None)  # primitives only: no mesh is read at every load
        if pts is None:
            continue
        o = lk.find("inertial/origin")
        com = np.array([float(x) for x in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
        r = float(np.linalg.norm(pts - com, axis=1).max())
        c = float(np.linalg.eigvalsh(J).max())
        if c > m * r * r * (1 + 1e-9):
            impossible.append(f"'{lk.get('name')}' ({c:.3g} > m·r² = {m * r * r:.3g} kg·m²)")
    if impossible:
        out.append(
            f"{urdf_label}: inertia larger than any mass inside the link's geometry can have, on "
            f"{', '.join(impossible)}: placeholder values? {GEOMETRY_HINT}"
        )
    return out
