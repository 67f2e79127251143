"""Per-layer checkpoints of a build: one ``.npz`` per pass and layer in a folder, written
atomically, and a ``meta.json`` that says which build they belong to (another build in the
same folder starts over)."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from reachmap.builder._layers import _Layer
from reachmap.errors import ReachmapError


class _Checkpoints:
    """The checkpoint folder of one build (``folder`` None: nothing is stored).

    Args:
        folder: where the checkpoints go (created if missing).
        meta: what identifies the build (robot hash, config, grid, pipeline, version);
            checkpoints written for another ``meta`` are deleted.
        shape: (nx, ny) of every layer; nq: joints.
    """

    def __init__(self, folder: str | os.PathLike | None, meta: dict[str, Any],
                 shape: tuple[int, int], nq: int) -> None:
        self.folder = None if folder is None else Path(folder)
        self.shape, self.nq = tuple(shape), nq
        if self.folder is None:
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        mp = self.folder / "meta.json"
        if mp.is_file():
            try:
                old = json.loads(mp.read_text())
            except (OSError, ValueError):
                old = None
            if old != meta:  # another build: start over
                for f in self.folder.glob("*.npz"):
                    f.unlink()
        mp.write_text(json.dumps(meta, sort_keys=True))

    def layer(self, name: str, compute: Callable[[], _Layer]) -> _Layer:
        """The layer checkpointed as ``name``, else ``compute()``, checkpointed."""
        lay = self.load(name)
        if lay is None:
            lay = compute()
            self.save(name, lay)
        return lay

    def path(self, name: str) -> Path:
        """The file of checkpoint ``name`` (a folder must be set)."""
        assert self.folder is not None
        return self.folder / f"{name}.npz"

    def save(self, name: str, layer: _Layer) -> None:
        """Write one layer's checkpoint atomically (temporary file, fsync, rename)."""
        if self.folder is None:
            return
        tmp = self.folder / f".{name}.tmp.npz"
        try:
            np.savez(tmp, feasible=layer.feasible, q=layer.q, quality=layer.quality,
                     stats=np.array([layer.solves, layer.seconds]))
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, self.path(name))
        except OSError as err:
            tmp.unlink(missing_ok=True)
            raise ReachmapError(f"cannot write checkpoint {tmp}: {err.strerror or err}") from err

    def load(self, name: str) -> _Layer | None:
        """The layer checkpointed as ``name``; None if there is none, or it is damaged or
        of another grid (it is then recomputed)."""
        if self.folder is None:
            return None
        p = self.path(name)
        if not p.is_file():
            return None
        try:
            with np.load(p, allow_pickle=False) as z:
                lay = _Layer(z["feasible"].astype(bool), z["q"].astype(float),
                             z["quality"].astype(float), int(z["stats"][0]),
                             float(z["stats"][1]))
        except (OSError, ValueError, KeyError):
            return None  # a damaged checkpoint is recomputed
        if lay.feasible.shape != self.shape or lay.q.shape != self.shape + (self.nq,):
            return None
        return lay
