"""A map layer being built (:class:`_Layer`: feasible cells, one witness and its quality per
cell) and the helpers that read witnesses out of layers: the 8-neighbours' ones, the
distinct best ones, the ones a pass replaced."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from scipy.ndimage import binary_dilation

from reachmap.ik import PointAtResult, ViewResult

R = TypeVar("R", PointAtResult, ViewResult)

_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


@dataclass
class _Layer:
    """One layer of a map being built, and what it cost."""

    feasible: np.ndarray  # (nx, ny) bool
    q: np.ndarray  # (nx, ny, nq)
    quality: np.ndarray  # (nx, ny)
    solves: int = 0
    seconds: float = 0.0
    seconds_closure: float = 0.0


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


def _best_points(Q: np.ndarray, score: np.ndarray, rows: np.ndarray, n: int) -> np.ndarray:
    """Of the solutions Q (m, s, nq) with scores (m, s), the ``n`` best-scored of each row
    in ``rows`` (k,), best first: (k, n', nq), NaN where the score is not finite."""
    top = np.argsort(-score[rows], axis=1, kind="stable")[:, :n]
    base = Q[rows[:, None], top]
    base[~np.isfinite(score[rows[:, None], top])] = np.nan
    return base


def _new_witnesses(after: _Layer, before: _Layer) -> np.ndarray:
    """Cells (nx, ny) bool whose witness in ``after`` is not the one in ``before``
    (newly feasible or replaced)."""
    same = np.all(after.q == before.q, axis=-1)  # NaN (infeasible) is never the same
    return after.feasible & ~same


def _dilate(mask: np.ndarray, w: int) -> np.ndarray:
    """Cells (nx, ny) bool within ``w`` cells (max norm) of a True cell of ``mask``."""
    return binary_dilation(mask, structure=np.ones((2 * w + 1, 2 * w + 1), bool))


def _cat_results(*results: R) -> R:
    """Batch results of one kind (:class:`~reachmap.ik.PointAtResult` or
    :class:`~reachmap.ik.ViewResult`) for the same targets side by side: every field joined
    along the seed axis, (n, s1 + s2 + ..., ...)."""
    kind = type(results[0])
    if any(type(r) is not kind for r in results):
        names = sorted({type(r).__name__ for r in results})
        raise TypeError(f"cannot join results of kinds {names}")
    return kind(*(np.concatenate(parts, axis=1) for parts in zip(*results, strict=True)))
