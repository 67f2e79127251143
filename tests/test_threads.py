"""The batch kernels' results do not depend on the thread count, and
reachmap._rows.run_rows gives every row to exactly one call."""

from __future__ import annotations

import threading

import numba
import numpy as np
import pytest

from reachmap._rows import run_rows
from reachmap.ik import solve_pointat_batch, solve_view_batch

TWO = min(2, numba.config.NUMBA_NUM_THREADS)


def _on_threads(n: int, fn, *args, **kw):
    old = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        return fn(*args, **kw)
    finally:
        numba.set_num_threads(old)


def _calls(n: int, threads: int, min_rows: int = 1) -> list[tuple[int, int, int]]:
    """(first, step, thread id) of each call run_rows makes of a Python kernel."""
    calls = []
    lock = threading.Lock()

    def kernel(first: int, step: int, out: np.ndarray) -> None:
        with lock:
            calls.append((first, step, threading.get_ident()))
        out[first::step] += 1

    out = np.zeros(n, dtype=np.int64)
    _on_threads(threads, run_rows, kernel, (out,), n, min_rows)
    assert np.all(out == 1), "every row exactly once"
    return calls


@pytest.mark.parametrize("n", [1, 2, 7, 64, 1001])
def test_run_rows_gives_every_row_to_one_call(n):
    for threads in (1, TWO):
        calls = _calls(n, threads)
        steps = {c[1] for c in calls}
        assert len(steps) == 1 and sorted(c[0] for c in calls) == list(range(steps.pop()))


def test_small_batches_run_in_the_calling_thread():
    me = threading.get_ident()
    assert _calls(100, TWO, min_rows=64) == [(0, 1, me)]  # < 2 pieces of 64 rows
    assert _calls(5, 1) == [(0, 1, me)]  # one thread
    big = _calls(1000, TWO, min_rows=64)
    assert len(big) > 1 and all(c[1] == len(big) for c in big)


def test_an_error_in_a_piece_reaches_the_caller_and_stops_the_batch():
    import time

    done = []

    def kernel(first: int, step: int) -> None:
        if first == 0:
            raise ValueError("piece 0")
        time.sleep(0.05)
        done.append(first)

    with pytest.raises(ValueError, match="piece 0"):
        _on_threads(TWO, run_rows, kernel, (), 100)
    assert len(done) <= 2  # of 7 other pieces: at most the one running when it failed


def test_ik_results_do_not_depend_on_the_thread_count(spot):
    """The view and point-at solvers on rows of very uneven cost (some seeds empty): the
    same bits on 1 and 2 threads."""
    rng = np.random.default_rng(7)
    n = 24
    discs = np.stack([rng.uniform(0.4, 1.2, n), rng.uniform(-0.6, 0.6, n),
                      rng.uniform(0.2, 0.3, n)], 1)
    targets = np.stack([rng.uniform(0.2, 0.9, n), rng.uniform(-0.5, 0.5, n), np.zeros(n)], 1)
    seeds = rng.uniform(spot.chain.lower, spot.chain.upper, (n, 4, spot.nq))
    seeds[::5, 2:] = np.nan  # empty seeds: rows of uneven cost
    kw = dict(max_iter=10, good=0.05, refine_iters=30, refine_seeds=2, occ_seeds=2)
    v1 = _on_threads(1, solve_view_batch, spot, discs, seeds, **kw)
    v2 = _on_threads(TWO, solve_view_batch, spot, discs, seeds, **kw)
    m1 = _on_threads(1, solve_pointat_batch, spot, targets, seeds, max_iter=60, cone=True)
    m2 = _on_threads(TWO, solve_pointat_batch, spot, targets, seeds, max_iter=60, cone=True)
    assert v1.ok.any() and m1.ok.any()  # the comparison covers solved targets
    for a, b in ((v1, v2), (m1, m2)):
        for k in ("q", "ok", "quality", "aux"):
            assert np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True), k
