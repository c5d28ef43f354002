"""The rule for numbers a user writes (a config, ``--set``): a number is a finite int or float,
never a bool or a string, and a list of them is flat. One place, so that every table of the
config refuses ``nan``, ``inf``, ``"2"``, ``true`` and ``[[1.0]]`` with the same one-line error."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError

__all__ = ["finite_number", "finite_numbers"]


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def finite_number(x, key: str) -> float:
    """``x`` as a finite float, or ``ConfigError: <key> must be a finite number, got …``."""
    if not _is_number(x) or not math.isfinite(float(x)):
        raise ConfigError(f"{key} must be a finite number, got {x!r}")
    return float(x)


def finite_numbers(x, key: str, *, max_ndim: int = 1) -> np.ndarray:
    """A number or a list of numbers (flat; nested to ``max_ndim`` levels of equal lengths where
    a table is meant, e.g. a disturbance's amplitude per frequency and joint) as a float array,
    every entry finite and a number."""
    shape = "a flat list" if max_ndim == 1 else f"a list (up to {max_ndim} levels, rows of one length)"
    if isinstance(x, (list, tuple, np.ndarray)):
        try:
            arr = np.asarray(x, dtype=object)
        except ValueError:  # ragged
            raise ConfigError(f"{key} must be a number or {shape} of numbers, got {x!r}") from None
        if arr.ndim > max_ndim or not all(_is_number(v) for v in arr.ravel()):
            raise ConfigError(f"{key} must be a number or {shape} of numbers, got {x!r}")
        arr = arr.astype(float)
    else:
        arr = np.asarray(finite_number(x, key))
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{key} must be finite, got {x!r}")
    return arr
