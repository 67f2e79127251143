"""The CLI: clean one-line errors with exit code 2, and the read-only commands."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from reachmap.cli import main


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

    from reachmap.mapio import save_map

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


def test_top_level_cli_script_and_help():
    for cmd in ([sys.executable, "cli.py", "--help"], [sys.executable, "-m", "reachmap", "build",
                                                        "--help"]):
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and "usage" in r.stdout


_INTERRUPT = """
import sys
import reachmap.cli as c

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
