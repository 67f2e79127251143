"""Cameras on any chain: a hand camera (both maps move the arm), a pan-tilt head (R_o moves
the head with the arm stowed, R_m the arm with the head held) and a camera fixed to the
body (R_o moves nothing), on tiny robots built at coarse resolution."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from tiny_robots import OPTICAL_RPY, tiny_toml, tiny_urdf

from reachmap.analysis.validate import recheck_witnesses
from reachmap.builder import BuildConfig, build_maps
from reachmap.config import GridConfig
from reachmap.constraints.nsv import nsv
from reachmap.io.hdf5 import load_map, save_map
from reachmap.model.registry import load_robot, read_robot

HEAD = """<link name="mast"><collision><origin xyz="0 0 0.15" rpy="0 0 0"/><geometry>
<box size="0.03 0.03 0.3"/></geometry></collision></link>
<joint name="mast_fix" type="fixed"><parent link="body"/><child link="mast"/>
<origin xyz="0.15 0 0.05" rpy="0 0 0"/></joint>
<link name="head_pan_link"/>
<joint name="head_pan" type="revolute"><parent link="mast"/><child link="head_pan_link"/>
<origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/>
<limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
<link name="head_tilt_link"><collision><origin xyz="0.02 0 0" rpy="0 0 0"/><geometry>
<box size="0.04 0.08 0.04"/></geometry></collision></link>
<joint name="head_tilt" type="revolute"><parent link="head_pan_link"/>
<child link="head_tilt_link"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
<limit lower="-0.3" upper="1.4" effort="1" velocity="1"/></joint>
</robot>"""

HEAD_CAMERA = f"""parent = "head_tilt_link"
xyz = [0.05, 0.0, 0.0]
rpy = [{OPTICAL_RPY[0]!r}, 0.0, {OPTICAL_RPY[2]!r}]
"""


def _body_camera(pitch_deg: float = 50.0) -> str:
    """A camera on a mast of the body, 0.75 m up, looking forward and down."""
    c, s = math.cos(math.radians(pitch_deg)), math.sin(math.radians(pitch_deg))
    R = np.column_stack([(0.0, -1.0, 0.0), (-s, 0.0, -c), (c, 0.0, -s)])  # x right, z ahead
    rpy = [float(v) for v in pin.rpy.matrixToRpy(R)]
    return f'parent = "body"\nxyz = [0.2, 0.0, 0.75]\nrpy = {rpy!r}\n'


def _robot(folder: Path, camera: str, head: bool, stow: str = ""):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "tiny.urdf").write_text(tiny_urdf().replace("</robot>", HEAD) if head
                                      else tiny_urdf())
    (folder / "tiny.toml").write_text(tiny_toml(camera=camera, extra=stow))
    src = read_robot(str(folder / "tiny.toml"))
    return src, load_robot(src)


def _build(src, robot):
    cfg = BuildConfig(grid=GridConfig(resolution=0.05, r_min=0.2, r_max=0.25, r_step=0.05),
                      n_samples=20_000)
    return build_maps(robot, src.urdf_text, src.toml_text, src.sha256, cfg)


@pytest.fixture(scope="module")
def head_robot(tmp_path_factory):
    """(source, robot) of the pan-tilt head robot (no build)."""
    stow = '[stow_joints]\nj2 = -0.5\nhead_tilt = 0.7\n'
    return _robot(tmp_path_factory.mktemp("head"), HEAD_CAMERA, head=True, stow=stow)


@pytest.fixture(scope="module")
def body_robot(tmp_path_factory):
    """(source, robot) of the robot with a camera on the body (no build)."""
    return _robot(tmp_path_factory.mktemp("body"), _body_camera(), head=False)


@pytest.fixture(scope="module")
def head(head_robot):
    src, robot = head_robot
    return src, robot, _build(src, robot)


@pytest.fixture(scope="module")
def body(body_robot):
    src, robot = body_robot
    return src, robot, _build(src, robot)


def test_each_map_solves_over_its_chain(head_robot):
    _, robot = head_robot
    assert robot.map_joints("manipulation") == ("j1", "j2", "j3")
    assert robot.map_joints("observation") == ("head_pan", "head_tilt")
    rm, ro = robot.for_map("manipulation"), robot.for_map("observation")
    st = robot.q_stow()
    assert st[robot.joint_names.index("j2")] == -0.5  # [stow_joints]
    assert st[robot.joint_names.index("head_tilt")] == 0.7
    assert st[robot.joint_names.index("j1")] == 0.0  # mid-range of [-2.5, 2.5]
    frozen_o = [robot.joint_names.index(n) for n in ("j1", "j2", "j3")]
    assert np.array_equal(ro.chain.lower[frozen_o], st[frozen_o])
    assert np.array_equal(ro.chain.upper[frozen_o], st[frozen_o])
    hd = [robot.joint_names.index(n) for n in ("head_pan", "head_tilt")]
    assert np.array_equal(rm.chain.lower[hd], rm.chain.upper[hd])
    assert np.array_equal(ro.chain.lower[hd], robot.chain.lower[hd])


@pytest.mark.slow  # a build and the re-check of its witnesses
def test_a_head_camera_map_holds_the_arm_stowed_and_its_witnesses_hold(head, tmp_path):
    src, robot, m = head
    assert m.moving_joints("manipulation") == ("j1", "j2", "j3")
    assert m.moving_joints("observation") == ("head_pan", "head_tilt")
    st = robot.q_stow()
    Wo = m.observation.q[m.observation.feasible]
    Wm = m.manipulation.q[m.manipulation.feasible]
    assert len(Wo) > 50 and len(Wm) > 20
    assert np.array_equal(Wo[:, :3], np.broadcast_to(st[:3], Wo[:, :3].shape))  # arm stowed
    assert np.array_equal(Wm[:, 3:], np.broadcast_to(st[3:], Wm[:, 3:].shape))  # head held
    assert np.ptp(Wo[:, 3]) > 0.5 and np.ptp(Wm[:, 0]) > 0.5  # the chains do move
    # every witness re-checked independently (Pinocchio FK, coal) from the file alone
    back = load_map(save_map(m, tmp_path / "head.h5"))
    assert back.moving_joints("observation") == ("head_pan", "head_tilt")
    rep = recheck_witnesses(back)
    assert rep.ok, rep.describe()


@pytest.mark.slow  # a build, and NSV on every cell
def test_a_body_camera_needs_no_joint_and_its_map_is_the_closed_form(body):
    """R_o of a camera fixed to the body is where NSV holds for that one camera pose: the
    build (every joint held at its stow value) against NSV evaluated on every cell."""
    _, robot, m = body
    assert robot.camera.joint == -1 and robot.map_joints("observation") == ()
    assert m.moving_joints("observation") == ()
    o = m.observation
    T = robot.frame_pose(robot.q_stow(), robot.camera)
    st = robot.q_stow()
    for k, r in enumerate(o.r):
        want = np.array([[nsv(T, robot.config.camera, np.array([x, y]), float(r),
                              robot.config.task.delta) for y in o.y] for x in o.x])
        got = o.feasible[k]
        assert want.sum() > 20
        assert np.array_equal(got, want), (k, int(got.sum()), int(want.sum()))
        assert np.array_equal(o.q[k][got], np.broadcast_to(st, (int(got.sum()), len(st))))
    assert m.manipulation.feasible.sum() > 20  # the arm's own map is unaffected


def test_a_hand_camera_robot_is_unchanged(spot):
    """The built-in robot's camera is on the arm: both maps move every joint, and
    for_map returns the robot itself (the default map's build path is the old one)."""
    assert spot.map_joints("manipulation") == spot.map_joints("observation") == spot.joint_names
    assert spot.for_map("manipulation") is spot and spot.for_map("observation") is spot


def test_robot_check_reports_the_camera_chain_and_no_tool_alignment_for_a_head(head_robot):
    from reachmap.model.check import check_robot

    src, robot = head_robot
    rep = check_robot(src, robot)
    assert [j.name for j in rep.camera_joints] == ["head_pan", "head_tilt"]
    assert not [w for w in rep.warnings if "look along the tool" in w]
    text = "\n".join(rep.lines())
    assert "head_pan" in text and "head_tilt" in text


def test_the_turn_pass_turns_the_first_revolute_joint_of_the_camera_chain(head_robot, body_robot,
                                                                         spot):
    from reachmap.builder._context import _Build

    def turn_joint(robot):
        b = _Build.__new__(_Build)  # only what turn_joint reads
        b.robot, b.cfg = robot, BuildConfig()
        return b.turn_joint()

    assert turn_joint(spot) == 0  # a hand camera: the arm's base (the default map's)
    _, robot = head_robot
    assert robot.joint_names[turn_joint(robot)] == "head_pan"
    _, robot = body_robot
    assert turn_joint(robot) is None  # a body camera: nothing to turn
