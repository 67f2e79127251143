"""The ``reachmap`` command line: a thin layer over the Python API.

Exit codes: 0 success, 2 bad input or an unusable file (one-line message on stderr),
3 a planning problem with no feasible pose, 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from .errors import InfeasibleProblem, InputError, ReachmapError

DEFAULT_MAP_DIR = Path("maps")


# ------------------------------------------------------------------ argument parsing


class ReachmapParser(argparse.ArgumentParser):
    """argparse with one-line errors and no silent ``--opt=--``.

    * ``error`` prints a single line ``reachmap SUBCOMMAND: error: ...`` (no usage block)
      and exits with code 2.
    * Python's argparse turns ``--opt=--`` into an empty list without calling the option's
      type; that is refused as a missing argument.
    """

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")

    def _get_values(self, action: argparse.Action, arg_strings: list[str]):  # type: ignore
        if arg_strings == ["--"] and action.option_strings and action.nargs is None:
            raise argparse.ArgumentError(action, "expected one argument")
        return super()._get_values(action, arg_strings)



def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def nonneg_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    v = nonneg_int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return v


def _writable_target(path: Path) -> None:
    """Fail early (before a long build) when the output cannot be written: a probe file is
    created and removed in the output folder (``os.access`` says yes to root on /proc)."""
    import tempfile

    if not str(path) or str(path) in (".", ".."):
        raise InputError("output path is empty")
    d = path.parent if str(path.parent) else Path(".")
    if path.exists() and path.is_dir():
        raise InputError(f"output path {path} is a directory")
    if not d.exists():
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise InputError(f"cannot create output folder {d}: {err.strerror or err}") from err
    if not d.is_dir():
        raise InputError(f"output folder {d} is not a directory")
    if path.suffix not in (".h5", ".hdf5"):
        raise InputError(f"output file {path} must end in .h5 or .hdf5")
    try:
        fd, probe = tempfile.mkstemp(dir=d, prefix=".reachmap-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise InputError(f"output folder {d} is not writable: {err.strerror or err}") from err


# ------------------------------------------------------------------------ commands


def _progress_bar():
    from tqdm.auto import tqdm

    bar = {"b": None}

    def cb(stage: str, done: int, total: int, info: str) -> None:
        if bar["b"] is None:
            bar["b"] = tqdm(total=total, desc="building maps", unit="layer",
                            file=sys.stderr, dynamic_ncols=True)
        b = bar["b"]
        b.set_postfix_str(f"{stage}: {info}", refresh=False)
        if done > b.n:
            b.update(done - b.n)
        else:
            b.refresh()

    def close() -> None:
        if bar["b"] is not None:
            bar["b"].close()

    return cb, close


def build_map_file(robot: str, out: Path, resolution: float = 0.01, collision: bool = True,
                   seed: int = 0, samples: int = 200_000, r_min: float = 0.20,
                   r_max: float = 0.30, r_step: float = 0.01, progress: bool = True,
                   quiet: bool = False, floods: int = 1):
    """Build and save a map (the work behind ``reachmap build``); returns the ReachMap."""
    from .build import BuildConfig, build_maps
    from .config import GridConfig
    from .mapio import save_map
    from .robots import load_robot, read_robot

    _writable_target(out)
    src = read_robot(robot)
    model = load_robot(src)
    cfg = BuildConfig(grid=GridConfig(resolution=resolution, r_min=r_min, r_max=r_max,
                                      r_step=r_step), collision=collision, seed=seed,
                      n_samples=samples, floods=floods)
    ckpt = out.with_name(out.name + ".partial")
    cb, close = _progress_bar() if progress else (None, lambda: None)
    try:
        m = build_maps(model, src.urdf_text, src.toml_text, src.sha256, cfg, progress=cb,
                       checkpoint_dir=ckpt)
    finally:
        close()
    save_map(m, out)
    shutil.rmtree(ckpt, ignore_errors=True)
    if not quiet:
        print(f"wrote {out} in {m.extra['seconds_total']:.1f} s")
    return m


def cmd_build(a: argparse.Namespace) -> int:
    from .robots import DEFAULT_ROBOT

    robot = a.robot or DEFAULT_ROBOT
    name = Path(robot).stem if robot.endswith(".toml") else robot
    out = Path(a.out) if a.out is not None else DEFAULT_MAP_DIR / f"{name}.h5"
    if a.out is not None and not a.out.strip():
        raise InputError("--out: empty path")
    m = build_map_file(robot, out, a.resolution, not a.no_collision, a.seed, a.samples,
                       a.r_min, a.r_max, a.r_step, progress=not a.no_progress,
                       floods=a.floods)
    _print_summary(m, out)
    return 0


def _summary(m) -> dict:
    from .classify import classify

    om, mm = m.observation, m.manipulation
    rows = []
    for k, r in enumerate(om.r):
        pt = classify(m, float(r))
        rows.append({"r": float(r), "area_o": om.area(k), "area_overlap": pt.area_overlap,
                     "type": pt.type})
    return {
        "robot": m.robot, "robot_sha256": m.robot_sha256,
        "grid": {"nx": len(mm.x), "ny": len(mm.y), "resolution": mm.resolution,
                 "x": [float(mm.x[0]), float(mm.x[-1])], "y": [float(mm.y[0]), float(mm.y[-1])]},
        "area_m": mm.area(), "observation": rows, "collision_checked": m.collision_checked,
        "collision_contacts": _contacts_on(m),
        "created_utc": m.created_utc, "reachmap_version": m.reachmap_version,
        "schema_version": m.schema_version, "build": m.extra,
    }


def _contacts_on(m) -> bool:
    """Whether the map says its collision checks ran with coal's contacts on
    (``config_json.collision_model.contacts``; maps built before that fix lack the key)."""
    cm = m.config.get("collision_model") if isinstance(m.config, dict) else None
    return isinstance(cm, dict) and cm.get("contacts") is True


def _print_summary(m, path: Path | None = None, as_json: bool = False) -> None:
    s = _summary(m)
    if as_json:
        print(json.dumps(s, indent=2, default=float))
        return
    g = s["grid"]
    if path is not None:
        print(f"map {path}")
    print(f"robot {s['robot']} (sha256 {s['robot_sha256'][:12]}...), schema "
          f"{s['schema_version']}, reachmap {s['reachmap_version']}, built {s['created_utc']}")
    print(f"grid {g['nx']} x {g['ny']} cells of {100 * g['resolution']:.1f} cm, "
          f"x [{g['x'][0]:.2f}, {g['x'][1]:.2f}] m, y [{g['y'][0]:.2f}, {g['y'][1]:.2f}] m "
          "(body ground frame B)")
    if not s["collision_checked"]:
        print("collision checking: OFF")
    elif s["collision_contacts"]:
        print("collision checking: on (coal, contacts on)")
    else:
        print("collision checking: on, but with coal's contacts off (a map built before "
              "reachmap's fix, which missed deep torch-leg penetrations): some witnesses may "
              "collide; re-check with `reachmap validate` or rebuild")
    print(f"R_m (EPMC) feasible area: {s['area_m']:.3f} m^2")
    print("   r [m]   R_o area [m^2]   R_o∩R_m [m^2]   problem type")
    for row in s["observation"]:
        print(f"   {row['r']:.2f}   {row['area_o']:14.3f}   {row['area_overlap']:13.3f}   "
              f"{row['type']}")
    b = s["build"]
    if b:
        seeds = b.get("flood_seeds")
        print(f"built in {b.get('seconds_total', float('nan')):.1f} s from "
              f"{b.get('forward_samples', '?')} forward samples"
              + (f" (the first of {len(seeds)} builds merged, seeds "
                 f"{', '.join(str(v) for v in seeds)})" if seeds else ""))
    if b and "mirror_signs" in b:
        signs = b["mirror_signs"]
        used = m.config.get("build", {}).get("mirror", False)
        print("arm symmetric about the x-z plane of B: " + (
            "no" if signs is None else
            f"yes (joint signs {' '.join(f'{v:+d}' for v in signs)}; mirror pass "
            f"{'used' if used else 'not used'})"))


def _load(path: str, force: bool = False):
    from .mapio import load_map

    return load_map(path, force=force)


def cmd_info(a: argparse.Namespace) -> int:
    m = _load(a.map, a.force)
    _print_summary(m, Path(a.map), a.json)
    return 0


def cmd_classify(a: argparse.Namespace) -> int:
    from .classify import classify

    m = _load(a.map, a.force)
    try:
        pt = classify(m, a.r, (a.offset[0], a.offset[1]) if a.offset else (0.0, 0.0))
    except ValueError as err:
        raise InputError(str(err)) from err
    if a.json:
        print(json.dumps(pt.to_dict(), indent=2))
    else:
        print(f"Type {pt.type} at r = {pt.r:.2f} m: {pt.explanation}")
        print(f"  R_o {pt.area_o:.3f} m^2, R_m {pt.area_m:.3f} m^2, overlap "
              f"{pt.area_overlap:.3f} m^2")
    return 0


def _xy(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        v = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected dx,dy numbers, got {text!r}") from None
    if len(v) != 2 or not all(math.isfinite(x) for x in v):
        raise argparse.ArgumentTypeError(f"expected two finite numbers dx,dy, got {text!r}")
    return v  # type: ignore[return-value]


def cmd_demo(a: argparse.Namespace) -> int:
    """The main job: build the default maps if missing, then report what they show."""
    from .robots import DEFAULT_ROBOT

    path = Path(a.map) if a.map else DEFAULT_MAP_DIR / f"{DEFAULT_ROBOT}.h5"
    if not path.exists():
        print(f"{path} not found: building the default {DEFAULT_ROBOT} maps "
              "(1 cm cells, r = 0.20..0.30 m)", file=sys.stderr)
        build_map_file(DEFAULT_ROBOT, path, quiet=False)
    m = _load(str(path))
    _print_summary(m, path)
    try:
        from .planning.commands import example_plan_text
    except ImportError:  # pragma: no cover - planner not installed
        return 0
    print()
    print(example_plan_text(m))
    return 0


# -------------------------------------------------------------------------- parser


def get_argument_parser() -> argparse.ArgumentParser:
    p = ReachmapParser(
        prog="reachmap",
        description="Inverse-reachability maps (R_o for the close-up view, R_m for the tool) "
                    "and CAPM planning for mobile manipulators.")
    from . import __version__

    p.add_argument("--version", action="version", version=f"reachmap {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    b = sub.add_parser("build", help="build the R_o and R_m maps of a robot into HDF5")
    b.add_argument("--robot", help="spot_z1 (default), b1_z1 or PATH.toml")
    b.add_argument("--resolution", type=positive_float, default=0.01, help="cell size [m]")
    b.add_argument("--out", help="output file (default maps/ROBOT.h5)")
    b.add_argument("--no-collision", action="store_true",
                   help="do not check witnesses for collisions (recorded in the map)")
    b.add_argument("--seed", type=nonneg_int, default=0, help="random seed")
    b.add_argument("--samples", type=positive_int, default=200_000,
                   help="forward samples seeding the search")
    b.add_argument("--r-min", type=positive_float, default=0.20, help="smallest TROI radius [m]")
    b.add_argument("--r-max", type=positive_float, default=0.30, help="largest TROI radius [m]")
    b.add_argument("--r-step", type=positive_float, default=0.01, help="TROI radius step [m]")
    b.add_argument("--floods", type=positive_int, default=1,
                   help="independent builds (seeds SEED, SEED+1, ...) merged cell by cell: "
                        "a more complete border for FLOODS times the build time")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.set_defaults(func=cmd_build)

    i = sub.add_parser("info", help="summarise a map: cells, areas, problem types, provenance")
    i.add_argument("map")
    i.add_argument("--json", action="store_true")
    i.add_argument("--force", action="store_true", help="load despite a schema mismatch")
    i.set_defaults(func=cmd_info)

    c = sub.add_parser("classify", help="CAPM problem type (I-IV) for a TROI radius")
    c.add_argument("map")
    c.add_argument("--r", type=positive_float, default=0.25, help="TROI radius [m]")
    c.add_argument("--offset", type=_xy, help="MPOI minus TROI centre in B, dx,dy [m]")
    c.add_argument("--json", action="store_true")
    c.add_argument("--force", action="store_true")
    c.set_defaults(func=cmd_classify)

    d = sub.add_parser("demo", help="build the default maps if missing, then report them")
    d.add_argument("--map", help="map file (default maps/spot_z1.h5)")
    d.set_defaults(func=cmd_demo)

    for mod in ("planning.commands", "validate", "plots"):
        try:
            m = __import__(f"reachmap.{mod}", fromlist=["add_subparsers"])
        except ImportError:
            continue
        if hasattr(m, "add_subparsers"):
            m.add_subparsers(sub)
    return p


def _quiet_llvmlite(unraisable, _default=sys.__unraisablehook__) -> None:
    """``sys.unraisablehook`` after a Ctrl-C: a KeyboardInterrupt inside a numba (LLVM)
    compilation leaves half-built llvmlite objects whose finalisers fail at exit; their
    "Exception ignored" tracebacks would follow the one-line message. Other failing
    finalisers go to the default hook (bound at definition, as module globals may be gone
    when the hook runs)."""
    if not (getattr(unraisable.object, "__module__", None) or "").startswith("llvmlite"):
        _default(unraisable)


def main(argv: Sequence[str] | None = None) -> int:
    parser = get_argument_parser()
    a = parser.parse_args(argv)
    try:
        return int(a.func(a) or 0)
    except InfeasibleProblem as err:
        print(f"reachmap: infeasible: {err}", file=sys.stderr)
        return 3
    except ReachmapError as err:
        print(f"reachmap: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("reachmap: interrupted", file=sys.stderr)
        sys.unraisablehook = _quiet_llvmlite
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
