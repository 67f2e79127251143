"""Batch inverse kinematics, compiled with numba, for the three constraint kinds.

* full pose of a frame (:func:`solve_pose_batch`): damped least squares (DLS) on the
  6-D pose error, joint limits by clamping;
* tool pointing (:func:`solve_pointat_batch`, for EPMC): the point at distance d along the
  tool axis from the tip must be the target, d free in [eps_min, eps_max]; DLS on the
  3-D error in (q, d) with a null-space pull towards mid-range joints;
* camera view (:func:`solve_view_batch`, for NSV): gradient ascent of a soft minimum of the
  normalised NSV margins (coverage margin / r, (area ratio - delta) / delta) plus a small
  multiple of the joint-limit margin, from each seed.

Every batch function takes several seeds per target (``seeds`` of shape (n, s, nq); rows
with NaN are skipped), runs the solver from each, and returns every seed's result, so the
caller can check collisions and keep the best collision-free solution. Kernels are
private and pure; the public functions check shapes and convert to contiguous float64.
Acceptance (``ok``) is always judged on the real constraint (EPMC with its distance band
and pointing tolerance, NSV with coverage, area ratio and the body-occlusion test), not on
the solver's residual.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .epmc import _epmc_margins
from .kinematics import _fk, _frame_pose, _mv3, _point_jacobian, chain_args
from .nsv import _nsv_margins
from .occlusion import _view_blocked
from .robot import RobotModel


@dataclass(frozen=True)
class IKResult:
    """Per-seed results of a batch solve (n targets, s seeds, nq joints)."""

    q: np.ndarray  # solutions [rad], (n, s, nq); NaN where the seed was empty
    ok: np.ndarray  # the solution satisfies the constraint within limits, (n, s) bool
    quality: np.ndarray  # robustness score (larger is better), (n, s); -inf where not ok
    aux: np.ndarray  # kind-specific: pointat (n,s,2) distance [m], angle [rad];
    #                  view (n,s,2) coverage margin [m], area ratio; pose (n,s,2) pos, rot err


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


# --------------------------------------------------------------------------- pointing


@nb.njit(cache=True)
def _pointat_residual(q, t, parent, rot, pos, axis, jtype, base_rot, base_pos, fj, fR, fp, tax,
                      target, dmid, dhalf, oR, op, a, pt, e):
    """Residual e = target - (tip + d a) with d = dmid + dhalf sin(t); returns |e|."""
    _fk(q, parent, rot, pos, axis, jtype, base_rot, base_pos, oR, op)
    R, p = _frame_pose(oR, op, base_rot, base_pos, fj, fR, fp)
    _mv3(R, tax, a)
    d = dmid + dhalf * math.sin(t)
    for r in range(3):
        pt[r] = p[r] + d * a[r]
        e[r] = target[r] - pt[r]
    return math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])


@nb.njit(cache=True)
def _pointat_one(q0, parent, rot, pos, axis, jtype, base_rot, base_pos, support, lower, upper,
                 fj, fR, fp, tax, target, dmin, dmax, max_iter, tol, lam, k_null, qout):
    """Levenberg-Marquardt for 'tip + d * axis = target' with d in [dmin, dmax].

    d = dmid + dhalf sin(t) keeps d inside the band without clamping; joints are clamped to
    their limits; the damping adapts (halved after a successful step, quadrupled after a
    rejected one). Once the residual is below 1e-3 m a small null-space pull towards
    mid-range joints is added. Each iteration costs one FK (plus one for the trial).
    Returns (d [m], residual [m]) of the best iterate, written to qout.
    """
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
    mu = lam
    err = _pointat_residual(q, t, parent, rot, pos, axis, jtype, base_rot, base_pos, fj, fR, fp,
                            tax, target, dmid, dhalf, oR, op, a, pt, e)
    for _ in range(max_iter):
        if err < tol:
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
        err2 = _pointat_residual(qt, t2, parent, rot, pos, axis, jtype, base_rot, base_pos, fj,
                                 fR, fp, tax, target, dmid, dhalf, oR, op, a2, pt2, e2)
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
            _pointat_residual(q, t, parent, rot, pos, axis, jtype, base_rot, base_pos, fj, fR,
                              fp, tax, target, dmid, dhalf, oR, op, a, pt, e)
    qout[:] = q
    return dmid + dhalf * math.sin(t), err


@nb.njit(cache=True, parallel=True)
def _pointat_batch(seeds, targets, aims, parent, rot, pos, axis, jtype, base_rot, base_pos,
                   support, lower, upper, fj, fR, fp, tax, eps_min, eps_max, tol_rad, max_iter,
                   tol, lam, k_null, qout, ok, quality, aux):
    n, s, nj = seeds.shape
    for i in nb.prange(n):
        qtmp = np.empty(nj)
        av = np.empty(3)
        oR = np.empty((nj, 3, 3))
        op = np.empty((nj, 3))
        for j in range(s):
            ok[i, j] = False
            quality[i, j] = -np.inf
            if np.isnan(seeds[i, j, 0]):
                qout[i, j, :] = np.nan
                aux[i, j, 0] = np.nan
                aux[i, j, 1] = np.nan
                continue
            _pointat_one(seeds[i, j], parent, rot, pos, axis, jtype, base_rot, base_pos,
                         support, lower, upper, fj, fR, fp, tax, aims[i, j], eps_min, eps_max,
                         max_iter, tol, lam, k_null, qtmp)
            qout[i, j, :] = qtmp
            _fk(qtmp, parent, rot, pos, axis, jtype, base_rot, base_pos, oR, op)
            R, p = _frame_pose(oR, op, base_rot, base_pos, fj, fR, fp)
            _mv3(R, tax, av)
            dist, ang = _epmc_margins(p, av, targets[i])
            aux[i, j, 0] = dist
            aux[i, j, 1] = ang
            if eps_min <= dist <= eps_max and ang <= tol_rad:
                ok[i, j] = True
                half = 0.5 * (eps_max - eps_min)
                band = min(dist - eps_min, eps_max - dist) / half
                angm = 1.0 - ang / tol_rad if tol_rad > 0 else 1.0
                quality[i, j] = min(_jl_margin(qtmp, lower, upper), band, angm)


# ------------------------------------------------------------------------------ view


@nb.njit(cache=True)
def _view_objective(q, parent, rot, pos, axis, jtype, base_rot, base_pos, lower, upper,
                    fj, fR, fp, fx, fy, cx, cy, w, h, xc, yc, r, delta, tau, oR, op, T):
    """Soft-min of normalised NSV margins and joint-limit margin; also returns raw margins."""
    _fk(q, parent, rot, pos, axis, jtype, base_rot, base_pos, oR, op)
    R, p = _frame_pose(oR, op, base_rot, base_pos, fj, fR, fp)
    T[:3, :3] = R
    T[:3, 3] = p
    cov, ratio = _nsv_margins(T, fx, fy, cx, cy, w, h, xc, yc, r)
    g1 = cov / r
    if ratio == np.inf:
        g2 = -1.0  # disc straddles the principal plane: not a valid view
    else:
        g2 = (ratio - delta) / delta
    g3 = _jl_margin(q, lower, upper)
    if g1 < -10.0:
        g1 = -10.0
    # soft minimum of the two NSV margins; the joint-limit margin only nudges (a full
    # share in the minimum would pull an outstretched arm back from the far boundary)
    m = min(g1, g2)
    f = m - tau * math.log(math.exp(-(g1 - m) / tau) + math.exp(-(g2 - m) / tau))
    f += 0.05 * g3
    return f, cov, ratio, g3


@nb.njit(cache=True)
def _view_one(q0, parent, rot, pos, axis, jtype, base_rot, base_pos, lower, upper, fj, fR, fp,
              fx, fy, cx, cy, w, h, xc, yc, r, delta, box_T, box_half, n_ring, max_iter,
              good, es_evals, qout, out):
    """Ascent from q0; keeps the best NSV-feasible, unoccluded iterate.

    If the ascent ends infeasible and ``es_evals`` > 0, a (1+1) evolution strategy with a
    deterministic generator (seeded by the disc centre) continues on the exact minimum.

    Writes qout (best q) and out = (quality, coverage margin, area ratio, feasible flag).
    Stops early once the quality reaches ``good``.
    """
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
    f, cov, ratio, jl = _view_objective(q, parent, rot, pos, axis, jtype, base_rot, base_pos,
                                        lower, upper, fj, fR, fp, fx, fy, cx, cy, w, h, xc,
                                        yc, r, delta, tau, oR, op, T)
    for it in range(max_iter + 1):
        if cov >= 0.0 and ratio >= delta and ratio != np.inf:
            qual = min(cov / r, (ratio - delta) / delta, jl)
            if qual > best:
                best = qual
                best_q[:] = q
                best_cov = cov
                best_ratio = ratio
                found = True
                if best >= good:
                    break
        if it == max_iter:
            break
        # forward-difference gradient
        gn = 0.0
        for k in range(nj):
            qt[:] = q
            hk = 1e-6
            if qt[k] + hk > upper[k]:
                hk = -hk
            qt[k] += hk
            fk_, _, _, _ = _view_objective(qt, parent, rot, pos, axis, jtype, base_rot,
                                           base_pos, lower, upper, fj, fR, fp, fx, fy, cx,
                                           cy, w, h, xc, yc, r, delta, tau, oR, op, T)
            grad[k] = (fk_ - f) / hk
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
            f2, c2, r2, j2 = _view_objective(qt, parent, rot, pos, axis, jtype, base_rot,
                                             base_pos, lower, upper, fj, fR, fp, fx, fy, cx,
                                             cy, w, h, xc, yc, r, delta, tau, oR, op, T)
            if f2 > f:
                q[:] = qt
                f, cov, ratio, jl = f2, c2, r2, j2
                step = min(step * 1.5, 0.3)
                improved = True
                break
            step *= 0.4
        if not improved:
            break
    if not found and es_evals > 0:
        # (1+1) evolution strategy on the exact min of the NSV margins, from the ascent's end
        # point: the feasible set at the boundary is a thin sliver that a first-order ascent
        # of a smoothed minimum tends to straddle
        sigma = 0.02
        cur = min(cov / r, (ratio - delta) / delta if ratio != np.inf else -1.0)
        seed_state = 12345 + int(1e6 * abs(xc)) + int(1e3 * abs(yc))
        for _ in range(es_evals):
            for k in range(nj):
                seed_state = (1103515245 * seed_state + 12345) % 2147483648
                u1 = (seed_state + 0.5) / 2147483648.0
                seed_state = (1103515245 * seed_state + 12345) % 2147483648
                u2 = (seed_state + 0.5) / 2147483648.0
                qt[k] = q[k] + sigma * math.sqrt(-2.0 * math.log(u1)) * math.cos(6.283185307 * u2)
            _clamp(qt, lower, upper)
            f2, c2, r2, j2 = _view_objective(qt, parent, rot, pos, axis, jtype, base_rot,
                                             base_pos, lower, upper, fj, fR, fp, fx, fy, cx,
                                             cy, w, h, xc, yc, r, delta, tau, oR, op, T)
            m2 = min(c2 / r, (r2 - delta) / delta if r2 != np.inf else -1.0)
            if m2 > cur:
                q[:] = qt
                cur = m2
                cov, ratio, jl = c2, r2, j2
                sigma = min(sigma * 1.5, 0.2)
                if m2 >= 0.0:
                    best = min(m2, jl)
                    best_q[:] = q
                    best_cov = cov
                    best_ratio = ratio
                    found = True
                    break
            else:
                sigma = max(sigma * 0.9, 1e-4)
    if found:
        # the occlusion test is the expensive part: run it once, on the kept iterate
        _fk(best_q, parent, rot, pos, axis, jtype, base_rot, base_pos, oR, op)
        R, p = _frame_pose(oR, op, base_rot, base_pos, fj, fR, fp)
        if _view_blocked(p, xc, yc, r, box_T, box_half, n_ring):
            found = False
    qout[:] = best_q if found else q
    out[0] = best if found else -np.inf
    out[1] = best_cov if found else cov
    out[2] = best_ratio if found else ratio
    out[3] = 1.0 if found else 0.0


@nb.njit(cache=True, parallel=True)
def _view_batch(seeds, discs, parent, rot, pos, axis, jtype, base_rot, base_pos, lower, upper,
                fj, fR, fp, fx, fy, cx, cy, w, h, delta, box_T, box_half, n_ring, max_iter,
                good, es_evals, qout, ok, quality, aux):
    n, s, nj = seeds.shape
    for i in nb.prange(n):
        qtmp = np.empty(nj)
        out = np.empty(4)
        for j in range(s):
            ok[i, j] = False
            quality[i, j] = -np.inf
            if np.isnan(seeds[i, j, 0]):
                qout[i, j, :] = np.nan
                aux[i, j, 0] = np.nan
                aux[i, j, 1] = np.nan
                continue
            _view_one(seeds[i, j], parent, rot, pos, axis, jtype, base_rot, base_pos, lower,
                      upper, fj, fR, fp, fx, fy, cx, cy, w, h, discs[i, 0], discs[i, 1],
                      discs[i, 2], delta, box_T, box_half, n_ring, max_iter, good, es_evals,
                      qtmp, out)
            qout[i, j, :] = qtmp
            aux[i, j, 0] = out[1]
            aux[i, j, 1] = out[2]
            if out[3] > 0.5:
                ok[i, j] = True
                quality[i, j] = out[0]
                if out[0] >= good:
                    for jj in range(j + 1, s):
                        ok[i, jj] = False
                        quality[i, jj] = -np.inf
                        qout[i, jj, :] = np.nan
                        aux[i, jj, 0] = np.nan
                        aux[i, jj, 1] = np.nan
                    break


# ------------------------------------------------------------------------- full pose


@nb.njit(cache=True)
def _pose_one(q0, parent, rot, pos, axis, jtype, base_rot, base_pos, support, lower, upper,
              fj, fR, fp, Rt, pt, max_iter, tol, lam, qout):
    """DLS on the 6-D pose error; returns (position error [m], rotation error [rad], iters)."""
    nj = q0.shape[0]
    q = q0.copy()
    _clamp(q, lower, upper)
    oR = np.empty((nj, 3, 3))
    op = np.empty((nj, 3))
    J = np.empty((6, nj))
    e = np.empty(6)
    y = np.empty(6)
    A = np.empty((6, 6))
    ep = 1e9
    er = 1e9
    it = 0
    for it in range(max_iter):  # noqa: B007 - the count is returned
        _fk(q, parent, rot, pos, axis, jtype, base_rot, base_pos, oR, op)
        R, p = _frame_pose(oR, op, base_rot, base_pos, fj, fR, fp)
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


@nb.njit(cache=True, parallel=True)
def _pose_batch(seeds, Rt, pt, parent, rot, pos, axis, jtype, base_rot, base_pos, support,
                lower, upper, fj, fR, fp, max_iter, tol, lam, qout, ok, quality, aux):
    n, s, nj = seeds.shape
    for i in nb.prange(n):
        qtmp = np.empty(nj)
        for j in range(s):
            ok[i, j] = False
            quality[i, j] = -np.inf
            if np.isnan(seeds[i, j, 0]):
                qout[i, j, :] = np.nan
                aux[i, j, 0] = np.nan
                aux[i, j, 1] = np.nan
                continue
            ep, er, _ = _pose_one(seeds[i, j], parent, rot, pos, axis, jtype, base_rot,
                                  base_pos, support, lower, upper, fj, fR, fp, Rt[i], pt[i],
                                  max_iter, tol, lam, qtmp)
            qout[i, j, :] = qtmp
            aux[i, j, 0] = ep
            aux[i, j, 1] = er
            if ep < tol and er < tol:
                ok[i, j] = True
                quality[i, j] = _jl_margin(qtmp, lower, upper)


# ------------------------------------------------------------------------ public API


def _seeds(robot: RobotModel, seeds: np.ndarray, n: int) -> np.ndarray:
    s = np.asarray(seeds, dtype=np.float64)
    if s.ndim == 2:
        s = s[:, None, :]
    if s.ndim != 3 or s.shape[0] != n or s.shape[2] != robot.nq:
        raise ValueError(f"seeds must have shape ({n}, s, {robot.nq}), got {np.shape(seeds)}")
    return np.ascontiguousarray(s)


def _alloc(n: int, s: int, nq: int):
    return (np.empty((n, s, nq)), np.zeros((n, s), dtype=np.bool_), np.empty((n, s)),
            np.empty((n, s, 2)))


def solve_pointat_batch(robot: RobotModel, targets: np.ndarray, seeds: np.ndarray, *,
                        max_iter: int = 60, tol: float = 1e-4, lam: float = 1e-3,
                        k_null: float = 0.01, aims: np.ndarray | None = None) -> IKResult:
    """EPMC IK: tool tip at distance d in [eps_min, eps_max] from the target, axis through it.

    Args:
        robot: the robot (its task thresholds give the band and the pointing tolerance).
        targets: MPOI positions in B [m], shape (n, 3); acceptance is judged against them.
        seeds: start configurations [rad], shape (n, s, nq) or (n, nq).
        aims: optional points the axis is steered through instead, (n, s, 3) [m]: an aim a
            few mm beside the MPOI uses the pointing tolerance to reach a little further.
    """
    t = np.ascontiguousarray(np.asarray(targets, dtype=np.float64).reshape(-1, 3))
    s = _seeds(robot, seeds, t.shape[0])
    if aims is None:
        a = np.ascontiguousarray(np.broadcast_to(t[:, None, :], (s.shape[0], s.shape[1], 3)))
    else:
        a = np.ascontiguousarray(np.asarray(aims, dtype=np.float64))
        if a.shape != (s.shape[0], s.shape[1], 3):
            raise ValueError(f"aims must have shape {(s.shape[0], s.shape[1], 3)}, got {a.shape}")
    task = robot.config.task
    q, ok, qual, aux = _alloc(s.shape[0], s.shape[1], robot.nq)
    ch = robot.chain
    _pointat_batch(s, t, a, *chain_args(ch), ch.support, ch.lower, ch.upper, robot.tool.joint,
                   robot.tool.rot, robot.tool.pos, robot.tool_axis, task.eps_min, task.eps_max,
                   math.radians(task.pointing_tol_deg), max_iter, tol, lam, k_null,
                   q, ok, qual, aux)
    return IKResult(q, ok, qual, aux)


def solve_view_batch(robot: RobotModel, discs: np.ndarray, seeds: np.ndarray, *,
                     max_iter: int = 40, good: float = 0.25, n_ring: int = 128,
                     es_evals: int = 0) -> IKResult:
    """NSV IK: a camera pose that covers the disc with area ratio >= delta, unoccluded.

    Args:
        robot: the robot (camera intrinsics and delta from its config).
        discs: TROI discs (x, y, r) in B [m], shape (n, 3).
        seeds: start configurations [rad], shape (n, s, nq) or (n, nq).
        good: stop the ascent once the quality reaches this value.
        es_evals: evaluations of the (1+1)-ES fallback after an infeasible ascent (0: off).
    """
    d = np.ascontiguousarray(np.asarray(discs, dtype=np.float64).reshape(-1, 3))
    s = _seeds(robot, seeds, d.shape[0])
    cam = robot.config.camera
    q, ok, qual, aux = _alloc(s.shape[0], s.shape[1], robot.nq)
    ch = robot.chain
    bb = robot.body_boxes
    _view_batch(s, d, *chain_args(ch), ch.lower, ch.upper, robot.camera.joint, robot.camera.rot,
                robot.camera.pos, cam.fx, cam.fy, cam.cx, cam.cy, float(cam.width),
                float(cam.height), robot.config.task.delta, np.ascontiguousarray(bb.T),
                np.ascontiguousarray(bb.half), n_ring, max_iter, good, es_evals, q, ok, qual,
                aux)
    return IKResult(q, ok, qual, aux)


def solve_pose_batch(robot: RobotModel, frame, targets: np.ndarray, seeds: np.ndarray, *,
                     max_iter: int = 100, tol: float = 1e-4, lam: float = 1e-3) -> IKResult:
    """Full-pose IK of ``frame`` (a :class:`~reachmap.kinematics.Frame`).

    Args:
        targets: target poses in B, shape (n, 4, 4).
        seeds: start configurations [rad], shape (n, s, nq) or (n, nq).
    """
    T = np.asarray(targets, dtype=np.float64).reshape(-1, 4, 4)
    s = _seeds(robot, seeds, T.shape[0])
    q, ok, qual, aux = _alloc(s.shape[0], s.shape[1], robot.nq)
    ch = robot.chain
    _pose_batch(s, np.ascontiguousarray(T[:, :3, :3]), np.ascontiguousarray(T[:, :3, 3]),
                *chain_args(ch), ch.support, ch.lower, ch.upper, frame.joint, frame.rot,
                frame.pos, max_iter, tol, lam, q, ok, qual, aux)
    return IKResult(q, ok, qual, aux)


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
