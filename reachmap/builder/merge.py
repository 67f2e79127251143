"""Merge maps of one robot built independently (other seeds, other machines).

Every map keeps one witness per cell, reached by continuation from its own forward
samples; at the map's border, where the feasible set of a cell is a sliver, which cells a
build reaches depends on that history, and each build misses a little (about 2 % of the
default map's R_o border) that another build finds. The union of independent builds
misses much less (see docs/validation.md). Merging keeps, cell by cell, the feasible
witness of highest quality; every witness is one the builds checked, so the merged map
holds no witness that its parts did not.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from reachmap.errors import MapFormatError
from reachmap.maps import ManipulationMap, ObservationMap, ReachMap


def _best(feasible: list[np.ndarray], q: list[np.ndarray], quality: list[np.ndarray]
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per cell, the feasible witness of highest quality (the first map's on ties).

    Args:
        feasible: per map, bool (...,) cells.
        q: per map, witnesses [rad] (..., nq), NaN where infeasible.
        quality: per map, (...,), NaN where infeasible.

    Returns:
        feasible (...,) bool, q (..., nq), quality (...,) (NaN where infeasible).
    """
    low = -np.finfo(np.float64).max  # a feasible cell of NaN quality still beats none
    score = np.stack([np.where(f, np.nan_to_num(s.astype(np.float64), nan=low), -np.inf)
                      for f, s in zip(feasible, quality, strict=True)])
    pick = np.argmax(score, axis=0)  # the first of equal scores
    out_f = np.take_along_axis(np.stack(feasible), pick[None], 0)[0]
    out_q = np.take_along_axis(np.stack(q), pick[None, ..., None], 0)[0]
    out_s = np.take_along_axis(np.stack(quality), pick[None], 0)[0]
    out_q[~out_f] = np.nan
    out_s = np.where(out_f, out_s, np.nan)
    return out_f, out_q, out_s


def merge_maps(maps: Sequence[ReachMap]) -> ReachMap:
    """The union of maps of one robot on one grid: per cell, the best feasible witness.

    Args:
        maps: two or more maps with the same ``robot_sha256``, joints, collision setting,
            TROI radii and identical grid axes (builds with the same ``GridConfig``
            extent; ``build_maps`` with ``floods`` > 1 makes them so).

    Returns:
        A map with the first map's provenance (texts, config, creation time) and, in
        ``extra["merged"]``, each part's build statistics; a cell is feasible where any
        part is, with the witness and quality of the part whose witness there has the
        highest quality.

    Raises:
        MapFormatError: fewer than two maps, or maps of different robots, joints,
            collision settings, radii or grids (the message names which).
    """
    if len(maps) < 2:
        raise MapFormatError(f"merge needs at least two maps, got {len(maps)}")
    a = maps[0]
    for n, b in enumerate(maps[1:], start=2):
        what = None
        if b.robot_sha256 != a.robot_sha256:
            what = (f"robots ({a.robot} {a.robot_sha256[:12]}..., "
                    f"{b.robot} {b.robot_sha256[:12]}...)")
        elif tuple(b.joint_names) != tuple(a.joint_names):
            what = "joints"
        elif any(a.moving_joints(w) != b.moving_joints(w)
                 for w in ("manipulation", "observation")):
            what = "moving joints (the chains each map solves over)"
        elif b.collision_checked != a.collision_checked:
            what = "collision settings (one was built with --no-collision)"
        elif b.target_height != a.target_height:
            what = "target heights"
        elif not np.array_equal(b.observation.r, a.observation.r):
            what = "TROI radii"
        elif not all(np.array_equal(u, v) for u, v in (
                (a.manipulation.x, b.manipulation.x), (a.manipulation.y, b.manipulation.y),
                (a.observation.x, b.observation.x), (a.observation.y, b.observation.y))):
            what = "grids (build them with the same grid extent)"
        if what is not None:
            raise MapFormatError(f"map 1 and map {n} have different {what}")
    parts_m = [m.manipulation for m in maps]
    fm, qm, sm = _best([p.feasible.astype(bool) for p in parts_m], [p.q for p in parts_m],
                       [p.quality for p in parts_m])
    parts_o = [m.observation for m in maps]
    fo, qo, so = _best([p.feasible.astype(bool) for p in parts_o], [p.q for p in parts_o],
                       [p.quality for p in parts_o])
    extra = copy.deepcopy(a.extra)
    extra["merged"] = [copy.deepcopy(m.extra) for m in maps]
    return replace(
        a, config=copy.deepcopy(a.config), extra=extra,
        manipulation=ManipulationMap(x=a.manipulation.x.copy(), y=a.manipulation.y.copy(),
                                     feasible=fm, q=qm, quality=sm,
                                     moving=a.manipulation.moving),
        observation=ObservationMap(x=a.observation.x.copy(), y=a.observation.y.copy(),
                                   r=a.observation.r.copy(), feasible=fo, q=qo, quality=so,
                                   moving=a.observation.moving))
