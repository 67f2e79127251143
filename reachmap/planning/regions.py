"""Feasible body-pose regions R_o(TROI) and R_m(point) (paper IV-B).

Two implementations of the small :class:`Regions` protocol:

* :class:`MapRegions` reads the grids of a :class:`~reachmap.maps.ReachMap`. A body pose
  ``x_b`` is in R_m(X) when X expressed in the body ground frame B falls in a feasible cell
  (**nearest-cell** lookup, :func:`reachmap.maps.lookup`, no interpolation); it is in
  R_o(TROI) when the TROI centre in B falls in a feasible cell of the layer
  ``ObservationMap.layer_for_radius(r_w)`` (a radius between two bins is evaluated at the
  next *larger* bin, never optimistically). R_m in B is not centred on the body origin, so
  yaw matters.
* :class:`RingRegions` are the paper's analytic rings (V-A): ``ro_in <= |X_b - X_w| <=
  ro_out`` and ``rm_in <= |X_b - X| <= rm_out``, independent of yaw and of r_w.

Both enumerate candidate body poses the same way: a set of target positions p_B in B
(feasible cell centres of a map, or a polar grid of a ring) and a body yaw give the world
body position ``X_b = T - R(yaw) p_B`` that puts the world target T at p_B.
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from reachmap.errors import ConfigError, InfeasibleProblem, InputError
from reachmap.maps import ReachMap
from reachmap.planning import _geometry as geo
from reachmap.planning.expectation import (
    MapConvolver,
    MPOIModel,
    ProbabilityGrid,
    check_poses,
    check_troi,
    ring_probability_exact,
)
from reachmap.runtime import configure


@runtime_checkable
class Regions(Protocol):
    """What the planners need to know about R_o and R_m."""

    yaw_free: bool  # True when membership does not depend on the body yaw
    resolution: float  # spacing of the candidate target positions [m]

    def check_radius(self, r: float) -> None:
        """Raise InputError when a TROI radius [m] is outside the regions' range."""

    def ro_spec(self, r: float) -> tuple:
        """Region spec of R_o in B for a TROI of radius r [m] (see ``_geometry``)."""

    def rm_spec(self) -> tuple:
        """Region spec of R_m in B."""

    def ro_points(self, r: float) -> tuple[np.ndarray, np.ndarray]:
        """Candidate TROI-centre positions in B (n, 2) [m] and their witness index (n,)."""

    def rm_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Candidate MPOI positions in B (n, 2) [m] and their witness index (n,)."""

    def rm_boundary(self) -> np.ndarray:
        """Boundary positions of R_m in B (n, 2) [m] (where two-leg optima lie)."""

    def rm_radial_range(self) -> tuple[float, float]:
        """(rho_min, rho_max) [m]: every R_m position in B has rho_min <= |p_B| <= rho_max."""

    def rm_enclosing(self) -> np.ndarray:
        """(cx, cy, r_in, r_out) [m]: an annulus in B centred at (cx, cy) containing R_m."""

    def rm_annulus(self) -> tuple[float, float]:
        """(rho_lo, rho_hi) [m]: every radius in it is reached by R_m for some yaw (cell
        centres; used by the continuous-yaw fast path)."""

    def p_at(self, points_b: np.ndarray, r: float, model: MPOIModel) -> np.ndarray:
        """p for TROI centres at ``points_b`` (n, 2) in B [m] (fast path); shape (n,)."""

    def ro_witness(self, pose: np.ndarray, troi: np.ndarray) -> np.ndarray | None:
        """Arm configuration [rad] observing the TROI from ``pose``, or None."""

    def rm_witness(self, pose: np.ndarray, point: np.ndarray) -> np.ndarray | None:
        """Arm configuration [rad] flaming ``point`` from ``pose``, or None."""

    def describe(self) -> dict[str, Any]:
        """Plain-JSON description of the regions."""


def in_ro(regions: Regions, poses: np.ndarray, troi: np.ndarray) -> np.ndarray:
    """Membership of body poses (n, 3) [m, m, rad] in R_o(TROI (x, y, r)); bool (n,)."""
    tx, ty, r = check_troi(troi)
    regions.check_radius(r)
    return geo.member(regions.ro_spec(r), check_poses(poses), np.array([tx, ty]))


def in_rm(regions: Regions, poses: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Membership of body poses (n, 3) [m, m, rad] in R_m(point (x, y)); bool (n,)."""
    pt = _check_point(point)
    return geo.member(regions.rm_spec(), check_poses(poses), pt)


def candidates_ro(regions: Regions, troi: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """World body poses (n, 3) in R_o(TROI) on the yaw grid ``yaws`` [rad] (all points)."""
    tx, ty, r = check_troi(troi)
    regions.check_radius(r)
    pts, _ = regions.ro_points(r)
    return poses_from_points(np.array([tx, ty]), pts, yaws)


def candidates_rm(regions: Regions, point: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """World body poses (n, 3) in R_m(point) on the yaw grid ``yaws`` [rad] (all points)."""
    pts, _ = regions.rm_points()
    return poses_from_points(_check_point(point), pts, yaws)


def poses_from_points(target: np.ndarray, pts: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """World body poses (n * len(yaws), 3) putting the world ``target`` (2,) at each
    position ``pts`` (n, 2) in B, for every yaw of ``yaws`` [rad] in turn."""
    out = []
    for a in np.atleast_1d(np.asarray(yaws, dtype=float)):
        xy = geo.body_positions(target, pts, float(a))
        out.append(np.column_stack([xy, np.full(len(pts), a)]))
    return np.concatenate(out) if out else np.zeros((0, 3))


def _check_point(point: np.ndarray) -> np.ndarray:
    p = np.asarray(point, dtype=np.float64).reshape(-1)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise InputError(f"a ground point must be 2 finite numbers x, y, got {point!r}")
    return p


def _boundary_mask(f: np.ndarray) -> np.ndarray:
    """Feasible cells with at least one 4-neighbour that is not feasible (or off-grid)."""
    g = np.pad(f, 1, constant_values=False)
    inner = g[:-2, 1:-1] & g[2:, 1:-1] & g[1:-1, :-2] & g[1:-1, 2:]
    return f & ~inner


class MapRegions:
    """R_o and R_m read from a ReachMap's grids (nearest cell, never-optimistic radius)."""

    yaw_free = False

    def __init__(self, reach_map: ReachMap, *,
                 camera_pose_fn: Callable[[np.ndarray], np.ndarray] | None = None,
                 cache_size: int = 64) -> None:
        """Prepare lookups of ``reach_map``.

        Args:
            reach_map: Both maps of one robot.
            camera_pose_fn: Optional forward kinematics ``q -> 4x4`` pose of the camera in B,
                used to report the camera pose of key state k2.
            cache_size: Number of probability grids (one per TROI radius and MPOI model)
                kept in memory.
        """
        configure()
        m, o = reach_map.manipulation, reach_map.observation
        for name, g in (("manipulation", m), ("observation", o)):
            if len(g.x) < 2 or len(g.y) < 2:
                raise ConfigError(f"{name} map grid needs at least 2 cells along x and y")
        self.map = reach_map
        self.resolution = float(m.x[1] - m.x[0])
        self.camera_pose_fn = camera_pose_fn
        self._rm_spec = geo.grid_spec(m.x, m.y, m.feasible)
        ii, jj = np.nonzero(m.feasible)
        self._rm_pts = np.ascontiguousarray(np.column_stack([m.x[ii], m.y[jj]]))
        self._rm_idx = np.ravel_multi_index((ii, jj), m.feasible.shape).astype(np.int64)
        bi, bj = np.nonzero(_boundary_mask(np.asarray(m.feasible, dtype=bool)))
        self._rm_bnd = np.ascontiguousarray(np.column_stack([m.x[bi], m.y[bj]]))
        if len(self._rm_pts):
            rad = np.hypot(self._rm_pts[:, 0], self._rm_pts[:, 1])
            half = self.resolution / math.sqrt(2.0)
            self._rm_range = (max(float(rad.min()) - half, 0.0), float(rad.max()) + half)
            self._rm_ann = (float(rad.min()), float(rad.max()))
        else:
            self._rm_range = (0.0, 0.0)
            self._rm_ann = (0.0, 0.0)
        self._rm_enc = _enclosing(self._rm_pts, self.resolution)
        self._ro_cache: dict[int, tuple[tuple, np.ndarray, np.ndarray]] = {}
        self._p_cache: OrderedDict[tuple, ProbabilityGrid] = OrderedDict()
        self._cache_size = int(cache_size)
        self._convolver: MapConvolver | None = None  # made on the first probability grid
        self._eroded: dict[int, MapRegions] = {}

    # -- radius and layers
    def check_radius(self, r: float) -> None:
        """Raise InputError when r [m] is outside the map's TROI radii."""
        rr = self.map.observation.r
        if not (math.isfinite(r) and r > 0):
            raise InputError(f"TROI radius must be a finite number > 0 m, got {r}")
        try:
            self.map.observation.layer_for_radius(float(r))
        except ValueError as err:
            raise InputError(f"TROI radius {r} m is outside the map's range "
                             f"[{rr[0]:g}, {rr[-1]:g}] m") from err

    def layer(self, r: float) -> int:
        """R_o layer used for a TROI radius r [m] (next larger bin)."""
        self.check_radius(r)
        return self.map.observation.layer_for_radius(float(r))

    def _ro_layer(self, r: float) -> tuple[tuple, np.ndarray, np.ndarray]:
        k = self.layer(r)
        if k not in self._ro_cache:
            o = self.map.observation
            f = np.asarray(o.feasible[k], dtype=bool)
            ii, jj = np.nonzero(f)
            pts = np.ascontiguousarray(np.column_stack([o.x[ii], o.y[jj]]))
            idx = np.ravel_multi_index((ii, jj), f.shape).astype(np.int64)
            self._ro_cache[k] = (geo.grid_spec(o.x, o.y, f), pts, idx)
        return self._ro_cache[k]

    def ro_spec(self, r: float) -> tuple:
        return self._ro_layer(r)[0]

    def rm_spec(self) -> tuple:
        return self._rm_spec

    def ro_points(self, r: float) -> tuple[np.ndarray, np.ndarray]:
        _, pts, idx = self._ro_layer(r)
        if len(pts) == 0:
            k = self.layer(r)
            raise InfeasibleProblem(
                "R_o", f"R_o is empty: no body pose sees a TROI of radius {r:g} m whole "
                       f"(map layer r = {self.map.observation.r[k]:g} m has no feasible cell)")
        return pts, idx

    def rm_points(self) -> tuple[np.ndarray, np.ndarray]:
        if len(self._rm_pts) == 0:
            raise InfeasibleProblem("R_m", "R_m is empty: the map has no feasible "
                                           "manipulation cell")
        return self._rm_pts, self._rm_idx

    def rm_boundary(self) -> np.ndarray:
        self.rm_points()
        return self._rm_bnd

    def rm_radial_range(self) -> tuple[float, float]:
        return self._rm_range

    def rm_enclosing(self) -> np.ndarray:
        return self._rm_enc

    def rm_annulus(self) -> tuple[float, float]:
        return self._rm_ann

    # -- probability (fast path)
    def probability_grid(self, r: float, model: MPOIModel) -> ProbabilityGrid:
        """Cached convolution of R_m with the MPOI cell masses for radius r [m]
        (:func:`~reachmap.planning.expectation.map_probability_grid`, computed only for the
        radii asked for; the map's Fourier transform is kept between radii)."""
        key = (float(r), model.variance(r), model.truncation)
        g = self._p_cache.get(key)
        if g is None:
            if self._convolver is None:
                m = self.map.manipulation
                self._convolver = MapConvolver(m.x, m.y, m.feasible)
            g = self._convolver.grid(float(r), model)
            self._p_cache[key] = g
            if len(self._p_cache) > self._cache_size:
                self._p_cache.popitem(last=False)
        else:
            self._p_cache.move_to_end(key)
        return g

    def p_at(self, points_b: np.ndarray, r: float, model: MPOIModel) -> np.ndarray:
        return self.probability_grid(r, model).at(points_b)

    def reserve_probability_grids(self, n: int) -> None:
        """Keep at least ``n`` probability grids in memory (one per TROI radius and MPOI
        model; each holds the R_m grid's shape in float64, 1.7 MB for the default 1 cm
        map). A field planner asks for one per TROI, so that its rounds do not recompute
        them."""
        self._cache_size = max(self._cache_size, int(n))

    # -- witnesses
    def ro_witness(self, pose: np.ndarray, troi: np.ndarray) -> np.ndarray | None:
        o = self.map.observation
        tx, ty, r = check_troi(troi)
        k = self.layer(r)
        i, j = _cell(o.x, o.y, pose, np.array([tx, ty]))
        if i is None or not o.feasible[k, i, j]:
            return None
        return np.array(o.q[k, i, j], dtype=float)

    def rm_witness(self, pose: np.ndarray, point: np.ndarray) -> np.ndarray | None:
        m = self.map.manipulation
        i, j = _cell(m.x, m.y, pose, _check_point(point))
        if i is None or not m.feasible[i, j]:
            return None
        return np.array(m.q[i, j], dtype=float)

    def camera_pose_world(self, pose: np.ndarray, q: np.ndarray | None) -> np.ndarray | None:
        """4x4 camera pose in the world for arm configuration q at body pose, or None."""
        if self.camera_pose_fn is None or q is None:
            return None
        t_bc = np.asarray(self.camera_pose_fn(q), dtype=float)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        t_wb = np.array([[c, -s, 0, pose[0]], [s, c, 0, pose[1]], [0, 0, 1, 0], [0, 0, 0, 1]])
        return t_wb @ t_bc

    def eroded_rm(self, cells: int) -> MapRegions:
        """The same regions with R_m eroded by ``cells`` cells (4-neighbour), cached; self
        when cells <= 0 or when nothing would remain. Used to choose flaming poses away
        from the map's edge, where nearest-cell membership is optimistic."""
        if cells <= 0:
            return self
        hit = self._eroded.get(cells)
        if hit is None:
            f = np.asarray(self.map.manipulation.feasible, dtype=bool)
            for _ in range(cells):
                f = f & ~_boundary_mask(f)
            if not f.any():
                hit = self
            else:
                man = dataclasses.replace(self.map.manipulation, feasible=f)
                hit = MapRegions(dataclasses.replace(self.map, manipulation=man),
                                 camera_pose_fn=self.camera_pose_fn, cache_size=1)
                hit._ro_cache = self._ro_cache
            self._eroded[cells] = hit
        return hit

    def describe(self) -> dict[str, Any]:
        o = self.map.observation
        return {"kind": "maps", "robot": self.map.robot, "robot_sha256": self.map.robot_sha256,
                "resolution": self.resolution, "radii": [float(v) for v in o.r],
                "lookup": "nearest cell; TROI radius evaluated at the next larger bin",
                "collision_checked": bool(self.map.collision_checked),
                "target_height": float(self.map.target_height)}


def _enclosing(pts: np.ndarray, h: float) -> np.ndarray:
    """Annulus (cx, cy, r_in, r_out) [m] around the bounding-box centre containing all cells."""
    if len(pts) == 0:
        return np.zeros(4)
    c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    d = np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1])
    half = h / math.sqrt(2.0)
    return np.array([c[0], c[1], max(float(d.min()) - half, 0.0), float(d.max()) + half])


def _cell(x: np.ndarray, y: np.ndarray, pose: np.ndarray,
          target: np.ndarray) -> tuple[int | None, int]:
    """Nearest cell (i, j) of the world target seen from the body pose, or (None, 0)."""
    p = check_poses(pose)[0]
    c, s = math.cos(p[2]), math.sin(p[2])
    dx, dy = target[0] - p[0], target[1] - p[1]
    bx, by = c * dx + s * dy, -s * dx + c * dy
    h = x[1] - x[0]
    i = math.floor((bx - x[0]) / h + 0.5)
    j = math.floor((by - y[0]) / h + 0.5)
    if 0 <= i < len(x) and 0 <= j < len(y):
        return int(i), int(j)
    return None, 0


class RingRegions:
    """The paper's analytic ring regions (V-A), yaw-free and independent of r_w."""

    yaw_free = True

    def __init__(self, ro_in: float, ro_out: float, rm_in: float, rm_out: float, *,
                 resolution: float = 0.01) -> None:
        """Rings [m]: R_o = {ro_in <= |X_b - X_w| <= ro_out}, R_m = {rm_in <= |X_b - X| <= rm_out}.

        ``resolution`` [m] is the spacing of the polar candidate grids.
        """
        configure()
        vals = dict(ro_in=ro_in, ro_out=ro_out, rm_in=rm_in, rm_out=rm_out,
                    resolution=resolution)
        for k, v in vals.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"rings: {k} must be a finite number, got {v!r}")
        if not (0 <= ro_in < ro_out and 0 <= rm_in < rm_out):
            raise ConfigError("rings: need 0 <= inner < outer for both R_o and R_m, got "
                              f"R_o [{ro_in}, {ro_out}], R_m [{rm_in}, {rm_out}]")
        if not 0 < resolution <= 0.1:
            raise ConfigError(f"rings: resolution must be in (0, 0.1] m, got {resolution}")
        self.ro_in, self.ro_out = float(ro_in), float(ro_out)
        self.rm_in, self.rm_out = float(rm_in), float(rm_out)
        self.resolution = float(resolution)
        self._ro_spec = geo.ring_spec(ro_in, ro_out)
        self._rm_spec = geo.ring_spec(rm_in, rm_out)
        self._ro_pts, self._ro_rho = self._polar(ro_in, ro_out)
        self._rm_pts, _ = self._polar(rm_in, rm_out)
        self._rm_bnd = np.concatenate([self._circle(rm_in + 1e-9), self._circle(rm_out - 1e-9)])
        self._p_cache: OrderedDict[tuple, tuple[np.ndarray, np.ndarray]] = OrderedDict()

    def _circle(self, rho: float) -> np.ndarray:
        if rho <= 1e-6:
            return np.zeros((1, 2))
        n = max(8, int(math.ceil(2 * math.pi * rho / (0.5 * self.resolution))))
        th = (np.arange(n) + 0.5) * (2 * math.pi / n)
        return np.column_stack([rho * np.cos(th), rho * np.sin(th)])

    def _polar(self, a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
        """Polar grid of the annulus [a, b] (points strictly inside by 1e-9 m)."""
        nr = max(2, int(math.ceil((b - a) / self.resolution)) + 1)
        rhos = np.linspace(a + 1e-9, b - 1e-9, nr)
        pts, rr = [], []
        for k, rho in enumerate(rhos):
            n = max(8, int(math.ceil(2 * math.pi * rho / self.resolution)))
            th = (np.arange(n) + 0.5 * (k % 2)) * (2 * math.pi / n)
            pts.append(np.column_stack([rho * np.cos(th), rho * np.sin(th)]))
            rr.append(np.full(n, rho))
        return np.ascontiguousarray(np.concatenate(pts)), np.concatenate(rr)

    def check_radius(self, r: float) -> None:
        if not (math.isfinite(r) and r > 0):
            raise InputError(f"TROI radius must be a finite number > 0 m, got {r}")

    def ro_spec(self, r: float) -> tuple:
        return self._ro_spec

    def rm_spec(self) -> tuple:
        return self._rm_spec

    def ro_points(self, r: float) -> tuple[np.ndarray, np.ndarray]:
        return self._ro_pts, np.full(len(self._ro_pts), -1, dtype=np.int64)

    def rm_points(self) -> tuple[np.ndarray, np.ndarray]:
        return self._rm_pts, np.full(len(self._rm_pts), -1, dtype=np.int64)

    def rm_boundary(self) -> np.ndarray:
        return self._rm_bnd

    def rm_radial_range(self) -> tuple[float, float]:
        return self.rm_in, self.rm_out

    def rm_enclosing(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.rm_in, self.rm_out])

    def rm_annulus(self) -> tuple[float, float]:
        return self.rm_in + 1e-9, self.rm_out - 1e-9

    def p_at(self, points_b: np.ndarray, r: float, model: MPOIModel) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(points_b, dtype=float))
        rho = np.hypot(pts[:, 0], pts[:, 1])
        key = (float(r), model.variance(r), model.truncation)
        hit = self._p_cache.get(key)
        if hit is None:  # exact p at the polar grid's radii, computed once per model
            ur = np.unique(self._ro_rho)
            hit = (ur, ring_probability_exact(ur, r, model, self.rm_in, self.rm_out))
            self._p_cache[key] = hit
            if len(self._p_cache) > 64:
                self._p_cache.popitem(last=False)
        ur, up = hit
        k = np.clip(np.searchsorted(ur, rho), 0, len(ur) - 1)
        km = np.clip(k - 1, 0, len(ur) - 1)
        k = np.where(np.abs(ur[km] - rho) < np.abs(ur[k] - rho), km, k)
        out = up[k].copy()
        off = np.abs(ur[k] - rho) > 1e-9
        if np.any(off):
            out[off] = ring_probability_exact(rho[off], r, model, self.rm_in, self.rm_out)
        return out

    def ro_witness(self, pose: np.ndarray, troi: np.ndarray) -> np.ndarray | None:
        return None

    def rm_witness(self, pose: np.ndarray, point: np.ndarray) -> np.ndarray | None:
        return None

    def camera_pose_world(self, pose: np.ndarray, q: np.ndarray | None) -> np.ndarray | None:
        return None

    def describe(self) -> dict[str, Any]:
        return {"kind": "rings", "ro_in": self.ro_in, "ro_out": self.ro_out,
                "rm_in": self.rm_in, "rm_out": self.rm_out, "resolution": self.resolution}
