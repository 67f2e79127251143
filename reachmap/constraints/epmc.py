"""End-effector pose condition for manipulation (EPMC, paper eq. 5) and MTC (eq. 6).

EPMC holds for a tool tip X_e [m], a unit tool (flame) axis a and an MPOI X [m], all in the
body ground frame B, when

    eps_min <= ||X - X_e|| <= eps_max   and   angle(a, X - X_e) <= pointing_tol_deg,

both bounds inclusive. The paper states the distance only and asks that "the orientation of
the end effector point to the MPOI"; the pointing tolerance makes that testable. The angle
is computed as atan2(|a x d|, a . d), accurate for small angles; it is 0 when the tip is
exactly on the target (d = 0).

The ``_``-prefixed kernels are ``numba.njit`` functions of float64 arrays and floats for
the map builder; the public functions check their input and raise
:class:`~reachmap.errors.InputError`.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from reachmap.config import TaskConfig
from reachmap.constraints.nsv import _as_float_array
from reachmap.errors import InputError

# Allowed deviation of |axis| from 1 in the public functions.
_UNIT_TOL = 1e-6
# Slack on the hold time of :func:`mtc` for time stamps built by floating-point sums [s].
_TIME_TOL = 1e-9


# ----------------------------------------------------------------------------- kernels


@numba.njit(cache=True, fastmath=False)
def _epmc_margins(tip: np.ndarray, axis: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """(distance [m], angle [rad]) of the tool w.r.t. the target.

    ``tip``, ``axis``, ``target`` are shape (3,) in one frame; the distance is
    ||target - tip||, the angle is between ``axis`` and target - tip, in [0, pi] (0 when
    the tip is on the target). ``axis`` need not be normalised.
    """
    dx = target[0] - tip[0]
    dy = target[1] - tip[1]
    dz = target[2] - tip[2]
    cx = axis[1] * dz - axis[2] * dy
    cy = axis[2] * dx - axis[0] * dz
    cz = axis[0] * dy - axis[1] * dx
    dot = axis[0] * dx + axis[1] * dy + axis[2] * dz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    angle = math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), dot)
    return dist, angle


@numba.njit(cache=True, fastmath=False)
def _epmc_ok(tip: np.ndarray, axis: np.ndarray, target: np.ndarray, eps_min: float,
             eps_max: float, tol_rad: float) -> bool:
    """EPMC: eps_min <= distance <= eps_max [m] and angle <= tol_rad (inclusive)."""
    dist, angle = _epmc_margins(tip, axis, target)
    return eps_min <= dist <= eps_max and angle <= tol_rad


@numba.njit(cache=True, fastmath=False)
def _epmc_margins_batch(tips: np.ndarray, axes: np.ndarray,
                        targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise :func:`_epmc_margins` of (n, 3) arrays -> (dist (n,), angle (n,))."""
    n = tips.shape[0]
    dist = np.empty(n)
    angle = np.empty(n)
    for i in range(n):
        dist[i], angle[i] = _epmc_margins(tips[i], axes[i], targets[i])
    return dist, angle


@numba.njit(cache=True, fastmath=False)
def _epmc_ok_batch(tips: np.ndarray, axes: np.ndarray, targets: np.ndarray, eps_min: float,
                   eps_max: float, tol_rad: float) -> np.ndarray:
    """Row-wise :func:`_epmc_ok` of (n, 3) arrays -> bool (n,)."""
    n = tips.shape[0]
    ok = np.empty(n, dtype=np.bool_)
    for i in range(n):
        ok[i] = _epmc_ok(tips[i], axes[i], targets[i], eps_min, eps_max, tol_rad)
    return ok


# ------------------------------------------------------------------------ public API


def _check_task(task: Any) -> TaskConfig:
    if not isinstance(task, TaskConfig):
        raise InputError(f"task must be a TaskConfig, got {type(task).__name__}")
    return task


def _rows(x: Any, name: str) -> np.ndarray:
    """A (3,) or (n, 3) finite array as float64 of shape (n, 3) (n = 1 for a vector)."""
    a = _as_float_array(x, (3,) if np.ndim(x) == 1 else (None, 3), name)
    return a.reshape(-1, 3)


def _broadcast(tip: Any, axis: Any, target: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                            bool]:
    """Checked (n, 3) tips, axes, targets and whether all inputs were single vectors."""
    arrays = [_rows(tip, "tip"), _rows(axis, "axis"), _rows(target, "target")]
    norms = np.linalg.norm(arrays[1], axis=1)
    if np.any(np.abs(norms - 1.0) > _UNIT_TOL):
        raise InputError(f"axis must be a unit vector (|axis| = 1 within {_UNIT_TOL}), "
                         f"got norm {norms[np.argmax(np.abs(norms - 1.0))]:.6g}")
    lengths = {len(a) for a in arrays} - {1}
    if len(lengths) > 1:
        raise InputError(f"tip, axis and target have different numbers of rows: "
                         f"{[len(a) for a in arrays]}")
    n = lengths.pop() if lengths else 1
    out = [np.ascontiguousarray(np.broadcast_to(a, (n, 3))) for a in arrays]
    single = all(np.ndim(x) == 1 for x in (tip, axis, target))
    return out[0], out[1], out[2], single


def epmc_margins(tip: np.ndarray, axis: np.ndarray,
                 target: np.ndarray) -> tuple[Any, Any]:
    """Distance [m] and pointing angle [rad] of the tool w.r.t. the target.

    Args:
        tip: Tool tip position in B [m], shape (3,) or (n, 3).
        axis: Unit tool (flame) axis in B, shape (3,) or (n, 3).
        target: MPOI in B [m], shape (3,) or (n, 3).

    Returns:
        (distance, angle): floats if all inputs are single vectors, else arrays (n,).
    """
    tips, axes, targets, single = _broadcast(tip, axis, target)
    dist, angle = _epmc_margins_batch(tips, axes, targets)
    if single:
        return float(dist[0]), float(angle[0])
    return dist, angle


def epmc(tip: np.ndarray, axis: np.ndarray, target: np.ndarray, task: TaskConfig) -> Any:
    """EPMC (eq. 5 plus pointing): distance in [eps_min, eps_max] and angle <= tolerance.

    Args:
        tip: Tool tip position in B [m], shape (3,) or (n, 3).
        axis: Unit tool (flame) axis in B, shape (3,) or (n, 3).
        target: MPOI in B [m], shape (3,) or (n, 3).
        task: Thresholds ``eps_min``, ``eps_max`` [m] and ``pointing_tol_deg`` [deg].

    Returns:
        bool if all inputs are single vectors, else a bool array (n,).
    """
    t = _check_task(task)
    tips, axes, targets, single = _broadcast(tip, axis, target)
    ok = _epmc_ok_batch(tips, axes, targets, t.eps_min, t.eps_max,
                        math.radians(t.pointing_tol_deg))
    return bool(ok[0]) if single else ok


def mtc(times: np.ndarray, tips: np.ndarray, axes: np.ndarray, target: np.ndarray,
        task: TaskConfig) -> bool:
    """Manipulation temporal condition (eq. 6) over a sampled hold.

    The rule: EPMC holds at every sample and ``times[-1] - times[0] >= task.xi - 1e-9``.
    The paper's |K_m| >= xi is read as the duration spanned by the samples [s]; the 1 ns
    slack absorbs rounding in spans such as that of ``0.3 + np.linspace(0, 2, 21)``. A single
    sample satisfies MTC only if ``xi`` is 0. Sampling gaps are not checked: the caller
    chooses a sample rate fine enough for the motion.

    Args:
        times: Sample times [s], shape (n,), n >= 1, strictly increasing.
        tips: Tool tip positions in B [m], shape (n, 3).
        axes: Unit tool axes in B, shape (n, 3).
        target: MPOI in B [m], shape (3,) or (n, 3).
        task: Thresholds, including the hold time ``xi`` [s].
    """
    t = _check_task(task)
    ts = _as_float_array(times, (None,), "times")
    n = len(ts)
    if n == 0:
        raise InputError("times must hold at least one sample")
    if np.any(np.diff(ts) <= 0.0):
        raise InputError("times must be strictly increasing")
    p = _as_float_array(tips, (n, 3), "tips")
    a = _as_float_array(axes, (n, 3), "axes")
    ok = epmc(p, a, target, t)
    return bool(np.all(ok) and ts[-1] - ts[0] >= t.xi - _TIME_TOL)
