"""Desired trajectories with analytic q_d, q̇_d, q̈_d, evaluated on whole time grids at once.

Every trajectory is a frozen object with ``evaluate(t) -> (q, v, a)`` where ``t`` is (T,) [s]
and each output is (T, n) [rad, rad/s, rad/s²].
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from ..errors import ConfigError
from ..util.jsonutil import describe

__all__ = [
    "FromFile",
    "LimitFit",
    "PaperExp",
    "PaperSine",
    "PointToPoint",
    "Sinusoid",
    "Trajectory",
    "fit_to_limits",
    "make_trajectory",
]


class Trajectory:
    """Base of the trajectories: a desired motion with analytic derivatives."""

    kind: ClassVar[str]
    n: int

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, q̇_d, q̈_d at the times ``t``, each (T, n)."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """JSON-friendly description (kind and parameters)."""
        return describe(self)


@dataclasses.dataclass(frozen=True)
class PaperExp(Trajectory):
    """Eq. (52): q_d = [1.25 − 7/5 e^−t + 7/20 e^−4t,  1.25 + e^−t − 1/4 e^−4t] (2 DOF)."""

    kind: ClassVar[str] = "paper_exp"
    n: int = 2

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        e1, e4 = np.exp(-t), np.exp(-4.0 * t)
        q = np.stack([1.25 - 1.4 * e1 + 0.35 * e4, 1.25 + e1 - 0.25 * e4], axis=1)
        v = np.stack([1.4 * e1 - 1.4 * e4, -e1 + e4], axis=1)
        a = np.stack([-1.4 * e1 + 5.6 * e4, e1 - 4.0 * e4], axis=1)
        return q, v, a


@dataclasses.dataclass(frozen=True)
class PaperSine(Trajectory):
    """Eq. (58): q_d = [1.25 + (π/3) sin(2t + π/4),  0.5 cos(2t + π/4)] (2 DOF)."""

    kind: ClassVar[str] = "paper_sine"
    n: int = 2

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        ph = 2.0 * t + np.pi / 4.0
        s, c = np.sin(ph), np.cos(ph)
        k = np.pi / 3.0
        q = np.stack([1.25 + k * s, 0.5 * c], axis=1)
        v = np.stack([2.0 * k * c, -1.0 * s], axis=1)
        a = np.stack([-4.0 * k * s, -2.0 * c], axis=1)
        return q, v, a


@dataclasses.dataclass(frozen=True)
class Sinusoid(Trajectory):
    """Per-joint sinusoid around a home posture: q_d,i = home_i + A_i sin(2π f_i t + φ_i).

    Attributes:
        home: (n,) [rad]. amplitude: (n,) [rad]. frequency: (n,) [Hz]. phase: (n,) [rad].
    """

    kind: ClassVar[str] = "sinusoid"
    home: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray

    @property
    def n(self) -> int:  # type: ignore[override]
        return len(self.home)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)[:, None]
        w = 2.0 * np.pi * self.frequency
        ph = w * t + self.phase
        s, c = np.sin(ph), np.cos(ph)
        return self.home + self.amplitude * s, self.amplitude * w * c, -self.amplitude * w**2 * s

    @classmethod
    def inside_limits(
        cls,
        lower: np.ndarray,
        upper: np.ndarray,
        *,
        home: np.ndarray | None = None,
        amplitude: float | np.ndarray = 0.3,
        frequency: float | np.ndarray = 0.25,
        phase: float | np.ndarray | None = None,
        margin: float = 0.05,
    ) -> Sinusoid:
        """A sinusoid kept inside [lower + m_i, upper − m_i], m_i the joint's margin
        (:func:`joint_margins`: ``margin``, at most a quarter of the joint's range).

        The home posture defaults to the middle of each joint's range (0 for joints whose range
        is one turn or more, i.e. contains 0 with room); each amplitude is clipped so that
        home ± A stays inside the limits. Phases default to staggered values (joint i gets
        π/4 + i·π/3) so that the joints do not all move in lockstep.
        """
        lower = np.asarray(lower, dtype=float)
        upper = np.asarray(upper, dtype=float)
        n = len(lower)
        m = joint_margins(lower, upper, margin)  # (n,) [rad or m]
        lo, hi = lower + m, upper - m
        if np.any(lo >= hi):
            i = int(np.argmax(lo >= hi))
            raise ConfigError(
                f"trajectory: joint {i + 1}'s range [{lower[i]:g}, {upper[i]:g}] is empty: no sinusoid inside it "
                "(lock the joint)"
            )
        if home is None:
            home = np.where((lower < -1.0) & (upper > 1.0), 0.0, 0.5 * (lower + upper))
        home = np.clip(np.asarray(home, dtype=float), lo, hi)
        room = np.minimum(home - lo, hi - home)
        amp = np.minimum(np.broadcast_to(np.asarray(amplitude, dtype=float), (n,)), room)
        freq = np.broadcast_to(np.asarray(frequency, dtype=float), (n,)).copy()
        ph = (
            (np.pi / 4.0 + np.arange(n) * np.pi / 3.0)
            if phase is None
            else np.broadcast_to(np.asarray(phase, dtype=float), (n,)).copy()
        )
        return cls(home=home, amplitude=amp, frequency=freq, phase=ph)


@dataclasses.dataclass(frozen=True)
class PointToPoint(Trajectory):
    """Quintic point-to-point from ``start`` to ``goal`` in ``duration`` seconds, then hold.

    s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ with τ = t/duration ∈ [0, 1]: zero velocity and acceleration at both ends.
    """

    kind: ClassVar[str] = "quintic"
    start: np.ndarray
    goal: np.ndarray
    duration: float

    @property
    def n(self) -> int:  # type: ignore[override]
        return len(self.start)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        T = float(self.duration)
        tau = np.clip(t / T, 0.0, 1.0)[:, None]
        inside = ((t > 0) & (t < T))[:, None]
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / T
        dds = 60 * tau * (1 - 3 * tau + 2 * tau**2) / T**2
        delta = self.goal - self.start
        return self.start + s * delta, np.where(inside, ds * delta, 0.0), np.where(inside, dds * delta, 0.0)


@dataclasses.dataclass(frozen=True, eq=False)
class FromFile(Trajectory):
    """A trajectory read from a CSV (``time``, ``position/<joint>``, optionally ``velocity/<joint>``,
    ``acceleration/<joint>``; :func:`rptc_pin.ident.logs.read_trajectory`), e.g. ``rptc-pin excite``'s.

    Between samples q, q̇, q̈ are interpolated linearly; without velocity (acceleration) columns
    they are the central differences of the positions (velocities). Before the first sample and
    after the last it holds that sample's position at rest. Time is the file's, shifted to start at 0.
    """

    kind: ClassVar[str] = "file"
    path: str
    t: np.ndarray  # (T,) [s]
    q: np.ndarray  # (T, n) [rad]
    v: np.ndarray  # (T, n) [rad/s]
    a: np.ndarray  # (T, n) [rad/s²]

    @classmethod
    def read(cls, path: str, joint_names) -> FromFile:
        from ..errors import DataError
        from ..ident.logs import read_trajectory

        try:
            t, q, v, a = read_trajectory(path, joint_names)
        except DataError as exc:
            raise ConfigError(f"trajectory 'file': {exc}") from None
        t = t - t[0]
        v = np.gradient(q, t, axis=0) if v is None else v
        a = np.gradient(v, t, axis=0) if a is None else a
        for x in (t, q, v, a):
            x.setflags(write=False)
        return cls(path=str(path), t=t, q=q, v=v, a=a)

    @property
    def n(self) -> int:  # type: ignore[override]
        return self.q.shape[1]

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        inside = ((t >= self.t[0]) & (t <= self.t[-1]))[:, None]

        def at(x):
            return np.column_stack([np.interp(t, self.t, x[:, j]) for j in range(x.shape[1])])

        return at(self.q), np.where(inside, at(self.v), 0.0), np.where(inside, at(self.a), 0.0)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "path": self.path, "samples": len(self.t), "duration": float(self.t[-1])}


#: The largest share of a joint's range its trajectory margin takes (each side).
MARGIN_SHARE = 0.25


def joint_margins(lower: np.ndarray, upper: np.ndarray, margin: float) -> np.ndarray:
    """Each joint's trajectory margin, (n,) [rad or m]: ``margin``, but at most
    :data:`MARGIN_SHARE` of the joint's range, so that a narrow joint (a 0.13 m slide under a
    0.15 margin) keeps half its range for the motion."""
    width = np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float)
    return np.minimum(float(margin), MARGIN_SHARE * np.maximum(width, 0.0))


#: The largest share of a joint's range a scalar ``q0_offset`` takes.
OFFSET_SHARE = 0.125


def joint_offsets(lower: np.ndarray, upper: np.ndarray, offset: float) -> np.ndarray:
    """A scalar initial offset per joint, (n,) [rad or m]: ``offset``, its size at most
    :data:`OFFSET_SHARE` of the joint's range (inside that joint's margin, :func:`joint_margins`)."""
    width = np.maximum(np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float), 0.0)
    return np.sign(offset) * np.minimum(abs(float(offset)), OFFSET_SHARE * width)


def make_trajectory(spec: dict[str, Any], lower: np.ndarray, upper: np.ndarray, *, joint_names=None) -> Trajectory:
    """Build a trajectory from a config table (``kind`` plus that kind's keys).

    Kinds: ``paper_exp`` (52), ``paper_sine`` (58), ``sinusoid`` (keys home, amplitude,
    frequency [Hz], phase, margin; defaults keep it inside the joint limits; ``effort_fraction``
    is checked here and applied by the runner, :func:`fit_to_limits`), ``quintic``
    (keys start, goal, duration [s]), ``file`` (key path: a CSV, :class:`FromFile`, its columns
    matched to ``joint_names``).
    """
    spec = dict(spec)
    kind = spec.pop("kind", "sinusoid")
    n = len(lower)

    def _check(allowed: set[str]) -> None:
        unknown = sorted(set(spec) - allowed)
        if unknown:
            raise ConfigError(f"trajectory '{kind}': unknown key(s) {', '.join(unknown)}")

    if kind in ("paper_exp", "paper_sine"):
        _check(set())
        if n != 2:
            raise ConfigError(f"trajectory '{kind}' is the paper's 2-DOF trajectory; the robot has {n} DOF")
        return PaperExp() if kind == "paper_exp" else PaperSine()
    if kind == "sinusoid":
        _check({"home", "amplitude", "frequency", "phase", "margin", "effort_fraction"})
        fraction = spec.pop("effort_fraction", None)  # used by the runner's fit_to_limits
        if fraction is not None and (
            isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0 < fraction <= 1
        ):
            raise ConfigError(f"trajectory 'sinusoid': effort_fraction must be in (0, 1], got {fraction!r}")
        try:
            return Sinusoid.inside_limits(lower, upper, **{k: _vec(v, n, k) for k, v in spec.items()})
        except ValueError as exc:
            raise ConfigError(f"trajectory 'sinusoid': {exc}") from None
    if kind == "quintic":
        _check({"start", "goal", "duration"})
        for k in ("start", "goal"):
            if k not in spec:
                raise ConfigError(f"trajectory 'quintic' needs '{k}'")
        from ..util.values import finite_number

        dur = finite_number(spec.get("duration", 2.0), "trajectory 'quintic': duration")
        if not dur > 0:
            raise ConfigError(f"trajectory 'quintic': duration must be > 0, got {dur}")
        return PointToPoint(start=_vec(spec["start"], n, "start"), goal=_vec(spec["goal"], n, "goal"), duration=dur)
    if kind == "file":
        _check({"path"})
        if not isinstance(spec.get("path"), str):
            raise ConfigError("trajectory 'file' needs 'path', a CSV file (time, position/<joint>, …)")
        if joint_names is None:
            raise ConfigError("trajectory 'file' needs the robot's joint names")
        tr = FromFile.read(spec["path"], joint_names)
        low, high = np.asarray(lower) - 1e-9, np.asarray(upper) + 1e-9  # [rad]
        outside = np.flatnonzero((tr.q < low).any(axis=0) | (tr.q > high).any(axis=0))
        if outside.size:
            raise ConfigError(f"trajectory 'file' {spec['path']}: joint '{joint_names[outside[0]]}' leaves its limits")
        return tr
    raise ConfigError(f"unknown trajectory kind '{kind}' (paper_exp, paper_sine, sinusoid, quintic, file)")


def _vec(value, n: int, key: str):
    from ..util.values import finite_number, finite_numbers

    if key == "margin":
        return finite_number(value, f"trajectory key '{key}'")
    arr = finite_numbers(value, f"trajectory key '{key}'")
    if arr.ndim == 0:
        return float(arr)
    if arr.shape != (n,):
        raise ConfigError(f"trajectory key '{key}' needs 1 or {n} values, got {arr.size}")
    return arr


@dataclasses.dataclass(frozen=True)
class LimitFit:
    """How :func:`fit_to_limits` fitted a sinusoid into a robot's effort and velocity limits.

    Attributes:
        fraction: the budget, a fraction of each joint's effort and velocity limit.
        amplitude_scale: factor applied to every amplitude (1: unchanged), in (0, 1].
        home_moved: the home posture was moved off mid-range to lower the gravity load.
        peak_effort_ratio: max over the sampled trajectory and the joints of |τ_ff,i| / τ_max,i,
            τ_ff the nominal inverse dynamics of (q_d, q̇_d, q̈_d); None without effort limits.
        peak_velocity_ratio: max_i max_t |q̇_d,i| / q̇_max,i; None without velocity limits.
        worst_joint: index of the joint at peak_effort_ratio (or None).
        fits: the fitted trajectory is within the budget.
    """

    fraction: float
    amplitude_scale: float
    home_moved: bool
    peak_effort_ratio: float | None
    peak_velocity_ratio: float | None
    worst_joint: int | None
    fits: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly view (log meta and metrics.json ``trajectory_fit``)."""
        return dataclasses.asdict(self)

    def notice(self, joint_names: tuple[str, ...] | list[str] | None = None) -> str | None:
        """A one-line notice when the trajectory was changed or does not fit; None otherwise."""
        pct = f"{100 * self.fraction:g} %"
        where = ""
        if self.worst_joint is not None:
            name = joint_names[self.worst_joint] if joint_names else f"j{self.worst_joint + 1}"
            where = f" (peak {100 * self.peak_effort_ratio:.0f} % on {name})"
        if not self.fits:
            return (
                f"the default trajectory needs more than {pct} of the effort limits even at rest{where}: "
                "expect saturation; set [trajectory] home/amplitude in a config"
            )
        if self.amplitude_scale < 1.0 or self.home_moved:
            what = []
            if self.home_moved:
                what.append("home posture moved to lower the gravity load")
            if self.amplitude_scale < 1.0:
                what.append(f"amplitude × {self.amplitude_scale:.3g}")
            return f"trajectory fitted into {pct} of the effort and velocity limits: {', '.join(what)}{where}"
        return None


def fit_to_limits(
    traj: Sinusoid,
    model,
    lower: np.ndarray,
    upper: np.ndarray,
    effort_limit: np.ndarray,
    velocity_limit: np.ndarray,
    *,
    fraction: float = 0.5,
    duration: float = 10.0,
    margin: float = 0.05,
    samples: int = 400,
) -> tuple[Sinusoid, LimitFit]:
    """Fit a sinusoid into ``fraction`` of the effort and velocity limits, on the NOMINAL model.

    The feed-forward torque τ_ff = rnea(q_d, q̇_d, q̈_d) of the nominal ``model`` is sampled at
    ``samples`` times over [0, duration]. When the gravity load at the home posture alone takes
    more than half the budget, the home is moved (inside [lower + margin, upper − margin]) to the
    posture of least max_i |g_i(q)| / τ_max,i found by a seeded search plus projected gradient
    descent. Then every amplitude is scaled by one factor s ∈ (0, 1] (bisection, the largest
    found) so that max |τ_ff,i| / τ_max,i ≤ fraction and max |q̇_d,i| / q̇_max,i ≤ fraction. Joints
    without a (finite) limit do not constrain. A sinusoid that already fits is returned as is.

    Args:
        traj: the sinusoid (home, amplitude (n,) [rad], frequency (n,) [Hz], phase (n,) [rad]).
        model: the nominal Pinocchio model (never the true plant).
        lower, upper: joint limits (n,) [rad]. effort_limit: (n,) [N·m]; velocity_limit: (n,) [rad/s].
        fraction: the budget, in (0, 1].
        duration: the run's duration [s] (the sampled window).

    Returns:
        ``(sinusoid, fit)``: the fitted trajectory and the :class:`LimitFit` record.
    """
    import pinocchio as pin

    if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0 < fraction <= 1:
        raise ConfigError(f"trajectory: effort_fraction must be in (0, 1], got {fraction!r}")
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    tau_max = np.asarray(effort_limit, dtype=float)  # (n,) [N·m]
    v_max = np.asarray(velocity_limit, dtype=float)  # (n,) [rad/s]
    has_tau = np.isfinite(tau_max) & (tau_max > 0)
    has_v = np.isfinite(v_max) & (v_max > 0)
    data = model.createData()
    t = np.linspace(0.0, float(duration), int(samples))  # (T,) [s]

    def effort_ratio(tr: Sinusoid) -> tuple[float | None, int | None]:
        if not has_tau.any():
            return None, None
        q, v, a = tr.evaluate(t)
        peak = np.zeros(len(tau_max))
        for k in range(len(t)):
            peak = np.maximum(peak, np.abs(pin.rnea(model, data, q[k], v[k], a[k])))
        ratio = np.where(has_tau, peak / np.where(has_tau, tau_max, 1.0), 0.0)
        j = int(np.argmax(ratio))
        return float(ratio[j]), j

    def velocity_ratio(tr: Sinusoid) -> float | None:
        if not has_v.any():
            return None
        peak = np.abs(tr.amplitude * 2.0 * np.pi * tr.frequency)  # (n,) [rad/s]
        return float(np.max(np.where(has_v, peak / np.where(has_v, v_max, 1.0), 0.0)))

    def ok(tr: Sinusoid) -> bool:
        er, vr = effort_ratio(tr)[0], velocity_ratio(tr)
        return (er is None or er <= fraction) and (vr is None or vr <= fraction)

    home_moved = False
    m = joint_margins(lower, upper, margin)
    lo, hi = lower + m, upper - m
    if has_tau.any():
        g_ratio = _gravity_ratio(model, data, traj.home, tau_max, has_tau)
        if g_ratio > 0.5 * fraction:
            home = _low_gravity_posture(model, data, traj.home, lo, hi, tau_max, has_tau)
            if _gravity_ratio(model, data, home, tau_max, has_tau) < g_ratio:
                room = np.minimum(home - lo, hi - home)
                traj = dataclasses.replace(traj, home=home, amplitude=np.minimum(traj.amplitude, room))
                home_moved = True
    scale = 1.0
    if not ok(traj):
        lo_s, hi_s = 0.0, 1.0
        for _ in range(20):  # bisection on the amplitude factor: 1e-6 relative
            mid = 0.5 * (lo_s + hi_s)
            if ok(dataclasses.replace(traj, amplitude=traj.amplitude * mid)):
                lo_s = mid
            else:
                hi_s = mid
        scale = lo_s
        if scale > 0.0:
            traj = dataclasses.replace(traj, amplitude=traj.amplitude * scale)
    er, j = effort_ratio(traj)
    vr = velocity_ratio(traj)
    fits = (er is None or er <= fraction) and (vr is None or vr <= fraction)
    if scale == 0.0:  # nothing fits, not even at rest: keep a small motion, say so
        scale = 0.05
        traj = dataclasses.replace(traj, amplitude=traj.amplitude * scale)
        er, j = effort_ratio(traj)
        vr = velocity_ratio(traj)
        fits = False
    return traj, LimitFit(
        fraction=float(fraction), amplitude_scale=float(scale), home_moved=home_moved,
        peak_effort_ratio=er, peak_velocity_ratio=vr, worst_joint=j, fits=bool(fits),
    )  # fmt: skip


def _gravity_ratio(model, data, q: np.ndarray, tau_max: np.ndarray, has: np.ndarray) -> float:
    """max_i |g_i(q)| / τ_max,i over the joints with a limit (nominal model)."""
    import pinocchio as pin

    g = np.abs(pin.computeGeneralizedGravity(model, data, np.asarray(q, dtype=float)))
    return float(np.max(np.where(has, g / np.where(has, tau_max, 1.0), 0.0)))


def _low_gravity_posture(model, data, start, lo, hi, tau_max, has, *, candidates: int = 256, steps: int = 200):
    """A posture in [lo, hi] of small max_i |g_i(q)|/τ_max,i: the best of ``start`` and
    ``candidates`` seeded uniform postures, refined by projected gradient descent on
    Σ_i (g_i/τ_max,i)² with backtracking (a local search, deterministic)."""
    import pinocchio as pin

    w = np.where(has, 1.0 / np.where(has, tau_max, 1.0), 0.0)  # (n,) [1/(N·m)]
    rng = np.random.default_rng(0)
    pool = np.vstack([np.clip(start, lo, hi), rng.uniform(lo, hi, (candidates, len(lo)))])
    q = min(pool, key=lambda x: _gravity_ratio(model, data, x, tau_max, has)).copy()

    def cost(x):
        r = pin.computeGeneralizedGravity(model, data, x) * w
        return float(r @ r)

    f, step = cost(q), 1.0
    for _ in range(steps):
        r = pin.computeGeneralizedGravity(model, data, q) * w
        grad = 2.0 * pin.computeGeneralizedGravityDerivatives(model, data, q).T @ (r * w)  # (n,)
        gn = float(np.linalg.norm(grad))
        if gn < 1e-12:
            break
        while step > 1e-8:
            cand = np.clip(q - step * grad / gn, lo, hi)
            fc = cost(cand)
            if fc < f:
                q, f, step = cand, fc, step * 1.5
                break
            step *= 0.5
        else:
            break
    return q
