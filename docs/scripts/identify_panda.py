"""The demonstration of docs/identification.md: identify a Panda whose links differ from its URDF.

The "real" arm (data nobody fitted by hand): every body's mass and inertia about its COM scaled
by a seeded factor in [0.75, 1.25], its COM shifted by up to 2 cm, a 1.2 kg tool 8 cm beyond the
flange, rotor inertia on every joint and viscous + Coulomb friction. Its effort along an
excitation trajectory (``rptc-pin excite panda``, 20 s at 500 Hz) comes from Pinocchio's RNEA of
that model plus the friction (not from the regressor identify fits); the log holds 2^16-count
encoder positions, no velocity, and the effort with 1 % Gaussian noise. A second excitation
(another seed and base frequency) is the held-out log. Both are written as CSV and as a ROS 2
bag (sqlite3), and identify runs on each:

    python docs/scripts/identify_panda.py [--out results/identify_panda] [--duration 20] [--rate 500]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from rptc_pin.ident.excitation import design_excitation
from rptc_pin.ident.logs import write_csv
from rptc_pin.ident.regressor import parameter_space
from rptc_pin.model.robot import load_robot

COUNTS = 2**16  # encoder counts per revolution
NOISE = 0.01  # effort noise σ as a fraction of each joint's RMS effort
ARMATURE = np.array([0.30, 0.30, 0.25, 0.25, 0.10, 0.10, 0.08])  # [kg·m²]
VISCOUS = np.array([0.6, 0.6, 0.5, 0.5, 0.2, 0.2, 0.15])  # [N·m·s/rad]
COULOMB = np.array([1.5, 1.5, 1.2, 1.2, 0.5, 0.5, 0.4])  # [N·m]
TOOL_MASS, TOOL_OFFSET = 1.2, 0.18  # [kg], [m] along the last joint's z (the flange is 0.107 m out)


def true_arm(robot, seed: int = 7) -> pin.Model:
    """The arm the data come from: the URDF's bodies perturbed, a tool on the last one, armature."""
    rng = np.random.default_rng(seed)
    model = robot.model.copy()
    for j in range(1, model.njoints):
        body = model.inertias[j]
        mass = body.mass * rng.uniform(0.75, 1.25)
        com = body.lever + rng.uniform(-0.02, 0.02, 3)
        inertia = body.inertia * rng.uniform(0.75, 1.25)
        model.inertias[j] = pin.Inertia(mass, com, inertia)
    tool = pin.Inertia(TOOL_MASS, np.array([0.0, 0.0, TOOL_OFFSET]), np.diag([2e-3, 2e-3, 1e-3]))
    model.inertias[model.njoints - 1] = model.inertias[model.njoints - 1] + tool
    model.armature = ARMATURE.copy()
    return model


def effort(model: pin.Model, q, v, a) -> np.ndarray:
    """τ = RNEA (armature included) + b q̇ + F_c sign(q̇), (T, n) [N·m]."""
    data = model.createData()
    tau = np.array([pin.rnea(model, data, qk, vk, ak) for qk, vk, ak in zip(q, v, a, strict=True)])
    return tau + VISCOUS * v + COULOMB * np.sign(v)


def measured(model, ex, duration: float, rate: float, rng):
    """(t, quantized q, noisy τ) of the arm following the excitation ``ex``."""
    t = np.arange(int(round(duration * rate))) / rate
    q, v, a = ex.evaluate(t)
    tau = effort(model, q, v, a)
    step = 2 * np.pi / COUNTS  # [rad]
    q_meas = np.round(q / step) * step
    tau_meas = tau + NOISE * np.sqrt(np.mean(tau**2, axis=0)) * rng.standard_normal(tau.shape)
    return t, q_meas, tau_meas


def write_bag(path: Path, t, q, tau, names, storage: str = "sqlite3") -> Path:
    """A ROS 2 bag of sensor_msgs/msg/JointState on /joint_states (no velocity)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    JointState, Header, Time = ts.types["sensor_msgs/msg/JointState"], ts.types["std_msgs/msg/Header"], \
        ts.types["builtin_interfaces/msg/Time"]  # fmt: skip
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        conn = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        for k in range(len(t)):
            ns = int(round((100.0 + t[k]) * 1e9))
            msg = JointState(
                header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                name=list(names),
                position=q[k].astype(float),
                velocity=np.zeros(0),
                effort=tau[k].astype(float),
            )
            w.write(conn, ns, ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    return path


def make_logs(out: Path, *, duration: float = 20.0, rate: float = 500.0, evaluations: int = 400, bag: bool = True):
    """Write excitation.csv, held_out.csv (and their bags) under ``out``; returns their paths."""
    robot = load_robot("panda")
    space = parameter_space(robot.model, robot.lower, robot.upper)
    arm = true_arm(robot)
    rng = np.random.default_rng(1)
    paths = {}
    for name, f0, seed in (("excitation", 2.0 / duration, 0), ("held_out", 3.0 / duration, 1)):
        ex = design_excitation(
            space,
            robot.lower,
            robot.upper,
            velocity_limit=robot.velocity_limit,
            effort_limit=robot.effort_limit,
            base_frequency=f0,
            evaluations=evaluations,
            seed=seed,
        )
        t, q, tau = measured(arm, ex, duration, rate, rng)
        paths[name] = write_csv(
            out / f"{name}.csv", t, {"position": (robot.joint_names, q), "effort": (robot.joint_names, tau)}
        )
        if bag:
            paths[f"{name}_bag"] = write_bag(out / f"{name}_bag", t, q, tau, robot.joint_names)
    return paths


def main(argv=None) -> int:
    from rptc_pin.cli import main as cli

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/identify_panda")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=500.0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = make_logs(out, duration=args.duration, rate=args.rate)
    for kind, log, held in (("csv", "excitation", "held_out"), ("bag", "excitation_bag", "held_out_bag")):
        t0 = time.perf_counter()
        code = cli(
            [
                "identify",
                str(paths[log]),
                "--robot",
                "panda",
                "--validate",
                str(paths[held]),
                "--out",
                str(out / f"identified_{kind}"),
                "--force",
            ]
        )
        print(f"identify from the {kind}: exit {code}, {time.perf_counter() - t0:.1f} s")
        if code:
            return code
    code = cli(["info", str(out / "identified_csv" / "identified.urdf"), "--strict-inertia"])
    bounds_cover(out / "identified_csv")
    return code


def bounds_cover(directory: Path) -> None:
    """The bounds of M⁻¹ over the identified set (fit.json) against the real arm, ‖I − M0·M_true⁻¹‖ ≤ σ
    of eq. (16) at fresh postures; and the URDF's guessed ±20 % box (compute_bounds, check_assumption)."""
    import json

    from rptc_pin.design.bounds import check_assumption, compute_bounds
    from rptc_pin.ident.design import SetBounds, check_on

    robot = load_robot("panda")
    arm = true_arm(robot)
    sb = json.loads((directory / "fit.json").read_text())["set_bounds"]
    sb = SetBounds(**{k: sb[k] for k in ("gamma1", "gamma2", "mu_lo", "mu_hi", "postures", "models")})
    E, holds = check_on(sb, arm, robot.lower, robot.upper)
    print(f"identified set: σ = {sb.sigma:.4g}, max‖I − M0·M_true⁻¹‖ = {E:.4g} ({'holds' if holds else 'VIOLATED'})")
    b = compute_bounds(robot.model, lower=robot.lower, upper=robot.upper, uncertainty=0.2)
    c = check_assumption(b, arm)
    print(
        f"URDF ±0.2 box: σ = {b.sigma:.4g}, max‖I − M0·M_true⁻¹‖ = {c.E_max_true:.4g} "
        f"({'holds' if c.holds else 'VIOLATED'})"
    )


if __name__ == "__main__":
    sys.exit(main())
