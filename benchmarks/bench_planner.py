"""Benchmark of the CAPM planner: evaluator lookups/s per core, one plan, the whole study.

Usage::

    python benchmarks/bench_planner.py                      # rings (+ synthetic map)
    python benchmarks/bench_planner.py --map maps/robot.h5  # rings and a real map
    python benchmarks/bench_planner.py --n 200 --workers 2

Prints medians. Targets (issues 5 and 21): >= 2e7 map lookups/s/core for the evaluator, and
the whole study (N = 1000 x 5 path lengths x 3 planners) on maps in <= 60 s on 2 cores
(``--workers 0``, the default here: one worker process per usable core).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numba
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from reachmap.planning import CapmPlanner, MPOIModel  # noqa: E402
from reachmap.planning.expectation import _p_batch  # noqa: E402
from reachmap.planning.regions import MapRegions, Regions  # noqa: E402
from reachmap.planning.study import (  # noqa: E402
    StudyConfig,
    auto_workers,
    default_rings,
    make_scenarios,
    place,
    run_study,
)


def lookups_per_second(regions: Regions, threads: int, repeats: int = 7) -> float:
    """Map (or ring) lookups per second of the reference p kernel with ``threads`` threads."""
    model = MPOIModel()
    nodes = model.nodes(0.25)
    rng = np.random.default_rng(0)
    poses = np.ascontiguousarray(np.column_stack([rng.uniform(-1, 1, (2000, 2)),
                                                  rng.uniform(-3, 3, 2000)]))
    spec = regions.rm_spec()
    old = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        kern = _p_batch
        kern(spec, poses[:16], 0.0, 0.0, nodes)
        rates = []
        for _ in range(repeats):
            t = time.perf_counter()
            kern(spec, poses, 0.0, 0.0, nodes)
            rates.append(len(poses) * len(nodes) / (time.perf_counter() - t))
    finally:
        numba.set_num_threads(old)
    return statistics.median(rates)


def plan_times(regions: Regions, n: int = 200) -> tuple[list[float], list[float]]:
    """Wall times [s] of CAPM plans on the study's instances: (new TROI each time, which
    includes p for a new radius; the same TROI with a new start and end)."""
    pl = CapmPlanner(regions)
    sc = make_scenarios(StudyConfig(n=n, seed=1), pl.mpoi)
    s, e = place(sc.centers[0], 3.75, sc.theta_s[0], sc.theta_e[0])
    pl.plan(s, [*sc.centers[0], sc.radii[0]], e)  # compile
    cold, warm = [], []
    for i in range(n):
        troi = [*sc.centers[i], sc.radii[i]]
        for k, length in enumerate((3.75, 4.75)):
            s, e = place(sc.centers[i], length, sc.theta_s[i], sc.theta_e[i])
            t = time.perf_counter()
            pl.plan(s, troi, e)
            (cold if k == 0 else warm).append(time.perf_counter() - t)
    return cold, warm


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--map", help="HDF5 map (reachmap.io.hdf5.load_map); default: synthetic")
    ap.add_argument("--no-synthetic", action="store_true", help="skip the synthetic map")
    ap.add_argument("--n", type=int, default=1000, help="TROIs of the study (default 1000)")
    ap.add_argument("--workers", type=int, default=0,
                    help="study worker processes (default 0: one per usable core)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    cases: list[tuple[str, Regions]] = [("rings", default_rings())]
    if args.map:
        from reachmap.io.hdf5 import load_map

        cases.append(("map", MapRegions(load_map(args.map))))
    elif not args.no_synthetic:
        from reachmap.planning.synthetic import synthetic_reach_map

        cases.append(("synthetic map", MapRegions(synthetic_reach_map())))
    report: dict[str, dict[str, float]] = {}
    print(f"machine: {os.cpu_count()} cpus, load average {os.getloadavg()[0]:.1f}, "
          f"numba {numba.__version__}, {numba.config.NUMBA_NUM_THREADS} threads (run_rows)")
    for name, reg in cases:
        r1 = lookups_per_second(reg, 1)
        rn = lookups_per_second(reg, numba.config.NUMBA_NUM_THREADS)
        cold, warm = plan_times(reg)
        t0 = time.perf_counter()
        res = run_study(reg, StudyConfig(n=args.n), workers=args.workers)
        wall = time.perf_counter() - t0
        rep = {"lookups_per_s_1_thread": r1,
               f"lookups_per_s_{numba.config.NUMBA_NUM_THREADS}_threads": rn,
               "capm_plan_median_ms": 1000 * statistics.median(warm),
               "capm_plan_p90_ms": 1000 * float(np.quantile(warm, 0.9)),
               "capm_plan_new_troi_median_ms": 1000 * statistics.median(cold),
               "study_seconds": wall, "study_n": args.n, "workers": args.workers}
        report[name] = rep
        print(f"[{name}] evaluator: {r1:.3g} lookups/s on 1 thread (per core), "
              f"{rn:.3g} on {numba.config.NUMBA_NUM_THREADS}")
        print(f"[{name}] one CAPM plan: median {rep['capm_plan_median_ms']:.2f} ms, "
              f"p90 {rep['capm_plan_p90_ms']:.2f} ms (known TROI radius); "
              f"{rep['capm_plan_new_troi_median_ms']:.2f} ms with a new radius (p grid)")
        print(f"[{name}] study N={args.n} x {len(res.path_lengths)} lengths x 3 planners: "
              f"{wall:.1f} s with {args.workers or auto_workers()} worker(s); load average "
              f"now {os.getloadavg()[0]:.1f}")
        print(res.table())
    if args.json:
        print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
