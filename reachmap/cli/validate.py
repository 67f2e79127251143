"""``reachmap validate``: re-check every witness of a map and estimate what it missed."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TextIO

from reachmap.cli._args import ReachmapParser, nonneg_int, positive_int

if TYPE_CHECKING:  # imported by the command: scipy and pinocchio are slow to load
    from reachmap.analysis.validate import FNReport, MapWitnessStats, WitnessReport


def distance_samples(text: str) -> int | None:
    """argparse type of ``--distance-samples``: an integer >= 0, or ``all`` (None)."""
    if text.strip().lower() == "all":
        return None
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer or 'all': {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 or 'all', got {text!r}")
    return v


class _Progress:
    """Progress of the validation phases on stderr: a tqdm bar on a terminal; elsewhere
    one line per finished phase (with its time), and one line with the estimated time
    left for a phase still running after a minute (then every 10 minutes)."""

    def __init__(self, stream: TextIO | None = None, tty: bool | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.out = sys.stderr if stream is None else stream
        self.tty = (bool(getattr(self.out, "isatty", lambda: False)()) if tty is None
                    else tty)
        self.clock = clock
        self.phase: str | None = None
        self.t0 = 0.0
        self.next_note = 60.0
        self.finished = False
        self.bar: Any = None

    def __call__(self, phase: str, done: int, total: int) -> None:
        now = self.clock()
        if phase != self.phase:
            self.phase, self.t0, self.next_note, self.finished = phase, now, 60.0, False
            if self.tty:
                if self.bar is None:
                    from tqdm.auto import tqdm

                    self.bar = tqdm(total=max(total, 1), file=self.out, dynamic_ncols=True,
                                    smoothing=0, unit="", leave=False)
                self.bar.reset(total=max(total, 1))
                self.bar.set_description_str(f"validate: {phase}", refresh=True)
        el = now - self.t0
        if self.tty:
            self.bar.update(done - self.bar.n)
            if done >= total:
                self.bar.refresh()
        elif done >= total:
            if not self.finished:
                print(f"validate: {phase}: {total:,} done in {el:.1f} s", file=self.out,
                      flush=True)
            self.finished = True
        elif el >= self.next_note and done > 0:
            left = el * (total - done) / done
            print(f"validate: {phase}: {done:,} of {total:,} in {el:.0f} s, about "
                  f"{left:.0f} s left", file=self.out, flush=True)
            self.next_note = el + 600.0

    def close(self) -> None:
        """Remove the bar (terminal)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _mm(v: float | None) -> str:
    return "-" if v is None else f"{1e3 * v:.2f}"


def _fmt_clearance(stats: MapWitnessStats, min_clearance: float) -> str:
    c = stats.clearance
    if not c or not c.get("n"):
        return "clearance: not measured"
    out = (f"clearance of {c['n']:,} measured witnesses [mm]: min {_mm(c['min'])}, "
           f"1st percentile {_mm(c['p01'])}, median {_mm(c['median'])}")
    if min_clearance > 0:
        out += (f"; {stats.below_min_clearance:,} below min_clearance "
                f"{1e3 * min_clearance:.1f} mm")
    return out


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
    print(f"  {wr.describe_distance()}")
    mc = float(wr.distance.get("min_clearance", 0.0) or 0.0)
    for s in (wr.manipulation, wr.observation):
        print(f"  witnesses {s.name}: {s.passed}/{s.checked} pass"
              + (f", {s.failed} FAIL {s.failed_by_check}" if s.failed else ""))
        print(f"    worst margins: {_fmt_worst(s)}")
        if wr.collision_checked:
            print(f"    {_fmt_clearance(s, mc)}")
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
    """``reachmap validate``: exit 1 when a witness fails, 0 otherwise. Every layer of a map
    of several target heights is validated, each with the robot rebuilt at its height."""
    from reachmap.analysis.validate import (
        _Checker,
        cross_check_border,
        estimate_false_negatives,
        estimate_search_power,
        recheck_witnesses,
    )
    from reachmap.io.hdf5 import load_stack

    stack = load_stack(a.map, force=a.force)
    others = [(p, load_stack(p, force=a.force)) for p in a.against]
    # the other maps' layers of the same heights (InputError naming their layers otherwise)
    pairs = [[(p, o.layer(m.target_height)) for p, o in others] for m in stack.layers]
    results = []
    prog = None if a.no_progress else _Progress()
    try:
        for m, against in zip(stack.layers, pairs, strict=True):
            ck = _Checker(m)  # the robot at this layer's target height
            wr = recheck_witnesses(m, dense_ring=a.dense_ring,
                                   distance_samples=a.distance_samples, seed=a.seed,
                                   hulls=a.hulls, progress=prog)
            fn = (estimate_false_negatives(m, a.samples, a.seed, a.restarts, _checker=ck,
                                           progress=prog) if a.samples > 0 else None)
            pw = (estimate_search_power(m, a.power, a.seed, a.restarts, _checker=ck,
                                        progress=prog) if a.power > 0 else None)
            cross = [(p, cross_check_border(m, o, _checker=ck)) for p, o in against]
            results.append((m, wr, fn, pw, cross))
    finally:
        if prog is not None:
            prog.close()
    several = len(results) > 1
    if a.json:
        outs = [{"target_height": float(m.target_height), "witnesses": wr.to_dict(),
                 "false_negatives": None if fn is None else fn.to_dict(),
                 "search_power": None if pw is None else pw.to_dict(),
                 "against": {p: c.to_dict() for p, c in cross}}
                for m, wr, fn, pw, cross in results]
        out = ({"map": a.map, "target_heights": list(stack.heights), "layers": outs}
               if several else {"map": a.map, **outs[0]})
        print(json.dumps(out, indent=2, default=float))
    else:
        for n, (m, wr, fn, pw, cross) in enumerate(results):
            if several:
                print(("\n" if n else "") + f"layer h = {float(m.target_height):.2f} m "
                      f"({n + 1} of {len(results)}; robot rebuilt at this target height):")
            elif m.target_height:
                print(f"target height h = {float(m.target_height):g} m (robot rebuilt at it)")
            _print_report(a.map, wr, fn, pw)
            for p, c in cross:
                print(f"border cells solved by {p} (its witnesses re-checked here):")
                for r in (c.manipulation, c.observation):
                    print("  " + r.describe("border cells").replace(" candidates)", " in all)"))
                for r in (c.manipulation, c.observation):
                    print("  " + r.describe_quality())
                print(f"  off the border ring (no feasible neighbour here), also solved by it: "
                      f"R_m {c.manipulation.beyond}, R_o {c.observation.beyond} cells")
    bad = [(m, wr) for m, wr, *_ in results if not wr.ok]
    if bad:
        m, wr = bad[0]
        n = sum(w.manipulation.failed + w.observation.failed for _, w in bad)
        first = (wr.manipulation.failures + wr.observation.failures)[:1]
        why = first[0].describe() if first else "; ".join(wr.provenance)
        where = f" (layer h = {float(m.target_height):.2f} m)" if several else ""
        print(f"reachmap: validate: {n} witness(es) fail"
              + (f", provenance: {len(wr.provenance)} problem(s)" if wr.provenance else "")
              + f"; first{where}: {why}", file=sys.stderr)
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
    [--dense-ring N] [--distance-samples N|all] [--hulls | --no-hulls] [--against
    OTHER.h5]... [--json] [--force] [--no-progress]``."""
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

    from reachmap.analysis.validate import (
        DEFAULT_DISTANCE_SAMPLES,
        estimate_false_negatives,
        recheck_witnesses,
    )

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
    v.add_argument("--distance-samples", action=_One, type=distance_samples,
                   default=DEFAULT_DISTANCE_SAMPLES, metavar="N|all",
                   help="witnesses per map (random, --seed) whose coal signed distance is "
                        "measured: the second opinion on collisions and the clearance "
                        "distribution; every witness still gets the collision query and, "
                        "when the task has a min_clearance, the check of it (0: skip; "
                        "all: every witness; default %(default)s)")
    v.add_argument("--hulls", action=argparse.BooleanOptionalAction, default=True,
                   help="measure signed distances on the convex hulls of mesh geometry "
                        "first, the mesh itself only for pairs whose hull is within 1 mm "
                        "of the least distance (same values, far faster on meshes; "
                        "default: on)")
    v.add_argument("--against", action="append", default=[], metavar="OTHER.h5",
                   help="also count the border cells of MAP where another build of the "
                        "same robot (e.g. another --seed) has a witness that passes the "
                        "checks here: a lower bound on MAP's false negatives (repeatable)")
    v.add_argument("--json", action="store_true", help="print the report as JSON")
    v.add_argument("--force", action="store_true",
                   help="load despite a schema-version mismatch")
    v.add_argument("--no-progress", action="store_true",
                   help="no progress output on stderr")
    v.set_defaults(func=cmd_validate)
