"""``reachmap sweep SWEEP.toml --out DIR``: build a map per design, tabulate the designs.

Module level imports only argparse-light code; the sweep, the builder and Dask are imported
when the command runs. ``reachmap plot sweep DIR --x P --y P`` is
:func:`cmd_plot_sweep` (registered by :mod:`reachmap.cli.plot`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from reachmap.cli._args import ReachmapParser, add_threads_option, positive_int
from reachmap.errors import InputError


def cmd_sweep(a: argparse.Namespace) -> int:
    """``reachmap sweep``: parse the sweep file, build the missing designs (serially here,
    or on a Dask cluster), print the summary table. Exit 0 when every design is built, 1
    when some failed (their rows say why; the others are built), 2 on a bad sweep file."""
    from reachmap.builder.distributed import check_cluster_options, open_client
    from reachmap.sweep import load_sweep, run_sweep, summary_table

    check_cluster_options(a.workers, a.scheduler, a.threads_per_worker)
    if not str(a.out).strip():
        raise InputError("--out: empty path")
    out = Path(a.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a folder")
    spec = load_sweep(a.sweep)
    n_bad = sum(1 for d in spec.designs if not d.ok)
    print(f"sweep {a.sweep}: {len(spec.designs)} designs of {spec.robot} over "
          f"{', '.join(spec.parameters)}; {100 * spec.resolution:g} cm cells, r = "
          f"{', '.join(f'{r:g}' for r in spec.radii)} m"
          + (f"; {n_bad} cannot be made (see their rows)" if n_bad else ""), flush=True)
    with open_client(a.workers, a.scheduler, threads=a.threads_per_worker) as client:
        rows = run_sweep(spec, out, client=client, study=a.study, progress=not a.no_progress)
    print(summary_table(rows, spec))
    failed = [r for r in rows if r["status"] != "ok"]
    print(f"{len(rows) - len(failed)} of {len(rows)} designs ok"
          + (f", {len(failed)} failed (their error is in the table's error column)"
             if failed else "") + f"; table {out / 'designs.csv'}")
    return 1 if failed else 0  # a script sees that designs failed; run again to retry them


def cmd_plot_sweep(a: argparse.Namespace) -> int:
    """``reachmap plot sweep DIR --x P --y P [--out FILE]``: the design chart."""
    from reachmap.viz.sweep import plot_sweep

    d = getattr(a, "dir", None)
    if not d:
        raise InputError("plot sweep needs the sweep's folder: reachmap plot sweep DIR --x "
                         "PARAM --y PARAM")
    if not Path(d).is_dir():
        raise InputError(f"sweep folder {d} not found (reachmap sweep SWEEP.toml --out DIR "
                         "writes it)")
    x, y = getattr(a, "x", None), getattr(a, "y", None)
    if not x or not y:
        raise InputError("plot sweep needs --x PARAM and --y PARAM (two swept parameters)")
    p = plot_sweep(d, x, y, a.out or None)
    print(f"wrote {p}")
    return 0


def _sweep_options(s: ReachmapParser) -> None:
    s.add_argument("sweep", metavar="SWEEP.toml", help="the sweep file (docs/sweeps.md)")
    s.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: maps/ID.h5, designs.csv, sweep.toml (a sweep run "
                        "again into the same folder builds only what is missing)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--workers", type=positive_int, metavar="N",
                   help="build on a local Dask cluster of N worker processes")
    g.add_argument("--scheduler", metavar="ADDR",
                   help="build on an existing Dask cluster (tcp://HOST:PORT)")
    add_threads_option(s)
    s.add_argument("--study", type=positive_int, metavar="N",
                   help="also run the Table II study with N TROIs on each design's map "
                        "(study_* columns)")
    s.add_argument("--no-progress", action="store_true", help="no progress lines")
    s.set_defaults(func=cmd_sweep)


def add_subparsers(sub: Any) -> None:
    """Register ``sweep`` (its options are added when it is used)."""
    sub.add_parser("sweep", help="build the maps of every design of a parameter sweep and "
                                 "tabulate their problem types", options=_sweep_options)
