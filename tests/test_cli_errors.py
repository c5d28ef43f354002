"""Bad input ends as one RobotLoadError / ConfigError line, in the library and in the CLI.

Each bad URDF is generated in tmp_path from one template. Through ``main([...])`` every error
must give exit code 2, exactly one line on stderr starting ``rptc-pin: error:``, no traceback and
nothing on stdout. The last tests check the ``info --json`` and ``bounds --json`` output.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pinocchio as pin
import pytest

from rptc_pin.cli import main
from rptc_pin.errors import ConfigError, RobotLoadError, RptcError
from rptc_pin.model.robot import load_robot

GOOD_INERTIA = (0.1, 0.0, 0.0, 0.1, 0.0, 0.1)  # ixx ixy ixz iyy iyz izz [kg·m²]


def _link(name, mass=1.0, inertia=GOOD_INERTIA, inertial=True):
    if not inertial:
        return f'<link name="{name}"/>'
    ixx, ixy, ixz, iyy, iyz, izz = inertia
    return (
        f'<link name="{name}"><inertial><origin xyz="0.1 0 0"/><mass value="{mass}"/>'
        f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/>'
        "</inertial></link>"
    )


def _joint(name, parent, child, jtype="revolute"):
    limit = '<limit lower="-1" upper="1" effort="10" velocity="2"/>' if jtype in ("revolute", "prismatic") else ""
    return (
        f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>{limit}</joint>'
    )


def make_urdf(*, l1=None, l2=None, j1=None, j2=None, root="robot"):
    """base -> j1 -> l1 -> j2 -> l2, a valid 2-DOF arm unless a part is overridden."""
    links = ['<link name="base"/>', l1 or _link("l1"), l2 or _link("l2")]
    joints = [j1 or _joint("j1", "base", "l1"), j2 or _joint("j2", "l1", "l2")]
    return f'<?xml version="1.0"?>\n<{root} name="arm">' + "".join(links + joints) + f"</{root}>\n"


# name -> (urdf text, regexes the one-line message must contain)
BAD_URDFS = {
    "truncated": (make_urdf()[:140], [r"malformed URDF XML"]),
    "root_not_robot": (make_urdf(root="sdf"), [r"root element is <sdf>", r"not <robot>"]),
    "negative_mass": (make_urdf(l1=_link("l1", mass=-1.0)), [r"link 'l1'", r"mass -1"]),
    "zero_mass_with_inertia": (
        make_urdf(l2=_link("l2", mass=0.0)),
        [r"link 'l2'", r"zero mass", r"inertia"],
    ),
    "not_positive_definite": (
        make_urdf(l1=_link("l1", inertia=(0.1, 0, 0, -0.05, 0, 0.1))),
        [r"link 'l1'", r"not positive semi-definite"],
    ),
    "triangle_inequality": (
        make_urdf(l2=_link("l2", inertia=(0.1, 0, 0, 0.1, 0, 0.5))),
        [r"link 'l2'", r"triangle inequality"],
    ),
    "floating_joint_inside": (  # at the root it is made fixed with a notice (test_urdf_loading)
        make_urdf(j2=_joint("j2", "l1", "l2", "floating")),
        [r"joint 'j2'", r"floating"],
    ),
    "planar_joint": (make_urdf(j2=_joint("j2", "l1", "l2", "planar")), [r"joint 'j2'", r"planar"]),
    "no_movable_joint": (
        make_urdf(j1=_joint("j1", "base", "l1", "fixed"), j2=_joint("j2", "l1", "l2", "fixed")),
        [r"no movable joint"],
    ),
    "unknown_link": (
        make_urdf(j2=_joint("j2", "l1", "ghost")),
        [r"joint 'j2'", r"unknown link 'ghost'"],
    ),
    "joint_moves_no_mass": (
        make_urdf(l2=_link("l2", inertial=False)),
        [r"joint 'j2'", r"moves no mass"],
    ),
}


def _cli(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def _assert_one_line_error(rc, out, err, patterns=()):
    assert rc == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert err.endswith("\n")
    assert lines[0].startswith("rptc-pin: error: ")
    assert "Traceback" not in err
    for pat in patterns:
        assert re.search(pat, lines[0]), (pat, lines[0])


def test_template_is_valid(tmp_path):
    """The template itself loads, so each failure below is caused by its one change."""
    p = tmp_path / "arm.urdf"
    p.write_text(make_urdf())
    r = load_robot(p)
    assert r.n == 2 and r.joint_names == ("j1", "j2")
    assert r.link_masses.tolist() == [1.0, 1.0]


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_bad_urdf_raises_one_line_robot_load_error(tmp_path, case):
    text, patterns = BAD_URDFS[case]
    p = tmp_path / f"{case}.urdf"
    p.write_text(text)
    with pytest.raises(RobotLoadError) as e:
        load_robot(p)
    msg = str(e.value)
    assert isinstance(e.value, RptcError)
    assert "\n" not in msg
    assert str(p) in msg  # names the file
    for pat in patterns:
        assert re.search(pat, msg), (pat, msg)


@pytest.mark.parametrize("command", ["info", "bounds"])
@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_bad_urdf_via_cli(tmp_path, capsys, case, command):
    text, patterns = BAD_URDFS[case]
    p = tmp_path / f"{case}.urdf"
    p.write_text(text)
    _assert_one_line_error(*_cli(capsys, [command, str(p)]), patterns)


@pytest.mark.parametrize("command", ["info", "bounds"])
def test_missing_file(tmp_path, capsys, command):
    p = tmp_path / "nowhere" / "arm.urdf"
    with pytest.raises(RobotLoadError, match="no such URDF file"):
        load_robot(p)
    _assert_one_line_error(*_cli(capsys, [command, str(p)]), [r"no such URDF file", r"arm\.urdf"])


@pytest.mark.parametrize("command", ["info", "bounds"])
def test_unknown_bundled_name(capsys, command):
    with pytest.raises(RobotLoadError, match="bundled names: .*paper_2dof") as e:
        load_robot("ur7")
    assert "'ur7'" in str(e.value)
    _assert_one_line_error(*_cli(capsys, [command, "ur7"]), [r"'ur7'", r"bundled names"])


def test_folder_is_not_a_urdf(tmp_path, capsys):
    _assert_one_line_error(*_cli(capsys, ["info", str(tmp_path)]), [r"folder"])


def test_unknown_lock_joint_via_cli(capsys):
    _assert_one_line_error(*_cli(capsys, ["info", "panda", "--lock", "panda_joint9"]), [r"panda_joint9"])


@pytest.mark.parametrize(
    "extra, pattern",
    [
        (["--samples", "0"], r"samples must be"),
        (["--uncertainty", "1.5"], r"uncertainty must be in \[0, 1\)"),
        (["--margin", "-0.2"], r"margin"),
        (["--mass-scale", "0"], r"> 0"),
        (["--true-uncertainty", "1.5"], r"uncertainty"),
    ],
)
def test_bad_bounds_options(capsys, extra, pattern):
    _assert_one_line_error(*_cli(capsys, ["bounds", "paper_2dof", *extra]), [pattern])


def test_bad_bounds_options_are_config_errors(paper_robot):
    from rptc_pin.design.bounds import compute_bounds

    for kwargs in ({"samples": 0}, {"uncertainty": 1.5}):
        with pytest.raises(ConfigError):
            compute_bounds(paper_robot, **kwargs)


# --- good output -------------------------------------------------------------------------------


def test_info_json_paper(capsys):
    rc, out, err = _cli(capsys, ["info", "paper_2dof", "--json"])
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert d["name"] == "paper_2dof"
    assert d["dof"] == 2
    assert d["joints"] == ["joint1", "joint2"]
    assert d["armature"] == [5.0, 5.0]
    assert d["masses"] == [0.5, 1.5]
    assert d["gravity"] == 9.8
    assert d["continuous"] == [False, False]
    assert d["locked_joints"] == []
    np.testing.assert_allclose(d["lower"], [-np.pi, -np.pi], atol=1e-13)
    np.testing.assert_allclose(d["upper"], [np.pi, np.pi], atol=1e-13)
    assert d["effort_limit"] == [1000.0, 1000.0] and d["velocity_limit"] == [20.0, 20.0]


def test_info_text_and_json_panda(capsys):
    rc, out, _ = _cli(capsys, ["info", "panda"])
    assert rc == 0 and "panda_joint7" in out and "panda_finger_joint1" in out  # locked line
    rc, out, _ = _cli(capsys, ["info", "panda", "--json"])
    d = json.loads(out)
    assert d["dof"] == 7
    assert d["locked_joints"] == ["panda_finger_joint1", "panda_finger_joint2"]
    rc, out, _ = _cli(capsys, ["info", "panda", "--json", "--no-auto-lock", "--lock", "panda_finger_joint1"])
    assert json.loads(out)["dof"] == 7  # panda_finger_joint2 mimics it: locked with it
    _assert_one_line_error(*_cli(capsys, ["info", "panda", "--no-auto-lock"]), [r"mimics 'panda_finger_joint1'"])


def test_bounds_json_panda_against_random_samples(capsys, panda_robot):
    rc, out, err = _cli(capsys, ["bounds", "panda", "--json", "--samples", "5000"])
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert d["robot"] == "panda" and d["samples"] == 5000
    assert d["gamma1"] == pytest.approx(0.21, abs=0.01)
    assert d["M0"] == pytest.approx(2.0 / (d["gamma1"] + d["gamma2"]), rel=1e-12)
    assert d["sigma"] == pytest.approx((d["gamma2"] - d["gamma1"]) / (d["gamma1"] + d["gamma2"]), rel=1e-12)
    # direct check on an independent random sample of postures
    model = panda_robot.model
    data = model.createData()
    qs = np.random.default_rng(321).uniform(panda_robot.lower, panda_robot.upper, size=(1000, 7))
    lam = []
    for q in qs:
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        lam.append(np.linalg.eigvalsh(np.linalg.inv(M)))
    lam = np.array(lam)
    assert d["gamma1"] <= lam[:, 0].min()
    assert lam[:, -1].max() <= d["gamma2"] <= 10.0 * lam[:, -1].max()
    # the reported posture attains gamma2
    M = pin.crba(model, data, np.array(d["q_gamma2"]))
    M = np.triu(M) + np.triu(M, 1).T
    assert 1.0 / np.linalg.eigvalsh(M)[0] == pytest.approx(d["gamma2"], rel=1e-9)


def test_bounds_text_paper_nominal_reports_violation(capsys):
    rc, out, err = _cli(
        capsys,
        [
            "bounds",
            "paper_2dof",
            "--mass-scale",
            "0.8",
            "--true-uncertainty",
            "0",
            "--samples",
            "2000",
        ],
    )
    assert rc == 0 and err == ""
    assert "gamma1" in out and "sigma" in out
    # nominal ×0.8 and true plant = URDF: ‖E‖ ≤ σ fails on the true plant (ERRATA)
    assert "VIOLATED" in out
