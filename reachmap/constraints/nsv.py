"""Next sufficient view (NSV, paper eqs. 2-4): view coverage and target resolution.

Frames and units
----------------
Everything is expressed in the body ground frame B (x forward, y left, z up, ground
z = 0), lengths in metres, pixels for image quantities. A camera pose is the homogeneous
transform ``T_B_cam`` (4, 4) of the camera *optical* frame (z forward, x right, y down) in
B. A camera point p = (x, y, z) lands on pixel (u, v) = (fx x/z + cx, fy y/z + cy); the
image is the continuous rectangle [0, width] x [0, height]. The TROI is the disc of radius
r centred at (xc, yc, 0).

Closed forms
------------
* Coverage (eq. 2). The ground points that project inside the image with positive depth
  are the intersection of the four half-planes cut on the ground by the four side planes
  of the view frustum (the four half-spaces together already imply positive depth). The
  disc is inside iff its centre is at least r inside each line: :func:`_coverage_margin`
  returns min(signed distance) - r [m], so "covered" is ``margin >= 0``.
* Resolution (eq. 3). The image of the disc is an ellipse when the disc lies entirely in
  front of the camera. Its area follows from integrating the Jacobian determinant of the
  ground-to-image homography over the disc (exact, no approximation)::

      area = fx fy pi r^2 h / ((g - s) (g + s))^(3/2)

  with h = |camera height above the ground|, g = depth of the disc centre and
  s = r sin(tilt) the largest depth change across the disc (tilt = angle between the
  optical axis and the vertical). This equals the conic formula
  pi |det C'| / (det C'_2x2)^(3/2) with C' = H^-T C H^-1 (the tests check both and a
  pixel count), but needs no matrix inverse and no determinant cancellation.

Sentinels (never NaN for valid poses and intrinsics)
----------------------------------------------------
* :func:`_image_area` / :func:`_area_ratio`: ``+inf`` when the disc straddles the plane
  through the camera centre parallel to the image (min depth <= 0 < max depth): its
  visible part images to an unbounded region. ``0.0`` when the disc is entirely behind the
  camera (max depth <= 0: nothing is seen) or the camera centre lies on the ground (the
  ground images to a line). With ``+inf`` or a disc behind the camera the coverage margin
  is negative; a camera on the ground gives ratio 0, below any delta > 0. Either way NSV
  is false, as it must be.
* :func:`_coverage_margin`: a side plane parallel to the ground (its ground line at
  infinity) contributes ``+inf`` when the whole ground is on its inner side and ``-inf``
  when none of it is; at most one of the four planes can be parallel to the ground, so
  the margin is finite or ``-inf`` (never covered).

The ``_``-prefixed kernels are ``numba.njit`` functions of plain float64 arrays and
floats; the map builder calls them from inside its own compiled loops. The public
functions check their input and raise :class:`~reachmap.errors.InputError`.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from reachmap.config import CameraConfig
from reachmap.errors import InputError

# A side plane whose normal has a horizontal part below this fraction of its length is
# treated as parallel to the ground (its ground line lies at infinity).
_PARALLEL_TOL = 1e-12
# Tolerance on the orthonormality of a pose's rotation block and on its last row.
_RIGID_TOL = 1e-6


# ----------------------------------------------------------------------------- kernels


@numba.njit(cache=True, fastmath=False)
def _homography(T_B_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Ground-to-image homography H = K [r1 r2 t], shape (3, 3).

    [R | t] maps B to camera coordinates (the inverse of ``T_B_cam`` (4, 4)); H maps a
    ground point (x, y, 1) [m] to homogeneous pixels. ``K`` (3, 3) is the intrinsic matrix.
    """
    m = np.empty((3, 3))
    for i in range(3):
        m[i, 0] = T_B_cam[0, i]  # r1 = first column of R_cam_B = first row of R_B_cam
        m[i, 1] = T_B_cam[1, i]
        m[i, 2] = -(T_B_cam[0, i] * T_B_cam[0, 3] + T_B_cam[1, i] * T_B_cam[1, 3]
                    + T_B_cam[2, i] * T_B_cam[2, 3])
    H = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            H[i, j] = K[i, 0] * m[0, j] + K[i, 1] * m[1, j] + K[i, 2] * m[2, j]
    return H


@numba.njit(cache=True, fastmath=False)
def _side_margin(T_B_cam: np.ndarray, nx: float, ny: float, nz: float,
                 xc: float, yc: float, r: float) -> float:
    """Signed distance [m] from (xc, yc) to one frustum side line on the ground, minus r.

    (nx, ny, nz) is the inward normal of the side plane in the camera frame; the plane
    passes through the camera centre c. Inside means m . (X - c) >= 0 with m = R_B_cam n.
    """
    mx = T_B_cam[0, 0] * nx + T_B_cam[0, 1] * ny + T_B_cam[0, 2] * nz
    my = T_B_cam[1, 0] * nx + T_B_cam[1, 1] * ny + T_B_cam[1, 2] * nz
    mz = T_B_cam[2, 0] * nx + T_B_cam[2, 1] * ny + T_B_cam[2, 2] * nz
    vertical = -mz * T_B_cam[2, 3]  # m . (X - c) for the part that is the same for all X
    horiz = math.sqrt(mx * mx + my * my)
    if horiz <= _PARALLEL_TOL * math.sqrt(nx * nx + ny * ny + nz * nz):
        # Plane parallel to the ground: all of the ground is inside, or none of it.
        return math.inf if vertical > 0.0 else -math.inf
    value = mx * (xc - T_B_cam[0, 3]) + my * (yc - T_B_cam[1, 3]) + vertical
    return value / horiz - r


@numba.njit(cache=True, fastmath=False)
def _coverage_margin(T_B_cam: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                     width: float, height: float, xc: float, yc: float, r: float) -> float:
    """View coverage margin [m] of the disc (xc, yc, r) for the camera pose ``T_B_cam``.

    min over the four frustum side lines on the ground of (signed distance from the disc
    centre, positive inside) minus r. The disc projects entirely inside the image
    rectangle [0, width] x [0, height] (with positive depth) iff the margin is >= 0.
    May be -inf (a side plane parallel to the ground with the ground outside), never NaN.
    """
    m = _side_margin(T_B_cam, fx, 0.0, cx, xc, yc, r)  # u >= 0
    m = min(m, _side_margin(T_B_cam, -fx, 0.0, width - cx, xc, yc, r))  # u <= width
    m = min(m, _side_margin(T_B_cam, 0.0, fy, cy, xc, yc, r))  # v >= 0
    m = min(m, _side_margin(T_B_cam, 0.0, -fy, height - cy, xc, yc, r))  # v <= height
    return m


@numba.njit(cache=True, fastmath=False)
def _normalized_image_area(T_B_cam: np.ndarray, xc: float, yc: float, r: float) -> float:
    """Area of the disc's image in the normalised image plane (focal length 1) [-].

    Sentinels as :func:`_image_area`.
    """
    h = T_B_cam[2, 3]  # camera height above the ground
    if h == 0.0:
        return 0.0  # the ground images to a line
    zx = T_B_cam[0, 2]  # optical axis in B
    zy = T_B_cam[1, 2]
    zz = T_B_cam[2, 2]
    g = zx * (xc - T_B_cam[0, 3]) + zy * (yc - T_B_cam[1, 3]) - zz * h  # depth of the centre
    s = r * math.sqrt(zx * zx + zy * zy)  # largest depth change across the disc
    if g + s <= 0.0:
        return 0.0  # entirely behind the camera
    if g - s <= 0.0:
        return math.inf  # straddles the camera's principal plane: unbounded image
    return math.pi * r * r * abs(h) / ((g - s) * (g + s)) ** 1.5


@numba.njit(cache=True, fastmath=False)
def _image_area(T_B_cam: np.ndarray, K: np.ndarray, xc: float, yc: float, r: float) -> float:
    """Exact area [px^2] of the image of the disc (xc, yc, r) on the ground.

    ``K`` (3, 3) must be an intrinsic matrix with last row (0, 0, 1) and non-zero
    K00 K11 - K01 K10. Returns ``+inf`` when the disc straddles the camera's principal
    plane (unbounded image) and ``0.0`` when it is entirely behind the camera or the camera
    centre is on the ground; never NaN.
    """
    a = _normalized_image_area(T_B_cam, xc, yc, r)
    return abs(K[0, 0] * K[1, 1] - K[0, 1] * K[1, 0]) * a


@numba.njit(cache=True, fastmath=False)
def _area_ratio(T_B_cam: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                width: float, height: float, xc: float, yc: float, r: float) -> float:
    """Target resolution h (eq. 3): image area of the disc / (width height) [-].

    Same sentinels as :func:`_image_area` (``+inf`` or ``0.0``). ``cx`` and ``cy`` do not
    change the area; they are accepted so that all NSV kernels share one signature.
    """
    return fx * fy * _normalized_image_area(T_B_cam, xc, yc, r) / (width * height)


@numba.njit(cache=True, fastmath=False)
def _nsv_margins(T_B_cam: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                 width: float, height: float, xc: float, yc: float,
                 r: float) -> tuple[float, float]:
    """(coverage margin [m], area ratio [-]); NSV holds iff margin >= 0 and ratio >= delta."""
    return (_coverage_margin(T_B_cam, fx, fy, cx, cy, width, height, xc, yc, r),
            _area_ratio(T_B_cam, fx, fy, cx, cy, width, height, xc, yc, r))


# ------------------------------------------------------------------- input checking


def _as_float_array(x: Any, shape: tuple[int | None, ...], name: str) -> np.ndarray:
    """``x`` as a C-contiguous finite float64 array of ``shape`` (None = any length)."""
    try:
        a = np.ascontiguousarray(x, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name} must be a numeric array, got {type(x).__name__}") from err
    want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
    if a.ndim != len(shape) or any(s is not None and s != d
                                   for s, d in zip(shape, a.shape, strict=True)):
        raise InputError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be finite, got non-finite values")
    return a


def _as_scalar(x: Any, name: str, *, positive: bool = False) -> float:
    """``x`` as a finite float (strictly positive if asked)."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer,
                                                              np.floating)):
        raise InputError(f"{name} must be a number, got {x!r}")
    v = float(x)
    if not math.isfinite(v):
        raise InputError(f"{name} must be finite, got {v}")
    if positive and v <= 0.0:
        raise InputError(f"{name} must be > 0, got {v}")
    return v


def _as_rigid(T: Any, name: str) -> np.ndarray:
    """``T`` as a float64 rigid transform of shape (4, 4) or a stack (n, 4, 4)."""
    a = _as_float_array(T, (4, 4) if np.ndim(T) == 2 else (None, 4, 4), name)
    R = a[..., :3, :3]
    bottom = np.zeros(a.shape[:-2] + (4,))
    bottom[..., 3] = 1.0
    ortho = np.einsum("...ji,...jk->...ik", R, R) - np.eye(3)
    if (np.any(np.abs(a[..., 3, :] - bottom) > _RIGID_TOL) or np.any(np.abs(ortho) > _RIGID_TOL)
            or np.any(np.linalg.det(R) <= 0.0)):
        raise InputError(f"{name} must be a rigid transform (rotation block orthonormal with "
                         f"det +1, last row 0 0 0 1)")
    return a


def _check_camera(camera: Any) -> CameraConfig:
    if not isinstance(camera, CameraConfig):
        raise InputError(f"camera must be a CameraConfig, got {type(camera).__name__}")
    return camera


def _check_disc(center_xy: Any, r: Any) -> tuple[float, float, float]:
    c = _as_float_array(center_xy, (2,), "center_xy")
    return float(c[0]), float(c[1]), _as_scalar(r, "r", positive=True)


def _as_homography(H: Any) -> np.ndarray:
    return _as_float_array(H, (3, 3), "H")


# ------------------------------------------------------------------------ public API


def homography(T_B_cam: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """Ground-to-image homography H [px per homogeneous ground metre], shape (3, 3).

    Args:
        T_B_cam: Camera optical frame in B, shape (4, 4).
        camera: Intrinsics.

    Returns:
        H with (u, v, 1) ~ H (x, y, 1) for a ground point (x, y, 0) [m].
    """
    T = _as_rigid(T_B_cam, "T_B_cam")
    return _homography(T, _check_camera(camera).K)


def coverage_margin(T_B_cam: np.ndarray, camera: CameraConfig, center_xy: np.ndarray,
                    r: float) -> float:
    """View coverage margin [m] (eq. 2): the disc is fully in view iff the margin is >= 0.

    Args:
        T_B_cam: Camera optical frame in B, shape (4, 4).
        camera: Intrinsics and image size.
        center_xy: TROI centre (x, y) in B [m], shape (2,).
        r: TROI radius [m], > 0.

    Returns:
        min over the four frustum side lines on the ground of the signed distance of the
        centre (positive inside) minus r [m]; may be ``-inf`` (see module docstring).
    """
    T = _as_rigid(T_B_cam, "T_B_cam")
    cam = _check_camera(camera)
    xc, yc, rr = _check_disc(center_xy, r)
    return float(_coverage_margin(T, cam.fx, cam.fy, cam.cx, cam.cy, float(cam.width),
                                  float(cam.height), xc, yc, rr))


def image_area(T_B_cam: np.ndarray, camera: CameraConfig, center_xy: np.ndarray,
               r: float) -> float:
    """Exact area [px^2] of the disc's image in the (unbounded) image plane.

    Args as :func:`coverage_margin`. The area is not clipped to the image rectangle.
    Returns ``+inf`` when the disc straddles the camera's principal plane and ``0.0`` when
    it is entirely behind the camera (see module docstring).
    """
    T = _as_rigid(T_B_cam, "T_B_cam")
    cam = _check_camera(camera)
    xc, yc, rr = _check_disc(center_xy, r)
    return float(_image_area(T, cam.K, xc, yc, rr))


def area_ratio(T_B_cam: np.ndarray, camera: CameraConfig, center_xy: np.ndarray,
               r: float) -> float:
    """Target resolution h (eq. 3): :func:`image_area` / (width height) [-].

    Args as :func:`coverage_margin`; same sentinels as :func:`image_area`.
    """
    T = _as_rigid(T_B_cam, "T_B_cam")
    cam = _check_camera(camera)
    xc, yc, rr = _check_disc(center_xy, r)
    return float(_area_ratio(T, cam.fx, cam.fy, cam.cx, cam.cy, float(cam.width),
                             float(cam.height), xc, yc, rr))


def nsv(T_B_cam: np.ndarray, camera: CameraConfig, center_xy: np.ndarray, r: float,
        delta: float) -> bool:
    """Next sufficient view condition (eq. 4): covered and area ratio >= ``delta``.

    Args:
        T_B_cam, camera, center_xy, r: As :func:`coverage_margin`.
        delta: Area-ratio threshold [-], in [0, 1].
    """
    T = _as_rigid(T_B_cam, "T_B_cam")
    cam = _check_camera(camera)
    xc, yc, rr = _check_disc(center_xy, r)
    d = _as_scalar(delta, "delta")
    if not 0.0 <= d <= 1.0:
        raise InputError(f"delta must be in [0, 1], got {d}")
    margin, ratio = _nsv_margins(T, cam.fx, cam.fy, cam.cx, cam.cy, float(cam.width),
                                 float(cam.height), xc, yc, rr)
    return bool(margin >= 0.0 and ratio >= d)


def ground_to_image(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Pixels (u, v) of ground points, shape (n, 2).

    Args:
        H: Ground-to-image homography, shape (3, 3) (see :func:`homography`).
        pts: Ground points (x, y) in B [m], shape (n, 2).

    Purely projective: points behind the camera map too (no depth check), and points on
    the camera's principal plane give non-finite pixels.
    """
    Hm = _as_homography(H)
    p = _as_float_array(pts, (None, 2), "pts")
    q = p @ Hm[:, :2].T + Hm[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return q[:, :2] / q[:, 2:3]


def image_to_ground(H: np.ndarray, px: np.ndarray) -> np.ndarray:
    """Ground points (x, y) in B [m] seen at pixels (u, v), shape (n, 2).

    Args:
        H: Ground-to-image homography, shape (3, 3).
        px: Pixels (u, v), shape (n, 2).

    Purely projective: a pixel above the horizon maps to the ground point behind the
    camera on the same line of sight. Raises InputError if H is singular (camera centre on
    the ground).
    """
    Hm = _as_homography(H)
    p = _as_float_array(px, (None, 2), "px")
    hom = np.vstack([p.T, np.ones(len(p))])
    try:
        X = np.linalg.solve(Hm, hom)
    except np.linalg.LinAlgError as err:
        raise InputError("H is singular (camera centre on the ground plane?)") from err
    with np.errstate(divide="ignore", invalid="ignore"):
        return (X[:2] / X[2]).T


def pixel_count_area(T_B_cam: np.ndarray, camera: CameraConfig, center_xy: np.ndarray,
                     r: float, supersample: int = 1) -> float:
    """Brute-force image area [px^2] of the disc, clipped to the image rectangle.

    Each pixel is split into ``supersample`` x ``supersample`` sub-pixels; every sub-pixel
    centre is back-projected to the ground through H^-1 and counted (weight
    1/supersample^2) when its ground point is in front of the camera and inside the disc.
    An independent check of :func:`image_area` for discs that are fully in view.
    """
    cam = _check_camera(camera)
    H = homography(T_B_cam, cam)
    xc, yc, rr = _check_disc(center_xy, r)
    if isinstance(supersample, (bool, np.bool_)) or not isinstance(supersample,
                                                                   (int, np.integer)):
        raise InputError(f"supersample must be an integer, got {supersample!r}")
    if supersample < 1:
        raise InputError(f"supersample must be >= 1, got {supersample}")
    s = int(supersample)
    try:
        Hinv = np.linalg.inv(H)
    except np.linalg.LinAlgError as err:
        raise InputError("H is singular (camera centre on the ground plane?)") from err
    u = (np.arange(cam.width * s) + 0.5) / s
    rows_per_chunk = max(1, 2_000_000 // len(u))
    count = 0
    for v0 in range(0, cam.height * s, rows_per_chunk):
        v = (np.arange(v0, min(v0 + rows_per_chunk, cam.height * s)) + 0.5) / s
        uu, vv = np.meshgrid(u, v)
        X = Hinv[:, 0, None, None] * uu + Hinv[:, 1, None, None] * vv + Hinv[:, 2, None, None]
        # H X = (u, v, 1), so the depth of the line-of-sight point is 1 / X[2].
        front = X[2] > 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            inside = (X[0] / X[2] - xc) ** 2 + (X[1] / X[2] - yc) ** 2 <= rr * rr
        count += int(np.count_nonzero(front & inside))
    return count / (s * s)
