"""Joint planning of a field of TROIs: stance groups, shared views, visiting order.

The field planner (issue 23; definitions and their reasons in docs/field.md) plans *visits*.
A visit serves a **group** of TROIs from one observation stance k1 (a body pose in
R_o(T_i) of every member T_i: the arm takes one close-up per member, or one shared
close-up when the group's smallest enclosing disc is a map radius and its view passes the
single-TROI view test for every member). After the close-ups every member's MPOI is known:
the tool acts from k1 when all of them are in R_m(k1) (probability ``p = prod_i p_i(k1)``,
the MPOIs are independent draws of :class:`~reachmap.planning.MPOIModel`), otherwise the
body moves once to a stance x3 in the intersection of the members' R_m (planned for the
TROI centres, the eq. (14) proxy). Body motion is the only energy (eqs. 9-10).

Expected energy of a route (start, visits g_1..g_n, end), with the ends of visit g being
k1_g (probability p_g) or x3_g (1 - p_g)::

    E = c(start, k1_1) + sum_g (1 - p_g) [c_f(k1_g, x3_g) + (1 - p3_g)]
        + sum_(g -> h) [p_g c(k1_g, k1_h) + (1 - p_g) c(x3_g, k1_h)] + (last visit -> end)

(p3_g: the probability that x3_g reaches every member's MPOI; with 1 - p3_g one more
body move is counted; p3 = 1 for one TROI, whose run-time x3 is chosen for its MPOI.)

This is :class:`~reachmap.field.RouteProblem`'s cost of the order, so the order is an
asymmetric TSP (a VRP for several robots). A visit's best k1 depends on its neighbours, so
the planner alternates: order the visits (exact Held-Karp or OR-Tools), re-plan every visit
between its neighbours, rebuild the costs, re-order; it keeps the best evaluated plan.

Singleton visits are planned by :class:`~reachmap.planning.CapmPlanner` (the paper's
algorithm) between their neighbours; groups by an exhaustive search over a grid of k1
candidates (R_o cells x yaws) with a local refinement, the exact expected energy of every
candidate (the lower branch's x3 minimised over a grid of the intersection of R_m).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.optimize import minimize

from reachmap.errors import ConfigError, InfeasibleProblem, InputError
from reachmap.field._input import Field
from reachmap.field._kernels import _lower_branch
from reachmap.field._route import (
    RouteProblem,
    Routes,
    exact_fits,
    nearest_neighbour,
    ortools,
    route_cost,
    solve,
)
from reachmap.planning import CapmPlanner, CostModel, DecoupledPlanner, MPOIModel, SearchConfig
from reachmap.planning import _geometry as geo
from reachmap.planning.planners import Verifier, plan_layers
from reachmap.planning.regions import MapRegions, Regions, in_rm, in_ro, poses_from_points

ViewCheck = Callable[[np.ndarray, np.ndarray, float], bool]
"""``check(q (nq,), centre_in_B (2,), r) -> bool``: does the close-up taken with arm
configuration q see the disc (centre in B, radius r [m]) whole, unoccluded and large enough
(NSV, eq. 4)? :func:`reachmap.analysis.reach.view_checker` makes one from a map."""

ROUTE_METHODS = ("auto", "exact", "ortools", "nearest_neighbour")


@dataclass(frozen=True)
class FieldConfig:
    """Options of :class:`FieldPlanner` (units in brackets).

    Attributes:
        shared_stances: Form groups of TROIs served from one stance (False: every TROI is
            its own visit).
        shared_views: Try one close-up for a group whose smallest enclosing disc is within
            the map's radii (it needs a view check; False: one close-up per member). It
            changes the number of images; the energy only through the stance it may prefer
            (``shared_view_tol``).
        optimise_order: Order the visits by the routing solver (False: nearest neighbour).
        max_group: Most TROIs in one group [-].
        yaw_step_deg: Yaw grid of the group stance search [deg].
        stride: The group search keeps one R_o cell in ``stride x stride`` [cells].
        max_candidates: At most this many k1 candidates per group search [-].
        max_stances: At most this many x3 candidates per group search [-].
        max_probability_grids: Probability grids (one per TROI radius) the map regions
            keep during a field plan, at most [-] (1.7 MB each for the default map).
        refine_radius: Refinement around the best group k1 [m] (yaw +-yaw_step, 2 deg).
        rounds: Most order / re-plan alternations [-].
        round_tol: After the second round, stop when a round improved the best plan by
            less than this fraction [-].
        route_method: ``"auto"`` (exact when it fits, else OR-Tools), ``"exact"``,
            ``"ortools"`` or ``"nearest_neighbour"``.
        route_time_limit_s: OR-Tools' time limit per solve [s]; None: 0.1 + n/250 s for
            the first order (between group centres), 0.05 + n/500 s for each round's
            re-order, at most 1 s, for n visits.
        route_solutions: Stop OR-Tools after this many solutions instead of at the time
            limit (deterministic: the same plan on every run and machine); None: time.
        tie_tol: Values closer than this are ties [energy units].
        shared_view_tol: A group's stance may cost up to this much more expected energy
            when from it one close-up sees the whole group [energy units] (0: only the
            energy decides; the number of images is then what the best stance allows).
    """

    shared_stances: bool = True
    shared_views: bool = True
    optimise_order: bool = True
    max_group: int = 4
    yaw_step_deg: float = 15.0
    stride: int = 3
    max_candidates: int = 1500
    max_stances: int = 400
    max_probability_grids: int = 512
    refine_radius: float = 0.06
    rounds: int = 3
    round_tol: float = 5e-3
    route_method: str = "auto"
    route_time_limit_s: float | None = None
    route_solutions: int | None = None
    tie_tol: float = 1e-3
    shared_view_tol: float = 0.05

    def __post_init__(self) -> None:
        for k in ("max_group", "stride", "max_candidates", "max_stances", "rounds",
                  "max_probability_grids"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"field: {k} must be an integer >= 1, got {v!r}")
        for k in ("yaw_step_deg", "refine_radius", "tie_tol", "shared_view_tol", "round_tol"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0:
                raise ConfigError(f"field: {k} must be a finite number >= 0, got {v!r}")
        if not 0 < self.yaw_step_deg <= 180:
            raise ConfigError(f"field: yaw_step_deg must be in (0, 180], got "
                              f"{self.yaw_step_deg!r}")
        v = self.route_solutions
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise ConfigError(f"field: route_solutions must be an integer >= 1 or None, "
                              f"got {v!r}")
        if self.route_method not in ROUTE_METHODS:
            raise ConfigError(f"field: route_method {self.route_method!r} is not one of "
                              f"{', '.join(ROUTE_METHODS)}")
        t = self.route_time_limit_s
        if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float))
                              or not math.isfinite(t) or t <= 0):
            raise ConfigError(f"field: route_time_limit_s must be a number > 0 or None, "
                              f"got {t!r}")


@dataclass(frozen=True)
class Group:
    """TROIs served from one stance: ``members`` index the field's TROIs (file order)."""

    members: tuple[int, ...]
    disc: np.ndarray  # smallest enclosing disc (x, y, R) [m], shape (3,)


@dataclass(frozen=True)
class Visit:
    """The planned key states of one group (poses (x, y, yaw) in the world [m, m, rad]).

    Attributes:
        group: The group.
        k1: Observation stance, shape (3,).
        x3: Planned repositioning stance for the TROI centres (eq. 14 proxy), shape (3,).
        p: Probability that every member's MPOI is reachable from k1 [-].
        views: Members per close-up image (one tuple for a shared view).
        view_q: Arm configuration of each image (R_o witnesses) [rad], or None.
        energy: Expected energy of the visit between its planned neighbours [energy].
        p3: Probability that every member's MPOI is reachable from x3 [-] (1 for one
            TROI: its run-time x3 is chosen for its observed MPOI; for a group, with
            probability 1 - p3 one more body move is counted after x3).
    """

    group: Group
    k1: np.ndarray
    x3: np.ndarray
    p: float
    views: tuple[tuple[int, ...], ...]
    view_q: tuple[np.ndarray | None, ...]
    energy: float
    p3: float = 1.0


@dataclass(frozen=True)
class FieldPlan:
    """A planned field: groups, their visits, and each robot's order of visits.

    ``routes[r]`` holds robot r's group indices in visiting order; ``visits[g]`` the plan of
    group g. ``expected_energy`` is the total of ``route_energies`` (the route cost of the
    final plans, see the module docstring) [energy units].
    """

    field: Field
    starts: np.ndarray  # (k, 3)
    ends: np.ndarray  # (k, 3)
    groups: tuple[Group, ...]
    visits: tuple[Visit, ...]
    routes: tuple[tuple[int, ...], ...]
    route_energies: tuple[float, ...]
    expected_energy: float
    cost_model: CostModel
    mpoi_model: MPOIModel
    config: FieldConfig
    info: dict[str, Any] = field(default_factory=dict)
    baseline: dict[str, Any] | None = None

    def order(self, robot: int = 0) -> list[str]:
        """TROI ids of one robot in visiting order."""
        ids = self.field.ids
        return [ids[i] for g in self.routes[robot] for i in self.groups[g].members]

    def to_json_dict(self) -> dict[str, Any]:
        """The ``reachmap field plan --json`` contract (docs/field.md)."""
        ids = self.field.ids
        gid = [f"g{k + 1}" for k in range(len(self.groups))]

        def pose(x: np.ndarray) -> dict[str, float]:
            return {"x": float(x[0]), "y": float(x[1]), "yaw": float(x[2])}

        groups = []
        for k, (g, v) in enumerate(zip(self.groups, self.visits, strict=True)):
            shared = len(v.views) == 1 and len(g.members) > 1
            groups.append({"id": gid[k], "trois": [ids[i] for i in g.members],
                           "shared_view": shared,
                           "view_disc": ({"x": float(g.disc[0]), "y": float(g.disc[1]),
                                          "r": float(g.disc[2])} if shared else None),
                           "p": float(v.p)})
        routes = []
        for r, order in enumerate(self.routes):
            steps: list[dict[str, Any]] = []
            for g in order:
                v = self.visits[g]
                members = [ids[i] for i in v.group.members]
                steps.append({"kind": "move", "body": pose(v.k1), "trois": members, "p": 1.0,
                              "group": gid[g]})
                for view, q in zip(v.views, v.view_q, strict=True):
                    steps.append({"kind": "view", "body": pose(v.k1),
                                  "trois": [ids[i] for i in view], "p": 1.0, "group": gid[g],
                                  "q": None if q is None else [float(a) for a in q]})
                steps.append({"kind": "act", "body": pose(v.k1), "trois": members,
                              "p": float(v.p), "group": gid[g], "branch": "in_place"})
                steps.append({"kind": "act", "body": pose(v.x3), "trois": members,
                              "p": float(1.0 - v.p), "group": gid[g],
                              "branch": "repositioned"})
            routes.append({"robot": r, "start": pose(self.starts[r]), "end": pose(self.ends[r]),
                           "order": self.order(r), "groups": [gid[g] for g in order],
                           "expected_energy": float(self.route_energies[r]), "steps": steps})
        out: dict[str, Any] = {
            "expected_energy": float(self.expected_energy),
            "energy_unit": self.cost_model.energy_unit(),
            "cost_model": self.cost_model.to_dict(),
            "mpoi_model": self.mpoi_model.to_dict(),
            "robots": len(self.routes),
            "trois": [{"id": t.id, "x": t.x, "y": t.y, "r": t.r, "h": t.h}
                      for t in self.field.trois],
            "groups": groups,
            "routes": routes,
            "config": {k: getattr(self.config, k) for k in self.config.__dataclass_fields__},
            "info": self.info,
        }
        if self.baseline is not None:
            out["baseline"] = self.baseline
        return out


@dataclass(frozen=True)
class FieldRun:
    """One execution of a field plan for sampled (true) MPOIs.

    Attributes:
        energy: Realised energy per robot [energy units], shape (k,).
        body_moves: Body moves per robot [-], shape (k,).
        treated: Per TROI (field order): the tool reached its MPOI (verified) [-], (n,).
        path: Per robot the body poses visited, in order, each (m, 3).
        n_rejected: Stances the verifier rejected [-].
        replans: Visits re-planned from the actual pose [-].
    """

    energy: np.ndarray
    body_moves: np.ndarray
    treated: np.ndarray
    path: tuple[np.ndarray, ...]
    n_rejected: int
    replans: int

    @property
    def total_energy(self) -> float:
        return float(self.energy.sum())

    @property
    def success(self) -> bool:
        return bool(self.treated.all())


# ----------------------------------------------------------------- geometry helpers
def enclosing_disc(centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Smallest disc (x, y, R) [m] containing the discs (centres (n, 2), radii (n,)).

    Solved as the convex problem ``min R s.t. |c - c_i| + r_i <= R`` (SciPy's SLSQP on the
    smooth form ``(R - r_i)^2 >= |c - c_i|^2, R >= r_i``, from the centroid); the returned
    R is recomputed as ``max_i |c - c_i| + r_i``, so every disc is inside by construction
    (only the optimality is to the solver's tolerance, 1e-10 m).
    """
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    r = np.asarray(radii, dtype=float).reshape(-1)
    if len(c) == 1:
        return np.array([c[0, 0], c[0, 1], r[0]])

    def radius(xy: np.ndarray) -> float:
        return float(np.max(np.hypot(c[:, 0] - xy[0], c[:, 1] - xy[1]) + r))

    best = None
    # a disc of two members is exact in closed form; it also seeds the solver
    for i in range(len(c)):
        for j in range(i + 1, len(c)):
            d = float(np.hypot(*(c[j] - c[i])))
            if d + min(r[i], r[j]) <= max(r[i], r[j]):
                k = i if r[i] >= r[j] else j
                xy = c[k].copy()
            else:
                u = (c[j] - c[i]) / d
                a = c[i] - r[i] * u
                b = c[j] + r[j] * u
                xy = 0.5 * (a + b)
            v = radius(xy)
            if best is None or v < best[0]:
                best = (v, xy)
    assert best is not None
    if len(c) > 2:
        x0 = np.array([*best[1], best[0]])
        cons = [{"type": "ineq", "fun": lambda z, k=k: (z[2] - r[k]) ** 2
                 - (z[0] - c[k, 0]) ** 2 - (z[1] - c[k, 1]) ** 2} for k in range(len(c))]
        cons += [{"type": "ineq", "fun": lambda z, k=k: z[2] - r[k]} for k in range(len(c))]
        res = minimize(lambda z: z[2], x0, constraints=cons, method="SLSQP",
                       options={"ftol": 1e-12, "maxiter": 200})
        if np.all(np.isfinite(res.x)):
            v = radius(res.x[:2])
            if v < best[0]:
                best = (v, res.x[:2].copy())
    return np.array([best[1][0], best[1][1], best[0]])


def _to_body(pose: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """World points (m, 2) in the body frame of poses (n, 3): shape (n, m, 2)."""
    c, s = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
    dx = pts[None, :, 0] - pose[:, 0:1]
    dy = pts[None, :, 1] - pose[:, 1:2]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def _subset(pts: np.ndarray, cell: float, limit: int) -> np.ndarray:
    """One point per square of side ``cell`` (the first in array order), the side enlarged
    by 1.4 until at most ``limit`` remain; shape (m, 2)."""
    if len(pts) == 0:
        return pts
    lo = pts.min(axis=0)
    while True:
        key = np.floor((pts - lo) / cell).astype(np.int64)
        flat = key[:, 0] * (int(key[:, 1].max()) + 1) + key[:, 1]
        _, first = np.unique(flat, return_index=True)
        if len(first) <= limit:
            return pts[np.sort(first)]
        cell *= 1.4


def _first(values: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k smallest values, in increasing value (ties by index)."""
    if len(values) > k:
        idx = np.argpartition(values, k - 1)[:k]
        return idx[np.lexsort((idx, values[idx]))]
    return np.argsort(values, kind="stable")


def _yaw_grid(step_deg: float) -> np.ndarray:
    n = max(1, int(round(360.0 / step_deg)))
    return np.arange(n) * (2 * math.pi / n) - math.pi


# -------------------------------------------------------------------- the planner
class FieldPlanner:
    """Plan a field of TROIs jointly (groups, shared views and stances, visiting order).

    Typical use::

        planner = FieldPlanner(MapRegions(load_map("spot_z1.h5")))
        plan = planner.plan(read_field("weeds.csv"), start=(0, 0, 0), end=(10, 0, 0))
        run = planner.simulate(plan, np.random.default_rng(0))

    Args:
        regions: R_o and R_m of one target height (a map layer, or rings).
        cost: Energy model (eqs. 9-10).
        mpoi: MPOI model.
        config: Field options.
        search: The single-TROI planner's search options.
        view_check: The per-member view test of shared views (None: a map's own, built from
            the map's robot when a shared view is first tried; rings: no shared views).
    """

    def __init__(self, regions: Regions, cost: CostModel | None = None,
                 mpoi: MPOIModel | None = None, config: FieldConfig | None = None,
                 search: SearchConfig | None = None,
                 view_check: ViewCheck | None = None) -> None:
        self.regions = regions
        self.cost = cost if cost is not None else CostModel()
        self.mpoi = mpoi if mpoi is not None else MPOIModel()
        self.config = config if config is not None else FieldConfig()
        self.search = search if search is not None else SearchConfig()
        self.capm = CapmPlanner(regions, self.cost, self.mpoi, self.search)
        self._view_check = view_check
        self._view_check_tried = view_check is not None
        self._view_check_error = ""
        self._stance_cache: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}
        self._p_cache: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}
        self._field: Field | None = None
        self._sub_cache: dict[tuple, np.ndarray] = {}
        self._tree_cache: dict[tuple, tuple[np.ndarray, Any]] = {}

    # ---------------------------------------------------------------- input
    def _check_field(self, fld: Field) -> None:
        if not isinstance(fld, Field) or len(fld) == 0:
            raise InputError("field: a non-empty reachmap.field.Field is needed")
        h0 = float(getattr(getattr(self.regions, "map", None), "target_height", 0.0))
        for t in fld.trois:
            try:
                self.regions.check_radius(t.r)
            except InputError as err:
                raise InputError(f"TROI {t.id!r}: {err}") from None
            if abs(t.h - h0) > 0.01:
                raise InputError(f"TROI {t.id!r} is at target height {t.h:g} m; these "
                                 f"regions are for {h0:g} m (plan each height's TROIs on "
                                 f"its own map layer)")

    def _use(self, fld: Field) -> None:
        """Make ``fld`` the field of the caches (cleared when it is another field)."""
        self._check_field(fld)
        if self._field is not fld:
            self._stance_cache = {}
            self._p_cache = {}
            self._field = fld
        self._reserve(len(fld))

    def _view_status(self) -> str:
        """How shared views were decided (for ``FieldPlan.info``)."""
        if not self.config.shared_views:
            return "off"
        if self._view_check is not None:
            return "checked per member"
        if self._view_check_error:
            return f"off: no view check ({self._view_check_error})"
        return "off: no view check for these regions"

    def _reserve(self, n: int) -> None:
        if hasattr(self.regions, "reserve_probability_grids"):
            self.regions.reserve_probability_grids(min(n + 16,
                                                       self.config.max_probability_grids))

    def _poses(self, x: Any, k: int, what: str) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.shape == (3,):
            a = np.tile(a, (k, 1))
        if a.shape != (k, 3) or not np.all(np.isfinite(a)):
            raise InputError(f"{what}: one pose (x, y, yaw) or one per robot ({k}, 3), got "
                             f"shape {a.shape}")
        return a

    # --------------------------------------------------------------- groups
    def _troi(self, i: int) -> np.ndarray:
        assert self._field is not None
        t = self._field.trois[i]
        return np.array([t.x, t.y, t.r])

    def _serveable(self, i: int) -> np.ndarray:
        """The k1 candidates of TROI i; InfeasibleProblem (naming it) when R_o is empty."""
        try:
            return self._stances((i,))[0]
        except InfeasibleProblem as err:
            assert self._field is not None
            raise InfeasibleProblem(err.constraint, f"TROI {self._field.trois[i].id!r}: "
                                                f"{err}") from None

    def _sub(self, key: tuple, pts: Callable[[], np.ndarray], cell: float,
             limit: int) -> np.ndarray:
        """Cached :func:`_subset` of a region's points."""
        hit = self._sub_cache.get(key)
        if hit is None:
            hit = self._sub_cache[key] = _subset(pts(), cell, limit)
        return hit

    def _layer_key(self, r: float) -> Any:
        """What R_o depends on for a TROI radius r [m]: the map layer (rings: r itself)."""
        return self.regions.layer(r) if hasattr(self.regions, "layer") else r

    def _ro_tree(self, r: float) -> tuple[np.ndarray, Any]:
        """R_o points of radius r in B and their KD-tree (cached per layer)."""
        from scipy.spatial import cKDTree

        key = ("tree", self._layer_key(r))
        hit = self._tree_cache.get(key)
        if hit is None:
            pts, _ = self.regions.ro_points(r)
            hit = self._tree_cache[key] = (pts, cKDTree(pts))
        return hit

    def _stances(self, members: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """(k1 candidates (n, 3), x3 candidates (m, 3)) of a group on the yaw grid: poses
        in every member's R_o, and in every member centre's R_m."""
        hit = self._stance_cache.get(members)
        if hit is not None:
            return hit
        cfg, reg = self.config, self.regions
        yaws = _yaw_grid(cfg.yaw_step_deg)
        t0 = self._troi(members[0])
        cell = cfg.stride * reg.resolution
        lim = max(1, cfg.max_candidates // len(yaws) * 4)
        sub = self._sub(("ro", self._layer_key(float(t0[2]))),
                        lambda: reg.ro_points(float(t0[2]))[0], cell, lim)
        k1 = poses_from_points(t0[:2], sub, yaws)
        for i in members[1:]:
            k1 = k1[in_ro(reg, k1, self._troi(i))]
        subm = self._sub(("rm",), lambda: reg.rm_points()[0], cell, lim)
        x3 = poses_from_points(t0[:2], subm, yaws)
        for i in members[1:]:
            x3 = x3[in_rm(reg, x3, self._troi(i)[:2])]
        rng = np.random.default_rng(len(members))
        if len(k1) > cfg.max_candidates:  # a fixed, seeded thinning
            k1 = k1[np.sort(rng.choice(len(k1), cfg.max_candidates, replace=False))]
        if len(x3) > cfg.max_stances:
            x3 = x3[np.sort(rng.choice(len(x3), cfg.max_stances, replace=False))]
        out = (np.ascontiguousarray(k1), np.ascontiguousarray(x3))
        if len(members) == 1 and len(k1) == 0:
            raise InfeasibleProblem("R_o", "no body pose sees it whole")
        self._stance_cache[members] = out
        return out

    def _moves(self, members: tuple[int, ...]) -> float:
        """Expected body moves of a visit of ``members`` at its best stances [-]:
        ``1 + (1 - p) (1 + (1 - p3))`` with p, p3 the largest p_G over the k1 and x3
        candidates (p3 = 1 for one TROI)."""
        pk1, px3 = self._candidate_p(members)
        p = float(pk1.max()) if len(pk1) else 0.0
        p3 = 1.0 if len(members) == 1 else (float(px3.max()) if len(px3) else 0.0)
        return 1.0 + (1.0 - p) * (1.0 + (1.0 - p3))

    def make_groups(self) -> list[Group]:
        """Greedy grouping (single linkage by centre distance): a pair of groups merges when
        the merged group has at most ``max_group`` members, a k1 candidate in every
        member's R_o and an x3 candidate in every member centre's R_m, and when its visit
        takes no more expected body moves than the two visits (:meth:`_moves`)."""
        assert self._field is not None
        fld = self._field
        n = len(fld)
        c = np.array([[t.x, t.y] for t in fld.trois])
        r = np.array([t.r for t in fld.trois])
        groups = {i: (i,) for i in range(n)}
        owner = list(range(n))
        if not self.config.shared_stances or n == 1:
            return [Group(groups[i], enclosing_disc(c[[i]], r[[i]])) for i in range(n)]
        # two TROIs further apart than twice the largest R_o radius in B (over the layers
        # of the field's radii) cannot share a stance
        reach = 0.0
        for rk in np.unique(r):
            pts, _ = self.regions.ro_points(float(rk))
            reach = max(reach, 2.0 * float(np.hypot(pts[:, 0], pts[:, 1]).max()) + 1e-9)
        from scipy.spatial import cKDTree

        pairs = sorted(cKDTree(c).query_pairs(reach),
                       key=lambda ij: (float(np.hypot(*(c[ij[0]] - c[ij[1]]))), ij))
        for i, j in pairs:
            a, b = owner[i], owner[j]
            if a == b or len(groups[a]) + len(groups[b]) > self.config.max_group:
                continue
            merged = tuple(sorted(groups[a] + groups[b]))
            k1, x3 = self._stances(merged)
            if len(k1) == 0 or len(x3) == 0 \
                    or self._moves(merged) > self._moves(groups[a]) + self._moves(groups[b]):
                continue
            # keep the lower id as the group's key
            keep, drop = min(a, b), max(a, b)
            groups[keep] = merged
            del groups[drop]
            for m in merged:
                owner[m] = keep
        out = []
        for key in sorted(groups):
            m = groups[key]
            out.append(Group(m, enclosing_disc(c[list(m)], r[list(m)])))
        return out

    # --------------------------------------------------------------- visits
    def _views(self, g: Group, k1: np.ndarray) -> tuple[tuple[tuple[int, ...], ...],
                                                        tuple[np.ndarray | None, ...]]:
        """Close-ups of group g from k1: one shared view when it passes, else one each."""
        reg = self.regions
        singles = tuple((i,) for i in g.members)
        single_q = tuple(reg.ro_witness(k1, self._troi(i)) for i in g.members)
        if len(g.members) == 1 or not self.config.shared_views:
            return singles, single_q
        check = self._get_view_check()
        if check is None:
            return singles, single_q
        try:
            reg.check_radius(float(g.disc[2]))
        except InputError:
            return singles, single_q  # the enclosing disc is larger than the map's radii
        q = reg.ro_witness(k1, g.disc)
        if q is None:
            return singles, single_q
        c = np.array([self._troi(i)[:2] for i in g.members])
        cb = _to_body(k1[None, :], c)[0]
        for k, i in enumerate(g.members):
            if not check(q, cb[k], float(self._troi(i)[2])):
                return singles, single_q
        return (tuple(g.members),), (q,)

    def _get_view_check(self) -> ViewCheck | None:
        if not self._view_check_tried:
            self._view_check_tried = True
            m = getattr(self.regions, "map", None)
            if isinstance(self.regions, MapRegions) and m is not None and m.urdf_text:
                from reachmap.analysis.reach import view_checker

                try:
                    self._view_check = view_checker(m)
                except Exception as err:  # noqa: BLE001 - no robot: no shared views, stated
                    self._view_check = None
                    self._view_check_error = " ".join(str(err).split())[:200] \
                        or type(err).__name__
        return self._view_check

    def _group_p(self, members: tuple[int, ...], poses: np.ndarray) -> np.ndarray:
        """prod_i p_i(pose) for poses (n, 3), p_i by the regions' fast evaluator."""
        c = np.array([self._troi(i)[:2] for i in members])
        cb = _to_body(poses, c)
        p = np.ones(len(poses))
        for k, i in enumerate(members):
            p *= self.regions.p_at(np.ascontiguousarray(cb[:, k, :]), float(self._troi(i)[2]),
                                   self.mpoi)
        return p

    def _candidate_p(self, members: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """p_G over the group's k1 and x3 candidates (:meth:`_stances`), cached per field."""
        hit = self._p_cache.get(members)
        if hit is None:
            k1c, x3c = self._stances(members)
            hit = self._p_cache[members] = (self._group_p(members, k1c),
                                            self._group_p(members, x3c))
        return hit

    def group_probability(self, members: Sequence[int], poses: np.ndarray) -> np.ndarray:
        """P[every member's MPOI is reachable from the pose] = prod_i p_i, shape (n,), p_i
        by the reference numba evaluator (eq. 12), for poses (n, 3)."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        p = np.ones(len(poses))
        for i in members:
            p *= self.capm.probability(poses, self._troi(int(i)))
        return p

    def _expected(self, prev: list[tuple[np.ndarray, float]], k1: np.ndarray, p: np.ndarray,
                  x3c: np.ndarray, nxt: np.ndarray, p3: np.ndarray | None = None,
                  exhaustive: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Expected energy of k1 candidates (n, 3) and their best x3 index: the previous
        visit's end distribution ``prev``, the lower branch the minimum over the x3
        candidates (m, 3) (with one more move where x3 misses an MPOI, 1 - p3).

        Branch and bound: the lower branch is at least one move plus the direct distance
        to ``nxt`` (triangle inequality; half its square with the squared metric), so the
        candidates are evaluated in increasing bound until the bound exceeds the best by
        more than ``max(tie_tol, shared_view_tol)``; the others get +inf (their energy is
        above that). ``exhaustive``: evaluate every candidate (tests).
        """
        cm = self.cost
        c0 = sum(w * cm.cost(x, k1) for x, w in prev)
        cu = cm.cost(k1, nxt)
        leg2 = cm.cost(x3c, nxt)  # (m,)
        if p3 is not None:  # one more move when x3 does not reach every MPOI
            leg2 = leg2 + (1.0 - p3)
        if len(x3c) == 0:
            raise InfeasibleProblem("R_m", "no stance reaches every member's centre")
        k1 = np.ascontiguousarray(k1, dtype=np.float64)
        x3 = np.ascontiguousarray(x3c, dtype=np.float64)
        leg2 = np.ascontiguousarray(leg2, dtype=np.float64)
        n = len(k1)
        e = np.full(n, np.inf)
        arg = np.zeros(n, dtype=np.int64)
        if exhaustive:
            order = np.arange(n)
            lb = np.full(n, -np.inf)
        else:
            t = np.hypot(k1[:, 0] - nxt[0], k1[:, 1] - nxt[1])
            lb = c0 + p * cu + (1.0 - p) * (1.0 + cm.gamma * (t if cm.power == 1
                                                              else 0.5 * t * t))
            order = np.argsort(lb, kind="stable")
        margin = max(self.config.tie_tol, self.config.shared_view_tol) + 1e-12
        best, pos, chunk = math.inf, 0, 64
        while pos < n:
            idx = order[pos: pos + chunk]
            if lb[idx[0]] > best + margin:
                break
            cl, a = _lower_branch(np.ascontiguousarray(k1[idx]), x3, leg2, cm.power,
                                  float(cm.beta), float(cm.gamma))
            e[idx] = c0[idx] + p[idx] * cu[idx] + (1.0 - p[idx]) * cl
            arg[idx] = a
            best = min(best, float(e[idx].min()))
            pos += len(idx)
            chunk = min(2 * chunk, 1024)
        return e, arg

    def plan_visit(self, g: Group, prev: list[tuple[np.ndarray, float]],
                   nxt: np.ndarray) -> Visit:
        """Key states of group g between the previous visit's ends ``prev`` (list of
        (pose (3,), probability)) and the next stance ``nxt`` (3,)."""
        if len(g.members) == 1:
            i = g.members[0]
            x0 = max(prev, key=lambda pw: pw[1])[0]
            pl = self.capm.plan(x0, self._troi(i), nxt)
            k1, x3, p = pl.k1, pl.k3, float(pl.p)
            e = sum(w * float(self.cost.cost(x, k1)) for x, w in prev) + p * pl.cu \
                + (1 - p) * pl.cl
            views, vq = self._views(g, k1)
            return Visit(g, k1, x3, p, views, vq, float(e))
        k1c, x3c = self._stances(g.members)
        p, p3 = self._candidate_p(g.members)
        e, arg = self._expected(prev, k1c, p, x3c, nxt, p3)
        b = int(np.argmin(e))
        # refinement: every R_o cell of the first member near the best k1, finer yaws
        best_k1 = k1c[b]
        cfg, reg = self.config, self.regions
        t0 = self._troi(g.members[0])
        pts, tree = self._ro_tree(float(t0[2]))
        yl = best_k1[2] + np.radians(np.arange(-cfg.yaw_step_deg, cfg.yaw_step_deg + 1e-9, 2.0))
        cand = []
        for a in yl:
            # the R_o cells u with |X_b(u, a) - k1| <= refine_radius: |u - R(a)^T (c - k1)|
            ca, sa = math.cos(a), math.sin(a)
            dx, dy = t0[0] - best_k1[0], t0[1] - best_k1[1]
            u = np.array([ca * dx + sa * dy, -sa * dx + ca * dy])
            near = tree.query_ball_point(u, cfg.refine_radius)
            if near:
                xy = geo.body_positions(t0[:2], pts[np.sort(near)], float(a))
                cand.append(np.column_stack([xy, np.full(len(xy), a)]))
        kf = np.concatenate(cand) if cand else np.zeros((0, 3))
        for i in g.members[1:]:
            kf = kf[in_ro(reg, kf, self._troi(i))]
        if len(kf):
            pf = self._group_p(g.members, kf)
            ef, af = self._expected(prev, kf, pf, x3c, nxt, p3)
            bf = int(np.argmin(ef))
            if ef[bf] < e[b] - 1e-12:
                k1, j3, pk, ek = kf[bf], int(af[bf]), float(pf[bf]), float(ef[bf])
            else:
                k1, j3, pk, ek = best_k1, int(arg[b]), float(p[b]), float(e[b])
        else:
            k1, j3, pk, ek = best_k1, int(arg[b]), float(p[b]), float(e[b])
        x3 = x3c[j3]
        k1 = np.array([k1[0], k1[1], math.remainder(float(k1[2]), 2 * math.pi)])
        views, vq = self._views(g, k1)
        if len(views) > 1 and cfg.shared_views and cfg.shared_view_tol > 0:
            # the best stance whose one close-up may see the whole group, if it costs at
            # most shared_view_tol more (one image instead of several)
            alt = self._shared_view_stance(g, k1c, e)
            if alt is not None and e[alt] <= ek + cfg.shared_view_tol:
                ka = k1c[alt]
                va, qa = self._views(g, ka)
                if len(va) == 1:
                    return Visit(g, ka.copy(), np.array(x3c[arg[alt]], dtype=float),
                                 float(p[alt]), va, qa, float(e[alt]),
                                 float(p3[arg[alt]]))
        return Visit(g, k1, np.array(x3, dtype=float), pk, views, vq, ek, float(p3[j3]))

    def _shared_view_stance(self, g: Group, k1c: np.ndarray, e: np.ndarray) -> int | None:
        """Index of the cheapest candidate in R_o of the group's enclosing disc, or None
        (no such candidate, or the disc is larger than the map's radii)."""
        try:
            self.regions.check_radius(float(g.disc[2]))
        except InputError:
            return None
        inside = np.nonzero(in_ro(self.regions, k1c, g.disc))[0]
        return None if len(inside) == 0 else int(inside[np.argmin(e[inside])])

    # ---------------------------------------------------------------- routes
    def _problem(self, visits: Sequence[Visit], starts: np.ndarray,
                 ends: np.ndarray) -> RouteProblem:
        cm = self.cost
        k1 = np.array([v.k1 for v in visits])
        x3 = np.array([v.x3 for v in visits])
        p = np.array([v.p for v in visits])
        C = p[:, None] * cm.cost(k1[:, None, :], k1[None, :, :]) \
            + (1 - p[:, None]) * cm.cost(x3[:, None, :], k1[None, :, :])
        fs = cm.cost(starts[:, None, :], k1[None, :, :])
        te = p[None, :] * cm.cost(k1[None, :, :], ends[:, None, :]) \
            + (1 - p[None, :]) * cm.cost(x3[None, :, :], ends[:, None, :])
        p3 = np.array([v.p3 for v in visits])
        node = (1 - p) * (cm.cost(k1, x3, forced_move=True) + (1 - p3))
        # an idle robot still goes from its start to its end
        return RouteProblem(np.maximum(C, 0), np.maximum(fs, 0), np.maximum(te, 0), node,
                            cm.cost(starts, ends))

    def _proxy_problem(self, groups: Sequence[Group], starts: np.ndarray,
                       ends: np.ndarray) -> RouteProblem:
        """Costs between group centres (yaw 0): the first order, before any visit plan."""
        cm = self.cost
        c = np.array([[g.disc[0], g.disc[1], 0.0] for g in groups])
        s = starts.copy()
        e = ends.copy()
        s[:, 2] = e[:, 2] = 0.0
        return RouteProblem(cm.cost(c[:, None, :], c[None, :, :]), cm.cost(s[:, None, :], c),
                            cm.cost(c[None, :, :], e[:, None, :]), np.zeros(len(c)),
                            cm.cost(s, e))

    def _order(self, problem: RouteProblem, makespan: float | None,
               force: bool = False, first: bool = False) -> Routes:
        """The visiting order (``force``: optimise even when the config says not to;
        ``first``: the first order, between group centres, which decides most of the
        route: by default it gets twice the time of a round's re-order)."""
        cfg = self.config
        n = problem.C.shape[0]
        if (not cfg.optimise_order and not force) or cfg.route_method == "nearest_neighbour":
            return nearest_neighbour(problem)
        t = cfg.route_time_limit_s
        if t is None:
            t = min(1.0, (0.1 + n / 250.0) if first else (0.05 + n / 500.0))
        k = problem.from_start.shape[0]
        if cfg.route_solutions is not None and (
                cfg.route_method == "ortools"
                or (cfg.route_method == "auto" and not exact_fits(n, k))):
            return ortools(problem, time_limit_s=max(t, 60.0), makespan=makespan,
                           solution_limit=cfg.route_solutions)
        return solve(problem, cfg.route_method, time_limit_s=t, makespan=makespan)

    def _plan_routes(self, groups: Sequence[Group], orders: Sequence[Sequence[int]],
                     starts: np.ndarray, ends: np.ndarray,
                     previous: dict[int, Visit] | None) -> dict[int, Visit]:
        """Plan every visit along its route, each between its planned neighbours."""
        visits: dict[int, Visit] = {}
        for r, order in enumerate(orders):
            prev: list[tuple[np.ndarray, float]] = [(starts[r], 1.0)]
            for k, g in enumerate(order):
                if k + 1 < len(order):
                    h = order[k + 1]
                    if previous is not None and h in previous:
                        nxt = previous[h].k1
                    else:
                        d = groups[h].disc
                        nxt = np.array([d[0], d[1], math.atan2(d[1] - groups[g].disc[1],
                                                               d[0] - groups[g].disc[0])])
                else:
                    nxt = ends[r]
                v = self.plan_visit(groups[g], prev, nxt)
                visits[g] = v
                prev = [(v.k1, v.p), (v.x3, 1.0 - v.p)]
        return visits

    def plan(self, fld: Field, start: Any, end: Any, *, robots: int = 1,
             makespan: float | None = None, baseline: bool = True) -> FieldPlan:
        """Plan a field.

        Args:
            fld: The TROIs (one target height: these regions').
            start, end: One pose (x, y, yaw) [m, m, rad] shared by every robot (a depot),
                or one per robot, shape (robots, 3).
            robots: Number of identical robots K.
            makespan: Bound on any single robot's expected route energy [energy units].
            baseline: Also plan the paper's one-at-a-time CAPM in nearest-neighbour order
                (``FieldPlan.baseline``; several robots take turns in that order).

        Raises:
            InputError: a malformed field or pose, a radius outside the map's, another
                target height.
            InfeasibleProblem: a TROI no body pose can observe (named), or no route within
                the makespan.
        """
        if isinstance(robots, bool) or not isinstance(robots, int) or robots < 1:
            raise InputError(f"robots must be an integer >= 1, got {robots!r}")
        cfg = self.config
        if makespan is not None and (not cfg.optimise_order
                                     or cfg.route_method == "nearest_neighbour"):
            raise ConfigError("a makespan needs the optimised order (the nearest-neighbour "
                              "order ignores it): drop --makespan or --order "
                              "nearest_neighbour")
        if makespan is not None and not (math.isfinite(makespan) and makespan > 0):
            raise InputError(f"makespan must be a finite number > 0, got {makespan!r}")
        self._use(fld)
        starts = self._poses(start, robots, "start")
        ends = self._poses(end, robots, "end")
        t0 = time.perf_counter()
        for i in range(len(fld)):
            self._serveable(i)
        groups = self.make_groups()
        t_groups = time.perf_counter() - t0
        # the first order, between group centres: without the makespan (the bound applies
        # to the planned visits' energies, not to this proxy's)
        routes = self._order(self._proxy_problem(groups, starts, ends), None, first=True)
        orders = [list(o) for o in routes.orders]
        best: tuple | None = None
        prev_visits: dict[int, Visit] | None = None
        history: list[float] = []
        longest = math.inf
        method = routes.method

        def consider(total: float, orders: list[list[int]], vis: list[Visit],
                     costs: Sequence[float]) -> bool:
            """Keep (total, orders, visits, costs) if within the makespan and best so far."""
            nonlocal best, longest
            longest = min(longest, float(max(costs)))
            if makespan is not None and max(costs) > makespan * (1 + 1e-9):
                return False
            if best is None or total < best[0] - 1e-12:
                best = (total, [list(o) for o in orders], vis, tuple(float(c) for c in costs))
                return True
            return False

        for _round in range(cfg.rounds):
            before = best[0] if best is not None else math.inf
            visits = self._plan_routes(groups, orders, starts, ends, prev_visits)
            vis = [visits[g] for g in range(len(groups))]
            prob = self._problem(vis, starts, ends)
            costs = route_cost(prob, [tuple(o) for o in orders])
            total = float(sum(costs))
            history.append(total)
            improved = consider(total, orders, vis, costs)
            new_orders = orders
            if cfg.optimise_order:
                try:
                    new = self._order(prob, makespan)
                except InfeasibleProblem:
                    new = None  # no order of these visits fits: keep what was found
                if new is not None:
                    method = new.method
                    new_orders = [list(o) for o in new.orders]
                    # the new order with the same visits is a plan too (exact energy)
                    nc = route_cost(prob, [tuple(o) for o in new_orders])
                    improved |= consider(float(sum(nc)), new_orders, vis, nc)
            gain = (before - best[0]) / max(abs(best[0]), 1e-12) if best is not None \
                and math.isfinite(before) else math.inf
            if _round > 0 and (not improved or gain < cfg.round_tol):
                break  # the visits are planned between their neighbours; little moves
            orders, prev_visits = new_orders, visits
        if best is None:
            raise InfeasibleProblem(
                "makespan", f"makespan {makespan:.6g}: the planned routes exceed it (the "
                            f"visits re-planned between their neighbours cost more than "
                            f"the bound); the smallest longest route planned is "
                            f"{longest:.6g}")
        total, orders, vis, costs = best
        info = {"groups": len(groups), "rounds": len(history), "round_energies": history,
                "route_method": method, "seconds_grouping": t_groups,
                "seconds": time.perf_counter() - t0,
                "images": int(sum(len(v.views) for v in vis)),
                "shared_views": self._view_status()}
        base = None
        if baseline:
            b = self.one_at_a_time(fld, starts, ends, order="nearest_neighbour",
                                   robots=robots)
            base = {"name": "one_at_a_time_nearest_neighbour",
                    "expected_energy": b.expected_energy,
                    "route_energies": list(b.route_energies)}
        return FieldPlan(fld, starts, ends, tuple(groups), tuple(vis),
                         tuple(tuple(o) for o in orders), costs, total, self.cost, self.mpoi,
                         self.config, info, base)

    # -------------------------------------------------------------- baselines
    def one_at_a_time(self, fld: Field, start: Any, end: Any, *,
                      order: str = "nearest_neighbour", algorithm: str = "c",
                      robots: int = 1) -> FieldPlan:
        """The paper's planner one TROI at a time (IV-E: the horizon of TROI i is the
        midpoint to the next centre), in nearest-neighbour or optimised order of the TROI
        centres; ``algorithm`` "c" (CAPM) or "b" (decoupled). Its expected energy is the
        route cost of its key states (the midpoints are a planning horizon, not stops), the
        same evaluation as :meth:`plan`'s. With several robots the centres are split by the
        same order method (nearest neighbour: the robots take turns) and each robot's
        TROIs are planned in a row from its start to its end."""
        if order not in ("nearest_neighbour", "optimised"):
            raise ConfigError(f"order {order!r} is not one of nearest_neighbour, optimised")
        if algorithm not in ("b", "c"):
            raise ConfigError(f"algorithm {algorithm!r} is not one of 'b', 'c'")
        if isinstance(robots, bool) or not isinstance(robots, int) or robots < 1:
            raise InputError(f"robots must be an integer >= 1, got {robots!r}")
        self._use(fld)
        starts = self._poses(start, robots, "start")
        ends = self._poses(end, robots, "end")
        c = np.array([[t.x, t.y] for t in fld.trois])
        r = np.array([t.r for t in fld.trois])
        groups = [Group((i,), np.array([c[i, 0], c[i, 1], r[i]])) for i in range(len(fld))]
        proxy = self._proxy_problem(groups, starts, ends)
        if order == "nearest_neighbour":
            orders = [list(o) for o in nearest_neighbour(proxy).orders]
        else:
            orders = [list(o) for o in self._order(proxy, None, force=True,
                                                   first=True).orders]
        planner = self.capm if algorithm == "c" else DecoupledPlanner(
            self.regions, self.cost, self.mpoi, self.search)
        vis: list[Visit | None] = [None] * len(fld)
        for k, seq in enumerate(orders):
            if not seq:
                continue
            plans = plan_layers([planner] * len(seq), starts[k],
                                [self._troi(i) for i in seq], ends[k])
            for i, pl in zip(seq, plans, strict=True):  # pl.p: the same fast evaluator
                vis[i] = Visit(groups[i], pl.k1, pl.k3, float(pl.p), ((i,),),
                               (self.regions.ro_witness(pl.k1, self._troi(i)),),
                               float(pl.expected_energy))
        full = [v for v in vis if v is not None]
        prob = self._problem(full, starts, ends)
        costs = route_cost(prob, [tuple(o) for o in orders])
        name = f"one_at_a_time_{'capm' if algorithm == 'c' else 'decoupled'}_{order}"
        return FieldPlan(fld, starts, ends, tuple(groups), tuple(full),
                         tuple(tuple(o) for o in orders), tuple(float(x) for x in costs),
                         float(sum(costs)), self.cost, self.mpoi,
                         replace(self.config, shared_stances=False),
                         {"method": name, "groups": len(groups)})

    # -------------------------------------------------------------- execution
    def simulate(self, plan: FieldPlan, mpois: np.ndarray | np.random.Generator, *,
                 verify: Verifier | None = None, replan: bool = True) -> FieldRun:
        """Execute a plan against true MPOIs, re-planning online after every view.

        Each visit: the body goes to its k1 (re-planned from the actual pose towards the
        next planned k1 when ``replan``; the order is kept), takes the close-ups (every
        member's MPOI is then known), acts in place on the MPOIs in R_m(k1) that the
        verifier accepts, and covers the others: one stance in the intersection of their
        R_m (eroded by ``SearchConfig.replan_margin_cells``), the cheapest towards the next
        k1 whose every MPOI the verifier accepts (one R_m cell in 2 x 2 on the yaw grid);
        else one MPOI at a time, nearest first, by the single-TROI run-time policy
        (:meth:`~reachmap.planning.CapmPlanner.reposition`: the paper's x3 for that MPOI
        towards the next k1), acting on any other remaining MPOI in reach from there.

        Args:
            plan: A plan of this planner (or of :meth:`one_at_a_time`).
            mpois: The true MPOIs (n, 2) [m] in field order, or a generator to draw them
                from the MPOI model.
            verify: ``verify(body_pose, mpoi) -> bool`` (e.g. IK); None: R_m membership.
            replan: Re-plan each k1 from the actual pose.
        """
        fld = plan.field
        self._use(fld)
        n = len(fld)
        if isinstance(mpois, np.random.Generator):
            m = np.array([self.mpoi.sample(mpois, np.array([t.x, t.y]), t.r, 1)[0]
                          for t in fld.trois])
        else:
            m = np.asarray(mpois, dtype=float).reshape(n, 2)
        cm = self.cost
        reg = self.regions
        ereg = reg.eroded_rm(self.search.replan_margin_cells) if hasattr(reg, "eroded_rm") \
            else reg
        yaws = _yaw_grid(self.config.yaw_step_deg)
        treated = np.zeros(n, dtype=bool)
        energies, moves, paths = [], [], []
        rejected = 0
        replans = 0

        def ok(pose: np.ndarray, i: int) -> bool:
            nonlocal rejected
            if not bool(in_rm(reg, pose, m[i])[0]):
                return False
            good = True if verify is None else bool(verify(pose, m[i]))
            rejected += 0 if good else 1
            return good

        def stances(idx: list[int]) -> np.ndarray:
            """Poses in R_m (eroded) of every MPOI of idx, on the yaw grid, one R_m cell
            in 2 x 2."""
            pts = self._sub(("rm_eroded",), lambda: ereg.rm_points()[0],
                            2 * reg.resolution, 1 << 30)
            cand = poses_from_points(m[idx[0]], pts, yaws)
            for i in idx[1:]:
                cand = cand[in_rm(ereg, cand, m[i])]
            return cand

        st: dict[str, Any] = {}

        def go(x: np.ndarray, forced: bool = False) -> None:
            """Move the body from st["cur"] to x, adding its energy and move."""
            c = float(cm.cost(st["cur"], x, forced_move=forced))
            st["e"] += c
            st["mv"] += int(forced or float(cm.distance(st["cur"], x)) > 0)
            st["cur"] = np.asarray(x, dtype=float).copy()
            st["path"].append(st["cur"].copy())

        for r, order in enumerate(plan.routes):
            st.update(cur=plan.starts[r].copy(), e=0.0, mv=0, path=[plan.starts[r].copy()])
            for k, g in enumerate(order):
                v = plan.visits[g]
                nxt = plan.visits[order[k + 1]].k1 if k + 1 < len(order) else plan.ends[r]
                k1 = v.k1
                if replan:
                    k1 = self.plan_visit(v.group, [(st["cur"], 1.0)], nxt).k1
                    replans += 1
                if not all(in_ro(reg, k1, self._troi(i))[0] for i in v.group.members):
                    raise InfeasibleProblem("R_o", f"visit of TROIs "
                                            f"{[fld.trois[i].id for i in v.group.members]}: "
                                            f"its stance does not observe them all")
                go(k1)
                left = [i for i in v.group.members if not ok(st["cur"], i)]
                for i in v.group.members:
                    treated[i] = i not in left
                # one stance for all the rest, else one at a time
                while left:
                    if len(left) > 1:
                        cand = stances(left)
                        hit = None
                        if len(cand):
                            cl = cm.cost(st["cur"], cand, forced_move=True) \
                                + cm.cost(cand, nxt)
                            hit = next((j for j in _first(cl, self.search.max_verify)
                                        if all(ok(cand[j], i) for i in left)), None)
                        if hit is not None:
                            go(cand[hit], forced=True)
                            treated[left] = True
                            break
                    # one at a time, the nearest remaining MPOI first, by the paper's
                    # run-time policy (CapmPlanner.reposition); then whatever else is in
                    # reach from where the body stands
                    i0 = min(left, key=lambda i: float(np.hypot(*(m[i] - st["cur"][:2]))))
                    left.remove(i0)
                    try:
                        pose, _, good, rej = self.capm.reposition(st["cur"], nxt, m[i0],
                                                                  verify)
                    except InfeasibleProblem:
                        continue  # no stance reaches it: it stays untreated
                    rejected += rej
                    if good is None:
                        good = bool(in_rm(reg, pose, m[i0])[0])
                    if not good:
                        continue  # no verified stance: it stays untreated
                    go(pose, forced=True)
                    treated[i0] = True
                    for i in list(left):
                        if ok(st["cur"], i):
                            treated[i] = True
                            left.remove(i)
            go(plan.ends[r])
            energies.append(st["e"])
            moves.append(st["mv"])
            paths.append(np.array(st["path"]))
        return FieldRun(np.array(energies), np.array(moves), treated, tuple(paths), rejected,
                        replans)
