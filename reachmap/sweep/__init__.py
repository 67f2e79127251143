"""Design sweeps: one base robot, a grid (or list) of its parameters, one map per design.

:func:`load_sweep` / :func:`parse_sweep` read a ``SWEEP.toml`` into a :class:`SweepSpec`
of :class:`Design` s; :func:`run_sweep` builds each design's maps (on Dask when given a
client, :func:`reachmap.builder.jobs.run_jobs`) and writes ``DIR/designs.csv`` (one row per
design: parameters, areas, overlap and problem type per radius, build time, map path);
:func:`read_rows` reads it back. Format and outputs: ``docs/sweeps.md``.
"""

from reachmap.sweep._run import read_rows, run_sweep, summary_table
from reachmap.sweep._spec import (
    GENERATED,
    Design,
    SweepSpec,
    format_value,
    load_sweep,
    params_digest,
    parse_sweep,
    set_toml_values,
)

__all__ = [
    "GENERATED", "Design", "SweepSpec", "format_value", "load_sweep", "params_digest",
    "parse_sweep", "read_rows", "run_sweep", "set_toml_values", "summary_table",
]
