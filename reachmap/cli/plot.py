"""``reachmap plot regions|types|plan|simulation|sweep|field``: the figures of
:mod:`reachmap.viz`."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from reachmap.cli._args import DEFAULT_MAP_DIR, ReachmapParser, allow_negative_values
from reachmap.errors import InputError

if TYPE_CHECKING:  # the figures (matplotlib) and maps are imported by the command
    from reachmap.maps import ReachMap

DEFAULT_MAP = DEFAULT_MAP_DIR / "spot_z1.h5"  # the default robot's map
PLAN_DEFAULTS = {"start": "-1.5,-0.5,0", "troi": "1.5,0.2,0.25", "end": "3.5,1.0,0"}


def _floats(text: str, n: int | tuple[int, ...], what: str) -> tuple[float, ...]:
    ns = (n,) if isinstance(n, int) else n
    try:
        v = tuple(float(p) for p in str(text).split(","))
    except ValueError:
        raise InputError(f"{what} must be {' or '.join(map(str, ns))} comma-separated "
                         f"numbers, got {text!r}") from None
    if len(v) not in ns or not all(math.isfinite(a) for a in v):
        raise InputError(f"{what} must be {' or '.join(map(str, ns))} finite comma-separated "
                         f"numbers, got {text!r}")
    return v


def _positive(v: float | None, what: str) -> float | None:
    if v is not None and not (math.isfinite(v) and v > 0):
        raise InputError(f"{what} must be a finite number > 0, got {v}")
    return v


def _map_path(a: argparse.Namespace) -> Path:
    p = Path(a.map) if a.map else DEFAULT_MAP
    if not p.is_file():
        raise InputError(f"map file {p} not found (build it with `reachmap build`)")
    return p


def _load_map(a: argparse.Namespace) -> ReachMap:
    """The layer of ``--height`` (default 0) of the map (one layer: it must match too)."""
    from reachmap.io.hdf5 import load_map

    return load_map(_map_path(a), height=a.height, expected_sha256=a.map_sha256,
                    force=a.force)


def heights_path(out: Path) -> Path:
    """Where ``plot regions`` writes the areas-against-height figure of a map of several
    target heights: ``OUT_heights.SUFFIX`` next to the regions figure."""
    return out.with_name(f"{out.stem}_heights{out.suffix}")


def _models(a: argparse.Namespace) -> dict[str, Any]:
    """Cost and MPOI model of the ``plan``/``simulate`` options."""
    from reachmap.errors import ConfigError
    from reachmap.planning import CostModel, MPOIModel

    try:
        return {"cost": CostModel(gamma=a.gamma, beta=a.beta, metric=a.metric),
                "mpoi": MPOIModel(sigma2=a.sigma2, truncation=a.truncation)}
    except ConfigError as err:
        raise InputError(str(err)) from err


def _cli_regions(a: argparse.Namespace, default: str) -> Any:
    """Regions of the ``plan``/``simulate`` options: --rings, --regions, --map."""
    from reachmap.errors import ConfigError
    from reachmap.planning import MapRegions, RingRegions
    from reachmap.planning.study import default_rings

    kind = a.regions or ("rings" if a.rings else default)
    if kind == "rings":
        if a.map:
            raise InputError("give either --map or rings (--regions rings, --rings), not both")
        if not a.rings:
            return default_rings()
        v = _floats(a.rings, 4, "--rings")
        try:
            return RingRegions(*v)
        except ConfigError as err:
            raise InputError(str(err)) from err
    if a.rings:
        raise InputError("--rings needs --regions rings (or no --regions)")
    return MapRegions(_load_map(a))


FIELD_ONLY = ("plan", "field", "title")
"""The options of ``plot field`` only (namespace attributes)."""


def _cmd_plot_field(a: argparse.Namespace) -> int:
    """``reachmap plot field --plan PLAN.json [--field FIELD.csv] [--title T] [--out FILE]``:
    the figure of a planned field (:func:`reachmap.viz.field.plot_field`)."""
    from reachmap.viz.field import plot_field, read_plan
    from reachmap.viz.plots import check_output_path

    if not a.plan:
        raise InputError("plot field needs --plan PLAN.json (the output of `reachmap field "
                         "plan --json`)")
    out = check_output_path(a.out if a.out else "field.png")
    plan = read_plan(a.plan)  # json.load: data only; an object with "routes"
    field = None
    if a.field:
        from reachmap.field._input import read_field

        field = read_field(a.field)
    p = plot_field(plan, out, field=field, title=a.title)
    print(f"wrote {p}")
    return 0


def _cmd_plot(a: argparse.Namespace) -> int:
    """``reachmap plot KIND``: draw the figure, save it, print its path."""
    if a.kind != "field":
        given = [n for n in FIELD_ONLY if getattr(a, n, None) is not None]
        if given:
            raise InputError(f"--{given[0]} is only for `reachmap plot field`")
    if a.kind == "sweep":
        from reachmap.cli.sweep import cmd_plot_sweep

        return cmd_plot_sweep(a)
    if a.dir is not None:
        raise InputError(f"DIR {a.dir!r} is only for `reachmap plot sweep DIR`")
    if a.kind == "field":
        return _cmd_plot_field(a)
    from reachmap.viz.plots import (
        check_output_path,
        plot_plan,
        plot_problem_types,
        plot_regions,
        plot_study,
        problem_type_cases,
        save_figure,
    )

    out = check_output_path(a.out if a.out else f"{a.kind}.png")
    r = _positive(a.r, "--r")
    if a.n is not None and a.n < 1:
        raise InputError(f"--n must be >= 1, got {a.n}")
    if a.seed < 0:
        raise InputError(f"--seed must be >= 0, got {a.seed}")
    if a.kind == "regions":
        from reachmap.io.hdf5 import load_stack, read_header
        from reachmap.viz.plots import plot_layer_areas

        m = _load_map(a)  # the layer of --height, never a nearest one
        stack = None
        if len(read_header(_map_path(a)).get("target_heights") or ()) > 1:
            stack = load_stack(_map_path(a), expected_sha256=a.map_sha256, force=a.force,
                               witnesses=False)  # the areas need no witness
        troi = _floats(a.troi, (2, 3), "--troi") if a.troi else (0.0, 0.0)
        rr = r if r is not None else (troi[2] if len(troi) == 3 else 0.25)
        yaw = _floats(a.yaw, 1, "--yaw")[0] if a.yaw else 0.0
        fig = plot_regions(m, rr, troi_world=troi[:2], yaw=yaw)
        if stack is not None:
            hp = save_figure(plot_layer_areas(stack), heights_path(out))
            print(f"wrote {hp}")
    elif a.kind == "types":
        base = _load_map(a) if a.map else None
        res = _positive(a.resolution, "--resolution") or 0.04
        if not 0.01 <= res <= 0.1:
            raise InputError(f"--resolution must be in [0.01, 0.1] m, got {res}")
        fig = plot_problem_types(problem_type_cases(r if r is not None else 0.25, res,
                                                    default_map=base))
    elif a.kind == "plan":
        start = _floats(a.start or PLAN_DEFAULTS["start"], 3, "--start")
        end = _floats(a.end or PLAN_DEFAULTS["end"], 3, "--end")
        troi = _floats(a.troi or PLAN_DEFAULTS["troi"], (2, 3), "--troi")
        if len(troi) == 2 or r is not None:
            troi = (troi[0], troi[1], r if r is not None else 0.25)
        _positive(troi[2], "the TROI radius")
        mpoi = _floats(a.mpoi, 2, "--mpoi") if a.mpoi else None
        algs = tuple(a.algorithms)
        fig = plot_plan(_cli_regions(a, "maps"), start, troi, end, mpoi=mpoi,
                        n_samples=a.n or 300, seed=a.seed, algorithms=algs,
                        planner_kwargs=_models(a))
    else:  # simulation
        from reachmap.planning.study import StudyConfig, run_study

        regions = _cli_regions(a, "rings")
        res_ = run_study(regions, StudyConfig(n=a.n or 1000, seed=a.seed), **_models(a))
        fig = plot_study(res_)
    p = save_figure(fig, out)
    print(f"wrote {p}")
    return 0


def add_subparsers(sub: Any) -> None:
    """Register ``reachmap plot regions|types|plan|simulation|sweep|field`` on the CLI's
    subparsers.

    The region, cost and MPOI options are those of ``reachmap plan`` / ``simulate``.
    """

    sub.add_parser(
        "plot", help="draw a figure: regions (Fig. 4), types (Fig. 5), plan, simulation "
                     "(Table II), sweep, field (a planned field)",
        description="Draw a figure from the real maps and planners and save it as PNG, PDF "
                    "or SVG. Poses are x,y,yaw in the world [m, m, rad]; a TROI is x,y,r [m].",
        options=_plot_options)


def _plot_options(p: ReachmapParser) -> None:
    allow_negative_values(p)  # values such as "-1.5,-0.5,0" are poses, not options
    p.add_argument("kind", choices=("regions", "types", "plan", "simulation", "sweep",
                                    "field"))
    p.add_argument("dir", nargs="?", metavar="DIR",
                   help="sweep: the sweep's folder (reachmap sweep SWEEP.toml --out DIR)")
    p.add_argument("--out", metavar="FILE", help="output .png, .pdf or .svg (default KIND.png)")
    p.add_argument("--r", type=float, help="TROI radius [m] (default 0.25)")
    p.add_argument("--n", type=int, help="plan: MPOI samples shown (default 300); "
                                         "simulation: TROIs (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    g = p.add_argument_group("regions")
    g.add_argument("--map", metavar="MAP", help=f"HDF5 map file (default {DEFAULT_MAP}); "
                   "types: the default robot's map for Types II and IV (else built small)")
    g.add_argument("--map-sha256", default=None, help="expected robot SHA-256 of the map")
    g.add_argument("--force", action="store_true", help="load a map despite a mismatch")
    from reachmap.cli.plan import HEIGHT_HELP, finite_float

    g.add_argument("--height", type=finite_float, default=0.0, metavar="H",
                   help=HEIGHT_HELP + "; regions on a map of several heights also writes "
                        "OUT_heights.png: the R_m and R_o areas against the height")
    g.add_argument("--regions", choices=("maps", "rings"), default=None,
                   help="plan/simulation: the map (default for plan) or the paper's rings "
                        "(default for simulation)")
    g.add_argument("--rings", metavar="RO_IN,RO_OUT,RM_IN,RM_OUT",
                   help="plan/simulation: analytic ring regions [m] instead of a map")
    g = p.add_argument_group("regions / types figures")
    g.add_argument("--troi", metavar="x,y[,r]",
                   help="regions: TROI of panel (b) (default 0,0); plan: the TROI "
                        f"(default {PLAN_DEFAULTS['troi']})")
    g.add_argument("--yaw", metavar="RAD", help="regions: body yaw of panel (b) (default 0)")
    g.add_argument("--resolution", type=float,
                   help="types: cell size of the variant maps built [m] (default 0.04)")
    g = p.add_argument_group("sweep figure")
    g.add_argument("--x", metavar="PARAM", help="sweep: the swept parameter along x")
    g.add_argument("--y", metavar="PARAM", help="sweep: the swept parameter along y")
    g = p.add_argument_group("field figure")
    g.add_argument("--plan", metavar="PLAN.json",
                   help="field: the plan (the output of `reachmap field plan --json`)")
    g.add_argument("--field", metavar="FIELD.csv",
                   help="field: the field planned (CSV or JSON); its TROIs are drawn "
                        "instead of the plan's")
    g.add_argument("--title", help="field: the figure's title (default: counts, expected "
                                   "energy, baseline)")
    g = p.add_argument_group("plan figure")
    g.add_argument("--start", metavar="x,y,yaw",
                   help=f"start body pose (default {PLAN_DEFAULTS['start']})")
    g.add_argument("--end", metavar="x,y,yaw",
                   help=f"end body pose (default {PLAN_DEFAULTS['end']})")
    g.add_argument("--mpoi", metavar="x,y", help="an observed MPOI: mark where each planner "
                                                 "acts from")
    g.add_argument("--algorithms", default="abc", type=_alg_list,
                   help="planners to draw, a subset of abc (default abc)")
    from reachmap.cli.plan import add_model_options

    add_model_options(p, "cost and MPOI model (plan, simulation)")
    p.set_defaults(func=_cmd_plot)


def _alg_list(text: str) -> str:
    if not text or any(c not in "abc" for c in text) or len(set(text)) != len(text):
        raise argparse.ArgumentTypeError(f"expected a subset of abc, got {text!r}")
    return text
