"""One effect at a time: which part of the realistic profile of configs/robustness.toml moves
which controller's steady-state error (the numbers of docs/robustness.md).

    python docs/scripts/robustness_ablation.py [--robots paper_2dof panda] [--runs rptc_acc ftsmc]
    python docs/scripts/robustness_ablation.py --config configs/paper_fig2_5.toml --robots paper_2dof \
        --runs rptc psmc prsc

Each variant keeps the scenario of ``--config`` and applies only one part of the [plant]/[sensor]
profile of configs/robustness.toml; prints max_i RMS e_ss [rad], the chattering share above 50 Hz
and the saturated fraction.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from rptc_pin.analysis.metrics import compute_metrics, performance_metrics  # noqa: E402
from rptc_pin.scenario.config import config_from_dict  # noqa: E402
from rptc_pin.scenario.runner import build_scenario, run_one  # noqa: E402


def variants(plant: dict, sensor: dict) -> dict[str, tuple[dict, dict]]:
    friction = {k: plant[k] for k in ("coulomb", "viscous", "robots") if k in plant}
    return {
        "ideal": ({}, {}),
        "friction": (friction, {}),
        "actuator lag": ({"actuator_lag": plant["actuator_lag"]}, {}),
        "delay": ({"delay_samples": plant["delay_samples"]}, {}),
        "encoder, true velocity": ({}, {"encoder_counts": sensor["encoder_counts"]}),
        "encoder + filtered difference": ({}, {k: sensor[k] for k in ("encoder_counts", "velocity")}),
        "everything": (plant, sensor),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "robustness.toml"))
    ap.add_argument("--robots", nargs="+", default=["paper_2dof", "panda"])
    ap.add_argument("--runs", nargs="+", default=["rptc_acc", "rptc", "ftsmc", "psmc", "prsc", "ctc"])
    args = ap.parse_args()
    data = tomllib.loads(Path(args.config).read_text(encoding="utf-8"))
    profile = tomllib.loads((ROOT / "configs" / "robustness.toml").read_text(encoding="utf-8"))
    plant, sensor = profile["plant"], profile["sensor"]
    data.pop("robot", None)
    print("| robot | run | " + " | ".join(variants(plant, sensor)) + " |")
    print("|---|---|" + "---|" * len(variants(plant, sensor)))
    for robot in args.robots:
        for label in args.runs:
            cells = []
            for p, s in variants(plant, sensor).values():
                d = copy.deepcopy(data)
                d["robots"] = [robot]
                d["runs"] = [r for r in d["runs"] if r["label"] == label]
                for r in d["runs"]:
                    r["robot_params"] = {k: v for k, v in r.get("robot_params", {}).items() if k == robot}
                d["plant"] = {**p, "random_friction": 0.0}
                d["sensor"] = s
                cfg = config_from_dict(d)
                sc = build_scenario(cfg, cfg.robots[0])
                log = run_one(cfg, cfg.runs[0], sc)
                met = compute_metrics(log, cfg.t_ss)
                hf = performance_metrics(log, cfg.t_ss)["hf_power_share_ss"]
                if met["rms_error_ss"] is None:
                    cells.append("diverged")
                    continue
                sat = 100 * met["saturation_fraction"]
                cells.append(f"{max(met['rms_error_ss']):.2e} ({max(hf):.2f}, {sat:.0f} %)")
            print(f"| {robot} | {label} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
