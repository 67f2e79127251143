"""A field of TROIs as input: :class:`Troi`, :class:`Field`, :func:`read_field` (CSV or
JSON), :func:`check_radii` and :func:`parse_pose`.

Units: metres and radians, world frame. A TROI is a disc ``(x, y, r)`` on the ground plane
the body stands on, with the target height ``h`` [m] above that ground (0 by default, as the
4th field of ``reachmap plan --troi``).

Files are data: they are decoded as UTF-8 and parsed with :mod:`csv` or :mod:`json`, never
evaluated. Every error is one :class:`~reachmap.errors.InputError` line naming the file, the
line (CSV) or the entry index (JSON) and the problem.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from reachmap.errors import InputError

MAX_TROIS = 100_000
"""Largest field :func:`read_field` accepts [TROIs]."""

MAX_FILE_BYTES = 64 * 1024 * 1024
"""Largest field file :func:`read_field` reads [bytes] (about 10x what 100,000 TROIs take)."""

REQUIRED_COLUMNS = ("x", "y", "r")
OPTIONAL_COLUMNS = ("id", "h")
VALID_KEYS = ("id", "x", "y", "r", "h")

# a plain decimal number: what a CSV cell may hold (no underscores, no hex, no nan/inf)
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")


def _show(value: Any, limit: int = 40) -> str:
    """repr of a value, cut to ``limit`` characters, safe on one line."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(frozen=True)
class Troi:
    """One target region of interest.

    Attributes:
        id: Identifier, unique in its field (a string; integers in files are stored as str).
        x, y: Centre in the world frame [m].
        r: Radius [m], > 0.
        h: Target height above the ground the body stands on [m] (0 by default).
    """

    id: str
    x: float
    y: float
    r: float
    h: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id:
            raise InputError(f"TROI id must be a non-empty string, got {_show(self.id)}")
        for name in ("x", "y", "r", "h"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise InputError(f"TROI {self.id!r}: {name} must be a number, got {_show(v)}")
            v = float(v)
            if not math.isfinite(v):
                raise InputError(f"TROI {self.id!r}: {name} must be finite, got {v}")
            object.__setattr__(self, name, v)
        if self.r <= 0:
            raise InputError(f"TROI {self.id!r}: the radius r must be > 0 m, got {self.r:g}")

    def as_array(self) -> np.ndarray:
        """``(x, y, r, h)`` [m], shape (4,): the TROI array of :mod:`reachmap.planning`."""
        return np.array([self.x, self.y, self.r, self.h])


@dataclass(frozen=True)
class Field:
    """A field of TROIs in a fixed order (the file's), ids unique.

    Attributes:
        trois: The TROIs, in file order.
    """

    trois: tuple[Troi, ...]

    def __post_init__(self) -> None:
        trois = tuple(self.trois)
        if not all(isinstance(t, Troi) for t in trois):
            raise InputError("Field: every element of trois must be a Troi")
        if len(trois) > MAX_TROIS:
            raise InputError(f"Field: {len(trois)} TROIs, more than the limit of {MAX_TROIS}")
        seen: dict[str, int] = {}
        for k, t in enumerate(trois):
            if t.id in seen:
                raise InputError(f"Field: duplicate TROI id {t.id!r} (TROIs {seen[t.id]} and "
                                 f"{k}, counted from 0)")
            seen[t.id] = k
        object.__setattr__(self, "trois", trois)
        object.__setattr__(self, "_index", seen)

    @classmethod
    def from_arrays(cls, centres: Any, radii: Any, heights: Any = None,
                    ids: Iterable[Any] | None = None) -> Field:
        """A field from arrays: ``centres`` (n, 2) [m], ``radii`` (n,) [m], ``heights``
        (n,) [m] or None (0), ``ids`` (n,) or None (``"1".."n"``)."""
        c = np.asarray(centres, dtype=float).reshape(-1, 2)
        r = np.asarray(radii, dtype=float).reshape(-1)
        h = np.zeros(len(c)) if heights is None else np.asarray(heights, float).reshape(-1)
        names = [str(k + 1) for k in range(len(c))] if ids is None else [str(i) for i in ids]
        if not (len(r) == len(h) == len(names) == len(c)):
            raise InputError(f"Field.from_arrays: {len(c)} centres, {len(r)} radii, "
                             f"{len(h)} heights and {len(names)} ids (must be equal)")
        return cls(tuple(Troi(names[k], float(c[k, 0]), float(c[k, 1]), float(r[k]),
                              float(h[k])) for k in range(len(c))))

    def __len__(self) -> int:
        return len(self.trois)

    @property
    def ids(self) -> tuple[str, ...]:
        """TROI ids in field order, length n."""
        return tuple(t.id for t in self.trois)

    @property
    def centres(self) -> np.ndarray:
        """Centres [m], shape (n, 2)."""
        return np.array([(t.x, t.y) for t in self.trois], dtype=float).reshape(-1, 2)

    @property
    def radii(self) -> np.ndarray:
        """Radii [m], shape (n,)."""
        return np.array([t.r for t in self.trois], dtype=float)

    @property
    def heights(self) -> np.ndarray:
        """Target heights above the ground [m], shape (n,)."""
        return np.array([t.h for t in self.trois], dtype=float)

    def as_array(self) -> np.ndarray:
        """``x, y, r, h`` per TROI [m], shape (n, 4) (what ``cli.plan.read_field`` returns)."""
        return np.array([t.as_array() for t in self.trois], dtype=float).reshape(-1, 4)

    def index(self, troi_id: Any) -> int:
        """Position of the TROI with this id (an int is looked up as its str)."""
        key = str(troi_id)
        index: dict[str, int] = self._index  # type: ignore[attr-defined]
        if key not in index:
            some = ", ".join(repr(i) for i in list(index)[:10])
            more = f" and {len(index) - 10} more" if len(index) > 10 else ""
            raise InputError(f"no TROI with id {key!r} in the field (ids: {some}{more})"
                             if index else f"no TROI with id {key!r}: the field is empty")
        return index[key]

    def by_id(self, troi_id: Any) -> Troi:
        """The TROI with this id (an int is looked up as its str); InputError if none."""
        return self.trois[self.index(troi_id)]


# ------------------------------------------------------------------------------ reading
def _where(path: str) -> str:
    return f"field file {path!r}"


def _decode(path: str, data: bytes) -> str:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(f"{_where(path)}: not UTF-8 text (byte {err.start} is "
                         f"0x{data[err.start]:02x}); save it as UTF-8 CSV or JSON") from None
    return text[1:] if text.startswith("\ufeff") else text  # a BOM (spreadsheets write one)


def _csv_number(cell: str, name: str, where: str) -> float:
    s = cell.strip()
    if not _NUMBER.fullmatch(s):
        try:
            v = float(s)
        except ValueError:
            v = None
        if v is not None and not math.isfinite(v):
            raise InputError(f"{where}: {name} must be a finite number, got {_show(s)}")
        raise InputError(f"{where}: {name} = {_show(s)} is not a number")
    v = float(s)
    if not math.isfinite(v):  # 1e999
        raise InputError(f"{where}: {name} must be a finite number, got {_show(s)}")
    return v


def _rows(reader: Any, path: str) -> Iterable[list[str]]:
    """The reader's rows, a :class:`csv.Error` turned into an InputError naming the line."""
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as err:
            raise InputError(f"{_where(path)} line {reader.line_num}: not valid CSV: {err}") \
                from None
        yield row


def _read_csv(path: str, text: str, default_h: float = 0.0) -> Field:
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    header: list[str] | None = None
    cols: dict[str, int] = {}
    trois: list[Troi] = []
    first_line: dict[str, int] = {}
    for row in _rows(reader, path):
        line = reader.line_num
        if not row or not any(c.strip() for c in row) or row[0].lstrip().startswith("#"):
            continue  # blank line or comment
        if header is None:
            header = [c.strip().lower() for c in row]
            where = f"{_where(path)} line {line}"
            if all(_NUMBER.fullmatch(c) for c in header):
                raise InputError(f"{where}: expected a header row naming the columns "
                                 f"(x,y,r required; id, h optional), got numbers")
            for k, name in enumerate(header):
                if name not in VALID_KEYS:
                    raise InputError(f"{where}: unknown column {_show(row[k].strip())}; "
                                     f"valid columns: {', '.join(VALID_KEYS)}")
                if name in cols:
                    raise InputError(f"{where}: column {name!r} appears twice")
                cols[name] = k
            missing = [c for c in REQUIRED_COLUMNS if c not in cols]
            if missing:
                raise InputError(f"{where}: missing column(s) {', '.join(missing)} (x,y,r are "
                                 f"required; id, h optional)")
            continue
        where = f"{_where(path)} line {line}"
        if len(row) != len(header):
            raise InputError(f"{where}: {len(row)} fields, the header has {len(header)} "
                             f"({','.join(header)})")
        if len(trois) >= MAX_TROIS:
            raise InputError(f"{_where(path)}: more than {MAX_TROIS} TROIs (the limit); "
                             f"split the field")
        v = {name: _csv_number(row[k], name, where) for name, k in cols.items() if name != "id"}
        if "id" in cols:
            tid = row[cols["id"]].strip()
            if not tid:
                raise InputError(f"{where}: empty id")
        else:
            tid = str(len(trois) + 1)
        if v["r"] <= 0:
            raise InputError(f"{where}: the radius r must be > 0 m, got {v['r']:g}")
        if tid in first_line:
            raise InputError(f"{where}: duplicate TROI id {tid!r} (also on line "
                             f"{first_line[tid]})")
        first_line[tid] = line
        trois.append(Troi(tid, v["x"], v["y"], v["r"], v.get("h", default_h)))
    if header is None:
        raise InputError(f"{_where(path)}: empty file (expected a header row x,y,r and one "
                         f"row per TROI)")
    if not trois:
        raise InputError(f"{_where(path)}: no TROI row after the header")
    return Field(tuple(trois))


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(k)
        out[k] = v
    return out


class _DuplicateKey(Exception):
    pass


def _read_json(path: str, text: str, default_h: float = 0.0) -> Field:
    if not text.strip():
        raise InputError(f"{_where(path)}: empty file (expected {{\"trois\": [...]}})")
    try:
        doc = json.loads(text, object_pairs_hook=_no_duplicate_keys,
                         parse_constant=lambda s: float("nan"))  # NaN/Infinity -> refused below
    except _DuplicateKey as err:
        raise InputError(f"{_where(path)}: key {str(err)!r} appears twice in one object") \
            from None
    except json.JSONDecodeError as err:
        raise InputError(f"{_where(path)}: not valid JSON: {err.msg} at line {err.lineno} "
                         f"column {err.colno}") from None
    except RecursionError:
        raise InputError(f"{_where(path)}: JSON nested too deeply") from None
    if not isinstance(doc, dict) or "trois" not in doc:
        raise InputError(f"{_where(path)}: expected an object {{\"trois\": [{{\"id\", \"x\", "
                         f"\"y\", \"r\", \"h\"}}, ...]}}, got {type(doc).__name__}"
                         + (f" with keys {', '.join(map(repr, doc))}" if isinstance(doc, dict)
                            else ""))
    extra = [k for k in doc if k != "trois"]
    if extra:
        raise InputError(f"{_where(path)}: unknown top-level key(s) "
                         f"{', '.join(map(repr, extra))}; valid: 'trois'")
    entries = doc["trois"]
    if not isinstance(entries, list):
        raise InputError(f"{_where(path)}: \"trois\" must be a list, got "
                         f"{type(entries).__name__}")
    if not entries:
        raise InputError(f"{_where(path)}: \"trois\" is empty")
    if len(entries) > MAX_TROIS:
        raise InputError(f"{_where(path)}: {len(entries)} TROIs, more than the limit of "
                         f"{MAX_TROIS}; split the field")
    trois: list[Troi] = []
    first: dict[str, int] = {}
    for k, e in enumerate(entries):
        where = f"{_where(path)} trois[{k}]"
        if not isinstance(e, dict):
            raise InputError(f"{where}: expected an object with keys x, y, r (id, h optional), "
                             f"got {type(e).__name__}")
        unknown = [key for key in e if key not in VALID_KEYS]
        if unknown:
            raise InputError(f"{where}: unknown key(s) {', '.join(_show(u) for u in unknown)}; "
                             f"valid keys: {', '.join(VALID_KEYS)}")
        missing = [key for key in REQUIRED_COLUMNS if key not in e]
        if missing:
            raise InputError(f"{where}: missing key(s) {', '.join(missing)} (x, y, r are "
                             f"required; id, h optional)")
        v: dict[str, float] = {}
        for name in ("x", "y", "r", "h"):
            if name not in e:
                continue
            x = e[name]
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise InputError(f"{where}: {name} must be a number, got {_show(x)}")
            x = float(x)
            if not math.isfinite(x):
                raise InputError(f"{where}: {name} must be a finite number, got {x}")
            v[name] = x
        if "id" in e:
            tid = e["id"]
            if isinstance(tid, bool) or not isinstance(tid, (str, int)):
                raise InputError(f"{where}: id must be a string or an integer, got {_show(tid)}")
            tid = str(tid).strip()
            if not tid:
                raise InputError(f"{where}: empty id")
        else:
            tid = str(k + 1)
        if v["r"] <= 0:
            raise InputError(f"{where}: the radius r must be > 0 m, got {v['r']:g}")
        if tid in first:
            raise InputError(f"{where}: duplicate TROI id {tid!r} (also trois[{first[tid]}])")
        first[tid] = k
        trois.append(Troi(tid, v["x"], v["y"], v["r"], v.get("h", default_h)))
    return Field(tuple(trois))


def read_field(path: str | os.PathLike[str], default_height: float = 0.0) -> Field:
    """Read a field of TROIs from a CSV or JSON file.

    * **CSV**: a header row naming the columns, in any order: ``x,y,r`` required [m],
      ``id`` and ``h`` (target height [m], default 0) optional, nothing else; then one row
      per TROI. Blank lines and lines starting with ``#`` are skipped. Without an ``id``
      column the ids are ``"1".."n"`` in row order.
    * **JSON**: ``{"trois": [{"id": ..., "x": ..., "y": ..., "r": ..., "h": ...}, ...]}``;
      ``id`` (a string or an integer, stored as str; default the 1-based index) and ``h``
      optional; no other key.

    The format is chosen by the suffix (``.csv`` / ``.json``, any case), else by the content
    (JSON when the first non-blank character is ``{`` or ``[``).

    Args:
        path: The file.
        default_height: The target height [m] of TROIs that give none (the CLI's
            ``--height``).

    Returns:
        The :class:`Field`, in file order.

    Raises:
        InputError: unreadable, not UTF-8, larger than :data:`MAX_FILE_BYTES` or with more
            than :data:`MAX_TROIS` TROIs, empty, malformed (a number, NaN/inf, r <= 0, a
            missing or unknown column/key, duplicate ids): one line naming the file, the
            line (CSV) or index (JSON) and the problem.
    """
    p = os.fspath(path)
    dh = default_height
    if isinstance(dh, bool) or not isinstance(dh, (int, float)) or not math.isfinite(dh):
        raise InputError(f"default target height must be a finite number [m], got {dh!r}")
    try:
        size = os.path.getsize(p)
        if size > MAX_FILE_BYTES:
            raise InputError(f"{_where(p)}: {size} bytes, more than the limit of "
                             f"{MAX_FILE_BYTES} bytes")
        with open(p, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise InputError(f"{_where(p)}: cannot read it: {err.strerror or err}") from None
    text = _decode(p, data)
    suffix = Path(p).suffix.lower()
    if suffix == ".json" or (suffix != ".csv" and text.lstrip()[:1] in ("{", "[")):
        return _read_json(p, text, float(dh))
    return _read_csv(p, text, float(dh))


def check_radii(field: Field, r_min: float, r_max: float, tol: float = 1e-9) -> None:
    """Refuse a TROI whose radius lies outside a map's range ``[r_min, r_max]`` [m].

    The range is the map's ``ObservationMap.r[0]`` and ``r[-1]``; ``tol`` [m] is the
    tolerance of ``ObservationMap.layer_for_radius``.

    Raises:
        InputError: naming the first such TROI's id and radius, the range, and how many
            others are outside it.
    """
    r = field.radii
    bad = np.flatnonzero((r < r_min - tol) | (r > r_max + tol))
    if len(bad):
        t = field.trois[int(bad[0])]
        more = f" ({len(bad) - 1} more TROI(s) outside it)" if len(bad) > 1 else ""
        raise InputError(f"TROI {t.id!r}: radius {t.r:g} m is outside the map's range "
                         f"[{r_min:g}, {r_max:g}] m{more}")


def parse_numbers(text: str, n: int, what: str, names: str) -> list[float]:
    """Exactly ``n`` comma-separated finite numbers from ``text``, else an InputError
    naming the option ``what`` and the expected ``names`` (e.g. ``"x,y,yaw"``). The CLI's
    number lists (poses, TROIs, ``--rings``) are parsed by this function."""
    parts = str(text).split(",")
    if len(parts) != n:
        raise InputError(f"{what}: expected {names} ({n} comma-separated numbers), got "
                         f"{_show(text)}")
    out = []
    for part in parts:
        try:
            v = float(part)
        except ValueError:
            raise InputError(f"{what}: {_show(part.strip())} is not a number in "
                             f"{_show(text)}") from None
        if not math.isfinite(v):
            raise InputError(f"{what}: numbers must be finite, got {_show(part.strip())} in "
                             f"{_show(text)}")
        out.append(v)
    return out


def parse_pose(text: str, what: str) -> np.ndarray:
    """``"x,y,yaw"`` [m, m, rad] -> array (3,); ``what`` names the option in errors.

    Exactly three comma-separated finite numbers (:func:`parse_numbers`). The CLI's poses
    (``--start``, ``--end``, ``--body``) are parsed by this function.
    """
    return np.array(parse_numbers(text, 3, what, "x,y,yaw"))
