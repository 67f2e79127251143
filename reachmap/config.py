"""Frozen configuration records: camera, task thresholds, robot, grid.

Each record validates itself on construction (raising :class:`~reachmap.errors.ConfigError`
with a one-line message naming the bad key) and converts to and from plain dictionaries,
so that a map file can store exactly how it was built (``config_json``) and be rebuilt.

Units: lengths in metres, angles in degrees where the name says ``_deg`` (radians
otherwise), pixels for the camera intrinsics, seconds for ``xi``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from reachmap.errors import ConfigError


def _number(d: dict[str, Any], key: str, where: str, *, lo: float | None = None,
            hi: float | None = None, lo_open: bool = False, default: Any = ...) -> float:
    """Read a finite real number ``d[key]`` and check ``lo <= value <= hi``."""
    if key not in d:
        if default is ...:
            raise ConfigError(f"{where}: missing parameter {key!r}")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{where}: parameter {key!r} must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"{where}: parameter {key!r} must be finite, got {v!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        op = ">" if lo_open else ">="
        raise ConfigError(f"{where}: parameter {key!r} = {v} is out of range (must be {op} {lo})")
    if hi is not None and v > hi:
        raise ConfigError(f"{where}: parameter {key!r} = {v} is out of range (must be <= {hi})")
    return v


def _string(d: dict[str, Any], key: str, where: str, default: Any = ...) -> str:
    if key not in d:
        if default is ...:
            raise ConfigError(f"{where}: missing parameter {key!r}")
        return default
    v = d[key]
    if not isinstance(v, str) or not v:
        raise ConfigError(f"{where}: parameter {key!r} must be a non-empty string, got {v!r}")
    return v


def _unknown(d: dict[str, Any], allowed: set[str], where: str) -> None:
    extra = set(d) - allowed
    if extra:
        raise ConfigError(
            f"{where}: unknown parameter(s) {', '.join(sorted(extra))}; "
            f"valid: {', '.join(sorted(allowed))}"
        )


@dataclass(frozen=True)
class CameraConfig:
    """Pinhole intrinsics of the eye-in-hand camera (no distortion).

    The optical frame has z forward, x right, y down; pixel (u, v) = (fx x/z + cx, fy y/z + cy).
    """

    width: int  # image width u_max [px]
    height: int  # image height v_max [px]
    fx: float  # focal length along u [px]
    fy: float  # focal length along v [px]
    cx: float  # principal point u [px]
    cy: float  # principal point v [px]
    model: str = ""  # which real camera these intrinsics describe

    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix, shape (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Horizontal and vertical field of view [deg]."""
        return (2 * math.degrees(math.atan2(self.width / 2, self.fx)),
                2 * math.degrees(math.atan2(self.height / 2, self.fy)))

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "camera") -> CameraConfig:
        _unknown(d, {f.name for f in fields(cls)}, where)
        w = _number(d, "width", where, lo=1)
        h = _number(d, "height", where, lo=1)
        if w != int(w) or h != int(h):
            raise ConfigError(f"{where}: width and height must be whole pixels, got {w} x {h}")
        return cls(
            width=int(w), height=int(h),
            fx=_number(d, "fx", where, lo=0.0, lo_open=True),
            fy=_number(d, "fy", where, lo=0.0, lo_open=True),
            cx=_number(d, "cx", where, lo=0.0, hi=w),
            cy=_number(d, "cy", where, lo=0.0, hi=h),
            model=str(d.get("model", "")),
        )


@dataclass(frozen=True)
class TaskConfig:
    """Task thresholds of the paper's NSV (eqs. 2-4), EPMC (eq. 5) and MTC (eq. 6)."""

    eps_min: float = 0.05  # minimum tool-tip distance to the MPOI [m]
    eps_max: float = 0.10  # maximum tool-tip distance to the MPOI [m]
    delta: float = 0.1  # minimum area ratio of the TROI image in the image [-]
    pointing_tol_deg: float = 3.0  # max angle between tool axis and tip->MPOI [deg]
    xi: float = 2.0  # hold time of the flaming pose [s]

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "task") -> TaskConfig:
        _unknown(d, {f.name for f in fields(cls)}, where)
        dflt = cls()
        eps_min = _number(d, "eps_min", where, lo=0.0, default=dflt.eps_min)
        eps_max = _number(d, "eps_max", where, lo=0.0, lo_open=True, default=dflt.eps_max)
        if eps_max <= eps_min:
            raise ConfigError(
                f"{where}: eps_max = {eps_max} must be larger than eps_min = {eps_min}")
        return cls(
            eps_min=eps_min, eps_max=eps_max,
            delta=_number(d, "delta", where, lo=0.0, hi=1.0, lo_open=True, default=dflt.delta),
            pointing_tol_deg=_number(d, "pointing_tol_deg", where, lo=0.0, hi=90.0,
                                     default=dflt.pointing_tol_deg),
            xi=_number(d, "xi", where, lo=0.0, default=dflt.xi),
        )


@dataclass(frozen=True)
class RobotConfig:
    """Everything reachmap needs to know about a robot beyond its URDF.

    The URDF root link is the body reference frame; the body ground frame B is the root
    frame translated by ``-body_height`` along its z axis (x forward, y left, z up, z = 0
    on the ground).
    """

    name: str  # short robot name, e.g. "spot_z1"
    urdf: str  # URDF path, relative to the TOML file's folder
    body_height: float  # height of the URDF root above the ground [m]
    arm_mount: str  # frame the arm is mounted on (its base link)
    tool_frame: str  # frame at the tool tip
    tool_axis: tuple[float, float, float]  # unit flame/tool axis in tool_frame
    camera_frame: str  # optical frame of the hand camera (z forward, x right, y down)
    camera: CameraConfig
    task: TaskConfig = field(default_factory=TaskConfig)
    locked_joints: dict[str, float] = field(default_factory=dict)  # joint -> value [rad or m]
    description: str = ""

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "robot") -> RobotConfig:
        _unknown(d, {f.name for f in fields(cls)}, where)
        axis = d.get("tool_axis")
        if axis is None:
            raise ConfigError(f"{where}: missing parameter 'tool_axis'")
        if (not isinstance(axis, (list, tuple)) or len(axis) != 3
                or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in axis)):
            raise ConfigError(f"{where}: parameter 'tool_axis' must be 3 numbers, got {axis!r}")
        a = np.asarray(axis, dtype=float)
        n = float(np.linalg.norm(a))
        if not np.all(np.isfinite(a)) or n < 1e-9:
            raise ConfigError(f"{where}: parameter 'tool_axis' must be a finite non-zero vector")
        locked = d.get("locked_joints", {})
        if not isinstance(locked, dict):
            raise ConfigError(f"{where}: 'locked_joints' must be a table of joint = value")
        locked_f = {str(k): _number(locked, k, f"{where}.locked_joints") for k in locked}
        if "camera" not in d or not isinstance(d["camera"], dict):
            raise ConfigError(f"{where}: missing table [camera]")
        task = d.get("task", {})
        if not isinstance(task, dict):
            raise ConfigError(f"{where}: [task] must be a table")
        return cls(
            name=_string(d, "name", where),
            urdf=_string(d, "urdf", where),
            body_height=_number(d, "body_height", where, lo=0.0, lo_open=True, hi=10.0),
            arm_mount=_string(d, "arm_mount", where),
            tool_frame=_string(d, "tool_frame", where),
            tool_axis=tuple(float(x) for x in a / n),  # type: ignore[arg-type]
            camera_frame=_string(d, "camera_frame", where),
            camera=CameraConfig.from_dict(d["camera"], f"{where}.camera"),
            task=TaskConfig.from_dict(task, f"{where}.task"),
            locked_joints=locked_f,
            description=str(d.get("description", "")),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON dictionary with the TOML keys."""
        d = asdict(self)
        d["tool_axis"] = list(self.tool_axis)
        return d


@dataclass(frozen=True)
class GridConfig:
    """The grids of the two maps, in the body ground frame B.

    ``extent`` (x_min, x_max, y_min, y_max) [m] of the cell centres; ``None`` means
    "everything the arm can reach", found by forward sampling at build time.
    """

    resolution: float = 0.01  # cell size [m]
    r_min: float = 0.20  # smallest TROI radius [m]
    r_max: float = 0.30  # largest TROI radius [m]
    r_step: float = 0.01  # TROI radius step [m]
    extent: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        for k in ("resolution", "r_min", "r_max", "r_step"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"grid: {k} must be a finite number, got {v!r}")
        if not 0.001 <= self.resolution <= 0.5:
            raise ConfigError(
                f"grid: resolution = {self.resolution} m is out of range [0.001, 0.5]")
        if not 0.0 < self.r_min <= self.r_max:
            raise ConfigError(f"grid: need 0 < r_min <= r_max, got {self.r_min}, {self.r_max}")
        if self.r_step <= 0:
            raise ConfigError(f"grid: r_step must be > 0, got {self.r_step}")
        if self.extent is not None:
            e = self.extent
            if len(e) != 4 or not all(math.isfinite(v) for v in e) or e[0] >= e[1] or e[2] >= e[3]:
                raise ConfigError(f"grid: extent must be (x_min, x_max, y_min, y_max), got {e!r}")

    @property
    def radii(self) -> np.ndarray:
        """TROI radii r [m], shape (nr,)."""
        n = int(round((self.r_max - self.r_min) / self.r_step)) + 1
        return np.round(self.r_min + self.r_step * np.arange(n), 10)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["extent"] = None if self.extent is None else list(self.extent)
        return d
