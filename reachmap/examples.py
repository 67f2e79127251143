"""Getting a map for examples, scripts and notebooks: load it if it is there, build it if not.

:func:`load_or_build_map` is the one call a script needs::

    from reachmap.examples import load_or_build_map

    m = load_or_build_map("spot_z1")        # maps/spot_z1.h5: loaded, or built once

It loads ``maps/ROBOT.h5`` when that file holds a map of the robot as it is described
today (the map's ``robot_sha256`` equals the digest of the robot's URDF and TOML), builds
and saves it only when the file is missing, and never replaces an existing file unless it
is asked to (``overwrite=True``). A stale or unreadable file is refused with a
:class:`~reachmap.errors.ReachmapError` that says what to do.

:func:`notebook_map` is the set-up cell of the notebooks in ``notebooks/``: the map named
by the environment variable ``REACHMAP_MAP``, else the checkout's ``maps/ROBOT.h5``
(loaded, or built when missing).
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from reachmap.config import GridConfig
from reachmap.errors import MapFormatError, MapMismatchError, ReachmapError

if TYPE_CHECKING:  # pragma: no cover
    from reachmap.builder import BuildConfig
    from reachmap.maps import ReachMap

__all__ = ["MAP_ENV", "default_map_path", "load_or_build_map", "notebook_map"]

MAP_ENV = "REACHMAP_MAP"  # environment variable: the map file notebook_map() loads

# Rough cost model of a build on a 2-core machine with the numba kernels already compiled
# (the default 1 cm, 11-radius spot_z1 build: about 120 s, benchmarks/bench_build.py):
# a fixed part (forward sampling, set-up) plus a part proportional to cells x layers.
_FIXED_S = 15.0  # [s]
_DEFAULT_GRID_S = 105.0  # [s] at 1 cm with 1 + 11 layers


def default_map_path(robot: str = "spot_z1", root: str | os.PathLike[str] | None = None
                     ) -> Path:
    """``ROOT/maps/NAME.h5``, where ``reachmap build --robot ROBOT`` writes its map.

    Args:
        robot: a built-in robot name or a ``PATH.toml`` (NAME is the file's stem).
        root: the folder that holds ``maps/``; the current directory when None.
    """
    name = Path(robot).stem if robot.endswith(".toml") else robot
    return Path(root if root is not None else ".") / "maps" / f"{name}.h5"


def _estimate_seconds(resolution: float, n_radii: int) -> float:
    """Rough wall time [s] of a build with compiled kernels on a 2-core machine."""
    return _FIXED_S + _DEFAULT_GRID_S * (0.01 / resolution) ** 2 * (1 + n_radii) / 12


def _fmt_seconds(s: float) -> str:
    return f"{s:.0f} s" if s < 90 else f"{s / 60:.0f} min"


def _describe(m: ReachMap) -> str:
    r = m.observation.r
    return (f"{m.robot}, {100 * m.manipulation.resolution:g} cm cells, TROI radii "
            f"{r.min():.2f}..{r.max():.2f} m ({len(r)} layers), built {m.created_utc}")


def _grid_mismatch(m: ReachMap, want: GridConfig, check_resolution: bool,
                   check_radii: bool) -> str | None:
    """Why the loaded map's grid differs from ``want``, or None."""
    if check_resolution and not np.isclose(m.manipulation.resolution, want.resolution,
                                           rtol=0, atol=1e-9):
        return (f"its cells are {100 * m.manipulation.resolution:g} cm, "
                f"not {100 * want.resolution:g} cm")
    if check_radii:
        have, radii = m.observation.r, want.radii
        if len(have) != len(radii) or not np.allclose(have, radii, rtol=0, atol=1e-9):
            return (f"its TROI radii are {np.round(have, 3).tolist()} m, "
                    f"not {np.round(radii, 3).tolist()} m")
    return None


def _strip_path(err: Exception, p: Path) -> str:
    """The error's message without the leading ``PATH: `` that load_map puts there."""
    msg = str(err)
    return msg[len(f"{p}: "):] if msg.startswith(f"{p}: ") else msg


def load_or_build_map(robot: str = "spot_z1", path: str | os.PathLike[str] | None = None, *,
                      resolution: float | None = None, r_min: float | None = None,
                      r_max: float | None = None, r_step: float | None = None,
                      config: BuildConfig | None = None, build: bool = True,
                      overwrite: bool = False, progress: bool = True) -> ReachMap:
    """Load the map of ``robot`` from ``path``, building and saving it only when missing.

    What happens, in order:

    1. ``path`` exists and holds a readable map of ``robot`` as described today (the
       map's ``robot_sha256`` equals :attr:`RobotSource.sha256
       <reachmap.model.registry.RobotSource.sha256>`) on the grid asked for: it is loaded
       and returned; nothing is written.
    2. ``path`` exists but is stale (another robot description or schema), unreadable, or
       on another grid: a :class:`~reachmap.errors.ReachmapError` says so and how to
       rebuild it, unless ``overwrite`` is true, in which case the map is rebuilt and
       replaces the file.
    3. ``path`` does not exist: with ``build`` true the map is built (a line on stderr says
       so and roughly how long it takes; with ``progress``, the build's progress on stderr:
       :func:`reachmap.builder.progress.progress_bar`), written atomically
       (:func:`reachmap.io.save_map`: a temporary file renamed into place, never over a
       file that appeared meanwhile) and returned; with ``build`` false a
       :class:`~reachmap.errors.ReachmapError` says how to build it.

    An interrupted build resumes from its per-layer checkpoints in ``PATH.partial/``.

    Args:
        robot: a built-in robot name (``"spot_z1"``, ``"b1_z1"``) or a ``PATH.toml``.
        path: the map file; ``maps/NAME.h5`` under the current directory when None.
        resolution: cell size of both maps [m]. When given, a loaded map must have it;
            when None, any loaded map is accepted and a build uses the default (0.01 m,
            or ``config.grid``).
        r_min, r_max, r_step: TROI radii of R_o [m], checked and used like
            ``resolution``: when any is given, a loaded map must have the radii they make
            with the others' defaults (0.20, 0.30, 0.01 m, or ``config.grid``'s).
        config: build parameters (:class:`reachmap.builder.BuildConfig`); its grid is
            overridden by the grid arguments that are given. Default ``BuildConfig()``:
            the map ``reachmap build --robot ROBOT`` writes.
        build: build the map when the file is missing.
        overwrite: replace a stale, unreadable or other-grid file by a fresh build. A
            file that fits is always loaded, never rebuilt.
        progress: show the build's progress bar on stderr.

    Returns:
        The map (:class:`reachmap.maps.ReachMap`), positions in the body ground frame B
        [m], TROI radii [m], witness configurations [rad].

    Raises:
        ReachmapError: the file is stale, unreadable or on another grid (and ``overwrite``
            is false), or missing (and ``build`` is false); or the robot is unknown or a
            grid argument is out of range (:class:`~reachmap.errors.ConfigError`); or the
            map cannot be written (:class:`reachmap.io.MapWriteError`).
    """
    from reachmap.model.registry import read_robot

    src = read_robot(robot)
    p = Path(os.fspath(path)) if path is not None else default_map_path(robot)
    given = {k: v for k, v in (("resolution", resolution), ("r_min", r_min),
                               ("r_max", r_max), ("r_step", r_step)) if v is not None}
    base = config.grid if config is not None else GridConfig()
    grid = replace(base, **given)  # the grid a build would use (checked: ConfigError)
    check_resolution = config is not None or "resolution" in given
    check_radii = config is not None or bool({"r_min", "r_max", "r_step"} & given.keys())
    default = GridConfig()
    grid_args = "".join(f" --{k.replace('_', '-')} {getattr(grid, k):g}"
                        for k in ("resolution", "r_min", "r_max", "r_step")
                        if getattr(grid, k) != getattr(default, k))
    rebuild = f"reachmap build --robot {robot} --out {p}{grid_args}"

    if p.exists():
        try:
            from reachmap.io import load_map

            m = load_map(p, expected_sha256=src.sha256)
        except MapMismatchError as err:
            problem, cause = f"it is stale: {_strip_path(err, p)}", err
        except MapFormatError as err:
            problem, cause = f"it is not a readable map: {_strip_path(err, p)}", err
        else:
            why = _grid_mismatch(m, grid, check_resolution, check_radii)
            if why is None:
                return m
            problem, cause = f"it is not the map asked for: {why}", None
        if not overwrite:
            raise ReachmapError(
                f"{p}: {problem}\nThe file was left as it is. Rebuild it with `{rebuild}`, "
                f"pass overwrite=True to rebuild it here, or pass another path.") from cause
        print(f"{p}: {problem}; rebuilding it (overwrite=True)", file=sys.stderr)
    elif not build:
        raise ReachmapError(f"{p}: no map there; build it with `{rebuild}` "
                            "or call load_or_build_map(..., build=True)")
    return _build_and_save(src, p, grid, config, replace_file=p.exists(), progress=progress)


def _build_and_save(src: Any, p: Path, grid: GridConfig, config: BuildConfig | None,
                    *, replace_file: bool, progress: bool) -> ReachMap:
    """Build the map of ``src`` on ``grid`` and save it at ``p``."""
    from reachmap.builder import BuildConfig, build_map_file

    cfg = replace(config if config is not None else BuildConfig(), grid=grid)
    est = _estimate_seconds(cfg.grid.resolution, len(cfg.grid.radii))
    what = (f"the {src.name} maps ({100 * cfg.grid.resolution:g} cm cells, "
            f"{len(cfg.grid.radii)} TROI radii)")
    head = f"building {what} into {p}" if replace_file else f"{p} not found: building {what}"
    print(f"{head}; roughly {_fmt_seconds(est)} on a 2-core machine, plus a one-time "
          "compilation of the kernels on first use", file=sys.stderr)
    p.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    m = build_map_file(src, p, cfg, progress=progress, overwrite=replace_file)
    print(f"wrote {p} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return m


def _checkout_root() -> Path | None:
    """The source checkout holding ``maps/``: the current folder or a parent with a
    ``pyproject.toml``, else the folder above an editable install of the package."""
    for d in (Path.cwd(), *Path.cwd().parents):
        if (d / "pyproject.toml").is_file() and (d / "reachmap").is_dir():
            return d
    d = Path(__file__).resolve().parents[1]
    return d if (d / "pyproject.toml").is_file() else None


def notebook_map(robot: str = "spot_z1", *, build: bool = True, verbose: bool = True
                 ) -> ReachMap:
    """The map a notebook works on (its set-up cell).

    The file named by the environment variable ``REACHMAP_MAP`` when it is set (the tests
    point it at a small map); else ``maps/NAME.h5`` of the source checkout (found from
    the current folder upwards, e.g. from ``notebooks/``), else ``maps/NAME.h5`` of the
    current folder. It is loaded by :func:`load_or_build_map`, so a missing file is built
    there (the full default map: minutes, see the README) and a stale one is refused.

    Args:
        robot: a built-in robot name or a ``PATH.toml``.
        build: build the map when the file is missing.
        verbose: print which map was loaded.
    """
    env = os.environ.get(MAP_ENV, "").strip()
    if env:
        p = Path(env)
    else:
        root = _checkout_root()
        p = default_map_path(robot, root)
    m = load_or_build_map(robot, p, build=build)
    if verbose:
        rel = os.path.relpath(p)
        shown = rel if not rel.startswith(os.path.join(os.pardir, os.pardir)) else str(p)
        print(f"map {shown}: {_describe(m)}")
    return m
