"""The public solvers' contract: named result records, the project's errors on bad input,
and one compiled signature per kernel."""

from __future__ import annotations

import numpy as np
import pytest

from reachmap.errors import InputError, ReachmapError
from reachmap.ik import (
    IKResult,
    PointAtResult,
    PoseResult,
    ViewResult,
    solve_pointat_batch,
    solve_pointat_clear_batch,
    solve_pose_batch,
    solve_view_batch,
    solve_view_clear_batch,
)
from reachmap.model.kinematics import fk_batch


def _seeds(robot, rng, n, s):
    return rng.uniform(robot.chain.lower, robot.chain.upper, (n, s, robot.nq))


def _targets(rng, n):
    ang = rng.uniform(-np.pi, np.pi, n)
    rad = rng.uniform(0.4, 0.8, n)
    return np.stack([0.3 + rad * np.cos(ang), rad * np.sin(ang), np.zeros(n)], 1)


def test_pointat_result_names_its_fields(spot, rng):
    """distance and angle are the two columns of aux; shapes (n, s); an empty seed is NaN
    and not ok."""
    tg = _targets(rng, 6)
    seeds = _seeds(spot, rng, 6, 2)
    seeds[2, 1] = np.nan
    res = solve_pointat_batch(spot, tg, seeds, cone=True)
    assert isinstance(res, PointAtResult)
    assert res.q.shape == (6, 2, spot.nq) and res.distance.shape == res.angle.shape == (6, 2)
    np.testing.assert_array_equal(res.aux, np.stack([res.distance, res.angle], -1))
    assert np.isnan(res.distance[2, 1]) and not res.ok[2, 1]
    assert np.isneginf(res.quality[~res.ok]).all()
    # the distance is that of the tool tip from the target, by the FK of the solution
    rows, cols = np.nonzero(~np.isnan(res.distance))
    T = fk_batch(spot.chain, spot.tool, res.q[rows, cols])
    np.testing.assert_allclose(res.distance[rows, cols],
                               np.linalg.norm(tg[rows] - T[:, :3, 3], axis=1), atol=1e-9)


def test_view_result_names_its_fields(spot, rng):
    """coverage_margin and area_ratio are the two columns of aux."""
    tg = _targets(rng, 4)
    discs = np.concatenate([tg[:, :2], np.full((4, 1), 0.25)], 1)
    res = solve_view_batch(spot, discs, _seeds(spot, rng, 4, 2), max_iter=5)
    assert isinstance(res, ViewResult)
    np.testing.assert_array_equal(res.aux, np.stack([res.coverage_margin, res.area_ratio], -1))
    assert res.coverage_margin.shape == (4, 2)


def test_pose_result_and_the_generic_record(spot, rng):
    """The pose solver's errors are named; IKResult still takes (q, ok, quality, aux), as
    the map builder builds it from any named result."""
    Q = rng.uniform(spot.chain.lower, spot.chain.upper, (3, spot.nq))
    T = fk_batch(spot.chain, spot.tool, Q)
    res = solve_pose_batch(spot, spot.tool, T, Q[:, None, :])
    assert isinstance(res, PoseResult)
    assert res.ok.all() and (res.position_error < 1e-4).all()
    g = IKResult(res.q, res.ok, res.quality, res.aux)
    np.testing.assert_array_equal(g.aux[..., 1], res.rotation_error)


BAD = [
    ("targets", lambda s, rng: (np.zeros((3, 2)), _seeds(s, rng, 3, 1))),
    ("seeds", lambda s, rng: (np.zeros((3, 3)), np.zeros((3, 1, s.nq + 1)))),
    ("seeds", lambda s, rng: (np.zeros((3, 3)), np.zeros((2, 1, s.nq)))),
    ("seeds", lambda s, rng: (np.zeros((3, 3)), "abc")),
]


@pytest.mark.parametrize(("what", "make"), BAD)
@pytest.mark.parametrize("solver", [solve_pointat_batch, solve_pointat_clear_batch,
                                    solve_view_batch, solve_view_clear_batch])
def test_bad_inputs_raise_input_error(spot, rng, solver, what, make):
    """Every public solver refuses arrays of the wrong shape with InputError (a
    ReachmapError), naming the argument, before any kernel runs."""
    a, b = make(spot, rng)
    if what == "targets" and solver in (solve_view_batch, solve_view_clear_batch):
        what = "discs"
    with pytest.raises(InputError, match=what):
        solver(spot, a, b)
    assert issubclass(InputError, ReachmapError)


def test_bad_aims_pose_targets_and_fk_raise_input_error(spot, rng):
    seeds = _seeds(spot, rng, 3, 2)
    with pytest.raises(InputError, match="aims"):
        solve_pointat_batch(spot, np.zeros((3, 3)), seeds, aims=np.zeros((3, 1, 3)))
    with pytest.raises(InputError, match="targets"):
        solve_pose_batch(spot, spot.tool, np.zeros((3, 3, 3)), seeds)
    with pytest.raises(InputError, match="Q"):
        fk_batch(spot.chain, spot.tool, np.zeros((2, spot.nq + 1)))
    with pytest.raises(InputError, match="cone_margins"):
        solve_pointat_batch(spot, np.zeros((3, 3)), seeds, cone=True, cone_margins=("a", 1))


def test_every_kernel_compiles_once(spot, rng):
    """Calls with different options and array layouts (non-contiguous seeds, (n, nq)
    seeds, one seed per target, read-only views, integer thresholds) reuse the one
    compiled signature of each batch kernel."""
    from reachmap.ik import _pointat as P
    from reachmap.ik import _view as V

    tg = _targets(rng, 3)
    discs = np.concatenate([tg[:, :2], np.full((3, 1), 0.25)], 1)
    seeds = _seeds(spot, rng, 3, 4)
    solve_pointat_batch(spot, tg, seeds[:, ::2], max_iter=5)
    solve_pointat_batch(spot, tg, seeds[:, 0], max_iter=5, stop=1, aims=tg[:, None, :])
    solve_pointat_batch(spot, tg, seeds, max_iter=5, cone=True, cone_margins=(0, 0))
    solve_pointat_clear_batch(spot, tg.astype(np.float32), seeds, iters=2)
    solve_view_batch(spot, discs, seeds[:, ::2], max_iter=2, good=1, refine_iters=2)
    solve_view_clear_batch(spot, discs, seeds, iters=2)
    # one seed per target (the broadcast aims are then contiguous) and read-only inputs
    ro = np.broadcast_to(seeds[:1, :1], (3, 1, spot.nq))
    solve_pointat_batch(spot, np.broadcast_to(tg[:1], tg.shape), ro, max_iter=2)
    solve_view_batch(spot, np.broadcast_to(discs[:1], discs.shape), ro, max_iter=1)
    for k in (P._epmc_batch, V._nsv_batch):
        assert len(k.signatures) == 1, k.signatures
    for k in (V._view_refine, V._view_objective, P._pointat_verdict):
        assert len(k.signatures) <= 1, k.signatures
