"""Private numba primitives shared by the evaluator and the planners.

A *region spec* is a plain tuple ``(kind, x0, y0, inv_h, F, r_in2, r_out2)`` describing a
set of target positions in the body ground frame B, so that a body pose ``x_b`` is in the
region of a world target ``T`` when ``T`` expressed in B belongs to the set:

* ``kind == 0`` (grid): nearest-cell lookup of the boolean grid ``F`` (uint8, (nx, ny))
  whose cell (i, j) is centred at ``(x0 + i h, y0 + j h)``, exactly as
  :func:`reachmap.maps.lookup` (``i = floor((p - x0) / h + 0.5)``, False outside).
* ``kind == 1`` (ring): ``r_in2 <= |p|^2 <= r_out2`` (yaw-free, centred on the body).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

GRID = 0
RING = 1

EMPTY_GRID = np.zeros((1, 1), dtype=np.uint8)


def grid_spec(x: np.ndarray, y: np.ndarray, feasible: np.ndarray) -> tuple:
    """Region spec of a boolean grid with cell centres ``x`` (nx,), ``y`` (ny,) [m]."""
    h = float(x[1] - x[0])
    f = np.ascontiguousarray(feasible, dtype=np.uint8)
    return (GRID, float(x[0]), float(y[0]), 1.0 / h, f, 0.0, 0.0)


def ring_spec(r_in: float, r_out: float) -> tuple:
    """Region spec of the annulus ``r_in <= |p| <= r_out`` [m]."""
    return (RING, 0.0, 0.0, 1.0, EMPTY_GRID, float(r_in) ** 2, float(r_out) ** 2)


@njit(cache=True, inline="always")
def _member(kind: int, x0: float, y0: float, inv_h: float, f: np.ndarray,
            ri2: float, ro2: float, bx: float, by: float) -> bool:
    """Is the point (bx, by) of B [m] in the region?  See the module docstring."""
    if kind == 0:
        ti = (bx - x0) * inv_h + 0.5
        tj = (by - y0) * inv_h + 0.5
        if ti < 0.0 or tj < 0.0:
            return False
        i = int(ti)
        j = int(tj)
        if i >= f.shape[0] or j >= f.shape[1]:
            return False
        return f[i, j] != 0
    d2 = bx * bx + by * by
    return ri2 <= d2 <= ro2


@njit(cache=True, inline="always")
def _member_pose(spec: tuple, px: float, py: float, pyaw: float, tx: float, ty: float) -> bool:
    """Is the body pose (px, py, pyaw) in the region of the world target (tx, ty)?"""
    c = math.cos(pyaw)
    s = math.sin(pyaw)
    dx = tx - px
    dy = ty - py
    return _member(spec[0], spec[1], spec[2], spec[3], spec[4], spec[5], spec[6],
                   c * dx + s * dy, -s * dx + c * dy)


@njit(cache=True)
def _member_batch(spec: tuple, poses: np.ndarray, tx: float, ty: float) -> np.ndarray:
    """Membership of each pose (n, 3) in the region of the target (tx, ty); bool (n,)."""
    n = poses.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        out[k] = _member_pose(spec, poses[k, 0], poses[k, 1], poses[k, 2], tx, ty)
    return out


def member(spec: tuple, poses: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Checked wrapper of the membership kernel.

    Args:
        spec: Region spec (see module docstring).
        poses: Body poses (x, y, yaw) [m, m, rad], shape (n, 3) or (3,).
        target: World target (x, y) [m], shape (2,).

    Returns:
        bool, shape (n,).
    """
    p = np.ascontiguousarray(np.atleast_2d(np.asarray(poses, dtype=np.float64)))
    t = np.asarray(target, dtype=np.float64).reshape(-1)
    return _member_batch(spec, p, float(t[0]), float(t[1]))


def body_positions(target: np.ndarray, points_b: np.ndarray, yaw: float) -> np.ndarray:
    """World body positions X_b = T - R(yaw) p_B that put the target T at p_B in B.

    Args:
        target: World target T (x, y) [m], shape (2,).
        points_b: Target positions in B [m], shape (n, 2).
        yaw: Body yaw [rad].

    Returns:
        World body positions [m], shape (n, 2).
    """
    c, s = math.cos(yaw), math.sin(yaw)
    px, py = points_b[:, 0], points_b[:, 1]
    return np.stack([target[0] - (c * px - s * py), target[1] - (s * px + c * py)], axis=-1)
