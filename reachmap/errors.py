"""Exceptions raised by reachmap.

Every exception the library raises on purpose derives from :class:`ReachmapError`, so a
caller can catch one class and never see a backend (Pinocchio, h5py, numba) exception
leak out unexplained. The CLI maps :class:`ReachmapError` to exit code 2 and
:class:`InfeasibleProblem` to exit code 3.
"""

from __future__ import annotations

from collections.abc import Iterable


class ReachmapError(Exception):
    """Root of every error reachmap raises deliberately."""


class ConfigError(ReachmapError):
    """A robot, task, grid or planner parameter is missing, malformed or out of range."""


class RobotModelError(ReachmapError):
    """The robot description (URDF) cannot be parsed or is not usable."""


class FrameNotFound(RobotModelError):
    """A frame name does not exist in the robot model.

    The message names the closest existing names first (``difflib``), then lists the
    others, up to :attr:`SHOWN` names in all (``available`` holds every one).
    """

    SHOWN = 40

    def __init__(self, name: str, available: Iterable[str], what: str = "frame") -> None:
        import difflib

        self.name = name
        self.available = sorted(set(available) - {"universe"})
        close = difflib.get_close_matches(name, self.available, n=5, cutoff=0.5)
        rest = [n for n in self.available if n not in close]
        shown = rest[: max(0, self.SHOWN - len(close))]
        more = len(rest) - len(shown)
        parts = [f"{what} {name!r} does not exist"
                 + (f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else "")]
        if shown:
            parts.append(("other names: " if close else "valid names: ") + ", ".join(shown)
                         + (f" and {more} more" if more else ""))
        super().__init__("; ".join(parts))


class MapFormatError(ReachmapError):
    """An HDF5 map file is unreadable, truncated, corrupted or does not follow the schema."""


class MapMismatchError(ReachmapError):
    """A map was built for another robot description or another schema version."""


class InputError(ReachmapError):
    """A user-supplied value (number, pose, TROI, path) is malformed or out of range."""


class InfeasibleProblem(ReachmapError):
    """A planning problem has no feasible body pose.

    Attributes:
        constraint: Which constraint set is empty (for example ``"R_o"`` or ``"R_m"``).
    """

    def __init__(self, constraint: str, message: str) -> None:
        self.constraint = constraint
        super().__init__(message)


def choices(valid: Iterable[str]) -> str:
    """Format a list of valid choices for an error message."""
    return ", ".join(repr(v) for v in sorted(valid))
