"""The one reader of measured joint logs: a CSV, a ROS 2 bag of ``JointState``, or a rptc-pin run.

Every format becomes a :class:`JointLog`: the time stamps and, per sample, the position, the
velocity (when the log has it) and the effort of the robot's joints, matched by name.

Formats (chosen by the path: a ``.csv`` file, a ``.npz`` file, or a bag directory / ``.db3`` /
``.mcap`` file):

* **CSV**: a header row with ``time`` [s], ``position/<joint>`` [rad or m], optionally
  ``velocity/<joint>`` [rad/s or m/s] and ``effort/<joint>`` [N·m or N], SI units, joints by their
  URDF names; other columns are ignored. An empty field reads as NaN.
* **ROS 2 bag** (sqlite3 or MCAP storage, read with ``rosbags``, no ROS install):
  ``sensor_msgs/msg/JointState`` on a topic (default ``/joint_states``), stamped by the message's
  header (the bag's receive time when the header stamp is 0); joints matched by name, whatever their
  order in the message. Messages that do not name every joint of the robot (another publisher on
  the same topic, e.g. a gripper's) are skipped; an empty ``velocity`` or ``effort`` array reads
  as NaN.
* **npz**: a rptc-pin run's log (:class:`rptc_pin.sim.log.SimLog`): its ``q``, ``v`` and the applied
  torque ``u`` (the motor torque: the external disturbance ``d`` is not part of it, as no sensor
  on a real arm would see it), joints in the robot's order.

What every format gets, in this order:

1. samples sorted by time stamp (uneven stamps are kept as they are);
2. a repeated time stamp keeps its last sample (a republished message replaces the earlier one);
3. a sample with a NaN or infinite position or effort (or velocity, when the log has velocities)
   is dropped; a velocity column that is NaN throughout means "no velocity";
4. gaps are kept: :mod:`rptc_pin.ident.filtering` cuts the log into segments at each gap.

What is dropped is counted in :attr:`JointLog.notes`. What cannot be used is one
:class:`~rptc_pin.errors.DataError` line: a missing file, topic or joint, no effort, fewer than
:data:`MIN_SAMPLES` samples left.
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import DataError
from . import DEFAULT_TOPIC

__all__ = ["MIN_SAMPLES", "JointLog", "read_log", "read_trajectory", "write_csv"]

#: Fewest usable samples a log may have after the rules above.
MIN_SAMPLES = 20


@dataclasses.dataclass(frozen=True, eq=False)
class JointLog:
    """A measured log of n joints, T samples sorted by time. Arrays are read-only.

    Attributes:
        t: time stamps, strictly increasing, (T,) [s].
        q: joint positions, (T, n) [rad or m].
        v: joint velocities, (T, n) [rad/s or m/s], or None when the log has none.
        effort: joint efforts, (T, n) [N·m or N], or None when the log has none.
        joint_names: the n joints, in the robot's order.
        source: the file or directory read.
        notes: one line for each thing the reader dropped or assumed.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray | None
    effort: np.ndarray | None
    joint_names: tuple[str, ...]
    source: str = ""
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for a in (self.t, self.q, self.v, self.effort):
            if a is not None:
                a.setflags(write=False)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.q.shape[1]

    @property
    def duration(self) -> float:
        """t[-1] − t[0] [s]."""
        return float(self.t[-1] - self.t[0])


def read_log(
    path: str | Path, joint_names: Sequence[str], *, topic: str = DEFAULT_TOPIC, need_effort: bool = True
) -> JointLog:
    """Read a CSV, a ROS 2 bag or a rptc-pin npz log for the joints ``joint_names``.

    Args:
        path: a ``.csv`` file, a ``.npz`` run log, or a ROS 2 bag (its directory, ``.db3`` or ``.mcap``).
        joint_names: the robot's joints, in its order; every one must be in the log.
        topic: the bag's ``sensor_msgs/msg/JointState`` topic.
        need_effort: refuse a log without effort (identification needs it; a prediction does not).

    Raises:
        DataError: see the module docstring.
    """
    path = Path(path)
    names = tuple(joint_names)
    if not path.exists():
        raise DataError(f"log '{path}' does not exist")
    if path.is_dir() or path.suffix in (".db3", ".mcap"):
        t, q, v, tau = _read_bag(path, names, topic)
    elif path.suffix == ".csv":
        t, q, v, tau = _read_csv(path, names)
    elif path.suffix == ".npz":
        t, q, v, tau = _read_npz(path, names)
    else:
        raise DataError(f"log '{path}': unknown format (a .csv, a .npz run log, or a ROS 2 bag directory)")
    return _clean(str(path), names, t, q, v, tau, need_effort)


def _clean(source, names, t, q, v, tau, need_effort) -> JointLog:
    notes = []
    if need_effort and (tau is None or np.all(np.isnan(tau))):
        raise DataError(f"log '{source}' has no effort (effort/<joint> columns or JointState.effort)")
    if tau is not None and np.all(np.isnan(tau)):
        tau = None
    if v is not None and np.all(np.isnan(v)):
        v = None
    order = np.argsort(t, kind="stable")
    t, q = t[order], q[order]
    v = None if v is None else v[order]
    tau = None if tau is None else tau[order]
    # a repeated stamp keeps its last sample: keep k where t[k] != t[k+1]
    last = np.append(t[1:] != t[:-1], True)
    if not last.all():
        notes.append(f"{int((~last).sum())} sample(s) with a repeated time stamp replaced by the later one")
    ok = last & np.isfinite(t) & np.isfinite(q).all(axis=1)
    if v is not None:
        ok &= np.isfinite(v).all(axis=1)
    if tau is not None:
        ok &= np.isfinite(tau).all(axis=1)
    bad = int((last & ~ok).sum())
    if bad:
        notes.append(f"{bad} sample(s) with a NaN or infinite value dropped")
    if ok.sum() < MIN_SAMPLES:
        raise DataError(f"log '{source}': {int(ok.sum())} usable sample(s), at least {MIN_SAMPLES} needed")
    return JointLog(
        t=np.ascontiguousarray(t[ok], dtype=float),
        q=np.ascontiguousarray(q[ok], dtype=float),
        v=None if v is None else np.ascontiguousarray(v[ok], dtype=float),
        effort=None if tau is None else np.ascontiguousarray(tau[ok], dtype=float),
        joint_names=names,
        source=source,
        notes=tuple(notes),
    )


def _float(s: str) -> float:
    s = s.strip()
    if not s:
        return np.nan
    try:
        return float(s)
    except ValueError:
        return np.nan


def _read_csv(path: Path, names, kinds: tuple[str, ...] = ("position", "velocity", "effort")):
    """time and one (T, n) block per kind (None when the file has no column of that kind)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise DataError(f"log '{path}' is empty")
    header = [h.strip() for h in rows[0]]
    col = {h: i for i, h in enumerate(header)}
    if "time" not in col:
        raise DataError(f"log '{path}' has no 'time' column (columns: {', '.join(header[:8])}…)")
    missing = [n for n in names if f"position/{n}" not in col]
    if missing:
        raise DataError(f"log '{path}' has no column position/{missing[0]} (joint '{missing[0]}' of the robot)")
    width = len(header)
    data = np.array([[_float(x) for x in r[:width]] + [np.nan] * (width - len(r)) for r in rows[1:] if r])
    if data.size == 0:
        raise DataError(f"log '{path}' has a header but no samples")

    def block(kind: str):
        have = [f"{kind}/{n}" in col for n in names]
        if not any(have):
            return None
        if not all(have):
            miss = names[have.index(False)]
            raise DataError(f"log '{path}' has {kind} columns but none for joint '{miss}' ({kind}/{miss})")
        return data[:, [col[f"{kind}/{n}"] for n in names]]

    return (data[:, col["time"]], *(block(k) for k in kinds))


def read_trajectory(path: str | Path, joint_names: Sequence[str]):
    """A desired trajectory from a CSV (``time``, ``position/<joint>``, optionally
    ``velocity/<joint>`` and ``acceleration/<joint>``): (t (T,), q, v | None, a | None, each (T, n)).

    Raises:
        DataError: a missing file or joint, a NaN, time stamps not strictly increasing, fewer than
            2 samples.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"trajectory file '{path}' does not exist")
    t, q, v, a = _read_csv(path, tuple(joint_names), ("position", "velocity", "acceleration"))
    for kind, x in (("time", t), ("position", q), ("velocity", v), ("acceleration", a)):
        if x is not None and not np.all(np.isfinite(x)):
            raise DataError(f"trajectory file '{path}': a {kind} value is empty, NaN or infinite")
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        raise DataError(f"trajectory file '{path}': time must increase strictly over ≥ 2 samples")
    return t, q, v, a


def _read_npz(path: Path, names):
    from ..sim.log import SimLog

    log = SimLog.load(path)
    if log.n != len(names):
        raise DataError(f"log '{path}' has {log.n} joints, the robot {len(names)}")
    return np.array(log.t), np.array(log.q), np.array(log.v), np.array(log.u)


def _pick(values, rows: list[int], size: int) -> np.ndarray:
    """The robot's joints of one JointState array; NaN when the array is not one per name."""
    arr = np.asarray(values, dtype=float)
    return arr[rows] if arr.size == size else np.full(len(rows), np.nan)


def _read_bag(path: Path, names, topic: str):
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:  # pragma: no cover - the identify extra
        raise DataError("reading a ROS 2 bag needs rosbags (pip install 'rptc-pin[identify]')") from None
    from rosbags.typesys import Stores, get_typestore

    bag = path.parent if path.is_file() else path
    try:
        reader = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises its own ReaderError, or OSError
        raise DataError(f"log '{path}': cannot read the ROS 2 bag: {' '.join(str(exc).split())}") from None
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            have = sorted({c.topic for c in reader.connections if c.msgtype.endswith("JointState")})
            raise DataError(f"log '{path}': no topic '{topic}' (JointState topics: {', '.join(have) or 'none'})")
        wrong = [c.msgtype for c in conns if c.msgtype != "sensor_msgs/msg/JointState"]
        if wrong:
            raise DataError(f"log '{path}': topic '{topic}' carries {wrong[0]}, not sensor_msgs/msg/JointState")
        t, q, v, tau, skipped = [], [], [], [], 0
        for conn, stamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            index = {nm: i for i, nm in enumerate(msg.name)}
            if any(nm not in index for nm in names):
                skipped += 1
                continue
            rows = [index[nm] for nm in names]
            sec = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            t.append(sec if sec > 0 else 1e-9 * stamp)
            q.append(_pick(msg.position, rows, len(msg.name)))
            v.append(_pick(msg.velocity, rows, len(msg.name)))
            tau.append(_pick(msg.effort, rows, len(msg.name)))
    finally:
        reader.close()
    if not t:
        missing = names[0] if skipped else "any"
        raise DataError(f"log '{path}': no JointState message on '{topic}' names every joint (e.g. '{missing}')")
    return np.array(t), np.array(q), np.array(v), np.array(tau)


def write_csv(path: str | Path, t: np.ndarray, columns: dict[str, tuple[Sequence[str], np.ndarray]]) -> Path:
    """Write ``time`` and blocks of per-joint columns ``<kind>/<joint>`` (e.g. ``{"effort": (names,
    (T, n) array)}``) as a CSV; the file is written whole or not at all."""
    from ..scenario.outdir import atomic_write

    path = Path(path)
    header = ["time"]
    blocks = [np.asarray(t, dtype=float)[:, None]]
    for kind, (names, arr) in columns.items():
        header += [f"{kind}/{n}" for n in names]
        blocks.append(np.asarray(arr, dtype=float))
    data = np.hstack(blocks)
    with atomic_write(path, "w") as fh:
        fh.write(",".join(header) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.10g")
    return path
