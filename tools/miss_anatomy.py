#!/usr/bin/env python3
"""What the R_o border cells of a map that another build solves are, and what finds them.

    python tools/miss_anatomy.py maps/spot_z1.h5 OTHER.h5 [--layer K]

For the cells of MAP's R_o border where OTHER's witness passes the exact re-check
(:func:`reachmap.analysis.validate.cross_check_border`), prints how far inside the constraints
that witness is, how near a joint limit, how far (max over joints) from the nearest
witness of MAP's 8 neighbours, and how many of the cells the NSV batch solver finds
(collision-free) from a few seed sets and settings: MAP's neighbour witnesses with the
default closure settings and with more refinement, and OTHER's neighbour witnesses.
The rows marked * in the tables of docs/validation.md ("What the missed cells are")
come from this script.
It only reads the two maps; it changes neither.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from reachmap.analysis.validate import cross_check_border
from reachmap.builder._layers import _NEIGHBOURS, _distinct
from reachmap.ik import solve_view_batch
from reachmap.io.hdf5 import load_map
from reachmap.maps import grid_index
from reachmap.model.registry import robot_from_texts


def neighbour_witnesses(feasible: np.ndarray, q: np.ndarray, quality: np.ndarray,
                        cells: np.ndarray) -> np.ndarray:
    """The distinct 8-neighbour witnesses of cells (m, 3) = (k, i, j), best quality first,
    (m, 8, nq), NaN-padded (the flood's seeds of a frontier cell)."""
    nr, nx, ny = feasible.shape
    out = np.full((len(cells), 8, q.shape[-1]), np.nan)
    score = np.full((len(cells), 8), -np.inf)
    for n, (di, dj) in enumerate(_NEIGHBOURS):
        i, j = cells[:, 1] + di, cells[:, 2] + dj
        inb = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        idx = np.nonzero(inb)[0]
        f = feasible[cells[idx, 0], i[idx], j[idx]].astype(bool)
        idx = idx[f]
        out[idx, n] = q[cells[idx, 0], i[idx], j[idx]]
        score[idx, n] = quality[cells[idx, 0], i[idx], j[idx]]
    return _distinct(out, score, 8, 0.02)  # as the flood offers them


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("map")
    ap.add_argument("other")
    ap.add_argument("--layer", type=int, default=None, help="only this R_o layer index")
    a = ap.parse_args()
    m, o = load_map(a.map), load_map(a.other)
    robot = robot_from_texts(m.urdf_text, m.toml_text, where=a.map)
    rep = cross_check_border(m, o).observation
    cells = np.array(rep.found_cells, dtype=np.int64).reshape(-1, 3)
    marg = np.array(rep.found_quality)
    if a.layer is not None:
        keep = cells[:, 0] == a.layer
        cells, marg = cells[keep], marg[keep]
    print(f"{len(cells)} of {rep.candidates} R_o border cells of {a.map} solved by {a.other}")
    if len(cells) == 0:
        return 0
    print("least normalised margin of those witnesses, 10/25/50/75/90 %:",
          np.percentile(marg, [10, 25, 50, 75, 90]).round(5))
    om, oo = m.observation, o.observation
    # the other map on this map's grid
    ix, iy = grid_index(oo.x, om.x), grid_index(oo.y, om.y)
    kx, ky = np.nonzero(ix >= 0)[0], np.nonzero(iy >= 0)[0]
    of = np.zeros(om.feasible.shape, bool)
    oq = np.full(om.q.shape, np.nan)
    oqual = np.full(om.feasible.shape, -np.inf)
    dst = np.ix_(np.arange(len(om.r)), ix[kx], iy[ky])
    src = np.ix_(np.arange(len(om.r)), kx, ky)
    of[dst] = oo.feasible[src].astype(bool)
    oq[dst] = oo.q[src]
    oqual[dst] = np.where(np.isfinite(oo.quality[src]), oo.quality[src], -np.inf)
    own = oq[cells[:, 0], cells[:, 1], cells[:, 2]]
    lo, hi = robot.chain.lower, robot.chain.upper
    jl = np.minimum(own - lo, hi - own) / (0.5 * (hi - lo))
    print("share with a joint within 1 % of its range of a limit:",
          round(float((jl.min(1) < 0.01).mean()), 3), "per joint:",
          (jl < 0.01).mean(0).round(3))
    mq = np.where(np.isfinite(om.quality), om.quality, -np.inf)
    sa = neighbour_witnesses(om.feasible, om.q, mq, cells)
    sb = neighbour_witnesses(of, oq, oqual, cells)
    with np.errstate(invalid="ignore"):
        d = np.abs(sa - own[:, None]).max(-1)
    dmin = np.where(np.isfinite(d), d, np.inf).min(1)
    print("max-joint distance from the other witness to the nearest of this map's "
          "neighbour witnesses [rad], 10/50/90 %:", np.percentile(dmin, [10, 50, 90]).round(2),
          f"; > 1 rad: {float((dmin > 1).mean()):.3f}")
    discs = np.stack([om.x[cells[:, 1]], om.y[cells[:, 2]], om.r[cells[:, 0]]], 1)

    def found(label: str, seeds: np.ndarray, **kw) -> None:
        t = time.perf_counter()
        res = solve_view_batch(robot, discs, seeds, n_ring=128, **kw)
        n = 0
        for i in np.nonzero(res.ok.any(1))[0]:
            n += bool((~robot.collides(res.q[i][res.ok[i]])).any())
        print(f"  {label}: {n} of {len(cells)} ({time.perf_counter() - t:.1f} s)")

    print("found by the NSV solver (collision-free):")
    base = dict(max_iter=10, good=0.05, refine_seeds=6)
    found("this map's neighbour witnesses, closure settings", sa, refine_iters=30,
          occ_seeds=1, **base)
    found("... 100 refinement steps for 8 seeds, 3 hidden views refined", sa,
          refine_iters=100, occ_seeds=3, **{**base, "refine_seeds": 8})
    found("the other map's neighbour witnesses, closure settings", sb, refine_iters=30,
          occ_seeds=1, **base)
    return 0


if __name__ == "__main__":
    sys.exit(main())
