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
    # least coal distance of a witness to the body, the legs, the ground and the arm
    # itself [m] (issue 22 item 6; 0.0, the default, is "no collision", as maps built
    # before the key existed)
    min_clearance: float = 0.0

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
            min_clearance=_number(d, "min_clearance", where, lo=0.0, hi=1.0,
                                  default=dflt.min_clearance),
        )


def _vec3(d: dict[str, Any], key: str, where: str, default: Any = ...,
          positive: bool = False) -> tuple[float, float, float]:
    """Read three finite numbers ``d[key]`` (all > 0 with ``positive``)."""
    if key not in d:
        if default is ...:
            raise ConfigError(f"{where}: missing parameter {key!r}")
        return default
    v = d[key]
    if (not isinstance(v, (list, tuple)) or len(v) != 3
            or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in v)
            or not all(math.isfinite(a) for a in v)):
        raise ConfigError(f"{where}: parameter {key!r} must be 3 finite numbers, got {v!r}")
    if positive and not all(a > 0 for a in v):
        raise ConfigError(f"{where}: parameter {key!r} must be 3 numbers > 0, got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


def _unit(v: tuple[float, float, float], key: str, where: str) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(a))
    if n < 1e-9:
        raise ConfigError(f"{where}: parameter {key!r} must be a non-zero vector")
    return tuple(float(x) for x in a / n)  # type: ignore[return-value]


def _frame_name(d: dict[str, Any], key: str, where: str, default: str) -> str:
    v = _string(d, key, where, default=default)
    if any(c.isspace() for c in v):
        raise ConfigError(f"{where}: parameter {key!r} must be a name without spaces, got {v!r}")
    return v


@dataclass(frozen=True)
class ToolMount:
    """A tool that the URDF does not have (the TOML's ``[tool]`` table).

    reachmap adds to the URDF a link ``name`` fixed to ``parent`` at ``xyz``/``rpy`` with a
    collision cylinder of ``radius`` from its origin to the tip, and a frame ``name_tip``
    at ``length * axis`` in it (same orientation), which becomes ``tool_frame``.
    """

    parent: str  # link the tool is fixed to
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)  # start of the tool in parent [m]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)  # tool frame in parent [rad]
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)  # unit tool axis in the tool frame
    length: float = 0.0  # start -> tip along axis [m]
    radius: float = 0.0  # collision cylinder radius [m]; 0: no collision geometry
    name: str = "tool"  # the added link; the tip frame is name + "_tip"

    @property
    def tip_frame(self) -> str:
        return f"{self.name}_tip"

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "tool") -> ToolMount:
        _unknown(d, {f.name for f in fields(cls)}, where)
        return cls(
            parent=_string(d, "parent", where),
            xyz=_vec3(d, "xyz", where, default=(0.0, 0.0, 0.0)),
            rpy=_vec3(d, "rpy", where, default=(0.0, 0.0, 0.0)),
            axis=_unit(_vec3(d, "axis", where), "axis", where),
            length=_number(d, "length", where, lo=0.0, lo_open=True, hi=10.0),
            radius=_number(d, "radius", where, lo=0.0, hi=1.0, default=0.0),
            name=_frame_name(d, "name", where, "tool"),
        )

    def to_dict(self) -> dict[str, Any]:
        return {"parent": self.parent, "xyz": list(self.xyz), "rpy": list(self.rpy),
                "axis": list(self.axis), "length": self.length, "radius": self.radius,
                "name": self.name}


@dataclass(frozen=True)
class CameraMount:
    """Where the camera is, when the URDF has no optical frame (keys of ``[camera]``).

    reachmap adds a link ``name + "_optical"`` fixed to ``parent`` at ``xyz``/``rpy``: the
    optical frame (z forward, x right, y down), which becomes ``camera_frame``; with
    ``size`` it carries a collision box centred at ``box_xyz`` of that frame, ``size`` =
    (depth along the view, width across it, height) [m].
    """

    parent: str  # link the camera is fixed to
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)  # optical centre in parent [m]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)  # optical frame in parent [rad]
    size: tuple[float, float, float] | None = None  # (depth, width, height) of the box [m]
    box_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)  # box centre, optical frame [m]
    name: str = "camera"  # the added link is name + "_optical"

    KEYS = ("parent", "xyz", "rpy", "size", "box_xyz", "name")

    @property
    def optical_frame(self) -> str:
        return f"{self.name}_optical"

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "camera") -> CameraMount:
        _unknown(d, set(cls.KEYS), where)
        size = d.get("size")
        return cls(
            parent=_string(d, "parent", where),
            xyz=_vec3(d, "xyz", where, default=(0.0, 0.0, 0.0)),
            rpy=_vec3(d, "rpy", where, default=(0.0, 0.0, 0.0)),
            size=None if size is None else _vec3(d, "size", where, positive=True),
            box_xyz=_vec3(d, "box_xyz", where, default=(0.0, 0.0, 0.0)),
            name=_frame_name(d, "name", where, "camera"),
        )

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"parent": self.parent, "xyz": list(self.xyz),
                             "rpy": list(self.rpy), "name": self.name}
        if self.size is not None:
            d["size"] = list(self.size)
            d["box_xyz"] = list(self.box_xyz)
        return d


UNLISTED_JOINTS = ("error", "lock_at_zero")
AUTO = "auto"


@dataclass(frozen=True)
class RobotConfig:
    """Everything reachmap needs to know about a robot beyond its URDF.

    The URDF root link is the body reference frame; the body ground frame B is the root
    frame translated by ``-body_height`` along its z axis (x forward, y left, z up, z = 0
    on the ground).

    A TOML may describe the tool and the camera as *mounts* (``[tool]``, ``[camera]``
    ``parent``/``xyz``/``rpy``) and ask for ``body_height = "auto"``; such a config is
    *unresolved* (:attr:`resolved` is False) until :func:`reachmap.model.mounts.resolve`
    has added the mounts to the URDF and computed the height. Every
    :class:`~reachmap.model.robot.RobotModel` holds a resolved config (numeric
    ``body_height``; ``tool_frame`` and ``camera_frame`` exist in its URDF).
    """

    name: str  # short robot name, e.g. "spot_z1"
    urdf: str  # URDF path relative to the TOML's folder, or "package-name:path"
    body_height: float | str  # height of the URDF root above the ground [m], or "auto"
    arm_mount: str  # frame the arm is mounted on (its base link)
    tool_frame: str  # frame at the tool tip
    tool_axis: tuple[float, float, float]  # unit flame/tool axis in tool_frame
    camera_frame: str  # optical frame of the hand camera (z forward, x right, y down)
    camera: CameraConfig
    task: TaskConfig = field(default_factory=TaskConfig)
    locked_joints: dict[str, float] = field(default_factory=dict)  # joint -> value [rad or m]
    description: str = ""
    tool: ToolMount | None = None  # a tool to add to the URDF (tool_frame is its tip)
    camera_mount: CameraMount | None = None  # a camera to add (camera_frame is its optical)
    unlisted_joints: str = "error"  # movable joints off the chains: "error" or "lock_at_zero"
    stow_joints: dict[str, float] = field(default_factory=dict)  # joint -> value [rad or m]
    #   held while the other map's chain works (e.g. the arm while a head camera looks);
    #   joints not listed: mid-range of their limits

    @property
    def resolved(self) -> bool:
        """No mount left to add and a numeric body height."""
        return (self.tool is None and self.camera_mount is None
                and not isinstance(self.body_height, str))

    @property
    def auto_height(self) -> bool:
        return self.body_height == AUTO

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "robot") -> RobotConfig:
        _unknown(d, {f.name for f in fields(cls) if f.name != "camera_mount"}, where)
        tool_d = d.get("tool")
        if tool_d is not None and not isinstance(tool_d, dict):
            raise ConfigError(f"{where}: [tool] must be a table")
        tool = None if tool_d is None else ToolMount.from_dict(tool_d, f"{where}.tool")
        if tool is not None:
            for k in ("tool_frame", "tool_axis"):
                if k in d:
                    raise ConfigError(
                        f"{where}: {k!r} and a [tool] table are two forms of the tool; give "
                        f"one (tool_frame + tool_axis for a frame the URDF has, [tool] to add "
                        "one)")
            tool_frame, tool_axis = tool.tip_frame, tool.axis
        else:
            if "tool_frame" not in d:
                raise ConfigError(f"{where}: missing parameter 'tool_frame' (a frame of the "
                                  "URDF at the tool tip) or a [tool] table (a tool to add)")
            tool_frame = _string(d, "tool_frame", where)
            axis = d.get("tool_axis")
            if axis is None:
                raise ConfigError(f"{where}: missing parameter 'tool_axis'")
            if (not isinstance(axis, (list, tuple)) or len(axis) != 3
                    or not all(isinstance(a, (int, float)) and not isinstance(a, bool)
                               for a in axis)):
                raise ConfigError(
                    f"{where}: parameter 'tool_axis' must be 3 numbers, got {axis!r}")
            a = np.asarray(axis, dtype=float)
            n = float(np.linalg.norm(a))
            if not np.all(np.isfinite(a)) or n < 1e-9:
                raise ConfigError(
                    f"{where}: parameter 'tool_axis' must be a finite non-zero vector")
            tool_axis = tuple(float(x) for x in a / n)
        locked = d.get("locked_joints", {})
        if not isinstance(locked, dict):
            raise ConfigError(f"{where}: 'locked_joints' must be a table of joint = value")
        locked_f = {str(k): _number(locked, k, f"{where}.locked_joints") for k in locked}
        stow = d.get("stow_joints", {})
        if not isinstance(stow, dict):
            raise ConfigError(f"{where}: 'stow_joints' must be a table of joint = value")
        stow_f = {str(k): _number(stow, k, f"{where}.stow_joints") for k in stow}
        both = sorted(set(stow_f) & set(locked_f))
        if both:
            raise ConfigError(f"{where}: joint(s) {', '.join(both)} are both locked and stowed; "
                              "a locked joint never moves (remove it from [stow_joints])")
        if "camera" not in d or not isinstance(d["camera"], dict):
            raise ConfigError(f"{where}: missing table [camera]")
        cam_d = dict(d["camera"])
        mount_d = {k: cam_d.pop(k) for k in CameraMount.KEYS if k in cam_d}
        cam_mount = None
        if mount_d:
            cam_mount = CameraMount.from_dict(mount_d, f"{where}.camera")
            if "camera_frame" in d:
                raise ConfigError(
                    f"{where}: 'camera_frame' and [camera] parent/xyz/rpy are two forms of "
                    "the camera's place; give one (camera_frame for an optical frame the "
                    "URDF has, parent/xyz/rpy to add one)")
            camera_frame = cam_mount.optical_frame
        else:
            if "camera_frame" not in d:
                raise ConfigError(
                    f"{where}: missing parameter 'camera_frame' (an optical frame of the "
                    "URDF) or [camera] parent/xyz/rpy (a camera to add)")
            camera_frame = _string(d, "camera_frame", where)
        task = d.get("task", {})
        if not isinstance(task, dict):
            raise ConfigError(f"{where}: [task] must be a table")
        if d.get("body_height") == AUTO:
            body_height: float | str = AUTO
        else:
            if isinstance(d.get("body_height"), str):
                raise ConfigError(f"{where}: parameter 'body_height' must be a number [m] or "
                                  f"\"auto\", got {d['body_height']!r}")
            # 0 is allowed: a base_footprint root on the ground (a wheeled base)
            body_height = _number(d, "body_height", where, lo=0.0, hi=10.0)
        unlisted = _string(d, "unlisted_joints", where, default="error")
        if unlisted not in UNLISTED_JOINTS:
            raise ConfigError(f"{where}: parameter 'unlisted_joints' = {unlisted!r}; valid: "
                              + ", ".join(repr(v) for v in UNLISTED_JOINTS))
        return cls(
            name=_string(d, "name", where),
            urdf=_string(d, "urdf", where),
            body_height=body_height,
            arm_mount=_string(d, "arm_mount", where),
            tool_frame=tool_frame,
            tool_axis=tool_axis,  # type: ignore[arg-type]
            camera_frame=camera_frame,
            camera=CameraConfig.from_dict(cam_d, f"{where}.camera"),
            task=TaskConfig.from_dict(task, f"{where}.task"),
            locked_joints=locked_f,
            description=str(d.get("description", "")),
            tool=tool,
            camera_mount=cam_mount,
            unlisted_joints=unlisted,
            stow_joints=stow_f,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON dictionary with the TOML keys (``from_dict`` reads it back). The keys
        of the mounts appear only when there are mounts (a resolved config's dictionary is
        that of a config without them)."""
        d = asdict(self)
        d["tool_axis"] = list(self.tool_axis)
        del d["tool"], d["camera_mount"], d["unlisted_joints"]
        if self.tool is not None:
            del d["tool_frame"], d["tool_axis"]
            d["tool"] = self.tool.to_dict()
        if self.camera_mount is not None:
            del d["camera_frame"]
            d["camera"].update(self.camera_mount.to_dict())
        if self.unlisted_joints != "error":
            d["unlisted_joints"] = self.unlisted_joints
        if not self.stow_joints:
            del d["stow_joints"]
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
