"""Start-up time of the ``reachmap`` command: medians of several runs, against
``python -c "import numpy"`` measured in the same run (issue 21, item 4).

Each round runs every command once, in turn, so that a busy machine slows them alike;
the table gives the median and the fastest wall time of each and the median's ratio to
the numpy import. Targets on a quiet machine: ``--help`` and ``--version`` <= 0.5 s,
``info``, ``prob`` and ``plan`` on the default map <= 1.5 s (numba's cache warm: the first
``plan`` after a change of a kernel source compiles for a minute).

    python benchmarks/bench_startup.py [--map maps/spot_z1.h5] [--runs 7] [--json]

Another version of the code (e.g. an export of an older commit) is measured with
``PYTHONPATH=/path/to/export python benchmarks/bench_startup.py --command "python -m
reachmap"``.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path


def _reachmap() -> list[str]:
    """The console script beside this Python, else ``python -m reachmap``."""
    exe = Path(sys.executable).with_name("reachmap")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("reachmap")
    return [found] if found else [sys.executable, "-m", "reachmap"]


def commands(map_path: str, prefix: list[str] | None = None) -> dict[str, list[str]]:
    """The command lines measured, by label; ``prefix`` runs reachmap (default: the console
    script)."""
    r = prefix or _reachmap()
    return {
        'python -c "pass"': [sys.executable, "-c", "pass"],
        'python -c "import numpy"': [sys.executable, "-c", "import numpy"],
        "reachmap --version": [*r, "--version"],
        "reachmap --help": [*r, "--help"],
        "reachmap info MAP": [*r, "info", map_path],
        "reachmap prob --map MAP": [*r, "prob", "--map", map_path, "--body", "2.2,0,0",
                                    "--troi", "3,0,0.25"],
        "reachmap plan --map MAP": [*r, "plan", "--map", map_path, "--start", "0,0,0",
                                    "--troi", "3,0,0.25", "--end", "6,0,0"],
    }


def _wall(argv: list[str]) -> float:
    t = time.perf_counter()
    r = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    dt = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({r.returncode}): {r.stderr.strip()}")
    return dt


def _load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def main() -> int:
    """Run the rounds, print the table (or JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="maps/spot_z1.h5", help="map file (default %(default)s)")
    ap.add_argument("--runs", type=int, default=7, help="rounds (default %(default)s)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--command", help="how to run reachmap, e.g. \"python -m reachmap\" "
                                      "(default: the console script)")
    a = ap.parse_args()
    if not Path(a.map).is_file():
        raise SystemExit(f"{a.map} not found: build it with `reachmap build` or give --map")
    prefix = None
    if a.command:
        prefix = shlex.split(a.command)
        if prefix[0] in ("python", "python3"):
            prefix[0] = sys.executable
    cmds = commands(a.map, prefix)
    for argv in cmds.values():  # warm the file cache and numba's kernel cache
        _wall(argv)
    load_before = _load()
    times: dict[str, list[float]] = {k: [] for k in cmds}
    for _ in range(a.runs):
        for k, argv in cmds.items():
            times[k].append(_wall(argv))
    load_after = _load()
    numpy_s = statistics.median(times['python -c "import numpy"'])
    rows = [{"command": k, "median_s": statistics.median(v), "min_s": min(v),
             "ratio_to_numpy": statistics.median(v) / numpy_s} for k, v in times.items()]
    info = {"runs": a.runs, "map": a.map, "cpus": os.cpu_count(),
            "load_before": load_before, "load_after": load_after, "python": sys.version.split()[0]}
    if a.json:
        print(json.dumps({"info": info, "rows": rows}, indent=2))
        return 0
    print(f"{a.runs} runs each, interleaved; {info['cpus']} CPUs; load average "
          f"{load_before} before, {load_after} after; Python {info['python']}")
    print(f"{'command':<28} {'median [s]':>10} {'min [s]':>8} {'x numpy':>8}")
    for r in rows:
        print(f"{r['command']:<28} {r['median_s']:10.3f} {r['min_s']:8.3f} "
              f"{r['ratio_to_numpy']:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
