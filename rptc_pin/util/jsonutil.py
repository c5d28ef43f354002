"""JSON helpers shared by logs, results and sweeps: numpy values and paths as plain JSON."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["describe", "json_default"]


def json_default(obj: Any) -> Any:
    """``default=`` hook for :func:`json.dumps`: arrays → lists, numpy scalars → Python, paths → str."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def describe(obj: Any) -> dict[str, Any]:
    """``{"kind": obj.kind, field: value, …}`` of a frozen dataclass, arrays as lists."""
    d: dict[str, Any] = {"kind": obj.kind}
    for f in dataclasses.fields(obj):
        val = getattr(obj, f.name)
        d[f.name] = val.tolist() if isinstance(val, np.ndarray) else val
    return d
