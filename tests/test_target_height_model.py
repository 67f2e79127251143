"""Target heights in the robot model: raising the target plane by h is lowering the body by
h for the kinematics (poses in the target frame B_h are those in B_0 minus h on z), while
the ground the body stands on does not move (the collision answers are the same)."""

from __future__ import annotations

import numpy as np
import pytest

from reachmap.errors import ConfigError
from reachmap.model.kinematics import fk_batch
from reachmap.model.registry import load_robot

H = 0.15


@pytest.fixture(scope="module")
def raised(spot_source):
    return load_robot(spot_source, target_height=H)


def _random_q(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = robot.chain.lower, robot.chain.upper
    return lo + (hi - lo) * rng.random((n, robot.nq))


def test_poses_in_the_raised_frame_are_lowered_by_h(spot, raised):
    assert raised.target_height == H and raised.base_height == pytest.approx(
        spot.base_height - H)
    for q in _random_q(spot, 5):
        for frame in (spot.tool, spot.camera):
            a, b = spot.frame_pose(q, frame), raised.frame_pose(q, frame)
            assert np.allclose(a[:3, :3], b[:3, :3], atol=1e-12)
            assert np.allclose(b[:3, 3], a[:3, 3] - [0.0, 0.0, H], atol=1e-12)


def test_compiled_fk_of_the_raised_chain_matches_pinocchio(raised):
    Q = _random_q(raised, 20, seed=1)
    T = fk_batch(raised.chain, raised.tool, Q)
    for k in range(len(Q)):
        assert np.allclose(T[k], raised.frame_pose(Q[k], raised.tool), atol=1e-9)


def test_the_ground_stays_under_the_feet(spot, raised):
    Q = _random_q(spot, 400, seed=2)
    hit0, hith = spot.collides(Q), raised.collides(Q)
    assert hit0.any() and (~hit0).any()  # a sample that tells collisions apart
    assert np.array_equal(hit0, hith)
    # the clearance spheres' boxes (the ground slab among them) are lowered by h in B_h
    s0, sh = spot.spheres(), raised.spheres()
    k = s0.box_names.index("ground")
    assert sh.box_names == s0.box_names
    assert np.allclose(sh.box_T[k][:3, 3], s0.box_T[k][:3, 3] - [0.0, 0.0, H])


def test_a_target_height_beyond_two_metres_is_refused(spot_source):
    with pytest.raises(ConfigError, match="target height"):
        load_robot(spot_source, target_height=2.5)
    with pytest.raises(ConfigError, match="target height"):
        load_robot(spot_source, target_height=float("nan"))
