"""Progress of a build, for a person.

The builder reports through a callback ``progress(stage, done, total, info)``: ``done`` of
``total`` work units are finished, where a unit is about 0.1 s of the default build and
every layer of every stage of the pipeline has its measured share (the stages' ``cost``),
so the fraction tracks the real work; ``done`` reaches ``total`` only when the map is
complete. Calls with an unchanged ``done`` report progress within a layer (``info``).

:func:`progress_bar` turns the callback into a bar on a terminal, and into one line per
layer and pass elsewhere (a log file).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import TextIO

ProgressFn = Callable[[str, int, int, str], None]
"""``progress(stage, done, total, info)``: see the module docstring."""

ETA_FROM = 0.05
"""The line display gives a remaining-time estimate from this fraction of the work on."""

UNITS_PER_SECOND = 10
"""Work units per estimated second of the default build."""


class _Reporter:
    """The builder's side: turns finished layers into ``done``/``total`` units.

    ``start(weights)`` is called at the start of each flood with the estimated seconds of
    every unit of work it will report with :meth:`done`, in order; :meth:`finish` reports
    the last unit, when the map is complete.
    """

    def __init__(self, progress: ProgressFn | None) -> None:
        self.fn = progress
        self.floods, self.flood = 1, 0
        self.units: list[int] = []
        self.next = 0
        self.done_units = 0
        self.per_flood = 0

    @property
    def total(self) -> int:
        """All units of the build: every flood's, and one for the end."""
        return self.floods * self.per_flood + 1

    def _prefix(self, label: str) -> str:
        return f"flood {self.flood + 1}/{self.floods}, {label}" if self.floods > 1 else label

    def _emit(self, label: str, info: str) -> None:
        if self.fn is not None:
            self.fn(self._prefix(label), min(self.done_units, self.total - 1), self.total, info)

    def start(self, weights: Sequence[float]) -> None:
        """A flood starts: its units, estimated seconds each."""
        self.units = [max(1, round(w * UNITS_PER_SECOND)) for w in weights]
        self.next = 0
        if self.flood == 0:
            self.per_flood = sum(self.units)
        self.done_units = self.flood * self.per_flood

    def note(self, label: str, info: str) -> None:
        """Progress within the current unit (no work finished)."""
        self._emit(label, info)

    def done(self, label: str, info: str) -> None:
        """The next unit of work (``label``) is finished."""
        if self.next < len(self.units):
            self.done_units += self.units[self.next]
            self.next += 1
        self._emit(label, info)

    def finish(self, label: str, info: str) -> None:
        """The map is complete."""
        self.done_units = self.total
        if self.fn is not None:
            self.fn(label, self.total, self.total, info)


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 60}:{s % 60:02d}"


def progress_bar(stream: TextIO | None = None, tty: bool | None = None,
                 clock: Callable[[], float] = time.monotonic
                 ) -> tuple[ProgressFn, Callable[[], None]]:
    """A progress display fed by the build's callback; returns (callback, close).

    On a terminal (``tty``, default: ``stream.isatty()``), a tqdm bar whose percentage is
    rounded down (it shows 100 % only when the map is complete) and whose remaining time
    is the elapsed time scaled by the work left (no smoothing); elsewhere, one line per
    finished unit of work (a layer and its passes), with the same percentage and estimate.

    Args:
        stream: where to write (default ``sys.stderr``).
        tty: force the terminal bar (True) or the lines (False).
        clock: seconds, monotonic (tests pass a fake one).
    """
    out = sys.stderr if stream is None else stream
    is_tty = bool(getattr(out, "isatty", lambda: False)()) if tty is None else tty
    state: dict = {"t0": clock(), "done": 0, "bar": None}  # the build starts now

    def eta(done: int, total: int) -> str:
        el = clock() - state["t0"]
        if done <= 0 or done < ETA_FROM * total:  # too early to tell (the weights are of
            return f"{_clock(el)} elapsed"  # the default robot; the first unit compiles)
        return f"{_clock(el)} elapsed, about {_clock(el * (total - done) / done)} left"

    def cb(stage: str, done: int, total: int, info: str) -> None:
        pct = 100 * done // total if total > 0 else 0
        if is_tty:
            if state["bar"] is None:
                from tqdm.auto import tqdm

                state["bar"] = tqdm(total=total, file=out, dynamic_ncols=True, smoothing=0,
                                    bar_format="{desc} {bar} [{elapsed}<{remaining}] "
                                               "{postfix}")
            bar = state["bar"]
            bar.set_description_str(f"building maps {pct:3d}%", refresh=False)
            bar.set_postfix_str(f"{stage}: {info}", refresh=False)
            if done > bar.n:
                bar.update(done - bar.n)
            else:
                bar.refresh()
        elif done > state["done"]:
            print(f"building maps {pct:3d}% ({eta(done, total)}) {stage}: {info}", file=out,
                  flush=True)
        state["done"] = max(state["done"], done)

    def close() -> None:
        if state["bar"] is not None:
            state["bar"].close()

    return cb, close
