"""CLI subcommands ``plan``, ``prob`` and ``simulate`` (registered by ``reachmap.cli``).

``add_subparsers(subparsers)`` adds the three parsers to an ``argparse`` sub-parser
action; each sets ``func`` to a handler ``handler(args) -> int`` returning the exit code:
0 on success, 2 for bad input (malformed or non-finite numbers, wrong arity, a negative
radius, a TROI radius outside the map's range, a map for another robot or schema), 3 when
a constraint set is empty (:class:`~reachmap.errors.InfeasibleProblem`). Errors are one
line on stderr. Yaw in radians, lengths in metres.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import sys
from typing import Any

import numpy as np

from ..errors import InfeasibleProblem, InputError, ReachmapError
from .energy import METRICS, CostModel
from .expectation import TRUNCATIONS, MPOIModel
from .regions import MapRegions, Regions, RingRegions


# ------------------------------------------------------------------------- parsing
def parse_numbers(text: str, n: int, what: str, names: str) -> list[float]:
    """Parse exactly ``n`` comma-separated finite numbers, else raise InputError."""
    parts = str(text).split(",")
    if len(parts) != n:
        raise InputError(f"{what}: expected {names} ({n} comma-separated numbers), "
                         f"got {text!r}")
    out = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise InputError(f"{what}: {p.strip()!r} is not a number in {text!r}") from None
        if not math.isfinite(v):
            raise InputError(f"{what}: numbers must be finite, got {p.strip()!r} in {text!r}")
        out.append(v)
    return out


def parse_pose(text: str, what: str) -> np.ndarray:
    """``x,y,yaw`` [m, m, rad] -> array (3,)."""
    return np.array(parse_numbers(text, 3, what, "x,y,yaw"))


def parse_troi(text: str, what: str = "--troi") -> np.ndarray:
    """``x,y,r`` [m] with r > 0 -> array (3,)."""
    t = np.array(parse_numbers(text, 3, what, "x,y,r"))
    if t[2] <= 0:
        raise InputError(f"{what}: the TROI radius must be > 0 m, got {t[2]:g}")
    return t


def read_field(path: str) -> np.ndarray:
    """TROIs from a CSV file: one ``x,y,r`` per row [m], optional header row ``x,y,r``."""
    try:
        with open(path, newline="") as f:
            rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)]
    except OSError as err:
        raise InputError(f"--field: cannot read {path!r}: {err.strerror}") from err
    if rows and [c.strip().lower() for c in rows[0]] == ["x", "y", "r"]:
        rows = rows[1:]
    if not rows:
        raise InputError(f"--field: {path!r} has no TROI row")
    return np.array([parse_troi(",".join(r), f"--field {path} line {k + 1}")
                     for k, r in enumerate(rows)])


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())


# ------------------------------------------------------------------------ options
def add_model_options(p: argparse.ArgumentParser, title: str = "cost and MPOI model") -> None:
    """The cost-model and MPOI-model options shared by plan, prob, simulate and plot."""
    g = p.add_argument_group(title)
    g.add_argument("--metric", choices=METRICS, default="euclidean",
                   help="translation term of d: ||dX|| (default) or ||dX||^2 (paper, literal)")
    g.add_argument("--gamma", type=float, default=2.0, help="weight of d in c (default 2)")
    g.add_argument("--beta", type=float, default=0.0, help="weight of the yaw term of d")
    g.add_argument("--sigma2", type=float, default=None,
                   help="MPOI variance per axis [m^2] (default: r_w, paper V-A)")
    g.add_argument("--truncation", choices=TRUNCATIONS, default="troi",
                   help="truncate the MPOI Gaussian to the TROI disc (default) or not")


def _add_region_options(p: argparse.ArgumentParser, required: bool = False) -> None:
    g = p.add_argument_group("regions")
    g.add_argument("--map", metavar="MAP", help="HDF5 map file (reachmap build)")
    g.add_argument("--map-sha256", default=None, help="expected robot SHA-256 of the map")
    g.add_argument("--force", action="store_true", help="load a map despite a mismatch")
    g.add_argument("--rings", metavar="RO_IN,RO_OUT,RM_IN,RM_OUT",
                   help="analytic ring regions [m] instead of a map")


_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


def _allow_negative_values(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Let values such as ``-1.5,0,0`` follow an option (argparse would take them for an
    option; ``--start=-1.5,0,0`` works in any case)."""
    p._negative_number_matcher = _NEGATIVE_VALUE  # type: ignore[attr-defined]
    return p


def add_subparsers(subparsers: Any) -> None:
    """Register ``plan``, ``prob`` and ``simulate`` on an argparse sub-parser action."""
    p = subparsers.add_parser(
        "plan", help="plan body key states for one or more TROIs",
        description="Plan the CAPM key states (x_b,k1, arm for k2, x_b,k3, x_b,kmax) for "
                    "TROIs in a row.")
    _allow_negative_values(p)
    _add_region_options(p)
    p.add_argument("--start", required=True, metavar="x,y,yaw", help="start body pose")
    p.add_argument("--troi", action="append", metavar="x,y,r",
                   help="TROI centre and radius (repeat for a sequence)")
    p.add_argument("--field", metavar="FILE.csv", help="TROIs from a CSV file (x,y,r rows)")
    p.add_argument("--end", required=True, metavar="x,y,yaw", help="end body pose")
    p.add_argument("--algorithm", choices=("a", "b", "c"), default="c",
                   help="a: deterministic, b: decoupled, c: CAPM (default)")
    add_model_options(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_plan)

    p = subparsers.add_parser("prob", help="p(x_b) that a body pose can flame the MPOI",
                              description="P[x_b in R_m(X_hat)] for a TROI (eq. 11-12).")
    _allow_negative_values(p)
    _add_region_options(p)
    p.add_argument("--body", required=True, metavar="x,y,yaw", help="body pose")
    p.add_argument("--troi", required=True, metavar="x,y,r", help="TROI centre and radius")
    add_model_options(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_prob)

    p = subparsers.add_parser("simulate", help="the Table II study (paper V-A)",
                              description="Compare Alg. a, b and c on random TROIs.")
    _allow_negative_values(p)
    p.add_argument("--n", type=int, default=1000, help="number of TROIs (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--regions", choices=("maps", "rings"), default="rings",
                   help="map regions (needs --map) or the paper's rings (default)")
    _add_region_options(p)
    p.add_argument("--synthetic", action="store_true",
                   help="with --regions maps: the synthetic test map (NOT a robot)")
    p.add_argument("--start-yaw", choices=("random", "facing"), default="random",
                   help="start yaw: uniform per TROI (default) or facing the TROI")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--out", metavar="DIR", help="write study.json, table.txt, study.png")
    add_model_options(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_simulate)


# ------------------------------------------------------------------------ helpers
def _models(args: argparse.Namespace) -> tuple[CostModel, MPOIModel]:
    for k in ("gamma", "beta", "sigma2"):
        v = getattr(args, k)
        if v is not None and not math.isfinite(v):
            raise InputError(f"--{k} must be finite, got {v}")
    return (CostModel(gamma=args.gamma, beta=args.beta, metric=args.metric),
            MPOIModel(sigma2=args.sigma2, truncation=args.truncation))


def _regions(args: argparse.Namespace) -> Regions:
    if args.rings is not None and args.map:
        raise InputError("give either --map or --rings, not both")
    if args.rings is not None:
        v = parse_numbers(args.rings, 4, "--rings", "RO_IN,RO_OUT,RM_IN,RM_OUT")
        if min(v) < 0:
            raise InputError(f"--rings: radii must be >= 0, got {args.rings!r}")
        return RingRegions(*v)
    if getattr(args, "synthetic", False):
        from .synthetic import synthetic_reach_map

        return MapRegions(synthetic_reach_map())
    if not args.map:
        raise InputError("a map is needed: --map MAP (or --rings for analytic rings)")
    try:
        from ..mapio import load_map
    except ImportError as err:
        raise InputError(f"cannot load maps: reachmap.mapio is not available ({err})") from err
    return MapRegions(load_map(args.map, expected_sha256=args.map_sha256, force=args.force))


def _run(handler: Any, args: argparse.Namespace) -> int:
    try:
        return handler(args)
    except InfeasibleProblem as err:
        print(f"error: infeasible ({err.constraint} is empty): {_one_line(err)}",
              file=sys.stderr)
        return 3
    except ReachmapError as err:
        print(f"error: {_one_line(err)}", file=sys.stderr)
        return 2


# ----------------------------------------------------------------------- handlers
def cmd_plan(args: argparse.Namespace) -> int:
    """``reachmap plan``: key states as text or the ``plan`` JSON contract."""
    return _run(_plan, args)


def _plan(args: argparse.Namespace) -> int:
    from .planners import make_planner

    start = parse_pose(args.start, "--start")
    end = parse_pose(args.end, "--end")
    trois = [parse_troi(t) for t in (args.troi or [])]
    if args.field:
        trois.extend(read_field(args.field))
    if not trois:
        raise InputError("give at least one --troi x,y,r or --field FILE.csv")
    cost, mpoi = _models(args)
    regions = _regions(args)
    for t in trois:
        regions.check_radius(float(t[2]))
    planner = make_planner(args.algorithm, regions, cost=cost, mpoi=mpoi)
    plans = planner.plan_sequence(start, np.array(trois), end)
    dicts = [p.to_json_dict() for p in plans]
    if args.json:
        out = dicts[0] if len(dicts) == 1 else {
            "plans": dicts, "expected_energy": float(sum(p.expected_energy for p in plans)),
            "cost_model": cost.to_dict(), "mpoi_model": mpoi.to_dict()}
        print(json.dumps(out, indent=2))
        return 0
    for k, d in enumerate(dicts):
        ks = d["key_states"]
        t = d["troi"]
        print(f"TROI {k + 1}: ({t['x']:.3f}, {t['y']:.3f}) r={t['r']:.3f} m  "
              f"algorithm {d['algorithm']}")
        for name in ("k1", "k3", "kmax"):
            s = ks[name]
            print(f"  {name:<5} x={s['x']:8.3f} m  y={s['y']:8.3f} m  yaw={s['yaw']:7.3f} rad")
        print(f"  p(k1) = {d['p']:.4f}   expected energy = {d['expected_energy']:.4f}")
    return 0


def cmd_prob(args: argparse.Namespace) -> int:
    """``reachmap prob``: p(x_b) by the reference evaluator."""
    return _run(_prob, args)


def _prob(args: argparse.Namespace) -> int:
    from .planners import CapmPlanner

    body = parse_pose(args.body, "--body")
    troi = parse_troi(args.troi)
    cost, mpoi = _models(args)
    regions = _regions(args)
    regions.check_radius(float(troi[2]))
    p = float(CapmPlanner(regions, cost=cost, mpoi=mpoi).probability(body, troi)[0])
    if args.json:
        print(json.dumps({"p": p, "mpoi_model": mpoi.to_dict(),
                          "body": {"x": body[0], "y": body[1], "yaw": body[2]},
                          "troi": {"x": troi[0], "y": troi[1], "r": troi[2]},
                          "regions": regions.describe()}, indent=2))
    else:
        print(f"p = {p:.4f}")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    """``reachmap simulate``: the Table II study."""
    return _run(_simulate, args)


def _simulate(args: argparse.Namespace) -> int:
    from .study import StudyConfig, default_rings, run_study

    if args.n < 1 or args.seed < 0 or args.workers < 1:
        raise InputError("--n and --workers must be >= 1 and --seed >= 0")
    cost, mpoi = _models(args)
    if args.regions == "rings":
        regions: Regions = _regions(args) if args.rings is not None else default_rings()
    else:
        if args.rings is not None:
            raise InputError("--regions maps takes --map, not --rings")
        regions = _regions(args)
    res = run_study(regions, StudyConfig(n=args.n, seed=args.seed, start_yaw=args.start_yaw),
                    cost=cost, mpoi=mpoi,
                    workers=args.workers)
    out = res.to_json()
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "study.json"), "w") as f:
            json.dump(out, f, indent=2)
        with open(os.path.join(args.out, "table.txt"), "w") as f:
            f.write(res.table() + "\n")
        res.plot(os.path.join(args.out, "study.png"))
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(res.table())
        print(f"verifier: {out['params']['verifier']}; {res.seconds:.1f} s")
    return 0


def example_plan_text(reach_map: Any) -> str:
    """A short CAPM example on a map (used by ``reachmap demo``): one TROI 3 m ahead."""
    from .planners import CapmPlanner, DecoupledPlanner, DeterministicPlanner

    regions = MapRegions(reach_map)
    r = float(reach_map.observation.r[len(reach_map.observation.r) // 2])
    start, troi, end = np.array([0.0, 0.0, 0.0]), np.array([3.0, 0.0, r]), np.array(
        [6.0, 0.0, 0.0])
    lines = [f"Example: start (0, 0, 0), TROI (3, 0) r = {r:.2f} m, end (6, 0, 0); "
             "Euclidean d, gamma = 2, MPOI ~ N(X_w, r_w I) truncated to the TROI"]
    try:
        for cls in (DeterministicPlanner, DecoupledPlanner, CapmPlanner):
            pl = cls(regions).plan(start, troi, end)
            k1 = pl.k1
            lines.append(f"  {cls.__name__:<21} k1 = ({k1[0]:6.3f}, {k1[1]:6.3f}, "
                         f"{k1[2]:6.3f})  p(k1) = {pl.p:.3f}  E[energy] = "
                         f"{pl.expected_energy:.3f}")
    except ReachmapError as err:
        lines.append(f"  planning failed: {_one_line(err)}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point with just these three subcommands (for tests)."""
    parser = argparse.ArgumentParser(prog="reachmap")
    add_subparsers(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))
