"""Process set-up for the compiled kernels, done once and only when asked.

:func:`configure` is what ``import reachmap`` used to do as a side effect:

* ``OMP_WAIT_POLICY=PASSIVE`` unless it is set: the builder and the planner launch many
  short parallel kernels, and spinning OpenMP workers make each launch cost milliseconds
  on a busy 2-core machine (only effective before numba starts its OpenMP layer);
* numba's on-disk caches of the package are removed when a kernel source changed
  (:mod:`reachmap._jitcache`: numba does not notice a changed callee in another file),
  wherever numba keeps them (``__pycache__``, ``NUMBA_CACHE_DIR``, the user-wide folder);
* pip's TBB library is loaded so that numba can pick its work-stealing threading layer
  (:mod:`reachmap._threads`).

The CLI calls it before any command runs; the public functions that run kernels
(:func:`reachmap.builder.build_maps`, the IK wrappers, the planners) call it too, so a
library user never has to. It is cheap after the first call.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from pathlib import Path

__all__ = ["RuntimeState", "configure"]


@dataclass(frozen=True)
class RuntimeState:
    """What :func:`configure` did (in the process that called it first)."""

    cache_cleared: bool  # numba cache files of the package were removed (stale sources)
    tbb_loaded: bool  # pip's TBB library was loaded (numba may use its TBB layer)
    omp_wait_policy: str  # OMP_WAIT_POLICY in force after the call


_STATE: RuntimeState | None = None
_LOCK = threading.Lock()


def configure() -> RuntimeState:
    """Prepare this process for reachmap's kernels (once; later calls return the first
    call's state).

    Returns:
        what was done, see :class:`RuntimeState`. Never raises: a cache folder that cannot
        be written is left alone (numba cannot write its caches there either), and without
        TBB numba uses OpenMP with the same results.
    """
    global _STATE
    if _STATE is not None:
        return _STATE
    with _LOCK:
        if _STATE is None:
            from reachmap import _jitcache, _threads

            os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
            cleared = _jitcache.refresh(Path(__file__).resolve().parent)
            tbb = _threads.preload_tbb()
            _STATE = RuntimeState(cache_cleared=cleared, tbb_loaded=tbb,
                                  omp_wait_policy=os.environ["OMP_WAIT_POLICY"])
    return _STATE
