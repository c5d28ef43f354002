"""The log reader (rptc_pin.ident.logs) and the filter (rptc_pin.ident.filtering), on files written here."""

from __future__ import annotations

import numpy as np
import pytest

from rptc_pin.errors import DataError
from rptc_pin.ident.filtering import states_of
from rptc_pin.ident.logs import JointLog, read_log, read_trajectory, write_csv

NAMES = ("j1", "j2")


def _write(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(str(x) for x in r) for r in rows) + "\n")
    return path


def test_csv_columns_by_name_sorted_deduplicated_nan_dropped(tmp_path):
    # columns in another order than the robot's, an extra column, stamps out of order, a repeated
    # stamp (the later row wins), a NaN effort (dropped), an empty velocity field (dropped)
    header = ["effort/j2", "time", "position/j2", "comment", "position/j1", "effort/j1", "velocity/j1", "velocity/j2"]
    rows = []
    for k in range(30):
        t = 0.01 * k
        rows.append([-k, t, 2 * k, "x", k, 10 * k, 0.5, 0.25])
    rows[5], rows[6] = rows[6], rows[5]  # out of order
    rows.append([-999, 0.1, 999, "x", 999, 999, 0.5, 0.25])  # t = 0.1 again: replaces sample 10
    rows[12][0] = "nan"  # effort/j2 of t = 0.12
    rows[13][7] = ""  # velocity/j2 of t = 0.13
    log = read_log(_write(tmp_path / "a.csv", header, rows), NAMES)
    assert isinstance(log, JointLog) and log.joint_names == NAMES
    assert np.all(np.diff(log.t) > 0)
    assert len(log.t) == 28  # 30 − the replaced duplicate − the NaN − the empty field
    k = np.round(log.t / 0.01).astype(int)
    assert 12 not in k and 13 not in k
    i10 = int(np.flatnonzero(k == 10)[0])
    np.testing.assert_array_equal(log.q[i10], [999, 999])
    other = k != 10
    np.testing.assert_array_equal(log.q[other], np.column_stack([k, 2 * k])[other])
    np.testing.assert_array_equal(log.effort[other], np.column_stack([10 * k, -k])[other])
    assert log.notes and any("repeated" in n for n in log.notes) and any("NaN" in n for n in log.notes)
    assert not log.q.flags.writeable


def test_csv_without_velocity_and_errors(tmp_path):
    rows = [[0.01 * k, k, k, 1.0, 1.0] for k in range(30)]
    log = read_log(
        _write(tmp_path / "b.csv", ["time", "position/j1", "position/j2", "effort/j1", "effort/j2"], rows), NAMES
    )
    assert log.v is None
    with pytest.raises(DataError, match="position/j3"):
        read_log(tmp_path / "b.csv", ("j1", "j3"))
    with pytest.raises(DataError, match="does not exist"):
        read_log(tmp_path / "missing.csv", NAMES)
    _write(tmp_path / "c.csv", ["time", "position/j1", "position/j2"], rows)
    with pytest.raises(DataError, match="no effort"):
        read_log(tmp_path / "c.csv", NAMES)
    assert read_log(tmp_path / "c.csv", NAMES, need_effort=False).effort is None
    _write(tmp_path / "d.csv", ["time", "position/j1", "position/j2", "effort/j1", "effort/j2"], rows[:5])
    with pytest.raises(DataError, match="usable sample"):
        read_log(tmp_path / "d.csv", NAMES)


def _bag(path, storage, messages):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    JS, Header, Time = (
        ts.types[k] for k in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header", "builtin_interfaces/msg/Time")
    )
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        conn = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        other = w.add_connection("/other/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        for t, names, pos, vel, eff in messages:
            ns = int(round(t * 1e9))
            msg = JS(
                header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                name=list(names),
                position=np.array(pos, float),
                velocity=np.array(vel, float),
                effort=np.array(eff, float),
            )
            w.write(conn, ns, ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
        w.write(other, 1, ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    return path


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bag_joints_matched_by_name_other_publishers_skipped(tmp_path, storage):
    msgs = []
    for k in range(40):
        t = 5.0 + 0.002 * k
        # the message names j2 first and carries a gripper joint
        msgs.append((t, ["j2", "finger", "j1"], [2.0 * k, 9.0, 1.0 * k], [], [-1.0 * k, 0.0, 3.0 * k]))
        if k % 10 == 0:  # a gripper driver publishing on the same topic
            msgs.append((t + 0.001, ["finger"], [0.5], [], [0.0]))
    log = read_log(_bag(tmp_path / "bag", storage, msgs), NAMES)
    k = np.arange(40)
    np.testing.assert_allclose(log.t, 5.0 + 0.002 * k, atol=1e-9)
    np.testing.assert_array_equal(log.q, np.column_stack([k, 2.0 * k]))
    np.testing.assert_array_equal(log.effort, np.column_stack([3.0 * k, -1.0 * k]))
    assert log.v is None  # empty velocity arrays
    with pytest.raises(DataError, match="no topic '/js'.*/joint_states"):
        read_log(tmp_path / "bag", NAMES, topic="/js")
    with pytest.raises(DataError, match="names every joint"):
        read_log(tmp_path / "bag", ("j1", "j9"))


def test_npz_run_log(tmp_path):
    from rptc_pin.sim.log import SimLog

    T, n = 50, 2
    t = 1e-3 * np.arange(T)
    q = np.column_stack([np.sin(t), np.cos(t)])
    z = np.zeros((T, n))
    u = np.column_stack([t, -t])
    SimLog(t=t, q=q, v=z + 1, q_d=z, v_d=z, a_d=z, u=u, u_cmd=u, saturated=z.astype(bool), d=z + 5).save(
        tmp_path / "run.npz"
    )
    log = read_log(tmp_path / "run.npz", NAMES)
    np.testing.assert_array_equal(log.q, q)
    np.testing.assert_array_equal(log.effort, u)  # the motor torque, without the disturbance d
    with pytest.raises(DataError, match="3"):
        read_log(tmp_path / "run.npz", ("a", "b", "c"))


def test_filter_recovers_derivatives_and_cuts_at_gaps():
    # q = A sin(ω t) at 500 Hz with a 0.5 s gap and jittered stamps: q̇ and q̈ from the filter
    # against the closed forms, inside each segment
    rng = np.random.default_rng(3)
    w, A = 2 * np.pi * 0.5, 0.8
    t = np.concatenate([np.arange(0, 6, 0.002), np.arange(6.5, 12, 0.002)])
    t = t + rng.uniform(-2e-4, 2e-4, t.size)
    q = np.column_stack([A * np.sin(w * t), A * np.cos(w * t)])
    log = JointLog(t=t, q=q, v=None, effort=q.copy(), joint_names=NAMES)
    st = states_of(log, cutoff=10.0)
    assert set(np.unique(st.segment)) == {0, 1}
    assert np.all(np.diff(st.t[st.segment == 0]) > 0) and st.t[st.segment == 0].max() < 6.0
    v_ref = np.column_stack([A * w * np.cos(w * st.t), -A * w * np.sin(w * st.t)])
    a_ref = np.column_stack([-A * w * w * np.sin(w * st.t), -A * w * w * np.cos(w * st.t)])
    np.testing.assert_allclose(st.v, v_ref, atol=2e-3 * A * w)
    np.testing.assert_allclose(st.a, a_ref, atol=2e-2 * A * w * w)


def test_read_trajectory_and_write_csv(tmp_path):
    t = np.linspace(0, 1, 11)
    q = np.column_stack([t, 2 * t])
    write_csv(tmp_path / "tr.csv", t, {"position": (NAMES, q), "velocity": (NAMES, q * 0 + 1)})
    tt, qq, vv, aa = read_trajectory(tmp_path / "tr.csv", NAMES)
    np.testing.assert_allclose(qq, q, rtol=1e-9)
    assert aa is None and vv.shape == q.shape
    write_csv(tmp_path / "bad.csv", t[::-1], {"position": (NAMES, q)})
    with pytest.raises(DataError, match="increase"):
        read_trajectory(tmp_path / "bad.csv", NAMES)
