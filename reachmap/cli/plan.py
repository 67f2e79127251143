"""``reachmap plan``, ``prob`` and ``simulate`` (registered by ``reachmap.cli._main``).

``add_subparsers(subparsers)`` registers the three parsers; each sets ``func`` to a handler
``handler(args) -> int``. Errors are raised as :class:`~reachmap.errors.ReachmapError`
(bad input, an unusable map: exit 2) or :class:`~reachmap.errors.InfeasibleProblem` (a
constraint set is empty: exit 3) and printed as one line by :func:`reachmap.cli.main`.
Yaw in radians, lengths in metres.

Module level imports only the standard library: numpy and the planner are imported by the
commands, and the model options' defaults are read from
:class:`~reachmap.planning.energy.CostModel` and
:class:`~reachmap.planning.expectation.MPOIModel` when the options are added.

The text output says in words what each number is, then gives its symbol in the paper.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from reachmap.cli._args import (
    ReachmapParser,
    allow_negative_values,
    one_line,
    record_default,
    status,
)
from reachmap.cli.maps import finite_float
from reachmap.errors import InputError, ReachmapError

if TYPE_CHECKING:
    import numpy as np

    from reachmap.planning.energy import CostModel
    from reachmap.planning.expectation import MPOIModel
    from reachmap.planning.regions import Regions


# ------------------------------------------------------------------------- parsing
def parse_numbers(text: str, n: int, what: str, names: str) -> list[float]:
    """Exactly ``n`` comma-separated finite numbers, else InputError:
    :func:`reachmap.field.parse_numbers` (the one definition; imported here, not when the
    CLI starts)."""
    from reachmap.field import parse_numbers as _parse_numbers

    return _parse_numbers(text, n, what, names)


def parse_pose(text: str, what: str) -> np.ndarray:
    """``x,y,yaw`` [m, m, rad] -> array (3,): :func:`reachmap.field.parse_pose` (the one
    definition; imported here, not when the CLI starts)."""
    from reachmap.field import parse_pose as _parse_pose

    return _parse_pose(text, what)


def parse_troi(text: str, what: str = "--troi", height: float = 0.0) -> np.ndarray:
    """``x,y,r`` or ``x,y,r,h`` [m] with r > 0 -> array (4,) ``x, y, r, h``: h is the
    TROI's target height above the ground the body stands on (``height`` when not given).
    """
    import numpy as np

    n = len(str(text).split(","))
    t = np.array(parse_numbers(text, 4 if n == 4 else 3, what,
                               "x,y,r or x,y,r,h" if n > 3 else "x,y,r"))
    if t[2] <= 0:
        raise InputError(f"{what}: the TROI radius must be > 0 m, got {t[2]:g}")
    return t if len(t) == 4 else np.append(t, float(height))


def read_field(path: str, height: float = 0.0) -> np.ndarray:
    """TROIs from a CSV file: one ``x,y,r`` or ``x,y,r,h`` per row [m] (h: the target
    height, ``height`` when not given), optional header row ``x,y,r`` or ``x,y,r,h``;
    returns (n, 4) ``x, y, r, h``."""
    try:
        with open(path, newline="") as f:
            rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)]
    except OSError as err:
        raise InputError(f"--field: cannot read {path!r}: {err.strerror}") from err
    if rows and [c.strip().lower() for c in rows[0]] in (["x", "y", "r"], ["x", "y", "r", "h"]):
        rows = rows[1:]
    if not rows:
        raise InputError(f"--field: {path!r} has no TROI row")
    import numpy as np

    return np.array([parse_troi(",".join(r), f"--field {path} line {k + 1}", height)
                     for k, r in enumerate(rows)])


# ------------------------------------------------------------------------ options
def add_model_options(p: argparse.ArgumentParser, title: str = "cost and MPOI model") -> None:
    """The cost-model and MPOI-model options shared by plan, prob, simulate and plot;
    defaults and choices from :class:`CostModel` and :class:`MPOIModel`."""
    from reachmap.planning.energy import METRICS, CostModel
    from reachmap.planning.expectation import TRUNCATIONS, MPOIModel

    g = p.add_argument_group(title)
    g.add_argument("--metric", choices=METRICS, default=record_default(CostModel, "metric"),
                   help="translation term of d: ||dX|| (euclidean) or ||dX||^2 (squared: "
                        "the paper, literal); default %(default)s")
    g.add_argument("--gamma", type=float, default=record_default(CostModel, "gamma"),
                   help="energy per unit of d, i.e. per metre of body travel with the "
                        "euclidean metric; each body move costs 1 (default %(default)s)")
    g.add_argument("--beta", type=float, default=record_default(CostModel, "beta"),
                   help="weight of the yaw term 1 - |cos(dyaw/2)| in d (default %(default)s)")
    g.add_argument("--sigma2", type=float, default=record_default(MPOIModel, "sigma2"),
                   help="MPOI variance per axis [m^2] (default: r_w, paper V-A)")
    g.add_argument("--truncation", choices=TRUNCATIONS,
                   default=record_default(MPOIModel, "truncation"),
                   help="truncate the MPOI Gaussian to the TROI disc (troi, default) or not")


HEIGHT_HELP = ("target height of the TROIs [m] above the ground the body stands on "
               "(default 0: on the ground); a map built with --target-heights has one layer "
               "per height, and a height not within 0.01 m of one of them is an error "
               "naming the layers; analytic rings take any height")


def _add_region_options(p: argparse.ArgumentParser, required: bool = False) -> None:
    g = p.add_argument_group("regions")
    g.add_argument("--map", metavar="MAP", help="HDF5 map file (reachmap build)")
    g.add_argument("--height", type=finite_float, default=0.0, metavar="H", help=HEIGHT_HELP)
    g.add_argument("--map-sha256", default=None, help="expected robot SHA-256 of the map")
    g.add_argument("--force", action="store_true", help="load a map despite a mismatch")
    g.add_argument("--rings", metavar="RO_IN,RO_OUT,RM_IN,RM_OUT",
                   help="analytic ring regions [m] instead of a map")


def _plan_options(p: ReachmapParser) -> None:
    allow_negative_values(p)
    _add_region_options(p)
    p.add_argument("--start", required=True, metavar="x,y,yaw", help="start body pose")
    p.add_argument("--troi", action="append", metavar="x,y,r[,h]",
                   help="TROI centre and radius [m] (repeat for a sequence); an optional 4th "
                        "number is its target height h [m] (default --height): TROIs at "
                        "different heights are planned on their own map layers")
    p.add_argument("--field", metavar="FILE.csv",
                   help="TROIs from a CSV file (x,y,r or x,y,r,h rows)")
    p.add_argument("--end", required=True, metavar="x,y,yaw", help="end body pose")
    p.add_argument("--algorithm", choices=("a", "b", "c"), default="c",
                   help="a: deterministic, b: decoupled, c: CAPM (default)")
    add_model_options(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_plan)


def _prob_options(p: ReachmapParser) -> None:
    allow_negative_values(p)
    _add_region_options(p)
    p.add_argument("--body", required=True, metavar="x,y,yaw", help="body pose")
    p.add_argument("--troi", required=True, metavar="x,y,r[,h]",
                   help="TROI centre and radius [m]; an optional 4th number is its target "
                        "height h [m] (default --height)")
    add_model_options(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_prob)


def _simulate_options(p: ReachmapParser) -> None:
    """The ``simulate`` options; --n, --seed and --start-yaw default to StudyConfig's."""
    from reachmap.planning.study import START_YAWS, StudyConfig

    allow_negative_values(p)
    p.add_argument("--n", type=int, default=record_default(StudyConfig, "n"),
                   help="number of TROIs (default %(default)s)")
    p.add_argument("--seed", type=int, default=record_default(StudyConfig, "seed"),
                   help="random seed (default %(default)s)")
    p.add_argument("--regions", choices=("maps", "rings"), default="rings",
                   help="map regions (needs --map) or the paper's rings (default)")
    _add_region_options(p)
    p.add_argument("--synthetic", action="store_true",
                   help="with --regions maps: the synthetic test map (NOT a robot)")
    p.add_argument("--start-yaw", choices=START_YAWS,
                   default=record_default(StudyConfig, "start_yaw"),
                   help="start yaw: uniform per TROI (random) or facing the TROI; default "
                        "%(default)s")
    p.add_argument("--workers", type=int, default=0,
                   help="worker processes (default 0: one per usable core; results do not "
                        "depend on it)")
    p.add_argument("--out", metavar="DIR", help="write study.json, table.txt, study.png")
    add_model_options(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_simulate)


def add_subparsers(subparsers: Any) -> None:
    """Register ``plan``, ``prob`` and ``simulate`` (their options are added when used)."""
    subparsers.add_parser(
        "plan", help="plan body key states for one or more TROIs",
        description="Plan the CAPM key states (x_b,k1, arm for k2, x_b,k3, x_b,kmax) for "
                    "TROIs in a row.", options=_plan_options)
    subparsers.add_parser(
        "prob", help="p(x_b): probability that the tool reaches the MPOI from a body pose",
        description="The probability that the MPOI, known only as a distribution over the "
                    "TROI, is reachable from a body pose without moving the body: "
                    "P[x_b in R_m(X_hat)] (eq. 11-12).", options=_prob_options)
    subparsers.add_parser(
        "simulate", help="the Table II study (paper V-A)",
        description="Compare Alg. a, b and c on random TROIs.", options=_simulate_options)


# ------------------------------------------------------------------------ helpers
def _models(args: argparse.Namespace) -> tuple[CostModel, MPOIModel]:
    from reachmap.planning.energy import CostModel
    from reachmap.planning.expectation import MPOIModel

    for k in ("gamma", "beta", "sigma2"):
        v = getattr(args, k)
        if v is not None and not math.isfinite(v):
            raise InputError(f"--{k} must be finite, got {v}")
    return (CostModel(gamma=args.gamma, beta=args.beta, metric=args.metric),
            MPOIModel(sigma2=args.sigma2, truncation=args.truncation))


def _regions(args: argparse.Namespace, witnesses: bool | str = True,
             height: float | None = None) -> Regions:
    """The regions of the options (--map, --rings, --synthetic) for TROIs at target height
    ``height`` [m] (default ``--height``): the map's layer of that height
    (:meth:`reachmap.maps.MapStack.layer`; rings do not depend on it); ``witnesses``: read
    the map's witness configurations too (``prob`` needs none)."""
    return _regions_for(args, witnesses)(args.height if height is None else height)


def _regions_for(args: argparse.Namespace,
                 witnesses: bool | str = True) -> Callable[[float], Regions]:
    """A function height [m] -> the regions of the options at that target height; the map
    file is read once and each layer's regions are made once."""
    from reachmap.planning.regions import MapRegions, RingRegions

    if args.rings is not None and args.map:
        raise InputError("give either --map or --rings, not both")
    if args.rings is not None:
        v = parse_numbers(args.rings, 4, "--rings", "RO_IN,RO_OUT,RM_IN,RM_OUT")
        if min(v) < 0:
            raise InputError(f"--rings: radii must be >= 0, got {args.rings!r}")
        rings = RingRegions(*v)
        return lambda _h: rings
    from reachmap.maps import MapStack

    made: dict[float, Regions] = {}  # by the layer's height: each layer's regions once
    asked: dict[float, Regions] = {}  # by the height asked for
    if getattr(args, "synthetic", False):
        from reachmap.planning.synthetic import synthetic_reach_map

        stack = MapStack((synthetic_reach_map(),))

        def layer(h: float) -> Any:
            return stack.layer(h)
    else:
        if not args.map:
            raise InputError("a map is needed: --map MAP (or --rings for analytic rings)")
        try:
            from reachmap.io.hdf5 import load_map
        except ImportError as err:
            raise InputError(f"cannot load maps: reachmap.io.hdf5 is not available "
                             f"({err})") from err

        def layer(h: float) -> Any:
            # the layer within HEIGHT_TOL of h, read alone (the rule of MapStack.layer;
            # InputError naming the layers otherwise, never a nearest layer)
            return load_map(args.map, height=h, expected_sha256=args.map_sha256,
                            force=args.force, witnesses=witnesses)

    def regions_at(h: float) -> Regions:
        if h not in asked:
            m = layer(h)
            key = float(m.target_height)
            if key not in made:
                made[key] = MapRegions(m)
            asked[h] = made[key]
        return asked[h]

    return regions_at


# ------------------------------------------------------------------- plain words
# what p is, in words (the symbol follows in the output)
P_WORDS = "probability that the MPOI is reachable from {where} without moving the body"

ALGORITHM_WORDS = {
    "a": "deterministic: takes the TROI centre for the MPOI, no close-up view",
    "b": "decoupled: stops where the camera sees the TROI, then plans a second move to act",
    "c": "CAPM: stops for the view where the tool will most likely reach the MPOI too, "
         "for the least expected energy",
}

# Why Alg. a can show a lower p(k1) with the same energy as CAPM: not a defect. Alg. a's
# energy is c0 + c_u whatever p is (Plan.energy_is_expectation is False): it acts from k1
# without a close-up view and fails in the 1 - p of runs where the MPOI is out of reach,
# at no energy (Plan.success_probability = p). Both p come from the same evaluator and
# both energies from the same cost model (tests/test_planning_planners.py
# test_what_the_energies_and_p_of_each_plan_mean).
DETERMINISTIC_NOTE = (
    "Why can a show a lower p(k1) than c for the same expected energy? Alg. a never takes "
    "the close-up view: it drives to k1 and acts from there, so its energy is that of its "
    "one path whatever p(k1) is. In the 1 - p(k1) of runs where the MPOI is out of the "
    "tool's reach from k1, a fails, and that failure costs nothing in its energy figure. "
    "b and c pay for a second move in those runs; c chooses k1 so that they are rare.")


def energy_words(cost: CostModel) -> str:
    """The unit of the cost model's energy in words, read off its definition
    ``c = 1_move + gamma * d`` with ``d = ||dX||^m + beta * (1 - |cos(dyaw / 2)|)``
    (:mod:`reachmap.planning.energy`, paper eq. 9-10)."""
    unit = "metre" if cost.power == 1 else "square metre (||dX||^2)"
    words = (f"1 per body move plus {cost.gamma:g} (gamma) per {unit} of straight-line "
             "body travel between key states")
    if cost.beta:
        words += (f", plus {cost.gamma * cost.beta:g} (gamma beta) per unit of the yaw term "
                  "1 - |cos(dyaw/2)|")
    return words


def _pose_text(v: Any) -> str:
    return f"({v[0]:6.3f}, {v[1]:6.3f}, {v[2]:6.3f})"


# ----------------------------------------------------------------------- handlers
def cmd_plan(args: argparse.Namespace) -> int:
    """``reachmap plan``: key states as text (words first) or the ``plan`` JSON contract."""
    import numpy as np

    from reachmap.planning.planners import make_planner, plan_layers

    start = parse_pose(args.start, "--start")
    end = parse_pose(args.end, "--end")
    trois = [parse_troi(t, height=args.height) for t in (args.troi or [])]
    if args.field:
        trois.extend(read_field(args.field, args.height))
    if not trois:
        raise InputError("give at least one --troi x,y,r or --field FILE.csv")
    cost, mpoi = _models(args)
    if args.map:
        status(f"loading the map {args.map} ...")
    regions_at = _regions_for(args, witnesses="lazy")  # reads the 2-3 witnesses it reports
    planners: dict[int, Any] = {}
    per_troi = []
    for t in trois:  # one planner per map layer, each TROI on the layer of its height
        regions = regions_at(float(t[3]))
        regions.check_radius(float(t[2]))
        if id(regions) not in planners:
            planners[id(regions)] = make_planner(args.algorithm, regions, cost=cost, mpoi=mpoi)
        per_troi.append(planners[id(regions)])  # TROIs of one layer share its planner
    status("planning (the first run compiles the planner's kernels, 10-20 s) ...")
    plans = plan_layers(per_troi, start, np.array(trois)[:, :3], end)
    dicts = [p.to_json_dict() for p in plans]
    for d, t in zip(dicts, trois, strict=True):
        d["troi"]["h"] = float(t[3])
    if args.json:
        out = dicts[0] if len(dicts) == 1 else {
            "plans": dicts, "expected_energy": float(sum(p.expected_energy for p in plans)),
            "cost_model": cost.to_dict(), "mpoi_model": mpoi.to_dict()}
        print(json.dumps(out, indent=2))
        return 0
    alg = args.algorithm
    for k, d in enumerate(dicts):
        ks = d["key_states"]
        t = d["troi"]
        on = f", {t['h']:g} m above the ground" if t["h"] else ""
        print(f"TROI {k + 1}: centre ({t['x']:.3f}, {t['y']:.3f}) m, radius r={t['r']:.3f} m"
              f"{on}; algorithm {d['algorithm']} ({ALGORITHM_WORDS[alg]})")
        what = {"k1": "act from here" if alg == "a" else "stop here for the close-up view",
                "k3": "(same as k1: no second stop)" if alg == "a" else
                      "act from here if the MPOI is out of reach from k1",
                "kmax": "end pose"}
        for name in ("k1", "k3", "kmax"):
            s = ks[name]
            print(f"  {name:<5} x={s['x']:8.3f} m  y={s['y']:8.3f} m  yaw={s['yaw']:7.3f} rad"
                  f"  {what[name]}")
        print(f"  {P_WORDS.format(where='k1')}: p(k1) = {d['p']:.4f}")
        pl = plans[k]
        if pl.energy_is_expectation:
            print(f"  expected energy: {pl.expected_energy:.4f} = p x {pl.energy_in_place:.4f} "
                  f"(act from k1) + (1 - p) x {pl.energy_repositioned:.4f} (move to k3 first)"
                  " (E[c], eq. 13)")
        else:
            print(f"  energy: {pl.expected_energy:.4f} (fixed: no close-up view, it acts from "
                  f"k1; it reaches the MPOI with probability {pl.success_probability:.4f})")
    print(f"energy unit: {energy_words(cost)}")
    if len(plans) > 1:
        print(f"expected energy of the whole sequence: "
              f"{sum(p.expected_energy for p in plans):.4f}")
    return 0


def cmd_prob(args: argparse.Namespace) -> int:
    """``reachmap prob``: p(x_b) by the reference evaluator, words first."""
    from reachmap.planning.planners import CapmPlanner

    body = parse_pose(args.body, "--body")
    troi_h = parse_troi(args.troi, height=args.height)
    troi, h = troi_h[:3], float(troi_h[3])
    cost, mpoi = _models(args)
    if args.map:
        status(f"loading the map {args.map} ...")
    regions = _regions(args, witnesses=False, height=h)
    regions.check_radius(float(troi[2]))
    p = float(CapmPlanner(regions, cost=cost, mpoi=mpoi).probability(body, troi)[0])
    if args.json:
        print(json.dumps({"p": p, "mpoi_model": mpoi.to_dict(),
                          "body": {"x": body[0], "y": body[1], "yaw": body[2]},
                          "troi": {"x": troi[0], "y": troi[1], "r": troi[2], "h": h},
                          "regions": regions.describe()}, indent=2))
        return 0
    var = mpoi.variance(float(troi[2]))
    cut = "cut off at the TROI's edge" if mpoi.truncation != "none" else "not truncated"
    print(f"{P_WORDS.format(where='the body pose ' + _pose_text(body))}: {p:.4f}")
    on = f", {h:g} m above the ground" if h else ""
    print(f"  the MPOI is somewhere in the TROI (centre ({troi[0]:.3f}, {troi[1]:.3f}) m, "
          f"radius {troi[2]:.3f} m{on}), modelled as a Gaussian around the centre with variance "
          f"{var:g} m^2 per axis, {cut}")
    print(f"p = {p:.4f}  (p(x_b) = P[x_b in R_m(X_hat)], eq. 11-12)")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    """``reachmap simulate``: the Table II study."""
    from reachmap.planning.study import StudyConfig, default_rings, run_study

    if args.n < 1 or args.seed < 0 or args.workers < 0:
        raise InputError("--n must be >= 1, --workers >= 0 (0: one per core) and --seed >= 0")
    cost, mpoi = _models(args)
    regions: Regions
    if args.regions == "rings":
        regions = _regions(args) if args.rings is not None else default_rings()
    else:
        if args.rings is not None:
            raise InputError("--regions maps takes --map, not --rings")
        regions = _regions(args)
    from reachmap.planning.study import auto_workers

    workers = args.workers or auto_workers()
    res = run_study(regions, StudyConfig(n=args.n, seed=args.seed, start_yaw=args.start_yaw),
                    cost=cost, mpoi=mpoi, workers=workers)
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
        print(f"verifier: {out['params']['verifier']}; {res.seconds:.1f} s on "
              f"{workers} worker process(es)")
    return 0


# ---------------------------------------------------------------------- the demo
def example_plan_text(reach_map: Any,
                      progress: Callable[[str], None] | None = None) -> str:
    """A short example of the three planners on a map, in words then symbols (used by
    ``reachmap demo``): one TROI 3 m ahead of the start, the end 6 m ahead.

    Args:
        reach_map: the maps.
        progress: called with a line before and after the planning (which compiles the
            planner's kernels on first use), so that a person is not left waiting.
    """
    say = progress or (lambda _line: None)
    say("planning the example with the three planners (numba loads their kernels from its "
        "cache in a few seconds; the first run compiles them, 10-20 s) ...")
    t0 = time.perf_counter()
    import numpy as np

    from reachmap.planning.energy import CostModel
    from reachmap.planning.expectation import MPOIModel
    from reachmap.planning.planners import CapmPlanner, DecoupledPlanner, DeterministicPlanner
    from reachmap.planning.regions import MapRegions

    regions = MapRegions(reach_map)
    r = float(reach_map.observation.r[len(reach_map.observation.r) // 2])
    start, troi, end = np.array([0.0, 0.0, 0.0]), np.array([3.0, 0.0, r]), np.array(
        [6.0, 0.0, 0.0])
    cost, mpoi = CostModel(), MPOIModel()
    lines = [
        f"An example: the body starts at (0, 0) facing +x, a TROI of radius {r:.2f} m lies "
        "3 m ahead, the body ends 6 m ahead. Until the close-up view the MPOI is known only "
        f"as a Gaussian around the TROI centre (variance {mpoi.variance(r):g} m^2 per axis), "
        "cut off at the TROI's edge.",
        f"  {'planner':<46} {'k1: where the body stops':<26} {'p(k1)':>6}  {'energy':>8}"
        "  succeeds",
    ]
    try:
        for cls in (DeterministicPlanner, DecoupledPlanner, CapmPlanner):
            pl = cls(regions, cost=cost, mpoi=mpoi).plan(start, troi, end)
            name = f"{pl.algorithm} {ALGORITHM_WORDS[pl.algorithm].split(':')[0]}"
            kind = "expected" if pl.energy_is_expectation else "fixed"
            lines.append(f"  {name:<46} {_pose_text(pl.k1):<26} {pl.p:6.3f}  "
                         f"{pl.expected_energy:8.2f}  {100 * pl.success_probability:5.0f} %"
                         f"  ({kind})")
    except ReachmapError as err:
        lines.append(f"  planning failed: {one_line(err)}")
    say(f"... planned in {time.perf_counter() - t0:.1f} s")
    lines += [
        f"  p(k1): the {P_WORDS.format(where='k1')} (eq. 11-12).",
        f"  expected energy: {energy_words(cost)} (c = 1_move + gamma d, eq. 9-10), "
        "averaged over where the MPOI turns out to be (E[c], eq. 13); driving 6 m straight "
        f"in two moves costs 2 + {cost.gamma:g} x 6 = {2 + cost.gamma * 6:g}. 'succeeds': "
        "the probability that the tool reaches the MPOI where the planner acts (b and c "
        "re-plan after the close-up view, so they always do).",
        f"  {DETERMINISTIC_NOTE}",
    ]
    return "\n".join(lines)


def next_steps_text(path: Path, reach_map: Any) -> str:
    """What to try next (``reachmap demo``): commands on the map just shown."""
    r = float(reach_map.observation.r[len(reach_map.observation.r) // 2])
    m = str(path)
    return "\n".join([
        "What to try next:",
        f"  reachmap plan --map {m} --start 0,0,0 --troi 3,0,{r:.2f} --end 6,0,0"
        "      # the CAPM key states, in words",
        f"  reachmap prob --map {m} --body 2.2,0,0 --troi 3,0,{r:.2f}"
        "      # p for one body pose",
        f"  reachmap classify {m} --r {r:.2f}      # the problem type at one radius",
        f"  reachmap plot regions --map {m} --out regions.png      # R_o and R_m (Fig. 4)",
        f"  reachmap simulate --regions maps --map {m} --n 200      # Alg. a, b, c compared",
        f"  reachmap validate {m}      # re-check every witness (minutes)",
        "  reachmap --help      # every command",
    ])
