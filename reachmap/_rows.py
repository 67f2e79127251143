"""Run a serial batch kernel over the rows of a batch on numba's thread count.

Every batch kernel of reachmap (the IK solvers, the planner's searches and its expectation
evaluator) is one serial numba function ``kernel(first, step, *args)`` that does the rows
first, first + step, ... and releases the GIL (``nogil=True``); :func:`run_rows` runs it
from a pool of Python threads. No kernel is compiled a second time with ``parallel=True``
(numba's ``prange`` compiles the loop body and its launcher: about twice the compile time),
and the results do not depend on the thread count or the schedule: each row writes only its
own outputs (``tests/test_threads.py``).

Light on purpose (numba, no Pinocchio): the planner imports it.
"""

from __future__ import annotations

import itertools
import threading
from concurrent.futures import ThreadPoolExecutor

import numba as nb

__all__ = ["run_rows"]

# a batch is cut into this many interleaved pieces per thread (piece p: rows p, p + P,
# p + 2 P, ... of P pieces), which the threads take in turn: a row's cost may vary by
# orders of magnitude (an IK target) and neighbouring rows cost alike, so every piece is
# a sample of the whole batch, and the few calls keep the per-call cost of the kernel's
# arguments small; the results do not depend on the schedule (each row writes only its
# own outputs)
_PIECES_PER_THREAD = 4
_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def _pool(workers: int) -> ThreadPoolExecutor:
    """The threads that run batch kernels beside the calling one (made once)."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None or _POOL._max_workers < workers:
            _POOL = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="reachmap-rows")
        return _POOL


def run_rows(kernel, args: tuple, n: int, min_rows: int = 1) -> None:
    """Run ``kernel(first, step, *args)`` over the rows [0, n) on numba's thread count.

    ``kernel`` is serial, releases the GIL (``nogil``) and does the rows first, first +
    step, ... < n, so Python threads run it in parallel: the batch is cut into
    interleaved pieces (at most ``_PIECES_PER_THREAD`` per thread, each of at least
    ``min_rows`` rows) that the threads (this one included) take in turn until none is
    left. After an exception in a piece (or Ctrl-C in this thread) no thread takes another
    piece; the first exception of this thread, else of a pool thread, is raised.

    Args:
        kernel: ``kernel(first, step, *args)``, a numba kernel compiled with ``nogil=True``.
        args: its arguments after ``first`` and ``step``.
        n: the rows of the batch.
        min_rows: fewest rows per piece: a batch of fewer than ``2 * min_rows`` rows runs
            in this thread alone (starting threads would cost more than the work).
    """
    nt = max(1, min(nb.get_num_threads(), n))
    pieces = max(1, min(nt * _PIECES_PER_THREAD, n // max(1, min_rows)))
    if nt == 1 or pieces == 1:
        kernel(0, 1, *args)
        return
    nxt = itertools.count()  # next() is atomic under the GIL
    stop = threading.Event()  # an error or Ctrl-C anywhere: no thread takes another piece

    def work() -> None:
        while not stop.is_set():
            p = next(nxt)
            if p >= pieces:
                return
            try:
                kernel(p, pieces, *args)
            except BaseException:
                stop.set()
                raise

    futures = [_pool(nt - 1).submit(work) for _ in range(nt - 1)]
    try:
        work()
    except BaseException:  # Ctrl-C (or an error) here: let the threads end, keep this one
        stop.set()
        for f in futures:
            try:
                f.result()
            except Exception:  # noqa: BLE001, S110 - a consequence of the interrupt
                pass
        raise
    for f in futures:
        f.result()
