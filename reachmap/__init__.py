"""reachmap: inverse-reachability maps and CAPM planning for mobile manipulators.

Set ``OMP_WAIT_POLICY`` to PASSIVE (unless set): the map builder and the planner launch
many short parallel numba kernels, and spinning OpenMP workers make each launch cost
milliseconds on a busy 2-core machine.

Numba's cache files are removed when any kernel source changed (:mod:`reachmap._jitcache`),
and pip's TBB library is loaded so that numba can pick its work-stealing threading layer
(:mod:`reachmap._threads`).
"""

import os
from pathlib import Path

from . import _jitcache, _threads

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
_jitcache.refresh(Path(__file__).resolve().parent)
_threads.preload_tbb()

__version__ = "0.1.0"
