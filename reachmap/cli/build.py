"""``reachmap build`` and ``reachmap demo``: build a robot's maps into HDF5, show them.

Module level imports only argparse-light code; the builder, the map I/O and the planner are
imported by the commands that use them, and the options' defaults are read from
:class:`~reachmap.config.GridConfig` and :class:`~reachmap.builder.BuildConfig` when the
``build`` options are added (when ``build`` is parsed or its help shown).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from reachmap.cli._args import (
    DEFAULT_MAP_DIR,
    ReachmapParser,
    add_threads_option,
    allow_negative_values,
    nonneg_int,
    positive_float,
    positive_int,
    record_default,
    status,
    writable_target,
)
from reachmap.errors import InputError


def build_command_map(robot: str, out: Path, resolution: float | None = None,
                   collision: bool = True, seed: int | None = None,
                   samples: int | None = None, r_min: float | None = None,
                   r_max: float | None = None, r_step: float | None = None,
                   progress: bool = True, quiet: bool = False, floods: int | None = None,
                   heights: tuple[float, ...] = (0.0,), workers: int | None = None,
                   scheduler: str | None = None, threads: int | None = None):
    """Build and save a map (the work behind ``reachmap build``); returns the ReachMap
    (a MapStack for several target heights).

    Args:
        robot: a built-in robot name or a ``PATH.toml``.
        out: the ``.h5`` file written (its folder is checked for writing first).
        resolution, r_min, r_max, r_step: grid cell size and TROI radii [m]; None: the
            defaults of :class:`~reachmap.config.GridConfig`.
        collision: reject witnesses in collision.
        seed, samples, floods: None: the defaults of :class:`~reachmap.builder.BuildConfig`
            (``seed``, ``n_samples``, ``floods``).
        progress: show the build's progress bar.
        quiet: do not print the final "wrote ..." line.
        heights: target heights [m] above the ground (one map layer each).
        workers, scheduler: build on a local Dask cluster of that many workers, or on the
            cluster of that scheduler (:func:`reachmap.builder.distributed.open_client`);
            neither: in this process.
        threads: numba threads of each local worker (None: the cores shared out).
    """
    from reachmap.builder import BuildConfig, build_map_file
    from reachmap.builder.distributed import check_cluster_options, open_client
    from reachmap.builder.jobs import check_heights
    from reachmap.config import GridConfig
    from reachmap.model.registry import read_robot

    check_cluster_options(workers, scheduler, threads)
    writable_target(out)
    resolution, r_min, r_max, r_step = (
        record_default(GridConfig, k) if v is None else v
        for k, v in (("resolution", resolution), ("r_min", r_min), ("r_max", r_max),
                     ("r_step", r_step)))
    seed, samples, floods = (
        record_default(BuildConfig, k) if v is None else v
        for k, v in (("seed", seed), ("n_samples", samples), ("floods", floods)))
    heights = check_heights(heights)
    src = read_robot(robot)
    cfg = BuildConfig(grid=GridConfig(resolution=resolution, r_min=r_min, r_max=r_max,
                                      r_step=r_step), collision=collision, seed=seed,
                      n_samples=samples, floods=floods)
    t = time.perf_counter()
    with open_client(workers, scheduler, threads=threads) as client:
        m = build_map_file(src, out, cfg, progress=progress, overwrite=True, heights=heights,
                           client=client)
    if not quiet:
        print(f"wrote {out} in {time.perf_counter() - t:.1f} s")
    return m


def cmd_build(a: argparse.Namespace) -> int:
    """``reachmap build``: build the maps, save them, print their summary."""
    from reachmap.cli.maps import print_summary
    from reachmap.model.registry import DEFAULT_ROBOT

    robot = a.robot or DEFAULT_ROBOT
    name = Path(robot).stem if robot.endswith(".toml") else robot
    out = Path(a.out) if a.out is not None else DEFAULT_MAP_DIR / f"{name}.h5"
    if a.out is not None and not a.out.strip():
        raise InputError("--out: empty path")
    m = build_command_map(robot, out, a.resolution, not a.no_collision, a.seed, a.samples,
                       a.r_min, a.r_max, a.r_step, progress=not a.no_progress,
                       floods=a.floods, heights=a.target_heights, workers=a.workers,
                       scheduler=a.scheduler, threads=a.threads_per_worker)
    print_summary(m, out)  # a MapStack: the table of layers, then each layer
    return 0


def heights_list(text: str) -> tuple[float, ...]:
    """``--target-heights``: comma-separated heights [m], e.g. ``-0.10,0,0.15``."""
    from reachmap.builder.jobs import check_heights
    from reachmap.errors import ConfigError

    try:
        hs = [float(v) for v in text.split(",")]  # an empty entry ("1,,2") is refused
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated heights in metres (e.g. -0.10,0,0.15), got {text!r}"
        ) from None
    try:
        return check_heights(hs)
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def cmd_demo(a: argparse.Namespace) -> int:
    """The main job: build the default maps if missing, then report what they show, in
    words first: the maps, the problem type, an example plan, what to try next."""
    from reachmap.cli.maps import load_map_file, print_summary, problem_type_words
    from reachmap.cli.plan import example_plan_text, next_steps_text
    from reachmap.model.registry import DEFAULT_ROBOT

    path = Path(a.map) if a.map else DEFAULT_MAP_DIR / f"{DEFAULT_ROBOT}.h5"
    if not path.exists():  # a missing file only: an existing map is never rebuilt here
        status(f"{path} not found: building the default {DEFAULT_ROBOT} maps (1 cm cells, "
               "r = 0.20..0.30 m; about 2.5-3 min on 2 cores with numba's cache warm, "
               "about 3.5 min the first time, when numba compiles the kernels)", narrate=True)
        build_command_map(DEFAULT_ROBOT, path, quiet=False)
    t = time.perf_counter()
    status(f"loading the map {path} ({path.stat().st_size / 1e6:.0f} MB) ...", narrate=True)
    m = load_map_file(str(path))
    status(f"... loaded in {time.perf_counter() - t:.1f} s", narrate=True)
    print_summary(m, path)
    print()
    print(problem_type_words(m))
    print()
    print(example_plan_text(m, progress=lambda s: status(s, narrate=True)))
    print()
    print(next_steps_text(path, m))
    return 0


def _build_options(b: ReachmapParser) -> None:
    """The ``build`` options; defaults from GridConfig and BuildConfig."""
    from reachmap.builder import BuildConfig
    from reachmap.config import GridConfig

    def g(name: str) -> Any:
        return record_default(GridConfig, name)

    allow_negative_values(b)  # --target-heights -0.10,0,0.15
    b.add_argument("--robot", help="spot_z1 (default), b1_z1 or PATH.toml")
    b.add_argument("--resolution", type=positive_float, default=g("resolution"),
                   help="cell size [m] (default %(default)s)")
    b.add_argument("--out", help="output file (default maps/ROBOT.h5)")
    b.add_argument("--no-collision", action="store_true",
                   help="do not check witnesses for collisions (recorded in the map)")
    b.add_argument("--seed", type=nonneg_int, default=record_default(BuildConfig, "seed"),
                   help="random seed (default %(default)s)")
    b.add_argument("--samples", type=positive_int,
                   default=record_default(BuildConfig, "n_samples"),
                   help="forward samples seeding the search (default %(default)s)")
    b.add_argument("--r-min", type=positive_float, default=g("r_min"),
                   help="smallest TROI radius [m] (default %(default)s)")
    b.add_argument("--r-max", type=positive_float, default=g("r_max"),
                   help="largest TROI radius [m] (default %(default)s)")
    b.add_argument("--r-step", type=positive_float, default=g("r_step"),
                   help="TROI radius step [m] (default %(default)s)")
    b.add_argument("--floods", type=positive_int, default=record_default(BuildConfig, "floods"),
                   help="independent builds (seeds SEED, SEED+1, ...) merged cell by cell: "
                        "a more complete border for FLOODS times the build time "
                        "(default %(default)s)")
    b.add_argument("--target-heights", type=heights_list, default=(0.0,), metavar="LIST",
                   help="heights of the target plane above the ground the body stands on "
                        "[m], comma-separated (e.g. -0.10,0,0.15: a furrow, the ground, a "
                        "raised bed): one map layer each (default 0)")
    par = b.add_mutually_exclusive_group()
    par.add_argument("--workers", type=positive_int, metavar="N",
                     help="build on a local Dask cluster of N worker processes (the same "
                          "map; needs reachmap[distributed])")
    par.add_argument("--scheduler", metavar="ADDR",
                     help="build on the Dask cluster of this scheduler (tcp://HOST:PORT)")
    add_threads_option(b)
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.set_defaults(func=cmd_build)


def _demo_options(d: ReachmapParser) -> None:
    d.add_argument("--map", help="map file (default maps/spot_z1.h5, built if missing)")
    d.set_defaults(func=cmd_demo)


def add_subparsers(sub: Any) -> None:
    """Register ``build`` and ``demo`` (their options are added when they are used)."""
    sub.add_parser("build", help="build the R_o and R_m maps of a robot into HDF5",
                   options=_build_options)
    sub.add_parser("demo", help="build the default maps if missing, then explain them and "
                                "plan an example", options=_demo_options)
