#!/usr/bin/env python3
"""Validate the default maps (maps/spot_z1.h5): witness re-check and false-negative rate.

Builds the map with the CLI (``python cli.py build``) if the file is missing, then runs
:func:`reachmap.analysis.validate.recheck_witnesses` (with the extra dense occlusion test),
:func:`reachmap.analysis.validate.estimate_false_negatives` and
:func:`reachmap.analysis.validate.estimate_search_power`, and prints the figures quoted in
``docs/validation.md``. Not a test: it takes minutes.

Usage::

    python benchmarks/validate_default.py [--map maps/spot_z1.h5] [--samples 400]
        [--seed 0] [--restarts 16] [--power 100] [--cross-seeds 1 2]
        [--against OTHER.h5 ...] [--sensitivity 120] [--no-witnesses] [--json-out FILE]

``--cross-seeds`` also builds the same robot with other build seeds (``cli.py build
--seed N``, into a temporary folder, about 2 minutes each) and counts the border cells of
the map that those builds solved, their witnesses re-checked
(:func:`reachmap.analysis.validate.cross_check_border`): a stronger lower bound on the false
negatives than the restart search, which seldom finds the cells the builder misses.
``--against`` uses finished maps of other builds instead. ``--sensitivity N`` then runs
the restart search (``--restarts``) on the cells those builds solved (all R_m ones, N of
the R_o ones; :func:`reachmap.analysis.validate.search_cells`): the share it finds is its
sensitivity on the builder's real misses, and the union share times it estimates what a
restart search of that size reports.

With 400 samples per map and no false negative found, the 95 % Wilson upper bound is
0.95 %, the smallest sample that can show "at most 1 %".
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(argv: list[str] | None = None) -> int:
    """Run the validation; returns 1 when a witness fails, else 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(REPO / "maps" / "spot_z1.h5"))
    ap.add_argument("--samples", type=int, default=400, help="border cells per map")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--restarts", type=int, default=16)
    ap.add_argument("--power", type=int, default=100,
                    help="hidden feasible border cells per map for the search power")
    ap.add_argument("--cross-seeds", type=int, nargs="*", default=[],
                    help="also build with these build seeds and count the border cells "
                         "they solve")
    ap.add_argument("--against", nargs="*", default=[],
                    help="finished maps of other builds to cross-check against")
    ap.add_argument("--sensitivity", type=int, default=0,
                    help="run the restart search on this many of the R_o cells (and all "
                         "R_m cells) that the other builds solved")
    ap.add_argument("--no-witnesses", action="store_true",
                    help="skip the witness re-check (e.g. when only the cross-check or "
                         "the sensitivity is wanted)")
    ap.add_argument("--json-out", help="also write every figure to this JSON file")
    a = ap.parse_args(argv)

    path = Path(a.map)
    if not path.exists():
        print(f"{path} missing: building it with `python cli.py build --out {path}`",
              flush=True)
        subprocess.run([sys.executable, str(REPO / "cli.py"), "build", "--out", str(path)],
                       check=True, cwd=REPO)

    from reachmap.analysis import validate as V
    from reachmap.cli.validate import _fmt_worst
    from reachmap.io.hdf5 import load_map

    t0 = time.perf_counter()
    m = load_map(path)
    t_load = time.perf_counter() - t0
    b = m.config.get("build", {})
    print(f"map {path}: robot {m.robot}, sha256 {m.robot_sha256[:12]}..., built "
          f"{m.created_utc} by reachmap {m.reachmap_version}, "
          f"{m.manipulation.feasible.shape[0]} x {m.manipulation.feasible.shape[1]} cells of "
          f"{100 * m.manipulation.resolution:.1f} cm, {len(m.observation.r)} radii, "
          f"collision_checked={m.collision_checked}, build seed {b.get('seed')}, "
          f"{b.get('n_samples')} forward samples (loaded in {t_load:.1f} s)", flush=True)

    ck = V._Checker(m)
    wr = None
    if not a.no_witnesses:
        wr = V.recheck_witnesses(m, dense_ring=512)
        for s in (wr.manipulation, wr.observation):
            print(f"witnesses {s.name}: {s.passed}/{s.checked} pass"
                  + (f", FAILED {s.failed} {s.failed_by_check}" if s.failed else "")
                  + f"; worst margins {_fmt_worst(s)}", flush=True)
        print(f"dense occlusion (512 boundary samples, not a failure): "
              f"{wr.observation.occluded_dense}/{wr.observation.passed} R_o views hidden")
        print(f"provenance problems: {wr.provenance or 'none'}; re-check "
              f"{wr.seconds:.1f} s", flush=True)
        for f in (wr.manipulation.failures + wr.observation.failures)[:10]:
            print(f"  FAIL {f.describe()}")

    fn = V.estimate_false_negatives(m, a.samples, a.seed, a.restarts, _checker=ck)
    print(f"false negatives ({a.restarts} restarts, seed {a.seed}):")
    for r in (fn.manipulation, fn.observation):
        print(f"  {r.describe()} [{r.seconds:.1f} s]", flush=True)
    print(f"  R_o per radius [sampled, found]: {fn.observation.per_layer}")

    pw = None
    if a.power > 0:
        pw = V.estimate_search_power(m, a.power, a.seed, a.restarts, _checker=ck)
        print("search power (hidden feasible border cells recovered):")
        for r in (pw.manipulation, pw.observation):
            print(f"  {r.describe('hidden cells')} [{r.seconds:.1f} s]", flush=True)
    cross: dict = {}
    sens = None
    if a.cross_seeds or a.against:
        union: dict[str, set] = {"R_m": set(), "R_o": set()}
        nb = {}
        with tempfile.TemporaryDirectory() as tmp:
            others = [(f"file {p}", Path(p), 0.0) for p in a.against]
            for sd in a.cross_seeds:
                out = Path(tmp) / f"seed{sd}.h5"
                tb = time.perf_counter()
                subprocess.run([sys.executable, str(REPO / "cli.py"), "build", "--robot",
                                m.robot, "--resolution", str(m.manipulation.resolution),
                                "--seed", str(sd), "--out", str(out), "--no-progress"],
                               check=True, cwd=REPO, stdout=subprocess.DEVNULL)
                others.append((f"seed {sd}", out, time.perf_counter() - tb))
            for name, out, tb in others:
                c = V.cross_check_border(m, load_map(out), _checker=ck)
                cross[name] = c.to_dict()
                built = f" ({tb:.0f} s)" if tb else ""
                print(f"border cells solved by the build {name}{built}, its witnesses "
                      "re-checked:")
                for r in (c.manipulation, c.observation):
                    union[r.name].update(map(tuple, r.found_cells))
                    nb[r.name] = r.sampled
                    print(f"  {r.describe()}", flush=True)
                    print(f"    {r.describe_quality()}")
                print(f"  R_o per radius [border, solved]: {c.observation.per_layer}")
                print(f"  off the border ring, also solved: R_m {c.manipulation.beyond}, "
                      f"R_o {c.observation.beyond} cells")
        n_builds = len(others)
        for k in ("R_m", "R_o"):
            print(f"  union of the {n_builds} builds, {k}: {len(union[k])}/{nb[k]} "
                  f"border cells = {100 * len(union[k]) / max(nb[k], 1):.2f} %")
        cross["union"] = {k: int(len(v)) for k, v in union.items()}
        if a.sensitivity > 0:
            import numpy as np

            rng = np.random.default_rng(a.seed + 77)
            co = sorted(union["R_o"])
            co = [co[i] for i in sorted(rng.choice(len(co), size=min(a.sensitivity, len(co)),
                                                   replace=False))]
            sens = V.search_cells(m, sorted(union["R_m"]), co, a.restarts, a.seed,
                                  _checker=ck)
            print(f"restart search ({a.restarts} restarts) on the cells the other builds "
                  "solved (its sensitivity on the builder's real misses):")
            for r in (sens.manipulation, sens.observation):
                share = len(union[r.name]) / max(nb[r.name], 1)
                s_ = r.found / max(r.sampled, 1)
                print(f"  {r.name}: found {r.found}/{r.sampled} = {100 * s_:.0f} % "
                      f"[{r.seconds:.0f} s]; union share x sensitivity = "
                      f"{100 * share * s_:.2f} % of the border", flush=True)
    total = time.perf_counter() - t0
    print(f"total {total:.1f} s")

    if a.json_out:
        Path(a.json_out).write_text(json.dumps({
            "map": str(path), "created_utc": m.created_utc, "robot_sha256": m.robot_sha256,
            "witnesses": None if wr is None else wr.to_dict(), "false_negatives": fn.to_dict(),
            "search_power": None if pw is None else pw.to_dict(), "cross_builds": cross,
            "sensitivity": None if sens is None else sens.to_dict(),
            "seconds_total": total,
        }, indent=2, default=float))
    return 0 if wr is None or wr.ok else 1


if __name__ == "__main__":
    sys.exit(main())
