"""A build from a robot description to a map file: checkpoints, progress, atomic save.

What ``reachmap build`` and :func:`reachmap.examples.load_or_build_map` both do around
:func:`~reachmap.builder.build_maps`, written once.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from reachmap.builder._config import BuildConfig

if TYPE_CHECKING:  # pragma: no cover
    from reachmap.model.registry import RobotSource


def checkpoint_dir(path: Path) -> Path:
    """The folder of a build's per-layer checkpoints: ``PATH.partial`` beside the map."""
    return path.with_name(path.name + ".partial")


def build_map_file(src: RobotSource, path: str | os.PathLike[str],
                   cfg: BuildConfig | None = None, *, progress: bool = True,
                   overwrite: bool = False, check: bool = True,
                   heights: Sequence[float] = (0.0,), client: Any = None) -> Any:
    """Build the maps of ``src`` and save them at ``path``; returns the map (a
    :class:`~reachmap.maps.ReachMap`, or a :class:`~reachmap.maps.MapStack` for several
    heights).

    First the robot is checked (:func:`reachmap.model.check.check_robot`, what ``reachmap
    robot check`` prints): an error (a missing frame, an unlisted joint, body geometry
    below the ground) raises before anything is built, and each warning is printed on
    stderr. The build checkpoints every layer in ``PATH.partial`` (:func:`checkpoint_dir`):
    a build stopped part-way and started again with the same robot and config resumes
    there. The map is written atomically (:func:`reachmap.io.save_map`: a reader sees the
    old file or the new one, never a partial one), then the checkpoints are removed.
    Nothing is written at ``path`` when the build fails or is interrupted.

    Args:
        src: the robot's texts (:func:`reachmap.model.registry.read_robot`).
        path: the ``.h5`` file to write.
        cfg: build parameters (default ``BuildConfig()``).
        progress: show the progress bar on stderr (one line per layer and pass when
            stderr is not a terminal; on a cluster one line per finished part).
        overwrite: replace an existing file at ``path`` (otherwise refused before the
            build starts).
        check: check the robot first (see above).
        heights: target heights [m] above the ground, one map layer each (default: the
            ground only, a one-layer file).
        client: a ``dask.distributed.Client`` whose workers build the parts
            (:mod:`reachmap.builder.jobs`; the same map bit for bit), or None: here.

    Raises:
        InputError: ``path`` exists and ``overwrite`` is False.
    """
    from reachmap.builder.jobs import BuildJob, _build_serial, run_jobs
    from reachmap.errors import InputError
    from reachmap.model import registry
    from reachmap.model.check import check_robot

    p = Path(os.fspath(path))
    if p.exists() and not overwrite:
        raise InputError(f"{p} exists: give overwrite=True (reachmap build --out replaces "
                         "it) or another path")
    job = BuildJob.from_source(src, BuildConfig() if cfg is None else cfg, heights)
    if check:
        model = registry.load_robot(src)
        for w in check_robot(src, model).warnings:
            print(f"reachmap: warning: {w}", file=sys.stderr)
    if client is None:
        return _build_serial(job, p, progress)
    run_jobs([job], [p], client=client, overwrite=True, progress=progress, keep_going=False,
             check=False)
    from reachmap.io.hdf5 import load_stack

    stack = load_stack(p)
    return stack.layers[0] if len(stack.layers) == 1 else stack
