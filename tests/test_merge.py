"""Merged builds (``BuildConfig.floods``, :func:`reachmap.builder.merge.merge_maps`)."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json

import numpy as np
import pytest

from reachmap.analysis.validate import recheck_witnesses
from reachmap.builder import BuildConfig, build_maps, merge_maps
from reachmap.cli._main import main
from reachmap.config import GridConfig
from reachmap.errors import MapFormatError
from reachmap.io.hdf5 import load_map


def _cfg(seed: int, **kw) -> BuildConfig:
    # the grid, radii and samples of the small_map fixture
    return BuildConfig(grid=kw.pop("grid", GridConfig(resolution=0.04, r_min=0.20, r_max=0.30,
                                                      r_step=0.10)),
                       n_samples=30_000, seed=seed, **kw)


@pytest.fixture(scope="module")
def other(small_map):
    """A second map on the small map's grid without a build: the small map with every
    witness's quality lowered by a random amount and a tenth of its feasible cells
    dropped (what another seed's build looks like to the merge)."""
    rng = np.random.default_rng(7)

    def vary(part):
        f = part.feasible.astype(bool) & (rng.random(part.feasible.shape) > 0.1)
        q = np.where(f[..., None], part.q, np.nan)
        s = np.where(f, part.quality - rng.uniform(0, 0.05, f.shape), np.nan)
        return dataclasses.replace(part, feasible=f, q=q, quality=s)

    return dataclasses.replace(small_map, manipulation=vary(small_map.manipulation),
                               observation=vary(small_map.observation))


@pytest.fixture(scope="module")
def cli_two_floods(tmp_path_factory):
    """``reachmap build --floods 2`` on the small map's grid (seed 1): the output file, what
    the command printed, and the map read back. The CLI's build is
    :func:`~reachmap.builder.build_maps` with ``floods=2`` (with checkpoints, as every file
    build), so the merge test below checks the very map a user gets."""
    out = tmp_path_factory.mktemp("floods") / "two.h5"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["build", "--resolution", "0.04", "--r-min", "0.2", "--r-max", "0.3",
                   "--r-step", "0.1", "--samples", "30000", "--seed", "1", "--floods", "2",
                   "--out", str(out), "--no-progress"])
    assert rc == 0
    return out, buf.getvalue(), load_map(out)


@pytest.fixture(scope="module")
def two_floods(cli_two_floods):
    return cli_two_floods[2]


@pytest.fixture(scope="module")
def second(spot, spot_source, small_map):
    """The seed-2 build on the small map's grid (what the second flood must be)."""
    x0, x1, y0, y1 = small_map.extra["extent"]
    g = GridConfig(resolution=0.04, r_min=0.20, r_max=0.30, r_step=0.10,
                   extent=(x0 + 0.01, x1 - 0.01, y0 + 0.01, y1 - 0.01))
    return build_maps(spot, spot_source.urdf_text, spot_source.toml_text, spot_source.sha256,
                      _cfg(2, grid=g))


@pytest.mark.slow
def test_floods_merge_the_best_witness_of_each_build(two_floods, small_map, second):
    """Two floods are the seed-1 build (the small map) and the seed-2 build on its grid,
    merged: feasible where either is, each cell holding the better-quality witness."""
    assert np.array_equal(second.observation.x, small_map.observation.x)
    assert np.array_equal(second.observation.y, small_map.observation.y)
    for name in ("manipulation", "observation"):
        a, b, m = (getattr(v, name) for v in (small_map, second, two_floods))
        fa, fb = a.feasible.astype(bool), b.feasible.astype(bool)
        assert np.array_equal(m.feasible.astype(bool), fa | fb)
        assert (fb & ~fa).any() or name == "manipulation"  # the second build adds cells
        qa = np.where(fa, np.nan_to_num(a.quality, nan=-np.inf), -np.inf)
        qb = np.where(fb, np.nan_to_num(b.quality, nan=-np.inf), -np.inf)
        from_b = qb > qa
        want_q = np.where(from_b[..., None], b.q, a.q)
        want_s = np.where(from_b, b.quality, a.quality)
        assert np.array_equal(m.q, want_q, equal_nan=True)
        assert np.array_equal(m.quality, want_s, equal_nan=True)
    b = two_floods.config["build"]
    assert b["floods"] == 2 and b["seed"] == 1 and b["grid"]["extent"] is None
    assert two_floods.extra["flood_seeds"] == [1, 2]
    assert len(two_floods.extra["merged"]) == 2


@pytest.mark.slow
def test_merged_witnesses_pass_the_independent_recheck(two_floods):
    rep = recheck_witnesses(two_floods)
    assert rep.ok, rep
    assert rep.observation.checked == int(two_floods.observation.feasible.sum())


def test_merge_refuses_maps_it_cannot_align(small_map, other):
    with pytest.raises(MapFormatError, match="at least two"):
        merge_maps([small_map])
    shifted = dataclasses.replace(small_map, observation=dataclasses.replace(
        small_map.observation, x=small_map.observation.x + 0.04))
    with pytest.raises(MapFormatError, match="different grids"):
        merge_maps([other, shifted])
    other = dataclasses.replace(small_map, robot_sha256="0" * 64)
    with pytest.raises(MapFormatError, match="different robots"):
        merge_maps([small_map, other])
    nocoll = dataclasses.replace(small_map, collision_checked=False)
    with pytest.raises(MapFormatError, match="collision"):
        merge_maps([small_map, nocoll])


@pytest.mark.slow
def test_cli_build_with_floods(cli_two_floods):
    """The CLI builds exactly the API's ``BuildConfig(floods=2)`` (every field of the
    stored config), says so, and leaves no checkpoint behind."""
    out, printed, m = cli_two_floods
    assert "of 2 builds merged, seeds 1, 2" in printed
    assert not out.with_name(out.name + ".partial").exists()  # checkpoints removed
    assert m.config["build"] == json.loads(json.dumps(_cfg(1, floods=2).to_dict()))
    assert m.config["build"]["floods"] == 2


def test_merge_keeps_a_feasible_cell_whatever_its_quality(small_map, other):
    """A cell feasible in one part only stays feasible, even with a NaN or -inf quality."""
    second = other
    a, b = small_map.manipulation, second.manipulation
    only_b = np.argwhere(~a.feasible.astype(bool) & b.feasible.astype(bool))
    both = np.argwhere(a.feasible.astype(bool) & b.feasible.astype(bool))
    qual = b.quality.copy()
    qual[tuple(both[0])] = -np.inf  # worse than a's: a's witness wins
    if len(only_b):
        qual[tuple(only_b[0])] = np.nan
    else:  # make one: a infeasible where both are
        a = dataclasses.replace(a, feasible=a.feasible.copy(), q=a.q.copy(),
                                quality=a.quality.copy())
        a.feasible[tuple(both[1])] = 0
        a.q[tuple(both[1])] = np.nan
        a.quality[tuple(both[1])] = np.nan
        only_b = both[1:2]
        qual[tuple(only_b[0])] = np.nan
    m = merge_maps([dataclasses.replace(small_map, manipulation=a),
                    dataclasses.replace(second, manipulation=dataclasses.replace(
                        b, quality=qual))]).manipulation
    assert m.feasible[tuple(only_b[0])] and np.array_equal(m.q[tuple(only_b[0])],
                                                           b.q[tuple(only_b[0])])
    assert np.array_equal(m.q[tuple(both[0])], a.q[tuple(both[0])])
    assert not np.isnan(m.q[m.feasible.astype(bool)]).any()
    assert np.isnan(m.q[~m.feasible.astype(bool)]).all()
