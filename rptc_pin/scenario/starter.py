"""``rptc-pin init ROBOT``: a commented starter config (TOML) that reproduces the default run.

Every key is written with its unit and default in a comment; keys the default run does not set
are written commented out, so that uncommenting one changes only that value. The robot's DOF,
joints and limits, and the joints locked automatically, head the file. Loading the file gives
the runs of :func:`rptc_pin.scenario.runner.default_config` (``rptc-pin run FILE`` = ``rptc-pin run ROBOT``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path
from typing import Any

from ..errors import ResultError

__all__ = ["starter_toml", "write_starter"]


def _toml(x: Any) -> str:
    """A Python value as a TOML value."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, (int, float)):
        return repr(float(x)) if isinstance(x, float) else str(x)
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in x) + "]"
    raise TypeError(f"no TOML form for {x!r}")


def _attribute_docs(cls: type) -> dict[str, str]:
    """``name → description`` from the ``Attributes:`` section of a Params class docstring."""
    doc = cls.__doc__ or ""
    if "Attributes:" not in doc:
        return {}
    out: dict[str, str] = {}
    current: list[str] = []
    for line in doc.split("Attributes:", 1)[1].splitlines():
        m = re.match(r"^\s{8}([\w, ]+):\s+(.*)$", line)
        if m:
            current = [n.strip() for n in m.group(1).split(",")]
            for n in current:
                out[n] = m.group(2).strip()
        elif line.strip() and current:
            for n in current:
                out[n] += " " + line.strip()
        elif not line.strip() and out:
            current = []
    return out


def _line(key: str, value: Any, comment: str, *, active: bool) -> str:
    text = f"{key} = {_toml(value)}" if value is not None else f"{key} = ...  (automatic)"
    if not active or value is None:
        text = "# " + text
    return f"{text:<34} # {comment}" if comment else text


def _params_block(controller: str, given: dict[str, Any]) -> list[str]:
    from ..controllers import CONTROLLERS

    cls = CONTROLLERS[controller].Params
    docs = _attribute_docs(cls)
    lines = ["[runs.params]"]
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else None
        doc = docs.get(f.name, "")
        comment = f"{doc} Default {_toml(default) if default is not None else 'automatic'}."
        if f.name in given:
            lines.append(_line(f.name, given[f.name], comment.strip(), active=True))
        else:
            lines.append(_line(f.name, default, comment.strip(), active=False))
    return lines


def starter_toml(robot: str, lock_joints: tuple[str, ...] | None = None) -> str:
    """The starter config text for ``robot`` (a bundled name or a model path); ``lock_joints``
    (None: the automatic locks) is written into its robot table."""
    from ..model.robot import load_robot
    from .runner import DEFAULT_EFFORT_FRACTION, DEFAULT_RUNS, default_config

    rob = load_robot(robot, lock_joints=lock_joints)
    cfg = default_config(robot, lock_joints=lock_joints)
    rspec = cfg.robots[0].name
    traj = cfg.trajectory.to_dict()
    lim = lambda x: "none" if not math.isfinite(x) else f"{x:.4g}"  # noqa: E731
    head = [
        f"# rptc-pin starter config for {rob.name} ({rob.urdf_path})",
        "# Run it with:  rptc-pin run " + f"{rob.name}.toml" + "   (the same runs as `rptc-pin run ROBOT`)",
        "# Every key: its unit and default in the comment; '# key = ...' lines are defaults, uncomment to change.",
        "#",
        f"# {rob.n} DOF, gravity {rob.gravity:g} m/s² along -z. Joints (limits in rad or m, effort in N·m or N,",
        "# velocity in rad/s or m/s; 'one turn' = a continuous joint or one without a URDF range):",
        f"#   {'joint':<28}{'lower':>9}{'upper':>9}{'effort':>9}{'velocity':>10}",
    ]
    for i, name in enumerate(rob.joint_names):
        turn = "  (one turn)" if rob.continuous[i] else ""
        head.append(
            f"#   {name:<28}{rob.lower[i]:>9.4g}{rob.upper[i]:>9.4g}{lim(rob.effort_limit[i]):>9}"
            f"{lim(rob.velocity_limit[i]):>10}{turn}"
        )
    locked = ", ".join(rob.locked_joints) or "none"
    head += [f"# Locked automatically (held at 0): {locked}", ""]
    body = [
        _line("name", cfg.name, "names the result folder results/<name>/", active=True),
        _line("description", cfg.description, "free text for report.md", active=True),
        (
            _line("robot", rspec, "bundled name or URDF path (relative to this file)", active=True)
            if lock_joints is None
            else f"robot = {{ name = {json.dumps(rspec)}, lock_joints = {json.dumps(list(lock_joints))} }}"
            "   # bundled name or model path; the joints locked (held at 0)"
        ),
        '# robot = { name = "...", lock_joints = ["j1"], gravity = 9.81, srdf = "arm.srdf" }'
        "   # the table form: lock_joints replaces the automatic locks [names], gravity [m/s²], SRDF with rotor_params",
        _line("duration", cfg.duration, "[s] simulated time. Default 10.0.", active=True),
        _line("dt", cfg.dt, "[s] sampling period, zero-order hold. Default 0.001.", active=True),
        _line("substeps", cfg.substeps, "RK4 substeps of the plant per sample. Default 1.", active=False),
        _line("t_ss", cfg.t_ss, "[s] start of the steady-state window of the metrics. Default 3.0.", active=True),
        _line(
            "saturation",
            cfg.saturation,
            '"auto" (clip where the URDF gives effort limits), true, false. Default "auto".',
            active=True,
        ),
        "# effort_limit = [...]              # [N·m] one per joint: overrides the URDF's effort limits",
        "",
        "[model]  # the true plant the simulator integrates; the controllers see the nominal (URDF) model",
        _line(
            "uncertainty",
            0.2,
            "p: every body's mass and inertia × U[1−p, 1+p] in the true plant. Default 0.0.",
            active=True,
        ),
        _line("seed", 0, "seed of that perturbation. Default 0.", active=True),
        _line("nominal_scale", 1.0, "nominal model = URDF × this (0.8: the paper's). Default 1.0.", active=False),
        _line("true_scale", 1.0, "true plant = URDF × this, before the perturbation. Default 1.0.", active=False),
        "",
        "[bounds]  # γ1, γ2 of M⁻¹ for the paper's RPTC (eqs. 14-17), sampled on the nominal model",
        _line("samples", cfg.bounds.samples, f"uniform postures. Default {cfg.bounds.samples}.", active=False),
        _line("seed", 0, "sampler seed. Default 0.", active=False),
        _line("margin", 0.0, "relative safety margin on γ1, γ2. Default 0.0.", active=False),
        _line("uncertainty", 0.0, "cover the ±p per-link set too. Default 0.0.", active=False),
        "",
        "[trajectory]",
        _line(
            "kind",
            "sinusoid",
            '"sinusoid", "quintic" (start, goal, duration), "paper_exp", "paper_sine" (2 DOF).',
            active=True,
        ),
        _line(
            "effort_fraction",
            DEFAULT_EFFORT_FRACTION,
            "fit q_d into this fraction of the effort and velocity limits on the nominal model (moves the home, "
            "scales the amplitude). Default: no fit.",
            active=True,
        ),
        _line(
            "margin",
            traj.get("margin", 0.05),
            "[rad] keep q_d this far inside the joint limits. Default 0.05.",
            active="margin" in traj,
        ),
        _line("home", None, "[rad] one per joint. Default mid-range (0 for one-turn joints).", active=False),
        _line("amplitude", 0.3, "[rad] scalar or one per joint (clipped to the room). Default 0.3.", active=False),
        _line("frequency", 0.25, "[Hz] scalar or one per joint. Default 0.25.", active=False),
        _line("phase", None, "[rad] scalar or one per joint. Default π/4 + i·π/3 for joint i.", active=False),
        "",
        "[plant]",
        _line("engine", cfg.plant.engine, '"pinocchio" (ABA + RK4) or "mujoco". Default "pinocchio".', active=False),
        "",
        "[disturbance]",
        _line(
            "kind",
            "none",
            '"none", "paper", "sinusoids" (amplitude [N·m], frequency [Hz], phase [rad]), "noise".',
            active=True,
        ),
    ]
    for r in DEFAULT_RUNS:
        body += [
            "",
            "[[runs]]",
            _line("label", r["label"], "names the run's log <label>.npz", active=True),
            _line("controller", r["controller"], "rptc_acc, rptc, ctc, pd_gravity, psmc, prsc, ftsmc", active=True),
            _line(
                "q0_offset",
                r.get("q0_offset", 0.0),
                "[rad] q0 = q_d(0) + offset (unless q0 is given). Default 0.0.",
                active=True,
            ),
            "# q0 = [...]                          # [rad] initial position, one per joint",
            "# v0 = [...]                          # [rad/s] initial velocity, one per joint. Default 0.",
            *_params_block(r["controller"], dict(r.get("params", {}))),
        ]
    return "\n".join(head + body) + "\n"


def write_starter(robot: str, path: Path | None = None, lock_joints: tuple[str, ...] | None = None) -> Path:
    """Write :func:`starter_toml` to ``path`` (default ``./<robot name>.toml``); never overwrite."""
    from ..model.robot import load_robot

    if path is None:
        path = Path(f"{load_robot(robot, lock_joints=lock_joints).name}.toml")
    if path.exists():
        raise ResultError(f"'{path}' exists; rptc-pin init never overwrites a file (choose --out)")
    text = starter_toml(robot, lock_joints)
    try:
        with open(path, "x", encoding="utf-8") as fh:
            fh.write(text)
    except OSError as exc:
        raise ResultError(f"cannot write '{path}': {exc.strerror or exc}") from None
    return path
