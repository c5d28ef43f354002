"""Metrics: pure functions of a :class:`~rptc_pin.sim.log.SimLog`.

All per-joint values are lists of n floats; times are in seconds; ``None`` means "never" or
"not available" (e.g. a steady-state window the run did not reach).

Every figure of merit has one rule, stated here and nowhere else, and the CLI table, report.md,
metrics.json, sweep.json and the figures all read it:

* settling: :func:`first_time_below` (when a signal has settled, times rounded to 1 ns);
  :func:`settled_by` (whether a settling time is within the controller's predefined time Tc,
  the log's ``meta["Tc"]``); a run that failed (diverged or lost, :func:`run_verdict`) is not
  settled, whatever its error did (:func:`counts_as_settled`), and fractions of settled runs
  count over all of them;
* saturation: :func:`saturation` -- the samples at which some joint's applied torque is at its
  effort limit, whoever put it there: the plant's clip or the law's own scaling into the limit
  (both named);
* chattering: :func:`chatter` -- the RMS of the applied torque's part that a cubic fit over
  1/:data:`CHATTER_CUTOFF_HZ` does not follow [N·m]: ~0 for a smooth law on a smooth reference,
  about the switching amplitude for a hard switch; :func:`is_chattering` compares it with the
  effort limit;
* the verdict of a run: :func:`run_verdict`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..sim.log import SimLog

__all__ = [
    "LOST_EXCURSION",
    "LOST_TRACKING",
    "SETTLING_THRESHOLDS",
    "TARGET",
    "at_limit",
    "batch_metrics",
    "by_joint",
    "CHATTER_CUTOFF_HZ",
    "CHATTER_FRACTION",
    "chatter",
    "chattering",
    "counts_as_settled",
    "is_chattering",
    "compute_metrics",
    "control_energy",
    "error_integrals",
    "first_time_below",
    "first_times_below",
    "limit_violations",
    "max_over_joints",
    "over_joints",
    "performance_metrics",
    "run_verdict",
    "max_abs_torque",
    "saturation",
    "saturation_fraction",
    "settled_by",
    "settling_time",
    "steady_state",
]

#: Thresholds on max_i |e_i| for the settling times [rad].
SETTLING_THRESHOLDS = (1e-2, 1e-3)


def by_joint(x: np.ndarray) -> np.ndarray:
    """A (T, n) log array as a C-ordered (n, T) copy: one row per joint.

    Reductions over a log's short joint axis, or over its time axis of a C-ordered (T, n) array,
    are slow in numpy (measured, numpy 2.4, T = 5001, n = 7: ``x.max(axis=1)`` 310 µs,
    ``x.max(axis=0)`` 140 µs), while the same reductions of the (n, T) copy take 5-10 µs each
    (the copy: ~20 µs). Maxima are exact either way; sums over the joints accumulate in the same
    order (joint 0, 1, …) for n < 8.
    """
    return np.ascontiguousarray(np.asarray(x).T)


def max_over_joints(x: np.ndarray) -> np.ndarray:
    """max_i x[:, i] of a (T, n) array, (T,) (NaN if any entry of the row is NaN)."""
    return by_joint(x).max(axis=0)


def settling_time(log: SimLog, threshold: float) -> float | None:
    """First sample time after which max_i |e_i| stays below ``threshold`` to the end of the run.

    ``None`` if the error is at or above the threshold at the last sample, or the run diverged
    (a diverged run never settles).
    """
    if log.diverged or len(log.t) == 0:
        return None
    return first_time_below(log.t, np.abs(by_joint(log.e)).max(axis=0), threshold)


def first_time_below(t: np.ndarray, x: np.ndarray, threshold: float) -> float | None:
    """The settling rule: the first sample time t[k] after which x stays below ``threshold``
    to the last sample, rounded to 1 ns (t = k·dt carries the rounding of the product);
    ``None`` when x is at or above it (or NaN) at the last sample, or there are no samples.

    Args:
        t: (T,) increasing sample times [s].
        x: (T,) the signal (e.g. max_i |e_i| [rad]).
    """
    if len(t) == 0:
        return None
    above = np.nonzero(~(x < threshold))[0]
    if len(above) == 0:
        return round(float(t[0]), 9)
    k = int(above[-1]) + 1
    return round(float(t[k]), 9) if k < len(t) else None


def first_times_below(t: np.ndarray, X: np.ndarray, threshold: float) -> list[float | None]:
    """:func:`first_time_below` of each row of X (B, T) at once, the same rule and numbers.

    Args:
        t: (T,) increasing sample times [s].
        X: (B, T) one signal per row.
    """
    if len(t) == 0:
        return [None] * len(X)
    above = ~(X < threshold)  # (B, T)
    T = above.shape[1]
    any_above = above.any(axis=1)
    k = T - np.argmax(above[:, ::-1], axis=1)  # one past the last index at or above, where any
    return [
        (round(float(t[kb]), 9) if kb < T else None) if hit else round(float(t[0]), 9)
        for kb, hit in zip(k.tolist(), any_above.tolist(), strict=True)
    ]


def settled_by(ts: float | None, tc: float | None) -> bool | None:
    """The "settled by Tc" rule: whether a settling time ``ts`` [s] is at most the predefined
    time ``tc`` [s]. ``None`` when there is no Tc (the controller has none); a run that never
    settled (``ts`` None) did not settle by Tc."""
    if tc is None:
        return None
    return ts is not None and ts <= tc


def _window_start(log: SimLog, t_ss: float) -> int:
    """Index of the first sample of the steady-state window t ≥ t_ss (t is increasing)."""
    return int(np.searchsorted(log.t, t_ss - 1e-12, side="left"))


def steady_state(log: SimLog, t_ss: float = 3.0) -> dict[str, list[float] | None]:
    """RMS and max |e_i|, RMS |ė_i| and total variation of u_i over [t_ss, T], per joint.

    Total variation Σ_k |u_i[k+1] − u_i[k]| [N·m] over the window measures chattering.
    Values are ``None`` when the run ended before ``t_ss``.
    """
    return _steady_state(log, t_ss, None)


def _steady_state(log: SimLog, t_ss: float, E: np.ndarray | None) -> dict[str, list[float] | None]:
    """steady_state, given E = by_joint(log.e) when the caller has it."""
    k0 = _window_start(log, t_ss)
    if log.diverged or len(log.t) - k0 < 2:
        return {"rms_error_ss": None, "max_abs_error_ss": None, "rms_velocity_error_ss": None, "torque_tv_ss": None}
    E = by_joint(log.e) if E is None else E
    # (n, T_ss) views of C-ordered (n, T) rows: the reductions run along contiguous rows
    e, ed, u = E[:, k0:], by_joint(log.e_dot[k0:]), by_joint(log.u[k0:])
    return {
        "rms_error_ss": np.sqrt(np.mean(e**2, axis=1)).tolist(),
        "max_abs_error_ss": np.max(np.abs(e), axis=1).tolist(),
        "rms_velocity_error_ss": np.sqrt(np.mean(ed**2, axis=1)).tolist(),
        "torque_tv_ss": np.sum(np.abs(np.diff(u, axis=1)), axis=1).tolist(),
    }


def max_abs_torque(log: SimLog) -> list[float] | None:
    """max_k |u_i[k]| over the whole run (applied torque), per joint [N·m]; None for an empty log."""
    if len(log.t) == 0:
        return None
    return np.max(np.abs(by_joint(log.u)), axis=1).tolist()


#: |u_i| within this relative distance of its effort limit counts as at the limit (the law's own
#: scaling lands on the limit up to rounding).
_AT_LIMIT_RTOL = 1e-9


def _limit_vector(log: SimLog) -> np.ndarray | None:
    """(n,) effort limits [N·m] the run was simulated with (``inf`` where none), or None."""
    lim = log.meta.get("effort_limit")
    if lim is None or len(lim) != log.n:
        return None
    return np.array([np.inf if x is None else float(x) for x in lim], dtype=float)


def at_limit(log: SimLog) -> np.ndarray:
    """(T,) bool: some joint's applied torque is at its effort limit (|u_i| ≥ (1 − 1e-9)·limit_i)
    or was clipped there by the plant."""
    clipped = by_joint(log.saturated).any(axis=0)  # (T,)
    lim = _limit_vector(log)
    if lim is None or not np.any(np.isfinite(lim)):
        return clipped
    on = np.abs(by_joint(log.u)) >= (1.0 - _AT_LIMIT_RTOL) * lim[:, None]  # (n, T)
    return clipped | on.any(axis=0)


def saturation(log: SimLog) -> dict[str, float]:
    """THE saturation rule: the fraction of samples at which some joint's applied torque is at its
    effort limit, whoever put it there (``fraction``), and the two causes it splits into:
    ``plant_clip`` (the plant clipped the command at some joint) and ``law_scaling`` (no joint was
    clipped, yet one is at its limit: the law scaled its own command into the limits, e.g.
    rptc_acc's ``saturation = "scale"``). ``fraction = plant_clip + law_scaling``."""
    if len(log.t) == 0:
        return {"fraction": 0.0, "plant_clip": 0.0, "law_scaling": 0.0}
    clipped = by_joint(log.saturated).any(axis=0)  # (T,)
    at = at_limit(log)
    return {
        "fraction": float(np.mean(at)),
        "plant_clip": float(np.mean(clipped)),
        "law_scaling": float(np.mean(at & ~clipped)),
    }


def saturation_fraction(log: SimLog) -> float:
    """Fraction of samples at which some joint's applied torque is at its limit (:func:`saturation`)."""
    return saturation(log)["fraction"]


def counts_as_settled(ts: float | None, failed: bool) -> bool:
    """THE "settled" rule of a run or a sample: it has a settling time and did not fail (a lost or
    diverged run is not settled, even if its error passed below the threshold at the end)."""
    return ts is not None and not failed


def compute_metrics(log: SimLog, t_ss: float = 3.0) -> dict[str, Any]:
    """Every metric of one run, as the ``runs`` entries of ``metrics.json``."""
    meta = log.meta
    out: dict[str, Any] = {
        "label": meta.get("label", ""),
        "robot": meta.get("robot", ""),
        "controller": meta.get("controller", ""),
        "joint_names": meta.get("joint_names"),
        "plant": meta.get("plant"),  # the true plant's describe(): its engine and integrator
    }
    E = by_joint(log.e) if len(log.t) else None  # (n, T), shared by the metrics below
    if log.diverged or E is None:
        out["settling_time"] = {f"{th:g}": None for th in SETTLING_THRESHOLDS}
    else:
        err = np.abs(E).max(axis=0)  # (T,) max_i |e_i|
        out["settling_time"] = {f"{th:g}": first_time_below(log.t, err, th) for th in SETTLING_THRESHOLDS}
    tc = meta.get("Tc")  # the controller's predefined time [s], or None
    out["Tc"] = None if tc is None else float(tc)
    out["settled_by_Tc"] = {k: settled_by(ts, out["Tc"]) for k, ts in out["settling_time"].items()}
    out.update(_steady_state(log, t_ss, E))
    out.update(
        {
            "max_abs_torque": max_abs_torque(log),
            **_saturation_keys(log),
            "chatter_ss": chatter(log, t_ss),
            "diverged": bool(meta.get("diverged", False)),
            "t_fail": meta.get("t_fail"),
            "reason": meta.get("reason", ""),
            "sim_wall_s": meta.get("sim_wall_s"),
            "steps": meta.get("steps"),
            "t_ss": t_ss,
        }
    )
    out["final_abs_error"] = None if E is None or log.diverged else float(np.abs(E[:, -1]).max())  # [rad]
    out["limits"] = limit_violations(log)
    out["verdict"] = run_verdict(out)
    _unsettle_failed(out)
    return out


def _saturation_keys(log: SimLog) -> dict[str, Any]:
    sat = saturation(log)
    return {
        "saturation_fraction": sat["fraction"],
        "saturation_by": {"plant_clip": sat["plant_clip"], "law_scaling": sat["law_scaling"]},
    }


def _unsettle_failed(rec: dict[str, Any]) -> None:
    """settled_by_Tc of a failed run (diverged or lost) is False where there is a Tc (:func:`counts_as_settled`)."""
    if rec["verdict"]["failed"] and rec["Tc"] is not None:
        rec["settled_by_Tc"] = dict.fromkeys(rec["settled_by_Tc"], False)


# --- integral, energy and chattering metrics (on the true state) ---------------------------------

#: The frequency [Hz] above which torque power counts as chattering (:func:`chattering`): well
#: above the closed-loop bandwidth of the tracking laws here (a few Hz) and below the 500 Hz
#: Nyquist frequency of the 1 kHz loop.
CHATTER_CUTOFF_HZ = 50.0


def _window(log: SimLog, t_ss: float | None) -> slice | None:
    """The samples of the whole run (t_ss None) or of [t_ss, T]; None if fewer than 2."""
    k0 = 0 if t_ss is None else _window_start(log, t_ss)
    return slice(k0, len(log.t)) if len(log.t) - k0 >= 2 else None


def error_integrals(log: SimLog, t_ss: float | None = None) -> dict[str, list[float] | None]:
    """IAE ∫|e_i| dt [rad·s], ISE ∫e_i² dt [rad²·s] and ITAE ∫t|e_i| dt [rad·s²] per joint, by the
    trapezoidal rule over the samples of the whole run (t_ss None) or of [t_ss, T] (t absolute)."""
    w = _window(log, t_ss)
    if w is None or log.diverged:
        return {"iae": None, "ise": None, "itae": None}
    t, E = log.t[w], np.abs(by_joint(log.e[w]))  # (T_w,), (n, T_w)
    return {
        "iae": np.trapezoid(E, t, axis=1).tolist(),
        "ise": np.trapezoid(E**2, t, axis=1).tolist(),
        "itae": np.trapezoid(E * t, t, axis=1).tolist(),
    }


def control_energy(log: SimLog, t_ss: float | None = None) -> float | None:
    """∫‖u‖² dt [N²·m²·s] of the applied torque: exact for the zero-order hold, Σ_k ‖u_k‖² dt over
    the samples held within the window (the last sample's torque is never held)."""
    w = _window(log, t_ss)
    if w is None or log.diverged:
        return None
    u = by_joint(log.u[w])[:, :-1]  # (n, T_w − 1)
    dt = np.diff(log.t[w])
    return float(np.sum(u**2 * dt))


def chattering(log: SimLog, t_ss: float | None = None, cutoff_hz: float = CHATTER_CUTOFF_HZ) -> dict[str, Any]:
    """Chattering of the applied torque per joint: its total variation per second
    Σ_k |u_i[k+1] − u_i[k]| / (t_end − t_start) [N·m/s], and the share of its power (mean
    removed, periodogram of the window) above ``cutoff_hz`` [Hz], in [0, 1] (0 for a constant torque)."""
    w = _window(log, t_ss)
    if w is None or log.diverged:
        return {"torque_tv_rate": None, "hf_power_share": None, "chatter_cutoff_hz": cutoff_hz}
    t, u = log.t[w], by_joint(log.u[w])
    tv = np.sum(np.abs(np.diff(u, axis=1)), axis=1) / (t[-1] - t[0])
    P = np.abs(np.fft.rfft(u - u.mean(axis=1, keepdims=True), axis=1)) ** 2  # (n, F)
    f = np.fft.rfftfreq(u.shape[1], d=float(t[1] - t[0]))
    total = P[:, 1:].sum(axis=1)
    high = P[:, f > cutoff_hz].sum(axis=1)
    share = np.divide(high, total, out=np.zeros_like(total), where=total > 0)
    return {"torque_tv_rate": tv.tolist(), "hf_power_share": share.tolist(), "chatter_cutoff_hz": cutoff_hz}


def _chatter_rows(u: np.ndarray, dt: float, cutoff_hz: float = CHATTER_CUTOFF_HZ) -> np.ndarray | None:
    """RMS over the last axis of u (..., T) minus its cubic Savitzky-Golay fit over a window of
    1/cutoff_hz (odd, ≥ 5 samples); None when the window is longer than u."""
    from scipy.signal import savgol_filter

    w = max(5, int(round(1.0 / (cutoff_hz * dt))) | 1)  # samples, odd
    if u.shape[-1] < w:
        return None
    smooth = savgol_filter(u, w, 3, axis=-1, mode="interp")
    return np.sqrt(np.mean((u - smooth) ** 2, axis=-1))


def chatter(log: SimLog, t_ss: float | None = None, cutoff_hz: float = CHATTER_CUTOFF_HZ) -> list[float] | None:
    """THE chattering measure, per joint [N·m]: the RMS over [t_ss, T] (the whole run for None)
    of u_i − ū_i, where ū_i is the local cubic least-squares fit of the applied torque over a
    window of 1/cutoff_hz (Savitzky-Golay). A smooth torque -- a smooth law tracking a smooth
    reference, whatever its feed-forward -- is followed by the fit to its 4th derivative, so the
    measure is ~0; a switch at the sample rate between ±A leaves ~A. None when the window has
    fewer samples than the fit (or the run diverged)."""
    w = _window(log, t_ss)
    if w is None or log.diverged:
        return None
    t = log.t[w]
    out = _chatter_rows(by_joint(log.u[w]), float(t[1] - t[0]), cutoff_hz)
    return None if out is None else out.tolist()


#: A run chatters when, on some joint, :func:`chatter` exceeds this fraction of the effort limit
#: (or of its peak torque where the joint has no limit).
CHATTER_FRACTION = 0.01


def is_chattering(run: dict[str, Any]) -> bool:
    """Whether a run's metrics (``chatter_ss``, ``effort_limit``, ``max_abs_torque``) say it chatters."""
    ch = run.get("chatter_ss")
    if not ch:
        return False
    lim = run.get("effort_limit") or [None] * len(ch)
    peak = run.get("max_abs_torque") or [0.0] * len(ch)
    for c, L, p in zip(ch, lim, peak, strict=False):
        ref = L if _finite(L) else p
        if _finite(c) and _finite(ref) and ref > 0 and c > CHATTER_FRACTION * ref:
            return True
    return False


def performance_metrics(log: SimLog, t_ss: float = 3.0) -> dict[str, Any]:
    """IAE/ISE/ITAE, control energy and chattering over the whole run and over [t_ss, T] (keys
    with the suffix ``_ss``), all on the true state and the applied torque."""
    out: dict[str, Any] = {}
    for suffix, window in (("", None), ("_ss", t_ss)):
        ch = chattering(log, window)
        out.update({f"{k}{suffix}": v for k, v in error_integrals(log, window).items()})
        out[f"energy{suffix}"] = control_energy(log, window)
        out[f"torque_tv_rate{suffix}"] = ch["torque_tv_rate"]
        out[f"hf_power_share{suffix}"] = ch["hf_power_share"]
    out["chatter_cutoff_hz"] = CHATTER_CUTOFF_HZ
    return out


def batch_metrics(logs: list[SimLog], t_ss: float = 3.0) -> list[dict[str, Any]]:
    """For each log, :func:`compute_metrics` ``(log, t_ss)`` plus the performance numbers a
    sweep's record keeps: ``iae``, ``ise``, ``itae`` (:func:`error_integrals` of the whole run), ``energy``
    (:func:`control_energy` of the whole run), ``torque_tv_rate_ss`` and ``hf_power_share_ss``
    (:func:`chattering` over [t_ss, T]).

    The logs that did not diverge and share one time grid and one desired trajectory (a batch's
    runs) are reduced together, on (B, n, T) arrays with the same reductions along the same rows
    as those functions, so that the numbers are theirs (tests/test_metrics_batch.py); any other
    log goes through the functions themselves. A batch's log arrays are rows of its time-major
    buffers: reading each run once into one (B, n, T) array is much cheaper than the single-run
    functions' copies and passes, per run.
    """
    logs = list(logs)
    out: list[dict[str, Any] | None] = [None] * len(logs)
    ref = next((lg for lg in logs if not lg.diverged and len(lg.t) >= 2), None)
    group = [] if ref is None else [
        b for b, lg in enumerate(logs)
        if not lg.diverged and len(lg.t) == len(ref.t) and np.array_equal(lg.t, ref.t)
        and np.array_equal(lg.q_d, ref.q_d) and np.array_equal(lg.v_d, ref.v_d)
    ]  # fmt: skip
    if group:
        for b, rec in zip(group, _batch_metrics([logs[b] for b in group], t_ss), strict=True):
            out[b] = rec
    for b, lg in enumerate(logs):
        if out[b] is None:
            rec = compute_metrics(lg, t_ss)
            chat = chattering(lg, t_ss)
            ints = error_integrals(lg)
            rec["iae"], rec["ise"], rec["itae"] = ints["iae"], ints["ise"], ints["itae"]
            rec["energy"] = control_energy(lg)
            rec["torque_tv_rate_ss"], rec["hf_power_share_ss"] = chat["torque_tv_rate"], chat["hf_power_share"]
            out[b] = rec
    return out  # type: ignore[return-value]


#: Runs reduced together by :func:`batch_metrics`: their (B, n, T) arrays of a 2-s Panda run stay
#: within a core's cache, where those of a whole 64-run chunk stream from memory on every pass.
_BLOCK = 8


def over_joints(op, X: np.ndarray) -> np.ndarray:
    """op-reduction of X (B, n, T) over its joints, (B, T): joint 0, 1, … in order, as numpy
    reduces axis 0 of a (n, T) array (by_joint's), but along contiguous rows."""
    out = X[:, 0].copy()
    for i in range(1, X.shape[1]):
        op(out, X[:, i], out=out)
    return out


def _batch_metrics(logs: list[SimLog], t_ss: float) -> list[dict[str, Any]]:
    """batch_metrics of B ≥ 1 logs that did not diverge, with one time grid t (T ≥ 2) and one q_d, v_d."""
    if len(logs) > _BLOCK:
        return [rec for i in range(0, len(logs), _BLOCK) for rec in _batch_metrics(logs[i : i + _BLOCK], t_ss)]
    ref = logs[0]
    t, T = ref.t, len(ref.t)
    stack = lambda name: np.stack([getattr(lg, name).T for lg in logs])  # noqa: E731 - (B, n, T), C-ordered
    Q, Vq = stack("q"), stack("v")  # (B, n, T) [rad], [rad/s]
    E = Q - by_joint(ref.q_d)  # (B, n, T) [rad], rows of by_joint(log.e)
    U = stack("u")  # (B, n, T) [N·m]
    absE = np.abs(E)
    err = over_joints(np.maximum, absE)  # (B, T) max_i |e_i|
    settle = {f"{th:g}": first_times_below(t, err, th) for th in SETTLING_THRESHOLDS}
    k0 = _window_start(ref, t_ss)
    if T - k0 >= 2:
        # C-ordered windows, as by_joint's: a ufunc on a strided view may lay its result out
        # otherwise (np.diff of U[:, :, k0:] does), and a reduction then adds in another order
        own = np.ascontiguousarray
        e, u = own(E[:, :, k0:]), own(U[:, :, k0:])
        ed = own((Vq - by_joint(ref.v_d))[:, :, k0:])
        tv = np.sum(np.abs(np.diff(u, axis=2)), axis=2)  # (B, n) [N·m]
        P = np.abs(np.fft.rfft(u - u.mean(axis=2, keepdims=True), axis=2)) ** 2  # (B, n, F)
        f = np.fft.rfftfreq(u.shape[2], d=float(t[k0 + 1] - t[k0]))
        total = P[:, :, 1:].sum(axis=2)
        high = P[:, :, f > CHATTER_CUTOFF_HZ].sum(axis=2)
        ss = {
            "rms_error_ss": np.sqrt(np.mean(e**2, axis=2)).tolist(),
            "max_abs_error_ss": np.max(np.abs(e), axis=2).tolist(),
            "rms_velocity_error_ss": np.sqrt(np.mean(ed**2, axis=2)).tolist(),
            "torque_tv_ss": tv.tolist(),
            "torque_tv_rate_ss": (tv / (t[-1] - t[k0])).tolist(),
            "hf_power_share_ss": np.divide(high, total, out=np.zeros_like(total), where=total > 0).tolist(),
        }
    else:
        ss = dict.fromkeys(
            ("rms_error_ss", "max_abs_error_ss", "rms_velocity_error_ss", "torque_tv_ss", "torque_tv_rate_ss",
             "hf_power_share_ss"), [None] * len(logs),
        )  # fmt: skip
    max_u = np.max(np.abs(U), axis=2).tolist()  # (B, n) [N·m]
    final = absE[:, :, -1].max(axis=1).tolist()  # (B,) [rad]
    iae = np.trapezoid(absE, t, axis=2).tolist()  # (B, n) [rad·s]
    ise = np.trapezoid(absE**2, t, axis=2).tolist()  # (B, n) [rad²·s]
    itae = np.trapezoid(absE * t, t, axis=2).tolist()  # (B, n) [rad·s²]
    energy = (U[:, :, :-1] ** 2 * np.diff(t)).reshape(len(logs), -1).sum(axis=1).tolist()  # (B,)
    limits = _batch_limits(logs, Q, Vq)
    recs = []
    for b, lg in enumerate(logs):
        meta = lg.meta
        tc = meta.get("Tc")
        rec: dict[str, Any] = {
            "label": meta.get("label", ""),
            "robot": meta.get("robot", ""),
            "controller": meta.get("controller", ""),
            "joint_names": meta.get("joint_names"),
            "plant": meta.get("plant"),
            "settling_time": {k: v[b] for k, v in settle.items()},
            "Tc": None if tc is None else float(tc),
        }
        rec["settled_by_Tc"] = {k: settled_by(ts, rec["Tc"]) for k, ts in rec["settling_time"].items()}
        rec.update({k: ss[k][b] for k in ("rms_error_ss", "max_abs_error_ss", "rms_velocity_error_ss", "torque_tv_ss")})
        rec.update(
            {
                "max_abs_torque": max_u[b],
                **_saturation_keys(lg),
                "chatter_ss": chatter(lg, t_ss),
                "diverged": bool(meta.get("diverged", False)),
                "t_fail": meta.get("t_fail"),
                "reason": meta.get("reason", ""),
                "sim_wall_s": meta.get("sim_wall_s"),
                "steps": meta.get("steps"),
                "t_ss": t_ss,
                "final_abs_error": float(final[b]),
                "limits": limits[b],
            }
        )
        rec["verdict"] = run_verdict(rec)
        _unsettle_failed(rec)
        rec["iae"], rec["ise"], rec["itae"], rec["energy"] = iae[b], ise[b], itae[b], float(energy[b])
        rec["torque_tv_rate_ss"], rec["hf_power_share_ss"] = ss["torque_tv_rate_ss"][b], ss["hf_power_share_ss"][b]
        recs.append(rec)
    return recs


def _batch_limits(logs: list[SimLog], Q: np.ndarray, V: np.ndarray) -> list[dict[str, Any] | None]:
    """limit_violations of each log, given their positions Q and velocities V (B, n, T): at once
    when the logs share their limits and joint names (a batch's do), else one by one."""
    ref = logs[0].meta
    lim, names = ref.get("limits"), ref.get("joint_names")
    if (
        not lim
        or len(lim["lower"]) != Q.shape[1]
        or any(lg.meta.get("limits") != lim or lg.meta.get("joint_names") != names for lg in logs)
    ):
        return [limit_violations(lg) for lg in logs]

    def vec(key: str, fill: float) -> np.ndarray:
        return np.array([fill if x is None else float(x) for x in lim[key]], dtype=float)

    vmax = vec("velocity", np.inf)
    t = logs[0].t
    pos = _batch_violations(t, Q, vec("lower", -np.inf), vec("upper", np.inf), names)
    vel = _batch_violations(t, V, -vmax, vmax, names)
    return [{"position": p, "velocity": v} for p, v in zip(pos, vel, strict=True)]


def _batch_violations(t: np.ndarray, X: np.ndarray, lo: np.ndarray, hi: np.ndarray, names) -> list[dict[str, Any]]:
    """_violations of each run of X (B, n, T), the same numbers."""
    over = np.maximum(X - hi[None, :, None], lo[None, :, None] - X)  # (B, n, T), > 0 outside
    over = np.where(np.isnan(over), np.inf, over)  # a NaN state is outside every limit
    worst_t = over_joints(np.maximum, over)  # (B, T)
    bad = worst_t > _LIMIT_TOL
    out = []
    for b, count in enumerate(bad.sum(axis=1).tolist()):
        if count == 0:
            out.append({"count": 0, "worst_excursion": 0.0, "worst_joint": None, "first_time": None})
            continue
        j = int(np.argmax(over[b])) // X.shape[2]
        out.append(
            {
                "count": int(count),
                "worst_excursion": float(worst_t[b].max()),
                "worst_joint": str(names[j]) if names is not None and j < len(names) else j,
                "first_time": float(t[int(np.argmax(bad[b]))]),
            }
        )
    return out


#: The target of the any-arm issue: RMS [rad] per joint, saturated fraction, no divergence.
TARGET = {"rms_error_ss": 1e-3, "saturation_fraction": 0.05}

#: A run whose steady-state error reaches this [rad] has lost the trajectory.
LOST_TRACKING = 1.0

#: A run whose position leaves a joint's range by more than this [rad or m] is lost, whatever
#: its steady-state error: the arm would have hit its stops.
LOST_EXCURSION = 1.0

#: Excursions at or below this [rad, rad/s] are rounding, not violations.
_LIMIT_TOL = 1e-9


def _violations(t: np.ndarray, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, names) -> dict[str, Any]:
    """Samples where some joint of x (T, n) leaves [lo, hi] (n,), the worst excursion beyond the
    limit, its joint and the first time; ±inf bounds never constrain."""
    over = np.maximum(by_joint(x) - hi[:, None], lo[:, None] - by_joint(x))  # (n, T), > 0 outside
    over = np.where(np.isnan(over), np.inf, over)  # a NaN state is outside every limit
    worst_t = over.max(axis=0)  # (T,)
    bad = np.nonzero(worst_t > _LIMIT_TOL)[0]
    if len(bad) == 0:
        return {"count": 0, "worst_excursion": 0.0, "worst_joint": None, "first_time": None}
    j = int(np.unravel_index(np.argmax(over), over.shape)[0])
    return {
        "count": int(len(bad)),
        "worst_excursion": float(over.max()),
        "worst_joint": str(names[j]) if names is not None and j < len(names) else j,
        "first_time": float(t[bad[0]]),
    }


def limit_violations(log: SimLog) -> dict[str, Any] | None:
    """Joint-position and joint-velocity limit violations of a run, from ``log.meta["limits"]``.

    ``meta["limits"]`` holds ``lower``, ``upper`` (n,) [rad] (None for a joint without a range,
    e.g. a continuous one) and ``velocity`` (n,) [rad/s] (None where the URDF gives none), as the
    runner records them; ``meta["joint_names"]`` names the joints. Returns, for ``position`` and
    ``velocity``: ``count`` (samples with some joint outside), ``worst_excursion`` (how far beyond
    the limit, [rad] / [rad/s]), ``worst_joint`` (its name) and ``first_time`` [s]; None when the
    log carries no limits or no sample.
    """
    lim = log.meta.get("limits")
    if not lim:
        return None
    names = log.meta.get("joint_names")

    def vec(key: str, fill: float) -> np.ndarray:
        return np.array([fill if x is None else float(x) for x in lim[key]], dtype=float)

    if len(log.t) == 0 or len(lim["lower"]) != log.n:  # nothing to check
        return None
    vmax = vec("velocity", np.inf)
    return {
        "position": _violations(log.t, log.q, vec("lower", -np.inf), vec("upper", np.inf), names),
        "velocity": _violations(log.t, log.v, -vmax, vmax, names),
    }


def _fmt(x) -> str:
    return f"{x:.2e}" if isinstance(x, (int, float)) and np.isfinite(x) else str(x)


def run_verdict(run: dict[str, Any]) -> dict[str, Any]:
    """THE verdict of one run's metrics (``compute_metrics`` output, or a ``metrics.json`` run):
    the CLI table, report.md and metrics.json all show this one.

    Returns ``{"status", "meets_target", "failed", "why"}``. ``status`` is, in this order:
    ``diverged`` (the simulation stopped); ``lost`` (a joint left its range by more than
    :data:`LOST_EXCURSION`, or the error max_i |e_i| at the end of the run, ``final_abs_error``,
    is still :data:`LOST_TRACKING` or more: the run never came back to the trajectory);
    ``no steady state`` (the run ended before t_ss); ``saturated`` (≥ 50 % of the samples);
    ``meets target`` (:data:`TARGET`: steady-state RMS ≤ 1e-3 rad on every joint and saturated
    < 5 % of the samples); else ``misses target``. ``failed`` is True for diverged and lost runs
    (a sweep counts them as failures). ``why`` lists every miss, the limit violations and the margins.
    """
    limits = run.get("limits") or {}
    pos, vel = limits.get("position") or {}, limits.get("velocity") or {}
    notes = []
    if pos.get("count"):
        notes.append(
            f"left the joint limits on {pos['count']} samples (worst {_fmt(pos['worst_excursion'])} rad beyond, "
            f"{pos['worst_joint']}, first at t = {pos['first_time']:.3g} s)"
        )
    if vel.get("count"):
        notes.append(
            f"exceeded the velocity limits on {vel['count']} samples (worst {_fmt(vel['worst_excursion'])} rad/s "
            f"beyond, {vel['worst_joint']}, first at t = {vel['first_time']:.3g} s)"
        )

    def out(status: str, why: list[str]) -> dict[str, Any]:
        return {
            "status": status,
            "meets_target": status == "meets target",
            "failed": status in ("diverged", "lost"),
            "why": "; ".join(why + notes),
        }

    if run.get("diverged"):
        t = run.get("t_fail")
        return out("diverged", [f"diverged at t = {t:.3g} s" if _finite(t) else "diverged"])
    rms = run.get("rms_error_ss")
    worst, worst_abs = _worst(rms), _worst(run.get("max_abs_error_ss"))
    sat = run.get("saturation_fraction") or 0.0
    sat_miss = (
        []
        if sat < TARGET["saturation_fraction"]
        else [f"saturated {100 * sat:.1f} % of the time (≥ {100 * TARGET['saturation_fraction']:g} %)"]
    )
    if (pos.get("worst_excursion") or 0.0) > LOST_EXCURSION:
        return out("lost", [f"left the joint limits by more than {LOST_EXCURSION:g} rad", *sat_miss])
    final = run.get("final_abs_error")
    if final is not None and not (_finite(final) and final < LOST_TRACKING):
        return out("lost", [f"|e| = {_fmt(final)} rad at the end of the run, lost the trajectory", *sat_miss])
    if final is None and rms and not (worst < LOST_TRACKING and worst_abs < LOST_TRACKING):  # older results
        k = _argworst(rms)
        return out("lost", [f"RMS e_ss {_fmt(rms[k])} rad on joint {k + 1}, lost the trajectory", *sat_miss])
    if not rms:
        return out("no steady state", ["no steady-state window"])
    misses = []
    if not worst <= TARGET["rms_error_ss"]:
        k = _argworst(rms)
        misses.append(f"RMS e_ss {_fmt(rms[k])} rad on joint {k + 1} > {TARGET['rms_error_ss']:g}")
    misses += sat_miss
    if sat >= 0.5:
        return out("saturated", misses)
    if misses:
        return out("misses target", misses)
    return out("meets target", [f"max RMS e_ss {_fmt(worst)} rad, saturated {100 * sat:.1f} %"])


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and bool(np.isfinite(x))


def _worst(xs) -> float:
    """max of a per-joint list; inf if any entry is missing or not finite; 0 for None/empty."""
    if not xs:
        return 0.0
    return max(float(x) if _finite(x) else np.inf for x in xs)


def _argworst(xs) -> int:
    return max(range(len(xs)), key=lambda i: float(xs[i]) if _finite(xs[i]) else np.inf)
