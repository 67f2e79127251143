"""``reachmap validate``: re-check every witness of a map and estimate what it missed."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

from reachmap.cli._args import ReachmapParser, nonneg_int, positive_int

if TYPE_CHECKING:  # imported by the command: scipy and pinocchio are slow to load
    from reachmap.analysis.validate import FNReport, MapWitnessStats, WitnessReport


def _fmt_worst(stats: MapWitnessStats) -> str:
    units = {"joint_limit": "rad", "distance_band": "m", "pointing": "deg", "coverage": "m",
             "area_ratio": "", "xcheck_area_rel": "(rel)", "clearance": "m"}
    parts = []
    for k, w in stats.worst.items():
        parts.append(f"{k} {w['value']:.3g} {units.get(k, '')}".rstrip())
    return ", ".join(parts) if parts else "-"


def _print_report(path: str, wr: WitnessReport, fn: FNReport | None,
                  pw: FNReport | None) -> None:
    print(f"validate {path}: robot {wr.robot} (sha256 {wr.robot_sha256[:12]}...), "
          f"robot rebuilt from the map's own URDF/TOML, Pinocchio FK, collisions "
          f"{'re-checked with coal' if wr.collision_checked else 'not claimed by the map'}")
    for s in (wr.manipulation, wr.observation):
        print(f"  witnesses {s.name}: {s.passed}/{s.checked} pass"
              + (f", {s.failed} FAIL {s.failed_by_check}" if s.failed else ""))
        print(f"    worst margins: {_fmt_worst(s)}")
    if wr.observation.checked and wr.dense_ring > 0:
        print(f"    dense occlusion test ({wr.dense_ring} boundary samples, not a failure): "
              f"{wr.observation.occluded_dense} of {wr.observation.passed} views hidden")
    print(f"  re-check time {wr.seconds:.1f} s")
    if fn is not None:
        print(f"  false negatives (infeasible cells next to feasible ones, independent "
              f"search, {fn.restarts} restarts, seed {fn.seed}):")
        for r in (fn.manipulation, fn.observation):
            print(f"    {r.describe()} [{r.seconds:.1f} s]")
    if pw is not None:
        print("  search power (hidden feasible border cells recovered):")
        for r in (pw.manipulation, pw.observation):
            print(f"    {r.describe('hidden cells')} [{r.seconds:.1f} s]")
    for p in wr.provenance:
        print(f"  PROVENANCE: {p}")
    if not wr.ok:
        shown = (wr.manipulation.failures + wr.observation.failures)[:20]
        for f in shown:
            print(f"  FAIL {f.describe()}")


def cmd_validate(a: argparse.Namespace) -> int:
    """``reachmap validate``: exit 1 when a witness fails, 0 otherwise."""
    from reachmap.analysis.validate import (
        _Checker,
        cross_check_border,
        estimate_false_negatives,
        estimate_search_power,
        recheck_witnesses,
    )
    from reachmap.io.hdf5 import load_map

    m = load_map(a.map, force=a.force)
    ck = _Checker(m)
    wr = recheck_witnesses(m, dense_ring=a.dense_ring)
    fn = (estimate_false_negatives(m, a.samples, a.seed, a.restarts, _checker=ck)
          if a.samples > 0 else None)
    pw = (estimate_search_power(m, a.power, a.seed, a.restarts, _checker=ck)
          if a.power > 0 else None)
    cross = [(p, cross_check_border(m, load_map(p, force=a.force), _checker=ck))
             for p in a.against]
    if a.json:
        out = {"map": a.map, "witnesses": wr.to_dict(),
               "false_negatives": None if fn is None else fn.to_dict(),
               "search_power": None if pw is None else pw.to_dict(),
               "against": {p: c.to_dict() for p, c in cross}}
        print(json.dumps(out, indent=2, default=float))
    else:
        _print_report(a.map, wr, fn, pw)
        for p, c in cross:
            print(f"border cells solved by {p} (its witnesses re-checked here):")
            for r in (c.manipulation, c.observation):
                print("  " + r.describe("border cells").replace(" candidates)", " in all)"))
            for r in (c.manipulation, c.observation):
                print("  " + r.describe_quality())
            print(f"  off the border ring (no feasible neighbour here), also solved by it: "
                  f"R_m {c.manipulation.beyond}, R_o {c.observation.beyond} cells")
    if not wr.ok:
        n = wr.manipulation.failed + wr.observation.failed
        first = (wr.manipulation.failures + wr.observation.failures)[:1]
        why = first[0].describe() if first else "; ".join(wr.provenance)
        print(f"reachmap: validate: {n} witness(es) fail"
              + (f", provenance: {len(wr.provenance)} problem(s)" if wr.provenance else "")
              + f"; first: {why}", file=sys.stderr)
        return 1
    return 0


class _One(argparse.Action):
    """Store one value; refuse the ``[]`` that Python 3.11's argparse makes of ``--opt=--``."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        if isinstance(values, list):
            raise argparse.ArgumentError(self, "expected one argument")
        setattr(namespace, self.dest, values)


def add_subparsers(sub: Any) -> None:
    """Register ``reachmap validate MAP [--samples N] [--seed S] [--restarts R] [--power N]
    [--dense-ring N] [--against OTHER.h5]... [--json] [--force]``."""
    sub.add_parser(
        "validate", help="re-check every witness with Pinocchio FK and estimate the "
                         "false-negative rate by an independent IK search",
        description="Re-check every stored witness with Pinocchio FK (robot rebuilt from "
                    "the map's own URDF/TOML) and coal collisions; estimate the "
                    "false-negative rate on infeasible cells next to feasible ones with an "
                    "independent scipy search. Exit 1 when any witness fails.",
        options=_validate_options)


def _validate_options(v: ReachmapParser) -> None:
    """The ``validate`` options; defaults from the signatures of the analysis functions."""
    import inspect

    from reachmap.analysis.validate import estimate_false_negatives, recheck_witnesses

    fn = inspect.signature(estimate_false_negatives).parameters
    dense = inspect.signature(recheck_witnesses).parameters["dense_ring"].default
    v.add_argument("map", help="map file (.h5)")
    v.add_argument("--samples", action=_One, type=nonneg_int, default=fn["samples"].default,
                   help="border cells searched per map (0: skip the estimate; default "
                        "%(default)s)")
    v.add_argument("--seed", action=_One, type=nonneg_int, default=fn["seed"].default,
                   help="random seed (default %(default)s)")
    v.add_argument("--restarts", action=_One, type=positive_int,
                   default=fn["restarts"].default,
                   help="random restarts per searched cell (default %(default)s)")
    v.add_argument("--power", action=_One, type=nonneg_int, default=0,
                   help="also measure the search's power on N hidden feasible border cells")
    v.add_argument("--dense-ring", action=_One, type=nonneg_int, default=dense,
                   help="also count views hidden under an occlusion test with N boundary "
                        "samples (e.g. 128; reported, not failed)")
    v.add_argument("--against", action="append", default=[], metavar="OTHER.h5",
                   help="also count the border cells of MAP where another build of the "
                        "same robot (e.g. another --seed) has a witness that passes the "
                        "checks here: a lower bound on MAP's false negatives (repeatable)")
    v.add_argument("--json", action="store_true", help="print the report as JSON")
    v.add_argument("--force", action="store_true",
                   help="load despite a schema-version mismatch")
    v.set_defaults(func=cmd_validate)
