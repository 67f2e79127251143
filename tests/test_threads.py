"""numba's threading layer (reachmap._threads): TBB is found, and the schedule changes no
result."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from reachmap import _threads
from reachmap.ik import solve_pointat_batch, solve_view_batch

# the package requires tbb where its wheels exist (pyproject.toml)
HAS_TBB_WHEEL = platform.machine() in ("x86_64", "AMD64")

_SOLVE = """
import sys
import numpy as np
import numba
from reachmap.model.registry import load_robot
from reachmap.ik import solve_pointat_batch, solve_view_batch
d = np.load(sys.argv[1])
robot = load_robot("spot_z1")
v = solve_view_batch(robot, d["discs"], d["seeds"], max_iter=10, good=0.05,
                     refine_iters=30, refine_seeds=2, occ_seeds=2)
m = solve_pointat_batch(robot, d["targets"], d["seeds"], max_iter=60, cone=True)
np.savez(sys.argv[2], vq=v.q, vok=v.ok, vqual=v.quality, vaux=v.aux, mq=m.q, mok=m.ok,
         mqual=m.quality, maux=m.aux)
print(numba.threading_layer())
"""


def _run(layer: str | None, inp: Path, out: Path) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    if layer is not None:
        env["NUMBA_THREADING_LAYER"] = layer
    p = subprocess.run([sys.executable, "-c", _SOLVE, str(inp), str(out)], env=env,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout.strip().splitlines()[-1]


def test_preload_finds_the_tbb_wheel():
    assert _threads.preload_tbb() == HAS_TBB_WHEEL


_LAYER = """
import sys
from reachmap.runtime import configure
if sys.argv[1] == "configure":
    configure()
import numba
import numpy as np

@numba.njit(parallel=True)
def total(x):
    s = 0.0
    for i in numba.prange(x.size):
        s += x[i]
    return s

assert total(np.ones(1000)) == 1000.0
print(numba.threading_layer())
"""


@pytest.mark.subprocess
def test_numba_picks_tbb_after_configure():
    """configure() (not the import of reachmap) makes TBB loadable before numba chooses its
    threading layer; without it numba falls back to OpenMP in this virtual environment."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    layers = {}
    procs = {how: subprocess.Popen([sys.executable, "-c", _LAYER, how], env=env, text=True,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for how in ("configure", "import")}  # both at once: independent processes
    for how, p in procs.items():
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-2000:]
        layers[how] = out.strip().splitlines()[-1]
    assert layers["configure"] == ("tbb" if HAS_TBB_WHEEL else "omp")
    import ctypes.util

    if HAS_TBB_WHEEL and ctypes.util.find_library("tbb") is None \
            and not os.environ.get("LD_LIBRARY_PATH"):
        assert layers["import"] != "tbb"  # the import alone loads nothing (no system TBB)


@pytest.mark.slow
@pytest.mark.subprocess
def test_tbb_layer_is_chosen_and_the_schedule_changes_no_result(spot, tmp_path):
    """A fresh process picks numba's TBB layer by itself (reachmap loads the wheel's
    library); its IK results, one target per chunk with work stealing, are bitwise those of
    the OpenMP layer (one contiguous block per thread) and of this process."""
    rng = np.random.default_rng(7)
    n = 48
    discs = np.stack([rng.uniform(0.4, 1.2, n), rng.uniform(-0.6, 0.6, n),
                      rng.uniform(0.2, 0.3, n)], 1)
    targets = np.stack([rng.uniform(0.2, 0.9, n), rng.uniform(-0.5, 0.5, n), np.zeros(n)], 1)
    seeds = rng.uniform(spot.chain.lower, spot.chain.upper, (n, 4, spot.nq))
    seeds[::5, 2:] = np.nan  # empty seeds: rows of uneven cost
    inp = tmp_path / "in.npz"
    np.savez(inp, discs=discs, targets=targets, seeds=seeds)
    layer = _run(None, inp, tmp_path / "default.npz")
    assert layer == ("tbb" if HAS_TBB_WHEEL else "omp")
    assert _run("omp", inp, tmp_path / "omp.npz") == "omp"
    v = solve_view_batch(spot, discs, seeds, max_iter=10, good=0.05, refine_iters=30,
                         refine_seeds=2, occ_seeds=2)
    m = solve_pointat_batch(spot, targets, seeds, max_iter=60, cone=True)
    here = dict(vq=v.q, vok=v.ok, vqual=v.quality, vaux=v.aux, mq=m.q, mok=m.ok,
                mqual=m.quality, maux=m.aux)
    a, b = np.load(tmp_path / "default.npz"), np.load(tmp_path / "omp.npz")
    assert v.ok.any() and m.ok.any()  # the comparison covers solved targets
    for k, x in here.items():
        assert np.array_equal(a[k], b[k], equal_nan=True), k
        assert np.array_equal(a[k], x, equal_nan=True), k
