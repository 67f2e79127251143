"""``reachmap info`` and ``reachmap classify``: what a map holds, the problem type.

Module level imports only argparse-light code: the map I/O and the classifier are imported
by the commands.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from reachmap.cli._args import ReachmapParser, positive_float, xy_pair
from reachmap.errors import InputError


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


# what a problem type means for the robot (paper IV-C), in plain words
TYPE_WORDS = {
    "I": "R_m lies inside the inner boundary of R_o: the camera sees the whole TROI only "
         "from farther away than the tool reaches, so the robot looks first, then moves "
         "closer to act (two separate problems)",
    "II": "R_o and R_m overlap but neither contains the other: from some body poses the "
          "robot can take the close-up view and then reach the MPOI without moving its "
          "body again, but not from all of them. Where the body stops for the view is a "
          "bet on where the MPOI will turn out to be; CAPM makes that bet with the least "
          "expected energy",
    "III": "R_o lies inside the inner boundary of R_m: the camera must come closer than "
           "the tool can act from, so the robot looks, then backs off to act",
    "IV": "the MPOI lies outside the TROI and the two regions do not overlap: the prescan "
          "is wrong or out of date, a search problem rather than a CAPM one",
    "nested": "one region contains the other",
    "disjoint": "the two regions do not overlap",
}

REGION_WORDS = (
    "R_o (observation map): where the body can stand so that the hand camera sees the "
    "whole TROI (target region of interest: a disc of radius r on the ground, from a "
    "coarse prescan) close up; one layer per radius r.\n"
    "R_m (manipulation map): where the body can stand so that the tool reaches the MPOI "
    "(manipulation point of interest: the point to flame, somewhere in the TROI, known "
    "only after the close-up view) and points at it.")


def problem_type_words(m) -> str:
    """The maps and their problem types in plain words (``reachmap demo``), one paragraph
    per type found over the map's radii."""
    from reachmap.analysis.problem_types import classify

    by_type: dict[str, list[float]] = {}
    for r in m.observation.r:
        by_type.setdefault(classify(m, float(r)).type, []).append(float(r))
    lines = ["What the maps say:", *("  " + ln for ln in REGION_WORDS.splitlines())]
    for t, rs in by_type.items():
        where = (f"r = {rs[0]:.2f} m" if len(rs) == 1 else
                 f"every radius, r = {rs[0]:.2f} ... {rs[-1]:.2f} m"
                 if len(rs) == len(m.observation.r) else
                 f"r = {', '.join(f'{v:.2f}' for v in rs)} m")
        name = f"Type {t}" if t in ("I", "II", "III", "IV") else f"'{t}'"
        lines.append(f"  {name} ({where}): {TYPE_WORDS.get(t, t)}.")
    return "\n".join(lines)


def _summary(m) -> dict:
    from reachmap.analysis.problem_types import classify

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
        "joints": {"all": list(m.joint_names),
                   "manipulation": list(m.moving_joints("manipulation")),
                   "observation": list(m.moving_joints("observation"))},
    }


def _contacts_on(m) -> bool:
    """Whether the map says its collision checks ran with coal's contacts on
    (``config_json.collision_model.contacts``; maps built before that fix lack the key)."""
    cm = m.config.get("collision_model") if isinstance(m.config, dict) else None
    return isinstance(cm, dict) and cm.get("contacts") is True


def _layer_rows(stack) -> list[dict]:
    """Per layer: its height [m], R_m cells and area [m^2], R_o cells per radius."""
    rows = []
    for m in stack.layers:
        om, mm = m.observation, m.manipulation
        rows.append({"h": float(m.target_height), "cells_m": int(mm.feasible.sum()),
                     "area_m": mm.area(),
                     "r": [float(v) for v in om.r],
                     "cells_o": [int(om.feasible[k].sum()) for k in range(len(om.r))],
                     "area_o": [om.area(k) for k in range(len(om.r))]})
    return rows


def print_summary(m, path: Path | None = None, as_json: bool = False) -> None:
    """What a map holds (``reachmap info``): provenance, grid, areas and problem type per
    radius, build facts; or the same as JSON. ``m``: a ReachMap, or a MapStack (several
    target heights: the layers first, then each layer's summary)."""
    from reachmap.maps import MapStack

    if isinstance(m, MapStack):
        if len(m.layers) == 1:
            m = m.layers[0]
        else:
            _print_stack(m, path, as_json)
            return
    s = _summary(m)
    if as_json:
        s["target_height"] = float(m.target_height)
        print(json.dumps(s, indent=2, default=float))
        return
    if path is not None:
        print(f"map {path}")
    _print_one(m, s)


def _print_stack(stack, path: Path | None, as_json: bool) -> None:
    rows = _layer_rows(stack)
    if as_json:
        print(json.dumps({"robot": stack.robot, "robot_sha256": stack.robot_sha256,
                          "target_heights": list(stack.heights), "layers_cells": rows,
                          "layers": [{"target_height": float(m.target_height), **_summary(m)}
                                     for m in stack.layers]}, indent=2, default=float))
        return
    if path is not None:
        print(f"map {path}")
    n = len(rows)
    print(f"{n} target-height layers: targets on the plane z = h above the ground the body "
          "stands on")
    same_r = all(r["r"] == rows[0]["r"] for r in rows)
    rad = (", ".join(f"{v:.2f}" for v in rows[0]["r"]) if same_r else "each layer's radii")
    print(f"   h [m]   R_m cells (m^2)      R_o cells per radius r = {rad} m")
    for r in rows:
        print(f"   {r['h']:5.2f}   {r['cells_m']:7d} ({r['area_m']:6.3f})   "
              + ", ".join(str(c) for c in r["cells_o"]))
    for m in stack.layers:
        print()
        print(f"layer h = {float(m.target_height):.2f} m:")
        _print_one(m, _summary(m))


def _print_one(m, s: dict) -> None:
    g = s["grid"]
    print(f"robot {s['robot']} (sha256 {s['robot_sha256'][:12]}...), schema "
          f"{s['schema_version']}, reachmap {s['reachmap_version']}, built {s['created_utc']}")
    h = float(m.target_height)
    frame = ("body ground frame B" if h == 0 else
             f"target frame B: on the target plane, {h:+.2f} m from the ground the body "
             "stands on")
    print(f"grid {g['nx']} x {g['ny']} cells of {100 * g['resolution']:.1f} cm, "
          f"x [{g['x'][0]:.2f}, {g['x'][1]:.2f}] m, y [{g['y'][0]:.2f}, {g['y'][1]:.2f}] m "
          f"({frame})")
    if not s["collision_checked"]:
        print("collision checking: OFF")
    elif s["collision_contacts"]:
        print("collision checking: on (coal, contacts on)")
    else:
        print("collision checking: on, but with coal's contacts off (a map built before "
              "reachmap's fix, which missed deep torch-leg penetrations): some witnesses may "
              "collide; re-check with `reachmap validate` or rebuild")
    j = s["joints"]
    if j["manipulation"] == j["observation"] == j["all"]:
        print(f"joints: both maps solve {', '.join(j['all'])}")
    else:
        print(f"joints: R_m solves {', '.join(j['manipulation']) or 'none'}; R_o solves "
              f"{', '.join(j['observation']) or 'none (a camera fixed to the body)'}; the "
              "others are held at their stow values")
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
    cl = b.get("clearance") if b else None
    if isinstance(cl, dict):
        for w, name in (("manipulation", "R_m"), ("observation", "R_o")):
            c = cl.get(w) or {}
            if c.get("skipped"):
                print(f"{name} witness clearance: not measured at build time "
                      f"({c['skipped']})")
            elif c.get("n"):
                task = m.config.get("task", {}) if isinstance(m.config, dict) else {}
                mc = float(task.get("min_clearance", 0.0) or 0.0)
                print(f"{name} witness clearance (coal distance, {c['n']:,} of {c['of']:,} "
                      f"witnesses): min {1e3 * c['min']:.1f} mm, 1st percentile "
                      f"{1e3 * c['p01']:.1f} mm, median {1e3 * c['median']:.1f} mm"
                      + (f" (min_clearance {1e3 * mc:g} mm)" if mc else ""))
    if b and "mirror_signs" in b:
        signs = b["mirror_signs"]
        used = m.config.get("build", {}).get("mirror", False)
        print("arm symmetric about the x-z plane of B: " + (
            "no" if signs is None else
            f"yes (joint signs {' '.join(f'{v:+d}' for v in signs)}; mirror pass "
            f"{'used' if used else 'not used'})"))


def load_map_file(path: str, force: bool = False, witnesses: bool = True,
                  height: float | None = None):
    """:func:`reachmap.io.hdf5.load_map` (imported here, not when the CLI starts); without
    ``witnesses`` the q arrays are not read (what needs only feasibility is faster);
    ``height`` [m]: the layer of a map of several target heights (None: the only one)."""
    from reachmap.io.hdf5 import load_map

    return load_map(path, height=height, force=force, witnesses=witnesses)


def load_stack_file(path: str, force: bool = False, witnesses: bool = True):
    """:func:`reachmap.io.hdf5.load_stack`: every layer of a map file (a MapStack)."""
    from reachmap.io.hdf5 import load_stack

    return load_stack(path, force=force, witnesses=witnesses)


def cmd_info(a: argparse.Namespace) -> int:
    """``reachmap info MAP``: reads and checks the whole file, witnesses included, every
    layer (a damaged file is reported here, not only by ``validate``)."""
    m = load_stack_file(a.map, a.force)
    print_summary(m, Path(a.map), a.json)
    return 0


def cmd_classify(a: argparse.Namespace) -> int:
    """``reachmap classify MAP --r R [--height H]``."""
    from reachmap.analysis.problem_types import classify

    # the type needs no witness; the layer of the TROIs' height
    m = load_map_file(a.map, a.force, witnesses=False, height=a.height)
    try:
        pt = classify(m, a.r, (a.offset[0], a.offset[1]) if a.offset else (0.0, 0.0))
    except ValueError as err:
        raise InputError(str(err)) from err
    if a.json:
        print(json.dumps(pt.to_dict(), indent=2))
    else:
        print(f"Type {pt.type} at r = {pt.r:.2f} m: {pt.explanation}")
        if pt.type in TYPE_WORDS:
            print(f"  which means: {TYPE_WORDS[pt.type]}")
        print(f"  R_o {pt.area_o:.3f} m^2, R_m {pt.area_m:.3f} m^2, overlap "
              f"{pt.area_overlap:.3f} m^2")
    return 0


def _info_options(i: ReachmapParser) -> None:
    i.add_argument("map")
    i.add_argument("--json", action="store_true")
    i.add_argument("--force", action="store_true", help="load despite a schema mismatch")
    i.set_defaults(func=cmd_info)


def _classify_options(c: ReachmapParser) -> None:
    c.add_argument("map")
    c.add_argument("--r", type=positive_float, default=0.25, help="TROI radius [m]")
    c.add_argument("--offset", type=xy_pair, help="MPOI minus TROI centre in B, dx,dy [m]")
    c.add_argument("--height", type=finite_float, default=0.0, metavar="H",
                   help="target height of the TROI [m] above the ground the body stands on "
                        "(default 0); the layer of a map built with --target-heights, within "
                        "0.01 m")
    c.add_argument("--json", action="store_true")
    c.add_argument("--force", action="store_true")
    c.set_defaults(func=cmd_classify)


def add_subparsers(sub: Any) -> None:
    """Register ``info`` and ``classify`` (their options are added when they are used)."""
    sub.add_parser("info", help="summarise a map: cells, areas, problem types, provenance",
                   options=_info_options)
    sub.add_parser("classify", help="CAPM problem type (I-IV) for a TROI radius",
                   options=_classify_options)
