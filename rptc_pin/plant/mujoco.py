"""MuJoCo as a second, independent true plant, built from the same URDF (or MJCF) and true-plant parameters.

An MJCF robot (:mod:`rptc_pin.model.mjcf`) is compiled from its own file instead of steps 1–3
(:func:`rptc_pin.model.mjcf.arm_spec`: the bodies that are not the arm and every actuator deleted,
locked joints welded, static bodies fused); steps 4–7 are the same.

How the MuJoCo model is built from a :class:`~rptc_pin.model.robot.Robot` and the Pinocchio true
model of its :class:`~rptc_pin.model.model_pair.ModelPair` (``docs/engines.md`` has the conventions):

1. the URDF text rptc-pin built (continuous joints made revolute) loses every ``<visual>`` and
   ``<collision>`` (no mesh is needed for the dynamics, and none is read);
2. locked joints are already ``fixed`` in that text, their origins composed with the joint's
   motion at the locked value (:mod:`rptc_pin.model.robot` locks them there);
3. MuJoCo compiles that URDF itself (``fusestatic``: links joined by fixed joints merge into one
   body, as in Pinocchio; inertias from the ``<inertial>`` elements only);
4. the kinematic tree is checked against Pinocchio's: the same movable joints (mapped by name:
   MuJoCo may order a branched tree differently), one body each, of the same kind, with the same
   world anchor and axis at random postures; a mismatch is a one-line
   :class:`~rptc_pin.errors.EngineError`;
5. before anything is overwritten, MuJoCo's own reading of the URDF inertias is compared with
   Pinocchio's (:attr:`MujocoPlant.urdf_inertia_rel_diff`, an independent check of both parsers);
6. each body's mass, centre of mass and full rotational inertia (diagonalised into MuJoCo's
   principal moments and frame), the joint armature and gravity are then OVERWRITTEN from the
   Pinocchio true model: whatever perturbation the model pair applied, MuJoCo integrates it;
7. joint limits, springs, contacts and equality constraints are off; joint friction is MuJoCo's
   own, from the plant effects (:func:`apply_effects`): viscous b → ``dof_damping`` (the same
   −b·q̇, explicit within MuJoCo's RK4), Coulomb F_c → ``dof_frictionloss`` (a soft constraint of
   MuJoCo's solver, not the Karnopp stick–slip of :mod:`rptc_pin.plant.effects`: it creeps under
   a load inside the band, ``docs/engines.md``). Without Coulomb friction the constraint solver is
   off. Actuator lag and rate limit are not MuJoCo's: refused with a one-line error.

The plant is stepped with MuJoCo's own RK4 (``mj_step`` with ``integrator = RK4``) at
``dt / substeps``, the torque held over each RK4 step (zero-order hold). It is a
:class:`rptc_pin.plant.base.Plant`: ``rptc_pin.simulate(plant, controller, …)`` runs the one
closed loop (sampling, saturation, failure handling, batches) on it. MuJoCo's RK4 holds one
force over a step where the Pinocchio plant evaluates the disturbance at every RK4 stage time:
the force held is Simpson's mean (d(t) + 4 d(t + h/2) + d(t + h))/6 of the stage values, the
same velocity increment while M(q) barely changes within the step (``docs/engines.md``).
"""

from __future__ import annotations

import copy
import math
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import EngineError
from ..model.robot import Robot
from .base import HeldTorqueRun, Plant
from .disturbances import Disturbance, NoDisturbance

__all__ = [
    "MujocoPlant",
    "MujocoRun",
    "apply_effects",
    "build_mujoco_plant",
    "import_mujoco",
    "model_differences",
    "simpson_hold",
]

#: Largest world-frame difference [m, rad] of joint anchors and axes between the two engines'
#: kinematic trees accepted when the plant is built (both read the same URDF in double precision).
KINEMATIC_TOL = 1e-9


#: Smallest mass [kg] and principal moment [kg·m²] for MuJoCo's compiler when it rejects a massless
#: moving body.
_BOUND = 1e-12


def import_mujoco() -> Any:
    """The ``mujoco`` module, or a one-line :class:`EngineError` saying how to install it."""
    try:
        import mujoco
    except ImportError:
        raise EngineError(
            "the MuJoCo plant needs the optional 'mujoco' package: pip install 'rptc-pin[mujoco]'"
        ) from None
    return mujoco


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _nearest_physical(root: ET.Element, floor: float) -> None:
    """Every link's inertia tensor with its principal moments raised to ≥ ``floor`` [kg·m²]
    (MuJoCo refuses a tensor with a zero or slightly negative moment that Pinocchio accepts)."""
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    for el in root.iter("inertia"):
        ixx, ixy, ixz, iyy, iyz, izz = (float(el.get(k, 0.0)) for k in keys)
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])  # (3, 3) [kg·m²]
        moments, axes = np.linalg.eigh(inertia)
        if moments[0] >= floor:
            continue
        fixed = axes @ np.diag(np.maximum(moments, floor)) @ axes.T
        for k, (i, j) in zip(keys, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)), strict=True):
            el.set(k, repr(float(fixed[i, j])))


def mujoco_urdf(robot: Robot, bound: float = 0.0) -> str:
    """The URDF text MuJoCo compiles: the robot's own (locked joints already fixed at their
    values), without geometry, with MuJoCo compiler options (``bound`` > 0: smallest body mass
    [kg] and principal moment [kg·m²], every link's tensor raised to it, and MuJoCo's
    ``balanceinertia`` for a triangle inequality broken by rounding)."""
    root = ET.fromstring(robot.urdf_xml)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    if bound > 0:
        _nearest_physical(root, bound)
    for el in root.findall("mujoco"):
        root.remove(el)
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(
        ext,
        "compiler",
        {
            "discardvisual": "true",
            "fusestatic": "true",
            "inertiafromgeom": "false",
            "balanceinertia": "true" if bound > 0 else "false",
            "boundmass": repr(bound),
            "boundinertia": repr(bound),
            "strippath": "true",
        },
    )
    return ET.tostring(root, encoding="unicode")


def _principal(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments (3,) [kg·m²] and the rotation (3, 3) whose columns are the principal axes."""
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return moments, axes


class MujocoPlant(Plant):
    """The MuJoCo twin of a Pinocchio true model: same joints, same order, same parameters.

    Attributes:
        model, data: the ``mujoco.MjModel`` and its ``MjData`` (owned by this plant).
        joint_names: the n movable joints, in Pinocchio's order (every vector in and out of the
            plant is in this order; MuJoCo may order the joints of a branched tree differently).
        urdf_inertia_rel_diff: largest difference between MuJoCo's and Pinocchio's reading of
            the URDF body inertias (6×6 spatial inertias, relative to the largest entry of any
            body's), before they were overwritten from the true model.
    """

    def __init__(
        self, mujoco: Any, model: Any, joint_names: tuple[str, ...], index: np.ndarray, urdf_inertia_rel_diff: float
    ):
        self.model = model
        self.joint_names = joint_names
        self.urdf_inertia_rel_diff = urdf_inertia_rel_diff
        self._index = np.asarray(index, dtype=np.intp)
        self.effects = None  # the PlantEffects mapped onto the model (apply_effects), or None
        self._attach(mujoco)

    def _attach(self, mujoco: Any) -> None:
        """Data, buffers and index views of the model (again after unpickling)."""
        self._mj = mujoco
        self.data = mujoco.MjData(self.model)
        n = self.model.nv
        identity = np.array_equal(self._index, np.arange(n))
        # (n,) MuJoCo qpos/dof address of each joint in Pinocchio's order; a slice when they coincide
        self._idx = slice(None) if identity else self._index
        self._qpos, self._qvel, self._qfrc = self.data.qpos, self.data.qvel, self.data.qfrc_applied
        self._h = None
        # without MuJoCo's auto-reset switched off, a bad state is reset to qpos0 with a warning: count them
        off = mujoco.mjtDisableBit
        self._bad = (
            []
            if hasattr(off, "mjDSBL_AUTORESET")
            else [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                   mujoco.mjtWarning.mjWARN_BADQACC)]
        )  # fmt: skip
        self._M = np.zeros((n, n))

    def __getstate__(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "joint_names": self.joint_names,
            "index": self._index,
            "urdf_inertia_rel_diff": self.urdf_inertia_rel_diff,
            "effects": self.effects,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.model = state["model"]
        self.joint_names = state["joint_names"]
        self.urdf_inertia_rel_diff = state["urdf_inertia_rel_diff"]
        self._index = state["index"]
        self.effects = state.get("effects")
        self._attach(import_mujoco())

    def with_effects(self, effects: Any) -> MujocoPlant:
        """A new plant on a copy of this model with the joint friction of ``effects``
        (:func:`apply_effects`; this plant is not changed)."""
        other = MujocoPlant(self._mj, copy.copy(self.model), self.joint_names, self._index, self.urdf_inertia_rel_diff)
        apply_effects(other, effects)
        return other

    @property
    def n(self) -> int:
        """Degrees of freedom."""
        return int(self.model.nv)

    @property
    def index(self) -> np.ndarray:
        """MuJoCo's qpos/dof address of each joint, in Pinocchio's order, (n,) int."""
        return self._index.copy()

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, bool]:
        """Advance one sample from (q, q̇) under held torques: ``len(tau)`` RK4 steps of length h.

        Args:
            q, v: state at the start of the sample, (n,) [rad], (n,) [rad/s].
            tau: generalised force held over each RK4 step, (substeps, n) [N·m].
            h: RK4 step [s] (dt / substeps).

        Returns:
            (q, q̇) at the end of the sample, new (n,) arrays, and False when MuJoCo reported a
            bad position, velocity or acceleration on the way (and reset its state). Where MuJoCo's
            auto-reset can be switched off (it is), a bad value stays in the state instead.
        """
        mj, m, d, idx = self._mj, self.model, self.data, self._idx
        if h != self._h:
            m.opt.timestep = self._h = h
        qpos, qvel, qfrc = self._qpos, self._qvel, self._qfrc
        qpos[idx] = q
        qvel[idx] = v
        before = [d.warning[w].number for w in self._bad]
        for row in tau:
            qfrc[idx] = row
            mj.mj_step(m, d)
        ok = [d.warning[w].number for w in self._bad] == before
        return qpos[idx].copy(), qvel[idx].copy(), ok

    def advance(
        self, q: np.ndarray, v: np.ndarray, stage_tau: np.ndarray, h: float
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """Advance one sample given the torque at every RK4 stage time, as the Pinocchio plant is.

        Args:
            q, v: state at the start of the sample, (n,) [rad], (n,) [rad/s].
            stage_tau: u + d at the stage times t_k + i·h/2, i = 0 … 2·substeps, (2·substeps + 1, n) [N·m].
            h: RK4 step [s] (dt / substeps).

        MuJoCo's RK4 holds one force over a step: it holds Simpson's mean of the step's three stage
        values, (τ(t) + 4 τ(t + h/2) + τ(t + h))/6 (``docs/engines.md``). Returns as :meth:`step`.
        """
        return self.step(q, v, simpson_hold(stage_tau), h)

    def describe(self) -> dict[str, Any]:
        """What a log's meta records about the plant."""
        out: dict[str, Any] = {"engine": "mujoco", "integrator": "rk4", "mujoco": str(self._mj.__version__)}
        if self.effects is not None:
            out["effects"] = {**self.effects.describe(), "coulomb_model": "mujoco frictionloss"}
            out["effects"].pop("stick_velocity")
        return out

    def start(
        self,
        q0: np.ndarray,
        v0: np.ndarray,
        *,
        dt: float,
        substeps: int,
        steps: int,
        disturbance: Disturbance,
        effort_limit: np.ndarray,
        X: np.ndarray,
        UU: np.ndarray,
        rows: np.ndarray,
        state_limit: float,
        num_threads: int = 1,
    ) -> MujocoRun:
        """Start B states (q0, v0: (B, n)) for ``steps`` samples of ``dt`` [s], ``substeps`` RK4
        steps each, under the external torque ``disturbance``, commands clipped at
        ``effort_limit`` ((n,) [N·m], or empty): the plant seam of :func:`rptc_pin.simulate`
        (:class:`rptc_pin.plant.base.Plant`). The B states are stepped one after the other
        (``num_threads`` is not used)."""
        return MujocoRun(self, q0, v0, dt, substeps, steps, disturbance, effort_limit, X, UU, rows, state_limit)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) with armature, (n, n) [kg·m²] (``mj_crb`` then ``mj_fullM``)."""
        mj, m, d = self._mj, self.model, self.data
        d.qpos[self._idx] = q
        d.qvel[:] = 0.0
        mj.mj_forward(m, d)
        if hasattr(d, "qM"):  # mujoco 3.x: mj_fullM(m, dst, qM)
            mj.mj_fullM(m, self._M, d.qM)
        else:  # mujoco 4: mj_fullM(m, d, dst)
            mj.mj_fullM(m, d, self._M)
        return self._M[np.ix_(self._index, self._index)]

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, q̇)q̇ + g(q), (n,) [N·m] (MuJoCo's ``qfrc_bias``)."""
        mj, m, d = self._mj, self.model, self.data
        d.qpos[self._idx] = q
        d.qvel[self._idx] = v
        mj.mj_forward(m, d)
        return d.qfrc_bias[self._idx].copy()


class MujocoRun(HeldTorqueRun):
    """B states of a :class:`MujocoPlant` being simulated (made by :meth:`MujocoPlant.start`);
    the base class does the zero-order hold into ``torque``.

    Attributes:
        q, v: (B, n) current states [rad], [rad/s]; rows 0 … m−1 are the running states.
        d: the external torque at the sample times, (steps + 1, n) [N·m], for the log.
    """

    def __init__(self, plant, q0, v0, dt, substeps, steps, disturbance, lim, X, UU, rows, state_limit):
        B, n = np.shape(q0)
        super().__init__(B, n, lim, UU, rows)
        self.plant, self.n = plant, n
        self.q = np.array(q0, dtype=np.float64, order="C")
        self.v = np.array(v0, dtype=np.float64, order="C")
        self.h, self.substeps = dt / substeps, int(substeps)
        self.X, self.rows, self.limit = X, rows, float(state_limit)
        if isinstance(disturbance, NoDisturbance):
            self.D = None
            self.d = np.zeros((steps + 1, n))
        else:  # d at every RK4 stage time t_k + i·h/2; held over each RK4 step: the stages' Simpson mean
            Ds = disturbance.evaluate(np.arange(2 * self.substeps * steps + 1) * (0.5 * self.h), n)
            self.D = simpson_hold(Ds)  # (substeps·steps, n) [N·m]
            self.d = Ds[:: 2 * self.substeps]

    def held_stepper(self, m: int):
        """``advance(k) -> beyond`` for the m running rows: ``substeps`` MuJoCo RK4 steps of each
        state under its held ``torque`` (+ the disturbance), logged into ``X[rows[i], k + 1]``
        (NaN where MuJoCo reported a bad state); returns how many are beyond the state limit."""
        plant, Q, V, Ua, D, X, rows = self.plant, self.q, self.v, self.torque, self.D, self.X, self.rows
        h, s, n, limit = self.h, self.substeps, self.n, self.limit

        def advance(k: int) -> int:
            beyond = 0
            for i in range(m):
                held = Ua[i] + D[k * s : (k + 1) * s] if D is not None else np.broadcast_to(Ua[i], (s, n))
                q, v, ok = plant.step(Q[i], V[i], held, h)
                if not ok:
                    q[:] = math.nan
                Q[i], V[i] = q, v
                X[rows[i], k + 1, :n], X[rows[i], k + 1, n:] = q, v
                if not float(np.abs(np.concatenate((q, v))).max()) <= limit:  # catches NaN too
                    beyond += 1
            return beyond

        return advance

    def compact(self, keep: np.ndarray) -> None:
        """Keep the running rows ``keep`` (ascending), moved up to rows 0 … len(keep) − 1."""
        super().compact(keep)
        mk = len(keep)
        self.q[:mk], self.v[:mk] = self.q[keep], self.v[keep]


def simpson_hold(stage_values: np.ndarray) -> np.ndarray:
    """The value held over each RK4 step: Simpson's mean of its stage values.

    Args:
        stage_values: values at the stage times t + i·h/2, i = 0 … 2·m, (2·m + 1, n).

    Returns:
        (v(t) + 4 v(t + h/2) + v(t + h))/6 for each of the m steps, (m, n).
    """
    x = np.asarray(stage_values, dtype=float)
    return (x[0:-1:2] + 4.0 * x[1::2] + x[2::2]) / 6.0


def _spatial(mass: float, com: np.ndarray, rot: np.ndarray, moments: np.ndarray) -> np.ndarray:
    return pin.Inertia(float(mass), np.array(com, dtype=float), rot @ np.diag(moments) @ rot.T).matrix()


def apply_effects(plant: MujocoPlant, effects: Any) -> None:
    """Map the joint friction of ``effects`` (:class:`~rptc_pin.plant.effects.PlantEffects`, or
    None) onto MuJoCo's own: b → ``dof_damping`` [N·m·s/rad], F_c → ``dof_frictionloss`` [N·m]
    (with the constraint solver on for it, limits, contacts and equalities still off).

    Raises:
        EngineError: an actuator lag or torque rate limit (not MuJoCo's; one line).
    """
    mj, model = plant._mj, plant.model
    if effects is not None and effects.actuator:
        raise EngineError(
            '[plant] actuator_lag and torque_rate_limit need engine = "pinocchio" '
            "(MuJoCo has no joint-torque actuator dynamics to map them onto)"
        )
    b, fc = (np.zeros(plant.n), np.zeros(plant.n)) if effects is None else effects.vectors(plant.n)
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.dof_damping[plant._index] = b
    model.dof_frictionloss[plant._index] = fc
    off = mj.mjtDisableBit
    flags = int(off.mjDSBL_CONTACT) | int(off.mjDSBL_CONSTRAINT) | int(off.mjDSBL_EQUALITY) | int(off.mjDSBL_LIMIT)
    model.opt.disableflags &= ~flags
    if np.any(fc > 0):  # frictionloss is a constraint: the solver runs, for it alone
        model.opt.disableflags |= int(off.mjDSBL_CONTACT) | int(off.mjDSBL_EQUALITY) | int(off.mjDSBL_LIMIT)
    else:
        model.opt.disableflags |= int(off.mjDSBL_CONTACT) | int(off.mjDSBL_CONSTRAINT)
    plant.effects = effects if effects is not None and effects.friction else None


def build_mujoco_plant(robot: Robot, true_model: pin.Model, effects: Any = None) -> MujocoPlant:
    """The MuJoCo plant of ``robot`` with the masses, inertias, armature and gravity of ``true_model``.

    Args:
        robot: the loaded robot (its URDF text and locked joints).
        true_model: the Pinocchio true plant built from ``robot.model`` (e.g. ``ModelPair.true``).
        effects: the joint friction of the true plant (:func:`apply_effects`), or None.

    Raises:
        EngineError: MuJoCo is not installed, cannot compile the URDF (its message, on one line),
            builds a kinematic tree that differs from Pinocchio's, or ``effects`` has an actuator.
    """
    mj = import_mujoco()
    label = f"robot '{robot.name}'"
    notices: list[str] = []  # MuJoCo's compile warnings (e.g. a limit it ignores; limits are off anyway)
    previous = mj.get_mju_user_warning()
    mj.set_mju_user_warning(notices.append)  # not printed on stdout nor written to ./MUJOCO_LOG.TXT
    try:
        if robot.model_format == "mjcf":  # the same file Pinocchio read, the props and actuators left out
            from ..model.mjcf import arm_spec

            model = arm_spec(
                robot.urdf_path, robot.left_out_bodies, dict(zip(robot.locked_joints, robot.locked_values, strict=True))
            )
        else:
            model = _compile_urdf(mj, robot)
    except ValueError as exc:
        what = "MJCF" if robot.model_format == "mjcf" else "URDF"
        raise EngineError(f"{label}: MuJoCo cannot compile the {what}: {_one_line(exc)}") from None
    finally:
        mj.set_mju_user_warning(previous)
    return _finish_plant(mj, model, robot, true_model, effects, label)


def _compile_urdf(mj: Any, robot: Robot) -> Any:
    """MuJoCo's model of the robot's URDF text (:func:`mujoco_urdf`)."""
    try:
        return mj.MjModel.from_xml_string(mujoco_urdf(robot))
    except ValueError as exc:
        if not any(why in str(exc) for why in ("mjMINVAL", "positive eigenvalues", "A + B >= C")):
            raise
        # a massless link moved by a joint, or a moment of -1e-22 (Pinocchio accepts both):
        # compile with tiny bounds; every body's inertia is overwritten from Pinocchio below
        return mj.MjModel.from_xml_string(mujoco_urdf(robot, bound=_BOUND))


def _finish_plant(mj: Any, model: Any, robot: Robot, true_model: pin.Model, effects: Any, label: str) -> MujocoPlant:
    """Check MuJoCo's tree against Pinocchio's, overwrite the inertias from the true model."""
    n = true_model.nv
    names = tuple(true_model.names[j] for j in range(1, true_model.njoints))
    mj_names = tuple(model.joint(i).name for i in range(model.njnt))
    if sorted(mj_names) != sorted(names) or model.nv != n or model.nq != n:
        raise EngineError(
            f"{label}: MuJoCo's movable joints ({', '.join(mj_names)}) differ from Pinocchio's ({', '.join(names)})"
        )
    jid = [mj_names.index(name) for name in names]  # MuJoCo joint id of each Pinocchio joint
    # one DOF per joint, so a joint's qpos and dof addresses are its id in a tree MuJoCo orders its own way
    index = np.array([int(model.jnt_qposadr[j]) for j in jid], dtype=np.intp)
    if list(index) != [int(model.jnt_dofadr[j]) for j in jid]:
        raise EngineError(f"{label}: MuJoCo's position and velocity addresses of the joints differ")
    hinge, slide = int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE)
    bodies = [int(model.jnt_bodyid[j]) for j in jid]
    if len(set(bodies)) != n or model.nbody != n + 1:
        raise EngineError(f"{label}: MuJoCo made {model.nbody - 1} moving bodies for {n} joints (expected one each)")
    for i, name in enumerate(names):
        kind = true_model.joints[i + 1].shortname()
        prismatic = "Prismatic" in kind or kind.startswith("JointModelP")
        if int(model.jnt_type[jid[i]]) != (slide if prismatic else hinge):
            raise EngineError(
                f"{label}: joint '{name}' is {kind} in Pinocchio but of MuJoCo type {model.jnt_type[jid[i]]}"
            )

    # MuJoCo's own reading of the URDF inertias, before they are overwritten
    urdf_diff = 0.0  # relative to the largest entry of any body's 6×6 spatial inertia
    scale = max(max(float(np.abs(robot.model.inertias[j].matrix()).max()) for j in range(1, n + 1)), 1e-300)
    for i in range(n):
        b = bodies[i]
        rot = np.zeros(9)
        mj.mju_quat2Mat(rot, model.body_iquat[b])
        mine = _spatial(model.body_mass[b], model.body_ipos[b], rot.reshape(3, 3), model.body_inertia[b])
        ref = robot.model.inertias[i + 1].matrix()
        urdf_diff = max(urdf_diff, float(np.abs(mine - ref).max()) / scale)

    for i in range(n):
        b = bodies[i]
        body = true_model.inertias[i + 1]  # mass [kg], COM (3,) [m], inertia about the COM (3, 3) [kg·m²]
        moments, axes = _principal(np.asarray(body.inertia, dtype=float))
        quat = np.zeros(4)
        mj.mju_mat2Quat(quat, axes.reshape(-1))
        model.body_mass[b] = body.mass
        model.body_ipos[b] = body.lever
        model.body_iquat[b] = quat
        model.body_inertia[b] = moments
    model.dof_armature[index] = true_model.armature
    model.jnt_stiffness[:] = 0.0
    model.jnt_limited[:] = 0
    model.opt.gravity[:] = true_model.gravity.linear
    model.opt.integrator = int(mj.mjtIntegrator.mjINT_RK4)
    off = mj.mjtDisableBit
    if hasattr(off, "mjDSBL_AUTORESET"):  # a bad state is reported by step(), never silently reset
        model.opt.disableflags |= int(off.mjDSBL_AUTORESET)
    plant = MujocoPlant(mj, model, names, index, urdf_diff)
    apply_effects(plant, effects)  # friction as given (none: frictionless, the solver off)
    mj.mj_setConst(model, plant.data)
    _check_kinematics(label, plant, true_model, robot)
    return plant


def _check_kinematics(label: str, plant: MujocoPlant, model: pin.Model, robot: Robot, postures: int = 3) -> None:
    """Joint anchors and axes in the world frame agree at random postures (seeded), else EngineError."""
    mj, m, d = plant._mj, plant.model, plant.data
    data = model.createData()
    rng = np.random.default_rng(0)
    for _ in range(postures):
        q = rng.uniform(robot.lower, robot.upper)
        pin.forwardKinematics(model, data, q)
        pin.computeJointJacobians(model, data, q)
        d.qpos[plant._idx] = q
        mj.mj_kinematics(m, d)
        for i, name in enumerate(plant.joint_names):
            j = plant._index[i]  # one DOF per joint: MuJoCo's joint id is its qpos address
            J = pin.getJointJacobian(model, data, i + 1, pin.ReferenceFrame.WORLD)
            J = np.reshape(J, (6, -1))[:, model.joints[i + 1].idx_v]  # a (6,) array when nv = 1
            slide = np.linalg.norm(J[3:]) < 0.5
            axis = J[:3] if slide else J[3:]  # prismatic: linear part; revolute: angular part
            anchor = data.oMi[i + 1].translation  # a slide's MuJoCo anchor is where it sits at 0
            if slide:
                anchor = anchor - q[model.joints[i + 1].idx_q] * axis
            gap = max(float(np.abs(anchor - d.xanchor[j]).max()), float(np.abs(axis - d.xaxis[j]).max()))
            if not gap <= KINEMATIC_TOL:
                raise EngineError(
                    f"{label}: joint '{name}' sits differently in MuJoCo and Pinocchio "
                    f"(anchor/axis differ by {gap:.3g} at q = {np.round(q, 4).tolist()})"
                )


def model_differences(
    plant: MujocoPlant,
    true_model: pin.Model,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    states: int = 100,
    seed: int = 0,
    v_max: float = 2.0,
) -> dict[str, float]:
    """Largest relative differences of M(q) and C(q, q̇)q̇ + g(q) between the engines.

    States: q uniform in [lower, upper] (n,) [rad], q̇ uniform in [−v_max, v_max] (n,) [rad/s],
    seeded. Relative to the largest entry of the Pinocchio value at the same state.

    Returns:
        ``{"mass_matrix_rel_diff", "bias_rel_diff", "states"}``.
    """
    data = true_model.createData()
    rng = np.random.default_rng(seed)
    dm = db = 0.0
    for _ in range(states):
        q = rng.uniform(lower, upper)
        v = rng.uniform(-v_max, v_max, size=true_model.nv)
        M = pin.crba(true_model, data, q)
        M = np.triu(M) + np.triu(M, 1).T  # (n, n) [kg·m²], armature included
        b = pin.rnea(true_model, data, q, v, np.zeros(true_model.nv))  # (n,) [N·m]
        dm = max(dm, float(np.abs(plant.mass_matrix(q) - M).max() / np.abs(M).max()))
        db = max(db, float(np.abs(plant.bias(q, v) - b).max() / max(np.abs(b).max(), 1e-300)))
    return {"mass_matrix_rel_diff": dm, "bias_rel_diff": db, "states": states}
