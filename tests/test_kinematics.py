"""The compiled kinematics agree with Pinocchio on both robots."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from reachmap.kinematics import _fk, _point_jacobian, chain_args, fk_batch


@pytest.mark.parametrize("robot_name", ["spot", "b1"])
@pytest.mark.parametrize("frame", ["tool", "camera", "mount"])
def test_fk_matches_pinocchio(robot_name, frame, request, rng):
    robot = request.getfixturevalue(robot_name)
    fr = getattr(robot, frame)
    Q = rng.uniform(robot.chain.lower, robot.chain.upper, size=(300, robot.nq))
    T = fk_batch(robot.chain, fr, Q)
    data = robot.model.createData()
    fid = [i for i, f in enumerate(robot.model.frames) if f.name == fr.name][-1]
    worst = 0.0
    for q, t in zip(Q, T, strict=True):
        pin.framesForwardKinematics(robot.model, data, q)
        M = (robot.T_B_root() * data.oMf[fid]).homogeneous
        worst = max(worst, float(np.abs(M - t).max()))
    assert worst < 1e-9


def test_jacobian_matches_finite_differences(spot, rng):
    ch = spot.chain
    q = rng.uniform(ch.lower, ch.upper)
    nj = ch.nq
    oR, op = np.empty((nj, 3, 3)), np.empty((nj, 3))
    _fk(q, *chain_args(ch), oR, op)
    p = op[spot.tool.joint] + oR[spot.tool.joint] @ spot.tool.pos
    J = np.empty((6, nj))
    _point_jacobian(oR, op, ch.axis, ch.jtype, ch.support, spot.tool.joint, p, J)
    h = 1e-7
    for k in range(nj):
        dq = q.copy()
        dq[k] += h
        T1 = fk_batch(ch, spot.tool, dq)
        T0 = fk_batch(ch, spot.tool, q)
        assert np.allclose((T1[:3, 3] - T0[:3, 3]) / h, J[:3, k], atol=1e-5)


def test_pinocchio_jacobian_agrees(spot, rng):
    """Linear Jacobian of the tool tip against pin.computeFrameJacobian (world-aligned)."""
    ch = spot.chain
    q = rng.uniform(ch.lower, ch.upper)
    data = spot.model.createData()
    fid = [i for i, f in enumerate(spot.model.frames) if f.name == spot.tool.name][-1]
    Jp = pin.computeFrameJacobian(spot.model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
    nj = ch.nq
    oR, op = np.empty((nj, 3, 3)), np.empty((nj, 3))
    _fk(q, *chain_args(ch), oR, op)
    p = op[spot.tool.joint] + oR[spot.tool.joint] @ spot.tool.pos
    J = np.empty((6, nj))
    _point_jacobian(oR, op, ch.axis, ch.jtype, ch.support, spot.tool.joint, p, J)
    assert np.allclose(J, Jp, atol=1e-10)
