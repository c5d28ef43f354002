"""The one closed loop: B ≥ 1 states, zero-order hold, the plant behind a small seam.

Per sample k (t_k = k·dt), for every running state at once:

1. the law gives the commanded torques u_cmd of all running states
   (:class:`~rptc_pin.controllers.base.CompiledLaw`, compiled or the simulator's adapter of
   plain controllers);
2. the plant holds each command over [t_k, t_k+1) (zero-order hold): checks it, clips it at
   the effort limits when saturation is on, logs [u_cmd | u | clipped], and advances the state
   from t_k to t_k+1 under the applied u (:meth:`PlantRun.stepper`), logging the new state. At
   the last sample the command is held and logged, nothing is integrated (:meth:`PlantRun.hold`).

A state whose law cannot be evaluated (:class:`~rptc_pin.errors.DivergenceError`), whose torque
is not finite, or whose |q| or |q̇| passes :data:`STATE_LIMIT` (or turns NaN) stops there: its
log keeps every sample before the failure, the others go on (its row is removed, the rows behind
it move up; ``rows[i]`` always names the log row of running row i).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit

from ..controllers.base import CompiledLaw
from ..plant.base import STATE_LIMIT, PlantRun
from ..util.jit import entry_point

__all__ = ["LoopResult", "default_threads", "integrate"]


def default_threads() -> int:
    """The cores this process may use (what ``num_threads=None`` means)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


# --- the loop ----------------------------------------------------------------------------------


class LoopResult:
    """How each of the B runs of :func:`integrate` ended (indexed by log row)."""

    def __init__(self, B: int) -> None:
        self.last = np.full(B, -1)  # index of the last complete sample
        self.t_fail: list[float | None] = [None] * B
        self.reason = [""] * B
        self.wall = 0.0  # [s] of the loop


def integrate(
    law: CompiledLaw,
    run: PlantRun,
    *,
    t: np.ndarray,
    X: np.ndarray,
    rows: np.ndarray,
    state_limit: float = STATE_LIMIT,
    measure: Callable[[int, int], Any] | None = None,
    delay: tuple[int, np.ndarray] | None = None,
) -> LoopResult:
    """Step ``law`` and the plant ``run`` together over the samples ``t`` (see the module docstring).

    The loop side between plant and law, chosen once per run (the effect-free loop is the same
    code with neither; a plant may take both into its own kernels, :meth:`PlantRun.take_io`):
    ``measure(k, m)`` fills the buffers the law reads (the sensors,
    :mod:`rptc_pin.sim.sensors`) from the plant's true state before the law's step; ``delay`` =
    (d, L): d samples between the measurement a torque is computed from and the sample it is
    commanded at. The plant is then given, at sample k, the law's torque of sample k − d (of
    sample 0 before that: the loop ran on its first command), so the log's u_cmd is the delayed
    command; the law's own torque at every sample goes into L ((B, T, n), the extra ``u_law``).
    A non-finite torque of the law is passed on at once (the run stops where the law failed).

    Args:
        law: the law bound to the reference and to ``run``'s state views.
        run: the plant's B states.
        t: (T,) sample times [s].
        X: (B, T, 2n) the state log the plant writes (read here to name a diverged state).
        rows: (B,) int64 log rows of the running rows (0 … B−1 at the start; compacted here).
        state_limit: the limit the plant was started with.
    """
    T = len(t)
    steps = T - 1
    B = rows.shape[0]
    res = LoopResult(B)
    U, law_step, failure = law.torque, law.step, law.failure
    law_torque = U
    step = law_step
    if delay is not None:  # R[0] the delayed commands the plant holds, R[1:] a ring of the law's last d + 1 torques
        d, L = delay
        R = np.zeros((int(d) + 2, B, U.shape[1]))
        U = R[0]  # (B, n), C-contiguous as the plant's kernels expect of a command
        shift = entry_point(_delay, 0, 0, law_torque, rows, R, L)
    # one closure per combination (a Python call costs about as much as a small kernel)
    if measure is not None and delay is not None:

        def step(k: int, m: int) -> int:
            measure(k, m)
            failed = law_step(k, m)
            shift(k, m, law_torque, rows, R, L)
            return failed

    elif measure is not None:

        def step(k: int, m: int) -> int:
            measure(k, m)
            return law_step(k, m)

    elif delay is not None:

        def step(k: int, m: int) -> int:
            failed = law_step(k, m)
            shift(k, m, law_torque, rows, R, L)
            return failed

    m = B
    advance = run.stepper(m, U)

    def stop(dead: list[int], m: int) -> int:
        """Remove the running rows ``dead``; the new m."""
        keep = np.setdiff1d(np.arange(m), np.asarray(dead, dtype=np.int64))
        rows[: len(keep)] = rows[keep]
        U[: len(keep)] = U[keep]  # the commands of this sample, not yet held
        if law_torque is not U:
            law_torque[: len(keep)] = law_torque[keep]
        run.compact(keep)
        return len(keep)

    def fail(i: int, k: int, reason: str) -> None:
        b = rows[i]
        res.t_fail[b], res.reason[b], res.last[b] = float(t[k]), reason, k - 1

    def law_failed(k: int, m: int) -> int:
        """Stop the running rows whose law could not be evaluated at sample k (they end before
        it); the new m."""
        dead = [i for i in range(m) if failure(i) is not None]
        for i in dead:
            fail(i, k, str(failure(i)))
        return stop(dead, m)

    t0 = time.perf_counter()
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # plain Python laws
        for k in range(steps):  # samples 0 … steps − 1: law, then the plant to t_k+1
            if step(k, m):
                m = law_failed(k, m)
                if m == 0:
                    break
                advance = run.stepper(m, U)
            if advance(k):  # a command not finite (ends before k) or a state beyond the limit (at k + 1)
                dead = []
                for i in range(m):
                    if not np.all(np.isfinite(U[i])):
                        fail(i, k, _torque_failure(float(t[k])))
                        dead.append(i)
                        continue
                    x = X[rows[i], k + 1]
                    amax = math.nan if np.isnan(x).any() else float(np.max(np.abs(x)))
                    if not amax <= state_limit:
                        fail(i, k + 1, _state_failure(float(t[k + 1]), amax, state_limit))
                        dead.append(i)
                m = stop(dead, m)
                if m == 0:
                    break
                advance = run.stepper(m, U)
        else:  # the last sample: its command is held and logged, nothing integrated
            k = steps
            if step(k, m):
                m = law_failed(k, m)
                if m > 0:
                    run.stepper(m, U)  # the plant re-binds to the rows left, as after any failure
            if m > 0:
                if run.hold(k, m, U):
                    for i in range(m):
                        if not np.all(np.isfinite(U[i])):
                            fail(i, k, _torque_failure(float(t[k])))
                res.last[[rows[i] for i in range(m) if res.t_fail[rows[i]] is None]] = k
    res.wall = time.perf_counter() - t0
    return res


def _torque_failure(fail_t: float) -> str:
    """The reason of a run stopped by a non-finite controller torque."""
    return f"controller returned a non-finite torque at t = {fail_t:.4g} s"


def _state_failure(fail_t: float, amax: float, limit: float) -> str:
    """The reason of a run stopped by the state check."""
    if math.isfinite(amax):
        return f"state diverged at t = {fail_t:.4g} s (|q| or |q̇| = {amax:.3g} > {limit:g})"
    return f"state became non-finite at t = {fail_t:.4g} s"


@njit(cache=True)
def _delay(k, m, U, rows, R, L) -> None:
    """The delay line of d = R.shape[0] − 2 samples for the m running rows: the law's torque
    U[b] of sample k is logged in L[rows[b], k] and pushed into the ring R[1:, rows[b]] of its
    log row (filled with it at k = 0); R[0, b] = its torque of sample k − d, or U[b] itself when
    that is not finite (the run then stops at k)."""
    n = U.shape[1]
    slots = R.shape[0] - 1
    w, old = 1 + k % slots, 1 + (k + 1) % slots  # the R rows of samples k and k − d
    for b in range(m):
        r = rows[b]
        finite = True
        for i in range(n):
            x = U[b, i]
            L[r, k, i] = x
            if not math.isfinite(x):
                finite = False
            if k == 0:
                for j in range(1, slots + 1):
                    R[j, r, i] = x
            R[w, r, i] = x
        for i in range(n):
            R[0, b, i] = R[old, r, i] if finite else U[b, i]
