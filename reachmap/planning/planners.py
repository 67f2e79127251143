"""Body key-state planners of paper V-A: Deterministic (Alg. a), Decoupled (Alg. b), CAPM (c).

All three take a start pose x_b,0, a TROI (x_w, y_w, r_w) and the end pose x_b,kmax, all in
the world ([m, m, rad]); they differ only in how they choose the key states:

* **a, Deterministic**: assume the MPOI is the TROI centre X_w;
  ``min c(x0, x1) + c(x1, xmax)`` s.t. ``x1 in R_m(X_w)``. It never takes the close-up view
  and flames from x1 (it cannot know the true MPOI).
* **b, Decoupled**: plan the lower branch of Fig. 3 only,
  ``min c(x0, x1) + c_l(x1, x3)`` s.t. ``x1 in R_o(TROI)``, ``x3 in R_m(X_w)``.
* **c, CAPM**: eq. (13)-(14), ``min c0 + p(x1) c_u + (1 - p(x1)) c_l``.

with ``c_l = c(x1, x3) + c(x3, xmax)``, the repositioning x1 -> x3 counted as a move even
when d = 0 (the lower branch is a body move by definition; otherwise x3 = x1 would make the
objective blind to p). After the close-up view, b and c follow the same run-time policy
(:meth:`replan`): flame from x1 when x1 is in R_m(observed MPOI), otherwise move to the x3
in R_m(observed MPOI) that minimises c_l.

Search (see docs/planner.md): k1 candidates are the R_o target positions of the regions
(map cells or a ring's polar grid) on a yaw grid, x3 candidates the boundary of R_m plus
members on the straight segment (where two-leg optima lie). A lower bound of the objective
for every k1 candidate drives a best-first branch-and-bound, so that the exact inner
minimisation over x3 runs only on candidates that can still win; with maps a second pass
refines yaw (and position) around the best candidate. Ties within ``tie_tol`` go to the
cheaper first move.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reachmap.errors import ConfigError, InfeasibleProblem, InputError
from reachmap.planning import _search as ks
from reachmap.planning.energy import CostModel
from reachmap.planning.expectation import MPOIModel, check_poses, check_troi, probability_reference
from reachmap.planning.regions import Regions, _check_point, candidates_rm, in_rm, in_ro
from reachmap.runtime import configure

Verifier = Callable[[np.ndarray, np.ndarray], bool]
"""``verify(body_pose (3,), mpoi_world (2,)) -> bool``: can the tool satisfy EPMC?"""

ALGORITHMS = {"a": "deterministic", "b": "decoupled", "c": "capm"}


@dataclass(frozen=True)
class SearchConfig:
    """Candidate grids and tolerances of the planners.

    Attributes:
        yaw_step_deg: Body yaw grid of the first pass (maps) [deg].
        decoupled_yaw_step_deg: The same for Alg. b with beta = 0, whose objective does not
            depend on the yaw (only membership does) [deg].
        fine_yaw_step_deg: Yaw step of the refinement pass (maps) [deg].
        coarse_stride: The first pass keeps one k1 target position per square of
            ``coarse_stride`` resolutions (or more, to keep at most ``coarse_max_points``);
            the refinement pass uses all of them [-].
        coarse_max_points: Upper bound on the first pass's target positions [-].
        refine_radius: Radius of the refinement neighbourhood around the best k1 [m].
        segment_step: Spacing of the straight-segment samples, in region resolutions [-].
        tie_tol: Objective values closer than this are ties [energy units].
        gap_tol: Branch-and-bound stops when no lower bound is below the best value minus
            this; the plan is then within gap_tol of the best candidate [energy units].
        chunk: Candidates evaluated exactly per branch-and-bound round [-].
        max_verify: Re-planning tries at most this many candidates with the verifier [-].
        replan_margin_cells: Re-planning on maps picks the flaming pose in R_m eroded by this
            many cells (nearest-cell membership is optimistic at the edge of the map) [-].
    """

    yaw_step_deg: float = 10.0
    decoupled_yaw_step_deg: float = 30.0
    fine_yaw_step_deg: float = 1.0
    coarse_stride: int = 3
    coarse_max_points: int = 2000
    refine_radius: float = 0.10
    segment_step: float = 0.5
    tie_tol: float = 1e-3
    gap_tol: float = 0.02
    chunk: int = 64
    max_verify: int = 256
    replan_margin_cells: int = 1

    def __post_init__(self) -> None:
        for k in ("yaw_step_deg", "decoupled_yaw_step_deg", "fine_yaw_step_deg",
                  "refine_radius", "segment_step",
                  "tie_tol", "gap_tol"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0:
                raise ConfigError(f"search: {k} must be a finite number >= 0, got {v!r}")
        if not all(0 < v <= 180 for v in (self.yaw_step_deg, self.fine_yaw_step_deg,
                                          self.decoupled_yaw_step_deg)):
            raise ConfigError("search: yaw steps must be in (0, 180] deg")
        if self.segment_step <= 0:
            raise ConfigError("search: segment_step must be > 0")
        for k in ("chunk", "max_verify", "coarse_stride", "coarse_max_points"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"search: {k} must be an integer >= 1, got {v!r}")
        v = self.replan_margin_cells
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ConfigError(f"search: replan_margin_cells must be an integer >= 0, got {v!r}")


def _pose_dict(p: np.ndarray | None) -> dict[str, float] | None:
    if p is None:
        return None
    return {"x": float(p[0]), "y": float(p[1]), "yaw": float(p[2])}


def _list(q: np.ndarray | None) -> list[float] | None:
    return None if q is None else [float(v) for v in q]


@dataclass(frozen=True)
class Plan:
    """Key states of one TROI (all poses (x, y, yaw) in the world [m, m, rad]).

    For Alg. a there is no close-up view: ``k2_q`` is None and the tool acts from k1, so
    ``k3`` repeats k1. For b and c, ``k3`` is the planned lower-branch pose for the TROI
    centre (eq. 14); :meth:`_Planner.replan` replaces it once the MPOI is observed.

    Energies are in the cost model's energy units (:meth:`CostModel.energy_unit`). ``p`` is
    the probability that the MPOI is reachable from k1 without moving the body, by the
    same fast evaluator for every algorithm. Alg. a's ``expected_energy`` is not an
    expectation but the fixed energy of its one path (:attr:`energy_is_expectation`);
    what its lower p costs is ``success_probability``, not energy.
    """

    algorithm: str  # "a" | "b" | "c"
    start: np.ndarray  # x_b,0, shape (3,)
    troi: np.ndarray  # (x_w, y_w, r_w) [m], shape (3,)
    k1: np.ndarray  # x_b,k1, shape (3,)
    k2_q: np.ndarray | None  # arm configuration observing the TROI (R_o witness) [rad]
    k2_camera: np.ndarray | None  # camera pose in the world, (4, 4), when FK is available
    k3: np.ndarray  # x_b,k3^l, shape (3,)
    k3_q: np.ndarray | None  # arm configuration flaming X_w from k3 (R_m witness) [rad]
    kmax: np.ndarray  # x_b,kmax, shape (3,)
    p: float  # p(x_b,k1) [-]
    expected_energy: float  # energy under the algorithm's run-time policy [energy units]
    objective: float  # the value the planner minimised [energy units]
    c0: float  # c(x0, k1) [energy units]
    cu: float  # c(k1, kmax) [energy units]
    cl: float  # c(k1, k3) + c(k3, kmax), repositioning counted as a move [energy units]
    cost_model: CostModel
    mpoi_model: MPOIModel
    extra: dict[str, Any] = field(default_factory=dict)
    # What the energy and p mean for this plan (the same evaluator, p and cost model for
    # every algorithm; filled by the planners):
    success_probability: float = math.nan  # P[the tool reaches the MPOI where it acts] [-]
    energy_in_place: float = math.nan  # c0 + cu: the tool acts from k1 [energy units]
    energy_repositioned: float | None = None  # c0 + cl: the body moves to k3 first (b, c)

    @property
    def energy_is_expectation(self) -> bool:
        """False for Alg. a: it has no close-up view and always acts from k1, so its
        ``expected_energy`` is the fixed energy ``c0 + cu`` of its one path, whatever p is
        (it fails, at no extra energy, with probability ``1 - p``). True for b and c:
        ``p (c0 + cu) + (1 - p) (c0 + cl)`` over where the MPOI turns out to be (eq. 13)."""
        return self.algorithm != "a"

    def to_json_dict(self) -> dict[str, Any]:
        """The ``plan`` JSON contract."""
        return {
            "algorithm": self.algorithm,
            "p": float(self.p),
            "expected_energy": float(self.expected_energy),
            "expected_energy_is_expectation": self.energy_is_expectation,
            "energy_unit": self.cost_model.energy_unit(),
            "success_probability": float(self.success_probability),
            "energy_if_in_place": float(self.energy_in_place),
            "energy_if_repositioned": None if self.energy_repositioned is None
            else float(self.energy_repositioned),
            "objective": float(self.objective),
            "costs": {"c0": float(self.c0), "cu": float(self.cu), "cl": float(self.cl)},
            "cost_model": self.cost_model.to_dict(),
            "mpoi_model": self.mpoi_model.to_dict(),
            "start": _pose_dict(self.start),
            "troi": {"x": float(self.troi[0]), "y": float(self.troi[1]),
                     "r": float(self.troi[2])},
            "key_states": {
                "k1": _pose_dict(self.k1),
                "k2_q": _list(self.k2_q),
                "k2_camera": None if self.k2_camera is None else self.k2_camera.tolist(),
                "k3": _pose_dict(self.k3),
                "k3_q": _list(self.k3_q),
                "kmax": _pose_dict(self.kmax),
            },
            **({"extra": self.extra} if self.extra else {}),
        }


@dataclass(frozen=True)
class Execution:
    """What happens after the close-up view for an observed (or true) MPOI."""

    in_place: bool  # the tool acts from k1 (upper branch)
    flame_pose: np.ndarray  # body pose the tool acts from, shape (3,)
    flame_q: np.ndarray | None  # R_m witness at that pose [rad]
    energy_after_k1: float  # c(k1, kmax) or c(k1, k3) + c(k3, kmax)
    energy: float  # c0 + energy_after_k1
    verified: bool | None  # verifier's verdict at flame_pose (None without verifier)
    n_rejected: int  # candidates the verifier rejected before this one


_YAW_SEARCH_STEPS = 1440  # yaw search grid of the fast path (0.25 deg) [-]


def _yaw_grid(step_deg: float) -> np.ndarray:
    n = max(1, int(round(360.0 / step_deg)))
    return np.arange(n) * (2 * math.pi / n) - math.pi


_SUBSETS: dict[tuple[int, int, float], np.ndarray] = {}


def _coarse_subset(pts: np.ndarray, cell: float) -> np.ndarray:
    """Indices of one point per square of side ``cell`` [m] (the first one), cached."""
    key = (id(pts), len(pts), float(cell))
    hit = _SUBSETS.get(key)
    if hit is None:
        b = np.floor(pts / cell).astype(np.int64)
        _, hit = np.unique(b[:, 0] * 1_000_003 + b[:, 1], return_index=True)
        hit = np.sort(hit)
        if len(_SUBSETS) > 256:
            _SUBSETS.clear()
        _SUBSETS[key] = hit
    return hit


_POLAR: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}


def _polar_of(pts: np.ndarray) -> tuple[np.ndarray, ...]:
    """Radius [m], angle [rad] of target positions (n, 2), their order by x and the sorted
    x [m], cached per array."""
    key = (id(pts), len(pts))
    hit = _POLAR.get(key)
    if hit is None:
        order = np.argsort(pts[:, 0], kind="stable")
        hit = (np.hypot(pts[:, 0], pts[:, 1]), np.arctan2(pts[:, 1], pts[:, 0]), order,
               np.ascontiguousarray(pts[order, 0]))
        if len(_POLAR) > 64:
            _POLAR.clear()
        _POLAR[key] = hit
    return hit


def _sector_box(r0: float, r1: float, ang0: float | None,
                span: float) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) [m] of the annular sector r0 <= r <= r1, |angle - ang0| <=
    span (the whole annulus when ang0 is None or span >= pi)."""
    if ang0 is None or span >= math.pi:
        return -r1, r1, -r1, r1
    angs = [ang0 - span, ang0 + span]
    k0 = math.ceil((ang0 - span) / (0.5 * math.pi))
    k1 = math.floor((ang0 + span) / (0.5 * math.pi))
    cardinal = [k * 0.5 * math.pi for k in range(k0, k1 + 1)]
    xs = [r * math.cos(a) for r in (r0, r1) for a in angs] + [r1 * math.cos(a) for a in cardinal]
    ys = [r * math.sin(a) for r in (r0, r1) for a in angs] + [r1 * math.sin(a) for a in cardinal]
    return min(xs), max(xs), min(ys), max(ys)


def _refine_points(pts: np.ndarray, rho: float, fr: float, ang0: float | None,
                   span: float) -> np.ndarray:
    """Indices (ascending) of the target positions with ``|radius - rho| <= fr + 1e-9`` and,
    when ``ang0`` is given, ``|wrap(angle - ang0)| <= span``.

    The same indices as testing every position (the tests are the same expressions); only
    the positions inside the sector's bounding box (plus 1e-6 m) are tested.
    """
    prad, pang, order, xs = _polar_of(pts)
    r1 = rho + fr + 1e-9
    x_lo, x_hi, y_lo, y_hi = _sector_box(max(0.0, rho - fr - 1e-9), r1, ang0, span)
    lo = int(np.searchsorted(xs, x_lo - 1e-6, "left"))
    hi = int(np.searchsorted(xs, x_hi + 1e-6, "right"))
    w = order[lo:hi]
    w = w[(pts[w, 1] >= y_lo - 1e-6) & (pts[w, 1] <= y_hi + 1e-6)]
    keep = np.abs(prad[w] - rho) <= fr + 1e-9
    if ang0 is not None:
        dang = np.abs((pang[w] - ang0 + math.pi) % (2 * math.pi) - math.pi)
        keep &= dang <= span
    return np.sort(w[keep])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class _Planner:
    """Shared machinery; use :class:`CapmPlanner`, :class:`DecoupledPlanner`,
    :class:`DeterministicPlanner`."""

    algorithm = "?"

    def __init__(self, regions: Regions, cost: CostModel | None = None,
                 mpoi: MPOIModel | None = None, search: SearchConfig | None = None) -> None:
        """Args:
            regions: R_o and R_m (maps or rings).
            cost: Energy model (default Euclidean, gamma = 2, beta = 0).
            mpoi: MPOI model (default sigma2 = r_w, truncated to the TROI).
            search: Candidate grids and tolerances.
        """
        configure()
        if not isinstance(regions, Regions):
            raise ConfigError("regions must implement the Regions protocol")
        self.regions = regions
        self.cost = cost if cost is not None else CostModel()
        self.mpoi = mpoi if mpoi is not None else MPOIModel()
        self.search = search if search is not None else SearchConfig()
        self._yaws = _yaw_grid(self.search.yaw_step_deg)
        self._yaw_cache: dict[tuple[float, float], tuple[np.ndarray, np.ndarray, bool]] = {}
        self._p_key: tuple | None = None
        self._p_val: np.ndarray | None = None

    @classmethod
    def from_map_file(cls, path: str, *, height: float | None = None,
                      expected_sha256: str | None = None, force: bool = False,
                      **kwargs: Any) -> _Planner:
        """Load a map file once (``reachmap.io.hdf5.load_map``) and build a planner on it;
        ``height`` [m]: the target height of its TROIs (the layer of a file of several
        heights; None: the file's only layer)."""
        from reachmap.io.hdf5 import load_map  # the map I/O module; imported only when used
        from reachmap.planning.regions import MapRegions

        return cls(MapRegions(load_map(path, height=height, expected_sha256=expected_sha256,
                                       force=force)), **kwargs)

    # ------------------------------------------------------------------ helpers
    @property
    def _cp(self) -> tuple[int, float, float]:
        return self.cost.power, self.cost.beta, self.cost.gamma

    def _hs(self) -> float:
        return self.search.segment_step * self.regions.resolution

    @property
    def _fast(self) -> bool:
        """beta = 0: the middle pose's yaw is continuous and free of cost (fast path)."""
        return self.cost.beta == 0.0

    def _ranges(self) -> tuple[float, float]:
        """Radial range of R_m around its target used for bounds (annulus of the fast path)."""
        return self.regions.rm_annulus() if self._fast else self.regions.rm_radial_range()

    def _two_leg(self, starts: np.ndarray, end: np.ndarray, target: np.ndarray, forced: bool,
                 include_start: bool, exact_ties: bool, yaw_from_start: bool = True,
                 regions: Regions | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Best middle pose in R_m(target) for each start (m, 3): values, first legs, poses.

        With beta = 0 the middle pose is the optimum over R_m's annulus with a continuous yaw
        (closed form plus a yaw search); where no yaw makes it a member, and with beta > 0,
        the discrete search of ``_search`` (boundary and segment candidates on the yaw grid).
        """
        reg = self.regions if regions is None else regions
        power, beta, gamma = self._cp
        starts = np.ascontiguousarray(starts, dtype=np.float64)
        tx, ty = float(target[0]), float(target[1])
        if self._fast:
            rlo, rhi = reg.rm_annulus()
            vals, firsts, poses, found = ks.fast_two_leg_batch(
                starts, end, tx, ty, forced, reg.rm_spec(), rlo, rhi, power, gamma,
                _YAW_SEARCH_STEPS, yaw_from_start)
            if found.all():
                return vals, firsts, poses
            miss = np.nonzero(~found)[0]
        else:
            vals = np.empty(len(starts))
            firsts = np.empty(len(starts))
            poses = np.empty((len(starts), 3))
            miss = np.arange(len(starts))
        rmin, rmax = reg.rm_radial_range()
        _, y3, add = self._yaw_sets(float(starts[0, 2]), float(end[2]))
        v, f, p = ks.two_leg_batch(np.ascontiguousarray(starts[miss]), end, tx, ty, forced,
                                   include_start, reg.rm_spec(), reg.rm_boundary(),
                                   reg.rm_enclosing(), y3, add, self._hs(), rmin, rmax, power,
                                   beta, gamma, self.search.tie_tol, exact_ties)
        vals[miss], firsts[miss], poses[miss] = v, f, p
        return vals, firsts, poses

    def _yaw_sets(self, a_first: float, a_end: float) -> tuple[np.ndarray, np.ndarray, bool]:
        """(k1 yaws, x3 yaws, add the start yaw to the x3 yaws), cached per pair of yaws
        (the arrays are shared: callers do not modify them)."""
        if self.regions.yaw_free and self.cost.beta == 0:
            return np.array([a_first]), np.array([a_end]), False
        key = (a_first, a_end)
        hit = self._yaw_cache.get(key)
        if hit is None:
            # with beta > 0 the yaw term is convex (spreading a turn over moves is cheaper),
            # so even yaw-free regions search the yaw grid
            y1 = np.unique(np.concatenate([self._yaws, [_wrap(a_first), _wrap(a_end)]]))
            y3 = np.unique(np.concatenate([self._yaws, [_wrap(a_end)]]))
            if len(self._yaw_cache) >= 256:
                self._yaw_cache.clear()
            hit = self._yaw_cache[key] = (y1, y3, True)
        return hit

    def _pvals(self, pts: np.ndarray, r: float) -> np.ndarray:
        key = (id(pts), float(r), self.mpoi)
        if key != self._p_key:
            self._p_val = np.ascontiguousarray(self.regions.p_at(pts, r, self.mpoi))
            self._p_key = key
        assert self._p_val is not None
        return self._p_val

    def probability(self, body_poses: np.ndarray, troi: np.ndarray) -> np.ndarray:
        """p(x_b) [-], shape (n,), by the reference numba evaluator (eq. 12)."""
        tx, ty, r = check_troi(troi)
        self.regions.check_radius(r)
        self.regions.rm_points()
        return probability_reference(self.regions.rm_spec(), body_poses, troi, self.mpoi)

    def probability_fast(self, body_poses: np.ndarray, troi: np.ndarray) -> np.ndarray:
        """p(x_b) [-], shape (n,), by the regions' fast path (isotropic MPOI model)."""
        p = check_poses(body_poses)
        tx, ty, r = check_troi(troi)
        self.regions.check_radius(r)
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        dx, dy = tx - p[:, 0], ty - p[:, 1]
        return self.regions.p_at(np.column_stack([c * dx + s * dy, -s * dx + c * dy]), r,
                                 self.mpoi)

    def _check(self, start: np.ndarray, troi: np.ndarray,
               end: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x0 = check_poses(start, "start pose")[0]
        xm = check_poses(end, "end pose")[0]
        tx, ty, r = check_troi(troi)
        self.regions.check_radius(r)
        return x0, np.array([tx, ty, r]), xm

    # --------------------------------------------------------------- planning
    def plan(self, start: np.ndarray, troi: np.ndarray, end: np.ndarray) -> Plan:
        """Plan the key states of one TROI.

        Args:
            start: x_b,0 (x, y, yaw) [m, m, rad].
            troi: (x_w, y_w, r_w) [m].
            end: x_b,kmax (x, y, yaw) [m, m, rad].

        Raises:
            InputError: Malformed numbers or a TROI radius outside the regions' range.
            InfeasibleProblem: R_o(TROI) or R_m is empty.
        """
        x0, t, xm = self._check(start, troi, end)
        return self._plan(x0, t, xm)

    def _plan(self, x0: np.ndarray, t: np.ndarray, xm: np.ndarray) -> Plan:
        raise NotImplementedError

    def plan_sequence(self, start: np.ndarray, trois: Sequence[np.ndarray] | np.ndarray,
                      end: np.ndarray) -> list[Plan]:
        """Plan several TROIs in a row (paper IV-E).

        The x_b,kmax of TROI i is the midpoint between its centre and the next centre, with
        the yaw of the direction from this centre to the next one (the robot faces where it
        goes); after the last TROI it is the user's end pose. Each TROI starts from the
        previous kmax. Every TROI is planned on this planner's regions (one map layer, one
        target height); :func:`plan_layers` plans each TROI on its own layer.
        """
        n = len(trois) if isinstance(trois, (list, tuple, np.ndarray)) else 0
        return plan_layers([self] * max(n, 1), start, trois, end)

    # ------------------------------------------------------------- execution
    def replan(self, plan: Plan, observed_mpoi: np.ndarray,
               verify: Verifier | None = None) -> Execution:
        """Run-time decision after the close-up view (paper IV-E).

        If k1 is in R_m(MPOI) (and the verifier, when given, accepts it) the tool acts in
        place; otherwise the x3 in R_m(MPOI) minimising c_l is chosen; with a verifier the
        candidates are tried in increasing c_l until one is accepted (the robot solves IK
        before committing). Alg. a plans have no close-up view: they act from k1.

        Args:
            plan: A plan of this planner.
            observed_mpoi: MPOI (x, y) in the world [m].
            verify: Optional ``verify(body_pose, mpoi) -> bool``.
        """
        m = _check_point(observed_mpoi)
        x1, xm = plan.k1, plan.kmax
        power, beta, gamma = self._cp
        if plan.algorithm == "a" or bool(in_rm(self.regions, x1, m)[0]):
            ok = None if verify is None else bool(verify(x1, m))
            if plan.algorithm == "a" or ok is None or ok:
                cu = float(ks.pair_cost(x1, xm, power, beta, gamma, False))
                return Execution(True, x1.copy(), self.regions.rm_witness(x1, m), cu,
                                 plan.c0 + cu, ok, 0)
        rejected = 0 if verify is None or not bool(in_rm(self.regions, x1, m)[0]) else 1
        pose, v, ok, rejected = self.reposition(x1, xm, m, verify, rejected)
        return Execution(False, pose, self.regions.rm_witness(pose, m), v, plan.c0 + v, ok,
                         rejected)

    def reposition(self, x1: np.ndarray, xm: np.ndarray, mpoi: np.ndarray,
                   verify: Verifier | None = None,
                   rejected: int = 0) -> tuple[np.ndarray, float, bool | None, int]:
        """The lower branch of :meth:`replan`: the body pose x3 in R_m(mpoi) (eroded by
        ``replan_margin_cells`` on maps) minimising c_l = c(x1, x3) (a move) + c(x3, xm);
        with a verifier the candidates are tried in increasing c_l until one is accepted.

        Args:
            x1: Where the body is (x, y, yaw) [m, m, rad], shape (3,).
            xm: Where it goes next, shape (3,).
            mpoi: The MPOI (x, y) in the world [m].
            verify: Optional ``verify(body_pose, mpoi) -> bool``.
            rejected: Candidates already rejected (added to the count returned).

        Returns:
            (x3 (3,), c_l [energy units], the verifier's verdict (None without one),
            candidates rejected).

        Raises:
            InfeasibleProblem: R_m(mpoi) has no candidate body pose.
        """
        m = _check_point(mpoi)
        x1 = check_poses(x1, "body pose")[0]
        xm = check_poses(xm, "next pose")[0]
        power, beta, gamma = self._cp
        y1, y3, add = self._yaw_sets(float(x1[2]), float(xm[2]))
        reg = self.regions
        if hasattr(reg, "eroded_rm"):  # flaming poses away from the optimistic map edge
            reg = reg.eroded_rm(self.search.replan_margin_cells)
        rmin, rmax = reg.rm_radial_range()
        vals, _, poses = self._two_leg(x1[None, :], xm, m, True, False, True, regions=reg)
        if not np.isfinite(vals[0]):
            raise InfeasibleProblem("R_m", "R_m(MPOI) has no candidate body pose")
        if verify is None:
            return poses[0].copy(), float(vals[0]), None, 0
        if bool(verify(poses[0], m)):
            return poses[0].copy(), float(vals[0]), True, rejected
        # the best candidate was rejected: try the others in increasing c_l
        rejected += 1
        poses, vals, firsts = ks.two_leg_all(x1, xm, float(m[0]), float(m[1]), True, False,
                                             reg.rm_spec(), reg.rm_boundary(), y3, add,
                                             self._hs(), rmax, power, beta, gamma)
        order = self._tie_order(vals, firsts)[1: self.search.max_verify]
        for k in order:
            if bool(verify(poses[k], m)):
                return poses[k].copy(), float(vals[k]), True, rejected
            rejected += 1
        # and then every cell of R_m(MPOI) on the yaw grid
        allp = candidates_rm(reg, m, y3)
        cl = self.cost.cost(x1, allp, forced_move=True) + self.cost.cost(allp, xm)
        for k in np.argsort(cl, kind="stable")[: self.search.max_verify]:
            if bool(verify(allp[k], m)):
                return allp[k].copy(), float(cl[k]), True, rejected
            rejected += 1
        v = float(vals[0]) if len(vals) else math.inf
        k0 = poses[0] if len(poses) else x1
        return k0.copy(), v, False, rejected

    def _tie_order(self, vals: np.ndarray, firsts: np.ndarray) -> np.ndarray:
        """Candidates by value; within tie_tol of the best, the cheaper first move first."""
        if len(vals) == 0:
            return np.zeros(0, dtype=np.int64)
        order = np.argsort(vals, kind="stable")
        tie = vals[order] <= vals[order[0]] + self.search.tie_tol
        head = order[tie]
        head = head[np.argsort(firsts[head], kind="stable")]
        return np.concatenate([head, order[~tie]])

    # ------------------------------------------------------------- reporting
    def _make_plan(self, x0: np.ndarray, t: np.ndarray, xm: np.ndarray, k1: np.ndarray,
                   k3: np.ndarray, p: float, c0: float, cu: float, cl: float,
                   objective: float, extra: dict[str, Any]) -> Plan:
        if self.algorithm == "a":
            # no close-up view: the tool acts from k1 whatever the MPOI; it reaches the
            # MPOI with probability p, and the energy is that of the one path
            k2_q, cam = None, None
            k3_q = self.regions.rm_witness(k1, t[:2])
            expected = c0 + cu
            success, repositioned = p, None
        else:
            # the close-up view finds the MPOI; the tool acts from k1 (probability p) or
            # from the re-planned k3: the MPOI is always reached (by the maps)
            k2_q = self.regions.ro_witness(k1, t)
            cam = self.regions.camera_pose_world(k1, k2_q) \
                if hasattr(self.regions, "camera_pose_world") else None
            k3_q = self.regions.rm_witness(k3, t[:2])
            expected = c0 + p * cu + (1.0 - p) * cl
            success, repositioned = 1.0, float(c0 + cl)
        return Plan(self.algorithm, x0.copy(), t.copy(), k1.copy(), k2_q, cam, k3.copy(), k3_q,
                    xm.copy(), float(p), float(expected), float(objective), float(c0),
                    float(cu), float(cl), self.cost, self.mpoi, extra,
                    success_probability=float(success), energy_in_place=float(c0 + cu),
                    energy_repositioned=repositioned)


class DeterministicPlanner(_Planner):
    """Alg. a: the TROI centre is taken as the MPOI; min c(x0, x1) + c(x1, xmax), x1 in R_m(X_w)."""

    algorithm = "a"

    def _plan(self, x0: np.ndarray, t: np.ndarray, xm: np.ndarray) -> Plan:
        self.regions.rm_boundary()  # raises InfeasibleProblem when R_m is empty
        vals, firsts, poses = self._two_leg(x0[None, :], xm, t[:2], False, True, True)
        if not np.isfinite(vals[0]):
            raise InfeasibleProblem("R_m", "R_m(X_w) has no candidate body pose")
        k1 = poses[0]
        p = float(self.probability_fast(k1, t)[0])
        c0 = float(firsts[0])
        cu = float(vals[0] - firsts[0])
        return self._make_plan(x0, t, xm, k1, k1, p, c0, cu, 0.0, float(vals[0]), {})


class _TwoStagePlanner(_Planner):
    """Branch-and-bound over k1 candidates shared by Alg. b (use_p False) and c (True)."""

    use_p = True

    def _plan(self, x0: np.ndarray, t: np.ndarray, xm: np.ndarray) -> Plan:
        reg = self.regions
        power, beta, gamma = self._cp
        r = float(t[2])
        pts, _ = reg.ro_points(r)
        reg.rm_boundary()  # raises InfeasibleProblem when R_m is empty
        rmin, rmax = self._ranges()
        dm = math.hypot(xm[0] - t[0], xm[1] - t[1])
        end_free = rmin - 1e-9 <= dm <= rmax + 1e-9
        y1, y3, add = self._yaw_sets(float(x0[2]), float(xm[2]))
        if not self.use_p and self._fast and not reg.yaw_free:
            y1 = np.unique(np.concatenate([_yaw_grid(self.search.decoupled_yaw_step_deg),
                                           [_wrap(float(x0[2])), _wrap(float(xm[2]))]]))
        pv = self._pvals(pts, r) if self.use_p else np.zeros(len(pts))
        ctx = (pts, pv, t, x0, xm, y3, add, rmin, rmax, end_free)
        stride = max(self.search.coarse_stride,
                     int(math.ceil(math.sqrt(len(pts) / self.search.coarse_max_points))))
        sub = _coarse_subset(pts, stride * reg.resolution)
        ctx_c = (np.ascontiguousarray(pts[sub]), np.ascontiguousarray(pv[sub]), *ctx[2:])
        best = self._bnb(ctx_c, y1, None, math.inf)
        if best is None:
            raise InfeasibleProblem("R_o", "no candidate body pose in R_o(TROI)")
        if self.search.coarse_stride > 1 or not reg.yaw_free:
            # refine position (all target positions) and yaw around the best candidate
            a = best["k1"][2]
            if reg.yaw_free:
                yf = y1
            else:
                st = math.radians(self.search.yaw_step_deg if self.use_p or not self._fast
                                  else self.search.decoupled_yaw_step_deg)
                nf = int(math.ceil(st / math.radians(self.search.fine_yaw_step_deg)))
                yf = np.array([_wrap(a + st * k / nf) for k in range(-nf, nf + 1)])
            # target positions in B that can come within refine_radius of the best k1
            # for some refinement yaw: a radial band and an angular sector
            rel = t[:2] - best["k1"][:2]
            rho = float(np.hypot(*rel))
            fr = self.search.refine_radius
            ang0, span = None, math.pi
            if rho > fr:
                c, s = math.cos(a), math.sin(a)
                ang0 = math.atan2(-s * rel[0] + c * rel[1], c * rel[0] + s * rel[1])
                span = float(np.max(np.abs(np.angle(np.exp(1j * (yf - a)))))) \
                    + math.asin(min(1.0, fr / rho)) + 1e-6
            idx = _refine_points(pts, rho, fr, ang0, span)
            ctx_f = (np.ascontiguousarray(pts[idx]), np.ascontiguousarray(pv[idx]), *ctx[2:])
            ref = self._bnb(ctx_f, yf, best["k1"][:2], best["E"]) if len(idx) else None
            if ref is not None and ref["E"] < best["E"]:
                ref["n_exact"] += best["n_exact"]
                best = ref
        # the start pose itself, when it already sees the TROI
        if bool(in_ro(reg, x0, t)[0]):
            p0 = float(self.probability_fast(x0, t)[0]) if self.use_p else 0.0
            g, f, x3 = self._two_leg(x0[None, :], xm, t[:2], True, False, False)
            cu0 = float(ks.pair_cost(x0, xm, power, beta, gamma, False))
            e0 = p0 * cu0 + (1 - p0) * g[0] if self.use_p else g[0]
            if e0 <= best["E"] + self.search.tie_tol:
                best = {"E": float(e0), "k1": x0.copy(), "k3": x3[0], "c0": 0.0, "cu": cu0,
                        "cl": float(g[0]), "n_exact": best["n_exact"] + 1}
        k1 = best["k1"]
        p = float(self.probability_fast(k1, t)[0])
        return self._make_plan(x0, t, xm, k1, best["k3"], p, best["c0"], best["cu"],
                               best["cl"], best["E"], {"n_exact": int(best["n_exact"])})

    def _exact(self, ctx: tuple, yaws: np.ndarray, lb_c0_cu: tuple,
               take: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact objective, c_l and planned x3 (n, 3) of the candidates ``take``."""
        pts, pv, t, x0, xm, y3, add, rmin, rmax, end_free = ctx
        power, beta, gamma = self._cp
        _, c0, cu = lb_c0_cu
        ny = len(yaws)
        i, j = take // ny, take % ny
        a = yaws[j]
        c, s = np.cos(a), np.sin(a)
        xs = np.column_stack([t[0] - (c * pts[i, 0] - s * pts[i, 1]),
                              t[1] - (s * pts[i, 0] + c * pts[i, 1]), a])
        g, _, x3 = self._two_leg(xs, xm, t[:2], True, False, False)
        if self.use_p:
            p = pv[i]
            e = c0[take] + p * cu[take] + (1.0 - p) * g
        else:
            e = c0[take] + g
        return e, g, x3

    @staticmethod
    def _first_incumbent(lb: np.ndarray, tighten: Callable[[np.ndarray], None]) -> np.ndarray:
        """Tighten the 64 smallest bounds; the candidate (1,) with the smallest of them.

        The set and the choice are those of ``numpy.argpartition(lb, 64)[:64]`` followed by
        ``argmin``: a one-pass selection gives the set when it is unambiguous (the 64-th
        smallest bound below the 65-th) and argpartition decides otherwise, and when the
        smallest tightened bound is tied (argmin then takes argpartition's order).
        """
        if len(lb) <= 64:
            head = np.arange(len(lb))
            tighten(head)
            return np.array([int(head[np.argmin(lb[head])])])
        head, sure = ks.smallest(lb, 64)
        if not sure:
            head = np.argpartition(lb, 64)[:64]
        before = lb[head].copy()
        tighten(head)
        hv = lb[head]
        k = int(np.argmin(hv))
        if sure and np.count_nonzero(hv == hv[k]) > 1:
            old = lb.copy()
            old[head] = before
            head = np.argpartition(old, 64)[:64]  # the same set, in argpartition's order
            k = int(np.argmin(lb[head]))
        return np.array([int(head[k])])

    def _bnb(self, ctx: tuple, yaws: np.ndarray, center: np.ndarray | None,
             ub: float) -> dict[str, Any] | None:
        """Best-first branch-and-bound over (point, yaw) candidates; None if none beats ub.

        Phase 1 finds the minimum E* (candidates in increasing lower bound, until the bound
        reaches E*); phase 2 takes, among candidates with E <= E* + tie_tol, the one with
        the cheapest first move c0 (visited in increasing c0, so the first hit wins).
        """
        pts, pv, t, x0, xm, y3, add, rmin, rmax, end_free = ctx
        power, beta, gamma = self._cp
        tol = self.search.tie_tol
        fx, fy, fr = (0.0, 0.0, -1.0) if center is None else (float(center[0]),
                                                              float(center[1]),
                                                              self.search.refine_radius)
        lbs = ks.lower_bounds(pts, pv, yaws, float(t[0]), float(t[1]), x0, xm, self.use_p,
                              power, beta, gamma, rmin, rmax, end_free, fx, fy, fr)
        lbs = tuple(np.ascontiguousarray(v.ravel()) for v in lbs)
        lb, c0, _ = lbs
        if not np.isfinite(lb).any():
            return None
        known: dict[int, tuple[float, float, np.ndarray]] = {}
        is_known = np.zeros(len(lb), dtype=bool)
        e_known = np.full(len(lb), np.inf)  # exact objective of the evaluated candidates

        def evaluate(take: np.ndarray) -> None:
            take = take[~is_known[take]]
            if len(take):
                e, g, x3 = self._exact(ctx, yaws, lbs, take)
                for k, ek, gk, xk in zip(take, e, g, x3, strict=True):
                    known[int(k)] = (float(ek), float(gk), xk)
                is_known[take] = True
                e_known[take] = e

        # phase 1: the minimum (to within gap_tol)
        gap = max(self.search.gap_tol, 1e-12)
        tight = np.zeros(len(lb), dtype=bool)
        euclid = power == 1

        def tighten(sel: np.ndarray) -> None:
            sel = sel[~tight[sel]]
            if euclid and len(sel):
                lb[sel] = np.maximum(lb[sel], ks.tight_lower_bounds(
                    sel.astype(np.int64), pts, pv, yaws, c0, lbs[2], float(t[0]), float(t[1]),
                    xm, self.use_p, beta, gamma, rmin, rmax, end_free))
            tight[sel] = True

        # a good first incumbent: tighten the 64 smallest bounds, evaluate the best of them
        first = self._first_incumbent(lb, tighten)
        best_e = ub
        if lb[first[0]] < ub - gap:
            evaluate(first)
            best_e = min(ub, known[int(first[0])][0])
        # every candidate that could still win; their bounds are tightened lazily, in
        # increasing loose bound, as far as the choice of the next ones needs them (the
        # tight bound is never below the loose one): the same candidates, in the same
        # order, as tightening all of them first
        cand = np.nonzero(lb < best_e - gap)[0]
        every = cand
        if euclid:
            loose_order = cand[np.argsort(lb[cand], kind="stable")]
        else:  # no tighter bound: every bound is final
            tight[cand] = True
            loose_order = cand[:0]
        pos, batch = 0, 256
        step = 4
        while True:
            thr = best_e - gap
            cand = cand[lb[cand] < thr]
            cand = cand[~is_known[cand]]
            if len(cand) == 0:
                break
            while True:
                while pos < len(loose_order) and tight[loose_order[pos]]:
                    pos += 1
                low = lb[loose_order[pos]] if pos < len(loose_order) else math.inf
                if low >= thr:
                    break  # no candidate left loose can be below the threshold
                done = cand[tight[cand]]
                if np.count_nonzero(lb[done] < low) >= step:
                    break  # the `step` smallest are tight and below every loose bound
                tighten(loose_order[pos: pos + batch])
                pos += batch
                batch = min(2 * batch, 8192)
            done = cand[tight[cand]]
            done = done[lb[done] < thr]
            if len(done) == 0:
                break
            take = done[np.argsort(lb[done], kind="stable")[:step]]
            step = min(4 * step, self.search.chunk)
            evaluate(take)
            best_e = min(best_e, float(e_known[take].min()))
        if not known or not math.isfinite(best_e):
            return None
        e_min = min(v[0] for v in known.values())
        if e_min > ub:
            return None
        # the ties of phase 2 are read from tight bounds wherever they were all tightened
        rest = every[~tight[every]]
        tighten(rest[lb[rest] <= e_min + tol])
        # phase 2: the cheapest first move among the ties
        ties = np.nonzero(lb <= e_min + tol)[0]
        ties = ties[np.argsort(c0[ties], kind="stable")]
        win = None
        s0, step = 0, 4
        width = 16
        while s0 < len(ties) and win is None:
            chunk = ties[s0: s0 + width]
            tighten(chunk)  # lazily, in increasing c0
            chunk = chunk[lb[chunk] <= e_min + tol]
            s0 += width
            width = min(4 * width, 256)
            for c_0 in range(0, len(chunk), step):
                sub = chunk[c_0: c_0 + step]
                step = min(4 * step, self.search.chunk)
                evaluate(sub)
                for k in sub:
                    if known[int(k)][0] <= e_min + tol:
                        win = int(k)
                        break
                if win is not None:
                    break
        assert win is not None
        ny = len(yaws)
        i, j = win // ny, win % ny
        a = float(yaws[j])
        c, s = math.cos(a), math.sin(a)
        k1 = np.array([t[0] - (c * pts[i, 0] - s * pts[i, 1]),
                       t[1] - (s * pts[i, 0] + c * pts[i, 1]), a])
        e, g, x3 = known[win]
        return {"E": e, "k1": k1, "k3": x3, "c0": float(c0[win]), "cu": float(lbs[2][win]),
                "cl": g, "n_exact": len(known)}


class DecoupledPlanner(_TwoStagePlanner):
    """Alg. b: lower branch only, min c0 + c_l over x1 in R_o(TROI), x3 in R_m(X_w)."""

    algorithm = "b"
    use_p = False


class CapmPlanner(_TwoStagePlanner):
    """Alg. c: eq. (13)-(14), min c0 + p c_u + (1 - p) c_l (body yaw included)."""

    algorithm = "c"
    use_p = True


def plan_layers(planners: Sequence[_Planner], start: np.ndarray,
                trois: Sequence[np.ndarray] | np.ndarray, end: np.ndarray) -> list[Plan]:
    """Plan several TROIs in a row, TROI i with ``planners[i]`` (paper IV-E).

    The key states are chained as by :meth:`_Planner.plan_sequence` (which is this function
    with one planner for every TROI). Use it for TROIs at different target heights: the
    planner of TROI i works on the map layer of its height, e.g. ``make_planner("c",
    MapRegions(stack.layer(h_i)))`` (:meth:`reachmap.maps.MapStack.layer`; one planner per
    layer, shared by the TROIs of that height). The body's key states are poses on the
    ground the body stands on, which every layer shares; only the targets' plane differs.

    Args:
        planners: one planner per TROI, shape (n,).
        start: x_b,0 (x, y, yaw) [m, m, rad].
        trois: (x_w, y_w, r_w) [m] per TROI, shape (n, 3).
        end: x_b,kmax of the last TROI (x, y, yaw) [m, m, rad].

    Raises:
        InputError: malformed TROIs or poses, or not one planner per TROI.
    """
    tt = np.asarray(trois, dtype=float)
    if tt.ndim != 2 or tt.shape[1] != 3 or len(tt) == 0:
        raise InputError("trois must be a non-empty list of (x, y, r)")
    if len(planners) != len(tt):
        raise InputError(f"plan_layers needs one planner per TROI, got {len(planners)} "
                         f"planners for {len(tt)} TROIs")
    cur = check_poses(start, "start pose")[0]
    xe = check_poses(end, "end pose")[0]
    plans = []
    for i, t in enumerate(tt):
        if i + 1 < len(tt):
            nx = tt[i + 1]
            dx, dy = nx[0] - t[0], nx[1] - t[1]
            yaw = math.atan2(dy, dx) if math.hypot(dx, dy) > 1e-12 else float(cur[2])
            km = np.array([0.5 * (t[0] + nx[0]), 0.5 * (t[1] + nx[1]), yaw])
        else:
            km = xe
        pl = planners[i].plan(cur, t, km)
        plans.append(pl)
        cur = pl.kmax
    return plans


def make_planner(algorithm: str, regions: Regions, **kwargs: Any) -> _Planner:
    """Planner for ``algorithm`` in {"a", "b", "c"}."""
    cls = {"a": DeterministicPlanner, "b": DecoupledPlanner, "c": CapmPlanner}.get(algorithm)
    if cls is None:
        raise ConfigError(f"unknown algorithm {algorithm!r}; valid: 'a', 'b', 'c'")
    return cls(regions, **kwargs)
