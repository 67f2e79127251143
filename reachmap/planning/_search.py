"""Private numba kernels of the planners (pure functions of arrays; no I/O, no Python objects).

Notation: a *two-leg problem* is ``min_x c(S, x) + c(x, E)`` over body poses x in the
region of a world target T (R_m(T)); the first leg may be a forced move (the lower-branch
repositioning). Its minimisers lie on the boundary of the region or, when the straight
segment S-E crosses the region, on that segment. The discrete search enumerates (1)
boundary positions of R_m x the yaw set (yaws visited in increasing lower bound, from an
annulus ``enc = (cx, cy, r_in, r_out)`` in B that encloses R_m), (2) samples of the segment
S-E inside the disc of radius rho_max around T x the yaw set, kept when they are members,
(3) E itself and (4) optionally S itself, when members. Ties (values within ``tol``) go to
the candidate with the cheaper first leg ("stop as soon as possible"). With beta = 0 the
fast path (:func:`fast_two_leg_batch`) takes the middle pose's yaw as continuous: the
optimum over R_m's annulus in closed form, then a yaw that makes it a member.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from reachmap._rows import run_rows
from reachmap.planning._geometry import _member_pose
from reachmap.planning.energy import _cost, _dist


@njit(cache=True, inline="always")
def _rot(a1: float, a2: float) -> float:
    return 1.0 - abs(math.cos(0.5 * (a2 - a1)))


@njit(cache=True, inline="always")
def _rot2_lb(a1: float, a2: float) -> float:
    """Lower bound of rot(a1, a) + rot(a, a2) over every middle yaw a.

    rot = g(theta) = 1 - cos(theta / 2) of the geodesic yaw difference theta in [0, pi] is
    increasing and *convex*, so g(t1) + g(t2) >= 2 g((t1 + t2) / 2) >= 2 g(theta_12 / 2).
    """
    th = abs((a2 - a1 + math.pi) % (2.0 * math.pi) - math.pi)
    return 2.0 * (1.0 - math.cos(0.25 * th))


@njit(cache=True, inline="always")
def _seg_range(ax: float, ay: float, bx: float, by: float, tx: float, ty: float,
               rmax: float) -> tuple[float, float]:
    """Parameter interval [t0, t1] of A + t (B - A), t in [0, 1], within rmax of T."""
    dx = bx - ax
    dy = by - ay
    fx = ax - tx
    fy = ay - ty
    a = dx * dx + dy * dy
    c = fx * fx + fy * fy - rmax * rmax
    if a < 1e-18:
        if c <= 0.0:
            return 0.0, 0.0
        return 1.0, 0.0
    b = 2.0 * (fx * dx + fy * dy)
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return 1.0, 0.0
    sq = math.sqrt(disc)
    t0 = (-b - sq) / (2.0 * a)
    t1 = (-b + sq) / (2.0 * a)
    return max(t0, 0.0), min(t1, 1.0)


@njit(cache=True, inline="always")
def _n_seg(sx: float, sy: float, ex: float, ey: float, t0: float, t1: float,
           hs: float) -> int:
    if t1 < t0:
        return 0
    length = (t1 - t0) * math.sqrt((ex - sx) ** 2 + (ey - sy) ** 2)
    return int(math.ceil(length / hs)) + 1


@njit(cache=True, inline="always")
def _candidate(q: int, sx: float, sy: float, sa: float, ex: float, ey: float, ea: float,
               tx: float, ty: float, spec: tuple, pb: np.ndarray, yaws: np.ndarray,
               add_start_yaw: bool, t0: float, t1: float, ns: int, include_start: bool
               ) -> tuple[bool, float, float, float]:
    """Candidate number q of a two-leg problem: (valid, x, y, yaw)."""
    ny = yaws.shape[0] + (1 if add_start_yaw else 0)
    nb = pb.shape[0] * ny
    if q < nb:
        i = q // ny
        k = q - i * ny
        a = sa if k == yaws.shape[0] else yaws[k]
        c = math.cos(a)
        s = math.sin(a)
        px = pb[i, 0]
        py = pb[i, 1]
        return True, tx - (c * px - s * py), ty - (s * px + c * py), a
    q -= nb
    if q < ns * ny:
        i = q // ny
        k = q - i * ny
        a = sa if k == yaws.shape[0] else yaws[k]
        t = t0 if ns == 1 else t0 + (t1 - t0) * i / (ns - 1)
        x = sx + t * (ex - sx)
        y = sy + t * (ey - sy)
        return _member_pose(spec, x, y, a, tx, ty), x, y, a
    q -= ns * ny
    if q == 0:
        return _member_pose(spec, ex, ey, ea, tx, ty), ex, ey, ea
    if include_start:
        return _member_pose(spec, sx, sy, sa, tx, ty), sx, sy, sa
    return False, 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def _n_candidates(pb: np.ndarray, yaws: np.ndarray, add_start_yaw: bool, ns: int) -> int:
    ny = yaws.shape[0] + (1 if add_start_yaw else 0)
    return pb.shape[0] * ny + ns * ny + 2


@njit(cache=True, inline="always")
def _dl(x: float, y: float, tx: float, ty: float, rmin: float, rmax: float) -> float:
    """Distance [m] from (x, y) to the annulus rmin <= |X - T| <= rmax."""
    r = math.sqrt((x - tx) ** 2 + (y - ty) ** 2)
    return max(0.0, rmin - r, r - rmax)


@njit(cache=True, inline="always")
def _d_lb(sx: float, sy: float, ex: float, ey: float, tx: float, ty: float, rmin: float,
          rmax: float, power: int) -> float:
    """Lower bound of the translation part of d(S, x) + d(x, E) over x in the annulus."""
    dd = math.sqrt((ex - sx) ** 2 + (ey - sy) ** 2)
    d1 = _dl(sx, sy, tx, ty, rmin, rmax)
    d2 = _dl(ex, ey, tx, ty, rmin, rmax)
    if power == 1:
        return max(dd, d1 + d2)
    dmid = _dl(0.5 * (sx + ex), 0.5 * (sy + ey), tx, ty, rmin, rmax)
    return max(0.5 * dd * dd + 2.0 * dmid * dmid, d1 * d1 + d2 * d2)


@njit(cache=True, inline="always")
def _circle_f(ax: float, ay: float, bx: float, by: float, tx: float, ty: float, rad: float,
              phi: float) -> float:
    x = tx + rad * math.cos(phi)
    y = ty + rad * math.sin(phi)
    return math.sqrt((ax - x) ** 2 + (ay - y) ** 2) + math.sqrt((bx - x) ** 2 + (by - y) ** 2)


@njit(cache=True, inline="always")
def _circle_two_leg(ax: float, ay: float, bx: float, by: float, tx: float, ty: float,
                    rad: float) -> tuple[float, float]:
    """(min, argmin angle) over X on the circle |X - T| = rad of |A - X| + |X - B|.

    When A and B are outside the circle the minimiser lies on the shorter arc between their
    directions (5 samples there), otherwise 32 samples around the circle; then 14
    golden-section steps in the bracket of the best sample.
    """
    best = np.inf
    bphi = 0.0
    pa = math.atan2(ay - ty, ax - tx)
    pb_ = math.atan2(by - ty, bx - tx)
    da = math.sqrt((ax - tx) ** 2 + (ay - ty) ** 2)
    db = math.sqrt((bx - tx) ** 2 + (by - ty) ** 2)
    if da > rad and db > rad:
        # both outside: the optimum lies on the shorter arc between their directions
        span = (pb_ - pa + math.pi) % (2.0 * math.pi) - math.pi
        n = 5
        for k in range(n):
            phi = pa + span * k / (n - 1)
            v = _circle_f(ax, ay, bx, by, tx, ty, rad, phi)
            if v < best:
                best = v
                bphi = phi
        w = abs(span) / (n - 1)
    else:
        n = 32
        for k in range(n):
            phi = 2.0 * math.pi * k / n
            v = _circle_f(ax, ay, bx, by, tx, ty, rad, phi)
            if v < best:
                best = v
                bphi = phi
        w = 2.0 * math.pi / n
    lo = bphi - w
    hi = bphi + w
    g = 0.6180339887498949
    c = hi - g * (hi - lo)
    d = lo + g * (hi - lo)
    fc = _circle_f(ax, ay, bx, by, tx, ty, rad, c)
    fd = _circle_f(ax, ay, bx, by, tx, ty, rad, d)
    for _ in range(14):
        if fc < fd:
            hi = d
            d = c
            fd = fc
            c = hi - g * (hi - lo)
            fc = _circle_f(ax, ay, bx, by, tx, ty, rad, c)
        else:
            lo = c
            c = d
            fc = fd
            d = lo + g * (hi - lo)
            fd = _circle_f(ax, ay, bx, by, tx, ty, rad, d)
    if fc < best or fd < best:
        if fc < fd:
            return fc, c
        return fd, d
    return best, bphi


@njit(cache=True, inline="always")
def _annulus_point(ax: float, ay: float, bx: float, by: float, tx: float, ty: float,
                   rmin: float, rmax: float, power: int) -> tuple[float, float, float]:
    """Optimal X in the annulus rmin <= |X - T| <= rmax for the translation part of
    d(A, X) + d(X, B): returns (value, x, y). Euclidean: ties on the segment A-B go to its
    first point in the annulus; squared: the annulus point nearest the midpoint."""
    dx = bx - ax
    dy = by - ay
    if power == 2:
        mx = 0.5 * (ax + bx)
        my = 0.5 * (ay + by)
        r = math.sqrt((mx - tx) ** 2 + (my - ty) ** 2)
        if r < rmin:
            rr = rmin
        elif r > rmax:
            rr = rmax
        else:
            rr = r
        if r < 1e-12:
            x = tx + rr
            y = ty
        else:
            x = tx + (mx - tx) * rr / r
            y = ty + (my - ty) * rr / r
        return (ax - x) ** 2 + (ay - y) ** 2 + (bx - x) ** 2 + (by - y) ** 2, x, y
    L2 = dx * dx + dy * dy
    t0, t1 = _seg_range(ax, ay, bx, by, tx, ty, rmax)
    if t0 <= t1:
        # first t in [t0, t1] with |X(t) - T| >= rmin
        x = ax + t0 * dx
        y = ay + t0 * dy
        if (x - tx) ** 2 + (y - ty) ** 2 >= rmin * rmin:
            return math.sqrt(L2), x, y
        fx = ax - tx
        fy = ay - ty
        b = 2.0 * (fx * dx + fy * dy)
        c = fx * fx + fy * fy - rmin * rmin
        disc = b * b - 4.0 * L2 * c
        if L2 > 1e-18 and disc >= 0.0:
            t = (-b + math.sqrt(disc)) / (2.0 * L2)
            if t0 <= t <= t1:
                return math.sqrt(L2), ax + t * dx, ay + t * dy
        rad = rmin  # the whole segment lies in the hole
    else:
        rad = rmax
    v, phi = _circle_two_leg(ax, ay, bx, by, tx, ty, rad)
    return v, tx + rad * math.cos(phi), ty + rad * math.sin(phi)


@njit(cache=True, inline="always")
def _annulus_two_leg(ax: float, ay: float, bx: float, by: float, tx: float, ty: float,
                     rmin: float, rmax: float) -> float:
    """min over X in the annulus rmin <= |X - T| <= rmax of |A - X| + |X - B| [m]."""
    v, _, _ = _annulus_point(ax, ay, bx, by, tx, ty, rmin, rmax, 1)
    return v - 1e-9


@njit(cache=True, inline="always")
def _find_yaw(spec: tuple, x: float, y: float, tx: float, ty: float, pref: float,
              n: int) -> tuple[bool, float]:
    """A body yaw (closest to ``pref`` on a grid of n steps) putting T in the region from
    the position (x, y); (False, pref) if none."""
    step = 2.0 * math.pi / n
    for k in range(n):
        off = ((k + 1) // 2) * step * (1.0 if k % 2 == 1 else -1.0)
        a = pref + off
        if _member_pose(spec, x, y, a, tx, ty):
            return True, a
    return False, pref


@njit(cache=True, inline="always")
def _fast_one(sx: float, sy: float, sa: float, end: np.ndarray, tx: float, ty: float,
              forced: bool, spec: tuple, rlo: float, rhi: float, power: int, gamma: float,
              n_yaw: int, yaw_from_start: bool, end_free: bool
              ) -> tuple[float, float, float, float, float, bool]:
    """One continuous-yaw two-leg problem (see :func:`fast_two_leg_batch`)."""
    pref = sa if yaw_from_start else end[2]
    bv = np.inf
    bf = np.inf
    bx = sx
    by = sy
    ba = sa
    found = False
    for w in range(2):  # the annulus optimum, and the end position itself
        if w == 0:
            _, x, y = _annulus_point(sx, sy, end[0], end[1], tx, ty, rlo, rhi, power)
        elif end_free:
            x = end[0]
            y = end[1]
        else:
            continue
        if w == 1 and _member_pose(spec, x, y, end[2], tx, ty):
            ok, a = True, end[2]
        else:
            ok, a = _find_yaw(spec, x, y, tx, ty, pref, n_yaw)
        if not ok:
            continue
        f = _cost(sx, sy, sa, x, y, a, power, 0.0, gamma, forced)
        v = f + _cost(x, y, a, end[0], end[1], end[2], power, 0.0, gamma, False)
        if v < bv:
            bv = v
            bf = f
            bx = x
            by = y
            ba = a
            found = True
    return bv, bf, bx, by, ba, found


@njit(cache=True, nogil=True)
def _fast_rows(first: int, step: int, starts: np.ndarray, end: np.ndarray, tx: float,
               ty: float, forced: bool, spec: tuple, rlo: float, rhi: float, power: int,
               gamma: float, n_yaw: int, yaw_from_start: bool, vals: np.ndarray,
               firsts: np.ndarray, poses: np.ndarray, found: np.ndarray) -> None:
    """Batch loop of :func:`fast_two_leg_batch` (one :func:`_fast_one` per start), rows
    first, first + step, ... (:func:`reachmap._rows.run_rows`); writes vals, firsts (m,),
    poses (m, 3), found (m,)."""
    m = starts.shape[0]
    de = math.sqrt((end[0] - tx) ** 2 + (end[1] - ty) ** 2)
    end_free = rlo <= de <= rhi
    for k in range(first, m, step):
        v, f, x, y, a, ok = _fast_one(starts[k, 0], starts[k, 1], starts[k, 2], end, tx, ty,
                                      forced, spec, rlo, rhi, power, gamma, n_yaw,
                                      yaw_from_start, end_free)
        vals[k] = v
        firsts[k] = f
        poses[k, 0] = x
        poses[k, 1] = y
        poses[k, 2] = a
        found[k] = ok


def fast_two_leg_batch(starts: np.ndarray, end: np.ndarray, tx: float, ty: float,
                       forced: bool, spec: tuple, rlo: float, rhi: float, power: int,
                       gamma: float, n_yaw: int, yaw_from_start: bool
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Two-leg problems with a continuous body yaw at the middle pose and beta = 0.

    The middle position is the optimum over the annulus [rlo, rhi] around T (every radius
    of which R_m reaches for some yaw) or the end position itself; a yaw making it a
    member is then searched on an n_yaw grid, closest to the start's (or the end's) yaw.
    Returns values (m,), first-leg costs (m,), poses (m, 3) and found (m,) (False: no yaw
    found, value +inf).
    """
    m = len(starts)
    out = (np.empty(m), np.empty(m), np.empty((m, 3)), np.zeros(m, dtype=np.bool_))
    run_rows(_fast_rows, (starts, end, tx, ty, forced, spec, rlo, rhi, power, gamma, n_yaw,
                          yaw_from_start, *out), m, min_rows=128)
    return out


@njit(cache=True, inline="always")
def _better(v: float, f: float, vmin: float, bf: float, exact_ties: bool,
            tol: float) -> bool:
    if exact_ties:
        return v < vmin - tol or (v <= vmin + tol and f < bf)
    return v < vmin


@njit(cache=True, inline="always")
def _best_two_leg(sx: float, sy: float, sa: float, ex: float, ey: float, ea: float,
                  tx: float, ty: float, forced: bool, include_start: bool, spec: tuple,
                  pb: np.ndarray, enc: np.ndarray, yaws: np.ndarray, add_start_yaw: bool,
                  hs: float, rmin: float, rmax: float, power: int, beta: float, gamma: float,
                  tol: float, exact_ties: bool) -> tuple[float, float, float, float, float]:
    """(value, first-leg cost, x, y, yaw) of the best candidate; value = inf if none.

    With ``exact_ties`` False only the value matters: yaws whose lower bound cannot beat
    the best value so far are skipped and the search stops once the global lower bound is
    reached. With ``exact_ties`` True ties within ``tol`` go to the cheaper first leg.
    """
    t0, t1 = _seg_range(sx, sy, ex, ey, tx, ty, rmax)
    ns = _n_seg(sx, sy, ex, ey, t0, t1, hs)
    ds = math.sqrt((sx - tx) ** 2 + (sy - ty) ** 2)
    de = math.sqrt((ex - tx) ** 2 + (ey - ty) ** 2)
    start_free = (not forced) and include_start and rmin <= ds <= rmax
    end_free = rmin <= de <= rmax
    move_lb = (0.0 if start_free else 1.0) + (0.0 if end_free else 1.0)
    dlb = _d_lb(sx, sy, ex, ey, tx, ty, rmin, rmax, power)
    vmin = np.inf
    bv = np.inf
    bf = np.inf
    bx = 0.0
    by = 0.0
    ba = 0.0
    # the end pose and the start pose themselves
    for w in range(2):
        if w == 1 and not include_start:
            continue
        x = ex if w == 0 else sx
        y = ey if w == 0 else sy
        a = ea if w == 0 else sa
        if _member_pose(spec, x, y, a, tx, ty):
            f = _cost(sx, sy, sa, x, y, a, power, beta, gamma, forced)
            v = f + _cost(x, y, a, ex, ey, ea, power, beta, gamma, False)
            if _better(v, f, vmin, bf, exact_ties, tol):
                bv = v
                bf = f
                bx = x
                by = y
                ba = a
            vmin = min(vmin, v)
    nyaw = yaws.shape[0] + (1 if add_start_yaw else 0)
    ylbs = np.empty(nyaw)  # per-yaw lower bounds from the region's enclosing annulus
    for k in range(nyaw):
        a = sa if k == yaws.shape[0] else yaws[k]
        c = math.cos(a)
        s = math.sin(a)
        wx = tx - (c * enc[0] - s * enc[1])
        wy = ty - (s * enc[0] + c * enc[1])
        if power == 1:
            dk = _annulus_two_leg(sx, sy, ex, ey, wx, wy, enc[2], enc[3])
        else:
            dmid = _dl(0.5 * (sx + ex), 0.5 * (sy + ey), wx, wy, enc[2], enc[3])
            dk = 0.5 * ((ex - sx) ** 2 + (ey - sy) ** 2) + 2.0 * dmid * dmid
        ylbs[k] = move_lb + gamma * (max(dk, dlb) + beta * (_rot(sa, a) + _rot(a, ea)))
    order = np.argsort(ylbs)
    for kk in range(nyaw):
        k = order[kk]
        a = sa if k == yaws.shape[0] else yaws[k]
        ylb = ylbs[k]
        if exact_ties:
            if ylb > vmin + tol:
                break
        elif ylb >= vmin - 1e-12:
            break
        c = math.cos(a)
        s = math.sin(a)
        for i in range(ns):
            t = t0 if ns == 1 else t0 + (t1 - t0) * i / (ns - 1)
            x = sx + t * (ex - sx)
            y = sy + t * (ey - sy)
            if not _member_pose(spec, x, y, a, tx, ty):
                continue
            f = _cost(sx, sy, sa, x, y, a, power, beta, gamma, forced)
            v = f + _cost(x, y, a, ex, ey, ea, power, beta, gamma, False)
            if _better(v, f, vmin, bf, exact_ties, tol):
                bv = v
                bf = f
                bx = x
                by = y
                ba = a
            vmin = min(vmin, v)
        if not exact_ties and vmin <= ylb + 1e-12:
            continue
        for i in range(pb.shape[0]):
            x = tx - (c * pb[i, 0] - s * pb[i, 1])
            y = ty - (s * pb[i, 0] + c * pb[i, 1])
            f = _cost(sx, sy, sa, x, y, a, power, beta, gamma, forced)
            v = f + _cost(x, y, a, ex, ey, ea, power, beta, gamma, False)
            if _better(v, f, vmin, bf, exact_ties, tol):
                bv = v
                bf = f
                bx = x
                by = y
                ba = a
            vmin = min(vmin, v)
    return bv, bf, bx, by, ba


@njit(cache=True, nogil=True)
def _two_leg_rows(first: int, step: int, starts: np.ndarray, end: np.ndarray, tx: float,
                  ty: float, forced: bool, include_start: bool, spec: tuple, pb: np.ndarray,
                  enc: np.ndarray, yaws: np.ndarray, add_start_yaw: bool, hs: float,
                  rmin: float, rmax: float, power: int, beta: float, gamma: float,
                  tol: float, exact_ties: bool, vals: np.ndarray, firsts: np.ndarray,
                  poses: np.ndarray) -> None:
    """Batch loop of :func:`two_leg_batch` (one :func:`_best_two_leg` per start), rows
    first, first + step, ...; writes vals, firsts (m,), poses (m, 3)."""
    m = starts.shape[0]
    for k in range(first, m, step):
        v, f, x, y, a = _best_two_leg(starts[k, 0], starts[k, 1], starts[k, 2], end[0],
                                      end[1], end[2], tx, ty, forced, include_start, spec,
                                      pb, enc, yaws, add_start_yaw, hs, rmin, rmax, power,
                                      beta, gamma, tol, exact_ties)
        vals[k] = v
        firsts[k] = f
        poses[k, 0] = x
        poses[k, 1] = y
        poses[k, 2] = a


def two_leg_batch(starts: np.ndarray, end: np.ndarray, tx: float, ty: float, forced: bool,
                  include_start: bool, spec: tuple, pb: np.ndarray, enc: np.ndarray,
                  yaws: np.ndarray, add_start_yaw: bool, hs: float, rmin: float, rmax: float,
                  power: int, beta: float, gamma: float, tol: float, exact_ties: bool
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Best two-leg value (m,), its first-leg cost (m,) and pose (m, 3) for each start (m, 3)."""
    m = len(starts)
    out = (np.empty(m), np.empty(m), np.empty((m, 3)))
    run_rows(_two_leg_rows, (starts, end, tx, ty, forced, include_start, spec, pb, enc, yaws,
                             add_start_yaw, hs, rmin, rmax, power, beta, gamma, tol,
                             exact_ties, *out), m, min_rows=4)
    return out


@njit(cache=True)
def two_leg_all(start: np.ndarray, end: np.ndarray, tx: float, ty: float, forced: bool,
                include_start: bool, spec: tuple, pb: np.ndarray, yaws: np.ndarray,
                add_start_yaw: bool, hs: float, rmax: float, power: int, beta: float,
                gamma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every valid candidate of one two-leg problem: poses (M, 3), values (M,), first legs."""
    sx, sy, sa = start[0], start[1], start[2]
    t0, t1 = _seg_range(sx, sy, end[0], end[1], tx, ty, rmax)
    ns = _n_seg(sx, sy, end[0], end[1], t0, t1, hs)
    m = _n_candidates(pb, yaws, add_start_yaw, ns)
    poses = np.empty((m, 3))
    vals = np.empty(m)
    firsts = np.empty(m)
    n = 0
    for q in range(m):
        ok, x, y, a = _candidate(q, sx, sy, sa, end[0], end[1], end[2], tx, ty, spec, pb,
                                 yaws, add_start_yaw, t0, t1, ns, include_start)
        if not ok:
            continue
        f = _cost(sx, sy, sa, x, y, a, power, beta, gamma, forced)
        poses[n, 0] = x
        poses[n, 1] = y
        poses[n, 2] = a
        firsts[n] = f
        vals[n] = f + _cost(x, y, a, end[0], end[1], end[2], power, beta, gamma, False)
        n += 1
    return poses[:n], vals[:n], firsts[:n]


@njit(cache=True, inline="always")
def _lower_bounds_row(i, pts, pvals, tx, ty, x0, xm, use_p, power, gamma, rmin, rmax,
                      end_move, dlm, cy, sy, r0, rm, rl, fx, fy, fr, lb, c0, cu):
    """Row i of :func:`_lower_bounds_rows` (all yaws of point i); writes lb, c0, cu."""
    px = pts[i, 0]
    py = pts[i, 1]
    for j in range(cy.shape[0]):
        c = cy[j]
        s = sy[j]
        x = tx - (c * px - s * py)
        y = ty - (s * px + c * py)
        if fr > 0.0 and (x - fx) ** 2 + (y - fy) ** 2 > fr * fr:
            lb[i, j] = np.inf
            c0[i, j] = np.inf
            cu[i, j] = np.inf
            continue
        e0 = (x - x0[0]) ** 2 + (y - x0[1]) ** 2
        eu = (x - xm[0]) ** 2 + (y - xm[1]) ** 2
        t0 = math.sqrt(e0)
        dd = math.sqrt(eu)
        if power == 2:
            t0 = e0
            tu = eu
        else:
            tu = dd
        d0 = t0 + r0[j]
        du = tu + rm[j]
        v0 = (1.0 if d0 > 0.0 else 0.0) + gamma * d0
        vu = (1.0 if du > 0.0 else 0.0) + gamma * du
        dl1 = _dl(x, y, tx, ty, rmin, rmax)
        if power == 1:
            dlb = max(dd, dl1 + dlm)
        else:
            dmid = _dl(0.5 * (x + xm[0]), 0.5 * (y + xm[1]), tx, ty, rmin, rmax)
            dlb = max(0.5 * eu + 2.0 * dmid * dmid, dl1 * dl1 + dlm * dlm)
        vl = 1.0 + end_move + gamma * (dlb + rl[j])
        c0[i, j] = v0
        cu[i, j] = vu
        if use_p:
            p = pvals[i]
            lb[i, j] = v0 + p * vu + (1.0 - p) * vl
        else:
            lb[i, j] = v0 + vl


@njit(cache=True, inline="always")
def _lower_bounds_setup(yaws, x0, xm, beta, tx, ty, rmin, rmax, end_free):
    """Per-yaw constants shared by every row."""
    k = yaws.shape[0]
    r0 = np.empty(k)
    rm = np.empty(k)
    rl = np.empty(k)
    for j in range(k):
        r0[j] = beta * _rot(x0[2], yaws[j])
        rm[j] = beta * _rot(yaws[j], xm[2])
        rl[j] = beta * _rot2_lb(yaws[j], xm[2])
    end_move = 0.0 if end_free else 1.0
    dlm = _dl(xm[0], xm[1], tx, ty, rmin, rmax)
    return np.cos(yaws), np.sin(yaws), r0, rm, rl, end_move, dlm


@njit(cache=True, nogil=True)
def _lower_bounds_rows(first: int, step: int, pts: np.ndarray, pvals: np.ndarray,
                       yaws: np.ndarray, tx: float, ty: float, x0: np.ndarray, xm: np.ndarray,
                       use_p: bool, power: int, beta: float, gamma: float, rmin: float,
                       rmax: float, end_free: bool, fx: float, fy: float, fr: float,
                       lb: np.ndarray, c0: np.ndarray, cu: np.ndarray) -> None:
    """Lower bound of the objective for each k1 candidate (point i in B, yaw j), for the
    points i = first, first + step, ... (:func:`reachmap._rows.run_rows`).

    The candidate is X1 = T - R(yaw_j) pts[i] with p = pvals[i]. Objective: ``c0 + c_l``
    (``use_p`` False, Alg. b) or ``c0 + p c_u + (1 - p) c_l`` (eq. 13, Alg. c) where
    c_l >= 1 + [end not free] + gamma (D_lb + beta rot2_lb(yaw1, yaw_max)), D_lb from the
    annulus [rmin, rmax] around T that contains every R_m(T) body position. Candidates
    farther than ``fr`` from (fx, fy) get +inf when ``fr > 0``.

    Writes lb, c0, cu, each of shape (n, k).
    """
    n = pts.shape[0]
    cy, sy, r0, rm, rl, end_move, dlm = _lower_bounds_setup(yaws, x0, xm, beta, tx, ty, rmin,
                                                            rmax, end_free)
    for i in range(first, n, step):
        _lower_bounds_row(i, pts, pvals, tx, ty, x0, xm, use_p, power, gamma, rmin, rmax,
                          end_move, dlm, cy, sy, r0, rm, rl, fx, fy, fr, lb, c0, cu)


def lower_bounds(pts: np.ndarray, pvals: np.ndarray, yaws: np.ndarray, tx: float, ty: float,
                 x0: np.ndarray, xm: np.ndarray, use_p: bool, power: int, beta: float,
                 gamma: float, rmin: float, rmax: float, end_free: bool, fx: float,
                 fy: float, fr: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower bounds of the objective for every (point, yaw) k1 candidate; see
    :func:`_lower_bounds_rows`. Returns lb, c0, cu of shape (n, k)."""
    n, k = len(pts), len(yaws)
    out = (np.empty((n, k)), np.empty((n, k)), np.empty((n, k)))
    run_rows(_lower_bounds_rows, (pts, pvals, yaws, tx, ty, x0, xm, use_p, power, beta, gamma,
                                  rmin, rmax, end_free, fx, fy, fr, *out), n,
             min_rows=max(1, 32768 // max(1, k)))
    return out


@njit(cache=True)
def pair_cost(a: np.ndarray, b: np.ndarray, power: int, beta: float, gamma: float,
              forced: bool) -> float:
    """c(a, b) for two poses (3,)."""
    return _cost(a[0], a[1], a[2], b[0], b[1], b[2], power, beta, gamma, forced)


@njit(cache=True)
def pair_dist(a: np.ndarray, b: np.ndarray, power: int, beta: float) -> float:
    """d(a, b) for two poses (3,)."""
    return _dist(a[0], a[1], a[2], b[0], b[1], b[2], power, beta)


@njit(cache=True, inline="always")
def _tlb_one(f: int, pts: np.ndarray, pvals: np.ndarray, yaws: np.ndarray, c0: np.ndarray,
             cu: np.ndarray, tx: float, ty: float, xm: np.ndarray, use_p: bool, beta: float,
             gamma: float, rmin: float, rmax: float, end_move: float) -> float:
    k = yaws.shape[0]
    i = f // k
    j = f - i * k
    a = yaws[j]
    c = math.cos(a)
    s = math.sin(a)
    x = tx - (c * pts[i, 0] - s * pts[i, 1])
    y = ty - (s * pts[i, 0] + c * pts[i, 1])
    d = _annulus_two_leg(x, y, xm[0], xm[1], tx, ty, rmin, rmax)
    vl = 1.0 + end_move + gamma * (d + beta * _rot2_lb(a, xm[2]))
    if use_p:
        p = pvals[i]
        return c0[f] + p * cu[f] + (1.0 - p) * vl
    return c0[f] + vl


@njit(cache=True, nogil=True)
def _tlb_rows(first: int, step: int, idx: np.ndarray, pts: np.ndarray, pvals: np.ndarray,
              yaws: np.ndarray, c0: np.ndarray, cu: np.ndarray, tx: float, ty: float,
              xm: np.ndarray, use_p: bool, beta: float, gamma: float, rmin: float,
              rmax: float, end_move: float, out: np.ndarray) -> None:
    """Batch loop of :func:`tight_lower_bounds` (one :func:`_tlb_one` per index), rows
    first, first + step, ...; writes out (len(idx),)."""
    for q in range(first, idx.shape[0], step):
        out[q] = _tlb_one(idx[q], pts, pvals, yaws, c0, cu, tx, ty, xm, use_p, beta, gamma,
                          rmin, rmax, end_move)


def tight_lower_bounds(idx: np.ndarray, pts: np.ndarray, pvals: np.ndarray,
                       yaws: np.ndarray, c0: np.ndarray, cu: np.ndarray, tx: float,
                       ty: float, xm: np.ndarray, use_p: bool, beta: float, gamma: float,
                       rmin: float, rmax: float, end_free: bool) -> np.ndarray:
    """Euclidean lower bounds using the exact two-leg distance through the annulus.

    ``idx`` are flat (point, yaw) indices into the arrays of :func:`lower_bounds`.
    """
    out = np.empty(len(idx))
    run_rows(_tlb_rows, (idx, pts, pvals, yaws, c0, cu, tx, ty, xm, use_p, beta, gamma, rmin,
                         rmax, 0.0 if end_free else 1.0, out), len(idx), min_rows=512)
    return out


@njit(cache=True)
def smallest(values: np.ndarray, k: int) -> tuple[np.ndarray, bool]:
    """Indices of the k smallest of ``values`` (n,), n > k, in increasing (value, index),
    and whether they are *the* k smallest: the k-th smallest value is below the (k+1)-th,
    so that no other index could take part in the set (``numpy.argpartition(values, k)[:k]``
    is then the same set, in some order).

    One pass with a sorted buffer of the k + 1 smallest seen so far.
    """
    m = k + 1
    bv = np.empty(m)
    bi = np.empty(m, dtype=np.int64)
    cnt = 0
    for q in range(values.shape[0]):
        x = values[q]
        if cnt == m:
            if not x < bv[m - 1]:
                continue
            pos = m - 1
        else:
            pos = cnt
            cnt += 1
        while pos > 0 and bv[pos - 1] > x:  # equal values keep their index order
            bv[pos] = bv[pos - 1]
            bi[pos] = bi[pos - 1]
            pos -= 1
        bv[pos] = x
        bi[pos] = q
    return bi[:k].copy(), bool(bv[k - 1] < bv[k])
