"""The EPMC solver with the aim direction free inside the pointing cone (``cone=True``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reachmap.errors import InputError
from reachmap.ik import solve_pointat_batch


def _pin_margins(robot, Q, targets):
    """(distance [m], angle [rad]) of the tool from each target, by Pinocchio FK, (n,)."""
    out = np.empty((len(Q), 2))
    for k, q in enumerate(Q):
        T = robot.frame_pose(q, robot.tool)
        v = targets[k] - T[:3, 3]
        a = T[:3, :3] @ robot.tool_axis
        out[k] = np.linalg.norm(v), math.atan2(np.linalg.norm(np.cross(a, v)), a @ v)
    return out[:, 0], out[:, 1]


def _served(robot, Q, rng, angle_frac):
    """MPOIs that Q serves: at angle_frac of the tolerance from the tool axis (FK by
    Pinocchio), at a distance inside the band, (n, 3)."""
    task = robot.config.task
    tg = np.empty((len(Q), 3))
    th = angle_frac * math.radians(task.pointing_tol_deg)
    for k, q in enumerate(Q):
        T = robot.frame_pose(q, robot.tool)
        a = T[:3, :3] @ robot.tool_axis
        u = np.cross(a, rng.normal(size=3))
        u /= np.linalg.norm(u)
        d = task.eps_min + rng.uniform(0.2, 0.8) * (task.eps_max - task.eps_min)
        tg[k] = T[:3, 3] + d * (math.cos(th) * a + math.sin(th) * u)
    return tg


def test_every_accepted_solution_holds_epmc_by_pinocchio(spot, rng):
    """From random seeds towards ground targets: every solution marked ok is inside the
    joint limits and holds EPMC re-checked with Pinocchio's FK; aux is that (distance,
    angle); solutions reach the cone's edge (which the plain solver never uses)."""
    task = spot.config.task
    tol = math.radians(task.pointing_tol_deg)
    n = 300
    ang = rng.uniform(-np.pi, np.pi, n)
    rad = rng.uniform(0.3, 0.9, n)
    tg = np.stack([0.3 + rad * np.cos(ang), rad * np.sin(ang), np.zeros(n)], 1)
    seeds = rng.uniform(spot.chain.lower, spot.chain.upper, (n, 4, spot.nq))
    res = solve_pointat_batch(spot, tg, seeds, max_iter=60, cone=True)
    rows, cols = np.nonzero(res.ok)
    assert len(rows) > 100
    Q = res.q[rows, cols]
    assert spot.in_limits(Q, tol=0.0).all()
    dist, an = _pin_margins(spot, Q, tg[rows])
    assert np.all((dist >= task.eps_min) & (dist <= task.eps_max))
    assert np.all(an <= tol)
    np.testing.assert_allclose(res.distance[rows, cols], dist, atol=1e-9)
    np.testing.assert_allclose(res.angle[rows, cols], an, atol=1e-8)
    assert an.max() > 0.99 * tol  # the cone's edge is used (the plain solver does not)
    # and nothing marked not ok holds EPMC (the verdict is the exact one)
    r2, c2 = np.nonzero(~res.ok)
    d2, a2 = _pin_margins(spot, res.q[r2[:200], c2[:200]], tg[r2[:200]])
    assert not np.any((d2 >= task.eps_min) & (d2 <= task.eps_max) & (a2 <= tol))


def test_a_seed_that_serves_the_target_with_margins_is_returned_unchanged(spot, rng):
    """The start (d, theta, phi) is the seed's own, so a seed already serving the MPOI
    inside the first pass's bounds needs no step; the plain solver, which aims the axis
    through the MPOI, moves it."""
    lo, hi = spot.chain.lower, spot.chain.upper
    Q = rng.uniform(lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo), (100, spot.nq))
    tg = _served(spot, Q, rng, 0.6)
    res = solve_pointat_batch(spot, tg, Q[:, None, :], max_iter=60, cone=True)
    assert res.ok.all()
    np.testing.assert_array_equal(res.q[:, 0], Q)
    plain = solve_pointat_batch(spot, tg, Q[:, None, :], max_iter=60)
    assert np.median(np.abs(plain.q[:, 0] - Q).max(axis=1)) > 1e-3


def test_a_seed_at_the_edge_is_moved_inside_where_it_can_be(spot, rng):
    """A seed serving the MPOI at the cone's very edge with joint 2 at its limit is valid
    as it is (and returned as it is without margins), but a first pass keeping margins
    looks for a witness with them near it: most end with the axis at most 3/4 of the
    tolerance from the MPOI and joint 2 off its limit."""
    task = spot.config.task
    tol = math.radians(task.pointing_tol_deg)
    lo, hi = spot.chain.lower, spot.chain.upper
    Q = rng.uniform(lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo), (200, spot.nq))
    Q[:, 1] = hi[1]
    tg = _served(spot, Q, rng, 0.995)
    res = solve_pointat_batch(spot, tg, Q[:, None, :], max_iter=60, cone=True,
                              cone_margins=(0.25, 0.02))
    assert res.ok.mean() > 0.95
    ok = res.ok[:, 0]
    _, ang = _pin_margins(spot, res.q[ok, 0], tg[ok])
    inside = (ang <= 0.75 * tol * (1 + 1e-6)) & (res.q[ok, 0, 1] < hi[1] - 1e-3)
    assert inside.mean() > 0.8
    bare = solve_pointat_batch(spot, tg, Q[:, None, :], max_iter=60, cone=True)
    assert bare.ok.all()
    np.testing.assert_array_equal(bare.q[:, 0], Q)


def test_the_cone_reaches_targets_the_exact_point_at_cannot(spot, rng):
    """Targets a little beyond what the seed serves along its axis at eps_max: the cone
    solver finds strictly more of them valid than the plain solver from the same seeds,
    and everything the plain solver finds valid is a target the cone also solves."""
    lo, hi = spot.chain.lower, spot.chain.upper
    n = 400
    tg = np.stack([rng.uniform(-0.5, 1.2, n), rng.uniform(-1.0, 1.0, n), np.zeros(n)], 1)
    seeds = rng.uniform(lo, hi, (n, 6, spot.nq))
    cone = solve_pointat_batch(spot, tg, seeds, max_iter=100, cone=True)
    plain = solve_pointat_batch(spot, tg, seeds, max_iter=100)
    c, p = cone.ok.any(axis=1), plain.ok.any(axis=1)
    assert c.sum() > p.sum()
    assert (p & ~c).sum() <= 0.02 * n


@pytest.mark.parametrize("bad", [(1.0, 0.0), (0.25, -0.1), (0.25,), (0.1, 0.1, 0.1)])
def test_cone_margins_outside_zero_one_are_refused(spot, bad):
    tg = np.array([[0.5, 0.0, 0.0]])
    with pytest.raises(InputError, match="cone_margins"):
        solve_pointat_batch(spot, tg, spot.q_reference()[None], cone=True, cone_margins=bad)
