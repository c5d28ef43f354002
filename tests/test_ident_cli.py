"""`rptc-pin excite`, `identify`, `predict-torque` end to end, the trajectory kind "file", and the
demonstration of docs/identification.md at reduced size (docs/scripts/identify_panda.py)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.cli import main
from rptc_pin.ident.logs import read_trajectory, write_csv

ROOT = Path(__file__).resolve().parents[1]


def _cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _true_model(robot):
    model = robot.model.copy()
    for j in range(1, model.njoints):
        body = model.inertias[j]
        model.inertias[j] = pin.Inertia(body.mass * (1.0 + 0.2 * (-1) ** j), body.lever * 1.1, body.inertia * 0.85)
    model.armature = model.armature * 0.8 + 0.5
    return model


def _log(path, robot, model, traj_csv, *, noise=0.01, seed=0):
    """A CSV log of ``model`` along the trajectory file: 2^16-count positions, 1 % effort noise."""
    t, q, v, a = read_trajectory(traj_csv, robot.joint_names)
    data = model.createData()
    tau = np.array([pin.rnea(model, data, *x) for x in zip(q, v, a, strict=True)])
    tau += 2.0 * v + 3.0 * np.sign(v)  # viscous 2 N·m·s/rad, Coulomb 3 N·m on every joint
    rng = np.random.default_rng(seed)
    step = 2 * np.pi / 2**16
    tau_m = tau + noise * np.sqrt(np.mean(tau**2, axis=0)) * rng.standard_normal(tau.shape)
    write_csv(
        path, t, {"position": (robot.joint_names, np.round(q / step) * step), "effort": (robot.joint_names, tau_m)}
    )
    return t, tau


def test_excite_identify_predict_on_paper_2dof(tmp_path, capsys, paper_robot):
    robot = paper_robot
    for name, f0, seed in (("traj", 0.1, 0), ("held", 0.2, 1)):
        code, out, _ = _cli(
            capsys,
            "excite",
            "paper_2dof",
            "--duration",
            10,
            "--base-frequency",
            f0,
            "--harmonics",
            3,
            "--evaluations",
            20,
            "--rate",
            500,
            "--seed",
            seed,
            "--out",
            tmp_path / f"{name}.csv",
        )
        assert code == 0 and "condition number" in out
    t, q, v, a = read_trajectory(tmp_path / "traj.csv", robot.joint_names)
    assert t[-1] == pytest.approx(10.0)
    for k in (0, -1):
        np.testing.assert_allclose(v[k], 0.0, atol=1e-9)
        np.testing.assert_allclose(a[k], 0.0, atol=1e-9)

    # the trajectory file as a config's trajectory, relative to the config's folder
    from rptc_pin.scenario.config import load_config
    from rptc_pin.scenario.trajectories import make_trajectory

    (tmp_path / "track.toml").write_text(
        'robot = "paper_2dof"\nduration = 2.0\nt_ss = 1.0\n[trajectory]\nkind = "file"\npath = "traj.csv"\n'
        '[[runs]]\nlabel = "ctc"\ncontroller = "ctc"\n'
    )
    cfg = load_config(tmp_path / "track.toml")
    tr = make_trajectory(cfg.trajectory.to_dict(), robot.lower, robot.upper, joint_names=robot.joint_names)
    qs, vs, as_ = tr.evaluate(t[::7])
    np.testing.assert_allclose(qs, q[::7], atol=1e-9)
    np.testing.assert_allclose(vs, v[::7], atol=1e-9)
    np.testing.assert_allclose(as_, a[::7], atol=1e-9)

    true = _true_model(robot)
    _log(tmp_path / "log.csv", robot, true, tmp_path / "traj.csv")
    t_h, tau_h = _log(tmp_path / "held_log.csv", robot, true, tmp_path / "held.csv", seed=1)
    out_dir = tmp_path / "ident"
    code, out, err = _cli(
        capsys,
        "identify",
        tmp_path / "log.csv",
        "--robot",
        "paper_2dof",
        "--out",
        out_dir,
        "--validate",
        tmp_path / "held_log.csv",
        "--models",
        4,
    )
    assert code == 0, err
    for f in (
        "identified.urdf",
        "identified.srdf",
        "identified.toml",
        "fit.json",
        "report.md",
        "fig_fit.png",
        "fig_residuals.png",
        "fig_held_out.png",
        "identified_set.npz",
    ):
        assert (out_dir / f).is_file(), f
    fit = json.loads((out_dir / "fit.json").read_text())
    with np.load(out_dir / "identified_set.npz") as z:
        assert z["models"].shape == (4, len(fit["parameters"])) and list(z["names"]) == [
            p["name"] for p in fit["parameters"]]  # fmt: skip
    assert fit["base_parameter_count"] == len(fit["base_parameters"])
    assert fit["held_out"]["relative_rms"] < 0.03 < fit["held_out"]["urdf_relative_rms"]
    assert {p["name"] for p in fit["parameters"]} >= {"coulomb/joint1", "armature/joint2"}
    viscous = [p["value"] for p in fit["parameters"] if p["name"].startswith("viscous/")]
    coulomb = [p["value"] for p in fit["parameters"] if p["name"].startswith("coulomb/")]
    np.testing.assert_allclose(viscous, 2.0, rtol=0.1)
    np.testing.assert_allclose(coulomb, 3.0, rtol=0.1)

    # the identified config loads as is (its robot strictly), and so does the URDF
    cfg = load_config(out_dir / "identified.toml")
    assert cfg.robots[0].strict_inertia and cfg.bounds.uncertainty == cfg.model.uncertainty > 0
    code, _, err = _cli(capsys, "info", out_dir / "identified.urdf", "--strict-inertia")
    assert code == 0 and "warning" not in err

    # predict-torque: the identified model's effort on the held-out states, against the true effort
    code, out, _ = _cli(capsys, "predict-torque", out_dir, tmp_path / "held_log.csv", "--out", tmp_path / "pred.csv")
    assert code == 0
    from rptc_pin.ident.export import relative_rms

    header = (tmp_path / "pred.csv").read_text().splitlines()[0].split(",")
    assert header == ["time", "effort/joint1", "effort/joint2"]
    pred = np.loadtxt(tmp_path / "pred.csv", delimiter=",", skiprows=1)
    ref = np.column_stack([np.interp(pred[:, 0], t_h, tau_h[:, i]) for i in range(robot.n)])
    err_rel, _ = relative_rms(pred[:, 1:], ref)
    assert err_rel < 0.03


def test_errors_are_one_line_exit_2(tmp_path, capsys):
    cases = [
        ("identify", tmp_path / "missing.csv", "--robot", "paper_2dof", "--out", tmp_path / "o"),
        ("excite", "paper_2dof", "--duration", 7, "--base-frequency", 0.1, "--out", tmp_path / "t.csv"),
        ("predict-torque", tmp_path, tmp_path / "x.csv", "--out", tmp_path / "p.csv"),
    ]
    (tmp_path / "noeffort.csv").write_text(
        "time,position/joint1,position/joint2\n" + "".join(f"{0.01 * k},0,0\n" for k in range(50))
    )
    cases.append(("identify", tmp_path / "noeffort.csv", "--robot", "paper_2dof", "--out", tmp_path / "o"))
    (tmp_path / "still.csv").write_text(
        "time,position/joint1,position/joint2,effort/joint1,effort/joint2\n"
        + "".join(f"{0.002 * k},0.1,0.2,1,2\n" for k in range(2000))
    )
    cases.append(("identify", tmp_path / "still.csv", "--robot", "paper_2dof", "--out", tmp_path / "o"))
    for argv in cases:
        code, out, err = _cli(capsys, *argv)
        assert code == 2, (argv, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("rptc-pin: error: "), err


def _demo():
    spec = importlib.util.spec_from_file_location("identify_panda", ROOT / "docs" / "scripts" / "identify_panda.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_demonstration_panda_from_csv_and_bag(tmp_path, capsys):
    # docs/identification.md's demonstration at half length: a perturbed Panda with a tool, rotor
    # inertia and friction; encoder positions, no velocity, 1 % effort noise, 500 Hz
    paths = _demo().make_logs(tmp_path, duration=10.0, rate=500.0, evaluations=60)
    for kind in ("", "_bag"):
        out = tmp_path / f"id{kind}"
        code, _, err = _cli(
            capsys,
            "identify",
            paths[f"excitation{kind}"],
            "--robot",
            "panda",
            "--out",
            out,
            "--validate",
            paths[f"held_out{kind}"],
            "--models",
            5,
            "--no-plots",
        )
        assert code == 0, err
        h = json.loads((out / "fit.json").read_text())["held_out"]
        assert h["relative_rms"] <= 0.03 and h["urdf_relative_rms"] >= 0.1
    code, _, err = _cli(capsys, "info", tmp_path / "id" / "identified.urdf", "--strict-inertia")
    assert code == 0 and "warning" not in err


def test_a_urdf_without_inertials_is_identifiable(tmp_path, ur5_robot):
    # the loader refuses it for simulation and names identify; identification loads it with
    # placeholder inertials (a notice), the fit's prior only
    import re
    import warnings

    from rptc_pin.errors import RobotLoadError, RobotLoadWarning
    from rptc_pin.ident.robots import PLACEHOLDER_MASS, for_identification
    from rptc_pin.model.robot import load_robot

    bare = re.sub(r"<inertial>.*?</inertial>", "", ur5_robot.urdf_path.read_text(), flags=re.S)
    (tmp_path / "bare.urdf").write_text(bare)
    with pytest.raises(RobotLoadError, match="moves no mass or inertia.*rptc-pin identify"):
        load_robot(tmp_path / "bare.urdf")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = for_identification(str(tmp_path / "bare.urdf"))
    assert robot.joint_names == ur5_robot.joint_names
    assert np.all(robot.link_masses >= PLACEHOLDER_MASS)  # a body with welded links holds one per link
    assert any(issubclass(w.category, RobotLoadWarning) and "placeholder" in str(w.message) for w in caught)
