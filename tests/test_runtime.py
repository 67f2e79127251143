"""Importing reachmap has no side effects; reachmap.runtime.configure() does the process
set-up, once (issue 21, item 3).

Each check runs in a fresh interpreter: this test process has long imported numba.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import reachmap
from reachmap import _jitcache

PKG = Path(reachmap.__file__).resolve().parent

# run in a child: the environment, the modules and the shared objects after `import ...`
_PROBE = r"""
import json, os, sys
before = dict(os.environ)
for name in sys.argv[1].split(","):
    __import__(name)
after = dict(os.environ)
with open("/proc/self/maps") as f:
    libs = sorted({ln.split()[-1] for ln in f if ln.strip().endswith(".so")
                   or ".so." in ln.split()[-1]})
print(json.dumps({"before": before, "after": after, "modules": sorted(sys.modules),
                  "libs": libs}))
"""

HEAVY_MODULES = ("numpy", "numba", "llvmlite", "scipy", "matplotlib", "h5py", "pinocchio",
                 "tbb", "coal", "hppfcl")
HEAVY_LIBS = ("libtbb", "libomp", "libgomp", "libiomp", "llvmlite", "libpinocchio",
              "_multiarray_umath", "libhdf5")


def _probe(modules: str, env: dict[str, str] | None = None) -> dict:
    r = subprocess.run([sys.executable, "-c", _PROBE, modules], capture_output=True,
                       text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


def _fake_stale_caches(cache_root: Path) -> list[Path]:
    """numba cache files, with a stamp of other sources, where numba would look for the
    package's kernels under ``NUMBA_CACHE_DIR=cache_root``."""
    files = []
    modules = _jitcache.kernel_modules(PKG)
    for d, _ in _jitcache.cache_dirs(PKG, modules, {"NUMBA_CACHE_DIR": str(cache_root)}):
        d.mkdir(parents=True, exist_ok=True)
        (d / _jitcache.STAMP).write_text("stale")
        for name in ("k-1.py311.nbi", "k-1.py311.1.nbc"):
            (d / name).write_bytes(b"stale kernel")
            files.append(d / name)
    return files


@pytest.mark.subprocess
@pytest.mark.parametrize("modules", ["reachmap", "reachmap.cli", "reachmap.cli,reachmap.errors"])
def test_import_changes_no_environment_and_loads_no_library(modules, tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    stale = _fake_stale_caches(tmp_path / "cache")
    d = _probe(modules, env)
    assert d["after"] == d["before"]
    loaded = [m for m in d["modules"] if m.split(".")[0] in HEAVY_MODULES]
    assert loaded == []
    assert not any(any(h in lib for h in HEAVY_LIBS) for lib in d["libs"]), d["libs"]
    assert all(f.exists() for f in stale)  # import removed no cache file


@pytest.mark.subprocess
def test_the_probe_sees_what_configure_does(tmp_path):
    """The same probe after configure(): the stale caches are gone (so the check above
    can fail), and still no environment variable is set."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    stale = _fake_stale_caches(tmp_path / "cache")
    code = ("import json, os; before = dict(os.environ); from reachmap.runtime import "
            "configure; s = configure(); t = configure(); print(json.dumps([s.cache_cleared, "
            "s is t, dict(os.environ) == before]))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    cleared, same, env_same = json.loads(r.stdout)
    assert cleared is True and same is True and env_same is True
    assert not any(f.exists() for f in stale)


def test_configure_is_idempotent():
    from reachmap.runtime import configure

    assert configure() is configure()


def test_configure_with_current_caches_removes_nothing(tmp_path):
    """A cache folder stamped with the current sources is kept; one stamped otherwise is
    emptied and re-stamped (in NUMBA_CACHE_DIR, where numba then keeps the caches)."""
    env = {"NUMBA_CACHE_DIR": str(tmp_path)}
    files = _fake_stale_caches(tmp_path)
    assert _jitcache.refresh(PKG, env)
    assert not any(f.exists() for f in files)
    files = _fake_stale_caches(tmp_path)
    digest = _jitcache.kernel_digest(PKG)
    for f in files:
        (f.parent / _jitcache.STAMP).write_text(digest)
    assert not _jitcache.refresh(PKG, env)
    assert all(f.exists() for f in files)
