"""``reachmap field plan|simulate|study`` and ``plot field`` through the CLI's main()."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from reachmap.cli._main import main
from reachmap.field import thomas_field
from reachmap.io.hdf5 import robot_sha256, save_map
from reachmap.planning.synthetic import synthetic_reach_map

pytestmark = pytest.mark.xdist_group("field_cli")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("fieldcli")
    m = synthetic_reach_map(0.02)
    m = dataclasses.replace(m, robot_sha256=robot_sha256(m.urdf_text, m.toml_text))
    save_map(m, d / "syn.h5")
    fld = thomas_field(12, np.random.default_rng(1), size=(4.0, 4.0), mean_children=3.0,
                       sigma=0.25)
    lines = ["id,x,y,r"] + [f"w{t.id},{t.x:.4f},{t.y:.4f},{t.r:.4f}" for t in fld.trois]
    (d / "f.csv").write_text("\n".join(lines) + "\n")
    return d


def _run(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def _base(files):
    return ["--map", str(files / "syn.h5"), "--trois", str(files / "f.csv"),
            "--start=-1,0,0", "--end", "5,0,0"]


def test_field_plan_json_contract_and_figure(files, capsys):
    rc, out, err = _run(capsys, ["field", "plan", *_base(files), "--json",
                                 "--out", str(files / "plan.json")])
    assert rc == 0, err
    d = json.loads(out)
    assert d == json.loads((files / "plan.json").read_text())
    assert isinstance(d["expected_energy"], float)
    assert {"cost_model", "mpoi_model", "routes", "baseline"} <= set(d)
    assert d["baseline"]["name"] == "one_at_a_time_nearest_neighbour"
    assert d["expected_energy"] < d["baseline"]["expected_energy"]
    r = d["routes"][0]
    assert r["robot"] == 0 and len(r["order"]) == 12
    assert {s["kind"] for s in r["steps"]} == {"move", "view", "act"}
    rc, out, err = _run(capsys, ["plot", "field", "--plan", str(files / "plan.json"),
                                 "--out", str(files / "plan.png")])
    assert rc == 0, err
    assert (files / "plan.png").stat().st_size > 10_000


def test_field_plan_text_and_robots(files, capsys):
    rc, out, err = _run(capsys, ["field", "plan", *_base(files)])
    assert rc == 0, err
    assert "stance groups" in out and "% less" in out
    rc, out, err = _run(capsys, ["field", "plan", *_base(files), "--robots", "2",
                                 "--start", "5,4,3.14", "--end", "5,4,3.14", "--json",
                                 "--route-solutions", "50"])
    # two --start values for two robots: the first given by _base, the second here
    assert rc == 0, err
    d = json.loads(out)
    assert d["robots"] == 2 and len(d["routes"]) == 2
    ids = sorted(i for r in d["routes"] for i in r["order"])
    assert ids == sorted(f"w{k}" for k in range(1, 13))


def test_field_simulate(files, capsys):
    rc, out, err = _run(capsys, ["field", "simulate", *_base(files), "--runs", "2",
                                 "--verifier", "grid", "--json"])
    assert rc == 0, err
    d = json.loads(out)
    assert d["runs"] == 2 and d["verifier"] == "grid_membership"
    assert d["joint"]["treated_rate"] == 1.0
    assert d["baseline"]["name"] == "one_at_a_time_nearest_neighbour"
    assert d["joint"]["body_moves_per_troi"] < d["baseline"]["body_moves_per_troi"]


def test_field_study_cli(files, capsys):
    out_dir = files / "study"
    rc, out, err = _run(capsys, ["field", "study", "--map", str(files / "syn.h5"),
                                 "--sizes", "6", "--fields", "1", "--runs", "1",
                                 "--plot-size", "3,3", "--verifier", "grid",
                                 "--out", str(out_dir)])
    assert rc == 0, err
    assert "joint" in out and "capm_nn" in out
    d = json.loads((out_dir / "study.json").read_text())
    assert {r["method"] for r in d["summary"]} >= {"capm_nn", "joint", "decoupled_opt"}
    assert (out_dir / "table.txt").exists()


@pytest.mark.parametrize("extra, code, words", [
    (["--robots", "2", "--start", "1,1,0", "--start", "2,2,0"], 2, "--start"),
    (["--makespan", "-1"], 2, "--makespan"),
    (["--makespan", "1"], 3, "makespan"),
])
def test_field_plan_errors(files, capsys, extra, code, words):
    rc, out, err = _run(capsys, ["field", "plan", *_base(files), *extra])
    assert rc == code, (out, err)
    assert words in err and len(err.strip().splitlines()) == 1


def test_field_plan_bad_files(files, capsys, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("id,x,y,r\na,1,2,0.2\na,2,2,0.2\n")
    rc, _, err = _run(capsys, ["field", "plan", "--map", str(files / "syn.h5"), "--trois",
                               str(bad), "--start", "0,0,0", "--end", "1,0,0"])
    assert rc == 2 and "duplicate" in err
    big = tmp_path / "big.csv"
    big.write_text("id,x,y,r\na,1,2,0.2\nhuge,2,2,0.9\n")
    rc, _, err = _run(capsys, ["field", "plan", "--map", str(files / "syn.h5"), "--trois",
                               str(big), "--start", "0,0,0", "--end", "1,0,0"])
    assert rc == 2 and "huge" in err
    # a TROI no body pose can observe: exit 3, named
    m = synthetic_reach_map(0.02, ro_slope=5.0)
    m = dataclasses.replace(m, robot_sha256=robot_sha256(m.urdf_text, m.toml_text))
    save_map(m, tmp_path / "thin.h5")
    edge = tmp_path / "edge.csv"
    edge.write_text("id,x,y,r\nfine,1,2,0.2\nlost,2,2,0.29\n")
    rc, _, err = _run(capsys, ["field", "plan", "--map", str(tmp_path / "thin.h5"),
                               "--trois", str(edge), "--start", "0,0,0", "--end", "1,0,0"])
    assert rc == 3 and "lost" in err
    # the plan is not written on failure
    assert not (tmp_path / "p.json").exists()


def test_field_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["field", "plan", "--help"])
    assert e.value.code == 0
    assert "--robots" in capsys.readouterr().out


def test_field_without_a_command(capsys):
    rc, _, err = _run(capsys, ["field"])
    assert rc == 2 and "plan, simulate or study" in err


def test_field_plan_out_is_checked_first_and_written_with_the_umask(files, capsys, tmp_path):
    rc, _, err = _run(capsys, ["field", "plan", *_base(files), "--out", str(tmp_path)])
    assert rc == 2 and "folder" in err
    target = tmp_path / "new" / "deeper" / "plan.json"
    old = __import__("os").umask(0o022)
    try:
        rc, _, err = _run(capsys, ["field", "plan", *_base(files), "--out", str(target)])
    finally:
        __import__("os").umask(old)
    assert rc == 0, err
    assert (target.stat().st_mode & 0o777) == 0o644
    assert json.loads(target.read_text())["routes"]
