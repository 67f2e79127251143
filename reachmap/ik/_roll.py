"""Tool-roll joints: the joints that only spin the tool about its own axis, which EPMC
cannot see, and copies of configurations with those joints spread across their range
(plain NumPy on the FK kernels of :mod:`reachmap.model.kinematics`)."""

from __future__ import annotations

import numpy as np

from reachmap.model.kinematics import _fk, _frame_pose, _point_jacobian, chain_args
from reachmap.model.robot import RobotModel

__all__ = ["roll_variants", "tool_roll_joints"]


def tool_roll_joints(robot: RobotModel, n_test: int = 5, seed: int = 0) -> np.ndarray:
    """Joints that only spin the tool about its own axis (EPMC cannot see them).

    A joint qualifies when its motion moves neither the tool tip nor a point 0.1 m along
    the tool axis, at several random configurations. For the Z1 with the torch along the
    flange this is joint 6. Returns their indices, (k,) int.
    """
    ch = robot.chain
    rng = np.random.default_rng(seed)
    nj = ch.nq
    keep = np.ones(nj, dtype=bool)
    for _ in range(n_test):
        q = rng.uniform(ch.lower, ch.upper)
        oR, op = np.empty((nj, 3, 3)), np.empty((nj, 3))
        _fk(q, *chain_args(ch), oR, op)
        R, p = _frame_pose(oR, op, ch.base_rot, ch.base_pos, robot.tool.joint, robot.tool.rot,
                           robot.tool.pos)
        a = R @ robot.tool_axis
        for point in (p, p + 0.1 * a):
            J = np.empty((6, nj))
            _point_jacobian(oR, op, ch.axis, ch.jtype, ch.support, robot.tool.joint, point, J)
            keep &= np.abs(J[:3]).max(axis=0) < 1e-9
        keep &= ch.support[robot.tool.joint]
    return np.nonzero(keep)[0]


def roll_variants(robot: RobotModel, Q: np.ndarray, joints: np.ndarray, n: int = 8
                  ) -> np.ndarray:
    """Copies of configurations with the tool-roll joints set to n values across their range.

    Args:
        Q: configurations [rad], (m, nq).
        joints: indices from :func:`tool_roll_joints`.

    Returns:
        (m, 1 + n * len(joints), nq): the originals first, then the variants.
    """
    Q = np.asarray(Q, dtype=float)
    out = [Q[:, None, :]]
    for k in joints:
        lo, hi = robot.chain.lower[k], robot.chain.upper[k]
        vals = lo + (hi - lo) * (np.arange(n) + 0.5) / n
        V = np.repeat(Q[:, None, :], n, axis=1)
        V[:, :, k] = vals[None, :]
        out.append(V)
    return np.concatenate(out, axis=1)
