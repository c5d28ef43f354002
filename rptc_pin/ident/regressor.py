"""The identification model: the joint torque, linear in the parameters, and its base parameters.

For a fixed-base arm of n joints the effort is linear in p = 13n parameters::

    τ = Y(q, q̇, q̈) π,   π = [π_1 … π_n | J_1 … J_n | b_1 … b_n | F_1 … F_n]        (p = 13 n)

* π_k: body k's 10 inertial parameters in its joint frame, Pinocchio's order
  (m, m·c_x, m·c_y, m·c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz), I about the frame's origin; the
  columns are ``pin.computeJointTorqueRegressor`` (the links welded to a body belong to it);
* J_i: joint i's armature (rotor inertia × gear ratio²) [kg·m²]: the column q̈_i on row i;
* b_i: viscous friction [N·m·s/rad]: the column q̇_i on row i;
* F_i: Coulomb friction [N·m]: the column sign(q̇_i) on row i.

Not every direction of π moves the torque (a link's mass on an axis through its joint, the first
joint's inertia beyond I_zz, …). The **base parameters** β = K π (r of them) are the
combinations that do: the columns of Y over random states are reduced by QR with column pivoting
(Gautier's numerical method); the r pivots with a non-negligible |R_jj| are the independent
columns and every other column is a fixed combination of them, so that Y π = Y_b β for every state
with β = π_b + K_d π_d. r equals the rank of the regressor by construction.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import scipy.linalg

from ..errors import DataError

__all__ = ["INERTIAL", "ParameterSpace", "parameter_space"]

#: The 10 inertial parameters of a body, Pinocchio's order (``Inertia.toDynamicParameters``).
INERTIAL = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")

#: |R_jj| / |R_00| of the column-normalized regressor under which a column is dependent.
RANK_TOL = 1e-8


@dataclasses.dataclass(frozen=True, eq=False)
class ParameterSpace:
    """The 13n parameters of one robot and its r base parameters.

    Attributes:
        model: the robot's Pinocchio model (read, never modified).
        joint_names: the n joints.
        names: the p parameter names, e.g. ``m/panda_joint3``, ``armature/panda_joint1``.
        base: the r independent columns, (r,) int.
        dependent: the p − r others, (p − r,) int.
        K: β = π[base] + K π[dependent], (r, p − r).
        prior: π of the URDF (its inertials, its armature, its <dynamics damping friction>), (p,).
    """

    model: pin.Model
    joint_names: tuple[str, ...]
    names: tuple[str, ...]
    base: np.ndarray
    dependent: np.ndarray
    K: np.ndarray
    prior: np.ndarray

    def __post_init__(self) -> None:
        for a in (self.base, self.dependent, self.K, self.prior):
            a.setflags(write=False)

    @property
    def n(self) -> int:
        return self.model.nv

    @property
    def p(self) -> int:
        """Number of parameters, 13 n."""
        return 13 * self.n

    @property
    def r(self) -> int:
        """Number of base parameters."""
        return len(self.base)

    @property
    def to_base_matrix(self) -> np.ndarray:
        """The (r, p) matrix of β = K_full π."""
        Kf = np.zeros((self.r, self.p))
        Kf[np.arange(self.r), self.base] = 1.0
        Kf[:, self.dependent] = self.K
        return Kf

    def to_base(self, pi: np.ndarray) -> np.ndarray:
        """β = π_b + K π_d, (r,)."""
        pi = np.asarray(pi, dtype=float)
        return pi[self.base] + self.K @ pi[self.dependent]

    def base_names(self) -> list[str]:
        """One name per base parameter: its lead column, ``+ …`` when others are folded in."""
        out = []
        for j, col in enumerate(self.base):
            folded = int(np.count_nonzero(np.abs(self.K[j]) > 1e-12))
            out.append(self.names[col] + (f" + {folded} more" if folded else ""))
        return out

    def regressor(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Y of all p parameters at T states, stacked sample by sample (row k·n + i is joint i of
        sample k), (T·n, p). ``q``, ``v``, ``a`` are (T, n)."""
        q, v, a = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, v, a))
        T, n = q.shape
        data = self.model.createData()
        Y = np.zeros((T, n, 13 * n))
        for k in range(T):
            Y[k, :, : 10 * n] = pin.computeJointTorqueRegressor(self.model, data, q[k], v[k], a[k])
        idx = np.arange(n)
        Y[:, idx, 10 * n + idx] = a  # armature
        Y[:, idx, 11 * n + idx] = v  # viscous
        Y[:, idx, 12 * n + idx] = np.sign(v)  # Coulomb
        return Y.reshape(T * n, 13 * n)

    def base_regressor(self, Y: np.ndarray) -> np.ndarray:
        """The columns of the base parameters of a full regressor ``Y`` (m, p): (m, r)."""
        return Y[:, self.base]

    def torque(self, pi: np.ndarray, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """τ = Y π at T states, (T, n)."""
        q = np.atleast_2d(q)
        return (self.regressor(q, v, a) @ np.asarray(pi, dtype=float)).reshape(q.shape[0], -1)


def urdf_parameters(model: pin.Model) -> np.ndarray:
    """π of a Pinocchio model: its inertias, armature, damping and friction, (13 n,)."""
    n = model.nv
    inertial = np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])
    return np.concatenate(
        [
            inertial,
            np.asarray(model.armature, dtype=float)[:n],
            np.asarray(model.damping, dtype=float)[:n],
            np.asarray(model.friction, dtype=float)[:n],
        ]
    )


def parameter_space(model: pin.Model, lower: np.ndarray, upper: np.ndarray, *, seed: int = 0) -> ParameterSpace:
    """The parameters of ``model`` and its base parameters, found on random states inside
    [lower, upper] (velocities and accelerations standard normal [rad/s], [rad/s²]).

    Raises:
        DataError: the model has a joint with more or less than one DOF.
    """
    n = model.nv
    if model.nq != n or any(model.joints[j].nv != 1 for j in range(1, model.njoints)):
        raise DataError("identification needs one DOF per joint (revolute or prismatic)")
    names_j = tuple(model.names[j] for j in range(1, model.njoints))
    names = tuple(
        [f"{p}/{j}" for j in names_j for p in INERTIAL]
        + [f"{kind}/{j}" for kind in ("armature", "viscous", "coulomb") for j in names_j]
    )
    empty = ParameterSpace(
        model, names_j, names, np.arange(13 * n), np.zeros(0, dtype=int), np.zeros((13 * n, 0)), urdf_parameters(model)
    )
    rng = np.random.default_rng(seed)
    T = 8 * 13  # T n = 8 p rows
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    q = lo + (hi - lo) * rng.random((T, n))
    v, a = rng.standard_normal((T, n)), rng.standard_normal((T, n))
    W = empty.regressor(q, v, a)  # (T n, p)
    norms = np.linalg.norm(W, axis=0)
    zero = norms <= 1e-12 * norms.max()
    Wn = W / np.where(zero, 1.0, norms)
    Wn[:, zero] = 0.0
    _, R, piv = scipy.linalg.qr(Wn, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    r = int(np.count_nonzero(d > RANK_TOL * d[0]))
    base = np.sort(piv[:r])
    dependent = np.setdiff1d(np.arange(13 * n), base)
    K, *_ = np.linalg.lstsq(W[:, base], W[:, dependent], rcond=None)  # W_d = W_b K
    K[np.abs(K) < 1e-10] = 0.0
    return dataclasses.replace(empty, base=base, dependent=dependent, K=K)
