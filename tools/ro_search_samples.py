#!/usr/bin/env python3
"""Restart search on more samples of a map's R_o border, disjoint from earlier ones.

    python tools/ro_search_samples.py maps/spot_z1.h5 [--restarts 64] [--sizes 400 800]
    python tools/ro_search_samples.py maps/spot_z1.h5 --sizes 400 800 800 --skip 2

The first sample is the one of ``estimate_false_negatives(m, 800, 0, restarts)`` (the R_o
part of ``benchmarks/validate_default.py --samples 800``). Sample k = 1, 2, ... is drawn
the same way (spread evenly over the radius layers, random generator seed 1000 + k),
less every cell of the earlier samples, and searched with
:func:`reachmap.analysis.validate.search_cells` (start seed k). Prints each sample's count and
95 % Wilson interval, the cells found, and the figures of the new samples together.
The 2026-12-18 evening figures of ``docs/validation.md`` (0 / 400 and 5 / 800) come from
this script, and the third (--sizes 400 800 800 --skip 2: the first two are drawn, to
leave their cells out, but not searched again) of 2026-12-20. It only reads the map.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reachmap.analysis.validate import (  # noqa: E402
    _border,
    _spread,
    border_sample,
    search_cells,
    wilson_interval,
)
from reachmap.io.hdf5 import load_map  # noqa: E402


def _sample(layers: list[np.ndarray], k: int, n: int,
            taken: set[tuple[int, int, int]]) -> list[tuple[int, int, int]]:
    rng = np.random.default_rng(1000 + k)
    cells = [(kk, int(a), int(b)) for kk, c in enumerate(_spread(rng, layers, n + 200))
             for a, b in c if (kk, int(a), int(b)) not in taken]
    rng.shuffle(cells)
    return cells[:n]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("map")
    ap.add_argument("--restarts", type=int, default=64)
    ap.add_argument("--first", type=int, default=800, help="size of the first sample")
    ap.add_argument("--sizes", type=int, nargs="+", default=[400, 800],
                    help="sizes of the new samples")
    ap.add_argument("--skip", type=int, default=0,
                    help="draw the first this many new samples but do not search them")
    a = ap.parse_args()
    m = load_map(a.map)
    o = m.observation
    layers = [np.argwhere(_border(f)) for f in o.feasible]
    # the R_o cells of estimate_false_negatives(m, a.first, seed 0)
    taken = {tuple(int(v) for v in c)
             for c in border_sample(m, a.first, np.random.default_rng(0))[1]}
    found = total = 0
    for k, n in enumerate(a.sizes, start=1):
        cells = _sample(layers, k, n, taken)
        taken |= set(cells)
        if k <= a.skip:
            continue
        rep = search_cells(m, np.zeros((0, 2), np.int64), np.array(cells, np.int64),
                           restarts=a.restarts, seed=k).observation
        lo, hi = wilson_interval(rep.found, rep.sampled)
        print(f"sample {k}: {rep.found} / {rep.sampled} ({100 * lo:.2f}-{100 * hi:.2f} %), "
              f"{rep.seconds:.0f} s")
        for kk, i, j in rep.found_cells:
            print(f"  r {o.r[kk]:.2f} m at ({o.x[i]:.2f}, {o.y[j]:.2f}) m")
        found += rep.found
        total += rep.sampled
    lo, hi = wilson_interval(found, total)
    print(f"new samples: {found} / {total} = {100 * found / max(total, 1):.2f} % "
          f"(95 % CI {100 * lo:.2f}-{100 * hi:.2f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
