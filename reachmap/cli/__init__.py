"""The ``reachmap`` command line: one module per command group, all argparse code here.

``reachmap.cli.main(argv)`` runs a command and returns its exit code; the console script
and ``python -m reachmap`` call it.
"""

from reachmap.cli._main import get_argument_parser, main

__all__ = ["get_argument_parser", "main"]
