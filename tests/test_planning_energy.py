"""Energy model (eqs. 9-10): d, c, the quaternion term, metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reachmap.errors import ConfigError
from reachmap.planning._search import _rot2_lb, pair_cost
from reachmap.planning.energy import CostModel, rotation_term

angles = st.floats(-10.0, 10.0, allow_nan=False)


def _quat(yaw: float) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation by yaw about z, built independently."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


@given(angles, angles)
def test_quaternion_term_matches_4d_dot_product(a: float, b: float) -> None:
    expected = 1.0 - abs(float(np.dot(_quat(a), _quat(b))))
    assert rotation_term(b - a) == pytest.approx(expected, abs=1e-12)


@settings(deadline=None)
@given(angles, angles, angles)
def test_rotation_lower_bound_of_two_turns(a: float, b: float, c: float) -> None:
    """The bound the planners use: g(t1) + g(t2) >= 2 g(theta_ac / 2) (g is convex)."""
    th = abs((c - a + math.pi) % (2 * math.pi) - math.pi)
    lb = 2 * (1 - math.cos(th / 4))
    assert rotation_term(b - a) + rotation_term(c - b) >= lb - 1e-12
    assert _rot2_lb(a, c) == pytest.approx(lb, abs=1e-12)


def test_rotation_term_is_not_subadditive() -> None:
    """Two half turns cost less than one turn: no triangle inequality (like ||dX||^2)."""
    assert rotation_term(1.0) + rotation_term(1.0) < rotation_term(2.0)


def test_distance_and_cost_values() -> None:
    xi, xj = np.array([0.0, 0.0, 0.0]), np.array([3.0, 4.0, math.pi])
    e = CostModel(gamma=2.0, beta=0.5)
    s = CostModel(gamma=2.0, beta=0.5, metric="squared")
    assert e.distance(xi, xj) == pytest.approx(5.0 + 0.5 * 1.0)
    assert s.distance(xi, xj) == pytest.approx(25.0 + 0.5 * 1.0)
    assert e.cost(xi, xj) == pytest.approx(1.0 + 2.0 * 5.5)
    assert e.cost(xi, xi) == 0.0  # no move, no start cost
    assert e.cost(xi, xi, forced_move=True) == 1.0
    # yaw differing by 2 pi is the same orientation
    assert e.cost(xi, np.array([0.0, 0.0, 2 * math.pi])) == pytest.approx(0.0, abs=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-5, 5, allow_nan=False), min_size=6, max_size=6),
       st.sampled_from(["euclidean", "squared"]), st.floats(0, 3), st.floats(0, 3))
def test_kernel_cost_equals_numpy_cost(v: list[float], metric: str, gamma: float,
                                       beta: float) -> None:
    m = CostModel(gamma=gamma, beta=beta, metric=metric)
    a, b = np.array(v[:3]), np.array(v[3:])
    assert pair_cost(a, b, m.power, beta, gamma, False) == pytest.approx(float(m.cost(a, b)))


@pytest.mark.parametrize("bad", [dict(gamma=-1.0), dict(beta=float("nan")),
                                 dict(metric="manhattan"), dict(gamma=True)])
def test_cost_model_rejects_bad_values(bad: dict) -> None:
    with pytest.raises(ConfigError):
        CostModel(**bad)


def test_squared_metric_favours_many_short_moves() -> None:
    """Why the literal eq. (9) inverts the paper's orderings: two half moves are cheaper."""
    s = CostModel(metric="squared")
    a, mid, b = np.zeros(3), np.array([1.5, 0, 0]), np.array([3.0, 0, 0])
    assert s.cost(a, mid) + s.cost(mid, b) < s.cost(a, b)
    e = CostModel()
    assert e.cost(a, mid) + e.cost(mid, b) > e.cost(a, b)
