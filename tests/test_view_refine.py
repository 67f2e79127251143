"""The max-min refinement of the NSV solver: its QP step against a general solver, and its
results against the public constraint functions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from reachmap.analysis.validate import _border, _inner_border
from reachmap.constraints import nsv, occlusion
from reachmap.ik import solve_view_batch
from reachmap.ik._maxmin import _minmax_step
from reachmap.model.kinematics import fk_batch


def _objective(v, G, mu, d):
    return float(np.min(v + G @ d) - d @ d / (2 * mu))


@pytest.mark.parametrize("m", [1, 2, 3, 5, 6, 7, 8])
def test_minmax_step_is_the_qp_optimum(m, rng):
    """d = argmax_d min_i (v_i + G_i d) - |d|^2 / (2 mu). The objective is concave, so d is
    the optimum iff no nearby point is better (random probes), and no general solver
    (SLSQP on the epigraph form, judged on the same objective) beats it."""
    n = 6
    for _ in range(20):
        v = rng.normal(0, 0.3, m)
        G = rng.normal(0, 1.0, (m, n))
        mu = float(10 ** rng.uniform(-2, 0.5))
        d = np.empty(n)
        nu = _minmax_step(v, G, mu, d)
        assert np.isfinite(nu)
        f0 = _objective(v, G, mu, d)
        assert nu == pytest.approx(np.min(v + G @ d), abs=1e-7)  # predicted minimum
        for scale in (1e-4, 1e-2, 1e-1, 1.0):
            probes = d + scale * rng.normal(size=(300, n))
            assert max(_objective(v, G, mu, z) for z in probes) <= f0 + 1e-10
        cons = [{"type": "ineq", "fun": lambda z, gi=G[i], vi=v[i]: vi + gi @ z[:n] - z[n]}
                for i in range(m)]
        z0 = np.concatenate([np.zeros(n), [float(np.min(v))]])
        res = minimize(lambda z, mu=mu: -(z[n] - z[:n] @ z[:n] / (2 * mu)), z0,
                       constraints=cons, method="SLSQP",
                       options={"ftol": 1e-12, "maxiter": 500})
        assert _objective(v, G, mu, res.x[:n]) <= f0 + 1e-8 * (1.0 + abs(f0))


def _border_discs(small_map, layer):
    """The cells on both sides of a layer's boundary, each with up to 8 witnesses of its
    feasible neighbours (never its own) as seeds. The outer side alone is not enough: on
    a nearly complete map the solver finds little there, with or without refinement."""
    om = small_map.observation
    f = om.feasible[layer]
    cells = np.argwhere(_border(f) | _inner_border(f))
    seeds = np.full((len(cells), 8, om.q.shape[-1]), np.nan)
    for c, (i, j) in enumerate(cells):
        k = 0
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                a, b = i + di, j + dj
                inside = 0 <= a < f.shape[0] and 0 <= b < f.shape[1]
                if (di, dj) != (0, 0) and inside and f[a, b] and k < 8:
                    seeds[c, k] = om.q[layer, a, b]
                    k += 1
    discs = np.stack([om.x[cells[:, 0]], om.y[cells[:, 1]],
                      np.full(len(cells), om.r[layer])], 1)
    return discs, seeds


@pytest.mark.slow
def test_refinement_adds_views_and_every_view_is_valid(small_map, spot):
    """From the neighbours' witnesses at the cells along the boundary of a coarse map, the
    refinement finds valid views the soft-min ascent alone does not (and never loses one);
    each one passes the public NSV and occlusion checks at the disc."""
    cam, delta = spot.config.camera, spot.config.task.delta
    bb = spot.body_boxes
    discs, seeds = _border_discs(small_map, len(small_map.observation.r) // 2)
    plain = solve_view_batch(spot, discs, seeds, max_iter=30, good=0.05)
    ref = solve_view_batch(spot, discs, seeds, max_iter=30, good=0.05, refine_iters=60)
    a, b = plain.ok.any(1), ref.ok.any(1)
    assert not (a & ~b).any()
    assert b.sum() > a.sum(), (int(a.sum()), int(b.sum()))
    Tc = fk_batch(spot.chain, spot.camera, ref.q[ref.ok])
    for T, (x, y, r) in zip(Tc, discs[np.nonzero(ref.ok)[0]], strict=True):
        c = np.array([x, y])
        assert nsv.coverage_margin(T, cam, c, r) >= 0.0
        assert nsv.area_ratio(T, cam, c, r) >= delta
        assert not occlusion.view_blocked(T[:3, 3], c, r, bb.T, bb.half, n_ring=128)
    assert spot.in_limits(ref.q[ref.ok]).all()
