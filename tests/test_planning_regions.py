"""Regions from maps (nearest cell, never-optimistic radius) and from rings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reachmap.errors import InfeasibleProblem, InputError
from reachmap.maps import ReachMap, lookup, world_to_body
from reachmap.planning.regions import (
    MapRegions,
    RingRegions,
    candidates_rm,
    candidates_ro,
    in_rm,
    in_ro,
)
from reachmap.planning.synthetic import synthetic_reach_map


@pytest.fixture(scope="module")
def rmap() -> ReachMap:
    return synthetic_reach_map(0.02)


@pytest.fixture(scope="module")
def regions(rmap: ReachMap) -> MapRegions:
    return MapRegions(rmap)


def test_membership_equals_contract_lookup(rmap: ReachMap, regions: MapRegions) -> None:
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(-1.5, 1.5, (4000, 2)), rng.uniform(-4, 4, 4000)])
    target = np.array([0.2, -0.1])
    pb = world_to_body(poses, target)
    m = rmap.manipulation
    assert np.array_equal(in_rm(regions, poses, target), lookup(m.x, m.y, m.feasible, pb))
    o = rmap.observation
    for r in (0.2, 0.234, 0.3):
        k = o.layer_for_radius(r)
        expected = lookup(o.x, o.y, o.feasible[k], pb)
        assert np.array_equal(in_ro(regions, poses, [*target, r]), expected)
    assert in_rm(regions, poses, target).any() and not in_rm(regions, poses, target).all()


def test_radius_between_bins_is_never_optimistic(regions: MapRegions) -> None:
    """The synthetic R_o shrinks with r, so the larger bin's set is a subset."""
    rng = np.random.default_rng(1)
    poses = np.column_stack([rng.uniform(-1.5, 1.5, (20000, 2)), rng.uniform(-4, 4, 20000)])
    between = in_ro(regions, poses, [0, 0, 0.2449])
    upper = in_ro(regions, poses, [0, 0, 0.25])
    lower = in_ro(regions, poses, [0, 0, 0.24])
    assert np.array_equal(between, upper)
    assert (lower & ~upper).any()


def test_candidates_are_members_and_witness_is_the_cell(rmap: ReachMap,
                                                        regions: MapRegions) -> None:
    troi = np.array([0.5, 0.7, 0.25])
    yaws = np.array([-2.0, 0.3, 1.7])
    c = candidates_ro(regions, troi, yaws)
    assert len(c) == 3 * regions.ro_points(0.25)[0].shape[0]
    assert in_ro(regions, c, troi).all()
    c3 = candidates_rm(regions, troi[:2], yaws)
    assert in_rm(regions, c3, troi[:2]).all()
    # the fake witness is the polar coordinates of the target around the arm base
    pose = c[17]
    q = regions.ro_witness(pose, troi)
    pb = world_to_body(pose, troi[:2])
    base = rmap.config["arm_base"]
    assert q[0] == pytest.approx(math.atan2(pb[1] - base[1], pb[0] - base[0]), abs=0.05)
    assert q[1] == pytest.approx(math.hypot(pb[0] - base[0], pb[1] - base[1]), abs=0.02)
    assert regions.rm_witness(np.array([50.0, 0, 0]), troi[:2]) is None


def test_yaw_matters_with_maps_but_not_with_rings(regions: MapRegions) -> None:
    pose = np.array([-0.8, 0.0, 0.0])  # the target 0.8 m ahead: reachable facing it
    assert in_rm(regions, pose, [0.0, 0.0])[0]
    assert not in_rm(regions, np.array([-0.8, 0.0, math.pi]), [0.0, 0.0])[0]
    rings = RingRegions(0.45, 0.75, 0.25, 0.55)
    for yaw in np.linspace(-3, 3, 7):
        assert in_rm(rings, np.array([-0.4, 0.0, yaw]), [0.0, 0.0])[0]
        assert not in_rm(rings, np.array([-0.6, 0.0, yaw]), [0.0, 0.0])[0]
        assert in_ro(rings, np.array([-0.6, 0.0, yaw]), [0.0, 0.0, 0.2])[0]


def test_ring_candidates_cover_the_annulus() -> None:
    rings = RingRegions(0.45, 0.75, 0.25, 0.55, resolution=0.02)
    pts, _ = rings.ro_points(0.25)
    rho = np.hypot(pts[:, 0], pts[:, 1])
    assert rho.min() >= 0.45 and rho.max() <= 0.75
    # every point of the annulus has a candidate within the resolution
    rng = np.random.default_rng(2)
    th, rr = rng.uniform(0, 2 * np.pi, 500), rng.uniform(0.45, 0.75, 500)
    q = np.column_stack([rr * np.cos(th), rr * np.sin(th)])
    d = np.min(np.hypot(q[:, None, 0] - pts[None, :, 0], q[:, None, 1] - pts[None, :, 1]), 1)
    assert d.max() < 0.02


def test_bad_radius_and_empty_layer(rmap: ReachMap, regions: MapRegions) -> None:
    with pytest.raises(InputError, match="outside the map's range"):
        in_ro(regions, np.zeros(3), [0, 0, 0.35])
    with pytest.raises(InputError):
        in_ro(regions, np.zeros(3), [0, 0, -0.1])
    with pytest.raises(InputError):
        in_rm(regions, np.zeros(3), [float("nan"), 0])
    o = rmap.observation
    empty = ReachMap(**{**rmap.__dict__, "observation": type(o)(
        x=o.x, y=o.y, r=o.r, feasible=np.zeros_like(o.feasible), q=o.q, quality=o.quality)})
    with pytest.raises(InfeasibleProblem) as ei:
        MapRegions(empty).ro_points(0.25)
    assert ei.value.constraint == "R_o"
