"""How a map is built: :class:`BuildConfig`, one frozen record per stage of the pipeline.

Names say which map a field concerns by the record it sits in (``manip``: R_m, the
manipulation map; ``obs``: R_o, the observation map; ``backward``, ``branch``, ``turn``,
``cascade``: the R_o passes of those names); no suffix is a map tag. Units: lengths in
metres, angles in radians, counts are counts. A map stores ``BuildConfig.to_dict()`` in
its ``config_json`` under ``build``; :meth:`BuildConfig.from_dict` reads that back, from
this nested layout or from the flat one of maps built before 2026-12-21 (``OLD_NAMES``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from reachmap.config import GridConfig
from reachmap.errors import ConfigError


def _check_value(v: Any, name: str, d: Any) -> None:
    """Check the value ``v`` of the field ``name`` against the type of its default ``d``:
    flags bool, counts and indices integers >= 0, lengths, angles and fractions finite
    numbers >= 0, tuples of fractions in [0, 1) of the default's length.

    Raises:
        ConfigError: ``"build: <name> must ..."``.
    """
    if isinstance(d, bool):
        if not isinstance(v, (bool, np.bool_)):
            raise ConfigError(f"build: {name} must be true or false, got {v!r}")
    elif isinstance(d, int):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ConfigError(f"build: {name} must be an integer >= 0, got {v!r}")
    elif isinstance(d, float):
        if (isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number))
                or not math.isfinite(v) or v < 0):
            raise ConfigError(f"build: {name} must be a finite number >= 0, got {v!r}")
    elif isinstance(d, tuple):
        ok = isinstance(v, (tuple, list)) and len(v) == len(d) and all(
            isinstance(t, (int, float)) and not isinstance(t, bool) and 0 <= t < 1 for t in v)
        if not ok:
            raise ConfigError(f"build: {name} must be {len(d)} fractions in [0, 1), got {v!r}")


def _check_fields(rec: Any, where: str) -> None:
    """Check every field of the dataclass ``rec`` that has a plain default
    (:func:`_check_value`; fields with a default factory, the records, are skipped)."""
    for f in fields(rec):
        _check_value(getattr(rec, f.name), f"{where}{f.name}", f.default)


class _Checked:
    """A record that checks its fields on construction (see :func:`_check_fields`)."""

    _where = ""

    def __post_init__(self) -> None:
        _check_fields(self, self._where)

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON values (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


@dataclass(frozen=True)
class ContinuationConfig(_Checked):
    """The continuation (flood fill) of every layer of both maps."""

    _where = "continuation."
    max_seeds: int = 8
    """Distinct neighbour witnesses tried per frontier cell."""
    seed_distinct: float = 0.02
    """Seeds closer than this [rad] (max over joints) count once."""
    collision_retries: int = 2
    """Closures and later passes: rounds from perturbed copies of colliding solutions."""


@dataclass(frozen=True)
class ManipConfig(_Checked):
    """R_m (the manipulation map, EPMC): its forward layer, closure and mirror pass."""

    _where = "manip."
    sample_seeds: int = 16
    """Nearest forward samples also tried per frontier cell."""
    restarts: int = 16
    """Random restarts tried on every frontier cell."""
    roll_variants: int = 12
    """Tool-roll angles tried for each EPMC solution."""
    pointat_iters: int = 60
    """Levenberg-Marquardt iterations of the EPMC solver."""
    cone: bool = True
    """Frontier: solve with the aim direction free inside the pointing cone instead of at
    the MPOI."""
    cone_margins: tuple[float, float] = (0.25, 0.02)
    """Cone solves are done twice: once keeping these fractions of the band's and cone's
    half-widths and of the joints' half-ranges free (in the closures only from the local
    seeds), once in the full bounds."""
    closure_restarts: int = 128
    """Closure: restarts (the leading collision-free samples) on every border cell."""
    closure_iters: int = 150
    """Closure: LM iterations."""
    closure_stop: float = 0.1
    """Closure: also stop each solve from a local seed at the first iterate of this EPMC
    quality (0: off)."""
    closure_perturb: int = 16
    """Closure: perturbed copies of the best neighbour witness."""
    closure_sigma: float = 0.4
    """Their standard deviation [rad] (escapes collisions)."""
    closure_cone: bool = True
    """Closure: solve in the pointing cone instead of aiming at the MPOI and 8 points
    beside it."""
    clear_iters: int = 0
    """Closures: a cell whose every EPMC solution collides is solved again by this many
    max-min steps with the arm's clearance from the body as one more margin (0: off)."""
    clear_seeds: int = 4
    """... from its best this many colliding solutions."""


@dataclass(frozen=True)
class ObsConfig(_Checked):
    """R_o (the observation map, NSV): its forward layers (one per TROI radius) and their
    closures; the solver settings also serve the later R_o passes."""

    _where = "obs."
    sample_seeds: int = 16
    """Nearest forward samples also tried per frontier cell (first layer)."""
    sample_seeds_next: int = 4
    """... in the layers after the first."""
    restarts: int = 8
    """Random restarts tried on every frontier cell (first layer)."""
    restarts_next: int = 0
    """... in the layers after the first."""
    view_iters: int = 10
    """Ascent iterations of the NSV solver."""
    view_good: float = 0.05
    """Stop the NSV ascent at this quality."""
    view_refine_iters: int = 30
    """Max-min refinement steps after a failed NSV ascent."""
    view_refine_seeds: int = 2
    """... for the first this many seeds of a frontier cell."""
    occlusion_ring: int = 128
    """Body-occlusion test: samples on the TROI boundary circle."""
    closure_restarts: int = 0
    """Closure: restarts on every border cell."""
    closure_iters: int = 0
    """Closure: soft-min ascent iterations."""
    closure_refine: int = 30
    """Closure: max-min refinement steps."""
    closure_refine_seeds: int = 6
    """... from the first this many seeds of a border cell."""
    closure_occlusion_seeds: int = 6
    """... of which this many hidden views are refined with the body's clearance of the
    view rays as a margin."""
    closure_perturb: int = 0
    """Closure: perturbed copies of the best neighbour witness."""
    closure_sigma: float = 0.15
    """Their standard deviation [rad]."""
    collision_early: bool = False
    """Before the collision retries, a cell whose every valid view collides is solved again
    from the same seeds, stopping at the first valid view."""
    miss_points: int = 1
    """Closures: a border cell left without any valid view is solved again from perturbed
    copies of this many of its best end points (0: off) ..."""
    miss_window: float = 0.02
    """... those whose least normalised NSV margin is in [-this, 0)."""
    miss_copies: int = 8
    """... this many copies of each (standard deviation 0.15 rad)."""
    clear_iters: int = 30
    """Closures: a border cell whose every valid view collides is first solved again from
    its best ``clear_seeds`` views by this many max-min steps with the arm's clearance from
    the body as one more margin (0: off)."""
    clear_seeds: int = 4


@dataclass(frozen=True)
class BackwardConfig(_Checked):
    """The R_o backward pass: border cells retried from the adjacent radii's witnesses."""

    _where = "backward."
    enabled: bool = True
    seeds: int = 4
    """At most this many distinct witnesses of the adjacent layers per cell (the cascade's
    too)."""
    close: bool = True
    """Close the layer again after it grew."""
    same_layer: int = 0
    """... and from this many distinct witnesses of the layer itself."""
    occlusion_seeds: int = 6
    """Hidden views refined per cell by the solver of these retries (the cascade's too)."""


@dataclass(frozen=True)
class BranchConfig(_Checked):
    """The R_o branch pass: border cells solved from witnesses of another IK branch."""

    _where = "branch."
    seeds: int = 0
    """Witnesses of the layer within ``window`` cells that differ by > ``min_rad`` from
    all the cell's neighbours' witnesses (0: the pass is off)."""
    window: int = 5
    """[cells], max norm."""
    min_rad: float = 1.0
    """Two witnesses are of another branch when they differ by more than this [rad] in
    some joint (the turn pass and the cascade use it too)."""


@dataclass(frozen=True)
class TurnConfig(_Checked):
    """The R_o turn pass: neighbours' witnesses moved to the branch where ``joint`` is
    turned around, by offsets learnt from the layers' own branch switches."""

    _where = "turn."
    offsets: int = 2
    """Learnt offsets used (0: the pass is off)."""
    seeds: int = 2
    """... applied to this many distinct neighbour witnesses, both ways."""
    joint: int = 0
    """Which joint: the ``joint``-th revolute joint among those R_o solves over (0: a hand
    camera's arm base, a head's pan joint)."""
    min_rad: float = 2.0
    """A branch switch turns ``joint`` by more than this [rad]."""


@dataclass(frozen=True)
class CascadeConfig(_Checked):
    """The R_o cascade: witnesses the last passes added seed the adjacent radii again."""

    _where = "cascade."
    enabled: bool = True
    window: int = 4
    """Border cells within this many cells (max norm) of a new witness are solved from the
    nearest distinct ones [cells]."""


_RECORDS: dict[str, type] = {
    "continuation": ContinuationConfig, "manip": ManipConfig, "obs": ObsConfig,
    "backward": BackwardConfig, "branch": BranchConfig, "turn": TurnConfig,
    "cascade": CascadeConfig,
}

OLD_NAMES: dict[str, tuple[tuple[str, str], ...]] = {
    "max_seeds": (("continuation", "max_seeds"),),
    "seed_distinct": (("continuation", "seed_distinct"),),
    "collision_retries": (("continuation", "collision_retries"),),
    "sample_seeds": (("manip", "sample_seeds"), ("obs", "sample_seeds")),
    "restarts_m": (("manip", "restarts"),),
    "roll_variants": (("manip", "roll_variants"),),
    "pointat_iters": (("manip", "pointat_iters"),),
    "cone_m": (("manip", "cone"),),
    "cone_margins_m": (("manip", "cone_margins"),),
    "closure_restarts_m": (("manip", "closure_restarts"),),
    "closure_iters_m": (("manip", "closure_iters"),),
    "closure_stop_m": (("manip", "closure_stop"),),
    "closure_perturb_m": (("manip", "closure_perturb"),),
    "closure_sigma_m": (("manip", "closure_sigma"),),
    "closure_cone_m": (("manip", "closure_cone"),),
    "clear_iters_m": (("manip", "clear_iters"),),
    "clear_seeds_m": (("manip", "clear_seeds"),),
    "sample_seeds_next_o": (("obs", "sample_seeds_next"),),
    "restarts_o": (("obs", "restarts"),),
    "restarts_next_o": (("obs", "restarts_next"),),
    "view_iters": (("obs", "view_iters"),),
    "view_good": (("obs", "view_good"),),
    "view_refine_iters": (("obs", "view_refine_iters"),),
    "view_refine_seeds": (("obs", "view_refine_seeds"),),
    "occlusion_ring": (("obs", "occlusion_ring"),),
    "closure_restarts_o": (("obs", "closure_restarts"),),
    "closure_iters_o": (("obs", "closure_iters"),),
    "closure_refine_o": (("obs", "closure_refine"),),
    "closure_refine_seeds_o": (("obs", "closure_refine_seeds"),),
    "closure_occlusion_seeds_o": (("obs", "closure_occlusion_seeds"),),
    "closure_perturb_o": (("obs", "closure_perturb"),),
    "closure_sigma_o": (("obs", "closure_sigma"),),
    "collision_early_o": (("obs", "collision_early"),),
    "miss_points_o": (("obs", "miss_points"),),
    "miss_window_o": (("obs", "miss_window"),),
    "miss_copies_o": (("obs", "miss_copies"),),
    "clear_iters_o": (("obs", "clear_iters"),),
    "clear_seeds_o": (("obs", "clear_seeds"),),
    "backward_pass": (("backward", "enabled"),),
    "cross_layer_seeds": (("backward", "seeds"),),
    "backward_close": (("backward", "close"),),
    "backward_same_layer": (("backward", "same_layer"),),
    "backward_occlusion_seeds_o": (("backward", "occlusion_seeds"),),
    "branch_seeds_o": (("branch", "seeds"),),
    "branch_window": (("branch", "window"),),
    "branch_min_rad": (("branch", "min_rad"),),
    "turn_offsets": (("turn", "offsets"),),
    "turn_seeds": (("turn", "seeds"),),
    "turn_joint": (("turn", "joint"),),
    "turn_min_rad": (("turn", "min_rad"),),
    "cascade_o": (("cascade", "enabled"),),
    "cascade_window": (("cascade", "window"),),
    "margin": (("", "grid_margin"),),
}
"""The flat field names of maps built before 2026-12-21 -> (record, field) in the nested
layout (record "": a top-level field). ``grid``, ``collision``, ``seed``, ``n_samples``,
``mirror`` and ``floods`` kept their names."""


@dataclass(frozen=True)
class BuildConfig:
    """How a map is built (stored in the map's ``config_json`` under ``build``).

    The top-level fields say what is built; the nested records how each stage of the
    pipeline (:data:`reachmap.builder.DEFAULT_PIPELINE`) does it.
    """

    grid: GridConfig = field(default_factory=GridConfig)
    collision: bool = True
    """Reject witnesses in collision (coal)."""
    seed: int = 0
    """Random seed of the forward samples."""
    n_samples: int = 200_000
    """Forward samples (before collision filtering)."""
    floods: int = 1
    """Independent builds (flood f from seed + f, on the grid of the first) merged cell by
    cell (:func:`reachmap.builder.merge_maps`); the build takes floods times as long."""
    mirror: bool = True
    """Arm symmetric about B's x-z plane (checked by FK): the mirror passes of both maps
    solve every cell whose mirror cell is feasible from the mirrored witness."""
    grid_margin: float = 0.15
    """Grid margin around the sampled reach [m] (when ``grid.extent`` is None)."""
    continuation: ContinuationConfig = field(default_factory=ContinuationConfig)
    manip: ManipConfig = field(default_factory=ManipConfig)
    obs: ObsConfig = field(default_factory=ObsConfig)
    backward: BackwardConfig = field(default_factory=BackwardConfig)
    branch: BranchConfig = field(default_factory=BranchConfig)
    turn: TurnConfig = field(default_factory=TurnConfig)
    cascade: CascadeConfig = field(default_factory=CascadeConfig)

    def __post_init__(self) -> None:
        """Check every field (:func:`_check_value`; ``n_samples`` and ``floods``
        >= 1, each nested record of its type).

        Raises:
            ConfigError: naming the field and what it must be.
        """
        if not isinstance(self.grid, GridConfig):
            raise ConfigError(f"build: grid must be a GridConfig, got {type(self.grid).__name__}")
        for name, cls in _RECORDS.items():
            v = getattr(self, name)
            if not isinstance(v, cls):
                raise ConfigError(f"build: {name} must be a {cls.__name__}, "
                                  f"got {type(v).__name__}")
        _check_fields(self, "")
        if self.n_samples < 1:
            raise ConfigError(f"build: n_samples must be >= 1, got {self.n_samples}")
        if self.floods < 1:
            raise ConfigError(f"build: floods must be >= 1, got {self.floods}")

    def to_dict(self) -> dict[str, Any]:
        """The parameters as JSON values, nested by record (tuples as lists, so that a dict
        read back from JSON compares equal, as the checkpoints' resume test does)."""
        d: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)}
        d["grid"] = self.grid.to_dict()
        for name in _RECORDS:
            d[name] = getattr(self, name).to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BuildConfig:
        """The config a map's ``config_json["build"]`` describes: the nested layout of
        :meth:`to_dict`, or the flat one of maps built before 2026-12-21 (:data:`OLD_NAMES`;
        both may not be mixed). Missing fields take their defaults.

        Raises:
            ConfigError: an unknown or misplaced field (named), or a bad value.
        """
        if not isinstance(d, dict):
            raise ConfigError(f"build: must be a JSON object, got {type(d).__name__}")
        d = dict(d)
        top = {f.name for f in fields(cls)} - set(_RECORDS)
        nested: dict[str, dict[str, Any]] = {name: {} for name in _RECORDS}
        flat: dict[str, Any] = {}
        old = [k for k in d if k in OLD_NAMES]
        if old and any(k in _RECORDS for k in d):
            raise ConfigError(f"build: mixes the flat field names of maps built before "
                              f"2026-12-21 ({', '.join(sorted(old))}) with nested records")
        for k, v in d.items():
            if k in _RECORDS:
                if not isinstance(v, dict):
                    raise ConfigError(f"build: {k} must be a JSON object, got {v!r}")
                known = {f.name for f in fields(_RECORDS[k])}
                bad = sorted(set(v) - known)
                if bad:
                    raise ConfigError(f"build: unknown field(s) {k}.{', '.join(bad)}; "
                                      f"valid: {', '.join(sorted(known))}")
                nested[k].update(v)
            elif k in OLD_NAMES:
                for rec, name in OLD_NAMES[k]:
                    if rec:
                        nested[rec][name] = v
                    else:
                        flat[name] = v
            elif k in top:
                flat[k] = v
            else:
                raise ConfigError(f"build: unknown field {k!r} (a map of another reachmap "
                                  f"version: rebuild it with `reachmap build`)")
        if "grid" in flat:
            g = flat["grid"]
            if not isinstance(g, dict):
                raise ConfigError(f"build: grid must be a JSON object, got {g!r}")
            g = dict(g)
            if g.get("extent") is not None:
                g["extent"] = tuple(g["extent"])
            try:
                flat["grid"] = GridConfig(**g)
            except TypeError as err:
                raise ConfigError(f"build: grid: {err}") from err
        recs = {}
        for name, cls_ in _RECORDS.items():
            v = nested[name]
            recs[name] = cls_(**{k: tuple(x) if isinstance(x, list) else x
                                 for k, x in v.items()})
        return cls(**flat, **recs)
