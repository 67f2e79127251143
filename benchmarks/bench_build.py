"""Time the default spot_z1 map build (1 cm cells, r = 0.20..0.30 m): median of runs.

    python benchmarks/bench_build.py [--runs 3] [--resolution 0.01]

The first run in a fresh environment also compiles the numba kernels (cached on disk
afterwards); it is reported separately and left out of the median. The last run's time
and cells per pipeline stage are printed too (the weights of the progress bar,
``Stage.cost`` in reachmap/builder/_pipeline.py).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numba

from reachmap.builder import BuildConfig, build_maps
from reachmap.config import GridConfig
from reachmap.model.registry import load_robot, read_robot


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--resolution", type=float, default=0.01)
    ap.add_argument("--robot", default="spot_z1")
    a = ap.parse_args()
    src = read_robot(a.robot)
    robot = load_robot(src)
    cfg = BuildConfig(grid=GridConfig(resolution=a.resolution))
    times = []
    for k in range(a.runs + 1):
        t0 = time.perf_counter()
        m = build_maps(robot, src.urdf_text, src.toml_text, src.sha256, cfg)
        dt = time.perf_counter() - t0
        if k == 0:
            print(f"warm-up run (includes any numba compilation): {dt:.1f} s; "
                  f"{numba.get_num_threads()} threads (reachmap._rows.run_rows)")
        else:
            times.append(dt)
            print(f"run {k}: {dt:.1f} s")
    for st in m.extra["stages"]:  # the last run's stages (the progress bar's weights)
        n = len(st["seconds_layers"])
        print(f"  {st['stage']:<20} {st['seconds']:7.1f} s over {n} layer(s), "
              f"+{st['gained']} cells {st['gained_by_pass']}")
    med = statistics.median(times)
    print(f"{a.robot} maps at {100 * a.resolution:g} cm: median {med:.1f} s over {a.runs} runs "
          f"(target <= 120 s); grid {m.manipulation.feasible.shape}, "
          f"R_m {m.manipulation.area():.3f} m^2, R_o(r=0.25) "
          f"{m.observation.area(m.observation.layer_for_radius(0.25)):.3f} m^2")


if __name__ == "__main__":
    main()
