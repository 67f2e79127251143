"""Shared fixtures: robots are loaded once per session; a small real map is built once (once
per worker under ``pytest -n``).

With pytest-xdist (``pytest -n 2``; pyproject.toml's addopts choose ``--dist loadgroup``),
:func:`pytest_collection_modifyitems` puts every test that uses a module-scoped fixture
(autouse ones included) in its module's ``xdist_group``: those tests run on one worker, so
a module's expensive fixture (a build, a cluster) is made once and a module's tallies
(test_faults.py, test_cli_fuzz.py) see all of its tests. Without ``-n`` the mark is inert.
"""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def spot_source():
    from reachmap.model.registry import read_robot

    return read_robot("spot_z1")


@pytest.fixture(scope="session")
def spot(spot_source):
    from reachmap.model.registry import load_robot

    return load_robot(spot_source)


@pytest.fixture(scope="session")
def b1():
    from reachmap.model.registry import load_robot

    return load_robot("b1_z1")


@pytest.fixture(scope="session")
def small_map(spot, spot_source):
    """A real spot_z1 map on a coarse grid (4 cm, radii 0.20 and 0.30 m): fast to build."""
    from reachmap.builder import BuildConfig, build_maps
    from reachmap.config import GridConfig

    cfg = BuildConfig(grid=GridConfig(resolution=0.04, r_min=0.20, r_max=0.30, r_step=0.10),
                      n_samples=30_000, seed=1)
    return build_maps(spot, spot_source.urdf_text, spot_source.toml_text, spot_source.sha256,
                      cfg)


@pytest.fixture(scope="session")
def small_map_file(small_map, tmp_path_factory):
    from reachmap.io.hdf5 import save_map

    p = tmp_path_factory.mktemp("maps") / "spot_small.h5"
    save_map(small_map, p)
    return p


@pytest.fixture()
def rng():
    return np.random.default_rng(12345)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Group the tests that share a module-scoped fixture by module (see the module's
    docstring); without xdist the mark is inert."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        if any(defs and defs[-1].scope == "module"
               for defs in (info.name2fixturedefs.get(n) for n in info.names_closure)):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))
