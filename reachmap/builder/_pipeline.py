"""The build as a pipeline: :data:`DEFAULT_PIPELINE` (the stages in the order they run),
the driver that runs each stage over its layers (:func:`_run_stage`: checkpoint, open
the layer, its passes, save), and :func:`build_maps`.

To add, remove or reorder a pass, edit the list (or give :func:`build_maps` your own);
``docs/algorithm.md`` says what each pass adds. A build is deterministic for a given
config and pipeline, so an interrupted build resumed from its checkpoints (one per stage
and layer, see :class:`~reachmap.builder._passes.Stage`) makes the same map.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from reachmap import __version__
from reachmap.builder._checkpoints import _Checkpoints
from reachmap.builder._config import BuildConfig
from reachmap.builder._context import MANIP, OBS, _Build, _free_cache
from reachmap.builder._layers import _Layer
from reachmap.builder._passes import (
    Backward,
    Branch,
    Cascade,
    ManipForward,
    Mirror,
    ObsForward,
    Stage,
    Step,
    Turn,
    manip_layer,
    radii_down,
    radii_down_then_up,
    radii_up,
)
from reachmap.builder._sampling import _grid_axes, _sample_forward
from reachmap.builder._warmup import Warmup, start_warmup
from reachmap.builder.progress import ProgressFn, _Reporter
from reachmap.errors import ConfigError
from reachmap.maps import SCHEMA_VERSION, ManipulationMap, ObservationMap, ReachMap
from reachmap.model.clearance import clearance_summary
from reachmap.model.robot import RobotModel
from reachmap.model.symmetry import mirror_index, mirror_signs
from reachmap.runtime import configure

DEFAULT_PIPELINE: tuple[Stage, ...] = (
    Stage("manipulation", MANIP, (ManipForward(), Mirror()), manip_layer, fresh=True,
          cost=(97.0, 0.0)),
    Stage("observation", OBS, (ObsForward(),), radii_up, fresh=True, cost=(47.0, 31.0)),
    Stage("observation_back", OBS, (Backward(),), radii_down, cost=(21.0, 21.0)),
    Stage("observation_last", OBS, (Branch(), Turn(), Mirror()), radii_up, cost=(19.0, 19.0)),
    Stage("observation_cascade", OBS, (Cascade("observation_last"),), radii_down_then_up,
          cost=(3.0, 3.0)),
)
"""The default build, in the order it runs: R_m (forward samples, flood, closure, then
the mirror pass); R_o per radius upwards (forward samples and the previous layer's
witnesses, flood, closure); R_o backward over the radii; the last R_o passes per radius
(another IK branch nearby, the turned branch, the mirror); the cascade of what the last
passes found over the radii.

The stages' ``cost`` (seconds per layer: first, others) are the mean of two default builds
on a 2-core machine (2026-12-21, ``extra["stages"]``), each scaled to the first one's
total: 958.6 s shared with four other jobs (load 11-13) and 258.6 s nearly alone (load
3-6); with them the remaining-time estimate was within 0.75-1.44 of the time really left
from a quarter of the way on, in both (simulated on their per-layer times). Only the
ratios matter."""

SAMPLING_COST = 4.0
"""Estimated seconds of the forward sampling on the default build (progress weight)."""


def _label(b: _Build, stage: Stage, step: Step, passes: Sequence[Any]) -> str:
    """What a person reads while a stage works on a layer: ``R_o r=0.25: backward``."""
    what = "R_m" if stage.map == MANIP else f"R_o r={b.radii[step.k]:.2f}"
    names = ", ".join(p.name for p in passes)
    if step.src is not None:
        names += f" from r={b.radii[step.src]:.2f}"
    return f"{what}: {names}"


def _count(b: _Build, which: str) -> int:
    """Feasible cells of map ``which`` as its layers stand (layers not built: 0)."""
    lays = [b.manip] if which == MANIP else b.obs
    return sum(int(lay.feasible.sum()) for lay in lays if lay is not None)


def _run_stage(b: _Build, stage: Stage, ck: _Checkpoints, rep: _Reporter,
               warm: Warmup | None = None) -> dict[str, Any]:
    """Run one stage on every layer of its order: each layer from its checkpoint if there
    is one, else opened (empty or continued), worked on by each enabled pass in turn and
    checkpointed; then each pass's ``finish``. Returns the stage's statistics. An R_o
    stage first waits for ``warm`` (the R_o kernels compiling in a second process)."""
    b.before[stage.name] = list(b.obs)
    passes = [p for p in stage.passes if p.enabled(b)]
    stats: dict[str, Any] = {"stage": stage.name, "passes": [p.name for p in passes],
                             "seconds": 0.0, "seconds_layers": [], "gained": 0,
                             "gained_by_pass": {p.name: 0 for p in passes}}
    if not passes:
        return stats
    t0 = time.perf_counter()
    n0 = _count(b, stage.map)
    for p in passes:
        p.prepare(b)
    for step in stage.order(b):
        t_step = time.perf_counter()
        label = _label(b, stage, step, passes)
        before = None if stage.fresh else b.layer(stage.map, step.k)

        def compute(step: Step = step, label: str = label) -> _Layer:
            if warm is not None and stage.map == OBS and warm.running:
                rep.note(label, "waiting for the R_o kernels to compile")
                warm.wait()
            t = time.perf_counter()
            if not stage.fresh:
                w = b.open_continuation(stage.map, step.k)
            elif stage.map == MANIP:
                w = b.open_manip()
            else:
                w = b.open_obs(step.k)
            w.on_cells = lambda n: rep.note(label, f"{n} cells")
            for p in passes:
                n = w.count()
                p.apply(b, w, step)
                stats["gained_by_pass"][p.name] += w.count() - n
            lay = w.flood.layer
            lay.seconds += time.perf_counter() - t
            return lay

        rep.note(label, "started")
        lay = ck.layer(stage.checkpoint(step), compute)
        if before is not None:
            for p in passes:
                p.finish(b, step, before, lay)
        b.set_layer(stage.map, step.k, lay)
        stats["seconds_layers"].append(time.perf_counter() - t_step)
        rep.done(label, f"{int(lay.feasible.sum())} feasible cells")
    stats["seconds"] = time.perf_counter() - t0
    stats["gained"] = _count(b, stage.map) - n0
    return stats


REFERENCE_SECONDS = 143.0
"""Wall time [s] of the default build with every kernel cached, on a 2-core machine nearly
alone (2026-12-21): converts compile seconds into the units of the stages' ``cost``."""

REFERENCE_CELLS = 464 * 469
"""Cells of a layer of the default build (its grid: 464 x 469)."""


def _stage_steps(b: _Build, pipeline: Sequence[Stage],
                 compile_s: dict[str, float] | None = None) -> list[float]:
    """The progress weights of a build: the sampling, then every layer of every enabled
    stage, in the order they run. ``compile_s``: seconds that numba will spend compiling
    the kernel families before the sampling, the first R_m layer and the first R_o layer
    (:meth:`Warmup.compile_seconds`), added to those weights in the stages' units (scaled
    by the grid: a coarser grid has less work per layer, the same compile time)."""
    c = compile_s or {}
    per_s = sum(s.cost[0] + s.cost[1] * 10 for s in DEFAULT_PIPELINE) / REFERENCE_SECONDS
    scale = per_s * REFERENCE_CELLS / max(1, b.shape[0] * b.shape[1])
    w = [SAMPLING_COST + scale * c.get("sampling", 0.0)]
    first = {MANIP: "manipulation", OBS: "observation"}
    for stage in pipeline:
        if stage.enabled(b):
            n = len(stage.order(b))
            w += [stage.cost[0 if j == 0 else 1] for j in range(n)]
            family = first.pop(stage.map, None)
            if family is not None and n > 0:
                w[-n] += scale * c.get(family, 0.0)
    return w


def _check_pipeline(pipeline: Sequence[Stage]) -> None:
    names = [s.name for s in pipeline]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"pipeline: stage names must be unique (their checkpoints' names), "
                          f"got {', '.join(dup)} more than once")
    if not any(s.map == MANIP and s.fresh for s in pipeline) or not any(
            s.map == OBS and s.fresh for s in pipeline):
        raise ConfigError("pipeline: needs a forward (fresh) stage for each map")


def build_maps(robot: RobotModel, urdf_text: str, toml_text: str, robot_sha256: str,
               cfg: BuildConfig | None = None, progress: ProgressFn | None = None,
               checkpoint_dir: str | os.PathLike | None = None,
               pipeline: Sequence[Stage] = DEFAULT_PIPELINE) -> ReachMap:
    """Build both maps of ``robot``.

    With ``cfg.floods`` = n > 1, n independent builds (seeds ``cfg.seed`` ... ``cfg.seed +
    n - 1``, every one on the grid that the first one's forward samples fix) are merged
    cell by cell (:func:`reachmap.builder.merge_maps`); the first is the build that
    ``floods`` = 1 makes.

    Args:
        robot: the robot model.
        urdf_text, toml_text, robot_sha256: the robot's source texts and their hash, stored
            in the map so that it alone suffices to re-check every witness.
        cfg: build parameters (default ``BuildConfig()``).
        progress: called as ``progress(stage, done, total, info)``: ``stage`` says which
            layer and passes, ``done`` of ``total`` work units (the estimated cost of the
            sampling and of every layer of every stage, all floods) are finished;
            ``done`` = ``total`` only once the map is complete. Calls with an unchanged
            ``done`` report progress within a layer.
        checkpoint_dir: folder for per-layer checkpoints; a build restarted with the same
            folder, robot, config and pipeline resumes where it stopped (flood f > 0 in
            its sub-folder ``flood_f``).
        pipeline: the stages, in the order they run.

    Raises:
        ConfigError: a pipeline with two stages of one name, or without a forward stage
            for each map.
    """
    configure()
    cfg = BuildConfig() if cfg is None else cfg
    _check_pipeline(pipeline)
    rep = _Reporter(progress)
    warm = start_warmup()  # a second process compiles the R_o kernels if none are cached
    try:
        return _build_floods(robot, urdf_text, toml_text, robot_sha256, cfg, rep,
                             checkpoint_dir, pipeline, warm)
    finally:
        warm.stop()


def flood_config(cfg: BuildConfig, flood: int, extent0: Sequence[float] | None
                 ) -> BuildConfig:
    """The config of flood ``flood`` of a ``cfg.floods`` build: seed ``cfg.seed + flood``,
    one flood; after the first, on the first flood's grid ``extent0`` = (x0, x1, y0, y1)
    [m] of its cell centres, moved a quarter cell inwards (``_grid_axis`` rounds them
    outwards to the same centres)."""
    sub = replace(cfg, floods=1, seed=cfg.seed + flood)
    if flood > 0:
        assert extent0 is not None
        x0, x1, y0, y1 = extent0
        e = 0.25 * cfg.grid.resolution
        sub = replace(sub, grid=replace(cfg.grid, extent=(x0 + e, x1 - e, y0 + e, y1 - e)))
    return sub


def _build_floods(robot: RobotModel, urdf_text: str, toml_text: str, robot_sha256: str,
                  cfg: BuildConfig, rep: _Reporter, checkpoint_dir: str | os.PathLike | None,
                  pipeline: Sequence[Stage], warm: Warmup) -> ReachMap:
    """:func:`build_maps` after its checks: one flood, or ``cfg.floods`` merged."""
    if cfg.floods == 1:
        m = _build_one(robot, urdf_text, toml_text, robot_sha256, cfg, rep, checkpoint_dir,
                       pipeline, warm)
        rep.finish("maps", "done")
        return m
    from reachmap.builder.merge import merge_maps

    t0 = time.perf_counter()
    n = cfg.floods
    rep.floods = n
    parts: list[ReachMap] = []
    for f in range(n):
        sub = flood_config(cfg, f, parts[0].extra["extent"] if f > 0 else None)
        rep.flood = f
        ck = None
        if checkpoint_dir is not None:
            ck = Path(checkpoint_dir) if f == 0 else Path(checkpoint_dir) / f"flood_{f}"
        parts.append(_build_one(robot, urdf_text, toml_text, robot_sha256, sub, rep, ck,
                                pipeline, warm))
    m = merge_maps(parts)
    m.config["build"] = cfg.to_dict()
    m.extra["seconds_total"] = time.perf_counter() - t0
    m.extra["flood_seeds"] = [cfg.seed + f for f in range(n)]
    rep.finish("maps", f"{n} floods merged")
    return m


@dataclass
class MapPart:
    """One map's share of a build: R_m, or R_o over every radius, with the grid and the
    statistics its stages recorded. What a worker sends back (arrays, numbers, a dict of
    statistics): :func:`build_part` makes one, :func:`assemble_parts` joins two into a
    :class:`~reachmap.maps.ReachMap`, exactly as :func:`build_maps` would have.

    Attributes:
        which: ``"manipulation"`` or ``"observation"``.
        x, y: cell centres [m], (nx,), (ny,).
        signs: joint signs that mirror a configuration (nq,), or None (asymmetric arm).
        forward_samples: collision-free forward samples of the build.
        layers: the map's layers: one for R_m, one per TROI radius for R_o.
        stages: per stage of this map, in pipeline order, its statistics.
        seconds: wall time of the part [s] (sampling included).
    """

    which: str
    x: np.ndarray
    y: np.ndarray
    signs: np.ndarray | None
    forward_samples: int
    layers: list[_Layer]
    stages: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0


def _prepare(robot: RobotModel, cfg: BuildConfig, pipeline: Sequence[Stage]
             ) -> tuple[_Build, dict[str, Any]]:
    """The forward sampling and the grid of a build: its shared state, and the meta record
    that names its checkpoints (the same for a whole build and for each of its parts)."""
    samples = _sample_forward(robot, cfg)
    # left-right symmetry of the arm: the signs that mirror a configuration (None: none)
    # (a symmetric arm gets a grid symmetric about y = 0, with or without the mirror pass)
    signs = mirror_signs(robot.chain, [(robot.tool, robot.tool_axis), (robot.camera, None)])
    x, y = _grid_axes(robot, cfg, samples, signs is not None)
    jm = mirror_index(y) if signs is not None and cfg.mirror else None
    b = _Build(robot, cfg, samples, x, y, signs, jm, _free_cache(robot, cfg))
    meta = {"robot_sha256": "", "build": cfg.to_dict(), "x0": float(x[0]),
            "y0": float(y[0]), "shape": list(b.shape), "reachmap_version": __version__,
            "pipeline": [s.describe() for s in pipeline]}
    if robot.target_height != 0.0:  # (absent at h = 0: old checkpoints stay valid)
        meta["target_height"] = robot.target_height
    return b, meta


def _part(b: _Build, which: str, stages: list[dict[str, Any]], seconds: float) -> MapPart:
    lays = [b.layer(MANIP, 0)] if which == MANIP else [b.layer(OBS, k)
                                                        for k in range(len(b.radii))]
    return MapPart(which, b.x, b.y, b.signs, b.samples.n_free, lays, stages, seconds)


def _build_one(robot: RobotModel, urdf_text: str, toml_text: str, robot_sha256: str,
               cfg: BuildConfig, rep: _Reporter, checkpoint_dir: str | os.PathLike | None,
               pipeline: Sequence[Stage], warm: Warmup | None = None) -> ReachMap:
    """One build (one flood) of both maps: :func:`build_maps` with ``cfg.floods`` = 1."""
    t_start = time.perf_counter()
    b, meta = _prepare(robot, cfg, pipeline)
    meta["robot_sha256"] = robot_sha256
    ck = _Checkpoints(checkpoint_dir, meta, b.shape, b.nq)
    rep.start(_stage_steps(b, pipeline, None if warm is None else warm.compile_seconds()))
    rep.done("forward sampling", f"{b.samples.n_free} collision-free samples")
    stages = [_run_stage(b, stage, ck, rep, warm) for stage in pipeline]
    seconds = time.perf_counter() - t_start
    parts = {w: _part(b, w, [st for st, s in zip(stages, pipeline, strict=True) if s.map == w],
                      seconds) for w in (MANIP, OBS)}
    return assemble_parts(robot, urdf_text, toml_text, robot_sha256, cfg, parts, pipeline,
                          seconds)


def build_part(robot: RobotModel, robot_sha256: str, cfg: BuildConfig, which: str, *,
               progress: ProgressFn | None = None,
               checkpoint_dir: str | os.PathLike | None = None,
               pipeline: Sequence[Stage] = DEFAULT_PIPELINE) -> MapPart:
    """Build one map of ``robot`` (one flood: ``cfg.floods`` is ignored): the forward
    sampling and the grid, then only the stages of ``pipeline`` that work on map
    ``which``. The stages of R_m and R_o share nothing but the sampling and the grid (each
    recomputes them: the same, the build being deterministic), so the two parts of a
    build run anywhere, in any order, and :func:`assemble_parts` makes of them the map
    that :func:`build_maps` makes. Checkpoints are those of :func:`build_maps` (the same
    names and meta record): a part resumes from a whole build's folder and vice versa.

    Args:
        robot: the robot model (built at the target height of the map).
        robot_sha256: the hash of its texts (names the checkpoints' build).
        cfg: build parameters.
        which: ``"manipulation"`` or ``"observation"``.
        progress, checkpoint_dir, pipeline: as for :func:`build_maps`.

    Raises:
        ConfigError: ``which`` is neither map, or the pipeline is malformed.
    """
    if which not in (MANIP, OBS):
        raise ConfigError(f"which: must be {MANIP!r} or {OBS!r}, got {which!r}")
    configure()
    _check_pipeline(pipeline)
    t_start = time.perf_counter()
    rep = _Reporter(progress)
    b, meta = _prepare(robot, replace(cfg, floods=1), pipeline)
    meta["robot_sha256"] = robot_sha256
    ck = _Checkpoints(checkpoint_dir, meta, b.shape, b.nq)
    mine = [s for s in pipeline if s.map == which]
    rep.start(_stage_steps(b, mine))
    rep.done("forward sampling", f"{b.samples.n_free} collision-free samples")
    stages = [_run_stage(b, stage, ck, rep) for stage in mine]
    rep.finish(which, "done")
    return _part(b, which, stages, time.perf_counter() - t_start)


CLEARANCE_SAMPLES = 2000
"""Witnesses per map whose clearance the build measures (``extra["clearance"]``)."""

def _clearance_sample(robot: RobotModel, W: np.ndarray, seed: int) -> dict[str, Any]:
    """The clearance distribution (:func:`reachmap.model.clearance.clearance_summary`) of
    up to :data:`CLEARANCE_SAMPLES` witnesses W (n, nq) drawn at random (``seed``), and
    how many were drawn. Not measured (``n`` 0, ``"skipped"`` says why) when the collision
    model has meshes: their distance queries take up to a second per witness, and
    ``reachmap validate`` measures them on convex hulls first."""
    if robot.has_meshes():
        return {**clearance_summary([]), "drawn": 0, "of": int(len(W)),
                "skipped": "mesh collision geometry: `reachmap validate` measures it"}
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(W), size=min(len(W), CLEARANCE_SAMPLES), replace=False)
    d = robot.clearance(W[np.sort(idx)])
    return {**clearance_summary(d), "drawn": int(len(idx)), "of": int(len(W))}


def _moving(robot: RobotModel, which: str) -> np.ndarray:
    """bool (nq,): the joints map ``which`` solves over (:meth:`RobotModel.map_joints`)."""
    names = set(robot.map_joints(which))
    return np.array([n in names for n in robot.joint_names], dtype=bool)


def assemble_parts(robot: RobotModel, urdf_text: str, toml_text: str, robot_sha256: str,
                   cfg: BuildConfig, parts: dict[str, MapPart], pipeline: Sequence[Stage],
                   seconds: float) -> ReachMap:
    """The map record of a finished build from its two parts (:func:`build_part`, or the
    parts of one :func:`build_maps` flood): its config and statistics.

    Args:
        robot: the robot model the parts were built with (its target height is the map's).
        urdf_text, toml_text, robot_sha256: the robot's texts and their hash (stored).
        cfg: the build parameters of the parts.
        parts: ``{"manipulation": part, "observation": part}`` on one grid.
        pipeline: the stages that made them.
        seconds: the build's wall time [s] (recorded as ``extra["seconds_total"]``).

    Raises:
        MapFormatError: parts missing, or built on different grids.
    """
    from reachmap.errors import MapFormatError

    if set(parts) != {MANIP, OBS}:
        raise MapFormatError(f"a map needs parts {MANIP!r} and {OBS!r}, got {sorted(parts)}")
    pm, po = parts[MANIP], parts[OBS]
    if not (np.array_equal(pm.x, po.x) and np.array_equal(pm.y, po.y)):
        raise MapFormatError("the R_m and R_o parts were built on different grids")
    x, y = pm.x, pm.y
    radii = cfg.grid.radii
    lay_m = pm.layers[0]
    layers_o = po.layers
    names = [s.name for s in pipeline]
    stages = sorted(pm.stages + po.stages, key=lambda st: names.index(st["stage"]))

    def finish(lay: _Layer) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        qual = np.where(lay.feasible, lay.quality, np.nan)
        return lay.feasible.copy(), lay.q.copy(), qual

    fm, qm, qualm = finish(lay_m)
    fo = np.stack([finish(lay)[0] for lay in layers_o])
    qo = np.stack([finish(lay)[1] for lay in layers_o])
    qualo = np.stack([finish(lay)[2] for lay in layers_o])
    border = bool(fm[[0, -1], :].any() or fm[:, [0, -1]].any() or fo[:, [0, -1], :].any()
                  or fo[:, :, [0, -1]].any())
    config = robot.config.to_dict()
    config["grid"] = cfg.grid.to_dict()
    config["build"] = cfg.to_dict()
    config["collision_model"] = {
        "pairs": len(robot.geom.collisionPairs) if cfg.collision else 0,
        "ground_slab": True, "gjk_warm_start": False, "contacts": True,
        "excluded_in_contact_at_reference": [list(p) for p in robot.excluded_pairs],
        "occlusion_boxes": list(robot.body_boxes.names),
    }
    cascade = next(({"seconds": s["seconds"], "gained": s["gained"]} for s in stages
                    if s["stage"] == "observation_cascade"), {"seconds": 0.0, "gained": 0})
    extra = {
        "seconds_total": seconds,
        "seconds_manipulation": lay_m.seconds,
        "seconds_observation": [lay.seconds for lay in layers_o],
        "seconds_closure_manipulation": lay_m.seconds_closure,
        "seconds_closure_observation": [lay.seconds_closure for lay in layers_o],
        "solves_manipulation": lay_m.solves,
        "solves_observation": [lay.solves for lay in layers_o],
        "forward_samples": pm.forward_samples,
        "cascade_observation": cascade,  # time [s] and R_o cells the cascade added
        "pipeline": [s.describe() for s in pipeline],
        "stages": stages,  # per stage: time [s] (and per layer), cells added (per pass)
        "mirror_signs": None if pm.signs is None else [int(v) for v in pm.signs],
        "feasible_touches_grid_border": border,
        "extent": [float(x[0]), float(x[-1]), float(y[0]), float(y[-1])],
        "quality_definition": {
            "manipulation": "min(joint-limit margin, distance-band margin, 1 - angle/tol)",
            "observation": "min(joint-limit margin, coverage margin / r, (ratio-delta)/delta)",
        },
        "clearance": {"manipulation": _clearance_sample(robot, qm[fm], cfg.seed),
                      "observation": _clearance_sample(robot, qo[fo], cfg.seed + 1),
                      "method": f"coal signed distance, least over the collision pairs, of "
                                f"up to {CLEARANCE_SAMPLES} random witnesses per map [m]"},
    }
    return ReachMap(
        robot=robot.config.name, robot_sha256=robot_sha256, urdf_text=urdf_text,
        toml_text=toml_text, config=config, joint_names=robot.joint_names,
        manipulation=ManipulationMap(x=x.copy(), y=y.copy(), feasible=fm, q=qm, quality=qualm,
                                     moving=_moving(robot, MANIP)),
        observation=ObservationMap(x=x.copy(), y=y.copy(), r=radii.copy(), feasible=fo,
                                   q=qo, quality=qualo, moving=_moving(robot, OBS)),
        collision_checked=cfg.collision,
        created_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        reachmap_version=__version__, schema_version=SCHEMA_VERSION, extra=extra,
        target_height=robot.target_height,
    )
