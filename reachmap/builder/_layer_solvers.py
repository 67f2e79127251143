"""The batch solvers of a layer, as the passes call them: ``solve(cells, seeds)`` ->
:class:`~reachmap.ik.IKResult` for the cells (m, 2) of the grid from seeds (m, s, nq).

R_m (EPMC, :meth:`_Solvers.manip`): aimed at the MPOI at each cell centre, or free in the
pointing cone; R_o (NSV, :meth:`_Solvers.view`): the TROI disc of radius r at each cell
centre. The thorough variants serve the closures, the others the frontier.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from reachmap.builder._config import BuildConfig
from reachmap.builder._layers import _cat_results
from reachmap.ik import (
    IKResult,
    PointAtResult,
    roll_variants,
    solve_pointat_batch,
    solve_pointat_clear_batch,
    solve_view_batch,
    solve_view_clear_batch,
    tool_roll_joints,
)
from reachmap.model.robot import RobotModel

Solver = Callable[[np.ndarray, np.ndarray], IKResult]
"""``solve(cells (m, 2), seeds (m, s, nq) [rad], NaN-padded) -> IKResult (m, s', ...)``."""


class _Solvers:
    """The solvers of one build's layers, on the grid with cell centres ``x``, ``y`` [m]."""

    def __init__(self, robot: RobotModel, cfg: BuildConfig, x: np.ndarray, y: np.ndarray,
                 pool_m: np.ndarray, robot_o: RobotModel | None = None) -> None:
        # robot: as R_m solves it (joints off the tool's chain held at their stow values,
        # RobotModel.for_map); robot_o: as R_o solves it (default: the same)
        self.robot, self.cfg, self.x, self.y = robot, cfg, x, y
        self.robot_o = robot if robot_o is None else robot_o
        self.pool_m = pool_m  # (k, nq) the R_m closures' restart pool
        self.roll = tool_roll_joints(robot)
        task = robot.config.task
        # aim offsets for the closure: the pointing tolerance lets the axis pass up to
        # d tan(tol) beside the MPOI; aiming 80% of that at eps_max in 8 directions reaches
        # cells that the exact point-at cannot
        e_aim = 0.8 * task.eps_max * math.tan(math.radians(task.pointing_tol_deg))
        ang = np.arange(8) * np.pi / 4
        self.aim_off = np.concatenate([np.zeros((1, 3)), np.stack(
            [e_aim * np.cos(ang), e_aim * np.sin(ang), np.zeros(8)], 1)], 0)

    def mpoi(self, cells: np.ndarray) -> np.ndarray:
        """The MPOIs (m, 3) [m] at the centres of cells (m, 2)."""
        return np.stack([self.x[cells[:, 0]], self.y[cells[:, 1]], np.zeros(len(cells))], 1)

    def troi(self, cells: np.ndarray, r: float) -> np.ndarray:
        """The TROI discs (m, 3) = (x, y, r) [m] at the centres of cells (m, 2)."""
        return np.stack([self.x[cells[:, 0]], self.y[cells[:, 1]], np.full(len(cells), r)], 1)

    # ----- R_m
    def manip(self, cells: np.ndarray, seeds: np.ndarray, iters: int | None = None,
              aim: bool = False, early: int = 0, cone: bool | None = None) -> IKResult:
        """EPMC batch solver (``iters`` default ``manip.pointat_iters``); with ``early`` > 0
        the first ``early`` seeds of every cell are also solved stopping at the first
        valid iterate. With ``cone`` (default ``manip.cone``) the aim direction is solved
        for inside the pointing cone, not aimed at the MPOI (or the aim offsets)."""
        robot, c = self.robot, self.cfg.manip
        iters = c.pointat_iters if iters is None else iters
        cone = c.cone if cone is None else cone
        tg = self.mpoi(cells)
        aims = None
        if aim:  # cycle the aim offsets over the seeds of each cell
            k = np.arange(seeds.shape[1]) % len(self.aim_off)
            aims = tg[:, None, :] + self.aim_off[k][None, :, :]
        if cone:
            # the cone's solver stops at the first point of the cone it reaches, often its
            # edge: each seed is solved once without margins and, for the local seeds
            # (all of them when ``early`` is 0), once keeping margins (robust witnesses,
            # which win the quality ranking where they are valid and free; from the pool's
            # far seeds they seldom do)
            sm = seeds[:, :early] if early > 0 else seeds
            res = solve_pointat_batch(robot, tg, sm, max_iter=iters, cone=True,
                                      cone_margins=c.cone_margins)
            ev = solve_pointat_batch(robot, tg, seeds, max_iter=iters, cone=True)
            res = _cat_results(res, ev)
        else:
            res = solve_pointat_batch(robot, tg, seeds, max_iter=iters, aims=aims)
        if early > 0 and c.closure_stop > 0:
            # near the body the converged solution often collides where the seed (a
            # witness nearby, or a perturbed copy) did not: also offer the first valid
            # iterate on the way from it
            e = min(early, seeds.shape[1])
            ev = solve_pointat_batch(robot, tg, seeds[:, :e], max_iter=iters,
                                     aims=None if aims is None else aims[:, :e],
                                     stop=c.closure_stop)
            res = _cat_results(res, ev)
        if len(self.roll) == 0 or not res.ok.any():
            return res
        # Joints that spin the tool about its axis leave EPMC unchanged but not collisions
        # or joint-limit margins: offer each solution at several roll angles, re-evaluated
        # exactly (no iteration) at the cell centre.
        n, s, nq = res.q.shape
        best = np.argmax(np.where(res.ok, res.quality, -np.inf), axis=1)
        has = res.ok.any(axis=1)
        Qb = res.q[np.arange(n), best]
        V = roll_variants(robot, Qb[has], self.roll, c.roll_variants)
        ev = solve_pointat_batch(robot, tg[has], V, max_iter=0)
        q = np.concatenate([res.q, np.full((n, V.shape[1], nq), np.nan)], axis=1)
        ok = np.concatenate([res.ok, np.zeros((n, V.shape[1]), bool)], axis=1)
        qual = np.concatenate([res.quality, np.full((n, V.shape[1]), -np.inf)], axis=1)
        dist = np.concatenate([res.distance, np.full((n, V.shape[1]), np.nan)], axis=1)
        ang = np.concatenate([res.angle, np.full((n, V.shape[1]), np.nan)], axis=1)
        q[has, s:] = ev.q
        ok[has, s:] = ev.ok
        qual[has, s:] = ev.quality
        dist[has, s:] = ev.distance
        ang[has, s:] = ev.angle
        return PointAtResult(q, ok, qual, dist, ang)

    def manip_strong(self, c: np.ndarray, sd: np.ndarray) -> IKResult:
        """The R_m closures' solver: more iterations, aim offsets, the early stop on the
        local seeds. The closure's seeds are the local ones (neighbours, their perturbed
        copies) then the pool; a collision retry's are all local."""
        m = self.cfg.manip
        n_pool = len(self.pool_m) if sd.shape[1] == (
            self.cfg.continuation.max_seeds + m.closure_perturb + len(self.pool_m)) else 0
        return self.manip(c, sd, m.closure_iters, aim=True, early=sd.shape[1] - n_pool,
                          cone=m.closure_cone)

    def manip_mirror(self, c: np.ndarray, sd: np.ndarray) -> IKResult:
        """The R_m mirror pass's solver: the mirrored witness as it is (no iteration), and
        solved from by the closures' solver."""
        ev = self.manip(c, sd, 0)
        res = self.manip_strong(c, sd)
        return _cat_results(ev, res)

    def manip_clear(self) -> Solver | None:
        """The clearance re-solve of colliding R_m cells (None: ``manip.clear_iters`` 0)."""
        if self.cfg.manip.clear_iters <= 0:
            return None

        def clear(c: np.ndarray, sd: np.ndarray) -> IKResult:
            return solve_pointat_clear_batch(self.robot, self.mpoi(c), sd,
                                             iters=self.cfg.manip.clear_iters)

        return clear

    # ----- R_o
    def view(self, r: float, iters: int, refine_iters: int, refine_seeds: int,
             occ_seeds: int, good: float | None = None) -> Solver:
        """NSV batch solver for the cells (m, 2) of the layer of radius r [m] (stops each
        solve at quality ``good``, default ``obs.view_good``; 0: at the first valid view)."""
        good = self.cfg.obs.view_good if good is None else good
        robot, ring = self.robot_o, self.cfg.obs.occlusion_ring

        def solve(cells: np.ndarray, seeds: np.ndarray) -> IKResult:
            return solve_view_batch(robot, self.troi(cells, r), seeds, max_iter=iters,
                                    good=good, refine_iters=refine_iters,
                                    refine_seeds=refine_seeds, occ_seeds=occ_seeds,
                                    n_ring=ring)

        return solve

    def view_frontier(self, r: float) -> Solver:
        """The R_o forward layers' frontier solver."""
        o = self.cfg.obs
        return self.view(r, o.view_iters, o.view_refine_iters, o.view_refine_seeds, 0)

    def view_strong(self, r: float) -> Solver:
        """The R_o forward layers' closure solver."""
        o = self.cfg.obs
        return self.view(r, o.closure_iters, o.closure_refine, o.closure_refine_seeds,
                         o.closure_occlusion_seeds)

    def view_continuation(self, r: float) -> Solver:
        """The solver of the later R_o passes on a finished layer: the closures'
        refinement after a short ascent."""
        o = self.cfg.obs
        return self.view(r, o.view_iters, o.closure_refine, o.closure_refine_seeds,
                         o.closure_occlusion_seeds)

    def view_adjacent(self, r: float) -> Solver:
        """The solver of retries from other layers' witnesses (backward pass, cascade):
        the closures' refinement, with more hidden views refined per cell."""
        o = self.cfg.obs
        return self.view(r, o.view_iters, o.closure_refine, o.closure_refine_seeds,
                         self.cfg.backward.occlusion_seeds)

    def view_miss(self, r: float) -> Callable[[np.ndarray, IKResult], np.ndarray]:
        """How near a failed NSV solve ended to valid: the min of its normalised margins
        where that is in [-obs.miss_window, 0), else -inf (a view that holds NSV but is
        hidden by the body, or one far off, is seldom a short jump from a valid one)."""
        delta, w = self.robot_o.config.task.delta, self.cfg.obs.miss_window

        def score(cells: np.ndarray, res: IKResult) -> np.ndarray:
            with np.errstate(invalid="ignore"):
                g = np.minimum(res.coverage_margin / r, (res.area_ratio - delta) / delta)
            return np.where((g < 0.0) & (g >= -w), g, -np.inf)

        return score

    def view_retry_options(self, r: float, iters: int) -> dict:
        """The R_o :class:`~reachmap.builder._flood._Flood` options of every R_o layer:
        distinct seeds, the clearance re-solve of colliding cells, near-miss retries and,
        with ``obs.collision_early``, the re-solve of colliding cells stopping at the first
        valid view (``iters``: the ascent of the closure solver it stands beside)."""
        o = self.cfg.obs
        clear = None
        if o.clear_iters > 0:
            def clear(cells: np.ndarray, seeds: np.ndarray) -> IKResult:
                return solve_view_clear_batch(self.robot_o, self.troi(cells, r), seeds,
                                              iters=o.clear_iters, n_ring=o.occlusion_ring)

        return dict(distinct=self.cfg.continuation.seed_distinct, clear=clear,
                    clear_seeds=o.clear_seeds,
                    miss_score=self.view_miss(r) if o.miss_points > 0 else None,
                    miss_points=o.miss_points, miss_copies=o.miss_copies,
                    early=self.view(r, iters, o.closure_refine, o.closure_refine_seeds,
                                    o.closure_occlusion_seeds, good=0.0)
                    if o.collision_early else None)
