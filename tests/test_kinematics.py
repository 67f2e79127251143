"""The compiled kinematics agree with Pinocchio on both robots."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from reachmap.model.kinematics import _fk, _point_jacobian, chain_args, fk_batch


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


def _matrix_fk(q, chain):
    """The joint frames of q by plain matrix products (the form the compiled FK unrolls)."""
    oR, op = np.empty((len(q), 3, 3)), np.empty((len(q), 3))
    for i in range(len(q)):
        k = chain.parent[i]
        Rp, pp = (chain.base_rot, chain.base_pos) if k < 0 else (oR[k], op[k])
        Rm = Rp @ chain.rot[i]
        if chain.jtype[i] == 0:
            a = chain.axis[i]
            R = pin.AngleAxis(float(q[i]), a).matrix()
            oR[i], op[i] = Rm @ R, pp + Rp @ chain.pos[i]
        else:
            oR[i], op[i] = Rm, pp + Rp @ chain.pos[i] + q[i] * (Rm @ chain.axis[i])
    return oR, op


@pytest.mark.parametrize("robot_name", ["spot", "b1"])
def test_fk_from_a_joint_on_equals_the_full_fk_bitwise(robot_name, request, rng):
    """``_fk(..., start=k)`` on frames holding q's FK below k, for q changed at joint k and
    above, gives bitwise the full FK (the solvers' gradients rely on it); and the full FK
    agrees with plain matrix products (to rounding)."""
    robot = request.getfixturevalue(robot_name)
    ch, nq = robot.chain, robot.nq
    for _ in range(50):
        q = rng.uniform(ch.lower, ch.upper)
        full_R, full_p = np.empty((nq, 3, 3)), np.empty((nq, 3))
        _fk(q, *chain_args(ch), full_R, full_p)
        mR, mp = _matrix_fk(q, ch)
        assert np.abs(mR - full_R).max() < 1e-12 and np.abs(mp - full_p).max() < 1e-12
        for k in range(nq):
            q2 = q.copy()
            q2[k:] += rng.normal(0.0, 0.3, nq - k)
            ref_R, ref_p = np.empty((nq, 3, 3)), np.empty((nq, 3))
            _fk(q2, *chain_args(ch), ref_R, ref_p)
            oR, op = full_R.copy(), full_p.copy()  # q's frames; those from k on are stale
            _fk(q2, *chain_args(ch), oR, op, k)
            assert np.array_equal(oR, ref_R) and np.array_equal(op, ref_p)
            if k > 0:  # and without start the stale frames would have been used wrongly
                assert not np.array_equal(full_R[k:], ref_R[k:])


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
