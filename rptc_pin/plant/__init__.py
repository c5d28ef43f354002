"""The true plant behind the simulator's seam (:mod:`.base`): the RK4 Pinocchio plant (:mod:`.pinocchio`), its
friction and actuator effects (:mod:`.effects`), MuJoCo (:mod:`.mujoco`), plant draws (:mod:`.draw`) and the
external torques d(t) (:mod:`.disturbances`). Only the simulator integrates a true plant.

The subpackage imports nothing here: modules are imported where they are used.
"""
