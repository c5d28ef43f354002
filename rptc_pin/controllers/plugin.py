"""Plug-in controllers: a config names a class outside the registry by an import spec.

Two spellings of ``controller`` in a config's ``[[runs]]``:

* ``"package.module:ClassName"``: imported with :func:`importlib.import_module` (the module must
  be importable where the run happens, e.g. installed or on ``PYTHONPATH``);
* ``"path/to/file.py:ClassName"``: the file is loaded directly; a relative path is resolved
  against the config file's folder.

:func:`canonical_spec` turns either into the string the run carries from then on (a file as an
absolute path), so a sweep's worker process, or a Dask worker, re-imports the same class from
the same string: no class object is ever pickled. The class must follow the interface of
:class:`~rptc_pin.controllers.base.Controller` (:func:`check_interface`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import inspect
import sys
from pathlib import Path

from ..errors import ConfigError
from .base import Controller, Params

__all__ = ["canonical_spec", "check_interface", "is_plugin_spec", "load_plugin"]


def is_plugin_spec(spec: str) -> bool:
    """Whether ``spec`` names a plug-in (``module:Class`` or ``file.py:Class``), not a registry name."""
    return ":" in spec


def _split(spec: str) -> tuple[str, str, bool]:
    """(module or file, class name, is_file) of a plug-in spec, or a ConfigError naming it."""
    where, _, cls = spec.rpartition(":")
    if not where or not cls.isidentifier():
        raise ConfigError(f"controller {spec!r}: expected 'package.module:ClassName' or 'path/to/file.py:ClassName'")
    is_file = where.endswith(".py") or "/" in where or "\\" in where
    if not is_file and not all(part.isidentifier() for part in where.split(".")):
        raise ConfigError(f"controller {spec!r}: {where!r} is neither a module name nor a .py file")
    return where, cls, is_file


def canonical_spec(spec: str, base: Path | None = None) -> str:
    """The spec a run carries: ``module:Class`` as given, ``file.py:Class`` with the file's
    absolute path (a relative one is taken from ``base``, the config's folder, or the current
    directory)."""
    where, cls, is_file = _split(spec)
    if not is_file:
        return spec
    path = Path(where).expanduser()
    if not path.is_absolute():
        path = (base if base is not None else Path.cwd()) / path
    return f"{path.resolve()}:{cls}"


def _load_file(path: Path, spec: str):
    if not path.is_file():
        raise ConfigError(f"controller {spec!r}: file '{path}' does not exist")
    # one module per file version, named after its path and stamp: loading it again (a second
    # config, a worker that already ran a chunk) returns the same module and so the same class,
    # while an edited file (a notebook session) is loaded afresh
    st = path.stat()
    key = f"{path}\0{st.st_mtime_ns}\0{st.st_size}"
    name = "rptc_pin_plugin_" + hashlib.sha256(key.encode()).hexdigest()[:16]
    module = sys.modules.get(name)
    if module is not None:
        return module
    loader_spec = importlib.util.spec_from_file_location(name, path)
    if loader_spec is None or loader_spec.loader is None:
        raise ConfigError(f"controller {spec!r}: '{path}' cannot be loaded as a Python module")
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[name] = module  # before running it: dataclasses look their module up there
    try:
        loader_spec.loader.exec_module(module)
    except Exception as exc:  # noqa: BLE001 - any failure of the user's file becomes one line
        del sys.modules[name]
        raise ConfigError(f"controller {spec!r}: importing '{path}' failed: {type(exc).__name__}: {exc}") from None
    return module


def _import(module_name: str, spec: str):
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise ConfigError(f"controller {spec!r}: cannot import {module_name!r} ({exc})") from None
    except Exception as exc:  # noqa: BLE001 - any failure of the user's module becomes one line
        cause = f"{type(exc).__name__}: {exc}"
        raise ConfigError(f"controller {spec!r}: importing {module_name!r} failed: {cause}") from None


def load_plugin(spec: str) -> type[Controller]:
    """The controller class a plug-in spec names, imported and checked (:func:`check_interface`).

    Raises:
        ConfigError: one line naming the spec and the cause (bad spec, missing file, import
            error, no such class, or a class that does not follow the interface).
    """
    where, cls_name, is_file = _split(spec)
    module = _load_file(Path(where), spec) if is_file else _import(where, spec)
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise ConfigError(f"controller {spec!r}: {where!r} has no attribute {cls_name!r}")
    check_interface(cls, spec)
    return cls


def check_interface(cls: object, spec: str) -> None:
    """Check that ``cls`` follows the controller interface of :class:`Controller`: a concrete
    subclass (``compute_torque`` implemented) with a string ``name`` and a ``Params`` that is a
    dataclass subclass of :class:`~rptc_pin.controllers.base.Params`.

    Raises:
        ConfigError: naming ``spec`` and the first rule broken.
    """
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise ConfigError(f"controller {spec!r}: not a subclass of rptc_pin.controllers.Controller")
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
        raise ConfigError(f"controller {spec!r}: does not implement {missing}")
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise ConfigError(f'controller {spec!r}: needs a class attribute name = "..." (a non-empty string)')
    p = getattr(cls, "Params", None)
    if not (isinstance(p, type) and issubclass(p, Params) and dataclasses.is_dataclass(p)):
        raise ConfigError(f"controller {spec!r}: Params must be a dataclass subclassing rptc_pin.controllers.Params")
