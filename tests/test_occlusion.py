"""Self-occlusion by the robot's boxes: reachmap.constraints.occlusion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from reachmap.constraints import occlusion as O
from reachmap.errors import InputError

CAM_POS = np.array([0.0, 0.0, 1.0])
CENTER, R = np.array([0.5, 0.0]), 0.2


def rot_z(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def boxes(*specs) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), half (3,), yaw) specs -> box_T (nb, 4, 4), box_half (nb, 3)."""
    T = np.tile(np.eye(4), (len(specs), 1, 1))
    half = np.zeros((len(specs), 3))
    for i, (c, h, yaw) in enumerate(specs):
        T[i, :3, :3] = rot_z(yaw)
        T[i, :3, 3] = c
        half[i] = h
    return T, half


def _rigid(yaw: float, tilt: float, c) -> np.ndarray:
    """Box frame: yaw about z after tilt about x, origin c."""
    T = np.eye(4)
    ct, st_ = math.cos(tilt), math.sin(tilt)
    T[:3, :3] = rot_z(yaw) @ np.array([[1.0, 0.0, 0.0], [0.0, ct, -st_], [0.0, st_, ct]])
    T[:3, 3] = c
    return T


def _random_boxes(rng: np.random.Generator, nbox: int) -> tuple[np.ndarray, np.ndarray]:
    """nbox boxes near the origin: frames (nbox, 4, 4), half extents (nbox, 3) [m]."""
    T = np.stack([_rigid(rng.uniform(-3, 3), rng.uniform(-0.5, 0.5),
                         (rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(0, 0.5)))
                  for _ in range(nbox)])
    return T, rng.uniform(0.02, 0.3, (nbox, 3))


def blocked(*specs, **kw) -> bool:
    return O.view_blocked(CAM_POS, CENTER, R, *boxes(*specs), **kw)


SMALL = (0.05, 0.05, 0.05)


def test_box_between_camera_and_disc_blocks():
    assert blocked(([0.25, 0.0, 0.5], SMALL, 0.0))  # on the line to the centre
    # A small box near the line to one boundary sample only (angle 0: (0.7, 0, 0)).
    edge = np.array([0.7, 0.0, 0.0])
    assert blocked((CAM_POS + 0.5 * (edge - CAM_POS), (0.01, 0.01, 0.01), 0.3))
    # ... and to one half-radius sample (first one at angle pi / 16 for n_ring = 32).
    a = math.pi / 16
    inner = np.array([0.5 + 0.1 * math.cos(a), 0.1 * math.sin(a), 0.0])
    assert blocked((CAM_POS + 0.7 * (inner - CAM_POS), (0.005, 0.005, 0.005), 0.0))


def test_boxes_behind_or_beside_do_not_block():
    assert not blocked(([-0.3, 0.0, 1.2], SMALL, 0.0))  # behind the camera
    assert not blocked(([0.25, 1.0, 0.5], SMALL, 0.0))  # beside
    assert not blocked(([0.5, 0.0, -0.2], (0.3, 0.3, 0.1), 0.0))  # under the ground
    assert not blocked(([0.5, 0.0, 1.5], (1.0, 1.0, 0.1), 0.0))  # above the camera
    assert not blocked()  # no boxes at all
    assert not blocked(([-0.3, 0.0, 1.2], SMALL, 0.0), ([0.25, 1.0, 0.5], SMALL, 0.0))
    assert blocked(([-0.3, 0.0, 1.2], SMALL, 0.0), ([0.25, 0.0, 0.5], SMALL, 0.0))


def test_box_orientation_is_used():
    # A plate long along its own y axis: across the line of sight unrotated, beside it
    # when turned by 90 degrees.
    plate = ([0.25, 0.3, 0.5], (0.02, 0.35, 0.3))
    assert blocked((*plate, 0.0))
    assert not blocked((*plate, math.pi / 2))


def test_foot_box_touching_the_ground_point_does_not_block():
    # A box resting on the ground whose top face ends exactly at a boundary sample point:
    # the segment only touches the box at its endpoint.
    foot = np.eye(4)
    foot[:3, 3] = [0.7, 0.0, -0.05]
    half = np.array([0.05, 0.05, 0.05])
    assert not O._segment_hits_box(CAM_POS, np.array([0.7, 0.0, 0.0]), foot, half)
    # A box covering the ground point from above does block.
    foot[:3, 3] = [0.7, 0.0, 0.02]
    assert O._segment_hits_box(CAM_POS, np.array([0.7, 0.0, 0.0]), foot, half)


def test_segment_parallel_to_faces():
    T, half = np.eye(4), np.array([0.1, 0.1, 0.1])
    p0, p1 = np.array([-1.0, 0.05, 0.0]), np.array([1.0, 0.05, 0.0])
    assert O._segment_hits_box(p0, p1, T, half)  # through, parallel to y and z faces
    assert O._segment_hits_box(p0 + [0, 0.05, 0], p1 + [0, 0.05, 0], T, half)  # grazing a face
    assert not O._segment_hits_box(p0 + [0, 0.06, 0], p1 + [0, 0.06, 0], T, half)
    assert not O._segment_hits_box(p0, np.array([-0.5, 0.05, 0.0]), T, half)  # stops short
    assert O._segment_hits_box(np.zeros(3), p1, T, half)  # starts inside
    assert not O._segment_hits_box(np.zeros(3), np.zeros(3), T, half)  # zero length


coord = st.floats(-1.0, 1.0)


@settings(max_examples=200, deadline=None)
@given(p0=st.tuples(coord, coord, coord), p1=st.tuples(coord, coord, coord),
       c=st.tuples(coord, coord, coord), half=st.tuples(*[st.floats(0.1, 0.5)] * 3),
       yaw=st.floats(-math.pi, math.pi), tilt=st.floats(-math.pi, math.pi))
def test_slab_test_agrees_with_dense_sampling(p0, p1, c, half, yaw, tilt):
    p0, p1, half = np.asarray(p0), np.asarray(p1), np.asarray(half)
    assume(np.linalg.norm(p1 - p0) > 1e-3)  # shorter ones are all "end", never a hit
    T = _rigid(yaw, tilt, c)
    s = np.linspace(0.0, 1.0, 4001)[1:-1, None]
    local = (p0 + s * (p1 - p0) - T[:3, 3]) @ T[:3, :3]

    def sampled(h):
        return bool(np.any(np.all(np.abs(local) <= h, axis=1)))

    # Segments are at most 2 sqrt(3) m long: samples are < 0.9 mm apart, less than the 1 %
    # shrink (>= 1 mm) below, so each direction must hold exactly.
    if sampled(half):
        assert O._segment_hits_box(p0, p1, T, half)
    if O._segment_hits_box(p0, p1, T, 0.99 * half):
        assert sampled(half)


def test_bad_input_raises_input_error():
    T, half = boxes(([0.25, 0.0, 0.5], SMALL, 0.0))
    skewed = T.copy()
    skewed[0, :3, :3] *= 1.1
    bad = [
        dict(cam_pos=[0.0, 0.0]),
        dict(cam_pos=[0.0, np.nan, 1.0]),
        dict(center_xy=[0.5]),
        dict(r=0.0),
        dict(box_T=T[0]),  # a single (4, 4) instead of a stack
        dict(box_T=skewed),
        dict(box_half=-half),
        dict(box_half=np.zeros((2, 3))),
        dict(n_ring=3),
        dict(n_ring=8.0),
    ]
    base = dict(cam_pos=CAM_POS, center_xy=CENTER, r=R, box_T=T, box_half=half)
    for b in bad:
        with pytest.raises(InputError):
            O.view_blocked(**{**base, **b})
    assert O.view_blocked(**base)


@settings(max_examples=150, deadline=None)
@given(p0=st.tuples(coord, coord, coord), p1=st.tuples(coord, coord, coord),
       c=st.tuples(coord, coord, coord), half=st.tuples(*[st.floats(0.1, 0.5)] * 3),
       yaw=st.floats(-math.pi, math.pi), tilt=st.floats(-math.pi, math.pi),
       seed=st.integers(0, 2**31 - 1))
def test_segment_clearance_is_the_min_chebyshev_distance(p0, p1, c, half, yaw, tilt, seed):
    # jittered: at exactly tied minima (a segment parallel to a face at the same distance
    # all along) the kernel returns one of the one-sided derivatives
    jit = np.random.default_rng(seed).normal(0.0, 1e-3, (2, 3))
    p0, p1, half = np.asarray(p0) + jit[0], np.asarray(p1) + jit[1], np.asarray(half)
    T = _rigid(yaw, tilt, c)
    g = np.empty(3)
    got = O._segment_box_clearance(p0, p1, T, half, g)
    s = np.linspace(0.0, 1.0, 20001)[:, None]
    local = (p0 + s * (p1 - p0) - T[:3, 3]) @ T[:3, :3]
    sampled = np.min(np.max(np.abs(local) - half, axis=1))
    # piecewise linear in s with slopes <= 2 sqrt(3) m: samples 5e-5 apart
    assert sampled - 2e-4 <= got <= sampled + 1e-12
    # derivative with respect to p0, where the function is smooth
    fd = _smooth_derivative(lambda p: O._segment_box_clearance(p, p1, T, half, np.empty(3)),
                            p0)
    if fd is not None:
        np.testing.assert_allclose(g, fd, atol=1e-5)


def _smooth_derivative(f, x: np.ndarray) -> np.ndarray | None:
    """Finite-difference gradient of f at x, or None at a kink (forward and backward
    differences at two step sizes disagree)."""
    fx = f(x)
    d = [np.array([(f(x + s * e) - fx) / s for e in np.eye(len(x))])
         for h in (1e-6, 1e-7) for s in (h, -h)]
    return d[-1] if all(np.allclose(di, d[0], atol=1e-6) for di in d) else None


def _brute_clearance(cam, xc, yc, r, box_T, box_half, n_ring, cap):
    best = cap
    point = np.zeros(3)
    g = np.empty(3)
    for s in range(1 + n_ring + n_ring // 2):
        O._sample_point(s, xc, yc, r, n_ring, point)
        for b in range(len(box_T)):
            best = min(best, O._segment_box_clearance(cam, point, box_T[b], box_half[b], g))
    return best


@settings(max_examples=300, deadline=None)
@given(cam=st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(0.3, 1.0)),
       xy=st.tuples(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8)), r=st.floats(0.05, 0.4),
       n_ring=st.sampled_from([4, 16, 32, 128, 200]), nbox=st.integers(1, 4),
       seed=st.integers(0, 2**31 - 1), cap=st.floats(0.05, 0.5))
def test_view_clearance_skips_only_samples_that_cannot_lower_it(cam, xy, r, n_ring, nbox,
                                                                 seed, cap):
    # the pruned evaluation must return exactly the minimum over every sample and box
    rng = np.random.default_rng(seed)
    T, half = _random_boxes(rng, nbox)
    cam = np.asarray(cam) + rng.normal(0.0, 1e-3, 3)  # no exact ties (see above)
    grad = np.empty(3)
    got = O._view_clearance(cam, xy[0], xy[1], r, T, half, n_ring, cap, grad)
    assert got == _brute_clearance(cam, xy[0], xy[1], r, T, half, n_ring, cap)
    # and its gradient is the camera-centre derivative of that minimum
    fd = _smooth_derivative(lambda p: O._view_clearance(p, xy[0], xy[1], r, T, half, n_ring,
                                                        cap, np.empty(3)), cam)
    if fd is not None:
        np.testing.assert_allclose(grad, fd, atol=1e-5)
    # with a floor: below it, some value between the minimum and the floor; else the same
    floor = got + rng.uniform(-0.05, 0.05)
    early = O._view_clearance(cam, xy[0], xy[1], r, T, half, n_ring, cap, grad, floor)
    if got < floor:
        assert got <= early < floor
    else:
        assert early == got


@settings(max_examples=300, deadline=None)
@given(cam=st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(0.3, 1.0)),
       xy=st.tuples(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8)), r=st.floats(0.05, 0.4),
       n_ring=st.sampled_from([4, 16, 128]), nbox=st.integers(1, 4),
       seed=st.integers(0, 2**31 - 1))
def test_view_blocked_is_the_slab_test_of_every_sample(cam, xy, r, n_ring, nbox, seed):
    rng = np.random.default_rng(seed)
    T, half = _random_boxes(rng, nbox)
    cam = np.asarray(cam)
    point = np.zeros(3)
    want = False
    for s in range(1 + n_ring + n_ring // 2):
        O._sample_point(s, xy[0], xy[1], r, n_ring, point)
        want |= any(O._segment_hits_box(cam, point, T[b], half[b]) for b in range(nbox))
    assert O._view_blocked(cam, xy[0], xy[1], r, T, half, n_ring) == want
