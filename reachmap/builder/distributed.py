"""The Dask cluster a build or a sweep runs on: a local one that reachmap starts
(``--workers N``), or an existing one (``--scheduler tcp://HOST:PORT``).

Dask does the scheduling, the retries and the worker restarts; reachmap only cuts its
builds into tasks (:mod:`reachmap.builder.jobs`). ``dask[distributed]`` is an optional
dependency: ``pip install "reachmap[distributed]"``.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from typing import Any

from reachmap.errors import ConfigError, ReachmapError

__all__ = ["check_cluster_options", "local_cluster_threads", "open_client"]

INSTALL_HINT = 'pip install "reachmap[distributed]"'


def _distributed() -> Any:
    try:
        import distributed
    except ImportError as err:
        raise ReachmapError(f"parallel and distributed builds need Dask: {INSTALL_HINT}"
                            ) from err
    return distributed


def local_cluster_threads(workers: int, cpus: int | None = None) -> int:
    """Threads per worker of a local cluster of ``workers`` processes: the machine's cores
    shared out (at least 1). Each worker runs one build part at a time on that many numba
    threads."""
    n = cpus if cpus is not None else (len(os.sched_getaffinity(0))
                                       if hasattr(os, "sched_getaffinity") else os.cpu_count())
    return max(1, int(n or 1) // max(1, workers))


def check_cluster_options(workers: int | None = None, scheduler: str | None = None,
                          threads: int | None = None) -> None:
    """Check the options of :func:`open_client` before anything is started or read.

    Raises:
        ConfigError: ``workers`` and ``scheduler`` both given, ``workers`` < 1, ``threads``
            < 1, or ``threads`` without ``workers``.
    """
    if workers is not None and scheduler is not None:
        raise ConfigError("give --workers N (a local cluster) or --scheduler ADDR (an "
                          "existing one), not both")
    if threads is not None and workers is None:
        raise ConfigError("--threads-per-worker sets the workers of a local cluster: give "
                          "it with --workers N (an existing cluster's workers have their "
                          "own --nthreads)")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {workers}")
    if threads is not None and threads < 1:
        raise ConfigError(f"threads per worker must be at least 1, got {threads}")


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None,
                timeout: float = 30.0, threads: int | None = None) -> Iterator[Any]:
    """A Dask client for a build, or None (no ``workers`` and no ``scheduler``: build in
    this process, serially).

    Args:
        workers: start a local cluster of that many worker processes (each with
            :func:`local_cluster_threads` threads), closed on exit.
        scheduler: the address of a running scheduler (``tcp://HOST:PORT``); its workers
            need reachmap installed (the robot's texts travel with the tasks).
        timeout: seconds to wait for the scheduler [s].
        threads: threads per worker of a local cluster (default
            :func:`local_cluster_threads`: the cores shared out).

    Raises:
        ConfigError: see :func:`check_cluster_options`.
        ReachmapError: Dask missing, or the scheduler cannot be reached.
    """
    check_cluster_options(workers, scheduler, threads)
    if workers is None and scheduler is None:
        yield None
        return
    dd = _distributed()
    if scheduler is not None:
        try:
            client = dd.Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError) as err:
            raise ReachmapError(f"cannot reach the Dask scheduler at {scheduler}: "
                                f"{str(err).splitlines()[0] if str(err) else type(err).__name__}"
                                ) from err
        try:
            yield client
        finally:
            client.close()
        return
    assert workers is not None
    cluster = dd.LocalCluster(
        n_workers=workers, threads_per_worker=threads or local_cluster_threads(workers),
        processes=True, dashboard_address=None, silence_logs=logging.ERROR)
    try:
        with dd.Client(cluster) as client:
            yield client
    finally:
        cluster.close()
