"""Faults and bad input lose nothing: signals, concurrent writers, sizes, foreign or corrupt files.

The signal tests run the real CLI in a subprocess (its own session, so that nothing reaches this
test process) and wait for markers (records on disk, a line on stdout), never for a fixed time;
their deadlines are generous so that they hold on a loaded machine. Every CLI error must be one
line ``rptc-pin: error: …`` on stderr with exit code 2.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rptc_pin import sweep
from rptc_pin.cli import main
from rptc_pin.errors import ConfigError, ResultError, SimulationError
from rptc_pin.scenario.config import load_config
from rptc_pin.scenario.outdir import LOCK_FILE, atomic_write
from rptc_pin.sim.log import SimLog
from rptc_pin.sweeps.store import META_FILE, SAMPLES_FILE

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper_fig11.toml"
CLI = [sys.executable, "-m", "rptc_pin.cli"]
ENV = dict(os.environ, RPTC_HEADLESS="1", MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
SHORT = 0.3  # [s] duration of the sweeps made only to have records on disk


def _one_line_error(rc: int, err: str, *patterns: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("rptc-pin: error: "), err
    for p in patterns:
        assert p in lines[0], (p, lines[0])
    return lines[0]


def _cli(capsys, argv: list[str]) -> tuple[int, str, str]:
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


# --------------------------------------------------------------------------- processes


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    found, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in found:
                found.add(c)
                todo.append(c)
    return found


def _running(pid: int) -> bool:
    """Alive and not a zombie (a dead process its new parent has not reaped yet)."""
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def _wait_gone(pids: set[int], timeout: float = 15.0) -> set[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(_running(p) for p in pids):
        time.sleep(0.1)
    return {p for p in pids if _running(p)}


def _start_sweep(out: Path, *extra: str) -> subprocess.Popen:
    """The real CLI sweep of 400 samples of 3 s (a minute or more) with the default pool."""
    cmd = [*CLI, "sweep", str(CONFIG), "--samples", "400", "--duration", "3", "--batch", "1", "--out", str(out),
           "--no-plots", *extra]  # fmt: skip
    return subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)  # fmt: skip


def _wait_for_workers(proc: subprocess.Popen, out: Path, k: int = 2, timeout: float = 180.0) -> set[int]:
    """Wait until the sweep has written ``k`` records (its workers are running); returns the
    sweep's descendants (forkserver, resource tracker, workers) at that moment."""
    path = out / SAMPLES_FILE
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if path.exists() and len(path.read_text().splitlines()) >= k:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read().decode()
    return _descendants(proc.pid)


def _kill_all(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_stop_a_sweep_like_ctrl_c(tmp_path, sig, code):
    out = tmp_path / "s"
    proc = _start_sweep(out)
    try:
        below = _wait_for_workers(proc, out)
        assert len(below) >= 3, below  # forkserver, resource tracker, 2 workers
        os.kill(proc.pid, sig)  # the parent only, as `kill PID` does
        _, err = proc.communicate(timeout=60)
    finally:
        _kill_all(proc)
    err = err.decode()
    path = out / SAMPLES_FILE
    k = len(path.read_text().splitlines())
    assert proc.returncode == code, err
    assert "Traceback" not in err
    assert [ln for ln in err.splitlines() if ln.strip()][-1] == (
        f"rptc-pin: terminated by {signal.Signals(sig).name}; {k} finished sample(s) are kept in '{path}': "
        "run the same command again to resume"
    )
    assert 2 <= k < 400
    assert _wait_gone(below) == set()
    for line in path.read_text().splitlines():  # every kept record is whole
        assert json.loads(line)["index"] >= 0


def test_no_worker_outlives_a_killed_sweep(tmp_path):
    out = tmp_path / "k"
    proc = _start_sweep(out)
    try:
        below = _wait_for_workers(proc, out)
        assert len(below) >= 3, below
        os.kill(proc.pid, signal.SIGKILL)  # nothing of ours runs in the parent any more
        proc.wait(timeout=30)
        left = _wait_gone(below, timeout=10.0)
    finally:
        _kill_all(proc)
        for p in _descendants(proc.pid) | below:
            if _running(p):
                os.kill(p, signal.SIGKILL)
    assert left == set(), f"still running 10 s after the sweep was killed: {sorted(left)}"


def test_play_ends_with_130_on_ctrl_c_and_stops_its_server(tmp_path, paper_robot):
    from test_playback import write_result_dir

    d = write_result_dir(tmp_path / "r", [(paper_robot, "RPTC", 0.3)], T=1.0)
    env = {k: v for k, v in ENV.items() if k != "RPTC_HEADLESS"}  # play waits for a browser
    proc = subprocess.Popen([*CLI, "play", str(d)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    try:
        seen = []
        for line in proc.stdout:  # blocks until the marker (or the end of the output)
            seen.append(line)
            if line.startswith("waiting for a browser"):
                break
        assert seen and seen[-1].startswith("waiting for a browser"), "".join(seen) + proc.stderr.read()
        server = _descendants(proc.pid)
        assert server, "play started no meshcat server"
        os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        _kill_all(proc)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "rptc-pin: interrupted"
    assert _wait_gone(server) == set()


# --------------------------------------------------------------------------- one writer per folder


def _hold_lock(path: Path) -> subprocess.Popen:
    """Another process holding ``path``'s lock until its stdin closes."""
    code = (
        "import sys\nfrom rptc_pin.scenario.outdir import locked\n"
        f"with locked({str(path)!r}):\n    print('locked', flush=True)\n    sys.stdin.read()\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=ENV, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert proc.stdout.readline().strip() == "locked"
    return proc


def test_a_second_writer_into_one_folder_gets_one_line(tmp_path, capsys):
    out = tmp_path / "busy"
    holder = _hold_lock(out)
    try:
        rc, _, err = _cli(capsys, ["run", str(CONFIG), "--out", str(out), "--duration", "0.1"])
        _one_line_error(rc, err, "in use by another rptc-pin process")
        rc, _, err = _cli(capsys, ["sweep", str(CONFIG), "--samples", "2", "--duration", "0.1", "--out", str(out)])
        _one_line_error(rc, err, "in use by another rptc-pin process")
        with pytest.raises(ResultError, match="in use"):
            sweep(load_config(CONFIG), samples=2, out_dir=out, workers=1, duration=0.1)
        assert sorted(p.name for p in out.iterdir()) == [LOCK_FILE]  # nothing written
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
    # the lock goes with the process that held it
    result = sweep(load_config(CONFIG), samples=2, out_dir=out, workers=1, duration=0.1, plots=False)
    assert len(result["samples"]) == 2


def test_out_that_cannot_be_written_fails_before_any_work(tmp_path, capsys):
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    for target in (a_file, Path("/proc/rptc-pin-test/out")):
        rc, _, err = _cli(capsys, ["run", str(CONFIG), "--out", str(target), "--duration", "0.1"])
        _one_line_error(rc, err, str(target))
        rc, _, err = _cli(capsys, ["sweep", str(CONFIG), "--samples", "2", "--duration", "0.1", "--out", str(target)])
        _one_line_error(rc, err, str(target))
    assert a_file.read_text() == "x"


def test_atomic_write_leaves_the_old_file_and_no_temporary_on_failure(tmp_path):
    path = tmp_path / "metrics.json"
    path.write_text("old")
    with pytest.raises(RuntimeError), atomic_write(path) as fh:
        fh.write("half of the new")
        raise RuntimeError("disk full")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["metrics.json"]
    with atomic_write(path, "wb") as fh:
        fh.write(b"new")
    assert path.read_bytes() == b"new" and [p.name for p in tmp_path.iterdir()] == ["metrics.json"]
    with pytest.raises(ResultError, match="cannot write"):  # the folder is gone: one line
        with atomic_write(tmp_path / "gone" / "x.npz", "wb"):
            pass


def test_a_run_leaves_no_temporary_file(tmp_path, capsys):
    out = tmp_path / "r"
    rc, _, _ = _cli(capsys, ["run", str(CONFIG), "--out", str(out), "--duration", "0.2", "--html"])
    assert rc == 0
    names = sorted(p.name for p in out.iterdir())
    assert "metrics.json" in names and "playback.html" in names and "report.md" in names
    assert not [n for n in names if "tmp" in n], names


# --------------------------------------------------------------------------- sizes up front


@pytest.mark.parametrize(
    "argv, pattern",
    [
        (["run", str(CONFIG), "--duration", "1e9"], "RK4 steps per run"),
        (["run", str(CONFIG), "--duration", "9e6"], "needs about"),  # 9e9 samples: > 1 TB
        (["run", str(CONFIG), "--duration", "0.0005"], "shorter than dt"),
        (["sweep", str(CONFIG), "--samples", "1e9", "--duration", "1"], "records"),
        (["sweep", str(CONFIG), "--samples", "4", "--duration", "1e9"], "RK4 steps per run"),
        (["sweep", str(CONFIG), "--samples", "4", "--duration", "0.0005"], "shorter than dt"),
    ],
)
def test_sizes_that_cannot_fit_are_refused_at_once(tmp_path, capsys, argv, pattern):
    out = tmp_path / "never"
    t0 = time.perf_counter()
    rc, _, err = _cli(capsys, [*argv, "--out", str(out)])
    _one_line_error(rc, err, pattern)
    assert time.perf_counter() - t0 < 60  # refused, not attempted
    assert not out.exists()


def test_substeps_that_cannot_finish_are_refused(tmp_path, capsys):
    text = CONFIG.read_text(encoding="utf-8")
    cfg = tmp_path / "many_substeps.toml"
    cfg.write_text("substeps = 100000000\n" + text, encoding="utf-8")
    rc, _, err = _cli(capsys, ["run", str(cfg), "--out", str(tmp_path / "never")])
    _one_line_error(rc, err, "RK4 steps per run", "substeps")
    with pytest.raises(ConfigError, match="RK4 steps"):
        sweep(load_config(cfg), samples=2, out_dir=tmp_path / "never", workers=1)
    assert not (tmp_path / "never").exists()


# --------------------------------------------------------------------------- resuming the right sweep


@pytest.fixture(scope="module")
def small_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults") / "small"
    sweep(load_config(CONFIG), samples=3, out_dir=out, workers=1, duration=SHORT, plots=False)
    return out


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(LOCK_FILE))
    return dst


def test_meta_and_every_record_carry_the_fingerprint(small_sweep, tmp_path):
    meta = json.loads((small_sweep / META_FILE).read_text())
    fps = {json.loads(line)["fingerprint"] for line in (small_sweep / SAMPLES_FILE).read_text().splitlines()}
    assert fps == {meta["fingerprint"]} and len(meta["fingerprint"]) == 16
    # another seed, robot or config is another fingerprint
    other = sweep(load_config(CONFIG), samples=1, out_dir=tmp_path / "seed1", workers=1, duration=SHORT, seed=1,
                  plots=False)  # fmt: skip
    assert other["sweep"]["fingerprint"] != meta["fingerprint"]


def test_resume_refuses_a_record_of_another_sweep(small_sweep, tmp_path, capsys):
    out = _copy(small_sweep, tmp_path / "mixed")
    lines = (out / SAMPLES_FILE).read_text().splitlines()
    foreign = json.loads(lines[1])
    foreign["fingerprint"] = "0123456789abcdef"  # same robot, seed and initial state, other config
    (out / SAMPLES_FILE).write_text("\n".join([lines[0], json.dumps(foreign), lines[2]]) + "\n")
    with pytest.raises(ResultError, match="sample 1 belongs to another sweep"):
        sweep(load_config(CONFIG), samples=3, out_dir=out, workers=1, duration=SHORT, plots=False)
    rc, _, err = _cli(capsys, ["sweep", str(CONFIG), "--samples", "3", "--duration", str(SHORT), "--out", str(out),
                               "--workers", "1"])  # fmt: skip
    _one_line_error(rc, err, "belongs to another sweep")


@pytest.mark.parametrize(
    "damage, pattern",
    [
        (lambda rec: rec.update(index=-1), "index must be an integer ≥ 0, got -1"),
        (lambda rec: rec.pop("settling_time"), "has no 'settling_time'"),
        (lambda rec: rec.update(index="2"), "index must be an integer"),
    ],
)
def test_a_broken_record_is_one_line(small_sweep, tmp_path, capsys, damage, pattern):
    out = _copy(small_sweep, tmp_path / "broken")
    lines = (out / SAMPLES_FILE).read_text().splitlines()
    rec = json.loads(lines[0])
    damage(rec)
    (out / SAMPLES_FILE).write_text("\n".join([json.dumps(rec), *lines[1:]]) + "\n")
    rc, _, err = _cli(capsys, ["sweep", str(CONFIG), "--samples", "3", "--duration", str(SHORT), "--out", str(out),
                               "--workers", "1"])  # fmt: skip
    _one_line_error(rc, err, pattern, "line 1")


@pytest.mark.parametrize("text", ["[1, 2]", '"a string"', "{not json", ""])
def test_a_broken_header_is_one_line(small_sweep, tmp_path, capsys, text):
    out = _copy(small_sweep, tmp_path / "meta")
    (out / META_FILE).write_text(text)
    rc, _, err = _cli(capsys, ["sweep", str(CONFIG), "--samples", "3", "--duration", str(SHORT), "--out", str(out),
                               "--workers", "1"])  # fmt: skip
    _one_line_error(rc, err, "is not a sweep header")


def test_a_garbled_line_inside_the_records_is_one_line(small_sweep, tmp_path):
    out = _copy(small_sweep, tmp_path / "garbled")
    lines = (out / SAMPLES_FILE).read_text().splitlines()
    (out / SAMPLES_FILE).write_text("\n".join([lines[0], "}{", *lines[1:]]) + "\n")
    with pytest.raises(ResultError, match="line 2 is not JSON"):
        sweep(load_config(CONFIG), samples=3, out_dir=out, workers=1, duration=SHORT, plots=False)


def test_a_truncated_log_is_one_line(tmp_path, capsys):
    out = tmp_path / "r"
    assert _cli(capsys, ["run", str(CONFIG), "--out", str(out), "--duration", "0.2", "--no-plots"])[0] == 0
    log = next(out.glob("*.npz"))
    data = log.read_bytes()
    for cut in (len(data) // 2, 10, 0):
        log.write_bytes(data[:cut])
        with pytest.raises(ResultError, match="is not an rptc-pin log"):
            SimLog.load(log)
        rc, _, err = _cli(capsys, ["export-html", str(out)])
        _one_line_error(rc, err, str(log))


# --------------------------------------------------------------------------- Dask


@pytest.mark.parametrize("address", ["bogus://nowhere", "tcp://host:notaport", "tcp://127.0.0.1:99999"])
def test_a_bad_scheduler_address_is_one_line(tmp_path, capsys, address):
    rc, _, err = _cli(capsys, ["sweep", str(CONFIG), "--samples", "2", "--duration", "0.1", "--out",
                               str(tmp_path / "d"), "--scheduler", address])  # fmt: skip
    _one_line_error(rc, err, address)
    assert not (tmp_path / "d").exists()


def test_an_executor_failing_mid_sweep_keeps_the_records(tmp_path):
    """What a Dask client reports when its scheduler dies: its futures fail (CancelledError)."""
    import concurrent.futures as cf

    class Dying(cf.Executor):
        def __init__(self) -> None:
            self.n = 0

        def submit(self, fn, /, *args, **kwargs):
            f: cf.Future = cf.Future()
            self.n += 1
            if self.n > 2:
                f.cancel()
                f.set_running_or_notify_cancel()
            else:
                f.set_result(fn(*args, **kwargs))
            return f

    out = tmp_path / "dying"
    with pytest.raises(SimulationError, match=r"executor failed .*CancelledError.* 2 records completed are kept"):
        sweep(load_config(CONFIG), samples=5, out_dir=out, executor=Dying(), duration=SHORT, plots=False, batch=1)
    assert len((out / SAMPLES_FILE).read_text().splitlines()) == 2
    again = sweep(load_config(CONFIG), samples=5, out_dir=out, workers=1, duration=SHORT, plots=False)
    assert again["timing"]["samples_resumed"] == 2 and np.all([r["index"] for r in again["samples"]] == np.arange(5))


@pytest.mark.slow
def test_the_dask_scheduler_dying_mid_sweep_is_one_line(tmp_path):
    """A real scheduler and worker (the dask CLI), killed while the sweep runs on them."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    sched = subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], env=ENV,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                               "--no-dashboard"], env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)  # fmt: skip
    out = tmp_path / "dask"
    proc = None
    try:
        proc = _start_sweep(out, "--scheduler", address)
        path = out / SAMPLES_FILE
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and proc.poll() is None:
            if path.exists() and path.read_text().count("\n") >= 1:
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.stderr.read().decode()
        os.killpg(sched.pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        for p in (sched, worker, proc):
            if p is not None:
                _kill_all(p)
    lines = [ln for ln in err.decode().splitlines() if ln.strip()]
    assert proc.returncode == 2, err.decode()[-3000:]
    assert all(ln.startswith("rptc-pin: ") for ln in lines), err.decode()[-3000:]  # our notes only
    assert lines[-1].startswith("rptc-pin: error: the executor failed during the sweep")
    assert "records completed are kept" in lines[-1]
