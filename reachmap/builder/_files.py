"""A build from a robot description to a map file: checkpoints, progress, atomic save.

What ``reachmap build`` and :func:`reachmap.examples.load_or_build_map` both do around
:func:`~reachmap.builder.build_maps`, written once.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from reachmap.builder._config import BuildConfig
from reachmap.maps import ReachMap

if TYPE_CHECKING:  # pragma: no cover
    from reachmap.model.registry import RobotSource


def checkpoint_dir(path: Path) -> Path:
    """The folder of a build's per-layer checkpoints: ``PATH.partial`` beside the map."""
    return path.with_name(path.name + ".partial")


def build_map_file(src: RobotSource, path: str | os.PathLike[str],
                   cfg: BuildConfig | None = None, *, progress: bool = True,
                   overwrite: bool = False, check: bool = True) -> ReachMap:
    """Build the maps of ``src`` and save them at ``path``; returns the map.

    First the robot is checked (:func:`reachmap.model.check.check_robot`, what ``reachmap
    robot check`` prints): an error (a missing frame, an unlisted joint, body geometry
    below the ground) raises before anything is built, and each warning is printed on
    stderr. The build checkpoints every layer in ``PATH.partial`` (:func:`checkpoint_dir`): a build
    stopped part-way and started again with the same robot and config resumes there. The
    map is written atomically (:func:`reachmap.io.save_map`: a reader sees the old file or
    the new one, never a partial one), then the checkpoints are removed. Nothing is
    written at ``path`` when the build fails or is interrupted.

    Args:
        src: the robot's texts (:func:`reachmap.model.registry.read_robot`).
        path: the ``.h5`` file to write.
        cfg: build parameters (default ``BuildConfig()``).
        progress: show the progress bar on stderr (one line per layer and pass when
            stderr is not a terminal).
        overwrite: replace an existing file at ``path`` (otherwise refused by
            :func:`~reachmap.io.save_map` before anything is replaced).
        check: check the robot first (see above).
    """
    import reachmap.builder as builder  # looked up now: tests replace build_maps
    from reachmap.builder.progress import progress_bar
    from reachmap.io.hdf5 import save_map
    from reachmap.model import registry
    from reachmap.model.check import check_robot

    p = Path(os.fspath(path))
    ckpt = checkpoint_dir(p)
    model = registry.load_robot(src)
    if check:
        for w in check_robot(src, model).warnings:
            print(f"reachmap: warning: {w}", file=sys.stderr)
    cb, close = progress_bar() if progress else (None, lambda: None)
    try:
        m = builder.build_maps(model, src.urdf_text, src.toml_text, src.sha256,
                               BuildConfig() if cfg is None else cfg, progress=cb,
                               checkpoint_dir=ckpt)
    finally:
        close()
    save_map(m, p, overwrite=overwrite)
    shutil.rmtree(ckpt, ignore_errors=True)
    return m
