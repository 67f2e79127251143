"""``check_robot`` (issue 22, item 4): errors raised, warnings returned, on tiny robots;
the mirror verdict with its reason and its offset; the picture."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tiny_robots import CAMERA_INTRINSICS, OPTICAL_RPY, tiny_urdf, write_robot

from reachmap.errors import FrameNotFound, RobotModelError
from reachmap.model import mounts
from reachmap.model.check import check_robot

LEGS = dict(legs="fixed")


def _check(tmp_path, urdf=None, **kw):
    return check_robot(str(write_robot(tmp_path, urdf, **kw)))


def test_a_clean_robot_has_no_warning(tmp_path):
    rep = _check(tmp_path, tiny_urdf(**LEGS))
    assert rep.warnings == []
    assert rep.body_height == pytest.approx(0.35) and rep.body_height_given == "auto"
    assert rep.touching == ("FL_leg_0", "FR_leg_0", "RL_leg_0", "RR_leg_0")
    assert [j.name for j in rep.tool_joints] == ["j1", "j2", "j3"]
    assert [j.name for j in rep.camera_joints] == ["j1", "j2", "j3"]
    assert rep.tool_joints[1].lower == -1.5 and rep.tool_joints[1].kind == "revolute"
    text = "\n".join(rep.lines())
    assert "body height 0.3500 m (auto)" in text and "j2 (revolute) [-85.9, +85.9] deg" in text
    assert "symmetric about the x-z plane of B: yes" in text


def test_body_below_the_ground_is_an_error_naming_the_geometry_and_depth(tmp_path):
    with pytest.raises(RobotModelError) as ei:
        _check(tmp_path, tiny_urdf(**LEGS), body_height="0.30")
    msg = str(ei.value)
    assert "'FL_leg_0'" in msg and "50.0 mm below the ground" in msg and "0.3500" in msg
    assert "\n" not in msg
    # within 1 mm is touching, not an error
    rep = _check(tmp_path, tiny_urdf(**LEGS), body_height="0.3495")
    assert len(rep.touching) == 4


def test_nothing_touching_is_a_warning(tmp_path):
    rep = _check(tmp_path, tiny_urdf(**LEGS), body_height="0.36")
    assert len(rep.warnings) == 1
    assert "no body geometry touches the ground" in rep.warnings[0]
    assert "10.0 mm above" in rep.warnings[0] and "0.3500" in rep.warnings[0]


def test_a_foot_that_does_not_touch_is_a_warning(tmp_path):
    rep = _check(tmp_path, tiny_urdf(legs="fixed", short_leg=0.02))
    assert rep.warnings == ["foot 'FL_leg_0' (under 'FL_leg') does not touch the ground: "
                            "20.0 mm above it"]


def test_locked_legs_are_feet_too(tmp_path):
    locked = "FL_hip = 0.0\nFR_hip = 0.0\nRL_hip = 0.0\nRR_hip = 0.3\n"
    rep = _check(tmp_path, tiny_urdf(legs="revolute"), locked=locked)
    assert len(rep.warnings) == 1 and "'RR_leg_0'" in rep.warnings[0]


def test_a_missing_frame_is_an_error(tmp_path):
    p = write_robot(tmp_path)
    p.write_text(p.read_text().replace('arm_mount = "arm_base"', 'arm_mount = "nope"'))
    with pytest.raises(FrameNotFound, match="'nope'"):
        check_robot(str(p))


def test_a_camera_not_looking_along_the_tool_is_a_warning(tmp_path):
    cam = f'parent = "flange"\nxyz = [0.03, 0.0, 0.04]\nrpy = [{OPTICAL_RPY[0]!r}, 0.0, 0.0]\n'
    rep = _check(tmp_path, camera=cam)
    assert len(rep.warnings) == 1
    assert "does not look along the tool" in rep.warnings[0] and "90.0 deg" in rep.warnings[0]
    assert rep.camera_tool_angle_deg == pytest.approx(90.0)


@pytest.mark.parametrize("change, needle", [
    (("fy = 600.0", "fy = 700.0"), "differ by 14 %"),
    (("cx = 320.0", "cx = 100.0"), "far from the image centre"),
    (("fx = 600.0\nfy = 600.0", "fx = 50.0\nfy = 50.0"), "outside 20..150 deg"),
    (("fx = 600.0\nfy = 600.0", "fx = 3000.0\nfy = 3000.0"), "horizontal field of view 12.2"),
])
def test_odd_intrinsics_are_warnings(tmp_path, change, needle):
    rep = _check(tmp_path, intrinsics=CAMERA_INTRINSICS.replace(*change))
    assert any(needle in w for w in rep.warnings), rep.warnings


def test_an_arm_that_touches_the_ground_at_its_reference_is_a_warning(tmp_path):
    urdf = tiny_urdf().replace('lower="-1.5" upper="1.5"', 'lower="1.0" upper="2.0"')
    rep = _check(tmp_path, urdf)
    assert any("touch the ground, so their ground collisions are never checked" in w
               for w in rep.warnings), rep.warnings


def _turned_camera(angle: float) -> str:
    """The camera of tiny_toml turned by ``angle`` about the flange's x axis (the roll
    joint's axis, which the tool lies on)."""
    c, s = math.cos(angle), math.sin(angle)
    Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    xyz = [float(v) for v in Rx @ [0.03, 0.0, 0.04]]
    rpy = mounts.matrix_rpy(Rx @ mounts.rpy_matrix(OPTICAL_RPY))
    return (f'parent = "flange"\nxyz = [{xyz[0]!r}, {xyz[1]!r}, {xyz[2]!r}]\n'
            f'rpy = [{rpy[0]!r}, {rpy[1]!r}, {rpy[2]!r}]\n')


def test_symmetry_up_to_a_joint_offset_is_found_and_reported(tmp_path):
    """The issue's case: the camera mounted 90 deg about the torch axis from a symmetric
    placement is the same robot up to a shift of the last joint."""
    rep = _check(tmp_path, camera=_turned_camera(math.pi / 2))
    v = rep.symmetry
    assert not v.symmetric and v.with_offset
    assert abs(abs(v.offset[2]) - math.pi) < 1e-9 and not np.any(v.offset[:2])
    assert "offset of joint 'j3' by" in v.reason and "180.0 deg" in v.reason
    assert "'camera_optical' does not mirror" in v.reason
    line = [ln for ln in rep.lines() if "symmetric" in ln][0]
    assert "up to a joint offset" in line


def test_asymmetry_names_its_reason(tmp_path):
    rep = _check(tmp_path, tiny_urdf(arm_y=0.02))
    assert rep.symmetry.signs is None
    assert "joint 'j1' is off the x-z plane" in rep.symmetry.reason
    assert "20.0 mm" in rep.symmetry.reason
    assert "has no mirror image" in rep.body_symmetry and "'arm_base_0'" in rep.body_symmetry
    rep = _check(tmp_path, tiny_urdf(roll_axis="1 0.2 0"))
    assert "joint 'j3' has its axis" in rep.symmetry.reason


def test_builtin_robots_check(spot, b1):
    from reachmap.model.registry import read_robot

    rep = check_robot(read_robot("spot_z1"), spot)
    assert rep.symmetry.symmetric and len(rep.warnings) == 1
    assert "3.4 mm above" in rep.warnings[0]  # the crouched boxes' feet hover
    rep = check_robot(read_robot("b1_z1"), b1)
    assert rep.warnings == [] and set(rep.touching) == {"FL_foot_0", "FR_foot_0",
                                                        "RL_foot_0", "RR_foot_0"}


def test_the_picture_has_a_side_and_a_top_view(tmp_path):
    from reachmap.model.registry import load_robot
    from reachmap.viz.robot import footprint, plot_robot

    robot = load_robot(str(write_robot(tmp_path, tiny_urdf(**LEGS))))
    q = np.array([0.0, 1.0, 0.0])  # pitched down: the camera sees the ground
    fig = plot_robot(robot, q)
    assert [a.get_title() for a in fig.axes[:2]] == ["side view", "top view"]
    fp = footprint(robot.frame_pose(q, robot.camera), robot.config.camera)
    assert fp is not None and fp.shape == (4, 2)
    out = tmp_path / "robot.png"
    fig.savefig(out, dpi=50)
    assert out.stat().st_size > 5000
