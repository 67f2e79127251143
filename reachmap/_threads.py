"""numba's threading layer: let numba find pip's TBB, so that the IK kernels balance.

The batch IK kernels run one ``prange`` iteration per target, and the cost of a target
varies by orders of magnitude (one seed that converges at once, or a max-min refinement
from every seed). numba's OpenMP and workqueue layers hand each thread one contiguous block
of iterations, whatever the chunk size, so one thread idles while the other finishes its
block. The TBB layer schedules the chunks by work stealing, and the IK wrappers launch
their kernels with a chunk size of 1 (:data:`reachmap.ik.CHUNK`): on the 2-core machine the
default maps build about 14 % faster. The maps are bitwise the same: every iteration
writes only its own outputs, so the schedule cannot change a result.

numba selects TBB by itself when it can load ``libtbb.so.12``, but pip's ``tbb`` wheel puts
that library in ``<prefix>/lib``, where the dynamic loader does not look in a virtual
environment, and numba then falls back to OpenMP without a word. :func:`preload_tbb` loads
the library from the path in the wheel's file list; the loader then resolves numba's
dependency on it by name. It only makes TBB loadable: ``NUMBA_THREADING_LAYER`` still
decides which layer runs.
"""

from __future__ import annotations

import ctypes
from importlib import metadata

# the names numba loads (numba.np.ufunc.parallel._check_tbb_version_compatible)
_TBB_NAMES = ("libtbb.so.12", "libtbb.12.dylib", "tbb12.dll")


def preload_tbb() -> bool:
    """Load the TBB library of the installed ``tbb`` distribution, if there is one.

    Returns whether it was loaded. Never raises: without TBB numba uses OpenMP, with the
    same results.
    """
    try:
        files = metadata.files("tbb") or ()
    except metadata.PackageNotFoundError:
        return False
    for f in files:
        if f.name in _TBB_NAMES:
            try:
                ctypes.CDLL(str(f.locate()), mode=getattr(ctypes, "RTLD_GLOBAL", 0))
            except OSError:
                return False
            return True
    return False
