"""The proximal max-min step that both refinements take (:func:`reachmap.ik._pointat.
_pointat_refine` on the EPMC margins, :func:`reachmap.ik._view._view_refine` on the NSV
margins), each with the arm's clearance as one more margin.

A refinement maximises the least of a few smooth margins v_i(q): from q it solves the
proximal QP of :func:`_minmax_step` on the margins' linearisations (trust parameter mu,
first set by :func:`_maxmin_mu0`), keeps only the margins a step of that size can make the
least and drops joints at a limit that the step would push out (:func:`_maxmin_propose`),
accepts the trial if the least margin rose (mu doubled) or shrinks mu by 4 and tries again.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from reachmap._arraycopy import copy_into
from reachmap.ik._common import _clamp

# Quality at which a refinement that started infeasible stops: a margin beyond rounding
# (0.5 % of r, 0.5 % of delta), without pulling the view far from where it became valid.
_REFINE_GOOD = 0.005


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
            copy_into(Gs[m], G[i])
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


@nb.njit(cache=True, inline="always")
def _maxmin_scratch(m, nj):
    """Scratch arrays of a refinement with at most m margins over nj joints: the margins
    v, vt (m,) at q and at the trial point, their gradients G (m, nj), the step QP's
    copies vs (m,), Gs (m, nj), the arm clearance's gradients ga, gat (nj,) at q and at
    the trial point (zeros), the step d (nj,) and the trial point qt (nj,)."""
    return (np.empty(m), np.empty(m), np.empty((m, nj)), np.empty(m), np.empty((m, nj)),
            np.zeros(nj), np.zeros(nj), np.empty(nj), np.empty(nj))
