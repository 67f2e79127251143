"""Serial-chain kinematics extracted from a Pinocchio model, compiled with numba.

:func:`extract_chain` reads joint placements, axes, limits and frame placements from a
(reduced) Pinocchio model, so no robot's kinematics is written by hand. The compiled
kernels (``_fk``, ``_frame_pose``, ``_point_jacobian``) are private and pure; the public
functions check shapes and call them. ``tests/test_kinematics.py`` checks the compiled FK
against ``pinocchio.framesForwardKinematics`` to 1e-9.

Frames: every pose is expressed in the body ground frame B (the URDF root translated by
``-body_height`` along z). Joint i's frame is ``oMi`` of Pinocchio, composed with the
constant transform B <- root.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
import pinocchio as pin

from reachmap._rows import run_rows
from reachmap.errors import FrameNotFound, InputError, RobotModelError
from reachmap.runtime import configure

REVOLUTE, PRISMATIC = 0, 1
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class Frame:
    """A frame rigidly attached to a joint of the chain."""

    name: str
    joint: int  # index of the parent joint in the chain (-1: fixed to the root)
    rot: np.ndarray  # rotation of the frame in its parent joint frame, (3, 3)
    pos: np.ndarray  # position of the frame in its parent joint frame [m], (3,)


@dataclass(frozen=True)
class Chain:
    """Kinematic tree of the arm as flat arrays (joints ordered parents first)."""

    joint_names: tuple[str, ...]
    parent: np.ndarray  # parent joint index, -1 for the root, (nj,) int64
    rot: np.ndarray  # joint placement rotation in the parent joint frame, (nj, 3, 3)
    pos: np.ndarray  # joint placement translation in the parent joint frame [m], (nj, 3)
    axis: np.ndarray  # unit joint axis in the joint frame, (nj, 3)
    jtype: np.ndarray  # REVOLUTE or PRISMATIC, (nj,) int64
    lower: np.ndarray  # lower joint limit [rad or m], (nj,)
    upper: np.ndarray  # upper joint limit [rad or m], (nj,)
    base_rot: np.ndarray  # rotation of the root in B, (3, 3)
    base_pos: np.ndarray  # position of the root in B [m], (3,)
    support: np.ndarray  # support[j, k]: joint k moves joint j's frame, (nj, nj) bool

    @property
    def nq(self) -> int:
        """Number of joints."""
        return len(self.joint_names)


def extract_chain(model: pin.Model, body_height: float) -> Chain:
    """Flatten a Pinocchio model whose joints are all 1-DoF revolute or prismatic.

    Args:
        model: Pinocchio model (locked joints already removed, e.g. by buildReducedModel).
        body_height: height of the model's root above the ground [m].
    """
    nj = model.njoints - 1
    if nj < 1:
        raise RobotModelError("the model has no movable joint")
    parent = np.zeros(nj, dtype=np.int64)
    rot = np.zeros((nj, 3, 3))
    pos = np.zeros((nj, 3))
    axis = np.zeros((nj, 3))
    jtype = np.zeros(nj, dtype=np.int64)
    for i in range(1, model.njoints):
        j = model.joints[i]
        short = j.shortname()
        if j.nq != 1 or j.nv != 1:
            raise RobotModelError(
                f"joint {model.names[i]!r} ({short}) is not a 1-DoF joint; lock it in the TOML "
                "(locked_joints) or use a revolute/prismatic joint"
            )
        if short.startswith("JointModelR") and short[-1] in _AXES and "Unaligned" not in short:
            axis[i - 1] = _AXES[short[-1]]
            jtype[i - 1] = REVOLUTE
        elif short.startswith("JointModelP") and short[-1] in _AXES and "Unaligned" not in short:
            axis[i - 1] = _AXES[short[-1]]
            jtype[i - 1] = PRISMATIC
        elif short == "JointModelRevoluteUnaligned":
            axis[i - 1] = np.asarray(j.extract().axis, dtype=float)
            jtype[i - 1] = REVOLUTE
        elif short == "JointModelPrismaticUnaligned":
            axis[i - 1] = np.asarray(j.extract().axis, dtype=float)
            jtype[i - 1] = PRISMATIC
        else:
            raise RobotModelError(f"joint {model.names[i]!r} has unsupported type {short}")
        parent[i - 1] = model.parents[i] - 1
        M = model.jointPlacements[i]
        rot[i - 1] = M.rotation
        pos[i - 1] = M.translation
    support = np.zeros((nj, nj), dtype=np.bool_)
    for i in range(nj):
        k = i
        while k >= 0:
            support[i, k] = True
            k = parent[k]
    return Chain(
        joint_names=tuple(model.names[1:]), parent=parent, rot=rot, pos=pos, axis=axis,
        jtype=jtype, lower=np.array(model.lowerPositionLimit, dtype=float),
        upper=np.array(model.upperPositionLimit, dtype=float), base_rot=np.eye(3),
        base_pos=np.array([0.0, 0.0, float(body_height)]), support=support,
    )


def extract_frame(model: pin.Model, name: str) -> Frame:
    """A named frame of the model as a :class:`Frame` of the chain.

    Raises :class:`FrameNotFound` listing the model's frames when ``name`` is unknown.
    """
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if not ids:
        raise FrameNotFound(name, [f.name for f in model.frames])
    # prefer a BODY or FIXED_JOINT frame over a JOINT frame of the same name
    f = model.frames[ids[-1]]
    return Frame(name=name, joint=int(f.parentJoint) - 1, rot=np.array(f.placement.rotation),
                 pos=np.array(f.placement.translation))


@nb.njit(cache=True, inline="always")
def _axis_rot(a: np.ndarray, t: float) -> np.ndarray:
    """Rotation by angle t [rad] about unit axis a (Rodrigues), (3, 3)."""
    c, s = np.cos(t), np.sin(t)
    v = 1.0 - c
    x, y, z = a[0], a[1], a[2]
    R = np.empty((3, 3))
    R[0, 0] = c + x * x * v
    R[0, 1] = x * y * v - z * s
    R[0, 2] = x * z * v + y * s
    R[1, 0] = y * x * v + z * s
    R[1, 1] = c + y * y * v
    R[1, 2] = y * z * v - x * s
    R[2, 0] = z * x * v - y * s
    R[2, 1] = z * y * v + x * s
    R[2, 2] = c + z * z * v
    return R


@nb.njit(cache=True, inline="always")
def _mm3(A, B, out):
    """out = A @ B for 3x3 matrices (no BLAS call, no allocation)."""
    for r in range(3):
        a0, a1, a2 = A[r, 0], A[r, 1], A[r, 2]
        for c in range(3):
            out[r, c] = a0 * B[0, c] + a1 * B[1, c] + a2 * B[2, c]


@nb.njit(cache=True, inline="always")
def _mv3(A, v, out):
    """out = A @ v for a 3x3 matrix and a 3-vector."""
    for r in range(3):
        out[r] = A[r, 0] * v[0] + A[r, 1] * v[1] + A[r, 2] * v[2]


@nb.njit(cache=True)
def _fk(q, parent, rot, pos, axis, jtype, base_rot, base_pos, oR, op, start=0):
    """Joint frames in B for configuration q; writes oR (nj,3,3) and op (nj,3).

    With ``start`` > 0 only the frames from joint ``start`` on are computed: the caller
    guarantees that oR, op hold the frames before it for the same q[:start] (frames
    depend only on joints of lower index). Scalar code without temporaries (no
    allocation, no array views: this runs once per solver evaluation); the arithmetic is
    that of ``_mm3``/``_mv3``/``_axis_rot``, term by term in the same order, so the
    results are bitwise those of the matrix form.
    """
    nj = q.shape[0]
    a00 = a01 = a02 = a10 = a11 = a12 = a20 = a21 = a22 = 0.0
    for i in range(start, nj):
        k = parent[i]
        qi = q[i]
        revolute = jtype[i] == 0
        if revolute:  # Rodrigues, as _axis_rot
            x, y, z = axis[i, 0], axis[i, 1], axis[i, 2]
            c, sn = np.cos(qi), np.sin(qi)
            v = 1.0 - c
            a00 = c + x * x * v
            a01 = x * y * v - z * sn
            a02 = x * z * v + y * sn
            a10 = y * x * v + z * sn
            a11 = c + y * y * v
            a12 = y * z * v - x * sn
            a20 = z * x * v - y * sn
            a21 = z * y * v + x * sn
            a22 = c + z * z * v
        for r in range(3):
            if k < 0:
                p0, p1, p2, pr = base_rot[r, 0], base_rot[r, 1], base_rot[r, 2], base_pos[r]
            else:
                p0, p1, p2, pr = oR[k, r, 0], oR[k, r, 1], oR[k, r, 2], op[k, r]
            # row r of Rm = Rp @ rot[i] and of v = Rp @ pos[i]
            m0 = p0 * rot[i, 0, 0] + p1 * rot[i, 1, 0] + p2 * rot[i, 2, 0]
            m1 = p0 * rot[i, 0, 1] + p1 * rot[i, 1, 1] + p2 * rot[i, 2, 1]
            m2 = p0 * rot[i, 0, 2] + p1 * rot[i, 1, 2] + p2 * rot[i, 2, 2]
            vr = p0 * pos[i, 0] + p1 * pos[i, 1] + p2 * pos[i, 2]
            if revolute:
                oR[i, r, 0] = m0 * a00 + m1 * a10 + m2 * a20
                oR[i, r, 1] = m0 * a01 + m1 * a11 + m2 * a21
                oR[i, r, 2] = m0 * a02 + m1 * a12 + m2 * a22
                op[i, r] = pr + vr
            else:
                oR[i, r, 0] = m0
                oR[i, r, 1] = m1
                oR[i, r, 2] = m2
                op[i, r] = pr + vr + qi * (m0 * axis[i, 0] + m1 * axis[i, 1]
                                           + m2 * axis[i, 2])


@nb.njit(cache=True, inline="always")
def _frame_pose(oR, op, base_rot, base_pos, fj, fR, fp):
    """Pose (R (3,3), p (3,)) in B of a frame on joint fj (-1: root)."""
    R = np.empty((3, 3))
    p = np.empty(3)
    _frame_pose_into(oR, op, base_rot, base_pos, fj, fR, fp, R, p)
    return R, p


@nb.njit(cache=True, inline="always")
def _frame_pose_into(oR, op, base_rot, base_pos, fj, fR, fp, R, p):
    """:func:`_frame_pose` written into R (3, 3) and p (3,) (no allocation; the same
    arithmetic as R = Rj fR, p = Rj fp + pj)."""
    for r in range(3):
        if fj < 0:
            j0, j1, j2, pr = base_rot[r, 0], base_rot[r, 1], base_rot[r, 2], base_pos[r]
        else:
            j0, j1, j2, pr = oR[fj, r, 0], oR[fj, r, 1], oR[fj, r, 2], op[fj, r]
        for c in range(3):
            R[r, c] = j0 * fR[0, c] + j1 * fR[1, c] + j2 * fR[2, c]
        p[r] = (j0 * fp[0] + j1 * fp[1] + j2 * fp[2]) + pr


@nb.njit(cache=True)
def _point_jacobian(oR, op, axis, jtype, support, fj, point, J):
    """Linear (rows 0-2) and angular (rows 3-5) Jacobian in B of a point on joint fj's body.

    Writes J (6, nj); columns of joints that do not move the point are zero.
    """
    nj = oR.shape[0]
    for k in range(nj):
        for r in range(6):
            J[r, k] = 0.0
        if fj < 0 or not support[fj, k]:
            continue
        w = np.empty(3)
        _mv3(oR[k], axis[k], w)
        if jtype[k] == 0:
            d = point - op[k]
            J[0, k] = w[1] * d[2] - w[2] * d[1]
            J[1, k] = w[2] * d[0] - w[0] * d[2]
            J[2, k] = w[0] * d[1] - w[1] * d[0]
            J[3, k] = w[0]
            J[4, k] = w[1]
            J[5, k] = w[2]
        else:
            J[0, k] = w[0]
            J[1, k] = w[1]
            J[2, k] = w[2]


@nb.njit(cache=True, nogil=True)
def _fk_batch(first, step, Q, parent, rot, pos, axis, jtype, base_rot, base_pos, fj, fR, fp,
              outT):
    """Poses outT[s] (4, 4) of the frame (fj, fR, fp) for the configurations Q[s],
    s = first, first + step, ..."""
    nj = Q.shape[1]
    for s in range(first, Q.shape[0], step):
        oR = np.empty((nj, 3, 3))
        op = np.empty((nj, 3))
        _fk(Q[s], parent, rot, pos, axis, jtype, base_rot, base_pos, oR, op)
        R, p = _frame_pose(oR, op, base_rot, base_pos, fj, fR, fp)
        for i in range(3):  # (loops: no slice assignment, see reachmap._arraycopy)
            for k in range(3):
                outT[s, i, k] = R[i, k]
            outT[s, i, 3] = p[i]
            outT[s, 3, i] = 0.0
        outT[s, 3, 3] = 1.0


def chain_args(chain: Chain) -> tuple:
    """The chain's arrays in the order the kernels take them."""
    return (chain.parent, chain.rot, chain.pos, chain.axis, chain.jtype, chain.base_rot,
            chain.base_pos)


def fk_batch(chain: Chain, frame: Frame, Q: np.ndarray) -> np.ndarray:
    """Poses in B of ``frame`` for a batch of configurations.

    Args:
        chain: the arm chain.
        frame: a frame of the chain (see :func:`extract_frame`).
        Q: configurations [rad], shape (n, nq) or (nq,).

    Returns:
        Homogeneous transforms, shape (n, 4, 4) (or (4, 4) for a single configuration).

    Raises:
        InputError: when Q is not (n, nq) or (nq,) numbers.
    """
    configure()
    try:
        Q = np.asarray(Q, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InputError(f"Q must be numbers, shape (n, {chain.nq}): {err}") from err
    single = Q.ndim == 1
    Q2 = np.ascontiguousarray(Q.reshape(1, -1) if single else Q)
    if Q2.ndim != 2 or Q2.shape[1] != chain.nq:
        raise InputError(f"Q must have shape (n, {chain.nq}), got {Q.shape}")
    out = np.empty((Q2.shape[0], 4, 4))
    c = np.ascontiguousarray
    args = (Q2, *(c(a) for a in chain_args(chain)), int(frame.joint),
            c(frame.rot, dtype=np.float64), c(frame.pos, dtype=np.float64), out)
    run_rows(_fk_batch, args, Q2.shape[0], 256)
    return out[0] if single else out
