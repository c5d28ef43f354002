"""Sweeps: the same per-sample results on every executor, resumable after a crash, checked headers.

Short runs (3 s, 6 samples) of the paper case (configs/paper_fig11.toml, RPTC) keep this file
fast; the 200-sample verdict itself is in docs/sweep-verdict.md.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import pytest

from rptc_pin import sweep
from rptc_pin.cli import main
from rptc_pin.errors import ConfigError, ResultError, SimulationError
from rptc_pin.scenario.config import load_config
from rptc_pin.sweeps.plan import sample_state
from rptc_pin.sweeps.store import SAMPLES_FILE
from rptc_pin.sweeps.summary import summarize

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper_fig11.toml"
N = 6
DURATION = 3.0  # [s]
# timing fields: the only per-sample values allowed to differ between executors
_TIMING = ("sim_wall_s",)


def _per_sample(result: dict) -> list[dict]:
    return [{k: v for k, v in rec.items() if k not in _TIMING} for rec in result["samples"]]


def _summary(result: dict) -> dict:
    return {k: v for k, v in result.items() if k not in ("samples", "timing", "traj_steps_per_s")}


@pytest.fixture(scope="module")
def cfg():
    return load_config(CONFIG)


@pytest.fixture(scope="module")
def serial(cfg, tmp_path_factory):
    """The reference: every sample run in this process, one after the other (run_one each)."""
    out = tmp_path_factory.mktemp("sweep") / "serial"
    result = sweep(cfg, samples=N, out_dir=out, workers=1, duration=DURATION, seed=0, batch=1)
    return out, result


def test_initial_states_depend_on_seed_and_index_only(paper_robot):
    lo, hi = paper_robot.lower, paper_robot.upper
    q_a, v_a = sample_state(3, 17, lo, hi, 1.0)
    q_b, v_b = sample_state(3, 17, lo, hi, 1.0)
    assert np.array_equal(q_a, q_b) and np.array_equal(v_a, v_b)
    assert not np.array_equal(q_a, sample_state(4, 17, lo, hi, 1.0)[0])
    assert not np.array_equal(q_a, sample_state(3, 18, lo, hi, 1.0)[0])
    # zero velocity box: v0 = +0.0 exactly, and the same postures as with a box
    q_0, v_0 = sample_state(3, 17, lo, hi, 0.0)
    assert np.array_equal(q_0, q_a) and np.all(v_0 == 0.0) and not np.any(np.signbit(v_0))
    qs = np.array([sample_state(0, i, lo, hi, 0.5) for i in range(500)])  # (500, 2, n)
    assert np.all(qs[:, 0] >= lo) and np.all(qs[:, 0] <= hi)
    assert np.all(np.abs(qs[:, 1]) <= 0.5)
    # uniform in [-π, π]: the mean is near 0 (±4 standard errors of π/√3/√500)
    assert np.all(np.abs(qs[:, 0].mean(axis=0)) < 4 * np.pi / np.sqrt(3 * 500))


def test_sweep_json_has_the_documented_keys_and_consistent_fractions(serial):
    out, result = serial
    on_disk = json.loads((out / "sweep.json").read_text())
    assert _per_sample(on_disk) == _per_sample(result)
    for key in (
        "samples", "fraction_settled_by_Tc", "fraction_settled", "settling_time_stats",
        "correlation", "worst_cases", "traj_steps_per_s", "diverged", "failed", "verdict", "Tc", "sweep",
        "timing",
    ):  # fmt: skip
        assert key in result, key
    assert result["Tc"] == 1.8
    assert [r["index"] for r in result["samples"]] == list(range(N))
    for k in ("0.01", "0.001"):
        ts = [r["settling_time"][k] for r in result["samples"]]
        expect = sum(t is not None and t <= 1.8 for t in ts) / N
        assert result["fraction_settled_by_Tc"][k] == expect
        assert result["fraction_settled"][k] == sum(t is not None for t in ts) / N
        finite = [t for t in ts if t is not None]
        assert result["settling_time_stats"][k]["max"] == max(finite)
        assert result["settling_time_stats"][k]["median"] == float(np.median(finite))
        assert result["verdict"][k]["bound_holds"] == (expect == 1.0)
    for k in ("0.01", "0.001"):  # χ of eq. (21): RPTC logs it, so its settling times exist
        chi = [r["chi_settling_time"][k] for r in result["samples"]]
        stats = result["chi_settling_time_stats"][k]
        assert stats["settled"] == sum(t is not None for t in chi)
        assert stats["fraction_by_Tc"] == sum(t is not None and t <= 1.8 for t in chi) / N
    for rec in result["samples"]:
        e0 = np.array(rec["q0"]) - np.array([0.2, 2.0])  # q_d(0) of eq. (52)
        assert rec["initial_error_norm"] == pytest.approx(np.linalg.norm(e0), abs=1e-12)
        assert rec["steps"] == int(round(DURATION / 1e-3)) or rec["diverged"]
    worst = result["worst_cases"]
    assert 1 <= len(worst) <= 5
    ts_worst = [w["settling_time"]["0.001"] for w in worst]
    assert ts_worst == sorted(ts_worst, key=lambda t: -np.inf if t is None else -t)
    assert result["traj_steps_per_s"] > 0
    assert result["timing"]["samples_run"] == N and result["timing"]["samples_resumed"] == 0
    assert result["timing"]["batch"] == 1 and result["timing"]["chunks"] == N
    assert (out / "sweep_settling_hist.png").stat().st_size > 0
    assert (out / "sweep_settling_vs_error.png").stat().st_size > 0
    for key, value in summarize(result["samples"], tc=1.8).items():  # a pure function of the samples
        assert result[key] == value, key


def test_process_pool_gives_the_serial_results(cfg, serial, tmp_path):
    result = sweep(cfg, samples=N, out_dir=tmp_path / "pool", workers=2, duration=DURATION, plots=False)
    assert result["timing"]["executor"] == "ProcessPoolExecutor(2)"
    assert _per_sample(result) == _per_sample(serial[1])
    assert _summary(result) == _summary(serial[1])
    # the pool started before the scenario build (overlapping it) and is timed apart from the rate
    t = result["timing"]
    assert 0 < t["pool_start_s"] < t["total_s"] and 0 < t["wall_s"] < t["total_s"]
    assert t["setup_s"] < t["total_s"]
    assert serial[1]["timing"]["pool_start_s"] is None


@pytest.mark.slow
def test_dask_local_cluster_gives_the_serial_results(serial, tmp_path, capsys):
    """Through the CLI's --scheduler path: distributed.Client(address).get_executor()."""
    import distributed

    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        argv = ["sweep", str(CONFIG), "--samples", str(N), "--duration", str(DURATION), "--seed", "0",
                "--scheduler", cluster.scheduler_address, "--out", str(tmp_path / "dask"), "--no-plots"]  # fmt: skip
        assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "verdict" in printed and "0.001 rad" in printed
    result = json.loads((tmp_path / "dask" / "sweep.json").read_text())
    assert result["timing"]["executor"].startswith("dask tcp://127.0.0.1:")
    assert _per_sample(result) == _per_sample(serial[1])
    assert _summary(result) == _summary(serial[1])


class _CrashAfter(cf.Executor):
    """Runs the first ``k`` tasks, then every later one fails: a sweep that dies midway."""

    def __init__(self, k: int, error: BaseException | None = None) -> None:
        self.k = k
        self.submitted = 0
        self.error = error or RuntimeError("simulated crash")

    def submit(self, fn, /, *args, **kwargs):
        f: cf.Future = cf.Future()
        self.submitted += 1
        if self.submitted > self.k:
            f.set_exception(self.error)
        else:
            f.set_result(fn(*args, **kwargs))
        return f


def test_resume_after_a_crash_equals_an_uninterrupted_sweep(cfg, serial, tmp_path):
    out = tmp_path / "crash"
    with pytest.raises(SimulationError, match=r"executor failed .*simulated crash.* records completed are kept"):
        sweep(
            cfg,
            samples=N,
            out_dir=out,
            executor=_CrashAfter(2),
            duration=DURATION,
            plots=False,
            batch=1,
        )
    lines = (out / SAMPLES_FILE).read_text().splitlines()
    assert len(lines) == 2  # what finished before the crash is on disk
    with open(out / SAMPLES_FILE, "a") as fh:  # a crash in the middle of writing a line
        fh.write('{"index": 4, "q0": [0.1')
    result = sweep(cfg, samples=N, out_dir=out, workers=1, duration=DURATION, plots=False)
    assert result["timing"]["samples_resumed"] == 2 and result["timing"]["samples_run"] == N - 2
    assert _per_sample(result) == _per_sample(serial[1])
    assert _summary(result) == _summary(serial[1])
    assert len((out / SAMPLES_FILE).read_text().splitlines()) == N  # the torn line is gone
    again = sweep(cfg, samples=N, out_dir=out, workers=1, duration=DURATION, plots=False)
    assert again["timing"]["samples_run"] == 0 and again["traj_steps_per_s"] is None
    assert _per_sample(again) == _per_sample(serial[1])


def test_a_dead_worker_is_a_one_line_error_and_keeps_the_records(cfg, tmp_path):
    out = tmp_path / "broken"
    broken = BrokenProcessPool("A process in the process pool was terminated abruptly")
    with pytest.raises(SimulationError, match=r"worker process died .* the 2 records .* resume"):
        sweep(
            cfg, samples=N, out_dir=out, executor=_CrashAfter(2, broken), duration=DURATION,
            plots=False, batch=1,
        )  # fmt: skip
    assert len((out / SAMPLES_FILE).read_text().splitlines()) == 2


def _wait_for_records(proc: subprocess.Popen, path: Path, k: int, timeout: float = 60.0) -> None:
    """Wait until the sweep running in ``proc`` has written ``k`` records to ``path``; it must
    still be running then."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if path.exists() and len(path.read_text().splitlines()) >= k:
            break
        time.sleep(0.02)
    assert proc.poll() is None, proc.stderr.read().decode()


def test_resume_after_sigkill_equals_an_uninterrupted_sweep(cfg, serial, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "rptc_pin.cli", "sweep", str(CONFIG), "--samples", str(N), "--duration",
           str(DURATION), "--workers", "1", "--batch", "1", "--out", str(out), "--no-plots"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    path = out / SAMPLES_FILE
    try:
        _wait_for_records(proc, path, 2)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    k = len(path.read_text().splitlines())
    assert 2 <= k < N
    result = sweep(cfg, samples=N, out_dir=out, workers=1, duration=DURATION, plots=False)
    assert result["timing"]["samples_resumed"] == k
    assert _per_sample(result) == _per_sample(serial[1])
    assert _summary(result) == _summary(serial[1])


def test_ctrl_c_keeps_the_finished_samples_and_says_how_to_resume(tmp_path):
    # the default process pool (2 workers), chunks of one so that records land early
    out = tmp_path / "interrupted"
    cmd = [sys.executable, "-m", "rptc_pin.cli", "sweep", str(CONFIG), "--samples", "40", "--duration",
           str(DURATION), "--batch", "1", "--out", str(out), "--no-plots"]  # fmt: skip
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )  # its own process group: a Ctrl-C in a terminal reaches the parent and its workers
    path = out / SAMPLES_FILE
    try:
        _wait_for_records(proc, path, 2)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    k = len(path.read_text().splitlines())
    assert proc.returncode == 130
    lines = [ln for ln in err.decode().splitlines() if ln.strip()]
    assert lines[-1] == (
        f"rptc-pin: interrupted; {k} finished sample(s) are kept in '{path}': run the same command again to resume"
    ), err.decode()
    assert "Traceback" not in err.decode()
    assert 2 <= k < 40


N7 = 7  # with batch = 3: chunks of 3, 3 and 1 (a partial last chunk, run by run_one)


@pytest.fixture(scope="module")
def serial7(cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep7") / "serial"
    return sweep(cfg, samples=N7, out_dir=out, workers=1, duration=DURATION, batch=1, plots=False)


def test_batched_chunks_give_the_unbatched_records(cfg, serial7, tmp_path):
    batched = sweep(
        cfg, samples=N7, out_dir=tmp_path / "b3", workers=1, duration=DURATION, batch=3,
        plots=False,
    )  # fmt: skip
    assert batched["timing"]["batch"] == 3 and batched["timing"]["chunks"] == 3
    assert batched["timing"]["executor"] == "serial"
    assert _per_sample(batched) == _per_sample(serial7)  # the same floats
    assert _summary(batched) == _summary(serial7)
    pool = sweep(
        cfg, samples=N7, out_dir=tmp_path / "pool3", workers=2, duration=DURATION, batch=3,
        plots=False,
    )  # fmt: skip
    assert pool["timing"]["executor"] == "ProcessPoolExecutor(2)"
    assert _per_sample(pool) == _per_sample(serial7)
    assert _summary(pool) == _summary(serial7)
    # the default for RPTC (a batched law): chunks of several samples, one per process here
    auto = sweep(cfg, samples=N7, out_dir=tmp_path / "auto", workers=2, duration=DURATION,
                 plots=False)  # fmt: skip
    assert auto["timing"]["batch"] == 4 and auto["timing"]["chunks"] == 2
    assert _per_sample(auto) == _per_sample(serial7)
    on_disk = json.loads((tmp_path / "auto" / "sweep.json").read_text())
    assert on_disk["timing"]["batch"] == 4


def test_default_batch_follows_the_batched_law():
    from rptc_pin.sweeps.plan import DEFAULT_BATCH, has_batch_law

    assert DEFAULT_BATCH == 64
    from rptc_pin.controllers import CONTROLLERS

    assert all(has_batch_law(name) for name in CONTROLLERS)  # every built-in law is compiled, B ≥ 1
    assert not has_batch_law(str(ROOT / "examples" / "my_controller.py") + ":BoundaryLayerSMC")  # plain Python


def test_resume_after_a_crash_with_chunks(cfg, serial7, tmp_path):
    """Records are written per chunk; a rerun skips the done samples and re-chunks the rest."""
    out = tmp_path / "crash3"
    with pytest.raises(SimulationError, match=r"executor failed .*simulated crash.* records completed are kept"):
        sweep(
            cfg, samples=N7, out_dir=out, executor=_CrashAfter(1), duration=DURATION,
            plots=False, batch=3,
        )  # fmt: skip
    lines = (out / SAMPLES_FILE).read_text().splitlines()
    assert [json.loads(line)["index"] for line in lines] == [0, 1, 2]  # the first chunk
    result = sweep(cfg, samples=N7, out_dir=out, workers=1, duration=DURATION, plots=False,
                   batch=3)  # fmt: skip
    t = result["timing"]
    assert t["samples_resumed"] == 3 and t["samples_run"] == 4 and t["chunks"] == 2
    assert _per_sample(result) == _per_sample(serial7)
    assert _summary(result) == _summary(serial7)
    assert len((out / SAMPLES_FILE).read_text().splitlines()) == N7


def test_other_settings_on_the_same_out_dir_are_refused(cfg, serial, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(serial[0], out)
    with pytest.raises(ResultError, match="seed = 0, this one has 1"):
        sweep(cfg, samples=N, out_dir=out, workers=1, duration=DURATION, seed=1)
    with pytest.raises(ResultError, match="duration"):
        sweep(cfg, samples=N, out_dir=out, workers=1, duration=2.0)
    with pytest.raises(ResultError, match="velocity_box"):
        sweep(cfg, samples=N, out_dir=out, workers=1, duration=DURATION, velocity_box=0.0)
    with pytest.raises(ResultError, match="run = 'case1', this one has 'case2'"):
        sweep(cfg, samples=N, out_dir=out, workers=1, duration=DURATION, run_label="case2")
    changed = dataclasses.replace(cfg, dt=5e-4)
    with pytest.raises(ResultError, match="another version of config 'paper_fig11'"):
        sweep(changed, samples=N, out_dir=out, workers=1, duration=DURATION)
    other = tmp_path / "other"
    other.mkdir()
    (other / "metrics.json").write_text("{}")
    with pytest.raises(ResultError, match="already holds other results"):
        sweep(cfg, samples=N, out_dir=other, workers=1, duration=DURATION)


def test_bad_arguments_are_config_errors(cfg, tmp_path):
    with pytest.raises(ConfigError, match="no run labelled 'nope'"):
        sweep(cfg, samples=2, out_dir=tmp_path / "a", run_label="nope")
    with pytest.raises(ConfigError, match="samples must be an integer"):
        sweep(cfg, samples=0, out_dir=tmp_path / "b")
    with pytest.raises(ConfigError, match="velocity_box"):
        sweep(cfg, samples=2, out_dir=tmp_path / "c", velocity_box=-1.0)
    with pytest.raises(ConfigError, match="batch must be an integer"):
        sweep(cfg, samples=2, out_dir=tmp_path / "d", batch=0)
    assert not any(tmp_path.iterdir())  # nothing written


def test_a_shipped_scenario_gives_the_records_of_one_built_by_the_worker(cfg):
    """The parent builds the scenario once and pickles it into every chunk: the worker's models,
    bounds and records are those of a scenario it builds itself, to the last bit."""
    import pickle

    import pinocchio as pin

    from rptc_pin.model.robot import load_robot
    from rptc_pin.scenario.runner import build_scenario
    from rptc_pin.sweeps.plan import make_tasks
    from rptc_pin.sweeps.worker import run_chunk

    short = cfg.with_duration(1.0)
    run, spec = short.runs[0], short.robots[0]
    rob = load_robot("paper_2dof")
    common = dict(seed=3, lower=np.asarray(rob.lower), upper=np.asarray(rob.upper), velocity_box=1.0)
    built_here = make_tasks(short, run, spec, [0, 1, 2], **common)
    sc = build_scenario(short, spec)
    shipped = pickle.loads(pickle.dumps(make_tasks(short, run, spec, [0, 1, 2], scenario=sc, **common)))
    got = shipped[0].scenario
    assert got is not sc and all(t.scenario is got for t in shipped)  # pickled once per chunk
    for name in ("true", "nominal"):
        assert getattr(got.pair, name) == getattr(sc.pair, name)  # pinocchio.Model equality
        assert isinstance(getattr(got.pair, name), pin.Model)
    assert got.bounds.gamma1 == sc.bounds.gamma1 and got.bounds.gamma2 == sc.bounds.gamma2
    strip = lambda recs: [{k: v for k, v in r.items() if k not in _TIMING} for r in recs]  # noqa: E731
    assert strip(run_chunk(shipped)) == strip(run_chunk(built_here))


def test_default_velocity_box_is_half_the_velocity_limit_capped_at_one():
    from rptc_pin.sweeps.plan import default_velocity_box

    assert default_velocity_box([0.63, 2.0, np.inf, 1.5]) == [0.315, 1.0, 1.0, 0.75]
    assert default_velocity_box([np.inf, 3.0]) == 1.0  # one number when every joint gets the same
    from rptc_pin.sweeps.summary import vbox_text

    assert vbox_text([np.pi / 10, 1.0]) == "|v0_i| ≤ [0.314, 1] rad/s"


def test_lost_samples_count_as_failed_beside_the_diverged(serial):
    """A run that left its joint range is not 'diverged' (the simulation went on), but it failed:
    sweep.json counts it under ``failed`` and the printed verdict names it."""
    from rptc_pin.sweeps.summary import verdict_lines

    recs = [dict(r) for r in serial[1]["samples"]]
    assert not any(r["diverged"] for r in recs)
    recs[2] = {**recs[2], "verdict": {**recs[2]["verdict"], "status": "lost", "failed": True}}
    s = summarize(recs, tc=serial[1]["Tc"])
    assert s["diverged"]["count"] == 0
    assert s["failed"] == {"count": 1, "fraction": 1 / N, "indices": [2], "diverged": 0, "lost": 1,
                           "lost_indices": [2]}  # fmt: skip
    lines = verdict_lines({**serial[1], **s})
    assert any(line.startswith("lost: 1 sample(s) [2]") and "failed (diverged or lost): 1/6" in line for line in lines)


def test_run_all_sweeps_every_run_into_its_own_folder(tmp_path, capsys):
    cfg = load_config(CONFIG)
    argv = ["sweep", str(CONFIG), "--samples", "2", "--duration", "0.05", "--workers", "1", "--run", "all",
            "--out", str(tmp_path / "all"), "--no-plots"]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    for run in cfg.runs:
        res = json.loads((tmp_path / "all" / run.label / "sweep.json").read_text())
        assert res["sweep"]["run"] == run.label and res["n_samples"] == 2
        meta = json.loads((tmp_path / "all" / run.label / "sweep_meta.json").read_text())
        assert meta["velocity_box_rule"].startswith("min(1, 0.5·v_max)")
        assert f"/{run.label} on " in printed


def test_a_dask_sweep_on_the_mujoco_plant_records_its_engine(tmp_path):
    """``[plant] engine = "mujoco"`` through a Dask worker process: the records equal a serial
    sweep's, sweep.json and the printed verdict name the engine, and the samples agree with the
    Pinocchio plant's within the engines' rounding (docs/engines.md)."""
    pytest.importorskip("mujoco")
    import distributed

    from rptc_pin.scenario.config import config_from_dict
    from rptc_pin.sweeps.summary import verdict_lines

    def cfg_of(engine):
        data = {
            "name": "mj", "robots": ["paper_2dof"], "duration": 0.3, "t_ss": 0.1, "trajectory": {"kind": "sinusoid"},
            "plant": {"engine": engine}, "bounds": {"samples": 200},
            "runs": [{"label": "ctc", "controller": "ctc", "params": {"kp": 100.0, "kd": 20.0}}],
        }  # fmt: skip
        return config_from_dict(data, name="mj")

    kw = dict(samples=3, seed=1, progress=False, plots=False)
    ref = sweep(cfg_of("mujoco"), out_dir=tmp_path / "serial", workers=1, **kw)
    pin_ref = sweep(cfg_of("pinocchio"), out_dir=tmp_path / "pin", workers=1, **kw)
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address=None)  # fmt: skip
    with cluster, distributed.Client(cluster) as client:
        res = sweep(cfg_of("mujoco"), out_dir=tmp_path / "dask", executor=client.get_executor(), **kw)
    assert res["sweep"]["plant"]["engine"] == "mujoco" and pin_ref["sweep"]["plant"]["engine"] == "pinocchio"
    assert _per_sample(res) == _per_sample(ref)
    mj = np.array([r["rms_error_ss"] for r in res["samples"]])
    pn = np.array([r["rms_error_ss"] for r in pin_ref["samples"]])
    np.testing.assert_allclose(mj, pn, rtol=1e-8, atol=1e-12)
    assert "plant mujoco" in verdict_lines(res)[0]
