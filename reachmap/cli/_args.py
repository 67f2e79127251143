"""Argument types and the parser class shared by the command modules (argparse only).

Importing this module (and building the ``reachmap`` parser) loads nothing beyond the
standard library: a command's options are added when that command is parsed or its help
shown (:class:`ReachmapParser`'s ``options``), so ``reachmap --version`` never imports
numpy, and an option's default is read from its config record (:func:`record_default`)
only when it is needed.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from reachmap.errors import InputError

DEFAULT_MAP_DIR = Path("maps")

NEGATIVE_VALUE = re.compile(r"^-\.?\d")
"""What argparse should take for a value, not an option: ``-1.5,0,0``, ``-.1``."""


def allow_negative_values(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Let values such as ``-1.5,0,0`` or ``-0.10,0,0.15`` follow an option (argparse would
    take them for an option; ``--opt=-1.5,0,0`` works in any case); returns ``p``."""
    p._negative_number_matcher = NEGATIVE_VALUE  # type: ignore[attr-defined]
    return p


class ReachmapParser(argparse.ArgumentParser):
    """argparse with one-line errors, no silent ``--opt=--`` and options added on demand.

    * ``error`` prints a single line ``reachmap SUBCOMMAND: error: ...`` (no usage block)
      and exits with code 2.
    * Python's argparse turns ``--opt=--`` into an empty list without calling the option's
      type; that is refused as a missing argument.
    * ``options``: a function ``options(parser)`` that adds the parser's arguments. It runs
      once, the first time the parser parses, formats its help or usage, or
      :meth:`add_options` is called, so that the options of the commands not run (and the
      modules their defaults come from) are never imported.
    """

    def __init__(self, *args: Any, options: Callable[[ReachmapParser], None] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._options = options

    def add_options(self) -> ReachmapParser:
        """Add the deferred options now (idempotent); returns the parser."""
        add, self._options = self._options, None
        if add is not None:
            add(self)
        return self

    def parse_known_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                         namespace: argparse.Namespace | None = None):
        self.add_options()
        return super().parse_known_args(args, namespace)

    def format_usage(self) -> str:
        self.add_options()
        return super().format_usage()

    def format_help(self) -> str:
        self.add_options()
        return super().format_help()

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")

    def _get_values(self, action: argparse.Action, arg_strings: list[str]):  # type: ignore
        if arg_strings == ["--"] and action.option_strings and action.nargs is None:
            raise argparse.ArgumentError(action, "expected one argument")
        return super()._get_values(action, arg_strings)


def subcommands(parser: argparse.ArgumentParser) -> dict[str, ReachmapParser]:
    """The sub-parsers of ``parser`` by command name, each with its options added (for
    tests and documentation tools that read every option)."""
    out: dict[str, ReachmapParser] = {}
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                out[name] = sp.add_options() if isinstance(sp, ReachmapParser) else sp
    return out


def record_default(record: type, name: str) -> Any:
    """The default of field ``name`` of the dataclass ``record`` (its ``default`` or
    ``default_factory()``), so that an option's default is written once, in the record."""
    import dataclasses  # imports inspect: not needed for --version

    for f in dataclasses.fields(record):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            break
    raise AttributeError(f"{record.__name__} has no field {name!r} with a default")


def one_line(err: BaseException) -> str:
    """The message of ``err`` on one line (runs of whitespace, newlines too, become one
    space): the CLI's errors are one line on stderr."""
    return " ".join(str(err).split())


def status(message: str, *, narrate: bool = False) -> None:
    """Announce a wait of more than about 2 s (loading a map, compiling kernels), flushed
    at once, so that no command is silent for long.

    Args:
        message: one line.
        narrate: part of the command's story (``reachmap demo``): on stdout, always.
            Otherwise on stderr, and only when stderr is a terminal, so that scripts reading
            a command's errors see one line.
    """
    if narrate:
        print(message, flush=True)
    elif sys.stderr.isatty():
        print(message, file=sys.stderr, flush=True)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def nonneg_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    v = nonneg_int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return v


def add_threads_option(parser: argparse.ArgumentParser) -> None:
    """``--threads-per-worker T`` of the commands that start a local Dask cluster."""
    parser.add_argument("--threads-per-worker", type=positive_int, metavar="T",
                        help="with --workers only: numba threads of each local worker (at "
                             "most the cores; default: the cores shared out, cores // N, so "
                             "--workers 1 uses every core; 1: one core per worker, as "
                             "dask worker --nthreads 1)")


def writable_target(path: Path, suffixes: tuple[str, ...] | None = (".h5", ".hdf5")) -> None:
    """Fail early (before a long build) when the output cannot be written: a probe file is
    created and removed in the output folder (``os.access`` says yes to root on /proc);
    the folder is made when missing; ``suffixes``: the file endings accepted (None: any)."""
    import tempfile

    if not str(path) or str(path) in (".", ".."):
        raise InputError("output path is empty")
    d = path.parent if str(path.parent) else Path(".")
    if path.exists() and path.is_dir():
        raise InputError(f"output path {path} is a directory")
    if not d.exists():
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise InputError(f"cannot create output folder {d}: {err.strerror or err}") from err
    if not d.is_dir():
        raise InputError(f"output folder {d} is not a directory")
    if suffixes is not None and path.suffix not in suffixes:
        raise InputError(f"output file {path} must end in {' or '.join(suffixes)}")
    try:
        fd, probe = tempfile.mkstemp(dir=d, prefix=".reachmap-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise InputError(f"output folder {d} is not writable: {err.strerror or err}") from err


def xy_pair(text: str) -> tuple[float, float]:
    """argparse type: ``dx,dy``, two finite numbers [m]."""
    parts = text.split(",")
    try:
        v = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected dx,dy numbers, got {text!r}") from None
    if len(v) != 2 or not all(math.isfinite(x) for x in v):
        raise argparse.ArgumentTypeError(f"expected two finite numbers dx,dy, got {text!r}")
    return v  # type: ignore[return-value]
