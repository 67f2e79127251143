"""``[task] min_clearance``: the builder's collision check rejects configurations closer
than the margin to a collision, checked against coal's distances."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from reachmap.model.registry import load_robot
from reachmap.model.robot import build_robot


def _with_margin(src, margin: float):
    cfg = src.config
    cfg = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, min_clearance=margin))
    return build_robot(src.urdf_text, cfg, package_dirs=[])


def _pair_distances(robot, Q: np.ndarray) -> np.ndarray:
    """coal's distance [m] of every collision pair (negative: penetration), (n, npairs): an
    independent query (distances, not collisions with a margin)."""
    data, gdata = robot.model.createData(), pin.GeometryData(robot.geom)
    out = np.empty((len(Q), len(robot.geom.collisionPairs)))
    for n, q in enumerate(Q):
        pin.computeDistances(robot.model, data, robot.geom, gdata, q)
        out[n] = [r.min_distance for r in gdata.distanceResults]
    return out


@pytest.fixture(scope="module")
def configs(spot):
    """Configurations (n, nq) from clear to colliding: around the reference configuration."""
    rng = np.random.default_rng(3)
    lo, hi = spot.chain.lower, spot.chain.upper
    return np.clip(spot.q_reference() + rng.normal(0, 0.6, (400, spot.nq)), lo, hi)


@pytest.mark.parametrize("margin", [0.01, 0.03])
def test_collides_with_a_margin_is_a_pair_closer_than_it(spot_source, spot, configs, margin):
    """A configuration collides when a pair is closer than the margin, except pairs already
    closer than it at the reference configuration (the Z1's wrist links 4 and 6 are 15 mm
    apart in every configuration), which must only not penetrate."""
    robot = _with_margin(spot_source, margin)
    ref = _pair_distances(robot, robot.q_reference()[None])[0]
    m = np.where(ref >= margin, margin, 0.0)
    d = _pair_distances(robot, configs)
    oracle = (d < m).any(axis=1)
    far = (np.abs(d - m) > 1e-3).all(axis=1)  # away from the thresholds (coal's tolerances)
    hit = robot.collides(configs)  # the pooled path (>= 64 configurations)
    assert np.array_equal(hit[far], oracle[far])
    assert 0 < int(oracle[far].sum()) < far.sum()  # both verdicts occur
    plain = spot.collides(configs)
    assert np.all(hit >= plain) and (hit & ~plain).any()  # the margin only adds collisions
    assert np.array_equal(robot.collides(configs[:40]), hit[:40])  # the serial path agrees
    tight = robot.tight_pairs()
    assert all(dk < margin for *_, dk in tight) and len(tight) == int((ref < margin).sum())
    if margin > 0.016:
        assert any({a, b} == {"link04_0", "link06_0"} for a, b, _ in tight)


def test_no_margin_is_the_default_robot(spot_source, configs):
    """min_clearance = 0 is what the default robot has: the same answers, no tight pairs."""
    robot = _with_margin(spot_source, 0.0)
    assert np.array_equal(robot.collides(configs), load_robot(spot_source).collides(configs))
    assert robot.tight_pairs() == [] and not robot.pair_margins().any()


def test_robot_check_names_the_pairs_the_margin_does_not_cover(spot_source):
    from reachmap.model.check import check_robot

    robot = _with_margin(spot_source, 0.02)
    warn = [w for w in check_robot(spot_source, robot).warnings if "min_clearance" in w]
    assert len(warn) == 1 and "link04_0-link06_0" in warn[0] and "20 mm" in warn[0]
    assert not [w for w in check_robot(spot_source).warnings if "min_clearance" in w]


def test_the_build_records_its_witnesses_clearance(small_map, spot):
    """extra["clearance"]: the distribution of a random sample of witnesses, which the
    same distances recomputed independently reproduce."""
    from reachmap.builder._pipeline import CLEARANCE_SAMPLES
    from reachmap.model.clearance import clearance_summary

    cl = small_map.extra["clearance"]
    W = small_map.manipulation.q[small_map.manipulation.feasible]
    c = cl["manipulation"]
    assert c["of"] == len(W) and c["drawn"] == c["n"] == min(len(W), CLEARANCE_SAMPLES)
    idx = np.sort(np.random.default_rng(small_map.config["build"]["seed"]).choice(
        len(W), size=c["drawn"], replace=False))
    d = _pair_distances(spot, W[idx]).min(axis=1)
    assert clearance_summary(d) == {k: c[k] for k in ("n", "min", "p01", "median")}
    assert c["min"] >= -1e-6  # collision-checked witnesses do not penetrate
    assert cl["observation"]["n"] > 0


def test_a_build_with_min_clearance_keeps_every_witness_that_far(tmp_path):
    """A tiny robot built with [task] min_clearance = 2 cm: every witness keeps 2 cm from
    everything, except on the pairs that are closer at the reference configuration."""
    from tiny_robots import write_robot

    from reachmap.builder import BuildConfig, build_maps
    from reachmap.config import GridConfig
    from reachmap.model.registry import read_robot

    p = write_robot(tmp_path, extra="", locked="")
    p.write_text(p.read_text() + "\n[task]\nmin_clearance = 0.02\n")
    src = read_robot(str(p))
    robot = load_robot(src)
    assert robot.margin == 0.02
    cfg = BuildConfig(grid=GridConfig(resolution=0.05, r_min=0.2, r_max=0.2, r_step=0.1),
                      n_samples=20_000)
    m = build_maps(robot, src.urdf_text, src.toml_text, src.sha256, cfg)
    margins = robot.pair_margins()
    for w in ("manipulation", "observation"):
        mp = getattr(m, w)
        W = mp.q[mp.feasible]
        assert len(W) > 10
        d = _pair_distances(robot, W)
        assert np.all(d >= margins - 1e-4), w
