"""From a measured log to the states and efforts of the regression: q, q̇, q̈, τ on uniform grids.

The filter: a Butterworth low-pass of order :data:`ORDER`, run forward and backward
(``scipy.signal.sosfiltfilt``), on the positions and on the efforts alike; the velocities and
accelerations are central differences of the filtered positions (``numpy.gradient``). When the
log has velocities, q̇ is the filtered measured velocity instead, and q̈ its difference.

Why this one:

* **zero phase.** τ(t) must be regressed on q̈(t) of the same instant. A causal filter delays its
  output by its group delay (for a 2nd-order Butterworth at f_c, about 1/(2π f_c)·√2: 22 ms at
  10 Hz), and q̈ a few tens of ms late is a large bias at the frequencies that excite the arm.
  Forward-backward filtering has no delay at all (its phase is 0 at every frequency) and squares
  the magnitude response, so the effective order is 2·ORDER.
* **Butterworth**: flat in the pass band (no ripple on the motion the arm makes), monotone beyond.
* **the same filter on τ** (Gautier's parallel filtering): the regression then compares a
  low-passed effort with the dynamics of a low-passed motion; whatever part of the motion the
  filter removes is removed from both sides.
* **differences after the filter**: differentiation multiplies noise at frequency f by 2πf; an
  encoder's quantization is white up to the Nyquist frequency, so the low-pass must come before.
  The cut-off f_c should sit above the motion's highest harmonic (an excitation's K·f_0) and far
  below the sample rate's Nyquist frequency; :data:`DEFAULT_CUTOFF` suits arms excited below ~2 Hz.

Uneven stamps and gaps: a log is cut into **segments** where two stamps are more than
:data:`GAP_FACTOR` times the median step apart; each segment is resampled by linear interpolation
onto a uniform grid of the median step, filtered on its own, and loses :func:`edge` samples at
each end (where the filter's start-up transient and the differences' missing neighbours are). A segment shorter than
:data:`MIN_SEGMENT` filter time constants is dropped.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.signal

from ..errors import DataError
from . import DEFAULT_CUTOFF
from .logs import JointLog

__all__ = ["DEFAULT_CUTOFF", "GAP_FACTOR", "ORDER", "States", "states_of"]

ORDER = 4  #: Butterworth order of one pass (forward-backward: 2·ORDER)
GAP_FACTOR = 5.0  #: a step longer than this many median steps cuts the log
MIN_SEGMENT = 4.0  #: fewest 1/f_c of samples a segment must keep
EDGE = 3.0  #: periods 1/f_c trimmed at each end of a segment, where the filter's start-up transient is


@dataclasses.dataclass(frozen=True, eq=False)
class States:
    """The regression's data: S samples (all segments one after the other), read-only.

    Attributes:
        t: sample times, (S,) [s].
        q, v, a: filtered positions, velocities, accelerations, (S, n).
        effort: filtered effort, (S, n), or None when the log has none.
        segment: the segment of each sample, (S,) int.
        dt: the uniform step [s].
        cutoff: the filter's cut-off [Hz].
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    effort: np.ndarray | None
    segment: np.ndarray
    dt: float
    cutoff: float

    def __post_init__(self) -> None:
        for x in (self.t, self.q, self.v, self.a, self.effort, self.segment):
            if x is not None:
                x.setflags(write=False)

    def __len__(self) -> int:
        return len(self.t)


def edge(dt: float, cutoff: float) -> int:
    """Samples trimmed at each end of a segment: :data:`EDGE` periods 1/f_c, at least 2."""
    return max(2, int(round(EDGE / (cutoff * dt))))


def _grid(tg: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x (m, n) sampled at t, linearly interpolated at tg, (len(tg), n)."""
    return np.column_stack([np.interp(tg, t, x[:, j]) for j in range(x.shape[1])])


def _lowpass(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    return scipy.signal.sosfiltfilt(sos, x, axis=0)


def states_of(log: JointLog, *, cutoff: float = DEFAULT_CUTOFF) -> States:
    """Filter and differentiate a log (see the module docstring).

    Raises:
        DataError: f_c is not below the Nyquist frequency, or no segment is long enough.
    """
    steps = np.diff(log.t)
    dt = float(np.median(steps))  # [s]
    if not cutoff > 0 or cutoff >= 0.5 / dt:
        raise DataError(f"filter cut-off must be in (0, {0.5 / dt:g}) Hz (the log's Nyquist), got {cutoff:g}")
    cuts = np.flatnonzero(steps > GAP_FACTOR * dt) + 1
    sos = scipy.signal.butter(ORDER, cutoff, fs=1.0 / dt, output="sos")
    trim = edge(dt, cutoff)
    out = {k: [] for k in ("t", "q", "v", "a", "effort", "segment")}
    for s, idx in enumerate(np.split(np.arange(len(log.t)), cuts)):
        t0, t1 = log.t[idx[0]], log.t[idx[-1]]
        m = int(np.floor((t1 - t0) / dt + 1e-9)) + 1
        if m < MIN_SEGMENT / (cutoff * dt) + 2 * trim:
            continue
        tg = t0 + dt * np.arange(m)

        q = _lowpass(sos, _grid(tg, log.t[idx], log.q[idx]))
        if log.v is None:
            v = np.gradient(q, dt, axis=0)
        else:  # a measured velocity (a tachometer's, a drive's estimate) beats a difference of encoder counts
            v = _lowpass(sos, _grid(tg, log.t[idx], log.v[idx]))
        a = np.gradient(v, dt, axis=0)
        keep = slice(trim, m - trim)
        out["t"].append(tg[keep])
        out["q"].append(q[keep])
        out["v"].append(v[keep])
        out["a"].append(a[keep])
        if log.effort is not None:
            out["effort"].append(_lowpass(sos, _grid(tg, log.t[idx], log.effort[idx]))[keep])
        out["segment"].append(np.full(m - 2 * trim, s))
    if not out["t"]:
        raise DataError(
            f"log '{log.source}': no stretch without gaps is long enough to filter "
            f"(≥ {MIN_SEGMENT / cutoff + 2 * trim * dt:.3g} s at f_c = {cutoff:g} Hz)"
        )
    effort = None if log.effort is None else np.concatenate(out["effort"])
    return States(
        t=np.concatenate(out["t"]),
        q=np.concatenate(out["q"]),
        v=np.concatenate(out["v"]),
        a=np.concatenate(out["a"]),
        effort=effort,
        segment=np.concatenate(out["segment"]),
        dt=dt,
        cutoff=float(cutoff),
    )
