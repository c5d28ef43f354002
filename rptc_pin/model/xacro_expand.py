"""A ``.xacro`` / ``.urdf.xacro`` model expanded into URDF text, without a ROS installation.

The expansion is ROS's own ``xacro`` (the PyPI package, brought by ``xacrodoc``), run on the
file itself so that relative ``<xacro:include>`` paths are the file's. ``$(find NAME)`` is the
folder of package NAME, found as ``package://NAME`` meshes are (:mod:`rptc_pin.model.meshes`): ``D/NAME``
for each ``--package-dir D`` (``package_dirs``), then the file's own package (the nearest folder
with a ``package.xml``, by the name that file declares and by its folder name) and its siblings,
then ``ROS_PACKAGE_PATH``. ``$(arg NAME)`` takes ``--xacro-arg NAME=VALUE`` (``xacro_args``).

xacro keeps its state in module globals, so one expansion runs at a time (a lock).
"""

from __future__ import annotations

import contextlib
import io
import re
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..errors import RobotLoadError
from .meshes import package_search_dirs

__all__ = ["expand_xacro", "is_xacro"]

_LOCK = threading.Lock()


def is_xacro(path: str | Path) -> bool:
    """Whether ``path`` names a xacro file (``.xacro``, ``.urdf.xacro``)."""
    return str(path).endswith(".xacro")


def _packages(path: Path, package_dirs: Sequence[str | Path]) -> dict[str, str]:
    """Package name → folder, for ``$(find NAME)``: every sub-folder of each search folder, and the
    file's own package also under the name its package.xml declares."""
    found: dict[str, str] = {}
    for d in reversed(package_search_dirs(path, package_dirs)):  # earlier folders win
        with contextlib.suppress(OSError):
            for sub in d.iterdir():
                if sub.is_dir():
                    found[sub.name] = str(sub)
    for cand in (path.parent, *path.parent.parents):
        xml = cand / "package.xml"
        if xml.is_file():
            with contextlib.suppress(OSError, UnicodeDecodeError):
                m = re.search(r"<name>\s*([^<\s]+)\s*</name>", xml.read_text(encoding="utf-8"))
                if m:
                    found[m.group(1)] = str(cand)
            break
    return found


def expand_xacro(
    label: str, path: Path, *, args: Mapping[str, str] | None = None, package_dirs: Sequence[str | Path] = ()
) -> str:
    """The URDF text of the xacro file ``path`` with ``args`` (``$(arg NAME)``).

    Raises:
        RobotLoadError: xacro is not installed, a package or an argument is missing, or the
            file does not expand (xacro's message, on one line).
    """
    try:
        import xacro
        import xacrodoc  # noqa: F401  (routes xacro's $(find) through xacrodoc.packages)
        from xacrodoc import packages
    except ImportError:
        raise RobotLoadError(
            f"{label}: a .xacro model needs the optional 'xacrodoc' package: pip install 'rptc-pin[xacro]'"
        ) from None
    path = Path(path).resolve()
    mapping = _packages(path, package_dirs)
    said = io.StringIO()
    with _LOCK:
        packages.reset()
        packages.update_package_cache(mapping)
        try:
            with contextlib.redirect_stderr(said), contextlib.redirect_stdout(said):
                doc = xacro.process_file(str(path), mappings={str(k): str(v) for k, v in (args or {}).items()})
            return doc.toxml()
        except Exception as exc:  # xacro raises XacroException, NameError, IOError, wrapped errors, ...
            msg = " ".join(str(exc).split()) or type(exc).__name__
            missing = re.search(r"Package not found: (\S+)", msg)
            if missing:
                pkg = missing.group(1)
                raise RobotLoadError(
                    f"{label}: xacro: package '{pkg}' not found for $(find {pkg}) (looked in "
                    f"{', '.join(map(str, package_search_dirs(path, package_dirs)))}); give the folder that holds "
                    f"'{pkg}/' with --package-dir DIR"
                ) from None
            extra = " ".join(said.getvalue().split())
            if "Undefined substitution argument" in msg or "arg" in msg and "not defined" in msg:
                msg += " (give it with --xacro-arg NAME=VALUE)"
            raise RobotLoadError(
                f"{label}: xacro cannot expand the file: {msg}{'; ' + extra if extra else ''}"
            ) from None
        finally:
            packages.reset()
