"""An unmodelled tool of 20 % of the arm's mass at the flange: how rptc_acc, PTTC and CTC degrade.

Each arm's default run (``rptc-pin run ROBOT``: the sinusoid fitted into its limits, the ±20 %
true plant) is run twice, without and with ``[model] payload`` at the last link (the controllers
never know it), and the steady-state RMS error, the peak torque and the verdict of each law are
tabulated (docs/robustness.md, "A payload at the tool"); the figure shows |e| of the last
three joints' worst one with and without the tool.

    python docs/scripts/payload_study.py [--duration 6] [--out docs/img/payload.png]
"""

from __future__ import annotations

import argparse
import dataclasses

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import rptc_pin as rp  # noqa: E402
from rptc_pin.model.payload import Payload  # noqa: E402

ARMS = {"ur5": "wrist_3_link", "panda": "panda_link7"}
LAWS = ("rptc_acc", "pttc", "ctc")
FRACTION = 0.20  # payload mass / the arm's moving mass


def arm_mass(robot) -> float:
    return float(sum(robot.model.inertias[j].mass for j in range(1, robot.model.njoints)))


def payload_for(robot, link: str) -> Payload:
    m = FRACTION * arm_mass(robot)
    r = 0.05  # [m] a solid sphere of radius 5 cm, 5 cm beyond the flange frame
    return Payload(link=link, mass=m, com=np.array([0.0, 0.0, 0.05]), inertia=np.full(3, 0.4 * m * r**2))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--out", default="docs/img/payload.png")
    args = ap.parse_args()
    fig, axes = plt.subplots(1, len(ARMS), figsize=(11, 3.6), squeeze=False)
    print(f"{'arm':6} {'law':9} {'payload':>8} {'rms e_ss [rad]':>15} {'peak |u|/limit':>15}  verdict")
    for ax, (arm, link) in zip(axes[0], ARMS.items(), strict=True):
        base = rp.default_config(arm, duration=args.duration)  # what `rptc-pin run ARM` runs
        ref = next(r for r in base.runs if r.controller == "rptc_acc")
        pttc = rp.config_from_dict({"robot": arm, "runs": [{"label": "pttc", "controller": "pttc"}]}).runs[0]
        pttc = dataclasses.replace(pttc, q0=ref.q0, v0=ref.v0, q0_offset=ref.q0_offset)  # the same start
        base = dataclasses.replace(base, runs=(*(r for r in base.runs if r.controller in LAWS), pttc))
        robot = rp.load_robot(arm)
        tool = payload_for(robot, link)
        for with_tool, style in ((False, "-"), (True, "--")):
            cfg = dataclasses.replace(base, model=dataclasses.replace(base.model, payload=tool if with_tool else None))
            scenario = rp.build_scenario(cfg, cfg.robots[0])
            for i, run in enumerate(cfg.runs):
                log = rp.run_one(cfg, run, scenario)
                met = rp.compute_metrics(log, cfg.t_ss)
                lim = np.asarray(robot.effort_limit, dtype=float)
                peak = float(np.max(np.abs(log.u) / lim))
                print(
                    f"{arm:6} {run.label:9} {f'{tool.mass:.2f} kg' if with_tool else '-':>8} "
                    f"{max(met['rms_error_ss']):15.2e} {peak:15.2f}  {met['verdict']['status']}"
                )
                err = np.max(np.abs(log.e), axis=1)
                ax.semilogy(
                    log.t,
                    np.maximum(err, 1e-9),
                    style,
                    color=f"C{i}",
                    lw=1.0,
                    label=f"{run.label}{' + tool' if with_tool else ''}",
                )
        ax.set_title(f"{arm}: tool of {tool.mass:.2f} kg at {link}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("max_i |e_i| [rad]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
