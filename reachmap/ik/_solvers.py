"""Batch inverse kinematics, compiled with numba, for the three constraint kinds.

* full pose of a frame (:func:`solve_pose_batch`): damped least squares (DLS) on the
  6-D pose error, joint limits by clamping;
* tool pointing (:func:`solve_pointat_batch`, for EPMC): the point at distance d along the
  tool axis from the tip must be the target, d free in [eps_min, eps_max]; DLS on the
  3-D error in (q, d) with a null-space pull towards mid-range joints, optionally stopped
  at the first iterate that already satisfies EPMC with a given quality; or
  (``cone=True``, what the map builder uses) the point at distance d along a direction
  inside the pointing cone, DLS in (q, d, cone angles) with every bound (joint limits,
  band, cone edge) held by clamping and an active set, so solutions at several bounds
  at once are reachable;
* camera view (:func:`solve_view_batch`, for NSV): gradient ascent of a soft minimum of the
  normalised NSV margins (coverage margin / r, (area ratio - delta) / delta) plus a small
  multiple of the joint-limit margin, from each seed; where it fails, optionally a max-min
  refinement (:func:`_view_refine`: proximal steps on the exact minimum of the five smooth
  NSV margins and the joint-limit margin, each the solution of a small QP,
  :func:`_minmax_step`), and, when the refined view is hidden by the body, again with the
  body's clearance of the view rays as a seventh margin.

Every batch function takes several seeds per target (``seeds`` of shape (n, s, nq); rows
with NaN are skipped), runs the solver from each, and returns every seed's result, so the
caller can check collisions and keep the best collision-free solution. Acceptance
(``ok``) is always judged on the real constraint (EPMC with its distance band and
pointing tolerance, NSV with coverage, area ratio and the body-occlusion test), not on
the solver's residual.

Kernels are private and pure; the public functions check their inputs (raising
:class:`~reachmap.errors.InputError`), convert to contiguous float64 and call one of three
kernels, the only places with a batch loop: :func:`_epmc_batch` (the three EPMC solvers,
chosen by a kind flag), :func:`_nsv_batch` (the two NSV solvers) and :func:`_pose_batch`.
They are serial, release the GIL and run on numba's thread count through
:func:`~reachmap.model.kinematics.run_rows`. Each kernel is compiled for one signature,
and only when first called (a command that only plans compiles no view solver). The
kernels take their arguments grouped (see :func:`_chain_tuple` and the ``_*Settings`` records):

* ``ch``: the chain's arrays (parent, rot, pos, axis, jtype, base_rot, base_pos,
  support, lower, upper), see :class:`~reachmap.model.kinematics.Chain`;
* ``fr``: a frame on the chain (joint, rotation (3, 3), position (3,) in the joint's
  frame) with the tool axis (3,) and two unit vectors completing it to a basis (zeros
  for the camera);
* ``cam``: the camera intrinsics (fx, fy, cx, cy [px], width, height [px]);
* ``occ``: the body's boxes for the occlusion test (frames (nb, 4, 4), half extents
  (nb, 3) [m]);
* ``sph``: the arm's spheres and the boxes they are kept clear of
  (:class:`~reachmap.model.clearance.ArmSpheres`: joint, centre, radius, mask, group,
  group_centre, group_radius, box_T, box_half);
* ``st``: the solver's scalar settings (:class:`_EpmcSettings`, :class:`_NsvSettings`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from reachmap.constraints.epmc import _epmc_margins
from reachmap.constraints.nsv import _area_ratio, _nsv_margins, _side_margin
from reachmap.constraints.occlusion import _view_blocked, _view_clearance
from reachmap.errors import InputError
from reachmap.ik._results import IKResult, PointAtResult, PoseResult, ViewResult
from reachmap.model.clearance import _arm_clearance
from reachmap.model.kinematics import (
    _fk,
    _frame_pose,
    _frame_pose_into,
    _mv3,
    _point_jacobian,
    chain_args,
    run_rows,
)
from reachmap.model.robot import RobotModel
from reachmap.runtime import configure

__all__ = [
    "CHUNK",
    "IKResult",
    "PointAtResult",
    "PoseResult",
    "ViewResult",
    "roll_variants",
    "solve_pointat_batch",
    "solve_pointat_clear_batch",
    "solve_pose_batch",
    "solve_view_batch",
    "solve_view_clear_batch",
    "tool_roll_joints",
]

# kept for callers of the former prange kernels' chunk size; the batch kernels now take
# interleaved pieces (reachmap.model.kinematics.run_rows)
CHUNK = 1

# the solver of each kind of the two family kernels
_POINTAT, _POINTCONE, _POINTAT_CLEAR = 0, 1, 2  # _epmc_batch
_VIEW, _VIEW_CLEAR = 0, 1  # _nsv_batch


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


class _NsvSettings(NamedTuple):
    """Scalar settings of :func:`_nsv_batch` (a numba record, see :class:`_EpmcSettings`)."""

    delta: float  # least area ratio of NSV
    n_ring: int  # occlusion test: samples on the TROI boundary
    max_iter: int  # ascent iterations (view); refinement steps (clear)
    good: float  # stop once the quality reaches this (view)
    refine_iters: int  # max-min refinement steps after a failed ascent (view; 0: off)
    refine_seeds: int  # ... for the first this many seeds of a disc
    occ_seeds: int  # ... of which this many hidden views are refined against the body
    occ_ring: int  # clear: boundary samples of the view rays' clearance margin (0: off)


def _chain_tuple(robot: RobotModel) -> tuple:
    """The chain's arrays as the kernels take them (``ch``), each contiguous."""
    ch = robot.chain
    c = np.ascontiguousarray
    return (c(ch.parent, dtype=np.int64), c(ch.rot, dtype=np.float64),
            c(ch.pos, dtype=np.float64), c(ch.axis, dtype=np.float64),
            c(ch.jtype, dtype=np.int64), c(ch.base_rot, dtype=np.float64),
            c(ch.base_pos, dtype=np.float64), c(ch.support, dtype=np.bool_),
            c(ch.lower, dtype=np.float64), c(ch.upper, dtype=np.float64))


def _cone_basis(tax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) completing the tool axis ``tax`` to an orthonormal basis."""
    e = np.eye(3)[int(np.argmin(np.abs(tax)))]
    b1 = np.cross(tax, e)
    b1 /= np.linalg.norm(b1)
    return b1, np.cross(tax, b1)


def _frame_tuple(frame, tax: np.ndarray | None = None) -> tuple:
    """A frame as the kernels take it (``fr``): joint, rotation, position, and the tool
    axis ``tax`` with its cone basis (zeros without an axis)."""
    c = np.ascontiguousarray
    if tax is None:
        t = b1 = b2 = np.zeros(3)
    else:
        t = c(tax, dtype=np.float64)
        b1, b2 = _cone_basis(t)
    return (int(frame.joint), c(frame.rot, dtype=np.float64), c(frame.pos, dtype=np.float64),
            t, c(b1), c(b2))


def _camera_tuple(robot: RobotModel) -> tuple:
    """The camera intrinsics as the kernels take them (``cam``), all float."""
    cam = robot.config.camera
    return (float(cam.fx), float(cam.fy), float(cam.cx), float(cam.cy), float(cam.width),
            float(cam.height))


def _boxes_tuple(robot: RobotModel) -> tuple:
    """The body's boxes of the occlusion test (``occ``)."""
    bb = robot.body_boxes
    return (np.ascontiguousarray(bb.T, dtype=np.float64),
            np.ascontiguousarray(bb.half, dtype=np.float64))


def _spheres_tuple(robot: RobotModel) -> tuple:
    """The arm's spheres and their boxes (``sph``), each contiguous."""
    sp = robot.spheres()
    c = np.ascontiguousarray
    return (c(sp.joint, dtype=np.int64), c(sp.centre, dtype=np.float64),
            c(sp.radius, dtype=np.float64), c(sp.mask, dtype=np.bool_),
            c(sp.group, dtype=np.int64), c(sp.group_centre, dtype=np.float64),
            c(sp.group_radius, dtype=np.float64), c(sp.box_T, dtype=np.float64),
            c(sp.box_half, dtype=np.float64))


# no spheres: the arm-clearance arguments of the solvers that do not use them
_NO_SPHERES = (np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0),
               np.zeros((0, 0), dtype=np.bool_), np.zeros(1, dtype=np.int64), np.zeros((0, 3)),
               np.zeros(0), np.zeros((0, 4, 4)), np.zeros((0, 3)))
# no aims (the cone and clear EPMC solvers)
_NO_AIMS = np.zeros((0, 0, 3))


# ------------------------------------------------------------------------ helpers


@nb.njit(cache=True, inline="always")
def _jl_margin(q, lower, upper):
    """Joint-limit margin: min over joints of distance to the nearest limit / half range."""
    m = 1.0
    for i in range(q.shape[0]):
        h = 0.5 * (upper[i] - lower[i])
        if h <= 0:
            continue
        v = min(q[i] - lower[i], upper[i] - q[i]) / h
        if v < m:
            m = v
    return m


@nb.njit(cache=True, inline="always")
def _clamp(q, lower, upper):
    for i in range(q.shape[0]):
        if q[i] < lower[i]:
            q[i] = lower[i]
        elif q[i] > upper[i]:
            q[i] = upper[i]


@nb.njit(cache=True, inline="always")
def _empty_seed(seeds, i, j, qout, ok, quality, aux):
    """Mark result (i, j) of a batch not ok (quality -inf); if seed (i, j) is empty (NaN),
    also fill its q and aux with NaN and return True (the caller skips it)."""
    ok[i, j] = False
    quality[i, j] = -np.inf
    if np.isnan(seeds[i, j, 0]):
        qout[i, j, :] = np.nan
        aux[i, j, :] = np.nan
        return True
    return False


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


@nb.njit(cache=True, inline="always")
def _fk_ch(q, ch, oR, op, start):
    """:func:`~reachmap.model.kinematics._fk` of the chain tuple ``ch``."""
    _fk(q, ch[0], ch[1], ch[2], ch[3], ch[4], ch[5], ch[6], oR, op, start)


@nb.njit(cache=True, inline="always")
def _frame_ch(oR, op, ch, fr, R, p):
    """Pose R (3, 3), p (3,) in B of the frame ``fr`` at the joint frames oR, op."""
    _frame_pose_into(oR, op, ch[5], ch[6], fr[0], fr[1], fr[2], R, p)


# --------------------------------------------------------------------------- pointing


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
            q[:] = qt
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
    qout[:] = q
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
            q[:] = qt
            x[:] = xt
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
    qout[:] = q
    return err


@nb.njit(cache=True)
def _maxmin_mu0(v, G, npc):
    """First trust parameter of a max-min refinement: a step of 0.05 along the gradient
    G (npc, nj) of the least of the margins v (npc,)."""
    i0 = 0
    for i in range(npc):
        if v[i] < v[i0]:
            i0 = i
    gn = 0.0
    for k in range(G.shape[1]):
        gn += G[i0, k] * G[i0, k]
    return 0.05 / max(math.sqrt(gn), 1e-6)


@nb.njit(cache=True)
def _maxmin_propose(v, G, npc, hq, mu, q, lower, upper, vs, Gs, d, qt):
    """The trial point qt (nj,) of one proximal max-min step from q with trust mu.

    Only the margins v[:npc] (gradients G[:npc]) that a step of this size can make the
    least enter the step's QP (the caller judges the step on all of them); joints at a
    limit drop out of a step that would push them out; qt is clamped to the limits.
    vs, Gs, d: scratch of the QP. Returns False when the QP fails.
    """
    nj = q.shape[0]
    gmax = 0.0
    for i in range(npc):
        gn = 0.0
        for k in range(nj):
            gn += G[i, k] * G[i, k]
        gmax = max(gmax, gn)
    omega = 4.0 * mu * gmax
    m = 0
    for i in range(npc):
        if v[i] <= hq + omega:
            vs[m] = v[i]
            Gs[m, :] = G[i, :]
            m += 1
    if _minmax_step(vs[:m], Gs[:m], mu, d) == -np.inf:
        return False
    drop = False
    for k in range(nj):
        if (q[k] <= lower[k] and d[k] < 0.0) or (q[k] >= upper[k] and d[k] > 0.0):
            for i in range(m):
                Gs[i, k] = 0.0
            drop = True
    if drop and _minmax_step(vs[:m], Gs[:m], mu, d) == -np.inf:
        return False
    for k in range(nj):
        qt[k] = q[k] + d[k]
    _clamp(qt, lower, upper)
    return True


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


@nb.njit(cache=True, inline="always")
def _arm_clear(oR, op, ch, sph, cap, g):
    """:func:`~reachmap.model.clearance._arm_clearance` of the spheres ``sph``."""
    return _arm_clearance(oR, op, ch[3], ch[4], ch[0], sph[0], sph[1], sph[2], sph[3], sph[4],
                          sph[5], sph[6], sph[7], sph[8], cap, g)


@nb.njit(cache=True)
def _pointat_refine(q, ch, fr, target, dmin, dmax, tol_rad, iters, good, sph):
    """Maximise min(three EPMC margins, arm clearance / half band) from q by the proximal
    max-min steps of :func:`_view_refine` (forward-difference gradients of the EPMC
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
    v = np.empty(4)
    vt = np.empty(4)
    G = np.empty((4, nj))
    vs = np.empty(4)
    Gs = np.empty((4, nj))
    ga = np.zeros(nj)
    gat = np.zeros(nj)
    d = np.empty(nj)
    qt = np.empty(nj)
    _clamp(q, lower, upper)
    hq = _epmc_pieces(q, ch, fr, target, dmin, dmax, tol_rad, oR, op, R, p, a, v)
    v[3] = _arm_clear(oR, op, ch, sph, scale, ga) / scale
    hq = min(hq, v[3])
    mu = -1.0
    for _it in range(iters):
        if hq >= good:
            break
        for k in range(nj):
            qt[:] = q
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
                q[:] = qt
                v[:] = vt
                hq = ht
                ga[:] = gat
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
                qtmp[:] = seeds[i, j]
                _pointat_refine(qtmp, ch, fr, targets[i], st.eps_min, st.eps_max, st.tol_rad,
                                st.max_iter, _REFINE_GOOD, sph)
            qout[i, j, :] = qtmp
            _pointat_verdict(qtmp, ch, fr, targets[i], st.eps_min, st.eps_max, st.tol_rad,
                             oR, op, R, p, av, ok[i], quality[i], aux[i], j)


# ------------------------------------------------------------------------------ view


@nb.njit(cache=True, inline="always")
def _camera_pose(q, ch, fr, oR, op, T, start):
    """FK of q into the joint frames oR, op and the camera pose T (4, 4) (``start``: see
    :func:`~reachmap.model.kinematics._fk`)."""
    _fk_ch(q, ch, oR, op, start)
    _frame_ch(oR, op, ch, fr, T[:3, :3], T[:3, 3])


@nb.njit(cache=True)
def _view_objective(q, ch, fr, cam, xc, yc, r, delta, tau, oR, op, T, start):
    """Soft-min of normalised NSV margins and joint-limit margin; also returns raw margins
    (``start``: FK from that joint on, see :func:`~reachmap.model.kinematics._fk`)."""
    fx, fy, cx, cy, w, h = cam
    _camera_pose(q, ch, fr, oR, op, T, start)
    cov, ratio = _nsv_margins(T, fx, fy, cx, cy, w, h, xc, yc, r)
    g1 = cov / r
    if ratio == np.inf:
        g2 = -1.0  # disc straddles the principal plane: not a valid view
    else:
        g2 = (ratio - delta) / delta
    g3 = _jl_margin(q, ch[8], ch[9])
    if g1 < -10.0:
        g1 = -10.0
    # soft minimum of the two NSV margins; the joint-limit margin only nudges (a full
    # share in the minimum would pull an outstretched arm back from the far boundary)
    m = min(g1, g2)
    f = m - tau * math.log(math.exp(-(g1 - m) / tau) + math.exp(-(g2 - m) / tau))
    f += 0.05 * g3
    return f, cov, ratio, g3


@nb.njit(cache=True)
def _pieces_at(T, fx, fy, cx, cy, w, h, xc, yc, r, delta, v):
    """The five smooth NSV margins of the camera pose T (4, 4), written to v (5,); returns
    their minimum.

    v[0:4]: signed distance of the disc from the four frustum side lines on the ground,
    divided by r; v[4]: (area ratio - delta) / delta (-1 when the disc straddles the
    principal plane). Each is clipped to [-10, 10]. NSV holds iff the minimum is >= 0.
    """
    v[0] = _side_margin(T, fx, 0.0, cx, xc, yc, r) / r
    v[1] = _side_margin(T, -fx, 0.0, w - cx, xc, yc, r) / r
    v[2] = _side_margin(T, 0.0, fy, cy, xc, yc, r) / r
    v[3] = _side_margin(T, 0.0, -fy, h - cy, xc, yc, r) / r
    ratio = _area_ratio(T, fx, fy, cx, cy, w, h, xc, yc, r)
    v[4] = -1.0 if ratio == np.inf else (ratio - delta) / delta
    m = np.inf
    for i in range(5):
        if v[i] > 10.0:
            v[i] = 10.0
        elif v[i] < -10.0:
            v[i] = -10.0
        if v[i] < m:
            m = v[i]
    return m


@nb.njit(cache=True)
def _view_pieces(q, ch, fr, cam, xc, yc, r, delta, oR, op, T, v):
    """:func:`_pieces_at` of the camera pose at q (FK into oR, op and T)."""
    fx, fy, cx, cy, w, h = cam
    _camera_pose(q, ch, fr, oR, op, T, np.int64(0))
    return _pieces_at(T, fx, fy, cx, cy, w, h, xc, yc, r, delta, v)


@nb.njit(cache=True)
def _pieces_jacobian(oR, op, ch, fj, T, cam, xc, yc, r, delta, v, G, Jp):
    """Forward differences G (5, nj) of the five margins along each joint's motion, and the
    camera centre's Jacobian Jp (3, nj) [m/rad].

    The camera pose T (4, 4) and the joint frames oR, op come from the FK at q (done by
    :func:`_view_pieces`, which also wrote v); joint k's motion of the camera is applied
    to T directly (first order in the step), so no FK is repeated.
    """
    parent, axis, jtype = ch[0], ch[3], ch[4]
    fx, fy, cx, cy, w, h = cam
    nj = oR.shape[0]
    Tp = np.eye(4)
    vt = np.empty(5)
    wv = np.empty(3)
    for k in range(nj):
        for i in range(5):
            G[i, k] = 0.0
        Jp[0, k] = Jp[1, k] = Jp[2, k] = 0.0
    k = fj
    hk = 1e-7
    while k >= 0:
        _mv3(oR[k], axis[k], wv)
        if jtype[k] == 0:
            dx = T[0, 3] - op[k, 0]
            dy = T[1, 3] - op[k, 1]
            dz = T[2, 3] - op[k, 2]
            Jp[0, k] = wv[1] * dz - wv[2] * dy
            Jp[1, k] = wv[2] * dx - wv[0] * dz
            Jp[2, k] = wv[0] * dy - wv[1] * dx
            for c in range(3):
                Tp[c, 3] = T[c, 3] + hk * Jp[c, k]
            for c in range(3):  # R + h [w]x R
                Tp[0, c] = T[0, c] + hk * (wv[1] * T[2, c] - wv[2] * T[1, c])
                Tp[1, c] = T[1, c] + hk * (wv[2] * T[0, c] - wv[0] * T[2, c])
                Tp[2, c] = T[2, c] + hk * (wv[0] * T[1, c] - wv[1] * T[0, c])
        else:
            for c in range(3):
                Tp[0, c] = T[0, c]
                Tp[1, c] = T[1, c]
                Tp[2, c] = T[2, c]
            for c in range(3):
                Jp[c, k] = wv[c]
                Tp[c, 3] = T[c, 3] + hk * wv[c]
        _pieces_at(Tp, fx, fy, cx, cy, w, h, xc, yc, r, delta, vt)
        for i in range(5):
            G[i, k] = (vt[i] - v[i]) / hk
        k = parent[k]
# the non-empty subsets of 8 constraints as bit masks, fewest members first
_ACTIVE_SETS = np.array(sorted(range(1, 256), key=lambda x: (bin(x).count("1"), x)),
                        dtype=np.int64)


@nb.njit(cache=True, inline="always")
def _minmax_kkt(mask, v, M, A, b, idx, lam):
    """Solve the KKT system of :func:`_minmax_step`'s dual on the active set ``mask`` (a
    bit mask over the m constraints); lam (m,) written. Returns nu, or -inf when the
    system is singular or lam or an inactive constraint violates the KKT conditions."""
    m = v.shape[0]
    k = 0
    for i in range(m):
        if (mask >> i) & 1:
            idx[k] = i
            k += 1
    for a in range(k):
        for c in range(k):
            A[a, c] = M[idx[a], idx[c]]
        A[a, k] = -1.0
        A[k, a] = 1.0
        b[a] = -v[idx[a]]
    A[k, k] = 0.0
    b[k] = 1.0
    # Gaussian elimination with partial pivoting on the (k+1) system
    for c in range(k + 1):
        piv = c
        for a in range(c + 1, k + 1):
            if abs(A[a, c]) > abs(A[piv, c]):
                piv = a
        if abs(A[piv, c]) < 1e-300:
            return -np.inf
        if piv != c:
            for e in range(k + 1):
                A[c, e], A[piv, e] = A[piv, e], A[c, e]
            b[c], b[piv] = b[piv], b[c]
        for a in range(c + 1, k + 1):
            f = A[a, c] / A[c, c]
            for e in range(c, k + 1):
                A[a, e] -= f * A[c, e]
            b[a] -= f * b[c]
    for c in range(k, -1, -1):
        s = b[c]
        for e in range(c + 1, k + 1):
            s -= A[c, e] * b[e]
        b[c] = s / A[c, c]
    lam[:] = 0.0
    for a in range(k):
        if b[a] < -1e-12:
            return -np.inf
        lam[idx[a]] = max(b[a], 0.0)
    nu = b[k]
    for i in range(m):
        if lam[i] != 0.0:
            continue
        g = v[i]
        for j in range(m):
            g += M[i, j] * lam[j]
        if g < nu - 1e-10 * (1.0 + abs(nu)):
            return -np.inf
    return nu


@nb.njit(cache=True)
def _minmax_step(v, G, mu, d):
    """Proximal max-min step: d = argmax_d min_i (v_i + G_i d) - |d|^2 / (2 mu).

    Solved through its dual, min over the simplex of lam.v + mu/2 |G^T lam|^2, by
    enumerating the active sets (m = len(v) <= 8 constraints), smallest first, up to the
    first that satisfies the KKT conditions (the dual is convex: that one is optimal);
    d = mu G^T lam. v (m,), G (m, n), d (n,) written. Returns the predicted minimum, or
    -inf on failure.
    """
    m, n = G.shape
    M = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            s = 0.0
            for k in range(n):
                s += G[i, k] * G[j, k]
            M[i, j] = mu * s
        M[i, i] += 1e-14 * (1.0 + M[i, i])  # keeps the KKT systems regular
    A = np.empty((m + 1, m + 1))
    b = np.empty(m + 1)
    idx = np.empty(m, np.int64)
    lam = np.empty(m)
    nu = -np.inf
    for t in range(_ACTIVE_SETS.shape[0]):
        mask = _ACTIVE_SETS[t]
        if mask >= 1 << m:
            continue
        nu = _minmax_kkt(mask, v, M, A, b, idx, lam)
        if nu > -np.inf:
            break
    if nu == -np.inf:
        return -np.inf
    for k in range(n):
        s = 0.0
        for i in range(m):
            s += G[i, k] * lam[i]
        d[k] = mu * s
    return nu


# Quality at which a refinement that started infeasible stops: a margin beyond rounding
# (0.5 % of r, 0.5 % of delta), without pulling the view far from where it became valid.
_REFINE_GOOD = 0.005


@nb.njit(cache=True)
def _jl_piece(q, lower, upper, g):
    """Joint-limit margin of :func:`_jl_margin` and its gradient g (nj,) at q (the active
    joint's side only; elsewhere zero)."""
    m = 1.0
    g[:] = 0.0
    kbest = -1
    sgn = 0.0
    for k in range(q.shape[0]):
        hh = 0.5 * (upper[k] - lower[k])
        if hh <= 0:
            continue
        lo_m = (q[k] - lower[k]) / hh
        hi_m = (upper[k] - q[k]) / hh
        if lo_m < m:
            m, kbest, sgn = lo_m, k, 1.0 / hh
        if hi_m < m:
            m, kbest, sgn = hi_m, k, -1.0 / hh
    if kbest >= 0:
        g[kbest] = sgn
    return m


@nb.njit(cache=True)
def _view_refine(q, ch, fr, cam, xc, yc, r, delta, iters, good, oR, op, T, occ, occ_ring,
                 sph):
    """Maximise the witness quality min(five NSV margins, joint-limit margin) from q.

    Proximal max-min (bundle-like) steps on forward-difference gradients of the five
    smooth NSV margins and the exact gradient of the active joint-limit margin, with a
    trust parameter that grows on success and shrinks on failure; joints at a limit drop
    out of a step that would push them out. Stops once the quality reaches ``good``, after
    ``iters`` steps, or when no step improves it. Leaves the best point in q (in place,
    within limits) and returns its quality: >= 0 iff NSV holds there.

    With ``occ_ring`` > 0 a seventh margin joins the minimum: the body's clearance of the
    sampled view rays (the boxes ``occ``,
    :func:`~reachmap.constraints.occlusion._view_clearance` with that many boundary
    samples) / r, differentiated through the camera centre; the caller still runs the
    exact occlusion test on the result.

    With spheres (``sph`` not empty, :func:`~reachmap.model.clearance._arm_clearance`) one
    more margin joins: the arm's clearance from the body's boxes of ``sph`` (capped at r)
    / r, with its exact gradient at the least sphere-box pair; coal still judges the
    result.
    """
    lower, upper = ch[8], ch[9]
    box_T, box_half = occ
    nj = q.shape[0]
    io = 6  # index of the occlusion margin (with occ_ring > 0)
    npc = 7 if occ_ring > 0 else 6
    arm = sph[0].shape[0] > 0
    ia = npc  # index of the arm clearance margin (with spheres)
    if arm:
        npc += 1
    Jp = np.empty((3, nj))
    gc = np.zeros(3)  # d clearance / d camera centre at q
    gct = np.zeros(3)  # ... at the trial point
    ga = np.zeros(nj)  # d arm clearance / d q at q
    gat = np.zeros(nj)  # ... at the trial point
    v = np.empty(8)
    vt = np.empty(8)
    G = np.empty((8, nj))
    vs = np.empty(8)
    Gs = np.empty((8, nj))
    gj = np.empty(nj)
    gt = np.empty(nj)
    d = np.empty(nj)
    qt = np.empty(nj)
    _clamp(q, lower, upper)
    hq = _view_pieces(q, ch, fr, cam, xc, yc, r, delta, oR, op, T, v)
    v[5] = _jl_piece(q, lower, upper, gj)
    hq = min(hq, v[5])
    if occ_ring > 0:
        v[io] = _view_clearance(T[:3, 3].copy(), xc, yc, r, box_T, box_half, occ_ring, r,
                                gc, -np.inf) / r
        hq = min(hq, v[io])
    if arm:
        v[ia] = _arm_clear(oR, op, ch, sph, r, ga) / r
        hq = min(hq, v[ia])
    mu = -1.0
    h_ref = hq  # quality 10 steps ago
    for it in range(iters):
        if hq >= good:
            break
        if it > 0 and it % 10 == 0:
            # give up when even the last 10 steps' average gain, kept up for every step
            # left (optimistic: gains shrink near an optimum), would not reach 0
            if hq < 0.0 and hq + (hq - h_ref) / 10.0 * (iters - it) < 0.0:
                break
            h_ref = hq
        # oR, op and T hold the FK of q here: its first evaluation or the accepted trial
        _pieces_jacobian(oR, op, ch, fr[0], T, cam, xc, yc, r, delta, v, G, Jp)
        for k in range(nj):
            G[5, k] = gj[k]
        if occ_ring > 0:  # d clearance / d q = (d clearance / d camera centre) Jp / r
            for k in range(nj):
                G[io, k] = (gc[0] * Jp[0, k] + gc[1] * Jp[1, k] + gc[2] * Jp[2, k]) / r
        if arm:
            for k in range(nj):
                G[ia, k] = ga[k] / r
        if mu < 0.0:
            mu = _maxmin_mu0(v, G, npc)
        accepted = False
        for _ls in range(10):
            if not _maxmin_propose(v, G, npc, hq, mu, q, lower, upper, vs, Gs, d, qt):
                break
            ht = _view_pieces(qt, ch, fr, cam, xc, yc, r, delta, oR, op, T, vt)
            vt[5] = _jl_piece(qt, lower, upper, gt)
            ht = min(ht, vt[5])
            # the clearances are the costly margins: a trial that the others already
            # reject (ht <= hq) does not need them, and the view rays' clearance stops
            # once it is below hq r (a safe 1e-12 m below: then it rejects the trial too)
            if occ_ring > 0 and ht > hq:
                vt[io] = _view_clearance(T[:3, 3].copy(), xc, yc, r, box_T, box_half,
                                         occ_ring, r, gct, hq * r - 1e-12) / r
                ht = min(ht, vt[io])
            if arm and ht > hq:
                vt[ia] = _arm_clear(oR, op, ch, sph, r, gat) / r
                ht = min(ht, vt[ia])
            if ht > hq:
                q[:] = qt
                v[:] = vt
                hq = ht
                _jl_piece(q, lower, upper, gj)
                gc[:] = gct
                ga[:] = gat
                mu = min(mu * 2.0, 1e3)
                accepted = True
                break
            mu *= 0.25
        if not accepted:
            break
    return hq


@nb.njit(cache=True)
def _view_quality(q, ch, fr, cam, xc, yc, r, delta, oR, op, T):
    """(coverage margin [m], area ratio, quality) at q; quality is -inf unless NSV holds,
    else min(coverage / r, (ratio - delta) / delta, joint-limit margin). Leaves the camera
    pose in T."""
    fx, fy, cx, cy, w, h = cam
    _camera_pose(q, ch, fr, oR, op, T, np.int64(0))
    cov, ratio = _nsv_margins(T, fx, fy, cx, cy, w, h, xc, yc, r)
    if cov >= 0.0 and ratio >= delta and ratio != np.inf:
        return cov, ratio, min(cov / r, (ratio - delta) / delta, _jl_margin(q, ch[8], ch[9]))
    return cov, ratio, -np.inf


@nb.njit(cache=True)
def _view_one(q0, ch, fr, cam, xc, yc, r, delta, occ, sph, n_ring, max_iter, good,
              refine_iters, occ_refine, qout, out):
    """Ascent from q0; keeps the best NSV-feasible iterate that the body does not hide.

    The ascent ignores the body. Of its iterates that were the best so far when reached,
    the best unoccluded one is kept (the occlusion test runs best first, so usually once).
    If none is NSV-feasible and ``refine_iters`` > 0, :func:`_view_refine` continues from
    the end point on the exact quality, until that reaches ``_REFINE_GOOD``. If views were
    found but all are hidden and ``occ_refine``, the best hidden one is refined with the
    body's clearance of the view rays as one more margin: first on a coarse ring, then on
    all ``n_ring`` samples of the occlusion test (a coarse ring misses the edge between
    its samples). ``sph``: spheres for the refinements (empty: no arm-clearance margin).

    Writes qout (best q) and out = (quality, coverage margin, area ratio, feasible flag,
    occlusion refinement tried). Stops early once the quality reaches ``good``.
    """
    lower, upper = ch[8], ch[9]
    box_T, box_half = occ
    nj = q0.shape[0]
    oR = np.empty((nj, 3, 3))
    op = np.empty((nj, 3))
    T = np.eye(4)
    q = q0.copy()
    _clamp(q, lower, upper)
    tau = 0.002  # must be well below the margins at the boundary (a few mm)
    grad = np.empty(nj)
    qt = np.empty(nj)
    best_q = q.copy()
    best = -np.inf
    best_cov = np.nan
    best_ratio = np.nan
    found = False
    step = 0.05
    f, cov, ratio, jl = _view_objective(q, ch, fr, cam, xc, yc, r, delta, tau, oR, op, T,
                                        np.int64(0))
    # the NSV-feasible iterates that were the best so far when reached (rising quality);
    # the occlusion test is the expensive part: after the ascent, test them best first
    # (the ascent ignores the body, so it may climb from a visible view into a hidden one)
    cand_q = np.empty((max_iter + 1, nj))
    cand = np.empty((max_iter + 1, 3))  # quality, coverage margin, area ratio
    nc = 0
    for it in range(max_iter + 1):
        if cov >= 0.0 and ratio >= delta and ratio != np.inf:
            qual = min(cov / r, (ratio - delta) / delta, jl)
            if qual > best:
                best = qual
                cand_q[nc] = q
                cand[nc, 0], cand[nc, 1], cand[nc, 2] = qual, cov, ratio
                nc += 1
                if best >= good:
                    break
        if it == max_iter:
            break
        # forward-difference gradient; the joint frames hold the FK of q here (its first
        # evaluation or the accepted trial), so joints are perturbed from the last one
        # down and each FK starts at the perturbed joint (the frames below it are q's)
        for k in range(nj - 1, -1, -1):
            qt[:] = q
            hk = 1e-6
            if qt[k] + hk > upper[k]:
                hk = -hk
            qt[k] += hk
            fk_, _, _, _ = _view_objective(qt, ch, fr, cam, xc, yc, r, delta, tau, oR, op, T,
                                           k)
            grad[k] = (fk_ - f) / hk
        gn = 0.0
        for k in range(nj):
            gn += grad[k] * grad[k]
        gn = math.sqrt(gn)
        if gn < 1e-12 or not math.isfinite(gn):
            break
        # backtracking step along the normalised gradient
        improved = False
        for _ in range(6):
            for k in range(nj):
                qt[k] = q[k] + step * grad[k] / gn
            _clamp(qt, lower, upper)
            f2, c2, r2, j2 = _view_objective(qt, ch, fr, cam, xc, yc, r, delta, tau, oR, op,
                                             T, np.int64(0))
            if f2 > f:
                q[:] = qt
                f, cov, ratio, jl = f2, c2, r2, j2
                step = min(step * 1.5, 0.3)
                improved = True
                break
            step *= 0.4
        if not improved:
            break
    best = -np.inf
    hidden = False  # an NSV-feasible iterate was found, but the body hides it
    hid_q = q.copy()
    for c in range(nc - 1, -1, -1):
        _camera_pose(cand_q[c], ch, fr, oR, op, T, np.int64(0))
        if not _view_blocked(T[:3, 3].copy(), xc, yc, r, box_T, box_half, n_ring):
            best, best_cov, best_ratio = cand[c, 0], cand[c, 1], cand[c, 2]
            best_q[:] = cand_q[c]
            found = True
            break
        if not hidden:
            hidden = True
            hid_q[:] = cand_q[c]
    if refine_iters > 0 and not found and not hidden:
        # the feasible set at the map's border is a thin sliver where several margins are
        # active at once: a smoothed ascent stalls beside it, the max-min step does not
        qr = q.copy()
        if _view_refine(qr, ch, fr, cam, xc, yc, r, delta, refine_iters,
                        min(good, _REFINE_GOOD), oR, op, T, occ, np.int64(0), sph) >= 0.0:
            cov, ratio, qual = _view_quality(qr, ch, fr, cam, xc, yc, r, delta, oR, op, T)
            if qual > -np.inf:
                if _view_blocked(T[:3, 3].copy(), xc, yc, r, box_T, box_half, n_ring):
                    hidden = True
                    hid_q[:] = qr
                else:
                    best = qual
                    best_q[:] = qr
                    best_cov = cov
                    best_ratio = ratio
                    found = True
        if not found and not hidden:
            q[:] = qr
    if hidden and not found:
        # at the border the body often hides the view: refine the best hidden one again
        # with the body's clearance of the view rays as one more margin (coarse, then all
        # samples: of 200 views 3 cm beside valid ones at four border cells of the default
        # robot, 88 were found when the second round used 64 samples, 159 with all 128)
        best_q[:] = hid_q
        ring = max(8, n_ring // 8)
        out[4] = 1.0 if occ_refine and refine_iters > 0 else 0.0
        while occ_refine and refine_iters > 0 and ring > 0:
            qr = best_q.copy()
            if _view_refine(qr, ch, fr, cam, xc, yc, r, delta, refine_iters,
                            min(good, _REFINE_GOOD), oR, op, T, occ, ring, sph) < 0.0:
                break
            cov, ratio, qual = _view_quality(qr, ch, fr, cam, xc, yc, r, delta, oR, op, T)
            if qual < 0.0:
                break
            best_q[:] = qr
            if not _view_blocked(T[:3, 3].copy(), xc, yc, r, box_T, box_half, n_ring):
                best, best_cov, best_ratio = qual, cov, ratio
                found = True
                break
            ring = n_ring if ring < n_ring else 0
    qout[:] = best_q if found else q
    out[0] = best if found else -np.inf
    out[1] = best_cov if found else cov
    out[2] = best_ratio if found else ratio
    out[3] = 1.0 if found else 0.0


@nb.njit(cache=True, nogil=True)
def _nsv_batch(first, step, kind, seeds, discs, ch, fr, cam, occ, sph, st, qout, ok, quality, aux):
    """The batch loop of the NSV solvers: every seed j of the discs i = first,
    first + step, ... solved by the solver ``kind`` (``_VIEW``: :func:`_view_one`, the
    seeds after the first whose view reaches ``st.good`` left empty; ``_VIEW_CLEAR``:
    :func:`_view_refine`
    with the arm's clearance (spheres ``sph``) and the view rays' clearance as margins),
    judged on NSV and the occlusion test. seeds (n, s, nq), discs (n, 3) (x, y, r) [m];
    writes qout (n, s, nq), ok, quality (n, s) and aux (n, s, 2) (coverage margin [m],
    area ratio)."""
    _, s, nj = seeds.shape
    box_T, box_half = occ
    for i in range(first, seeds.shape[0], step):
        if kind == _VIEW:
            qtmp = np.empty(nj)
            out = np.empty(5)
            occ_left = st.occ_seeds
            for j in range(s):
                if _empty_seed(seeds, i, j, qout, ok, quality, aux):
                    continue
                ri = st.refine_iters if j < st.refine_seeds else 0
                out[4] = 0.0
                _view_one(seeds[i, j], ch, fr, cam, discs[i, 0], discs[i, 1], discs[i, 2],
                          st.delta, occ, sph, st.n_ring, st.max_iter, st.good, ri,
                          occ_left > 0, qtmp, out)
                if out[4] > 0.5:
                    occ_left -= 1
                qout[i, j, :] = qtmp
                aux[i, j, 0] = out[1]
                aux[i, j, 1] = out[2]
                if out[3] > 0.5:
                    ok[i, j] = True
                    quality[i, j] = out[0]
                    if out[0] >= st.good:
                        for jj in range(j + 1, s):
                            ok[i, jj] = False
                            quality[i, jj] = -np.inf
                            qout[i, jj, :] = np.nan
                            aux[i, jj, 0] = np.nan
                            aux[i, jj, 1] = np.nan
                        break
        else:
            oR = np.empty((nj, 3, 3))
            op = np.empty((nj, 3))
            T = np.eye(4)
            xc, yc, r = discs[i, 0], discs[i, 1], discs[i, 2]
            for j in range(s):
                if _empty_seed(seeds, i, j, qout, ok, quality, aux):
                    continue
                q = seeds[i, j].copy()
                # the coarse ring first; a view it passes that the full test finds hidden
                # is refined again on all n_ring samples (the edge lies between coarse
                # samples)
                ring = st.occ_ring
                while True:
                    _view_refine(q, ch, fr, cam, xc, yc, r, st.delta, st.max_iter,
                                 _REFINE_GOOD, oR, op, T, occ, ring, sph)
                    cov, ratio, qual = _view_quality(q, ch, fr, cam, xc, yc, r, st.delta, oR,
                                                     op, T)
                    if qual > -np.inf and not _view_blocked(T[:3, 3].copy(), xc, yc, r,
                                                            box_T, box_half, st.n_ring):
                        ok[i, j] = True
                        quality[i, j] = qual
                        break
                    if qual == -np.inf or ring == 0 or ring >= st.n_ring:
                        break
                    ring = st.n_ring
                qout[i, j, :] = q
                aux[i, j, 0] = cov
                aux[i, j, 1] = ratio


# ------------------------------------------------------------------------- full pose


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
    qout[:] = q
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
            qout[i, j, :] = qtmp
            aux[i, j, 0] = ep
            aux[i, j, 1] = er
            if ep < tol and er < tol:
                ok[i, j] = True
                quality[i, j] = _jl_margin(qtmp, ch[8], ch[9])


# ------------------------------------------------------------------------ public API


def _rows(x: np.ndarray, name: str, width: int) -> np.ndarray:
    """``x`` as a contiguous float64 array (n, width): (width,) or (n, width) accepted."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name} must be numbers, shape (n, {width}): {err}") from err
    if a.ndim not in (1, 2) or a.shape[-1] != width:
        raise InputError(f"{name} must have shape (n, {width}), got {a.shape}")
    return np.ascontiguousarray(a.reshape(-1, width))


def _seeds(robot: RobotModel, seeds: np.ndarray, n: int) -> np.ndarray:
    """``seeds`` as a contiguous float64 array (n, s, nq); (n, nq) is one seed per target."""
    try:
        s = np.asarray(seeds, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InputError(f"seeds must be numbers, shape ({n}, s, {robot.nq}): {err}") from err
    if s.ndim == 2:
        s = s[:, None, :]
    if s.ndim != 3 or s.shape[0] != n or s.shape[2] != robot.nq:
        raise InputError(f"seeds must have shape ({n}, s, {robot.nq}), got {np.shape(seeds)}")
    return np.ascontiguousarray(s)


def _alloc(n: int, s: int, nq: int):
    return (np.empty((n, s, nq)), np.zeros((n, s), dtype=np.bool_), np.empty((n, s)),
            np.empty((n, s, 2)))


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
        a = np.ascontiguousarray(np.broadcast_to(t[:, None, :], (s.shape[0], s.shape[1], 3)))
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


def _run_nsv(robot: RobotModel, kind: int, d: np.ndarray, s: np.ndarray, sph: tuple,
             st: _NsvSettings) -> ViewResult:
    q, ok, qual, aux = _alloc(s.shape[0], s.shape[1], robot.nq)
    args = (kind, s, d, _chain_tuple(robot), _frame_tuple(robot.camera), _camera_tuple(robot),
            _boxes_tuple(robot), sph, st, q, ok, qual, aux)
    run_rows(_nsv_batch, args, s.shape[0])
    return ViewResult(q, ok, qual, aux[..., 0], aux[..., 1])


def solve_view_batch(robot: RobotModel, discs: np.ndarray, seeds: np.ndarray, *,
                     max_iter: int = 40, good: float = 0.25, n_ring: int = 128,
                     refine_iters: int = 0, refine_seeds: int = 1 << 30,
                     occ_seeds: int = 3) -> ViewResult:
    """NSV IK: a camera pose that covers the disc with area ratio >= delta, unoccluded.

    Args:
        robot: the robot (camera intrinsics and delta from its config).
        discs: TROI discs (x, y, r) in B [m], shape (n, 3).
        seeds: start configurations [rad], shape (n, s, nq) or (n, nq).
        max_iter: ascent iterations.
        good: stop the ascent once the quality reaches this value; the seeds after one
            whose view reaches it are left empty.
        n_ring: samples on the TROI boundary of the occlusion test.
        refine_iters: max-min refinement steps after an infeasible ascent (0: off).
        refine_seeds: refine only the first this many seeds of each disc.
        occ_seeds: per disc, at most this many refined views that the body hides are refined
            again with the body's clearance of the view rays as a margin.

    Returns:
        one :class:`ViewResult` per seed.

    Raises:
        InputError: on arrays of the wrong shape.
    """
    configure()
    d = _rows(discs, "discs", 3)
    s = _seeds(robot, seeds, d.shape[0])
    st = _NsvSettings(float(robot.config.task.delta), int(n_ring), int(max_iter), float(good),
                      int(refine_iters), int(refine_seeds), int(occ_seeds), 0)
    return _run_nsv(robot, _VIEW, d, s, _NO_SPHERES, st)


def solve_view_clear_batch(robot: RobotModel, discs: np.ndarray, seeds: np.ndarray, *,
                           iters: int = 30, n_ring: int = 128, occ_ring: int = 16) -> ViewResult:
    """NSV views kept clear of the body, from views that collide (or nearly hold NSV).

    Each seed is refined by the max-min steps of the NSV solver's refinement with two more
    margins: the arm's clearance from the boxes fixed to the body
    (:mod:`reachmap.model.clearance`: spheres covering the arm's boxes and cylinders) and the
    body's clearance of the view rays (``occ_ring`` boundary samples, then all ``n_ring``
    for a view that the full occlusion test finds hidden; 0: off). A result is ``ok`` when
    NSV holds and the occlusion test with ``n_ring`` samples passes; collisions
    are not checked here (the spheres only steer; check with ``robot.collides``).

    Args:
        discs: TROI discs (x, y, r) in B [m], shape (n, 3).
        seeds: start configurations [rad], shape (n, s, nq) or (n, nq).
        iters: refinement steps.

    Raises:
        InputError: on arrays of the wrong shape.
    """
    configure()
    d = _rows(discs, "discs", 3)
    s = _seeds(robot, seeds, d.shape[0])
    st = _NsvSettings(float(robot.config.task.delta), int(n_ring), int(iters), 0.0, 0, 0, 0,
                      int(occ_ring))
    return _run_nsv(robot, _VIEW_CLEAR, d, s, _spheres_tuple(robot), st)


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


def tool_roll_joints(robot: RobotModel, n_test: int = 5, seed: int = 0) -> np.ndarray:
    """Joints that only spin the tool about its own axis (EPMC cannot see them).

    A joint qualifies when its motion moves neither the tool tip nor a point 0.1 m along
    the tool axis, at several random configurations. For the Z1 with the torch along the
    flange this is joint 6. Returns their indices, (k,) int.
    """
    ch = robot.chain
    rng = np.random.default_rng(seed)
    nj = ch.nq
    keep = np.ones(nj, dtype=bool)
    for _ in range(n_test):
        q = rng.uniform(ch.lower, ch.upper)
        oR, op = np.empty((nj, 3, 3)), np.empty((nj, 3))
        _fk(q, *chain_args(ch), oR, op)
        R, p = _frame_pose(oR, op, ch.base_rot, ch.base_pos, robot.tool.joint, robot.tool.rot,
                           robot.tool.pos)
        a = R @ robot.tool_axis
        for point in (p, p + 0.1 * a):
            J = np.empty((6, nj))
            _point_jacobian(oR, op, ch.axis, ch.jtype, ch.support, robot.tool.joint, point, J)
            keep &= np.abs(J[:3]).max(axis=0) < 1e-9
        keep &= ch.support[robot.tool.joint]
    return np.nonzero(keep)[0]


def roll_variants(robot: RobotModel, Q: np.ndarray, joints: np.ndarray, n: int = 8
                  ) -> np.ndarray:
    """Copies of configurations with the tool-roll joints set to n values across their range.

    Args:
        Q: configurations [rad], (m, nq).
        joints: indices from :func:`tool_roll_joints`.

    Returns:
        (m, 1 + n * len(joints), nq): the originals first, then the variants.
    """
    Q = np.asarray(Q, dtype=float)
    out = [Q[:, None, :]]
    for k in joints:
        lo, hi = robot.chain.lower[k], robot.chain.upper[k]
        vals = lo + (hi - lo) * (np.arange(n) + 0.5) / n
        V = np.repeat(Q[:, None, :], n, axis=1)
        V[:, :, k] = vals[None, :]
        out.append(V)
    return np.concatenate(out, axis=1)
