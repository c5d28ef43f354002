"""Compiled rigid-body dynamics of a fixed-base tree of 1-DOF joints: the nominal-model terms a
law needs at every sample, without one Python call per term.

For a Pinocchio model whose joints are all revolute or prismatic (axis along x, y, z or
unaligned: ``JointModelRX/RY/RZ/RevoluteUnaligned/PX/PY/PZ/PrismaticUnaligned``, nq = nv),
:func:`compile_model` reads the tree once into flat arrays (parents, joint kinds, axes, joint
placements, inertias, armature, gravity); the kernels then compute, for a state (q, q̇):

* M(q), the joint-space inertia matrix (CRBA, armature on the diagonal, both triangles),
* n(q, q̇) = C(q, q̇)q̇ + g(q) (RNEA with q̈ = 0; g(q) is n(q, 0)),
* Ṁ(q, q̇)χ for a vector χ: the derivative of M(q)χ along q̇, i.e. the forward-mode tangent of
  the gravity-free RNEA(q, 0, χ) in the direction q̇. Pinocchio's Coriolis matrix satisfies
  Ṁ = C + Cᵀ, so this is (C + Cᵀ)χ in O(n) instead of forming C (O(n²)).

and, for the true plant's stick–slip phase (:mod:`rptc_pin.plant.effects`), M(q) alone by
:func:`crba_local`, the CRBA in the joint frames (fewer rotations than the world-frame pass).

Everything else is expressed in the world frame with spatial vectors at the world origin, linear
part first (Pinocchio's ordering): a joint's motion subspace is S = (p × a, a) for a revolute
joint of world axis a through the point p and S = (a, 0) for a prismatic one; a body's inertia is
(m, h = m·c, I_O) with I_O its rotational inertia about the world origin, acting on a motion
(v, ω) as (m v − h × ω, h × v + I_O ω). In that frame Ṡ = v_i × S and
İ = v_i ×* I − I (v_i ×) with v_i the body's spatial velocity, and the composite inertias of
CRBA are plain sums. Derivation of the tangent pass: docs/performance.md ("compiled nominal
dynamics").

Numba, no fast-math (IEEE arithmetic in the written order). Models with other joints (free
flyer, spherical, planar, continuous joints with nq = 2, mimic joints, …) are not handled:
:func:`unsupported_reason` says why, and the caller keeps Pinocchio's own calls.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
from numba import njit

__all__ = [
    "RigidBodyModel",
    "compile_model",
    "unsupported_reason",
    "mass_matrix",
    "nonlinear_effects",
    "gravity",
    "mdot_times",
    "terms",
    "mdot_chi",
    "crba_local",
    "LOCAL_COLUMNS",
    "REAL_COLUMNS",
]

_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
_PRISMATIC = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")

# layout of a joint's row in RigidBodyModel.reals: axis in the joint frame (unit), the joint
# placement in its parent's frame (rotation row-major, translation), mass, centre of mass in the
# joint frame, rotational inertia about the centre of mass (row-major), armature
_AX, _PR, _PP, _MASS, _COM, _IC, _ARM, _NREAL = 0, 3, 12, 15, 16, 19, 28, 29
# layout of a joint's row in the workspace: world rotation (row-major) and origin of the joint
# frame, S, v, a (RNEA) and f (RNEA force, accumulated), the body inertia (m, h, I_O), the
# composite inertia (m, h, I_O), Ṡ, then the tangent pass: α, α̇, Φ, Φ̇ and a motion of scratch
_OR, _OP, _S, _V, _A, _F, _BI, _CI, _SD, _AL, _ALD, _PHI, _PHID, _TMP, _NWORK = (
    0, 9, 12, 18, 24, 30, 36, 49, 62, 68, 74, 80, 86, 92, 98,
)  # fmt: skip


@dataclasses.dataclass(frozen=True, eq=False)
class RigidBodyModel:
    """A Pinocchio model read into the flat arrays of the kernels (read-only).

    Attributes:
        ints: (N, 2) int64, per joint (in Pinocchio's order, parents first): the parent joint's
            row (−1: the fixed base), the kind (0 revolute, 1 prismatic). Joint i moves q[i].
        reals: (N, 29) float64, per joint the axis, placement, inertia and armature (layout in
            the module source).
        gravity: (3,) float64, the model's gravity [m/s²].
    """

    ints: np.ndarray
    reals: np.ndarray
    gravity: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints (= nq = nv)."""
        return int(self.ints.shape[0])

    def workspace(self) -> np.ndarray:
        """A fresh (N, 98) float64 scratch array for the kernels (one per thread of use)."""
        return np.zeros((self.n, _NWORK))


def unsupported_reason(model: pin.Model) -> str | None:
    """None when :func:`compile_model` handles ``model``, else one line saying why not."""
    for i in range(1, model.njoints):
        joint = model.joints[i]
        kind = joint.shortname()
        if kind not in _REVOLUTE + _PRISMATIC:
            return f"joint {model.names[i]!r} is a {kind} (only revolute and prismatic 1-DOF joints are compiled)"
        if joint.nq != 1 or joint.nv != 1 or joint.idx_q != i - 1 or joint.idx_v != i - 1:
            return f"joint {model.names[i]!r} is not a 1-DOF joint at index {i - 1}"
        if not model.parents[i] < i:
            return f"joint {model.names[i]!r} comes before its parent"
    if model.nq != model.nv or model.njoints - 1 != model.nv:
        return f"nq = {model.nq}, nv = {model.nv} for {model.njoints - 1} joints"
    return None


def compile_model(model: pin.Model) -> RigidBodyModel | None:
    """The kernels' arrays for ``model``, or None when :func:`unsupported_reason` gives a reason."""
    if unsupported_reason(model) is not None:
        return None
    N = model.nv
    ints = np.zeros((N, 2), dtype=np.int64)
    reals = np.zeros((N, _NREAL))
    for i in range(1, model.njoints):
        joint, row = model.joints[i], reals[i - 1]
        prismatic = joint.shortname() in _PRISMATIC
        jd = joint.createData()
        joint.calc(jd, np.zeros(1))
        S = np.asarray(jd.S, dtype=float).reshape(6)  # (linear, angular) in the joint frame
        axis = S[:3] if prismatic else S[3:]
        ints[i - 1] = (model.parents[i] - 1, int(prismatic))
        row[_AX : _AX + 3] = axis / np.linalg.norm(axis)
        placement, inertia = model.jointPlacements[i], model.inertias[i]
        row[_PR : _PR + 9] = np.asarray(placement.rotation, dtype=float).reshape(9)
        row[_PP : _PP + 3] = placement.translation
        row[_MASS] = inertia.mass
        row[_COM : _COM + 3] = inertia.lever
        row[_IC : _IC + 9] = np.asarray(inertia.inertia, dtype=float).reshape(9)
        row[_ARM] = model.armature[i - 1]
    g = np.array(model.gravity.linear, dtype=float)
    for a in (ints, reals, g):
        a.setflags(write=False)
    return RigidBodyModel(ints=ints, reals=reals, gravity=g)


def _evaluate(rb: RigidBodyModel, q, v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = rb.n
    q = np.ascontiguousarray(q, dtype=np.float64)
    v = np.ascontiguousarray(v, dtype=np.float64)
    if q.shape != (n,) or v.shape != (n,):
        raise ValueError(f"q and v must be ({n},) arrays, got {q.shape} and {v.shape}")
    W, M, nle = rb.workspace(), np.full((n, n), np.nan), np.empty(n)
    terms(q, v, rb.ints, rb.reals, rb.gravity, W, M, nle)
    return W, M, nle


def mass_matrix(rb: RigidBodyModel, q: np.ndarray) -> np.ndarray:
    """M(q), (n, n) [kg·m², kg], symmetric, armature included (what ``pin.crba`` gives, both triangles)."""
    return _evaluate(rb, q, np.zeros(rb.n))[1]


def nonlinear_effects(rb: RigidBodyModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """n(q, q̇) = C(q, q̇)q̇ + g(q), (n,) [N·m] (``pin.nonLinearEffects``)."""
    return _evaluate(rb, q, v)[2]


def gravity(rb: RigidBodyModel, q: np.ndarray) -> np.ndarray:
    """g(q), (n,) [N·m] (``pin.computeGeneralizedGravity``)."""
    return _evaluate(rb, q, np.zeros(rb.n))[2]


def mdot_times(rb: RigidBodyModel, q: np.ndarray, v: np.ndarray, chi: np.ndarray) -> np.ndarray:
    """Ṁ(q, q̇)χ, (n,) (= (C + Cᵀ)χ for Pinocchio's Coriolis matrix C)."""
    W = _evaluate(rb, q, v)[0]
    out = np.empty(rb.n)
    mdot_chi(np.ascontiguousarray(chi, dtype=np.float64), rb.ints, W, out)
    return out


# --- spatial algebra on rows of the workspace ---------------------------------------------------


@njit(cache=True)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def _motion_cross(w, iv, im, out, io) -> None:
    """out[io:io+6] = w[iv:iv+6] × w[im:im+6] (motion × motion): (ω×m + v×μ, ω×μ)."""
    vx, vy, vz, ox, oy, oz = w[iv], w[iv + 1], w[iv + 2], w[iv + 3], w[iv + 4], w[iv + 5]
    mx, my, mz, ux, uy, uz = w[im], w[im + 1], w[im + 2], w[im + 3], w[im + 4], w[im + 5]
    a0, a1, a2 = _cross(ox, oy, oz, mx, my, mz)
    b0, b1, b2 = _cross(vx, vy, vz, ux, uy, uz)
    c0, c1, c2 = _cross(ox, oy, oz, ux, uy, uz)
    out[io], out[io + 1], out[io + 2] = a0 + b0, a1 + b1, a2 + b2
    out[io + 3], out[io + 4], out[io + 5] = c0, c1, c2


@njit(cache=True)
def _inertia_apply(w, ii, m, im, out, io, add: bool) -> None:
    """out[io:io+6] (+)= I·m with I = (mass, h, I_O) at w[ii:ii+13] and the motion at m[im:im+6]."""
    mass = w[ii]
    hx, hy, hz = w[ii + 1], w[ii + 2], w[ii + 3]
    vx, vy, vz, ox, oy, oz = m[im], m[im + 1], m[im + 2], m[im + 3], m[im + 4], m[im + 5]
    c0, c1, c2 = _cross(hx, hy, hz, ox, oy, oz)
    d0, d1, d2 = _cross(hx, hy, hz, vx, vy, vz)
    r = ii + 4
    f0, f1, f2 = mass * vx - c0, mass * vy - c1, mass * vz - c2
    n0 = d0 + (w[r] * ox + w[r + 1] * oy + w[r + 2] * oz)
    n1 = d1 + (w[r + 3] * ox + w[r + 4] * oy + w[r + 5] * oz)
    n2 = d2 + (w[r + 6] * ox + w[r + 7] * oy + w[r + 8] * oz)
    if add:
        out[io] += f0
        out[io + 1] += f1
        out[io + 2] += f2
        out[io + 3] += n0
        out[io + 4] += n1
        out[io + 5] += n2
    else:
        out[io], out[io + 1], out[io + 2], out[io + 3], out[io + 4], out[io + 5] = f0, f1, f2, n0, n1, n2


@njit(cache=True)
def _force_cross_add(w, iv, jf, out, io) -> None:
    """out[io:io+6] += w[iv:iv+6] ×* w[jf:jf+6] (motion ×* force): (ω×f, ω×n + v×f)."""
    vx, vy, vz, ox, oy, oz = w[iv], w[iv + 1], w[iv + 2], w[iv + 3], w[iv + 4], w[iv + 5]
    fx, fy, fz, nx, ny, nz = w[jf], w[jf + 1], w[jf + 2], w[jf + 3], w[jf + 4], w[jf + 5]
    a0, a1, a2 = _cross(ox, oy, oz, fx, fy, fz)
    b0, b1, b2 = _cross(ox, oy, oz, nx, ny, nz)
    c0, c1, c2 = _cross(vx, vy, vz, fx, fy, fz)
    out[io] += a0
    out[io + 1] += a1
    out[io + 2] += a2
    out[io + 3] += b0 + c0
    out[io + 4] += b1 + c1
    out[io + 5] += b2 + c2


@njit(cache=True)
def _dot6(a, ia, b, ib) -> float:
    return (
        a[ia] * b[ib] + a[ia + 1] * b[ib + 1] + a[ia + 2] * b[ib + 2]
        + a[ia + 3] * b[ib + 3] + a[ia + 4] * b[ib + 4] + a[ia + 5] * b[ib + 5]
    )  # fmt: skip


# --- the kernels ----------------------------------------------------------------------------------


@njit(cache=True)
def terms(q, v, ints, reals, grav, W, M, nle) -> None:
    """Kinematics, M(q) (CRBA, both triangles, armature included) into M (n, n) and
    n(q, q̇) = C q̇ + g (RNEA, q̈ = 0) into nle (n,) [N·m]; leaves in W what :func:`mdot_chi` needs
    for the same (q, q̇)."""
    N = ints.shape[0]
    for i in range(N):
        p, kind, F, w = ints[i, 0], ints[i, 1], reals[i], W[i]
        # joint frame in the world: oM_i = oM_p · placement · joint(q_i)
        qi = q[i]
        ax, ay, az = F[_AX], F[_AX + 1], F[_AX + 2]
        if kind == 0:  # rotation about the axis by q_i (Rodrigues)
            s, c = math.sin(qi), math.cos(qi)
            t = 1.0 - c
            j00, j01, j02 = c + t * ax * ax, t * ax * ay - s * az, t * ax * az + s * ay
            j10, j11, j12 = t * ax * ay + s * az, c + t * ay * ay, t * ay * az - s * ax
            j20, j21, j22 = t * ax * az - s * ay, t * ay * az + s * ax, c + t * az * az
            tx, ty, tz = 0.0, 0.0, 0.0
        else:
            j00, j01, j02, j10, j11, j12, j20, j21, j22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
            tx, ty, tz = ax * qi, ay * qi, az * qi
        # R_l = placement rotation · joint rotation, p_l = placement translation + placement rotation · t
        P = F[_PR : _PR + 9]
        l00 = P[0] * j00 + P[1] * j10 + P[2] * j20
        l01 = P[0] * j01 + P[1] * j11 + P[2] * j21
        l02 = P[0] * j02 + P[1] * j12 + P[2] * j22
        l10 = P[3] * j00 + P[4] * j10 + P[5] * j20
        l11 = P[3] * j01 + P[4] * j11 + P[5] * j21
        l12 = P[3] * j02 + P[4] * j12 + P[5] * j22
        l20 = P[6] * j00 + P[7] * j10 + P[8] * j20
        l21 = P[6] * j01 + P[7] * j11 + P[8] * j21
        l22 = P[6] * j02 + P[7] * j12 + P[8] * j22
        px = F[_PP] + (P[0] * tx + P[1] * ty + P[2] * tz)
        py = F[_PP + 1] + (P[3] * tx + P[4] * ty + P[5] * tz)
        pz = F[_PP + 2] + (P[6] * tx + P[7] * ty + P[8] * tz)
        if p < 0:
            w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8] = l00, l01, l02, l10, l11, l12, l20, l21, l22
            w[9], w[10], w[11] = px, py, pz
        else:
            o = W[p]
            for r in range(3):
                a0, a1, a2 = o[3 * r], o[3 * r + 1], o[3 * r + 2]
                w[3 * r] = a0 * l00 + a1 * l10 + a2 * l20
                w[3 * r + 1] = a0 * l01 + a1 * l11 + a2 * l21
                w[3 * r + 2] = a0 * l02 + a1 * l12 + a2 * l22
                w[_OP + r] = o[_OP + r] + (a0 * px + a1 * py + a2 * pz)
        R = w  # world rotation in w[0:9]
        ox, oy, oz = w[_OP], w[_OP + 1], w[_OP + 2]
        # world axis and motion subspace S
        wx = R[0] * ax + R[1] * ay + R[2] * az
        wy = R[3] * ax + R[4] * ay + R[5] * az
        wz = R[6] * ax + R[7] * ay + R[8] * az
        if kind == 0:
            s0, s1, s2 = _cross(ox, oy, oz, wx, wy, wz)
            w[_S], w[_S + 1], w[_S + 2], w[_S + 3], w[_S + 4], w[_S + 5] = s0, s1, s2, wx, wy, wz
        else:
            w[_S], w[_S + 1], w[_S + 2], w[_S + 3], w[_S + 4], w[_S + 5] = wx, wy, wz, 0.0, 0.0, 0.0
        # body inertia in the world: c = o + R·lever, I_O = R I_c Rᵀ + m(|c|² 1 − c cᵀ)
        m = F[_MASS]
        lx, ly, lz = F[_COM], F[_COM + 1], F[_COM + 2]
        cx = ox + (R[0] * lx + R[1] * ly + R[2] * lz)
        cy = oy + (R[3] * lx + R[4] * ly + R[5] * lz)
        cz = oz + (R[6] * lx + R[7] * ly + R[8] * lz)
        b = _BI
        w[b], w[b + 1], w[b + 2], w[b + 3] = m, m * cx, m * cy, m * cz
        Ic = F[_IC : _IC + 9]
        cc = cx * cx + cy * cy + cz * cz
        cvec = (cx, cy, cz)
        for r in range(3):  # (R I_c)_r, then (R I_c Rᵀ)_rs
            t0 = R[3 * r] * Ic[0] + R[3 * r + 1] * Ic[3] + R[3 * r + 2] * Ic[6]
            t1 = R[3 * r] * Ic[1] + R[3 * r + 1] * Ic[4] + R[3 * r + 2] * Ic[7]
            t2 = R[3 * r] * Ic[2] + R[3 * r + 1] * Ic[5] + R[3 * r + 2] * Ic[8]
            for s_ in range(3):
                val = t0 * R[3 * s_] + t1 * R[3 * s_ + 1] + t2 * R[3 * s_ + 2] - m * (cvec[r] * cvec[s_])
                if r == s_:
                    val += m * cc
                w[b + 4 + 3 * r + s_] = val
        for k in range(13):  # the composite inertia starts as the body's own
            w[_CI + k] = w[_BI + k]
        # velocity v_i = v_p + S q̇_i, acceleration (q̈ = 0) a_i = a_p + v_i × S q̇_i, a_base = (−g, 0)
        vi = v[i]
        for k in range(6):
            w[_SD + k] = w[_S + k] * vi  # S q̇_i, for now
            base_v = 0.0 if p < 0 else W[p, _V + k]
            w[_V + k] = base_v + w[_SD + k]
        _motion_cross(w, _V, _SD, w, _A)
        for k in range(6):
            if p < 0:
                w[_A + k] += -grav[k] if k < 3 else 0.0
            else:
                w[_A + k] += W[p, _A + k]
        _motion_cross(w, _V, _S, w, _SD)  # Ṡ = v_i × S, kept for mdot_chi
        # f_i = I a_i + v_i ×* (I v_i); the momentum I v_i in the α slot for a moment
        _inertia_apply(w, _BI, w, _A, w, _F, False)
        _inertia_apply(w, _BI, w, _V, w, _AL, False)
        _force_cross_add(w, _V, _AL, w, _F)
    # backward: n_i = S·f_i, f_p += f_i; composite inertias and CRBA (M_ij = 0 unless one of
    # i, j is an ancestor of the other: a branching tree)
    for i in range(N):
        for j in range(N):
            M[i, j] = 0.0
    for i in range(N - 1, -1, -1):
        p, w = ints[i, 0], W[i]
        nle[i] = _dot6(w, _S, w, _F)
        _inertia_apply(w, _CI, w, _S, w, _AL, False)  # F_i = Ic_i S_i
        M[i, i] = _dot6(w, _S, w, _AL) + reals[i, _ARM]
        j = p
        while j >= 0:
            M[i, j] = M[j, i] = _dot6(W[j], _S, w, _AL)
            j = ints[j, 0]
        if p >= 0:
            o = W[p]
            for k in range(6):
                o[_F + k] += w[_F + k]
            for k in range(13):
                o[_CI + k] += w[_CI + k]


@njit(cache=True)
def mdot_chi(chi, ints, W, out) -> None:
    """out (n,) = Ṁ(q, q̇)χ for the (q, q̇) of the last :func:`terms` call on W: the tangent
    along q̇ of M(q)χ = RNEA(q, 0, χ) without gravity (α_i = α_p + S_i χ_i, Φ_i = I_i α_i summed
    over the subtree, (Mχ)_i = S_i·Φ_i), with Ṡ_i = v_i × S_i and İ_i = v_i ×* I_i − I_i (v_i ×)."""
    N = ints.shape[0]
    for i in range(N):
        p, w = ints[i, 0], W[i]
        x = chi[i]
        for k in range(6):
            al = w[_S + k] * x
            ald = w[_SD + k] * x
            if p >= 0:
                al += W[p, _AL + k]
                ald += W[p, _ALD + k]
            w[_AL + k], w[_ALD + k] = al, ald
        # Φ_i = I α_i;  Φ̇_i = v_i ×* (I α_i) + I (α̇_i − v_i × α_i)
        _motion_cross(w, _V, _AL, w, _TMP)
        for k in range(6):
            w[_TMP + k] = w[_ALD + k] - w[_TMP + k]
        _inertia_apply(w, _BI, w, _AL, w, _PHI, False)
        _inertia_apply(w, _BI, w, _TMP, w, _PHID, False)
        _force_cross_add(w, _V, _PHI, w, _PHID)
    for i in range(N - 1, -1, -1):
        p, w = ints[i, 0], W[i]
        out[i] = _dot6(w, _SD, w, _PHI) + _dot6(w, _S, w, _PHID)
        if p >= 0:
            o = W[p]
            for k in range(6):
                o[_PHI + k] += w[_PHI + k]
                o[_PHID + k] += w[_PHID + k]


# --- M(q) alone, in the joint frames (the true plant's stick phase: rptc_pin.plant.effects) --------

#: columns of a joint's row in the scratch of :func:`crba_local`: the rotation E (row-major) and
#: translation t of the joint frame in its parent's (liMi), then the composite inertia in the joint
#: frame: mass, h = m·c, I_O about the frame origin (xx, xy, xz, yy, yz, zz)
_LE, _LT, _LM, _LH, _LI, _NLOCAL = 0, 9, 12, 13, 16, 22
LOCAL_COLUMNS = _NLOCAL  # the scratch width of crba_local
REAL_COLUMNS = _NREAL  # the width of RigidBodyModel.reals


@njit(cache=True)
def crba_local(q, ints, reals, Z, M) -> None:
    """M(q) (both triangles, armature included) into M (n, n) by the composite-rigid-body
    algorithm in the joint frames (Featherstone's CRBA, as Pinocchio's ``crba``): one pass down
    for each joint's placement in its parent's frame, one pass up that carries the composite
    inertias (m, h, I_O) and each column's force to the root. Z: (n, :data:`LOCAL_COLUMNS`) scratch.
    The forward pass of :func:`terms` (world frame) is not needed for M alone; this one rotates
    fewer inertias and no motion subspaces. Every array is indexed by (row, column) directly:
    numba's row views and slices cost as much as this kernel's arithmetic."""
    N = ints.shape[0]
    for i in range(N):  # M_ij = 0 unless one of i, j is an ancestor of the other (a branching tree)
        for j in range(N):
            M[i, j] = 0.0
    for i in range(N):
        qi = q[i]
        ax, ay, az = reals[i, _AX], reals[i, _AX + 1], reals[i, _AX + 2]
        p00, p01, p02 = reals[i, _PR], reals[i, _PR + 1], reals[i, _PR + 2]
        p10, p11, p12 = reals[i, _PR + 3], reals[i, _PR + 4], reals[i, _PR + 5]
        p20, p21, p22 = reals[i, _PR + 6], reals[i, _PR + 7], reals[i, _PR + 8]
        tx, ty, tz = reals[i, _PP], reals[i, _PP + 1], reals[i, _PP + 2]
        if ints[i, 1] == 0:  # E = R_placement · R(axis, q_i) (Rodrigues), t = the placement's translation
            s, c = math.sin(qi), math.cos(qi)
            u = 1.0 - c
            j00, j01, j02 = c + u * ax * ax, u * ax * ay - s * az, u * ax * az + s * ay
            j10, j11, j12 = u * ax * ay + s * az, c + u * ay * ay, u * ay * az - s * ax
            j20, j21, j22 = u * ax * az - s * ay, u * ay * az + s * ax, c + u * az * az
            Z[i, _LE] = p00 * j00 + p01 * j10 + p02 * j20
            Z[i, _LE + 1] = p00 * j01 + p01 * j11 + p02 * j21
            Z[i, _LE + 2] = p00 * j02 + p01 * j12 + p02 * j22
            Z[i, _LE + 3] = p10 * j00 + p11 * j10 + p12 * j20
            Z[i, _LE + 4] = p10 * j01 + p11 * j11 + p12 * j21
            Z[i, _LE + 5] = p10 * j02 + p11 * j12 + p12 * j22
            Z[i, _LE + 6] = p20 * j00 + p21 * j10 + p22 * j20
            Z[i, _LE + 7] = p20 * j01 + p21 * j11 + p22 * j21
            Z[i, _LE + 8] = p20 * j02 + p21 * j12 + p22 * j22
            Z[i, _LT], Z[i, _LT + 1], Z[i, _LT + 2] = tx, ty, tz
        else:  # E = R_placement, t = translation + R_placement · axis q_i
            Z[i, _LE], Z[i, _LE + 1], Z[i, _LE + 2] = p00, p01, p02
            Z[i, _LE + 3], Z[i, _LE + 4], Z[i, _LE + 5] = p10, p11, p12
            Z[i, _LE + 6], Z[i, _LE + 7], Z[i, _LE + 8] = p20, p21, p22
            Z[i, _LT] = tx + (p00 * ax + p01 * ay + p02 * az) * qi
            Z[i, _LT + 1] = ty + (p10 * ax + p11 * ay + p12 * az) * qi
            Z[i, _LT + 2] = tz + (p20 * ax + p21 * ay + p22 * az) * qi
        # the body's own inertia in its joint frame: I_O = I_c + m(|c|² 1 − c cᵀ)
        m = reals[i, _MASS]
        cx, cy, cz = reals[i, _COM], reals[i, _COM + 1], reals[i, _COM + 2]
        Z[i, _LM], Z[i, _LH], Z[i, _LH + 1], Z[i, _LH + 2] = m, m * cx, m * cy, m * cz
        Z[i, _LI] = reals[i, _IC] + m * (cy * cy + cz * cz)
        Z[i, _LI + 1] = reals[i, _IC + 1] - m * cx * cy
        Z[i, _LI + 2] = reals[i, _IC + 2] - m * cx * cz
        Z[i, _LI + 3] = reals[i, _IC + 4] + m * (cx * cx + cz * cz)
        Z[i, _LI + 4] = reals[i, _IC + 5] - m * cy * cz
        Z[i, _LI + 5] = reals[i, _IC + 8] + m * (cx * cx + cy * cy)
    for i in range(N - 1, -1, -1):
        ax, ay, az = reals[i, _AX], reals[i, _AX + 1], reals[i, _AX + 2]
        m, hx, hy, hz = Z[i, _LM], Z[i, _LH], Z[i, _LH + 1], Z[i, _LH + 2]
        ixx, ixy, ixz = Z[i, _LI], Z[i, _LI + 1], Z[i, _LI + 2]
        iyy, iyz, izz = Z[i, _LI + 3], Z[i, _LI + 4], Z[i, _LI + 5]
        # the column's force F = Ic S in this frame: revolute (a × h, I_O a), prismatic (m a, h × a)
        if ints[i, 1] == 0:
            fx, fy, fz = ay * hz - az * hy, az * hx - ax * hz, ax * hy - ay * hx
            nx = ixx * ax + ixy * ay + ixz * az
            ny = ixy * ax + iyy * ay + iyz * az
            nz = ixz * ax + iyz * ay + izz * az
            M[i, i] = ax * nx + ay * ny + az * nz + reals[i, _ARM]
        else:
            fx, fy, fz = m * ax, m * ay, m * az
            nx, ny, nz = hy * az - hz * ay, hz * ax - hx * az, hx * ay - hy * ax
            M[i, i] = m * (ax * ax + ay * ay + az * az) + reals[i, _ARM]
        # up the chain: the force in each ancestor's frame, f' = E f, n' = E n + t × f'
        j, k = i, ints[i, 0]
        while k >= 0:
            e0, e1, e2 = Z[j, _LE], Z[j, _LE + 1], Z[j, _LE + 2]
            e3, e4, e5 = Z[j, _LE + 3], Z[j, _LE + 4], Z[j, _LE + 5]
            e6, e7, e8 = Z[j, _LE + 6], Z[j, _LE + 7], Z[j, _LE + 8]
            t0, t1, t2 = Z[j, _LT], Z[j, _LT + 1], Z[j, _LT + 2]
            gx = e0 * fx + e1 * fy + e2 * fz
            gy = e3 * fx + e4 * fy + e5 * fz
            gz = e6 * fx + e7 * fy + e8 * fz
            mx = e0 * nx + e1 * ny + e2 * nz + (t1 * gz - t2 * gy)
            my = e3 * nx + e4 * ny + e5 * nz + (t2 * gx - t0 * gz)
            mz = e6 * nx + e7 * ny + e8 * nz + (t0 * gy - t1 * gx)
            fx, fy, fz, nx, ny, nz = gx, gy, gz, mx, my, mz
            bx, by, bz = reals[k, _AX], reals[k, _AX + 1], reals[k, _AX + 2]
            x = (bx * nx + by * ny + bz * nz) if ints[k, 1] == 0 else (bx * fx + by * fy + bz * fz)
            M[i, k] = x
            M[k, i] = x
            j, k = k, ints[k, 0]
        p = ints[i, 0]
        if p >= 0:  # the composite inertia into the parent's frame: rotate by E, shift by t
            e0, e1, e2 = Z[i, _LE], Z[i, _LE + 1], Z[i, _LE + 2]
            e3, e4, e5 = Z[i, _LE + 3], Z[i, _LE + 4], Z[i, _LE + 5]
            e6, e7, e8 = Z[i, _LE + 6], Z[i, _LE + 7], Z[i, _LE + 8]
            tx, ty, tz = Z[i, _LT], Z[i, _LT + 1], Z[i, _LT + 2]
            # A = E I (I symmetric), then R = A Eᵀ (its upper triangle)
            a00 = e0 * ixx + e1 * ixy + e2 * ixz
            a01 = e0 * ixy + e1 * iyy + e2 * iyz
            a02 = e0 * ixz + e1 * iyz + e2 * izz
            a10 = e3 * ixx + e4 * ixy + e5 * ixz
            a11 = e3 * ixy + e4 * iyy + e5 * iyz
            a12 = e3 * ixz + e4 * iyz + e5 * izz
            a20 = e6 * ixx + e7 * ixy + e8 * ixz
            a21 = e6 * ixy + e7 * iyy + e8 * iyz
            a22 = e6 * ixz + e7 * iyz + e8 * izz
            r00 = a00 * e0 + a01 * e1 + a02 * e2
            r01 = a00 * e3 + a01 * e4 + a02 * e5
            r02 = a00 * e6 + a01 * e7 + a02 * e8
            r11 = a10 * e3 + a11 * e4 + a12 * e5
            r12 = a10 * e6 + a11 * e7 + a12 * e8
            r22 = a20 * e6 + a21 * e7 + a22 * e8
            ex = e0 * hx + e1 * hy + e2 * hz
            ey = e3 * hx + e4 * hy + e5 * hz
            ez = e6 * hx + e7 * hy + e8 * hz
            # I' = R + (2 h·t + m|t|²) 1 − (h tᵀ + t hᵀ + m t tᵀ), h' = E h + m t (h: the rotated one)
            d = 2.0 * (ex * tx + ey * ty + ez * tz) + m * (tx * tx + ty * ty + tz * tz)
            Z[p, _LM] += m
            Z[p, _LH] += ex + m * tx
            Z[p, _LH + 1] += ey + m * ty
            Z[p, _LH + 2] += ez + m * tz
            Z[p, _LI] += r00 + d - (2.0 * ex * tx + m * tx * tx)
            Z[p, _LI + 1] += r01 - (ex * ty + tx * ey + m * tx * ty)
            Z[p, _LI + 2] += r02 - (ex * tz + tx * ez + m * tx * tz)
            Z[p, _LI + 3] += r11 + d - (2.0 * ey * ty + m * ty * ty)
            Z[p, _LI + 4] += r12 - (ey * tz + ty * ez + m * ty * tz)
            Z[p, _LI + 5] += r22 + d - (2.0 * ez * tz + m * tz * tz)
