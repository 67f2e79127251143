"""The arm's clearance from the body (spheres against boxes): covering, distances and
gradients against brute force and coal, and the NSV solver that climbs it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from reachmap.constraints import nsv, occlusion
from reachmap.ik import solve_view_clear_batch
from reachmap.model.clearance import _arm_clearance, _point_box_distance
from reachmap.model.kinematics import _fk, fk_batch


def _clearance(robot, q, cap=1.0):
    ch, sp = robot.chain, robot.spheres()
    oR, op, g = np.empty((robot.nq, 3, 3)), np.empty((robot.nq, 3)), np.empty(robot.nq)
    _fk(q, ch.parent, ch.rot, ch.pos, ch.axis, ch.jtype, ch.base_rot, ch.base_pos, oR, op)
    c = _arm_clearance(oR, op, ch.axis, ch.jtype, ch.parent, sp.joint, sp.centre, sp.radius,
                       sp.mask, sp.group, sp.group_centre, sp.group_radius, sp.box_T,
                       sp.box_half, cap, g)
    return c, g.copy()


def test_spheres_cover_the_arm_primitives(spot, rng):
    """Every point of every covered box or cylinder (random points, in its joint's frame)
    lies inside one of its geometry's spheres, and inside its group's bounding sphere."""
    sp = spot.spheres()
    objs = {o.name: o for o in spot.geom.geometryObjects}
    assert set(sp.names) >= {"torch_0", "camera_link_0", "link06_0"}
    for g in range(len(sp.group) - 1):
        a, b = sp.group[g], sp.group[g + 1]
        o = objs[sp.names[a]]
        sh = o.geometry
        if hasattr(sh, "halfSide"):
            local = rng.uniform(-1, 1, (2000, 3)) * np.asarray(sh.halfSide)
        else:  # cylinder about z
            rad = sh.radius * np.sqrt(rng.uniform(0, 1, 2000))
            ang = rng.uniform(0, 2 * np.pi, 2000)
            local = np.stack([rad * np.cos(ang), rad * np.sin(ang),
                              rng.uniform(-sh.halfLength, sh.halfLength, 2000)], 1)
        M = o.placement
        pts = local @ np.asarray(M.rotation).T + np.asarray(M.translation)
        d = np.linalg.norm(pts[:, None, :] - sp.centre[None, a:b], axis=2) - sp.radius[a:b]
        assert d.min(axis=1).max() <= 1e-12, sp.names[a]
        assert (np.linalg.norm(pts - sp.group_centre[g], axis=1)
                <= sp.group_radius[g] + 1e-12).all()


def test_point_box_distance_against_brute_force(rng):
    """Signed distance of points from a rotated box: outside, the nearest of a dense
    sampling of the box; inside, minus the nearest face; the gradient by differences."""
    R = pin.exp3(rng.normal(size=3))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [0.3, -0.2, 0.1]
    half = np.array([0.2, 0.1, 0.05])
    g = np.linspace(-1, 1, 41)
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) * half
    box_pts = grid @ R.T + T[:3, 3]
    n, n2 = np.empty(3), np.empty(3)
    for _ in range(200):
        p = T[:3, 3] + R @ (rng.uniform(-2, 2, 3) * half)
        d = _point_box_distance(p, T, half, n)
        local = R.T @ (p - T[:3, 3])
        if np.any(np.abs(local) > half):
            ref = np.linalg.norm(box_pts - p, axis=1).min()
            assert 0 < d <= ref + 1e-12  # exact: no box point is nearer than d
            assert ref - d <= 0.006  # the sampling's resolution
        else:
            assert d == pytest.approx(-np.min(half - np.abs(local)), abs=1e-12)
        fd = np.array([(_point_box_distance(p + 1e-7 * e, T, half, n2) - d) / 1e-7
                       for e in np.eye(3)])
        np.testing.assert_allclose(n, fd, atol=1e-5)


def test_clearance_is_conservative_and_its_gradient_exact(spot, rng):
    """Where the spheres clear the boxes, coal finds no collision between those
    geometries and the boxes; the gradient matches finite differences of the clearance."""
    sp = spot.spheres()
    covered = {(a, b) for s, a in enumerate(sp.names) for b, m in zip(sp.box_names, sp.mask[s],
                                                                     strict=True) if m}
    Q = rng.uniform(spot.chain.lower, spot.chain.upper, (1500, spot.nq))
    n_pos = n_hit = n_grad = 0
    for q in Q:
        c, g = _clearance(spot, q)
        pairs = {tuple(p) for p in spot.colliding_pairs(q)}
        hit = {p for p in pairs if p in covered or p[::-1] in covered}
        if c > 0:
            n_pos += 1
            assert not hit, (q, hit)
        else:
            n_hit += bool(hit)
        if 1e-3 < abs(c) < 0.05 and n_grad < 40:  # a moving sphere is the nearest
            fd = np.array([(_clearance(spot, q + 1e-7 * e)[0] - c) / 1e-7
                           for e in np.eye(spot.nq)])
            np.testing.assert_allclose(g, fd, atol=1e-5)
            n_grad += 1
    assert n_pos > 1000 and n_hit > 20 and n_grad >= 20


@pytest.mark.slow
def test_clear_solver_frees_colliding_views(spot, rng):
    """Views that hold NSV, unhidden, but collide with the body (random configurations,
    the disc where the optical axis meets the ground): the clearance solver frees most;
    each view it returns as ok holds NSV (Pinocchio FK) and passes the occlusion test."""
    cam, delta = spot.config.camera, spot.config.task.delta
    bb = spot.body_boxes
    seeds, discs = [], []
    Q = rng.uniform(spot.chain.lower, spot.chain.upper, (20000, spot.nq))
    T = fk_batch(spot.chain, spot.camera, Q)
    for q, Tc in zip(Q, T, strict=True):
        z, p = Tc[:3, 2], Tc[:3, 3]
        if z[2] > -0.3 or p[2] <= 0.05:
            continue
        c = (p - p[2] / z[2] * z)[:2]
        for r in (0.1, 0.15, 0.2):
            if (nsv.coverage_margin(Tc, cam, c, r) >= 0 and nsv.area_ratio(Tc, cam, c, r)
                    >= delta and not occlusion.view_blocked(p, c, r, bb.T, bb.half, 128)
                    and spot.collides(q[None])[0] and _clearance(spot, q)[0] < 0):
                seeds.append(q)
                discs.append([c[0], c[1], r])
                break
        if len(seeds) == 40:
            break
    assert len(seeds) >= 20
    discs = np.array(discs)
    res = solve_view_clear_batch(spot, discs, np.array(seeds)[:, None, :], iters=60)
    ok = res.ok[:, 0]
    free = ok & ~spot.collides(res.q[:, 0])
    assert free.sum() >= 0.5 * len(seeds)
    for i in np.nonzero(ok)[0]:
        q = res.q[i, 0]
        assert spot.in_limits(q[None])[0]
        data = spot.model.createData()
        pin.framesForwardKinematics(spot.model, data, q)
        fid = spot.model.getFrameId(spot.camera.name)
        Tc = (spot.T_B_root() * data.oMf[fid]).homogeneous
        c, r = discs[i, :2], float(discs[i, 2])
        assert nsv.coverage_margin(Tc, cam, c, r) >= -1e-9
        assert nsv.area_ratio(Tc, cam, c, r) >= delta - 1e-9
        assert not occlusion.view_blocked(Tc[:3, 3], c, r, bb.T, bb.half, 128)
        assert res.quality[i, 0] == pytest.approx(min(
            res.coverage_margin[i, 0] / r, (res.area_ratio[i, 0] - delta) / delta,
            float(np.min(np.minimum(q - spot.chain.lower, spot.chain.upper - q)
                         / (0.5 * (spot.chain.upper - spot.chain.lower))))), abs=1e-9)


def test_clear_pointat_solver_frees_colliding_solutions(spot, rng):
    """EPMC solutions that collide with the body (random configurations, the MPOI on the
    flame axis mid-band, many deep in the body): the clearance solver never lowers the
    clearance (its max-min starts with the clearance as the least margin) and frees
    some; every one it returns as ok holds EPMC at its target (Pinocchio FK) within the
    joint limits."""
    from reachmap.constraints import epmc
    from reachmap.ik import solve_pointat_clear_batch

    task = spot.config.task
    dmid = 0.5 * (task.eps_min + task.eps_max)
    Q = rng.uniform(spot.chain.lower, spot.chain.upper, (20000, spot.nq))
    T = fk_batch(spot.chain, spot.tool, Q)
    tg = T[:, :3, 3] + dmid * (T[:, :3, :3] @ spot.tool_axis)
    cand = np.nonzero(spot.collides(Q))[0]
    pick = [i for i in cand if _clearance(spot, Q[i])[0] < 0][:60]
    assert len(pick) >= 30
    res = solve_pointat_clear_batch(spot, tg[pick], Q[pick][:, None, :], iters=60)
    ok = res.ok[:, 0]
    free = ok & ~spot.collides(res.q[:, 0])
    assert free.sum() >= 0.1 * len(pick)
    for n, i in enumerate(pick):
        assert _clearance(spot, res.q[n, 0])[0] >= _clearance(spot, Q[i])[0] - 1e-12
    data = spot.model.createData()
    fid = spot.model.getFrameId(spot.tool.name)
    for n in np.nonzero(ok)[0]:
        q = res.q[n, 0]
        assert spot.in_limits(q[None])[0]
        pin.framesForwardKinematics(spot.model, data, q)
        Tt = (spot.T_B_root() * data.oMf[fid]).homogeneous
        dist, ang = epmc.epmc_margins(Tt[:3, 3], Tt[:3, :3] @ spot.tool_axis, tg[pick[n]])
        assert task.eps_min - 1e-9 <= dist <= task.eps_max + 1e-9
        assert np.degrees(ang) <= task.pointing_tol_deg + 1e-7
