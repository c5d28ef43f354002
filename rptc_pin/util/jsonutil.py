"""JSON helpers shared by logs, results and sweeps: numpy values and paths as plain JSON."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["describe", "dumps", "finite_json", "json_default"]


def json_default(obj: Any) -> Any:
    """``default=`` hook for :func:`json.dumps`: arrays → lists, numpy scalars → Python, paths → str."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def finite_json(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, ±inf; also inside arrays and numpy scalars) as
    None, so that strict JSON parsers (jq, JavaScript) read it: JSON has no NaN or Infinity."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    if isinstance(obj, (np.ndarray, np.generic)):
        return finite_json(obj.tolist())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return finite_json(dataclasses.asdict(obj))
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """Strict JSON text of ``obj``: non-finite numbers as null (:func:`finite_json`), numpy values
    and paths as plain JSON (:func:`json_default`)."""
    return json.dumps(finite_json(obj), default=json_default, allow_nan=False, **kwargs)


def describe(obj: Any) -> dict[str, Any]:
    """``{"kind": obj.kind, field: value, …}`` of a frozen dataclass, arrays as lists."""
    d: dict[str, Any] = {"kind": obj.kind}
    for f in dataclasses.fields(obj):
        val = getattr(obj, f.name)
        d[f.name] = val.tolist() if isinstance(val, np.ndarray) else val
    return d
