"""Synthetic fields (reachmap.field._synthetic): seeded, in the plot, exact counts, and the
Thomas process clustered the way its parameters say."""

from __future__ import annotations

import numpy as np
import pytest

from reachmap.errors import InputError
from reachmap.field._input import Field
from reachmap.field._synthetic import MAX_PARENTS, thomas_field, uniform_field

MAKERS = {"uniform": uniform_field, "thomas": thomas_field}


def _mean_nn(field: Field) -> float:
    """Mean nearest-neighbour distance of the centres [m]."""
    c = field.centres
    d = np.hypot(c[:, None, 0] - c[None, :, 0], c[:, None, 1] - c[None, :, 1])
    np.fill_diagonal(d, np.inf)
    return float(d.min(axis=1).mean())


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_same_seed_same_field(kind):
    make = MAKERS[kind]
    a = make(50, 7)
    b = make(50, np.random.default_rng(7))
    assert a == b  # frozen dataclasses: ids, centres, radii, heights equal
    assert np.array_equal(a.centres, b.centres) and np.array_equal(a.radii, b.radii)
    c = make(50, 8)
    assert not np.array_equal(a.centres, c.centres)


@pytest.mark.parametrize("kind", sorted(MAKERS))
@pytest.mark.parametrize("n", [1, 2, 37, 200])
def test_count_ids_plot_radii(kind, n):
    origin, size, rr = (-3.0, 2.0), (4.0, 1.5), (0.05, 0.3)
    for seed in range(3):
        f = MAKERS[kind](n, seed, size=size, r_range=rr, origin=origin)
        assert len(f) == n and f.ids == tuple(str(k) for k in range(1, n + 1))
        c = f.centres
        assert np.all(c >= origin) and np.all(c <= np.add(origin, size))
        assert np.all((f.radii >= rr[0]) & (f.radii <= rr[1]))
        assert np.all(f.heights == 0)
    # the radii are spread over the range, not stuck at one end
    f = MAKERS[kind](400, 0, r_range=rr)
    assert f.radii.min() < 0.07 and f.radii.max() > 0.28


def test_fixed_radius():
    assert np.all(uniform_field(10, 0, r_range=(0.25, 0.25)).radii == 0.25)
    assert np.all(thomas_field(10, 0, r_range=(0.25, 0.25)).radii == 0.25)


def test_thomas_is_more_clustered_than_uniform():
    """n = 200 in 10 m x 10 m, sigma 0.3 m, 5 TROIs per patch on average.

    Uniform: the mean nearest-neighbour distance of n points in a rectangle of area A and
    perimeter P is 0.5 sqrt(A/n) + (0.0514 + 0.041/sqrt(n)) P/n (Donnelly's edge-corrected
    Clark-Evans value) = 0.364 m here, standard deviation 0.013 m (measured over 500
    seeds: mean 0.365, sd 0.013, range 0.324-0.404). Thomas: measured over 500 seeds,
    mean 0.229 m, sd 0.018, largest 0.278; the ratio of the two per seed is at most 0.79.
    The bounds below are about 4 standard deviations from the means, and the ratio of the
    5-seed averages (0.63 expected, sd about 0.02) must be below 0.8 (7 sd away): a
    Thomas field that ignored its parents or sigma (uniform) fails all three.
    """
    n, a, per = 200, 100.0, 40.0
    donnelly = 0.5 * np.sqrt(a / n) + (0.0514 + 0.041 / np.sqrt(n)) * per / n
    u = np.array([_mean_nn(uniform_field(n, s)) for s in range(5)])
    t = np.array([_mean_nn(thomas_field(n, s)) for s in range(5)])
    assert np.all(np.abs(u - donnelly) < 4 * 0.013), (u, donnelly)
    assert np.all(t < 0.30), t
    assert t.mean() / u.mean() < 0.8, (t.mean(), u.mean())


def test_thomas_single_patch_has_gaussian_spread():
    """With a vanishing parent rate there is one parent (K = max(1, Poisson(~0))): every
    TROI is the parent plus N(0, sigma^2 I), so the per-axis standard deviation of the
    centres is sigma (n = 400: the sample sd is within 3.5 % of sigma per standard
    deviation; the tolerance is 15 %), and sigma is a standard deviation in metres, not
    a variance. The plot is large (100 m) so that the edge redraws do not truncate."""
    sigma = 0.05
    for seed in range(3):
        f = thomas_field(400, seed, size=(100.0, 100.0), parent_rate=1e-9, sigma=sigma)
        sd = f.centres.std(axis=0, ddof=1)
        assert np.all(np.abs(sd / sigma - 1) < 0.15), sd
        assert np.ptp(f.centres, axis=0).max() < 12 * sigma


def test_thomas_patch_count_follows_mean_children():
    """mean_children = 1 gives about n parents (most TROIs far apart); mean_children = n
    about one: the mean nearest-neighbour distance falls as patches get fuller."""
    many = np.mean([_mean_nn(thomas_field(100, s, mean_children=1.0)) for s in range(3)])
    few = np.mean([_mean_nn(thomas_field(100, s, mean_children=100.0)) for s in range(3)])
    assert few < 0.5 * many, (few, many)


def test_thomas_wide_offsets_stay_in_the_plot():
    """sigma 5 m in a 1 m plot: most offsets fall outside, are redrawn, then clipped."""
    f = thomas_field(300, 0, size=(1.0, 1.0), sigma=5.0)
    assert np.all((f.centres >= 0) & (f.centres <= 1))
    assert len(f) == 300


@pytest.mark.parametrize("kind", sorted(MAKERS))
@pytest.mark.parametrize("kwargs, word", [
    (dict(n=0), "n"), (dict(n=2.0), "n"), (dict(n=True), "n"), (dict(n=10**6), "n"),
    (dict(size=(0.0, 1.0)), "size"), (dict(size=(1.0,)), "size"), (dict(size="ab"), "size"),
    (dict(size=(1.0, float("inf"))), "size"),
    (dict(r_range=(0.0, 0.3)), "r_range"), (dict(r_range=(0.3, 0.2)), "r_range"),
    (dict(r_range=(float("nan"), 0.2)), "r_range"),
    (dict(origin=(0.0, None)), "origin"),
    (dict(rng=1.5), "rng"), (dict(rng=-1), "rng"), (dict(rng=None), "rng"),
])
def test_common_errors(kind, kwargs, word):
    args = {"n": 5, "rng": 0} | kwargs
    with pytest.raises(InputError, match=rf"^{word}\b") as err:
        MAKERS[kind](args.pop("n"), args.pop("rng"), **args)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("kwargs, word", [
    (dict(sigma=0.0), "sigma"), (dict(sigma=-1.0), "sigma"), (dict(sigma="1"), "sigma"),
    (dict(mean_children=0.0), "mean_children"), (dict(mean_children=float("nan")),
                                                 "mean_children"),
    (dict(parent_rate=0.0), "parent_rate"), (dict(parent_rate=-2.0), "parent_rate"),
])
def test_thomas_errors(kwargs, word):
    with pytest.raises(InputError, match=rf"^{word}\b"):
        thomas_field(5, 0, **kwargs)


def test_thomas_parent_limit():
    with pytest.raises(InputError, match="expected parent count"):
        thomas_field(5, 0, parent_rate=MAX_PARENTS)  # x 100 m^2
