"""Where a URDF's visual meshes are: resolved and checked before any work that needs them.

Playback (``run --html``, ``play``, ``export-html``) draws the meshes of each link's
``<visual>``. They are found here, once, before anything is simulated or drawn, and the URDF
text given to Pinocchio names each one by its checked absolute path (so nothing else is read):

* ``package://NAME/rest`` is looked up as ``D/NAME/rest`` in the folders D given by the user
  (``package_dirs``, ``--package-dir``), then in the automatic ones: every ancestor folder of the
  URDF up to the parent of its package (the nearest folder with a ``package.xml``), which finds
  the URDF's own package and its sibling packages, and the folders of ``ROS_PACKAGE_PATH``;
* ``file://path`` and plain paths are relative to the URDF's folder (or absolute).

**Package roots.** A mesh may only be read from inside a *package root*: the folder ``D/NAME``
of a package a URI names, the URDF's own package (or its folder when it has none), or a folder
the user gave. A path that leaves them (``package://pkg/../../secret``, ``/etc/…``, a symlink
out) is refused unless ``allow_outside`` (``--allow-outside-meshes``): a playback file embeds
what it reads.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote

from ..errors import RobotLoadError

__all__ = ["MeshMissingError", "MeshPlan", "mesh_file", "package_search_dirs", "resolve_meshes"]


class MeshMissingError(RobotLoadError):
    """A mesh file (or the package that should hold it) is not there; playback can draw the robot
    from its kinematics instead (:mod:`rptc_pin.playback.fallback`). A mesh outside the package
    roots is a plain :class:`RobotLoadError`: never drawn around."""


@dataclass(frozen=True)
class MeshPlan:
    """The visual meshes of a URDF, resolved.

    Attributes:
        xml: the URDF text with every visual mesh filename replaced by its absolute path.
        files: the mesh files, in document order (each once).
        roots: the package roots the files were checked against.
    """

    xml: str
    files: tuple[Path, ...]
    roots: tuple[Path, ...]


def _own_package(urdf_path: Path) -> Path | None:
    for cand in (urdf_path.parent, *urdf_path.parent.parents):
        if (cand / "package.xml").is_file():
            return cand
    return None


def package_search_dirs(urdf_path: Path, user_dirs: Sequence[str | Path] = ()) -> list[Path]:
    """The folders D in which ``package://NAME`` is looked up as ``D/NAME``, in order."""
    urdf_path = Path(urdf_path).resolve()
    own = _own_package(urdf_path)
    stop = (own.parent if own is not None else urdf_path.parent.parent).resolve()
    auto = []
    for cand in (urdf_path.parent, *urdf_path.parent.parents):
        auto.append(cand.parent)  # D/NAME == cand: the URDF's own package; D/OTHER: a sibling
        if cand.parent == stop or cand.parent == cand:
            break
    ros = [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    out: list[Path] = []
    for d in [*map(Path, user_dirs), *auto, *ros]:
        d = d.expanduser().resolve()
        if d not in out:
            out.append(d)
    return out


def _inside(path: Path, roots: Sequence[Path]) -> bool:
    return any(path == r or path.is_relative_to(r) for r in roots)


def resolve_meshes(
    urdf_xml: str,
    urdf_path: str | Path,
    *,
    package_dirs: Sequence[str | Path] = (),
    allow_outside: bool = False,
    label: str | None = None,
) -> MeshPlan:
    """Find and check every visual mesh of a URDF (see the module docstring for the rules).

    Args:
        urdf_xml: the URDF text (as built by :func:`rptc_pin.model.robot.load_robot`).
        urdf_path: the URDF file; relative mesh paths and the automatic package folders follow
            from it.
        package_dirs: extra folders D holding packages as ``D/NAME`` (searched first; each is
            also a package root).
        allow_outside: read meshes outside the package roots too.
        label: how the robot is named in errors (default the URDF path).

    Raises:
        RobotLoadError: a mesh is missing (the message says where it was looked for and how
            to give the folder), leaves the package roots, or has an unsupported URI.
    """
    urdf_path = Path(urdf_path).resolve()
    label = label or str(urdf_path)
    own = _own_package(urdf_path)
    user = [Path(d).expanduser().resolve() for d in package_dirs]
    for d in user:
        if not d.is_dir():
            raise RobotLoadError(f"--package-dir '{d}' is not a folder")
    search = package_search_dirs(urdf_path, package_dirs)
    roots: list[Path] = [*user, (own or urdf_path.parent).resolve()]
    root = ET.fromstring(urdf_xml)
    files: list[Path] = []
    for link in root.findall("link"):
        for mesh in link.findall("visual/geometry/mesh"):
            uri = mesh.get("filename", "")
            where = f"{label}: link '{link.get('name', '?')}' visual mesh '{uri}'"
            path, pkg_root = _locate(where, uri, urdf_path, search)
            if pkg_root is not None and pkg_root not in roots:
                roots.append(pkg_root)
            if not allow_outside and not _inside(path, roots):
                raise RobotLoadError(
                    f"{where} resolves to '{path}', outside the robot's package roots "
                    f"({', '.join(map(str, roots))}): playback reads no file there unless allowed "
                    "(--allow-outside-meshes, or --package-dir the folder)"
                )
            mesh.set("filename", str(path))
            if path not in files:
                files.append(path)
    return MeshPlan(ET.tostring(root, encoding="unicode"), tuple(files), tuple(roots))


def _plain_package(where: str, pkg: str) -> None:
    """A package name is one plain path component: not empty, not ``.``/``..``, no separator."""
    if not pkg or pkg in (".", "..") or "/" in pkg or "\\" in pkg or "\0" in pkg:
        raise RobotLoadError(f"{where}: '{pkg}' is not a package name (one plain folder name)")


def _locate(where: str, uri: str, urdf_path: Path, search: Sequence[Path]) -> tuple[Path, Path | None]:
    """The file a mesh URI names and the package root it was found in (None for a plain path)."""
    if uri.startswith("package://"):
        pkg, _, rest = uri[len("package://") :].partition("/")
        pkg = unquote(pkg)
        _plain_package(where, pkg)
        tried = [d / pkg for d in search]
        hits = [t for t in tried if t.is_dir()]
        if not hits:
            raise MeshMissingError(
                f"{where}: package '{pkg}' not found (looked in {', '.join(map(str, search))}); "
                f"give the folder that holds '{pkg}/' with --package-dir DIR"
            )
        cands = [(h / unquote(rest), h.resolve()) for h in hits]
        found = next(((p, r) for p, r in cands if p.exists()), None)
        if found is None:
            raise MeshMissingError(
                f"{where}: no such file (looked in {', '.join(str(p) for p, _ in cands)}); "
                f"give the folder that holds '{pkg}/' with --package-dir DIR"
            )
        path, pkg_root = found[0].resolve(), found[1]
    elif "://" in uri and not uri.startswith("file://"):
        raise RobotLoadError(f"{where}: only package://, file:// and plain paths are supported")
    else:
        raw = Path(unquote(uri[len("file://") :] if uri.startswith("file://") else uri))
        path = (raw if raw.is_absolute() else urdf_path.parent / raw).resolve()
        pkg_root = None
        if not path.exists():
            raise MeshMissingError(f"{where}: no such file '{path}'")
    if not path.is_file():
        raise RobotLoadError(f"{where}: '{path}' is not a file")
    return path, pkg_root


def mesh_file(uri: str, urdf_path: str | Path, *, package_dirs: Sequence[str | Path] = (), label: str = "") -> Path:
    """The file a URDF mesh URI names (``package://``, ``file://`` or a plain path), found as
    :func:`resolve_meshes` finds visual meshes (for reading a collision mesh's volume, say)."""
    urdf_path = Path(urdf_path).resolve()
    search = package_search_dirs(urdf_path, package_dirs)
    return _locate(f"{label or urdf_path}: mesh '{uri}'", uri, urdf_path, search)[0]
