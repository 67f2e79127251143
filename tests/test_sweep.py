"""Design sweeps (issue 24, item 3): the sweep file, its designs (ids, ties, the rewritten
TOML, generated URDFs of the built-in robots), a real sweep with a failing design, resume,
the design chart and the command."""

from __future__ import annotations

import csv
import re
import sys
from pathlib import Path

import pytest
from tiny_robots import write_robot

from reachmap.errors import ConfigError, InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib
from reachmap.sweep import (
    load_sweep,
    params_digest,
    parse_sweep,
    read_rows,
    run_sweep,
    set_toml_values,
    summary_table,
)

MINIMAL = """robot = "spot_z1"            # a built-in name or a TOML path
resolution = 0.03            # [m]
r = [0.25]                   # TROI radii of the maps [m]
[grid]                       # every combination is one design
"camera.fx" = [600.0, 924.0, 3000.0]
"camera.fy" = "camera.fx"    # a parameter tied to another
"tool.length" = [0.2, 0.3]
"""


def _toml(d) -> dict:
    return tomllib.loads(d.toml_text)


def _sweep(body: str, robot: str = '"spot_z1"', head: str = "resolution = 0.08\nr = [0.25]\n",
           folder: Path | str = ".") -> object:
    return parse_sweep(f"robot = {robot}\n{head}{body}", folder, "test.toml")


# ------------------------------------------------------------------------ the file


def test_minimal_form_grid_ties_and_ids():
    spec = parse_sweep(MINIMAL, ".", "SWEEP.toml")
    assert spec.parameters == ("camera.fx", "camera.fy", "tool.length")
    assert spec.ties == {"camera.fy": "camera.fx"}
    assert spec.radii == (0.25,) and spec.resolution == 0.03 and spec.heights == (0.0,)
    ds = spec.designs
    assert len(ds) == 6  # 3 x 2; the tie adds no axis
    # the first grid parameter varies slowest
    assert [(d.params["camera.fx"], d.params["tool.length"]) for d in ds] == [
        (600.0, 0.2), (600.0, 0.3), (924.0, 0.2), (924.0, 0.3), (3000.0, 0.2), (3000.0, 0.3)]
    for d in ds:
        assert d.ok, d.error
        assert d.params["camera.fy"] == d.params["camera.fx"]
        cam = _toml(d)["camera"]
        assert cam["fx"] == cam["fy"] == d.params["camera.fx"]
        assert re.fullmatch(rf"{d.index:03d}-[0-9a-f]{{8}}", d.id)
        assert d.id.endswith(params_digest(d.params)) and d.digest == params_digest(d.params)
        assert d.source.sha256 and d.source.toml_text == d.toml_text
    assert len({d.id for d in ds}) == 6 and len({d.source.sha256 for d in ds}) == 6
    # stable: the same file gives the same ids; the digest does not depend on the order
    # of the values, nor on 600 being written as an integer
    again = parse_sweep(MINIMAL.replace("[600.0, 924.0, 3000.0]", "[3000, 924, 600]")
                        .replace('"tool.length"', "tool.length"), ".", "s")
    assert {d.digest for d in again.designs} == {d.digest for d in ds}
    assert [d.id for d in parse_sweep(MINIMAL, ".", "x").designs] == [d.id for d in ds]
    assert again.designs[0].id != ds[0].id  # the index part follows the order
    cfg = spec.build_config()
    assert cfg.grid.resolution == 0.03 and list(cfg.grid.radii) == [0.25]


def test_spot_tool_length_regenerates_the_urdf():
    """spot_z1 has its torch in the generated URDF (tool_frame = torch_tip), not a [tool]
    table: tool.length regenerates the URDF through urdfgen; at the shipped 0.30 m the
    URDF is the shipped file, byte for byte."""
    from reachmap.model.registry import read_robot
    from reachmap.model.urdfgen import SpotSpec, TorchSpec, spot_z1_urdf

    spec = _sweep('[grid]\n"tool.length" = [0.2, 0.3]\n"tool.radius" = [0.02]\n')
    short, default = spec.designs
    assert short.urdf_text == spot_z1_urdf(SpotSpec(), TorchSpec(length=0.2, radius=0.02))
    assert 'name="torch_tip_joint"' in short.urdf_text
    assert '<origin xyz="0.2 0 0"' in short.urdf_text
    assert short.source.urdf_text == short.urdf_text
    assert _toml(short)["tool_frame"] == "torch_tip"  # the TOML keeps its tool frame
    # the TOML is unchanged but for the header comment naming the design
    base = read_robot("spot_z1")
    assert short.toml_text.splitlines()[1:] == base.toml_text.splitlines()
    assert short.toml_text.startswith("# reachmap sweep design: tool.length = 0.2, ")
    spec = _sweep('[grid]\n"tool.length" = [0.3]\n')
    assert spec.designs[0].urdf_text == base.urdf_text
    # a TOML key alone does not regenerate
    assert _sweep('[grid]\n"camera.fx" = [700]\n').designs[0].urdf_text is None


def test_spot_body_height_moves_the_legs_and_fails_when_they_cannot_reach():
    spec = _sweep('[grid]\nbody_height = [0.45, 0.8]\n"arm_mount_xyz[2]" = [0.12]\n')
    ok, bad = spec.designs
    assert ok.ok and _toml(ok)["body_height"] == 0.45
    assert "crouched to body_height 0.45 m" in ok.urdf_text
    assert '<origin xyz="0.292 0 0.12"' in ok.urdf_text  # the Z1 base, arm_mount_xyz[2]
    assert ok.params == {"body_height": 0.45, "arm_mount_xyz[2]": 0.12}
    assert not bad.ok and bad.source is None and "legs cannot reach the ground" in bad.error


def test_robot_toml_with_a_tool_mount(tmp_path):
    """A robot TOML path (relative to the sweep file) with a [tool] mount: tool.length is
    its TOML key; list values (tool.xyz) take a list per design or one component."""
    write_robot(tmp_path / "robot")
    (tmp_path / "sweep.toml").write_text(
        'robot = "robot/tiny.toml"\nresolution = 0.05\nr = [0.2, 0.25, 0.3]\n'
        'target_heights = [0.0, 0.1]\nseed = 3\nsamples = 5000\n'
        '[grid]\n"tool.length" = [0.15, 0.25]\n"tool.xyz" = [[0.03, 0.0, 0.0], [0.05, 0.0, 0.0]]\n'
        '"task.min_clearance" = [0.01]\n')
    spec = load_sweep(tmp_path / "sweep.toml")
    assert len(spec.designs) == 4 and spec.heights == (0.0, 0.1)
    assert spec.radii == (0.2, 0.25, 0.3)
    cfg = spec.build_config()
    assert (cfg.seed, cfg.n_samples, cfg.grid.r_step) == (3, 5000, 0.05)
    d = spec.designs[3]
    assert d.ok, d.error
    t = _toml(d)
    assert t["tool"]["length"] == 0.25 and t["tool"]["xyz"] == [0.05, 0.0, 0.0]
    assert t["task"]["min_clearance"] == 0.01  # a key the TOML did not have, added
    assert d.urdf_text is None  # the robot's own URDF file
    assert 'name="tool_tip"' in d.source.urdf_text  # the mount added, resolved
    assert d.source.config.tool_frame == "tool_tip"
    # one component of a list
    (tmp_path / "s2.toml").write_text('robot = "robot/tiny.toml"\nresolution = 0.05\n'
                                      'r = [0.25]\n[grid]\n"tool.xyz[2]" = [0.0, 0.02]\n')
    d2 = load_sweep(tmp_path / "s2.toml").designs[1]
    assert _toml(d2)["tool"]["xyz"] == [0.03, 0.0, 0.02]
    # a mount parent that does not exist: a failed design, the others go on
    (tmp_path / "s3.toml").write_text('robot = "robot/tiny.toml"\nresolution = 0.05\n'
                                      'r = [0.25]\n[[design]]\n"tool.parent" = "flange"\n'
                                      '[[design]]\n"tool.parent" = "wrist"\n')
    a, b = load_sweep(tmp_path / "s3.toml").designs
    assert a.ok and not b.ok and "'wrist'" in b.error


def test_list_form_of_designs():
    # unquoted dotted keys (TOML tables) mean the same parameters
    spec = _sweep('[[design]]\ncamera.fx = 700.0\n"camera.fy" = "camera.fx"\n'
                  '[[design]]\ntask.delta = 0.3\n')
    a, b = spec.designs
    assert spec.parameters == ("camera.fx", "camera.fy", "task.delta")
    assert a.params == {"camera.fx": 700.0, "camera.fy": 700.0, "task.delta": 0.25}
    assert b.params == {"camera.fx": 924.0, "camera.fy": 924.0, "task.delta": 0.3}
    assert _toml(b)["task"]["delta"] == 0.3 and _toml(a)["camera"]["fy"] == 700.0


@pytest.mark.parametrize(("body", "needle"), [
    ('colour = 1\n[grid]\n"camera.fx" = [1.0]\n', r"unknown key\(s\) colour; valid: robot, "),
    ('[grid]\n"camera.fz" = [1.0]\n',
     r"parameter 'camera.fz' does not exist in the robot; valid: .*'camera.fx'.*'tool.length'"),
    ('[grid]\n"arm_mount_xyz" = [0.3, 0.0, 0.1]\n', r"list of lists .*arm_mount_xyz\[i\]"),
    ('[grid]\n"arm_mount_xyz[3]" = [0.1]\n', r"has 3 components"),
    ('[grid]\n"camera.fx" = []\n', r"has no values"),
    ('[grid]\n"camera.fx" = "camera.fy"\n"camera.fy" = "camera.fx"\n', r"cycle"),
    ('[grid]\n"camera.fx" = "fast"\n', r"a string ties a parameter to another"),
    ('[grid]\n"task.delta" = [0.5, 2.0]\n',
     r"design 001-[0-9a-f]{8} \(task.delta = 2\): robot.task: parameter 'delta' = 2.0 is out"),
    ('[grid]\n"camera.fx" = [1.0, 1]\n', r"designs 0 and 1 have the same parameters"),
    ("", r"either a \[grid\] table .* got neither"),
    ('[grid]\n"camera.fx" = [1.0]\n[[design]]\n"camera.fx" = 2.0\n', r"not both"),
])
def test_sweep_file_errors_are_one_line_config_errors(body, needle):
    with pytest.raises(ConfigError, match=needle) as ei:
        _sweep(body)
    assert "\n" not in str(ei.value)


@pytest.mark.parametrize(("head", "needle"), [
    ("resolution = 0.08\nr = [0.2, 0.25, 0.35]\n", r"evenly spaced"),
    ("resolution = 0.08\nr = [0.3, 0.25]\n", r"ascending radii"),
    ("resolution = 0.08\n", r"missing key 'r'"),
    ("resolution = 0.9\nr = [0.25]\n", r"test.toml: grid: resolution = 0.9 m is out of range"),
    ("resolution = 0.08\nr = [0.25]\ntarget_heights = [0.0, 0.005]\n", r"closer than"),
    ("resolution = 0.08\nr = [0.25]\nsamples = 0\n", r"samples must be an integer >= 1"),
])
def test_sweep_settings_errors(head, needle):
    with pytest.raises(ConfigError, match=needle):
        _sweep('[grid]\n"camera.fx" = [900.0]\n', head=head)


def test_generated_parameters_depend_on_the_robot():
    with pytest.raises(ConfigError, match=r"'arm_mount_xyz' does not exist.*'tool.length'"):
        _sweep('[grid]\n"arm_mount_xyz[2]" = [0.1]\n', robot='"b1_z1"')
    spec = _sweep('[grid]\n"tool.length" = [0.25]\n', robot='"b1_z1"')
    assert "torch of length 0.25 m" in spec.designs[0].urdf_text
    with pytest.raises(ConfigError, match=r"robot 'spot': valid: 'b1_z1', 'spot_z1' or a"):
        _sweep('[grid]\n"tool.length" = [0.25]\n', robot='"spot"')


def test_toml_rewriting_keeps_comments_and_adds_missing_keys():
    text = ('# head\nname = "r"  # the name\nbody_height = 0.4\n\n[camera]\nfx = 600.0  # px\n'
            'model = "a # not a comment"\n\n[task]\ndelta = 0.1\n')
    new = set_toml_values(text, {"camera.fx": 700.0, "body_height": 0.5, "task.xi": 3.0,
                                 "arm_mount": "base", "stow_joints.j1": 0.2,
                                 "camera.model": "b"}, header="design X")
    d = tomllib.loads(new)
    assert d["camera"] == {"fx": 700.0, "model": "b"}
    assert d["body_height"] == 0.5 and d["arm_mount"] == "base"
    assert d["task"] == {"delta": 0.1, "xi": 3.0} and d["stow_joints"] == {"j1": 0.2}
    assert "fx = 700.0  # px" in new and 'name = "r"  # the name' in new
    assert new.startswith("# design X\n# head\n")
    # a value spanning lines cannot be replaced line by line: written anew, still right
    multi = 'name = "r"\ntool_axis = [\n  1.0,\n  0.0,\n  0.0,\n]\n'
    d2 = tomllib.loads(set_toml_values(multi, {"tool_axis": [0.0, 1.0, 0.0]}))
    assert d2 == {"name": "r", "tool_axis": [0.0, 1.0, 0.0]}
    with pytest.raises(ConfigError, match="not valid TOML"):
        set_toml_values("x = [", {"x": 1})


def test_designs_that_cannot_be_made_are_error_rows_without_a_build(tmp_path, monkeypatch):
    import reachmap.builder.jobs as jobs

    calls = []
    monkeypatch.setattr(jobs, "run_jobs", lambda *a, **k: calls.append(a) or [])
    spec = _sweep('[grid]\nbody_height = [0.8, 0.9]\n')
    rows = run_sweep(spec, tmp_path / "out", progress=False)
    assert calls == []
    assert [r["status"] for r in rows] == ["error", "error"]
    assert all("legs cannot reach" in r["error"] for r in rows)
    back = read_rows(tmp_path / "out")
    assert [(r["id"], r["status"], r["error"]) for r in back] == [
        (r["id"], r["status"], r["error"]) for r in rows]
    assert (tmp_path / "out" / "sweep.toml").read_text() == spec.text
    assert not list((tmp_path / "out" / "maps").iterdir())
    table = summary_table(rows, spec)
    assert "error: " in table and "body_height" in table


def _fake_builds(monkeypatch, built: list[str], fail: tuple[str, ...] = ()) -> None:
    """run_jobs writes a stand-in file per job (a failing one for parameters in ``fail``)
    and the summary of a file is fixed: resume logic without builds."""
    import reachmap.builder.jobs as jobs
    import reachmap.sweep._run as run

    def fake(js, paths, *, on_done=None, overwrite=False, **kw):
        outs = []
        for j, p in zip(js, paths, strict=True):
            skipped = p.exists() and not overwrite
            err = next((f for f in fail if f in j.toml_text), None)
            if not skipped and err is None:
                built.append(j.name)
                p.write_text("stand-in map")
            o = jobs.JobOutcome(j.name, p, None if err is None else f"bad {err}",
                                0.0 if skipped else 1.5, skipped)
            outs.append(o)
            if on_done is not None:
                on_done(o)
        return outs

    monkeypatch.setattr(jobs, "run_jobs", fake)
    monkeypatch.setattr(run, "summarize_map", lambda path, spec: {
        "area_m": 1.0, "area_o_r0.25": 2.0, "overlap_r0.25": 0.5, "overlap_frac_r0.25": 0.5,
        "type_r0.25": "II"})


def test_resume_skips_finished_designs_renumbers_and_rebuilds_stale(tmp_path, monkeypatch):
    built: list[str] = []
    _fake_builds(monkeypatch, built, fail=("fx = 800.0",))
    out = tmp_path / "out"
    grid = '[grid]\n"camera.fx" = [{}]\n'
    spec = _sweep(grid.format("700.0, 800.0, 900.0"))
    rows = run_sweep(spec, out, progress=False)
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]
    assert rows[1]["error"] == "bad fx = 800.0" and not (out / rows[1]["map"]).exists()
    assert built == [spec.designs[0].id, spec.designs[2].id]
    assert rows[0]["seconds"] == 1.5 and rows[0]["type_r0.25"] == "II"
    # a value added in front: the designs are renumbered, their maps renamed, not rebuilt;
    # the failed one is tried again
    built.clear()
    spec2 = _sweep(grid.format("600.0, 700.0, 800.0, 900.0"))
    rows2 = run_sweep(spec2, out, progress=False)
    assert built == [spec2.designs[0].id]
    assert [r["status"] for r in rows2] == ["ok", "ok", "error", "ok"]
    assert [r["id"][4:] for r in rows2[1:]] == [r["id"][4:] for r in rows]
    assert {p.name for p in (out / "maps").iterdir()} == {
        f"{d.id}.h5" for d in spec2.designs if d.params["camera.fx"] != 800.0}
    assert rows2[1]["seconds"] == 1.5  # carried over from the first run
    # a map file without an ok row (a sweep killed after the file was written) whose
    # header does not match the design (here: no map at all) is built again
    (out / "designs.csv").unlink()
    built.clear()
    run_sweep(spec2, out, progress=False)
    assert built == [d.id for d in spec2.designs if d.params["camera.fx"] != 800.0]
    # other build settings (resolution): every design built again
    built.clear()
    spec3 = _sweep(grid.format("600.0, 700.0"), head="resolution = 0.1\nr = [0.25]\n")
    run_sweep(spec3, out, progress=False)
    assert built == [d.id for d in spec3.designs]
    assert [r["id"] for r in read_rows(out)] == [d.id for d in spec3.designs]


def test_sweep_command_errors_exit_2(tmp_path, capsys, monkeypatch):
    from reachmap.cli import _main

    if "sweep" not in _main.COMMAND_MODULES:  # until the lead registers it
        monkeypatch.setattr(_main, "COMMAND_MODULES", (*_main.COMMAND_MODULES, "sweep"))
    p = tmp_path / "s.toml"
    p.write_text('robot = "spot_z1"\nresolution = 0.08\nr = [0.25]\n[grid]\n"camera.fz" = [1]\n')
    assert _main.main(["sweep", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'camera.fz' does not exist" in err
    assert _main.main(["sweep", str(tmp_path / "none.toml"), "--out", str(tmp_path)]) == 2
    assert "cannot read sweep file" in capsys.readouterr().err
    # designs that fail are rows (exit 1: a script sees it), not an error (nothing is built)
    p.write_text('robot = "spot_z1"\nresolution = 0.08\nr = [0.25]\n[grid]\n'
                 'body_height = [0.8]\n')
    assert _main.main(["sweep", str(p), "--out", str(tmp_path / "o"), "--no-progress"]) == 1
    text = capsys.readouterr().out
    assert "1 designs of spot_z1 over body_height" in text
    assert re.search(r"000-[0-9a-f]{8}  0\.8 .*error: .*legs cannot reach", text)
    assert "0 of 1 designs ok, 1 failed" in text


def test_plot_sweep_errors(tmp_path):
    from reachmap.viz.sweep import plot_sweep

    with pytest.raises(InputError, match="designs.csv not found"):
        plot_sweep(tmp_path, "a", "b")


# ------------------------------------------------------------------ a real sweep


@pytest.mark.slow
def test_real_sweep_with_a_failing_design_resumes_and_plots(tmp_path, monkeypatch):
    """Three designs of spot_z1 at 8 cm, one radius, serially: two build, one fails in its
    build (a tool frame the URDF does not have); a second run skips the finished designs,
    builds only the failed one again and adds the study columns; the chart is drawn."""
    import reachmap.builder.jobs as jobs
    from reachmap.io.hdf5 import read_header
    from reachmap.viz.sweep import plot_sweep

    (tmp_path / "sweep.toml").write_text(
        'robot = "spot_z1"\nresolution = 0.08\nr = [0.25]\nsamples = 20000\n'
        '[[design]]\n"camera.fx" = 924.0\n'
        '[[design]]\n"camera.fx" = 3000.0\n"camera.fy" = "camera.fx"\n'
        '[[design]]\ntool_frame = "no_such_frame"\n')
    spec = load_sweep(tmp_path / "sweep.toml")
    out = tmp_path / "out"
    seen = []
    rows = run_sweep(spec, out, progress=False, on_row=lambda r: seen.append(r["id"]))
    assert [r["status"] for r in rows] == ["ok", "ok", "error"]
    assert seen == [d.id for d in spec.designs]
    good, tele, bad = rows
    assert "'no_such_frame' does not exist" in bad["error"]
    assert not (out / bad["map"]).exists()
    for r, d in zip((good, tele), spec.designs, strict=False):
        h = read_header(out / r["map"])
        assert h["robot_sha256"] == d.source.sha256 == r["robot_sha256"]
        assert r["area_m"] > 0 and r["area_o_r0.25"] > 0 and r["seconds"] > 0
        assert 0 <= r["overlap_r0.25"] <= min(r["area_m"], r["area_o_r0.25"])
        assert r["type_r0.25"] in ("I", "II", "III", "IV", "nested", "disjoint")
    # the telephoto camera sees the TROI from further away: a larger R_o, less overlap
    assert tele["area_o_r0.25"] > good["area_o_r0.25"]
    assert tele["overlap_frac_r0.25"] < good["overlap_frac_r0.25"]
    assert tele["area_m"] == pytest.approx(good["area_m"])  # the camera does not move the tool
    with open(out / "designs.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [t["status"] for t in table] == ["ok", "ok", "error"]
    assert table[1]["camera.fy"] == "3000" and table[0]["type_r0.25"] == good["type_r0.25"]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["designs.csv", "maps", "sweep.toml"]
        + (["designs.parquet"] if _has_pyarrow() else []))

    submitted = []
    real = jobs.run_jobs

    def spy(js, paths, **kw):
        submitted.extend(j.name for j in js)
        return real(js, paths, **kw)

    monkeypatch.setattr(jobs, "run_jobs", spy)
    again = run_sweep(spec, out, progress=False, study=4)
    assert submitted == [bad["id"]]  # only the failed design is built again
    assert [r["status"] for r in again] == ["ok", "ok", "error"]
    for r0, r1 in zip(rows[:2], again[:2], strict=True):
        for k in ("area_m", "area_o_r0.25", "overlap_r0.25", "type_r0.25", "seconds"):
            assert r1[k] == pytest.approx(r0[k]), k
        assert r1["study_n"] == 4 and 0 <= r1["study_success_c"] <= 100
        assert r1["study_cost_c"] > 0
    fig = plot_sweep(out, "camera.fx", "tool_frame")
    assert fig == out / "sweep_camera.fx_tool_frame.png" and fig.stat().st_size > 10_000
    from argparse import Namespace

    from reachmap.cli.sweep import cmd_plot_sweep

    svg = tmp_path / "chart.svg"
    assert cmd_plot_sweep(Namespace(dir=str(out), x="tool_frame", y="camera.fy",
                                    out=str(svg))) == 0
    assert "error" in svg.read_text() and "Type I" in svg.read_text()
    with pytest.raises(InputError, match=r"--x 'tool.length' is not a parameter of this "
                                         r"sweep; valid: 'camera.fx', 'camera.fy'"):
        plot_sweep(out, "tool.length", "camera.fx")


def _has_pyarrow() -> bool:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True



@pytest.mark.slow
def test_failing_design_on_a_two_worker_cluster(tmp_path):
    """Item 5: a sweep on a two-worker LocalCluster (processes) at 8 cm: the design whose
    build raises on a worker (a tool frame the URDF does not have) is a row with its
    error, the other design's map is written and tabulated as in a serial sweep."""
    from reachmap.builder.distributed import open_client
    from reachmap.io.hdf5 import read_header

    (tmp_path / "sweep.toml").write_text(
        'robot = "spot_z1"\nresolution = 0.08\nr = [0.25]\nsamples = 20000\n'
        '[grid]\ntool_frame = ["no_such_frame", "torch_tip"]\n')
    spec = load_sweep(tmp_path / "sweep.toml")
    out = tmp_path / "out"
    with open_client(workers=2) as client:
        rows = run_sweep(spec, out, client=client, progress=False)
    bad, good = rows
    assert (bad["status"], good["status"]) == ("error", "ok")
    assert "'no_such_frame' does not exist" in bad["error"] and "\n" not in bad["error"]
    assert not (out / bad["map"]).exists()
    assert read_header(out / good["map"])["robot_sha256"] == spec.designs[1].source.sha256
    assert good["area_m"] > 0 and good["type_r0.25"] in ("I", "II", "III", "IV", "nested",
                                                          "disjoint")
    assert [r["status"] for r in read_rows(out)] == ["error", "ok"]
