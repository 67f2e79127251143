"""Build the inverse-reachability maps R_m and R_o of a robot on grids in B.

Algorithm (per map layer: R_m, then R_o for each TROI radius)
-------------------------------------------------------------
1. Forward sampling: random collision-free arm configurations; each one whose flame axis
   meets the ground near the EPMC band seeds the cell it hits (R_m), and each camera pose
   seeds the cell its optical axis meets (R_o). The samples also fix the grid extent
   ("everything the arm can reach") unless the grid config gives one.
2. Continuation (flood fill): the seeded cells are solved with the batch IK of
   :mod:`reachmap.ik`; then every infeasible cell next to a feasible one is solved from
   its feasible neighbours' witnesses, best quality first, until no new cell is found. A
   cell that failed is tried again whenever it gains a new feasible neighbour. R_o layer k
   is also seeded with the witnesses of layer k-1.
3. Backward pass (R_o): every border cell of layer k is retried from the witnesses of
   layers k+1 and k-1 nearby, then the layer is grown and closed again.
4. Branch pass (R_o): every border cell is also solved from the witnesses of its layer
   within a few cells that belong to another IK branch than its neighbours' witnesses
   (the flood keeps one witness per cell, so a second-best branch is lost inside a
   region, even where it would reach further out), then the layer grows and closes.
5. Mirror pass: if the arm is symmetric about B's x-z plane (found and confirmed by FK,
   :mod:`reachmap.symmetry`), every infeasible cell whose mirror cell (x, -y) is feasible
   is solved from the mirrored witness, and the layer is grown and closed again; the two
   halves of the grid were searched independently, so each fills the other's gaps.
6. Every candidate witness is checked within joint limits by the solver, against the real
   constraint at the cell *centre*, and (unless disabled) collision-free with coal; the
   collision-free candidate of best quality is kept.

Everything is deterministic for a given seed, so an interrupted build resumed from its
checkpoints (one per layer) produces the same map as an uninterrupted one.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields, replace
from datetime import datetime, timezone
from pathlib import Path

import numba as nb
import numpy as np
from scipy.ndimage import binary_dilation

from . import __version__
from .config import GridConfig
from .errors import ConfigError, ReachmapError
from .ik import (
    IKResult,
    roll_variants,
    solve_pointat_batch,
    solve_pointat_clear_batch,
    solve_view_batch,
    solve_view_clear_batch,
    tool_roll_joints,
)
from .kinematics import fk_batch
from .maps import SCHEMA_VERSION, ManipulationMap, ObservationMap, ReachMap
from .nsv import _area_ratio
from .robot import RobotModel
from .symmetry import mirror_index, mirror_signs

ProgressFn = Callable[[str, int, int, str], None]
_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


@dataclass(frozen=True)
class BuildConfig:
    """How a map is built (stored in the map's ``config_json`` under ``build``)."""

    grid: GridConfig = field(default_factory=GridConfig)
    collision: bool = True  # reject witnesses in collision (coal)
    seed: int = 0  # random seed of the forward samples
    n_samples: int = 200_000  # forward samples (before collision filtering)
    max_seeds: int = 8  # neighbour witnesses tried per frontier cell
    sample_seeds: int = 16  # nearest forward samples also tried per frontier cell
    sample_seeds_next_o: int = 4  # ... in the R_o layers after the first
    restarts_next_o: int = 0  # random restarts on R_o frontier cells after the first layer
    roll_variants: int = 12  # tool-roll angles tried for each EPMC solution
    restarts_m: int = 16  # random restarts tried on every R_m frontier cell
    restarts_o: int = 8  # random restarts tried on every R_o frontier cell
    closure_restarts_m: int = 128  # closure pass: restarts on every R_m border cell
    closure_iters_m: int = 150  # closure pass: LM iterations for R_m
    closure_restarts_o: int = 0  # closure pass: restarts on every R_o border cell
    closure_iters_o: int = 0  # closure pass: soft-min ascent iterations for R_o
    closure_refine_o: int = 30  # closure pass: max-min refinement steps (R_o)
    closure_refine_seeds_o: int = 6  # ... from the first this many seeds of a border cell
    closure_occlusion_seeds_o: int = 6  # ... of which this many hidden views are refined with
    #                                     the body's clearance of the view rays as a margin
    closure_stop_m: float = 0.1  # closure: also stop each R_m solve from a local seed at
    #                              the first iterate of this EPMC quality (0: off)
    closure_perturb_m: int = 16  # closure: perturbed copies of the best neighbour (R_m)
    closure_sigma_m: float = 0.4  # their standard deviation [rad] (escapes collisions)
    collision_retries: int = 2  # closure: rounds from perturbed copies of colliding solutions
    collision_early_o: bool = False  # ... before them, an R_o cell whose every valid view
    #                                 collides is solved again from the same seeds,
    #                                 stopping at the first valid view
    closure_perturb_o: int = 0  # closure: perturbed copies of the best neighbour (R_o)
    closure_sigma_o: float = 0.15  # their standard deviation [rad]
    miss_points_o: int = 1  # R_o closures: a border cell left without any valid view is
    #                         solved again from perturbed copies of this many of its best
    #                         end points (0: off) ...
    miss_window_o: float = 0.02  # ... those whose least normalised NSV margin is in
    #                              [-this, 0) (nearly valid, not hidden by the body)
    miss_copies_o: int = 8  # ... this many copies of each (standard deviation 0.15 rad)
    clear_iters_o: int = 30  # R_o closures: a border cell whose every valid view collides is
    #                          first solved again from its best clear_seeds_o views by this
    #                          many max-min steps with the arm's clearance from the body
    #                          (spheres, reachmap.clearance) as one more margin (0: off)
    clear_seeds_o: int = 4
    clear_iters_m: int = 0  # R_m closures: the same for a cell whose every EPMC solution
    #                          collides (max-min steps on the EPMC margins and the arm's
    #                          clearance; 0: off) ...
    clear_seeds_m: int = 4  # ... from its best this many colliding solutions
    margin: float = 0.15  # grid margin around the sampled reach [m]
    pointat_iters: int = 60  # Levenberg-Marquardt iterations for EPMC
    cone_m: bool = True  # R_m frontier: solve with the aim direction free inside the
    #                       pointing cone (ik._pointcone_one) instead of at the MPOI
    closure_cone_m: bool = True  # R_m closures: the same, instead of aiming at the MPOI
    #                              and at 8 points beside it
    cone_margins_m: tuple[float, float] = (0.25, 0.02)  # ... solved twice: once keeping
    #        these fractions of the band's and cone's half-widths and of the joints'
    #        half-ranges free (first, if it can; in the closures only from the local
    #        seeds, not from the restart pool), once in the full bounds
    view_iters: int = 10  # ascent iterations for NSV
    view_good: float = 0.05  # stop the NSV ascent at this quality
    occlusion_ring: int = 128  # body-occlusion test: samples on the TROI boundary circle
    backward_pass: bool = True  # retry R_o border cells from the adjacent radii's witnesses
    cross_layer_seeds: int = 4  # ... at most this many distinct ones per cell
    backward_close: bool = True  # ... then close the layer again
    backward_same_layer: int = 0  # ... and from this many distinct witnesses of the layer
    #                               itself (4, with 4 hidden views: +0.05 % cells, +19 s)
    backward_occlusion_seeds_o: int = 6  # ... refining this many hidden views per cell
    seed_distinct: float = 0.02  # seeds closer than this (max over joints) [rad] are one
    view_refine_iters: int = 30  # max-min refinement steps after a failed NSV ascent
    view_refine_seeds: int = 2  # ... for the first this many seeds of a frontier cell
    branch_seeds_o: int = 0  # last R_o pass: each border cell is also solved from up to this
    #                          many witnesses of its layer within branch_window cells that
    #                          differ by > branch_min_rad from all its neighbours' witnesses
    #                          (another IK branch nearby), then the layer grows and closes
    branch_window: int = 5  # [cells]
    branch_min_rad: float = 1.0  # [rad], in some joint
    turn_offsets: int = 2  # last R_o pass: each border cell is then also solved from its
    #                        neighbours' witnesses moved to the branch where the arm's joint
    #                        turn_joint is turned around: by this many offsets learnt from
    #                        the layers' own branch switches (see _turn_offsets; 0: off) ...
    turn_seeds: int = 2  # ... applied to this many distinct neighbour witnesses, both ways
    turn_joint: int = 0  # ... the joint (index in joint_names); the arm's first: its base
    turn_min_rad: float = 2.0  # ... a branch switch turns it by more than this [rad]
    mirror: bool = True  # arm symmetric about B's x-z plane (checked by FK): solve every
    #                      cell of each finished layer whose mirror cell is feasible from
    #                      the mirrored witness, then grow and close the layer again
    cascade_o: bool = True  # after the last passes, the witnesses they added seed the
    #                         adjacent radii again (down the radii, then up) where they are
    #                         of another branch than the layer's own witnesses within
    #                         cascade_window cells (> branch_min_rad in some joint), each layer
    #                         growing and closing from what it gains: the backward pass ran
    #                         before them, so a branch one of them finds at one radius
    #                         reaches the others (b1_z1: the arm over its shoulder, found at
    #                         r = 0.30 m by the last passes, serves the outer border of all)
    cascade_window: int = 4  # ... every infeasible cell within this many cells (max
    #                          norm) of a new witness and on the layer's border, from the
    #                          nearest distinct ones (the outer border moves outwards by
    #                          about 3 cells per radius step); then the layer grows from them
    floods: int = 1  # independent builds (flood f from seed + f, on the grid of the first)
    #                  merged cell by cell (reachmap.merge): each one's border differs a
    #                  little, and the union misses less; the build takes floods times as long

    def __post_init__(self) -> None:
        """Check every field against the type of its default: flags bool, counts and
        indices integers >= 0 (``n_samples`` >= 1), lengths, angles and fractions finite
        numbers >= 0, ``cone_margins_m`` two fractions in [0, 1).

        Raises:
            ConfigError: naming the field and what it must be.
        """
        if not isinstance(self.grid, GridConfig):
            raise ConfigError(f"build: grid must be a GridConfig, got {type(self.grid).__name__}")
        for f in fields(self):
            if f.name == "grid":
                continue
            v, d = getattr(self, f.name), f.default
            if isinstance(d, bool):
                if not isinstance(v, (bool, np.bool_)):
                    raise ConfigError(f"build: {f.name} must be true or false, got {v!r}")
            elif isinstance(d, int):
                if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 0:
                    raise ConfigError(f"build: {f.name} must be an integer >= 0, got {v!r}")
            elif isinstance(d, float):
                if (isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number))
                        or not math.isfinite(v) or v < 0):
                    raise ConfigError(f"build: {f.name} must be a finite number >= 0, got {v!r}")
            elif isinstance(d, tuple):
                ok = isinstance(v, (tuple, list)) and len(v) == len(d) and all(
                    isinstance(t, (int, float)) and not isinstance(t, bool) and 0 <= t < 1
                    for t in v)
                if not ok:
                    raise ConfigError(f"build: {f.name} must be {len(d)} fractions in [0, 1), "
                                      f"got {v!r}")
        if self.n_samples < 1:
            raise ConfigError(f"build: n_samples must be >= 1, got {self.n_samples}")
        if self.floods < 1:
            raise ConfigError(f"build: floods must be >= 1, got {self.floods}")

    def to_dict(self) -> dict:
        """The parameters as JSON values (tuples as lists, so that a dict read back from
        JSON compares equal, as the checkpoints' resume test does)."""
        d = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}
        d["grid"] = self.grid.to_dict()
        return d


@dataclass
class _Layer:
    feasible: np.ndarray  # (nx, ny) bool
    q: np.ndarray  # (nx, ny, nq)
    quality: np.ndarray  # (nx, ny)
    solves: int = 0
    seconds: float = 0.0
    seconds_closure: float = 0.0


@nb.njit(cache=True, parallel=True)
def _ratio_batch(T, pts, r, fx, fy, cx, cy, w, h):
    n = T.shape[0]
    out = np.empty(n)
    for i in nb.prange(n):
        out[i] = _area_ratio(T[i], fx, fy, cx, cy, w, h, pts[i, 0], pts[i, 1], r)
    return out


def _cat_results(*results: IKResult) -> IKResult:
    """Batch results for the same targets side by side: their seeds' solutions joined
    along the seed axis, (n, s1 + s2 + ..., ...)."""
    return IKResult(*(np.concatenate(parts, axis=1) for parts in zip(
        *((r.q, r.ok, r.quality, r.aux) for r in results), strict=True)))


def _grid_axis(lo: float, hi: float, res: float) -> np.ndarray:
    i0, i1 = math.floor(lo / res), math.ceil(hi / res)
    return np.round(np.arange(i0, i1 + 1) * res, 9)


def _cells_of(pts: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    res = x[1] - x[0]
    i = np.floor((pts[:, 0] - x[0]) / res + 0.5).astype(np.int64)
    j = np.floor((pts[:, 1] - y[0]) / res + 0.5).astype(np.int64)
    ok = (i >= 0) & (i < len(x)) & (j >= 0) & (j < len(y))
    return np.stack([i, j], 1), ok


def _group_seeds(cells: np.ndarray, Q: np.ndarray, per_cell: int, shape) -> tuple:
    """Unique cells and up to ``per_cell`` seed configurations for each."""
    if len(cells) == 0:
        return np.zeros((0, 2), np.int64), np.zeros((0, per_cell, Q.shape[1]))
    key = cells[:, 0] * shape[1] + cells[:, 1]
    order = np.argsort(key, kind="stable")
    key, Qs = key[order], Q[order]
    uniq, start, count = np.unique(key, return_index=True, return_counts=True)
    seeds = np.full((len(uniq), per_cell, Q.shape[1]), np.nan)
    for k in range(per_cell):
        has = count > k
        seeds[has, k] = Qs[start[has] + k]
    return np.stack([uniq // shape[1], uniq % shape[1]], 1), seeds


def _best_points(Q: np.ndarray, score: np.ndarray, rows: np.ndarray, n: int) -> np.ndarray:
    """Of the solutions Q (m, s, nq) with scores (m, s), the ``n`` best-scored of each row
    in ``rows`` (k,), best first: (k, n', nq), NaN where the score is not finite."""
    top = np.argsort(-score[rows], axis=1, kind="stable")[:, :n]
    base = Q[rows[:, None], top]
    base[~np.isfinite(score[rows[:, None], top])] = np.nan
    return base


class _Flood:
    """Continuation over one grid layer with a batch solver."""

    def __init__(self, shape: tuple[int, int], nq: int,
                 solve: Callable[[np.ndarray, np.ndarray], IKResult],
                 collide: Callable[[np.ndarray], np.ndarray] | None, max_seeds: int,
                 extra: Callable[[np.ndarray], np.ndarray] | None = None,
                 limits: tuple[np.ndarray, np.ndarray] | None = None, perturb: int = 0,
                 perturb_sigma: float = 0.4, collision_retries: int = 0,
                 retry_sigma: float = 0.15, retry_copies: int = 4, distinct: float = 0.0,
                 miss_score: Callable[[np.ndarray, IKResult], np.ndarray] | None = None,
                 miss_points: int = 1, miss_copies: int = 8,
                 early: Callable[[np.ndarray, np.ndarray], IKResult] | None = None,
                 clear: Callable[[np.ndarray, np.ndarray], IKResult] | None = None,
                 clear_seeds: int = 4):
        self.shape = shape
        # with retries, a cell whose every valid solution collides is first solved from its
        # best clear_seeds colliding solutions with ``clear`` (a solver that climbs the
        # arm's clearance from the body as one more margin)
        self.clear = clear
        self.clear_seeds = clear_seeds
        # with retries, a cell whose every valid solution collides is first solved again
        # from the same seeds with ``early`` (a solver that stops at the first valid
        # iterate: near a collision-free seed, before the solution climbs into the body)
        self.early = early
        # near misses: miss_score(cells, res) (m, s) ranks the end points of failed solves
        # (larger: closer to valid); with retries, the best miss_points of a cell that is
        # still infeasible are perturbed and solved again like colliding solutions
        self.miss_score = miss_score
        self.miss_points = miss_points
        self.miss_copies = miss_copies
        self.distinct = distinct  # neighbour seeds closer than this [rad] count once
        self.collision_retries = collision_retries  # rounds for cells whose solutions collide
        self.retry_sigma = retry_sigma  # perturbation of a colliding solution [rad]
        self.retry_copies = retry_copies  # perturbed copies of each colliding solution
        self.extra = extra
        self.limits = limits
        self.perturb = perturb
        self.perturb_sigma = perturb_sigma
        self.solve = solve
        self.collide = collide
        self.max_seeds = max_seeds
        self.layer = _Layer(np.zeros(shape, bool), np.full(shape + (nq,), np.nan),
                            np.full(shape, -np.inf))
        self.seen = np.zeros(shape, np.int64)  # feasible-neighbour count at the last attempt
        self.extra_done = np.zeros(shape, bool)  # the fixed extra seeds were tried already
        # feasible-neighbour count when the closure last tried the cell (-1: never); a
        # border cell is tried again once it has more feasible neighbours
        self.closed_cnt = np.full(shape, -1, np.int64)

    def attempt(self, cells: np.ndarray, seeds: np.ndarray, retries: int = 0,
                misses: bool = True) -> np.ndarray:
        """Solve cells from seeds; keep improvements. Returns the newly feasible mask (m,).

        With ``retries`` > 0, a cell whose every valid solution collides is solved again
        from perturbed copies of those solutions (up to ``retries`` rounds), and, with
        ``misses`` and a ``miss_score``, a cell without any valid solution once from
        perturbed copies of its best end points.
        """
        if len(cells) == 0:
            return np.zeros(0, bool)
        res = self.solve(cells, seeds)
        self.layer.solves += int(np.isfinite(seeds[:, :, 0]).sum())
        i, j = cells[:, 0], cells[:, 1]
        rows = np.arange(len(cells))
        qual = np.where(res.ok, res.quality, -np.inf)
        if self.collide is None:
            best = np.argmax(qual, axis=1)
        else:
            # collision checks are the serial part: check candidates best-first, one round
            # per rank, and only for cells that would improve
            order = np.argsort(-qual, axis=1, kind="stable")
            best = np.full(len(cells), -1)
            pending = np.isfinite(qual[rows, order[:, 0]]) & (
                qual[rows, order[:, 0]] > self.layer.quality[i, j])
            for rank in range(qual.shape[1]):
                idx = np.nonzero(pending)[0]
                if len(idx) == 0:
                    break
                cand = order[idx, rank]
                valid = np.isfinite(qual[idx, cand]) & (
                    qual[idx, cand] > self.layer.quality[i[idx], j[idx]])
                pending[idx[~valid]] = False
                idx, cand = idx[valid], cand[valid]
                if len(idx) == 0:
                    break
                free = ~self.collide(res.q[idx, cand])
                best[idx[free]] = cand[free]
                pending[idx[free]] = False
            stuck = (best < 0) & res.ok.any(axis=1)  # masked once the layer is updated
            qual_ok = np.where(res.ok, res.quality, -np.inf)
            qual = np.where(best[:, None] >= 0, qual, -np.inf)
            best = np.maximum(best, 0)
        bq = qual[rows, best]
        better = bq > self.layer.quality[i, j]
        new = better & ~self.layer.feasible[i, j]
        ib, jb = i[better], j[better]
        self.layer.feasible[ib, jb] = True
        self.layer.quality[ib, jb] = bq[better]
        self.layer.q[ib, jb] = res.q[rows[better], best[better]]
        if retries <= 0:
            return new
        parts = []  # (cells to retry, their base points (m, b, nq), keep the bases)
        if self.collide is not None:
            stuck &= ~self.layer.feasible[i, j]
            if stuck.any() and self.clear is not None:
                idx = np.nonzero(stuck)[0]
                base = _best_points(res.q, qual_ok, idx, self.clear_seeds)
                with self.solving_with(self.clear):
                    new[idx] |= self.attempt(cells[idx], base)
                stuck &= ~self.layer.feasible[i, j]
            if stuck.any() and self.early is not None:
                idx = np.nonzero(stuck)[0]
                with self.solving_with(self.early):
                    new[idx] |= self.attempt(cells[idx], seeds[idx])
                stuck &= ~self.layer.feasible[i, j]
            if stuck.any():
                # every solution found collides: the collision-free ones are often close
                # by (a link grazing the body), so restart from perturbed copies of them
                idx = np.nonzero(stuck)[0]
                parts.append((idx, _best_points(res.q, qual_ok, idx, 4), True))
        if misses and self.miss_score is not None:
            # no valid solution at all: the end points nearest to valid are often a short
            # jump from a valid one (a thin feasible set beside a local optimum); one round
            sc = self.miss_score(cells, res)
            sc[~np.isfinite(sc)] = -np.inf  # NaN too
            miss = ~self.layer.feasible[i, j] & ~res.ok.any(axis=1) & np.isfinite(sc).any(
                axis=1)
            idx = np.nonzero(miss)[0]
            if len(idx):
                parts.append((idx, _best_points(res.q, sc, idx, self.miss_points), False))
        for idx, base, keep_base in parts:
            rng = np.random.default_rng(len(idx) * 7919 + retries)
            c = self.retry_copies if keep_base else self.miss_copies
            P = base[:, :, None, :] + rng.normal(0.0, self.retry_sigma,
                                                 base.shape[:2] + (c, base.shape[2]))
            if self.limits is not None:
                P = np.clip(P, *self.limits)
            if keep_base:
                P = np.concatenate([base[:, :, None, :], P], axis=2)
            P = P.reshape(len(idx), -1, base.shape[2])
            new[idx] |= self.attempt(cells[idx], P, retries - 1, misses=False)
        return new

    def resume(self, lay: _Layer) -> None:
        """Continue from a copy of a finished layer: grow only where a new cell adds a
        neighbour, close only border cells that gain one (the earlier closure tried the
        others)."""
        self.layer = _Layer(lay.feasible.copy(), lay.q.copy(), lay.quality.copy(),
                            lay.solves, lay.seconds, lay.seconds_closure)
        self.seen = self._neighbour_count()
        self.closed_cnt = self.seen.copy()

    @contextmanager
    def solving_with(self, solve: Callable[[np.ndarray, np.ndarray], IKResult]
                     ) -> Iterator[None]:
        """Use ``solve`` as the batch solver inside the ``with`` block."""
        old, self.solve = self.solve, solve
        try:
            yield
        finally:
            self.solve = old

    def _neighbour_count(self) -> np.ndarray:
        # feasible cells in each 3 x 3 window (sums along one axis, then the other), less
        # the centre; counted in uint8 (at most 9)
        f = self.layer.feasible.view(np.uint8)
        col = f.copy()
        col[1:] += f[:-1]
        col[:-1] += f[1:]
        c = col.copy()
        c[:, 1:] += col[:, :-1]
        c[:, :-1] += col[:, 1:]
        c -= f
        return c.astype(np.int64)

    def neighbour_seeds(self, cells: np.ndarray, include_self: bool = False) -> np.ndarray:
        """Distinct witnesses of the feasible neighbours of ``cells``, best quality first
        (m, max_seeds, nq), NaN-padded."""
        offs = ([(0, 0)] if include_self else []) + _NEIGHBOURS
        Qn, Sn = _witnesses(self.layer, cells, offs)
        if self.distinct > 0:
            return _distinct(Qn, Sn, self.max_seeds, self.distinct)
        order = np.argsort(-Sn, axis=1, kind="stable")[:, : self.max_seeds]
        return np.take_along_axis(Qn, order[:, :, None], axis=1)

    def border(self) -> np.ndarray:
        """Infeasible cells with at least one feasible neighbour, (m, 2)."""
        return np.argwhere((~self.layer.feasible) & (self._neighbour_count() > 0))

    def close(self, strong: Callable[[np.ndarray], IKResult] | None, pool: np.ndarray,
              progress: Callable[[int], None] | None = None, rounds: int = 4) -> None:
        """Closure: hit every border cell with many restarts, grow again, repeat.

        ``strong(cells, seeds)`` is a slower, more thorough solver (more iterations);
        ``pool`` (k, nq) are restart configurations tried on every border cell.
        """
        t0 = time.perf_counter()
        try:
            self._close(strong, pool, progress, rounds)
        finally:
            self.layer.seconds_closure += time.perf_counter() - t0

    def _close(self, strong, pool, progress, rounds) -> None:
        for _ in range(rounds):
            cnt = self._neighbour_count()
            cells = self.border()
            ci, cj = cells[:, 0], cells[:, 1]
            cells = cells[self.closed_cnt[ci, cj] < cnt[ci, cj]]
            if len(cells) == 0:
                return
            self.closed_cnt[cells[:, 0], cells[:, 1]] = cnt[cells[:, 0], cells[:, 1]]
            nbr = self.neighbour_seeds(cells)
            parts = [nbr]
            if self.perturb > 0 and self.limits is not None:
                # local restarts around the best neighbour witness: near the body the
                # collision-free solutions are thin sets next to colliding ones
                rng = np.random.default_rng(len(cells))
                lo, hi = self.limits
                P = nbr[:, :1] + rng.normal(0.0, self.perturb_sigma,
                                            (len(cells), self.perturb, nbr.shape[2]))
                parts.append(np.clip(P, lo, hi))
            if len(pool):  # last: the solver may treat the local seeds before it apart
                parts.append(np.broadcast_to(pool, (len(cells),) + pool.shape))
            seeds = np.concatenate(parts, axis=1)
            with self.solving_with(strong or self.solve):
                new = self.attempt(cells, seeds, self.collision_retries)
            if not new.any():
                return
            self.run(progress)

    def run(self, progress: Callable[[int], None] | None = None) -> None:
        """Grow from the feasible cells until no frontier cell becomes feasible."""
        while True:
            cnt = self._neighbour_count()
            front = (~self.layer.feasible) & (cnt > self.seen)
            cells = np.argwhere(front)
            if len(cells) == 0:
                return
            self.seen[front] = cnt[front]
            self.attempt(cells, self.neighbour_seeds(cells))
            if self.extra is not None:
                # the extra seeds of a cell never change: try them once, only where the
                # neighbours' witnesses failed
                i, j = cells[:, 0], cells[:, 1]
                rest = cells[~self.layer.feasible[i, j] & ~self.extra_done[i, j]]
                self.extra_done[rest[:, 0], rest[:, 1]] = True
                if len(rest):
                    self.attempt(rest, self.extra(rest))
            if progress is not None:
                progress(int(self.layer.feasible.sum()))


class _FreeCache:
    """``robot.collides`` that remembers the configurations it found collision-free.

    The first attempt of every R_o layer after the first re-offers the previous layer's
    witnesses unchanged; they were checked already, so they are not checked again.
    """

    def __init__(self, collides: Callable[[np.ndarray], np.ndarray]) -> None:
        self.collides = collides
        self.free: set[bytes] = set()

    def __call__(self, Q: np.ndarray) -> np.ndarray:
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        keys = [row.tobytes() for row in Q]
        todo = np.array([k not in self.free for k in keys], dtype=bool)
        out = np.zeros(len(Q), dtype=bool)
        if todo.any():
            out[todo] = self.collides(Q[todo])
            self.free.update(k for k, t, c in zip(keys, todo, out, strict=True) if t and not c)
        return out


class _SampleSeeds:
    """Extra seeds for a frontier cell: the forward samples whose ground hit lies nearest
    its centre, plus a fixed set of random restarts (the same for every cell)."""

    def __init__(self, hits: np.ndarray, Q: np.ndarray, x: np.ndarray, y: np.ndarray, k: int,
                 restarts: np.ndarray | None = None):
        from scipy.spatial import cKDTree

        self.Q, self.x, self.y = Q, x, y
        self.restarts = restarts
        self.k = min(k, len(Q))
        self.tree = cKDTree(hits[:, :2]) if len(Q) else None

    def __call__(self, cells: np.ndarray) -> np.ndarray:
        nq = self.Q.shape[1]
        out = np.full((len(cells), 0, nq), np.nan)
        if self.tree is not None and self.k > 0:
            pts = np.stack([self.x[cells[:, 0]], self.y[cells[:, 1]]], 1)
            _, idx = self.tree.query(pts, k=self.k)
            out = self.Q[np.asarray(idx).reshape(len(cells), self.k)]
        if self.restarts is not None and len(self.restarts):
            R = np.broadcast_to(self.restarts, (len(cells),) + self.restarts.shape)
            out = np.concatenate([out, R], axis=1)
        return out


def _free_samples(collides: Callable[[np.ndarray], np.ndarray] | None, Q: np.ndarray,
                  used: np.ndarray, n_lead: int) -> np.ndarray:
    """Which forward samples the build keeps: collision-free ones among the ``used``
    samples and among the leading samples, enough of them for ``n_lead`` collision-free
    ones (restarts). Only those are checked, so the kept samples, in their order, are the
    same as if every sample had been checked.

    Args:
        collides: ``robot.collides`` (None: collisions ignored, every sample is free).
        Q: samples [rad], shape (n, nq).
        used: bool, shape (n,): the samples with a ground hit.
        n_lead: collision-free leading samples wanted.

    Returns:
        bool, shape (n,): checked and collision-free (False for samples not checked).
    """
    n = len(Q)
    checked = np.zeros(n, dtype=bool)
    free = np.zeros(n, dtype=bool)
    todo = used.copy()
    lead = min(n, 2 * n_lead + 64)
    while True:
        todo[:lead] = True
        todo &= ~checked  # a longer lead checks only the samples not checked yet
        idx = np.nonzero(todo)[0]
        free[idx] = True if collides is None else ~collides(Q[idx])
        checked |= todo
        if lead == n or free[:lead].sum() >= n_lead:
            return free
        lead = min(n, 2 * lead)


def _stage_path(ckpt: Path, name: str) -> Path:
    return ckpt / f"{name}.npz"


def _save_stage(ckpt: Path, name: str, layer: _Layer) -> None:
    """Write one layer's checkpoint atomically (temporary file, fsync, rename)."""
    tmp = ckpt / f".{name}.tmp.npz"
    try:
        np.savez(tmp, feasible=layer.feasible, q=layer.q, quality=layer.quality,
                 stats=np.array([layer.solves, layer.seconds]))
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, _stage_path(ckpt, name))
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise ReachmapError(f"cannot write checkpoint {tmp}: {err.strerror or err}") from err


def _load_stage(ckpt: Path, name: str, shape, nq: int) -> _Layer | None:
    p = _stage_path(ckpt, name)
    if not p.is_file():
        return None
    try:
        with np.load(p, allow_pickle=False) as z:
            lay = _Layer(z["feasible"].astype(bool), z["q"].astype(float),
                         z["quality"].astype(float), int(z["stats"][0]), float(z["stats"][1]))
    except (OSError, ValueError, KeyError):
        return None  # a damaged checkpoint is recomputed
    if lay.feasible.shape != tuple(shape) or lay.q.shape != tuple(shape) + (nq,):
        return None
    return lay


def _distinct(Q: np.ndarray, S: np.ndarray, n: int, tol: float) -> np.ndarray:
    """Per row, the best-scored seeds that differ pairwise by more than ``tol`` [rad] in
    some joint, at most ``n``: (m, k, nq) seeds Q, (m, k) scores S -> (m, n, nq), NaN-padded.
    """
    m, k, nq = Q.shape
    order = np.argsort(-S, axis=1, kind="stable")
    Q = np.take_along_axis(Q, order[:, :, None], axis=1)
    keep = np.isfinite(Q[:, :, 0])
    for t in range(1, k):
        near = np.max(np.abs(Q[:, :t] - Q[:, t:t + 1]), axis=2) <= tol  # (m, t)
        keep[:, t] &= ~np.any(near & keep[:, :t], axis=1)
    out = np.full((m, n, nq), np.nan)
    rank = np.cumsum(keep, axis=1) - 1
    sel = keep & (rank < n)
    rows, cols = np.nonzero(sel)
    out[rows, rank[rows, cols]] = Q[rows, cols]
    return out


def _witnesses(lay: _Layer, cells: np.ndarray,
               offs: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Witnesses Q (m, len(offs), nq) and their qualities S (m, len(offs)) of the cells at
    the offsets ``offs`` from ``cells`` (m, 2) in ``lay``; NaN / -inf where infeasible or
    off the grid."""
    nx, ny = lay.feasible.shape
    Q = np.full((len(cells), len(offs), lay.q.shape[2]), np.nan)
    S = np.full((len(cells), len(offs)), -np.inf)
    for k, (di, dj) in enumerate(offs):
        i, j = cells[:, 0] + di, cells[:, 1] + dj
        inb = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        ii, jj = i[inb], j[inb]
        f = lay.feasible[ii, jj]
        idx = np.nonzero(inb)[0][f]
        Q[idx, k] = lay.q[ii[f], jj[f]]
        S[idx, k] = lay.quality[ii[f], jj[f]]
    return Q, S


def _new_witnesses(after: _Layer, before: _Layer) -> np.ndarray:
    """Cells (nx, ny) bool whose witness in ``after`` is not the one in ``before``
    (newly feasible or replaced)."""
    same = np.all(after.q == before.q, axis=-1)  # NaN (infeasible) is never the same
    return after.feasible & ~same


def _dilate(mask: np.ndarray, w: int) -> np.ndarray:
    """Cells (nx, ny) bool within ``w`` cells (max norm) of a True cell of ``mask``."""
    return binary_dilation(mask, structure=np.ones((2 * w + 1, 2 * w + 1), bool))


def _window_seeds(lay: _Layer, cells: np.ndarray, w: int, n: int, tol: float) -> np.ndarray:
    """Distinct witnesses of ``lay`` within ``w`` cells (max norm) of ``cells`` (m, 2),
    nearest first (then best quality): (m, n, nq), NaN-padded."""
    offs = sorted(((di, dj) for di in range(-w, w + 1) for dj in range(-w, w + 1)),
                  key=lambda o: (o[0] ** 2 + o[1] ** 2, o))
    Q, S = _witnesses(lay, cells, offs)
    dist = np.array([math.hypot(*o) for o in offs])
    score = np.where(np.isfinite(S), -dist[None, :] + 1e-3 * np.tanh(S), -np.inf)
    top = np.argsort(-score, axis=1, kind="stable")[:, : 4 * n]  # the nearest 4 n first
    return _distinct(np.take_along_axis(Q, top[:, :, None], axis=1),
                     np.take_along_axis(score, top, axis=1), n, tol)


def _layer_seeds(layers: list[_Layer], cells: np.ndarray, n: int, tol: float) -> np.ndarray:
    """Distinct witnesses of ``cells`` (m, 2) and their 8-neighbours in ``layers`` (at
    least one), best quality first: (m, n, nq), NaN-padded."""
    parts = [_witnesses(lay, cells, [(0, 0)] + _NEIGHBOURS) for lay in layers]
    return _distinct(np.concatenate([q for q, _ in parts], axis=1),
                     np.concatenate([sc for _, sc in parts], axis=1), n, tol)


def _branch_seeds(lay: _Layer, cells: np.ndarray, window: int, min_rad: float, n: int,
                  chunk: int = 2048) -> np.ndarray:
    """Seeds from another IK branch nearby, (m, n, nq), NaN-padded, for cells (m, 2).

    Candidates are the witnesses of ``lay`` within ``window`` cells (Chebyshev, beyond the
    8-neighbours) that differ by more than ``min_rad`` [rad] in some joint from every
    witness of the cell's 8-neighbours: the best-quality one, then the best one more than
    0.3 rad from it (n = 2). The flood carries one witness per cell, so a branch that is
    second best inside a region is lost there; this offers it back at the border.
    """
    nq = lay.q.shape[2]
    out = np.full((len(cells), n, nq), np.nan)
    offs = [(a, b) for a in range(-window, window + 1) for b in range(-window, window + 1)
            if max(abs(a), abs(b)) > 1]
    for c0 in range(0, len(cells), chunk):
        c = cells[c0:c0 + chunk]
        loc, _ = _witnesses(lay, c, _NEIGHBOURS)  # (m, 8, nq)
        Qw, Sw = _witnesses(lay, c, offs)  # (m, w, nq), (m, w)
        with np.errstate(invalid="ignore"):
            d = np.abs(Qw[:, :, None, :] - loc[:, None, :, :]).max(-1)  # (m, w, 8)
        d = np.where(np.isnan(d), np.inf, d).min(-1)
        S = np.where((d > min_rad) & np.isfinite(Sw), Sw, -np.inf)
        rows = np.arange(len(c))
        for k in range(n):
            b = np.argmax(S, axis=1)
            ok = np.isfinite(S[rows, b])
            q = Qw[rows, b]
            out[c0 + rows[ok], k] = q[ok]
            with np.errstate(invalid="ignore"):
                near = np.abs(Qw - q[:, None, :]).max(-1) <= 0.3
            S = np.where(near | ~ok[:, None], -np.inf, S)
    return out


def _turn_offsets(layers: list[_Layer], joint: int, min_turn: float, min_rad: float,
                  n: int) -> np.ndarray:
    """The ``n`` most frequent offsets (k <= n, nq) [rad] between two IK branches that
    differ by a turn of ``joint``, learnt from the branch switches of ``layers``.

    A branch switch is a pair of 8-adjacent feasible cells of a layer whose witnesses
    differ by more than ``min_turn`` in ``joint``. Each difference is oriented (the first
    other joint that differs by more than ``min_rad`` positive, else the turn) and
    grouped by which other joints differ by more than ``min_rad`` and in which direction;
    the offset of a group is the median of its differences (the turn as a magnitude).
    At the default robot's border the flood holds one branch (the Z1's shoulder at its
    upper limit) where another build holds the other (base turned half a turn, shoulder
    at its lower limit): neither is reached from the other's witnesses by the solver.
    """
    parts = []
    for lay in layers:
        F, Q = lay.feasible, lay.q
        nx, ny = F.shape
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            a = (slice(0, nx - di), slice(max(0, -dj), ny - max(0, dj)))
            b = (slice(di, nx), slice(max(0, dj), ny + min(0, dj)))
            ok = F[a] & F[b]
            d = Q[b][ok] - Q[a][ok]
            parts.append(d[np.abs(d[:, joint]) > min_turn])
    nq = layers[0].q.shape[2] if layers else 0
    D = np.concatenate(parts) if parts else np.zeros((0, nq))
    if len(D) == 0 or n <= 0:
        return np.zeros((0, nq))
    rest = np.delete(D, joint, axis=1)
    big = np.abs(rest) > min_rad
    first = np.argmax(big, axis=1)
    sign = np.where(big.any(axis=1), np.sign(rest[np.arange(len(D)), first]),
                    np.sign(D[:, joint]))
    rest *= sign[:, None]
    D[:, joint] = np.abs(D[:, joint])
    key = ((np.sign(rest) * big).astype(np.int64) + 1) @ (3 ** np.arange(rest.shape[1]))
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    offs = []
    for g in np.argsort(-cnt, kind="stable")[:n]:
        sel = inv == g
        offs.append(np.insert(np.median(rest[sel], axis=0), joint,
                              np.median(D[sel, joint])))
    return np.array(offs)


def _turn_seeds(base: np.ndarray, offsets: np.ndarray, joint: int, lower: np.ndarray,
                upper: np.ndarray) -> np.ndarray:
    """Seeds (m, b * 2k, nq) from witnesses ``base`` (m, b, nq) moved by each of the
    ``offsets`` (k, nq) forwards and backwards: the turn of ``joint`` goes the way that
    stays within its limits (else the one that leaves them less), then everything is
    clipped to the limits. NaN rows stay NaN."""
    out = []
    for o in offsets:
        for s in (1.0, -1.0):
            P = base + s * o
            v = base[..., joint]
            up, dn = v + o[joint], v - o[joint]
            P[..., joint] = np.where(up <= upper[joint], up, np.where(
                dn >= lower[joint], dn, np.where(up - upper[joint] < lower[joint] - dn,
                                                 up, dn)))
            out.append(P)
    P = np.clip(np.stack(out, axis=2), lower, upper)
    return P.reshape(base.shape[0], -1, base.shape[2])


def _mirror_fill(fl: _Flood, signs: np.ndarray, jm: np.ndarray, retries: int,
                 close: Callable[[], None],
                 solve: Callable[[np.ndarray, np.ndarray], IKResult] | None = None,
                 rounds: int = 10) -> int:
    """Solve the infeasible cells of ``fl``'s layer whose mirror cell (column ``jm[j]``
    of column j; -1: none) is feasible from the mirrored witness ``signs * q`` (with
    ``solve``, default the layer's solver), grow the layer from the new cells and
    ``close()`` it; repeat (at most ``rounds`` times) while that adds cells whose mirror
    cells were not tried yet. Every candidate is checked like any other. Returns the
    number of cells added."""
    lay = fl.layer
    n0 = int(lay.feasible.sum())
    has = jm >= 0
    tried = np.zeros(fl.shape, bool)
    for _ in range(rounds):
        src = np.zeros(fl.shape, bool)
        src[:, has] = lay.feasible[:, jm[has]]
        cells = np.argwhere(src & ~lay.feasible & ~tried)
        if len(cells) == 0:
            break
        tried[cells[:, 0], cells[:, 1]] = True
        seeds = lay.q[cells[:, 0], jm[cells[:, 1]]] * signs
        if fl.limits is not None:
            seeds = np.clip(seeds, *fl.limits)
        with fl.solving_with(solve or fl.solve):
            new = fl.attempt(cells, seeds[:, None, :], retries)
        if not new.any():
            break
        fl.run()
        close()
    return int(lay.feasible.sum()) - n0


def build_maps(robot: RobotModel, urdf_text: str, toml_text: str, robot_sha256: str,
               cfg: BuildConfig = BuildConfig(),  # noqa: B008
               progress: ProgressFn | None = None,
               checkpoint_dir: str | os.PathLike | None = None) -> ReachMap:
    """Build both maps of ``robot``.

    With ``cfg.floods`` = n > 1, n independent builds (seeds ``cfg.seed`` ... ``cfg.seed +
    n - 1``, every one on the grid that the first one's forward samples fix) are merged
    cell by cell (:func:`reachmap.merge.merge_maps`); the first is the build that
    ``floods`` = 1 makes.

    Args:
        robot: the robot model.
        urdf_text, toml_text, robot_sha256: the robot's source texts and their hash, stored
            in the map so that it alone suffices to re-check every witness.
        cfg: build parameters.
        progress: called as ``progress(stage, done, total, info)``; ``done``/``total``
            count layers (1 + number of radii, times ``floods``).
        checkpoint_dir: folder for per-layer checkpoints; a build restarted with the same
            folder, robot and config resumes where it stopped (flood f > 0 in its
            sub-folder ``flood_f``).
    """
    if cfg.floods == 1:
        return _build_one(robot, urdf_text, toml_text, robot_sha256, cfg, progress,
                          checkpoint_dir)
    from .merge import merge_maps

    t0 = time.perf_counter()
    n = cfg.floods
    parts: list[ReachMap] = []
    for f in range(n):
        sub = replace(cfg, floods=1, seed=cfg.seed + f)
        if f > 0:  # on the first flood's grid (its cell centres, moved a quarter cell
            # inwards: _grid_axis rounds them outwards to the same centres)
            x0, x1, y0, y1 = parts[0].extra["extent"]
            e = 0.25 * cfg.grid.resolution
            sub = replace(sub, grid=replace(cfg.grid, extent=(x0 + e, x1 - e, y0 + e, y1 - e)))
        prog = None
        if progress is not None:
            def prog(stage: str, done: int, total: int, info: str, f: int = f) -> None:
                progress(f"flood {f + 1}/{n}, {stage}", done + f * total, n * total, info)
        ck = None
        if checkpoint_dir is not None:
            ck = Path(checkpoint_dir) if f == 0 else Path(checkpoint_dir) / f"flood_{f}"
        parts.append(_build_one(robot, urdf_text, toml_text, robot_sha256, sub, prog, ck))
    m = merge_maps(parts)
    m.config["build"] = cfg.to_dict()
    m.extra["seconds_total"] = time.perf_counter() - t0
    m.extra["flood_seeds"] = [cfg.seed + f for f in range(n)]
    return m


def _build_one(robot: RobotModel, urdf_text: str, toml_text: str, robot_sha256: str,
               cfg: BuildConfig, progress: ProgressFn | None,
               checkpoint_dir: str | os.PathLike | None) -> ReachMap:
    """One build (one flood) of both maps: :func:`build_maps` with ``cfg.floods`` = 1."""
    t_start = time.perf_counter()
    task, cam = robot.config.task, robot.config.camera
    grid = cfg.grid
    radii = grid.radii
    nq = robot.nq
    rng = np.random.default_rng(cfg.seed)
    lo, hi = robot.chain.lower, robot.chain.upper
    Q = rng.uniform(lo, hi, size=(cfg.n_samples, nq))
    collide = _FreeCache(robot.collides) if cfg.collision else None

    # forward samples: flame axis hits, optical-axis hits (of every sample; only the
    # collision-free ones are kept below)
    Tt = fk_batch(robot.chain, robot.tool, Q)
    ax = Tt[:, :3, :3] @ robot.tool_axis
    tip = Tt[:, :3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -tip[:, 2] / ax[:, 2]
    hit_m = (ax[:, 2] < 0) & (t >= 0.5 * task.eps_min) & (t <= 1.5 * task.eps_max)
    P = tip[hit_m] + t[hit_m, None] * ax[hit_m]
    Tc = fk_batch(robot.chain, robot.camera, Q)
    zc = Tc[:, :3, 2]
    pc = Tc[:, :3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        tc = -pc[:, 2] / zc[:, 2]
    hit_o = (zc[:, 2] < -0.1) & (pc[:, 2] > 0)
    G = pc[hit_o] + tc[hit_o, None] * zc[hit_o]
    ratio = _ratio_batch(np.ascontiguousarray(Tc[hit_o]), np.ascontiguousarray(G[:, :2]),
                         float(radii[0]), cam.fx, cam.fy, cam.cx, cam.cy, float(cam.width),
                         float(cam.height))
    keep_o = np.isfinite(ratio) & (ratio >= 0.5 * task.delta)
    use_o = np.zeros(len(Q), dtype=bool)
    use_o[np.nonzero(hit_o)[0][keep_o]] = True
    n_restarts = max(cfg.restarts_m, cfg.restarts_o, cfg.restarts_next_o)
    n_lead = max(n_restarts, cfg.closure_restarts_m, cfg.closure_restarts_o)
    free = _free_samples(robot.collides if cfg.collision else None, Q, hit_m | use_o, n_lead)
    # the first collision-free samples: random restarts, the closures' restart pools
    lead = Q[np.nonzero(free)[0][:n_lead]]
    restarts = lead[:n_restarts].copy()
    P = P[free[hit_m]]
    Qm = Q[hit_m & free]
    G = G[keep_o][free[use_o]]
    Qo = Q[use_o & free]

    # left-right symmetry of the arm: the signs that mirror a configuration (None: none)
    # (a symmetric arm gets a grid symmetric about y = 0, with or without the mirror pass)
    signs = mirror_signs(robot.chain, [(robot.tool, robot.tool_axis), (robot.camera, None)])
    res = grid.resolution
    if grid.extent is None:
        # A disc whose image covers delta of the image subtends a solid angle of at least
        # delta W H cos^3(theta_c) / (fx fy) (theta_c: angle to the image corner), and a
        # disc of radius r at distance D subtends at most pi r^2 / D^2: so R_o lies within
        # D_max of the camera positions. Clip each sample's footprint to that distance.
        tan_c = math.hypot(cam.width / 2 / cam.fx, cam.height / 2 / cam.fy)
        omega = task.delta * cam.width * cam.height / (cam.fx * cam.fy) / (1 + tan_c**2) ** 1.5
        d_max = float(radii[-1]) * math.sqrt(math.pi / omega)
        Tk = Tc[use_o & free]
        pts = [P[:, :2], G[:, :2]]
        for u, v in ((0.0, 0.0), (cam.width, 0.0), (0.0, cam.height), (cam.width, cam.height)):
            ray_c = np.array([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0])
            ray = Tk[:, :3, :3] @ ray_c
            with np.errstate(divide="ignore", invalid="ignore"):
                s = -Tk[:, 2, 3] / ray[:, 2]
            good = (ray[:, 2] < 0) & np.isfinite(s)
            off = s[good, None] * ray[good, :2]
            dist = np.linalg.norm(off, axis=1, keepdims=True)
            off = off * np.minimum(1.0, d_max / np.maximum(dist, 1e-12))
            pts.append(Tk[good, :2, 3] + off)
        pts = np.concatenate(pts, 0)
        if len(pts) == 0:
            raise ReachmapError("no arm configuration reaches the ground: both maps are empty "
                                "(check body_height, the tool and the camera frames)")
        m = cfg.margin
        ext = (pts[:, 0].min() - m, pts[:, 0].max() + m, pts[:, 1].min() - m,
               pts[:, 1].max() + m)
        if signs is not None:  # a symmetric arm: a grid symmetric about y = 0
            e = max(-ext[2], ext[3])
            ext = (ext[0], ext[1], -e, e)
    else:
        ext = grid.extent
    x = _grid_axis(ext[0], ext[1], res)
    y = _grid_axis(ext[2], ext[3], res)
    shape = (len(x), len(y))
    jm = mirror_index(y) if signs is not None and cfg.mirror else None
    total = 1 + len(radii)

    ckpt = None
    if checkpoint_dir is not None:
        ckpt = Path(checkpoint_dir)
        ckpt.mkdir(parents=True, exist_ok=True)
        meta = {"robot_sha256": robot_sha256, "build": cfg.to_dict(), "x0": float(x[0]),
                "y0": float(y[0]), "shape": list(shape), "reachmap_version": __version__}
        mp = ckpt / "meta.json"
        if mp.is_file():
            try:
                old = json.loads(mp.read_text())
            except (OSError, ValueError):
                old = None
            if old != meta:  # another build: start over
                for f in ckpt.glob("*.npz"):
                    f.unlink()
        mp.write_text(json.dumps(meta, sort_keys=True))

    def report(stage: str, done: int, info: str = "") -> None:
        if progress is not None:
            progress(stage, done, total, info)

    # ----- R_m
    roll = tool_roll_joints(robot)

    # aim offsets for the closure: the pointing tolerance lets the axis pass up to
    # d tan(tol) beside the MPOI; aiming 80% of that at eps_max in 8 directions reaches
    # cells that the exact point-at cannot
    e_aim = 0.8 * task.eps_max * math.tan(math.radians(task.pointing_tol_deg))
    ang = np.arange(8) * np.pi / 4
    aim_off = np.concatenate([np.zeros((1, 3)), np.stack(
        [e_aim * np.cos(ang), e_aim * np.sin(ang), np.zeros(8)], 1)], 0)

    def mpoi(cells: np.ndarray) -> np.ndarray:
        """The MPOIs (m, 3) [m] at the centres of cells (m, 2)."""
        return np.stack([x[cells[:, 0]], y[cells[:, 1]], np.zeros(len(cells))], 1)

    def troi(cells: np.ndarray, r: float) -> np.ndarray:
        """The TROI discs (m, 3) = (x, y, r) [m] at the centres of cells (m, 2)."""
        return np.stack([x[cells[:, 0]], y[cells[:, 1]], np.full(len(cells), r)], 1)

    def solve_m(cells: np.ndarray, seeds: np.ndarray, iters: int = cfg.pointat_iters,
                aim: bool = False, early: int = 0, cone: bool = cfg.cone_m) -> IKResult:
        """EPMC batch solver; with ``early`` > 0 the first ``early`` seeds of every cell
        are also solved stopping at the first valid iterate. With ``cone`` the aim
        direction is solved for inside the pointing cone, not aimed at the MPOI (or the
        aim offsets)."""
        tg = mpoi(cells)
        aims = None
        if aim:  # cycle the aim offsets over the seeds of each cell
            k = np.arange(seeds.shape[1]) % len(aim_off)
            aims = tg[:, None, :] + aim_off[k][None, :, :]
        if cone:
            # the cone's solver stops at the first point of the cone it reaches, often its
            # edge: each seed is solved once without margins and, for the local seeds
            # (all of them when ``early`` is 0), once keeping margins (robust witnesses,
            # which win the quality ranking where they are valid and free; from the pool's
            # far seeds they seldom do)
            sm = seeds[:, :early] if early > 0 else seeds
            res = solve_pointat_batch(robot, tg, sm, max_iter=iters, cone=True,
                                      cone_margins=cfg.cone_margins_m)
            ev = solve_pointat_batch(robot, tg, seeds, max_iter=iters, cone=True)
            res = _cat_results(res, ev)
        else:
            res = solve_pointat_batch(robot, tg, seeds, max_iter=iters, aims=aims)
        if early > 0 and cfg.closure_stop_m > 0:
            # near the body the converged solution often collides where the seed (a
            # witness nearby, or a perturbed copy) did not: also offer the first valid
            # iterate on the way from it
            e = min(early, seeds.shape[1])
            ev = solve_pointat_batch(robot, tg, seeds[:, :e], max_iter=iters,
                                     aims=None if aims is None else aims[:, :e],
                                     stop=cfg.closure_stop_m)
            res = _cat_results(res, ev)
        if len(roll) == 0 or not res.ok.any():
            return res
        # Joints that spin the tool about its axis leave EPMC unchanged but not collisions
        # or joint-limit margins: offer each solution at several roll angles, re-evaluated
        # exactly (no iteration) at the cell centre.
        n, s, nq = res.q.shape
        best = np.argmax(np.where(res.ok, res.quality, -np.inf), axis=1)
        has = res.ok.any(axis=1)
        Qb = res.q[np.arange(n), best]
        V = roll_variants(robot, Qb[has], roll, cfg.roll_variants)
        ev = solve_pointat_batch(robot, tg[has], V, max_iter=0)
        q = np.concatenate([res.q, np.full((n, V.shape[1], nq), np.nan)], axis=1)
        ok = np.concatenate([res.ok, np.zeros((n, V.shape[1]), bool)], axis=1)
        qual = np.concatenate([res.quality, np.full((n, V.shape[1]), -np.inf)], axis=1)
        aux = np.concatenate([res.aux, np.full((n, V.shape[1], 2), np.nan)], axis=1)
        q[has, s:] = ev.q
        ok[has, s:] = ev.ok
        qual[has, s:] = ev.quality
        aux[has, s:] = ev.aux
        return IKResult(q, ok, qual, aux)

    report("R_m", 0, "forward sampling done")
    lay_m = _load_stage(ckpt, "manipulation", shape, nq) if ckpt else None
    if lay_m is None:
        t0 = time.perf_counter()
        clear_m = None
        if cfg.clear_iters_m > 0:
            def clear_m(c: np.ndarray, sd: np.ndarray) -> IKResult:
                return solve_pointat_clear_batch(robot, mpoi(c), sd, iters=cfg.clear_iters_m)

        fl = _Flood(shape, nq, solve_m, collide, cfg.max_seeds,
                    _SampleSeeds(P, Qm, x, y, cfg.sample_seeds, restarts[: cfg.restarts_m]),
                    (lo, hi), cfg.closure_perturb_m, cfg.closure_sigma_m,
                    cfg.collision_retries, distinct=cfg.seed_distinct, clear=clear_m,
                    clear_seeds=cfg.clear_seeds_m)
        cells, okc = _cells_of(P, x, y)
        c0, s0 = _group_seeds(cells[okc], Qm[okc], 2, shape)
        fl.attempt(c0, s0)
        fl.run(lambda n: report("R_m", 0, f"{n} cells"))
        pool_m = lead[: cfg.closure_restarts_m]

        def strong_m(c: np.ndarray, sd: np.ndarray) -> IKResult:
            # the closure's seeds are the local ones (neighbours, their perturbed copies)
            # then the pool; a collision retry's are all local
            n_pool = len(pool_m) if sd.shape[1] == cfg.max_seeds + cfg.closure_perturb_m + len(
                pool_m) else 0
            return solve_m(c, sd, cfg.closure_iters_m, aim=True, early=sd.shape[1] - n_pool,
                           cone=cfg.closure_cone_m)

        fl.close(strong_m, pool_m,
                 lambda n: report("R_m", 0, f"{n} cells (closure)"))
        if jm is not None:
            def mirror_m(c: np.ndarray, sd: np.ndarray) -> IKResult:
                # the mirrored witness as it is (no iteration), and solved from
                ev = solve_m(c, sd, 0)
                res = strong_m(c, sd)
                return _cat_results(ev, res)

            _mirror_fill(fl, signs, jm, cfg.collision_retries,
                         lambda: fl.close(strong_m, pool_m), mirror_m)
        lay_m = fl.layer
        lay_m.seconds = time.perf_counter() - t0
        if ckpt:
            _save_stage(ckpt, "manipulation", lay_m)
    report("R_m", 1, f"{int(lay_m.feasible.sum())} feasible cells")

    def view_solver(r: float, iters: int, refine_iters: int, refine_seeds: int,
                    occ_seeds: int, good: float = cfg.view_good
                    ) -> Callable[[np.ndarray, np.ndarray], IKResult]:
        """NSV batch solver for the cells (m, 2) of the layer of radius r [m] (stops each
        solve at quality ``good``; 0: at the first valid view)."""

        def solve(cells: np.ndarray, seeds: np.ndarray) -> IKResult:
            return solve_view_batch(robot, troi(cells, r), seeds, max_iter=iters, good=good,
                                    refine_iters=refine_iters, refine_seeds=refine_seeds,
                                    occ_seeds=occ_seeds, n_ring=cfg.occlusion_ring)

        return solve

    def view_miss(r: float) -> Callable[[np.ndarray, IKResult], np.ndarray]:
        """How near a failed NSV solve ended to valid: the min of its normalised margins
        where that is in [-miss_window_o, 0), else -inf (a view that holds NSV but is
        hidden by the body, or one far off, is seldom a short jump from a valid one)."""
        delta, w = task.delta, cfg.miss_window_o

        def score(cells: np.ndarray, res: IKResult) -> np.ndarray:
            with np.errstate(invalid="ignore"):
                g = np.minimum(res.aux[..., 0] / r, (res.aux[..., 1] - delta) / delta)
            return np.where((g < 0.0) & (g >= -w), g, -np.inf)

        return score

    def retry_options(r: float, iters: int) -> dict:
        """The R_o :class:`_Flood` options of the forward layers and the backward pass:
        distinct seeds, the clearance re-solve of colliding cells, near-miss retries and,
        with ``collision_early_o``, the re-solve of colliding cells stopping at the first
        valid view (``iters``: the ascent of the closure solver it stands beside)."""
        clear = None
        if cfg.clear_iters_o > 0:
            def clear(cells: np.ndarray, seeds: np.ndarray) -> IKResult:
                return solve_view_clear_batch(robot, troi(cells, r), seeds,
                                              iters=cfg.clear_iters_o,
                                              n_ring=cfg.occlusion_ring)

        return dict(distinct=cfg.seed_distinct, clear=clear, clear_seeds=cfg.clear_seeds_o,
                    miss_score=view_miss(r) if cfg.miss_points_o > 0 else None,
                    miss_points=cfg.miss_points_o, miss_copies=cfg.miss_copies_o,
                    early=view_solver(r, iters, cfg.closure_refine_o,
                                      cfg.closure_refine_seeds_o,
                                      cfg.closure_occlusion_seeds_o, good=0.0)
                    if cfg.collision_early_o else None)

    # ----- R_o, one layer per radius
    layers_o: list[_Layer] = []
    cells_o, okc_o = _cells_of(G, x, y)
    c_fs, s_fs = _group_seeds(cells_o[okc_o], Qo[okc_o], 1, shape)
    seeds_o = _SampleSeeds(G, Qo, x, y, cfg.sample_seeds, restarts[: cfg.restarts_o])
    # later layers start from the previous layer's witnesses: fewer fixed extra seeds (they
    # are there for regions that appear at the larger radius, not connected to the last)
    seeds_o_next = _SampleSeeds(G, Qo, x, y, cfg.sample_seeds_next_o,
                                restarts[: cfg.restarts_next_o])
    for k, r in enumerate(radii):
        name = f"observation_{k:02d}"
        stage = f"R_o r={r:.2f}"
        lay = _load_stage(ckpt, name, shape, nq) if ckpt else None
        if lay is None:
            t0 = time.perf_counter()

            solve_o = view_solver(r, cfg.view_iters, cfg.view_refine_iters,
                                  cfg.view_refine_seeds, 0)

            fl = _Flood(shape, nq, solve_o, collide, cfg.max_seeds,
                        seeds_o if k == 0 else seeds_o_next, (lo, hi),
                        cfg.closure_perturb_o, cfg.closure_sigma_o, cfg.collision_retries,
                        **retry_options(r, cfg.closure_iters_o))
            if k > 0:
                prev = layers_o[-1]
                cp = np.argwhere(prev.feasible)
                fl.attempt(cp, prev.q[cp[:, 0], cp[:, 1]][:, None, :])
                mask = ~fl.layer.feasible[c_fs[:, 0], c_fs[:, 1]] & ~prev.feasible[
                    c_fs[:, 0], c_fs[:, 1]]
                fl.attempt(c_fs[mask], s_fs[mask])
            else:
                fl.attempt(c_fs, s_fs)
            fl.run(lambda n, stage=stage, k=k: report(stage, 1 + k, f"{n} cells"))

            strong_o = view_solver(r, cfg.closure_iters_o, cfg.closure_refine_o,
                                   cfg.closure_refine_seeds_o, cfg.closure_occlusion_seeds_o)
            fl.close(strong_o, lead[: cfg.closure_restarts_o],
                     lambda n, stage=stage, k=k: report(stage, 1 + k, f"{n} cells (closure)"))
            lay = fl.layer
            lay.seconds = time.perf_counter() - t0
            if ckpt:
                _save_stage(ckpt, name, lay)
        layers_o.append(lay)
        report(stage, 2 + k, f"{int(lay.feasible.sum())} feasible cells")

    def continuation(k: int) -> _Flood:
        """A flood that continues the finished R_o layer k (the backward and last passes):
        the closures' solver, their retries, grown only from new cells."""
        r = float(radii[k])
        fl = _Flood(shape, nq, view_solver(r, cfg.view_iters, cfg.closure_refine_o,
                                           cfg.closure_refine_seeds_o,
                                           cfg.closure_occlusion_seeds_o),
                    collide, cfg.max_seeds, limits=(lo, hi),
                    collision_retries=cfg.collision_retries,
                    **retry_options(r, cfg.view_iters))
        fl.resume(layers_o[k])
        return fl

    def close_again(fl: _Flood) -> None:
        """Close a continued layer with its own solver and no random restarts."""
        fl.close(None, np.zeros((0, nq)))

    def adjacent_solver(r: float) -> Callable[[np.ndarray, np.ndarray], IKResult]:
        """The solver of retries from other layers' witnesses (backward pass, cascade):
        the closures' refinement, with more hidden views refined per cell."""
        return view_solver(r, cfg.view_iters, cfg.closure_refine_o, cfg.closure_refine_seeds_o,
                           cfg.backward_occlusion_seeds_o)

    def mirror_again(fl: _Flood) -> None:
        """The mirror pass on a continued layer (a symmetric arm only)."""
        if jm is not None:
            _mirror_fill(fl, signs, jm, cfg.collision_retries, lambda: close_again(fl))

    def stage_done(fl: _Flood, name: str, t0: float) -> _Layer:
        """The finished layer of a continued flood, its time added, checkpointed."""
        lay = fl.layer
        lay.seconds += time.perf_counter() - t0
        if ckpt:
            _save_stage(ckpt, name, lay)
        return lay

    # ----- R_o backward pass: the layers were grown from the smaller radius up, each
    # from the last one's witnesses at the same cell. Views for neighbouring radii and
    # cells are close in configuration space, so every border cell of r[k] is retried from
    # the distinct witnesses of the cell and its 8-neighbours at r[k+1] and r[k-1] (the
    # outer border, where the area ratio binds, moves outwards with r), then the layer is
    # grown and closed again
    for k in range(len(radii) - 1, -1, -1) if cfg.backward_pass else ():
        name = f"observation_back_{k:02d}"
        lay = _load_stage(ckpt, name, shape, nq) if ckpt else None
        if lay is None:
            t0 = time.perf_counter()
            r = float(radii[k])
            fl = continuation(k)
            adj = [layers_o[kk] for kk in (k + 1, k - 1) if 0 <= kk < len(radii)]
            n0 = int(fl.layer.feasible.sum())
            if adj:
                cells = fl.border()
                seeds = _layer_seeds(adj, cells, cfg.cross_layer_seeds, cfg.seed_distinct)
                if cfg.backward_same_layer > 0:
                    # and from the layer's own neighbours' witnesses, now with this solver
                    # (a short ascent, then refinement of up to backward_occlusion_seeds_o
                    # hidden views): at the rear of the body, where the view must clear its
                    # edge, that is what the forward closure leaves
                    seeds = np.concatenate([seeds, _layer_seeds(
                        [fl.layer], cells, cfg.backward_same_layer, cfg.seed_distinct)], 1)
                has = np.isfinite(seeds[:, :, 0]).any(axis=1)
                with fl.solving_with(adjacent_solver(r)):
                    fl.attempt(cells[has], seeds[has], cfg.collision_retries)
            if k + 1 < len(radii):
                # cells further out, feasible at r[k+1]: from that witness
                up = layers_o[k + 1]
                far = np.argwhere(up.feasible & ~fl.layer.feasible & (fl.seen == 0))
                fl.attempt(far, up.q[far[:, 0], far[:, 1]][:, None, :])
            if int(fl.layer.feasible.sum()) > n0:
                fl.run()
                if cfg.backward_close:
                    close_again(fl)
            lay = stage_done(fl, name, t0)
        layers_o[k] = lay
        report(f"R_o r={radii[k]:.2f} (from the adjacent radii)", total,
               f"{int(lay.feasible.sum())} feasible cells")

    # ----- last R_o passes: seeds from another IK branch nearby, then the mirror pass (a
    # cell whose mirror cell is feasible, from its mirrored witness)
    turns = _turn_offsets(layers_o, cfg.turn_joint, cfg.turn_min_rad, cfg.branch_min_rad,
                          cfg.turn_offsets) if cfg.turn_offsets > 0 else np.zeros((0, nq))
    before_last = list(layers_o)
    for k in range(len(radii)) if jm is not None or cfg.branch_seeds_o > 0 or len(
            turns) else ():
        name = f"observation_last_{k:02d}"
        lay = _load_stage(ckpt, name, shape, nq) if ckpt else None
        if lay is None:
            t0 = time.perf_counter()
            fl = continuation(k)
            if cfg.branch_seeds_o > 0:
                cells = fl.border()
                seeds = _branch_seeds(fl.layer, cells, cfg.branch_window, cfg.branch_min_rad,
                                      cfg.branch_seeds_o)
                has = np.isfinite(seeds[:, :, 0]).any(axis=1)
                if fl.attempt(cells[has], seeds[has], cfg.collision_retries).any():
                    fl.run()
                    close_again(fl)
            if len(turns) and cfg.turn_seeds > 0:
                cells = fl.border()
                base = fl.neighbour_seeds(cells)[:, : cfg.turn_seeds]
                seeds = _turn_seeds(base, turns, cfg.turn_joint, lo, hi)
                has = np.isfinite(seeds[:, :, 0]).any(axis=1)
                if fl.attempt(cells[has], seeds[has], cfg.collision_retries).any():
                    fl.run()
                    close_again(fl)
            mirror_again(fl)
            lay = stage_done(fl, name, t0)
        layers_o[k] = lay
        report(f"R_o r={radii[k]:.2f} (other branches, mirrored)", total,
               f"{int(lay.feasible.sum())} feasible cells")

    # ----- R_o cascade: the witnesses the last passes added, where they are of another
    # branch than the layer's own nearby, seed the adjacent radius' border cells within
    # cascade_window cells, down the radii and then up, so that what a layer gains seeds
    # the next one; each layer that gains grows, closes and is mirrored again
    cascade = {"seconds": 0.0, "gained": 0}
    if cfg.cascade_o and len(radii) > 1:
        t_cascade = time.perf_counter()
        n_before = sum(int(lay.feasible.sum()) for lay in layers_o)
        new_w = [_new_witnesses(after, prev) for after, prev in zip(layers_o, before_last,
                                                                    strict=True)]
        order = [(k, k + 1) for k in range(len(radii) - 2, -1, -1)] + [
            (k, k - 1) for k in range(1, len(radii))]
        for step, (k, src) in enumerate(order):
            name = f"observation_cascade_{step:02d}"
            lay = _load_stage(ckpt, name, shape, nq) if ckpt else None
            if lay is None:
                t0 = time.perf_counter()
                fl = continuation(k)
                fresh = new_w[src]
                if fresh.any():  # only the new witnesses of another branch than the
                    # layer's own nearby (the backward pass tried those of the same one)
                    fc = np.argwhere(fresh)
                    own = _window_seeds(fl.layer, fc, cfg.cascade_window,
                                        cfg.cross_layer_seeds, cfg.seed_distinct)
                    gap = np.nanmin(np.max(np.abs(own - layers_o[src].q[
                        fc[:, 0], fc[:, 1]][:, None, :]), axis=2), axis=1, initial=np.inf)
                    fresh = np.zeros_like(fresh)
                    fresh[fc[:, 0], fc[:, 1]] = ~(gap <= cfg.branch_min_rad)
                if fresh.any():
                    only = _Layer(fresh, np.where(fresh[..., None], layers_o[src].q, np.nan),
                                  np.where(fresh, layers_o[src].quality, -np.inf))
                    cells = fl.border()  # the layer's border cells near a new witness
                    cells = cells[_dilate(fresh, cfg.cascade_window)[cells[:, 0], cells[:, 1]]]
                    seeds = _window_seeds(only, cells, cfg.cascade_window,
                                          cfg.cross_layer_seeds, cfg.seed_distinct)
                    has = np.isfinite(seeds[:, :, 0]).any(axis=1)
                    with fl.solving_with(adjacent_solver(float(radii[k]))):
                        gained = fl.attempt(cells[has], seeds[has], cfg.collision_retries)
                    if gained.any():
                        fl.run()
                        close_again(fl)
                        mirror_again(fl)
                lay = stage_done(fl, name, t0)
            new_w[k] |= _new_witnesses(lay, layers_o[k])
            layers_o[k] = lay
            report(f"R_o r={radii[k]:.2f} (from r={radii[src]:.2f}'s new witnesses)", total,
                   f"{int(lay.feasible.sum())} feasible cells")
        cascade = {"seconds": time.perf_counter() - t_cascade,
                   "gained": sum(int(lay.feasible.sum()) for lay in layers_o) - n_before}

    def finish(lay: _Layer) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        qual = np.where(lay.feasible, lay.quality, np.nan)
        return lay.feasible.copy(), lay.q.copy(), qual

    fm, qm, qualm = finish(lay_m)
    fo = np.stack([finish(lay)[0] for lay in layers_o])
    qo = np.stack([finish(lay)[1] for lay in layers_o])
    qualo = np.stack([finish(lay)[2] for lay in layers_o])
    border = bool(fm[[0, -1], :].any() or fm[:, [0, -1]].any() or fo[:, [0, -1], :].any()
                  or fo[:, :, [0, -1]].any())
    config = robot.config.to_dict()
    config["grid"] = grid.to_dict()
    config["build"] = cfg.to_dict()
    config["collision_model"] = {
        "pairs": len(robot.geom.collisionPairs) if cfg.collision else 0,
        "ground_slab": True, "gjk_warm_start": False, "contacts": True,
        "excluded_in_contact_at_reference": [list(p) for p in robot.excluded_pairs],
        "occlusion_boxes": list(robot.body_boxes.names),
    }
    extra = {
        "seconds_total": time.perf_counter() - t_start,
        "seconds_manipulation": lay_m.seconds,
        "seconds_observation": [lay.seconds for lay in layers_o],
        "seconds_closure_manipulation": lay_m.seconds_closure,
        "seconds_closure_observation": [lay.seconds_closure for lay in layers_o],
        "solves_manipulation": lay_m.solves,
        "solves_observation": [lay.solves for lay in layers_o],
        "forward_samples": int(free.sum()),
        "cascade_observation": cascade,  # time [s] and R_o cells the cascade added
        "mirror_signs": None if signs is None else [int(v) for v in signs],
        "feasible_touches_grid_border": border,
        "extent": [float(x[0]), float(x[-1]), float(y[0]), float(y[-1])],
        "quality_definition": {
            "manipulation": "min(joint-limit margin, distance-band margin, 1 - angle/tol)",
            "observation": "min(joint-limit margin, coverage margin / r, (ratio-delta)/delta)",
        },
    }
    return ReachMap(
        robot=robot.config.name, robot_sha256=robot_sha256, urdf_text=urdf_text,
        toml_text=toml_text, config=config, joint_names=robot.joint_names,
        manipulation=ManipulationMap(x=x.copy(), y=y.copy(), feasible=fm, q=qm, quality=qualm),
        observation=ObservationMap(x=x.copy(), y=y.copy(), r=radii.copy(), feasible=fo, q=qo,
                                   quality=qualo),
        collision_checked=cfg.collision,
        created_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        reachmap_version=__version__, schema_version=SCHEMA_VERSION, extra=extra,
    )
