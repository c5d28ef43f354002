"""The plant seam: what the simulator needs of the true plant, and the zero-order hold any plant reuses.

:class:`Plant` is what the simulator needs of the true plant: start B states, advance the
running ones over one sample under held commands, drop failed ones. Only the simulator calls
it. Everything that acts between the commanded torque and the rigid-body dynamics belongs
behind this seam (saturation, friction, actuator lag, delays, a second engine such as MuJoCo):
one place, the same loop. :func:`hold` is the zero-order hold's compiled kernel (:func:`hold_row`
its one-state form), for any plant to reuse, and :class:`HeldTorqueRun` the base of a plant that
only needs the held torque (it does the hold).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

import numpy as np
from numba import njit

from ..sim.log import batch_buffer
from ..util.jit import entry_point
from .disturbances import Disturbance

__all__ = ["HeldTorqueRun", "Plant", "PlantRun", "STATE_LIMIT", "hold", "hold_row", "load_hold_kernels"]

#: A run whose |q| [rad] or |q̇| [rad/s] exceeds this is declared diverged.
STATE_LIMIT = 1e6


# --- the plant seam --------------------------------------------------------------------------


class PlantRun(ABC):
    """B states of a plant being simulated (made by :meth:`Plant.start`).

    Attributes:
        q, v: (B, n) views of the current states [rad], [rad/s]; rows 0 … m−1 are the running
            states. Laws read them (:class:`~rptc_pin.controllers.base.StateViews`).
        d: the external torque at the sample times, (steps + 1, n) [N·m], for the log.
        extras: signals of the plant worth logging, name → (B, T, m) array filled at
            ``[rows[i], k]`` (e.g. the applied and the friction torque); none by default.
    """

    q: np.ndarray
    v: np.ndarray
    d: np.ndarray
    extras: Mapping[str, np.ndarray] = MappingProxyType({})

    @abstractmethod
    def stepper(self, m: int, command: np.ndarray) -> Callable[[int], int]:
        """``advance(k) -> bad`` for the m running rows: hold the commanded torque of running row
        i, ``command[i]`` (n,) [N·m], over [t_k, t_k+1) and log it into ``UU[rows[i], k]``
        (:func:`hold`), advance the state to t_k+1, log it into ``X[rows[i], k + 1]`` (the
        arrays given to :meth:`Plant.start`). Returns 0, or > 0 when a command is not finite or
        a state is beyond the state limit (or NaN): the simulator then finds which. Made again
        whenever m changes."""

    @abstractmethod
    def hold(self, k: int, m: int, command: np.ndarray) -> int:
        """The last sample k: hold and log the commands as ``advance`` does, integrate nothing;
        returns how many are not finite."""

    @abstractmethod
    def compact(self, keep: np.ndarray) -> None:
        """Keep the running rows ``keep`` (ascending indices), moved up to rows 0 … len(keep)−1."""

    def take_io(self, sensor: Any, delay_samples: int) -> tuple[Callable[[int, int], Any] | None, int]:
        """Optional: do the loop's sensor measurement and delay line (:func:`integrate`'s
        ``measure`` and ``delay``) in this run's own kernels, fewer calls per sample; called once,
        before the loop. ``sensor``: the bound sensor (:class:`~rptc_pin.sim.sensors.BoundSensor`) or
        None; ``delay_samples``: d ≥ 0. A run that takes the sensor measures sample 0 now and
        sample k + 1 at the end of ``advance(k)``, with the sensor's own row kernel
        (:func:`~rptc_pin.sim.sensors.measure_row`: the same numbers), and moves its rows in
        :meth:`compact`; one that takes the delay holds at sample k the command given at sample
        k − d (as :func:`integrate` does) and logs every given one as its extra ``u_law``.
        Returns what the loop still does: ``measure`` (or None) and d (or 0). By default the
        run takes neither."""
        return (None if sensor is None else sensor.measure), delay_samples


class HeldTorqueRun(PlantRun):
    """A :class:`PlantRun` for a plant that only needs the held, clipped torque: this base does
    the zero-order hold (the compiled :func:`hold`: check, clip at the effort limits, log
    [u_cmd | u | clipped]) into ``torque`` before every sample; a subclass implements
    :meth:`held_stepper` and keeps ``q``, ``v``, ``d`` and the state log. (The RK4 plant does not
    use it: it folds the hold into its first kernel call.)

    Args:
        B, n: number of states and DOF.
        effort_limit: (n,) [N·m], or empty for no saturation.
        UU: (B, T, 3n) the command log; rows: (B,) the log rows (both as given to ``start``).
    """

    def __init__(self, B: int, n: int, effort_limit: np.ndarray, UU: np.ndarray, rows: np.ndarray) -> None:
        self.torque = np.zeros((B, n))  # the held (clipped) torque of running row i [N·m]
        self._hold_args = (np.ascontiguousarray(effort_limit, dtype=np.float64), UU, rows, self.torque)
        load_hold_kernels()
        self._hold = entry_point(hold, 0, 0, self.torque, *self._hold_args)

    @abstractmethod
    def held_stepper(self, m: int) -> Callable[[int], int]:
        """``advance(k) -> bad`` for the m running rows: each state from t_k to t_k+1 under
        ``torque[i]``, logged into ``X[rows[i], k + 1]``; returns how many rows are beyond the
        state limit (or NaN)."""

    def stepper(self, m: int, command: np.ndarray) -> Callable[[int], int]:
        held, kernel, (lim, UU, rows, Ua) = self.held_stepper(m), self._hold, self._hold_args

        def advance(k: int) -> int:
            return kernel(k, m, command, lim, UU, rows, Ua) + held(k)

        return advance

    def hold(self, k: int, m: int, command: np.ndarray) -> int:
        return self._hold(k, m, command, *self._hold_args)

    def compact(self, keep: np.ndarray) -> None:
        """Subclasses compact their states too (and call this)."""
        self.torque[: len(keep)] = self.torque[keep]


class Plant(ABC):
    """The true plant: what the simulator advances under the controller's commands."""

    #: Degrees of freedom (velocity dimension).
    n: int

    @abstractmethod
    def start(
        self,
        q0: np.ndarray,
        v0: np.ndarray,
        *,
        dt: float,
        substeps: int,
        steps: int,
        disturbance: Disturbance,
        effort_limit: np.ndarray,
        X: np.ndarray,
        UU: np.ndarray,
        rows: np.ndarray,
        state_limit: float,
        num_threads: int,
    ) -> PlantRun:
        """Start B states (q0, v0: (B, n)) for ``steps`` samples of ``dt`` [s], ``substeps``
        integration steps each, under the external torque ``disturbance``, with commands clipped
        at ``effort_limit`` ((n,) [N·m], or empty: no saturation). The run logs into ``X``
        ((B, T, 2n) [q | q̇]) and ``UU`` ((B, T, 3n) [u_cmd | u | clipped]) at the log rows
        ``rows`` (compacted by the simulator), and flags states beyond ``state_limit``."""

    def describe(self) -> dict[str, Any]:
        """What the log's meta records about the plant."""
        return {}


_loaded = False


def load_hold_kernels() -> None:
    """Compile the hold kernels, or load them from numba's cache, for the layouts a run passes
    (time-major logs are C-ordered for B = 1, strided for B ≥ 2): outside any timed loop."""
    global _loaded
    if _loaded:
        return
    for B in (1, 2):
        A, UU, rows = np.zeros((B, 1)), batch_buffer(B, 2, 3), np.zeros(B, dtype=np.int64)
        for lim in (np.ones(1), np.empty(0)):
            entry_point(hold, 0, 0, A, lim, UU, rows, A)
            entry_point(hold_row, 0, 0, A[0], lim, UU[0], 0, A[0])
    _loaded = True


@njit(cache=True)
def hold_row(k, m, u, lim, UU, r, applied) -> int:
    """The zero-order hold of one command u (n,) at sample k: 1 if it is not finite (nothing
    written), else 0 with UU[k] = [u_cmd | u | clipped], u = clip(u_cmd, −lim, lim) when ``lim``
    is not empty (else u = u_cmd), and applied = u."""
    n = u.shape[0]
    for i in range(n):
        if not math.isfinite(u[i]):
            return 1
    sat = lim.shape[0] > 0
    for i in range(n):
        x = u[i]
        UU[k, i] = x
        if sat:
            y = min(max(x, -lim[i]), lim[i])  # as numpy.clip
            UU[k, 2 * n + i] = 1.0 if y != x else 0.0
            x = y
        else:
            UU[k, 2 * n + i] = 0.0
        UU[k, n + i] = x
        applied[i] = x
    return 0


@njit(cache=True)
def hold(k, m, U, lim, UU, rows, applied) -> int:
    """:func:`hold_row` of the m running rows: U[b] (B, n) logged into UU[rows[b]] ((B, T, 3n)),
    applied[b]; returns how many commands are not finite."""
    bad = 0
    for b in range(m):
        bad += hold_row(k, 1, U[b], lim, UU[rows[b]], 0, applied[b])
    return bad
