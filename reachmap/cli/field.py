"""``reachmap field plan|simulate``: plan a field of TROIs jointly, or simulate its runs.

Module level imports only argparse-light code; the planner is imported when a command
runs. The figure of a plan is ``reachmap plot field --plan PLAN.json``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from reachmap.cli._args import (
    ReachmapParser,
    allow_negative_values,
    positive_int,
    writable_target,
)
from reachmap.errors import InputError

ORDERS = ("optimised", "nearest_neighbour")


def _field_common(p: ReachmapParser) -> None:
    from reachmap.cli.plan import _add_region_options, add_model_options

    allow_negative_values(p)
    _add_region_options(p)
    p.add_argument("--trois", required=True, metavar="FIELD",
                   help="the field: CSV (x,y,r[,id][,h] with a header) or JSON "
                        "({\"trois\": [...]}), world frame [m] (docs/field.md); TROIs "
                        "without h are at --height")
    p.add_argument("--start", required=True, action="append", metavar="x,y,yaw",
                   help="start body pose [m, m, rad]; once (a depot shared by every robot) "
                        "or once per robot")
    p.add_argument("--end", required=True, action="append", metavar="x,y,yaw",
                   help="end body pose; once or once per robot")
    p.add_argument("--robots", type=positive_int, default=1, metavar="K",
                   help="split the field among K identical robots (default 1)")
    p.add_argument("--makespan", type=float, default=None, metavar="E",
                   help="bound on any one robot's expected energy [energy units]")
    p.add_argument("--order", choices=ORDERS, default="optimised",
                   help="visiting order: the routing solver's (default) or nearest "
                        "neighbour")
    p.add_argument("--no-shared-stances", action="store_true",
                   help="every TROI its own stance (no groups)")
    p.add_argument("--no-shared-views", action="store_true",
                   help="one close-up per TROI even where one image would see a group")
    p.add_argument("--max-group", type=positive_int, default=None, metavar="N",
                   help="most TROIs served from one stance (default 4)")
    p.add_argument("--route-time", type=float, default=None, metavar="S",
                   help="OR-Tools' time limit per solve [s] (default 0.1 + n/250, <= 1)")
    p.add_argument("--route-solutions", type=positive_int, default=None, metavar="N",
                   help="stop OR-Tools after N solutions (reproducible) instead of a time")
    add_model_options(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")


def _plan_options(p: ReachmapParser) -> None:
    _field_common(p)
    p.add_argument("--out", metavar="PLAN.json",
                   help="also write the plan JSON here (for reachmap plot field)")
    p.add_argument("--no-baseline", action="store_true",
                   help="skip the one-at-a-time nearest-neighbour baseline")
    p.set_defaults(func=cmd_field_plan)


def _simulate_options(p: ReachmapParser) -> None:
    _field_common(p)
    p.add_argument("--runs", type=positive_int, default=20, metavar="N",
                   help="runs, each with new true MPOIs drawn from the MPOI model "
                        "(default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the MPOIs (default 0)")
    p.add_argument("--verifier", choices=("ik", "grid"), default="ik",
                   help="success test where the tool acts: the arm's IK (default; the "
                        "map's robot) or R_m grid membership")
    p.add_argument("--no-replan", action="store_true",
                   help="go to the planned stances (default: re-plan each from the actual "
                        "pose); the repositioning after each view is decided online either "
                        "way")
    p.set_defaults(func=cmd_field_simulate)


def _study_options(p: ReachmapParser) -> None:
    from reachmap.cli.plan import _add_region_options, add_model_options
    from reachmap.field._study import LAYOUTS, FieldStudyConfig

    allow_negative_values(p)
    _add_region_options(p)
    d = FieldStudyConfig()
    p.add_argument("--sizes", default=",".join(str(n) for n in d.sizes), metavar="N,N,..",
                   help="weeds per field (default %(default)s)")
    p.add_argument("--layouts", default=",".join(d.layouts), metavar="L,..",
                   help=f"field layouts among {', '.join(LAYOUTS)} (default %(default)s)")
    p.add_argument("--fields", type=positive_int, default=d.fields, metavar="N",
                   help="fields per size and layout (default %(default)s)")
    p.add_argument("--runs", type=positive_int, default=d.runs, metavar="N",
                   help="executions per field with new MPOIs (default %(default)s)")
    p.add_argument("--seed", type=int, default=d.seed, help="seed (default %(default)s)")
    p.add_argument("--plot-size", default=f"{d.plot[0]:g},{d.plot[1]:g}", metavar="X,Y",
                   help="plot size [m] (default %(default)s)")
    p.add_argument("--verifier", choices=("ik", "grid"), default="ik",
                   help="success test: the arm's IK (default) or R_m grid membership")
    p.add_argument("--route-solutions", type=positive_int, default=None, metavar="N",
                   help="stop OR-Tools after N solutions (reproducible) instead of a time")
    p.add_argument("--workers", type=int, default=0, metavar="N",
                   help="worker processes, one field each at a time (default 0: one per "
                        "core)")
    add_model_options(p)
    p.add_argument("--out", metavar="DIR", help="write study.json and table.txt there")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_field_study)


def add_subparsers(sub: Any) -> None:
    """Register ``field`` with its ``plan`` and ``simulate`` commands."""

    def options(p: ReachmapParser) -> None:
        fs = p.add_subparsers(dest="field_command", metavar="COMMAND",
                              parser_class=ReachmapParser)
        fs.add_parser("plan", help="plan a field jointly (groups, shared views and stances, "
                                   "visiting order)", options=_plan_options)
        fs.add_parser("simulate", help="plan, then execute against sampled MPOIs; against "
                                       "the one-at-a-time baseline", options=_simulate_options)
        fs.add_parser("study", help="the field study: joint planning against one TROI at "
                                    "a time on random fields (docs/field.md)",
                      options=_study_options)

    p = sub.add_parser("field", help="plan a field of many TROIs (one or several robots)",
                       description="Plan many TROIs jointly: stance groups, shared views "
                                   "and stances, the visiting order, several robots "
                                   "(docs/field.md).", options=options)
    p.set_defaults(func=_no_command)


def _no_command(a: argparse.Namespace) -> int:
    raise InputError("reachmap field: give a command, plan, simulate or study")


# ------------------------------------------------------------------------ helpers
def _setup(a: argparse.Namespace) -> tuple[Any, Any, Any, Any]:
    """(planner, field, starts (k, 3), ends (k, 3)) of the options."""
    import numpy as np

    from reachmap.cli.plan import _models, _regions
    from reachmap.field import check_radii, parse_pose, read_field
    from reachmap.field._planner import FieldConfig, FieldPlanner

    fld = read_field(a.trois, default_height=a.height)
    for what, poses in (("--start", a.start), ("--end", a.end)):
        if len(poses) not in (1, a.robots):
            raise InputError(f"{what}: give it once (shared by every robot) or {a.robots} "
                             f"times (one per robot), got {len(poses)}")
    starts = np.array([parse_pose(s, "--start") for s in a.start])
    ends = np.array([parse_pose(s, "--end") for s in a.end])
    if len(starts) == 1:
        starts = np.tile(starts, (a.robots, 1))
    if len(ends) == 1:
        ends = np.tile(ends, (a.robots, 1))
    if a.makespan is not None and not (math.isfinite(a.makespan) and a.makespan > 0):
        raise InputError(f"--makespan must be a finite number > 0, got {a.makespan}")
    if a.route_time is not None and not (math.isfinite(a.route_time) and a.route_time > 0):
        raise InputError(f"--route-time must be a finite number > 0 s, got {a.route_time}")
    heights = sorted({t.h for t in fld.trois})
    if len(heights) > 1:
        raise InputError(f"--trois: the field has TROIs at {len(heights)} target heights "
                         f"({', '.join(f'{h:g}' for h in heights)} m); plan one height at a "
                         f"time (one file per height)")
    regions = _regions(a, height=heights[0])
    if hasattr(regions, "map"):
        o = regions.map.observation
        check_radii(fld, float(o.r[0]), float(o.r[-1]))
    kw: dict[str, Any] = {"shared_stances": not a.no_shared_stances,
                          "shared_views": not a.no_shared_views,
                          "optimise_order": a.order == "optimised",
                          "route_time_limit_s": a.route_time,
                          "route_solutions": a.route_solutions}
    if a.max_group is not None:
        kw["max_group"] = a.max_group
    cost, mpoi = _models(a)
    planner = FieldPlanner(regions, cost=cost, mpoi=mpoi, config=FieldConfig(**kw))
    return planner, fld, starts, ends


def _check_out(path: str, what: str = "--out") -> Path:
    """Fail before the planning when ``path`` cannot be written (a folder, a parent that
    cannot be made or written to: :func:`~reachmap.cli._args.writable_target`); returns
    it."""
    p = Path(path)
    if not str(path).strip():
        raise InputError(f"{what}: empty path")
    if p.is_dir():
        raise InputError(f"{what} {p} is a folder, not a file")
    writable_target(p, suffixes=None)
    return p


def _write_text(path: Path, text: str) -> None:
    """Write a file atomically (:func:`reachmap.io.atomic.atomic_write`)."""
    from reachmap.io.atomic import atomic_write

    try:
        atomic_write(path, text.encode("utf-8"))
    except OSError as err:
        raise InputError(f"cannot write {path}: {err.strerror or err}") from None


def _write_json(path: Path, obj: Any) -> None:
    """Write JSON atomically (:func:`_write_text`) to a path :func:`_check_out` passed."""
    _write_text(path, json.dumps(obj, indent=2))


def _plan_text(d: dict[str, Any]) -> str:
    lines = []
    n = len(d["trois"])
    shared = sum(1 for g in d["groups"] if g["shared_view"])
    lines.append(f"{n} TROIs in {len(d['groups'])} stance groups ({d['info']['images']} "
                 f"close-up images, {shared} shared views), {d['robots']} robot(s)")
    for r in d["routes"]:
        lines.append(f"robot {r['robot']}: {len(r['groups'])} stances, expected energy "
                     f"{r['expected_energy']:.3f}; order {' '.join(r['order'])}")
    idle = [r["robot"] for r in d["routes"] if not r["groups"]]
    if idle and d["robots"] > 1:
        lines.append(f"robot(s) {', '.join(map(str, idle))} idle: the total expected energy is "
                     f"what is minimised; --makespan E bounds each robot's and spreads the "
                     f"work")
    lines.append(f"expected energy of the field: {d['expected_energy']:.3f} "
                 f"({d['expected_energy'] / n:.3f} per TROI)")
    b = d.get("baseline")
    if b:
        save = 1.0 - d["expected_energy"] / b["expected_energy"]
        who = "" if d["robots"] == 1 else (f", the {d['robots']} robots taking turns in that "
                                           f"order")
        lines.append(f"one TROI at a time in nearest-neighbour order (the paper's CAPM{who}): "
                     f"{b['expected_energy']:.3f}; joint planning: {100 * save:.1f} % less")
    lines.append(f"energy unit: {d['energy_unit']}")
    return "\n".join(lines)


def cmd_field_plan(a: argparse.Namespace) -> int:
    """``reachmap field plan``: the plan as text or the JSON contract (docs/field.md)."""
    out = _check_out(a.out) if a.out else None
    planner, fld, starts, ends = _setup(a)
    plan = planner.plan(fld, starts, ends, robots=a.robots, makespan=a.makespan,
                        baseline=not a.no_baseline)
    d = plan.to_json_dict()
    if out is not None:
        _write_json(out, d)
    print(json.dumps(d, indent=2) if a.json else _plan_text(d))
    return 0


def cmd_field_simulate(a: argparse.Namespace) -> int:
    """``reachmap field simulate``: the plan executed ``--runs`` times against MPOIs drawn
    from the MPOI model, with the one-at-a-time baseline on the same MPOIs."""
    import numpy as np

    from reachmap.planning.study import default_verifier, grid_membership_verifier

    planner, fld, starts, ends = _setup(a)
    if a.seed < 0:
        raise InputError(f"--seed must be >= 0, got {a.seed}")
    plan = planner.plan(fld, starts, ends, robots=a.robots, makespan=a.makespan,
                        baseline=False)
    base = planner.one_at_a_time(fld, starts, ends, robots=a.robots)
    if a.verifier == "ik":
        verify, label = default_verifier(planner.regions)
    else:
        verify, label = grid_membership_verifier(planner.regions), "grid_membership"
    rng = np.random.default_rng(a.seed)
    rows: dict[str, list[list[float]]] = {"joint": [], "baseline": []}
    first: dict[str, Any] = {}
    for _ in range(a.runs):
        m = np.array([planner.mpoi.sample(rng, np.array([t.x, t.y]), t.r, 1)[0]
                      for t in fld.trois])
        for name, pl, rp in (("joint", plan, not a.no_replan), ("baseline", base, False)):
            if pl is None:
                continue
            run = planner.simulate(pl, m, verify=verify, replan=rp)
            rows[name].append([run.total_energy, float(run.body_moves.sum()),
                               float(run.treated.mean())])
            if name not in first:  # the executed route of the first run
                first[name] = {
                    "mpois": {t.id: [float(v) for v in m[k]]
                              for k, t in enumerate(fld.trois)},
                    "untreated": [t.id for k, t in enumerate(fld.trois)
                                  if not run.treated[k]],
                    "routes": [{"robot": r, "energy": float(run.energy[r]),
                                "body_moves": int(run.body_moves[r]),
                                "path": [{"x": float(p[0]), "y": float(p[1]),
                                          "yaw": float(p[2])} for p in run.path[r]]}
                               for r in range(len(run.path))]}
    n = len(fld)
    out: dict[str, Any] = {"runs": a.runs, "seed": a.seed, "verifier": label, "trois": n,
                           "replan": not a.no_replan,
                           "robots": a.robots, "expected_energy": plan.expected_energy,
                           "cost_model": plan.cost_model.to_dict(),
                           "mpoi_model": plan.mpoi_model.to_dict()}
    for name, rs in rows.items():
        if not rs:
            continue
        v = np.array(rs)
        out[name] = {"energy_mean": float(v[:, 0].mean()), "energy_std": float(v[:, 0].std()),
                     "energy_per_troi": float(v[:, 0].mean() / n),
                     "body_moves_per_troi": float(v[:, 1].mean() / n),
                     "treated_rate": float(v[:, 2].mean()),
                     "all_treated_runs": int((v[:, 2] == 1.0).sum()),
                     "energies": [float(e) for e in v[:, 0]],
                     "first_run": first[name]}
    if base is not None:
        out["baseline"]["name"] = "one_at_a_time_nearest_neighbour"
        out["baseline"]["expected_energy"] = base.expected_energy
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{n} TROIs, {a.runs} runs (seed {a.seed}), success checked by {label}")
    for name in ("joint", "baseline"):
        if name in out:
            o = out[name]
            print(f"  {name:<9} energy {o['energy_mean']:.3f} +- {o['energy_std']:.3f} "
                  f"({o['energy_per_troi']:.3f} per TROI), {o['body_moves_per_troi']:.2f} "
                  f"body moves per TROI, {100 * o['treated_rate']:.1f} % of MPOIs treated")
    print(f"expected energy of the joint plan: {plan.expected_energy:.3f}")
    return 0


def cmd_field_study(a: argparse.Namespace) -> int:
    """``reachmap field study``: the study table (and study.json, table.txt in --out)."""
    import sys

    from reachmap.cli.plan import _models, _regions, parse_numbers
    from reachmap.field._study import FieldStudyConfig, run_field_study

    def ints(text: str, what: str) -> tuple[int, ...]:
        try:
            v = tuple(int(x) for x in text.split(","))
        except ValueError:
            raise InputError(f"{what}: comma-separated integers, got {text!r}") from None
        if not v or min(v) < 1:
            raise InputError(f"{what}: integers >= 1, got {text!r}")
        return v

    sizes = ints(a.sizes, "--sizes")
    plot = parse_numbers(a.plot_size, 2, "--plot-size", "X,Y in metres")
    if min(plot) <= 0:
        raise InputError(f"--plot-size: two finite sizes > 0 m, got {a.plot_size!r}")
    if a.seed < 0:
        raise InputError(f"--seed must be >= 0, got {a.seed}")
    if a.workers < 0:
        raise InputError(f"--workers must be >= 0 (0: one per core), got {a.workers}")
    from reachmap.errors import ConfigError

    try:
        cfg = FieldStudyConfig(sizes=sizes, layouts=tuple(a.layouts.split(",")),
                               fields=a.fields, runs=a.runs, seed=a.seed,
                               plot=(plot[0], plot[1]), route_solutions=a.route_solutions)
    except ConfigError as err:
        raise InputError(str(err)) from None
    out_dir = Path(a.out) if a.out else Path(".")
    study_json = out_dir / "study.json"
    if a.out:
        if out_dir.exists() and not out_dir.is_dir():
            raise InputError(f"--out {out_dir} is a file, not a folder")
        _check_out(str(study_json))
    regions = _regions(a)
    from reachmap.planning.study import auto_workers

    workers = a.workers or auto_workers()
    cost, mpoi = _models(a)
    res = run_field_study(regions, cfg, cost=cost, mpoi=mpoi,
                          default_verifier=a.verifier == "ik",
                          verifier_label="" if a.verifier == "ik" else "grid_membership",
                          workers=workers,
                          progress=None if a.json else
                          (lambda line: print(line, file=sys.stderr, flush=True)))
    label = res.verifier
    out = res.to_json()
    if a.out:
        _write_json(study_json, out)
        _write_text(out_dir / "table.txt", res.table() + "\n")
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        print(res.table())
        print(f"verifier: {label}; {res.seconds['total']:.1f} s")
    return 0
