"""Synthetic fields for studies and tests (issue 23, item 6): :func:`uniform_field` and
:func:`thomas_field`.

Units: metres. The plot is the axis-aligned rectangle ``[origin, origin + size]`` in the
world frame; every TROI centre lies in it (closed rectangle). Heights are 0. Ids are
``"1".."n"`` in generation order.

Both functions take a :class:`numpy.random.Generator` (or an integer seed, turned into one
by :func:`numpy.random.default_rng`) and draw from it in a fixed order, so the same seed
gives the same field, bit for bit, on the same numpy version.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from numbers import Integral, Real
from typing import Any

import numpy as np

from reachmap.errors import InputError
from reachmap.field._input import MAX_TROIS, Field

MAX_REDRAWS = 64
"""Redraws of a child's Gaussian offset that fell outside the plot, before it is clipped
into the plot (:func:`thomas_field`). For a parent inside the plot one draw lands inside
with probability >= 1/4 when ``sigma`` is small against the plot, so after 64 redraws a
clipped child is rarer than 1e-8."""

MAX_PARENTS = 1_000_000
"""Largest expected parent count of :func:`thomas_field` (``parent_rate`` x plot area)."""


def _generator(rng: Any) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, Integral) and not isinstance(rng, bool):
        if int(rng) < 0:
            raise InputError(f"rng: a seed must be >= 0, got {int(rng)}")
        return np.random.default_rng(int(rng))
    raise InputError(f"rng must be a numpy.random.Generator or an integer seed >= 0, got "
                     f"{type(rng).__name__}")


def _finite(v: Any, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(float(v)):
        raise InputError(f"{what} must be a finite number, got {v!r}")
    return float(v)


def _pair(v: Any, what: str) -> tuple[float, float]:
    if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or len(v) != 2:
        raise InputError(f"{what} must be a pair of finite numbers, got {v!r}")
    return _finite(v[0], what), _finite(v[1], what)


def _common(n: Any, size: Any, r_range: Any,
            origin: Any) -> tuple[int, np.ndarray, tuple[float, float], np.ndarray]:
    """Validated ``n``, ``size`` (2,) [m], ``(r_lo, r_hi)`` [m], ``origin`` (2,) [m]."""
    if isinstance(n, bool) or not isinstance(n, Integral):
        raise InputError(f"n must be an integer >= 1, got {n!r}")
    n = int(n)
    if not 1 <= n <= MAX_TROIS:
        raise InputError(f"n must be an integer in [1, {MAX_TROIS}], got {n}")
    sx, sy = _pair(size, "size")
    if sx <= 0 or sy <= 0:
        raise InputError(f"size must be > 0 m in x and y, got ({sx:g}, {sy:g})")
    lo, hi = _pair(r_range, "r_range")
    if not 0 < lo <= hi:
        raise InputError(f"r_range must satisfy 0 < r_lo <= r_hi [m], got ({lo:g}, {hi:g})")
    ox, oy = _pair(origin, "origin")
    return n, np.array([sx, sy]), (lo, hi), np.array([ox, oy])


def _radii(rng: np.random.Generator, n: int, r_range: tuple[float, float]) -> np.ndarray:
    lo, hi = r_range
    return np.full(n, lo) if lo == hi else rng.uniform(lo, hi, n)


def uniform_field(n: int, rng: np.random.Generator | int, *,
                  size: tuple[float, float] = (10.0, 10.0),
                  r_range: tuple[float, float] = (0.2, 0.3),
                  origin: tuple[float, float] = (0.0, 0.0)) -> Field:
    """A field of ``n`` TROIs scattered uniformly over the plot (a binomial point process).

    Draws, in this order: the centres, ``n`` x 2 independent uniforms over
    ``[origin, origin + size]``; then the radii, uniform in ``r_range``.

    Args:
        n: Number of TROIs, 1 .. :data:`~reachmap.field.MAX_TROIS`.
        rng: The random generator (or an integer seed).
        size: Plot extent ``(width, height)`` [m], both > 0.
        origin: Lower-left corner of the plot [m].
        r_range: ``(r_lo, r_hi)`` [m], ``0 < r_lo <= r_hi``; radii uniform in it.

    Returns:
        The :class:`Field`, ids ``"1".."n"``, heights 0.

    Raises:
        InputError: an argument out of range (one line naming it).
    """
    n, sz, rr, org = _common(n, size, r_range, origin)
    g = _generator(rng)
    centres = org + g.uniform(0.0, 1.0, (n, 2)) * sz
    return Field.from_arrays(centres, _radii(g, n, rr))


def thomas_field(n: int, rng: np.random.Generator | int, *,
                 size: tuple[float, float] = (10.0, 10.0),
                 r_range: tuple[float, float] = (0.2, 0.3),
                 parent_rate: float | None = None, mean_children: float = 5.0,
                 sigma: float = 0.3,
                 origin: tuple[float, float] = (0.0, 0.0)) -> Field:
    """A field of exactly ``n`` TROIs in patches: a Thomas cluster process conditioned on
    its total count.

    The process is a Neyman-Scott process with isotropic Gaussian offsets (a Thomas
    process) with a fixed total count ``n``, parents uniform in the plot:

    1. **Parents** (patch centres): ``K = max(1, Poisson(lambda_p))`` points, independent
       and uniform in the plot, with ``lambda_p = parent_rate * width * height`` when
       ``parent_rate`` [parents / m^2] is given, else ``lambda_p = n / mean_children``
       (so that a patch holds ``mean_children`` TROIs on average).
    2. **Children** (the TROIs): each of the ``n`` TROIs picks its parent uniformly at
       random among the K (so the count is exactly ``n``; a patch's size is multinomial,
       mean ``n / K``) and is placed at the parent plus an offset drawn from
       ``N(0, sigma^2 I)`` [m] (independent in x and y).
    3. **Edges**: an offset that puts the TROI outside the plot is drawn again, up to
       :data:`MAX_REDRAWS` times (so a TROI's position is the parent's Gaussian truncated
       to the plot, in all but a vanishing fraction of cases); one still outside after
       that is clipped onto the plot's edge. Every centre lies in the plot.
    4. **Radii**: uniform in ``r_range``, independent of the positions.

    The draws are made in this order (parent count, parents, parent choice, offsets and
    redraws, radii), so the same seed gives the same field.

    Args:
        n: Number of TROIs, 1 .. :data:`~reachmap.field.MAX_TROIS`.
        rng: The random generator (or an integer seed).
        size: Plot extent ``(width, height)`` [m], both > 0.
        r_range: ``(r_lo, r_hi)`` [m], ``0 < r_lo <= r_hi``.
        parent_rate: Parent intensity [1/m^2] > 0, or None (the default): the expected
            parent count is then ``n / mean_children``. When given, ``mean_children`` is
            not used.
        mean_children: Mean TROIs per patch [-] > 0 (with ``parent_rate`` None).
        sigma: Standard deviation of a TROI's offset from its parent, per axis [m] > 0
            (about 63 % of a patch's TROIs lie within ``1.41 sigma`` of its centre).
        origin: Lower-left corner of the plot [m].

    Returns:
        The :class:`Field`, ids ``"1".."n"``, heights 0.

    Raises:
        InputError: an argument out of range (one line naming it), or an expected parent
            count above :data:`MAX_PARENTS`.
    """
    n, sz, rr, org = _common(n, size, r_range, origin)
    sigma = _finite(sigma, "sigma")
    if sigma <= 0:
        raise InputError(f"sigma must be > 0 m, got {sigma:g}")
    area = float(sz[0] * sz[1])
    if parent_rate is None:
        mc = _finite(mean_children, "mean_children")
        if mc <= 0:
            raise InputError(f"mean_children must be > 0, got {mc:g}")
        lam = n / mc
    else:
        pr = _finite(parent_rate, "parent_rate")
        if pr <= 0:
            raise InputError(f"parent_rate must be > 0 parents/m^2, got {pr:g}")
        lam = pr * area
    if lam > MAX_PARENTS:
        raise InputError(f"the expected parent count {lam:.3g} (parent_rate x area or "
                         f"n / mean_children) is more than the limit of {MAX_PARENTS}")
    g = _generator(rng)
    k = max(1, int(g.poisson(lam)))
    parents = org + g.uniform(0.0, 1.0, (k, 2)) * sz
    which = g.integers(0, k, n)
    base = parents[which]
    lo, hi = org, org + sz
    pos = base + g.normal(0.0, sigma, (n, 2))
    out = np.flatnonzero(np.any((pos < lo) | (pos > hi), axis=1))
    for _ in range(MAX_REDRAWS):
        if not len(out):
            break
        pos[out] = base[out] + g.normal(0.0, sigma, (len(out), 2))
        still = np.any((pos[out] < lo) | (pos[out] > hi), axis=1)
        out = out[still]
    pos = np.clip(pos, lo, hi)
    return Field.from_arrays(pos, _radii(g, n, rr))
