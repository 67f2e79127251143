"""reachmap.examples: load a good map, build a missing one, refuse a stale one, never
overwrite a file unless asked to.

The fast tests use tiny hand-made maps of spot_z1 (real texts and digest, 3 x 3 cells, no
feasible cell), written with the real writer; one slow test runs a real tiny build.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from reachmap.errors import ConfigError, ReachmapError
from reachmap.examples import MAP_ENV, default_map_path, load_or_build_map, notebook_map
from reachmap.io import load_map, save_map
from reachmap.maps import ManipulationMap, ObservationMap, ReachMap
from reachmap.model.registry import read_robot


def _tiny_map(resolution: float = 0.05, radii: tuple[float, ...] = (0.20, 0.30),
              toml_extra: str = "") -> ReachMap:
    """A valid, empty map of spot_z1 (or of its TOML with ``toml_extra`` appended)."""
    from reachmap.io import robot_sha256

    src = read_robot("spot_z1")
    toml = src.toml_text + toml_extra
    x = np.array([0.0, resolution, 2 * resolution])
    nq = 6
    r = np.array(radii)
    return ReachMap(
        robot="spot_z1", robot_sha256=robot_sha256(src.urdf_text, toml),
        urdf_text=src.urdf_text, toml_text=toml, config={"note": "hand-made test map"},
        joint_names=tuple(f"joint{i + 1}" for i in range(nq)),
        manipulation=ManipulationMap(x=x, y=x.copy(), feasible=np.zeros((3, 3), bool),
                                     q=np.full((3, 3, nq), np.nan),
                                     quality=np.full((3, 3), np.nan)),
        observation=ObservationMap(x=x, y=x.copy(), r=r,
                                   feasible=np.zeros((len(r), 3, 3), bool),
                                   q=np.full((len(r), 3, 3, nq), np.nan),
                                   quality=np.full((len(r), 3, 3), np.nan)),
        collision_checked=True)


def _snapshot(p: Path) -> tuple[bytes, int]:
    return p.read_bytes(), os.stat(p).st_mtime_ns


def test_default_path_is_where_reachmap_build_writes(tmp_path):
    assert default_map_path("spot_z1") == Path("maps/spot_z1.h5")
    assert default_map_path("robots/my_arm.toml", tmp_path) == tmp_path / "maps/my_arm.h5"


def test_loads_an_existing_good_map_and_writes_nothing(tmp_path, capsys):
    p = save_map(_tiny_map(), tmp_path / "spot.h5")
    before = _snapshot(p)
    m = load_or_build_map("spot_z1", p)
    assert m.robot_sha256 == read_robot("spot_z1").sha256
    assert np.array_equal(m.observation.r, [0.20, 0.30])
    assert _snapshot(p) == before
    assert sorted(os.listdir(tmp_path)) == ["spot.h5"]  # no checkpoint, no temporary file
    assert "build" not in capsys.readouterr().err
    # the grid it was asked for is checked, and matches here
    m = load_or_build_map("spot_z1", p, resolution=0.05, r_min=0.2, r_max=0.3, r_step=0.1)
    assert m.manipulation.resolution == pytest.approx(0.05)


def test_a_stale_map_is_refused_with_what_to_do_and_left_alone(tmp_path):
    p = save_map(_tiny_map(toml_extra="\n# edited since the map was built\n"),
                 tmp_path / "spot.h5")
    before = _snapshot(p)
    with pytest.raises(ReachmapError) as e:
        load_or_build_map("spot_z1", p)
    msg = str(e.value)
    assert "stale" in msg and "another robot description" in msg
    assert msg.count(f"{p}:") == 1  # the path once, at the front
    assert f"reachmap build --robot spot_z1 --out {p}" in msg and "overwrite=True" in msg
    assert _snapshot(p) == before
    with pytest.raises(ReachmapError, match="stale"):  # build=True does not matter
        load_or_build_map("spot_z1", p, build=True)
    assert _snapshot(p) == before


def test_an_unreadable_file_is_refused_and_left_alone(tmp_path):
    p = tmp_path / "spot.h5"
    p.write_bytes(b"not an HDF5 file")
    with pytest.raises(ReachmapError, match="not a readable map"):
        load_or_build_map("spot_z1", p)
    assert p.read_bytes() == b"not an HDF5 file"


def test_a_map_on_another_grid_is_refused_not_overwritten(tmp_path):
    p = save_map(_tiny_map(resolution=0.05), tmp_path / "spot.h5")
    before = _snapshot(p)
    with pytest.raises(ReachmapError, match=r"cells are 5 cm, not 1 cm") as e:
        load_or_build_map("spot_z1", p, resolution=0.01)
    assert f"`reachmap build --robot spot_z1 --out {p}`" in str(e.value)  # 1 cm: the default
    with pytest.raises(ReachmapError, match=r"cells are 5 cm, not 2 cm") as e:
        load_or_build_map("spot_z1", p, resolution=0.02)
    assert f"`reachmap build --robot spot_z1 --out {p} --resolution 0.02`" in str(e.value)
    with pytest.raises(ReachmapError, match=r"TROI radii") as e:
        load_or_build_map("spot_z1", p, r_min=0.2, r_max=0.3, r_step=0.05)
    assert "--r-step 0.05" in str(e.value) and "--resolution" not in str(e.value)
    with pytest.raises(ReachmapError, match=r"TROI radii"):  # r_step 0.01 by default
        load_or_build_map("spot_z1", p, r_max=0.3)
    with pytest.raises(ReachmapError, match=r"cells are 5 cm"):  # the config's grid counts
        from reachmap.builder import BuildConfig

        load_or_build_map("spot_z1", p, config=BuildConfig())
    assert _snapshot(p) == before
    with pytest.raises(ConfigError, match="resolution"):  # checked before anything else
        load_or_build_map("spot_z1", p, resolution=-1.0, overwrite=True)
    assert _snapshot(p) == before


def test_a_missing_map_is_not_built_when_build_is_false(tmp_path):
    p = tmp_path / "maps" / "spot.h5"
    with pytest.raises(ReachmapError, match="no map there") as e:
        load_or_build_map("spot_z1", p, build=False)
    assert f"reachmap build --robot spot_z1 --out {p}" in str(e.value)
    assert not p.parent.exists()


def test_an_unknown_robot_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="unknown robot"):
        load_or_build_map("no_such_robot", tmp_path / "x.h5")


def test_notebook_map_reads_the_environment_variable(tmp_path, monkeypatch, capsys):
    p = save_map(_tiny_map(), tmp_path / "small.h5")
    monkeypatch.setenv(MAP_ENV, str(p))
    m = notebook_map()
    assert m.robot == "spot_z1"
    out = capsys.readouterr().out
    assert out.startswith("map ") and ": spot_z1, 5 cm cells" in out, out
    shown = out[len("map "):out.index(": spot_z1")]  # relative to the cwd when near it
    assert Path(shown).resolve() == Path(p).resolve(), (shown, p)
    monkeypatch.setenv(MAP_ENV, str(tmp_path / "missing.h5"))
    with pytest.raises(ReachmapError, match="no map there"):
        notebook_map(build=False)


def test_notebook_map_finds_the_checkout_from_a_subfolder(tmp_path, monkeypatch):
    (tmp_path / "reachmap").mkdir()
    (tmp_path / "pyproject.toml").write_text("")
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "maps").mkdir()
    save_map(_tiny_map(), tmp_path / "maps" / "spot_z1.h5")
    monkeypatch.delenv(MAP_ENV, raising=False)
    monkeypatch.chdir(tmp_path / "notebooks")
    m = notebook_map(build=False, verbose=False)
    assert m.manipulation.resolution == pytest.approx(0.05)


@pytest.mark.slow
def test_builds_a_missing_map_once_then_loads_it(tmp_path, capsys):
    from reachmap.builder import BuildConfig

    p = tmp_path / "maps" / "spot.h5"
    cfg = BuildConfig(n_samples=20_000, seed=1)
    grid = {"resolution": 0.10, "r_min": 0.20, "r_max": 0.30, "r_step": 0.10}  # 10 cm: fast
    m = load_or_build_map("spot_z1", p, config=cfg, progress=False, **grid)
    err = capsys.readouterr().err
    assert f"{p} not found: building the spot_z1 maps (10 cm cells, 2 TROI radii)" in err
    assert "roughly" in err and f"wrote {p}" in err
    assert sorted(os.listdir(p.parent)) == ["spot.h5"]  # checkpoints removed, no tmp file
    assert m.manipulation.feasible.any() and m.observation.feasible.any()
    assert m.config["build"]["n_samples"] == 20_000
    # what was written is what was returned
    again = load_map(p, expected_sha256=read_robot("spot_z1").sha256)
    assert np.array_equal(again.observation.feasible, m.observation.feasible)
    assert np.array_equal(again.manipulation.q, m.manipulation.q, equal_nan=True)
    # a second call loads it: no build, the file untouched
    before = _snapshot(p)
    m2 = load_or_build_map("spot_z1", p, config=cfg, progress=False, **grid)
    assert "building" not in capsys.readouterr().err
    assert _snapshot(p) == before
    assert np.array_equal(m2.observation.feasible, m.observation.feasible)


@pytest.mark.slow
def test_overwrite_replaces_a_stale_map_by_a_build(tmp_path, capsys):
    from reachmap.builder import BuildConfig

    p = save_map(_tiny_map(resolution=0.10, toml_extra="\n# stale\n"), tmp_path / "spot.h5")
    cfg = BuildConfig(n_samples=20_000, seed=1)
    m = load_or_build_map("spot_z1", p, config=cfg, progress=False, overwrite=True,
                          resolution=0.10, r_min=0.20, r_max=0.30, r_step=0.10)
    assert "rebuilding it (overwrite=True)" in capsys.readouterr().err
    assert m.robot_sha256 == read_robot("spot_z1").sha256
    assert load_map(p, expected_sha256=m.robot_sha256).manipulation.feasible.any()
