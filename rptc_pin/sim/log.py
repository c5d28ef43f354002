"""The simulation log: every sample of one closed-loop run, with save/load to ``.npz``.

Arrays have one row per sample k = 0 … T−1 at ``t[k] = k·dt``:

======================  ==========  =====================================================
name                    shape       meaning
======================  ==========  =====================================================
``t``                   (T,)        sample time [s]
``q``, ``v``            (T, n)      joint position [rad] and velocity [rad/s] of the plant
``q_d``, ``v_d``,       (T, n)      desired position, velocity, acceleration
``a_d``
``u``                   (T, n)      torque applied (after saturation) over [t_k, t_k+1) [N·m]
``u_cmd``               (T, n)      torque the controller asked for (before saturation)
``saturated``           (T, n)      bool: u_cmd was clipped at the effort limit
``d``                   (T, n)      external disturbance at t_k [N·m]
``e``, ``e_dot``        (T, n)      derived: q − q_d, v − v_d
======================  ==========  =====================================================

plus ``extras`` (controller internals such as χ, each (T, m)) and ``meta`` (label, robot,
controller, dt, substeps, diverged, t_fail, reason, sim_wall_s, steps, …).

A diverged run keeps the samples up to the last finite one; ``meta["diverged"]`` is True and
``meta["t_fail"]`` the time it failed.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import ResultError
from ..util.jsonutil import json_default

__all__ = ["SimLog", "batch_buffer"]

_ARRAYS = ("t", "q", "v", "q_d", "v_d", "a_d", "u", "u_cmd", "saturated", "d")


def batch_buffer(batch: int, T: int, m: int) -> np.ndarray:
    """A NaN-filled log buffer of ``batch`` runs stepped together, indexed ``[b, k, :]`` (B, T, m)
    but stored time-major: it is the (B, T, m) transposed view of a C-ordered (T, B, m) array.

    A batched loop writes sample k of every run at once; time-major, those B rows are one
    contiguous block, where a run-major (B, T, m) array scatters them over B pages, and the
    scattered writes of two processes side by side (the sweep's case) slow each other down
    (docs/performance.md).
    """
    return np.full((T, batch, m), np.nan).transpose(1, 0, 2)


def _frozen(x: np.ndarray) -> np.ndarray:
    x.setflags(write=False)
    return x


@dataclass(frozen=True, eq=False)
class SimLog:
    """One closed-loop run. Arrays are read-only; see the module docstring for shapes."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_d: np.ndarray
    v_d: np.ndarray
    a_d: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    saturated: np.ndarray
    d: np.ndarray
    meta: dict = field(default_factory=dict)
    extras: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in _ARRAYS:
            getattr(self, name).setflags(write=False)
        for arr in self.extras.values():
            arr.setflags(write=False)

    @cached_property
    def e(self) -> np.ndarray:
        """Position error e = q − q_d, eq. (5), (T, n) [rad] (computed once, read-only)."""
        return _frozen(self.q - self.q_d)

    @cached_property
    def e_dot(self) -> np.ndarray:
        """Velocity error ė = q̇ − q̇_d, eq. (5), (T, n) [rad/s] (computed once, read-only)."""
        return _frozen(self.v - self.v_d)

    @property
    def n(self) -> int:
        """Degrees of freedom."""
        return self.q.shape[1]

    @property
    def label(self) -> str:
        """The run's label (``meta["label"]``)."""
        return str(self.meta.get("label", ""))

    @property
    def diverged(self) -> bool:
        """Whether the run stopped early on a non-finite or overflowing value."""
        return bool(self.meta.get("diverged", False))

    def save(self, path: str | Path) -> Path:
        """Write the log to ``path`` (``.npz``); the file is written whole or not at all."""
        from ..scenario.outdir import atomic_write

        path = Path(path)
        arrays = {name: getattr(self, name) for name in _ARRAYS}
        arrays.update({f"extra__{k}": v for k, v in self.extras.items()})
        arrays["meta_json"] = np.array(json.dumps(self.meta, default=json_default))
        with atomic_write(path, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimLog:
        """Read a log written by :meth:`save`."""
        path = Path(path)
        if not path.exists():
            raise ResultError(f"log '{path}' does not exist")
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {name: np.array(z[name]) for name in _ARRAYS}
                extras = {k[len("extra__") :]: np.array(z[k]) for k in z.files if k.startswith("extra__")}
                meta = json.loads(str(z["meta_json"]))
        except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            msg = " ".join(str(exc).split()) or type(exc).__name__
            raise ResultError(f"log '{path}' is not an rptc-pin log (truncated or corrupt?): {msg}") from None
        return cls(**arrays, meta=meta, extras=extras)
