"""Numba's on-disk cache, and kernels that compile in kernels of other modules.

numba invalidates a cached kernel when its own source file changes, not when a kernel it
calls (and compiles into itself) changes in another file: after an edit of
``occlusion.py`` alone, the cached view solver of ``ik.py`` would go on running the old
occlusion test. On import, reachmap compares one hash of all its kernel source files with
the one stored beside the caches and, if it differs, removes the package's cache files, so
that every kernel is compiled again (about 30 s once).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

# every module with numba kernels (``cache=True``), relative to the package
KERNEL_MODULES = (
    "kinematics.py", "nsv.py", "epmc.py", "occlusion.py", "clearance.py", "ik.py", "build.py",
    "planning/_geometry.py", "planning/_search.py", "planning/energy.py",
    "planning/expectation.py",
)
STAMP = "reachmap-kernels.sha256"


def kernel_digest(pkg_dir: Path) -> str | None:
    """SHA-256 of the kernel modules' sources, or None if one cannot be read."""
    h = hashlib.sha256()
    for name in KERNEL_MODULES:
        try:
            h.update((pkg_dir / name).read_bytes())
        except OSError:
            return None
    return h.hexdigest()


def refresh(pkg_dir: Path) -> bool:
    """Remove numba's cache files under ``pkg_dir`` unless they were made from the current
    kernel sources; returns whether any were removed. Never raises: on a read-only install
    numba does not cache either."""
    digest = kernel_digest(pkg_dir)
    if digest is None:
        return False
    removed = False
    for cache in {(pkg_dir / m).parent / "__pycache__" for m in KERNEL_MODULES}:
        stamp = cache / STAMP
        try:
            if stamp.read_text() == digest:
                continue
        except OSError:
            pass
        try:
            for f in [*cache.glob("*.nbi"), *cache.glob("*.nbc")]:
                f.unlink(missing_ok=True)
                removed = True
            cache.mkdir(exist_ok=True)
            stamp.write_text(digest)
        except OSError:
            pass
    return removed
