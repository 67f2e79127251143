"""Batch NSV inverse kinematics (camera view), compiled with numba.

Gradient ascent of a soft minimum of the normalised NSV margins (coverage margin / r,
(area ratio - delta) / delta) plus a small multiple of the joint-limit margin, from each
seed (:func:`_view_one`); where it fails, optionally a max-min refinement
(:func:`_view_refine`: proximal steps on the exact minimum of the five smooth NSV margins
and the joint-limit margin, the step of :mod:`reachmap.ik._maxmin`), and, when the refined
view is hidden by the body, again with the body's clearance of the view rays as a seventh
margin. From views that collide, the same refinement with the arm's clearance from the
body as one more margin (``solve_view_clear_batch``).

Every seed's result is returned (seeds (n, s, nq), rows with NaN skipped), so the caller
can check collisions and keep the best collision-free solution; ``ok`` is judged on NSV
itself (coverage, area ratio and the body-occlusion test), not on the solver's residual.
The one batch kernel is :func:`_nsv_batch` (the two solvers, chosen by a kind flag); the
argument tuples are those of :mod:`reachmap.ik._common`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from reachmap._arraycopy import copy_into
from reachmap._rows import run_rows
from reachmap.constraints.nsv import _area_ratio, _nsv_margins, _side_margin
from reachmap.constraints.occlusion import _view_blocked, _view_clearance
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
from reachmap.ik._results import ViewResult
from reachmap.model.kinematics import _mv3
from reachmap.model.robot import RobotModel
from reachmap.runtime import configure

__all__ = ["solve_view_batch", "solve_view_clear_batch"]

# the solver of each kind of _nsv_batch
_VIEW, _VIEW_CLEAR = 0, 1


class _NsvSettings(NamedTuple):
    """Scalar settings of :func:`_nsv_batch` (a numba record, see
    :class:`~reachmap.ik._pointat._EpmcSettings`)."""

    delta: float  # least area ratio of NSV
    n_ring: int  # occlusion test: samples on the TROI boundary
    max_iter: int  # ascent iterations (view); refinement steps (clear)
    good: float  # stop once the quality reaches this (view)
    refine_iters: int  # max-min refinement steps after a failed ascent (view; 0: off)
    refine_seeds: int  # ... for the first this many seeds of a disc
    occ_seeds: int  # ... of which this many hidden views are refined against the body
    occ_ring: int  # clear: boundary samples of the view rays' clearance margin (0: off)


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


# ------------------------------------------------------------------------ kernels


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


@nb.njit(cache=True)
def _jl_piece(q, lower, upper, g):
    """Joint-limit margin of :func:`~reachmap.ik._common._jl_margin` and its gradient g
    (nj,) at q (the active joint's side only; elsewhere zero)."""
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
    # margins, gradients, the arm clearance's gradients ga (at q), gat (at the trial point)
    v, vt, G, vs, Gs, ga, gat, d, qt = _maxmin_scratch(8, nj)
    gj = np.empty(nj)  # the joint-limit margin's gradient at q
    gt = np.empty(nj)  # ... at the trial point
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
                copy_into(q, qt)
                copy_into(v, vt)
                hq = ht
                _jl_piece(q, lower, upper, gj)
                copy_into(gc, gct)
                copy_into(ga, gat)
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
                copy_into(cand_q[nc], q)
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
            copy_into(qt, q)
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
                copy_into(q, qt)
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
            copy_into(best_q, cand_q[c])
            found = True
            break
        if not hidden:
            hidden = True
            copy_into(hid_q, cand_q[c])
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
                    copy_into(hid_q, qr)
                else:
                    best = qual
                    copy_into(best_q, qr)
                    best_cov = cov
                    best_ratio = ratio
                    found = True
        if not found and not hidden:
            copy_into(q, qr)
    if hidden and not found:
        # at the border the body often hides the view: refine the best hidden one again
        # with the body's clearance of the view rays as one more margin (coarse, then all
        # samples: of 200 views 3 cm beside valid ones at four border cells of the default
        # robot, 88 were found when the second round used 64 samples, 159 with all 128)
        copy_into(best_q, hid_q)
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
            copy_into(best_q, qr)
            if not _view_blocked(T[:3, 3].copy(), xc, yc, r, box_T, box_half, n_ring):
                best, best_cov, best_ratio = qual, cov, ratio
                found = True
                break
            ring = n_ring if ring < n_ring else 0
    copy_into(qout, best_q if found else q)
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
                copy_into(qout[i, j], qtmp)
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
                copy_into(qout[i, j], q)
                aux[i, j, 0] = cov
                aux[i, j, 1] = ratio


# ------------------------------------------------------------------------ public API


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
