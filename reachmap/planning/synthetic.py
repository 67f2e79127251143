"""A synthetic ReachMap for tests and benchmarks (NOT a robot's map).

R_m and every R_o layer are annular sectors centred on an "arm base" ahead of the body
origin, so R_m in B is not centred on the body and the body yaw matters, as with real maps.
The R_o annulus moves out and thins as the TROI radius grows (a larger disc needs a more
distant and still close enough camera). Witness configurations are a deterministic fake
(the polar coordinates of the cell around the arm base), so tests can check that a plan
carries the witness of the right cell.
"""

from __future__ import annotations

import math

import numpy as np

from reachmap.maps import ManipulationMap, ObservationMap, ReachMap


def _sector(px: np.ndarray, py: np.ndarray, base: tuple[float, float], r_in: float,
            r_out: float, half_angle_deg: float) -> np.ndarray:
    dx, dy = px - base[0], py - base[1]
    rho = np.hypot(dx, dy)
    ang = np.degrees(np.abs(np.arctan2(dy, dx)))
    return (rho >= r_in) & (rho <= r_out) & (ang <= half_angle_deg)


def _fake_q(px: np.ndarray, py: np.ndarray, base: tuple[float, float], ok: np.ndarray,
            nq: int) -> np.ndarray:
    q = np.full(px.shape + (nq,), np.nan)
    dx, dy = px - base[0], py - base[1]
    q[..., 0] = np.arctan2(dy, dx)
    if nq > 1:
        q[..., 1] = np.hypot(dx, dy)
    if nq > 2:
        q[..., 2:] = 0.0
    q[~ok] = np.nan
    return q


def synthetic_reach_map(resolution: float = 0.01, *,
                        radii: np.ndarray | None = None,
                        arm_base: tuple[float, float] = (0.35, 0.0),
                        rm: tuple[float, float] = (0.25, 0.60),
                        ro_at_r_min: tuple[float, float] = (0.40, 0.85),
                        ro_slope: float = 1.0,
                        half_angle_deg: float = 100.0,
                        nq: int = 6) -> ReachMap:
    """Build the synthetic map.

    Args:
        resolution: Cell size [m].
        radii: TROI radii of the R_o layers [m], shape (nr,); default 0.20..0.30 step 0.01.
        arm_base: Centre of the sectors in B [m].
        rm: Inner and outer radius of R_m around the arm base [m].
        ro_at_r_min: Inner and outer radius of R_o for the smallest TROI radius [m].
        ro_slope: The R_o inner radius grows and the outer shrinks by ``ro_slope * (r -
            r_min)`` [m/m].
        half_angle_deg: Half opening angle of the sectors around +x [deg].
        nq: Number of fake arm joints.

    Returns:
        A ReachMap with robot name ``"synthetic"``.
    """
    r = (np.round(np.linspace(0.20, 0.30, 11), 10) if radii is None
         else np.asarray(radii, dtype=float))
    reach = max(rm[1], ro_at_r_min[1]) + 2 * resolution
    n = int(math.ceil(reach / resolution))
    x = arm_base[0] + resolution * np.arange(-n, n + 1)
    y = arm_base[1] + resolution * np.arange(-n, n + 1)
    px, py = np.meshgrid(x, y, indexing="ij")
    fm = _sector(px, py, arm_base, rm[0], rm[1], half_angle_deg)
    fo = np.zeros((len(r),) + px.shape, dtype=bool)
    qo = np.full((len(r),) + px.shape + (nq,), np.nan)
    for k, rk in enumerate(r):
        dr = ro_slope * (rk - r[0])
        fo[k] = _sector(px, py, arm_base, ro_at_r_min[0] + dr, ro_at_r_min[1] - dr,
                        half_angle_deg)
        qo[k] = _fake_q(px, py, arm_base, fo[k], nq)
    man = ManipulationMap(x=x, y=y, feasible=fm, q=_fake_q(px, py, arm_base, fm, nq),
                          quality=np.where(fm, 1.0, np.nan))
    obs = ObservationMap(x=x, y=y, r=r, feasible=fo, q=qo,
                         quality=np.where(fo, 1.0, np.nan))
    return ReachMap(robot="synthetic", robot_sha256="0" * 64, urdf_text="", toml_text="",
                    config={"synthetic": True, "resolution": resolution, "arm_base": arm_base,
                            "rm": rm, "ro_at_r_min": ro_at_r_min, "ro_slope": ro_slope,
                            "half_angle_deg": half_angle_deg},
                    joint_names=tuple(f"j{i}" for i in range(nq)),
                    manipulation=man, observation=obs, collision_checked=False)
