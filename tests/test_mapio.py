"""Tests of the HDF5 map reader/writer (reachmap.io.hdf5), the public contract of map files."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reachmap.errors import InputError, MapFormatError, MapMismatchError, ReachmapError
from reachmap.io import hdf5 as mapio
from reachmap.io.hdf5 import (
    MapWriteError,
    array_sha256,
    load_map,
    read_header,
    robot_sha256,
    save_map,
)
from reachmap.maps import SCHEMA_VERSION, ManipulationMap, ObservationMap, ReachMap

REPO = Path(__file__).resolve().parents[1]
ARRAYS = [
    "/joint_names",
    "/manipulation/x",
    "/manipulation/y",
    "/manipulation/feasible",
    "/manipulation/q",
    "/manipulation/quality",
    "/manipulation/moving",
    "/observation/x",
    "/observation/y",
    "/observation/r",
    "/observation/feasible",
    "/observation/q",
    "/observation/quality",
    "/observation/moving",
    "/target_heights",
]
TEXTS = ["/robot/urdf", "/robot/toml"]
ROOT_ATTRS = [
    "schema_version", "robot", "robot_sha256", "config_json", "created_utc",
    "reachmap_version", "collision_checked", "frame", "units", "attrs_sha256",
    "target_height",
]
URDF = "<robot name='tiny'>\n  <link name='base_link'/> <!-- ü -->\n</robot>\n"
TOML = "name = 'tiny'\narm_mount = 'base_link'\n"


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


def make_map(nx: int = 12, ny: int = 9, nr: int = 3, nq: int = 6, seed: int = 0,
             **kw) -> ReachMap:
    """A small synthetic map with random content obeying the schema."""
    rng = np.random.default_rng(seed)
    h = 0.05
    x = -0.30 + h * np.arange(nx)
    y = -0.20 + h * np.arange(ny)
    r = np.round(0.20 + 0.05 * np.arange(nr), 10)

    def layer(shape):
        feas = rng.random(shape) < 0.5
        q = rng.uniform(-np.pi, np.pi, size=(*shape, nq))
        q[~feas] = np.nan
        quality = rng.random(shape)
        quality[~feas] = np.nan
        return feas, q, quality

    fm, qm, qlm = layer((nx, ny))
    fo, qo, qlo = layer((nr, nx, ny))
    fields = dict(
        robot="tiny",
        robot_sha256=robot_sha256(URDF, TOML),
        urdf_text=URDF,
        toml_text=TOML,
        config={"grid": {"resolution": h, "r_min": 0.2}, "robot": {"name": "tiny"}},
        joint_names=tuple(f"arm_joint_{i}" for i in range(nq)),
        manipulation=ManipulationMap(x=x, y=y, feasible=fm, q=qm, quality=qlm),
        observation=ObservationMap(x=x, y=y, r=r, feasible=fo, q=qo, quality=qlo),
        collision_checked=True,
        created_utc="2024-05-01T12:00:00+00:00",
        reachmap_version="0.1.0",
        extra={"build_seconds": 1.5, "samples": 1000},
    )
    fields.update(kw)
    return ReachMap(**fields)


def assert_maps_equal(a: ReachMap, b: ReachMap) -> None:
    for f in dataclasses.fields(ReachMap):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if f.name in ("manipulation", "observation"):
            for g in dataclasses.fields(type(va)):
                xa, xb = np.asarray(getattr(va, g.name)), np.asarray(getattr(vb, g.name))
                assert xa.shape == xb.shape, (f.name, g.name)
                assert xa.dtype == xb.dtype, (f.name, g.name, xa.dtype, xb.dtype)
                assert np.array_equal(xa, xb, equal_nan=True), (f.name, g.name)
        else:
            assert va == vb, f.name


def replace_dataset(path: Path, name: str, data, dtype=None, fix_sha: bool = True) -> None:
    """Replace a dataset by a valid HDF5 one (checksums consistent) holding ``data``."""
    with h5py.File(path, "r+") as f:
        old = f[name]
        attrs = dict(old.attrs)
        del f[name]
        a = np.asarray(data, dtype=dtype)
        d = f.create_dataset(name, data=a, chunks=True if a.ndim else None,
                             fletcher32=bool(a.ndim))
        for k, v in attrs.items():
            d.attrs[k] = v
        if fix_sha:
            d.attrs["sha256"] = array_sha256(a)


def flip(path: Path, offset: int, n: int = 1) -> None:
    with open(path, "r+b") as fh:
        fh.seek(offset)
        b = bytearray(fh.read(n))
        fh.seek(offset)
        fh.write(bytes(v ^ 0xFF for v in b))


def dir_listing(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


@pytest.fixture
def saved(tmp_path: Path) -> tuple[ReachMap, Path]:
    m = make_map()
    p = save_map(m, tmp_path / "map.h5")
    return m, p


# --------------------------------------------------------------------------------------
# round trip and layout
# --------------------------------------------------------------------------------------


def test_round_trip_equal(saved):
    m, p = saved
    assert p.exists()
    back = load_map(p)
    assert_maps_equal(m, back)
    assert back.manipulation.feasible.dtype == bool
    assert back.observation.q.dtype == np.float64
    assert back.schema_version == SCHEMA_VERSION


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(nx=st.integers(2, 7), ny=st.integers(2, 7), nr=st.integers(1, 3),
       nq=st.integers(1, 4), seed=st.integers(0, 2**16),
       extra=st.dictionaries(st.text(max_size=5), st.integers() | st.text(max_size=5),
                             max_size=3))
def test_round_trip_property(tmp_path_factory, nx, ny, nr, nq, seed, extra):
    p = tmp_path_factory.mktemp("rt") / "m.h5"
    m = make_map(nx, ny, nr, nq, seed, extra=extra)
    save_map(m, p)
    assert_maps_equal(m, load_map(p))


def test_fills_created_and_version(tmp_path):
    m = make_map(created_utc="", reachmap_version="")
    back = load_map(save_map(m, tmp_path / "m.h5"))
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", back.created_utc)
    assert back.reachmap_version


def test_layout_is_self_describing(saved):
    m, p = saved
    with h5py.File(p, "r") as f:
        for a in ROOT_ATTRS:
            assert a in f.attrs, a
        assert f.attrs["schema_version"] == SCHEMA_VERSION
        assert isinstance(f.attrs["robot"], str)
        assert f.attrs["collision_checked"] == 1
        assert "x forward" in f.attrs["frame"] and "y left" in f.attrs["frame"]
        assert "projected on the ground" in f.attrs["frame"]
        assert json.loads(f.attrs["config_json"]) == m.config
        assert f["robot/urdf"].asstr()[()] == URDF
        assert f["robot/toml"].asstr()[()] == TOML
        assert list(f["joint_names"].asstr()[()]) == list(m.joint_names)
        seen = []

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                seen.append("/" + name)
                assert obj.attrs["units"], name
                assert obj.attrs["description"], name
                # only numbers and strings: no opaque / object (pickle-like) types
                assert obj.dtype.kind in "fuS" or h5py.check_string_dtype(obj.dtype), name

        f.visititems(visit)
        assert sorted(seen) == sorted(ARRAYS + TEXTS)
        for name in ARRAYS:
            d = f[name]
            assert d.chunks is not None and d.fletcher32, name
            assert d.attrs["sha256"] == array_sha256(d[()]), name
        for name in ("/manipulation/q", "/observation/q"):
            assert f[name].compression == "gzip" and f[name].shuffle
        for name in ARRAYS[1:]:
            assert f[name].dtype == (np.uint8 if name.endswith(("feasible", "moving"))
                                     else np.float64)
        assert f["/manipulation/q"].shape == (12, 9, 6)
        assert f["/observation/q"].shape == (3, 12, 9, 6)
        assert f["/observation/feasible"].shape == (3, 12, 9)
        assert f["/manipulation/x"].attrs["units"] == "m"
        assert "frame B" in f["/manipulation/x"].attrs["description"]
        q = f["/manipulation/q"][()]
        feas = f["/manipulation/feasible"][()]
        assert np.isnan(q[feas == 0]).all() and np.isfinite(q[feas == 1]).all()
        for obj in (f, *(f[n] for n in ARRAYS + TEXTS)):
            for k in obj.attrs:
                v = obj.attrs[k]
                assert isinstance(v, (str, np.integer)) or (
                    k == "target_height" and isinstance(v, np.floating)), (obj.name, k, type(v))


def test_robot_sha256_definition():
    want = hashlib.sha256((URDF + "\0" + TOML).encode("utf-8")).hexdigest()
    assert robot_sha256(URDF, TOML) == want
    assert robot_sha256("ab", "c") != robot_sha256("a", "bc")


def test_docs_cover_every_name_and_snippet_runs(saved, capsys):
    _, p = saved
    doc = (REPO / "docs" / "map-format.md").read_text(encoding="utf-8")
    for name in ARRAYS + TEXTS + ["/build"]:
        assert f"`{name}`" in doc, name
    for a in ROOT_ATTRS + ["stats_json", "sha256", "units", "description"]:
        assert f"`{a}`" in doc, a
    assert "reachmap build --robot NAME --out PATH" in doc
    code = re.search(r"```python\n(.*?)```", doc, re.S).group(1)
    code = code.replace('"maps/robot.h5"', repr(str(p)))
    exec(compile(code, "map-format.md", "exec"), {})  # our own documentation snippet
    out = capsys.readouterr().out
    assert "reachable:" in out and "observable:" in out


def test_doc_snippet_lookup_agrees_with_maps_lookup(saved):
    from reachmap.maps import lookup

    m, _ = saved
    mm = m.manipulation
    pts = np.array([[mm.x[3] + 0.01, mm.y[4] - 0.02], [5.0, 5.0]])
    got = lookup(mm.x, mm.y, mm.feasible, pts)
    assert got[0] == mm.feasible[3, 4] and not got[1]


# --------------------------------------------------------------------------------------
# read_header
# --------------------------------------------------------------------------------------


def test_read_header(saved):
    m, p = saved
    h = read_header(p)
    assert h["schema_version"] == SCHEMA_VERSION and h["schema_supported"]
    assert h["robot"] == "tiny" and h["robot_sha256"] == m.robot_sha256
    assert h["collision_checked"] is True
    assert h["config"] == m.config and h["build"] == m.extra
    assert h["joint_names"] == list(m.joint_names)
    assert h["attrs_intact"] is True
    assert h["manipulation"]["nx"] == 12 and h["manipulation"]["ny"] == 9
    assert h["manipulation"]["resolution"] == pytest.approx(0.05)
    assert h["observation"]["r"] == pytest.approx([0.2, 0.25, 0.3])
    assert h["datasets"]["/observation/q"]["shape"] == (3, 12, 9, 6)
    assert h["datasets"]["/observation/q"]["fletcher32"] is True
    assert h["file_size"] == p.stat().st_size


def test_read_header_does_not_read_big_arrays(saved):
    _, p = saved
    flip_chunk(p, "/observation/q")
    read_header(p)  # would fail if it read /observation/q
    with pytest.raises(MapFormatError, match="/observation/q"):
        load_map(p)


def test_read_header_other_schema_and_garbage(saved, tmp_path):
    _, p = saved
    with h5py.File(p, "r+") as f:
        f.attrs["schema_version"] = SCHEMA_VERSION + 1
    h = read_header(p)
    assert h["schema_version"] == SCHEMA_VERSION + 1 and not h["schema_supported"]
    g = tmp_path / "g.h5"
    g.write_bytes(b"not hdf5 at all" * 10)
    with pytest.raises(MapFormatError, match="g.h5"):
        read_header(g)


# --------------------------------------------------------------------------------------
# version and robot identity
# --------------------------------------------------------------------------------------


def set_attr(p: Path, name: str, value, fix_digest: bool = True) -> None:
    """Change a root attribute, keeping attrs_sha256 consistent (a deliberate edit)."""
    with h5py.File(p, "r+") as f:
        f.attrs[name] = value
        if fix_digest:
            attrs = {k: f.attrs[k] for k in mapio.ATTRS_COVERED}
            f.attrs["attrs_sha256"] = mapio.attrs_sha256(attrs, f["/build"].attrs["stats_json"])


def test_schema_mismatch_refused_force_loads(saved):
    m, p = saved
    set_attr(p, "schema_version", SCHEMA_VERSION + 1)
    with pytest.raises(MapMismatchError) as ei:
        load_map(p)
    msg = str(ei.value)
    assert str(p) in msg and "schema" in msg
    assert f"reachmap build --robot tiny --out {p}" in msg
    assert "\n" not in msg
    back = load_map(p, force=True)
    assert back.schema_version == SCHEMA_VERSION + 1
    assert_maps_equal(dataclasses.replace(back, schema_version=SCHEMA_VERSION), m)


def test_missing_schema_version(saved):
    _, p = saved
    with h5py.File(p, "r+") as f:
        del f.attrs["schema_version"]
    with pytest.raises(MapFormatError, match="schema_version"):
        load_map(p)


def test_sha_mismatch_refused(saved):
    m, p = saved
    other = robot_sha256(URDF + " ", TOML)
    with pytest.raises(MapMismatchError) as ei:
        load_map(p, expected_sha256=other)
    assert "reachmap build --robot tiny --out" in str(ei.value) and str(p) in str(ei.value)
    assert_maps_equal(load_map(p, expected_sha256=m.robot_sha256), m)
    assert_maps_equal(load_map(p, expected_sha256=other, force=True), m)


def test_stored_sha_must_match_stored_texts(saved):
    _, p = saved
    with h5py.File(p, "r+") as f:  # a valid HDF5 edit of the TOML text
        del f["/robot/toml"]
        f.create_dataset("/robot/toml", data=TOML + "extra = 1\n",
                         dtype=h5py.string_dtype("utf-8"))
    with pytest.raises(MapFormatError, match="robot_sha256"):
        load_map(p)


def test_edited_root_attribute_detected(saved):
    _, p = saved
    set_attr(p, "robot", "other", fix_digest=False)
    with pytest.raises(MapFormatError, match="attrs_sha256"):
        load_map(p)


def test_save_refuses_wrong_robot_sha(tmp_path):
    m = make_map(robot_sha256="0" * 64)
    with pytest.raises(MapFormatError, match="robot_sha256"):
        save_map(m, tmp_path / "m.h5")
    assert dir_listing(tmp_path) == []


# --------------------------------------------------------------------------------------
# corrupted and malformed files
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("keep", [0, 7, 100, 2000, "half", "minus1"])
def test_truncated_file(saved, keep):
    _, p = saved
    data = p.read_bytes()
    n = {"half": len(data) // 2, "minus1": len(data) - 1}.get(keep, keep)
    p.write_bytes(data[:n])
    with pytest.raises(MapFormatError) as ei:
        load_map(p)
    assert str(p) in str(ei.value) and "\n" not in str(ei.value)


@pytest.mark.parametrize("content", [b"", b"garbage" * 100, b"\x89HDF\r\n\x1a\n" + b"\0" * 50,
                                     os.urandom(4096)])
def test_garbage_file(tmp_path, content):
    p = tmp_path / "garbage.h5"
    p.write_bytes(content)
    with pytest.raises(MapFormatError, match="garbage.h5"):
        load_map(p)


def test_not_a_map_hdf5(tmp_path):
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as f:
        f["data"] = np.arange(3)
    with pytest.raises(MapFormatError, match="other.h5.*schema_version"):
        load_map(p)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(MapFormatError, match="nope.h5"):
        load_map(tmp_path / "nope.h5")
    with pytest.raises(MapFormatError, match="directory"):
        load_map(tmp_path)


def chunk_span(p: Path, name: str) -> tuple[int, int]:
    with h5py.File(p, "r") as f:
        info = f[name].id.get_chunk_info(0)
        return info.byte_offset, info.size


def flip_chunk(p: Path, name: str) -> None:
    off, size = chunk_span(p, name)
    n = min(8, size)
    flip(p, off + (size - n) // 2, n)


@pytest.mark.parametrize("name", ARRAYS)
def test_flipped_bytes_in_chunk_detected(saved, name):
    _, p = saved
    before = p.read_bytes()
    flip_chunk(p, name)
    assert p.read_bytes() != before
    with pytest.raises(MapFormatError) as ei:
        load_map(p)
    assert str(p) in str(ei.value) and name in str(ei.value)


def test_flipped_byte_in_text_detected(saved):
    _, p = saved
    data = p.read_bytes()
    off = data.find(b"arm_mount")
    assert off > 0
    flip(p, off + 2)
    with pytest.raises(MapFormatError, match="robot"):
        load_map(p)


def test_single_byte_flips_across_file_never_silent(saved):
    """Any single flipped byte either fails with MapFormatError or changes nothing."""
    m, p = saved
    data = p.read_bytes()
    bad = p.with_name("bad.h5")
    rng = np.random.default_rng(1)
    offsets = sorted(set(rng.integers(0, len(data), 150).tolist()) | {0, 8, len(data) - 1})
    for off in offsets:
        b = bytearray(data)
        b[off] ^= 0xFF
        bad.write_bytes(bytes(b))
        try:
            got = load_map(bad)
        except MapFormatError as e:
            assert "\n" not in str(e)
            continue
        assert_maps_equal(got, m)  # the byte was unused (padding, free space, units text)


def test_corrupted_global_heap_fails_fast(saved):
    """A zeroed object header in a global heap collection (where variable-length strings
    live) makes HDF5 2.0 loop forever; load_map and read_header must refuse it at once.
    Run in a subprocess so that a regression fails the test instead of hanging it."""
    import struct

    _, p = saved
    data = bytearray(p.read_bytes())
    start = data.find(b"GCOL\x01\x00\x00\x00")
    assert start > 0
    pos = start + 16
    n = struct.unpack_from("<Q", data, pos + 8)[0]
    pos += 16 + (n + 7) // 8 * 8  # header of the second heap object
    data[pos:pos + 16] = bytes(16)
    p.write_bytes(bytes(data))
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(REPO)!r})
        from reachmap.errors import MapFormatError
        from reachmap.io.hdf5 import load_map, read_header
        for fn in (load_map, read_header):
            try:
                fn({str(p)!r})
            except MapFormatError as e:
                print("OK", e)
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=60)
    assert r.stdout.count("OK") == 2, (r.stdout, r.stderr)
    assert "global heap" in r.stdout


def test_valid_hdf5_edit_without_sha_update_detected(saved):
    m, p = saved
    q = m.manipulation.q.copy()
    i, j = np.argwhere(m.manipulation.feasible)[0]
    q[i, j, 0] += 1.0
    replace_dataset(p, "/manipulation/q", q, fix_sha=False)
    with pytest.raises(MapFormatError, match="/manipulation/q.*sha256"):
        load_map(p)


@pytest.mark.parametrize("name", ARRAYS + TEXTS)
def test_missing_dataset(saved, name):
    _, p = saved
    with h5py.File(p, "r+") as f:
        del f[name]
    with pytest.raises(MapFormatError) as ei:
        load_map(p)
    assert name in str(ei.value) and str(p) in str(ei.value)


def test_missing_build_group(saved):
    _, p = saved
    with h5py.File(p, "r+") as f:
        del f["/build"]
    with pytest.raises(MapFormatError, match="/build"):
        load_map(p)


@pytest.mark.parametrize(
    "name,dtype",
    [
        ("/manipulation/x", np.float32),
        ("/observation/r", np.int64),
        ("/manipulation/feasible", np.float64),
        ("/observation/feasible", np.int8),
        ("/manipulation/q", np.float32),
        ("/observation/quality", np.float16),
    ],
)
def test_wrong_dtype(saved, name, dtype):
    _, p = saved
    with h5py.File(p, "r") as f:
        data = f[name][()]
    replace_dataset(p, name, np.nan_to_num(data), dtype=dtype)
    with pytest.raises(MapFormatError, match=re.escape(name) + ".*dtype"):
        load_map(p)


def test_joint_names_wrong_dtype(saved):
    _, p = saved
    replace_dataset(p, "/joint_names", np.arange(6.0))
    with pytest.raises(MapFormatError, match="/joint_names.*dtype"):
        load_map(p)


def _modified(m: ReachMap, group: str, field: str, value) -> np.ndarray:
    return value(np.array(getattr(getattr(m, group), field)))


@pytest.mark.parametrize(
    "name,edit,why",
    [
        ("/manipulation/q", lambda a: a[..., :5], "shape"),
        ("/manipulation/quality", lambda a: a[:-1], "shape"),
        ("/manipulation/feasible", lambda a: a.T, "shape"),
        ("/observation/q", lambda a: a[:2], "shape"),
        ("/observation/feasible", lambda a: a[:, :, :-1], "shape"),
        ("/observation/quality", lambda a: a[0], "shape"),
        ("/observation/r", lambda a: a[:2], "/observation/feasible: has shape"),
        ("/manipulation/x", lambda a: a[:-1], "/manipulation/feasible: has shape"),
        ("/manipulation/y", lambda a: a[None], "1-D"),
        ("/manipulation/x", lambda a: np.r_[a[:-1], a[-1] + 0.01], "uniformly"),
        ("/manipulation/x", lambda a: a[::-1].copy(), "increasing"),
        ("/observation/y", lambda a: a * 1.5, "spacing"),
        ("/observation/x", lambda a: np.r_[a[:-1], np.nan], "finite"),
        ("/observation/r", lambda a: a[::-1].copy(), "increasing"),
        ("/observation/r", lambda a: a - 1.0, "> 0"),
        ("/manipulation/feasible", lambda a: np.where(a == 1, 2, 0).astype(np.uint8),
         "0 and 1"),
    ],
)
def test_inconsistent_content(saved, name, edit, why):
    _, p = saved
    with h5py.File(p, "r") as f:
        data = f[name][()]
    replace_dataset(p, name, edit(data))
    with pytest.raises(MapFormatError) as ei:
        load_map(p)
    msg = str(ei.value)
    assert str(p) in msg and why in msg
    assert name in msg or why.startswith("/")  # a grid change shows in the dependent array


@pytest.mark.parametrize("group", ["/manipulation", "/observation"])
def test_q_finite_exactly_where_feasible(saved, group):
    m, p = saved
    mm = getattr(m, group[1:])
    q = mm.q.copy()
    idx = tuple(np.argwhere(mm.feasible)[0])
    q[idx + (1,)] = np.nan  # one joint NaN in a feasible cell
    replace_dataset(p, f"{group}/q", q)
    with pytest.raises(MapFormatError, match=f"{group}/q.*not finite"):
        load_map(p)
    q = mm.q.copy()
    idx = tuple(np.argwhere(~mm.feasible)[0])
    q[idx] = 0.0  # a witness in an infeasible cell
    replace_dataset(p, f"{group}/q", q)
    with pytest.raises(MapFormatError, match=f"{group}/q.*not NaN"):
        load_map(p)


def test_bad_config_json(saved):
    _, p = saved
    set_attr(p, "config_json", "[1, 2")
    with pytest.raises(MapFormatError, match="config_json"):
        load_map(p)
    set_attr(p, "config_json", "[1, 2]")
    with pytest.raises(MapFormatError, match="config_json.*object"):
        load_map(p)


def test_errors_are_one_line_and_from_reachmap(saved):
    _, p = saved
    flip_chunk(p, "/manipulation/q")
    with pytest.raises(ReachmapError) as ei:
        load_map(p)
    assert "\n" not in str(ei.value) and len(str(ei.value)) < 400
    assert ei.value.__cause__ is None and ei.value.__suppress_context__


# --------------------------------------------------------------------------------------
# saving: validation and atomicity
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"joint_names": ("a", "a", "b", "c", "d", "e")}, "duplicate"),
        ({"joint_names": ("a", "b")}, "/manipulation/q.*shape"),
        ({"urdf_text": "a\0b"}, "NUL"),
        ({"created_utc": "yesterday"}, "ISO 8601"),
        ({"config": {"f": object()}}, "config"),
        ({"extra": {"x": float("nan")}}, "extra"),
        ({"schema_version": SCHEMA_VERSION + 1}, "schema_version"),
        ({"robot": ""}, "robot"),
    ],
)
def test_save_refuses_invalid_map(tmp_path, kw, match):
    if "urdf_text" in kw:
        kw["robot_sha256"] = robot_sha256(kw["urdf_text"], TOML)
    with pytest.raises(MapFormatError, match=match):
        save_map(make_map(**kw), tmp_path / "m.h5")
    assert dir_listing(tmp_path) == []


def test_save_refuses_witness_in_infeasible_cell(tmp_path):
    m = make_map()
    q = m.manipulation.q.copy()
    q[tuple(np.argwhere(~m.manipulation.feasible)[0])] = 0.0
    bad = dataclasses.replace(m, manipulation=dataclasses.replace(m.manipulation, q=q))
    with pytest.raises(MapFormatError, match="/manipulation/q"):
        save_map(bad, tmp_path / "m.h5")
    assert dir_listing(tmp_path) == []


def test_nonexistent_directory(tmp_path):
    target = tmp_path / "no" / "such" / "dir" / "m.h5"
    with pytest.raises(MapWriteError) as ei:
        save_map(make_map(), target)
    assert str(target) in str(ei.value) and "\n" not in str(ei.value)
    assert dir_listing(tmp_path) == []


def test_parent_is_a_file(tmp_path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(MapWriteError, match="afile"):
        save_map(make_map(), tmp_path / "afile" / "m.h5")
    assert dir_listing(tmp_path) == ["afile"]


def test_target_is_a_directory(tmp_path):
    (tmp_path / "d.h5").mkdir()
    with pytest.raises(MapWriteError, match="directory"):
        save_map(make_map(), tmp_path / "d.h5")


def test_unwritable_directory(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    try:
        if os.access(d, os.W_OK):
            pytest.skip("running as a user (root) that can write anyway")
        with pytest.raises(MapWriteError) as ei:
            save_map(make_map(), d / "m.h5")
        assert "m.h5" in str(ei.value) and "ermission" in str(ei.value)
        assert dir_listing(d) == []
    finally:
        d.chmod(0o755)


def test_unwritable_directory_simulated(tmp_path, monkeypatch):
    """What an unprivileged user gets from an unwritable directory (runs even as root)."""

    def denied(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(mapio.tempfile, "mkstemp", denied)
    with pytest.raises(MapWriteError) as ei:
        save_map(make_map(), tmp_path / "m.h5")
    msg = str(ei.value)
    assert "m.h5" in msg and "Permission denied" in msg and str(tmp_path) in msg
    assert dir_listing(tmp_path) == []


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="needs root")
def test_unwritable_directory_as_unprivileged_user():
    """Root ignores directory permissions, so run the writer as user nobody (uid 65534)."""
    import tempfile

    base = Path(tempfile.mkdtemp(prefix="reachmap-ro-"))
    try:
        base.chmod(0o755)
        ro = base / "ro"
        ro.mkdir(mode=0o555)
        ro.chmod(0o555)
        script = textwrap.dedent(f"""
            import sys
            sys.path.insert(0, {str(REPO)!r})
            sys.path.insert(0, {str(Path(__file__).parent)!r})
            from test_mapio import make_map
            from reachmap.io.hdf5 import MapWriteError, save_map
            print("READY", flush=True)
            try:
                save_map(make_map(), {str(ro / "m.h5")!r})
            except MapWriteError as e:
                print(e)
                sys.exit(3)
        """)
        try:
            r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                               timeout=120, user=65534, cwd="/")
        except (OSError, subprocess.SubprocessError) as e:
            pytest.skip(f"cannot run as user nobody: {e}")
        if "READY" not in r.stdout:
            pytest.skip(f"user nobody cannot import the package: {r.stderr[-300:]}")
        assert r.returncode == 3, (r.returncode, r.stdout, r.stderr)
        assert "m.h5" in r.stdout and "ermission denied" in r.stdout
        assert dir_listing(ro) == []
    finally:
        ro.chmod(0o755)
        import shutil

        shutil.rmtree(base)


@pytest.mark.parametrize("exc", [RuntimeError("boom"), OSError(28, "No space left on device"),
                                 KeyboardInterrupt()])
def test_failure_part_way_keeps_old_file(saved, monkeypatch, exc):
    _, p = saved
    before = p.read_bytes()
    real = h5py.Group.create_dataset
    calls = []

    def failing(self, *a, **k):
        calls.append(1)
        if len(calls) == 5:
            raise exc
        return real(self, *a, **k)

    monkeypatch.setattr(h5py.Group, "create_dataset", failing)
    expected = KeyboardInterrupt if isinstance(exc, KeyboardInterrupt) else MapWriteError
    with pytest.raises(expected) as ei:
        save_map(make_map(seed=5), p)
    if expected is MapWriteError:
        assert str(p) in str(ei.value)
    assert len(calls) == 5
    assert p.read_bytes() == before
    assert dir_listing(p.parent) == ["map.h5"]


@pytest.mark.parametrize("exc", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_failure_during_disk_write_keeps_old_file(saved, monkeypatch, exc):
    _, p = saved
    before = p.read_bytes()
    real = os.write
    calls = []

    def failing(fd, data):
        calls.append(1)
        if len(calls) == 2:
            raise exc
        return real(fd, data[: max(1, len(data) // 3)])  # short writes, then failure

    monkeypatch.setattr(mapio.os, "write", failing)
    expected = KeyboardInterrupt if isinstance(exc, KeyboardInterrupt) else MapWriteError
    with pytest.raises(expected) as ei:
        save_map(make_map(seed=5), p)
    if expected is MapWriteError:
        assert str(p) in str(ei.value) and "No space left" in str(ei.value)
    assert len(calls) == 2
    assert p.read_bytes() == before
    assert dir_listing(p.parent) == ["map.h5"]


def test_short_writes_complete(tmp_path, monkeypatch):
    real = os.write
    monkeypatch.setattr(mapio.os, "write", lambda fd, data: real(fd, data[:1000]))
    p = save_map(make_map(), tmp_path / "m.h5")
    assert_maps_equal(load_map(p), make_map())


def test_failure_at_rename_keeps_old_file(saved, monkeypatch):
    _, p = saved
    before = p.read_bytes()

    def bad_replace(*a, **k):
        raise OSError(18, "Invalid cross-device link")

    monkeypatch.setattr(mapio.os, "replace", bad_replace)
    with pytest.raises(MapWriteError, match="cross-device"):
        save_map(make_map(seed=5), p)
    assert p.read_bytes() == before
    assert dir_listing(p.parent) == ["map.h5"]


def test_overwrite_false(saved):
    _, p = saved
    before = p.read_bytes()
    with pytest.raises(MapWriteError, match="exists"):
        save_map(make_map(seed=3), p, overwrite=False)
    assert p.read_bytes() == before
    q = p.with_name("new.h5")
    save_map(make_map(seed=3), q, overwrite=False)
    assert_maps_equal(load_map(q), make_map(seed=3))
    assert dir_listing(p.parent) == ["map.h5", "new.h5"]


def test_overwrite_replaces_and_keeps_mode(saved):
    _, p = saved
    p.chmod(0o640)
    save_map(make_map(seed=9), p)
    assert_maps_equal(load_map(p), make_map(seed=9))
    assert (p.stat().st_mode & 0o777) == 0o640
    assert dir_listing(p.parent) == ["map.h5"]


def test_new_file_mode_follows_umask(tmp_path):
    old = os.umask(0o027)
    try:
        p = save_map(make_map(), tmp_path / "m.h5")
    finally:
        os.umask(old)
    assert (p.stat().st_mode & 0o777) == 0o640


def test_disk_full_keeps_old_file(saved):
    """A write failing on a file-size limit (EFBIG, like ENOSPC) keeps the old file."""
    _, p = saved
    before = p.read_bytes()
    limit = len(before) + 4096  # the new, bigger map cannot fit
    script = textwrap.dedent(f"""
        import resource, signal, sys
        sys.path.insert(0, {str(REPO)!r})
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_mapio import make_map
        from reachmap.io.hdf5 import MapWriteError, save_map
        m = make_map(nx=60, ny=50, nr=4, nq=7, seed=2)
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
        try:
            save_map(m, {str(p)!r})
        except MapWriteError as e:
            print("ERR", e)
            sys.exit(3)
        sys.exit(0)
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 3, (r.returncode, r.stdout, r.stderr)
    assert str(p) in r.stdout and "\n" not in r.stdout.strip()
    assert p.read_bytes() == before
    assert dir_listing(p.parent) == ["map.h5"]
    load_map(p)


# --------------------------------------------------------------------------------------
# load_map(witnesses=False): feasibility and quality without the witness arrays
# --------------------------------------------------------------------------------------


def test_without_witnesses_the_rest_is_the_same(saved):
    m, p = saved
    back = load_map(p, witnesses=False)
    nq = len(m.joint_names)
    for g in ("manipulation", "observation"):
        a, b = getattr(m, g), getattr(back, g)
        assert b.q.shape == a.q.shape[:-1] + (0,) and a.q.shape[-1] == nq
        for name in ("x", "y", "feasible", "quality"):
            assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert np.array_equal(m.observation.r, back.observation.r)
    assert back.joint_names == m.joint_names and back.config == m.config


@pytest.mark.parametrize("name", [a for a in ARRAYS if not a.endswith("/q")])
def test_without_witnesses_other_corruption_is_still_detected(saved, name):
    _, p = saved
    flip_chunk(p, name)
    with pytest.raises(MapFormatError) as ei:
        load_map(p, witnesses=False)
    assert name in str(ei.value)


def test_without_witnesses_a_q_of_the_wrong_joint_count_is_refused(saved):
    m, p = saved
    replace_dataset(p, "/observation/q", m.observation.q[..., :-1])
    with pytest.raises(MapFormatError, match="/observation/q"):
        load_map(p, witnesses=False)


def test_without_witnesses_the_q_arrays_are_not_read(saved):
    m, p = saved
    flip_chunk(p, "/manipulation/q")  # corrupt only the witnesses
    with pytest.raises(MapFormatError, match="/manipulation/q"):
        load_map(p)
    back = load_map(p, witnesses=False)  # not read, so not checked: stated in load_map
    assert np.array_equal(back.manipulation.feasible, m.manipulation.feasible)


# --------------------------------------------------------------------------------------
# loading without the witnesses, or with witnesses read row by row
# --------------------------------------------------------------------------------------


def test_load_without_witnesses_keeps_everything_else(saved):
    m, p = saved
    w = load_map(p, witnesses=False)
    assert w.manipulation.q.shape == m.manipulation.q.shape[:-1] + (0,)
    assert w.observation.q.shape == m.observation.q.shape[:-1] + (0,)
    for g in ("manipulation", "observation"):
        a, b = getattr(m, g), getattr(w, g)
        assert np.array_equal(a.feasible, b.feasible)
        assert np.array_equal(a.quality, b.quality, equal_nan=True)


def test_lazy_witness_rows_equal_the_eager_ones(saved):
    m, p = saved
    lz = load_map(p, witnesses="lazy")
    assert lz.manipulation.q.shape == m.manipulation.q.shape
    assert lz.observation.q.shape == m.observation.q.shape
    for c in np.ndindex(*m.manipulation.feasible.shape):
        assert np.array_equal(lz.manipulation.q[c], m.manipulation.q[c], equal_nan=True)
    for c in list(np.ndindex(*m.observation.feasible.shape))[::7]:
        assert np.array_equal(lz.observation.q[c], m.observation.q[c], equal_nan=True)
    assert np.array_equal(np.asarray(lz.observation.q), m.observation.q, equal_nan=True)


def test_lazy_witnesses_refuse_slices_and_bad_indices(saved):
    _, p = saved
    q = load_map(p, witnesses="lazy").manipulation.q
    with pytest.raises(TypeError, match="one row at a time"):
        q[0]
    with pytest.raises(TypeError, match="one row at a time"):
        q[0, :]
    with pytest.raises(IndexError, match="out of range"):
        q[0, 10**6]
    with pytest.raises(InputError, match="lazy"):
        load_map(p, witnesses="sometimes")


def test_lazy_witness_read_fails_on_a_changed_file(saved):
    m, p = saved
    q = load_map(p, witnesses="lazy").manipulation.q
    save_map(m, p, overwrite=True)  # same content, a new file (atomic rename)
    with pytest.raises(MapFormatError, match="changed since it was loaded"):
        q[0, 0]


def test_lazy_witness_read_fails_on_a_flipped_chunk(saved):
    _, p = saved
    lz = load_map(p, witnesses="lazy")
    st = p.stat()
    flip_chunk(p, "/manipulation/q")
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))  # hide the edit from the file check
    with pytest.raises(MapFormatError, match="/manipulation/q"):
        for c in np.ndindex(*lz.manipulation.feasible.shape):
            lz.manipulation.q[c]
    with pytest.raises(MapFormatError, match="/manipulation/q"):
        np.asarray(lz.manipulation.q)


# --------------------------------------------------------------------------------------
# schema 2: the joints each map moves
# --------------------------------------------------------------------------------------


def test_moving_joints_round_trip(tmp_path):
    """A head-camera robot: R_m moves the arm joints 0-3, R_o the head joints 4-5 (every
    witness is a whole configuration; the joints a map does not move are held)."""
    base = make_map()
    mv_m = np.array([1, 1, 1, 1, 0, 0], dtype=bool)
    m = dataclasses.replace(base, manipulation=dataclasses.replace(base.manipulation,
                                                                   moving=mv_m),
                            observation=dataclasses.replace(base.observation, moving=~mv_m))
    back = load_map(save_map(m, tmp_path / "m.h5"))
    assert back.moving_joints("manipulation") == m.joint_names[:4]
    assert back.moving_joints("observation") == m.joint_names[4:]
    assert_maps_equal(back, m)
    # a body camera: R_o moves no joint at all
    body = dataclasses.replace(m, observation=dataclasses.replace(
        m.observation, moving=np.zeros(6, dtype=bool)))
    assert load_map(save_map(body, tmp_path / "b.h5")).moving_joints("observation") == ()
    assert make_map().moving_joints("observation") == make_map().joint_names  # default: all


def test_moving_mask_must_have_one_entry_per_joint(tmp_path):
    m = make_map()
    bad = dataclasses.replace(m, manipulation=dataclasses.replace(
        m.manipulation, moving=np.ones(5, dtype=bool)))
    with pytest.raises(MapFormatError, match="/manipulation/moving.*6 booleans"):
        save_map(bad, tmp_path / "m.h5")
    assert not (tmp_path / "m.h5").exists()


def test_schema_1_files_load_with_every_joint_moving(saved):
    """Files written before the moving masks (schema 1) still load: every joint moves."""
    m, p = saved
    with h5py.File(p, "r+") as f:
        del f["/manipulation/moving"], f["/observation/moving"]
    set_attr(p, "schema_version", 1)
    assert read_header(p)["schema_supported"]
    back = load_map(p)
    assert back.schema_version == 1
    for w in ("manipulation", "observation"):
        assert back.moving_joints(w) == m.joint_names
    assert_maps_equal(dataclasses.replace(back, schema_version=SCHEMA_VERSION), m)
    assert load_map(p, witnesses="lazy").moving_joints("observation") == m.joint_names
    set_attr(p, "schema_version", 2)  # a schema 2 file must have them
    with pytest.raises(MapFormatError, match="/manipulation/moving"):
        load_map(p)
