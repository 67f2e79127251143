"""The CLI: clean one-line errors with exit code 2, and the read-only commands."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from reachmap.cli._main import main


def _run(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("args, needle", [
    (["build", "--robot", "atlas"], "unknown robot"),
    (["build", "--robot", "/nonexistent/robot.toml"], "cannot read robot file"),
    (["build", "--out", "/proc/forbidden/x.h5"], "output"),
    (["build", "--out", "maps/x.txt"], ".h5"),
])
def test_build_bad_input_exits_2(args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _run(args, capsys)
    assert code == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert not list(tmp_path.rglob("*.h5"))


def test_build_bad_toml_names_the_key(capsys, tmp_path, spot_source):
    toml = spot_source.toml_text.replace("body_height = 0.42", "body_height = -3")
    p = tmp_path / "bad.toml"
    p.write_text(toml)
    (tmp_path / "spot_z1.urdf").write_text(spot_source.urdf_text)
    code, out, err = _run(["build", "--robot", str(p), "--out", str(tmp_path / "m.h5")], capsys)
    assert code == 2 and "body_height" in err and len(err.strip().splitlines()) == 1


def test_build_bad_frame_lists_frames(capsys, tmp_path, spot_source):
    toml = spot_source.toml_text.replace('camera_frame = "camera_optical"',
                                         'camera_frame = "eye"')
    p = tmp_path / "bad.toml"
    p.write_text(toml)
    (tmp_path / "spot_z1.urdf").write_text(spot_source.urdf_text)
    code, out, err = _run(["build", "--robot", str(p), "--out", str(tmp_path / "m.h5")], capsys)
    assert code == 2 and "'eye'" in err and "camera_optical" in err


def test_build_unparsable_urdf(capsys, tmp_path, spot_source):
    p = tmp_path / "r.toml"
    p.write_text(spot_source.toml_text)
    (tmp_path / "spot_z1.urdf").write_text("<robot name='x'><link")
    code, out, err = _run(["build", "--robot", str(p), "--out", str(tmp_path / "m.h5")], capsys)
    assert code == 2 and "URDF" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("value", ["0", "-0.01", "nan", "inf", "abc", ""])
def test_bad_resolution_is_rejected(value, capsys):
    with pytest.raises(SystemExit) as ei:
        main(["build", "--resolution", value])
    assert ei.value.code == 2


def test_info_and_classify(small_map_file, capsys):
    code, out, err = _run(["info", str(small_map_file)], capsys)
    assert code == 0 and "R_m (EPMC) feasible area" in out and "II" in out
    assert "symmetric about the x-z plane of B: yes (joint signs -1 +1 +1 +1 -1 -1; " \
        "mirror pass used)" in out
    assert "collision checking: on (coal, contacts on)" in out
    code, out, err = _run(["info", str(small_map_file), "--json"], capsys)
    s = json.loads(out)
    assert s["robot"] == "spot_z1" and s["area_m"] > 0 and s["collision_contacts"] is True
    code, out, err = _run(["classify", str(small_map_file), "--r", "0.25", "--json"], capsys)
    assert code == 0 and json.loads(out)["type"] == "II"


def test_info_flags_a_map_checked_with_contacts_off(small_map, tmp_path, capsys):
    """A map without ``collision_model.contacts`` (built before the coal contacts fix)."""
    import dataclasses

    from reachmap.io.hdf5 import save_map

    cfg = json.loads(json.dumps(small_map.config))
    del cfg["collision_model"]["contacts"]
    p = save_map(dataclasses.replace(small_map, config=cfg), tmp_path / "old.h5")
    code, out, err = _run(["info", str(p)], capsys)
    assert code == 0 and "contacts off" in out and "reachmap validate" in out
    code, out, err = _run(["info", str(p), "--json"], capsys)
    assert json.loads(out)["collision_contacts"] is False


def test_classify_radius_outside_map(small_map_file, capsys):
    code, out, err = _run(["classify", str(small_map_file), "--r", "0.5"], capsys)
    assert code == 2 and "outside" in err


def test_info_on_garbage_file(tmp_path, capsys):
    p = tmp_path / "junk.h5"
    p.write_bytes(b"not an hdf5 file at all" * 10)
    code, out, err = _run(["info", str(p)], capsys)
    assert code == 2 and str(p) in err and len(err.strip().splitlines()) == 1


@pytest.mark.subprocess
def test_top_level_cli_script_and_help():
    for cmd in ([sys.executable, "cli.py", "--help"], [sys.executable, "-m", "reachmap", "build",
                                                        "--help"]):
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and "usage" in r.stdout


_INTERRUPT = """
import sys
import reachmap.cli._main as c

class Half:  # like a half-built llvmlite object after a Ctrl-C during compilation
    def __del__(self):
        raise AttributeError("'OutputString' object has no attribute '_ptr'")

Half.__module__ = Half.__del__.__module__ = sys.argv[1]
now = Half()  # finalised after main() returns
late = Half() if sys.argv[1].startswith("llvmlite") else None  # ... and at exit

def interrupted(a):
    raise KeyboardInterrupt

class Args:
    func = staticmethod(interrupted)

c.get_argument_parser = lambda: type("P", (), {"parse_args": lambda self, argv: Args()})()
rc = c.main([])
del now
sys.exit(rc)
"""


@pytest.mark.subprocess
@pytest.mark.parametrize("module", ["llvmlite.binding.ffi", "somewhere.else"])
def test_interrupt_is_one_line_despite_llvmlite_finalisers(module):
    r = subprocess.run([sys.executable, "-c", _INTERRUPT, module], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 130
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    if module.startswith("llvmlite"):
        assert lines == ["reachmap: interrupted"]
    else:  # other failing finalisers are still reported
        assert lines[0] == "reachmap: interrupted" and "Exception ignored" in r.stderr


# ------------------------------------------------------------ output a person can read
P_WORDS = "probability that the MPOI is reachable from k1 without moving the body"


def test_demo_speaks_plain_words_first(small_map_file, capsys):
    code, out, err = _run(["demo", "--map", str(small_map_file)], capsys)
    assert code == 0, err
    # announcements come before the waits they announce
    assert out.index("loading the map") < out.index("R_m (EPMC) feasible area")
    assert out.index("planning the example") < out.index("c CAPM")
    assert "planned in" in out
    # what the maps and the problem type mean
    assert "R_o (observation map): where the body can stand" in out
    assert "Type II" in out and "neither contains the other" in out
    # p, the energy and its unit, in words, then the symbols
    assert f"p(k1): the {P_WORDS}" in out
    assert "1 per body move plus 2 (gamma) per metre of straight-line body travel" in out
    assert "2 + 2 x 6 = 14" in out
    for alg in ("a deterministic", "b decoupled", "c CAPM"):
        assert alg in out
    assert "Why can a show a lower p(k1) than c for the same expected energy?" in out
    # what to try next, on the map just shown
    i = out.index("What to try next:")
    assert f"reachmap plan --map {small_map_file}" in out[i:]
    assert f"reachmap prob --map {small_map_file}" in out[i:]
    assert err == ""


def test_plan_and_prob_text_say_what_the_numbers_are(small_map_file, capsys):
    m = str(small_map_file)
    code, out, err = _run(["plan", "--map", m, "--start", "0,0,0", "--troi", "3,0,0.3",
                           "--end", "6,0,0"], capsys)
    assert code == 0, err
    assert f"{P_WORDS}: p(k1) = " in out
    assert "expected energy: " in out and "(E[c], eq. 13)" in out
    assert "energy unit: 1 per body move plus 2 (gamma) per metre" in out
    assert "stop here for the close-up view" in out and "CAPM" in out
    code, out, err = _run(["plan", "--map", m, "--start", "0,0,0", "--troi", "3,0,0.3",
                           "--end", "6,0,0", "--algorithm", "a", "--metric", "squared",
                           "--beta", "0.5"], capsys)
    assert code == 0, err
    assert "act from here" in out and "no close-up view" in out
    assert "per square metre" in out and "(gamma beta) per unit of the yaw term" in out
    code, out, err = _run(["prob", "--map", m, "--body", "2.2,0,0", "--troi", "3,0,0.3"],
                          capsys)
    assert code == 0, err
    first, *rest = out.splitlines()
    assert first.startswith("probability that the MPOI is reachable from the body pose "
                            "( 2.200,  0.000,  0.000) without moving the body: ")
    assert "variance 0.3 m^2 per axis" in out and rest[-1].startswith("p = ")


@pytest.mark.parametrize("metric", ["euclidean", "squared"])
def test_the_energy_unit_in_words_is_the_cost_model(metric):
    """The words of energy_words() describe CostModel.cost: 1 per move + gamma per metre
    (or square metre) of straight-line travel + gamma beta per unit of the yaw term."""
    import numpy as np

    from reachmap.cli.plan import energy_words
    from reachmap.planning.energy import CostModel, rotation_term

    c = CostModel(gamma=3.0, beta=0.5, metric=metric)
    words = energy_words(c)
    a, b = np.array([0.0, 0.0, 0.0]), np.array([3.0, 4.0, 1.0])
    per_m = 5.0 if metric == "euclidean" else 25.0
    assert float(c.cost(a, b)) == pytest.approx(1 + 3.0 * per_m + 1.5 * rotation_term(1.0))
    assert ("square metre" in words) == (metric == "squared")
    assert "1 per body move plus 3 (gamma) per" in words and "1.5 (gamma beta)" in words


def test_classify_explains_the_type(small_map_file, capsys):
    code, out, err = _run(["classify", str(small_map_file), "--r", "0.25"], capsys)
    assert code == 0 and out.startswith("Type II at r = ")
    assert "which means: R_o and R_m overlap but neither contains the other" in out
