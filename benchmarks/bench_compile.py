"""First-compile time of the map build: the same small build, cold and warm, in fresh
processes.

Each run makes an empty private ``NUMBA_CACHE_DIR``, then runs the build twice in a fresh
subprocess: first with the empty cache (cold: numba compiles every kernel the build needs
and writes it to the cache), then again with that cache (warm: every kernel is loaded).
The difference is the compile time. Prints wall and CPU time (user + sys of the child) of
both and of their difference, as medians over the runs, and, with ``--profile``, the
kernels that compiled in the cold run, slowest first, each with the time spent compiling
it (exclusive of the kernels it calls, which are listed on their own) and how many
signatures it compiled (more than one is a wasted compile).

    python benchmarks/bench_compile.py [--runs 3] [--profile] [--robot spot_z1]
        [--resolution 0.05] [--r-min 0.20] [--r-max 0.30] [--r-step 0.05]

It also prints the SHA-256 of the built maps' feasible and q arrays (one value when
every run built the same maps), so that a compile-time change can show it keeps the map.

The default build is the one of issue 21 (spot_z1, 5 cm, radii 0.20 to 0.30 m in 5 cm steps,
the default ``BuildConfig`` otherwise). On a shared machine the wall times are noisy: read
the CPU times too, and the load printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def _child(a: argparse.Namespace) -> None:
    """Run the build once in this process; print one JSON line with its times and, with
    ``--profile``, the compile events."""
    t0 = time.perf_counter()
    from numba.core import event

    events: list[tuple[float, str, str, str]] = []

    class _Recorder(event.Listener):
        def on_start(self, ev: Any) -> None:
            events.append((time.perf_counter(), "start", *_name(ev)))

        def on_end(self, ev: Any) -> None:
            events.append((time.perf_counter(), "end", *_name(ev)))

    rec = _Recorder()
    event.register("numba:compile", rec)

    from reachmap.builder import BuildConfig, build_maps
    from reachmap.config import GridConfig
    from reachmap.model.registry import load_robot, read_robot

    t_import = time.perf_counter() - t0
    src = read_robot(a.robot)
    robot = load_robot(src)
    cfg = BuildConfig(grid=GridConfig(resolution=a.resolution, r_min=a.r_min, r_max=a.r_max,
                                      r_step=a.r_step))
    t1 = time.perf_counter()
    m = build_maps(robot, src.urdf_text, src.toml_text, src.sha256, cfg)
    t_build = time.perf_counter() - t1
    event.unregister("numba:compile", rec)
    import hashlib

    import numpy as np

    digest = hashlib.sha256()
    for a in (m.manipulation.feasible, m.manipulation.q, m.observation.feasible,
              m.observation.q):
        digest.update(np.ascontiguousarray(a).tobytes())
    print(json.dumps({"import": t_import, "build": t_build,
                      "total": time.perf_counter() - t0, "kernels": _exclusive(events),
                      "digest": digest.hexdigest()}))


def _name(ev: Any) -> tuple[str, str]:
    d = ev.data.get("dispatcher")
    py = getattr(d, "py_func", None)
    name = f"{py.__module__}.{py.__qualname__}" if py is not None else str(d)
    return name, str(ev.data.get("args", ""))


def _exclusive(events: list[tuple[float, str, str, str]]) -> dict[str, dict]:
    """Per kernel: compile seconds excluding nested compiles, and the signatures compiled."""
    out: dict[str, dict] = {}
    stack: list[list] = []  # [name, args, start, child seconds]
    for t, kind, name, args in events:
        if kind == "start":
            stack.append([name, args, t, 0.0])
            continue
        if not stack:
            continue
        n, sig, t_start, child = stack.pop()
        total = t - t_start
        rec = out.setdefault(n, {"seconds": 0.0, "inclusive": 0.0, "signatures": []})
        rec["seconds"] += total - child
        if not stack or all(s[0] != n for s in stack):
            rec["inclusive"] += total
        rec["signatures"].append(sig)
        if stack:
            stack[-1][3] += total
    return out


def _run_child(a: argparse.Namespace, cache: Path) -> tuple[dict, float, float]:
    """One build in a fresh process with ``cache``; returns (its JSON, wall [s], CPU [s])."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    argv = [sys.executable, __file__, "--child", "--robot", a.robot, "--resolution",
            str(a.resolution), "--r-min", str(a.r_min), "--r-max", str(a.r_max),
            "--r-step", str(a.r_step)]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(argv, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        sys.exit(f"child failed ({p.returncode}):\n{p.stderr[-4000:]}")
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    line = [s for s in p.stdout.splitlines() if s.startswith("{")][-1]
    return json.loads(line), wall, cpu


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="cold + warm pairs (median of these)")
    ap.add_argument("--profile", action="store_true", help="print the per-kernel compile times")
    ap.add_argument("--top", type=int, default=25, help="kernels shown with --profile")
    ap.add_argument("--robot", default="spot_z1")
    ap.add_argument("--resolution", type=float, default=0.05, help="[m]")
    ap.add_argument("--r-min", type=float, default=0.20, help="[m]")
    ap.add_argument("--r-max", type=float, default=0.30, help="[m]")
    ap.add_argument("--r-step", type=float, default=0.05, help="[m]")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        _child(a)
        return
    rows = []
    profile: dict[str, dict] = {}
    digests: set[str] = set()
    print(f"build: {a.robot}, resolution {a.resolution} m, radii {a.r_min}..{a.r_max} step "
          f"{a.r_step} m, default BuildConfig otherwise; {a.runs} runs; load {_load()}")
    for k in range(a.runs):
        with tempfile.TemporaryDirectory(prefix="bench_compile_") as d:
            cold, cw, cc = _run_child(a, Path(d))
            warm, ww, wc = _run_child(a, Path(d))
        rows.append((cw, cc, ww, wc))
        digests.add(cold["digest"])
        digests.add(warm["digest"])
        if k == 0:
            profile = cold["kernels"]
        print(f"run {k + 1}: cold {cw:6.1f} s wall {cc:6.1f} s CPU | warm {ww:6.1f} s wall "
              f"{wc:6.1f} s CPU | compile {cw - ww:6.1f} s wall {cc - wc:6.1f} s CPU | "
              f"load {_load()}", flush=True)
    med = [statistics.median(c) for c in zip(*rows, strict=True)]
    print(f"median: cold {med[0]:.1f} s wall ({med[1]:.1f} s CPU), warm {med[2]:.1f} s wall "
          f"({med[3]:.1f} s CPU), compile = cold - warm "
          f"{statistics.median(r[0] - r[2] for r in rows):.1f} s wall "
          f"({statistics.median(r[1] - r[3] for r in rows):.1f} s CPU)")
    print(f"maps (SHA-256 of feasible and q of both maps): {', '.join(sorted(digests))}"
          + ("" if len(digests) == 1 else "  -- DIFFER between runs"))
    if a.profile:
        tot = sum(v["seconds"] for v in profile.values())
        print(f"\nkernels compiled in the first cold run: {len(profile)}, "
              f"{tot:.1f} s in numba's compiler (exclusive times add up to it)")
        print(f"{'exclusive [s]':>13} {'inclusive [s]':>13} {'signatures':>10}  kernel")
        for name, v in sorted(profile.items(), key=lambda kv: -kv[1]["seconds"])[:a.top]:
            print(f"{v['seconds']:13.2f} {v['inclusive']:13.2f} {len(v['signatures']):10d}  "
                  f"{name}")
        multi = {n: v["signatures"] for n, v in profile.items() if len(v["signatures"]) > 1}
        for n, sigs in multi.items():
            print(f"  {n}: {len(sigs)} signatures")
            for s in sigs:
                print(f"      {s[:160]}")


if __name__ == "__main__":
    main()
