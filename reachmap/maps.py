"""In-memory inverse-reachability maps (the data behind the HDF5 files).

Frames and grids
----------------
All positions are in the target frame B of the map: origin at the URDF root projected onto
the target plane, x forward, y left, z up; targets lie on that plane (z = 0). The target
plane is ``ReachMap.target_height`` h [m] above the ground the body stands on (h = 0, the
default and every map before schema 3: B is the body ground frame). A :class:`MapStack`
holds one ReachMap per target height (raised beds, furrows). A cell (i, j) is the
square of side ``resolution`` centred at (x[i], y[j]); feasibility and the stored witness
refer to the cell *centre*.

* ``ManipulationMap`` (R_m): ``feasible[i, j]`` is true when some arm configuration
  satisfies EPMC (eq. 5) for an MPOI at (x[i], y[j], 0) in B.
* ``ObservationMap`` (R_o): ``feasible[k, i, j]`` is true when some arm configuration
  satisfies NSV (eqs. 2-4) for a TROI disc of radius r[k] centred at (x[i], y[j], 0) in B.

A body pose (x_b, y_b, yaw_b) in the world is in R_m(X) when X expressed in B is a
feasible cell; :func:`world_to_body` does that transformation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reachmap.errors import InputError

SCHEMA_VERSION = 3
"""The map schema this reachmap writes. 2 added ``moving`` (which joints each map's
witnesses solve over); 3 added target heights (one layer per height, ``MapStack``); files
of schema 1 (every joint moving) and 2 still load, as one layer at target height 0."""

READABLE_SCHEMAS = (1, 2, 3)
"""The map schemas this reachmap reads."""

HEIGHT_TOL = 0.01
"""Tolerance [m] within which a TROI's target height selects a layer of a map
(:meth:`MapStack.layer`); the layers of a map are more than this apart."""


def _default_moving(m: ManipulationMap | ObservationMap) -> None:
    """``moving`` None -> every joint of the witnesses (the last axis of q) moves."""
    if m.moving is None:
        object.__setattr__(m, "moving", np.ones(m.q.shape[-1], dtype=bool))


@dataclass(frozen=True)
class ManipulationMap:
    """R_m on a grid of MPOI positions in B."""

    x: np.ndarray  # cell centres along x [m], shape (nx,)
    y: np.ndarray  # cell centres along y [m], shape (ny,)
    feasible: np.ndarray  # bool, shape (nx, ny)
    q: np.ndarray  # witness arm configuration [rad], shape (nx, ny, nq); NaN where infeasible
    quality: np.ndarray  # witness quality score [-], shape (nx, ny); NaN where infeasible
    moving: np.ndarray | None = None  # bool (nq,): the joints the witnesses solve over (the
    #   tool's chain); the others hold their stow values. None on construction: every joint

    def __post_init__(self) -> None:
        _default_moving(self)

    @property
    def resolution(self) -> float:
        """Cell size [m]."""
        return float(self.x[1] - self.x[0]) if len(self.x) > 1 else float("nan")

    def area(self) -> float:
        """Feasible area [m^2]."""
        return float(self.feasible.sum()) * self.resolution**2


@dataclass(frozen=True)
class ObservationMap:
    """R_o on a grid of TROI centres in B, one layer per TROI radius."""

    x: np.ndarray  # cell centres along x [m], shape (nx,)
    y: np.ndarray  # cell centres along y [m], shape (ny,)
    r: np.ndarray  # TROI radii [m], shape (nr,), increasing
    feasible: np.ndarray  # bool, shape (nr, nx, ny)
    q: np.ndarray  # witness arm configuration [rad], shape (nr, nx, ny, nq)
    quality: np.ndarray  # witness quality score [-], shape (nr, nx, ny)
    moving: np.ndarray | None = None  # bool (nq,): the joints the witnesses solve over (the
    #   camera's chain; none for a camera fixed to the body). None on construction: every joint

    def __post_init__(self) -> None:
        _default_moving(self)

    @property
    def resolution(self) -> float:
        """Cell size [m]."""
        return float(self.x[1] - self.x[0]) if len(self.x) > 1 else float("nan")

    def area(self, k: int) -> float:
        """Feasible area of layer k [m^2]."""
        return float(self.feasible[k].sum()) * self.resolution**2

    def layer_for_radius(self, r: float) -> int:
        """Index of the layer to use for a TROI of radius ``r`` [m], never optimistic.

        A larger disc is harder to see whole, so a radius between two bins is evaluated at
        the next larger bin. Raises ``ValueError`` outside [r[0], r[-1]].
        """
        tol = 1e-9
        if not (self.r[0] - tol <= r <= self.r[-1] + tol):
            raise ValueError(
                f"TROI radius {r} m is outside the map's range [{self.r[0]}, {self.r[-1]}] m"
            )
        return int(np.searchsorted(self.r, r - tol, side="left"))


@dataclass(frozen=True)
class ReachMap:
    """Both maps of one robot at one target height (``target_height``), with the
    provenance needed to trust and re-check them. A map file of several heights is a
    :class:`MapStack` of these; the planners take one."""

    robot: str  # robot name
    robot_sha256: str  # SHA-256 of the URDF text + TOML text (see robots.robot_sha256)
    urdf_text: str  # the URDF the map was built from
    toml_text: str  # the TOML parameters the map was built from
    config: dict[str, Any]  # every parameter used (config_json)
    joint_names: tuple[str, ...]  # arm joints, order of the last axis of q
    manipulation: ManipulationMap
    observation: ObservationMap
    collision_checked: bool
    created_utc: str = ""
    reachmap_version: str = ""
    schema_version: int = SCHEMA_VERSION
    extra: dict[str, Any] = field(default_factory=dict)  # build statistics
    target_height: float = 0.0  # h [m]: the targets lie on the plane z = h above the ground
    #   the body stands on; every position of the map is in B raised by h (its z = 0)

    def moving_joints(self, which: str) -> tuple[str, ...]:
        """The joints whose values map ``which`` (``"manipulation"`` or ``"observation"``)
        solved for; its witnesses hold the other joints of :attr:`joint_names` at their stow
        values (a head camera's R_o: the arm; its R_m: the head)."""
        if which not in ("manipulation", "observation"):
            raise ValueError(f"which must be 'manipulation' or 'observation', got {which!r}")
        mv = getattr(self, which).moving
        return tuple(n for n, m in zip(self.joint_names, mv, strict=True) if m)


def _heights_text(heights: tuple[float, ...] | list[float]) -> str:
    return ", ".join(f"{h:.2f}" for h in heights)


def height_error(h: float, heights: tuple[float, ...] | list[float], tol: float = HEIGHT_TOL,
                 where: str = "this map") -> InputError:
    """The error of a target height ``h`` [m] matching no layer of ``heights`` [m] (one
    line, naming the layers and the command that builds one)."""
    return InputError(
        f"target height {h:g} m is not within {tol:g} m of a layer of {where}: "
        f"{_heights_text(heights)} m (build one with reachmap build --target-heights ...)")


def layer_index(heights: tuple[float, ...] | list[float], h: Any,
                tol: float = HEIGHT_TOL) -> int:
    """Index of the layer of ``heights`` [m] (ascending) nearest to target height ``h``
    [m], which must be within ``tol`` [m] of it: the one rule that picks a layer
    (:meth:`MapStack.index`, ``reachmap.io.load_map(path, height=h)``).

    Raises:
        InputError: ``h`` is not a finite number, or no layer is within ``tol`` (the
            message names the layers; never a silent nearest layer).
    """
    try:
        hv = float(h)
    except (TypeError, ValueError):
        raise InputError(f"target height must be a number [m], got {h!r}") from None
    if not math.isfinite(hv):
        raise InputError(f"target height must be a finite number [m], got {h!r}")
    hs = np.asarray(heights, dtype=float)
    k = int(np.argmin(np.abs(hs - hv)))
    if not abs(hs[k] - hv) <= tol:
        raise height_error(hv, tuple(heights), tol)
    return k


@dataclass(frozen=True)
class MapStack:
    """The maps of one robot at several target heights: one :class:`ReachMap` per height.

    ``layers`` are in ascending, distinct ``target_height`` order, more than
    :data:`HEIGHT_TOL` apart, all of the same robot (``robot``, ``robot_sha256``, texts,
    ``joint_names`` and ``collision_checked`` equal). A TROI at height h is planned on
    ``stack.layer(h)``; the planners take that one ReachMap.

    Raises:
        InputError: on construction, when the layers break these rules.
    """

    layers: tuple[ReachMap, ...]

    def __post_init__(self) -> None:
        layers = tuple(self.layers) if isinstance(self.layers, (tuple, list)) else None
        if not layers:
            raise InputError("a MapStack needs a non-empty tuple of ReachMap layers, got "
                             f"{self.layers!r:.80}")
        for k, m in enumerate(layers):
            if not isinstance(m, ReachMap):
                raise InputError(f"MapStack layer {k} is a {type(m).__name__}, not a ReachMap")
            h = m.target_height
            if (isinstance(h, bool) or not isinstance(h, (int, float, np.integer, np.floating))
                    or not math.isfinite(float(h))):
                raise InputError(f"MapStack layer {k}: target_height must be a finite number "
                                 f"[m], got {h!r}")
        object.__setattr__(self, "layers", layers)
        hs = self.heights
        for k in range(1, len(hs)):
            if not hs[k] - hs[k - 1] > HEIGHT_TOL:
                raise InputError(
                    f"MapStack layers must have ascending target heights more than "
                    f"{HEIGHT_TOL:g} m apart, got {_heights_text(hs)} m (layers {k - 1} and "
                    f"{k})")
        first = layers[0]
        for k, m in enumerate(layers[1:], start=1):
            for name in ("robot_sha256", "robot", "urdf_text", "toml_text", "joint_names",
                         "collision_checked"):
                mine, theirs = getattr(m, name), getattr(first, name)
                if name == "joint_names":
                    mine, theirs = tuple(mine), tuple(theirs)
                if mine != theirs:
                    what = (f"{getattr(m, name)[:12]}... vs {getattr(first, name)[:12]}..."
                            if name == "robot_sha256" else "they differ")
                    raise InputError(f"MapStack layers must be maps of one robot: layer {k} "
                                     f"(h = {hs[k]:g} m) has another {name} than layer 0 "
                                     f"({what})")

    @property
    def heights(self) -> tuple[float, ...]:
        """Target heights of the layers [m], ascending, shape (nh,)."""
        return tuple(float(m.target_height) for m in self.layers)

    @property
    def robot(self) -> str:
        """Robot name of every layer."""
        return self.layers[0].robot

    @property
    def robot_sha256(self) -> str:
        """Robot description digest of every layer."""
        return self.layers[0].robot_sha256

    def __len__(self) -> int:
        return len(self.layers)

    def index(self, h: float, tol: float = HEIGHT_TOL) -> int:
        """Index of the layer within ``tol`` [m] of target height ``h`` [m].

        Raises:
            InputError: ``h`` is not a finite number, or no layer is within ``tol`` of it
                (never a silent nearest layer); the message names the layers.
        """
        return layer_index(self.heights, h, tol)

    def layer(self, h: float, tol: float = HEIGHT_TOL) -> ReachMap:
        """The layer (a :class:`ReachMap`) for TROIs at target height ``h`` [m], within
        ``tol`` [m]; see :meth:`index` for the errors."""
        return self.layers[self.index(h, tol)]


def world_to_body(body_pose: np.ndarray, points_w: np.ndarray) -> np.ndarray:
    """Express world ground points in the body ground frame B.

    Args:
        body_pose: (x, y, yaw) of B in the world [m, m, rad], shape (3,) or (n, 3).
        points_w: ground points in the world [m], shape (2,) or (n, 2) (broadcast).

    Returns:
        Points in B [m], shape (n, 2) (or (2,) when both inputs are single).
    """
    p = np.asarray(body_pose, dtype=float)
    w = np.asarray(points_w, dtype=float)
    dx = w[..., 0] - p[..., 0]
    dy = w[..., 1] - p[..., 1]
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def lookup(x: np.ndarray, y: np.ndarray, feasible: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Nearest-cell lookup of a boolean grid.

    Args:
        x, y: cell centres [m], shapes (nx,), (ny,), uniformly spaced.
        feasible: bool grid, shape (nx, ny).
        pts: query points in B [m], shape (n, 2).

    Returns:
        bool, shape (n,): the value of the cell containing each point, False outside.
    """
    h = x[1] - x[0]
    i = np.floor((pts[:, 0] - x[0]) / h + 0.5).astype(np.int64)
    j = np.floor((pts[:, 1] - y[0]) / h + 0.5).astype(np.int64)
    ok = (i >= 0) & (i < len(x)) & (j >= 0) & (j < len(y))
    out = np.zeros(len(pts), dtype=bool)
    out[ok] = feasible[i[ok], j[ok]]
    return out


def grid_index(values: np.ndarray, axis: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Index on a uniformly spaced grid axis (n,) [m] of each value (k,) [m] that is one of
    its points (within ``tol``), -1 for the others, (k,) int64."""
    values = np.asarray(values, dtype=float)
    res = axis[1] - axis[0] if len(axis) > 1 else 1.0
    k = np.rint((values - axis[0]) / res).astype(np.int64)
    ok = (k >= 0) & (k < len(axis))
    k = np.where(ok, k, 0)
    ok &= np.abs(axis[k] - values) <= tol
    return np.where(ok, k, -1)
