"""numba's threading layer: let numba find pip's TBB, for the ``prange`` kernels.

The batch IK kernels are serial ``nogil`` kernels run on numba's thread count by
:func:`reachmap.model.kinematics.run_rows` (Python threads taking interleaved pieces of a
batch), so they no longer depend on the threading layer. The builder's and the planner's
``prange`` kernels do: numba's OpenMP and workqueue layers hand each thread one contiguous
block of iterations, whatever their cost, while the TBB layer schedules them by work
stealing. Results are bitwise the same under every layer: every iteration writes only its
own outputs.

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
