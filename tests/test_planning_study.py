"""The Table II study: definitions, reproducibility, orderings, outputs."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from reachmap.errors import ConfigError
from reachmap.planning.energy import CostModel
from reachmap.planning.expectation import MPOIModel
from reachmap.planning.regions import MapRegions
from reachmap.planning.study import (
    StudyConfig,
    auto_workers,
    default_rings,
    grid_membership_verifier,
    make_scenarios,
    place,
    run_study,
)
from reachmap.planning.synthetic import synthetic_reach_map


@pytest.fixture(scope="module")
def ring_result():  # noqa: ANN201
    return run_study(default_rings(), StudyConfig(n=60, seed=3))


def test_placement_definition() -> None:
    c = np.array([1.0, 2.0])
    for length in (2.75, 4.75):
        s, e = place(c, length, 0.3, -2.0)
        assert math.dist(s[:2], c) + math.dist(c, e[:2]) == pytest.approx(length)
        assert s[2] == pytest.approx(math.atan2(c[1] - s[1], c[0] - s[0]))
        assert e[2] == pytest.approx(-2.0)
        s2, e2 = place(c, length, 0.3, -2.0, yaw_s=1.25)  # drawn start yaw
        assert np.array_equal(s2[:2], s[:2]) and np.array_equal(e2, e)
        assert s2[2] == 1.25


def test_start_yaw_options() -> None:
    a = make_scenarios(StudyConfig(n=400, seed=4), MPOIModel())
    assert (a.yaw_s >= -math.pi).all() and (a.yaw_s < math.pi).all()
    assert abs(float(np.mean(np.cos(a.yaw_s)))) < 0.15  # spread over the circle
    # the start-yaw draw comes last: the other draws are those of either option
    b = make_scenarios(StudyConfig(n=400, seed=4, start_yaw="facing"), MPOIModel())
    assert np.array_equal(a.theta_s, b.theta_s) and np.array_equal(a.mpoi, b.mpoi)
    with pytest.raises(Exception, match="start_yaw must be one of random, facing"):
        StudyConfig(start_yaw="north")
    r = run_study(default_rings(), StudyConfig(n=20, seed=1, start_yaw="facing"))
    assert "faces the TROI" in r.params["placement"]
    assert r.params["start_yaw"] == "facing"


def test_scenarios_are_reproducible_and_in_range() -> None:
    cfg = StudyConfig(n=500, seed=9)
    a, b = make_scenarios(cfg, MPOIModel()), make_scenarios(cfg, MPOIModel())
    assert np.array_equal(a.mpoi, b.mpoi) and np.array_equal(a.theta_e, b.theta_e)
    assert (a.centers >= 0).all() and (a.centers <= 3).all()
    assert (a.radii >= 0.2).all() and (a.radii <= 0.3).all()
    assert (np.hypot(*(a.mpoi - a.centers).T) <= a.radii + 1e-12).all()  # truncated model


def test_ring_study_orderings(ring_result) -> None:  # noqa: ANN001
    r = ring_result
    assert r.success_rate("b") == 1.0 and r.success_rate("c") == 1.0
    assert 0.2 < r.success_rate("a") < 0.8
    a, b, c = r.avg_cost("a"), r.avg_cost("b"), r.avg_cost("c")
    assert (a < c).all() and (c < b).all()
    assert (r.eta_bc() > 0).all()
    assert (np.diff(c) > 0).all()  # longer paths cost more


def test_same_seed_same_numbers_and_json_contract(ring_result, tmp_path) -> None:  # noqa: ANN001
    again = run_study(default_rings(), StudyConfig(n=60, seed=3))
    j1, j2 = ring_result.to_json(), again.to_json()
    assert json.dumps(j1, sort_keys=True) == json.dumps(j2, sort_keys=True)
    assert set(j1) >= {"params", "path_lengths", "algorithms", "eta_bc"}
    assert j1["path_lengths"] == [2.75, 3.25, 3.75, 4.25, 4.75]
    for alg in "abc":
        assert set(j1["algorithms"][alg]) >= {"success_rate", "avg_cost"}
        assert len(j1["algorithms"][alg]["avg_cost"]) == 5
    assert j1["params"]["verifier"] == "ring_geometry"
    text = ring_result.table()
    assert "eta_bc" in text and text.count("\n") == 6
    png = tmp_path / "s.png"
    ring_result.plot(str(png))
    assert png.stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.subprocess
def test_workers_do_not_change_the_numbers() -> None:
    cfg = StudyConfig(n=8, seed=1, path_lengths=(2.75, 4.75))
    one = run_study(default_rings(), cfg, workers=1).to_json()
    two = run_study(default_rings(), cfg, workers=2).to_json()
    assert json.dumps(one, sort_keys=True) == json.dumps(two, sort_keys=True)


def test_map_study_uses_the_pluggable_verifier() -> None:
    reg = MapRegions(synthetic_reach_map(0.02))
    calls = []
    grid = grid_membership_verifier(reg)

    def verify(pose: np.ndarray, mpoi: np.ndarray) -> bool:
        calls.append(1)
        return grid(pose, mpoi)

    r = run_study(reg, StudyConfig(n=6, seed=0, path_lengths=(3.25,)), verify=verify,
                  verifier_label="test")
    assert calls and r.params["verifier"] == "test"
    assert r.success_rate("b") == 1.0 and r.success_rate("c") == 1.0


def test_squared_metric_variant_runs() -> None:
    r = run_study(default_rings(), StudyConfig(n=10, seed=0, path_lengths=(2.75,)),
                  cost=CostModel(metric="squared"))
    assert r.params["cost_model"]["metric"] == "squared"


def test_workers_option() -> None:
    """workers = 0 means one worker per usable core; other values are checked."""
    assert 1 <= auto_workers() <= (os.cpu_count() or 1)
    for bad in (-1, 1.5, True):
        with pytest.raises(ConfigError, match="workers must be an integer >= 0"):
            run_study(default_rings(), StudyConfig(n=2), workers=bad)  # type: ignore[arg-type]
