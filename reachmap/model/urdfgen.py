"""Generate the URDFs of the built-in robots from example-robot-data.

The Unitree Z1 arm (and, for ``b1_z1``, the Unitree B1 body) come from the installed
``example-robot-data`` package; their meshes stay there and are referenced as
``package://example-robot-data/robots/...``. reachmap adds what the task needs: the
weed-flaming torch (a rigid tube on the Z1 flange, tip frame ``torch_tip`` whose +x axis
is the flame axis), an eye-in-hand camera (frame ``camera_optical``: z forward, x right,
y down) and, for ``spot_z1``, a Spot body built from collision boxes.

The generated files are committed in ``urdf/``; ``python tools/make_urdfs.py --check``
(run by the tests) verifies they are up to date.
"""

from __future__ import annotations

import copy
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from reachmap.errors import RobotModelError

Z1_LINKS = ("link00", "link01", "link02", "link03", "link04", "link05", "link06")
Z1_JOINTS = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")


def erd_share_dir() -> Path:
    """Folder that holds ``example-robot-data/robots`` (for ``package://`` URIs)."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as err:
        raise RobotModelError(
            "example-robot-data is not installed; install it with `pip install example-robot-data`"
        ) from err
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise RobotModelError(f"example-robot-data robots not found under {share}")
    return share


def erd_robot_file(rel: str) -> Path:
    """Path of a file inside example-robot-data's ``robots`` folder."""
    return erd_share_dir() / "example-robot-data" / "robots" / rel


@dataclass(frozen=True)
class TorchSpec:
    """The weed-flaming torch and the hand camera, on the Z1 flange (link06)."""

    length: float = 0.30  # torch length from the flange face to the tip [m]
    radius: float = 0.015  # torch tube radius [m]
    flange_offset: float = 0.051  # flange face along link06 x [m] (Z1 gripper stator mount)
    camera_xyz: tuple[float, float, float] = (0.05, 0.0, 0.065)  # camera body centre in link06
    camera_pitch_deg: float = 0.0  # camera pitched down (+) from the torch axis [deg]


def _fmt(v: float) -> str:
    s = f"{v:.12f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _xyz(*v: float) -> str:
    return " ".join(_fmt(x) for x in v)


def _origin(parent: ET.Element, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=_xyz(*xyz), rpy=_xyz(*rpy))


def _box_link(name: str, size, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0), mass=1.0,
              color="0.9 0.8 0.1 1") -> ET.Element:
    link = ET.Element("link", name=name)
    for tag in ("visual", "collision"):
        el = ET.SubElement(link, tag)
        _origin(el, xyz, rpy)
        g = ET.SubElement(el, "geometry")
        ET.SubElement(g, "box", size=_xyz(*size))
        if tag == "visual":
            m = ET.SubElement(el, "material", name=f"{name}_color")
            ET.SubElement(m, "color", rgba=color)
    _inertial(link, mass, xyz)
    return link


def _inertial(link: ET.Element, mass: float, xyz=(0.0, 0.0, 0.0), i=1e-3) -> None:
    inert = ET.SubElement(link, "inertial")
    _origin(inert, xyz)
    ET.SubElement(inert, "mass", value=_fmt(mass))
    ET.SubElement(inert, "inertia", ixx=_fmt(i), ixy="0", ixz="0", iyy=_fmt(i), iyz="0",
                  izz=_fmt(i))


def _fixed(name: str, parent: str, child: str, xyz=(0.0, 0.0, 0.0),
           rpy=(0.0, 0.0, 0.0)) -> ET.Element:
    j = ET.Element("joint", name=name, type="fixed")
    _origin(j, xyz, rpy)
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    return j


def _tool_elements(spec: TorchSpec) -> list[ET.Element]:
    """Torch tube, its tip frame and the camera with its optical frame, on link06."""
    out: list[ET.Element] = []
    torch = ET.Element("link", name="torch")
    for tag in ("visual", "collision"):
        el = ET.SubElement(torch, tag)
        # cylinder axis is z; turn it onto +x and centre it along the tube
        _origin(el, (spec.length / 2, 0.0, 0.0), (0.0, math.pi / 2, 0.0))
        g = ET.SubElement(el, "geometry")
        ET.SubElement(g, "cylinder", radius=_fmt(spec.radius), length=_fmt(spec.length))
        if tag == "visual":
            m = ET.SubElement(el, "material", name="torch_steel")
            ET.SubElement(m, "color", rgba="0.55 0.55 0.6 1")
    _inertial(torch, 0.35, (spec.length / 2, 0.0, 0.0))
    out += [_fixed("torch_mount", "link06", "torch", (spec.flange_offset, 0.0, 0.0)), torch]
    tip = ET.Element("link", name="torch_tip")
    out += [_fixed("torch_tip_joint", "torch", "torch_tip", (spec.length, 0.0, 0.0)), tip]
    # camera housing (RealSense D435-sized box: 90 x 25 x 25 mm, long side across the view)
    pitch = math.radians(spec.camera_pitch_deg)
    cam = _box_link("camera_link", (0.025, 0.09, 0.025), mass=0.072, color="0.1 0.1 0.1 1")
    out += [_fixed("camera_mount", "link06", "camera_link", spec.camera_xyz, (0.0, pitch, 0.0)),
            cam]
    optical = ET.Element("link", name="camera_optical")
    # ROS optical convention: z forward (= camera_link x), x right (= -y), y down (= -z)
    out += [_fixed("camera_optical_joint", "camera_link", "camera_optical", (0.0125, 0.0, 0.0),
                   (-math.pi / 2, 0.0, -math.pi / 2)), optical]
    return out


def _z1_elements(z1_root: ET.Element) -> list[ET.Element]:
    """Z1 links link00..link06 and joints joint1..joint6, copied from example-robot-data."""
    links = {e.get("name"): e for e in z1_root.findall("link")}
    joints = {e.get("name"): e for e in z1_root.findall("joint")}
    out: list[ET.Element] = []
    for name in Z1_LINKS:
        if name not in links:
            raise RobotModelError(f"Z1 URDF has no link {name!r}")
    out.append(copy.deepcopy(links["link00"]))
    for jn, ln in zip(Z1_JOINTS, Z1_LINKS[1:], strict=True):
        out.append(copy.deepcopy(joints[jn]))
        out.append(copy.deepcopy(links[ln]))
    return out


@dataclass(frozen=True)
class SpotSpec:
    """Boston Dynamics Spot's body as collision boxes (dimensions from Spot's public URDF)."""

    body_size: tuple[float, float, float] = (0.85, 0.24, 0.18)  # trunk box [m]
    hip_x: float = 0.29785  # hip joints at +-hip_x along the body [m]
    hip_y: float = 0.055  # hip joints at +-hip_y across the body [m]
    upper_leg_y: float = 0.110945  # lateral offset hip -> upper leg [m]
    upper_leg: float = 0.3205  # upper leg length [m]
    lower_leg: float = 0.3365  # lower leg length, knee to foot centre [m]
    leg_width: float = 0.08  # leg box cross-section [m]
    body_height: float = 0.42  # height of the body frame above the ground [m] (crouched)
    foot_radius: float = 0.035  # [m]
    arm_mount_xyz: tuple[float, float, float] = (0.292, 0.0, 0.09)  # Z1 base on the body top


def _leg_boxes(spec: SpotSpec) -> list[ET.Element]:
    """Each leg: an upper and a lower box, knee behind the hip, foot under the hip."""
    h = spec.body_height - spec.foot_radius  # hip -> foot centre, vertical [m]
    a, b = spec.upper_leg, spec.lower_leg
    if h >= a + b:
        raise RobotModelError(f"Spot legs cannot reach the ground from body_height {h}")
    # angle of the upper leg from the vertical, knee behind (-x) the hip, foot under the hip
    cos_u = (a * a + h * h - b * b) / (2 * a * h)
    th_u = math.acos(max(-1.0, min(1.0, cos_u)))
    knee = (-a * math.sin(th_u), -a * math.cos(th_u))  # (x, z) relative to the hip
    foot = (0.0, -h)
    out: list[ET.Element] = []
    for sx, fb in ((1, "front"), (-1, "rear")):
        for sy, lr in ((1, "left"), (-1, "right")):
            hip = (sx * spec.hip_x, sy * (spec.hip_y + spec.upper_leg_y), 0.0)
            for seg, p0, p1 in (("upper", (0.0, 0.0), knee), ("lower", knee, foot)):
                dx, dz = p1[0] - p0[0], p1[1] - p0[1]
                length = math.hypot(dx, dz)
                mid = (hip[0] + (p0[0] + p1[0]) / 2, hip[1], hip[2] + (p0[1] + p1[1]) / 2)
                pitch = math.atan2(dx, dz)  # rotation about y taking box z onto the segment
                name = f"{fb}_{lr}_{seg}_leg"
                link = _box_link(name, (spec.leg_width, spec.leg_width, length), mass=1.0,
                                 color="0.15 0.15 0.15 1")
                out += [_fixed(f"{name}_joint", "body", name, mid, (0.0, pitch, 0.0)), link]
    return out


def spot_z1_urdf(spot: SpotSpec = SpotSpec(), torch: TorchSpec = TorchSpec()) -> str:  # noqa: B008
    """URDF text of ``spot_z1``: Spot body boxes + Unitree Z1 + torch + hand camera."""
    z1 = ET.parse(erd_robot_file("z1_description/urdf/z1.urdf")).getroot()
    robot = ET.Element("robot", name="spot_z1")
    # the comment names the module's old path on purpose: the URDF text is part of the
    # robot's sha256, which every map records; a new text would make every map stale
    robot.append(ET.Comment(
        " Generated by reachmap.urdfgen (tools/make_urdfs.py); do not edit by hand. "
        "Spot body and legs as collision boxes (standing, crouched to body_height "
        f"{spot.body_height} m), Unitree Z1 from example-robot-data, torch length "
        f"{torch.length} m. "))
    robot.append(_box_link("body", spot.body_size, mass=32.0, color="0.95 0.8 0.05 1"))
    robot.extend(_leg_boxes(spot))
    robot.append(_fixed("arm_mount_joint", "body", "link00", spot.arm_mount_xyz))
    robot.extend(_z1_elements(z1))
    robot.extend(_tool_elements(torch))
    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def b1_z1_urdf(torch: TorchSpec = TorchSpec()) -> str:  # noqa: B008
    """URDF text of ``b1_z1``: example-robot-data's b1-z1.urdf, gripper replaced by torch+camera."""
    root = ET.parse(erd_robot_file("b1_description/urdf/b1-z1.urdf")).getroot()
    drop_links = {"gripperStator", "gripperMover"}
    drop_joints = {"gripperStator", "jointGripper"}
    for el in list(root):
        if el.tag == "link" and el.get("name") in drop_links:
            root.remove(el)
        elif el.tag == "joint" and el.get("name") in drop_joints:
            root.remove(el)
        elif el.tag in ("transmission", "gazebo"):
            root.remove(el)
    root.set("name", "b1_z1")
    root.insert(0, ET.Comment(
        " Generated by reachmap.urdfgen from example-robot-data's b1-z1.urdf: gripper "
        f"replaced by a torch of length {torch.length} m and a hand camera. "))
    root.extend(_tool_elements(torch))
    ET.indent(root, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
