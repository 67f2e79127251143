"""CLI subcommands plan / prob / simulate: strict parsing, exit codes, JSON contracts."""

from __future__ import annotations

import json
import sys
import types

import pytest

from reachmap.cli import main
from reachmap.errors import MapMismatchError
from reachmap.planning.synthetic import synthetic_reach_map

RINGS = ["--rings", "0.45,0.75,0.25,0.55"]


def run(argv: list[str], capsys: pytest.CaptureFixture) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture()
def fake_mapio(monkeypatch: pytest.MonkeyPatch) -> None:
    """reachmap.io.hdf5 is written elsewhere: stand in a loader returning the synthetic map."""
    mod = types.ModuleType("reachmap.io.hdf5")
    rmap = synthetic_reach_map(0.02)

    def load_map(path: str, height: float | None = None, *,
                 expected_sha256: str | None = None, force: bool = False,
                 witnesses: bool = True):  # noqa: ANN202
        if path == "other-robot.h5":
            raise MapMismatchError("map was built for robot 'x', not 'synthetic'")
        return rmap

    mod.load_map = load_map  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "reachmap.io.hdf5", mod)


def test_prob_json(capsys: pytest.CaptureFixture) -> None:
    code, out, _ = run(["prob", *RINGS, "--body", "-0.5,0,0", "--troi", "0,0,0.25", "--json"],
                       capsys)
    assert code == 0
    d = json.loads(out)
    assert 0 < d["p"] < 1 and d["mpoi_model"]["truncation"] == "troi_disc"


def test_plan_json_single_and_sequence(capsys: pytest.CaptureFixture, tmp_path) -> None:  # noqa: ANN001
    code, out, _ = run(["plan", *RINGS, "--start", "-1.5,0,0", "--troi", "0,0,0.25",
                        "--end", "1.5,0.3,0", "--json"], capsys)
    assert code == 0
    d = json.loads(out)
    assert set(d["key_states"]) >= {"k1", "k2_q", "k3", "k3_q", "kmax"}
    assert set(d["cost_model"]) >= {"gamma", "beta", "metric"}
    field = tmp_path / "field.csv"
    field.write_text("x,y,r\n2,0.5,0.22\n")
    code, out, _ = run(["plan", *RINGS, "--start", "-1.5,0,0", "--troi", "0,0,0.25",
                        "--field", str(field), "--end", "4,0,0", "--json"], capsys)
    assert code == 0
    d = json.loads(out)
    assert len(d["plans"]) == 2
    assert d["plans"][0]["key_states"]["kmax"]["x"] == pytest.approx(1.0)


@pytest.mark.parametrize("bad", ["1,2", "1,2,3,4", "nan,0,0", "0,inf,0", "a,b,c", "1,,2"])
def test_bad_numbers_exit_2_one_line(capsys: pytest.CaptureFixture, bad: str) -> None:
    code, _, err = run(["plan", *RINGS, "--start", bad, "--troi", "0,0,0.25",
                        "--end", "1,0,0"], capsys)
    assert code == 2 and err.count("\n") == 1 and err.startswith("reachmap: error:")


def test_negative_radius_and_radius_outside_map(capsys: pytest.CaptureFixture,
                                                fake_mapio: None) -> None:
    code, _, err = run(["prob", *RINGS, "--body", "0,0,0", "--troi", "0,0,-0.2"], capsys)
    assert code == 2 and "radius" in err
    code, _, err = run(["prob", "--map", "m.h5", "--body", "0,0,0", "--troi", "0,0,0.4"],
                       capsys)
    assert code == 2 and "outside the map's range" in err and err.count("\n") == 1
    code, _, err = run(["prob", "--map", "other-robot.h5", "--body", "0,0,0",
                        "--troi", "0,0,0.25"], capsys)
    assert code == 2 and err.count("\n") == 1


def test_map_plan_and_infeasible_exit_3(capsys: pytest.CaptureFixture, fake_mapio: None,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    code, out, _ = run(["plan", "--map", "m.h5", "--start", "-1.5,0,0", "--troi", "0,0,0.25",
                        "--end", "1.5,0,0", "--json"], capsys)
    assert code == 0 and len(json.loads(out)["key_states"]["k2_q"]) == 6
    import numpy as np

    rmap = sys.modules["reachmap.io.hdf5"].load_map("m.h5")
    o = rmap.observation
    empty = type(rmap)(**{**rmap.__dict__, "observation": type(o)(
        x=o.x, y=o.y, r=o.r, feasible=np.zeros_like(o.feasible), q=o.q, quality=o.quality)})
    monkeypatch.setattr(sys.modules["reachmap.io.hdf5"], "load_map", lambda *a, **k: empty)
    code, _, err = run(["plan", "--map", "m.h5", "--start", "-1.5,0,0", "--troi", "0,0,0.25",
                        "--end", "1.5,0,0"], capsys)
    assert code == 3 and "R_o" in err and err.count("\n") == 1


def test_simulate_json_and_outputs(capsys: pytest.CaptureFixture, tmp_path) -> None:  # noqa: ANN001
    code, out, _ = run(["simulate", "--n", "4", "--seed", "1", "--json", "--out",
                        str(tmp_path)], capsys)
    assert code == 0
    d = json.loads(out)
    assert set(d) >= {"params", "path_lengths", "algorithms", "eta_bc"}
    assert (tmp_path / "study.png").exists() and (tmp_path / "table.txt").exists()
    assert json.loads((tmp_path / "study.json").read_text()) == d
    code, _, err = run(["simulate", "--regions", "maps", "--n", "2"], capsys)
    assert code == 2 and "--map" in err
