"""The field as input (reachmap.field._input): CSV and JSON fields, their one-line errors,
the map's radius range, start and end poses."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reachmap.errors import InputError, ReachmapError
from reachmap.field import (
    MAX_TROIS,
    Field,
    Troi,
    check_radii,
    parse_pose,
    read_field,
)


def write(tmp_path, name: str, text: str | bytes):
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return p


def error(path) -> str:
    with pytest.raises(InputError) as info:
        read_field(path)
    msg = str(info.value)
    assert "\n" not in msg, msg
    assert str(path) in msg, msg  # every error names the file
    return msg


# ----------------------------------------------------------------------------- records
def test_field_arrays_and_lookup():
    f = Field((Troi("a", 1.0, 2.0, 0.25), Troi("7", -1, 0.5, 0.2, 0.1)))
    assert len(f) == 2 and f.ids == ("a", "7")
    np.testing.assert_array_equal(f.centres, [[1.0, 2.0], [-1.0, 0.5]])
    np.testing.assert_array_equal(f.radii, [0.25, 0.2])
    np.testing.assert_array_equal(f.heights, [0.0, 0.1])
    assert f.centres.shape == (2, 2) and f.as_array().shape == (2, 4)
    assert f.by_id(7) is f.trois[1] and f.by_id("a").x == 1.0 and f.index("7") == 1
    with pytest.raises(InputError, match="no TROI with id 'b'.*'a', '7'"):
        f.by_id("b")
    assert isinstance(f.trois[1].x, float)
    with pytest.raises(dataclass_frozen_error()):
        f.trois[0].x = 3.0  # type: ignore[misc]


def dataclass_frozen_error():
    import dataclasses

    return dataclasses.FrozenInstanceError


def test_field_refuses_duplicates_and_bad_trois():
    with pytest.raises(InputError, match="duplicate TROI id 'a' \\(TROIs 0 and 2"):
        Field((Troi("a", 0, 0, 0.2), Troi("b", 1, 0, 0.2), Troi("a", 2, 0, 0.2)))
    with pytest.raises(InputError, match="radius r must be > 0"):
        Troi("a", 0, 0, 0.0)
    with pytest.raises(InputError, match="x must be finite"):
        Troi("a", math.nan, 0, 0.2)
    with pytest.raises(InputError, match="non-empty string"):
        Troi("", 0, 0, 0.2)
    with pytest.raises(InputError, match="y must be a number"):
        Troi("a", 0, "1", 0.2)  # type: ignore[arg-type]
    empty = Field(())
    assert len(empty) == 0 and empty.centres.shape == (0, 2) and empty.as_array().shape == (0, 4)
    g = Field.from_arrays([[0, 0], [1, 1]], [0.2, 0.3])
    assert g.ids == ("1", "2") and list(g.heights) == [0, 0]


# -------------------------------------------------------------------------------- CSV
def test_csv_header_any_order_ids_and_heights(tmp_path):
    p = write(tmp_path, "f.csv", "id, r ,x,y,h\nw1,0.25,1.5,0.2,0.0\n\n# a comment\n"
                                 "w2,0.2,3,-0.4,0.12\n")
    f = read_field(p)
    assert f.ids == ("w1", "w2")
    np.testing.assert_array_equal(f.as_array(), [[1.5, 0.2, 0.25, 0.0], [3, -0.4, 0.2, 0.12]])


def test_csv_default_ids_in_row_order_and_bom(tmp_path):
    p = write(tmp_path, "f.csv", b"\xef\xbb\xbfX,Y,R\r\n1,2,0.3\r\n4,5,0.2\r\n")
    f = read_field(p)
    assert f.ids == ("1", "2") and list(f.heights) == [0.0, 0.0]
    assert f.by_id(2).x == 4.0


@pytest.mark.parametrize("text, words", [
    ("", "empty file"),
    ("\n\n  \n", "empty file"),
    ("x,y,r\n", "no TROI row after the header"),
    ("1,2,0.3\n", "line 1: expected a header row"),
    ("x,y\n1,2\n", "line 1: missing column(s) r"),
    ("x,y,r,colour\n1,2,0.3,red\n", "line 1: unknown column 'colour'; valid columns: id, x, y, "
                                    "r, h"),
    ("x,y,r,x\n1,2,0.3,1\n", "column 'x' appears twice"),
    ("x,y,r\n1,2,0.3\n1,2\n", "line 3: 2 fields, the header has 3"),
    ("x,y,r\n1,2,abc\n", "line 2: r = 'abc' is not a number"),
    ("x,y,r\n1,1_0,0.3\n", "line 2: y = '1_0' is not a number"),
    ("x,y,r\n1,,0.3\n", "line 2: y = '' is not a number"),
    ("x,y,r\nnan,2,0.3\n", "line 2: x must be a finite number, got 'nan'"),
    ("x,y,r\n1,-inf,0.3\n", "line 2: y must be a finite number"),
    ("x,y,r\n1,2,0\n", "line 2: the radius r must be > 0 m, got 0"),
    ("x,y,r\n1,2,-0.2\n", "line 2: the radius r must be > 0 m, got -0.2"),
    ("x,y,r,h\n1,2,0.2,1e999\n", "line 2: h must be a finite number"),
    ("id,x,y,r\na,1,2,0.2\nb,1,2,0.2\n\na,3,3,0.2\n", "line 5: duplicate TROI id 'a' (also on "
                                                      "line 2)"),
    ("id,x,y,r\n ,1,2,0.2\n", "line 2: empty id"),
    ('x,y,r\n"1,2,0.3\n', "line 2: not valid CSV"),
    ('x,y,r\n1,2,"0.3"x\n', "line 2: not valid CSV"),
])
def test_csv_errors_name_file_line_and_problem(tmp_path, text, words):
    msg = error(write(tmp_path, "f.csv", text))
    assert words in msg, msg


def test_not_utf8_and_unreadable(tmp_path):
    msg = error(write(tmp_path, "f.csv", "x,y,r\n1,2,0.3 \u00e9\n".encode("latin-1")))
    assert "not UTF-8 text (byte 14 is 0xe9)" in msg
    msg = error(tmp_path / "missing.csv")
    assert "cannot read it" in msg
    msg = error(tmp_path)  # a directory
    assert "cannot read it" in msg


def test_too_many_trois(tmp_path, monkeypatch):
    import reachmap.field._input as inp

    assert MAX_TROIS == 100_000
    monkeypatch.setattr(inp, "MAX_TROIS", 50)  # the same code path, 2000x faster
    rows = "\n".join(f"{k},0,0.2" for k in range(51))
    msg = error(write(tmp_path, "big.csv", "x,y,r\n" + rows + "\n"))
    assert "more than 50 TROIs" in msg
    entries = [{"x": 0, "y": 0, "r": 0.2}] * 51
    msg = error(write(tmp_path, "big.json", json.dumps({"trois": entries})))
    assert "51 TROIs, more than the limit of 50" in msg
    f = read_field(write(tmp_path, "ok.csv", "x,y,r\n" + "\n".join(
        f"{k},0,0.2" for k in range(50)) + "\n"))
    assert len(f) == 50 and f.ids[-1] == "50"
    with pytest.raises(InputError, match="51 TROIs, more than the limit of 50"):
        Field.from_arrays(np.zeros((51, 2)), np.full(51, 0.2))


def test_file_too_large_is_refused_before_reading(tmp_path, monkeypatch):
    import reachmap.field._input as inp

    monkeypatch.setattr(inp, "MAX_FILE_BYTES", 20)
    msg = error(write(tmp_path, "f.csv", "x,y,r\n1,2,0.3\n1,2,0.3\n"))
    assert "more than the limit of 20 bytes" in msg


# ------------------------------------------------------------------------------- JSON
def test_json_fields(tmp_path):
    doc = {"trois": [{"id": 3, "x": 1, "y": 2, "r": 0.25, "h": 0.1},
                     {"id": "w", "x": 1.5, "y": -2, "r": 0.2}]}
    f = read_field(write(tmp_path, "f.json", json.dumps(doc)))
    assert f.ids == ("3", "w")
    np.testing.assert_array_equal(f.as_array(), [[1, 2, 0.25, 0.1], [1.5, -2, 0.2, 0.0]])
    g = read_field(write(tmp_path, "g.json", '{"trois": [{"x": 0, "y": 0, "r": 0.3}, '
                                             '{"x": 1, "y": 0, "r": 0.3}]}'))
    assert g.ids == ("1", "2")


@pytest.mark.parametrize("text, words", [
    ("", "empty file"),
    ("{", "not valid JSON"),
    ("[]", "expected an object"),
    ('{"troi": []}', "expected an object"),
    ('{"trois": [], "crs": 1}', "unknown top-level key(s) 'crs'; valid: 'trois'"),
    ('{"trois": {}}', '"trois" must be a list'),
    ('{"trois": []}', '"trois" is empty'),
    ('{"trois": [1]}', "trois[0]: expected an object"),
    ('{"trois": [{"x": 0, "y": 0}]}', "trois[0]: missing key(s) r"),
    ('{"trois": [{"x": 0, "y": 0, "r": 0.2, "z": 1}]}',
     "trois[0]: unknown key(s) 'z'; valid keys: id, x, y, r, h"),
    ('{"trois": [{"x": 0, "y": 0, "r": 0.2}, {"x": "1", "y": 0, "r": 0.2}]}',
     "trois[1]: x must be a number, got '1'"),
    ('{"trois": [{"x": true, "y": 0, "r": 0.2}]}', "trois[0]: x must be a number, got True"),
    ('{"trois": [{"x": NaN, "y": 0, "r": 0.2}]}', "trois[0]: x must be a finite number"),
    ('{"trois": [{"x": 0, "y": Infinity, "r": 0.2}]}', "trois[0]: y must be a finite number"),
    ('{"trois": [{"x": 0, "y": 0, "r": 1e400}]}', "trois[0]: r must be a finite number"),
    ('{"trois": [{"x": 0, "y": 0, "r": -1}]}', "trois[0]: the radius r must be > 0 m"),
    ('{"trois": [{"id": 1.5, "x": 0, "y": 0, "r": 0.2}]}', "id must be a string or an integer"),
    ('{"trois": [{"id": "", "x": 0, "y": 0, "r": 0.2}]}', "trois[0]: empty id"),
    ('{"trois": [{"id": 1, "x": 0, "y": 0, "r": 0.2}, {"id": "1", "x": 0, "y": 0, "r": 0.2}]}',
     "trois[1]: duplicate TROI id '1' (also trois[0])"),
    ('{"trois": [{"x": 0, "y": 0, "r": 0.2}, {"id": 1, "x": 1, "y": 0, "r": 0.2}]}',
     "trois[1]: duplicate TROI id '1' (also trois[0])"),
    ('{"trois": [{"x": 0, "x": 1, "y": 0, "r": 0.2}]}', "key 'x' appears twice"),
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
])
def test_json_errors_name_file_index_and_problem(tmp_path, text, words):
    msg = error(write(tmp_path, "f.json", text))
    assert words in msg, msg


def test_format_by_suffix_else_content(tmp_path):
    doc = '{"trois": [{"x": 1, "y": 2, "r": 0.25}]}'
    assert read_field(write(tmp_path, "f.txt", "  \n" + doc)).by_id("1").r == 0.25
    assert read_field(write(tmp_path, "f", "x,y,r\n1,2,0.25\n")).by_id("1").y == 2
    assert read_field(write(tmp_path, "f.JSON", doc)).by_id("1").x == 1
    # the suffix wins: a .csv holding JSON is read as CSV (and refused as such)
    msg = error(write(tmp_path, "g.csv", doc))
    assert "line 1" in msg


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(1e-3, 2.0),
                          st.floats(-1.0, 2.0)), min_size=1, max_size=20),
       st.booleans())
def test_csv_and_json_round_trip(tmp_path, rows, with_ids):
    ids = [f"t{k}" for k in range(len(rows))] if with_ids else [str(k + 1)
                                                                 for k in range(len(rows))]
    head = "id,x,y,r,h" if with_ids else "x,y,r,h"
    lines = [(f"{ids[k]}," if with_ids else "") + ",".join(repr(v) for v in row)
             for k, row in enumerate(rows)]
    a = read_field(write(tmp_path, "rt.csv", head + "\n" + "\n".join(lines) + "\n"))
    doc = {"trois": [dict(zip(("x", "y", "r", "h"), row, strict=True), **({"id": ids[k]} if with_ids
                                                              else {}))
                     for k, row in enumerate(rows)]}
    b = read_field(write(tmp_path, "rt.json", json.dumps(doc)))
    assert a == b and a.ids == tuple(ids)
    np.testing.assert_array_equal(a.as_array(), np.array(rows, dtype=float))


@settings(max_examples=60, deadline=None, suppress_health_check=[
    HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=200))
def test_arbitrary_bytes_give_a_field_or_one_input_error(tmp_path, data):
    for name in ("z.csv", "z.json", "z"):
        p = write(tmp_path, name, data)
        try:
            f = read_field(p)
        except InputError as err:
            assert "\n" not in str(err) and str(p) in str(err)
        else:
            assert len(f) >= 1 and np.isfinite(f.as_array()).all() and (f.radii > 0).all()


# ---------------------------------------------------------------- radius range, poses
def test_check_radii_names_the_troi_and_range():
    f = Field((Troi("a", 0, 0, 0.2), Troi("b", 1, 0, 0.35), Troi("c", 2, 0, 0.1)))
    with pytest.raises(InputError, match=r"TROI 'b': radius 0.35 m is outside the map's range "
                                         r"\[0.2, 0.3\] m \(1 more TROI\(s\) outside it\)"):
        check_radii(f, 0.2, 0.3)
    check_radii(f, 0.1, 0.35)
    check_radii(Field((Troi("a", 0, 0, 0.3 + 1e-12),)), 0.2, 0.3)  # the layer's tolerance


def test_check_radii_against_a_map_range():
    from reachmap.planning.synthetic import synthetic_reach_map

    m = synthetic_reach_map(0.05)
    r = m.observation.r
    inside = Field((Troi("1", 0, 0, float(r[0])), Troi("2", 0, 0, float(r[-1]))))
    check_radii(inside, float(r[0]), float(r[-1]))
    with pytest.raises(InputError, match="TROI '9'"):
        check_radii(Field((Troi("9", 0, 0, float(r[-1]) + 0.01),)), float(r[0]), float(r[-1]))
    for t in inside.trois:  # what the map accepts, check_radii accepts
        m.observation.layer_for_radius(t.r)


def test_parse_pose():
    np.testing.assert_array_equal(parse_pose("1, -2.5,0.3", "--start"), [1, -2.5, 0.3])
    for text, words in (("1,2", "expected x,y,yaw"), ("1,2,3,4", "expected x,y,yaw"),
                        ("1,a,3", "'a' is not a number"), ("1,nan,3", "must be finite"),
                        ("", "expected x,y,yaw")):
        with pytest.raises(InputError, match="--end") as info:
            parse_pose(text, "--end")
        assert words in str(info.value)
        assert issubclass(info.type, ReachmapError)


def test_parse_pose_agrees_with_the_cli():
    from reachmap.cli.plan import parse_pose as cli_pose

    for text in ("0,0,0", "1.5,-2,3.1", " 1e-3 , 2 ,-0.5"):
        np.testing.assert_array_equal(parse_pose(text, "x"), cli_pose(text, "x"))
    for text in ("1,2", "1,x,2", "1,inf,2"):
        with pytest.raises(InputError) as a:
            parse_pose(text, "--start")
        with pytest.raises(InputError) as b:
            cli_pose(text, "--start")
        assert str(a.value) == str(b.value)


def test_default_height_for_trois_without_one(tmp_path):
    p = tmp_path / "f.csv"
    p.write_text("id,x,y,r\na,1,2,0.2\n")
    assert read_field(p, default_height=0.3).trois[0].h == 0.3
    q = tmp_path / "g.csv"
    q.write_text("id,x,y,r,h\na,1,2,0.2,0.1\n")
    assert read_field(q, default_height=0.3).trois[0].h == 0.1
    with pytest.raises(InputError, match="height"):
        read_field(p, default_height=float("nan"))
