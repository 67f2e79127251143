"""Self-occlusion of the camera's view of the TROI by the robot's own body.

The body is approximated by oriented boxes: ``box_T`` (nb, 4, 4) holds each box frame in
the body ground frame B (box centre at the frame origin, faces normal to its axes) and
``box_half`` (nb, 3) the half extents along the box axes [m].

The view test is *sampled*: the view of the disc (xc, yc, r) on the ground is blocked when
a straight segment from the camera centre to one of these ground points meets a box:

* the disc centre,
* ``n_ring`` points evenly spaced on the boundary circle (radius r, angles 2 pi k / n_ring),
* ``n_ring // 2`` points on the circle of radius r / 2, staggered by half a step.

A detected block is always real (that sample point is hidden), but a box that hides only
parts of the disc between samples is missed: on the boundary the samples are
2 pi r / n_ring apart (about 5 cm for r = 0.25 m and the default n_ring = 32), on the
inner circle twice that angle apart. Boxes must not contain the camera centre (leave the
camera's own link out), or every view is reported blocked.

The ``_``-prefixed kernels are ``numba.njit`` functions of float64 arrays and floats for
the map builder; :func:`view_blocked` checks its input and raises
:class:`~reachmap.errors.InputError`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .errors import InputError
from .nsv import _as_float_array, _as_rigid, _check_disc

# Length [m] at each end of a segment that is not tested, so that a segment ending on a
# box face (a ground point next to a foot box resting on the ground) does not count.
_END_TOL = 1e-9


@numba.njit(cache=True, fastmath=False)
def _segment_hits_box(p0: np.ndarray, p1: np.ndarray, T: np.ndarray, half: np.ndarray) -> bool:
    """Whether the segment p0 -> p1 (3,) [m] meets the closed box (T (4, 4), half (3,)).

    Slab test in the box frame. The last ``_END_TOL`` metres at either end of the segment
    are excluded, so touching a face with an endpoint is not a hit; grazing a face or an
    edge elsewhere is.
    """
    q0 = np.empty(3)
    d = np.empty(3)
    for i in range(3):  # box-frame coordinates: R^T (p - o)
        q0[i] = (T[0, i] * (p0[0] - T[0, 3]) + T[1, i] * (p0[1] - T[1, 3])
                 + T[2, i] * (p0[2] - T[2, 3]))
        d[i] = T[0, i] * (p1[0] - p0[0]) + T[1, i] * (p1[1] - p0[1]) + T[2, i] * (p1[2] - p0[2])
    length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if length <= 2.0 * _END_TOL:
        return False
    s_lo = _END_TOL / length
    s_hi = 1.0 - s_lo
    for i in range(3):
        if d[i] == 0.0:
            if abs(q0[i]) > half[i]:
                return False  # parallel to this slab and outside it
            continue
        s1 = (-half[i] - q0[i]) / d[i]
        s2 = (half[i] - q0[i]) / d[i]
        if s1 > s2:
            s1, s2 = s2, s1
        s_lo = max(s_lo, s1)
        s_hi = min(s_hi, s2)
        if s_lo > s_hi:
            return False
    return True


@numba.njit(cache=True, fastmath=False)
def _ray_blocked(cam_pos: np.ndarray, point: np.ndarray, box_T: np.ndarray,
                 box_half: np.ndarray) -> bool:
    """Whether the segment cam_pos -> point meets any of the boxes."""
    for b in range(box_T.shape[0]):
        if _segment_hits_box(cam_pos, point, box_T[b], box_half[b]):
            return True
    return False


@numba.njit(cache=True, fastmath=False)
def _view_blocked(cam_pos: np.ndarray, xc: float, yc: float, r: float, box_T: np.ndarray,
                  box_half: np.ndarray, n_ring: int) -> bool:
    """Sampled self-occlusion test of the disc (xc, yc, r) [m] seen from ``cam_pos`` (3,).

    ``box_T`` (nb, 4, 4), ``box_half`` (nb, 3). Samples: the centre, ``n_ring`` points on
    the boundary circle and ``n_ring // 2`` on the half-radius circle (module docstring).
    """
    # Quick reject: boxes whose axis-aligned bounds miss the bounds of the view volume
    # (camera centre + disc) cannot block any segment.
    lo0, hi0 = min(cam_pos[0], xc - r), max(cam_pos[0], xc + r)
    lo1, hi1 = min(cam_pos[1], yc - r), max(cam_pos[1], yc + r)
    lo2, hi2 = min(cam_pos[2], 0.0), max(cam_pos[2], 0.0)
    nb_ = box_T.shape[0]
    keep = np.zeros(nb_, dtype=np.bool_)
    nkeep = 0
    for b in range(nb_):
        hit = True
        for ax in range(3):
            ext = (abs(box_T[b, ax, 0]) * box_half[b, 0] + abs(box_T[b, ax, 1]) * box_half[b, 1]
                   + abs(box_T[b, ax, 2]) * box_half[b, 2])
            c = box_T[b, ax, 3]
            lo = lo0 if ax == 0 else (lo1 if ax == 1 else lo2)
            hi = hi0 if ax == 0 else (hi1 if ax == 1 else hi2)
            if c + ext < lo or c - ext > hi:
                hit = False
                break
        keep[b] = hit
        if hit:
            nkeep += 1
    if nkeep == 0:
        return False
    box_T = box_T[keep]
    box_half = box_half[keep]
    point = np.zeros(3)
    point[0] = xc
    point[1] = yc
    if _ray_blocked(cam_pos, point, box_T, box_half):
        return True
    for k in range(n_ring):
        a = 2.0 * math.pi * k / n_ring
        point[0] = xc + r * math.cos(a)
        point[1] = yc + r * math.sin(a)
        if _ray_blocked(cam_pos, point, box_T, box_half):
            return True
    n_inner = n_ring // 2
    for k in range(n_inner):
        a = 2.0 * math.pi * (k + 0.5) / n_inner
        point[0] = xc + 0.5 * r * math.cos(a)
        point[1] = yc + 0.5 * r * math.sin(a)
        if _ray_blocked(cam_pos, point, box_T, box_half):
            return True
    return False


def view_blocked(cam_pos: np.ndarray, center_xy: np.ndarray, r: float, box_T: np.ndarray,
                 box_half: np.ndarray, n_ring: int = 32) -> bool:
    """Whether the robot's boxes hide (part of) the TROI disc from the camera (sampled).

    Args:
        cam_pos: Camera centre in B [m], shape (3,).
        center_xy: TROI centre (x, y) in B [m], shape (2,).
        r: TROI radius [m], > 0.
        box_T: Box frames in B, shape (nb, 4, 4) (rigid transforms), nb >= 0.
        box_half: Box half extents [m], shape (nb, 3), >= 0.
        n_ring: Samples on the boundary circle, >= 4 (``n_ring // 2`` more at r / 2).

    Returns:
        True if a segment from the camera to a sample point meets a box.
    """
    cam = _as_float_array(cam_pos, (3,), "cam_pos")
    xc, yc, rr = _check_disc(center_xy, r)
    T = _as_rigid(box_T, "box_T")
    if T.ndim != 3:
        raise InputError(f"box_T must have shape (nb, 4, 4), got {T.shape}")
    half = _as_float_array(box_half, (len(T), 3), "box_half")
    if np.any(half < 0.0):
        raise InputError("box_half must be >= 0")
    if isinstance(n_ring, (bool, np.bool_)) or not isinstance(n_ring, (int, np.integer)):
        raise InputError(f"n_ring must be an integer, got {n_ring!r}")
    if n_ring < 4:
        raise InputError(f"n_ring must be >= 4, got {n_ring}")
    return bool(_view_blocked(cam, xc, yc, rr, T, half, int(n_ring)))
