"""Where the seeds of a pass come from: forward samples grouped by the cell they hit, the
nearest forward samples of a cell, the adjacent layers' witnesses, witnesses of another
IK branch nearby, witnesses turned to the branch where a joint is turned around."""

from __future__ import annotations

import math

import numpy as np

from reachmap.builder._layers import _NEIGHBOURS, _distinct, _Layer, _witnesses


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
