"""Batch EPMC inverse kinematics (tool pointing), compiled with numba.

The point at distance d along the tool axis from the tip must be the target, d free in
[eps_min, eps_max]: Levenberg-Marquardt on the 3-D error in (q, d) with a null-space pull
towards mid-range joints (:func:`_pointat_one`), optionally stopped at the first iterate
that already satisfies EPMC with a given quality; or (``cone=True``, what the map builder
uses) the point at distance d along a direction inside the pointing cone, LM in (q, d,
cone angles) with every bound (joint limits, band, cone edge) held by clamping and an
active set, so solutions at several bounds at once are reachable (:func:`_pointcone_one`);
or, from solutions that collide, the max-min refinement of the EPMC margins with the
arm's clearance from the body as one more margin (:func:`_pointat_refine`, the step of
:mod:`reachmap.ik._maxmin`).

Every seed's result is returned (seeds (n, s, nq), rows with NaN skipped), so the caller
can check collisions and keep the best collision-free solution; ``ok`` is judged on EPMC
itself (distance band and pointing tolerance, :func:`_pointat_verdict`), not on the
solver's residual. The one batch kernel is :func:`_epmc_batch` (the three solvers, chosen
by a kind flag); the argument tuples are those of :mod:`reachmap.ik._common`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from reachmap._arraycopy import copy_into
from reachmap._rows import run_rows
from reachmap.constraints.epmc import _epmc_margins
from reachmap.errors import InputError
from reachmap.ik._common import (
    _NO_SPHERES,
    _alloc,
    _arm_clear,
    _chain_tuple,
    _clamp,
    _empty_seed,
    _fk_ch,
    _frame_ch,
    _frame_tuple,
    _jl_margin,
    _rows,
    _seeds,
    _spheres_tuple,
)
from reachmap.ik._maxmin import _REFINE_GOOD, _maxmin_mu0, _maxmin_propose, _maxmin_scratch
from reachmap.ik._results import PointAtResult
from reachmap.model.kinematics import _mv3, _point_jacobian
from reachmap.model.robot import RobotModel
from reachmap.runtime import configure

__all__ = ["solve_pointat_batch", "solve_pointat_clear_batch"]

# the solver of each kind of _epmc_batch
_POINTAT, _POINTCONE, _POINTAT_CLEAR = 0, 1, 2

# no aims (the cone and clear EPMC solvers)
_NO_AIMS = np.zeros((0, 0, 3))


class _EpmcSettings(NamedTuple):
    """Scalar settings of :func:`_epmc_batch` (a numba record: every field always of the
    type given here, so the kernel compiles once)."""

    eps_min: float  # distance band of EPMC [m] (the verdict)
    eps_max: float
    tol_rad: float  # pointing tolerance [rad] (the verdict)
    max_iter: int  # LM iterations (point-at, cone: per pass); refinement steps (clear)
    tol: float  # residual [m] at which LM stops
    lam: float  # initial LM damping
    k_null: float  # null-space pull towards mid-range joints (point-at)
    stop: float  # stop at the first iterate of this EPMC quality (point-at; 0: off)
    dmin: float  # distance bounds of the cone solver [m] (a hair inside the band)
    dmax: float
    th_max: float  # cone half-angle of the cone solver [rad] (a hair inside the tolerance)
    inner: float  # cone solver's first pass: fraction of band and cone kept free
    jl_inner: float  # ... and of every joint's half-range


# ------------------------------------------------------------------------ kernels


@nb.njit(cache=True)
def _solve3(A, b):
    """Solve the 3x3 SPD system A x = b (Cramer's rule is fine for a damped J J^T)."""
    det = (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
           - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
           + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))
    x = np.empty(3)
    inv = 1.0 / det
    x[0] = inv * (b[0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
                  - A[0, 1] * (b[1] * A[2, 2] - A[1, 2] * b[2])
                  + A[0, 2] * (b[1] * A[2, 1] - A[1, 1] * b[2]))
    x[1] = inv * (A[0, 0] * (b[1] * A[2, 2] - A[1, 2] * b[2])
                  - b[0] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
                  + A[0, 2] * (A[1, 0] * b[2] - b[1] * A[2, 0]))
    x[2] = inv * (A[0, 0] * (A[1, 1] * b[2] - b[1] * A[2, 1])
                  - A[0, 1] * (A[1, 0] * b[2] - b[1] * A[2, 0])
                  + b[0] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))
    return x


@nb.njit(cache=True)
def _pointat_residual(q, t, ch, fr, target, dmid, dhalf, oR, op, a, pt, e, R):
    """Residual e = target - (tip + d a) with d = dmid + dhalf sin(t); returns |e|.
    R (3, 3) is scratch for the tool rotation."""
    _fk_ch(q, ch, oR, op, np.int64(0))
    _frame_ch(oR, op, ch, fr, R, pt)  # pt: the tip, first
    _mv3(R, fr[3], a)
    d = dmid + dhalf * math.sin(t)
    for r in range(3):
        pt[r] = pt[r] + d * a[r]
        e[r] = target[r] - pt[r]
    return math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])


@nb.njit(cache=True, inline="always")
def _epmc_quality(dist, ang, dmin, dmax, tol_rad):
    """min(band margin, pointing margin), each at most 1, of the tool at distance dist [m]
    and angle ang [rad] (:func:`~reachmap.constraints.epmc._epmc_margins`)
    from the MPOI; >= 0 iff EPMC
    holds."""
    half = 0.5 * (dmax - dmin)
    band = min(dist - dmin, dmax - dist) / half
    return min(band, 1.0 - ang / tol_rad if tol_rad > 0 else 1.0)


@nb.njit(cache=True)
def _pointat_one(q0, ch, fr, target, dmin, dmax, max_iter, tol, lam, k_null, goal, tol_rad,
                 stop, qout):
    """Levenberg-Marquardt for 'tip + d * axis = target' with d in [dmin, dmax].

    d = dmid + dhalf sin(t) keeps d inside the band without clamping; joints are clamped to
    their limits; the damping adapts (halved after a successful step, quadrupled after a
    rejected one). Once the residual is below 1e-3 m a small null-space pull towards
    mid-range joints is added. Each iteration costs one FK (plus one for the trial).
    With ``stop`` > 0 the iteration ends at the first iterate (the seed included) whose EPMC
    quality for the MPOI ``goal`` (band and pointing margins, tolerance ``tol_rad``) is at
    least ``stop``: the valid configuration nearest the seed along the path, which keeps
    a collision-free seed's clearance where the converged one may collide.
    Returns (d [m], residual [m]) of the best iterate, written to qout.
    """
    axis, jtype, support, lower, upper = ch[3], ch[4], ch[7], ch[8], ch[9]
    fj = fr[0]
    nj = q0.shape[0]
    q = q0.copy()
    _clamp(q, lower, upper)
    dmid = 0.5 * (dmin + dmax)
    dhalf = 0.5 * (dmax - dmin)
    t = 0.0
    oR = np.empty((nj, 3, 3))
    op = np.empty((nj, 3))
    J = np.empty((6, nj))
    Ja = np.empty((3, nj + 1))
    A = np.empty((3, 3))
    qmid = 0.5 * (lower + upper)
    a = np.empty(3)
    pt = np.empty(3)
    e = np.empty(3)
    z = np.zeros(nj + 1)
    Jz = np.empty(3)
    qt = np.empty(nj)
    a2 = np.empty(3)
    pt2 = np.empty(3)
    e2 = np.empty(3)
    tip = np.empty(3)
    Rs = np.empty((3, 3))
    mu = lam
    err = _pointat_residual(q, t, ch, fr, target, dmid, dhalf, oR, op, a, pt, e, Rs)
    for _ in range(max_iter):
        if err < tol:
            break
        if stop > 0.0:
            d = dmid + dhalf * math.sin(t)
            for r in range(3):
                tip[r] = pt[r] - d * a[r]
            dist, ang = _epmc_margins(tip, a, goal)
            if _epmc_quality(dist, ang, dmin, dmax, tol_rad) >= stop:
                break
        _point_jacobian(oR, op, axis, jtype, support, fj, pt, J)
        ct = dhalf * math.cos(t)
        for r in range(3):
            for k in range(nj):
                Ja[r, k] = J[r, k]
            Ja[r, nj] = a[r] * ct
        # active set: a joint at a limit whose steepest-descent direction points outward is
        # frozen (its column dropped), so the others are not held back by the clamping
        for k in range(nj):
            g = Ja[0, k] * e[0] + Ja[1, k] * e[1] + Ja[2, k] * e[2]
            if (q[k] <= lower[k] and g < 0.0) or (q[k] >= upper[k] and g > 0.0):
                for r in range(3):
                    Ja[r, k] = 0.0
        for r in range(3):
            for c in range(3):
                s = 0.0
                for k in range(nj + 1):
                    s += Ja[r, k] * Ja[c, k]
                A[r, c] = s + (mu * mu if r == c else 0.0)
        y = _solve3(A, e)
        use_null = err < 1e-3 and k_null > 0
        if use_null:
            for k in range(nj):
                h = 0.5 * (upper[k] - lower[k])
                z[k] = k_null * (qmid[k] - q[k]) / (h * h) if h > 0 else 0.0
            for r in range(3):
                acc = 0.0
                for k in range(nj + 1):
                    acc += Ja[r, k] * z[k]
                Jz[r] = acc
            w = _solve3(A, Jz)
        for k in range(nj + 1):
            step = 0.0
            if use_null:
                step = z[k]
                for r in range(3):
                    step -= Ja[r, k] * w[r]
            for r in range(3):
                step += Ja[r, k] * y[r]
            if k < nj:
                qt[k] = q[k] + step
            else:
                t2 = t + step
        _clamp(qt, lower, upper)
        err2 = _pointat_residual(qt, t2, ch, fr, target, dmid, dhalf, oR, op, a2, pt2, e2, Rs)
        if err2 < err:
            copy_into(q, qt)
            t = t2
            err = err2
            for r in range(3):
                a[r] = a2[r]
                pt[r] = pt2[r]
                e[r] = e2[r]
            mu = max(mu * 0.5, 1e-5)
        else:
            mu *= 4.0
            if mu > 10.0:
                break
            # restore the joint frames of the current iterate for the next Jacobian
            _pointat_residual(q, t, ch, fr, target, dmid, dhalf, oR, op, a, pt, e, Rs)
    copy_into(qout, q)
    return dmid + dhalf * math.sin(t), err


@nb.njit(cache=True)
def _tool_margins(q, ch, fr, target, oR, op, R, p, a):
    """(distance [m], angle [rad]) of the tool at q from the MPOI ``target`` (3,)
    (:func:`~reachmap.constraints.epmc._epmc_margins`); leaves the FK of q in oR, op and the tool
    pose in R (3, 3), p (3,), its axis in a (3,)."""
    _fk_ch(q, ch, oR, op, np.int64(0))
    _frame_ch(oR, op, ch, fr, R, p)
    _mv3(R, fr[3], a)
    return _epmc_margins(p, a, target)


@nb.njit(cache=True)
def _pointat_verdict(q, ch, fr, target, eps_min, eps_max, tol_rad, oR, op, R, p, a, ok,
                     quality, aux, j):
    """EPMC of the solution q of seed j: writes aux[j] (distance, angle), ok[j] and
    quality[j] (min of the joint-limit, band and pointing margins) of one target's rows."""
    dist, ang = _tool_margins(q, ch, fr, target, oR, op, R, p, a)
    aux[j, 0] = dist
    aux[j, 1] = ang
    if eps_min <= dist <= eps_max and ang <= tol_rad:
        ok[j] = True
        quality[j] = min(_jl_margin(q, ch[8], ch[9]),
                         _epmc_quality(dist, ang, eps_min, eps_max, tol_rad))


@nb.njit(cache=True)
def _cone_point(q, d, th, ph, ch, fr, target, oR, op, R, tip, a, u, v, w, pt, e):
    """FK of q, the tool frame's axis a, cone directions u, v (3,) and the aim direction
    w = cos(th) a + sin(th) (cos(ph) u + sin(ph) v), the point pt = tip + d w and the
    residual e = target - pt (all in B); returns |e| [m]."""
    _fk_ch(q, ch, oR, op, np.int64(0))
    _frame_ch(oR, op, ch, fr, R, tip)
    _mv3(R, fr[3], a)
    _mv3(R, fr[4], u)
    _mv3(R, fr[5], v)
    c, s, cp, sp = math.cos(th), math.sin(th), math.cos(ph), math.sin(ph)
    err = 0.0
    for r in range(3):
        w[r] = c * a[r] + s * (cp * u[r] + sp * v[r])
        pt[r] = tip[r] + d * w[r]
        e[r] = target[r] - pt[r]
        err += e[r] * e[r]
    return math.sqrt(err)


@nb.njit(cache=True)
def _cone_lm(q, x, lower, upper, lo3, hi3, ch, fr, target, max_iter, tol, lam):
    """Levenberg-Marquardt for 'tip + d w = target' over (q, x = (d, th, ph)) from (q, x),
    every variable clamped to [lower, upper] (joints) and [lo3, hi3] (d, th, ph); a
    variable at a bound whose steepest-descent direction points outward is frozen for the
    step. The step is the damped minimum-norm step of the 3-row problem (damping halved
    after an accepted step, quadrupled after a rejected one). Leaves the best iterate in
    q, x; returns its residual [m]."""
    axis, jtype, support = ch[3], ch[4], ch[7]
    fj = fr[0]
    nj = q.shape[0]
    nv = nj + 3
    _clamp(q, lower, upper)
    for k in range(3):
        x[k] = min(max(x[k], lo3[k]), hi3[k])
    oR = np.empty((nj, 3, 3))
    op = np.empty((nj, 3))
    R = np.empty((3, 3))
    J = np.empty((6, nj))
    Ja = np.empty((3, nv))
    A = np.empty((3, 3))
    tip = np.empty(3)
    a = np.empty(3)
    u = np.empty(3)
    v = np.empty(3)
    w = np.empty(3)
    pt = np.empty(3)
    e = np.empty(3)
    xt = np.empty(3)
    qt = np.empty(nj)
    # the trial's frames go to a second set, swapped with the first on acceptance, so a
    # rejected step leaves the current iterate's frames as they were
    oR2, op2, R2 = np.empty((nj, 3, 3)), np.empty((nj, 3)), np.empty((3, 3))
    tip2, a2, u2, v2 = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    w2, pt2, e2 = np.empty(3), np.empty(3), np.empty(3)
    err = _cone_point(q, x[0], x[1], x[2], ch, fr, target, oR, op, R, tip, a, u, v, w, pt, e)
    mu = lam
    for _ in range(max_iter):
        if err < tol:
            break
        _point_jacobian(oR, op, axis, jtype, support, fj, pt, J)
        c, s, cp, sp = math.cos(x[1]), math.sin(x[1]), math.cos(x[2]), math.sin(x[2])
        for r in range(3):
            for k in range(nj):
                Ja[r, k] = J[r, k]
            Ja[r, nj] = w[r]
            Ja[r, nj + 1] = x[0] * (-s * a[r] + c * (cp * u[r] + sp * v[r]))
            Ja[r, nj + 2] = x[0] * s * (-sp * u[r] + cp * v[r])
        for k in range(nv):
            g = Ja[0, k] * e[0] + Ja[1, k] * e[1] + Ja[2, k] * e[2]
            if k < nj:
                at_lo, at_hi = q[k] <= lower[k], q[k] >= upper[k]
            else:
                at_lo, at_hi = x[k - nj] <= lo3[k - nj], x[k - nj] >= hi3[k - nj]
            if (at_lo and g < 0.0) or (at_hi and g > 0.0):
                for r in range(3):
                    Ja[r, k] = 0.0
        for r in range(3):
            for cc in range(3):
                acc = 0.0
                for k in range(nv):
                    acc += Ja[r, k] * Ja[cc, k]
                A[r, cc] = acc + (mu * mu if r == cc else 0.0)
        y = _solve3(A, e)
        for k in range(nv):
            step = Ja[0, k] * y[0] + Ja[1, k] * y[1] + Ja[2, k] * y[2]
            if k < nj:
                qt[k] = q[k] + step
            else:
                xt[k - nj] = min(max(x[k - nj] + step, lo3[k - nj]), hi3[k - nj])
        _clamp(qt, lower, upper)
        err2 = _cone_point(qt, xt[0], xt[1], xt[2], ch, fr, target, oR2, op2, R2, tip2, a2,
                           u2, v2, w2, pt2, e2)
        if err2 < err:
            copy_into(q, qt)
            copy_into(x, xt)
            err = err2
            mu = max(mu * 0.5, 1e-6)
            oR, oR2, op, op2, R, R2 = oR2, oR, op2, op, R2, R
            tip, tip2, a, a2, u, u2, v, v2 = tip2, tip, a2, a, u2, u, v2, v
            w, w2, pt, pt2, e, e2 = w2, w, pt2, pt, e2, e
        else:
            mu *= 4.0
            if mu > 10.0:
                break
    return err


@nb.njit(cache=True)
def _pointcone_one(q0, ch, fr, target, dmin, dmax, th_max, inner, jl_inner, max_iter, tol,
                   lam, qout):
    """EPMC by :func:`_cone_lm`: the aim direction w is free inside the pointing cone
    (angle th <= th_max [rad] from the tool axis, about it by ph), d in [dmin, dmax] [m],
    joints in their limits, so solutions with joints at a limit, the distance at the
    band's end and the axis at the cone's edge together are reachable.

    The solver stops at the first point of the bounds it reaches, often at the cone's
    edge. With ``inner`` or ``jl_inner`` > 0 a first pass runs inside shrunk bounds (band
    and cone shrunk by the fraction ``inner`` of their half-widths, joints kept
    ``jl_inner`` of their half-ranges off their limits), which gives a witness with those
    margins wherever one is near; only if it fails, a second from its end point inside
    the full bounds. The start (d, th, ph) is the seed's own:
    the distance and direction of the target from its tip. Writes the best iterate to
    qout; returns its residual [m].
    """
    lower, upper = ch[8], ch[9]
    nj = q0.shape[0]
    q = q0.copy()
    _clamp(q, lower, upper)
    oR = np.empty((nj, 3, 3))
    op = np.empty((nj, 3))
    R = np.empty((3, 3))
    tip = np.empty(3)
    a = np.empty(3)
    u = np.empty(3)
    v = np.empty(3)
    w = np.empty(3)
    pt = np.empty(3)
    e = np.empty(3)
    x = np.empty(3)  # (d, th, ph)
    # the seed's tip, axis and cone directions (th = 0: w is the axis)
    _cone_point(q, 0.0, 0.0, 0.0, ch, fr, target, oR, op, R, tip, a, u, v, w, pt, e)
    dx = target - tip
    dist = math.sqrt(dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2])
    ca = (dx[0] * a[0] + dx[1] * a[1] + dx[2] * a[2]) / max(dist, 1e-12)
    x[0] = dist
    x[1] = math.acos(min(max(ca, -1.0), 1.0))
    x[2] = math.atan2(dx[0] * v[0] + dx[1] * v[1] + dx[2] * v[2],
                      dx[0] * u[0] + dx[1] * u[1] + dx[2] * u[2])
    half = 0.5 * (dmax - dmin)
    lo3 = np.array([dmin + inner * half, 0.0, -np.inf])
    hi3 = np.array([dmax - inner * half, (1.0 - inner) * th_max, np.inf])
    lo_in = lower + jl_inner * 0.5 * (upper - lower)
    hi_in = upper - jl_inner * 0.5 * (upper - lower)
    err = np.inf
    if inner > 0.0 or jl_inner > 0.0:
        err = _cone_lm(q, x, lo_in, hi_in, lo3, hi3, ch, fr, target, max_iter, tol, lam)
    if err >= tol:
        lo3[0], hi3[0], hi3[1] = dmin, dmax, th_max
        err = _cone_lm(q, x, lower, upper, lo3, hi3, ch, fr, target, max_iter, tol, lam)
    copy_into(qout, q)
    return err


@nb.njit(cache=True)
def _epmc_pieces(q, ch, fr, target, dmin, dmax, tol_rad, oR, op, R, p, a, v):
    """The three EPMC margins of q, written to v (3,): (dist - dmin) / half band,
    (dmax - dist) / half band, 1 - angle / tol; returns their minimum (>= 0 iff EPMC
    holds). Leaves the FK of q in oR, op."""
    dist, ang = _tool_margins(q, ch, fr, target, oR, op, R, p, a)
    half = 0.5 * (dmax - dmin)
    v[0] = (dist - dmin) / half
    v[1] = (dmax - dist) / half
    v[2] = 1.0 - ang / tol_rad
    return min(v[0], v[1], v[2])


@nb.njit(cache=True)
def _pointat_refine(q, ch, fr, target, dmin, dmax, tol_rad, iters, good, sph):
    """Maximise min(three EPMC margins, arm clearance / half band) from q by the proximal
    max-min steps of :mod:`reachmap.ik._maxmin` (forward-difference gradients of the EPMC
    margins, the exact gradient of the clearance of the least sphere-box pair, see
    :func:`~reachmap.model.clearance._arm_clearance`). Joints are clamped to their limits, not
    kept off them (EPMC's border needs joints at a limit). Leaves the best point in q;
    returns its value: >= 0 iff EPMC holds and the spheres clear the boxes."""
    lower, upper = ch[8], ch[9]
    nj = q.shape[0]
    oR = np.empty((nj, 3, 3))
    op = np.empty((nj, 3))
    R = np.empty((3, 3))
    p = np.empty(3)
    a = np.empty(3)
    scale = 0.5 * (dmax - dmin)
    v, vt, G, vs, Gs, ga, gat, d, qt = _maxmin_scratch(4, nj)
    _clamp(q, lower, upper)
    hq = _epmc_pieces(q, ch, fr, target, dmin, dmax, tol_rad, oR, op, R, p, a, v)
    v[3] = _arm_clear(oR, op, ch, sph, scale, ga) / scale
    hq = min(hq, v[3])
    mu = -1.0
    for _it in range(iters):
        if hq >= good:
            break
        for k in range(nj):
            copy_into(qt, q)
            hk = 1e-7
            if qt[k] + hk > upper[k]:
                hk = -hk
            qt[k] += hk
            _epmc_pieces(qt, ch, fr, target, dmin, dmax, tol_rad, oR, op, R, p, a, vt)
            for i in range(3):
                G[i, k] = (vt[i] - v[i]) / hk
            G[3, k] = ga[k] / scale
        if mu < 0.0:
            mu = _maxmin_mu0(v, G, np.int64(4))
        accepted = False
        for _ls in range(10):
            if not _maxmin_propose(v, G, np.int64(4), hq, mu, q, lower, upper, vs, Gs, d, qt):
                break
            ht = _epmc_pieces(qt, ch, fr, target, dmin, dmax, tol_rad, oR, op, R, p, a, vt)
            vt[3] = _arm_clear(oR, op, ch, sph, scale, gat) / scale
            ht = min(ht, vt[3])
            if ht > hq:
                copy_into(q, qt)
                copy_into(v, vt)
                hq = ht
                copy_into(ga, gat)
                mu = min(mu * 2.0, 1e3)
                accepted = True
                break
            mu *= 0.25
        if not accepted:
            break
    return hq


@nb.njit(cache=True, nogil=True)
def _epmc_batch(first, step, kind, seeds, targets, aims, ch, fr, sph, st, qout, ok, quality, aux):
    """The batch loop of the EPMC solvers: every seed j of the targets i = first,
    first + step, ... solved by the solver ``kind`` (``_POINTAT``: :func:`_pointat_one` aiming at
    ``aims[i, j]``; ``_POINTCONE``: :func:`_pointcone_one`; ``_POINTAT_CLEAR``:
    :func:`_pointat_refine` with the spheres ``sph``), then judged on EPMC for the MPOI
    ``targets[i]`` (:func:`_pointat_verdict`). seeds (n, s, nq), targets (n, 3) [m],
    aims (n, s, 3) [m] (only ``_POINTAT``); writes qout (n, s, nq), ok, quality (n, s) and
    aux (n, s, 2) (distance [m], angle [rad])."""
    _, s, nj = seeds.shape
    for i in range(first, seeds.shape[0], step):
        qtmp = np.empty(nj)
        av = np.empty(3)
        oR = np.empty((nj, 3, 3))
        op = np.empty((nj, 3))
        R = np.empty((3, 3))
        p = np.empty(3)
        for j in range(s):
            if _empty_seed(seeds, i, j, qout, ok, quality, aux):
                continue
            if kind == _POINTAT:
                _pointat_one(seeds[i, j], ch, fr, aims[i, j], st.eps_min, st.eps_max,
                             st.max_iter, st.tol, st.lam, st.k_null, targets[i], st.tol_rad,
                             st.stop, qtmp)
            elif kind == _POINTCONE:
                _pointcone_one(seeds[i, j], ch, fr, targets[i], st.dmin, st.dmax, st.th_max,
                               st.inner, st.jl_inner, st.max_iter, st.tol, st.lam, qtmp)
            else:
                copy_into(qtmp, seeds[i, j])
                _pointat_refine(qtmp, ch, fr, targets[i], st.eps_min, st.eps_max, st.tol_rad,
                                st.max_iter, _REFINE_GOOD, sph)
            copy_into(qout[i, j], qtmp)
            _pointat_verdict(qtmp, ch, fr, targets[i], st.eps_min, st.eps_max, st.tol_rad,
                             oR, op, R, p, av, ok[i], quality[i], aux[i], j)


# ------------------------------------------------------------------------ public API


def _epmc_settings(robot: RobotModel, *, max_iter: int, tol: float = 0.0, lam: float = 0.0,
                   k_null: float = 0.0, stop: float = 0.0, dmin: float = 0.0,
                   dmax: float = 0.0, th_max: float = 0.0, inner: float = 0.0,
                   jl_inner: float = 0.0) -> _EpmcSettings:
    task = robot.config.task
    return _EpmcSettings(float(task.eps_min), float(task.eps_max),
                         math.radians(task.pointing_tol_deg), int(max_iter), float(tol),
                         float(lam), float(k_null), float(stop), float(dmin), float(dmax),
                         float(th_max), float(inner), float(jl_inner))


def _run_epmc(robot: RobotModel, kind: int, t: np.ndarray, s: np.ndarray, aims: np.ndarray,
              sph: tuple, st: _EpmcSettings) -> PointAtResult:
    q, ok, qual, aux = _alloc(s.shape[0], s.shape[1], robot.nq)
    args = (kind, s, t, aims, _chain_tuple(robot), _frame_tuple(robot.tool, robot.tool_axis),
            sph, st, q, ok, qual, aux)
    run_rows(_epmc_batch, args, s.shape[0])
    return PointAtResult(q, ok, qual, aux[..., 0], aux[..., 1])


def solve_pointat_batch(robot: RobotModel, targets: np.ndarray, seeds: np.ndarray, *,
                        max_iter: int = 60, tol: float = 1e-4, lam: float = 1e-3,
                        k_null: float = 0.01, aims: np.ndarray | None = None,
                        stop: float = 0.0, cone: bool = False,
                        cone_margins: tuple[float, float] = (0.0, 0.0)) -> PointAtResult:
    """EPMC IK: tool tip at distance d in [eps_min, eps_max] from the target, axis through it.

    Args:
        robot: the robot (its task thresholds give the band and the pointing tolerance).
        targets: MPOI positions in B [m], shape (n, 3); acceptance is judged against them.
        seeds: start configurations [rad], shape (n, s, nq) or (n, nq).
        max_iter: Levenberg-Marquardt iterations (with ``cone``: per pass).
        tol: residual [m] at which an iteration stops.
        lam: initial damping.
        k_null: null-space pull towards mid-range joints once the residual is < 1 mm.
        aims: optional points the axis is steered through instead, (n, s, 3) [m]: an aim a
            few mm beside the MPOI uses the pointing tolerance to reach a little further.
        stop: if > 0, end each solve at the first iterate (the seed included) whose EPMC
            quality (min of the band and pointing margins, each in [0, 1]) reaches it.
        cone: solve for the aim direction as well (:func:`_pointcone_one`): the target
            must lie on a ray from the tip inside the pointing cone, at a distance in the
            band, so a solution may sit at the cone's edge, the band's end and joint
            limits together (``max_iter`` iterations per pass, residual 1e-7 m;
            ``tol``, ``lam``, ``k_null``, ``aims`` and ``stop`` do not apply).
        cone_margins: with ``cone``, (fraction of the band's and the cone's half-widths,
            fraction of every joint's half-range) that a first pass keeps free; the full
            bounds are used from where it ends only if it fails (:func:`_pointcone_one`).

    Returns:
        one :class:`PointAtResult` per seed.

    Raises:
        InputError: on arrays of the wrong shape or a cone margin outside [0, 1).
    """
    configure()
    t = _rows(targets, "targets", 3)
    s = _seeds(robot, seeds, t.shape[0])
    if cone:
        try:
            cm = tuple(float(v) for v in cone_margins)
        except (TypeError, ValueError) as err:
            raise InputError(f"cone_margins must be two fractions in [0, 1), got "
                             f"{cone_margins!r}") from err
        if len(cm) != 2 or not all(0.0 <= v < 1.0 for v in cm):
            raise InputError(f"cone_margins must be two fractions in [0, 1), got {cone_margins}")
        task = robot.config.task
        tol_rad = math.radians(task.pointing_tol_deg)
        # bounds a hair inside the constraint, so a converged solution (residual 1e-7 m, an
        # angle error below 2e-6 rad at 5 cm) passes the exact verdict
        st = _epmc_settings(robot, max_iter=max_iter, tol=1e-7, lam=1e-3,
                            dmin=task.eps_min + 1e-5, dmax=task.eps_max - 1e-5,
                            th_max=tol_rad * (1.0 - 1e-4), inner=cm[0], jl_inner=cm[1])
        return _run_epmc(robot, _POINTCONE, t, s, _NO_AIMS, _NO_SPHERES, st)
    if aims is None:
        # a copy, always writable (np.ascontiguousarray would hand back the read-only
        # broadcast view when it is already contiguous: one seed per target, another
        # kernel signature, compiled again)
        a = np.broadcast_to(t[:, None, :], (s.shape[0], s.shape[1], 3)).copy()
    else:
        a = np.ascontiguousarray(np.asarray(aims, dtype=np.float64))
        if a.shape != (s.shape[0], s.shape[1], 3):
            raise InputError(f"aims must have shape {(s.shape[0], s.shape[1], 3)}, "
                             f"got {a.shape}")
    st = _epmc_settings(robot, max_iter=max_iter, tol=tol, lam=lam, k_null=k_null, stop=stop)
    return _run_epmc(robot, _POINTAT, t, s, a, _NO_SPHERES, st)


def solve_pointat_clear_batch(robot: RobotModel, targets: np.ndarray, seeds: np.ndarray, *,
                              iters: int = 40) -> PointAtResult:
    """EPMC solutions kept clear of the body, from solutions that collide.

    Each seed is refined by max-min steps on the three EPMC margins and the arm's
    clearance from the boxes fixed to the body (:mod:`reachmap.model.clearance`), the latter
    divided by half the distance band. ``ok``, ``quality``, ``distance`` and ``angle`` as
    in :func:`solve_pointat_batch`; collisions are not checked here.

    Args:
        targets: MPOIs in B [m], shape (n, 3).
        seeds: start configurations [rad], shape (n, s, nq) or (n, nq).
        iters: refinement steps.

    Raises:
        InputError: on arrays of the wrong shape.
    """
    configure()
    t = _rows(targets, "targets", 3)
    s = _seeds(robot, seeds, t.shape[0])
    st = _epmc_settings(robot, max_iter=iters)
    return _run_epmc(robot, _POINTAT_CLEAR, t, s, _NO_AIMS, _spheres_tuple(robot), st)
