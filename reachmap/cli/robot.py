"""``reachmap robot init`` and ``reachmap robot check``: describe a new robot in a TOML,
check it before a build (issue 22, items 3 and 4).

Module level imports only argparse-light code; the model, the check and the picture are
imported by the commands.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from reachmap.cli._args import ReachmapParser
from reachmap.errors import InputError

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def cmd_init(a: argparse.Namespace) -> int:
    """``reachmap robot init URDF [--mount FRAME] [--tool-parent FRAME] [--out TOML]``."""
    from reachmap.model.starter import starter_toml

    out = Path(a.out) if a.out else None
    if out is not None:
        if out.suffix != ".toml":
            raise InputError(f"output file {out} must end in .toml")
        if out.exists() and not a.force:
            raise InputError(f"{out} exists; pass --force to overwrite it")
        if out.exists() and out.is_dir():
            raise InputError(f"output path {out} is a directory")
    text = starter_toml(a.urdf, mount=a.mount, tool_parent=a.tool_parent,
                        toml_dir=out.parent if out is not None else Path("."))
    if out is None:
        print(text, end="")
        return 0
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text, encoding="utf-8")
    except OSError as err:
        raise InputError(f"cannot write {out}: {err.strerror or err}") from err
    print(f"wrote {out}; next: reachmap robot check {out} --out robot.png")
    return 0


def cmd_check(a: argparse.Namespace) -> int:
    """``reachmap robot check TOML [--out robot.png]``: exit 0 with the report (warnings
    included), 2 with a one-line error."""
    from reachmap.model.check import check_robot
    from reachmap.model.registry import load_robot, read_robot

    out = Path(a.out) if a.out else None
    if out is not None and out.suffix.lower() not in FIGURE_SUFFIXES:
        raise InputError(f"figure {out} must end in {', '.join(FIGURE_SUFFIXES)}")
    src = read_robot(a.toml)
    robot = load_robot(src)
    report = check_robot(src, robot)
    for line in report.lines():
        print(line)
    if out is not None:
        from reachmap.viz.robot import plot_robot

        fig = plot_robot(robot)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(out, dpi=110)
        except OSError as err:
            raise InputError(f"cannot write {out}: {err.strerror or err}") from err
        print(f"wrote {out}")
    return 0


def _init_options(p: ReachmapParser) -> None:
    p.add_argument("urdf", help="a URDF file, or package-name:path inside its share folder "
                                "(e.g. example-robot-data:robots/ur_description/urdf/"
                                "ur5_robot.urdf)")
    p.add_argument("--mount", metavar="FRAME",
                   help="the link the arm is mounted on (default: guessed)")
    p.add_argument("--tool-parent", metavar="FRAME",
                   help="the link the tool is fixed to (default: the end of the longest "
                        "chain)")
    p.add_argument("--out", metavar="TOML", help="write here (default: print)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    p.set_defaults(func=cmd_init)


def _check_options(p: ReachmapParser) -> None:
    p.add_argument("toml", help="a robot PATH.toml or a built-in robot name")
    p.add_argument("--out", metavar="FIGURE",
                   help="also draw the robot (side and top view) into this .png/.pdf/.svg")
    p.set_defaults(func=cmd_check)


def _robot_options(p: ReachmapParser) -> None:
    rs = p.add_subparsers(dest="action", metavar="ACTION")
    rs.required = True
    rs.add_parser("init", help="write a commented robot TOML for a URDF, to start from",
                  options=_init_options)
    rs.add_parser("check", help="check a robot TOML before a build (report, warnings, "
                                "optional picture)", options=_check_options)


def _no_action(a: argparse.Namespace) -> int:  # pragma: no cover - argparse requires one
    raise InputError("reachmap robot: give an action, init or check")


def add_subparsers(sub: Any) -> None:
    """Register ``robot`` with its actions ``init`` and ``check`` (added when used)."""
    p = sub.add_parser("robot", help="describe a new robot: init a TOML from a URDF, check it",
                       options=_robot_options)
    p.set_defaults(func=_no_action)
