"""Compile the R_o kernels in a second process while the build compiles the others.

numba compiles one kernel at a time in a process (its compiler holds a lock), and a build
with an empty cache spends about 50 s of CPU compiling three kernel families: the
forward sampling's (needed first), the R_m solver's (after the sampling) and the R_o
solver's (after the R_m flood). On a machine with a second core, :func:`start_warmup`
runs ``python -m reachmap.builder._warmup`` beside the build: it compiles the R_o solver
family (:func:`reachmap.ik.solve_view_batch`, ``solve_view_clear_batch``: one batch
kernel, ``ik._view._nsv_batch``, and what it calls) into numba's on-disk cache by solving
one tiny problem on the built-in default robot (the kernels' signatures do not depend on
the robot: every robot passes the same array types). The build waits for it
(:meth:`Warmup.wait`) before its first R_o layer, then loads the kernels from the cache
instead of compiling them. The map does not depend on it: the kernels are the same
functions, compiled by the same numba, whichever process compiles them.

(Compiling the R_m family first in the build while the second process compiled the
sampling's and R_o's was tried: 54.6 s against 51.5 s median on the 5 cm build of
``benchmarks/bench_compile.py``; kernels both families call, such as the max-min step
and the arm clearance, are compiled in both processes either way.)

It starts only when it can help: the R_o kernel is not in the cache yet, numba may use at
least two threads, and ``REACHMAP_PRECOMPILE`` is not ``0``. If the second process fails
or is slower, the build compiles what it still needs itself (numba checks the cache when a
kernel is first called).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from reachmap.model.robot import RobotModel

ENV = "REACHMAP_PRECOMPILE"
"""Set to ``0`` to never start the second process."""

_KERNEL = ("ik/_view.py", "_nsv_batch")  # the R_o family's batch kernel (module, name)
_KERNEL_M = ("ik/_pointat.py", "_epmc_batch")  # the R_m family's
_KERNEL_S = ("model/kinematics.py", "_fk_batch")  # the forward sampling's

COMPILE_SECONDS = {"sampling": 3.0, "manipulation": 21.0, "observation": 26.0}
"""numba's compile time [s] of each kernel family on first use (a 2-core machine, nearly
quiet, 2026-12-21, after the kernels' slice assignments became ``copy_into``): the forward
sampling's (FK, area ratios, arm clearance) and the R_m solver's in the build
(``benchmarks/bench_compile.py --profile``), the R_o solver's alone
(``python -m reachmap.builder._warmup`` with an empty cache, 25-30 s).
The progress bar adds them to its weights when a family is not cached yet."""


def _pkg_dir() -> Path:
    return Path(__file__).resolve().parents[1]


def allowed(env: dict[str, str] | None = None) -> bool:
    """Whether a second process may run: numba may use two threads, and
    ``REACHMAP_PRECOMPILE`` does not say ``0``."""
    env = dict(os.environ) if env is None else env
    if env.get(ENV, "1").strip() == "0":
        return False
    import numba

    return numba.get_num_threads() >= 2


def uncached(env: dict[str, str] | None = None) -> dict[str, bool]:
    """Which kernel families numba must compile (their index is not in the cache), keyed
    like :data:`COMPILE_SECONDS`."""
    from reachmap import _jitcache

    d = _pkg_dir()
    return {name: not _jitcache.is_cached(d, *k, env)
            for name, k in (("sampling", _KERNEL_S), ("manipulation", _KERNEL_M),
                            ("observation", _KERNEL))}


class Warmup:
    """The second process (or none), and which kernel families were not cached when the
    build started (:func:`uncached`); :meth:`wait` returns once the process has finished."""

    def __init__(self, proc: subprocess.Popen | None,
                 cold: dict[str, bool] | None = None) -> None:
        self.proc = proc
        self.cold = dict.fromkeys(COMPILE_SECONDS, False) if cold is None else cold

    def compile_seconds(self) -> dict[str, float]:
        """Estimated seconds [s] the build itself spends compiling each family: the
        uncached ones, except the R_o family when the second process compiles it."""
        c = {k: COMPILE_SECONDS[k] if self.cold[k] else 0.0 for k in COMPILE_SECONDS}
        if self.proc is not None:
            c["observation"] = 0.0
        return c

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def wait(self, timeout: float = 600.0) -> bool:
        """Wait for the second process; returns whether it compiled the kernels (exit 0).
        After ``timeout`` seconds it is stopped (the build then compiles them itself)."""
        if self.proc is None:
            return False
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            rc = -1
        self.proc = None
        return rc == 0

    def stop(self) -> None:
        """Stop the second process if it still runs (the build ends or fails)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.proc = None


def start_warmup() -> Warmup:
    """Start the second process when the R_o kernels are not cached and it is
    :func:`allowed`; a :class:`Warmup` either way."""
    cold = uncached()
    try:
        if not cold["observation"] or not allowed():
            return Warmup(None, cold)
        proc = subprocess.Popen([sys.executable, "-m", "reachmap.builder._warmup"],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=dict(os.environ))
    except (OSError, ValueError):
        return Warmup(None, cold)
    return Warmup(proc, cold)


def compile_view_kernels(robot: RobotModel) -> None:
    """Compile the R_o solver family: one tiny NSV problem (and its collision-clear
    variant) of ``robot``."""
    from reachmap.ik import solve_view_batch, solve_view_clear_batch

    disc = np.array([[0.6, 0.0, 0.2]])
    seed = robot.q_reference()[None, None, :]
    solve_view_batch(robot, disc, seed, max_iter=1, refine_iters=1)
    solve_view_clear_batch(robot, disc, seed, iters=1)


def main() -> None:
    """The second process: the R_o kernels, on the default robot."""
    from reachmap.model.registry import DEFAULT_ROBOT, load_robot
    from reachmap.runtime import configure

    configure()
    compile_view_kernels(load_robot(DEFAULT_ROBOT))


if __name__ == "__main__":  # pragma: no cover - run by start_warmup() in a second process
    main()
