"""The worked robot of docs/new-robot.md: docs/robots/tiago_torch.toml (example-robot-data's
Tiago, a torch in the hand, the head's Xtion as the camera, the torso on both chains) checks
clean and builds at coarse resolution; R_o's witnesses move only the torso and the head (the
arm held tucked at its [stow_joints] values), R_m's only the torso and the arm (the head
held), and every witness passes the independent re-check."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reachmap.analysis.validate import recheck_witnesses
from reachmap.builder import BuildConfig, build_maps
from reachmap.config import GridConfig
from reachmap.model.check import check_robot
from reachmap.model.registry import load_robot, read_robot

ROBOTS = Path(__file__).resolve().parents[1] / "docs" / "robots"
TOML = ROBOTS / "tiago_torch.toml"
ARM = tuple(f"arm_{k}_joint" for k in range(1, 8))
HEAD = ("head_1_joint", "head_2_joint")
TORSO = "torso_lift_joint"


@pytest.fixture(scope="module")
def tiago():
    """(source, robot) of the committed TOML."""
    src = read_robot(str(TOML))
    return src, load_robot(src)


def test_the_worked_toml_checks_clean_with_a_chain_per_map(tiago):
    src, robot = tiago
    report = check_robot(src, robot)
    assert report.warnings == []
    assert abs(report.body_height) < 1e-3  # base_footprint on the ground, wheels touch
    assert any(n.startswith("wheel_") for n in report.touching)
    assert robot.map_joints("manipulation") == (TORSO, *ARM)
    assert robot.map_joints("observation") == (TORSO, *HEAD)
    assert robot.camera.name == "xtion_rgb_optical_frame" and robot.tool.name == "torch_tip"
    st = robot.q_stow()
    stow = dict(zip(robot.joint_names, st, strict=True))
    assert stow["arm_4_joint"] == 1.94 and stow["head_2_joint"] == 0.0  # [stow_joints]
    assert not robot.collides(st[None])[0]  # the tucked pose itself is collision-free


def test_the_second_example_floats_on_its_unmodelled_cart():
    """docs/robots/ur5_flange_camera.toml: a hand camera on a UR5 whose base is 0.6 m up;
    the one warning is the one the guide explains (nothing touches the ground)."""
    src = read_robot(str(ROBOTS / "ur5_flange_camera.toml"))
    robot = load_robot(src)
    report = check_robot(src, robot)
    assert robot.map_joints("observation") == robot.map_joints("manipulation")
    assert len(robot.joint_names) == 6 and report.camera_tool_angle_deg < 1.0
    assert len(report.warnings) == 1 and "no body geometry touches the ground" in \
        report.warnings[0], report.warnings


@pytest.mark.slow
def test_the_worked_robot_builds_and_every_witness_holds(tiago, monkeypatch):
    src, robot = tiago
    # the build's clearance summary measures coal distances on the meshes (no hulls, up to
    # 15 s per map): a small sample keeps the test short; the re-check below measures all
    monkeypatch.setattr("reachmap.builder._pipeline.CLEARANCE_SAMPLES", 20)
    cfg = BuildConfig(grid=GridConfig(resolution=0.10, r_min=0.3, r_max=0.3, r_step=0.1),
                      n_samples=10_000)
    m = build_maps(robot, src.urdf_text, src.toml_text, src.sha256, cfg)
    assert m.moving_joints("manipulation") == (TORSO, *ARM)
    assert m.moving_joints("observation") == (TORSO, *HEAD)
    names = list(robot.joint_names)
    arm = [names.index(n) for n in ARM]
    head = [names.index(n) for n in HEAD]
    torso = names.index(TORSO)
    st = robot.q_stow()
    Wo = m.observation.q[m.observation.feasible]  # (n_o, nq)
    Wm = m.manipulation.q[m.manipulation.feasible]  # (n_m, nq)
    assert len(Wo) > 50 and len(Wm) > 20, (len(Wo), len(Wm))
    assert np.array_equal(Wo[:, arm], np.broadcast_to(st[arm], (len(Wo), len(arm))))
    assert np.array_equal(Wm[:, head], np.broadcast_to(st[head], (len(Wm), len(head))))
    # the chains do move: the head pans and tilts, the arm's base turns, the torso lifts
    assert np.ptp(Wo[:, head[0]]) > 0.5 and np.ptp(Wo[:, head[1]]) > 0.2
    assert np.ptp(Wm[:, arm[0]]) > 0.5 and np.ptp(Wo[:, torso]) > 0.05
    # every witness: FK, constraints, coal collisions and signed distances (on the meshes'
    # convex hulls first: the same values, far fewer mesh queries)
    rep = recheck_witnesses(m, distance_samples=None, hulls=True)
    assert rep.ok, rep.describe()
