"""Continuation over one grid layer (:class:`_Flood`): solve cells from seeds, keep the best
collision-free witness, grow from the feasible cells, close the border; and the mirror
fill of a symmetric arm's layer."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

from reachmap.builder._layers import _NEIGHBOURS, _best_points, _distinct, _Layer, _witnesses
from reachmap.ik import IKResult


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
        new, stuck, qual_ok = self._keep_best(cells, res)
        if retries <= 0:
            return new
        parts = []  # (cells to retry, their base points (m, b, nq), keep the bases)
        if self.collide is not None:
            parts += self._colliding(cells, seeds, res, stuck, qual_ok, new)
        if misses and self.miss_score is not None:
            parts += self._near_misses(cells, res)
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

    def _keep_best(self, cells: np.ndarray, res: IKResult
                   ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Keep, per cell, the valid collision-free solution of best quality where it
        beats the cell's witness. Returns the newly feasible mask (m,) and, with collision
        checks, the cells whose every valid solution collides (m,) and the valid
        solutions' qualities (m, s) (else None, None)."""
        i, j = cells[:, 0], cells[:, 1]
        rows = np.arange(len(cells))
        qual = np.where(res.ok, res.quality, -np.inf)
        stuck = qual_ok = None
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
        return new, stuck, qual_ok

    def _colliding(self, cells: np.ndarray, seeds: np.ndarray, res: IKResult,
                   stuck: np.ndarray, qual_ok: np.ndarray, new: np.ndarray) -> list:
        """Cells still infeasible whose every valid solution collides: solved again with
        the clearance solver from their best colliding solutions, then with the early
        solver from their seeds (``new`` updated in place); returns the retry part of
        those still stuck (perturbed copies of their best 4 colliding solutions)."""
        i, j = cells[:, 0], cells[:, 1]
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
            return [(idx, _best_points(res.q, qual_ok, idx, 4), True)]
        return []

    def _near_misses(self, cells: np.ndarray, res: IKResult) -> list:
        """Cells without any valid solution: the retry part from their best-scored end
        points (no valid solution at all: the end points nearest to valid are often a
        short jump from a valid one, a thin feasible set beside a local optimum)."""
        i, j = cells[:, 0], cells[:, 1]
        sc = self.miss_score(cells, res)
        sc[~np.isfinite(sc)] = -np.inf  # NaN too
        miss = ~self.layer.feasible[i, j] & ~res.ok.any(axis=1) & np.isfinite(sc).any(axis=1)
        idx = np.nonzero(miss)[0]
        if len(idx):
            return [(idx, _best_points(res.q, sc, idx, self.miss_points), False)]
        return []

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
