"""Joint friction on the two engines: Pinocchio's Karnopp stick–slip against MuJoCo's frictionloss.

    PYTHONPATH=. python docs/scripts/engines_friction.py

One joint (paper_2dof with joint2 locked, gravity off, J = M(0)) under (1) free viscous decay,
(2) a torque ramp 0 → 2 F_c, (3) a constant torque inside the friction band; then (4) PD +
gravity regulation of the two-joint paper arm with Coulomb friction. Prints the numbers of
docs/engines.md ("Joint friction on MuJoCo").
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from rptc_pin import simulate
from rptc_pin.controllers import make_controller
from rptc_pin.controllers.base import Controller, ControllerContext, Params
from rptc_pin.model.robot import load_robot
from rptc_pin.plant.effects import PlantEffects
from rptc_pin.plant.mujoco import build_mujoco_plant
from rptc_pin.plant.pinocchio import PinocchioPlant
from rptc_pin.scenario.trajectories import PaperExp, Sinusoid


class OpenLoop(Controller):
    """τ(t) = f(t), whatever the state."""

    name = "open_loop"
    Params = Params

    def __init__(self, context, f):
        super().__init__(context, Params())
        self.f = f

    def compute_torque(self, t, q, v, ref):
        return np.full(self.n, self.f(t))


def one_joint():
    robot = load_robot("paper_2dof", lock_joints=("joint2",))
    model = pin.Model(robot.model)
    model.gravity.linear[:] = 0.0
    J = float(pin.crba(model, model.createData(), np.zeros(1))[0, 0])
    return robot, model, J


def both(robot, model, effects, f, *, v0=0.0, duration=2.0):
    ctx = ControllerContext(nominal=model)
    kw = dict(q0=np.zeros(1), v0=np.array([v0]), duration=duration, dt=1e-3)
    z = np.zeros(1)
    hold = Sinusoid(home=z, amplitude=z, frequency=z, phase=z)  # q_d = 0 (not used by the open loop)
    a = simulate(PinocchioPlant(model, effects), OpenLoop(ctx, f), hold, **kw)
    b = simulate(build_mujoco_plant(robot, model, effects), OpenLoop(ctx, f), hold, **kw)
    return a, b


def main() -> None:
    robot, model, J = one_joint()
    print(f"one joint: J = {J:.6g} kg·m²")
    # (1) viscous decay, b = 20 N·m·s/rad: v(t) = v0 exp(−b t / J)
    b = 20.0
    a, m = both(robot, model, PlantEffects(viscous=[b]), lambda t: 0.0, v0=1.0)
    ref = np.exp(-b * a.t / J)
    print(
        f"(1) viscous decay b={b}: max|v-exp| pinocchio {np.abs(a.v[:, 0] - ref).max():.2e}, "
        f"mujoco {np.abs(m.v[:, 0] - ref).max():.2e}, engines {np.abs(a.v - m.v).max():.2e} rad/s"
    )
    # (2) torque ramp 0 → 2 F_c over 2 s: when does the joint break away?
    fc = 10.0
    eff = PlantEffects(coulomb=[fc])
    a, m = both(robot, model, eff, lambda t: fc * t)
    for name, lg in (("pinocchio (Karnopp)", a), ("mujoco (frictionloss)", m)):
        moving = np.flatnonzero(np.abs(lg.v[:, 0]) > 1e-3)
        tb = lg.t[moving[0]] if moving.size else math.nan
        k = int(round(0.5 / 1e-3))  # τ = F_c/2
        print(
            f"(2) ramp {name}: |q̇| > 1e-3 rad/s from τ = {fc * tb:.3f} N·m (F_c = {fc}); "
            f"q at τ = F_c/2: {lg.q[k, 0]:.3e} rad, q̇ {lg.v[k, 0]:.3e} rad/s; q at 2 s {lg.q[-1, 0]:.4f}"
        )
    # (3) constant τ inside the band for 2 s: the creep of a soft constraint
    for frac in (0.1, 0.5, 0.9):
        a, m = both(robot, model, eff, lambda t, frac=frac: frac * fc)
        print(
            f"(3) τ = {frac:.1f} F_c for 2 s: q(2 s) pinocchio {a.q[-1, 0]:.3e} rad, mujoco {m.q[-1, 0]:.3e} rad "
            f"(q̇ {m.v[-1, 0]:.3e} rad/s)"
        )
    # (4) PD + gravity regulation of paper_2dof to q_d(∞) with Coulomb friction 10 N·m per joint
    robot = load_robot("paper_2dof")
    model = robot.model
    ctx = ControllerContext(nominal=model)
    traj = PaperExp()
    for fcs in ([0.0, 0.0], [10.0, 10.0], [40.0, 40.0]):
        eff = PlantEffects(coulomb=fcs, viscous=[1.0, 1.0])
        kw = dict(q0=traj.evaluate(np.zeros(1))[0][0] + 0.3, duration=5.0, dt=1e-3)
        law = {"kp": 100.0, "kd": 20.0}
        a = simulate(PinocchioPlant(model, eff), make_controller("pd_gravity", ctx, law), traj, **kw)
        m = simulate(build_mujoco_plant(robot, model, eff), make_controller("pd_gravity", ctx, law), traj, **kw)
        qd = traj.evaluate(a.t[-1:])[0][0]
        print(
            f"(4) pd_gravity F_c = {fcs}: final |e| pinocchio {np.abs(a.q[-1] - qd).max():.3e}, "
            f"mujoco {np.abs(m.q[-1] - qd).max():.3e} rad; max|Δq| {np.abs(a.q - m.q).max():.3e} rad, "
            f"max|Δq̇| {np.abs(a.v - m.v).max():.3e} rad/s"
        )


if __name__ == "__main__":
    main()
