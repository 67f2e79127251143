#!/usr/bin/env python3
"""Per-witness cost of the validator's coal queries, with and without convex hulls, serial
and in worker processes (the signed-distance second opinion of ``reachmap validate``).

For a map, takes witnesses (R_m and R_o mixed, random, seed 0: ``--witnesses`` for the
mesh distance, ``--fast-witnesses`` for the cheap queries) and times, in this process,
each ``--runs`` times (medians quoted):

* the collision query (``_Checker.collides``, every witness gets it);
* the signed distance on the meshes (``_Checker.clearance``), serial;
* the same on the convex hulls first (``_Checker.clearance_hulls``: same values), serial;
* both again in ``--workers`` forked processes (``_Runner``), and the speed-up ratio
  against the serial loop.

It checks that the hull path and the parallel path give the serial numbers exactly.

Usage::

    python benchmarks/bench_validate.py [--map maps/spot_z1.h5] [--witnesses 40]
        [--fast-witnesses 2000] [--runs 3] [--workers 2]

A mesh-heavy map to try (the Z1 gripper-stator mesh, 43,404 triangles, on b1_z1): see
docs/validation.md ("Validation time").
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _median_time(fn, runs: int) -> tuple[float, object]:
    ts, out = [], None
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def main(argv: list[str] | None = None) -> int:
    """Print the per-witness costs; returns 1 if a fast path disagrees with the serial one."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(REPO / "maps" / "spot_z1.h5"))
    ap.add_argument("--witnesses", type=int, default=40,
                    help="witnesses for the signed distance on the meshes")
    ap.add_argument("--fast-witnesses", type=int, default=2000,
                    help="witnesses for the collision query and the hull distances")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)

    from reachmap.analysis import validate as V
    from reachmap.io.hdf5 import load_map

    m = load_map(a.map)
    ck = V._Checker(m)
    W = np.concatenate([m.manipulation.q[m.manipulation.feasible.astype(bool)],
                        m.observation.q[m.observation.feasible.astype(bool)]])
    rng = np.random.default_rng(0)
    F = W[np.sort(rng.choice(len(W), size=min(a.fast_witnesses, len(W)), replace=False))]
    Q = F[rng.permutation(len(F))[: a.witnesses]]  # a random subset of those
    n, nf = len(Q), len(F)
    t = time.perf_counter()
    info = ck.hull_model()
    t_hull = time.perf_counter() - t
    print(f"map {a.map}: robot {m.robot}, {len(W):,} witnesses, {n} / {nf} timed, {a.runs} runs "
          f"(medians), {len(ck.robot.geom.collisionPairs)} collision pairs, "
          f"{info['meshes']} mesh(es) ({info['mesh_vertices']:,} vertices, hull "
          f"{info['hull_vertices']:,}; hulls built in {t_hull:.2f} s)")

    t_col, _ = _median_time(lambda: ck.collides(F), a.runs)
    t_mesh, d_mesh = _median_time(lambda: ck.clearance(Q), a.runs)
    t_hullq, d_hull = _median_time(lambda: ck.measure("clearance_hulls", F), a.runs)
    runner = V._Runner(ck, a.workers)
    try:
        runner.run("clearance", Q[: 2 * a.workers], "warm-up", None)  # start the pool
        t_mesh_p, d_mesh_p = _median_time(lambda: runner.run("clearance", Q, "", None),
                                          a.runs)
        t_hull_p, d_hull_p = _median_time(
            lambda: runner.run("clearance_hulls", F, "", None), a.runs)
    finally:
        runner.close()
    d_hull_q = ck.measure("clearance_hulls", Q)[:, 0]
    ok = (np.array_equal(d_mesh, d_hull_q) and np.array_equal(d_mesh, d_mesh_p)
          and np.array_equal(d_hull, d_hull_p))
    ms, msf = 1e3 / n, 1e3 / nf
    print(f"collision query            {t_col * msf:9.3f} ms/witness (serial, {nf})")
    print(f"signed distance, meshes    {t_mesh * ms:9.3f} ms/witness serial, "
          f"{t_mesh_p * ms:9.3f} with {a.workers} processes: x{t_mesh / t_mesh_p:.2f} ({n})")
    print(f"signed distance, hulls     {t_hullq * msf:9.3f} ms/witness serial, "
          f"{t_hull_p * msf:9.3f} with {a.workers} processes: x{t_hullq / t_hull_p:.2f} "
          f"({nf}); x{t_mesh * nf / (n * t_hullq):.0f} against meshes; "
          f"{int(d_hull[:, 1].sum())} mesh pair queries for {nf} witnesses")
    print(f"same distances on every path: {'yes' if ok else 'NO'}; least "
          f"{1e3 * float(d_mesh.min()):.2f} mm, median {1e3 * float(np.median(d_mesh)):.2f} mm")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
