"""What the passes of one build share (:class:`_Build`): the robot, the config, the grid,
the forward samples, the solvers, the layers as they stand; and an open layer
(:class:`_Open`): the flood that works on it and how it grows, closes and mirrors."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reachmap.builder._config import BuildConfig
from reachmap.builder._flood import _Flood, _FreeCache, _mirror_fill
from reachmap.builder._layer_solvers import Solver, _Solvers
from reachmap.builder._layers import _Layer
from reachmap.builder._sampling import _Samples
from reachmap.builder._seeds import _SampleSeeds
from reachmap.model.kinematics import REVOLUTE
from reachmap.model.robot import RobotModel

MANIP, OBS = "manipulation", "observation"
"""The two maps: R_m (one layer, k = 0) and R_o (one layer per TROI radius)."""


@dataclass
class _Open:
    """A layer being worked on by a pass: its flood, and how that flood closes (the
    forward layers with their closure solver and restart pool, later passes with the
    flood's own solver and no restarts) and mirrors (``mirror_solver`` None: its own)."""

    flood: _Flood
    close_with: tuple[Solver | None, np.ndarray]
    mirror_solver: Solver | None = None
    on_cells: Callable[[int], None] | None = None

    def count(self) -> int:
        """Feasible cells of the layer."""
        return int(self.flood.layer.feasible.sum())

    def grow(self) -> None:
        """Grow the layer from its feasible cells until no frontier cell becomes feasible."""
        self.flood.run(self.on_cells)

    def close(self) -> None:
        """The closure: every border cell hit again, the layer grown again, repeated."""
        self.flood.close(*self.close_with, progress=self.on_cells)


@dataclass
class _Build:
    """One build (one flood) in progress: everything its passes read, and its layers."""

    robot: RobotModel
    cfg: BuildConfig
    samples: _Samples
    x: np.ndarray  # (nx,) cell centres [m]
    y: np.ndarray  # (ny,)
    signs: np.ndarray | None  # joint signs that mirror a configuration (None: asymmetric)
    jm: np.ndarray | None  # (ny,) mirror column of each column (None: no mirror pass)
    collide: Callable[[np.ndarray], np.ndarray] | None
    report: Callable[[str], None] = lambda info: None  # progress within the current unit
    manip: _Layer | None = None
    obs: list[_Layer | None] = field(default_factory=list)
    scratch: dict[str, Any] = field(default_factory=dict)  # what a pass keeps between layers
    before: dict[str, list[_Layer | None]] = field(default_factory=dict)  # R_o layers at the
    #                                                           start of each stage, by name

    def __post_init__(self) -> None:
        self.radii = self.cfg.grid.radii
        self.shape = (len(self.x), len(self.y))
        self.nq = self.robot.nq
        # each map solves over the joints of its chain, the others held at their stow
        # values (the same robot, and limits, when the camera is on the tool's chain)
        self.robot_m = self.robot.for_map(MANIP)
        self.robot_o = self.robot.for_map(OBS)
        self.lim_m = (self.robot_m.chain.lower, self.robot_m.chain.upper)
        self.lim_o = (self.robot_o.chain.lower, self.robot_o.chain.upper)
        self.solvers = _Solvers(self.robot_m, self.cfg, self.x, self.y,
                                self.samples.lead_m[: self.cfg.manip.closure_restarts],
                                self.robot_o)
        if not self.obs:
            self.obs = [None] * len(self.radii)

    def turn_joint(self) -> int | None:
        """The joint the turn pass turns, an index into the robot's joints: the
        ``turn.joint``-th revolute joint among those R_o solves over (the arm's base for a
        hand camera, the pan joint of a head; None: none, a camera fixed to the body)."""
        names = set(self.robot.map_joints(OBS))
        rev = [k for k, n in enumerate(self.robot.joint_names)
               if n in names and self.robot.chain.jtype[k] == REVOLUTE]
        t = self.cfg.turn.joint
        return rev[t] if 0 <= t < len(rev) else None

    # ----- the layers
    def layer(self, which: str, k: int) -> _Layer:
        """The current layer ``k`` of map ``which`` (MANIP: k = 0)."""
        lay = self.manip if which == MANIP else self.obs[k]
        assert lay is not None, f"{which} layer {k} is not built yet"
        return lay

    def set_layer(self, which: str, k: int, lay: _Layer) -> None:
        if which == MANIP:
            self.manip = lay
        else:
            self.obs[k] = lay

    # ----- opening a layer for a pass
    def open_manip(self) -> _Open:
        """A new, empty R_m layer: frontier cells also seeded with their nearest forward
        samples and random restarts; closed by the thorough solver with the restart pool."""
        c, s, sv = self.cfg, self.samples, self.solvers
        fl = _Flood(self.shape, self.nq, sv.manip, self.collide, c.continuation.max_seeds,
                    _SampleSeeds(s.P, s.Qm, self.x, self.y, c.manip.sample_seeds,
                                 s.restarts_m[: c.manip.restarts]),
                    self.lim_m, c.manip.closure_perturb, c.manip.closure_sigma,
                    c.continuation.collision_retries, distinct=c.continuation.seed_distinct,
                    clear=sv.manip_clear(), clear_seeds=c.manip.clear_seeds)
        return _Open(fl, (sv.manip_strong, sv.pool_m), sv.manip_mirror)

    def open_obs(self, k: int) -> _Open:
        """A new, empty R_o layer k: frontier cells also seeded with their nearest forward
        samples (fewer after the first layer); closed by the closure solver with the
        ``obs.closure_restarts`` leading samples."""
        c, s, sv = self.cfg, self.samples, self.solvers
        o = c.obs
        r = float(self.radii[k])
        extra = (_SampleSeeds(s.G, s.Qo, self.x, self.y, o.sample_seeds,
                              s.restarts_o[: o.restarts]) if k == 0 else
                 _SampleSeeds(s.G, s.Qo, self.x, self.y, o.sample_seeds_next,
                              s.restarts_o[: o.restarts_next]))
        fl = _Flood(self.shape, self.nq, sv.view_frontier(r), self.collide,
                    c.continuation.max_seeds, extra, self.lim_o, o.closure_perturb,
                    o.closure_sigma, c.continuation.collision_retries,
                    **sv.view_retry_options(r, o.closure_iters))
        return _Open(fl, (sv.view_strong(r), s.lead_o[: o.closure_restarts]))

    def open_continuation(self, which: str, k: int) -> _Open:
        """A flood that continues the finished layer k (the passes after the forward ones):
        grown only from new cells, closed with its own solver and no random restarts.
        R_o: the closures' solver and retries; R_m: the closures' solver."""
        c, sv = self.cfg, self.solvers
        if which == MANIP:
            fl = _Flood(self.shape, self.nq, sv.manip_strong, self.collide,
                        c.continuation.max_seeds, limits=self.lim_m,
                        collision_retries=c.continuation.collision_retries,
                        distinct=c.continuation.seed_distinct)
            mirror = sv.manip_mirror
        else:
            r = float(self.radii[k])
            fl = _Flood(self.shape, self.nq, sv.view_continuation(r), self.collide,
                        c.continuation.max_seeds, limits=self.lim_o,
                        collision_retries=c.continuation.collision_retries,
                        **sv.view_retry_options(r, c.obs.view_iters))
            mirror = None
        fl.resume(self.layer(which, k))
        return _Open(fl, (None, np.zeros((0, self.nq))), mirror)

    def mirror(self, w: _Open) -> int:
        """The mirror fill of an open layer (a symmetric arm only): cells whose mirror cell
        is feasible, from the mirrored witness, then grown and closed; returns the cells
        added."""
        if self.jm is None:
            return 0
        return _mirror_fill(w.flood, self.signs, self.jm, self.cfg.continuation.collision_retries,
                            w.close, w.mirror_solver)


def _free_cache(robot: RobotModel, cfg: BuildConfig) -> Callable[[np.ndarray], np.ndarray] | None:
    """The collision check of a build's witnesses (None: collisions ignored)."""
    return _FreeCache(robot.collides) if cfg.collision else None
