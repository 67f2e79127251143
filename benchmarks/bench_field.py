"""Benchmark of the field planner (issue 23, item 8): joint planning of 50 and 200 weeds.

Usage::

    python benchmarks/bench_field.py --map maps/spot_z1.h5 [--repeats 5] [--study]

For each size and layout (uniform, Thomas patches) a fresh planner plans ``--repeats``
seeded fields jointly (groups, shared stances, order, re-planning rounds; the planner made
anew each time, so its probability grids are computed every time, as in a fresh
``reachmap field plan``; the map is loaded once); printed: the median wall time, the
median of the one-at-a-time CAPM plan of the same fields (nearest-neighbour order, the
paper's planner: the baseline run in the same process) and their ratio, and the median
expected energy of both. Targets: 50 weeds <= 2 s, 200 weeds <= 20 s.
``--replan`` compares the realised energy of re-planning each stance online with executing
the planned stances (4 fields of 50 weeds, 6 MPOI draws each, the same for both).
``--study`` also times the whole field study (``reachmap field study`` defaults: 20, 50,
200 weeds x 2 layouts x 3 fields x 3 runs, IK verifier): target <= 5 min.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from reachmap.field import FieldPlanner, thomas_field, uniform_field  # noqa: E402
from reachmap.io.hdf5 import load_map  # noqa: E402
from reachmap.planning import MapRegions  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="maps/spot_z1.h5")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--sizes", default="50,200")
    ap.add_argument("--study", action="store_true")
    ap.add_argument("--replan", action="store_true")
    a = ap.parse_args(argv)
    m = load_map(a.map)
    depot = np.array([-1.0, -1.0, 0.0])
    # warm-up: numba caches loaded, OR-Tools imported
    FieldPlanner(MapRegions(m)).plan(uniform_field(8, np.random.default_rng(99)), depot,
                                     depot)
    print(f"map {a.map}; {a.repeats} fields per row; medians; machine load "
          f"{os.getloadavg()[0]:.1f}")
    print(f"{'weeds':>5} {'layout':<8} {'joint s':>8} {'one-at-a-time s':>15} {'ratio':>6} "
          f"{'E joint':>8} {'E one-at-a-time':>15}")
    for n in (int(x) for x in a.sizes.split(",")):
        for lay, make in (("uniform", uniform_field), ("thomas", thomas_field)):
            tj, tb, ej, eb = [], [], [], []
            for k in range(a.repeats):
                fld = make(n, np.random.default_rng([n, k]))
                fp = FieldPlanner(MapRegions(m))
                t0 = time.perf_counter()
                plan = fp.plan(fld, depot, depot, baseline=False)
                tj.append(time.perf_counter() - t0)
                fp = FieldPlanner(MapRegions(m))
                t0 = time.perf_counter()
                base = fp.one_at_a_time(fld, depot, depot)
                tb.append(time.perf_counter() - t0)
                ej.append(plan.expected_energy)
                eb.append(base.expected_energy)
            mj, mb = statistics.median(tj), statistics.median(tb)
            print(f"{n:>5} {lay:<8} {mj:>8.2f} {mb:>15.2f} {mj / mb:>6.2f} "
                  f"{statistics.median(ej):>8.2f} {statistics.median(eb):>15.2f}", flush=True)
    if a.replan:
        print("online re-planning of the stances against the planned stances:")
        for lay, make in (("patches", thomas_field), ("uniform", uniform_field)):
            for seed in range(2):
                fld = make(50, np.random.default_rng([7, seed]))
                fp = FieldPlanner(MapRegions(m))
                plan = fp.plan(fld, depot, depot, baseline=False)
                rng = np.random.default_rng(1)
                d = []
                for _ in range(6):
                    mp = np.array([fp.mpoi.sample(rng, np.array([t.x, t.y]), t.r, 1)[0]
                                   for t in fld.trois])
                    on = fp.simulate(plan, mp, replan=True).total_energy
                    off = fp.simulate(plan, mp, replan=False).total_energy
                    d.append(100.0 * (on - off) / off)
                print(f"  50 weeds, {lay}, field {seed}: {statistics.mean(d):+.2f} % "
                      f"(standard error {statistics.stdev(d) / len(d) ** 0.5:.2f} %)",
                      flush=True)
    if a.study:
        from reachmap.field._study import FieldStudyConfig, run_field_study
        from reachmap.planning.study import default_verifier

        reg = MapRegions(m)
        verify, label = default_verifier(reg)
        t0 = time.perf_counter()
        res = run_field_study(reg, FieldStudyConfig(), verify=verify, verifier_label=label)
        print(res.table())
        print(f"field study (defaults, {label}): {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
