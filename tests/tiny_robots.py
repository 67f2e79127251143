"""Tiny robots for the tests of mounts, checks and ``reachmap robot``: a box body, optional
legs (fixed or revolute joints to lock), a 3-joint arm (yaw, pitch, roll) ending in a
``flange`` link, written as URDF and TOML text into a folder."""

from __future__ import annotations

import math
from pathlib import Path

BODY = (0.4, 0.2, 0.1)  # body box [m]
LEG = 0.3  # leg box length below the hip [m]
HIP_Z = -0.05  # hips at the body's bottom face [m]
ARM_BASE = (0.1, 0.0, 0.05)  # arm base on the body top [m]
UPPER = 0.3  # arm link length along x [m]


def _box(size, xyz=(0, 0, 0), rpy=(0, 0, 0)) -> str:
    o = f'<origin xyz="{" ".join(map(repr, xyz))}" rpy="{" ".join(map(repr, rpy))}"/>'
    return (f"<collision>{o}<geometry><box size=\"{' '.join(map(repr, size))}\"/></geometry>"
            "</collision>")


def tiny_urdf(legs: str = "none", short_leg: float = 0.0, arm_y: float = 0.0,
              sphere_feet: bool = False, roll_axis: str = "1 0 0") -> str:
    """URDF text: body box; legs "none", "fixed" (fixed joints) or "revolute" (hip pitch
    joints FL_hip .. RR_hip to lock); ``short_leg`` [m] shortens the front-left leg;
    ``arm_y`` [m] moves the arm base sideways (breaks the mirror symmetry); the arm is
    joints j1 (yaw, z), j2 (pitch, y), j3 (roll about ``roll_axis``) to ``flange``."""
    parts = [f'<robot name="tiny"><link name="body">{_box(BODY)}</link>']
    if legs != "none":
        for name, sx, sy in (("FL", 1, 1), ("FR", 1, -1), ("RL", -1, 1), ("RR", -1, -1)):
            length = LEG - (short_leg if name == "FL" else 0.0)
            hip = (sx * 0.15, sy * 0.08, HIP_Z)
            geo = _box((0.04, 0.04, length), (0.0, 0.0, -length / 2))
            if sphere_feet:
                geo += (f'<collision><origin xyz="0 0 {-length!r}" rpy="0 0 0"/><geometry>'
                        '<sphere radius="0.02"/></geometry></collision>')
            kind = "fixed" if legs == "fixed" else "revolute"
            lim = '<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/>' \
                if kind == "revolute" else ""
            parts.append(f'<link name="{name}_leg">{geo}</link>'
                         f'<joint name="{name}_hip" type="{kind}"><parent link="body"/>'
                         f'<child link="{name}_leg"/><origin xyz="{hip[0]} {hip[1]} {hip[2]}"'
                         f' rpy="0 0 0"/>{lim}</joint>')
    parts.append(f'<link name="arm_base"><collision><origin xyz="0 0 0.02" rpy="0 0 0"/>'
                 '<geometry><cylinder radius="0.04" length="0.04"/></geometry></collision>'
                 '</link><joint name="arm_fix" type="fixed"><parent link="body"/>'
                 f'<child link="arm_base"/><origin xyz="{ARM_BASE[0]} {arm_y} {ARM_BASE[2]}"'
                 ' rpy="0 0 0"/></joint>')
    arm = [("j1", "arm_base", "l1", "0 0 0.04", "0 0 1", -2.5, 2.5, _box((0.05, 0.05, 0.1),
                                                                         (0, 0, 0.05))),
           ("j2", "l1", "l2", "0 0 0.1", "0 1 0", -1.5, 1.5,
            _box((UPPER, 0.04, 0.04), (UPPER / 2, 0, 0))),
           ("j3", "l2", "flange", f"{UPPER} 0 0", roll_axis, -2.0, 2.0,
            _box((0.03, 0.05, 0.05), (0.015, 0, 0)))]
    for jn, parent, child, xyz, axis, lo, hi, geo in arm:
        parts.append(f'<link name="{child}">{geo}</link><joint name="{jn}" type="revolute">'
                     f'<parent link="{parent}"/><child link="{child}"/>'
                     f'<origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>'
                     f'<limit lower="{lo}" upper="{hi}" effort="1" velocity="1"/></joint>')
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


OPTICAL_RPY = (-math.pi / 2, 0.0, -math.pi / 2)  # optical frame looking along parent +x

CAMERA_INTRINSICS = """width = 640
height = 480
fx = 600.0
fy = 600.0
cx = 320.0
cy = 240.0
"""


def tiny_toml(urdf: str = "tiny.urdf", body_height: str = '"auto"', locked: str = "",
              tool: str | None = None, camera: str | None = None, extra: str = "",
              intrinsics: str = CAMERA_INTRINSICS) -> str:
    """A TOML for :func:`tiny_urdf`: a tool mount on the flange (0.2 m along x) and a
    camera mount 4 cm above it looking along the tool, unless replaced."""
    tool = tool if tool is not None else """[tool]
parent = "flange"
xyz = [0.03, 0.0, 0.0]
axis = [1.0, 0.0, 0.0]
length = 0.2
radius = 0.01
"""
    camera = camera if camera is not None else f"""parent = "flange"
xyz = [0.03, 0.0, 0.04]
rpy = [{OPTICAL_RPY[0]!r}, 0.0, {OPTICAL_RPY[2]!r}]
size = [0.02, 0.06, 0.02]
"""
    return f"""name = "tiny"
urdf = "{urdf}"
body_height = {body_height}
arm_mount = "arm_base"
{extra}
{tool}
[camera]
{intrinsics}{camera}
[locked_joints]
{locked}
"""


def write_robot(folder: Path, urdf_text: str | None = None, **toml_kw) -> Path:
    """Write ``tiny.urdf`` and ``tiny.toml`` into ``folder``; returns the TOML's path."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "tiny.urdf").write_text(urdf_text if urdf_text is not None else tiny_urdf())
    p = folder / "tiny.toml"
    p.write_text(tiny_toml(**toml_kw))
    return p
