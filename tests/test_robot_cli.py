"""``reachmap robot init`` and ``reachmap robot check`` (issue 22, items 3 and 4)."""

from __future__ import annotations

from tiny_robots import tiny_urdf, write_robot

from reachmap.cli import main
from reachmap.model.registry import parse_toml

SRDF = """<robot name="tiny">
  <group_state name="sitting" group="all"><joint name="FL_hip" value="0.9"/></group_state>
  <group_state name="standing" group="all">
    <joint name="FL_hip" value="0"/><joint name="FR_hip" value="-0.0"/>
    <joint name="j1" value="1.0"/>
  </group_state>
</robot>
"""


def _tiny_package(tmp_path):
    (tmp_path / "urdf").mkdir()
    (tmp_path / "srdf").mkdir()
    u = tmp_path / "urdf" / "tiny.urdf"
    u.write_text(tiny_urdf(legs="revolute"))
    (tmp_path / "srdf" / "tiny.srdf").write_text(SRDF)
    return u


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_init_writes_a_toml_that_parses_and_checks(tmp_path, capsys):
    u = _tiny_package(tmp_path)
    out = tmp_path / "robots" / "tiny.toml"
    code, so, _ = _run(capsys, "robot", "init", str(u), "--out", str(out))
    assert code == 0 and "wrote" in so
    text = out.read_text()
    cfg = parse_toml(text, "init")
    assert cfg.urdf == "../urdf/tiny.urdf" and cfg.auto_height
    assert cfg.arm_mount == "arm_base" and cfg.tool.parent == "flange"
    assert cfg.locked_joints == {"FL_hip": 0.0, "FR_hip": 0.0, "RL_hip": 0.0, "RR_hip": 0.0}
    assert "group state 'standing'" in text
    assert "RL_hip = 0.0  # CHECK: no SRDF value" in text and "FL_hip = 0.0\n" in text
    assert "computed now: 0.3500 m (the lowest point, of 'FL_leg_0'" in text
    assert "-> l2 by j2 (revolute about (0, 1, 0), [-1.5, 1.5] rad): ARM" in text
    assert "-> FL_leg by FL_hip (revolute about (0, 1, 0), [-1, 1] rad): locked at 0" in text
    code, so, err = _run(capsys, "robot", "check", str(out))
    assert code == 0, err
    assert "body height" in so and "warning" not in so


def test_init_never_overwrites_without_force(tmp_path, capsys):
    u = _tiny_package(tmp_path)
    out = tmp_path / "tiny.toml"
    out.write_text("# mine\n")
    code, _, err = _run(capsys, "robot", "init", str(u), "--out", str(out))
    assert code == 2 and "--force" in err and len(err.strip().splitlines()) == 1
    assert out.read_text() == "# mine\n"
    code, _, _ = _run(capsys, "robot", "init", str(u), "--out", str(out), "--force")
    assert code == 0 and out.read_text().startswith("# reachmap robot TOML")


def test_init_takes_the_frames_given(tmp_path, capsys):
    u = _tiny_package(tmp_path)
    code, so, _ = _run(capsys, "robot", "init", str(u), "--tool-parent", "l2")
    assert code == 0
    cfg = parse_toml(so, "stdout")
    assert cfg.tool.parent == "l2" and "j3" in cfg.locked_joints
    assert cfg.tool.axis == (0.0, 1.0, 0.0)  # the last chain joint's axis (j2, pitch)
    code, _, err = _run(capsys, "robot", "init", str(u), "--mount", "FL_leg",
                        "--tool-parent", "flange")
    assert code == 2 and "is not on the way from the root" in err
    code, _, err = _run(capsys, "robot", "init", str(u), "--tool-parent", "nope")
    assert code == 2 and "tool parent link 'nope' does not exist" in err


def test_check_bad_input_exits_2_with_one_line(tmp_path, capsys):
    p = write_robot(tmp_path, tiny_urdf(legs="revolute"))
    code, _, err = _run(capsys, "robot", "check", str(p))
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "FL_hip = 0.0" in err
    code, _, err = _run(capsys, "robot", "check", str(tmp_path / "missing.toml"))
    assert code == 2 and "cannot read robot file" in err
    p = write_robot(tmp_path / "b")
    code, _, err = _run(capsys, "robot", "check", str(p), "--out", str(tmp_path / "r.jpg"))
    assert code == 2 and ".png" in err


def test_check_draws_the_picture(tmp_path, capsys):
    p = write_robot(tmp_path)
    fig = tmp_path / "robot.png"
    code, so, _ = _run(capsys, "robot", "check", str(p), "--out", str(fig))
    assert code == 0 and fig.stat().st_size > 5000 and f"wrote {fig}" in so


def test_init_on_a_package_urdf_checks(tmp_path, capsys, monkeypatch):
    """The UR5 of example-robot-data by its package path: init, then check (meshes)."""
    monkeypatch.chdir(tmp_path)
    spec = "example-robot-data:robots/ur_description/urdf/ur5_robot.urdf"
    code, _, _ = _run(capsys, "robot", "init", spec, "--out", "ur5.toml")
    assert code == 0
    assert parse_toml((tmp_path / "ur5.toml").read_text(), "ur5").urdf == spec
    code, so, err = _run(capsys, "robot", "check", "ur5.toml")
    assert code == 0, err
    assert "wrist_3_joint" in so


def test_robot_is_a_registered_command():
    from reachmap.cli import get_argument_parser
    from reachmap.cli._args import subcommands

    sp = subcommands(get_argument_parser())["robot"]
    assert callable(sp.get_default("func"))
    assert "init" in sp.format_help() and "check" in sp.format_help()
