"""Scaling of builds on Dask (issue 24, item 4): ratios measured in one run.

1. A sweep of DESIGNS designs of the default robot (the camera's focal length varied,
   ``camera.fx`` = ``camera.fy``) at RESOLUTION, built by ``run_jobs`` on a local cluster
   of 2 workers against 1 worker (target: >= 1.7x on a 2-core machine). Each worker runs
   one build part at a time on its share of the cores (1 worker: 2 numba threads).
2. A 3-height build (``--target-heights -0.10,0,0.15``) against three single-height builds,
   serially in this process and on the 2-worker cluster.
3. On paper: how a 1 cm, 5-height, 50-design sweep divides over a 16-worker cluster, from
   task sizes measured here (the R_m and R_o parts of the default 1 cm build, from the
   times recorded in ``--map``, default ``maps/spot_z1.h5``; without it, the parts built
   here at RESOLUTION scaled by the cells) and the scheduler's overhead per task measured
   on the local cluster; longest-processing-time-first list scheduling, against one
   worker.

Medians of ``--runs`` runs (default 3; the machine is shared: say so when quoting).
Numba's cache must be warm (run a build first); each cluster is started before its timer.

    python benchmarks/bench_scale.py [--resolution 0.03] [--designs 8] [--runs 3] [--json]
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path


def _designs(n: int, cfg):
    """n jobs of the default robot with fx = fy spread over 600..1300 px."""
    from reachmap.builder.jobs import BuildJob
    from reachmap.model.registry import read_robot

    src = read_robot("spot_z1")
    assert "fx = 924.0" in src.toml_text and "fy = 924.0" in src.toml_text
    jobs = []
    for i in range(n):
        f = 600.0 + 700.0 * i / max(1, n - 1)
        toml = src.toml_text.replace("fx = 924.0", f"fx = {f:.1f}").replace(
            "fy = 924.0", f"fy = {f:.1f}")
        jobs.append(BuildJob(f"fx{f:.0f}", src.urdf_text, toml, cfg))
    return jobs


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def _run(jobs, client, folder: Path) -> float:
    from reachmap.builder.jobs import run_jobs

    paths = [folder / f"{j.name}_{'-'.join(f'{h:g}' for h in j.heights)}.h5" for j in jobs]
    t = _timed(lambda: run_jobs(jobs, paths, client=client, overwrite=True, progress=False,
                                keep_going=False))
    for p in paths:
        p.unlink(missing_ok=True)
    return t


def _overhead(client, n: int = 400) -> float:
    """Seconds per task of the scheduler (submit, run, gather of a no-op), median of 3."""
    def once() -> float:
        t = time.perf_counter()
        futs = client.map(lambda x: x, range(n), pure=False)
        client.gather(futs)
        return (time.perf_counter() - t) / n
    return statistics.median(once() for _ in range(3))


def _lpt(tasks: list[float], workers: int, overhead: float) -> float:
    """Makespan [s] of the tasks on ``workers`` by longest-first list scheduling."""
    heap = [0.0] * workers
    for d in sorted(tasks, reverse=True):
        t = heapq.heappop(heap)
        heapq.heappush(heap, t + d + overhead)
    return max(heap)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=float, default=0.03)
    ap.add_argument("--designs", type=int, default=8)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--map", default="maps/spot_z1.h5",
                    help="a default 1 cm map whose recorded times size the paper tasks")
    ap.add_argument("--threads-per-worker", type=int, default=None,
                    help="threads of each local worker, as the CLI's --threads-per-worker "
                         "(default: the cores shared out, so 1 worker has 2 numba threads "
                         "on 2 cores; 1 measures the scaling per core)")
    ap.add_argument("--sweep-only", action="store_true", help="only the sweep ratio")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)

    from reachmap.builder import BuildConfig
    from reachmap.builder.distributed import open_client
    from reachmap.builder.jobs import BuildJob, _compute_part, _PartTask
    from reachmap.config import GridConfig
    from reachmap.model.registry import read_robot

    cfg = BuildConfig(grid=replace(GridConfig(), resolution=a.resolution))
    jobs = _designs(a.designs, cfg)
    src = read_robot("spot_z1")
    three = BuildJob.from_source(src, cfg, heights=(-0.10, 0.0, 0.15))
    singles = [BuildJob.from_source(src, cfg, heights=(h,)) for h in three.heights]
    res: dict[str, list[float]] = {k: [] for k in (
        "sweep_w1", "sweep_w2", "three_serial", "singles_serial", "three_w2", "singles_w2")}
    overhead = 0.0
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        # task sizes for the paper simulation, in this process: the two parts at h = 0
        t_m = _timed(lambda: _compute_part(_PartTask(singles[1], 0, 0, "manipulation")))
        t_o = _timed(lambda: _compute_part(_PartTask(singles[1], 0, 0, "observation")))
        for r in range(a.runs):
            tpw = a.threads_per_worker
            with open_client(workers=1, threads=tpw) as c:
                c.wait_for_workers(1)
                res["sweep_w1"].append(_run(jobs, c, folder))
            with open_client(workers=2, threads=tpw) as c:
                c.wait_for_workers(2)
                res["sweep_w2"].append(_run(jobs, c, folder))
                if a.sweep_only:
                    continue
                res["three_w2"].append(_run([three], c, folder))
                res["singles_w2"].append(sum(_run([s], c, folder) for s in singles))
                if r == 0:
                    overhead = _overhead(c)
            if a.sweep_only:
                continue
            res["three_serial"].append(_run([three], None, folder))
            res["singles_serial"].append(sum(_run([s], None, folder) for s in singles))
            print(f"run {r + 1}/{a.runs}: " + ", ".join(f"{k} {v[-1]:.1f} s"
                                                      for k, v in res.items()),
                  file=sys.stderr, flush=True)
    med = {k: statistics.median(v) if v else float("nan") for k, v in res.items()}
    # the paper simulation: 1 cm, 5 heights, 50 designs, 16 workers
    size_from = f"scaled from {t_m:.1f} / {t_o:.1f} s here by the cells"
    p_m, p_o = t_m * (a.resolution / 0.01) ** 2, t_o * (a.resolution / 0.01) ** 2
    if Path(a.map).is_file():
        from reachmap.io.hdf5 import load_map

        e = load_map(a.map, witnesses="lazy").extra
        if "seconds_manipulation" in e and "seconds_observation" in e:
            p_m, p_o = float(e["seconds_manipulation"]), float(sum(e["seconds_observation"]))
            size_from = f"recorded in {a.map}"
    tasks = [p_m, p_o] * (5 * 50)
    one = _lpt(tasks, 1, overhead)
    sixteen = _lpt(tasks, 16, overhead)
    out = {
        "resolution_m": a.resolution, "designs": a.designs, "runs": a.runs,
        "threads_per_worker": a.threads_per_worker,
        "load_before": load0, "load_after": os.getloadavg(),
        "medians_s": med,
        "sweep_speedup_w2_vs_w1": med["sweep_w1"] / med["sweep_w2"],
        "three_heights_vs_singles_serial": med["singles_serial"] / med["three_serial"],
        "three_heights_vs_singles_w2": med["singles_w2"] / med["three_w2"],
        "paper_simulation": {
            "part_seconds_here": {"manipulation": t_m, "observation": t_o},
            "part_seconds_1cm": {"manipulation": p_m, "observation": p_o},
            "part_seconds_1cm_from": size_from,
            "tasks": len(tasks), "scheduler_overhead_s_per_task": overhead,
            "one_worker_h": one / 3600, "sixteen_workers_h": sixteen / 3600,
            "speedup": one / sixteen, "efficiency": one / sixteen / 16,
        },
    }
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{a.designs} designs at {100 * a.resolution:g} cm, medians of {a.runs} runs; load "
          f"{load0[0]:.2f} before, {out['load_after'][0]:.2f} after")
    print(f"sweep   --workers 1 {med['sweep_w1']:7.1f} s   --workers 2 {med['sweep_w2']:7.1f} s"
          f"   ratio {out['sweep_speedup_w2_vs_w1']:.2f}x (target >= 1.7x)")
    print(f"3 heights in one build vs three single-height builds: serial "
          f"{med['three_serial']:.1f} vs {med['singles_serial']:.1f} s "
          f"({out['three_heights_vs_singles_serial']:.2f}x); 2 workers "
          f"{med['three_w2']:.1f} vs {med['singles_w2']:.1f} s "
          f"({out['three_heights_vs_singles_w2']:.2f}x)")
    ps = out["paper_simulation"]
    print(f"on paper, 1 cm x 5 heights x 50 designs = {ps['tasks']} tasks (R_m "
          f"{ps['part_seconds_1cm']['manipulation']:.0f} s, R_o "
          f"{ps['part_seconds_1cm']['observation']:.0f} s each, {size_from}), scheduler "
          f"{1e3 * overhead:.1f} ms per task: "
          f"1 worker {ps['one_worker_h']:.1f} h, 16 workers {ps['sixteen_workers_h']:.2f} h "
          f"({ps['speedup']:.1f}x, efficiency {100 * ps['efficiency']:.0f} %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
