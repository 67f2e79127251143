"""Batch full-pose inverse kinematics of a frame, compiled with numba (the benchmark
against Pinocchio): damped least squares (DLS) on the 6-D pose error, joint limits by
clamping (:func:`_pose_one`). The one batch kernel is :func:`_pose_batch`; the argument
tuples are those of :mod:`reachmap.ik._common`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from reachmap._arraycopy import copy_into
from reachmap._rows import run_rows
from reachmap.errors import InputError
from reachmap.ik._common import (
    _alloc,
    _chain_tuple,
    _clamp,
    _empty_seed,
    _fk_ch,
    _frame_ch,
    _frame_tuple,
    _jl_margin,
    _seeds,
)
from reachmap.ik._results import PoseResult
from reachmap.model.kinematics import _point_jacobian
from reachmap.model.robot import RobotModel
from reachmap.runtime import configure

__all__ = ["solve_pose_batch"]


@nb.njit(cache=True)
def _chol_solve(A, b, n):
    """Solve the SPD system A x = b in place (Cholesky; A and b are overwritten)."""
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        d = math.sqrt(s)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= A[i, k] * b[k]
        b[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= A[k, i] * b[k]
        b[i] = s / A[i, i]
    return b


@nb.njit(cache=True)
def _pose_one(q0, ch, fr, Rt, pt, max_iter, tol, lam, qout):
    """DLS on the 6-D pose error; returns (position error [m], rotation error [rad], iters)."""
    axis, jtype, support, lower, upper = ch[3], ch[4], ch[7], ch[8], ch[9]
    fj = fr[0]
    nj = q0.shape[0]
    q = q0.copy()
    _clamp(q, lower, upper)
    oR = np.empty((nj, 3, 3))
    op = np.empty((nj, 3))
    J = np.empty((6, nj))
    e = np.empty(6)
    y = np.empty(6)
    A = np.empty((6, 6))
    R = np.empty((3, 3))
    p = np.empty(3)
    ep = 1e9
    er = 1e9
    it = 0
    for it in range(max_iter):  # noqa: B007 - the count is returned
        _fk_ch(q, ch, oR, op, np.int64(0))
        _frame_ch(oR, op, ch, fr, R, p)
        for r in range(3):
            e[r] = pt[r] - p[r]
        # orientation error: 0.5 * sum_i R[:, i] x Rt[:, i]  (world frame)
        wx = 0.0
        wy = 0.0
        wz = 0.0
        for c in range(3):
            ax_, ay_, az_ = R[0, c], R[1, c], R[2, c]
            bx, by, bz = Rt[0, c], Rt[1, c], Rt[2, c]
            wx += ay_ * bz - az_ * by
            wy += az_ * bx - ax_ * bz
            wz += ax_ * by - ay_ * bx
        e[3] = 0.5 * wx
        e[4] = 0.5 * wy
        e[5] = 0.5 * wz
        ep = math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
        er = math.sqrt(e[3] ** 2 + e[4] ** 2 + e[5] ** 2)
        if ep < tol and er < tol:
            break
        _point_jacobian(oR, op, axis, jtype, support, fj, p, J)
        for r in range(6):
            for c in range(6):
                s = 0.0
                for k in range(nj):
                    s += J[r, k] * J[c, k]
                A[r, c] = s + (lam * lam if r == c else 0.0)
        for r in range(6):
            y[r] = e[r]
        _chol_solve(A, y, 6)
        for k in range(nj):
            s = 0.0
            for r in range(6):
                s += J[r, k] * y[r]
            q[k] += s
        _clamp(q, lower, upper)
    copy_into(qout, q)
    return ep, er, it


@nb.njit(cache=True, nogil=True)
def _pose_batch(first, step, seeds, Rt, pt, ch, fr, max_iter, tol, lam, qout, ok, quality, aux):
    """The batch loop of the full-pose solver over the targets first, first + step, ...: seeds
    (n, s, nq), target rotations Rt
    (n, 3, 3) and positions pt (n, 3) [m]; writes qout, ok, quality and aux (position
    error [m], rotation error)."""
    _, s, nj = seeds.shape
    for i in range(first, seeds.shape[0], step):
        qtmp = np.empty(nj)
        for j in range(s):
            if _empty_seed(seeds, i, j, qout, ok, quality, aux):
                continue
            ep, er, _ = _pose_one(seeds[i, j], ch, fr, Rt[i], pt[i], max_iter, tol, lam, qtmp)
            copy_into(qout[i, j], qtmp)
            aux[i, j, 0] = ep
            aux[i, j, 1] = er
            if ep < tol and er < tol:
                ok[i, j] = True
                quality[i, j] = _jl_margin(qtmp, ch[8], ch[9])


# ------------------------------------------------------------------------ public API


def solve_pose_batch(robot: RobotModel, frame, targets: np.ndarray, seeds: np.ndarray, *,
                     max_iter: int = 100, tol: float = 1e-4, lam: float = 1e-3) -> PoseResult:
    """Full-pose IK of ``frame`` (a :class:`~reachmap.model.kinematics.Frame`).

    Args:
        targets: target poses in B, shape (n, 4, 4).
        seeds: start configurations [rad], shape (n, s, nq) or (n, nq).

    Raises:
        InputError: on arrays of the wrong shape.
    """
    configure()
    try:
        T = np.asarray(targets, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InputError(f"targets must be poses, shape (n, 4, 4): {err}") from err
    if T.ndim not in (2, 3) or T.shape[-2:] != (4, 4):
        raise InputError(f"targets must have shape (n, 4, 4), got {T.shape}")
    T = T.reshape(-1, 4, 4)
    s = _seeds(robot, seeds, T.shape[0])
    q, ok, qual, aux = _alloc(s.shape[0], s.shape[1], robot.nq)
    args = (s, np.ascontiguousarray(T[:, :3, :3]), np.ascontiguousarray(T[:, :3, 3]),
            _chain_tuple(robot), _frame_tuple(frame), int(max_iter), float(tol), float(lam),
            q, ok, qual, aux)
    run_rows(_pose_batch, args, s.shape[0])
    return PoseResult(q, ok, qual, aux[..., 0], aux[..., 1])
