"""NSV closed forms (reachmap.constraints.nsv) against brute force and invariants."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from reachmap.config import CameraConfig
from reachmap.constraints import nsv
from reachmap.errors import InputError

# RealSense D435 colour camera at 1280 x 720.
CAM = CameraConfig(width=1280, height=720, fx=924.0, fy=924.0, cx=640.0, cy=360.0,
                   model="D435 colour")
W, H = float(CAM.width), float(CAM.height)
# Off-centre principal point and unequal focal lengths, to tell the four sides apart.
ODD_CAM = CameraConfig(width=640, height=480, fx=600.0, fy=630.0, cx=290.0, cy=260.0)


def rot_z(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pose(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def look_at(cam_pos, target, roll: float = 0.0) -> np.ndarray:
    """Optical frame (z forward, x right, y down) at cam_pos looking at target, rolled."""
    c = np.asarray(cam_pos, dtype=float)
    z = np.asarray(target, dtype=float) - c
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.column_stack([x, y, z]) @ rot_z(roll)  # roll about the optical axis
    return pose(R, c)


def nadir(cam_pos, yaw: float = 0.0) -> np.ndarray:
    """Camera at cam_pos looking straight down."""
    R = np.column_stack([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    return pose(rot_z(yaw) @ R, cam_pos)


def project(T: np.ndarray, pts_xy: np.ndarray,
            cam: CameraConfig = CAM) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (n, 2) and depths (n,) of ground points, straight from the pinhole model."""
    P = np.column_stack([pts_xy, np.zeros(len(pts_xy))])
    pc = (P - T[:3, 3]) @ T[:3, :3]  # R^T (P - c), row-wise
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.column_stack([cam.fx * pc[:, 0] / z + cam.cx, cam.fy * pc[:, 1] / z + cam.cy])
    return uv, z


def conic_area(T: np.ndarray, center, r: float, cam: CameraConfig = CAM) -> float:
    """The conic formula pi |det C'| / (det C'_2x2)^(3/2), C' = H^-T C H^-1."""
    xc, yc = center
    C = np.array([[1.0, 0.0, -xc], [0.0, 1.0, -yc], [-xc, -yc, xc * xc + yc * yc - r * r]])
    Hinv = np.linalg.inv(nsv.homography(T, cam))
    Cp = Hinv.T @ C @ Hinv
    det2 = np.linalg.det(Cp[:2, :2])
    assert det2 > 0
    return math.pi * abs(np.linalg.det(Cp)) / det2**1.5


def random_view(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    """A random camera pose roughly aimed at a random disc, which may or may not be in view."""
    center = rng.uniform(-1.0, 1.0, 2)
    r = rng.uniform(0.05, 0.4)
    dist = rng.uniform(0.0, 1.5)
    phi = rng.uniform(0, 2 * math.pi)
    cam = np.array([center[0] + dist * math.cos(phi), center[1] + dist * math.sin(phi),
                    rng.uniform(-0.3, 1.5)])
    aim = np.append(center + rng.normal(0.0, 0.3, 2), rng.uniform(-0.5, 0.2))
    if np.linalg.norm(np.cross(aim - cam, [0, 0, 1])) < 1e-3:
        aim[0] += 0.01
    return look_at(cam, aim, rng.uniform(-math.pi, math.pi)), center, r


def covered_by_sampling(T: np.ndarray, center, r: float, cam: CameraConfig = CAM,
                        n: int = 4000) -> bool:
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    pts = np.column_stack([center[0] + r * np.cos(a), center[1] + r * np.sin(a)])
    uv, z = project(T, pts, cam)
    return bool(np.all(z > 0) and np.all((uv[:, 0] >= 0) & (uv[:, 0] <= cam.width)
                                         & (uv[:, 1] >= 0) & (uv[:, 1] <= cam.height)))


# ---------------------------------------------------------------- resolution (eq. 3)


def test_image_area_matches_pixel_count_on_oblique_views():
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 5:
        center = rng.uniform(-0.5, 0.5, 2)
        r = rng.uniform(0.15, 0.3)
        tilt = rng.uniform(math.radians(25), math.radians(60))  # optical axis from vertical
        rng_dist = rng.uniform(0.6, 1.1)
        phi = rng.uniform(0, 2 * math.pi)
        cam = np.array([center[0] + rng_dist * math.sin(tilt) * math.cos(phi),
                        center[1] + rng_dist * math.sin(tilt) * math.sin(phi),
                        rng_dist * math.cos(tilt)])
        aim = np.append(center + rng.normal(0, 0.03, 2), 0.0)
        T = look_at(cam, aim, rng.uniform(-math.pi, math.pi))
        if nsv.coverage_margin(T, CAM, center, r) < 0.005:
            continue
        area = nsv.image_area(T, CAM, center, r)
        if area < 3e4:
            continue
        counted = nsv.pixel_count_area(T, CAM, center, r)
        assert area == pytest.approx(counted, rel=1e-3)
        assert area == pytest.approx(conic_area(T, center, r), rel=1e-9)
        assert nsv.area_ratio(T, CAM, center, r) == pytest.approx(area / (W * H), rel=1e-12)
        checked += 1


def test_pixel_count_supersampled_with_unequal_focal_lengths():
    T = look_at([0.5, -0.25, 0.4], [0.1, 0.05, 0.0], 0.4)
    center, r = np.array([0.1, 0.0]), 0.12
    assert nsv.coverage_margin(T, ODD_CAM, center, r) > 0
    exact = nsv.image_area(T, ODD_CAM, center, r)
    assert exact > 2e4
    assert exact == pytest.approx(nsv.pixel_count_area(T, ODD_CAM, center, r, supersample=2),
                                  rel=1e-3)
    assert exact == pytest.approx(conic_area(T, center, r, ODD_CAM), rel=1e-9)
    ratio = nsv.area_ratio(T, ODD_CAM, center, r)
    assert ratio == pytest.approx(exact / (ODD_CAM.width * ODD_CAM.height), rel=1e-12)


@settings(max_examples=60, deadline=None)
@given(h1=st.floats(0.2, 3.0), factor=st.floats(1.001, 3.0), yaw=st.floats(-4.0, 4.0),
       dx=st.floats(-0.3, 0.3), dy=st.floats(-0.3, 0.3), r=st.floats(0.02, 0.4))
def test_area_ratio_decreases_with_height_looking_down(h1, factor, yaw, dx, dy, r):
    center = (0.2, -0.1)
    ratios = []
    for h in (h1, h1 * factor):
        T = nadir([center[0] + dx, center[1] + dy, h], yaw)
        ratio = nsv.area_ratio(T, CAM, center, r)
        # Fronto-parallel: the image is a circle of radius f r / h.
        assert ratio == pytest.approx(math.pi * CAM.fx * CAM.fy * r * r / (h * h * W * H),
                                      rel=1e-12)
        ratios.append(ratio)
    assert ratios[0] > ratios[1]


def test_area_sentinels():
    T = look_at([0.0, 0.0, 0.5], [1.0, 0.0, 0.3])  # looking nearly horizontally along +x
    # Disc around the camera's foot point: it straddles the principal plane.
    assert nsv.image_area(T, CAM, (0.0, 0.0), 0.3) == math.inf
    assert nsv.area_ratio(T, CAM, (0.0, 0.0), 0.3) == math.inf
    assert nsv.coverage_margin(T, CAM, (0.0, 0.0), 0.3) < 0
    assert not nsv.nsv(T, CAM, (0.0, 0.0), 0.3, 0.1)
    # Disc entirely behind the camera.
    assert nsv.image_area(T, CAM, (-2.0, 0.0), 0.3) == 0.0
    assert nsv.coverage_margin(T, CAM, (-2.0, 0.0), 0.3) < 0
    # Camera centre on the ground: the ground images to a line.
    T0 = look_at([0.0, 0.0, 0.0], [1.0, 0.0, -0.3])
    assert nsv.image_area(T0, CAM, (1.0, 0.0), 0.1) == 0.0


# ------------------------------------------------------------------ coverage (eq. 2)


@pytest.mark.parametrize("cam", [CAM, ODD_CAM], ids=["d435", "off-centre"])
def test_coverage_margin_agrees_with_boundary_sampling(cam):
    rng = np.random.default_rng(3)
    outcomes = {True: 0, False: 0}
    for _ in range(400):
        T, center, r = random_view(rng)
        margin = nsv.coverage_margin(T, cam, center, r)
        assert not math.isnan(margin)
        if abs(margin) < 1e-5:
            continue  # too close to call by sampling
        covered = margin >= 0
        assert covered == covered_by_sampling(T, center, r, cam), (T, center, r, margin)
        outcomes[covered] += 1
    assert outcomes[True] >= 30 and outcomes[False] >= 30, outcomes


def test_coverage_margin_value_looking_down():
    # Footprint of a nadir camera at height h: half-widths h cx / fx and h cy / fy.
    h = 1.3
    T = nadir([0.4, 0.2, h], yaw=0.7)
    for r in (0.05, 0.2, 0.6):
        expected = min(h * CAM.cx / CAM.fx, h * CAM.cy / CAM.fy) - r
        assert nsv.coverage_margin(T, CAM, (0.4, 0.2), r) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_side_plane_parallel_to_ground(sign):
    # Pitched down from horizontal by atan(cy / fy), the top side plane (v = 0) is
    # horizontal with the whole ground below it, inside: that constraint always holds and
    # the margin is the finite one of the other three lines. Pitched up by the same angle,
    # the bottom plane (v = height) is horizontal with the ground outside: never covered.
    pitch = math.atan2(CAM.cy, CAM.fy)
    cam = np.array([0.0, 0.0, 0.8])
    center, r = np.array([1.5, 0.0]), 0.1

    def view(eps):
        return look_at(cam, cam + [math.cos(pitch + eps), 0.0, -sign * math.sin(pitch + eps)])

    for eps in (0.0, 1e-9, -1e-9):
        T = view(eps)
        margin = nsv.coverage_margin(T, CAM, center, r)
        assert not math.isnan(margin)
        assert (margin >= 0) == covered_by_sampling(T, center, r)
        if sign > 0:
            # The three other lines move continuously with the pitch.
            assert math.isfinite(margin)
            assert margin == pytest.approx(nsv.coverage_margin(view(0.0), CAM, center, r),
                                           abs=1e-6)
        elif eps == 0.0:
            assert margin == -math.inf
        else:
            assert margin < -1e3  # the ground line is far away on the wrong side


# ------------------------------------------------------------------------ homography


pose_params = dict(
    height=st.floats(0.2, 2.0), tilt=st.floats(0.0, 1.2), yaw=st.floats(-4.0, 4.0),
    roll=st.floats(-4.0, 4.0), x=st.floats(-1.0, 1.0), y=st.floats(-1.0, 1.0),
)


def tilted_pose(height, tilt, yaw, roll, x, y) -> np.ndarray:
    """Camera at (x, y, height), optical axis tilt [rad] from straight down, heading yaw."""
    R_down = nadir([0, 0, 0])[:3, :3]
    c, s = math.cos(tilt), math.sin(tilt)
    pitch = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])  # about the image x axis
    return pose(rot_z(yaw) @ R_down @ pitch @ rot_z(roll), [x, y, height])


@settings(max_examples=80, deadline=None)
@given(**pose_params, pts=st.lists(st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)),
                                   min_size=1, max_size=8))
def test_homography_round_trip(height, tilt, yaw, roll, x, y, pts):
    T = tilted_pose(height, tilt, yaw, roll, x, y)
    # Ground points near the optical axis's foot, in front of the camera.
    axis = T[:3, 2]
    foot = T[:3, 3] + axis * (height / -axis[2])
    g = foot[:2] + np.asarray(pts) * height
    uv_ref, z = project(T, g)
    assume(np.all(z > 0.05))
    Hm = nsv.homography(T, CAM)
    uv = nsv.ground_to_image(Hm, g)
    np.testing.assert_allclose(uv, uv_ref, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(nsv.image_to_ground(Hm, uv), g, rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------------- invariance


@settings(max_examples=80, deadline=None)
@given(**pose_params, theta=st.floats(-math.pi, math.pi), r=st.floats(0.05, 0.4),
       cx_=st.floats(-0.6, 0.6), cy_=st.floats(-0.6, 0.6), delta=st.floats(0.01, 0.5))
def test_nsv_invariant_under_rotation_about_vertical(height, tilt, yaw, roll, x, y, theta, r,
                                                     cx_, cy_, delta):
    T = tilted_pose(height, tilt, yaw, roll, x, y)
    center = np.array([x + cx_, y + cy_])
    Rz = pose(rot_z(theta), [0.0, 0.0, 0.0])
    T2 = Rz @ T
    center2 = rot_z(theta)[:2, :2] @ center
    m1 = nsv.coverage_margin(T, CAM, center, r)
    m2 = nsv.coverage_margin(T2, CAM, center2, r)
    a1 = nsv.area_ratio(T, CAM, center, r)
    a2 = nsv.area_ratio(T2, CAM, center2, r)
    assert m2 == pytest.approx(m1, rel=1e-9, abs=1e-9)
    assert a2 == pytest.approx(a1, rel=1e-9, abs=1e-12)
    if abs(m1) > 1e-9 and abs(a1 - delta) > 1e-9:
        assert nsv.nsv(T, CAM, center, r, delta) == nsv.nsv(T2, CAM, center2, r, delta)


def test_nsv_combines_coverage_and_resolution():
    T = nadir([0.0, 0.0, 1.0])
    ratio = nsv.area_ratio(T, CAM, (0.0, 0.0), 0.3)
    assert nsv.coverage_margin(T, CAM, (0.0, 0.0), 0.3) > 0
    assert nsv.nsv(T, CAM, (0.0, 0.0), 0.3, ratio * 0.999)
    assert not nsv.nsv(T, CAM, (0.0, 0.0), 0.3, ratio * 1.001)
    # Large enough but not fully in view.
    assert nsv.coverage_margin(T, CAM, (0.3, 0.0), 0.3) < 0
    assert not nsv.nsv(T, CAM, (0.3, 0.0), 0.3, 0.01)


@numba.njit(cache=True)
def _builder_like(T, fx, fy, cx, cy, w, h, xs, r):
    out = np.empty((len(xs), 2))
    for i in range(len(xs)):
        out[i, 0], out[i, 1] = nsv._nsv_margins(T, fx, fy, cx, cy, w, h, xs[i], 0.0, r)
    return out


def test_kernels_callable_from_compiled_code():
    T = look_at([0.0, 0.0, 0.8], [0.6, 0.0, 0.0])
    xs = np.array([0.3, 0.6, 0.9])
    out = _builder_like(T, CAM.fx, CAM.fy, CAM.cx, CAM.cy, W, H, xs, 0.1)
    for i, xc in enumerate(xs):
        assert out[i, 0] == nsv.coverage_margin(T, CAM, (xc, 0.0), 0.1)
        assert out[i, 1] == nsv.area_ratio(T, CAM, (xc, 0.0), 0.1)
    Hm = nsv._homography(T, CAM.K)
    np.testing.assert_array_equal(Hm, nsv.homography(T, CAM))
    assert nsv._image_area(T, CAM.K, 0.6, 0.0, 0.1) == nsv.image_area(T, CAM, (0.6, 0.0), 0.1)


# ----------------------------------------------------------------------- bad input


def test_bad_input_raises_input_error():
    T = nadir([0.0, 0.0, 1.0])
    bad_T = [T[:3], np.full((4, 4), np.nan), 2 * T, T @ np.diag([1.0, 1.0, -1.0, 1.0]), "pose"]
    for b in bad_T:
        with pytest.raises(InputError):
            nsv.coverage_margin(b, CAM, (0.0, 0.0), 0.1)
    skew = T.copy()
    skew[3, 0] = 0.5
    with pytest.raises(InputError):
        nsv.homography(skew, CAM)
    for center, r in [((0.0,), 0.1), ((0.0, np.inf), 0.1), ((0.0, 0.0), 0.0),
                      ((0.0, 0.0), -1.0), ((0.0, 0.0), float("nan")), ((0.0, 0.0), True)]:
        with pytest.raises(InputError):
            nsv.image_area(T, CAM, center, r)
    with pytest.raises(InputError):
        nsv.area_ratio(T, {"fx": 1.0}, (0.0, 0.0), 0.1)
    for delta in (-0.1, 1.5, float("nan")):
        with pytest.raises(InputError):
            nsv.nsv(T, CAM, (0.0, 0.0), 0.1, delta)
    with pytest.raises(InputError):
        nsv.pixel_count_area(T, CAM, (0.0, 0.0), 0.1, supersample=0)
    Hm = nsv.homography(T, CAM)
    with pytest.raises(InputError):
        nsv.ground_to_image(Hm, np.zeros(2))
    with pytest.raises(InputError):
        nsv.image_to_ground(Hm[:2], np.zeros((1, 2)))
    with pytest.raises(InputError):
        nsv.image_to_ground(np.zeros((3, 3)), np.zeros((1, 2)))
