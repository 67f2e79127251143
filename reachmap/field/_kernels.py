"""Compiled kernels of the field planner (private, pure: arrays in, arrays out).

Kept apart from :mod:`reachmap.field._planner` so that editing the planner does not
invalidate their numba cache.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from reachmap.planning.energy import _cost


@njit(cache=True)
def _lower_branch(k1: np.ndarray, x3: np.ndarray, leg2: np.ndarray, power: int, beta: float,
                  gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """min_j c_f(k1_i, x3_j) + leg2_j and its argmin, for k1 (n, 3), x3 (m, 3)."""
    n = k1.shape[0]
    cl = np.empty(n)
    arg = np.zeros(n, dtype=np.int64)
    for i in range(n):
        best = np.inf
        for j in range(x3.shape[0]):
            v = _cost(k1[i, 0], k1[i, 1], k1[i, 2], x3[j, 0], x3[j, 1], x3[j, 2], power, beta,
                      gamma, True) + leg2[j]
            if v < best:
                best = v
                arg[i] = j
        cl[i] = best
    return cl, arg
