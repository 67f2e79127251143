"""Independent validation of a map: witness re-check and a false-negative estimate.

A map that is silently wrong sends a robot with a flame to the wrong place, so this module
trusts nothing the builder computed except the stored witness configurations, and it
shares none of the builder's numerical code path:

* the robot is rebuilt **only** from the map's own ``/robot/urdf`` and ``/robot/toml``
  texts (:func:`reachmap.model.registry.robot_from_texts`);
* poses come from Pinocchio (``pin.framesForwardKinematics``), never from the compiled
  kernels of :mod:`reachmap.model.kinematics`;
* joint limits are Pinocchio's, the body boxes of the occlusion test are recomputed from
  Pinocchio's geometry placements, collisions are checked with coal through Pinocchio;
* the constraints are evaluated with the public, input-checked functions
  :func:`reachmap.constraints.epmc.epmc_margins`, :func:`reachmap.constraints.nsv.coverage_margin`,
  :func:`reachmap.constraints.nsv.area_ratio` and
  :func:`reachmap.constraints.occlusion.view_blocked`, and NSV is
  cross-checked by projecting 128 points of the TROI boundary through the pinhole camera
  (all must land in the image, and the area of their image polygon must agree with the
  closed-form area to 0.5 %);
* the false-negative search uses scipy (``least_squares`` with the trust-region
  reflective method for EPMC, bounded Nelder-Mead for NSV) with its own random restarts,
  not the damped-least-squares / gradient-ascent solvers of :mod:`reachmap.ik`.

Check names (the ``checks`` of a :class:`WitnessFailure`):

``finite``            the witness has a non-finite joint value
``joint_limits``      a joint is outside Pinocchio's limits (by more than ``tol``)
``epmc_distance``     tool-tip distance to the cell centre outside [eps_min, eps_max]
``epmc_pointing``     tool axis more than ``pointing_tol_deg`` off the cell centre
``nsv_coverage``      the TROI disc is not entirely in the image (eq. 2)
``nsv_area_ratio``    image area / image size below ``delta`` (eq. 3), or unbounded image
``nsv_xcheck``        the sampled projection of the disc disagrees with the closed forms
``occlusion``         the body boxes hide part of the disc (sampled ray test)
``collision``         the configuration is in collision (only when ``collision_checked``):
                      coal's collision query says so, or its signed distance is below
                      -1e-6 m (two code paths of coal; the collision query alone, with
                      coal's default requests, missed torch-leg penetrations)
``min_clearance``     the witness comes closer than the task's ``min_clearance`` [m]
                      to a collision (only when that is > 0; every witness: coal's
                      collision query with that security margin, on the pairs the
                      builder applies it to, ``RobotModel.pair_margins``)

Every witness gets the collision query. The signed distance (the second opinion, and the
clearance distribution of :func:`clearance_summary`) costs far more on mesh geometry (0.08-
0.6 s per witness with a 43,000-triangle hand mesh, against 0.1-1 ms for the collision
query), so :func:`recheck_witnesses` can measure it on a random sample of the witnesses
(``distance_samples``), in worker processes (``workers``; Pinocchio's ``computeDistances``
holds the GIL, threads do not help), and with ``hulls=True`` on the convex hulls of the
meshes first: a hull contains its mesh, so a pair's hull distance is a lower bound of its
mesh distance, and the mesh distance of a pair is computed only when its hull distance is
within :data:`_HULL_MARGIN` of the least distance found so far; the result is the mesh
distance (the same numbers as without hulls), at the cost of hull queries for most pairs.
:attr:`WitnessReport.distance` says what was done.

Tolerance: ``tol`` (default 1e-9, in metres, radians or relative area) only absorbs
floating-point differences between Pinocchio and the builder's compiled FK (they agree to
1e-9); it is not a physical allowance.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares, minimize

from reachmap.constraints import epmc as _epmc
from reachmap.constraints import nsv as _nsv
from reachmap.constraints import occlusion as _occ
from reachmap.errors import InputError, MapFormatError
from reachmap.io.hdf5 import robot_sha256
from reachmap.maps import ReachMap, grid_index
from reachmap.model.clearance import clearance_summary
from reachmap.model.registry import robot_from_texts
from reachmap.model.robot import RobotModel

__all__ = [
    "CHECKS",
    "DEFAULT_DISTANCE_SAMPLES",
    "FNMapResult",
    "FNReport",
    "MapWitnessStats",
    "WitnessFailure",
    "WitnessReport",
    "clearance_summary",
    "cross_check_border",
    "estimate_false_negatives",
    "estimate_search_power",
    "find_witness",
    "recheck_witnesses",
    "search_cells",
    "wilson_interval",
]

CHECKS = ("finite", "joint_limits", "epmc_distance", "epmc_pointing", "nsv_coverage",
          "nsv_area_ratio", "nsv_xcheck", "occlusion", "collision", "min_clearance")
_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))
#: Boundary points of the disc projected in the NSV cross-check.
_XCHECK_POINTS = 128
#: Allowed relative difference between the image-polygon area and the closed-form area.
_XCHECK_AREA_RTOL = 5e-3
#: Pixel slack of the cross-check's "inside the image" test [px].
_XCHECK_PX = 1e-6
# Occlusion samples on the TROI boundary for maps whose config does not record them (the
# builder has used 128 since the dense re-check found views hidden between 32 samples).
_BUILD_OCCLUSION_RING = 128
#: A witness whose coal signed distance is below minus this [m] collides, whatever the
#: collision query says (the two queries are different code paths in coal).
_PENETRATION_TOL = 1e-6
#: Witnesses per map whose signed distance ``reachmap validate`` measures by default (a
#: random sample; every witness still gets the collision query).
DEFAULT_DISTANCE_SAMPLES = 2000
#: With hulls, a mesh pair's exact distance is computed when its hull distance is below the
#: least distance found so far plus this [m] (covers coal's GJK tolerance, ~1e-6 m).
_HULL_MARGIN = 1e-3
#: Progress callback ``progress(phase, done, total)`` (work units of that phase).
ProgressFn = Callable[[str, int, int], None]
#: Failures kept with full detail in a report (all are counted).
_MAX_DETAILS = 200
#: Z value of the 95 % two-sided normal quantile (Wilson interval).
_Z95 = 1.959963984540054


# ----------------------------------------------------------------------- statistics




def wilson_interval(k: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (95 % for the default z).

    Returns (lower, upper), both in [0, 1]; (0, 1) when n == 0.
    """
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


# -------------------------------------------------------------------------- reports


@dataclass(frozen=True)
class WitnessFailure:
    """One witness that failed its re-check.

    Attributes:
        map: ``"R_m"`` or ``"R_o"``.
        cell: ``(i, j)`` for R_m, ``(k, i, j)`` for R_o (k: radius layer).
        target: cell centre (x, y) in B [m] (and r [m] for R_o), as a tuple.
        checks: names of the failed checks (see the module docstring).
        detail: the measured values, human-readable.
    """

    map: str
    cell: tuple[int, ...]
    target: tuple[float, ...]
    checks: tuple[str, ...]
    detail: str

    def describe(self) -> str:
        """One line: map, cell, target and failed checks."""
        where = ", ".join(f"{v:.3f}" for v in self.target)
        return (f"{self.map} cell {self.cell} at ({where}) m: {'+'.join(self.checks)} "
                f"({self.detail})")


@dataclass
class MapWitnessStats:
    """Re-check figures of one map (R_m or R_o).

    Attributes:
        name: ``"R_m"`` or ``"R_o"``.
        checked: feasible cells whose witness was re-checked.
        passed: witnesses that passed every check.
        failed_by_check: number of witnesses failing each check.
        failures: failed witnesses (at most 200 kept; ``checked - passed`` counts all).
        worst: the smallest margin of each kind over all witnesses, with its cell:
            ``joint_limit`` [rad], ``distance_band`` [m], ``pointing`` [deg] for R_m;
            ``joint_limit`` [rad], ``coverage`` [m], ``area_ratio`` (ratio - delta) [-],
            ``xcheck_area_rel`` (largest relative area disagreement) for R_o;
            ``clearance`` [m] (least signed distance of the collision pairs) for both
            when collisions are checked.
        occluded_dense: witnesses that pass, but whose view is hidden when the occlusion
            test samples 4x more points (128 on the boundary instead of 32): not a
            failure (the constraint is defined with 32), a measure of how much the
            sampled test can miss.
        distance_candidates: witnesses eligible for the signed distance (finite joint
            values, collisions checked).
        distance_measured: witnesses whose signed distance was measured (all of the
            candidates, or a random sample of them).
        clearance: :func:`clearance_summary` of the measured signed distances (empty
            when none was measured).
        below_min_clearance: measured witnesses below the task's ``min_clearance``.
    """

    name: str
    checked: int = 0
    passed: int = 0
    failed_by_check: dict[str, int] = field(default_factory=dict)
    failures: list[WitnessFailure] = field(default_factory=list)
    worst: dict[str, dict[str, Any]] = field(default_factory=dict)
    occluded_dense: int = 0
    distance_candidates: int = 0
    distance_measured: int = 0
    clearance: dict[str, Any] = field(default_factory=dict)
    below_min_clearance: int = 0

    @property
    def failed(self) -> int:
        """Number of witnesses that failed at least one check."""
        return self.checked - self.passed


@dataclass
class WitnessReport:
    """Result of :func:`recheck_witnesses`.

    Attributes:
        robot, robot_sha256: the map's robot and its stored description hash.
        collision_checked: whether the map claims collision-free witnesses (and therefore
            whether collisions were re-checked).
        manipulation, observation: per-map figures.
        provenance: problems with the map's provenance (hash of the stored texts, body
            boxes, task thresholds in ``config_json`` vs the TOML); each one fails the
            report.
        seconds: wall time [s].
        dense_ring: boundary samples of the extra occlusion test (0: not run).
        distance: how the signed distance was measured: ``samples`` (per map, None:
            all), ``seed``, ``hulls`` (bool), ``meshes`` (mesh geometries of the
            collision model), ``hull_vertices`` / ``mesh_vertices`` (summed over them),
            ``exact_pairs`` (mesh pairs computed exactly in hull mode), ``workers``,
            ``seconds`` (wall time of the distance phases), ``min_clearance`` [m] (the
            task's; 0: no margin asked).
    """

    robot: str
    robot_sha256: str
    collision_checked: bool
    manipulation: MapWitnessStats
    observation: MapWitnessStats
    provenance: list[str] = field(default_factory=list)
    seconds: float = 0.0
    dense_ring: int = 0
    distance: dict[str, Any] = field(default_factory=dict)

    def describe_distance(self) -> str:
        """One line: what the signed-distance second opinion did, e.g. "signed distance
        on 2,000 of 17,692 R_m and 2,000 of 530,339 R_o witnesses (random, seed 0),
        convex hulls: no, 2 processes, 12.3 s"."""
        if not self.collision_checked:
            return "signed distance: not measured (the map makes no collision claim)"
        d = self.distance
        sm, so = self.manipulation, self.observation
        if sm.distance_measured + so.distance_measured == 0:
            return (f"signed distance: skipped (--distance-samples 0) on {sm.distance_candidates:,}"
                    f" R_m and {so.distance_candidates:,} R_o witnesses; collision query only")
        how = ("all" if d.get("samples") is None else f"random, seed {d.get('seed', 0)}")
        if d.get("hulls") and not d.get("meshes"):
            hull = "convex hulls: none needed (no mesh in the collision model)"
        elif d.get("hulls"):
            hull = (f"convex hulls: yes ({d.get('meshes', 0)} mesh(es), "
                    f"{d.get('hull_vertices', 0):,} hull vertices of "
                    f"{d.get('mesh_vertices', 0):,}; {d.get('exact_pairs', 0):,} mesh pair(s) "
                    f"computed exactly)")
        else:
            hull = f"convex hulls: no ({d.get('meshes', 0)} mesh geometries)"
        return (f"signed distance on {sm.distance_measured:,} of {sm.distance_candidates:,} "
                f"R_m and {so.distance_measured:,} of {so.distance_candidates:,} R_o "
                f"witnesses ({how}), {hull}, {d.get('workers', 1)} process(es), "
                f"{d.get('seconds', 0.0):.1f} s")

    @property
    def ok(self) -> bool:
        """True when every witness passed and the provenance is consistent."""
        return (self.manipulation.failed == 0 and self.observation.failed == 0
                and not self.provenance)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON dictionary."""
        d = asdict(self)
        d["ok"] = self.ok
        for k in ("manipulation", "observation"):
            d[k]["failed"] = getattr(self, k).failed
        return d


@dataclass
class FNMapResult:
    """False-negative estimate of one map.

    Attributes:
        name: ``"R_m"`` or ``"R_o"``.
        candidates: infeasible cells with a feasible 8-neighbour (all layers for R_o).
        sampled: cells searched.
        found: sampled cells where the independent search found a valid configuration.
        found_cells: those cells, ``(i, j)`` or ``(k, i, j)``.
        sampled_cells: every searched cell, same form.
        per_layer: for R_o, ``{r: [sampled, found]}`` with r [m] as a string key.
        seconds: wall time of the search [s].
        found_quality: with :func:`cross_check_border`, how far inside every constraint
            each found cell's witness is, from the re-check (:meth:`_Checker.
            least_margin`: the least margin, each divided by its scale), same order.
        beyond: with :func:`cross_check_border`, the infeasible cells *off* the border
            ring (no feasible 8-neighbour) that the other build solves, its witness
            re-checked: a map whose border moved inwards has misses the ring alone does
            not count.
    """

    name: str
    candidates: int = 0
    sampled: int = 0
    found: int = 0
    found_cells: list[tuple[int, ...]] = field(default_factory=list)
    sampled_cells: list[tuple[int, ...]] = field(default_factory=list)
    per_layer: dict[str, list[int]] = field(default_factory=dict)
    seconds: float = 0.0
    found_quality: list[float] = field(default_factory=list)
    beyond: int = 0

    @property
    def rate(self) -> float:
        """found / sampled (NaN when nothing was sampled)."""
        return self.found / self.sampled if self.sampled else float("nan")

    @property
    def ci95(self) -> tuple[float, float]:
        """95 % Wilson interval of the rate."""
        return wilson_interval(self.found, self.sampled)

    def describe(self, what: str = "border cells") -> str:
        """One line: found / sampled, rate and interval in percent."""
        if not self.sampled:
            if self.candidates:
                return f"{self.name}: none of the {self.candidates} {what} searched"
            return f"{self.name}: no {what} to sample"
        lo, hi = self.ci95
        return (f"{self.name}: {self.found}/{self.sampled} {what} = {100 * self.rate:.2f} % "
                f"(95% Wilson CI {100 * lo:.2f}-{100 * hi:.2f} %; {self.candidates} "
                f"candidates)")

    def describe_quality(self, at: tuple[float, ...] = (0.001, 0.01)) -> str:
        """One line on :attr:`found_quality`: its median and how many found cells have a
        witness at least ``at`` inside every constraint (normalised), and what share of
        the candidates that is."""
        v = np.asarray(self.found_quality, dtype=float)
        if len(v) == 0:
            return f"{self.name}: no cell found"
        parts = [f"{int((v >= t).sum())} with margin >= {t:g} "
                 f"({100 * float((v >= t).sum()) / max(self.candidates, 1):.2f} %)"
                 for t in at]
        return (f"{self.name}: least normalised margin of the {len(v)} found witnesses: "
                f"median {float(np.median(v)):.2g}; " + ", ".join(parts))


@dataclass
class FNReport:
    """Result of :func:`estimate_false_negatives` (or :func:`estimate_search_power`).

    Attributes:
        manipulation, observation: per-map estimates.
        samples, seed, restarts: the parameters used (samples per map).
        method: the search used, in words.
        seconds: wall time [s].
    """

    manipulation: FNMapResult
    observation: FNMapResult
    samples: int
    seed: int
    restarts: int
    method: str
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON dictionary (with rates and intervals)."""
        d = asdict(self)
        for k in ("manipulation", "observation"):
            r = getattr(self, k)
            d[k]["rate"] = None if not r.sampled else r.rate
            d[k]["ci95"] = list(r.ci95)
        return d


# ---------------------------------------------------------------- the exact checks


@dataclass(frozen=True)
class _Verdict:
    failed: tuple[str, ...]
    margins: dict[str, float]
    detail: str

    @property
    def ok(self) -> bool:
        return not self.failed


class _Checker:
    """The robot rebuilt from a map's texts, with Pinocchio-based checks of one witness.

    Everything here is independent of the builder: Pinocchio FK and limits, body boxes
    from Pinocchio's geometry placements, the public constraint functions.
    """

    def __init__(self, m: ReachMap, tol: float = 1e-9) -> None:
        self.map = m
        self.tol = float(tol)
        # at the map's target height: B on the target plane, the ground slab under the feet
        self.robot: RobotModel = robot_from_texts(m.urdf_text, m.toml_text,
                                                  where=f"map of {m.robot} (/robot/toml)",
                                                  target_height=float(m.target_height))
        cfg = self.robot.config
        model = self.robot.model
        self.model = model
        self.data = model.createData()
        names = list(m.joint_names)
        if len(names) != model.nq:
            raise MapFormatError(f"map has {len(names)} joints {names}, its own URDF's arm "
                                 f"has {model.nq}: {list(model.names[1:])}")
        idx = []
        for n in names:
            if not model.existJointName(n):
                raise MapFormatError(f"map joint {n!r} is not a joint of the map's own URDF "
                                     f"(joints: {', '.join(model.names[1:])})")
            j = model.joints[model.getJointId(n)]
            if j.nq != 1:
                raise MapFormatError(f"map joint {n!r} is not a 1-DoF joint")
            idx.append(j.idx_q)
        if sorted(idx) != list(range(model.nq)):
            raise MapFormatError("map joints do not cover the URDF's arm joints one to one")
        self.idx = np.asarray(idx, dtype=np.int64)
        self.lower = np.asarray(model.lowerPositionLimit, dtype=float)[self.idx]
        self.upper = np.asarray(model.upperPositionLimit, dtype=float)[self.idx]
        # the root above the target plane (z = 0 of B): body_height - target_height
        self.T_B_root = pin.SE3(np.eye(3), np.array(
            [0.0, 0.0, float(cfg.body_height) - float(m.target_height)]))
        self.fid_tool = self._frame(cfg.tool_frame)
        self.fid_cam = self._frame(cfg.camera_frame)
        a = np.asarray(cfg.tool_axis, dtype=float)
        self.tool_axis = a / np.linalg.norm(a)
        self.task = cfg.task
        self.cam = cfg.camera
        self.tol_rad = math.radians(self.task.pointing_tol_deg)
        self.box_T, self.box_half = self._boxes()
        # the occlusion test the map was built with (its boundary samples): a view hidden
        # by that test is not a valid witness, in the re-check and in the search alike
        build = m.config.get("build", {}) if isinstance(m.config, dict) else {}
        # nested under "obs" since 2026-12-21, flat before (BuildConfig.from_dict)
        obs = build.get("obs") if isinstance(build.get("obs"), dict) else build
        ring = obs.get("occlusion_ring", _BUILD_OCCLUSION_RING)
        if isinstance(ring, bool) or not isinstance(ring, int) or ring < 1:
            raise MapFormatError(f"config_json build.occlusion_ring must be an integer >= 1, "
                                 f"got {ring!r}")
        self.n_ring = ring
        self.q_pin = pin.neutral(model)

    def _frame(self, name: str) -> int:
        ids = [i for i, f in enumerate(self.model.frames) if f.name == name]
        if not ids:
            raise MapFormatError(f"frame {name!r} of the map's TOML is not in its URDF")
        return ids[-1]

    def _boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """Body-fixed collision shapes in B as boxes, from Pinocchio's geometry placements
        (other shapes than boxes by their bounding boxes,
        :func:`reachmap.model.robot.bounding_box`).

        Boxes whose top is at or below the ground the body stands on (a ground slab; z =
        -target_height in B) are left out: they cannot hide the targets.
        """
        from reachmap.model.robot import bounding_box

        geom = self.robot.geom
        gdata = pin.GeometryData(geom)
        pin.updateGeometryPlacements(self.model, self.data, geom, gdata,
                                     pin.neutral(self.model))
        ground = -float(self.map.target_height)  # z of the ground in B
        Ts, halves = [], []
        for g, o in enumerate(geom.geometryObjects):
            if o.parentJoint == 0:
                centre, half = bounding_box(o.geometry)
                T = (self.T_B_root * gdata.oMg[g]).homogeneous
                T[:3, 3] += T[:3, :3] @ centre
                if T[2, 3] + np.abs(T[2, :3]) @ half <= ground + 1e-9:
                    continue  # entirely below the ground (a ground slab): cannot occlude
                Ts.append(T)
                halves.append(half)
        if not Ts:
            return np.zeros((0, 4, 4)), np.zeros((0, 3))
        return np.array(Ts), np.array(halves)

    # -- kinematics

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool-tip and camera-optical poses in B, each (4, 4), for a map-order q (nq,)."""
        self.q_pin[self.idx] = q
        pin.framesForwardKinematics(self.model, self.data, self.q_pin)
        Tt = (self.T_B_root * self.data.oMf[self.fid_tool]).homogeneous
        Tc = (self.T_B_root * self.data.oMf[self.fid_cam]).homogeneous
        return Tt, Tc

    def camera_pose(self, q: np.ndarray) -> np.ndarray:
        """Camera optical frame in B, (4, 4)."""
        self.q_pin[self.idx] = q
        pin.framesForwardKinematics(self.model, self.data, self.q_pin)
        return (self.T_B_root * self.data.oMf[self.fid_cam]).homogeneous

    def collides(self, Q: np.ndarray) -> np.ndarray:
        """Collision flags (coal, via Pinocchio) of map-order configurations (n, nq).

        Not :meth:`RobotModel.collides`, but the same two coal settings, made here: with
        one ``GeometryData`` reused over many configurations, coal warm-starts GJK from
        the previous query (``enable_cached_gjk_guess``, on by default) and then misses
        some penetrations (torch cylinder against a leg box, found by this validator);
        and without contacts (``enable_contact``, off by default) its GJK-only answer
        missed deeper ones (up to 4.7 cm, found by the signed distances of
        :meth:`clearance`). Here the warm start is off and contacts are on; if coal
        cannot switch the warm start off, a fresh ``GeometryData`` is made per
        configuration.
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        out = np.zeros(len(Q), dtype=bool)
        geom = self.robot.geom
        if len(geom.collisionPairs) == 0:
            return out
        gdata = self._gdata()
        for n, q in enumerate(Q):
            self.q_pin[self.idx] = q
            g = gdata if gdata is not None else self._contacts(pin.GeometryData(geom))
            out[n] = pin.computeCollisions(self.model, self.data, geom, g, self.q_pin, True)
        return out

    def collides_margin(self, Q: np.ndarray) -> np.ndarray:
        """Whether each map-order configuration (n, nq) comes closer than the task's
        ``min_clearance`` to a collision: coal's collision query with that security
        margin on every pair, except pairs already closer at the reference configuration
        (:meth:`RobotModel.pair_margins`, the builder's rule), which keep the plain test.
        All False when ``min_clearance`` is 0."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        out = np.zeros(len(Q), dtype=bool)
        geom = self.robot.geom
        if self.robot.margin <= 0.0 or len(geom.collisionPairs) == 0:
            return out
        if getattr(self, "_gd_margin", None) is None:
            self._gd_margin = self._cold_gdata(self.robot.pair_margins())
        for n, q in enumerate(Q):
            self.q_pin[self.idx] = q
            out[n] = pin.computeCollisions(self.model, self.data, geom, self._gd_margin,
                                           self.q_pin, True)
        return out

    def clearance(self, Q: np.ndarray) -> np.ndarray:
        """Least signed distance [m] over the collision pairs (negative: penetration) of
        map-order configurations (n, nq): coal's distance query (GJK to convergence, EPA
        inside), a second opinion beside :meth:`collides`' collision query. 0 without
        collision pairs.

        Every query starts from coal's default GJK guess (no warm start from the previous
        configuration), so that the answer of a configuration does not depend on the
        ones before it (and worker processes give the serial loop's numbers).
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        out = np.zeros(len(Q))
        geom = self.robot.geom
        if len(geom.collisionPairs) == 0:
            return out
        if getattr(self, "_gd_dist", None) is None:
            self._gd_dist = _cold_distances(pin.GeometryData(geom))
        g = self._gd_dist
        for n, q in enumerate(Q):
            self.q_pin[self.idx] = q
            k = pin.computeDistances(self.model, self.data, geom, g, self.q_pin)
            out[n] = g.distanceResults[k].min_distance
        return out

    def hull_model(self) -> dict[str, Any]:
        """Build (once) the collision model with every mesh replaced by its convex hull
        (coal ``buildConvexHull``, qhull); returns what was built: ``meshes``,
        ``mesh_vertices``, ``hull_vertices`` (summed), ``hull_seconds``, ``failed``
        (names of meshes whose hull could not be built: kept as meshes)."""
        if getattr(self, "_hull", None) is not None:
            return self._hull["info"]
        import coal

        t0 = time.perf_counter()
        geom = self.robot.geom
        gh = geom.copy()
        hulled = np.zeros(len(gh.geometryObjects), dtype=bool)
        info: dict[str, Any] = {"meshes": 0, "mesh_vertices": 0, "hull_vertices": 0,
                                "failed": []}
        for g, o in enumerate(gh.geometryObjects):
            geo = o.geometry
            if not isinstance(geo, coal.BVHModelBase):
                continue
            info["meshes"] += 1
            info["mesh_vertices"] += int(geo.num_vertices)
            try:
                if getattr(geo, "convex", None) is None:
                    geo.buildConvexHull(False, "Qt")
                hull = geo.convex
                if hull is None or int(hull.num_points) < 4:
                    raise ValueError("degenerate hull")
            except Exception:  # noqa: BLE001 - qhull on a degenerate mesh: keep the mesh
                info["failed"].append(o.name)
                continue
            o.geometry = hull
            hulled[g] = True
            info["hull_vertices"] += int(hull.num_points)
        pairs = np.array([bool(hulled[cp.first] or hulled[cp.second])
                          for cp in gh.collisionPairs], dtype=bool)
        info["hull_seconds"] = time.perf_counter() - t0
        self._hull = {"geom": gh, "gd": _cold_distances(pin.GeometryData(gh)),
                      "gd_mesh": _cold_distances(pin.GeometryData(geom)),
                      "pairs": np.flatnonzero(pairs), "plain": np.flatnonzero(~pairs),
                      "info": info, "exact": 0}
        return info

    def clearance_hulls(self, Q: np.ndarray) -> np.ndarray:
        """:meth:`clearance` computed on the convex hulls first (:meth:`hull_model`): each
        mesh pair whose hull distance is within :data:`_HULL_MARGIN` of the least
        distance so far (in increasing hull distance) gets its mesh distance; the others
        cannot be the least (hull distance <= mesh distance). Same values as
        :meth:`clearance`, (n,) [m]; the number of exact pair queries is added to
        ``self._hull["exact"]``."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        out = np.zeros(len(Q))
        geom = self.robot.geom
        if len(geom.collisionPairs) == 0:
            return out
        self.hull_model()
        h = self._hull
        gh, gd, gdm, mp, plain = h["geom"], h["gd"], h["gd_mesh"], h["pairs"], h["plain"]
        if len(mp) == 0:
            return self.clearance(Q)
        res = gd.distanceResults
        is_mesh = h.setdefault("is_mesh", set(int(k) for k in mp))
        for n, q in enumerate(Q):
            self.q_pin[self.idx] = q
            k = pin.computeDistances(self.model, self.data, gh, gd, self.q_pin)
            if k not in is_mesh:  # the least of all hull-model pairs is a plain pair
                best = res[k].min_distance
            else:
                best = min((res[int(p)].min_distance for p in plain), default=math.inf)
            dh = np.array([res[int(p)].min_distance for p in mp])
            placed = False
            for o in np.argsort(dh, kind="stable"):
                if not dh[o] < best + _HULL_MARGIN:
                    break
                if not placed:
                    pin.updateGeometryPlacements(self.model, self.data, geom, gdm)
                    placed = True
                best = min(best, pin.computeDistance(geom, gdm, int(mp[o])).min_distance)
                h["exact"] += 1
            out[n] = best
        return out

    def measure(self, what: str, Q: np.ndarray, *more: np.ndarray, **kw: Any) -> Any:
        """The unit of work of the worker processes of :func:`recheck_witnesses`, on
        map-order configurations Q (n, nq): ``collides`` (bool (n,)), ``clearance``
        ([m], (n,)), ``clearance_hulls`` ((n, 2): the distance [m] and the number of mesh
        pairs computed exactly for it), ``epmc`` (``more``: targets (n, 2) [m]; a list
        of verdicts) or ``nsv`` (``more``: disc centres (n, 2) and radii (n,) [m];
        ``dense_ring`` keyword; a list of verdicts)."""
        if what == "epmc":
            return [self.check_epmc(q, xy) for q, xy in zip(Q, more[0], strict=True)]
        if what == "nsv":
            return self.check_nsv_batch(Q, more[0], more[1], **kw)
        if what == "collides":
            return self.collides(Q)
        if what == "collides_margin":
            return self.collides_margin(Q)
        if what == "clearance":
            return self.clearance(Q)
        if what == "clearance_hulls":
            self.hull_model()
            before = self._hull["exact"]
            counts = np.zeros(len(np.atleast_2d(Q)))
            out = np.zeros(len(counts))
            for n, q in enumerate(np.atleast_2d(Q)):
                c0 = self._hull["exact"]
                out[n] = self.clearance_hulls(q[None])[0]
                counts[n] = self._hull["exact"] - c0
            self._hull["exact"] = before + int(counts.sum())
            return np.column_stack([out, counts])
        raise ValueError(f"unknown measure {what!r}")

    def _gdata(self) -> pin.GeometryData | None:
        """A GeometryData without GJK warm start and with contacts, or None if coal
        cannot switch the warm start off."""
        if getattr(self, "_gd", False) is False:
            try:
                self._gd = self._cold_gdata()
            except AttributeError:  # pragma: no cover - other coal versions
                self._gd = None
        return self._gd

    def _cold_gdata(self, margins: np.ndarray | None = None) -> pin.GeometryData:
        """A GeometryData with contacts on and the GJK warm start off in every request,
        and, with ``margins`` (npairs,) [m], those security margins (0: none)."""
        import warnings

        gd = self._contacts(pin.GeometryData(self.robot.geom))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            for k, req in enumerate(gd.collisionRequests):
                req.enable_cached_gjk_guess = False
                if margins is not None and margins[k] > 0.0:
                    req.security_margin = float(margins[k])
        return gd

    @staticmethod
    def _contacts(gd: pin.GeometryData) -> pin.GeometryData:
        """``gd`` with contacts on in every collision request (changed in place)."""
        for req in gd.collisionRequests:
            req.enable_contact = True
        return gd

    # -- checks

    def _limits(self, q: np.ndarray, failed: list[str], margins: dict[str, float]) -> bool:
        if not np.all(np.isfinite(q)):
            failed.append("finite")
            return False
        jl = float(np.min(np.minimum(q - self.lower, self.upper - q)))
        margins["joint_limit"] = jl
        if jl < -self.tol:
            failed.append("joint_limits")
        return True

    def least_margin(self, q: np.ndarray, v: _Verdict, r: float | None = None) -> float:
        """The least of a verdict's margins at q (nq,), each divided by its scale: the
        joint limits by half the joint's range, and for EPMC (``r`` None) the band by half
        its width and the pointing by its tolerance, for NSV the coverage by r [m] and the
        area ratio by delta (the builder's quality, recomputed; >= 0 iff they hold)."""
        half = 0.5 * (self.upper - self.lower)
        ok = half > 0
        jl = float(np.min((np.minimum(q - self.lower, self.upper - q)[ok] / half[ok]),
                          initial=np.inf))
        g = v.margins
        if r is None:
            t = self.task
            return min(jl, g["distance_band"] / (0.5 * (t.eps_max - t.eps_min)),
                       g["pointing"] / t.pointing_tol_deg if t.pointing_tol_deg > 0 else 1.0)
        return min(jl, g["coverage"] / r, g["area_ratio"] / self.task.delta)

    def check_epmc(self, q: np.ndarray, target_xy: Sequence[float]) -> _Verdict:
        """EPMC at the MPOI (x, y, 0) [m] for a map-order configuration q (nq,)."""
        failed: list[str] = []
        margins: dict[str, float] = {}
        if not self._limits(q, failed, margins):
            return _Verdict(tuple(failed), margins, "non-finite joint value")
        Tt, _ = self.poses(q)
        axis = Tt[:3, :3] @ self.tool_axis
        target = np.array([target_xy[0], target_xy[1], 0.0])
        dist, ang = _epmc.epmc_margins(Tt[:3, 3], axis, target)
        band = min(dist - self.task.eps_min, self.task.eps_max - dist)
        margins["distance_band"] = band
        margins["pointing"] = math.degrees(self.tol_rad - ang)
        if band < -self.tol:
            failed.append("epmc_distance")
        if ang > self.tol_rad + self.tol:
            failed.append("epmc_pointing")
        detail = ""
        if failed:
            detail = (f"distance {dist:.6f} m (in [{self.task.eps_min}, {self.task.eps_max}]), "
                      f"angle {math.degrees(ang):.4f} deg (<= {self.task.pointing_tol_deg}), "
                      f"joint-limit margin {margins['joint_limit']:.2e} rad")
        return _Verdict(tuple(failed), margins, detail)

    def check_nsv(self, q: np.ndarray, center_xy: Sequence[float], r: float,
                  dense_ring: int = 0) -> _Verdict:
        """NSV plus the occlusion test for the TROI disc (x, y, r) [m] at q (nq,).

        With ``dense_ring`` > 0 the margins also carry ``occluded_dense`` (1.0 or 0.0):
        the occlusion test repeated with that many boundary samples (not a failure).
        """
        failed: list[str] = []
        margins: dict[str, float] = {}
        if not self._limits(q, failed, margins):
            return _Verdict(tuple(failed), margins, "non-finite joint value")
        T = self.camera_pose(q)
        c = np.array([float(center_xy[0]), float(center_xy[1])])
        inside, poly = _project_disc(T[None], c[None], np.array([r]), self.cam)
        return self.nsv_verdict(T, c, r, bool(inside[0]), float(poly[0]), failed, margins,
                                dense_ring)

    def check_nsv_batch(self, Q: np.ndarray, C: np.ndarray, R: np.ndarray,
                        dense_ring: int = 0) -> list[_Verdict]:
        """:meth:`check_nsv` of many witnesses: Q (n, nq), disc centres C (n, 2), radii R
        (n,) [m]; the projections of the disc boundaries are computed in one batch."""
        n = len(Q)
        if n == 0:
            return []
        pre: list[tuple[list[str], dict[str, float]]] = []
        T = np.tile(np.eye(4), (n, 1, 1))
        C = np.asarray(C, dtype=float).reshape(-1, 2)
        R = np.asarray(R, dtype=float)
        for k in range(n):
            failed: list[str] = []
            margins: dict[str, float] = {}
            if self._limits(Q[k], failed, margins):
                T[k] = self.camera_pose(Q[k])
            pre.append((failed, margins))
        inside, poly = _project_disc(T, C, R, self.cam)
        out = []
        for k in range(n):
            failed, margins = pre[k]
            if "finite" in failed:
                out.append(_Verdict(tuple(failed), margins, "non-finite joint value"))
            else:
                out.append(self.nsv_verdict(T[k], C[k], float(R[k]), bool(inside[k]),
                                            float(poly[k]), failed, margins, dense_ring))
        return out

    def nsv_verdict(self, T: np.ndarray, c: np.ndarray, r: float, poly_inside: bool,
                    poly_ratio: float, failed: list[str], margins: dict[str, float],
                    dense_ring: int = 0) -> _Verdict:
        """The NSV checks of a camera pose T (4, 4) for the disc (c (2,), r) [m].

        ``poly_inside``, ``poly_ratio``: the sampled projection of the disc boundary
        (:func:`_project_disc`), compared with the closed forms (``nsv_xcheck``).
        ``failed`` and ``margins`` carry the joint-limit results in and are extended.
        """
        cov = _nsv.coverage_margin(T, self.cam, c, r)
        ratio = _nsv.area_ratio(T, self.cam, c, r)
        delta = self.task.delta
        margins["coverage"] = cov
        margins["area_ratio"] = ratio - delta if math.isfinite(ratio) else -math.inf
        if not cov >= -self.tol:
            failed.append("nsv_coverage")
        if not (math.isfinite(ratio) and ratio >= delta * (1.0 - self.tol)):
            failed.append("nsv_area_ratio")
        rel = (abs(poly_ratio - ratio) / ratio if math.isfinite(ratio) and ratio > 0
               and math.isfinite(poly_ratio) else math.nan)
        if cov >= -self.tol:
            margins["xcheck_area_rel"] = rel
            if not poly_inside or not rel <= _XCHECK_AREA_RTOL:
                failed.append("nsv_xcheck")
        blocked = _occ.view_blocked(T[:3, 3], c, r, self.box_T, self.box_half,
                                    n_ring=self.n_ring)
        if blocked:
            failed.append("occlusion")
        if dense_ring > 0 and not blocked:
            margins["occluded_dense"] = float(_occ.view_blocked(
                T[:3, 3], c, r, self.box_T, self.box_half, n_ring=dense_ring))
        detail = ""
        if failed:
            detail = (f"coverage margin {cov:.3e} m (>= 0), area ratio {ratio:.5f} (>= "
                      f"{delta}), view blocked {blocked}, sampled boundary inside image "
                      f"{poly_inside}, polygon area ratio {poly_ratio:.5f}, joint-limit "
                      f"margin {margins.get('joint_limit', math.nan):.2e} rad")
        return _Verdict(tuple(failed), margins, detail)


def _cold_distances(gd: pin.GeometryData) -> pin.GeometryData:
    """``gd`` with every distance request starting from coal's default GJK guess (no warm
    start from the previous query), changed in place."""
    import warnings

    import coal

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        for req in gd.distanceRequests:
            try:
                req.enable_cached_gjk_guess = False
                req.gjk_initial_guess = coal.GJKInitialGuess.DefaultGuess
            except AttributeError:  # pragma: no cover - other coal versions
                pass
    return gd


def _project_disc(T: np.ndarray, C: np.ndarray, r: np.ndarray,
                  cam: Any) -> tuple[np.ndarray, np.ndarray]:
    """Project 128 boundary points of each disc through the pinhole camera.

    Independent of the closed forms of :mod:`reachmap.constraints.nsv` (a cross-check of both).

    Args:
        T: camera optical frames in B, (n, 4, 4).
        C: disc centres (x, y) on the ground [m], (n, 2).
        r: radii [m], (n,).
        cam: the camera intrinsics (CameraConfig).

    Returns:
        (inside (n,) bool: every point in front of the camera and within the image
        rectangle (1e-6 px slack); polygon (n,): area of the image polygon / (width
        height) [-], NaN when a point is behind the camera).
    """
    t = np.linspace(0.0, 2.0 * math.pi, _XCHECK_POINTS, endpoint=False)
    P = np.zeros((len(T), _XCHECK_POINTS, 3))
    P[:, :, 0] = C[:, :1] + r[:, None] * np.cos(t)
    P[:, :, 1] = C[:, 1:2] + r[:, None] * np.sin(t)
    pc = np.einsum("npk,nkj->npj", P - T[:, None, :3, 3], T[:, :3, :3])  # R^T (P - t)
    z = pc[:, :, 2]
    front = np.all(z > 0.0, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = cam.fx * pc[:, :, 0] / z + cam.cx
        v = cam.fy * pc[:, :, 1] / z + cam.cy
    inside = front & np.all((u >= -_XCHECK_PX) & (u <= cam.width + _XCHECK_PX)
                            & (v >= -_XCHECK_PX) & (v <= cam.height + _XCHECK_PX), axis=1)
    area = 0.5 * np.abs(np.sum(u * np.roll(v, -1, axis=1) - v * np.roll(u, -1, axis=1),
                               axis=1))
    poly = np.where(front, area / (cam.width * cam.height), np.nan)
    return inside, poly


# --------------------------------------------------------------- witness re-check


_WORKER: dict[str, Any] = {}


def _worker_measure(args: tuple[str, tuple[np.ndarray, ...], dict[str, Any]]) -> Any:
    what, arrays, kw = args
    return _WORKER["ck"].measure(what, *arrays, **kw)


def default_workers() -> int:
    """Worker processes for the collision and distance queries: the CPUs this process may
    run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class _Runner:
    """Runs :meth:`_Checker.measure` over chunks of configurations, in ``workers`` forked
    processes (each with a copy of the checker: Pinocchio's queries hold the GIL) or, with
    one worker, no ``fork`` or a small batch, in this process. Same numbers either way
    (every query is independent of the previous one)."""

    def __init__(self, ck: _Checker, workers: int) -> None:
        import multiprocessing as mp

        self.ck = ck
        self.workers = int(workers)
        self.pool = None
        self.ctx = (mp.get_context("fork") if "fork" in mp.get_all_start_methods()
                    else None)

    def run(self, what: str, arrays: np.ndarray | tuple[np.ndarray, ...], phase: str,
            progress: ProgressFn | None, **kw: Any) -> Any:
        """``ck.measure(what, *arrays, **kw)`` in chunks along the first axis of the arrays
        (each of length n), reporting ``progress(phase, done, n)``: an array, or a list
        of verdicts for ``epmc`` / ``nsv``."""
        arrays = arrays if isinstance(arrays, tuple) else (arrays,)
        n = len(arrays[0])
        if progress is not None:
            progress(phase, 0, n)
        if n == 0:
            out0 = self.ck.measure(what, *arrays, **kw)
            if progress is not None:
                progress(phase, 0, 0)
            return out0
        par = self.workers > 1 and self.ctx is not None and n >= 2 * self.workers
        size = max(1, min(1024, -(-n // (max(self.workers, 1) * 16))))
        jobs = [(what, tuple(a[s:s + size] for a in arrays), kw) for s in range(0, n, size)]
        if par:
            if self.pool is None:
                _WORKER["ck"] = self.ck
                self.pool = self.ctx.Pool(self.workers)
            results = self.pool.imap(_worker_measure, jobs)
        else:
            results = (self.ck.measure(w, *a, **k) for w, a, k in jobs)
        out: list[Any] = []
        done = 0
        for r in results:
            out.append(r)
            done += len(r)
            if progress is not None:
                progress(phase, done, n)
        if isinstance(out[0], list):
            return [v for part in out for v in part]
        return np.concatenate(out)

    def map(self, fn: Callable[[Any], Any], jobs: list, phase: str,
            progress: ProgressFn | None) -> list:
        """``[fn(j) for j in jobs]`` (``fn`` module-level, reading the checker from
        ``_WORKER["ck"]``), one job at a time per worker, in order, with progress."""
        n = len(jobs)
        if progress is not None:
            progress(phase, 0, n)
        _WORKER["ck"] = self.ck
        if self.workers > 1 and self.ctx is not None and n >= 2:
            if self.pool is None:
                self.pool = self.ctx.Pool(self.workers)
            results = self.pool.imap(fn, jobs)
        else:
            results = (fn(j) for j in jobs)
        out = []
        for r in results:
            out.append(r)
            if progress is not None:
                progress(phase, len(out), n)
        return out

    def close(self) -> None:
        """Stop the worker processes."""
        if self.pool is not None:
            self.pool.close()
            self.pool.join()
            self.pool = None
        _WORKER.pop("ck", None)


def _distance_count(samples: Any) -> int | None:
    """``distance_samples`` checked: None (all) or an integer >= 0."""
    if samples is None or samples == "all":
        return None
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 0:
        raise InputError(f"distance_samples must be an integer >= 0 or 'all', got "
                         f"{samples!r}")
    return int(samples)


def _update_worst(stats: MapWitnessStats, margins: dict[str, float], cell: tuple[int, ...],
                  larger_is_worse: tuple[str, ...] = ("xcheck_area_rel",)) -> None:
    for k, v in margins.items():
        if k == "occluded_dense" or not math.isfinite(v):
            continue
        cur = stats.worst.get(k)
        worse = (v > cur["value"]) if (cur is not None and k in larger_is_worse) else (
            cur is not None and v < cur["value"])
        if cur is None or worse:
            stats.worst[k] = {"value": float(v), "cell": list(cell)}


def _record(stats: MapWitnessStats, name: str, cell: tuple[int, ...], target: tuple,
            v: _Verdict) -> None:
    stats.checked += 1
    if v.ok:
        stats.passed += 1
        return
    for c in v.failed:
        stats.failed_by_check[c] = stats.failed_by_check.get(c, 0) + 1
    if len(stats.failures) < _MAX_DETAILS:
        stats.failures.append(WitnessFailure(name, cell, target, v.failed, v.detail))


def recheck_witnesses(m: ReachMap, *, tol: float = 1e-9, dense_ring: int = 0,
                      collisions: bool | None = None, distance_samples: int | None = None,
                      seed: int = 0, hulls: bool = True, workers: int | None = None,
                      progress: ProgressFn | None = None) -> WitnessReport:
    """Re-check every stored witness of both maps with Pinocchio FK (see module docstring).

    Args:
        m: the map (loaded with :func:`reachmap.io.hdf5.load_map` or built in memory).
        tol: floating-point slack of the checks [m, rad, relative area] (not physical).
        dense_ring: boundary samples of the extra, non-failing dense occlusion test
            (0: skip it); see :attr:`MapWitnessStats.occluded_dense`.
        collisions: re-check collisions; ``None`` (default) means "when the map says
            ``collision_checked``" (a map built without collision checking makes no
            collision claim).
        distance_samples: witnesses per map whose coal signed distance is measured (the
            second opinion on collisions, the clearance distribution and the
            ``min_clearance`` check), drawn at random; None or ``"all"`` (default): every
            witness; 0: none. Every witness gets the collision query regardless.
        seed: seed of that sample.
        hulls: measure the signed distance on the convex hulls of the meshes first (see
            the module docstring: same values, far fewer mesh queries).
        workers: processes for the collision and distance queries (default: the CPUs
            available, :func:`default_workers`; 1: this process only).
        progress: ``progress(phase, done, total)``, called as the work of each phase
            advances (phases: ``"R_m constraints"``, ``"R_o constraints"``,
            ``"R_m collisions"``, ``"R_o collisions"``, ``"R_m distances"``,
            ``"R_o distances"``).

    Returns:
        A :class:`WitnessReport`; ``report.ok`` is False when any witness fails.

    Raises:
        ReachmapError: the map's texts do not define a usable robot, or its joints do not
            match the URDF (then no witness can be checked).
    """
    n_dist = _distance_count(distance_samples)
    n_workers = default_workers() if workers is None else int(workers)
    if n_workers < 1:
        raise InputError(f"workers must be >= 1, got {workers!r}")
    t0 = time.perf_counter()
    ck = _Checker(m, tol)
    prov = _provenance(m, ck)
    do_coll = m.collision_checked if collisions is None else bool(collisions)
    mm, om = m.manipulation, m.observation
    sm, so = MapWitnessStats("R_m"), MapWitnessStats("R_o")
    verdicts: dict[tuple[str, tuple[int, ...]], _Verdict] = {}

    def tick(phase: str, done: int, total: int) -> None:
        if progress is not None:
            progress(phase, done, total)

    min_clear = float(getattr(ck.task, "min_clearance", 0.0) or 0.0)
    dist_info: dict[str, Any] = {"samples": n_dist, "seed": int(seed), "hulls": bool(hulls),
                                 "workers": n_workers, "exact_pairs": 0, "seconds": 0.0,
                                 "min_clearance": min_clear}
    if do_coll:
        import coal

        dist_info["meshes"] = sum(isinstance(o.geometry, coal.BVHModelBase)
                                  for o in ck.robot.geom.geometryObjects)
        if hulls:  # before the worker processes start: they inherit the hulls
            dist_info.update({k: v for k, v in ck.hull_model().items()})
    runner = _Runner(ck, n_workers)
    try:
        cells_m = [tuple(int(v) for v in c) for c in np.argwhere(mm.feasible)]
        ci = np.array(cells_m, dtype=np.int64).reshape(-1, 2)
        XY = np.column_stack([mm.x[ci[:, 0]], mm.y[ci[:, 1]]])
        vs = runner.run("epmc", (mm.q[ci[:, 0], ci[:, 1]], XY), "R_m constraints", progress)
        for cell, v in zip(cells_m, vs, strict=True):
            verdicts[("R_m", cell)] = v
        cells_o = [tuple(int(v) for v in c) for c in np.argwhere(om.feasible)]
        co = np.array(cells_o, dtype=np.int64).reshape(-1, 3)
        C = np.column_stack([om.x[co[:, 1]], om.y[co[:, 2]]])
        vs = runner.run("nsv", (om.q[co[:, 0], co[:, 1], co[:, 2]], C, om.r[co[:, 0]]),
                        "R_o constraints", progress, dense_ring=int(dense_ring))
        for cell, v in zip(cells_o, vs, strict=True):
            if v.margins.get("occluded_dense", 0.0) > 0.5:
                so.occluded_dense += 1
            verdicts[("R_o", cell)] = v
        if do_coll:
            rng = np.random.default_rng(seed)
            plan = []
            for name, cells, q in (("R_m", cells_m, mm.q), ("R_o", cells_o, om.q)):
                Q = np.array([q[c] for c in cells]).reshape(len(cells), len(ck.idx))
                fin = np.flatnonzero(np.all(np.isfinite(Q), axis=1))
                take = fin if n_dist is None or n_dist >= len(fin) else np.sort(
                    rng.choice(fin, size=n_dist, replace=False))
                plan.append((name, cells, q, Q, fin, take))
            for name, cells, q, Q, fin, take in plan:
                col = np.zeros(len(cells), dtype=bool)
                col[fin] = runner.run("collides", Q[fin], f"{name} collisions", progress)
                near = np.zeros(len(cells), dtype=bool)
                if min_clear > 0:  # every witness, not only the measured ones
                    near[fin] = runner.run("collides_margin", Q[fin],
                                           f"{name} min_clearance", progress)
                stats = sm if name == "R_m" else so
                stats.distance_candidates = len(fin)
                stats.distance_measured = len(take)
                dist = np.full(len(cells), np.nan)
                t = time.perf_counter()
                if hulls:
                    r = runner.run("clearance_hulls", Q[take], f"{name} distances", progress)
                    dist[take] = r[:, 0]
                    dist_info["exact_pairs"] += int(r[:, 1].sum())
                else:
                    dist[take] = runner.run("clearance", Q[take], f"{name} distances",
                                            progress)
                dist_info["seconds"] += time.perf_counter() - t
                stats.clearance = clearance_summary(dist[take])
                for c, hit, d, close in zip(cells, col, dist, near, strict=True):
                    v = verdicts[(name, c)]
                    measured = bool(np.isfinite(d))
                    if measured:
                        v.margins["clearance"] = float(d)
                    low = bool(close) and not hit
                    stats.below_min_clearance += int(low)
                    pen = measured and d < -_PENETRATION_TOL
                    if not (hit or pen or low):
                        continue
                    added: tuple[str, ...] = ()
                    notes = []
                    if hit or pen:
                        qp = ck.q_pin.copy()
                        qp[ck.idx] = q[c]
                        pairs = ck.robot.colliding_pairs(qp)[:2]
                        notes.append(("in collision (coal)" if hit else
                                      f"penetration {-d * 1e3:.3g} mm (coal distance)")
                                     + ": " + (", ".join("/".join(p) for p in pairs) or "?"))
                        added += ("collision",)
                    if low:
                        notes.append((f"clearance {d * 1e3:.3g} mm" if measured else
                                      "closer") + f" than min_clearance {min_clear * 1e3:.3g} "
                                     "mm (coal security margin)")
                        added += ("min_clearance",)
                    what = "; ".join(notes)
                    verdicts[(name, c)] = _Verdict(v.failed + added, v.margins,
                                                   f"{v.detail}, {what}" if v.detail else what)
    finally:
        runner.close()

    for (name, cell), v in verdicts.items():
        stats = sm if name == "R_m" else so
        if name == "R_m":
            target: tuple = (float(mm.x[cell[0]]), float(mm.y[cell[1]]))
        else:
            target = (float(om.x[cell[1]]), float(om.y[cell[2]]), float(om.r[cell[0]]))
        _record(stats, name, cell, target, v)
        _update_worst(stats, v.margins, cell)
    for stats in (sm, so):
        if "pointing" in stats.worst:
            stats.worst["pointing"]["units"] = "deg"
    return WitnessReport(m.robot, m.robot_sha256, do_coll, sm, so, prov,
                         time.perf_counter() - t0, int(dense_ring), dist_info)


def _provenance(m: ReachMap, ck: _Checker) -> list[str]:
    """Consistency of what the map says about itself (each item fails the report)."""
    out = []
    digest = robot_sha256(m.urdf_text, m.toml_text)
    if digest != m.robot_sha256:
        out.append(f"robot_sha256 {m.robot_sha256[:12]}... is not the hash of the stored "
                   f"URDF + TOML ({digest[:12]}...)")
    bb = ck.robot.body_boxes
    if (bb.T.shape != ck.box_T.shape or not np.allclose(bb.T, ck.box_T, atol=1e-9)
            or not np.allclose(bb.half, ck.box_half, atol=1e-12)):
        out.append("the robot model's body boxes differ from Pinocchio's geometry placements")
    task = m.config.get("task") if isinstance(m.config, dict) else None
    if isinstance(task, dict):
        for k, v in asdict(ck.task).items():
            if k in task and task[k] != v:
                out.append(f"config_json task.{k} = {task[k]} differs from the stored TOML's "
                           f"{v}")
    return out


# --------------------------------------------------------------- independent search


_METHOD = ("scipy.optimize.least_squares (trf, bounds) on tip + d*w(theta, phi) - X with "
           "d in the distance band and w within the pointing cone (R_m); bounded "
           "Nelder-Mead maximising min(coverage/r, (ratio-delta)/delta) (R_o); Pinocchio "
           "FK; starts: half from feasible neighbours' witnesses perturbed by N(0, s^2), "
           "s in {0.03, 0.1, 0.3} rad, half uniform in the joint limits; acceptance by the "
           "exact checks of recheck_witnesses (limits, constraint, occlusion, collision)")


class _Found(Exception):
    def __init__(self, q: np.ndarray) -> None:
        super().__init__("found")
        self.q = q


class _Searcher:
    """Independent IK search for one cell, accepting only what the exact checks pass."""

    def __init__(self, ck: _Checker, collisions: bool, rng: np.random.Generator,
                 restarts: int, max_nfev: int = 60, max_fev_nm: int = 400) -> None:
        self.ck = ck
        self.collisions = collisions
        self.rng = rng
        self.restarts = restarts
        self.max_nfev = max_nfev
        self.max_fev_nm = max_fev_nm
        a = ck.tool_axis
        e = np.eye(3)[int(np.argmin(np.abs(a)))]
        b1 = np.cross(a, e)
        b1 /= np.linalg.norm(b1)
        self.b1, self.b2 = b1, np.cross(a, b1)
        self.evaluations = 0

    def _accept_epmc(self, q: np.ndarray, xy) -> bool:
        if not self.ck.check_epmc(q, xy).ok:
            return False
        return not (self.collisions and bool(self.ck.collides(q[None])[0]))

    def _accept_nsv(self, q: np.ndarray, xy, r: float) -> bool:
        if not self.ck.check_nsv(q, xy, r).ok:
            return False
        return not (self.collisions and bool(self.ck.collides(q[None])[0]))

    def starts(self, seeds: np.ndarray) -> list[np.ndarray]:
        """``restarts`` start configurations (nq,): perturbed seeds and uniform ones."""
        lo, hi = self.ck.lower, self.ck.upper
        out = []
        sig = (0.03, 0.1, 0.3)
        n_local = (self.restarts + 1) // 2 if len(seeds) else 0
        for s in range(n_local):
            base = seeds[int(self.rng.integers(len(seeds)))]
            out.append(np.clip(base + self.rng.normal(0.0, sig[s % 3], size=base.shape),
                               lo, hi))
        while len(out) < self.restarts:
            out.append(self.rng.uniform(lo, hi))
        return out

    # -- EPMC: least squares in (q, d, theta, phi)

    def search_epmc(self, xy, seeds: np.ndarray) -> np.ndarray | None:
        """A configuration satisfying every exact check for the MPOI (x, y, 0), or None."""
        ck = self.ck
        task = ck.task
        nq = len(ck.lower)
        target = np.array([xy[0], xy[1], 0.0])
        m_d = 1e-6
        lb = np.concatenate([ck.lower, [task.eps_min + m_d, 0.0, -4 * math.pi]])
        ub = np.concatenate([ck.upper, [task.eps_max - m_d, max(ck.tol_rad - 1e-6, 1e-9),
                                        4 * math.pi]])
        model, data, fid = ck.model, ck.data, ck.fid_tool
        R0 = ck.T_B_root.rotation
        a0, b1, b2 = ck.tool_axis, self.b1, self.b2

        def unpack(x):
            ck.q_pin[ck.idx] = x[:nq]
            return x[nq], x[nq + 1], x[nq + 2]

        def direction(R, th, ph):
            a, u, v = R @ a0, R @ b1, R @ b2
            w = math.cos(th) * a + math.sin(th) * (math.cos(ph) * u + math.sin(ph) * v)
            return a, u, v, w

        def fun(x):
            d, th, ph = unpack(x)
            self.evaluations += 1
            pin.framesForwardKinematics(model, data, ck.q_pin)
            M = ck.T_B_root * data.oMf[fid]
            _, _, _, w = direction(M.rotation, th, ph)
            return M.translation + d * w - target

        def jac(x):
            d, th, ph = unpack(x)
            J6 = pin.computeFrameJacobian(model, data, ck.q_pin, fid, pin.LOCAL_WORLD_ALIGNED)
            M = ck.T_B_root * data.oMf[fid]
            a, u, v, w = direction(M.rotation, th, ph)
            Jv = R0 @ J6[:3][:, ck.idx]
            Jw = R0 @ J6[3:][:, ck.idx]
            dw = d * w
            J = np.empty((3, nq + 3))
            J[:, :nq] = Jv + np.cross(Jw.T, dw).T  # d(R x)/dq_k = omega_k x (R x)
            J[:, nq] = w
            J[:, nq + 1] = d * (-math.sin(th) * a + math.cos(th) * (math.cos(ph) * u
                                                                     + math.sin(ph) * v))
            J[:, nq + 2] = d * math.sin(th) * (-math.sin(ph) * u + math.cos(ph) * v)
            return J

        for q0 in self.starts(seeds):
            x0 = np.concatenate([q0, [0.5 * (task.eps_min + task.eps_max), 0.5 * ck.tol_rad,
                                      self.rng.uniform(-math.pi, math.pi)]])
            x0 = np.clip(x0, lb, ub)
            try:
                res = least_squares(fun, x0, jac=jac, bounds=(lb, ub), method="trf",
                                    xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=self.max_nfev)
            except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - degenerate start
                continue
            if not np.all(np.isfinite(res.x)) or float(np.linalg.norm(res.fun)) > 1e-4:
                continue
            q = np.clip(res.x[:nq], ck.lower, ck.upper)
            if self._accept_epmc(q, xy):
                return q
        return None

    # -- NSV: bounded Nelder-Mead on the max-min margin

    def search_nsv(self, xy, r: float, seeds: np.ndarray) -> np.ndarray | None:
        """A configuration satisfying every exact check for the TROI (x, y, r), or None."""
        ck = self.ck
        cam, delta = ck.cam, ck.task.delta
        fx, fy, cx, cy = cam.fx, cam.fy, cam.cx, cam.cy
        W, H = float(cam.width), float(cam.height)
        xc, yc = float(xy[0]), float(xy[1])
        lo, hi = ck.lower, ck.upper
        margins = _nsv._nsv_margins  # the constraint's closed forms, not a solver

        def obj(q):
            self.evaluations += 1
            q = np.clip(q, lo, hi)
            T = ck.camera_pose(q)
            cov, ratio = margins(T, fx, fy, cx, cy, W, H, xc, yc, r)
            g1 = max(cov / r, -10.0)
            g2 = (ratio - delta) / delta if (math.isfinite(ratio) and ratio > 0) else -1.0
            g = min(g1, g2)
            if g >= 0.0:
                if self._accept_nsv(q, xy, r):
                    raise _Found(q)
                return 0.5  # NSV holds but the view is blocked or the arm collides
            return -g

        step = 0.15
        for q0 in self.starts(seeds):
            simplex = [q0]
            for k in range(len(q0)):
                e = q0.copy()
                e[k] = e[k] + step if e[k] + step <= hi[k] else e[k] - step
                simplex.append(e)
            try:
                minimize(obj, q0, method="Nelder-Mead", bounds=list(zip(lo, hi, strict=True)),
                         options={"initial_simplex": np.array(simplex),
                                  "maxfev": self.max_fev_nm, "xatol": 1e-5, "fatol": 1e-7})
            except _Found as f:
                return f.q
        return None


def _neighbour_seeds(feasible: np.ndarray, q: np.ndarray, i: int, j: int) -> list[np.ndarray]:
    nx, ny = feasible.shape
    out = []
    for di, dj in _NEIGHBOURS:
        a, b = i + di, j + dj
        if 0 <= a < nx and 0 <= b < ny and feasible[a, b]:
            out.append(q[a, b])
    return out


def _seeds_for(m: ReachMap, which: str, cell: tuple[int, ...]) -> np.ndarray:
    """Witnesses near a cell: same-layer 8-neighbours, then the cell and its neighbours in
    the adjacent R_o layers. (n, nq)."""
    if which == "R_m":
        mm = m.manipulation
        s = _neighbour_seeds(mm.feasible, mm.q, cell[0], cell[1])
    else:
        om = m.observation
        k, i, j = cell
        s = _neighbour_seeds(om.feasible[k], om.q[k], i, j)
        for kk in (k - 1, k + 1):
            if 0 <= kk < len(om.r):
                if om.feasible[kk, i, j]:
                    s.append(om.q[kk, i, j])
                s.extend(_neighbour_seeds(om.feasible[kk], om.q[kk], i, j))
    nq = m.manipulation.q.shape[-1]
    return np.array(s, dtype=float).reshape(-1, nq)


def _border(feasible: np.ndarray) -> np.ndarray:
    """Infeasible cells with a feasible 8-neighbour, bool of the same (nx, ny) shape."""
    f = np.pad(feasible.astype(bool), 1)
    nx, ny = feasible.shape
    nb = np.zeros((nx, ny), dtype=bool)
    for di, dj in _NEIGHBOURS:
        nb |= f[1 + di:1 + di + nx, 1 + dj:1 + dj + ny]
    return nb & ~feasible.astype(bool)


def _inner_border(feasible: np.ndarray) -> np.ndarray:
    """Feasible cells with an infeasible 8-neighbour (or on the grid edge)."""
    f = np.pad(feasible.astype(bool), 1)
    nx, ny = feasible.shape
    allf = np.ones((nx, ny), dtype=bool)
    for di, dj in _NEIGHBOURS:
        allf &= f[1 + di:1 + di + nx, 1 + dj:1 + dj + ny]
    return feasible.astype(bool) & ~allf


def _spread(rng: np.random.Generator, per_layer: list[np.ndarray], n: int) -> list[np.ndarray]:
    """Sample n cells over layers as evenly as the layers allow (without replacement)."""
    avail = [len(c) for c in per_layer]
    quota = [0] * len(per_layer)
    left = min(n, sum(avail))
    while left > 0:
        open_ = [k for k in range(len(avail)) if quota[k] < avail[k]]
        share = max(1, left // len(open_))
        for k in open_:
            take = min(share, avail[k] - quota[k], left)
            quota[k] += take
            left -= take
            if left == 0:
                break
    out = []
    for cells, qk in zip(per_layer, quota, strict=True):
        if qk:
            out.append(cells[rng.choice(len(cells), size=qk, replace=False)])
        else:
            out.append(cells[:0])
    return out


def _search_one(ck: _Checker, which: str, xy: tuple[float, float], r: float,
                seeds: np.ndarray, rng_seed: tuple[int, ...], collisions: bool,
                restarts: int) -> np.ndarray | None:
    """The independent search of one cell, with its own random stream ``rng_seed`` (so
    that the answer does not depend on the other cells or on the worker that runs it)."""
    srch = _Searcher(ck, collisions, np.random.default_rng(list(rng_seed)), restarts)
    if which == "R_m":
        return srch.search_epmc(xy, seeds)
    return srch.search_nsv(xy, r, seeds)


def _worker_search(args: tuple) -> np.ndarray | None:
    return _search_one(_WORKER["ck"], *args)


def _run_search(m: ReachMap, ck: _Checker, cells_m: np.ndarray, cells_o: np.ndarray,
                candidates: tuple[int, int], samples: int, seed: int, restarts: int,
                collisions: bool, stream: int, seeds_of=None,
                progress: ProgressFn | None = None, label: str = "search",
                workers: int | None = None) -> FNReport:
    """Search the given cells, each with the random stream (seed, stream, map, index),
    in ``workers`` processes (default :func:`default_workers`); the same answers for any
    number of workers."""
    t0 = time.perf_counter()
    seeds_of = seeds_of or (lambda which, cell: _seeds_for(m, which, cell))
    mm, om = m.manipulation, m.observation
    runner = _Runner(ck, default_workers() if workers is None else int(workers))
    try:
        rm = FNMapResult("R_m", candidates=candidates[0])
        t = time.perf_counter()
        cm = [(int(i), int(j)) for i, j in cells_m]
        jobs = [("R_m", (float(mm.x[i]), float(mm.y[j])), 0.0, seeds_of("R_m", (i, j)),
                 (int(seed), int(stream), 0, n), collisions, restarts)
                for n, (i, j) in enumerate(cm)]
        for cell, q in zip(cm, runner.map(_worker_search, jobs, f"{label} R_m", progress),
                           strict=True):
            rm.sampled += 1
            rm.sampled_cells.append(cell)
            if q is not None:
                rm.found += 1
                rm.found_cells.append(cell)
        rm.seconds = time.perf_counter() - t
        ro = FNMapResult("R_o", candidates=candidates[1])
        ro.per_layer = {f"{r:.3f}": [0, 0] for r in om.r}
        t = time.perf_counter()
        co = [(int(k), int(i), int(j)) for k, i, j in cells_o]
        jobs = [("R_o", (float(om.x[i]), float(om.y[j])), float(om.r[k]),
                 seeds_of("R_o", (k, i, j)), (int(seed), int(stream), 1, n), collisions,
                 restarts) for n, (k, i, j) in enumerate(co)]
        for cell, q in zip(co, runner.map(_worker_search, jobs, f"{label} R_o", progress),
                           strict=True):
            key = f"{om.r[cell[0]]:.3f}"
            ro.sampled += 1
            ro.sampled_cells.append(cell)
            ro.per_layer[key][0] += 1
            if q is not None:
                ro.found += 1
                ro.per_layer[key][1] += 1
                ro.found_cells.append(cell)
        ro.seconds = time.perf_counter() - t
    finally:
        runner.close()
    return FNReport(rm, ro, samples, seed, restarts, _METHOD, time.perf_counter() - t0)


def _check_counts(samples: int, restarts: int) -> None:
    for name, v, lo in (("samples", samples, 0), ("restarts", restarts, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise InputError(f"{name} must be an integer >= {lo}, got {v!r}")


def estimate_false_negatives(m: ReachMap, samples: int = 200, seed: int = 0,
                             restarts: int = 16, *, collisions: bool | None = None,
                             _checker: _Checker | None = None,
                             progress: ProgressFn | None = None,
                             workers: int | None = None) -> FNReport:
    """Estimate the false-negative rate of both maps by an independent IK search.

    Samples ``samples`` infeasible cells with a feasible 8-neighbour from each map (for
    R_o spread evenly over the radius layers) and searches each for a configuration that
    passes the same exact checks as :func:`recheck_witnesses` (joint limits, the
    constraint at the cell centre, occlusion for R_o, collisions when the map was built
    with them), with ``restarts`` starts per cell (see the module docstring). The rate
    of cells where one is found estimates how often the builder missed a feasible cell
    at the map's border, with a 95 % Wilson interval. It is a *lower* bound on the true
    rate: the search may miss solutions too (measure its power with
    :func:`estimate_search_power`).

    Args:
        m: the map.
        samples: cells per map (fewer when fewer candidates exist; 0 skips the search).
        seed: random seed of the cell sample and the starts.
        restarts: starts per cell (>= 1).
        collisions: check collisions (default: as the map's ``collision_checked``).
        progress: ``progress(phase, done, total)`` per searched cell (phases
            ``"false negatives R_m"``, ``"false negatives R_o"``).
        workers: processes searching cells (default: the CPUs available); every cell
            has its own random stream (seed, map, index in the sample), so the answer
            does not depend on this.

    Returns:
        :class:`FNReport`.
    """
    _check_counts(samples, restarts)
    ck = _checker or _Checker(m)
    rng = np.random.default_rng(seed)
    coll = m.collision_checked if collisions is None else bool(collisions)
    cm, co, candidates = border_sample(m, samples, rng)
    return _run_search(m, ck, cm, co, candidates, samples, seed, restarts, coll, 0,
                       progress=progress, label="false negatives", workers=workers)


def border_sample(m: ReachMap, samples: int, rng: np.random.Generator
                  ) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """The border cells :func:`estimate_false_negatives` searches: ``samples`` R_m cells
    (i, j) at random, (n, 2), then ``samples`` R_o cells (k, i, j) spread evenly over the
    radius layers, (n, 3), drawn in that order from ``rng``; and the numbers of border
    cells of R_m and of R_o (all layers) they were drawn from."""
    bm = np.argwhere(_border(m.manipulation.feasible))
    layers = [np.argwhere(_border(f)) for f in m.observation.feasible]
    cm = bm[rng.choice(len(bm), size=min(samples, len(bm)), replace=False)]
    picked = _spread(rng, layers, samples)
    co = np.concatenate([np.column_stack([np.full(len(c), k), c])
                         for k, c in enumerate(picked)]).astype(np.int64) if picked else (
        np.zeros((0, 3), np.int64))
    return cm, co, (len(bm), sum(len(c) for c in layers))


def cross_check_border(m: ReachMap, other: ReachMap, *, collisions: bool | None = None,
                       _checker: _Checker | None = None) -> FNReport:
    """Count the border cells of ``m`` that another build of the same robot solved.

    Every infeasible cell of ``m`` with a feasible 8-neighbour (the whole border, not a
    sample) where ``other`` is feasible at the same cell centre (and, for R_o, the same
    radius) has ``other``'s witness re-checked at that centre with the exact checks of
    :func:`recheck_witnesses`, run on the robot rebuilt from ``m``'s own texts; the cells
    where it passes are false negatives of ``m``. Another build (another seed, a stronger
    configuration) reaches the border along other paths and other IK branches, so this
    finds misses that the restart search of :func:`estimate_false_negatives` seldom does.
    It is a lower bound on ``m``'s false negatives.

    Raises:
        MapFormatError: the maps are of different robots, resolutions or radii.
    """
    if other.robot_sha256 != m.robot_sha256:
        raise MapFormatError(f"the maps are of different robots ({m.robot} "
                             f"{m.robot_sha256[:12]}..., {other.robot} "
                             f"{other.robot_sha256[:12]}...)")
    if list(other.joint_names) != list(m.joint_names):
        raise MapFormatError("the maps have different joints")
    t0 = time.perf_counter()
    ck = _checker or _Checker(m)
    coll = m.collision_checked if collisions is None else bool(collisions)
    mm, om, pm, po = m.manipulation, m.observation, other.manipulation, other.observation
    res = float(mm.x[1] - mm.x[0])
    for a, b in ((mm.x, pm.x), (mm.y, pm.y), (om.x, po.x), (om.y, po.y)):
        if len(a) < 2 or len(b) < 2 or abs((b[1] - b[0]) - res) > 1e-9:
            raise MapFormatError("the maps have different grid resolutions")
    kr = [int(np.argmin(np.abs(po.r - r))) if np.min(np.abs(po.r - r)) <= 1e-6 else -1
          for r in om.r]

    def census(name: str, feas: np.ndarray, x: np.ndarray, y: np.ndarray, ofeas: np.ndarray,
               oq: np.ndarray, ox: np.ndarray, oy: np.ndarray, check,
               r: float | None = None) -> FNMapResult:
        out = FNMapResult(name)
        ii, jj = grid_index(x, ox), grid_index(y, oy)
        ring = _border(feas)
        out.candidates = out.sampled = int(ring.sum())
        # the other build's feasibility on this grid (False where its grid has no cell)
        theirs = np.zeros_like(feas)
        ki, kj = np.nonzero(ii >= 0)[0], np.nonzero(jj >= 0)[0]
        theirs[np.ix_(ki, kj)] = ofeas[np.ix_(ii[ki], jj[kj])]
        for i, j in np.argwhere(~feas & theirs):  # row-major: the ring's cells in order
            q = oq[ii[i], jj[j]]
            v = check(q, (x[i], y[j]))
            if not v.ok or (coll and bool(ck.collides(q[None])[0])):
                continue
            if ring[i, j]:
                out.found += 1
                out.found_cells.append((int(i), int(j)))
                out.found_quality.append(ck.least_margin(q, v, r))
            else:  # off the ring
                out.beyond += 1
        return out

    rm = census("R_m", mm.feasible.astype(bool), mm.x, mm.y, pm.feasible.astype(bool), pm.q,
                pm.x, pm.y, ck.check_epmc)
    ro = FNMapResult("R_o")
    for k, r in enumerate(om.r):
        if kr[k] < 0:
            raise MapFormatError(f"radius {r:.3f} m of the first map is not in the other")
        lay = census("R_o", om.feasible[k].astype(bool), om.x, om.y,
                     po.feasible[kr[k]].astype(bool), po.q[kr[k]], po.x, po.y,
                     lambda q, xy, r=float(r): ck.check_nsv(q, xy, r), float(r))
        ro.candidates += lay.candidates
        ro.sampled += lay.sampled
        ro.found += lay.found
        ro.found_cells += [(k, i, j) for i, j in lay.found_cells]
        ro.found_quality += lay.found_quality
        ro.beyond += lay.beyond
        ro.per_layer[f"{r:.3f}"] = [lay.sampled, lay.found]
    dt = time.perf_counter() - t0
    rm.seconds = ro.seconds = dt
    return FNReport(rm, ro, samples=0, seed=0, restarts=0,
                    method="witnesses of another build re-checked on the whole border",
                    seconds=dt)


def estimate_search_power(m: ReachMap, samples: int = 100, seed: int = 0,
                          restarts: int = 16, *, collisions: bool | None = None,
                          _checker: _Checker | None = None,
                          progress: ProgressFn | None = None,
                          workers: int | None = None) -> FNReport:
    """Measure how often the independent search recovers *known* feasible border cells.

    Samples feasible cells with an infeasible 8-neighbour (the cells most like the false
    negatives the estimator looks for), hides each one's own witness (and, for R_o, the
    same cell's witnesses in the other layers) and runs the same search as
    :func:`estimate_false_negatives` from the neighbours. ``found / sampled`` is the
    search's sensitivity; a false-negative rate measured with a search of sensitivity s
    underestimates the true one by about a factor s.
    """
    _check_counts(samples, restarts)
    ck = _checker or _Checker(m)
    rng = np.random.default_rng(seed + 1_000_003)
    coll = m.collision_checked if collisions is None else bool(collisions)
    bm = np.argwhere(_inner_border(m.manipulation.feasible))
    layers = [np.argwhere(_inner_border(f)) for f in m.observation.feasible]
    cm = bm[rng.choice(len(bm), size=min(samples, len(bm)), replace=False)]
    picked = _spread(rng, layers, samples)
    co = np.concatenate([np.column_stack([np.full(len(c), k), c])
                         for k, c in enumerate(picked)]).astype(np.int64)
    om = m.observation

    def seeds_of(which: str, cell: tuple[int, ...]) -> np.ndarray:
        if which == "R_m":
            return _seeds_for(m, which, cell)  # neighbours only: the cell itself is skipped
        k, i, j = cell
        s = _neighbour_seeds(om.feasible[k], om.q[k], i, j)
        for kk in (k - 1, k + 1):
            if 0 <= kk < len(om.r):
                s.extend(_neighbour_seeds(om.feasible[kk], om.q[kk], i, j))
        return np.array(s, dtype=float).reshape(-1, om.q.shape[-1])

    return _run_search(m, ck, cm, co, (len(bm), sum(len(c) for c in layers)), samples, seed,
                       restarts, coll, 1, seeds_of=seeds_of, progress=progress,
                       label="search power", workers=workers)


def _cell_array(cells: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``cells`` as an (n, len(shape)) int64 array of indices inside ``shape``."""
    d = len(shape)
    try:
        a = np.asarray(cells, dtype=float)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name} must be a list of {d}-index cells, got {cells!r:.60}"
                         ) from err
    if a.size == 0:
        return np.zeros((0, d), np.int64)
    if a.ndim != 2 or a.shape[1] != d:
        raise InputError(f"{name} must be a list of {d}-index cells, got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
        raise InputError(f"{name} must hold integer grid indices")
    a = a.astype(np.int64)
    bad = np.any((a < 0) | (a >= np.array(shape)), axis=1)
    if bad.any():
        raise InputError(f"{name}: cell {tuple(int(v) for v in a[bad][0])} is outside the "
                         f"grid of shape {shape}")
    return a


def search_cells(m: ReachMap, cells_m: Sequence, cells_o: Sequence, restarts: int = 16,
                 seed: int = 0, *, collisions: bool | None = None,
                 _checker: _Checker | None = None, workers: int | None = None) -> FNReport:
    """Run the independent search of :func:`estimate_false_negatives` on given cells.

    Given the cells another build solved and ``m`` lacks
    (``cross_check_border(m, other).found_cells``: cells known to be feasible),
    ``found / sampled`` is the search's *sensitivity on the builder's real misses*: how
    much of the builder's false-negative rate a restart search of this size can see.
    Unlike :func:`estimate_search_power` (hidden cells with typical margins), these
    cells are the thin ones the builder missed. Each cell is seeded, as in the
    estimator, by the feasible neighbours of ``m``.

    Args:
        m: the map.
        cells_m: R_m cells (i, j), shape (n, 2).
        cells_o: R_o cells (k, i, j), shape (n, 3).
        restarts: starts per cell (>= 1).
        seed: random seed of the starts.

    Raises:
        InputError: a cell is not a grid index of ``m``, or ``restarts`` < 1.
    """
    _check_counts(1, restarts)
    cm = _cell_array(cells_m, m.manipulation.feasible.shape, "R_m cells")
    co = _cell_array(cells_o, m.observation.feasible.shape, "R_o cells")
    ck = _checker or _Checker(m)
    coll = m.collision_checked if collisions is None else bool(collisions)
    return _run_search(m, ck, cm, co, (len(cm), len(co)), max(len(cm), len(co)), seed,
                       restarts, coll, 2, workers=workers)


def find_witness(m: ReachMap, which: str, cell: Sequence[int], restarts: int = 16,
                 seed: int = 0, *, collisions: bool | None = None) -> np.ndarray | None:
    """Run the independent search on one cell; a valid configuration (nq,) or None.

    Args:
        m: the map (its feasible neighbours of ``cell`` seed half of the starts).
        which: ``"R_m"`` (cell (i, j)) or ``"R_o"`` (cell (k, i, j)).
        cell: grid indices.
    """
    _check_counts(1, restarts)
    ck = _Checker(m)
    coll = m.collision_checked if collisions is None else bool(collisions)
    srch = _Searcher(ck, coll, np.random.default_rng(seed), restarts)
    c = tuple(int(v) for v in cell)
    if which == "R_m":
        mm = m.manipulation
        return srch.search_epmc((mm.x[c[0]], mm.y[c[1]]), _seeds_for(m, which, c))
    if which == "R_o":
        om = m.observation
        return srch.search_nsv((om.x[c[1]], om.y[c[2]]), float(om.r[c[0]]),
                               _seeds_for(m, which, c))
    raise ValueError(f"which must be 'R_m' or 'R_o', got {which!r}")
