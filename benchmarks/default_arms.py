"""The default run and the default sweep on every fixed-base arm of the example-robot-data wheel.

For each arm it runs, as a user would, ``rptc-pin run URDF`` (the default config) and
``rptc-pin sweep URDF --samples N`` (the default sweep: ``rptc_acc`` from N random initial states),
then prints one Markdown table row: DOF, ``rptc_acc``'s worst-joint steady-state RMS, its saturated
fraction, its settling time ts(1e-3), the verdict of :func:`rptc_pin.analysis.metrics.run_verdict`, the CTC
reference's RMS and verdict, and the sweep's diverged, lost (verdict) and settled (1e-3 rad)
counts. The target of issue 13: RMS ≤ 1e-3 rad, saturated < 5 %, no diverged sweep sample.

    python benchmarks/default_arms.py [--duration 10] [--samples 32] [--only NAME ...] [--json FILE]

Each arm is measured once, serially (``--workers 1``): on a shared machine the wall times vary,
the results do not (seeded). Results go to a temporary folder unless ``--keep DIR``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

#: The fixed-base arms of the wheel (path under example-robot-data/robots/), and one whole
#: dual-arm robot (Baxter: 15 DOF, grippers locked, welded to the world).
ARMS = {
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur3_joint_limited": "ur_description/urdf/ur3_joint_limited_robot.urdf",
    "ur3_gripper": "ur_description/urdf/ur3_gripper.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur5_joint_limited": "ur_description/urdf/ur5_joint_limited_robot.urdf",
    "ur5_gripper": "ur_description/urdf/ur5_gripper.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "ur10_joint_limited": "ur_description/urdf/ur10_joint_limited_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "z1": "z1_description/urdf/z1.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "so101": "so_arm_description/urdf/so101.urdf",
    "talos_left_arm": "talos_data/robots/talos_left_arm.urdf",
    "asr_twodof": "asr_twodof_description/urdf/TwoDofs.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
    "baxter (dual arm)": "baxter_description/urdf/baxter.urdf",
}


def _robots_dir() -> Path:
    from rptc_pin.model.robot import _erd_share_dir

    return _erd_share_dir() / "robots"


def _cli(*args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "rptc_pin.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, check=False)


def _last_error(proc: subprocess.CompletedProcess) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("rptc-pin: error")]
    return (lines[-1] if lines else proc.stderr.strip().splitlines()[-1:] or ["?"])[0][:120]


def measure(name: str, urdf: Path, out: Path, duration: float, samples: int) -> dict:
    """One arm: the default run, then the default sweep; a dict of the table's cells."""
    from rptc_pin.analysis.metrics import run_verdict

    row: dict = {"robot": name, "urdf": str(urdf)}
    run_dir = out / f"{urdf.stem}-run"
    proc = _cli("run", str(urdf), "--duration", f"{duration:g}", "--no-plots", "--out", str(run_dir), "--force")
    if proc.returncode != 0:
        row["error"] = _last_error(proc)
        return row
    result = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
    runs = {r["label"]: r for r in result["runs"]}
    acc = runs["rptc_acc"]
    row["dof"] = len(acc["max_abs_torque"] or [])
    row["rms_ss"] = max(acc["rms_error_ss"]) if acc["rms_error_ss"] else None
    row["saturation"] = acc["saturation_fraction"]
    row["ts_1e-3"] = acc["settling_time"]["0.001"]
    row["verdict"] = run_verdict(acc)["status"]
    row["trajectory_fit"] = acc.get("trajectory_fit")
    ctc = runs.get("ctc")
    if ctc is not None:
        row["ctc_rms_ss"] = max(ctc["rms_error_ss"]) if ctc["rms_error_ss"] else None
        row["ctc_verdict"] = run_verdict(ctc)["status"]
    if samples > 0:
        sweep_dir = out / f"{urdf.stem}-sweep"
        proc = _cli(
            "sweep",
            str(urdf),
            "--samples",
            str(samples),
            "--duration",
            f"{duration:g}",
            "--workers",
            "1",
            "--no-plots",
            "--out",
            str(sweep_dir),
        )
        if proc.returncode != 0:
            row["sweep_error"] = _last_error(proc)
        else:
            sw = json.loads((sweep_dir / "sweep.json").read_text(encoding="utf-8"))
            row["sweep_diverged"] = sw["diverged"]["count"]
            row["sweep_samples"] = sw["n_samples"]
            recs = [json.loads(line) for line in (sweep_dir / "sweep_samples.jsonl").read_text().splitlines()]
            row["sweep_lost"] = sum(1 for r in recs if (r.get("verdict") or {}).get("status") == "lost")
            row["sweep_settled"] = sum(1 for r in recs if r["settling_time"]["0.001"] is not None)
    return row


def _cell(x, fmt: str) -> str:
    return "—" if x is None else format(x, fmt)


def table(rows: list[dict]) -> str:
    out = [
        "| robot | DOF | rptc_acc RMS e_ss [rad] | saturated | ts(1e-3) [s] | rptc_acc verdict "
        "| ctc RMS e_ss [rad] | ctc verdict | sweep diverged | sweep lost | sweep settled (1e-3) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "error" in r:
            out.append(f"| {r['robot']} | — | load/run error: {r['error']} | | | | | | | | |")
            continue
        sweep = r.get("sweep_error") or (
            f"{r['sweep_diverged']}/{r['sweep_samples']}" if "sweep_diverged" in r else "—"
        )
        out.append(
            f"| {r['robot']} | {r['dof']} | {_cell(r['rms_ss'], '.2e')} | {100 * r['saturation']:.1f} % "
            f"| {_cell(r['ts_1e-3'], '.3f')} | {r['verdict']} | {_cell(r.get('ctc_rms_ss'), '.2e')} "
            f"| {r.get('ctc_verdict', '—')} | {sweep} | {r.get('sweep_lost', '—')} | {r.get('sweep_settled', '—')} |"
        )
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="run and sweep duration [s] (default 10)")
    ap.add_argument("--samples", type=int, default=32, help="sweep samples (0: no sweep; default 32)")
    ap.add_argument("--only", nargs="*", default=None, metavar="NAME", help="arms to measure (default all)")
    ap.add_argument("--keep", default=None, metavar="DIR", help="keep the results in DIR")
    ap.add_argument("--json", default=None, metavar="FILE", help="also write the rows as JSON")
    args = ap.parse_args()
    base = _robots_dir()
    names = [n for n in ARMS if args.only is None or n.split()[0] in args.only]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.keep) if args.keep else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        for name in names:
            row = measure(name, base / ARMS[name], out, args.duration, args.samples)
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    print(table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
