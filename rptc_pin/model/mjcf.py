"""An arm from a MuJoCo (MJCF) file: Pinocchio's MJCF reader, checked against MuJoCo's own.

:func:`load_mjcf_robot` (what :func:`rptc_pin.model.robot.load_robot` does with a ``<mujoco>`` file):

1. Pinocchio reads the file (``pin.buildModelFromMJCF``); MuJoCo compiles the same file (defaults,
   ``inertiafromgeom``, includes resolved as MuJoCo does: MJCF needs the ``mujoco`` package);
2. **the arm**: the subtrees hanging from the world that an actuator drives (all of them but free
   bodies when the file has no actuator); the others (a free or sliding prop, the goal marker of a
   Gymnasium scene) are **left out** with one notice: their joints locked where the file puts
   them, their bodies dropped from the MuJoCo plant (:func:`arm_spec`). Joints named like a hand's
   are locked as in a URDF, ``lock_joints`` too;
3. joint limits from the file (a hinge without a range: one turn, as a URDF ``continuous``); the
   **effort limit** of a joint from its actuators (``forcerange`` × gear where force-limited, else
   ``ctrlrange`` × gear × gain for a motor) and ``actuatorfrcrange``, the tighter; armature,
   ``damping`` and ``frictionloss`` read into the model (``model.armature``, ``damping``,
   ``friction``): the true plant uses damping and frictionloss only when a config asks
   (``[plant] viscous = "model"``, ``coulomb = "model"``), said in a notice; gravity from
   ``<option gravity>`` (along −z, or none);
4. **the check**: M(q) and the gravity torque of the two readings agree to 1e-9 at random
   postures, or the load is refused (Pinocchio's reader drops what it does not know, e.g.
   some ``inertiafromgeom`` cases): the numbers rptc-pin uses are MuJoCo's, or nothing.

The MuJoCo plant (:mod:`rptc_pin.mujoco_plant`) compiles the **same file** through
:func:`arm_spec`, so ``rptc-pin crosscheck`` compares two independent parsers of one file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadError

__all__ = ["MjcfArm", "arm_spec", "is_mjcf_text", "mjcf_visual_model", "read_mjcf_arm"]

_PI = float(np.pi)
#: Largest relative difference of M(q) and g(q) between Pinocchio's and MuJoCo's readings accepted.
READING_TOL = 1e-9


def is_mjcf_text(text: str) -> bool:
    """Whether a model file's text is MJCF (its root element is ``<mujoco>``)."""
    head = text.lstrip()
    while head.startswith("<?") or head.startswith("<!--"):
        end = head.find("?>" if head.startswith("<?") else "-->")
        head = head[end + 2 + (head.startswith("<!--")) :].lstrip() if end >= 0 else ""
    return head.startswith("<mujoco")


def _import_mujoco(label: str):
    try:
        import mujoco
    except ImportError:
        raise RobotLoadError(
            f"{label}: an MJCF model needs the optional 'mujoco' package (MuJoCo's own reading of the file "
            "checks Pinocchio's): pip install 'rptc-pin[mujoco]'"
        ) from None
    return mujoco


@dataclasses.dataclass(frozen=True)
class MjcfArm:
    """What :func:`read_mjcf_arm` found: the Pinocchio model of the arm's movable joints and what
    the :class:`~rptc_pin.model.robot.Robot` needs besides."""

    model: pin.Model
    lower: np.ndarray  # (n,) [rad or m]
    upper: np.ndarray
    continuous: np.ndarray  # (n,) bool: a hinge without a range (one turn)
    effort_limit: np.ndarray  # (n,) [N·m or N], inf where no actuator bounds it
    velocity_limit: np.ndarray  # (n,) inf: MJCF has none
    gravity: float  # [m/s²] along −z
    locked: tuple[str, ...]  # the arm's locked joints
    locked_values: tuple[float, ...]
    left_out: tuple[str, ...]  # top bodies of the subtrees that are not the arm
    fixed_base: tuple[str, ...]  # free joints at the arm's root, welded (an unnamed one as "#<MuJoCo id>")
    limbs: tuple[tuple[str, ...], ...]
    notices: tuple[str, ...]


def _limbs(mj: Any, mujoco: Any) -> dict[int, list[int]]:
    """Top body id (a child of the world) → the joint ids in its subtree."""
    top = {}
    for b in range(1, mj.nbody):
        r = b
        while int(mj.body_parentid[r]) != 0:
            r = int(mj.body_parentid[r])
        top[b] = r
    out: dict[int, list[int]] = {}
    for j in range(mj.njnt):
        out.setdefault(top[int(mj.jnt_bodyid[j])], []).append(j)
    return out


def _effort(mj: Any, mujoco: Any, j: int) -> float:
    """The effort limit of joint j [N·m or N]: the tighter of its actuators' bound and its actuatorfrcrange."""
    bound = np.inf
    if bool(mj.jnt_actfrclimited[j]):
        bound = float(np.abs(mj.jnt_actfrcrange[j]).max())
    total, any_act, unbounded = 0.0, False, False
    for a in range(mj.nu):
        if int(mj.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT) or int(mj.actuator_trnid[a, 0]) != j:
            continue
        any_act = True
        gear = abs(float(mj.actuator_gear[a, 0]))
        motor = int(mj.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED) and int(
            mj.actuator_biastype[a]
        ) == int(mujoco.mjtBias.mjBIAS_NONE)
        if bool(mj.actuator_forcelimited[a]):
            total += gear * float(np.abs(mj.actuator_forcerange[a]).max())
        elif motor and bool(mj.actuator_ctrllimited[a]):
            total += gear * abs(float(mj.actuator_gainprm[a, 0])) * float(np.abs(mj.actuator_ctrlrange[a]).max())
        else:
            unbounded = True
    if any_act and not unbounded:
        bound = min(bound, total)
    return bound


def _compare(
    label: str, model: pin.Model, mj: Any, mujoco: Any, dof: np.ndarray, lower, upper, held: dict[int, float]
) -> None:
    """M(q) and g(q) of Pinocchio's arm model against MuJoCo's full model at random postures
    (``held``: qpos address → value of the locked joints; the others at qpos0)."""
    data = model.createData()
    d = mujoco.MjData(mj)
    qpos = np.array([int(mj.jnt_qposadr[mj.joint(model.names[k]).id]) for k in range(1, model.njoints)])
    rng = np.random.default_rng(0)
    worst, where = 0.0, ""
    for _ in range(4):
        q = rng.uniform(lower, upper)
        d.qpos[:] = mj.qpos0
        for adr, v in held.items():
            d.qpos[adr] = v
        d.qpos[qpos] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(mj, d)
        Mfull = np.zeros((mj.nv, mj.nv))
        if hasattr(d, "qM"):  # mujoco 3.x: mj_fullM(m, dst, qM)
            mujoco.mj_fullM(mj, Mfull, d.qM)
        else:  # mujoco 4: mj_fullM(m, d, dst)
            mujoco.mj_fullM(mj, d, Mfull)
        M_mj = Mfull[np.ix_(dof, dof)]
        g_mj = d.qfrc_bias[dof]
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        g = pin.computeGeneralizedGravity(model, data, q)
        dm = float(np.abs(M - M_mj).max() / max(np.abs(M_mj).max(), 1e-300))
        dg = float(np.abs(g - g_mj).max() / max(np.abs(g_mj).max(), np.abs(M_mj).max() * 1e-3, 1e-300))
        if max(dm, dg) > worst:
            worst, where = max(dm, dg), ("M(q)" if dm >= dg else "g(q)")
    if not worst <= READING_TOL:
        mp = [round(float(model.inertias[j].mass), 6) for j in range(1, model.njoints)]
        raise RobotLoadError(
            f"{label}: Pinocchio's and MuJoCo's readings of the MJCF differ ({where} by {worst:.2g} relative; "
            f"Pinocchio's body masses {mp} kg): refused (Pinocchio's MJCF reader does not read this file as MuJoCo "
            "does; convert it to a URDF, or simplify what it leaves out, e.g. inertias from geometry classes)"
        )


def read_mjcf_arm(label: str, path: Path, *, lock: Sequence[str] | None, auto_lock, gravity: float | None) -> MjcfArm:
    """The arm of the MJCF file ``path`` (see the module docstring).

    Args:
        label: how errors name the robot.
        path: the MJCF file.
        lock: joints to lock (None: ``auto_lock(name)`` decides per joint, the hand rule).
        auto_lock: ``name -> bool``, the default lock rule.
        gravity: magnitude along −z [m/s²], or None for the file's.
    """
    mujoco = _import_mujoco(label)
    try:
        mj = mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:  # ValueError with MuJoCo's message
        raise RobotLoadError(f"{label}: MuJoCo cannot compile the MJCF: {' '.join(str(exc).split())}") from None
    from .urdf_text import c_stderr_captured, with_said

    with c_stderr_captured() as said:
        try:
            full = pin.buildModelFromMJCF(str(path))
            failure = None
        except Exception as exc:
            failure = exc
    if failure is not None:
        raise RobotLoadError(
            with_said(f"{label}: Pinocchio cannot read the MJCF: {' '.join(str(failure).split())}", said)
        ) from None

    names = [mj.joint(j).name for j in range(mj.njnt)]
    free, ball = int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL)
    if any(not n and int(mj.jnt_type[j]) != free for j, n in enumerate(names)):
        raise RobotLoadError(f"{label}: every joint of the MJCF needs a name (Pinocchio and MuJoCo are matched by it)")
    limbs = _limbs(mj, mujoco)
    actuated = {
        int(mj.actuator_trnid[a, 0])
        for a in range(mj.nu)
        if int(mj.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)
    }
    if actuated:
        arm_tops = [t for t, js in limbs.items() if actuated & set(js)]
    else:
        arm_tops = [t for t, js in limbs.items() if any(int(mj.jnt_type[j]) != free for j in js)]
    if not arm_tops:
        raise RobotLoadError(f"{label}: the MJCF has no movable arm (only free bodies)")
    arm_joints = [j for t in arm_tops for j in limbs[t]]
    out_tops = [t for t in limbs if t not in arm_tops]
    # a free joint at the root of the arm: the base fixed to the world where the file puts it
    root_free = [j for j in arm_joints if int(mj.jnt_type[j]) == free and int(mj.body_parentid[mj.jnt_bodyid[j]]) == 0]
    arm_joints = [j for j in arm_joints if j not in root_free]
    for j in arm_joints:
        if int(mj.jnt_type[j]) in (free, ball):
            kind = "free" if int(mj.jnt_type[j]) == free else "ball"
            raise RobotLoadError(
                f"{label}: joint '{names[j]}' of the arm is a {kind} joint; rptc-pin handles hinge and slide joints"
            )

    arm_names = [names[j] for j in arm_joints]
    pin_names = [full.names[k] for k in range(1, full.njoints)]
    missing = [n for n in arm_names if n not in pin_names]
    if missing:
        raise RobotLoadError(f"{label}: Pinocchio's MJCF reader has no joint {', '.join(missing)} that MuJoCo reads")
    # lock: the props' joints (where the file puts them) and the arm's locked joints
    if lock is None:
        lock = [n for n in arm_names if auto_lock(n)]
        if len(lock) == len(arm_names):
            lock = []
    unknown = [n for n in lock if n not in arm_names]
    if unknown:
        raise RobotLoadError(
            f"{label}: cannot lock unknown joint(s) {', '.join(unknown)} (joints: {', '.join(arm_names)})"
        )
    if len(set(lock)) == len(arm_names):
        raise RobotLoadError(f"{label}: locking {', '.join(lock)} leaves no movable joint")
    q_lock = pin.neutral(full)
    # free joints (props, the arm's base) held where the file puts them: MuJoCo's qpos0 (w, x, y, z)
    # in Pinocchio's order (x, y, z, w); Pinocchio names an unnamed one "<body>_free"
    for j in (j for j in range(mj.njnt) if int(mj.jnt_type[j]) == free):
        pname = names[j] or f"{mj.body(int(mj.jnt_bodyid[j])).name}_free"
        if full.existJointName(pname) and full.joints[full.getJointId(pname)].nq == 7:
            a, i = int(mj.jnt_qposadr[j]), full.joints[full.getJointId(pname)].idx_q
            q_lock[i : i + 7] = np.concatenate([mj.qpos0[a : a + 3], mj.qpos0[a + 4 : a + 7], mj.qpos0[a + 3 : a + 4]])
    values: dict[str, float] = {}
    for n in lock:
        jid = full.getJointId(n)
        idx = full.joints[jid].idx_q
        v = float(np.clip(0.0, full.lowerPositionLimit[idx], full.upperPositionLimit[idx]))
        q_lock[idx] = v
        values[n] = v
    drop = [
        k
        for k in range(1, full.njoints)
        if full.names[k] not in arm_names or full.names[k] in values or full.joints[k].nq == 7  # free: props, base
    ]
    model = pin.buildReducedModel(full, drop, q_lock) if drop else full
    for k in range(1, model.njoints):
        if model.joints[k].nv != 1 or model.joints[k].nq != 1:
            raise RobotLoadError(f"{label}: joint '{model.names[k]}' has {model.joints[k].nv} DOF")

    kept = [model.names[k] for k in range(1, model.njoints)]
    jmj = [names.index(n) for n in kept]
    dof = np.array([int(mj.jnt_dofadr[j]) for j in jmj], dtype=np.intp)
    model.armature = np.array([float(mj.dof_armature[d]) for d in dof])
    model.damping = np.array([float(mj.dof_damping[d]) for d in dof])
    model.friction = np.array([float(mj.dof_frictionloss[d]) for d in dof])
    g_vec = np.array(mj.opt.gravity, dtype=float)
    if gravity is None:
        if abs(g_vec[0]) > 0 or abs(g_vec[1]) > 0 or g_vec[2] > 0:
            raise RobotLoadError(
                f'{label}: <option gravity="{" ".join(f"{x:g}" for x in g_vec)}"> is not along −z; rptc-pin '
                "simulates gravity along −z (give gravity = ... to override)"
            )
        gravity = float(-g_vec[2])
    model.gravity = pin.Motion(np.array([0.0, 0.0, -float(gravity)]), np.zeros(3))

    lower = model.lowerPositionLimit.copy()
    upper = model.upperPositionLimit.copy()
    continuous = np.zeros(len(kept), dtype=bool)
    slide = int(mujoco.mjtJoint.mjJNT_SLIDE)
    for i, j in enumerate(jmj):
        if bool(mj.jnt_limited[j]):
            lower[i], upper[i] = (float(x) for x in mj.jnt_range[j])
        elif int(mj.jnt_type[j]) == slide:
            raise RobotLoadError(
                f"{label}: slide joint '{kept[i]}' has no range in the MJCF: give range=\"lo hi\" [m], which the "
                "bounds of M^-1 and the sampled states need, or lock the joint"
            )
        else:
            lower[i], upper[i], continuous[i] = -_PI, _PI, True
    model.lowerPositionLimit = lower.copy()
    model.upperPositionLimit = upper.copy()
    effort = np.array([_effort(mj, mujoco, j) for j in jmj])
    model.effortLimit = np.where(np.isfinite(effort), effort, model.effortLimit)

    # MuJoCo's reading at the same gravity: the props' joints stay at qpos0 (their own subtrees)
    mj.opt.gravity[:] = [0.0, 0.0, -float(gravity)]
    held = {int(mj.jnt_qposadr[names.index(n)]): v for n, v in values.items()}
    _compare(label, model, mj, mujoco, dof, lower, upper, held)

    notices: list[str] = []
    if root_free:
        bases = ", ".join(f"'{mj.body(int(mj.jnt_bodyid[j])).name}'" for j in root_free)
        notices.append(
            f"{label}: free joint(s) at the root made fixed: base body {bases} fixed to the world where the file puts "
            "it (rptc-pin simulates fixed-base robots)"
        )
    if out_tops:
        what = []
        for t in out_tops:
            js = [names[j] for j in limbs[t]]
            kinds = sorted(
                {
                    "free" if int(mj.jnt_type[j]) == free else "sliding" if int(mj.jnt_type[j]) == slide else "hinged"
                    for j in limbs[t]
                }
            )
            what.append(f"'{mj.body(t).name or t}' ({'/'.join(kinds)}: {', '.join(js)})")
        notices.append(
            f"{label}: left out {len(out_tops)} bod{'y' if len(out_tops) == 1 else 'ies'} that no actuator drives, not "
            f"the arm: {'; '.join(what)} (fixed where the file puts them, dropped from the MuJoCo plant)"
        )
    if np.any(model.damping > 0) or np.any(model.friction > 0):
        notices.append(
            f"{label}: the MJCF gives joint damping {np.round(model.damping, 6).tolist()} [N·m·s/rad] and frictionloss "
            f"{np.round(model.friction, 6).tolist()} [N·m]: the true plant has them only where a config says "
            '[plant] viscous = "model" / coulomb = "model" (frictionless by default)'
        )
    arm = MjcfArm(
        model=model,
        lower=lower,
        upper=upper,
        continuous=continuous,
        effort_limit=effort,
        velocity_limit=np.full(len(kept), np.inf),
        gravity=float(gravity),
        locked=tuple(lock),
        locked_values=tuple(values[n] for n in lock),
        fixed_base=tuple(names[j] or f"#{j}" for j in root_free),
        left_out=tuple(mj.body(t).name for t in out_tops),
        limbs=tuple(
            tuple(model.names[k] for k in model.subtrees[j]) for j in range(1, model.njoints) if model.parents[j] == 0
        ),
        notices=tuple(notices),
    )
    return arm


def arm_spec(path: str | Path, left_out: Sequence[str], locked: dict[str, float]):
    """MuJoCo's model of the arm of the MJCF file ``path``: the bodies ``left_out`` deleted, every
    actuator deleted (the plant applies joint torques), the free joint at the arm's root deleted (the
    base welded where the file puts it), each ``locked`` joint deleted with its body welded at the
    joint's value, static bodies fused (as Pinocchio merges them). Returns the
    compiled ``MjModel``."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(path))
    for name in left_out:
        spec.delete(spec.body(name))
    for act in list(spec.actuators):
        spec.delete(act)
    for joint in [j for j in spec.joints if int(j.type) == int(mujoco.mjtJoint.mjJNT_FREE)]:
        spec.delete(joint)  # the arm's root free joints (the props' went with their bodies): the base welded
    for name, value in locked.items():
        joint = spec.joint(name)
        body = joint.parent
        p = np.array(joint.pos, dtype=float)
        axis = np.array(joint.axis, dtype=float)
        axis = axis / np.linalg.norm(axis)
        R0 = np.zeros(9)
        mujoco.mju_quat2Mat(R0, np.array(body.quat, dtype=float))
        X0 = pin.SE3(R0.reshape(3, 3), np.array(body.pos, dtype=float))
        if int(joint.type) == int(mujoco.mjtJoint.mjJNT_SLIDE):
            motion = pin.SE3(np.eye(3), axis * (value - float(joint.ref)))
        else:
            Rj = pin.AngleAxis(value - float(joint.ref), axis).matrix()
            motion = pin.SE3(Rj, p - Rj @ p)  # T(p) R T(−p)
        X = X0 * motion
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, X.rotation.reshape(-1))
        body.pos, body.quat = X.translation, quat
        spec.delete(joint)
    spec.compiler.fusestatic = True
    return spec.compile()


def mjcf_visual_model(
    robot, *, package_dirs: Sequence[str | Path] = (), allow_outside: bool = False
) -> pin.GeometryModel:
    """The visual geometry of an MJCF robot from its own file (Pinocchio's ``buildGeomFromMJCF``):
    the arm's geoms and the world's fixed ones, planes left out (an endless floor hides the
    scene). Mesh files are checked as a URDF's are (:mod:`rptc_pin.model.meshes`): each must exist
    (else :class:`~rptc_pin.model.meshes.MeshMissingError`) and lie in the file's folder or a
    ``package_dirs`` folder unless ``allow_outside``."""
    import coal

    from .meshes import MeshMissingError
    from .urdf_text import c_stderr_captured, with_said

    label = f"robot '{robot.name}'"
    with c_stderr_captured() as said:
        try:
            full = pin.buildGeomFromMJCF(robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL)
            failure = None
        except Exception as exc:
            failure = exc
    if failure is not None:
        msg = with_said(f"{label}: cannot build the MJCF's visual geometry: {' '.join(str(failure).split())}", said)
        raise (MeshMissingError if "exist" in msg or "not found" in msg else RobotLoadError)(msg) from None
    roots = [Path(robot.urdf_path).resolve().parent, *(Path(d).expanduser().resolve() for d in package_dirs)]
    geom = pin.GeometryModel()
    for obj in full.geometryObjects:
        if isinstance(obj.geometry, (coal.Plane, coal.Halfspace)):
            continue
        if obj.meshPath and obj.meshPath not in ("BOX", "SPHERE", "CYLINDER", "CAPSULE", "ELLIPSOID"):
            path = Path(obj.meshPath).resolve()
            if not path.is_file():
                raise MeshMissingError(f"{label}: geom '{obj.name}' mesh '{obj.meshPath}': no such file")
            if not allow_outside and not any(path.is_relative_to(r) for r in roots):
                raise RobotLoadError(
                    f"{label}: geom '{obj.name}' mesh resolves to '{path}', outside the model's folder and the "
                    "package folders: playback reads no file there unless allowed (--allow-outside-meshes)"
                )
        geom.addGeometryObject(obj)
    return geom
