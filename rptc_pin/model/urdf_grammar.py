"""A URDF read as urdfdom (Pinocchio's URDF reader) reads it, and the built model checked against it.

Python and urdfdom do not accept the same numbers: ``float(" 0.5 ")``, ``float("1_000")`` and
``float("١.٥")`` are numbers to Python, while urdfdom refuses them, and Pinocchio then drops the
whole ``<inertial>`` (mass 0) without a word. So every number is read here by urdfdom's grammar
(``std::istringstream >> double`` in the classic locale, the stream consumed to its end):

* a scalar (``<mass value>``, ``<limit effort>``, …): optional leading white space, then an ASCII
  decimal ``[+-]?(digits[.digits] | .digits)([eE][+-]?digits)?``; nothing after it (no trailing
  space, no ``_``, no hex, no ``inf``/``nan``);
* a vector (``xyz``, ``rpy``, ``rgba``, ``size``, ``scale``): the text cut at single spaces
  (a tab or a newline between two numbers is no separator to urdfdom), each piece a scalar, and
  exactly 3 numbers (4 for ``rgba``).

The built Pinocchio model is then checked against the numbers read here
(:func:`check_built_inertias`): each moving body's mass, centre of mass and inertia must be the
sum of the ``<inertial>`` elements of the links welded to it, to rounding. A mismatch is a
refusal, whatever the reason the two readings differ.

Also here: the file is read without blocking (a FIFO or a device is refused before it is
opened), XML nested deeper than any URDF is refused, prefixes of vendor extensions that declare
no namespace (``drake:acceleration``) are declared so the XML parses, vendor extensions are
dropped as urdfdom ignores them (one notice where they carry dynamics), and a kinematic graph
that is not a tree (a cycle, a link with two parents) is refused before Pinocchio sees it.
"""

from __future__ import annotations

import math
import re
import stat
import xml.etree.ElementTree as ET
from pathlib import Path
from xml.parsers import expat

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadError

__all__ = [
    "MAX_DEPTH",
    "check_built_inertias",
    "check_numbers",
    "check_tree",
    "drop_vendor_extensions",
    "link_inertial",
    "parse_xml_text",
    "read_text_file",
    "urdf_number",
]

#: Deepest element nesting accepted [levels]; a URDF nests 5 (robot/link/visual/geometry/mesh),
#: a ``<gazebo>`` plugin block a few more.
MAX_DEPTH = 64

_NUM = re.compile(r"[ \t\n\r\f\v]*[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")

#: The attributes that hold numbers, by element tag: a scalar (1) or a vector of that many.
_NUMERIC_ATTRS: dict[str, dict[str, int]] = {
    "origin": {"xyz": 3, "rpy": 3},
    "mass": {"value": 1},
    "inertia": dict.fromkeys(("ixx", "ixy", "ixz", "iyy", "iyz", "izz"), 1),
    "axis": {"xyz": 3},
    "limit": dict.fromkeys(("lower", "upper", "effort", "velocity"), 1),
    "dynamics": dict.fromkeys(("damping", "friction"), 1),
    "mimic": dict.fromkeys(("multiplier", "offset"), 1),
    "safety_controller": dict.fromkeys(("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity"), 1),
    "calibration": dict.fromkeys(("rising", "falling", "reference_position"), 1),
    "box": {"size": 3},
    "cylinder": {"radius": 1, "length": 1},
    "capsule": {"radius": 1, "length": 1},
    "sphere": {"radius": 1},
    "mesh": {"scale": 3},
    "color": {"rgba": 4},
}

#: Words in a vendor extension's tag or attribute name that say it carries joint dynamics (contact
#: parameters, ``mu``, ``kp``, ``kd`` of ``<gazebo>``, are not: rptc-pin simulates no contact).
_DYNAMIC_WORDS = re.compile(
    r"acceleration|rotor|gear|reduction|damping|friction|armature|effort|stiffness|inertia|mass", re.IGNORECASE
)
_NEUTRAL = {"reduction": 1.0, "gear": 1.0}  # the value at which such a word changes nothing (else 0)


def _carries(name: str, value: str | None) -> bool:
    """A vendor extension's element or attribute carries dynamics: a dynamics word in its name and
    a value that changes something (not 0; not 1 for a gear ratio or a reduction)."""
    m = _DYNAMIC_WORDS.search(_local(name))
    if not m:
        return False
    x = urdf_number(value.strip()) if value and value.strip() else None
    neutral = next((v for k, v in _NEUTRAL.items() if k in m.group(0).lower()), 0.0)
    return x is None or x != neutral


_URDF_TOP = frozenset({"link", "joint", "material"})


def urdf_number(text: str) -> float | None:
    """The scalar urdfdom reads from ``text``, or None where it reads none (see the module)."""
    if not _NUM.fullmatch(text):
        return None
    return float(text)


def _vector(text: str, size: int) -> list[float] | None:
    pieces = [p for p in text.split(" ") if p]
    values = [urdf_number(p) for p in pieces]
    if len(values) != size or any(v is None for v in values):
        return None
    return values  # type: ignore[return-value]


def read_text_file(label: str, path: Path, kind: str) -> str:
    """The text of a regular file; a FIFO, a device or a folder is refused before it is opened
    (reading a FIFO blocks until a writer comes)."""
    try:
        st = path.stat()
    except OSError as exc:
        raise RobotLoadError(f"{label}: cannot read {kind}: {' '.join(str(exc).split())}") from None
    if not stat.S_ISREG(st.st_mode):
        raise RobotLoadError(f"{label}: not a regular file (a FIFO, device or folder): cannot read it as {kind}")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotLoadError(f"{label}: cannot read {kind}: {' '.join(str(exc).split())}") from None


_PREFIXED = re.compile(r"[<\s/]([A-Za-z_][\w.-]*):[A-Za-z_][\w.-]*")


def parse_xml_text(label: str, text: str, kind: str) -> ET.Element:
    """The XML tree of ``text``: prefixes that no ``xmlns:`` declares are declared (urdfdom's
    TinyXML reads no namespaces, so ``drake:acceleration`` without ``xmlns:drake`` is plain XML to
    it), and nesting deeper than :data:`MAX_DEPTH` is refused."""
    declared = set(re.findall(r"xmlns:([A-Za-z_][\w.-]*)\s*=", text))
    undeclared = sorted({p for p in _PREFIXED.findall(text) if p not in declared and p not in ("xmlns", "xml")})
    if undeclared:
        decl = "".join(f' xmlns:{p}="urn:rptc-pin:undeclared:{p}"' for p in undeclared)
        text = re.sub(r"(<(?!\?|!)[A-Za-z_][\w.:-]*)", lambda m: m.group(1) + decl, text, count=1)
    scan = expat.ParserCreate()
    depth = [0]

    def start(tag, attrs):  # counted while expat reads, before any walk of the tree recurses
        depth[0] += 1
        if depth[0] > MAX_DEPTH:
            raise RobotLoadError(f"{label}: the XML nests elements more than {MAX_DEPTH} deep: not a {kind}")

    def end(tag):
        depth[0] -= 1

    scan.StartElementHandler, scan.EndElementHandler = start, end
    try:
        scan.Parse(text, True)
        return ET.fromstring(text)
    except (expat.ExpatError, ET.ParseError) as exc:
        raise RobotLoadError(f"{label}: malformed {kind} XML: {' '.join(str(exc).split())}") from None


def _non_finite(piece: str) -> bool:
    try:
        return not math.isfinite(float(piece))
    except ValueError:
        return False


def check_numbers(label: str, xml_root: ET.Element) -> None:
    """Every number of every link, joint and material read as urdfdom reads it, and finite; else
    a one-line error naming the element (``link 'l2' <link/inertial/mass>``) and the attribute."""
    stack = [(top, top.tag, f"{top.tag} '{top.get('name', '?')}'") for top in xml_root if top.tag in _URDF_TOP]
    while stack:
        el, path, owner = stack.pop()
        for attr, size in _NUMERIC_ATTRS.get(el.tag, {}).items():
            text = el.get(attr)
            if text is None:
                continue
            values = [urdf_number(text)] if size == 1 else _vector(text, size)
            if any(_non_finite(p) for p in text.split()):
                raise RobotLoadError(f'{label}: {owner} <{path}> {attr}="{text}" is not finite')
            if values is None or None in values:
                what = "a number" if size == 1 else f"{size} numbers separated by spaces"
                raise RobotLoadError(
                    f'{label}: {owner} <{path}> {attr}="{text}" is not {what} as urdfdom reads it (plain ASCII '
                    "decimals, no trailing space, no '_'; Pinocchio would drop the element): fix the URDF"
                )
            if not all(math.isfinite(v) for v in values):  # 1e999: a decimal, but not a finite double
                raise RobotLoadError(f'{label}: {owner} <{path}> {attr}="{text}" is not finite')
        stack.extend((c, f"{path}/{c.tag}", owner) for c in el if isinstance(c.tag, str))


def drop_vendor_extensions(label: str, xml_root: ET.Element) -> list[str]:
    """Remove what urdfdom ignores: namespaced elements and attributes (``drake:…``,
    ``{uri}tag``) and the top-level ``<gazebo>``, ``<transmission>`` and other non-URDF elements.
    Returns one notice naming those that carry dynamics (empty when none does)."""
    dynamic: list[str] = []
    for top in list(xml_root):
        if not isinstance(top.tag, str):
            continue
        if top.tag not in _URDF_TOP:
            xml_root.remove(top)
            if any(
                _carries(e.tag, e.text if len(e) == 0 else "") or any(_carries(k, v) for k, v in e.attrib.items())
                for e in top.iter()
                if isinstance(e.tag, str) and e is not top
            ):
                dynamic.append(f"<{_local(top.tag)}{_named(top)}>")
            continue
        stack = [(top, f"{top.tag} '{top.get('name', '?')}'")]
        while stack:
            el, owner = stack.pop()
            for key in [k for k in el.attrib if k.startswith("{")]:
                if _carries(key, el.attrib[key]):
                    dynamic.append(f'{owner} <{_local(el.tag)}> {_prefix(key)}{_local(key)}="{el.attrib[key]}"')
                del el.attrib[key]
            for child in list(el):
                if isinstance(child.tag, str) and child.tag.startswith("{"):
                    el.remove(child)
                    if _carries(child.tag, child.text) or any(_carries(k, v) for k, v in child.attrib.items()):
                        dynamic.append(f"{owner} <{_prefix(child.tag)}{_local(child.tag)}>")
                elif isinstance(child.tag, str):
                    stack.append((child, owner))
    if not dynamic:
        return []
    return [
        f"{label}: ignored, as urdfdom does, vendor extensions that carry dynamics: {'; '.join(dynamic)} "
        "(give friction and armature in the config's [plant] / an SRDF's rotor_params instead)"
    ]


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _prefix(tag: str) -> str:
    m = re.match(r"\{urn:rptc-pin:undeclared:([^}]*)\}", tag)
    return f"{m.group(1)}:" if m else ""


def _named(el: ET.Element) -> str:
    name = el.get("name") or el.get("reference")
    return f" '{name}'" if name else ""


def check_tree(label: str, xml_root: ET.Element) -> None:
    """The links and joints form a tree: every joint names a parent and a child, no link is the
    child of two joints, and no chain of joints comes back to where it started (Pinocchio's URDF
    reader recurses into a cycle until it crashes)."""
    parent_of: dict[str, tuple[str, str]] = {}  # child link: (parent link, joint)
    for joint in xml_root.findall("joint"):
        jname = joint.get("name", "?")
        p, c = joint.find("parent"), joint.find("child")
        if p is None or c is None or not p.get("link") or not c.get("link"):
            raise RobotLoadError(f"{label}: joint '{jname}' needs <parent link=...> and <child link=...>")
        parent, child = p.get("link"), c.get("link")
        if parent == child:
            raise RobotLoadError(f"{label}: joint '{jname}' has link '{child}' as its own parent (a cycle)")
        if child in parent_of:
            raise RobotLoadError(
                f"{label}: link '{child}' is the child of two joints ('{parent_of[child][1]}' and '{jname}'): "
                "a URDF is a tree"
            )
        parent_of[child] = (parent, jname)
    for start in parent_of:
        seen = [start]
        link = start
        while link in parent_of:
            link = parent_of[link][0]
            if link == start:
                joints = [parent_of[x][1] for x in seen]
                raise RobotLoadError(
                    f"{label}: the joints {', '.join(repr(j) for j in joints)} form a cycle "
                    f"(link '{start}' is its own ancestor): a URDF is a tree"
                )
            if link in seen:
                break  # a cycle above, found from its own links
            seen.append(link)


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _skew(c: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def _spatial(mass: float, com: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """The 6×6 spatial inertia (linear block first, Pinocchio's layout) of a body of ``mass`` [kg]
    at ``com`` (3,) [m] with ``inertia`` (3, 3) [kg·m²] about its COM; no physicality check."""
    S = _skew(com)
    return np.block([[mass * np.eye(3), -mass * S], [mass * S, inertia - mass * S @ S]])


def link_inertial(link: ET.Element) -> tuple[float, np.ndarray, np.ndarray] | None:
    """A link's ``<inertial>`` as read by the grammar: mass [kg], COM (3,) [m] and inertia about
    the COM (3, 3) [kg·m²], both in the link frame; None when it has none."""
    inertial = link.find("inertial")
    if inertial is None:
        return None
    mass_el = inertial.find("mass")
    mass = urdf_number(mass_el.get("value", "0")) if mass_el is not None else 0.0
    el = inertial.find("inertia")
    v = {k: (urdf_number(el.get(k, "0")) if el is not None else 0.0) for k in _INERTIA_KEYS}
    inertia = np.array(
        [[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]]
    )  # (3, 3) [kg·m²] about the COM, in the inertial frame
    origin = inertial.find("origin")
    xyz = _vector(origin.get("xyz", "0 0 0"), 3) if origin is not None else [0.0] * 3
    rpy = _vector(origin.get("rpy", "0 0 0"), 3) if origin is not None else [0.0] * 3
    R = pin.rpy.rpyToMatrix(np.array(rpy))
    return float(mass), np.array(xyz), R @ inertia @ R.T


def check_built_inertias(label: str, model: pin.Model, xml_root: ET.Element, rtol: float = 1e-9) -> None:
    """Each moving body of ``model`` carries the sum of the ``<inertial>`` elements of the links
    welded to it (as this module reads them), to ``rtol`` of the robot's largest body; else a
    one-line error naming the body. Independent of how Pinocchio read the file."""
    expected = [np.zeros((6, 6)) for _ in range(model.njoints)]  # spatial inertia in each joint frame
    for link in xml_root.findall("link"):
        got = link_inertial(link)
        name = link.get("name", "")
        if got is None or not model.existFrame(name, pin.FrameType.BODY):
            continue
        mass, com, inertia = got
        frame = model.frames[model.getFrameId(name, pin.FrameType.BODY)]
        R, p = frame.placement.rotation, frame.placement.translation
        expected[frame.parentJoint] += _spatial(mass, R @ com + p, R @ inertia @ R.T)
    scale = max((float(np.abs(expected[j]).max()) for j in range(1, model.njoints)), default=0.0)
    scale = max(scale, 1e-300)
    for j in range(1, model.njoints):
        got, want = model.inertias[j], expected[j]
        gap = float(np.abs(got.matrix() - want).max()) / scale
        if not gap <= rtol:
            m = want[0, 0]
            com = np.array([want[5, 1], want[3, 2], want[4, 0]]) / m if m > 0 else np.zeros(3)  # m·[c]× block
            raise RobotLoadError(
                f"{label}: Pinocchio's reading of the body moved by joint '{model.names[j]}' (mass {got.mass:.6g} kg, "
                f"COM {np.round(got.lever, 6).tolist()} m) differs from the URDF's <inertial> values (mass "
                f"{m:.6g} kg, COM {np.round(com, 6).tolist()} m): refused"
            )
