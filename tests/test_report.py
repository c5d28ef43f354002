"""The Markdown report (rptc_pin/report.py) on synthetic results, and compare_arms end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rptc_pin.analysis.report import meets_target, render_report, robot_key, write_report

ROOT = Path(__file__).resolve().parents[1]


def _run(label, robot, controller, *, rms, sat=0.0, diverged=False, **extra):
    return {
        "label": label,
        "robot": robot,
        "controller": controller,
        "settling_time": {"0.01": 0.5, "0.001": 1.2} if not diverged else {"0.01": None, "0.001": None},
        "rms_error_ss": rms,
        "max_abs_error_ss": None if rms is None else [2 * x for x in rms],
        "max_abs_torque": [10.0, 80.0],
        "effort_limit": [87.0, None],
        "saturation_fraction": sat,
        "diverged": diverged,
        "t_fail": 0.42 if diverged else None,
        "reason": "exp(·) of eq. (23) overflows" if diverged else "",
        **extra,
    }


RESULT = {
    "config": {
        "name": "demo",
        "duration": 10.0,
        "dt": 0.001,
        "t_ss": 3.0,
        "model": {"uncertainty": 0.2},
    },
    "bounds": {"arm": {"gamma1": 0.2, "gamma2": 60.0, "M0": 0.033, "sigma": 0.9934, "samples": 100}},
    "runs": [
        _run(
            "arm-rptc",
            "/some/where/arm.urdf",
            "rptc",
            rms=None,
            diverged=True,
            gamma1=0.2,
            gamma2=60.0,
            sigma=0.99,
            Tc=1.8,
        ),
        _run(
            "arm-rptc_acc",
            "/some/where/arm.urdf",
            "rptc_acc",
            rms=[2e-4, 8e-4],
            sigma=0.2,
            Tc=1.8,
            a0=7.0,
        ),
        _run("arm-ctc", "/some/where/arm.urdf", "ctc", rms=[1e-2, 3e-2]),
        _run("twodof-rptc", "twodof", "rptc", rms=[5e-4, 2e-3], Tc=1.8),
        _run("twodof-rptc_acc", "twodof", "rptc_acc", rms=[1e-4, 1e-4], sat=0.2, Tc=1.8),
    ],
}


def test_robot_key_uses_the_urdf_stem():
    assert robot_key({"robot": "/a/b/my_arm.urdf"}) == "my_arm"
    assert robot_key({"robot": "panda"}) == "panda"


def test_meets_target_names_each_miss():
    assert meets_target(RESULT["runs"][1]) == (True, "max RMS e_ss 8.00e-04 rad, saturated 0.0 %")
    ok, why = meets_target(RESULT["runs"][0])
    assert not ok and why == "diverged at t = 0.42 s"
    ok, why = meets_target(_run("x", "r", "rptc", rms=[2e-3, 1.5], sat=0.5))
    assert not ok
    assert "joint 2" in why and "lost the trajectory" in why and "saturated 50.0 %" in why


def test_render_has_a_table_per_robot_and_verdicts():
    text = render_report(RESULT, {"arm": ["arm_position_errors.png"]})
    assert "## arm" in text and "## twodof" in text
    arm = text[text.index("## arm") : text.index("## twodof")]
    assert arm.count("| rptc | rptc |") == 1 and "| rptc_acc | rptc_acc |" in arm and "| ctc | ctc |" in arm
    assert "**diverged** at 0.42 s: exp(·) of eq. (23) overflows" in arm
    assert "80 / 87" not in arm and "10 / 87 (j1, 11 %)" in arm  # only joints with a limit are compared
    assert "σ = 0.9934" in arm and "1/(1 − σ) = 152" in arm
    assert "ā0 7" in arm
    assert "![arm position errors](arm_position_errors.png)" in arm
    # the verdict names which RPTC runs meet the target and which miss it, never "met" alone
    assert "**Verdict (arm)**: target met by 1 of 2 RPTC runs" in arm
    assert "meet: rptc_acc (" in arm and "miss: rptc (diverged at t = 0.42 s" in arm
    two = text[text.index("## twodof") : text.index("## Summary")]
    assert "**Verdict (twodof)**: target NOT met" in two
    assert "saturated 20.0 %" in two and "joint 2" in two
    assert "| twodof | **none** |" in text and "| arm | rptc_acc |" in text


def test_write_report_links_the_figures_present(tmp_path):
    (tmp_path / "arm_torques.png").write_bytes(b"")
    path = write_report(RESULT, tmp_path)
    assert path == tmp_path / "report.md"
    text = path.read_text(encoding="utf-8")
    assert "(arm_torques.png)" in text and "twodof_torques.png" not in text


@pytest.mark.slow
def test_compare_arms_end_to_end(tmp_path):
    """configs/compare_arms.toml shortened to 2.5 s (window from 0.75 s): all runs, a report."""
    from rptc_pin.controllers import CONTROLLERS
    from rptc_pin.controllers.rptc_acc import RPTCAcc
    from rptc_pin.scenario.config import load_config
    from rptc_pin.scenario.runner import run_config

    CONTROLLERS.setdefault(RPTCAcc.name, RPTCAcc)  # until the registry line lands
    cfg = load_config(ROOT / "configs" / "compare_arms.toml").with_duration(2.5)
    result = run_config(cfg, tmp_path, echo=lambda s: None)
    robots = {"paper_2dof", "ur5", "panda"}
    labels = {r["label"] for r in result["runs"]}
    assert labels == {f"{rb}-{lab}" for rb in robots for lab in ("rptc", "rptc_acc", "ctc", "pd_gravity")}
    assert set(result["bounds"]) == robots
    for r in result["runs"]:
        assert r["robot"] in robots and r["controller"]
    for rb in robots:
        assert (tmp_path / f"{rb}_position_errors.png").exists()
    acc = {r["robot"]: r for r in result["runs"] if r["label"].endswith("-rptc_acc")}
    for rb in ("ur5", "panda"):  # settled before the window starts
        assert not acc[rb]["diverged"] and max(acc[rb]["rms_error_ss"]) < 1e-3
        assert acc[rb]["sigma"] == pytest.approx(0.2, abs=1e-9)
    report = write_report(json.loads((tmp_path / "metrics.json").read_text()), tmp_path)
    text = report.read_text(encoding="utf-8")
    for rb in robots:
        assert f"## {rb}" in text and f"**Verdict ({rb})**" in text


def test_tables_name_the_joints_of_the_robot():
    """The per-joint table, the worst joint and the torque peak use metrics.json's joint_names."""
    names = ["shoulder_pan_joint", "elbow_joint"]
    run = _run("rptc_acc", "ur5", "rptc_acc", rms=[2e-4, 8e-4], joint_names=names)
    text = render_report({**RESULT, "bounds": {}, "runs": [run]}, {})
    assert "| run | shoulder_pan_joint | elbow_joint |" in text
    assert "8.00e-04 (elbow_joint)" in text and "10 / 87 (shoulder_pan_joint, 11 %)" in text
    assert "| j1 |" not in text and "(j2)" not in text
