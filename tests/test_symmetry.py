"""Mirror symmetry of the arm: the signs found, checked with Pinocchio; the mirror pass."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from reachmap.constraints import nsv
from reachmap.model.symmetry import MIRROR, mirror_index, mirror_signs

FLIP_X = np.diag([-1.0, 1.0, 1.0])


def _frames(robot):
    return [(robot.tool, robot.tool_axis), (robot.camera, None)]


@pytest.mark.parametrize("name", ["spot", "b1"])
def test_mirrored_configuration_mirrors_tool_and_camera_in_pinocchio(name, request, rng):
    """Both robots are symmetric: s * q puts the torch tip, flame axis and camera at the
    reflection of where q puts them, by Pinocchio's own forward kinematics."""
    robot = request.getfixturevalue(name)
    s = mirror_signs(robot.chain, _frames(robot))
    assert s is not None
    np.testing.assert_array_equal(s, [-1, 1, 1, 1, -1, -1])  # Z1: yaw, 3 pitch, yaw, roll
    for q in rng.uniform(robot.chain.lower, robot.chain.upper, (20, robot.nq)):
        T, Tm = robot.frame_pose(q, robot.tool), robot.frame_pose(s * q, robot.tool)
        np.testing.assert_allclose(Tm[:3, 3], MIRROR @ T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(Tm[:3, :3] @ robot.tool_axis,
                                   MIRROR @ T[:3, :3] @ robot.tool_axis, atol=1e-12)
        C, Cm = robot.frame_pose(q, robot.camera), robot.frame_pose(s * q, robot.camera)
        np.testing.assert_allclose(Cm[:3, 3], MIRROR @ C[:3, 3], atol=1e-12)
        np.testing.assert_allclose(Cm[:3, :3], MIRROR @ C[:3, :3] @ FLIP_X, atol=1e-12)


def test_mirrored_view_holds_nsv_with_the_same_margins(spot, rng):
    """With the principal point at the image centre, the mirrored camera sees the mirrored
    disc with the same coverage margin and area ratio (the image flips left-right)."""
    cam = spot.config.camera
    assert cam.cx == cam.width / 2
    s = mirror_signs(spot.chain, _frames(spot))
    n = 0
    for q in rng.uniform(spot.chain.lower, spot.chain.upper, (400, spot.nq)):
        C, Cm = spot.frame_pose(q, spot.camera), spot.frame_pose(s * q, spot.camera)
        z = C[:3, 2]
        if z[2] > -0.3 or C[2, 3] <= 0.05:
            continue
        g = C[:3, 3] - C[2, 3] / z[2] * z  # where the optical axis meets the ground
        c = g[:2]
        a = nsv.coverage_margin(C, cam, c, 0.1)
        b = nsv.coverage_margin(Cm, cam, np.array([c[0], -c[1]]), 0.1)
        assert b == pytest.approx(a, abs=1e-9)
        ra = nsv.area_ratio(C, cam, c, 0.1)
        rb = nsv.area_ratio(Cm, cam, np.array([c[0], -c[1]]), 0.1)
        assert rb == pytest.approx(ra, rel=1e-9)
        n += 1
    assert n > 30


def _replace_joint(chain, j, **kw):
    arrays = {k: getattr(chain, k).copy() for k in kw}
    for k, v in kw.items():
        arrays[k][j] = v
    return dataclasses.replace(chain, **arrays)


def test_asymmetric_arms_are_rejected(spot):
    """A joint off the plane, a tilted axis or a camera rolled about its axis: no signs."""
    c = spot.chain
    assert mirror_signs(c, _frames(spot)) is not None
    off = _replace_joint(c, 2, pos=c.pos[2] + [0.0, 0.01, 0.0])
    assert mirror_signs(off, _frames(spot)) is None
    tilt = np.array([0.0, np.sin(0.1), np.cos(0.1)])  # joint 0 axis tilted out of z
    assert mirror_signs(_replace_joint(c, 0, axis=tilt), _frames(spot)) is None
    a = 0.2
    roll = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
    cam = dataclasses.replace(spot.camera, rot=spot.camera.rot @ roll)
    assert mirror_signs(c, [(spot.tool, spot.tool_axis), (cam, None)]) is None
    # the tool alone does not care about a roll about its own axis
    tool = dataclasses.replace(spot.tool, rot=spot.tool.rot @ np.array(
        [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]))
    assert mirror_signs(c, [(tool, spot.tool_axis)]) is not None


def test_mirror_index():
    y = np.round(np.arange(-3, 4) * 0.01, 9)
    np.testing.assert_array_equal(mirror_index(y), np.arange(7)[::-1])
    y2 = np.round(np.arange(-2, 5) * 0.01, 9)  # -0.02 .. 0.04: -0.03, -0.04 are off the grid
    np.testing.assert_array_equal(mirror_index(y2), [4, 3, 2, 1, 0, -1, -1])
    y3 = np.round(np.arange(0, 4) * 0.01 + 0.005, 9)  # no grid point mirrors to one
    np.testing.assert_array_equal(mirror_index(y3), [-1, -1, -1, -1])


def test_mirror_fill_seeds_mirror_cells_with_mirrored_witnesses():
    """Each infeasible cell whose mirror cell is feasible is solved once from the mirrored
    witness; the result is checked like any other (here: a cell the solver rejects stays
    infeasible, and is not tried again)."""
    from reachmap.builder._flood import _Flood, _mirror_fill
    from reachmap.ik import IKResult

    calls = []
    bad = (1, 2)  # the solver fails this cell

    def solve(cells, seeds):
        calls.append((cells.copy(), seeds.copy()))
        ok = np.isfinite(seeds[:, :, 0])
        for k, (i, j) in enumerate(cells):
            if (i, j) == bad:
                ok[k] = False
        return IKResult(seeds.copy(), ok, np.where(ok, 0.5, -np.inf),
                        np.zeros(seeds.shape[:2] + (2,)))

    signs = np.array([-1.0, 1.0])
    fl = _Flood((2, 3), 2, solve, None, max_seeds=2)
    lay = fl.layer
    for i, j, q in [(0, 0, [0.3, 0.1]), (1, 0, [0.2, 0.2]), (0, 1, [0.0, 0.5])]:
        lay.feasible[i, j], lay.q[i, j], lay.quality[i, j] = True, q, 0.9
    fl.resume(lay)
    lay = fl.layer
    added = _mirror_fill(fl, signs, np.array([2, 1, 0]), 0, lambda: None)
    cells, seeds = calls[0]
    assert sorted(map(tuple, cells)) == [(0, 2), (1, 2)]
    for c, q in [((0, 2), [-0.3, 0.1]), ((1, 2), [-0.2, 0.2])]:
        np.testing.assert_allclose(seeds[[tuple(v) for v in cells].index(c), 0], q)
    assert lay.feasible[0, 2] and not lay.feasible[1, 2]
    np.testing.assert_allclose(lay.q[0, 2], [-0.3, 0.1])
    # (1, 1) then grew from its new neighbour; the failed cell got its mirrored seed once
    assert lay.feasible[1, 1] and added == 2
    mirrored = [s for c, s in calls for k in range(len(c)) if tuple(c[k]) == (1, 2)
                and np.allclose(s[k, 0], [-0.2, 0.2])]
    assert len(mirrored) == 1


def test_the_verdict_names_what_breaks_the_symmetry(spot):
    """mirror_verdict says which joint is off the plane or tilted, which frame does not
    mirror; a plain symmetry has a zero offset."""
    from reachmap.model.symmetry import mirror_verdict

    c = spot.chain
    v = mirror_verdict(c, _frames(spot))
    assert v.symmetric and not np.any(v.offset) and "mirror" in v.reason
    off = mirror_verdict(_replace_joint(c, 2, pos=c.pos[2] + [0.0, 0.01, 0.0]), _frames(spot))
    assert off.signs is None and "joint 'joint3' is off the x-z plane" in off.reason
    assert "10.0 mm" in off.reason
    tilt = np.array([0.0, np.sin(0.1), np.cos(0.1)])
    v = mirror_verdict(_replace_joint(c, 0, axis=tilt), _frames(spot))
    assert "joint 'joint1' has its axis" in v.reason and "5.7 deg out of the plane" in v.reason
    a = 0.2  # a camera rolled about its optical axis: no joint offset makes it mirror
    roll = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
    cam = dataclasses.replace(spot.camera, rot=spot.camera.rot @ roll)
    v = mirror_verdict(c, [(spot.tool, spot.tool_axis), (cam, None)])
    assert v.signs is None and "'camera_optical' does not mirror" in v.reason


@pytest.mark.parametrize("turn_deg", [90.0, -30.0])
def test_a_camera_turned_about_the_last_joint_mirrors_with_an_offset(spot, rng, turn_deg):
    """The camera turned about joint6's axis (the torch's) from its symmetric place: the
    same robot up to a shift of joint6; s * q + offset mirrors it (Pinocchio-free check
    with the chain's own kinematics, and the offset is -2 x the turn)."""
    from reachmap.model.kinematics import fk_batch
    from reachmap.model.symmetry import mirror_verdict

    t = np.radians(turn_deg)
    Rx = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    cam = dataclasses.replace(spot.camera, rot=Rx @ spot.camera.rot, pos=Rx @ spot.camera.pos)
    frames = [(spot.tool, spot.tool_axis), (cam, None)]
    assert mirror_signs(spot.chain, frames) is None
    v = mirror_verdict(spot.chain, frames)
    assert v.with_offset and "joint 'joint6'" in v.reason
    want = np.remainder(-2 * t + np.pi, 2 * np.pi) - np.pi
    np.testing.assert_allclose(v.offset, [0, 0, 0, 0, 0, want], atol=1e-9)
    Q = rng.uniform(spot.chain.lower, spot.chain.upper, (20, spot.nq))
    C, Cm = fk_batch(spot.chain, cam, Q), fk_batch(spot.chain, cam, Q * v.signs + v.offset)
    np.testing.assert_allclose(Cm[:, :3, 3], C[:, :3, 3] @ MIRROR, atol=1e-12)
    np.testing.assert_allclose(Cm[:, :3, :3], MIRROR @ C[:, :3, :3] @ FLIP_X, atol=1e-12)
