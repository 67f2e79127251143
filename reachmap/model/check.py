"""Check a robot before building its maps (``reachmap robot check``; issue 22, item 4).

:func:`check_robot` builds the robot (or takes the model already built) and raises on what
would make its maps wrong, returning everything else as a :class:`RobotReport`:

* errors (raised, one line): a frame that does not exist, joints that are neither on the
  arm's chains nor locked (both from :func:`reachmap.model.robot.resolve_robot`), body
  geometry more than 1 mm below the ground at a numeric ``body_height``;
* warnings (one-line strings): nothing touches the ground, feet that do not touch it, a
  hand camera (on the tool's chain) that does not look along the tool, intrinsics a real
  camera would not have;
* facts: the arm's and the camera's joints and their limits, the body height (and the
  ``"auto"`` one) with the geometry that touches the ground, the mirror-symmetry verdict
  with its reason (:func:`reachmap.model.symmetry.mirror_verdict`), symmetry of the body's
  collision shapes.

Feet: the collision shapes fixed to the body are grouped by the branch of the URDF tree
they hang from (the child link of the root they descend from); a branch whose lowest point
is within :data:`FOOT_BAND` of the lowest point of all is a foot. A foot "touches" when
its lowest point is within :data:`TOUCH_TOL` of z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from reachmap.errors import RobotModelError
from reachmap.model import mounts
from reachmap.model.kinematics import PRISMATIC
from reachmap.model.symmetry import MirrorVerdict, mirror_verdict

if TYPE_CHECKING:  # pragma: no cover
    from reachmap.model.registry import RobotSource
    from reachmap.model.robot import RobotModel

TOUCH_TOL = 1e-3  # a shape within 1 mm of z = 0 touches the ground [m]
BELOW_TOL = 1e-3  # body geometry deeper than this under the ground is an error [m]
FOOT_BAND = 0.05  # branches this close to the lowest point are feet [m]
CAMERA_TOOL_TOL_DEG = 10.0  # optical z within this of the tool axis [deg]
FXFY_TOL = 0.05  # |fx / fy - 1| above this is odd [-]
CENTRE_TOL = 0.10  # principal point off the image centre by more than this fraction [-]
FOV_RANGE_DEG = (20.0, 150.0)  # a real camera's field of view [deg]


@dataclass(frozen=True)
class JointInfo:
    """An arm joint: name, kind and limits [rad or m]."""

    name: str
    kind: str  # "revolute" or "prismatic"
    lower: float
    upper: float

    def line(self) -> str:
        if self.kind == "prismatic":
            return f"{self.name} (prismatic) [{self.lower:+.3f}, {self.upper:+.3f}] m"
        return (f"{self.name} (revolute) [{math.degrees(self.lower):+.1f}, "
                f"{math.degrees(self.upper):+.1f}] deg")


@dataclass
class RobotReport:
    """What :func:`check_robot` found (errors were raised)."""

    name: str
    body_height: float  # used [m]
    body_height_given: float | str  # as the TOML says: metres or "auto"
    auto_height: float  # the height that puts the lowest body point on z = 0 [m]
    touching: tuple[str, ...]  # body geometries within TOUCH_TOL of the ground
    lowest: dict[str, float]  # branch -> lowest point of its shapes in B [m]
    tool_joints: tuple[JointInfo, ...]
    camera_joints: tuple[JointInfo, ...]
    camera_tool_angle_deg: float  # optical z against the tool axis at q_reference [deg]
    symmetry: MirrorVerdict
    body_symmetry: str  # one line on the mirror images of the body's collision shapes
    warnings: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        """The report as text lines (what ``reachmap robot check`` prints)."""
        h = self.body_height_given
        out = [f"robot {self.name}"]
        out.append(f"body height {self.body_height + 0.0:.4f} m" + (
            " (auto)" if h == "auto"
            else f" (TOML; auto would give {self.auto_height + 0.0:.4f} m)"))
        out.append("touching the ground: " + (", ".join(self.touching) or "nothing"))
        out.append(f"arm joints (tool chain, {len(self.tool_joints)}):")
        out += [f"  {j.line()}" for j in self.tool_joints]
        if [j.name for j in self.camera_joints] == [j.name for j in self.tool_joints]:
            out.append("camera joints: the same (eye in hand)")
        else:
            out.append(f"camera joints ({len(self.camera_joints)}):")
            out += [f"  {j.line()}" for j in self.camera_joints]
        if [j.name for j in self.camera_joints] == [j.name for j in self.tool_joints]:
            out.append(f"camera optical axis to tool axis: {self.camera_tool_angle_deg:.1f} deg")
        else:
            out.append("camera optical axis to tool axis: not checked (the camera is on its "
                       "own chain)")
        v = self.symmetry
        verdict = ("yes" if v.symmetric else "up to a joint offset" if v.with_offset
                   else "no")
        out.append(f"arm symmetric about the x-z plane of B: {verdict}: {v.reason}")
        out.append(f"body shapes: {self.body_symmetry}")
        out += [f"warning: {w}" for w in self.warnings]
        return out


def _joint_infos(robot: RobotModel, names: tuple[str, ...]) -> tuple[JointInfo, ...]:
    c = robot.chain
    idx = {n: k for k, n in enumerate(c.joint_names)}
    return tuple(JointInfo(n, "prismatic" if c.jtype[idx[n]] == PRISMATIC else "revolute",
                           float(c.lower[idx[n]]), float(c.upper[idx[n]]))
                 for n in names if n in idx)


def _body_symmetry(robot: RobotModel, tol: float = 1e-3) -> str:
    """Whether every box of the body's collision shapes (their bounding boxes in B) has a
    mirror image across y = 0 among them."""
    bb = robot.body_boxes
    if not bb.names:
        return "none fixed to the body"
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
    boxes = []
    for T, half in zip(bb.T, bb.half, strict=True):
        P = (signs * half) @ T[:3, :3].T + T[:3, 3]
        boxes.append(np.concatenate([P.min(0), P.max(0)]))
    A = np.array(boxes)
    mirrored = A[:, [0, 4, 2, 3, 1, 5]] * [1, -1, 1, 1, -1, 1]
    for k in range(len(A)):
        if not np.any(np.all(np.abs(A - mirrored[k]) <= tol, axis=1)):
            y = 0.5 * (A[k, 1] + A[k, 4])
            return (f"{bb.names[k]!r} (centre y = {y:+.3f} m) has no mirror image across y = 0 "
                    "(the mirror pass only seeds cells; each is checked)")
    return f"all {len(A)} have a mirror image across y = 0"


def check_robot(src: RobotSource | str, robot: RobotModel | None = None) -> RobotReport:
    """Check a robot before a build.

    Args:
        src: a :class:`~reachmap.model.registry.RobotSource`, a built-in name or a
            ``PATH.toml``.
        robot: its model, when already built (``load_robot(src)``); built otherwise.

    Returns:
        the report; its ``warnings`` are one-line strings.

    Raises:
        RobotModelError, FrameNotFound, ConfigError: what makes the robot unusable (see
            the module docstring), one line each.
    """
    from reachmap.model.registry import load_robot, read_robot

    if isinstance(src, str):
        src = read_robot(src)
    if robot is None:
        robot = load_robot(src)
    given = src.given if src.given is not None else src.config
    cfg = robot.config
    h = float(cfg.body_height)
    warnings: list[str] = []

    # ground contact
    contact = mounts.lowest_points(robot.model, robot.geom, skip=("ground",))
    zB = contact.z + h
    tree = mounts.urdf_tree(robot.urdf_text)
    k = int(np.argmin(zB))
    if not given.auto_height and zB[k] < -BELOW_TOL:
        raise RobotModelError(
            f"body geometry {contact.names[k]!r} (link {contact.links[k]!r}) is "
            f"{-1000 * zB[k]:.1f} mm below the ground at body_height = {h} m; set "
            f"body_height = {contact.auto_height:.4f} (or \"auto\") or change "
            "[locked_joints]")
    touching = tuple(n for n, z in zip(contact.names, zB, strict=True)
                     if abs(z) <= TOUCH_TOL)
    if zB[k] > TOUCH_TOL:
        warnings.append(
            f"no body geometry touches the ground: the lowest, {contact.names[k]!r}, is "
            f"{1000 * zB[k]:.1f} mm above it (body_height = \"auto\" would give "
            f"{contact.auto_height:.4f} m)")
    branches: dict[str, tuple[float, str]] = {}
    for n, link, z in zip(contact.names, contact.links, zB, strict=True):
        try:
            b = tree.branch(link)
        except RecursionError:  # pragma: no cover - a cyclic URDF does not build
            b = link
        if b not in branches or z < branches[b][0]:
            branches[b] = (float(z), n)
    lowest = {b: z for b, (z, _) in branches.items()}
    if zB[k] <= TOUCH_TOL:
        for b, (z, n) in sorted(branches.items()):
            if TOUCH_TOL < z <= zB[k] + FOOT_BAND:
                warnings.append(f"foot {n!r} (under {b!r}) does not touch the ground: "
                                f"{1000 * z:.1f} mm above it")

    # pairs never checked: in contact at the reference configuration
    ground = sorted({b if a == "ground" else a for a, b in robot.excluded_pairs
                     if "ground" in (a, b)})
    if ground:
        warnings.append(
            f"at the reference configuration (mid-range of the limits) {', '.join(ground)} "
            "touch the ground, so their ground collisions are never checked: narrow the "
            "joint limits or raise the body")
    others = [p for p in robot.excluded_pairs if "ground" not in p]
    if others:
        shown = ", ".join(f"{a}-{b}" for a, b in others[:6])
        more = f" and {len(others) - 6} more" if len(others) > 6 else ""
        warnings.append(f"{len(others)} collision pair(s) touch at the reference configuration "
                        f"and are never checked: {shown}{more}")

    tight = robot.tight_pairs()  # closer than min_clearance at the reference configuration
    if tight:
        shown = ", ".join(f"{a}-{b} ({1e3 * d:.1f} mm)" for a, b, d in tight[:6])
        more = f" and {len(tight) - 6} more" if len(tight) > 6 else ""
        warnings.append(f"min_clearance = {1e3 * robot.margin:g} mm does not apply to "
                        f"{len(tight)} pair(s) already closer at the reference configuration "
                        f"(they are only checked for contact): {shown}{more}")

    # the camera against the tool, at the reference configuration
    q = robot.q_reference()
    Tt = robot.frame_pose(q, robot.tool)
    Tc = robot.frame_pose(q, robot.camera)
    axis_B = Tt[:3, :3] @ robot.tool_axis
    ang = math.degrees(math.acos(float(np.clip(Tc[:3, 2] @ axis_B, -1.0, 1.0))))
    # (a camera on its own chain, a head or the body, looks where its chain points it)
    hand_camera = set(robot.map_joints("observation")) == set(robot.map_joints("manipulation"))
    if ang > CAMERA_TOOL_TOL_DEG and hand_camera:
        zt = Tt[:3, :3].T @ Tc[:3, 2]
        warnings.append(
            f"the camera does not look along the tool: its optical z is {ang:.1f} deg from "
            f"the tool axis at the reference configuration (optical z = "
            f"({zt[0]:+.2f}, {zt[1]:+.2f}, {zt[2]:+.2f}) in {cfg.tool_frame!r}, tool axis "
            f"({', '.join(f'{float(v):+.2f}' for v in robot.tool_axis)})); the optical frame is z "
            "forward, x right, y down: check the camera's rpy")

    # intrinsics
    cam = cfg.camera
    if abs(cam.fx / cam.fy - 1.0) > FXFY_TOL:
        warnings.append(f"camera fx = {cam.fx:g} and fy = {cam.fy:g} px differ by "
                        f"{100 * abs(cam.fx / cam.fy - 1):.0f} % (> {100 * FXFY_TOL:.0f} %: "
                        "square pixels have fx = fy)")
    if (abs(cam.cx - cam.width / 2) > CENTRE_TOL * cam.width
            or abs(cam.cy - cam.height / 2) > CENTRE_TOL * cam.height):
        warnings.append(f"camera principal point ({cam.cx:g}, {cam.cy:g}) px is far from the "
                        f"image centre ({cam.width / 2:g}, {cam.height / 2:g})")
    hf, vf = cam.fov_deg
    lo, hi = FOV_RANGE_DEG
    for what, f in (("horizontal", hf), ("vertical", vf)):
        if not lo <= f <= hi:
            warnings.append(f"camera {what} field of view {f:.1f} deg is outside "
                            f"{lo:.0f}..{hi:.0f} deg (check fx, fy against width, height)")

    verdict = mirror_verdict(robot.chain, [(robot.tool, robot.tool_axis),
                                           (robot.camera, None)])
    return RobotReport(
        name=cfg.name, body_height=h, body_height_given=given.body_height,
        auto_height=contact.auto_height,
        touching=touching, lowest=lowest,
        tool_joints=_joint_infos(robot, robot.tool_joints),
        camera_joints=_joint_infos(robot, robot.camera_joints),
        camera_tool_angle_deg=ang, symmetry=verdict, body_symmetry=_body_symmetry(robot),
        warnings=warnings)

