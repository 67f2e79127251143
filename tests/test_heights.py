"""Target heights (issue 24, item 1): MapStack, the schema-3 height axis of map files, old
files loading as one layer at h = 0, the height-tolerance error, the CLI's --height."""

from __future__ import annotations

import dataclasses
import json
import math

import h5py
import numpy as np
import pytest
from test_mapio import assert_maps_equal, flip_chunk, make_map, set_attr

from reachmap.errors import InputError, MapFormatError, ReachmapError
from reachmap.io import hdf5 as mapio
from reachmap.io.hdf5 import load_map, load_stack, read_header, save_map
from reachmap.maps import HEIGHT_TOL, SCHEMA_VERSION, MapStack, ReachMap

HEIGHTS = (-0.10, 0.0, 0.15)
TOL_MSG = ("target height 0.05 m is not within 0.01 m of a layer of this map: -0.10, 0.00, "
           "0.15 m (build one with reachmap build --target-heights ...)")


def make_stack(heights=HEIGHTS, **kw) -> MapStack:
    """Layers with different random content (seeds) at the given heights."""
    return MapStack(tuple(make_map(seed=k, target_height=h, **kw)
                          for k, h in enumerate(heights)))


@pytest.fixture
def stack_file(tmp_path):
    s = make_stack()
    p = tmp_path / "stack.h5"
    save_map(s, p)
    return s, p


# --------------------------------------------------------------------------- MapStack


def test_reachmap_target_height_defaults_to_ground():
    m = make_map()
    assert m.target_height == 0.0
    assert dataclasses.fields(ReachMap)[-1].name == "target_height"


def test_stack_heights_and_layer_lookup():
    s = make_stack()
    assert s.heights == HEIGHTS and len(s) == 3
    assert s.robot == "tiny" and s.robot_sha256 == s.layers[0].robot_sha256
    assert s.layer(0.15) is s.layers[2]
    assert s.layer(0.15 + 0.009) is s.layers[2]  # within the tolerance
    assert s.layer(-0.1 - 0.009) is s.layers[0]
    assert s.layer(0.05, tol=0.06) is s.layers[1]  # the nearest within a wider tolerance
    assert s.index(0) == 1
    assert MapStack([make_map()]).layers[0].target_height == 0.0  # a list is taken as tuple


def test_tolerance_error_names_the_layers():
    s = make_stack()
    with pytest.raises(InputError) as ei:
        s.layer(0.05)
    assert str(ei.value) == TOL_MSG
    for h in (0.0111, -0.2, 0.17, math.nan, "high"):
        with pytest.raises(InputError, match="target height"):
            s.layer(h)  # never a silent nearest layer


@pytest.mark.parametrize("layers, match", [
    ((), "non-empty"),
    ("abc", "non-empty"),
    ((make_map(), "map"), "layer 1 is a str"),
    ((make_map(target_height=0.1), make_map(target_height=0.0)), "ascending"),
    ((make_map(target_height=0.0), make_map(target_height=0.005)), "more than 0.01 m apart"),
    ((make_map(target_height=0.0), make_map(target_height=0.01)), "more than 0.01 m apart"),
    ((make_map(target_height=math.inf),), "finite"),
    ((make_map(target_height=None),), "finite"),
    ((make_map(), make_map(target_height=0.1, robot_sha256="f" * 64)), "robot_sha256"),
    ((make_map(), make_map(target_height=0.1, robot="other")), "robot"),
    ((make_map(), make_map(target_height=0.1, nq=5)), "joint_names"),
    ((make_map(), make_map(target_height=0.1, collision_checked=False)), "collision_checked"),
])
def test_stack_validation_errors(layers, match):
    with pytest.raises(InputError, match=match) as ei:
        MapStack(layers)
    assert "\n" not in str(ei.value)


# ------------------------------------------------------------------------ the file


def test_one_layer_round_trip_keeps_the_schema_2_layout(tmp_path):
    m = make_map(target_height=0.12)
    p = save_map(m, tmp_path / "one.h5")
    with h5py.File(p, "r") as f:
        assert f.attrs["schema_version"] == SCHEMA_VERSION == 3
        assert f.attrs["target_height"] == 0.12
        assert f["/target_heights"][()].tolist() == [0.12]
        assert "manipulation" in f and "observation" in f and "height_0" not in f
    back = load_map(p)
    assert_maps_equal(back, m)
    assert_maps_equal(load_map(p, height=0.125), m)  # within the tolerance
    with pytest.raises(InputError, match=r"target height 0\.2 m is not within 0\.01 m of a "
                                         r"layer of this map: 0\.12 m") as ei:
        load_map(p, height=0.2)
    assert str(p) in str(ei.value)
    st = load_stack(p)
    assert st.heights == (0.12,)
    assert_maps_equal(st.layers[0], m)
    # a one-layer stack is a one-layer file, byte for byte the same content
    p2 = save_map(MapStack((m,)), tmp_path / "one_stack.h5")
    assert_maps_equal(load_map(p2), m)


def test_three_layer_round_trip(stack_file):
    s, p = stack_file
    with h5py.File(p, "r") as f:
        assert f["/target_heights"][()].tolist() == list(HEIGHTS)
        assert "manipulation" not in f and "observation" not in f
        assert json.loads(f["/build"].attrs["stats_json"]) == {}
        for k, h in enumerate(HEIGHTS):
            g = f[f"/height_{k}"]
            assert g.attrs["target_height"] == h
            assert g["manipulation/q"].shape == (12, 9, 6)
            assert g["observation/feasible"].dtype == np.uint8
            assert g["manipulation/x"].fletcher32
            assert "config_json" not in g.attrs  # the same config as the root's
        assert "robot" in f and "joint_names" in f  # once, at the root
    back = load_stack(p)
    assert back.heights == HEIGHTS
    for a, b in zip(back.layers, s.layers, strict=True):
        assert_maps_equal(a, b)  # arrays bitwise, every field
    for h, lay in zip(HEIGHTS, s.layers, strict=True):
        assert_maps_equal(load_map(p, height=h), lay)
    assert_maps_equal(load_map(p, height=0.004), s.layers[1])


def test_layers_keep_their_own_config_and_stats(tmp_path):
    a = make_map(seed=1, target_height=0.0, extra={"seconds": 1.0})
    b = make_map(seed=2, target_height=0.2, extra={"seconds": 2.0},
                 config={"grid": {"resolution": 0.05}, "target_height": 0.2},
                 created_utc="2025-01-01T00:00:00+00:00", reachmap_version="9.9")
    p = save_map(MapStack((a, b)), tmp_path / "s.h5")
    with h5py.File(p, "r") as f:
        assert "config_json" in f["/height_1"].attrs
        assert json.loads(f.attrs["config_json"]) == a.config
    back = load_stack(p)
    assert_maps_equal(back.layers[0], a)
    assert_maps_equal(back.layers[1], b)


def test_several_layers_need_a_height(stack_file):
    _, p = stack_file
    with pytest.raises(InputError) as ei:
        load_map(p)
    msg = str(ei.value)
    assert str(p) in msg and "3 target-height layers (-0.10, 0.00, 0.15 m)" in msg
    assert "height" in msg and "\n" not in msg
    with pytest.raises(InputError) as ei:
        load_map(p, height=0.05)
    assert str(ei.value) == f"{p}: {TOL_MSG}"


def test_one_layer_is_read_alone(stack_file):
    """load_map(height=h) reads (and checks) the root and that layer only."""
    s, p = stack_file
    flip_chunk(p, "/height_2/observation/q")
    assert_maps_equal(load_map(p, height=0.0), s.layers[1])
    with pytest.raises(MapFormatError, match=r"/height_2/observation/q"):
        load_map(p, height=0.15)
    with pytest.raises(MapFormatError, match=r"/height_2/observation/q"):
        load_stack(p)


def test_witness_modes_per_layer(stack_file):
    s, p = stack_file
    lazy = load_map(p, height=0.15, witnesses="lazy")
    o = s.layers[2].observation
    k, i, j = (int(v) for v in np.argwhere(o.feasible)[0])
    assert np.array_equal(lazy.observation.q[k, i, j], o.q[k, i, j])
    assert np.array_equal(np.asarray(lazy.manipulation.q), s.layers[2].manipulation.q,
                          equal_nan=True)
    assert "/height_2/observation/q" in repr(lazy.observation.q)
    light = load_stack(p, witnesses=False)
    assert light.layers[0].manipulation.q.shape == (12, 9, 0)
    assert np.array_equal(light.layers[0].observation.feasible, s.layers[0].observation.feasible)


def test_layer_integrity_checks(stack_file):
    s, p = stack_file
    with h5py.File(p, "r+") as f:  # an edited layer statistics string, digest not updated
        f["/height_1/build"].attrs["stats_json"] = json.dumps({"seconds": 0})
    with pytest.raises(MapFormatError, match=r"/height_1 attrs_sha256"):
        load_map(p, height=0.0)
    assert_maps_equal(load_map(p, height=0.15), s.layers[2])
    save_map(s, p)
    with h5py.File(p, "r+") as f:  # a layer whose height disagrees with the height axis
        f["/height_2"].attrs["target_height"] = np.float64(0.2)
    with pytest.raises(MapFormatError, match=r"/height_2 target_height"):
        load_map(p, height=0.15)
    save_map(s, p)
    with h5py.File(p, "r+") as f:  # heights not ascending (fletcher32 and sha256 redone)
        del f["/target_heights"]
        a = np.array([0.0, -0.1, 0.15])
        d = f.create_dataset("/target_heights", data=a, chunks=(3,), fletcher32=True)
        d.attrs["sha256"] = mapio.array_sha256(a)
    with pytest.raises(MapFormatError, match=r"/target_heights.*ascending"):
        load_stack(p)
    save_map(s, p)
    with h5py.File(p, "r+") as f:
        del f["/height_1/manipulation/moving"]
    with pytest.raises(MapFormatError, match=r"/height_1/manipulation/moving: missing"):
        load_map(p, height=0.0)
    save_map(s, p)
    flip_chunk(p, "/target_heights")
    with pytest.raises(MapFormatError, match=r"/target_heights"):
        load_map(p, height=0.0)


def test_one_layer_height_attribute_checked(tmp_path):
    p = save_map(make_map(target_height=0.1), tmp_path / "m.h5")
    with h5py.File(p, "r+") as f:
        f.attrs["target_height"] = np.float64(0.0)
    with pytest.raises(MapFormatError, match=r"target_height: root attribute"):
        load_map(p)
    with h5py.File(p, "r+") as f:
        del f.attrs["target_height"]
    with pytest.raises(MapFormatError, match=r"target_height: missing root attribute"):
        load_map(p)


def test_save_refuses_bad_heights(tmp_path):
    with pytest.raises(MapFormatError, match="target_height"):
        save_map(make_map(target_height=math.nan), tmp_path / "m.h5")
    with pytest.raises(MapFormatError, match="ReachMap or a MapStack"):
        save_map([make_map()], tmp_path / "m.h5")
    m1 = make_map(target_height=0.1)
    m1 = dataclasses.replace(m1, manipulation=dataclasses.replace(
        m1.manipulation, quality=np.ones_like(m1.manipulation.quality)))
    bad = MapStack((make_map(), m1))
    with pytest.raises(MapFormatError, match=r"/height_1/manipulation/quality: not NaN"):
        save_map(bad, tmp_path / "m.h5")
    assert not (tmp_path / "m.h5").exists()


def _as_schema_2(p) -> None:
    """Make a schema-3 one-layer file the schema-2 file today's writer wrote before target
    heights (no height axis, schema_version 2, digest recomputed)."""
    with h5py.File(p, "r+") as f:
        del f["/target_heights"]
        del f.attrs["target_height"]
    set_attr(p, "schema_version", 2)


def test_schema_2_file_loads_as_one_layer_at_ground(tmp_path):
    m = make_map()
    p = save_map(m, tmp_path / "old.h5")
    _as_schema_2(p)
    back = load_map(p)
    assert back.schema_version == 2 and back.target_height == 0.0
    assert_maps_equal(dataclasses.replace(back, schema_version=SCHEMA_VERSION), m)
    assert_maps_equal(load_map(p, height=0.0), back)
    with pytest.raises(InputError, match=r"target height 0\.1 m .* this map: 0\.00 m"):
        load_map(p, height=0.1)
    st = load_stack(p)
    assert st.heights == (0.0,) and st.layers[0].schema_version == 2
    h = read_header(p)
    assert h["schema_supported"] and h["target_heights"] == [0.0]
    assert len(h["layers"]) == 1 and h["layers"][0]["group"] == "/"


def test_schema_1_file_loads_at_ground(tmp_path):
    m = make_map()
    p = save_map(m, tmp_path / "old.h5")
    _as_schema_2(p)
    with h5py.File(p, "r+") as f:
        del f["/manipulation/moving"], f["/observation/moving"]
    set_attr(p, "schema_version", 1)
    st = load_stack(p)
    assert st.heights == (0.0,) and st.layers[0].schema_version == 1
    assert st.layers[0].moving_joints("manipulation") == m.joint_names


def test_read_header_lists_layers(stack_file):
    s, p = stack_file
    h = read_header(p)
    assert h["target_heights"] == list(HEIGHTS)
    assert [ly["target_height"] for ly in h["layers"]] == list(HEIGHTS)
    assert [ly["group"] for ly in h["layers"]] == ["/height_0", "/height_1", "/height_2"]
    assert h["layers"][2]["observation"]["r"] == s.layers[2].observation.r.tolist()
    assert h["layers"][1]["build"] == s.layers[1].extra
    assert h["manipulation"] == h["layers"][0]["manipulation"]
    assert h["attrs_intact"] is True


def test_height_errors_are_reachmap_errors(stack_file):
    _, p = stack_file
    for kw in ({}, {"height": 1.0}, {"height": "x"}):
        with pytest.raises(ReachmapError):
            load_map(p, **kw)


def test_tolerance_constant():
    assert HEIGHT_TOL == 0.01


def test_doc_snippet_reads_a_layer(stack_file, capsys):
    import re
    from pathlib import Path

    _, p = stack_file
    doc = (Path(__file__).resolve().parents[1] / "docs" / "map-format.md").read_text()
    code = re.search(r"```python\n(.*?)```", doc, re.S).group(1)
    assert "h = 0.0  #" in code
    code = code.replace('"maps/robot.h5"', repr(str(p))).replace("h = 0.0  #", "h = 0.15  #")
    exec(compile(code, "map-format.md", "exec"), {})  # our own documentation snippet
    assert "reachable:" in capsys.readouterr().out
    with pytest.raises(AssertionError, match="no layer at 0.05"):
        exec(compile(code.replace("h = 0.15  #", "h = 0.05  #"), "map-format.md", "exec"), {})


# ------------------------------------------------------------------------- the CLI


def synthetic_stack(heights=HEIGHTS) -> MapStack:
    """Synthetic maps (NOT a robot) at three heights: R_m and R_o shrink with the height."""
    from reachmap.io.hdf5 import robot_sha256
    from reachmap.planning.synthetic import synthetic_reach_map

    layers = []
    for h in heights:
        m = synthetic_reach_map(0.04, radii=np.array([0.2, 0.25, 0.3]),
                                rm=(0.25, 0.60 - 0.5 * h), ro_at_r_min=(0.40, 0.85 - h))
        layers.append(dataclasses.replace(m, robot_sha256=robot_sha256("", ""),
                                          target_height=h))
    return MapStack(tuple(layers))


@pytest.fixture(scope="module")
def synth_file(tmp_path_factory):
    s = synthetic_stack()
    p = tmp_path_factory.mktemp("heights") / "synth.h5"
    save_map(s, p)
    return s, p


def _run(args, capsys):
    from reachmap.cli._main import main

    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_info_lists_the_layers(synth_file, capsys):
    s, p = synth_file
    code, out, err = _run(["info", str(p)], capsys)
    assert code == 0, err
    assert "3 target-height layers" in out
    for m in s.layers:
        h = m.target_height
        cells_o = ", ".join(str(int(m.observation.feasible[k].sum())) for k in range(3))
        assert f"   {h:5.2f}   {int(m.manipulation.feasible.sum()):7d} (" in out
        assert cells_o in out
        assert f"layer h = {h:.2f} m:" in out
    code, out, err = _run(["info", str(p), "--json"], capsys)
    d = json.loads(out)
    assert d["target_heights"] == list(HEIGHTS)
    assert [ly["target_height"] for ly in d["layers"]] == list(HEIGHTS)
    assert d["layers_cells"][2]["cells_m"] == int(s.layers[2].manipulation.feasible.sum())


def test_info_of_a_one_layer_map_is_unchanged_at_ground(tmp_path, capsys):
    p = save_map(synthetic_stack((0.0,)).layers[0], tmp_path / "one.h5")
    code, out, _ = _run(["info", str(p)], capsys)
    assert code == 0 and "layers" not in out and "(body ground frame B)" in out
    p = save_map(synthetic_stack((0.2,)).layers[0], tmp_path / "raised.h5")
    code, out, _ = _run(["info", str(p)], capsys)
    assert code == 0 and "on the target plane, +0.20 m from the ground" in out


@pytest.mark.parametrize("cmd", [
    ["prob", "--body", "-0.6,0,0", "--troi", "0,0,0.25"],
    ["plan", "--start", "-1.5,0,0", "--troi", "0,0,0.25", "--end", "1.5,0,0"],
    ["classify", "--r", "0.25"],
])
def test_unmatched_height_exits_2_naming_the_layers(synth_file, capsys, cmd):
    _, p = synth_file
    args = ([cmd[0], str(p), *cmd[1:]] if cmd[0] == "classify"
            else [cmd[0], "--map", str(p), *cmd[1:]])
    code, out, err = _run([*args, "--height", "0.05"], capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("reachmap: error:")
    assert TOL_MSG in err


def test_troi_height_field_and_option(synth_file, capsys):
    s, p = synth_file
    base = ["prob", "--map", str(p), "--body", "-0.88,0,0", "--json"]
    ps = {}
    for h in HEIGHTS:
        code, out, err = _run([*base, "--troi", f"0,0,0.25,{h}"], capsys)
        assert code == 0, err
        d = json.loads(out)
        assert d["troi"]["h"] == h and d["regions"]["target_height"] == h
        ps[h] = d["p"]
        code, out2, _ = _run([*base, "--troi", "0,0,0.25", "--height", str(h)], capsys)
        assert json.loads(out2)["p"] == d["p"]  # the 4th field and --height agree
    assert len(set(ps.values())) == 3  # three layers, three answers
    code, _, err = _run([*base, "--troi", "0,0,0.25,0.05"], capsys)
    assert code == 2 and TOL_MSG in err
    code, _, err = _run([*base, "--troi", "0,0,0.25,0.15,1"], capsys)
    assert code == 2 and "x,y,r" in err


def test_plan_sequence_on_the_layers_of_each_troi(synth_file, capsys, tmp_path):
    from reachmap.planning import MapRegions, make_planner, plan_layers

    s, p = synth_file
    field = tmp_path / "field.csv"
    field.write_text("x,y,r,h\n2,0.5,0.25,0.15\n3.5,0,0.25\n")
    code, out, err = _run(["plan", "--map", str(p), "--start", "-1.5,0,0",
                           "--troi", "0,0,0.25,-0.1", "--field", str(field), "--height", "0",
                           "--end", "5,0,0", "--json"], capsys)
    assert code == 0, err
    got = json.loads(out)["plans"]
    assert [d["troi"]["h"] for d in got] == [-0.1, 0.15, 0.0]
    planners = [make_planner("c", MapRegions(s.layer(h))) for h in (-0.1, 0.15, 0.0)]
    want = plan_layers(planners, np.array([-1.5, 0, 0]),
                       np.array([[0, 0, 0.25], [2, 0.5, 0.25], [3.5, 0, 0.25]]),
                       np.array([5.0, 0, 0]))
    for d, w in zip(got, want, strict=True):
        assert d["key_states"]["k1"] == pytest.approx(w.to_json_dict()["key_states"]["k1"])
        assert d["p"] == pytest.approx(w.p)
    code, out, _ = _run(["plan", "--map", str(p), "--start", "-1.5,0,0",
                         "--troi", "0,0,0.25,0.15", "--end", "1.5,0,0"], capsys)
    assert code == 0 and "0.15 m above the ground" in out


def test_plan_layers_needs_one_planner_per_troi():
    from reachmap.planning import RingRegions, make_planner, plan_layers

    pl = make_planner("c", RingRegions(0.45, 0.75, 0.25, 0.55))
    with pytest.raises(InputError, match="one planner per TROI"):
        plan_layers([pl], (0, 0, 0), [(1, 0, 0.25), (2, 0, 0.25)], (3, 0, 0))
    a = pl.plan_sequence((0, 0, 0), [(1, 0, 0.25), (2, 0, 0.25)], (3, 0, 0))
    b = plan_layers([pl, pl], (0, 0, 0), [(1, 0, 0.25), (2, 0, 0.25)], (3, 0, 0))
    assert [x.to_json_dict() for x in a] == [x.to_json_dict() for x in b]


def test_plot_regions_draws_areas_against_height(synth_file, capsys, tmp_path, monkeypatch):
    from reachmap.viz import plots

    drawn = []

    def fig4(m, r, **kw):  # Fig. 4 itself is tests/test_plots.py's: here, which layer
        drawn.append(m.target_height)
        return plots._new_figure((2.0, 2.0))

    monkeypatch.setattr(plots, "plot_regions", fig4)
    s, p = synth_file
    out = tmp_path / "reg.png"
    code, text, err = _run(["plot", "regions", "--map", str(p), "--height", "0.15",
                            "--out", str(out)], capsys)
    assert code == 0, err
    assert out.stat().st_size > 0
    assert (tmp_path / "reg_heights.png").stat().st_size > 1000
    assert f"wrote {tmp_path / 'reg_heights.png'}" in text
    assert drawn == [0.15]
    code, _, err = _run(["plot", "regions", "--map", str(p), "--height", "0.05",
                         "--out", str(tmp_path / "x.png")], capsys)
    assert code == 2 and TOL_MSG in err and err.count("\n") == 1
    one = save_map(s.layers[1], tmp_path / "one.h5")
    code, text, err = _run(["plot", "regions", "--map", str(one), "--out",
                            str(tmp_path / "one.png")], capsys)
    assert code == 0 and not (tmp_path / "one_heights.png").exists()
    assert drawn == [0.15, 0.0]


def test_layer_areas_figure_content():
    from reachmap.viz.plots import plot_layer_areas

    s = synthetic_stack()
    fig = plot_layer_areas(s)
    ax_m, ax_o = fig.axes[:2]
    x, y = ax_m.lines[0].get_data()
    assert list(x) == list(HEIGHTS)
    assert list(y) == pytest.approx([m.manipulation.area() for m in s.layers])
    assert len(ax_o.lines) == 3  # one line per radius
    assert list(ax_o.lines[2].get_data()[1]) == pytest.approx(
        [m.observation.area(2) for m in s.layers])
    with pytest.raises(InputError):
        plot_layer_areas(s.layers[0])


def test_simulate_on_a_layer(synth_file, capsys):
    _, p = synth_file
    base = ["simulate", "--regions", "maps", "--map", str(p), "--n", "2", "--workers", "1",
            "--json"]
    code, out, err = _run([*base, "--height", "0.15"], capsys)
    assert code == 0, err
    assert json.loads(out)["params"]["regions"]["target_height"] == 0.15
    code, _, err = _run([*base, "--height", "0.3"], capsys)
    assert code == 2 and "0.3 m is not within 0.01 m" in err


# -------------------------------------------------- the robot at a target height (real)


@pytest.fixture(scope="module")
def tiny_source(tmp_path_factory):
    from tiny_robots import tiny_urdf, write_robot

    from reachmap.model.registry import read_robot

    return read_robot(str(write_robot(tmp_path_factory.mktemp("tiny"), tiny_urdf(legs="fixed"))))


def test_raising_the_target_plane_lowers_the_body_not_the_ground(tiny_source):
    """FK in B_h = FK in B_0 minus h on z (Pinocchio and the compiled chain alike); the
    collision ground slab stays under the feet (z = -h in B_h) and collisions do not
    change; the body boxes move down with B."""
    from reachmap.model.kinematics import fk_batch
    from reachmap.model.registry import load_robot
    from reachmap.model.robot import GROUND

    r0 = load_robot(tiny_source)
    rng = np.random.default_rng(3)
    Q = rng.uniform(r0.chain.lower, r0.chain.upper, size=(40, r0.nq))
    dz = np.zeros((4, 4))
    for h in (0.12, -0.08, 0.4):
        rh = load_robot(tiny_source, target_height=h)
        assert rh.target_height == h and rh.base_height == pytest.approx(r0.base_height - h)
        dz[2, 3] = -h
        for frame in (r0.tool, r0.camera):
            for q in Q[:5]:
                assert np.allclose(rh.frame_pose(q, frame.name), r0.frame_pose(q, frame.name)
                                   + dz, atol=1e-12)
            assert np.allclose(fk_batch(rh.chain, frame, Q), fk_batch(r0.chain, frame, Q) + dz,
                               atol=1e-12)
        g0 = next(o for o in r0.geom.geometryObjects if o.name == GROUND)
        gh = next(o for o in rh.geom.geometryObjects if o.name == GROUND)
        assert np.allclose(gh.placement.homogeneous, g0.placement.homogeneous)  # root frame
        top = (rh.T_B_root() * gh.placement).translation[2] + 0.1  # the slab's top face in B
        assert top == pytest.approx(-h)
        assert np.array_equal(rh.collides(Q), r0.collides(Q))
        assert rh.body_boxes.names == r0.body_boxes.names
        assert np.allclose(rh.body_boxes.T, r0.body_boxes.T + dz, atol=1e-12)


def _empty_map(src, h: float) -> ReachMap:
    """A real robot's map record with no feasible cell (for the re-checker's set-up)."""
    from reachmap.maps import ManipulationMap, ObservationMap
    from reachmap.model.registry import load_robot

    names = load_robot(src).joint_names
    x = np.array([0.0, 0.05, 0.1])
    nq = len(names)
    f = np.zeros((3, 3), dtype=bool)
    nan = np.full((3, 3, nq), np.nan)
    return ReachMap(robot="tiny", robot_sha256=src.sha256, urdf_text=src.urdf_text,
                    toml_text=src.toml_text, config={}, joint_names=tuple(names),
                    manipulation=ManipulationMap(x, x, f, nan, np.full((3, 3), np.nan)),
                    observation=ObservationMap(x, x, np.array([0.1]), f[None], nan[None],
                                               np.full((1, 3, 3), np.nan)),
                    collision_checked=True, target_height=h)


@pytest.mark.parametrize("h", [0.0, 0.15, 0.4, -0.1])
def test_validate_rebuilds_the_robot_at_the_layer_height(tiny_source, h):
    from reachmap.analysis.validate import _Checker, _provenance
    from reachmap.model.registry import load_robot

    m = _empty_map(tiny_source, h)
    ck = _Checker(m)
    rh = load_robot(tiny_source, target_height=h)
    assert ck.robot.target_height == h
    assert np.allclose(ck.T_B_root.homogeneous, rh.T_B_root().homogeneous)
    q = rh.q_reference()
    Tt, Tc = ck.poses(q)
    assert np.allclose(Tt, rh.frame_pose(q, rh.tool.name), atol=1e-12)
    assert np.allclose(Tc, rh.frame_pose(q, rh.camera.name), atol=1e-12)
    # the occluders are the model's body boxes at every height (at 0.4 m the legs are wholly
    # below the target plane but above the ground: they stay), never the ground slab
    assert _provenance(m, ck) == []
    assert len(ck.box_T) == len(rh.body_boxes.names)


@pytest.mark.slow
def test_validate_every_layer_of_a_real_two_height_map(tiny_source, tmp_path, capsys):
    """A real build of the tiny robot at two heights: ``validate`` passes every layer with
    the robot at its height, and fails a layer whose height is mislabelled."""
    from reachmap.builder import BuildConfig, build_maps
    from reachmap.config import GridConfig
    from reachmap.model.registry import load_robot

    cfg = BuildConfig(grid=GridConfig(resolution=0.05, r_min=0.10, r_max=0.10, r_step=0.10),
                      n_samples=3000, seed=1)
    layers = []
    for h in (0.0, 0.1):
        m = build_maps(load_robot(tiny_source, target_height=h), tiny_source.urdf_text,
                       tiny_source.toml_text, tiny_source.sha256, cfg)
        assert m.target_height == h and m.observation.feasible.any()
        layers.append(m)
    p = save_map(MapStack(tuple(layers)), tmp_path / "two.h5")
    args = ["validate", str(p), "--samples", "0", "--distance-samples", "0", "--no-progress"]
    code, out, err = _run(args, capsys)
    assert code == 0, err
    assert "layer h = 0.00 m (1 of 2" in out and "layer h = 0.10 m (2 of 2" in out
    code, out, err = _run([*args, "--json"], capsys)
    d = json.loads(out)
    assert [ly["target_height"] for ly in d["layers"]] == [0.0, 0.1]
    # the h = 0.1 layer's witnesses re-checked as if its targets were on the ground: FAIL
    wrong = dataclasses.replace(layers[1], target_height=0.0)
    q = save_map(wrong, tmp_path / "wrong.h5")
    code, out, err = _run(["validate", str(q), "--samples", "0", "--distance-samples", "0",
                           "--no-progress"], capsys)
    assert code == 1 and "fail" in err


def test_single_byte_flips_in_a_stack_never_silent(tmp_path):
    """Any single flipped byte of a several-layer file either fails load_stack with a
    one-line MapFormatError or changes nothing (the layer groups' attributes included)."""
    s = make_stack((0.0, 0.2), nx=6, ny=5, nr=2, nq=3)
    p = save_map(s, tmp_path / "s.h5")
    data = p.read_bytes()
    bad = tmp_path / "bad.h5"
    rng = np.random.default_rng(2)
    offsets = sorted(set(rng.integers(0, len(data), 150).tolist()) | {0, len(data) - 1})
    failed = 0
    for off in offsets:
        b = bytearray(data)
        b[off] ^= 0xFF
        bad.write_bytes(bytes(b))
        try:
            got = load_stack(bad)
        except MapFormatError as e:
            assert "\n" not in str(e)
            failed += 1
            continue
        assert got.heights == s.heights
        for x, y in zip(got.layers, s.layers, strict=True):
            assert_maps_equal(x, y)  # the byte was unused (padding, free space, units text)
    assert failed > len(offsets) // 4
