"""Stale numba caches across modules: reachmap._jitcache."""

from __future__ import annotations

import re
from pathlib import Path

import reachmap
from reachmap import _jitcache

PKG = Path(reachmap.__file__).resolve().parent


def test_every_kernel_module_is_hashed():
    # a kernel module left out would keep serving stale code to the kernels that call it
    cached = {p.relative_to(PKG).as_posix() for p in PKG.rglob("*.py")
              if re.search(r"njit\(.*cache=True", p.read_text())}
    assert cached == set(_jitcache.KERNEL_MODULES)


def _fake_package(tmp_path: Path) -> Path:
    for name in _jitcache.KERNEL_MODULES:
        f = tmp_path / name
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(f"# {name}\n")
        cache = f.parent / "__pycache__"
        cache.mkdir(exist_ok=True)
        (cache / f"{f.stem}.k-1.py311.nbi").write_bytes(b"index")
        (cache / f"{f.stem}.k-1.py311.1.nbc").write_bytes(b"code")
        (cache / f"{f.stem}.cpython-311.pyc").write_bytes(b"pyc")
    return tmp_path


def _numba_files(pkg: Path) -> list[Path]:
    return sorted([*pkg.rglob("*.nbi"), *pkg.rglob("*.nbc")])


def test_caches_of_changed_kernels_are_removed(tmp_path):
    pkg = _fake_package(tmp_path)
    assert _jitcache.refresh(pkg)  # no stamp yet: unknown sources
    assert _numba_files(pkg) == []
    assert len(list(pkg.rglob("*.pyc"))) == len(_jitcache.KERNEL_MODULES)  # others stay
    (pkg / "__pycache__" / "ik.k-1.py311.nbi").write_bytes(b"index")
    assert not _jitcache.refresh(pkg)  # same sources: the new cache is kept
    assert len(_numba_files(pkg)) == 1
    # an edit of one module (here occlusion.py) invalidates the caches of all of them
    (pkg / "occlusion.py").write_text("# changed\n")
    assert _jitcache.refresh(pkg)
    assert _numba_files(pkg) == []


def test_unreadable_sources_leave_caches_alone(tmp_path):
    pkg = _fake_package(tmp_path)
    (pkg / "nsv.py").unlink()
    assert not _jitcache.refresh(pkg)
    assert len(_numba_files(pkg)) == 2 * (len(_jitcache.KERNEL_MODULES) - 1) + 2
