"""Element-wise copy of one vector into another, for the kernels.

``copy_into(dst, src)`` replaces the slice assignment ``dst[:] = src`` inside numba
kernels. numba compiles, for every slice assignment from an array, the error path that
formats ``"cannot assign slice of shape ... from input of shape ..."``: string formatting
that costs about 4 s of numba's compile time in each process on first use, while the
kernels always copy vectors of equal length. The loop writes the same values.

Nothing runs on import but the decorator; the kernel is compiled on first call.
"""

from __future__ import annotations

import numba as nb

__all__ = ["copy_into"]


@nb.njit(cache=True)
def copy_into(dst, src):  # pragma: no cover - compiled
    """dst[k] = src[k] for k < len(dst): dst (n,), src (n,) of any layout (equal lengths;
    not checked, as the callers allocate both)."""
    for k in range(dst.shape[0]):
        dst[k] = src[k]
