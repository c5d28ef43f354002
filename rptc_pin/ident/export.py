"""What ``rptc-pin identify`` writes: the identified robot, a config that runs it, the numbers, a report.

* ``identified.urdf``: the loaded robot's URDF (its kinematics, limits, locked joints fixed where
  they were locked) with each moving body's identified inertial on the joint's child link (the
  links welded to it lose theirs: Pinocchio merges them into that body, so the body is the
  identified unit) and each joint's identified ``<dynamics damping friction>``;
* ``identified.srdf`` beside it: the armature as ``rotor_params`` (rotor inertia = armature, gear
  ratio 1), which the loader reads for ``<stem>.srdf``;
* ``identified.toml``: a config that runs as is (:func:`config_text`);
* ``fit.json``: every number of the fit; ``report.md`` and its figures.

The uncertainty the config carries comes from the identified set (:mod:`rptc_pin.ident.design`):
the paper's RPTC gets γ1, γ2 over the set, rptc_acc its σ and c over the set, and ``[model]``,
``[bounds]`` and rptc_acc's automatic ā0, ā1 the set's ±p (the largest relative deviation of M(q)
of a model of the set from the identified one).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..model.robot import Robot
from .design import SetBounds
from .fit import Fit

__all__ = ["config_text", "relative_rms", "write_srdf", "write_urdf"]


def relative_rms(pred: np.ndarray, meas: np.ndarray) -> tuple[float, np.ndarray]:
    """RMS(pred − meas) / RMS(meas): over all joints together, and per joint (n,)."""
    err, ref = np.asarray(pred) - np.asarray(meas), np.asarray(meas)
    total = float(np.sqrt((err**2).sum() / max((ref**2).sum(), 1e-300)))
    per = np.sqrt((err**2).sum(axis=0) / np.maximum((ref**2).sum(axis=0), 1e-300))
    return total, per


def _welded_below(root: ET.Element, link: str) -> list[str]:
    """The links fixed joints attach below ``link`` (its rigid body in Pinocchio)."""
    out, todo = [], [link]
    while todo:
        parent = todo.pop()
        for j in root.findall("joint"):
            if j.get("type") == "fixed" and j.find("parent").get("link") == parent:
                child = j.find("child").get("link")
                out.append(child)
                todo.append(child)
    return out


def _inertial_element(params: np.ndarray) -> ET.Element:
    """<inertial> of Pinocchio's 10 dynamic parameters (about the frame origin) as a URDF wants
    it: the COM as the origin, the inertia about the COM."""
    inertia = pin.Inertia.FromDynamicParameters(np.asarray(params, dtype=float))
    c, I_c = inertia.lever, inertia.inertia  # (3,) [m], (3, 3) [kg·m²] about the COM
    el = ET.Element("inertial")
    ET.SubElement(el, "origin", xyz=" ".join(f"{x:.12g}" for x in c), rpy="0 0 0")
    ET.SubElement(el, "mass", value=f"{inertia.mass:.12g}")
    ET.SubElement(
        el,
        "inertia",
        ixx=f"{I_c[0, 0]:.12g}",
        ixy=f"{I_c[0, 1]:.12g}",
        ixz=f"{I_c[0, 2]:.12g}",
        iyy=f"{I_c[1, 1]:.12g}",
        iyz=f"{I_c[1, 2]:.12g}",
        izz=f"{I_c[2, 2]:.12g}",
    )
    return el


def write_urdf(path: Path, robot: Robot, fit: Fit) -> Path:
    """identified.urdf (module docstring); mesh paths made absolute so it loads from anywhere."""
    from ..errors import RobotLoadError
    from ..model.meshes import resolve_meshes

    xml = robot.urdf_xml
    try:
        xml = resolve_meshes(xml, robot.urdf_path, package_dirs=robot.package_dirs).xml
    except RobotLoadError:  # meshes not found: the dynamics do not need them
        pass
    root = ET.fromstring(xml)
    links = {lk.get("name"): lk for lk in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    n, pi = fit.space.n, fit.pi
    for k, name in enumerate(robot.joint_names):
        joint = joints[name]
        child = joint.find("child").get("link")
        for welded in [child, *_welded_below(root, child)]:
            for old in links[welded].findall("inertial"):
                links[welded].remove(old)
        links[child].insert(0, _inertial_element(pi[10 * k : 10 * k + 10]))
        for old in joint.findall("dynamics"):
            joint.remove(old)
        ET.SubElement(joint, "dynamics", damping=f"{pi[11 * n + k]:.12g}", friction=f"{pi[12 * n + k]:.12g}")
    ET.indent(root)
    path.write_text(
        '<?xml version="1.0"?>\n<!-- written by rptc-pin identify -->\n' + ET.tostring(root, encoding="unicode") + "\n",
        encoding="utf-8",
    )
    return path


def write_srdf(path: Path, robot: Robot, fit: Fit) -> Path:
    """identified.srdf: the identified armature as rotor_params (gear ratio 1)."""
    n = fit.space.n
    lines = [
        '<?xml version="1.0"?>',
        "<!-- written by rptc-pin identify: armature = rotor inertia (gear ratio 1) -->",
        f'<robot name="{robot.name}">',
        "  <rotor_params>",
    ]
    lines += [
        f'    <joint name="{j}" mass="{fit.pi[10 * n + k]:.12g}" gear_ratio="1.0"/>'
        for k, j in enumerate(robot.joint_names)
    ]
    lines += ["  </rotor_params>", "</robot>", ""]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _toml(x) -> str:
    if isinstance(x, dict):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in x.items()) + " }"
    if isinstance(x, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml(v) for v in x) + "]"
    if isinstance(x, str):
        return json.dumps(x, ensure_ascii=False)
    if isinstance(x, bool):
        return "true" if x else "false"
    return f"{float(x):.6g}" if isinstance(x, float) else str(x)


def config_text(robot: Robot, fit: Fit, bounds: SetBounds, sources: list[str]) -> str:
    """identified.toml: the identified robot (identified.urdf beside it, loaded strictly), its
    friction as the true plant's ``[plant]`` and as the laws' ``friction_estimate``, and the
    identified set's bounds in place of the guessed ±20 % (module docstring)."""
    from ..scenario.runner import DEFAULT_EFFORT_FRACTION, DEFAULT_RUNS

    n = fit.space.n
    b = [round(float(x), 6) for x in fit.pi[11 * n : 12 * n]]  # [N·m·s/rad]
    fc = [round(float(x), 6) for x in fit.pi[12 * n : 13 * n]]  # [N·m]
    p = float(f"{max(bounds.p, 1e-4):.3g}")
    estimate = {"viscous": b, "coulomb": fc}
    runs = {r["label"]: r for r in DEFAULT_RUNS}
    lines = [
        f"# written by rptc-pin identify from {', '.join(sources)}",
        "# the identified robot (identified.urdf + identified.srdf for the armature), its friction and its",
        f"# uncertainty: every model of the identified set has M(q) within ±{p:g} of the identified one;",
        f"# over the set (and {bounds.postures} postures): γ1 = {bounds.gamma1:.6g}, γ2 = {bounds.gamma2:.6g} (RPTC),",
        f"# σ = {bounds.mismatch_sigma:.4g} at c = {bounds.inertia_scale:.4g} (rptc_acc)",
        'name = "identified"',
        f"description = {_toml(f'{robot.name} as identified: rptc_acc and CTC with the identified friction, ±{p:g}')}",
        'robot = { name = "identified.urdf", strict_inertia = true }',
        "duration = 10.0",
        "",
        "[model]",
        f"uncertainty = {p:g}   # the true plant: bodies × U[1 − p, 1 + p] around the identified model",
        "seed = 0",
        "",
        "[bounds]",
        f"uncertainty = {p:g}   # γ1, γ2 of M⁻¹ over the identified set",
        "",
        "[trajectory]",
        'kind = "sinusoid"',
        f"effort_fraction = {DEFAULT_EFFORT_FRACTION}",
        "margin = 0.15",
        "",
        "[plant]   # the identified friction acts on the true plant",
        f"viscous = {_toml(b)}   # [N·m·s/rad]",
        f"coulomb = {_toml(fc)}   # [N·m]",
        "",
    ]
    set_acc = {"uncertainty": p, "sigma": round(bounds.mismatch_sigma, 6),
               "inertia_scale": round(bounds.inertia_scale, 6)}  # fmt: skip
    set_rptc = {"gamma1": round(bounds.gamma1, 6), "gamma2": round(bounds.gamma2, 6)}
    for label, extra in (("rptc_acc", set_acc), ("rptc_paper", set_rptc), ("ctc", {})):
        fric = {} if label == "rptc_paper" else {"friction_estimate": estimate}  # the paper's law takes none
        params = {**runs[label].get("params", {}), **extra, **fric}
        lines += [
            "[[runs]]",
            f'label = "{label}"',
            f'controller = "{runs[label]["controller"]}"',
            f"q0_offset = {runs[label]['q0_offset']}",
            f"params = {_toml(params)}",
            "",
        ]
    return "\n".join(lines)
