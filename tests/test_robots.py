"""Robot loading: built-in robots, parameter checking and clean errors."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from helpers import TORCH_IN_LEG, near_contact_configs

from reachmap.config import CameraConfig, GridConfig, RobotConfig
from reachmap.errors import ConfigError, FrameNotFound, RobotModelError
from reachmap.model.registry import parse_toml, read_robot, robot_from_texts
from reachmap.model.robot import build_robot
from reachmap.model.urdfgen import b1_z1_urdf, spot_z1_urdf


def test_builtin_urdfs_are_generated_files():
    """urdf/*.urdf are exactly what reachmap.model.urdfgen produces (no hand edits, no drift)."""
    assert read_robot("spot_z1").urdf_text == spot_z1_urdf()
    assert read_robot("b1_z1").urdf_text == b1_z1_urdf()


def test_both_robots_have_six_arm_joints(spot, b1):
    for r in (spot, b1):
        assert r.joint_names == ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")
        assert len(r.geom.collisionPairs) > 20
        assert len(r.body_boxes.names) >= 1


def test_b1_feet_touch_the_ground(b1):
    """body_height of b1_z1 puts the locked feet (spheres) on the ground."""
    full = pin.buildModelFromXML(b1.urdf_text)
    data = full.createData()
    q = pin.neutral(full)
    for jn, v in b1.config.locked_joints.items():
        q[full.joints[full.getJointId(jn)].idx_q] = v
    pin.framesForwardKinematics(full, data, q)
    for leg in ("FL", "FR", "RL", "RR"):
        z = data.oMf[full.getFrameId(f"{leg}_foot")].translation[2] + b1.config.body_height
        assert abs(z - 0.04) < 1e-3  # foot sphere radius


def test_spot_camera_is_optical_frame(spot):
    """Optical frame: z along the torch (flange x), x right, y down at the home pose."""
    q = spot.q_reference()
    Tc = spot.frame_pose(q, spot.camera)
    Tt = spot.frame_pose(q, spot.tool)
    assert np.allclose(Tc[:3, 2], Tt[:3, 0], atol=1e-9)  # looks along the flame axis
    cam = spot.config.camera
    hfov, vfov = cam.fov_deg
    assert 68 < hfov < 71 and 41 < vfov < 44  # RealSense D435 colour


def test_unknown_frame_lists_valid_frames(spot_source):
    cfg = RobotConfig.from_dict({**spot_source.config.to_dict(), "tool_frame": "nozzle"})
    with pytest.raises(FrameNotFound) as ei:
        build_robot(spot_source.urdf_text, cfg)
    msg = str(ei.value)
    assert "'nozzle'" in msg and "torch_tip" in msg and "camera_optical" in msg
    assert "\n" not in msg


def test_bad_urdf_is_one_line_error(spot_source):
    with pytest.raises(RobotModelError) as ei:
        build_robot("<robot name='x'><link name='a'/><joint", spot_source.config)
    assert "\n" not in str(ei.value)


@pytest.mark.parametrize("change, needle", [
    ({"body_height": -0.1}, "body_height"),
    ({"body_height": "tall"}, "body_height"),
    ({"tool_axis": [0, 0, 0]}, "tool_axis"),
    ({"tool_axis": [1, 0]}, "tool_axis"),
    ({"camera": {"width": 1280, "height": 720, "fx": -1, "fy": 900, "cx": 640, "cy": 360}},
     "fx"),
    ({"task": {"eps_min": 0.2, "eps_max": 0.1}}, "eps_max"),
    ({"task": {"delta": 1.5}}, "delta"),
    ({"task": {"delta": math.nan}}, "delta"),
    ({"colour": "red"}, "unknown parameter"),
])
def test_bad_parameters_name_the_key(spot_source, change, needle):
    d = {**spot_source.config.to_dict(), **change}
    with pytest.raises(ConfigError) as ei:
        RobotConfig.from_dict(d)
    assert needle in str(ei.value)


def test_missing_parameter(spot_source):
    d = spot_source.config.to_dict()
    del d["camera_frame"]
    with pytest.raises(ConfigError, match="camera_frame"):
        RobotConfig.from_dict(d)


def test_toml_is_data_only():
    with pytest.raises(ConfigError, match="not valid TOML"):
        parse_toml("name = __import__('os').system('true')", "evil.toml")


def test_robot_from_map_texts_matches(spot, spot_source):
    r2 = robot_from_texts(spot_source.urdf_text, spot_source.toml_text)
    q = spot.q_reference()
    assert np.allclose(r2.frame_pose(q, "torch_tip"), spot.frame_pose(q, "torch_tip"))


def test_grid_config_checks():
    with pytest.raises(ConfigError):
        GridConfig(resolution=0.0)
    with pytest.raises(ConfigError):
        GridConfig(r_min=0.3, r_max=0.2)
    assert np.allclose(GridConfig().radii, np.arange(0.20, 0.305, 0.01))


def test_camera_config_rejects_fractional_pixels():
    with pytest.raises(ConfigError):
        CameraConfig.from_dict({"width": 10.5, "height": 5, "fx": 1, "fy": 1, "cx": 1, "cy": 1})


def test_ground_blocks_the_arm(spot, spot_source):
    """A configuration that puts the torch into the ground is a collision (checked on a
    crouched variant, 0.2 m body height, where the torch can reach below the ground)."""
    import dataclasses

    from reachmap.model.kinematics import fk_batch

    names = [o.name for o in spot.geom.geometryObjects]
    assert "ground" in names and "ground" not in spot.body_boxes.names
    low = build_robot(spot_source.urdf_text,
                      dataclasses.replace(spot_source.config, body_height=0.2))
    rng = np.random.default_rng(3)
    Q = rng.uniform(low.chain.lower, low.chain.upper, size=(4000, low.nq))
    tips = fk_batch(low.chain, low.tool, Q)[:, 2, 3]
    below = tips < -0.02
    assert below.sum() > 10
    assert low.collides(Q[below]).all()
    assert not spot.collides(Q[below]).all()  # the same configurations are fine standing


def test_collision_answer_does_not_depend_on_the_previous_query(spot, rng):
    """coal's cached GJK guess made answers depend on query order; reachmap disables it."""
    Q = rng.uniform(spot.chain.lower, spot.chain.upper, size=(3000, spot.nq))
    batch = spot.collides(Q)
    single = np.array([spot.collides(q[None])[0] for q in Q[::-1]])[::-1]
    assert np.array_equal(batch, single)


def test_pooled_collision_check_matches_fresh_geometry_data(small_map, spot):
    """The thread-pool path of ``collides`` (batches of 64 or more, one GeometryData per
    thread, warm start off) equals a fresh GeometryData per configuration on near-contact
    configurations, and so does the serial path (one thread). Pinocchio's default pool
    (warm start on) was measured to miss 13 of 300,000 collisions."""
    import numba
    import pinocchio as pin

    from reachmap.model import robot as R

    Q = near_contact_configs(small_map, spot, 2000, seed=6)
    data = spot.model.createData()
    truth = np.array([pin.computeCollisions(spot.model, data, spot.geom,
                                            pin.GeometryData(spot.geom), q, True) for q in Q])
    assert 0.05 < truth.mean() < 0.95  # really near contact
    assert len(Q) >= R._POOL_MIN
    nt = numba.get_num_threads()
    try:
        if numba.config.NUMBA_NUM_THREADS >= 2:
            numba.set_num_threads(2)
            assert np.array_equal(spot.collides(Q), truth)  # pooled
        numba.set_num_threads(1)
        assert np.array_equal(spot.collides(Q), truth)  # serial
    finally:
        numba.set_num_threads(nt)


def _cylinder_points_in_box(robot, q, cyl: str, box: str, n: int = 20_000) -> int:
    """How many of n points sampled in the cylinder geometry ``cyl`` lie inside the box
    geometry ``box`` at q: plain geometry from Pinocchio's placements, no coal query."""
    geom = robot.geom
    names = [o.name for o in geom.geometryObjects]
    oc, ob = geom.geometryObjects[names.index(cyl)], geom.geometryObjects[names.index(box)]
    data, gdata = robot.model.createData(), pin.GeometryData(geom)
    pin.updateGeometryPlacements(robot.model, data, geom, gdata, np.asarray(q, float))
    Mc, Mb = gdata.oMg[names.index(cyl)], gdata.oMg[names.index(box)]
    rng = np.random.default_rng(0)
    rad = oc.geometry.radius * np.sqrt(rng.uniform(0, 1, n))
    th = rng.uniform(0, 2 * np.pi, n)
    P = np.stack([rad * np.cos(th), rad * np.sin(th),
                  rng.uniform(-oc.geometry.halfLength, oc.geometry.halfLength, n)], 1)
    W = P @ Mc.rotation.T + Mc.translation
    B = (W - Mb.translation) @ Mb.rotation
    return int(np.all(np.abs(B) <= np.asarray(ob.geometry.halfSide), axis=1).sum())


@pytest.mark.parametrize("box,q", TORCH_IN_LEG)
def test_collides_finds_the_torch_inside_a_leg(spot, box, q):
    """Configurations where the torch cylinder is inside a leg box (points of it sampled
    inside the box, no coal) are collisions for the serial and the pooled checks, and
    their signed distance is negative (the validator: test_validate.py)."""
    import numba

    from reachmap.model.robot import _POOL_MIN, geometry_data

    assert _cylinder_points_in_box(spot, q, "torch_0", box) >= 10
    Q = np.array([q] * _POOL_MIN)
    assert spot.collides(Q[:1])[0]
    if numba.get_num_threads() >= 2:
        assert spot.collides(Q).all()  # pooled
    data, geom = spot.model.createData(), spot.geom
    gd = geometry_data(geom)
    pin.computeDistances(spot.model, data, geom, gd, np.asarray(q, float))
    assert min(r.min_distance for r in gd.distanceResults) < -1e-3


def test_collides_agrees_with_signed_distances(small_map, spot):
    """Near contact, a configuration collides exactly when coal's least signed distance over
    the collision pairs (computeDistances: another query) is negative; touching
    configurations (|distance| < 1e-6) may go either way."""
    Q = near_contact_configs(small_map, spot, 1500, seed=8)
    data, geom = spot.model.createData(), spot.geom
    gd = pin.GeometryData(geom)
    d = []
    for q in Q:
        pin.computeDistances(spot.model, data, geom, gd, q)
        d.append(min(r.min_distance for r in gd.distanceResults))
    d = np.array(d)
    col = spot.collides(Q)
    assert 0.05 < col.mean() < 0.95  # really near contact
    clear = np.abs(d) >= 1e-6
    assert np.array_equal(col[clear], d[clear] < 0)


def test_collision_caches_follow_the_geometry(spot, rng):
    """A RobotModel copied with another geometry (dataclasses.replace) does not reuse the
    collision data or pool of the original: its answers are those of its own geometry."""
    import dataclasses

    import pinocchio as pin

    from reachmap.model.robot import geometry_data

    Q = rng.uniform(spot.chain.lower, spot.chain.upper, size=(400, spot.nq))
    full = spot.collides(Q)  # fills the pool of the original
    spot.collides(Q[:1])  # and its serial cache
    geom = spot.geom.copy()
    pairs = list(geom.collisionPairs)
    geom.removeAllCollisionPairs()
    geom.addCollisionPair(pairs[0])  # one pair: collides less often than all of them
    one = dataclasses.replace(spot, geom=geom)
    data = spot.model.createData()
    truth = np.array([pin.computeCollisions(spot.model, data, geom, geometry_data(geom), q,
                                            True) for q in Q])
    assert (truth != full).any()
    assert np.array_equal(one.collides(Q), truth)  # pooled
    assert np.array_equal(np.array([one.collides(q[None])[0] for q in Q]), truth)  # serial


def test_occlusion_boxes_contain_every_fixed_body_shape(spot, b1):
    """The view-occlusion test sees every collision shape fixed to the body: boxes as they
    are, cylinders and spheres (b1_z1's hips, rotors and feet, the Z1's base) by boxes
    that contain them. Points sampled inside each shape, placed in B by Pinocchio's
    geometry placements, lie inside its box."""
    import coal

    rng = np.random.default_rng(5)
    for r in (spot, b1):
        gdata = pin.GeometryData(r.geom)
        data = r.model.createData()
        pin.updateGeometryPlacements(r.model, data, r.geom, gdata, pin.neutral(r.model))
        fixed = [(g, o) for g, o in enumerate(r.geom.geometryObjects)
                 if o.parentJoint == 0 and o.name != "ground"]
        assert [o.name for _, o in fixed] == list(r.body_boxes.names)
        kinds = {type(o.geometry).__name__ for _, o in fixed}
        assert "Cylinder" in kinds
        for (g, o), T, half in zip(fixed, r.body_boxes.T, r.body_boxes.half, strict=True):
            s = o.geometry
            u = rng.uniform(-1.0, 1.0, (500, 3))
            if isinstance(s, coal.Box):
                p = u * s.halfSide
            elif isinstance(s, coal.Cylinder):
                ang, rho = np.pi * u[:, 0], s.radius * np.sqrt(np.abs(u[:, 1]))
                p = np.stack([rho * np.cos(ang), rho * np.sin(ang), s.halfLength * u[:, 2]], 1)
            elif isinstance(s, coal.Sphere):
                p = s.radius * u / np.maximum(1.0, np.linalg.norm(u, axis=1))[:, None]
            else:
                raise AssertionError(f"untested shape {type(s).__name__} of {o.name}")
            M = gdata.oMg[g]
            pB = p @ M.rotation.T + M.translation + [0.0, 0.0, r.config.body_height]
            local = (pB - T[:3, 3]) @ T[:3, :3]
            assert (np.abs(local) <= half + 1e-12).all(), o.name


def test_min_clearance_is_a_task_key_that_old_maps_lack():
    """[task] min_clearance [m]: default 0.0, >= 0; a map's config_json written before the
    key existed reads back as 0.0."""
    from reachmap.config import TaskConfig

    old = {"eps_min": 0.05, "eps_max": 0.10, "delta": 0.25, "pointing_tol_deg": 5.0, "xi": 2.0}
    assert TaskConfig.from_dict(old).min_clearance == 0.0
    assert TaskConfig.from_dict({**old, "min_clearance": 0.01}).min_clearance == 0.01
    with pytest.raises(ConfigError, match="min_clearance"):
        TaskConfig.from_dict({**old, "min_clearance": -0.001})
    t = TaskConfig(min_clearance=0.02)
    import dataclasses

    assert TaskConfig.from_dict(dataclasses.asdict(t)) == t


def test_builtin_configs_round_trip_through_to_dict(spot_source):
    cfg = spot_source.config
    assert RobotConfig.from_dict(cfg.to_dict()) == cfg
    assert set(cfg.to_dict()) == {"name", "urdf", "body_height", "arm_mount", "tool_frame",
                                  "tool_axis", "camera_frame", "camera", "task",
                                  "locked_joints", "description"}


def test_unknown_frame_suggests_close_names_and_caps_the_list():
    names = ["torch_tip", "camera_optical", "universe"] + [f"link{i:03d}" for i in range(200)]
    msg = str(FrameNotFound("torch_tipp", names))
    assert msg.startswith("frame 'torch_tipp' does not exist (did you mean 'torch_tip'?)")
    assert "universe" not in msg and "\n" not in msg
    assert msg.endswith(f"and {202 - FrameNotFound.SHOWN} more")  # 202 names, 1 suggested
    assert len(msg) < 600
    assert str(FrameNotFound("zzz", ["a", "b"])) == "frame 'zzz' does not exist; valid names: a, b"
