"""The rule for numbers a user writes (a config, ``--set``): a number is a finite int or float,
never a bool or a string, and a list of them is flat. One place, so that every table of the
config refuses ``nan``, ``inf``, ``"2"``, ``true`` and ``[[1.0]]`` with the same one-line error."""

from __future__ import annotations

import math

import numpy as np

from .errors import ConfigError

__all__ = ["finite_number", "finite_numbers"]


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def finite_number(x, key: str) -> float:
    """``x`` as a finite float, or ``ConfigError: <key> must be a finite number, got …``."""
    if not _is_number(x) or not math.isfinite(float(x)):
        raise ConfigError(f"{key} must be a finite number, got {x!r}")
    return float(x)


def finite_numbers(x, key: str) -> np.ndarray:
    """A number or a flat list of numbers as a float array (0-d or 1-d), every entry finite."""
    if isinstance(x, (list, tuple, np.ndarray)):
        items = list(np.asarray(x, dtype=object).ravel()) if isinstance(x, np.ndarray) else list(x)
        if isinstance(x, np.ndarray) and x.ndim > 1 or not all(_is_number(v) for v in items):
            raise ConfigError(f"{key} must be a number or a flat list of numbers, got {x!r}")
        arr = np.array([float(v) for v in items], dtype=float)
    else:
        arr = np.asarray(finite_number(x, key))
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{key} must be finite, got {x!r}")
    return arr
