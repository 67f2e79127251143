"""Mounts in the robot TOML (issue 22, item 1): tools and cameras added to the URDF, URDFs
from packages, the auto body height, joints that must be locked, the texts a map stores."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from tiny_robots import OPTICAL_RPY, tiny_toml, tiny_urdf, write_robot

from reachmap.config import RobotConfig
from reachmap.errors import ConfigError, FrameNotFound, RobotModelError
from reachmap.model import mounts
from reachmap.model.registry import load_robot, parse_toml, read_robot, robot_from_texts
from reachmap.model.urdfgen import TorchSpec

LEGS_LOCKED = "FL_hip = 0.0\nFR_hip = 0.0\nRL_hip = 0.0\nRR_hip = 0.0\n"
ERD_UR5 = "example-robot-data:robots/ur_description/urdf/ur5_robot.urdf"


def _pose(robot, q, frame):
    return robot.frame_pose(q, frame)


def test_tool_and_camera_mounts_add_frames_and_geometry(tmp_path):
    """The tip is at xyz + length * R(rpy) axis of the parent, with the tool frame's
    orientation; the optical frame at xyz/rpy; the cylinder and box are collision shapes."""
    rpy = (0.1, -0.2, 0.3)
    tool = f"""[tool]
parent = "flange"
xyz = [0.03, 0.01, -0.02]
rpy = [{rpy[0]}, {rpy[1]}, {rpy[2]}]
axis = [0.0, 0.0, 2.0]
length = 0.2
radius = 0.01
"""
    src = read_robot(str(write_robot(tmp_path, tool=tool)))
    robot = load_robot(src)
    q = np.array([0.3, -0.4, 0.5])
    F = _pose(robot, q, "flange")
    R = mounts.rpy_matrix(rpy)
    tip = F[:3, :3] @ (np.array([0.03, 0.01, -0.02]) + 0.2 * R @ [0, 0, 1.0]) + F[:3, 3]
    T = _pose(robot, q, robot.tool)
    np.testing.assert_allclose(T[:3, 3], tip, atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], F[:3, :3] @ R, atol=1e-12)
    np.testing.assert_allclose(robot.tool_axis, [0, 0, 1.0])
    C = _pose(robot, q, robot.camera)
    np.testing.assert_allclose(C[:3, :3], F[:3, :3] @ mounts.rpy_matrix(OPTICAL_RPY),
                               atol=1e-12)
    np.testing.assert_allclose(C[:3, 3], F[:3, :3] @ [0.03, 0, 0.04] + F[:3, 3], atol=1e-12)
    geoms = {o.name: o.geometry for o in robot.geom.geometryObjects}
    assert geoms["tool_0"].radius == 0.01 and geoms["tool_0"].halfLength == pytest.approx(0.1)
    np.testing.assert_allclose(geoms["camera_optical_0"].halfSide, [0.03, 0.01, 0.01])
    # the cylinder runs from the tool's start to its tip
    data = robot.model.createData()
    gd = pin.GeometryData(robot.geom)
    pin.updateGeometryPlacements(robot.model, data, robot.geom, gd, q)
    k = [o.name for o in robot.geom.geometryObjects].index("tool_0")
    M = gd.oMg[k]
    ends = [M.translation + s * 0.1 * M.rotation[:, 2] for s in (-1, 1)]
    start = F[:3, :3] @ [0.03, 0.01, -0.02] + F[:3, 3] - [0, 0, robot.config.body_height]
    got = sorted(ends, key=lambda e: np.linalg.norm(e - start))
    np.testing.assert_allclose(got[0], start, atol=1e-12)
    np.testing.assert_allclose(got[1], tip - [0, 0, robot.config.body_height], atol=1e-12)
    # the effective URDF is XML with the mounts as elements
    root = ET.fromstring(src.urdf_text)
    assert {"tool", "tool_tip", "camera_optical"} <= {e.get("name") for e in root.iter("link")}
    assert "tool_tip" not in src.given_urdf


def _spot_without_torch() -> str:
    root = ET.fromstring(read_robot("spot_z1").urdf_text)
    drop = {"torch", "torch_tip", "camera_link", "camera_optical", "torch_mount",
            "torch_tip_joint", "camera_mount", "camera_optical_joint"}
    for el in list(root):
        if el.tag in ("link", "joint") and el.get("name") in drop:
            root.remove(el)
    return ET.tostring(root, encoding="unicode")


def test_spot_torch_and_camera_as_mounts_match_the_builtin_frames(tmp_path, spot):
    """spot_z1's torch and camera (urdfgen.TorchSpec on link06) written as mounts give the
    built-in tool and camera poses and tool axis to 1e-12."""
    t = TorchSpec()
    cx, cy, cz = t.camera_xyz
    (tmp_path / "spot_bare.urdf").write_text(_spot_without_torch())
    text = read_robot("spot_z1").toml_text
    text = text.replace('urdf = "spot_z1.urdf"', 'urdf = "spot_bare.urdf"')
    lines = [ln for ln in text.splitlines()
             if not ln.startswith(("tool_frame", "tool_axis", "camera_frame"))]
    text = "\n".join(lines).replace("[camera]", f"""[tool]
name = "torch"
parent = "link06"
xyz = [{t.flange_offset}, 0.0, 0.0]
axis = [1.0, 0.0, 0.0]
length = {t.length}
radius = {t.radius}

[camera]
parent = "link06"
xyz = [{cx + 0.0125}, {cy}, {cz}]
rpy = [{-math.pi / 2!r}, 0.0, {-math.pi / 2!r}]
size = [0.025, 0.09, 0.025]
box_xyz = [0.0, 0.0, -0.0125]""")
    (tmp_path / "spot_mounts.toml").write_text(text)
    src = read_robot(str(tmp_path / "spot_mounts.toml"))
    robot = load_robot(src)
    assert robot.config.tool_frame == "torch_tip" and robot.joint_names == spot.joint_names
    np.testing.assert_array_equal(robot.tool_axis, spot.tool_axis)
    rng = np.random.default_rng(2)
    for q in [spot.q_reference(), *rng.uniform(spot.chain.lower, spot.chain.upper, (5, 6))]:
        for a, b in ((robot.tool, spot.tool), (robot.camera, spot.camera)):
            np.testing.assert_allclose(robot.frame_pose(q, a), spot.frame_pose(q, b),
                                       atol=1e-12, rtol=0)
    # the camera box is where the built-in's is
    boxes = {o.name: o for o in robot.geom.geometryObjects}
    np.testing.assert_allclose(boxes["camera_optical_0"].geometry.halfSide,
                               [0.045, 0.0125, 0.0125])


def test_builtin_robots_are_read_unchanged():
    """No mount, a numeric height: the texts a map stores are the files (sha256 pinned:
    every default map records it)."""
    src = read_robot("spot_z1")
    assert src.urdf_text == src.given_urdf and src.toml_text == src.given_toml
    assert src.sha256 == "cf16acfc1b520bc79129efcdd0bd669d4baaa79fe0a21cbcf2f8cbed7be0c48d"
    assert src.config == src.given and src.config.resolved


@pytest.mark.parametrize("change, needle", [
    ('tool_frame = "flange"\n', "two forms of the tool"),
    ('camera_frame = "flange"\n', "two forms of the camera"),
])
def test_both_forms_of_a_mount_are_an_error(tmp_path, change, needle):
    p = write_robot(tmp_path, extra=change)
    with pytest.raises(ConfigError, match=needle) as ei:
        read_robot(str(p))
    assert "\n" not in str(ei.value)


def test_neither_form_names_both(tmp_path):
    p = write_robot(tmp_path, tool="")
    with pytest.raises(ConfigError, match=r"tool_frame.*\[tool\]"):
        read_robot(str(p))


def test_mount_parent_must_exist(tmp_path):
    p = write_robot(tmp_path, tool='[tool]\nparent = "wrist"\naxis = [1, 0, 0]\nlength = 0.1\n')
    with pytest.raises(FrameNotFound, match="'wrist'.*flange"):
        read_robot(str(p))


def test_mount_name_clash_is_an_error(tmp_path):
    p = write_robot(tmp_path, tool='[tool]\nname = "l2"\nparent = "flange"\naxis = [1, 0, 0]\n'
                                   'length = 0.1\n')
    with pytest.raises(RobotModelError, match=r"already has a link or joint 'l2'"):
        read_robot(str(p))


def test_unlisted_joints_are_an_error_naming_them_and_the_line(tmp_path):
    p = write_robot(tmp_path, tiny_urdf(legs="revolute"), locked="FL_hip = 0.0\n")
    with pytest.raises(RobotModelError) as ei:
        read_robot(str(p))
    msg = str(ei.value)
    assert "\n" not in msg
    assert "FR_hip, RL_hip, RR_hip" in msg and "FL_hip, " not in msg
    assert "[locked_joints]: FR_hip = 0.0" in msg and 'unlisted_joints = "lock_at_zero"' in msg


def test_lock_at_zero_locks_them_and_says_so(tmp_path):
    p = write_robot(tmp_path, tiny_urdf(legs="revolute"), locked="FL_hip = 0.1\n",
                    extra='unlisted_joints = "lock_at_zero"\n')
    src = read_robot(str(p))
    assert src.config.locked_joints == {"FL_hip": 0.1, "FR_hip": 0.0, "RL_hip": 0.0,
                                        "RR_hip": 0.0}
    assert "lock_at_zero" in src.toml_text.split("# the TOML as written")[0]
    assert load_robot(src).joint_names == ("j1", "j2", "j3")


def test_auto_height_puts_the_lowest_point_on_the_ground(tmp_path):
    """Boxes, spheres, tilted legs: the lowest point of the geometry fixed to the body."""
    a = 0.4  # hip pitch of every leg [rad]: the leg box tilts, a corner goes lowest
    locked = "".join(f"{n}_hip = {a}\n" for n in ("FL", "FR", "RL", "RR"))
    src = read_robot(str(write_robot(tmp_path, tiny_urdf(legs="revolute"), locked=locked)))
    # box (0.04, 0.04, 0.3) from the hip down, pitched by a about y
    want = 0.05 + 0.3 * math.cos(a) + 0.02 * math.sin(a)
    assert src.config.body_height == pytest.approx(want, abs=1e-12)
    assert not src.config.auto_height and src.given.auto_height
    assert f"body_height = {src.config.body_height!r}" in src.toml_text
    src2 = read_robot(str(write_robot(tmp_path / "s", tiny_urdf(legs="fixed",
                                                                 sphere_feet=True))))
    assert src2.config.body_height == pytest.approx(0.05 + 0.3 + 0.02, abs=1e-12)


def test_auto_height_of_a_mesh_uses_its_vertices(tmp_path):
    """A body that is an STL mesh (a tetrahedron): its lowest vertex touches the ground."""
    stl = ["solid t"]
    V = [(0.0, 0.0, -0.31), (0.2, 0.0, 0.0), (0.0, 0.2, 0.0), (0.0, 0.0, 0.1)]
    for f in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
        stl += ["facet normal 0 0 0", "outer loop"]
        stl += [f"vertex {V[i][0]} {V[i][1]} {V[i][2]}" for i in f]
        stl += ["endloop", "endfacet"]
    (tmp_path / "body.stl").write_text("\n".join(stl + ["endsolid t"]) + "\n")
    urdf = tiny_urdf().replace(
        '<link name="body"><collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry>'
        '<box size="0.4 0.2 0.1"/></geometry></collision></link>',
        f'<link name="body"><collision><origin xyz="0 0 -0.02" rpy="0 0 0"/><geometry>'
        f'<mesh filename="{tmp_path / "body.stl"}"/></geometry></collision></link>')
    assert "body.stl" in urdf
    src = read_robot(str(write_robot(tmp_path, urdf)))
    assert src.config.body_height == pytest.approx(0.33, abs=1e-6)  # float32 vertices


def test_resolved_texts_rebuild_the_same_robot(tmp_path):
    """A map stores the effective URDF and the resolved TOML: they alone rebuild the robot
    (no mounts left to add), and the sha256 covers them."""
    from reachmap.io.hdf5 import robot_sha256

    src = read_robot(str(write_robot(tmp_path, tiny_urdf(legs="revolute"),
                                     locked=LEGS_LOCKED)))
    cfg = parse_toml(src.toml_text, "map")
    assert cfg.resolved and cfg == src.config
    assert src.sha256 == robot_sha256(src.urdf_text, src.toml_text)
    r1, r2 = load_robot(src), robot_from_texts(src.urdf_text, src.toml_text)
    q = np.array([0.2, 0.3, -0.4])
    for f in ("tool_tip", "camera_optical"):
        np.testing.assert_array_equal(r1.frame_pose(q, f), r2.frame_pose(q, f))
    assert r2.urdf_text == src.urdf_text


def test_config_round_trips_with_mounts(tmp_path):
    src = read_robot(str(write_robot(tmp_path)))
    g = src.given
    assert g.tool is not None and g.camera_mount is not None and g.auto_height
    assert RobotConfig.from_dict(g.to_dict()) == g
    assert "tool" not in src.config.to_dict() and "parent" not in src.config.to_dict()["camera"]


def test_bad_mount_values_name_the_key(tmp_path):
    for tool, needle in (('[tool]\nparent = "flange"\naxis = [0, 0, 0]\nlength = 0.1\n', "axis"),
                         ('[tool]\nparent = "flange"\naxis = [1, 0, 0]\nlength = -1\n',
                          "length"),
                         ('[tool]\nparent = "flange"\naxis = [1, 0, 0]\nlength = 0.1\n'
                          'colour = 1\n', "unknown parameter")):
        with pytest.raises(ConfigError, match=needle):
            read_robot(str(write_robot(tmp_path, tool=tool)))
    with pytest.raises(ConfigError, match="body_height"):
        read_robot(str(write_robot(tmp_path, body_height='"tall"')))
    with pytest.raises(ConfigError, match="unlisted_joints"):
        read_robot(str(write_robot(tmp_path, extra='unlisted_joints = "ignore"\n')))


def test_package_paths_resolve_to_the_share_folder():
    """``NAME:PATH`` is relative to the package's share folder (where ``package://NAME/``
    points); the issue's form (a unique ending) and the form relative to the share
    folder's parent are accepted too."""
    want = mounts.resolve_urdf_path(ERD_UR5)
    share = mounts.package_share_dir("example-robot-data")
    assert want == (share / "robots/ur_description/urdf/ur5_robot.urdf").resolve()
    for spec in ("example-robot-data:ur_description/urdf/ur5_robot.urdf",
                 "example-robot-data:example-robot-data/robots/ur_description/urdf/"
                 "ur5_robot.urdf",
                 "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"):
        assert mounts.resolve_urdf_path(spec) == want
    with pytest.raises(ConfigError, match="no file"):
        mounts.resolve_urdf_path("example-robot-data:robots/nope.urdf")
    with pytest.raises(ConfigError, match="not found"):
        mounts.resolve_urdf_path("no-such-package-xyz:robots/a.urdf")
    assert mounts.urdf_spec_relative(want, Path(".")) == (
        "example-robot-data:robots/ur_description/urdf/ur5_robot.urdf")


def test_a_package_urdf_with_meshes_builds(tmp_path):
    """The UR5 from example-robot-data: a package path, package:// collision meshes, a
    tool and camera added, the auto height from the base mesh's vertices."""
    toml = tiny_toml(urdf=ERD_UR5, tool='[tool]\nparent = "ee_link"\naxis = [1, 0, 0]\n'
                                        'length = 0.2\nradius = 0.01\n',
                     camera=f'parent = "ee_link"\nxyz = [0.0, 0.0, 0.05]\n'
                            f'rpy = [{OPTICAL_RPY[0]!r}, 0.0, {OPTICAL_RPY[2]!r}]\n')
    (tmp_path / "ur5.toml").write_text(toml.replace('arm_mount = "arm_base"',
                                                    'arm_mount = "base_link"'))
    src = read_robot(str(tmp_path / "ur5.toml"))
    robot = load_robot(src)
    assert robot.nq == 6 and robot.tool_joints[-1] == "wrist_3_joint"
    kinds = {type(o.geometry).__name__ for o in robot.geom.geometryObjects}
    assert "BVHModelOBBRSS" in kinds
    base = [o for o in robot.geom.geometryObjects if o.name == "base_link_0"][0]
    zmin = float(np.min(base.geometry.vertices()[:, 2]))
    assert src.config.body_height == pytest.approx(-(base.placement.translation[2] + zmin))
    assert any(m.startswith("package://example-robot-data/")
               for m in mounts.collision_meshes(src.urdf_text))


def test_a_missing_mesh_package_is_named(tmp_path):
    urdf = tiny_urdf().replace('<box size="0.4 0.2 0.1"/>',
                               '<mesh filename="package://no_such_pkg_xyz/body.stl"/>')
    with pytest.raises(RobotModelError, match="no_such_pkg_xyz"):
        read_robot(str(write_robot(tmp_path, urdf)))


def test_clashing_fixed_joint_names_are_renamed_in_the_effective_urdf():
    text = ('<robot name="r"><link name="a"/><link name="b"/><joint name="b" type="fixed">'
            '<parent link="a"/><child link="b"/></joint></robot>')
    out = mounts.rename_clashing_fixed_joints(text)
    assert 'joint name="b_joint"' in out
    assert mounts.rename_clashing_fixed_joints(out) == out


@pytest.mark.parametrize("z, height", [(0.05, 0.0), (0.06, None)])
def test_auto_height_of_a_root_on_the_ground(tmp_path, z, height):
    """A root on the ground (a wheeled base's base_footprint) gives 0; geometry that lies
    wholly above the root cannot be put on the ground by lowering the root: an error."""
    urdf = tiny_urdf().replace('<link name="body"><collision><origin xyz="0 0 0"',
                               f'<link name="body"><collision><origin xyz="0 0 {z}"')
    urdf = urdf.replace('xyz="0.1 0.0 0.05"', 'xyz="0.1 0.0 0.15"')  # the arm on top
    p = write_robot(tmp_path, urdf)
    if height is None:
        with pytest.raises(RobotModelError, match=r"'body_0' is at z = \+0.0100 m"):
            read_robot(str(p))
    else:
        assert read_robot(str(p)).config.body_height == pytest.approx(height, abs=1e-12)
