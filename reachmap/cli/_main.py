"""The ``reachmap`` command line: a thin layer over the Python API.

Exit codes: 0 success, 1 a map that fails validation, 2 bad input or an unusable file
(one-line message on stderr), 3 a planning problem with no feasible pose, 130 interrupted.

Building the parser imports only argparse and the command modules, which import nothing
heavy at module level; a command's options (and the config records their defaults come
from) are added only when that command is parsed or its help shown, and every command
imports what it needs when it runs. ``reachmap --version`` therefore loads neither numpy
nor numba. :func:`reachmap.runtime.configure` runs once, after parsing, before the command.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from reachmap.cli._args import ReachmapParser, one_line
from reachmap.errors import InfeasibleProblem, ReachmapError

# the command modules, in the order of ``reachmap --help``
COMMAND_MODULES = ("build", "maps", "validate", "plan", "plot", "robot", "sweep", "field")


def get_argument_parser() -> argparse.ArgumentParser:
    """The ``reachmap`` parser with every command registered."""
    p = ReachmapParser(
        prog="reachmap",
        description="Inverse-reachability maps (R_o for the close-up view, R_m for the tool) "
                    "and CAPM planning for mobile manipulators.")
    from reachmap import __version__

    p.add_argument("--version", action="version", version=f"reachmap {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    import importlib

    for name in COMMAND_MODULES:  # an import error here is a bug: let it show
        importlib.import_module(f"reachmap.cli.{name}").add_subparsers(sub)
    return p


def _quiet_llvmlite(unraisable, _default=sys.__unraisablehook__) -> None:
    """``sys.unraisablehook`` after a Ctrl-C: a KeyboardInterrupt inside a numba (LLVM)
    compilation leaves half-built llvmlite objects whose finalisers fail at exit; their
    "Exception ignored" tracebacks would follow the one-line message. Other failing
    finalisers go to the default hook (bound at definition, as module globals may be gone
    when the hook runs)."""
    if not (getattr(unraisable.object, "__module__", None) or "").startswith("llvmlite"):
        _default(unraisable)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``reachmap ARGV``; returns the exit code."""
    parser = get_argument_parser()
    a = parser.parse_args(argv)
    try:
        from reachmap.runtime import configure

        configure()
        return int(a.func(a) or 0)
    except InfeasibleProblem as err:
        what = f"{err.constraint} is empty" if err.constraint.startswith("R_") \
            else f"no solution within the {err.constraint}"
        print(f"reachmap: infeasible ({what}): {one_line(err)}", file=sys.stderr)
        return 3
    except ReachmapError as err:
        print(f"reachmap: error: {one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("reachmap: interrupted", file=sys.stderr)
        sys.unraisablehook = _quiet_llvmlite
        return 130
    except BrokenPipeError:
        # the reader went away (`reachmap plan ... | head`): no traceback; stdout is
        # pointed at /dev/null so that Python's flush at exit does not fail again
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
