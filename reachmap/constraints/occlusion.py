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

from reachmap._arraycopy import copy_into
from reachmap.constraints.nsv import _as_float_array, _as_rigid, _check_disc
from reachmap.errors import InputError

# Length [m] at each end of a segment that is not tested, so that a segment ending on a
# box face (a ground point next to a foot box resting on the ground) does not count.
_END_TOL = 1e-9
# Relative change of a box coordinate along a segment below which the segment is treated
# as parallel to that slab.
_PARALLEL = 1e-12


@numba.njit(cache=True, fastmath=False, inline="always")
def _point_in_box_frame(p: np.ndarray, T: np.ndarray, q: np.ndarray) -> None:
    """q = R^T (p - o) (3,) [m]: the point p (3,) in the frame of the box T (4, 4)."""
    for i in range(3):
        q[i] = (T[0, i] * (p[0] - T[0, 3]) + T[1, i] * (p[1] - T[1, 3])
                + T[2, i] * (p[2] - T[2, 3]))


@numba.njit(cache=True, fastmath=False, inline="always")
def _direction_in_box_frame(p0: np.ndarray, p1: np.ndarray, T: np.ndarray,
                            d: np.ndarray) -> None:
    """d = R^T (p1 - p0) (3,) [m]: the direction p0 -> p1 in the frame of the box T (4, 4)."""
    for i in range(3):
        d[i] = T[0, i] * (p1[0] - p0[0]) + T[1, i] * (p1[1] - p0[1]) + T[2, i] * (p1[2] - p0[2])


@numba.njit(cache=True, fastmath=False, inline="always")
def _segment_in_box_frame(p0: np.ndarray, p1: np.ndarray, T: np.ndarray, q0: np.ndarray,
                          d: np.ndarray) -> None:
    """The segment p0 -> p1 (3,) in the frame of the box T (4, 4): start q0 = R^T (p0 - o)
    and direction d = R^T (p1 - p0) [m], written to q0 and d (3,)."""
    _point_in_box_frame(p0, T, q0)
    _direction_in_box_frame(p0, p1, T, d)


@numba.njit(cache=True, fastmath=False, inline="always")
def _box_meets_bounds(T: np.ndarray, half: np.ndarray, lo0: float, hi0: float, lo1: float,
                      hi1: float, lo2: float, hi2: float, pad: float = 0.0) -> bool:
    """Whether the axis-aligned bounds of the box (T (4, 4), half (3,)), grown by ``pad``
    [m] along each of its own axes, meet the bounds [lo0, hi0] x [lo1, hi1] x [lo2, hi2]
    [m]. A box that misses them misses everything inside them; with ``pad``, every point
    inside them has a box-frame Chebyshev distance > pad from the box."""
    for ax in range(3):
        ext = (abs(T[ax, 0]) * (half[0] + pad) + abs(T[ax, 1]) * (half[1] + pad)
               + abs(T[ax, 2]) * (half[2] + pad))
        c = T[ax, 3]
        lo = lo0 if ax == 0 else (lo1 if ax == 1 else lo2)
        hi = hi0 if ax == 0 else (hi1 if ax == 1 else hi2)
        if c + ext < lo or c - ext > hi:
            return False
    return True


@numba.njit(cache=True, fastmath=False, inline="always")
def _sample_point(s: int, xc: float, yc: float, r: float, n_ring: int,
                  point: np.ndarray) -> None:
    """Ground sample s of the disc (xc, yc, r) [m] into point (3,): s = 0 the centre,
    1 .. n_ring the boundary circle, then n_ring // 2 points on the half-radius circle,
    staggered by half a step (``1 + n_ring + n_ring // 2`` samples in all)."""
    if s == 0:
        point[0], point[1] = xc, yc
    elif s <= n_ring:
        a = 2.0 * math.pi * (s - 1) / n_ring
        point[0], point[1] = xc + r * math.cos(a), yc + r * math.sin(a)
    else:
        a = 2.0 * math.pi * (s - 1 - n_ring + 0.5) / (n_ring // 2)
        point[0], point[1] = xc + 0.5 * r * math.cos(a), yc + 0.5 * r * math.sin(a)


@numba.njit(cache=True, fastmath=False, inline="always")
def _slab_hit(q0: np.ndarray, d: np.ndarray, half: np.ndarray) -> bool:
    """Slab test of the segment q0 -> q0 + d (3,) [m], given in the box frame, against the
    box of half extents ``half`` (3,) centred at the frame origin (see
    :func:`_segment_hits_box`)."""
    length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if length <= 2.0 * _END_TOL:
        return False
    s_lo = _END_TOL / length
    s_hi = 1.0 - s_lo
    for i in range(3):
        if abs(d[i]) <= _PARALLEL * length:
            # parallel to this slab (to within 1e-12 m over the segment): dividing by the
            # tiny d would turn a segment lying in a face into a miss by rounding
            if abs(q0[i]) > half[i]:
                return False  # outside it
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
def _segment_hits_box(p0: np.ndarray, p1: np.ndarray, T: np.ndarray, half: np.ndarray) -> bool:
    """Whether the segment p0 -> p1 (3,) [m] meets the closed box (T (4, 4), half (3,)).

    Slab test in the box frame. The last ``_END_TOL`` metres at either end of the segment
    are excluded, so touching a face with an endpoint is not a hit; grazing a face or an
    edge elsewhere is.
    """
    q0 = np.empty(3)
    d = np.empty(3)
    _segment_in_box_frame(p0, p1, T, q0, d)
    return _slab_hit(q0, d, half)


@numba.njit(cache=True, fastmath=False, inline="always")
def _in_box_frames(cam_pos: np.ndarray, box_T: np.ndarray, keep: np.ndarray,
                   qc: np.ndarray) -> None:
    """The camera centre in the frame of every box with ``keep``, into qc (nb, 3) (the
    start of :func:`_segment_in_box_frame`, computed once per box)."""
    for b in range(box_T.shape[0]):
        if keep[b]:
            _point_in_box_frame(cam_pos, box_T[b], qc[b])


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
    for b in range(nb_):
        keep[b] = _box_meets_bounds(box_T[b], box_half[b], lo0, hi0, lo1, hi1, lo2, hi2)
    if not keep.any():
        return False
    # the same arithmetic as _segment_hits_box, with the camera's box-frame coordinates
    # computed once per box and no arrays allocated per segment
    qc = np.empty((nb_, 3))
    _in_box_frames(cam_pos, box_T, keep, qc)
    d = np.empty(3)
    point = np.zeros(3)
    # a box that every segment clears cannot block: skip it when the lower bound of
    # _view_clearance over the disc (the centre segment's envelope - r t) is positive
    a = np.empty(6)
    bl = np.empty(6)
    ls = np.empty(6)
    g = np.empty(3)
    _sample_point(0, xc, yc, r, n_ring, point)
    for b in range(nb_):
        if keep[b]:
            _ray_lines(cam_pos, point, box_T[b], qc[b], box_half[b], d, a, bl)
            if _disc_lower_bound(a, bl, r, box_T[b], ls, g) > 1e-9:
                keep[b] = False
    if not keep.any():
        return False
    for s in range(1 + n_ring + n_ring // 2):
        _sample_point(s, xc, yc, r, n_ring, point)
        for b in range(nb_):
            if keep[b]:
                _direction_in_box_frame(cam_pos, point, box_T[b], d)
                if _slab_hit(qc[b], d, box_half[b]):
                    return True
    return False


@numba.njit(cache=True, fastmath=False)
def _segment_box_clearance(p0: np.ndarray, p1: np.ndarray, T: np.ndarray, half: np.ndarray,
                           grad: np.ndarray) -> float:
    """Signed L-infinity clearance [m] of the segment p0 -> p1 (3,) from a box.

    min over the segment of the box-frame Chebyshev distance max_a (|x_a| - half_a):
    positive iff the segment misses the closed box, negative when it enters it. As a
    function of the segment parameter it is convex and piecewise linear (upper envelope of
    six lines), so the minimum is exact: at an end or where two lines of opposite slope
    cross. Writes to grad (3,) its derivative with respect to p0 [-] (envelope theorem:
    at a crossing, the combination of the two lines whose slopes cancel).
    """
    a = np.empty(6)  # lines a_i + b_i t; line 2k is +x_k, line 2k+1 is -x_k
    b = np.empty(6)
    q0 = np.empty(3)
    d = np.empty(3)
    _segment_in_box_frame(p0, p1, T, q0, d)
    _clearance_lines(q0, d, half, a, b)
    return _envelope_min(a, b, T, grad)


@numba.njit(cache=True, fastmath=False, inline="always")
def _clearance_lines(q0: np.ndarray, d: np.ndarray, half: np.ndarray, a: np.ndarray,
                     b: np.ndarray) -> None:
    """The six lines a_i + b_i t (a, b (6,)) of the Chebyshev distance along the segment
    q0 -> q0 + d (3,) in the box frame: line 2k is x_k - half_k, line 2k+1 is -x_k - half_k.
    """
    for i in range(3):
        a[2 * i], b[2 * i] = q0[i] - half[i], d[i]
        a[2 * i + 1], b[2 * i + 1] = -q0[i] - half[i], -d[i]


@numba.njit(cache=True, fastmath=False, inline="always")
def _ray_lines(cam_pos: np.ndarray, point: np.ndarray, T: np.ndarray, qc: np.ndarray,
               half: np.ndarray, d: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
    """The six lines a, b (6,) of :func:`_clearance_lines` for the segment cam_pos ->
    point (3,) and the box (T (4, 4), half (3,)), with the camera already in its frame
    (qc (3,)); d (3,): scratch."""
    _direction_in_box_frame(cam_pos, point, T, d)
    _clearance_lines(qc, d, half, a, b)


@numba.njit(cache=True, fastmath=False)
def _envelope_min(a: np.ndarray, b: np.ndarray, T: np.ndarray, grad: np.ndarray) -> float:
    """min over t in [0, 1] of max_i (a_i + b_i t) (see :func:`_segment_box_clearance`) and
    its derivative with respect to the segment start, into grad (3,)."""
    best = np.inf
    bi, bj, bt, lam = 0, 0, 0.0, 1.0
    for t in (0.0, 1.0):
        f = -np.inf
        arg = 0
        for i in range(6):
            fi = a[i] + b[i] * t
            if fi > f:
                f, arg = fi, i
        if f < best:
            best, bi, bj, bt, lam = f, arg, arg, t, 1.0
    for i in range(6):
        for j in range(i + 1, 6):
            if (b[i] > 0.0) == (b[j] > 0.0) or b[i] == b[j]:
                continue
            t = (a[j] - a[i]) / (b[i] - b[j])
            if not 0.0 < t < 1.0:
                continue
            f = -np.inf
            for k in range(6):
                f = max(f, a[k] + b[k] * t)
            # the gradient is that of the two crossing lines: only where they are the
            # envelope (two lower lines may cross at the same t)
            if f < best and a[i] + b[i] * t >= f - 1e-12:
                best, bi, bj, bt = f, i, j, t
                lam = -b[j] / (b[i] - b[j])  # lam b_i + (1 - lam) b_j = 0
    # d(line k)/d p0 = sign (1 - t) R[:, axis]
    for c in range(3):
        gi = (1.0 - bt) * T[c, bi // 2] * (1.0 if bi % 2 == 0 else -1.0)
        gj = (1.0 - bt) * T[c, bj // 2] * (1.0 if bj % 2 == 0 else -1.0)
        grad[c] = lam * gi + (1.0 - lam) * gj
    return best


@numba.njit(cache=True, fastmath=False, inline="always")
def _disc_lower_bound(a: np.ndarray, b: np.ndarray, rho: float, T: np.ndarray,
                      scratch: np.ndarray, grad: np.ndarray) -> float:
    """A lower bound [m] of the clearance from a box of every ray to a point within rho [m]
    of the ground point of the ray whose lines are (a, b) (:func:`_ray_lines`): moving the
    ground point by rho moves the ray's point at parameter t by at most rho t, so the
    bound is the envelope of the same lines with their values lowered by rho
    (``scratch`` (6,): those values; ``grad`` (3,): scratch of :func:`_envelope_min`)."""
    for i in range(6):
        scratch[i] = b[i] - rho
    return _envelope_min(a, scratch, T, grad)


@numba.njit(cache=True, fastmath=False, inline="always")
def _sample_clearance(cam_pos: np.ndarray, point: np.ndarray, box_T: np.ndarray,
                      box_half: np.ndarray, keep: np.ndarray, qc: np.ndarray, cap: float,
                      lower: np.ndarray, best: float, grad: np.ndarray, g: np.ndarray,
                      d: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """min(cap, clearance of the segment cam_pos -> point from the boxes with ``keep``
    whose ``lower`` bound (nb,) [m] is below ``best``); grad (3,) its derivative with
    respect to cam_pos (zero when capped). ``qc`` (nb, 3): the camera in the box frames
    (:func:`_in_box_frames`); g, d (3,), a, b (6,): scratch. The same arithmetic as
    :func:`_segment_box_clearance`."""
    out = cap
    grad[:] = 0.0
    for bx in range(box_T.shape[0]):
        if keep[bx] and lower[bx] - 1e-12 < best:
            _ray_lines(cam_pos, point, box_T[bx], qc[bx], box_half[bx], d, a, b)
            c = _envelope_min(a, b, box_T[bx], g)
            if c < out:
                out = c
                copy_into(grad, g)
    return out


@numba.njit(cache=True, fastmath=False)
def _view_clearance(cam_pos: np.ndarray, xc: float, yc: float, r: float, box_T: np.ndarray,
                    box_half: np.ndarray, n_ring: int, cap: float, grad: np.ndarray,
                    floor: float = -np.inf) -> float:
    """Smallest :func:`_segment_box_clearance` [m] over the samples of :func:`_view_blocked`
    (centre, ``n_ring`` boundary points, ``n_ring // 2`` at r / 2) and the boxes, capped
    at ``cap``; grad (3,) gets its derivative with respect to the camera centre (zero when
    capped). Positive means that sampled test sees the disc unblocked. Boxes whose
    clearance from the bounds of the view volume exceeds ``cap`` are skipped. Once the
    minimum found is below ``floor`` [m], that value is returned at once (an upper bound
    of the minimum, which is then below ``floor`` too; grad is that sample's).

    Exact, but not every sample and box is evaluated:

    * a box is skipped on a circle of radius rho once a lower bound of its clearance over
      every point of that circle is not below the current minimum. The bound: moving the
      ground point by rho from the centre moves the point at parameter t of the segment
      by t rho, so the clearance is >= min over t of (the centre segment's envelope
      - rho t), one more :func:`_envelope_min`;
    * the clearance of a sample is 1-Lipschitz in the ground point (each point of the
      segment moves by at most as much, and a Chebyshev distance is 1-Lipschitz). Every
      16th sample of a circle is evaluated; then each arc between two evaluated samples
      is bisected unless that bound (with the arc length, which is >= the chord) shows
      that no sample inside it can lower the current minimum. (A box skipped at an end of
      an arc stays skipped inside it: the minimum only falls.)
    """
    lo0, hi0 = min(cam_pos[0], xc - r), max(cam_pos[0], xc + r)
    lo1, hi1 = min(cam_pos[1], yc - r), max(cam_pos[1], yc + r)
    lo2, hi2 = min(cam_pos[2], 0.0), max(cam_pos[2], 0.0)
    grad[:] = 0.0
    nb_ = box_T.shape[0]
    keep = np.zeros(nb_, dtype=np.bool_)
    for bx in range(nb_):
        # grown by cap along its own axes: growing the view bounds by cap instead would
        # miss a rotated box whose box-frame (Chebyshev) distance is below cap
        keep[bx] = _box_meets_bounds(box_T[bx], box_half[bx], lo0, hi0, lo1, hi1, lo2, hi2,
                                     cap)
    if not keep.any():
        return cap
    qc = np.empty((nb_, 3))
    _in_box_frames(cam_pos, box_T, keep, qc)
    g = np.empty(3)
    gs = np.empty(3)
    d = np.empty(3)
    la = np.empty(6)
    lb = np.empty(6)
    ls = np.empty(6)
    point = np.zeros(3)
    # the centre, box by box, and each box's lower bounds on the two circles
    lower = np.empty((2, nb_))
    _sample_point(0, xc, yc, r, n_ring, point)
    best = cap
    for bx in range(nb_):
        if not keep[bx]:
            continue
        _ray_lines(cam_pos, point, box_T[bx], qc[bx], box_half[bx], d, la, lb)
        c = _envelope_min(la, lb, box_T[bx], g)
        if c < best:
            best = c
            copy_into(grad, g)
            if best < floor:
                return best
        for circle in range(2):
            rho = r if circle == 0 else 0.5 * r
            lower[circle, bx] = _disc_lower_bound(la, lb, rho, box_T[bx], ls, gs)
    n_in = n_ring // 2
    for circle in range(2):
        n = n_ring if circle == 0 else n_in
        if n == 0:
            continue
        s0 = 1 if circle == 0 else 1 + n_ring  # sample index of point k = 0
        rho = r if circle == 0 else 0.5 * r
        lw = lower[circle]
        m = max(1, n // 16)
        alpha = 2.0 * math.pi * rho / n  # arc between neighbouring samples [m]
        v = np.empty(n)  # clearances of the samples evaluated so far
        sa = np.empty(n + 1, dtype=np.int64)  # stack of index intervals (a, b), b <= n
        sb = np.empty(n + 1, dtype=np.int64)
        top = 0
        for k in range(0, n, m):
            _sample_point(s0 + k, xc, yc, r, n_ring, point)
            v[k] = _sample_clearance(cam_pos, point, box_T, box_half, keep, qc, cap, lw, best,
                                     gs, g, d, la, lb)
            if v[k] < best:
                best = v[k]
                copy_into(grad, gs)
                if best < floor:
                    return best
            sa[top], sb[top] = k, min(k + m, n)
            top += 1
        while top > 0:
            top -= 1
            ia, ib = sa[top], sb[top]
            if ib - ia <= 1:
                continue
            # every sample strictly between ia and ib is >= max(v_a - alpha (k - ia),
            # v_b - alpha (ib - k)) (arc >= chord), whose least value is where they cross
            if 0.5 * (v[ia] + v[ib % n] - alpha * (ib - ia)) - 1e-12 >= best:
                continue
            mid = (ia + ib) // 2
            _sample_point(s0 + mid, xc, yc, r, n_ring, point)
            v[mid] = _sample_clearance(cam_pos, point, box_T, box_half, keep, qc, cap, lw,
                                       best, gs, g, d, la, lb)
            if v[mid] < best:
                best = v[mid]
                copy_into(grad, gs)
                if best < floor:
                    return best
            sa[top], sb[top] = ia, mid
            sa[top + 1], sb[top + 1] = mid, ib
            top += 2
    return best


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
