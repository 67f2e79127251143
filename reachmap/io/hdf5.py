"""Reading and writing inverse-reachability maps as HDF5 files (the public file contract).

The layout is documented in ``docs/map-format.md``; this module is its reference
implementation. In short::

    /                      attrs: schema_version, robot, robot_sha256, config_json,
                                  created_utc, reachmap_version, collision_checked,
                                  frame, units, attrs_sha256 (one layer: target_height)
    /robot/urdf, /robot/toml      full text (scalar variable-length UTF-8 strings)
    /joint_names                  (nq,) fixed-length UTF-8 strings
    /target_heights               (nh,) float64, ascending [m] (schema 3)
    one layer (nh = 1):
    /manipulation/{x,y,feasible,q,quality,moving}
    /observation/{x,y,r,feasible,q,quality,moving}
    /build                 attrs: stats_json (build statistics, ``ReachMap.extra``)
    several layers (nh > 1), k = 0 .. nh-1 in ascending height order:
    /height_<k>            attrs: target_height, created_utc, reachmap_version,
                                  [config_json], attrs_sha256
    /height_<k>/manipulation, /height_<k>/observation, /height_<k>/build  (as above)
    /build                 attrs: stats_json = "{}"

Integrity: every array dataset is chunked with HDF5's fletcher32 filter (so a flipped byte
in a chunk fails the read) and carries a ``sha256`` attribute over its values (see
:func:`array_sha256`), which :func:`load_map` recomputes; the two texts are covered by
``robot_sha256`` (see :func:`robot_sha256`) and the string attributes by
``attrs_sha256`` (see :func:`attrs_sha256`). Files use the HDF5 1.10 object formats
(``libver=("v110", "v110")``), whose metadata blocks carry their own checksums; the
global heap (variable-length string storage), which has none, is checked structurally
before HDF5 parses it (HDF5 can hang on a corrupted one).

Safety: nothing is pickled, executed or evaluated. Files hold only numbers and strings,
and attributes are parsed with :func:`json.loads` only.

Writing is atomic: :func:`save_map` builds the file image in memory, writes it to a
temporary file in the target directory, fsyncs it, renames it over the target and fsyncs
the directory, so a reader sees either the old file or the complete new one, never a
partial file.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import mmap
import os
import re
import stat
import struct
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from reachmap.errors import InputError, MapFormatError, MapMismatchError, ReachmapError
from reachmap.io.atomic import process_umask as _umask
from reachmap.maps import (
    HEIGHT_TOL,
    READABLE_SCHEMAS,
    SCHEMA_VERSION,
    ManipulationMap,
    MapStack,
    ObservationMap,
    ReachMap,
    layer_index,
)

__all__ = [
    "FRAME",
    "UNITS",
    "MapWriteError",
    "ATTRS_COVERED",
    "array_sha256",
    "attrs_sha256",
    "LazyWitnesses",
    "LAYER_ATTRS_COVERED",
    "layer_attrs_sha256",
    "load_map",
    "load_stack",
    "read_header",
    "robot_sha256",
    "save_map",
]

FRAME = (
    "target frame B: x forward, y left, z up, origin at the URDF root projected on the "
    "ground the body stands on and raised by target_height to the target plane (z = 0; "
    "target_height 0: the body ground frame); targets lie on the target plane"
)
UNITS = (
    "SI: lengths (x, y, r) in metres [m]; joint values q in radians [rad] for revolute "
    "joints (metres for prismatic joints); quality is dimensionless [-]"
)

#: HDF5 object-format bounds: 1.10 formats (checksummed metadata, readable by HDF5 >= 1.10).
_LIBVER = ("v110", "v110")
#: Target chunk size of the array datasets [bytes].
_CHUNK_BYTES = 1 << 20
#: gzip level for the compressed datasets (feasible, q, quality).
_GZIP_LEVEL = 4
#: Relative tolerance of the uniform-spacing checks on x and y.
_SPACING_RTOL = 1e-6
_SHA_RE = re.compile(r"[0-9a-f]{64}")
_REBUILD = "reachmap build --robot {robot} --out {path}"
_ROOT_STR_ATTRS = ("robot", "robot_sha256", "config_json", "created_utc", "reachmap_version",
                   "frame", "units")
#: The root attributes covered by ``attrs_sha256`` (see :func:`attrs_sha256`).
ATTRS_COVERED = ("schema_version", "collision_checked", *_ROOT_STR_ATTRS)
#: The string attributes of a layer group ``/height_<k>`` covered by its ``attrs_sha256``
#: (``config_json`` only when the group has it; see :func:`layer_attrs_sha256`).
LAYER_ATTRS_COVERED = ("config_json", "created_utc", "reachmap_version")
#: The layer group of layer k of a several-layer file (schema 3).
_LAYER = "/height_{k}"
_HEIGHTS = "/target_heights"


class MapWriteError(ReachmapError):
    """A map file could not be written (unwritable directory, disk full, ...).

    The target file, if it existed, is left untouched and no temporary file remains.
    """


# --------------------------------------------------------------------------------------
# Checksums
# --------------------------------------------------------------------------------------


def robot_sha256(urdf_text: str, toml_text: str) -> str:
    """SHA-256 identifying a robot description: the URDF text plus the TOML parameters.

    Defined as the lowercase hex SHA-256 of the UTF-8 bytes of
    ``urdf_text + "\\0" + toml_text`` (the NUL separator makes the split unambiguous;
    neither text may contain NUL).
    """
    return hashlib.sha256((urdf_text + "\0" + toml_text).encode("utf-8")).hexdigest()


def attrs_sha256(attrs: dict[str, Any], stats_json: str) -> str:
    """SHA-256 protecting the root attributes (the ``attrs_sha256`` root attribute).

    Defined as the lowercase hex SHA-256 of the UTF-8 bytes of the canonical JSON
    ``json.dumps(obj, sort_keys=True, ensure_ascii=False, separators=(",", ":"))`` of the
    object holding every root attribute of :data:`ATTRS_COVERED` (``schema_version`` and
    ``collision_checked`` as integers, the others as strings) plus the key
    ``"/build:stats_json"`` with the ``stats_json`` attribute of ``/build``. The texts of
    variable-length string attributes live outside HDF5's checksummed metadata; this
    digest is what detects their corruption.
    """
    obj: dict[str, Any] = {}
    for k in ATTRS_COVERED:
        v = attrs[k]
        obj[k] = v if isinstance(v, str) else int(v)
    obj["/build:stats_json"] = stats_json
    text = json.dumps(obj, sort_keys=True, ensure_ascii=False, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def layer_attrs_sha256(attrs: dict[str, Any], stats_json: str) -> str:
    """SHA-256 protecting the string attributes of a layer group ``/height_<k>`` of a
    several-layer file (its ``attrs_sha256`` attribute).

    Defined as :func:`attrs_sha256` is, over the object holding the group's
    ``created_utc``, ``reachmap_version`` and (when the group has it) ``config_json``
    (strings), plus the key ``"/build:stats_json"`` with the ``stats_json`` attribute of
    the layer's own ``build`` group.
    """
    obj: dict[str, Any] = {k: attrs[k] for k in LAYER_ATTRS_COVERED if attrs.get(k) is not None}
    obj["/build:stats_json"] = stats_json
    text = json.dumps(obj, sort_keys=True, ensure_ascii=False, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def array_sha256(a: np.ndarray) -> str:
    """SHA-256 of an array's values as stored: C order, little-endian element bytes.

    This is the ``sha256`` attribute of every array dataset. For the fixed-length string
    dataset ``/joint_names`` the elements are the NUL-padded fixed-width UTF-8 bytes.
    """
    a = np.asarray(a)
    if a.dtype.kind in "biuf":
        a = a.astype(a.dtype.newbyteorder("<"), copy=False)
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


# --------------------------------------------------------------------------------------
# The layout: one table used by the writer, the reader, read_header and the docs
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _DS:
    name: str  # HDF5 path
    kind: str  # "f8", "u1" or "str"
    units: str
    description: str
    compress: bool = False


_DATASETS: tuple[_DS, ...] = (
    _DS("/joint_names", "str", "-",
        "names of the arm joints, in the order of the last axis of every q dataset "
        "(fixed-length UTF-8 strings)"),
    _DS("/manipulation/x", "f8", "m",
        "x coordinates of the cell centres in the target frame B (x forward); "
        "uniformly spaced, increasing, same spacing as y"),
    _DS("/manipulation/y", "f8", "m",
        "y coordinates of the cell centres in the target frame B (y left); "
        "uniformly spaced, increasing, same spacing as x"),
    _DS("/manipulation/feasible", "u1", "-",
        "R_m, shape (nx, ny): 1 when some arm configuration satisfies EPMC for a "
        "manipulation point of interest at the cell centre (x[i], y[j], 0) in B, else 0",
        compress=True),
    _DS("/manipulation/q", "f8", "rad",
        "witness arm configuration, shape (nx, ny, nq), joints in /joint_names order; "
        "satisfies EPMC at the cell centre; finite exactly where feasible, NaN elsewhere",
        compress=True),
    _DS("/manipulation/quality", "f8", "-",
        "quality score of the witness, shape (nx, ny); finite where feasible, NaN elsewhere",
        compress=True),
    _DS("/manipulation/moving", "u1", "-",
        "shape (nq,), /joint_names order: 1 for the joints R_m's witnesses solve over (the "
        "chain from arm_mount to the tool), 0 for joints held at their stow values "
        "(schema 2)"),
    _DS("/observation/x", "f8", "m",
        "x coordinates of the cell centres (TROI centres) in the target frame B "
        "(x forward); uniformly spaced, increasing, same spacing as y"),
    _DS("/observation/y", "f8", "m",
        "y coordinates of the cell centres (TROI centres) in the target frame B "
        "(y left); uniformly spaced, increasing, same spacing as x"),
    _DS("/observation/r", "f8", "m",
        "TROI disc radii, one layer per radius, strictly increasing; a radius between two "
        "layers must be looked up in the next larger layer"),
    _DS("/observation/feasible", "u1", "-",
        "R_o, shape (nr, nx, ny): 1 when some arm configuration satisfies NSV for a TROI "
        "disc of radius r[k] centred at the cell centre (x[i], y[j], 0) in B, else 0",
        compress=True),
    _DS("/observation/q", "f8", "rad",
        "witness arm configuration, shape (nr, nx, ny, nq), joints in /joint_names order; "
        "satisfies NSV at the cell centre; finite exactly where feasible, NaN elsewhere",
        compress=True),
    _DS("/observation/quality", "f8", "-",
        "quality score of the witness, shape (nr, nx, ny); finite where feasible, NaN "
        "elsewhere",
        compress=True),
    _DS("/observation/moving", "u1", "-",
        "shape (nq,), /joint_names order: 1 for the joints R_o's witnesses solve over (the "
        "chain to the camera; all 0 for a camera fixed to the body), 0 for joints held at "
        "their stow values (schema 2)"),
)
_SINCE_2 = ("/manipulation/moving", "/observation/moving")  # absent from schema 1 files
_TEXTS = (
    ("/robot/urdf", "the full URDF text the map was built from (UTF-8)"),
    ("/robot/toml", "the full TOML robot parameters the map was built from (UTF-8)"),
)
_GROUPS = {
    "/robot": "the robot description the map was built from; robot_sha256 = sha256 of "
              "UTF-8(urdf + NUL + toml)",
    "/manipulation": "manipulation map R_m on a grid of MPOI positions in the target frame "
                     "B",
    "/observation": "observation map R_o on a grid of TROI centres in the target frame "
                    "B, one layer per TROI radius",
    "/build": "build statistics (attribute stats_json, a JSON object)",
}
_ROOT_DESCRIPTION = (
    "reachmap inverse-reachability maps (R_m, R_o) of one mobile manipulator, one layer per "
    "target height; "
    "format documented in docs/map-format.md"
)


class _Invalid(Exception):
    """Internal: the map content breaks the schema (``where`` names the dataset)."""

    def __init__(self, where: str, msg: str) -> None:
        super().__init__(f"{where}: {msg}")
        self.where, self.msg = where, msg

    def under(self, prefix: str) -> _Invalid:
        """The same error for the dataset inside the layer group ``prefix``."""
        return _Invalid(prefix + self.where if self.where.startswith("/") else
                        f"{prefix} {self.where}", self.msg) if prefix else self


# --------------------------------------------------------------------------------------
# Content validation (shared by save_map and load_map)
# --------------------------------------------------------------------------------------


def _check_grid(name: str, v: np.ndarray) -> float:
    if v.ndim != 1 or v.shape[0] < 2:
        raise _Invalid(name, f"must be a 1-D array of at least 2 cell centres, got shape "
                             f"{v.shape}")
    if not np.isfinite(v).all():
        raise _Invalid(name, "contains non-finite values")
    d = np.diff(v)
    if (d <= 0).any():
        raise _Invalid(name, "cell centres are not strictly increasing")
    h = (v[-1] - v[0]) / (v.shape[0] - 1)
    if (np.abs(d - h) > _SPACING_RTOL * h).any():
        raise _Invalid(name, "cell centres are not uniformly spaced")
    return float(h)


def _check_feasible(name: str, v: np.ndarray) -> None:
    if ((v != 0) & (v != 1)).any():
        raise _Invalid(name, "values other than 0 and 1")


def _first(mask: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(mask)[0])


def _check_witness(group: str, feas: np.ndarray, q: np.ndarray | None,
                   quality: np.ndarray) -> None:
    f = feas.astype(bool)
    if q is not None:  # None: witnesses not read (load_map(witnesses=False))
        fin = np.isfinite(q)
        bad = f & ~fin.all(axis=-1)
        if bad.any():
            raise _Invalid(f"{group}/q", f"not finite at feasible cell {_first(bad)} "
                                         f"({int(bad.sum())} cells)")
        bad = ~f & ~np.isnan(q).all(axis=-1)
        if bad.any():
            raise _Invalid(f"{group}/q", f"not NaN at infeasible cell {_first(bad)} "
                                         f"({int(bad.sum())} cells)")
    bad = f & ~np.isfinite(quality)
    if bad.any():
        raise _Invalid(f"{group}/quality", f"not finite at feasible cell {_first(bad)}")
    bad = ~f & ~np.isnan(quality)
    if bad.any():
        raise _Invalid(f"{group}/quality", f"not NaN at infeasible cell {_first(bad)}")


def _check_shape(name: str, v: np.ndarray, shape: tuple[int, ...]) -> None:
    if v.shape != shape:
        raise _Invalid(name, f"has shape {v.shape}, expected {shape}")


def _check_arrays(a: dict[str, np.ndarray], nq: int, witnesses: bool = True) -> None:
    """Check shapes and values of the arrays of one map, keyed by dataset name (without
    ``witnesses``, the q arrays hold only their stored shape with nq = 0 and are not
    checked)."""
    for g in ("/manipulation", "/observation"):
        hx = _check_grid(f"{g}/x", a[f"{g}/x"])
        hy = _check_grid(f"{g}/y", a[f"{g}/y"])
        if abs(hx - hy) > _SPACING_RTOL * hx:
            raise _Invalid(f"{g}/y", f"spacing {hy} m differs from the x spacing {hx} m "
                                     "(cells must be square)")
    r = a["/observation/r"]
    if r.ndim != 1 or r.shape[0] < 1:
        raise _Invalid("/observation/r", f"must be a non-empty 1-D array, got shape {r.shape}")
    if not np.isfinite(r).all() or (r <= 0).any():
        raise _Invalid("/observation/r", "radii must be finite and > 0")
    if (np.diff(r) <= 0).any():
        raise _Invalid("/observation/r", "radii are not strictly increasing")
    nx, ny = a["/manipulation/x"].shape[0], a["/manipulation/y"].shape[0]
    _check_shape("/manipulation/feasible", a["/manipulation/feasible"], (nx, ny))
    _check_shape("/manipulation/q", a["/manipulation/q"], (nx, ny, nq if witnesses else 0))
    _check_shape("/manipulation/quality", a["/manipulation/quality"], (nx, ny))
    nx, ny = a["/observation/x"].shape[0], a["/observation/y"].shape[0]
    nr = r.shape[0]
    _check_shape("/observation/feasible", a["/observation/feasible"], (nr, nx, ny))
    _check_shape("/observation/q", a["/observation/q"], (nr, nx, ny,
                                                         nq if witnesses else 0))
    _check_shape("/observation/quality", a["/observation/quality"], (nr, nx, ny))
    for g in ("/manipulation", "/observation"):
        if f"{g}/moving" in a:
            _check_shape(f"{g}/moving", a[f"{g}/moving"], (nq,))
            _check_feasible(f"{g}/moving", a[f"{g}/moving"])
    for g in ("/manipulation", "/observation"):
        _check_feasible(f"{g}/feasible", a[f"{g}/feasible"])
        _check_witness(g, a[f"{g}/feasible"], a[f"{g}/q"] if witnesses else None,
                       a[f"{g}/quality"])


def _check_joint_names(names: tuple[str, ...]) -> None:
    if len(names) == 0:
        raise _Invalid("/joint_names", "no joint names")
    for n in names:
        if not isinstance(n, str) or not n or "\0" in n:
            raise _Invalid("/joint_names", f"invalid joint name {n!r}")
    if len(set(names)) != len(names):
        raise _Invalid("/joint_names", "duplicate joint names")


def _check_iso8601(s: str) -> None:
    try:
        datetime.fromisoformat(s[:-1] + "+00:00" if s.endswith("Z") else s)
    except ValueError:
        raise _Invalid("created_utc", f"not an ISO 8601 date-time: {s!r}") from None


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, (tuple, set, frozenset)):
        return list(o)
    raise TypeError(f"{type(o).__name__} is not JSON-serialisable")


def _to_json(name: str, obj: Any) -> str:
    try:
        return json.dumps(obj, default=_json_default, allow_nan=False, sort_keys=True,
                          ensure_ascii=False)
    except (TypeError, ValueError) as e:
        raise _Invalid(name, f"cannot be stored as JSON ({e})") from None


def _reject_constant(c: str) -> Any:
    raise ValueError(f"non-standard JSON constant {c}")


def _from_json(name: str, s: str) -> dict[str, Any]:
    try:
        v = json.loads(s, parse_constant=_reject_constant)
    except ValueError as e:
        raise _Invalid(name, f"is not valid JSON ({e})") from None
    if not isinstance(v, dict):
        raise _Invalid(name, f"must be a JSON object, got {type(v).__name__}")
    return v


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------


def _package_version() -> str:
    import sys
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("reachmap")
    except PackageNotFoundError:
        pass

    return str(getattr(sys.modules.get("reachmap"), "__version__", "unknown"))


def _real(name: str, v: Any) -> np.ndarray:
    a = np.asarray(v)
    if a.dtype.kind not in "biuf":
        raise _Invalid(name, f"must be a real numeric array, got dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype="<f8")


def _bits(name: str, v: Any) -> np.ndarray:
    a = np.asarray(v)
    if a.dtype.kind not in "biu":
        raise _Invalid(name, f"must be a boolean array, got dtype {a.dtype}")
    _check_feasible(name, a)
    return np.ascontiguousarray(a, dtype=np.uint8)


def _prepare(m: ReachMap) -> tuple[dict[str, Any], dict[str, np.ndarray], str]:
    """Validate ``m`` and return (root attributes, arrays by dataset name, stats JSON)."""
    if not isinstance(m, ReachMap):
        raise _Invalid("map", f"expected a ReachMap, got {type(m).__name__}")
    if m.schema_version != SCHEMA_VERSION:
        raise _Invalid("schema_version", f"the map says {m.schema_version}, this writer "
                       f"writes only version {SCHEMA_VERSION} (use dataclasses.replace(m, "
                       f"schema_version={SCHEMA_VERSION}) after checking it)")
    for k in ("robot", "robot_sha256", "urdf_text", "toml_text", "created_utc",
              "reachmap_version"):
        if not isinstance(getattr(m, k), str):
            raise _Invalid(k, f"must be a str, got {type(getattr(m, k)).__name__}")
    if not m.robot:
        raise _Invalid("robot", "empty robot name")
    for k in ("urdf_text", "toml_text"):
        t = getattr(m, k)
        if "\0" in t:
            raise _Invalid(k, "contains a NUL character")
        try:
            t.encode("utf-8")
        except UnicodeEncodeError:
            raise _Invalid(k, "cannot be encoded as UTF-8") from None
    digest = robot_sha256(m.urdf_text, m.toml_text)
    if m.robot_sha256 != digest:
        raise _Invalid("robot_sha256", f"{m.robot_sha256!r} is not the sha256 of urdf_text "
                       f"+ NUL + toml_text ({digest}); compute it with "
                       "reachmap.io.hdf5.robot_sha256")
    if not isinstance(m.config, dict):
        raise _Invalid("config", f"must be a dict, got {type(m.config).__name__}")
    if not isinstance(m.extra, dict):
        raise _Invalid("extra", f"must be a dict, got {type(m.extra).__name__}")
    if not isinstance(m.collision_checked, (bool, np.bool_)):
        raise _Invalid("collision_checked", "must be a bool")
    th = m.target_height
    if (isinstance(th, (bool, np.bool_)) or not isinstance(th, (int, float, np.integer,
                                                                np.floating))
            or not math.isfinite(float(th))):
        raise _Invalid("target_height", f"must be a finite number [m], got {th!r}")
    names = tuple(m.joint_names)
    _check_joint_names(names)
    created = m.created_utc or datetime.now(timezone.utc).isoformat(timespec="seconds")
    _check_iso8601(created)
    mm, om = m.manipulation, m.observation
    arrays = {
        "/manipulation/x": _real("/manipulation/x", mm.x),
        "/manipulation/y": _real("/manipulation/y", mm.y),
        "/manipulation/feasible": _bits("/manipulation/feasible", mm.feasible),
        "/manipulation/q": _real("/manipulation/q", mm.q),
        "/manipulation/quality": _real("/manipulation/quality", mm.quality),
        "/observation/x": _real("/observation/x", om.x),
        "/observation/y": _real("/observation/y", om.y),
        "/observation/r": _real("/observation/r", om.r),
        "/observation/feasible": _bits("/observation/feasible", om.feasible),
        "/observation/q": _real("/observation/q", om.q),
        "/observation/quality": _real("/observation/quality", om.quality),
    }
    _check_arrays(arrays, len(names))
    arrays["/manipulation/moving"] = _moving("/manipulation/moving", mm.moving, len(names))
    arrays["/observation/moving"] = _moving("/observation/moving", om.moving, len(names))
    width = max(len(n.encode("utf-8")) for n in names)
    arrays["/joint_names"] = np.array([n.encode("utf-8") for n in names],
                                      dtype=h5py.string_dtype("utf-8", width))
    attrs = {
        "schema_version": np.int64(SCHEMA_VERSION),
        "robot": m.robot,
        "robot_sha256": digest,
        "config_json": _to_json("config", m.config),
        "created_utc": created,
        "reachmap_version": m.reachmap_version or _package_version(),
        "collision_checked": np.uint8(bool(m.collision_checked)),
        "frame": FRAME,
        "units": UNITS,
        "description": _ROOT_DESCRIPTION,
    }
    stats = _to_json("extra", m.extra)
    attrs["attrs_sha256"] = attrs_sha256(attrs, stats)
    return attrs, arrays, stats


def _moving(name: str, v: np.ndarray | None, nq: int) -> np.ndarray:
    """A map's ``moving`` mask as stored: uint8 (nq,) (None: every joint moves)."""
    if v is None:
        return np.ones(nq, dtype=np.uint8)
    a = np.asarray(v)
    if a.shape != (nq,) or a.dtype.kind not in "bui":
        raise _Invalid(name, f"must be {nq} booleans (one per joint), got shape {a.shape} "
                             f"and dtype {a.dtype}")
    return _bits(name, a.astype(bool))


def _chunks(shape: tuple[int, ...], itemsize: int) -> tuple[int, ...]:
    """Chunk shape of about ``_CHUNK_BYTES``: whole trailing axes, split the leading ones."""
    chunk = list(shape)
    for ax in range(len(shape)):
        trailing = math.prod(chunk[ax + 1:]) * itemsize
        if chunk[ax] * trailing <= _CHUNK_BYTES:
            break
        chunk[ax] = max(1, min(shape[ax], _CHUNK_BYTES // trailing))
        if trailing <= _CHUNK_BYTES:
            break
    return tuple(chunk)


@dataclass
class _Layer:
    """One layer as written: where (``""``: the root of a one-layer file, else
    ``/height_<k>``), its group attributes (several layers only), arrays and stats."""

    prefix: str
    height: float
    arrays: dict[str, np.ndarray]
    stats: str
    attrs: dict[str, Any] | None = None


def _prepare_all(m: ReachMap | MapStack) -> tuple[dict[str, Any], list[_Layer], str]:
    """Validate a map or a stack: (root attributes, the layers, stats JSON of ``/build``)."""
    if isinstance(m, MapStack):
        layers = m.layers
    elif isinstance(m, ReachMap):
        layers = (m,)
    else:
        raise _Invalid("map", f"expected a ReachMap or a MapStack, got {type(m).__name__}")
    prepared = []
    for k, lm in enumerate(layers):
        try:
            prepared.append(_prepare(lm))
        except _Invalid as e:
            raise (e.under(_LAYER.format(k=k)) if len(layers) > 1 else e) from None
    if len(layers) == 1:
        attrs, arrays, stats = prepared[0]
        h = float(layers[0].target_height)
        attrs["target_height"] = np.float64(h)
        return attrs, [_Layer("", h, arrays, stats)], stats
    root = dict(prepared[0][0])
    root_stats = "{}"
    root["attrs_sha256"] = attrs_sha256(root, root_stats)
    out = []
    for k, (lm, (attrs, arrays, stats)) in enumerate(zip(layers, prepared, strict=True)):
        g: dict[str, Any] = {
            "target_height": np.float64(float(lm.target_height)),
            "created_utc": attrs["created_utc"],
            "reachmap_version": attrs["reachmap_version"],
            "description": f"the maps R_m and R_o for targets on the plane z = "
                           f"{float(lm.target_height):g} m above the ground the body stands on"
                           f" (layer {k} of {len(layers)})",
        }
        if attrs["config_json"] != root["config_json"]:
            g["config_json"] = attrs["config_json"]
        g["attrs_sha256"] = layer_attrs_sha256(g, stats)
        out.append(_Layer(_LAYER.format(k=k), float(lm.target_height), arrays, stats, g))
    return root, out, root_stats


def _write_array(f: h5py.File, name: str, a: np.ndarray, spec: _DS) -> None:
    kw: dict[str, Any] = {}
    if spec.compress:
        kw.update(compression="gzip", compression_opts=_GZIP_LEVEL, shuffle=True)
    d = f.create_dataset(name, data=a, dtype=a.dtype, chunks=_chunks(a.shape, a.dtype.itemsize),
                         fletcher32=True, **kw)
    d.attrs["units"] = spec.units
    d.attrs["description"] = spec.description
    d.attrs["sha256"] = array_sha256(a)


_HEIGHTS_SPEC = _DS(_HEIGHTS, "f8", "m",
                    "target heights of the layers, ascending: the targets of layer k lie on the "
                    "plane z = target_heights[k] above the ground the body stands on (schema 3)")


def _encode(m: ReachMap | MapStack, attrs: dict[str, Any], layers: list[_Layer],
            stats: str) -> bytes:
    """The complete HDF5 file image, built in memory (HDF5 core driver, nothing on disk).

    Building in memory keeps every disk error (ENOSPC, EFBIG, EIO) in plain Python
    writes, where it is a clean OSError, instead of inside HDF5, which does not recover
    well from failed writes (a file it cannot flush can crash the interpreter at exit).
    """
    first = m.layers[0] if isinstance(m, MapStack) else m
    name = f"reachmap-image-{os.getpid()}-{id(m)}.h5"
    with h5py.File(name, "w", driver="core", backing_store=False, libver=_LIBVER) as f:
        for k, v in attrs.items():
            f.attrs[k] = v
        f.require_group("/robot").attrs["description"] = _GROUPS["/robot"]
        f.require_group("/build").attrs["description"] = _GROUPS["/build"]
        for (tname, desc), text in zip(_TEXTS, (first.urdf_text, first.toml_text), strict=True):
            # Compact layout: the heap reference (with the text length) lives in the
            # checksummed object header; the text itself is covered by robot_sha256.
            d = _compact_text(f, tname, text)
            d.attrs["units"] = "-"
            d.attrs["description"] = desc
        _write_array(f, "/joint_names", layers[0].arrays["/joint_names"], _DATASETS[0])
        _write_array(f, _HEIGHTS, np.array([ly.height for ly in layers], dtype="<f8"),
                     _HEIGHTS_SPEC)
        for ly in layers:
            if ly.attrs is not None:
                grp = f.require_group(ly.prefix)
                for k, v in ly.attrs.items():
                    grp.attrs[k] = v
            for g in ("/manipulation", "/observation", "/build"):
                f.require_group(ly.prefix + g).attrs["description"] = _GROUPS[g]
            for spec in _DATASETS[1:]:
                _write_array(f, ly.prefix + spec.name, ly.arrays[spec.name], spec)
            f[ly.prefix + "/build"].attrs["stats_json"] = ly.stats
        f["/build"].attrs["stats_json"] = stats
        f.flush()
        return f.id.get_file_image()


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view[: 1 << 24])
        view = view[n:]


def _compact_text(f: h5py.File, name: str, text: str) -> h5py.Dataset:
    """Create a scalar variable-length UTF-8 string dataset with compact layout."""
    parent, _, leaf = name.rpartition("/")
    tid = h5py.h5t.py_create(h5py.string_dtype("utf-8"), logical=True)
    sid = h5py.h5s.create(h5py.h5s.SCALAR)
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_layout(h5py.h5d.COMPACT)
    d = h5py.Dataset(h5py.h5d.create(f.require_group(parent or "/").id, leaf.encode("utf-8"),
                                     tid, sid, dcpl=dcpl))
    d[()] = text
    return d


def _fsync_dir(p: str) -> None:
    fd = os.open(p, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


_H5_ERRNO = re.compile(r"errno = (\d+)")
_H5_MSG = re.compile(r"error message = '([^']*)'")


def _reason(e: BaseException) -> str:
    """A short one-line reason for an exception (h5py messages are long)."""
    if isinstance(e, OSError):
        if e.errno and not isinstance(e, FileExistsError):
            return e.strerror or os.strerror(e.errno)
        s = str(e)
        m = _H5_MSG.search(s)
        if m:
            return m.group(1)
        m = _H5_ERRNO.search(s)
        if m:
            return os.strerror(int(m.group(1)))
    else:
        s = f"{type(e).__name__}: {e}" if not isinstance(e, _Invalid) else str(e)
    s = " ".join(s.split())
    return s if len(s) <= 200 else s[:197] + "..."


def save_map(m: ReachMap | MapStack, path: str | os.PathLike[str], *,
             overwrite: bool = True) -> Path:
    """Write ``m`` to ``path`` atomically and return the path.

    A :class:`ReachMap` (or a one-layer :class:`MapStack`) is written as a one-layer file
    (the schema-2 layout plus its target height); a stack of several layers as one group
    ``/height_<k>`` per layer, the robot shared at the root (``docs/map-format.md``).

    The map is validated first (the same checks as :func:`load_map`) and encoded in
    memory, then written to a temporary file in the target directory, fsynced, renamed
    onto ``path`` (``os.replace``) and the directory fsynced. On any failure, including
    disk full and ``KeyboardInterrupt``, the temporary file is removed and an existing
    file at ``path`` is left untouched.

    ``created_utc`` and ``reachmap_version`` are filled in when empty. ``robot_sha256``
    must equal :func:`robot_sha256` of the two texts.

    Raises:
        MapFormatError: ``m`` does not follow the schema (the message names the field).
        MapWriteError: the file cannot be written (the message names the file), or it
            exists and ``overwrite`` is false.
    """
    target = Path(os.fspath(path))
    try:
        attrs, layers, stats = _prepare_all(m)
    except _Invalid as e:
        raise MapFormatError(f"{target}: cannot save map: {e}") from None
    if target.is_symlink():
        dest = Path(os.path.realpath(target))
    else:
        dest = target
    if dest.is_dir():
        raise MapWriteError(f"{target}: cannot write map: is a directory")
    if not overwrite and (dest.exists() or dest.is_symlink()):
        raise MapWriteError(f"{target}: cannot write map: file exists (overwrite=False)")
    parent = dest.parent
    try:
        old_mode = stat.S_IMODE(os.stat(dest).st_mode)
    except OSError:
        old_mode = 0o666 & ~_umask()
    try:
        image = _encode(m, attrs, layers, stats)
    except ReachmapError:
        raise
    except Exception as e:  # h5py may raise anything
        raise MapWriteError(f"{target}: cannot write map: {_reason(e)}") from None
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{dest.name}.", suffix=".tmp")
    except OSError as e:
        raise MapWriteError(f"{target}: cannot write map in directory {str(parent)!r}: "
                            f"{_reason(e)}") from None
    done = False
    try:
        try:
            _write_all(fd, image)
            os.fchmod(fd, old_mode)
            os.fsync(fd)
        finally:
            os.close(fd)
        if overwrite:
            os.replace(tmp, dest)
        else:
            _link_no_clobber(tmp, dest)
        done = True
    except BaseException as e:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        except OSError:  # pragma: no cover - nothing more we can do
            pass
        if isinstance(e, ReachmapError):
            raise
        if isinstance(e, Exception):
            raise MapWriteError(f"{target}: cannot write map: {_reason(e)}") from None
        raise
    finally:
        if done:
            try:
                _fsync_dir(str(parent))
            except OSError:  # some file systems cannot fsync a directory
                pass
    return target


def _link_no_clobber(tmp: str, dest: Path) -> None:
    """Move ``tmp`` to ``dest`` unless ``dest`` exists (atomically where hard links work)."""
    try:
        os.link(tmp, dest)
    except FileExistsError:
        raise MapWriteError(f"{dest}: cannot write map: file exists (overwrite=False)") from None
    except OSError as e:
        if e.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.ENOSYS,
                           errno.EMLINK):
            raise
        if dest.exists():
            raise MapWriteError(
                f"{dest}: cannot write map: file exists (overwrite=False)") from None
        os.replace(tmp, dest)
        return
    os.unlink(tmp)


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------

_SIGNATURE = b"\x89HDF\r\n\x1a\n"


@contextmanager
def _open(p: Path) -> Iterator[h5py.File]:
    """Open ``p`` read-only, turning every failure into a one-line MapFormatError."""
    if not p.exists():
        raise MapFormatError(f"{p}: no such map file")
    if p.is_dir():
        raise MapFormatError(f"{p}: is a directory, not a map file")
    try:
        f = h5py.File(p, "r")
    except Exception as e:  # h5py raises OSError, sometimes others
        raise MapFormatError(f"{p}: {_open_failure(p, e)}") from None
    try:
        _check_global_heaps(p)
    except BaseException:
        f.close()
        raise
    try:
        yield f
    finally:
        try:
            f.close()
        except Exception:  # nothing to report at close
            pass


_GCOL = b"GCOL\x01\x00\x00\x00"


def _check_global_heaps(p: Path) -> None:
    """Check the structure of the file's global heap collections before HDF5 parses them.

    Variable-length strings live in global heap collections, the one HDF5 metadata block
    without a checksum, and HDF5 can loop forever on a corrupted one (an object of
    index 0 and size 0). Each collection (signature ``GCOL``, version 1) must be tiled
    exactly by its objects, ending with the free-space object; otherwise the file is
    reported as corrupted. Only files whose superblock uses 8-byte lengths are checked
    (what h5py writes).
    """
    try:
        with open(p, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size < 16:
                return
            with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                _walk_global_heaps(p, buf, size)
    except (OSError, ValueError) as e:
        raise MapFormatError(f"{p}: cannot read the file: {_reason(e)}") from None


def _walk_global_heaps(p: Path, buf: mmap.mmap, size: int) -> None:
    if buf[:8] != _SIGNATURE:
        return
    version = buf[8]
    length_size = buf[14] if version in (0, 1) else buf[10]
    if length_size != 8:
        return
    start = buf.find(_GCOL)
    while start >= 0:
        coll = struct.unpack_from("<Q", buf, start + 8)[0]
        end = start + coll
        if 4096 <= coll and end <= size and coll % 8 == 0:  # else not a heap (HDF5 errors)
            pos = start + 16
            seen: set[int] = set()
            while pos < end:
                if pos + 16 > end:
                    break  # tail too small for an object header: free space
                idx, _refs, _res, n = struct.unpack_from("<HHIQ", buf, pos)
                if idx == 0:
                    if n != end - pos:
                        raise MapFormatError(f"{p}: corrupted HDF5 global heap (string "
                                             f"storage) at byte {pos}")
                    break
                need = 16 + (n + 7) // 8 * 8
                if idx in seen or pos + need > end:
                    raise MapFormatError(f"{p}: corrupted HDF5 global heap (string storage) "
                                         f"at byte {pos}")
                seen.add(idx)
                pos += need
        start = buf.find(_GCOL, start + 8)


def _open_failure(p: Path, e: BaseException) -> str:
    try:
        size = p.stat().st_size
        with open(p, "rb") as fh:
            head = fh.read(len(_SIGNATURE))
    except OSError as oe:
        return f"cannot read the file: {_reason(oe)}"
    if size == 0:
        return "empty file, not an HDF5 map"
    if head != _SIGNATURE:
        return "not an HDF5 file"
    return f"truncated or corrupted HDF5 file ({_reason(e)})"


def _attr(f: h5py.File, name: str, kind: str, required: bool = True) -> Any:
    if name not in f.attrs:
        if required:
            raise _Invalid(name, "missing root attribute")
        return None
    v = f.attrs[name]
    if kind == "str":
        if isinstance(v, bytes):
            v = v.decode("utf-8")
        if not isinstance(v, str):
            raise _Invalid(name, f"root attribute must be a string, got {type(v).__name__}")
        _check_utf8(name, v)
        return v
    if kind == "int":
        if np.ndim(v) != 0 or isinstance(v, (bool, np.bool_)) or not isinstance(
                v, (int, np.integer)):
            raise _Invalid(name, f"root attribute must be an integer, got {v!r}")
        return int(v)
    if kind == "bool":
        if np.ndim(v) != 0 or not isinstance(v, (bool, np.bool_, int, np.integer)) or int(
                v) not in (0, 1):
            raise _Invalid(name, f"root attribute must be 0 or 1, got {v!r}")
        return bool(v)
    raise AssertionError(kind)  # pragma: no cover


def _get(f: h5py.File, name: str, what: str) -> Any:
    try:
        exists = name in f
    except Exception:
        exists = False
    if not exists:
        raise _Invalid(name, f"missing {what}")
    try:
        return f[name]
    except Exception as e:
        raise _Invalid(name, f"cannot open {what} (file corrupted?): {_reason(e)}") from None


def _check_utf8(name: str, v: str) -> None:
    """h5py decodes invalid UTF-8 with surrogate escapes; treat that as corruption."""
    try:
        v.encode("utf-8")
    except UnicodeEncodeError:
        raise _Invalid(name, "text is not valid UTF-8 (file corrupted)") from None


def _dataset(f: h5py.File, name: str) -> h5py.Dataset:
    obj = _get(f, name, "dataset")
    if not isinstance(obj, h5py.Dataset):
        raise _Invalid(name, "is not a dataset")
    return obj


def _group(f: h5py.File, name: str) -> h5py.Group:
    obj = _get(f, name, "group")
    if not isinstance(obj, h5py.Group):
        raise _Invalid(name, "is not a group")
    return obj


def _read_array(f: h5py.File, spec: _DS, prefix: str = "") -> np.ndarray:
    """Read and check dataset ``prefix + spec.name`` (errors name ``spec.name``; the
    caller adds the prefix)."""
    try:
        d = _dataset(f, prefix + spec.name)
    except _Invalid as e:
        raise _Invalid(spec.name, e.msg) from None
    dt = d.dtype
    if spec.kind == "f8":
        ok = dt.kind == "f" and dt.itemsize == 8
        want = "float64"
    elif spec.kind == "u1":
        ok = dt.kind == "u" and dt.itemsize == 1 and h5py.check_enum_dtype(dt) is None
        want = "uint8"
    else:
        info = h5py.check_string_dtype(dt)
        ok = info is not None and info.length is not None
        want = "fixed-length UTF-8 string"
    if not ok:
        raise _Invalid(spec.name, f"has dtype {dt}, expected {want}")
    if d.ndim == 0:
        raise _Invalid(spec.name, "is a scalar, expected an array")
    try:
        a = d[()]
    except Exception as e:  # h5py raises OSError on filter/checksum failure
        raise _Invalid(spec.name, f"cannot read data, checksum or decompression failed "
                                  f"({_reason(e)})") from None
    digest = d.attrs.get("sha256")
    if isinstance(digest, bytes):
        digest = digest.decode("ascii", "replace")
    if not isinstance(digest, str):
        raise _Invalid(spec.name, "missing 'sha256' attribute")
    if array_sha256(a) != digest:
        raise _Invalid(spec.name, "data does not match its sha256 checksum (file corrupted)")
    if spec.kind == "f8":
        return np.ascontiguousarray(a, dtype=np.float64)
    if spec.kind == "u1":
        return np.ascontiguousarray(a, dtype=np.uint8)
    return a


def _read_text(f: h5py.File, name: str) -> str:
    d = _dataset(f, name)
    info = h5py.check_string_dtype(d.dtype)
    if info is None or d.shape != ():
        raise _Invalid(name, f"must be a scalar string, got dtype {d.dtype} shape {d.shape}")
    try:
        v = d[()]
    except Exception as e:
        raise _Invalid(name, f"cannot read text ({_reason(e)})") from None
    if isinstance(v, bytes):
        try:
            v = v.decode("utf-8")
        except UnicodeDecodeError:
            raise _Invalid(name, "text is not valid UTF-8 (file corrupted)") from None
    if not isinstance(v, str):
        raise _Invalid(name, f"must be a string, got {type(v).__name__}")
    return v


def _rebuild_hint(robot: str | None, p: Path) -> str:
    return _REBUILD.format(robot=robot or "NAME", path=p)


def _witness_placeholder(f: h5py.File, spec: _DS, nq: int, prefix: str = "") -> np.ndarray:
    """An empty stand-in (..., 0) for a witness array that is not read: its stored shape
    less the joint axis, which must be nq long."""
    try:
        shape = tuple(_dataset(f, prefix + spec.name).shape)
    except _Invalid as e:
        raise _Invalid(spec.name, e.msg) from None
    if len(shape) < 1 or shape[-1] != nq:
        raise _Invalid(spec.name, f"has shape {shape}, expected a last axis of {nq} joints")
    return np.full(shape[:-1] + (0,), np.nan)


def _stamp(p: Path) -> tuple[int, int, int, int]:
    """What identifies the file's content between two reads: device, inode, size, mtime."""
    st = p.stat()
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


class LazyWitnesses:
    """The witness configurations of one map, read from its file one row at a time.

    ``load_map(path, witnesses="lazy")`` puts one of these in ``ManipulationMap.q`` and
    ``ObservationMap.q``: a command that reports a few witnesses (``reachmap plan``) reads
    those rows only, not the whole array (most of the file). Each row read is checked: the
    file is the one that was loaded (same inode, size and modification time), its chunk
    passes HDF5's Fletcher-32 checksum (a flipped byte fails the read), and the row is
    finite exactly where the map is feasible (NaN elsewhere). The SHA-256 of the whole
    array is *not* recomputed here: ``np.asarray(q)`` reads and checks the whole array as
    an eager :func:`load_map` does (and ``reachmap info`` checks every array).

    Index with one row, ``q[i, j]`` (R_m) or ``q[k, i, j]`` (R_o): a (nq,) float64 array
    [rad] (NaN where infeasible).
    """

    def __init__(self, path: Path, name: str, shape: tuple[int, ...],
                 feasible: np.ndarray) -> None:
        self.path = path
        self.name = name
        self.shape = tuple(int(n) for n in shape)
        self.ndim = len(self.shape)
        self.dtype = np.dtype(np.float64)
        self._feasible = feasible
        self._stamp = _stamp(path)

    def __len__(self) -> int:
        return self.shape[0]

    def __repr__(self) -> str:
        return f"LazyWitnesses({str(self.path)!r}, {self.name!r}, shape={self.shape})"

    def _check_file(self) -> None:
        try:
            now = _stamp(self.path)
        except OSError as e:
            raise MapFormatError(f"{self.path}: cannot read the witnesses any more "
                                 f"({e.strerror or e})") from None
        if now != self._stamp:
            raise MapFormatError(f"{self.path}: the file changed since it was loaded; load "
                                 "it again")

    def __getitem__(self, index: Any) -> np.ndarray:
        idx = index if isinstance(index, tuple) else (index,)
        if (len(idx) != self.ndim - 1
                or not all(isinstance(i, (int, np.integer)) and not isinstance(i, bool)
                           for i in idx)):
            raise TypeError(f"{self.name}: lazy witnesses are read one row at a time "
                            f"({self.ndim - 1} integer indices); load the map with "
                            "witnesses=True for whole arrays")
        cell = tuple(int(i) for i in idx)
        for i, n in zip(cell, self.shape, strict=False):
            if not -n <= i < n:
                raise IndexError(f"{self.name}: index {cell} out of range for shape "
                                 f"{self.shape[:-1]}")
        self._check_file()
        with _open(self.path) as f:
            try:
                row = np.asarray(_dataset(f, self.name)[cell], dtype=np.float64)
            except MapFormatError:
                raise
            except Exception as e:  # h5py raises OSError on a checksum failure
                raise MapFormatError(f"{self.path}: {self.name}: cannot read the witness at "
                                     f"{cell}, checksum or decompression failed "
                                     f"({_reason(e)})") from None
        feasible = bool(self._feasible[cell])
        if feasible and not np.isfinite(row).all():
            raise MapFormatError(f"{self.path}: {self.name}: not finite at feasible cell {cell}")
        if not feasible and not np.isnan(row).all():
            raise MapFormatError(f"{self.path}: {self.name}: not NaN at infeasible cell {cell}")
        return row

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        """The whole array, read and checked as an eager load checks it (SHA-256)."""
        self._check_file()
        spec = next(s for s in _DATASETS if self.name.endswith(s.name))
        prefix = self.name[: len(self.name) - len(spec.name)]
        with _open(self.path) as f:
            try:
                a = _read_array(f, spec, prefix)
            except _Invalid as e:
                raise MapFormatError(f"{self.path}: {e.under(prefix)}") from None
        if a.shape != self.shape:
            raise MapFormatError(f"{self.path}: {self.name} has shape {a.shape}, expected "
                                 f"{self.shape}")
        g = self.name.rsplit("/", 1)[0]
        try:
            _check_witness(g, self._feasible, a, np.where(self._feasible, 0.0, np.nan))
        except _Invalid as e:
            raise MapFormatError(f"{self.path}: {e}") from None
        return a if dtype is None else a.astype(dtype)


@dataclass
class _Root:
    """What a file's root says, shared by its layers (read and checked by :func:`_root`)."""

    version: int
    s: dict[str, str]
    collision: bool
    stats: str
    urdf: str
    toml: str
    names: tuple[str, ...]
    heights: tuple[float, ...]
    layered: bool  # several layers in /height_<k> groups


def _root(f: h5py.File, p: Path, expected_sha256: str | None, force: bool) -> _Root:
    version = _attr(f, "schema_version", "int", required=False)
    if version is None:
        raise _Invalid("schema_version", "missing root attribute (not a reachmap map file?)")
    robot = _attr(f, "robot", "str", required=False)
    if version not in READABLE_SCHEMAS and not force:
        raise MapMismatchError(
            f"{p}: map was written with map schema version {version}, but this reachmap "
            f"reads schema versions {', '.join(map(str, READABLE_SCHEMAS))}; rebuild it with "
            f"`{_rebuild_hint(robot, p)}` (or pass force=True to try anyway)")
    s = {k: _attr(f, k, "str") for k in _ROOT_STR_ATTRS}
    robot = s["robot"]
    collision = _attr(f, "collision_checked", "bool")
    stats = _stats(f, "/build")
    digest = _attr(f, "attrs_sha256", "str")
    covered = {**s, "schema_version": version, "collision_checked": collision}
    if attrs_sha256(covered, stats) != digest:
        raise _Invalid("attrs_sha256", "root attributes do not match their checksum "
                                       "(file corrupted or edited)")
    sha = s["robot_sha256"]
    if not _SHA_RE.fullmatch(sha):
        raise _Invalid("robot_sha256", f"not a lowercase hex SHA-256: {sha!r}")
    if expected_sha256 is not None and sha != expected_sha256.strip().lower() and not force:
        raise MapMismatchError(
            f"{p}: map was built for another robot description (robot_sha256 {sha[:12]}..., "
            f"expected {expected_sha256[:12]}...); rebuild it with "
            f"`{_rebuild_hint(robot, p)}` (or pass force=True to use it anyway)")
    if not robot:
        raise _Invalid("robot", "empty robot name")
    _check_iso8601(s["created_utc"])
    _from_json("config_json", s["config_json"])

    urdf = _read_text(f, "/robot/urdf")
    toml = _read_text(f, "/robot/toml")
    if robot_sha256(urdf, toml) != sha:
        raise _Invalid("/robot", "robot_sha256 does not match the stored URDF and TOML "
                                 "texts (file corrupted or edited)")
    raw = _read_array(f, _DATASETS[0])
    if raw.ndim != 1:
        raise _Invalid("/joint_names", f"must be 1-D, got shape {raw.shape}")
    try:
        names = tuple(n.decode("utf-8") for n in raw.tolist())
    except UnicodeDecodeError:
        raise _Invalid("/joint_names", "not valid UTF-8") from None
    _check_joint_names(names)
    # schema 3 (and a forced newer file that has them): the height axis
    if version in (1, 2) or (version not in READABLE_SCHEMAS and _HEIGHTS not in f):
        return _Root(version, s, collision, stats, urdf, toml, names, (0.0,), False)
    hs = _read_array(f, _HEIGHTS_SPEC)
    _check_heights(hs)
    heights = tuple(float(v) for v in hs)
    if len(heights) == 1:
        th = _float_attr(f, "/", "target_height")
        if th != heights[0]:
            raise _Invalid("target_height", f"root attribute {th!r} differs from "
                                            f"{_HEIGHTS}[0] = {heights[0]!r}")
    return _Root(version, s, collision, stats, urdf, toml, names, heights, len(heights) > 1)


def _check_heights(hs: np.ndarray) -> None:
    if hs.ndim != 1 or hs.shape[0] < 1:
        raise _Invalid(_HEIGHTS, f"must be a non-empty 1-D array, got shape {hs.shape}")
    if not np.isfinite(hs).all():
        raise _Invalid(_HEIGHTS, "contains non-finite values")
    if not (np.diff(hs) > HEIGHT_TOL).all():
        raise _Invalid(_HEIGHTS, f"heights {hs.tolist()} are not ascending more than "
                                 f"{HEIGHT_TOL:g} m apart")


def _float_attr(f: h5py.File, group: str, name: str) -> float:
    g = f[group]
    if name not in g.attrs:
        raise _Invalid(name if group == "/" else f"{group} {name}",
                       "missing attribute" if group != "/" else "missing root attribute")
    v = g.attrs[name]
    if (np.ndim(v) != 0 or isinstance(v, (bool, np.bool_))
            or not isinstance(v, (float, np.floating)) or not math.isfinite(float(v))):
        raise _Invalid(name if group == "/" else f"{group} {name}",
                       f"must be a finite float64 scalar, got {v!r}")
    return float(v)


def _stats(f: h5py.File, group: str) -> str:
    b = _group(f, group)
    if "stats_json" not in b.attrs:
        raise _Invalid(group, "missing attribute stats_json")
    stats = b.attrs["stats_json"]
    if not isinstance(stats, str):
        raise _Invalid(group, "attribute stats_json must be a string")
    _check_utf8(f"{group} stats_json", stats)
    return stats


def _group_str(g: h5py.Group, name: str, required: bool = True) -> str | None:
    if name not in g.attrs:
        if required:
            raise _Invalid(f"{g.name} {name}", "missing attribute")
        return None
    v = g.attrs[name]
    if isinstance(v, bytes):
        v = v.decode("utf-8")
    if not isinstance(v, str):
        raise _Invalid(f"{g.name} {name}", f"attribute must be a string, got {type(v).__name__}")
    _check_utf8(f"{g.name} {name}", v)
    return v


def _load_layer(f: h5py.File, p: Path, root: _Root, k: int,
                witnesses: bool | str) -> ReachMap:
    """Read and check layer k of the file (its arrays and, in a several-layer file, its
    group's attributes)."""
    version, names = root.version, root.names
    if root.layered:
        prefix = _LAYER.format(k=k)
        g = _group(f, prefix)
        th = _float_attr(f, prefix, "target_height")
        if th != root.heights[k]:
            raise _Invalid(f"{prefix} target_height", f"{th!r} differs from {_HEIGHTS}[{k}] "
                                                      f"= {root.heights[k]!r}")
        ga = {n: _group_str(g, n, required=n != "config_json") for n in LAYER_ATTRS_COVERED}
        stats = _stats(f, prefix + "/build")
        digest = _group_str(g, "attrs_sha256")
        if layer_attrs_sha256(ga, stats) != digest:
            raise _Invalid(f"{prefix} attrs_sha256", "layer attributes do not match their "
                                                     "checksum (file corrupted or edited)")
        created, rversion = ga["created_utc"], ga["reachmap_version"]
        assert created is not None and rversion is not None
        _check_iso8601(created)
        cj = ga["config_json"] if ga["config_json"] is not None else root.s["config_json"]
        config = _from_json(f"{prefix} config_json", cj)
        extra = _from_json(f"{prefix}/build stats_json", stats)
    else:
        prefix = ""
        th = root.heights[0]
        created, rversion = root.s["created_utc"], root.s["reachmap_version"]
        config = _from_json("config_json", root.s["config_json"])
        extra = _from_json("/build stats_json", root.stats)

    skip: tuple[str, ...] = () if witnesses is True else ("/manipulation/q", "/observation/q")
    if version == 1:  # schema 1 files have no moving masks: every joint moves
        skip += _SINCE_2
    try:
        a = {spec.name: _read_array(f, spec, prefix) for spec in _DATASETS[1:]
             if spec.name not in skip}
        for spec in _DATASETS[1:]:
            if spec.name in _SINCE_2 and version == 1:
                a[spec.name] = np.ones(len(names), dtype=np.uint8)
            elif spec.name in skip:
                a[spec.name] = _witness_placeholder(f, spec, len(names), prefix)
        _check_arrays(a, len(names), witnesses is True)
    except _Invalid as e:
        raise e.under(prefix) from None
    if witnesses == "lazy":
        for grp in ("/manipulation", "/observation"):
            shape = tuple(f[f"{prefix}{grp}/q"].shape)
            a[f"{grp}/q"] = LazyWitnesses(p, f"{prefix}{grp}/q", shape,
                                          a[f"{grp}/feasible"].astype(bool))

    return ReachMap(
        robot=root.s["robot"],
        robot_sha256=root.s["robot_sha256"],
        urdf_text=root.urdf,
        toml_text=root.toml,
        config=config,
        joint_names=names,
        manipulation=ManipulationMap(
            x=a["/manipulation/x"],
            y=a["/manipulation/y"],
            feasible=a["/manipulation/feasible"].astype(bool),
            q=a["/manipulation/q"],
            quality=a["/manipulation/quality"],
            moving=a["/manipulation/moving"].astype(bool),
        ),
        observation=ObservationMap(
            x=a["/observation/x"],
            y=a["/observation/y"],
            r=a["/observation/r"],
            feasible=a["/observation/feasible"].astype(bool),
            q=a["/observation/q"],
            quality=a["/observation/quality"],
            moving=a["/observation/moving"].astype(bool),
        ),
        collision_checked=root.collision,
        created_utc=created,
        reachmap_version=rversion,
        schema_version=version,
        extra=extra,
        target_height=th,
    )


def _pick(p: Path, heights: tuple[float, ...], height: float | None) -> int:
    """The layer index for ``height`` (None: the only layer; several layers need one)."""
    if height is None:
        if len(heights) > 1:
            hs = ", ".join(f"{h:.2f}" for h in heights)
            raise InputError(f"{p}: the map has {len(heights)} target-height layers ({hs} m): "
                             "give the height of the targets (load_map(path, height=H), "
                             "--height H) or read them all with load_stack")
        return 0
    try:
        return layer_index(heights, height)
    except InputError as e:
        raise InputError(f"{p}: {e}") from None


def _read(path: str | os.PathLike[str], witnesses: bool | str,
          body: Any) -> Any:
    """Open ``path`` and run ``body(f, p)``, turning every failure into a one-line
    MapFormatError naming the file."""
    if witnesses not in (True, False, "lazy"):
        raise InputError(f"witnesses must be True, False or 'lazy', got {witnesses!r}")
    p = Path(os.fspath(path))
    if witnesses == "lazy":
        p = p.resolve()
    with _open(p) as f:
        try:
            return body(f, p)
        except _Invalid as e:
            raise MapFormatError(f"{p}: {e}") from None
        except ReachmapError:
            raise
        except Exception as e:  # any h5py/numpy failure is a format error
            raise MapFormatError(f"{p}: cannot read map ({_reason(e)})") from None


def load_map(path: str | os.PathLike[str], height: float | None = None, *,
             expected_sha256: str | None = None, force: bool = False,
             witnesses: bool | str = True) -> ReachMap:
    """Read and fully validate one layer of a map file.

    All data of the layer is read eagerly, so checksum failures surface here. Checked: the
    file is HDF5; ``schema_version`` is one of :data:`~reachmap.maps.READABLE_SCHEMAS`
    (schema 1: every joint moving; schemas 1 and 2: one layer at target height 0); the
    stored ``robot_sha256`` matches the stored URDF + TOML texts and, when given,
    ``expected_sha256``; every dataset is present with the right dtype, consistent shape
    and matching ``sha256``; x/y uniformly spaced, increasing and square; r increasing;
    feasible only 0/1; q (and quality) finite exactly where feasible, NaN elsewhere.

    Args:
        path: the map file.
        height: target height [m] of the layer to read: the layer within
            :data:`~reachmap.maps.HEIGHT_TOL` of it (never a nearest layer farther away).
            None: the file's only layer; a file of several layers needs it (or
            :func:`load_stack`).
        expected_sha256: the :func:`robot_sha256` of the robot description in use; the
            map must have been built from it.
        force: load even if the schema version or the robot description differs (the
            file must still be readable with the current layout).
        witnesses: read the witness configurations ``q`` (most of the file). False: the
            maps' ``q`` arrays are empty stand-ins of shape (..., 0), neither read nor
            checked (their shapes are); for what needs only feasibility and quality
            (``reachmap info``, ``prob``, ``classify``), several times faster.
            ``"lazy"``: each ``q`` is a :class:`LazyWitnesses` that reads one witness
            row at a time from the file when asked (checked by its chunk's Fletcher-32
            and against ``feasible``; ``reachmap plan``: it reports two or three).

    Raises:
        MapFormatError: unreadable, truncated, corrupted or malformed file (the message
            names the file and the dataset or attribute at fault).
        MapMismatchError: other schema version or other robot description (with the
            ``reachmap build`` command that rebuilds the map).
        InputError: ``height`` is not within the tolerance of a layer, or is missing for a
            file of several layers (the message names the layers).
    """
    def body(f: h5py.File, p: Path) -> ReachMap:
        root = _root(f, p, expected_sha256, force)
        return _load_layer(f, p, root, _pick(p, root.heights, height), witnesses)

    return _read(path, witnesses, body)


def load_stack(path: str | os.PathLike[str], *, expected_sha256: str | None = None,
               force: bool = False, witnesses: bool | str = True) -> MapStack:
    """Read and validate every layer of a map file as a :class:`~reachmap.maps.MapStack`
    (a one-layer file, and every schema 1 or 2 file, gives a stack of one layer).

    Arguments and errors as :func:`load_map` (every layer is checked as it checks one).
    """
    def body(f: h5py.File, p: Path) -> MapStack:
        root = _root(f, p, expected_sha256, force)
        return MapStack(tuple(_load_layer(f, p, root, k, witnesses)
                              for k in range(len(root.heights))))

    return _read(path, witnesses, body)


def read_header(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Cheap summary of a map file for ``reachmap info``: attributes and shapes only.

    Does not read the large arrays and does not validate the schema (so it also works on
    files of another schema version); items missing from the file are ``None``.

    Returns a dict with keys ``path``, ``file_size`` [bytes], ``schema_version``,
    ``schema_supported`` (bool), ``robot``, ``robot_sha256``, ``created_utc``,
    ``reachmap_version``, ``collision_checked``, ``frame``, ``units``, ``config`` (dict),
    ``attrs_intact`` (whether the root attributes match ``attrs_sha256``; ``None`` when
    that cannot be checked),
    ``build`` (dict), ``joint_names`` (list), ``manipulation`` and ``observation`` (dicts
    with ``nx``, ``ny``, ``x_range``, ``y_range`` [m], ``resolution`` [m], and ``r`` [m]
    for the observation map; of layer 0 in a several-layer file), ``target_heights``
    (list [m]; ``[0.0]`` for schema 1 and 2 files, None when unreadable), ``layers`` (one
    dict per layer: ``target_height`` [m], ``group`` (``"/"`` or ``"/height_<k>"``),
    ``manipulation``, ``observation`` as above, ``build`` (dict or None)) and ``datasets``
    (HDF5 path -> dict of ``shape``, ``dtype``, ``chunks``, ``compression``,
    ``fletcher32``, ``units``, ``description``).

    Raises:
        MapFormatError: the file cannot be read as HDF5 or an attribute cannot be parsed.
    """
    p = Path(os.fspath(path))
    with _open(p) as f:
        try:
            return _header(f, p)
        except _Invalid as e:
            raise MapFormatError(f"{p}: {e}") from None
        except Exception as e:
            raise MapFormatError(f"{p}: cannot read map header ({_reason(e)})") from None


def _header(f: h5py.File, p: Path) -> dict[str, Any]:
    h: dict[str, Any] = {"path": str(p), "file_size": p.stat().st_size}
    h["schema_version"] = _attr(f, "schema_version", "int", required=False)
    h["schema_supported"] = h["schema_version"] in READABLE_SCHEMAS
    for k in ("robot", "robot_sha256", "created_utc", "reachmap_version", "frame", "units"):
        h[k] = _attr(f, k, "str", required=False)
    h["collision_checked"] = _attr(f, "collision_checked", "bool", required=False)
    cj = _attr(f, "config_json", "str", required=False)
    h["config"] = None if cj is None else _from_json("config_json", cj)
    h["build"] = None
    stats = None
    b = f.get("/build")
    if isinstance(b, h5py.Group) and "stats_json" in b.attrs:
        stats = _str_or_none(b.attrs["stats_json"])
        h["build"] = None if stats is None else _from_json("/build stats_json", stats)
    digest = _attr(f, "attrs_sha256", "str", required=False)
    covered = {k: h.get(k) for k in ATTRS_COVERED}
    covered["config_json"] = cj
    h["attrs_intact"] = (None if digest is None or stats is None
                         or any(v is None for v in covered.values())
                         else attrs_sha256(covered, stats) == digest)
    jn = f.get("/joint_names")
    h["joint_names"] = (None if not isinstance(jn, h5py.Dataset)
                        else [str(s) for s in jn.asstr()[()].tolist()])
    datasets: dict[str, Any] = {}

    def visit(name: str, obj: Any) -> None:
        if isinstance(obj, h5py.Dataset):
            datasets["/" + name] = {
                "shape": tuple(obj.shape),
                "dtype": str(obj.dtype),
                "chunks": obj.chunks,
                "compression": obj.compression,
                "fletcher32": bool(obj.fletcher32),
                "units": _str_or_none(obj.attrs.get("units")),
                "description": _str_or_none(obj.attrs.get("description")),
            }

    f.visititems(visit)
    h["datasets"] = datasets
    heights: list[float] | None = [0.0]
    if h["schema_version"] not in (1, 2):
        d = f.get(_HEIGHTS)
        heights = (np.asarray(d[()], dtype=np.float64).tolist()
                   if isinstance(d, h5py.Dataset) and d.ndim == 1 and d.shape[0] >= 1 else None)
    h["target_heights"] = heights
    layers = []
    for k, th in enumerate(heights or [None]):
        prefix = _LAYER.format(k=k) if heights is not None and len(heights) > 1 else ""
        ly: dict[str, Any] = {"target_height": th, "group": prefix or "/"}
        for g in ("manipulation", "observation"):
            ly[g] = _grid_info(f, f"{prefix}/{g}", g == "observation")
        ly["build"] = h["build"]
        if prefix:
            b = f.get(f"{prefix}/build")
            st = (_str_or_none(b.attrs.get("stats_json")) if isinstance(b, h5py.Group)
                  else None)
            ly["build"] = None if st is None else _from_json(f"{prefix}/build stats_json", st)
        layers.append(ly)
    h["layers"] = layers
    h["manipulation"], h["observation"] = layers[0]["manipulation"], layers[0]["observation"]
    return h


def _grid_info(f: h5py.File, g: str, radii: bool) -> dict[str, Any]:
    info: dict[str, Any] = {}
    for ax in ("x", "y"):
        d = f.get(f"{g}/{ax}")
        if isinstance(d, h5py.Dataset) and d.ndim == 1 and d.shape[0] >= 1:
            v = np.asarray(d[()], dtype=np.float64)
            info[f"n{ax}"] = int(v.shape[0])
            info[f"{ax}_range"] = (float(v[0]), float(v[-1]))
            if ax == "x":
                info["resolution"] = float(v[1] - v[0]) if len(v) > 1 else None
        else:
            info[f"n{ax}"] = None
            info[f"{ax}_range"] = None
            if ax == "x":
                info["resolution"] = None
    if radii:
        d = f.get(f"{g}/r")
        info["r"] = (np.asarray(d[()], dtype=np.float64).tolist()
                     if isinstance(d, h5py.Dataset) and d.ndim == 1 else None)
    return info


def _str_or_none(v: Any) -> str | None:
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    return v if isinstance(v, str) else None
