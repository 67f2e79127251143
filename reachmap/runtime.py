"""Process set-up for the compiled kernels, done once and only when asked.

:func:`configure` is what ``import reachmap`` used to do as a side effect: numba's on-disk
caches of the package are removed when a kernel source changed (:mod:`reachmap._jitcache`:
numba does not notice a changed callee in another file), wherever numba keeps them
(``__pycache__``, ``NUMBA_CACHE_DIR``, the user-wide folder). It sets no environment
variable and loads no library. No kernel uses numba's parallel threading layer (every batch
kernel is serial and releases the GIL; :func:`reachmap._rows.run_rows` runs it on Python
threads); numba still starts that layer when its thread count is first read.

The CLI calls it before any command runs; the public functions that run kernels
(:func:`reachmap.builder.build_maps`, the IK wrappers, the planners) call it too, so a
library user never has to. It is cheap after the first call.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path

__all__ = ["RuntimeState", "configure"]


@dataclass(frozen=True)
class RuntimeState:
    """What :func:`configure` did (in the process that called it first)."""

    cache_cleared: bool  # numba cache files of the package were removed (stale sources)


_STATE: RuntimeState | None = None
_LOCK = threading.Lock()


def configure() -> RuntimeState:
    """Prepare this process for reachmap's kernels (once; later calls return the first
    call's state).

    Returns:
        what was done, see :class:`RuntimeState`. Never raises: a cache folder that cannot
        be written is left alone (numba cannot write its caches there either).
    """
    global _STATE
    if _STATE is not None:
        return _STATE
    with _LOCK:
        if _STATE is None:
            from reachmap import _jitcache

            _STATE = RuntimeState(cache_cleared=_jitcache.refresh(Path(__file__).resolve().parent))
    return _STATE
