"""Left-right mirror symmetry of a robot's arm kinematics in the body ground frame B.

Most mobile manipulators are built symmetric about the body's x-z plane (y = 0 in B). If
the arm is, the reflection M = diag(1, -1, 1) of a configuration's tool and camera poses
is again reachable, by the configuration ``signs * q``: a revolute joint whose axis lies in
the plane turns the other way (sign -1), one whose axis is normal to it the same way (+1).
:func:`mirror_signs` finds those signs from the chain at q = 0 and accepts them only if the
forward kinematics of random configurations confirm them to 1e-9 m.

The map builder uses mirrored witnesses only as *seeds* for the mirrored cells: each is
solved and checked like any other candidate (joint limits, the constraint at the cell
centre, collisions, the body's occlusion of the view), so a robot whose collision boxes,
joint limits or camera are not symmetric gets correct maps too, just fewer cells from
this step.
"""

from __future__ import annotations

import numpy as np

from reachmap.maps import grid_index
from reachmap.model.kinematics import PRISMATIC, Chain, Frame, fk_batch

MIRROR = np.diag([1.0, -1.0, 1.0])  # reflection of B across its x-z plane


def _zero_axes(chain: Chain) -> tuple[np.ndarray, np.ndarray]:
    """Joint axes (nj, 3) and joint origins (nj, 3) [m] in B at q = 0."""
    nj = chain.nq
    R = np.zeros((nj, 3, 3))
    p = np.zeros((nj, 3))
    for j in range(nj):  # parents first
        k = chain.parent[j]
        Rp, pp = (chain.base_rot, chain.base_pos) if k < 0 else (R[k], p[k])
        R[j] = Rp @ chain.rot[j]
        p[j] = pp + Rp @ chain.pos[j]
    return np.einsum("jab,jb->ja", R, chain.axis), p


def mirror_signs(chain: Chain, frames: list[tuple[Frame, np.ndarray | None]],
                 n_check: int = 64, tol: float = 1e-9, seed: int = 0) -> np.ndarray | None:
    """Joint signs s (nq,) with pose(s * q) = M pose(q) for every configuration, or None.

    Args:
        chain: the arm.
        frames: the frames that must mirror, each with the unit vector (3,) in the frame
            that must mirror to itself, or None for a camera optical frame (z forward,
            y down mirror to themselves; x right mirrors to -x: the image flips left-right).
        n_check: random configurations within the joint limits used to confirm the signs.
        tol: position [m] and direction tolerance of the confirmation.
        seed: random seed of those configurations.

    Returns:
        ``s`` with entries +-1, or None when the kinematics are not mirror-symmetric
        about y = 0 in B.
    """
    ax, org = _zero_axes(chain)
    if np.any(np.abs(org[:, 1]) > tol):
        return None
    inplane = np.abs(ax[:, 1]) < 1e-9
    normal = np.abs(np.abs(ax[:, 1]) - 1.0) < 1e-9
    if not np.all(inplane | normal):
        return None
    # reflection reverses orientation: a rotation about an in-plane axis mirrors to the
    # opposite rotation, one about the normal to the same; translations the other way round
    s = np.where(inplane, -1.0, 1.0)
    s = np.where(chain.jtype == PRISMATIC, -s, s)
    lo, hi = chain.lower, chain.upper
    rng = np.random.default_rng(seed)
    Q = rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi), (n_check, chain.nq))
    flip = np.diag([-1.0, 1.0, 1.0])
    for frame, vec in frames:
        T = fk_batch(chain, frame, Q)
        Tm = fk_batch(chain, frame, Q * s)
        if np.max(np.abs(Tm[:, :3, 3] - T[:, :3, 3] @ MIRROR)) > tol:
            return None
        if vec is None:  # all three axes, x flipped
            want = MIRROR @ T[:, :3, :3] @ flip
            got = Tm[:, :3, :3]
        else:
            want = T[:, :3, :3] @ vec @ MIRROR
            got = Tm[:, :3, :3] @ vec
        if np.max(np.abs(got - want)) > tol:
            return None
    return s


def mirror_index(y: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """For a grid axis y (ny,) [m], the index of -y[j] on it, or -1 where -y[j] is off the
    grid or not a grid point, (ny,) int64."""
    return grid_index(-y, y, tol)
