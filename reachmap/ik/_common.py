"""What the compiled batch IK solvers of :mod:`reachmap.ik` share: the argument tuples
the kernels take, the small kernels every solver calls, and the checks of the public
functions' inputs.

The kernels of :mod:`reachmap.ik._pointat` (EPMC), :mod:`reachmap.ik._view` (NSV) and
:mod:`reachmap.ik._pose` (full pose) are private and pure; each family's public functions
check their inputs (:func:`_rows`, :func:`_seeds`, raising
:class:`~reachmap.errors.InputError`), convert to contiguous float64 and call the family's
one batch kernel, the only place with a batch loop. The batch kernels are serial, release
the GIL and run on numba's thread count through
:func:`~reachmap.model.kinematics.run_rows`. Each kernel is compiled for one signature, and
only when first called (a command that only plans compiles no view solver). The kernels
take their arguments grouped (see :func:`_chain_tuple` and the families' ``_*Settings``
records):

* ``ch``: the chain's arrays (parent, rot, pos, axis, jtype, base_rot, base_pos,
  support, lower, upper), see :class:`~reachmap.model.kinematics.Chain`;
* ``fr``: a frame on the chain (joint, rotation (3, 3), position (3,) in the joint's
  frame) with the tool axis (3,) and two unit vectors completing it to a basis (zeros
  for the camera);
* ``cam``: the camera intrinsics (fx, fy, cx, cy [px], width, height [px]);
* ``occ``: the body's boxes for the occlusion test (frames (nb, 4, 4), half extents
  (nb, 3) [m]);
* ``sph``: the arm's spheres and the boxes they are kept clear of
  (:class:`~reachmap.model.clearance.ArmSpheres`: joint, centre, radius, mask, group,
  group_centre, group_radius, box_T, box_half);
* ``st``: the solver's scalar settings (:class:`~reachmap.ik._pointat._EpmcSettings`,
  :class:`~reachmap.ik._view._NsvSettings`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from reachmap.errors import InputError
from reachmap.model.clearance import _arm_clearance
from reachmap.model.kinematics import _fk, _frame_pose_into
from reachmap.model.robot import RobotModel

__all__ = ["CHUNK"]

# kept for callers of the former prange kernels' chunk size; the batch kernels now take
# interleaved pieces (reachmap._rows.run_rows)
CHUNK = 1


def _chain_tuple(robot: RobotModel) -> tuple:
    """The chain's arrays as the kernels take them (``ch``), each contiguous."""
    ch = robot.chain
    c = np.ascontiguousarray
    return (c(ch.parent, dtype=np.int64), c(ch.rot, dtype=np.float64),
            c(ch.pos, dtype=np.float64), c(ch.axis, dtype=np.float64),
            c(ch.jtype, dtype=np.int64), c(ch.base_rot, dtype=np.float64),
            c(ch.base_pos, dtype=np.float64), c(ch.support, dtype=np.bool_),
            c(ch.lower, dtype=np.float64), c(ch.upper, dtype=np.float64))


def _cone_basis(tax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) completing the tool axis ``tax`` to an orthonormal basis."""
    e = np.eye(3)[int(np.argmin(np.abs(tax)))]
    b1 = np.cross(tax, e)
    b1 /= np.linalg.norm(b1)
    return b1, np.cross(tax, b1)


def _frame_tuple(frame, tax: np.ndarray | None = None) -> tuple:
    """A frame as the kernels take it (``fr``): joint, rotation, position, and the tool
    axis ``tax`` with its cone basis (zeros without an axis)."""
    c = np.ascontiguousarray
    if tax is None:
        t = b1 = b2 = np.zeros(3)
    else:
        t = c(tax, dtype=np.float64)
        b1, b2 = _cone_basis(t)
    return (int(frame.joint), c(frame.rot, dtype=np.float64), c(frame.pos, dtype=np.float64),
            t, c(b1), c(b2))


def _spheres_tuple(robot: RobotModel) -> tuple:
    """The arm's spheres and their boxes (``sph``), each contiguous."""
    sp = robot.spheres()
    c = np.ascontiguousarray
    return (c(sp.joint, dtype=np.int64), c(sp.centre, dtype=np.float64),
            c(sp.radius, dtype=np.float64), c(sp.mask, dtype=np.bool_),
            c(sp.group, dtype=np.int64), c(sp.group_centre, dtype=np.float64),
            c(sp.group_radius, dtype=np.float64), c(sp.box_T, dtype=np.float64),
            c(sp.box_half, dtype=np.float64))


# no spheres: the arm-clearance arguments of the solvers that do not use them
_NO_SPHERES = (np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0),
               np.zeros((0, 0), dtype=np.bool_), np.zeros(1, dtype=np.int64), np.zeros((0, 3)),
               np.zeros(0), np.zeros((0, 4, 4)), np.zeros((0, 3)))


# ------------------------------------------------------------------------ kernels


@nb.njit(cache=True, inline="always")
def _jl_margin(q, lower, upper):
    """Joint-limit margin: min over joints of distance to the nearest limit / half range."""
    m = 1.0
    for i in range(q.shape[0]):
        h = 0.5 * (upper[i] - lower[i])
        if h <= 0:
            continue
        v = min(q[i] - lower[i], upper[i] - q[i]) / h
        if v < m:
            m = v
    return m


@nb.njit(cache=True, inline="always")
def _clamp(q, lower, upper):
    for i in range(q.shape[0]):
        if q[i] < lower[i]:
            q[i] = lower[i]
        elif q[i] > upper[i]:
            q[i] = upper[i]


@nb.njit(cache=True, inline="always")
def _empty_seed(seeds, i, j, qout, ok, quality, aux):
    """Mark result (i, j) of a batch not ok (quality -inf); if seed (i, j) is empty (NaN),
    also fill its q and aux with NaN and return True (the caller skips it)."""
    ok[i, j] = False
    quality[i, j] = -np.inf
    if np.isnan(seeds[i, j, 0]):
        qout[i, j, :] = np.nan
        aux[i, j, :] = np.nan
        return True
    return False


@nb.njit(cache=True, inline="always")
def _fk_ch(q, ch, oR, op, start):
    """:func:`~reachmap.model.kinematics._fk` of the chain tuple ``ch``."""
    _fk(q, ch[0], ch[1], ch[2], ch[3], ch[4], ch[5], ch[6], oR, op, start)


@nb.njit(cache=True, inline="always")
def _frame_ch(oR, op, ch, fr, R, p):
    """Pose R (3, 3), p (3,) in B of the frame ``fr`` at the joint frames oR, op."""
    _frame_pose_into(oR, op, ch[5], ch[6], fr[0], fr[1], fr[2], R, p)


@nb.njit(cache=True, inline="always")
def _arm_clear(oR, op, ch, sph, cap, g):
    """:func:`~reachmap.model.clearance._arm_clearance` of the spheres ``sph``."""
    return _arm_clearance(oR, op, ch[3], ch[4], ch[0], sph[0], sph[1], sph[2], sph[3], sph[4],
                          sph[5], sph[6], sph[7], sph[8], cap, g)


# ----------------------------------------------------------------- input checks


def _rows(x: np.ndarray, name: str, width: int) -> np.ndarray:
    """``x`` as a contiguous float64 array (n, width): (width,) or (n, width) accepted."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name} must be numbers, shape (n, {width}): {err}") from err
    if a.ndim not in (1, 2) or a.shape[-1] != width:
        raise InputError(f"{name} must have shape (n, {width}), got {a.shape}")
    return _writable(a.reshape(-1, width))


def _seeds(robot: RobotModel, seeds: np.ndarray, n: int) -> np.ndarray:
    """``seeds`` as a contiguous float64 array (n, s, nq); (n, nq) is one seed per target."""
    try:
        s = np.asarray(seeds, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InputError(f"seeds must be numbers, shape ({n}, s, {robot.nq}): {err}") from err
    if s.ndim == 2:
        s = s[:, None, :]
    if s.ndim != 3 or s.shape[0] != n or s.shape[2] != robot.nq:
        raise InputError(f"seeds must have shape ({n}, s, {robot.nq}), got {np.shape(seeds)}")
    return _writable(s)


def _writable(a: np.ndarray) -> np.ndarray:
    """``a`` C-contiguous and writable (a copy only if it is not): a read-only array (a
    broadcast view) is another kernel signature, which numba would compile again."""
    return np.require(a, dtype=np.float64, requirements=["C", "W"])


def _alloc(n: int, s: int, nq: int):
    """The result arrays of a batch of n targets with s seeds each: q (n, s, nq), ok
    (n, s) (all False), quality (n, s) and aux (n, s, 2), the others uninitialised."""
    return (np.empty((n, s, nq)), np.zeros((n, s), dtype=np.bool_), np.empty((n, s)),
            np.empty((n, s, 2)))
