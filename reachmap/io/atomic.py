"""Atomic file writes: a reader sees the old file or the new one, never half of one.

Used for every small file reachmap writes besides the HDF5 maps (which
:func:`reachmap.io.hdf5.save_map` writes the same way): sweep tables and specs, field
plans and study tables.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def process_umask() -> int:
    """The process umask, read from /proc without changing it (0o022 when unknown)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    return 0o022


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``path`` atomically: a temporary file in its folder, flushed, renamed over it,
    with the permissions of a new file (``0o666`` less the umask). On any failure the
    target is untouched and the temporary file removed; OSError propagates."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~process_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
