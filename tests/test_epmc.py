"""EPMC (eq. 5 with pointing) and MTC (eq. 6): reachmap.constraints.epmc."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from reachmap.config import TaskConfig
from reachmap.constraints import epmc as E
from reachmap.errors import InputError

TASK = TaskConfig(eps_min=0.05, eps_max=0.10, pointing_tol_deg=3.0, xi=2.0)
TOL = math.radians(TASK.pointing_tol_deg)
DOWN = np.array([0.0, 0.0, -1.0])
TOOL_AXIS_LOCAL = np.array([1.0, 0.0, 0.0])  # torch along the flange x axis


def rotation(axis, angle: float) -> np.ndarray:
    """Rodrigues rotation about a unit axis."""
    k = np.asarray(axis, dtype=float)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def quat_to_rot(q) -> np.ndarray:
    w, x, y, z = np.asarray(q) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


unit_quat = st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(
    lambda q: 0.1 < np.linalg.norm(q))


def near_threshold(dist: float, angle: float) -> bool:
    return (min(abs(dist - TASK.eps_min), abs(dist - TASK.eps_max)) < 1e-9
            or abs(angle - TOL) < 1e-9)


# --------------------------------------------------------------------- boundaries


def test_distance_bounds_are_inclusive():
    target = np.zeros(3)
    for z, ok in [(TASK.eps_min, True), (TASK.eps_max, True), (0.075, True),
                  (np.nextafter(TASK.eps_min, 0.0), False),
                  (np.nextafter(TASK.eps_max, 1.0), False), (0.0, False), (0.5, False)]:
        tip = np.array([0.0, 0.0, z])
        assert E.epmc(tip, DOWN, target, TASK) is ok, z
        assert E._epmc_ok(tip, DOWN, target, TASK.eps_min, TASK.eps_max, TOL) == ok


def test_pointing_tolerance_boundary():
    tip, target = np.array([0.3, -0.2, 0.07]), np.array([0.3, -0.2, 0.0])
    for angle, ok in [(0.0, True), (TOL - 1e-9, True), (TOL + 1e-9, False), (0.5, False),
                      (math.pi, False)]:
        axis = rotation([0.0, 1.0, 0.0], angle) @ DOWN
        dist, got = E.epmc_margins(tip, axis, target)
        assert dist == pytest.approx(0.07, abs=1e-15)
        assert got == pytest.approx(angle, abs=1e-14)
        assert E.epmc(tip, axis, target, TASK) is ok, angle


def test_margins_of_tip_on_target_are_finite():
    dist, angle = E.epmc_margins(np.ones(3), DOWN, np.ones(3))
    assert dist == 0.0 and angle == 0.0
    assert E.epmc(np.ones(3), DOWN, np.ones(3), TaskConfig(eps_min=0.0, eps_max=0.1))


# --------------------------------------------------------------------- invariants


@settings(max_examples=150, deadline=None)
@given(q=unit_quat, theta=st.floats(-math.pi, math.pi),
       tip=st.tuples(*[st.floats(-1.0, 1.0)] * 3), dist=st.floats(0.02, 0.13),
       off=st.floats(0.0, 0.1), off_dir=st.floats(-math.pi, math.pi))
def test_epmc_invariant_under_rotation_about_tool_axis(q, theta, tip, dist, off, off_dir):
    R = quat_to_rot(q)
    axis = R @ TOOL_AXIS_LOCAL
    # Target ahead of the tip, a little off the axis (off [rad]) so that both outcomes occur.
    side = R @ np.array([0.0, math.cos(off_dir), math.sin(off_dir)])
    target = np.asarray(tip) + dist * (math.cos(off) * axis + math.sin(off) * side)
    d0, a0 = E.epmc_margins(tip, axis, target)
    assume(not near_threshold(d0, a0))
    R2 = rotation(axis, theta) @ R  # the tool frame rotated about its own axis, tip fixed
    axis2 = R2 @ TOOL_AXIS_LOCAL
    d1, a1 = E.epmc_margins(tip, axis2, target)
    assert d1 == pytest.approx(d0, abs=1e-12)
    assert a1 == pytest.approx(a0, abs=1e-9)
    assert E.epmc(tip, axis2, target, TASK) == E.epmc(tip, axis, target, TASK)
    assert a0 == pytest.approx(off, abs=1e-7)


@settings(max_examples=100, deadline=None)
@given(q=unit_quat, shift=st.tuples(*[st.floats(-2.0, 2.0)] * 3),
       tip=st.tuples(*[st.floats(-1.0, 1.0)] * 3), axis_q=unit_quat,
       target_off=st.tuples(*[st.floats(-0.12, 0.12)] * 3))
def test_epmc_invariant_under_rigid_motion(q, shift, tip, axis_q, target_off):
    tip = np.asarray(tip)
    axis = quat_to_rot(axis_q) @ TOOL_AXIS_LOCAL
    target = tip + np.asarray(target_off)
    d0, a0 = E.epmc_margins(tip, axis, target)
    assume(d0 > 0.01 and not near_threshold(d0, a0))  # direction well defined after shifting
    R, t = quat_to_rot(q), np.asarray(shift)
    d1, a1 = E.epmc_margins(R @ tip + t, R @ axis, R @ target + t)
    assert d1 == pytest.approx(d0, abs=1e-12)
    assert a1 == pytest.approx(a0, abs=1e-7)
    assert E.epmc(R @ tip + t, R @ axis, R @ target + t, TASK) == E.epmc(tip, axis, target, TASK)


# -------------------------------------------------------------------------- batch


def test_batch_matches_single_calls():
    rng = np.random.default_rng(0)
    n = 50
    target = np.array([0.4, 0.1, 0.0])
    axes = np.tile(DOWN, (n, 1)) + rng.normal(0, 0.04, (n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    tips = target + rng.uniform(0.03, 0.12, (n, 1)) * -axes + rng.normal(0, 0.002, (n, 3))
    ok = E.epmc(tips, axes, target, TASK)
    assert ok.shape == (n,) and ok.dtype == bool
    assert 0 < ok.sum() < n
    dist, angle = E.epmc_margins(tips, axes, np.tile(target, (n, 1)))
    for i in range(n):
        assert ok[i] == E.epmc(tips[i], axes[i], target, TASK)
        assert (dist[i], angle[i]) == E.epmc_margins(tips[i], axes[i], target)
    assert np.array_equal(E.epmc(tips, DOWN, target, TASK),
                          E.epmc(tips, np.tile(DOWN, (n, 1)), target, TASK))


# ---------------------------------------------------------------------------- MTC


def hold(times, z=0.07):
    n = len(times)
    return np.tile([0.2, 0.0, z], (n, 1)), np.tile(DOWN, (n, 1))


def test_mtc_rule():
    target = np.array([0.2, 0.0, 0.0])
    times = np.arange(0.0, 2.01, 0.1)
    tips, axes = hold(times)
    assert E.mtc(times, tips, axes, target, TASK)
    late = 0.3 + np.linspace(0.0, 2.0, 21)  # spans 1.9999999999999998 s after rounding
    assert E.mtc(late, tips, axes, target, TASK)
    assert E.mtc(times + 100.0, tips, axes, target, TASK)  # only the span counts
    assert not E.mtc(times[:-1], tips[:-1], axes[:-1], target, TASK)  # spans 1.9 s
    bad = tips.copy()
    bad[7, 2] = 0.2  # one sample too far away
    assert not E.mtc(times, bad, axes, target, TASK)
    assert E.mtc(times[:1], tips[:1], axes[:1], target, TaskConfig(xi=0.0))
    assert not E.mtc(times[:1], tips[:1], axes[:1], target, TASK)
    exact = np.array([0.0, 1.0, 2.0])
    assert E.mtc(exact, *hold(exact), target, TASK)
    assert not E.mtc(exact - [0.0, 0.0, 1e-6], *hold(exact), target, TASK)


# ---------------------------------------------------------------------- bad input


def test_bad_input_raises_input_error():
    tip, target = np.array([0.0, 0.0, 0.07]), np.zeros(3)
    bad = [
        (tip, [0.0, 0.0, -2.0], target),  # axis not unit
        (tip, [0.0, 0.0, 0.0], target),
        (tip[:2], DOWN, target),
        (tip, DOWN, [0.0, np.nan, 0.0]),
        (np.zeros((3, 3)), np.tile(DOWN, (2, 1)), target),  # row counts differ
        (np.zeros((2, 2, 3)), DOWN, target),
        ("tip", DOWN, target),
    ]
    for args in bad:
        with pytest.raises(InputError):
            E.epmc(*args, TASK)
        with pytest.raises(InputError):
            E.epmc_margins(*args)
    with pytest.raises(InputError):
        E.epmc(tip, DOWN, target, {"eps_min": 0.05})
    times = np.array([0.0, 1.0, 1.0])
    tips, axes = hold(times)
    with pytest.raises(InputError):
        E.mtc(times, tips, axes, target, TASK)  # not strictly increasing
    with pytest.raises(InputError):
        E.mtc(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), target, TASK)
    with pytest.raises(InputError):
        E.mtc(np.array([0.0, 2.0]), tips, axes, target, TASK)  # n mismatch
