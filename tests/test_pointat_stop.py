"""The EPMC solver's early stop: the first valid iterate on the way from the seed."""

from __future__ import annotations

import math

import numpy as np

from reachmap.constraints import epmc
from reachmap.ik import solve_pointat_batch
from reachmap.model.kinematics import fk_batch


def _quality(robot, Q, targets):
    """min(band margin, pointing margin) by the public EPMC functions, (n,)."""
    task = robot.config.task
    T = fk_batch(robot.chain, robot.tool, Q)
    dist, ang = epmc.epmc_margins(T[:, :3, 3], T[:, :3, :3] @ robot.tool_axis, targets)
    half = 0.5 * (task.eps_max - task.eps_min)
    band = np.minimum(dist - task.eps_min, task.eps_max - dist) / half
    return np.minimum(band, 1.0 - ang / math.radians(task.pointing_tol_deg))


def _targets_for(robot, Q, rng, angle_frac):
    """MPOIs that Q already serves: along a direction within angle_frac of the tolerance
    from the tool axis, at a distance inside the band."""
    task = robot.config.task
    T = fk_batch(robot.chain, robot.tool, Q)
    a = T[:, :3, :3] @ robot.tool_axis
    u = np.cross(a, rng.normal(size=a.shape))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    th = angle_frac * math.radians(task.pointing_tol_deg)
    w = math.cos(th) * a + math.sin(th) * u
    d = rng.uniform(0.3, 0.7, (len(Q), 1)) * (task.eps_max - task.eps_min) + task.eps_min
    return T[:, :3, 3] + d * w


def test_a_seed_good_enough_is_returned_unchanged(spot, rng):
    Q = rng.uniform(spot.chain.lower, spot.chain.upper, (200, spot.nq))
    tg = _targets_for(spot, Q, rng, 0.5)
    q0 = _quality(spot, Q, tg)
    assert np.all(q0 > 0.2)
    res = solve_pointat_batch(spot, tg, Q[:, None, :], max_iter=60, stop=0.2)
    assert res.ok.all()
    np.testing.assert_array_equal(res.q[:, 0], Q)
    # without the stop the solver moves them (to the exact point-at and mid-range joints)
    conv = solve_pointat_batch(spot, tg, Q[:, None, :], max_iter=60)
    assert np.median(np.abs(conv.q[:, 0] - Q).max(axis=1)) > 1e-3


def test_early_solutions_hold_the_stop_quality_and_stay_closer(spot, rng):
    """From seeds that miss the MPOI, a stopped solve ends valid with at least the stop
    quality (re-checked by the public EPMC functions), and no farther from its seed than
    the converged solve, in the median."""
    Q = rng.uniform(spot.chain.lower, spot.chain.upper, (300, spot.nq))
    tg = _targets_for(spot, Q, rng, 2.5)  # outside the pointing tolerance
    assert np.all(_quality(spot, Q, tg) < 0)
    early = solve_pointat_batch(spot, tg, Q[:, None, :], max_iter=60, stop=0.1)
    conv = solve_pointat_batch(spot, tg, Q[:, None, :], max_iter=60)
    ok = early.ok[:, 0]
    assert ok.mean() > 0.8
    qe = _quality(spot, early.q[ok, 0], tg[ok])
    assert np.all(qe >= 0.1 - 1e-9)
    np.testing.assert_allclose(early.quality[ok, 0], np.minimum(
        qe, _jl(spot, early.q[ok, 0])), atol=1e-9)
    both = ok & conv.ok[:, 0]
    de = np.abs(early.q[both, 0] - Q[both]).max(axis=1)
    dc = np.abs(conv.q[both, 0] - Q[both]).max(axis=1)
    assert np.median(de) < np.median(dc)


def _jl(robot, Q):
    lo, hi = robot.chain.lower, robot.chain.upper
    h = 0.5 * (hi - lo)
    return np.min(np.minimum(Q - lo, hi - Q) / h, axis=1)
