"""The passes of the build and the stages that run them.

A :class:`Pass` works on one open layer at a time: it says what it seeds (``seeds``: the
cells and their seed configurations, in one or more batches, and with which solver),
and whether the layer then grows, closes and is mirrored again where it gained cells
(``border -> seeds -> attempt -> run -> close`` is :meth:`Pass.apply`, written once). A
:class:`Stage` says on which layers its passes run and in which order, and whether the
layers start empty or continue; it has one checkpoint per layer (see
:mod:`reachmap.builder._pipeline`, which holds the driver and the default pipeline).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from reachmap.builder._context import MANIP, OBS, _Build, _Open
from reachmap.builder._layer_solvers import Solver
from reachmap.builder._layers import _dilate, _Layer, _new_witnesses
from reachmap.builder._seeds import (
    _branch_seeds,
    _cells_of,
    _group_seeds,
    _layer_seeds,
    _turn_offsets,
    _turn_seeds,
    _window_seeds,
)


class Seeding(NamedTuple):
    """One batch of a pass: cells and the seeds they are solved from."""

    cells: np.ndarray
    """(m, 2) grid indices."""
    seeds: np.ndarray
    """(m, s, nq) [rad], NaN-padded; cells without any seed are skipped."""
    solver: Solver | None = None
    """None: the open layer's own solver."""
    retries: int = 0
    """Rounds from perturbed copies of colliding solutions (and near misses)."""


class Step(NamedTuple):
    """One layer a stage works on."""

    k: int
    """The layer (R_o: radius index; R_m: 0)."""
    index: int
    """Its number in the checkpoint's name."""
    src: int | None = None
    """The cascade: the layer whose new witnesses seed this one."""


class Pass:
    """One pass over one open layer. Subclasses say what they seed (:meth:`seeds`) and
    whether the layer grows, closes and is mirrored where it gained (:attr:`grow`,
    :meth:`closes`, :attr:`mirror`); :meth:`apply` does the rest."""

    name = "pass"
    grow = True
    mirror = False

    def enabled(self, b: _Build) -> bool:
        """Whether the pass runs in this build (its config switch)."""
        return True

    def closes(self, b: _Build) -> bool:
        """Whether the layer is closed again after it grew."""
        return True

    def prepare(self, b: _Build) -> None:
        """Called once before the stage's first layer (what the pass learns from all)."""

    def finish(self, b: _Build, step: Step, before: _Layer, after: _Layer) -> None:
        """Called after each layer of the stage, also when it came from a checkpoint."""

    def seeds(self, b: _Build, w: _Open, step: Step) -> Iterator[Seeding]:
        """The batches to solve, in order (each one after the previous was solved)."""
        return iter(())

    def apply(self, b: _Build, w: _Open, step: Step) -> None:
        """Solve every batch of :meth:`seeds`; if the layer gained cells, grow it, close
        it and mirror it as the pass says."""
        fl = w.flood
        n0 = w.count()
        for s in self.seeds(b, w, step):
            has = np.isfinite(s.seeds[:, :, 0]).any(axis=1)
            with fl.solving_with(s.solver or fl.solve):
                fl.attempt(s.cells[has], s.seeds[has], s.retries)
        if w.count() > n0:
            if self.grow:
                w.grow()
            if self.closes(b):
                w.close()
            if self.mirror:
                b.mirror(w)


class ManipForward(Pass):
    """R_m: the cells hit by the forward samples' flame axes, from those samples (two per
    cell), then grown (every frontier cell from its neighbours' witnesses, its nearest
    forward samples and random restarts) and closed (border cells by the thorough solver
    with the restart pool)."""

    name = "forward"

    def seeds(self, b: _Build, w: _Open, step: Step) -> Iterator[Seeding]:
        cells, okc = _cells_of(b.samples.P, b.x, b.y)
        yield Seeding(*_group_seeds(cells[okc], b.samples.Qm[okc], 2, b.shape))


class ObsForward(Pass):
    """R_o layer k: the previous layer's witnesses (k > 0) and the cells hit by the forward
    samples' optical axes, from those samples, then grown and closed."""

    name = "forward"

    def prepare(self, b: _Build) -> None:
        s = b.samples
        cells, okc = _cells_of(s.G, b.x, b.y)
        b.scratch["obs_forward"] = _group_seeds(cells[okc], s.Qo[okc], 1, b.shape)

    def seeds(self, b: _Build, w: _Open, step: Step) -> Iterator[Seeding]:
        c_fs, s_fs = b.scratch["obs_forward"]
        if step.k == 0:
            yield Seeding(c_fs, s_fs)
            return
        prev = b.layer(OBS, step.k - 1)
        cp = np.argwhere(prev.feasible)
        yield Seeding(cp, prev.q[cp[:, 0], cp[:, 1]][:, None, :])
        mask = ~w.flood.layer.feasible[c_fs[:, 0], c_fs[:, 1]] & ~prev.feasible[
            c_fs[:, 0], c_fs[:, 1]]
        yield Seeding(c_fs[mask], s_fs[mask])


class Backward(Pass):
    """R_o, radii downwards: every border cell of layer k from the distinct witnesses of
    the cell and its 8-neighbours at the radii k + 1 (already retried) and k - 1, then the
    cells feasible at k + 1 that have no feasible neighbour at k from that witness; the
    layers were grown from the smallest radius up, and the outer border, where the area
    ratio binds, moves outwards with r."""

    name = "backward"

    def enabled(self, b: _Build) -> bool:
        return b.cfg.backward.enabled

    def closes(self, b: _Build) -> bool:
        return b.cfg.backward.close

    def seeds(self, b: _Build, w: _Open, step: Step) -> Iterator[Seeding]:
        k, n, c = step.k, len(b.radii), b.cfg
        fl = w.flood
        adj = [b.layer(OBS, kk) for kk in (k + 1, k - 1) if 0 <= kk < n]
        if adj:
            cells = fl.border()
            seeds = _layer_seeds(adj, cells, c.backward.seeds, c.continuation.seed_distinct)
            if c.backward.same_layer > 0:
                # and from the layer's own neighbours' witnesses, now with this solver
                seeds = np.concatenate([seeds, _layer_seeds(
                    [fl.layer], cells, c.backward.same_layer, c.continuation.seed_distinct)], 1)
            yield Seeding(cells, seeds, b.solvers.view_adjacent(float(b.radii[k])),
                          c.continuation.collision_retries)
        if k + 1 < n:
            up = b.layer(OBS, k + 1)
            far = np.argwhere(up.feasible & ~fl.layer.feasible & (fl.seen == 0))
            yield Seeding(far, up.q[far[:, 0], far[:, 1]][:, None, :])


class Branch(Pass):
    """R_o: every border cell from up to ``branch.seeds`` witnesses of its layer within
    ``branch.window`` cells of another IK branch than its neighbours' witnesses (the
    flood keeps one witness per cell, so a second-best branch is lost inside a region)."""

    name = "branch"

    def enabled(self, b: _Build) -> bool:
        return b.cfg.branch.seeds > 0

    def seeds(self, b: _Build, w: _Open, step: Step) -> Iterator[Seeding]:
        c = b.cfg.branch
        cells = w.flood.border()
        yield Seeding(cells, _branch_seeds(w.flood.layer, cells, c.window, c.min_rad, c.seeds),
                      None, b.cfg.continuation.collision_retries)


class Turn(Pass):
    """R_o: every border cell from its neighbours' witnesses moved to the branch where the
    joint ``turn.joint`` is turned around, by the offsets learnt from the branch switches
    of all layers as they stand before the stage."""

    name = "turn"

    def enabled(self, b: _Build) -> bool:
        return b.cfg.turn.offsets > 0 and b.turn_joint() is not None

    def prepare(self, b: _Build) -> None:
        t = b.cfg.turn
        b.scratch["turn"] = _turn_offsets([b.layer(OBS, k) for k in range(len(b.radii))],
                                          b.turn_joint(), t.min_rad, b.cfg.branch.min_rad,
                                          t.offsets)

    def seeds(self, b: _Build, w: _Open, step: Step) -> Iterator[Seeding]:
        turns, t = b.scratch["turn"], b.cfg.turn
        if len(turns) and t.seeds > 0:
            cells = w.flood.border()
            base = w.flood.neighbour_seeds(cells)[:, : t.seeds]
            yield Seeding(cells, _turn_seeds(base, turns, b.turn_joint(), *b.lim_o), None,
                          b.cfg.continuation.collision_retries)


class Mirror(Pass):
    """A symmetric arm: every infeasible cell whose mirror cell (x, -y) is feasible, from
    the mirrored witness, then grown and closed, repeated while that adds cells (the two
    halves of the grid were searched independently)."""

    name = "mirror"

    def enabled(self, b: _Build) -> bool:
        return b.jm is not None

    def apply(self, b: _Build, w: _Open, step: Step) -> None:
        b.mirror(w)


class Cascade(Pass):
    """R_o, from one radius to the next (down, then up): the witnesses the stage
    ``source`` added, where they are of another branch than the layer's own within
    ``cascade.window`` cells, seed this layer's border cells near them; the layer then
    grows, closes and is mirrored, and what it gains seeds the next step."""

    name = "cascade"
    mirror = True

    def __init__(self, source: str = "observation_last") -> None:
        self.source = source

    def enabled(self, b: _Build) -> bool:
        return b.cfg.cascade.enabled and len(b.radii) > 1

    def prepare(self, b: _Build) -> None:
        before = b.before.get(self.source)
        now = [b.layer(OBS, k) for k in range(len(b.radii))]
        b.scratch["cascade"] = [
            np.zeros(lay.feasible.shape, bool) if before is None else _new_witnesses(lay, prev)
            for lay, prev in zip(now, before or now, strict=True)]

    def finish(self, b: _Build, step: Step, before: _Layer, after: _Layer) -> None:
        b.scratch["cascade"][step.k] |= _new_witnesses(after, before)

    def seeds(self, b: _Build, w: _Open, step: Step) -> Iterator[Seeding]:
        c, d = b.cfg, b.cfg.continuation.seed_distinct
        src, fl = b.layer(OBS, step.src), w.flood
        fresh = b.scratch["cascade"][step.src]
        if fresh.any():  # only the new witnesses of another branch than the layer's own
            # nearby (the backward pass tried those of the same one)
            fc = np.argwhere(fresh)
            own = _window_seeds(fl.layer, fc, c.cascade.window, c.backward.seeds, d)
            gap = np.nanmin(np.max(np.abs(own - src.q[fc[:, 0], fc[:, 1]][:, None, :]),
                                   axis=2), axis=1, initial=np.inf)
            fresh = np.zeros_like(fresh)
            fresh[fc[:, 0], fc[:, 1]] = ~(gap <= c.branch.min_rad)
        if fresh.any():
            only = _Layer(fresh, np.where(fresh[..., None], src.q, np.nan),
                          np.where(fresh, src.quality, -np.inf))
            cells = fl.border()  # the layer's border cells near a new witness
            cells = cells[_dilate(fresh, c.cascade.window)[cells[:, 0], cells[:, 1]]]
            seeds = _window_seeds(only, cells, c.cascade.window, c.backward.seeds, d)
            yield Seeding(cells, seeds, b.solvers.view_adjacent(float(b.radii[step.k])),
                          c.continuation.collision_retries)


# ----- on which layers, in which order
def manip_layer(b: _Build) -> list[Step]:
    """R_m's one layer."""
    return [Step(0, 0)]


def radii_up(b: _Build) -> list[Step]:
    """R_o, smallest radius first."""
    return [Step(k, k) for k in range(len(b.radii))]


def radii_down(b: _Build) -> list[Step]:
    """R_o, largest radius first."""
    return [Step(k, k) for k in range(len(b.radii) - 1, -1, -1)]


def radii_down_then_up(b: _Build) -> list[Step]:
    """R_o layer k from layer k + 1, down the radii, then from k - 1, up (the cascade)."""
    n = len(b.radii)
    pairs = [(k, k + 1) for k in range(n - 2, -1, -1)] + [(k, k - 1) for k in range(1, n)]
    return [Step(k, i, src) for i, (k, src) in enumerate(pairs)]


@dataclass(frozen=True)
class Stage:
    """Passes that run one after the other on each layer of one map, sharing the layer's
    flood, with one checkpoint per layer (``<name>.npz`` for R_m, ``<name>_<index>.npz``
    otherwise).

    Attributes:
        name: the checkpoint's name and the progress label.
        map: MANIP or OBS.
        passes: in the order they run on each layer.
        order: the layers, in the order the stage works on them.
        fresh: the layers start empty (the forward stages); else each continues the
            layer as the stages before left it.
        cost: estimated seconds per layer on the default build (first layer, others),
            the weights of the progress bar.
    """

    name: str
    map: str
    passes: Sequence[Pass]
    order: Callable[[_Build], list[Step]]
    fresh: bool = False
    cost: tuple[float, float] = (1.0, 1.0)

    def enabled(self, b: _Build) -> bool:
        """Whether any of its passes runs in this build."""
        return any(p.enabled(b) for p in self.passes)

    def checkpoint(self, step: Step) -> str:
        """The checkpoint name of one of its layers."""
        return self.name if self.map == MANIP else f"{self.name}_{step.index:02d}"

    def describe(self) -> str:
        """``name: pass, pass, ...``, as the map's ``extra["pipeline"]`` lists it."""
        return f"{self.name}: {', '.join(p.name for p in self.passes)}"
