"""The sweep file (``SWEEP.toml``): a base robot, the sweep's grid and a set of designs.

Format (every key: ``docs/sweeps.md``)::

    robot = "spot_z1"            # a built-in name or a TOML path (relative to this file)
    resolution = 0.03            # cell size [m]
    r = [0.25]                   # TROI radii of the maps [m], evenly spaced
    target_heights = [0.0]       # optional [m]; seed, samples, collision optional too
    [grid]                       # every combination is one design
    "camera.fx" = [600.0, 924.0, 3000.0]
    "camera.fy" = "camera.fx"    # a string naming another parameter ties it
    "tool.length" = [0.2, 0.3]

or, instead of ``[grid]``, explicit designs: ``[[design]]`` tables of ``parameter =
value``. A *parameter* is a dotted path of the robot TOML (``camera.fx``, ``task.delta``,
``body_height``, ``tool.length`` of a ``[tool]`` mount, ``locked_joints.J``...), with
``P[i]`` for one component of a list value (``tool.xyz[2]``). The built-in robots
generate their URDF (:mod:`reachmap.model.urdfgen`): their torch, hand camera and (for
``spot_z1``) arm mount and legs are *generated parameters* (:data:`GENERATED`), for which
the design's URDF is generated again; ``body_height`` of ``spot_z1`` also regenerates the
legs, so that the feet stay on the ground.

Each design has a stable id ``NNN-HHHHHHHH``: its index in the sweep and the first 8 hex
digits of the SHA-256 of its parameters (canonical JSON, numbers as floats), its robot
texts (the TOML rewritten with its values; the URDF, generated or read) and its
:class:`~reachmap.model.registry.RobotSource` (mounts resolved), or the one-line error that
made it unusable (a design that cannot be made is a failed design, not a failed sweep).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import sys
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from reachmap.config import CameraMount, TaskConfig, ToolMount
from reachmap.errors import ConfigError, ReachmapError, choices
from reachmap.model.mounts import toml_value

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SWEEP_KEYS = ("robot", "resolution", "r", "grid", "design", "target_heights", "seed",
              "samples", "collision", "description")
"""The top-level keys of a sweep file."""

MAX_DESIGNS = 10_000
"""Largest number of designs a sweep may have (a guard against a grid typo)."""

GENERATED: dict[str, dict[str, tuple[str, str]]] = {
    "spot_z1": {
        "tool.length": ("torch", "length"),
        "tool.radius": ("torch", "radius"),
        "camera.pitch_deg": ("torch", "camera_pitch_deg"),
        "camera.link_xyz": ("torch", "camera_xyz"),
        "arm_mount_xyz": ("spot", "arm_mount_xyz"),
    },
    "b1_z1": {
        "tool.length": ("torch", "length"),
        "tool.radius": ("torch", "radius"),
        "camera.pitch_deg": ("torch", "camera_pitch_deg"),
        "camera.link_xyz": ("torch", "camera_xyz"),
    },
}
"""Generated parameters of the built-in robots: parameter -> (spec, field) of
:class:`~reachmap.model.urdfgen.TorchSpec` (``"torch"``: torch length and tube radius [m]
from the Z1 flange, camera pitch from the torch axis [deg], camera housing centre in
``link06`` [m]) or :class:`~reachmap.model.urdfgen.SpotSpec` (``"spot"``: the Z1 base on
Spot's body [m]). A design that sets one gets a URDF generated with it. ``spot_z1``'s
``body_height`` (a TOML key) also sets ``SpotSpec.body_height`` (the legs)."""

_GEN_BODY_HEIGHT = ("spot_z1",)  # built-ins whose legs are generated for body_height

_INDEX = re.compile(r"^(?P<base>[^\[\]]+)\[(?P<i>\d+)\]$")


@dataclass(frozen=True)
class Design:
    """One design of a sweep.

    Attributes:
        index: position in the sweep (0-based; grid order: the first parameter varies
            slowest).
        id: ``f"{index:03d}-{digest}"``.
        digest: first 8 hex digits of the SHA-256 of :attr:`params` (:func:`params_digest`);
            the part of the id that does not depend on the order.
        params: parameter -> value, every swept parameter (ties resolved), in the sweep's
            order; a list value for a list parameter.
        toml_text: the robot TOML with the values written in.
        urdf_text: the URDF generated for the design (generated parameters), or None: the
            file the TOML's ``urdf`` key names.
        source: the design's robot (mounts resolved), None when :attr:`error` is set.
        error: why the design could not be made (one line), or None.
    """

    index: int
    id: str
    digest: str
    params: dict[str, Any]
    toml_text: str
    urdf_text: str | None = None
    source: Any = None  # RobotSource | None (imported lazily: the model layer is heavy)
    error: str | None = None

    @property
    def ok(self) -> bool:
        """The design was made (it has a robot to build)."""
        return self.error is None


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file.

    Attributes:
        text: the sweep file as read (copied to ``DIR/sweep.toml``).
        where: where it came from (a path, for messages).
        robot: the base robot as given (a built-in name or a TOML path).
        robot_toml: the base robot's TOML text.
        resolution: cell size [m].
        radii: TROI radii [m], ascending, evenly spaced, shape (nr,).
        heights: target heights [m], ascending, shape (nh,); default (0.0,).
        seed, samples: the builder's random seed and forward samples (None: the
            :class:`~reachmap.builder.BuildConfig` defaults).
        collision: check witnesses for collisions.
        parameters: every swept parameter, in the file's order (ties included).
        ties: parameter -> the parameter it is tied to.
        designs: the designs, by index.
    """

    text: str
    where: str
    robot: str
    robot_toml: str
    resolution: float
    radii: tuple[float, ...]
    heights: tuple[float, ...] = (0.0,)
    seed: int | None = None
    samples: int | None = None
    collision: bool = True
    parameters: tuple[str, ...] = ()
    ties: dict[str, str] = field(default_factory=dict)
    designs: tuple[Design, ...] = ()

    def build_config(self) -> Any:
        """The :class:`~reachmap.builder.BuildConfig` of every design."""
        from reachmap.builder import BuildConfig
        from reachmap.config import GridConfig

        r = self.radii
        step = round(r[1] - r[0], 10) if len(r) > 1 else GridConfig().r_step
        kw: dict[str, Any] = {"collision": self.collision}
        if self.seed is not None:
            kw["seed"] = self.seed
        if self.samples is not None:
            kw["n_samples"] = self.samples
        return BuildConfig(grid=GridConfig(resolution=self.resolution, r_min=r[0],
                                           r_max=r[-1], r_step=step), **kw)

    def design(self, key: str | int) -> Design:
        """A design by index, id or digest.

        Raises:
            ConfigError: no such design (the valid ids named).
        """
        for d in self.designs:
            if key in (d.index, d.id, d.digest):
                return d
        raise ConfigError(f"{self.where}: no design {key!r}; valid: "
                          f"{choices(d.id for d in self.designs)}")


# --------------------------------------------------------------------------- values


def _canon(v: Any) -> Any:
    """A value in canonical JSON form: numbers as floats, lists element-wise."""
    if isinstance(v, bool) or isinstance(v, str):
        return v
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, (list, tuple)):
        return [_canon(x) for x in v]
    return v


def params_digest(params: dict[str, Any]) -> str:
    """First 8 hex digits of the SHA-256 of ``params`` (sorted keys, numbers as floats)."""
    text = json.dumps({k: _canon(v) for k, v in params.items()}, sort_keys=True,
                      separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def format_value(v: Any) -> str:
    """A parameter value as text (CSV cells, titles): numbers with ``repr``-like
    precision (``%.10g``), lists in brackets."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return f"{v:.10g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    return str(v)


def _like(v: Any, base: Any) -> Any:
    """``v`` in the type of ``base``: an int where the base is an int and ``v`` whole
    (image sizes), a float where the base is a float; lists element-wise."""
    if isinstance(v, (list, tuple)) and isinstance(base, (list, tuple)):
        return [_like(x, b) for x, b in zip(v, base, strict=False)] + list(v[len(base):])
    if isinstance(v, bool) or isinstance(base, bool):
        return v
    if isinstance(base, int) and isinstance(v, float) and v.is_integer():
        return int(v)
    if isinstance(base, float) and isinstance(v, int):
        return float(v)
    return v


# ------------------------------------------------------------------- TOML rewriting

_HEADER = re.compile(r'^\s*\[\s*(?P<name>[A-Za-z0-9_-]+|"[^"]*")\s*\]\s*(#.*)?$')
_KEYLINE = re.compile(r'^(?P<lead>\s*(?P<key>[A-Za-z0-9_-]+|"[^"]*")\s*=\s*)(?P<rest>.*)$')


def _unquote(k: str) -> str:
    return json.loads(k) if k.startswith('"') else k


def _split_comment(rest: str) -> tuple[str, str]:
    """(value, comment) of the text after ``=`` on one line (a ``#`` outside strings
    starts the comment)."""
    quote = ""
    i = 0
    while i < len(rest):
        c = rest[i]
        if quote:
            if c == "\\" and quote == '"':
                i += 2
                continue
            if c == quote:
                quote = ""
        elif c in "\"'":
            quote = c
        elif c == "#":
            return rest[:i].rstrip(), rest[i:]
        i += 1
    return rest.rstrip(), ""


def _set_path(d: dict[str, Any], path: str, v: Any) -> None:
    table, _, key = path.rpartition(".")
    if table:
        d.setdefault(table, {})[key] = v
    else:
        d[key] = v


def set_toml_values(text: str, updates: dict[str, Any], header: str = "",
                    where: str = "robot TOML") -> str:
    """The TOML ``text`` with the values at dotted paths ``updates`` replaced (or added),
    comments and layout kept; ``header`` becomes comment lines at the top.

    Paths are ``key`` (top level) or ``table.key`` (a robot TOML has one level of tables).
    A key the text does not have is added to its table (a table the text does not have
    is appended). The result is checked by parsing it: if a value could not be replaced
    line by line (a value spanning lines, a dotted or inline-table key) the whole TOML is
    written anew from the parsed values, without the comments.

    Raises:
        ConfigError: ``text`` is not valid TOML, or a value cannot be written.
    """
    try:
        want = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{where}: not valid TOML: {err}") from err
    for p, v in updates.items():
        _set_path(want, p, v)
    lines = text.splitlines()
    table = ""
    done: set[str] = set()
    last_line: dict[str, int] = {}  # table -> index of its last key line (or its header)
    first_table = len(lines)
    out: list[str] = []
    for line in lines:
        mh = _HEADER.match(line)
        mk = None if mh else _KEYLINE.match(line)
        if mh:
            table = _unquote(mh.group("name"))
            first_table = min(first_table, len(out))
            last_line[table] = len(out)
        elif mk:
            key = _unquote(mk.group("key"))
            path = f"{table}.{key}" if table else key
            last_line[table] = len(out)
            if path in updates:
                _, comment = _split_comment(mk.group("rest"))
                line = mk.group("lead") + toml_value(updates[path]) + (
                    "  " + comment if comment else "")
                done.add(path)
        out.append(line)
    # keys the text does not have: after the last key of their table (tables appended)
    inserts: dict[int, list[str]] = {}
    appended: dict[str, list[str]] = {}
    for p, v in updates.items():
        if p in done:
            continue
        table, _, key = p.rpartition(".")
        kv = f"{_key(key)} = {toml_value(v)}"
        if not table:
            at = min(last_line.get("", -1) + 1, first_table)
            inserts.setdefault(at, []).append(kv)
        elif table in last_line:
            inserts.setdefault(last_line[table] + 1, []).append(kv)
        else:
            appended.setdefault(table, []).append(kv)
    for at in sorted(inserts, reverse=True):
        out[at:at] = inserts[at]
    for t, kvs in appended.items():
        out += ["", f"[{_key(t)}]", *kvs]
    head = [f"# {ln}" if ln else "#" for ln in header.splitlines()]
    new = "\n".join(head + out) + "\n"
    try:
        ok = tomllib.loads(new) == want
    except tomllib.TOMLDecodeError:
        ok = False
    if not ok:
        from reachmap.model.mounts import dump_toml

        new = dump_toml(want, header)
    return new


def _key(k: str) -> str:
    return k if re.match(r"^[A-Za-z0-9_-]+$", k) else json.dumps(k, ensure_ascii=False)


# ---------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class _Base:
    """The base robot: its TOML (text, parsed), folder, built-in name and URDF."""

    name: str  # the built-in name, or "" for a TOML path
    toml_text: str
    toml: dict[str, Any]
    toml_dir: Path
    where: str

    @property
    def generated(self) -> dict[str, tuple[str, str]]:
        return GENERATED.get(self.name, {})


def _leaves(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        p = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_leaves(v, p + "."))
        else:
            out[p] = v
    return out


def _spec_defaults() -> dict[str, Any]:
    from reachmap.model.urdfgen import SpotSpec, TorchSpec

    return {"torch": TorchSpec(), "spot": SpotSpec()}


def base_values(base: _Base) -> dict[str, Any]:
    """Every parameter of the base robot with its value (``None``: a key the TOML may
    have but does not give, which then takes its default)."""
    vals: dict[str, Any] = dict(_leaves(base.toml))
    task = base.toml.get("task", {})
    if isinstance(task, dict):
        dflt = TaskConfig()
        for f in fields(TaskConfig):
            vals.setdefault(f"task.{f.name}", getattr(dflt, f.name))
    tool = base.toml.get("tool")
    if isinstance(tool, dict):
        for f in fields(ToolMount):
            vals.setdefault(f"tool.{f.name}", None)
    cam = base.toml.get("camera")
    if isinstance(cam, dict) and "parent" in cam:
        for k in CameraMount.KEYS:
            vals.setdefault(f"camera.{k}", None)
    if base.generated:
        specs = _spec_defaults()
        for p, (s, f) in base.generated.items():
            v = getattr(specs[s], f)
            vals[p] = list(v) if isinstance(v, tuple) else v
    return vals


def _check_parameter(p: str, valid: dict[str, Any], where: str) -> None:
    m = _INDEX.match(p)
    if m:
        b = m.group("base")
        if b not in valid:
            _check_parameter(b, valid, where)
        bv = valid[b]
        if not isinstance(bv, list):
            raise ConfigError(f"{where}: parameter {p!r}: {b!r} is not a list, it has no "
                              f"components")
        if int(m.group("i")) >= len(bv):
            raise ConfigError(f"{where}: parameter {p!r}: {b!r} has {len(bv)} components "
                              f"(indices 0..{len(bv) - 1})")
        return
    if p not in valid:
        raise ConfigError(f"{where}: parameter {p!r} does not exist in the robot; valid: "
                          f"{choices(valid)} (P[i] for a component of a list)")


def _param_base(p: str, valid: dict[str, Any]) -> Any:
    """The base value of parameter ``p`` (a component for ``P[i]``)."""
    m = _INDEX.match(p)
    if m:
        return valid[m.group("base")][int(m.group("i"))]
    return valid[p]


def _check_value(p: str, v: Any, valid: dict[str, Any], where: str) -> Any:
    """A value of ``p`` as TOML gives it, checked for its shape (a list parameter takes a
    list of the base's length); returns it in the base's type."""
    base = _param_base(p, valid)
    if isinstance(v, dict):
        raise ConfigError(f"{where}: parameter {p!r}: a value must be a number, a string, "
                          f"true/false or a list, got a table")
    if isinstance(base, list):
        if (not isinstance(v, list) or len(v) != len(base)
                or any(isinstance(x, (list, dict)) for x in v)):
            raise ConfigError(f"{where}: parameter {p!r} takes {len(base)} values (a list), "
                              f"got {format_value(v)}; sweep one component as '{p}[i]'")
    elif isinstance(v, list) and base is not None:
        raise ConfigError(f"{where}: parameter {p!r} takes one value, got the list "
                          f"{format_value(v)}")
    if isinstance(v, float) and not math.isfinite(v):
        raise ConfigError(f"{where}: parameter {p!r}: {v!r} is not a finite number")
    return _like(v, base) if base is not None else v


# ----------------------------------------------------------------------- the file


def _number(d: dict[str, Any], key: str, where: str) -> float:
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{where}: {key} must be a finite number, got {v!r}")
    return float(v)


def _numbers(d: dict[str, Any], key: str, where: str) -> tuple[float, ...]:
    v = d[key]
    vs = v if isinstance(v, list) else [v]
    if not vs or any(isinstance(x, bool) or not isinstance(x, (int, float))
                     or not math.isfinite(x) for x in vs):
        raise ConfigError(f"{where}: {key} must be a number or a non-empty list of numbers "
                          f"[m], got {v!r}")
    return tuple(float(x) for x in vs)


def _int_or_none(d: dict[str, Any], key: str, where: str, lo: int) -> int | None:
    if key not in d:
        return None
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ConfigError(f"{where}: {key} must be an integer >= {lo}, got {v!r}")
    return v


def _radii(d: dict[str, Any], where: str) -> tuple[float, ...]:
    if "r" not in d:
        raise ConfigError(f"{where}: missing key 'r' (the TROI radii [m], e.g. r = [0.25])")
    r = _numbers(d, "r", where)
    if any(x <= 0 for x in r) or any(b <= a for a, b in zip(r, r[1:], strict=False)):
        raise ConfigError(f"{where}: r must be ascending radii > 0 [m], got {list(r)}")
    if len(r) > 2:
        step = r[1] - r[0]
        if any(abs((b - a) - step) > 1e-9 for a, b in zip(r, r[1:], strict=False)):
            raise ConfigError(f"{where}: r must be evenly spaced (the R_o layers are built "
                              f"radius after radius), got {list(r)}")
    return r


def _heights(d: dict[str, Any], where: str) -> tuple[float, ...]:
    if "target_heights" not in d:
        return (0.0,)
    from reachmap.builder.jobs import check_heights

    h = _numbers(d, "target_heights", where)
    try:
        return check_heights(h)
    except ConfigError as err:
        raise ConfigError(f"{where}: target_heights: {err}") from err


def _read_base(robot: str, sweep_dir: Path, where: str) -> _Base:
    from reachmap.model.registry import BUILTIN, robot_toml_path

    if robot in BUILTIN:
        path, _ = robot_toml_path(robot)
        name = robot
    elif robot.endswith(".toml"):
        path = Path(robot) if Path(robot).is_absolute() else sweep_dir / robot
        name = ""
    else:
        raise ConfigError(f"{where}: robot {robot!r}: valid: {choices(BUILTIN)} or a "
                          f"PATH.toml (relative to the sweep file)")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"{where}: cannot read robot file {path}: "
                          f"{err.strerror or err}") from err
    try:
        toml = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from err
    return _Base(name, text, toml, path.parent, str(path))


def _values_of(p: str, raw: Any, valid: dict[str, Any], where: str) -> list[Any]:
    """The values of a [grid] entry (a list, or one value)."""
    base = _param_base(p, valid)
    if isinstance(raw, list) and (not isinstance(base, list)
                                  or (raw and all(isinstance(x, list) for x in raw))):
        if not raw:
            raise ConfigError(f"{where}: [grid] {p!r} has no values")
        return [_check_value(p, v, valid, where) for v in raw]
    if isinstance(base, list) and isinstance(raw, list):
        raise ConfigError(f"{where}: [grid] {p!r} takes {len(base)} values per design: give "
                          f"a list of lists (e.g. [{format_value(base)}]), or sweep one "
                          f"component as '{p}[i]'")
    return [_check_value(p, raw, valid, where)]


def _resolve_ties(params: dict[str, Any], ties: dict[str, str], valid: dict[str, Any],
                  where: str) -> dict[str, Any]:
    out = dict(params)
    for p in ties:
        seen = [p]
        q = ties[p]
        while q in ties:
            if q in seen:
                raise ConfigError(f"{where}: ties form a cycle: {' -> '.join(seen + [q])}")
            seen.append(q)
            q = ties[q]
        v = out[q] if q in out else _param_base(q, valid)
        if v is None:
            raise ConfigError(f"{where}: {p!r} is tied to {q!r}, which the robot does not "
                              f"give (set {q!r} in the sweep)")
        out[p] = _check_value(p, v, valid, where)
    return out


def _tie(p: str, raw: Any, valid: dict[str, Any], where: str) -> str | None:
    """The parameter a string value ties ``p`` to, or None for a literal string."""
    if not isinstance(raw, str):
        return None
    if raw in valid or _INDEX.match(raw):
        _check_parameter(raw, valid, where)
        if raw == p:
            raise ConfigError(f"{where}: {p!r} is tied to itself")
        return raw
    return None


def _grid_designs(grid: dict[str, Any], valid: dict[str, Any], where: str
                  ) -> tuple[list[dict[str, Any]], dict[str, str], tuple[str, ...]]:
    if not isinstance(grid, dict) or not grid:
        raise ConfigError(f"{where}: [grid] must be a table of parameter = [values]")
    grid = _leaves(grid)  # camera.fx = [...] unquoted is the table camera in TOML
    axes: dict[str, list[Any]] = {}
    ties: dict[str, str] = {}
    for p, raw in grid.items():
        _check_parameter(p, valid, f"{where}: [grid]")
        t = _tie(p, raw, valid, f"{where}: [grid]")
        if t is not None:
            ties[p] = t
        elif isinstance(raw, str) and not isinstance(_param_base(p, valid), str):
            raise ConfigError(f"{where}: [grid] {p!r} = {raw!r}: a string ties a parameter to "
                              f"another, and {raw!r} is not one; valid: {choices(valid)}")
        else:
            axes[p] = _values_of(p, raw, valid, f"{where}: [grid]")
    n = math.prod(len(v) for v in axes.values())
    if n > MAX_DESIGNS:
        raise ConfigError(f"{where}: [grid] makes {n} designs (at most {MAX_DESIGNS})")
    combos = [dict(zip(axes, vals, strict=True)) for vals in itertools.product(*axes.values())]
    designs = [_resolve_ties(c, ties, valid, where) for c in combos]
    order = tuple(grid)
    return [{p: d[p] for p in order} for d in designs], ties, order


def _list_designs(rows: Any, valid: dict[str, Any], where: str
                  ) -> tuple[list[dict[str, Any]], dict[str, str], tuple[str, ...]]:
    if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
        raise ConfigError(f"{where}: [[design]] must be a list of tables of parameter = value")
    if len(rows) > MAX_DESIGNS:
        raise ConfigError(f"{where}: {len(rows)} designs (at most {MAX_DESIGNS})")
    order: list[str] = []
    ties: dict[str, str] = {}
    out = []
    for k, row in enumerate(rows):
        w = f"{where}: design {k}"
        row = _leaves(row)
        vals: dict[str, Any] = {}
        row_ties: dict[str, str] = {}
        for p, raw in row.items():
            _check_parameter(p, valid, w)
            if p not in order:
                order.append(p)
            t = _tie(p, raw, valid, w)
            if t is not None:
                row_ties[p] = t
            else:
                vals[p] = _check_value(p, raw, valid, w)
        out.append((vals, row_ties))
        for p, t in row_ties.items():
            ties.setdefault(p, t)
    designs = []
    for vals, row_ties in out:
        d = _resolve_ties(vals, row_ties, valid, where)
        for p in order:  # a parameter a design does not set keeps the base value
            if p not in d:
                v = _param_base(p, valid)
                d[p] = v
        designs.append({p: d[p] for p in order})
    return designs, ties, tuple(order)


def _group_updates(params: dict[str, Any], valid: dict[str, Any]) -> dict[str, Any]:
    """Dotted path -> full value (``P[i]`` components folded into their list)."""
    out: dict[str, Any] = {}
    for p, v in params.items():
        m = _INDEX.match(p)
        if m:
            b = m.group("base")
            cur = list(out.get(b, valid[b]))
            cur[int(m.group("i"))] = v
            out[b] = cur
        else:
            out[p] = v
    return out


def _design_texts(base: _Base, params: dict[str, Any], valid: dict[str, Any]
                  ) -> tuple[str, dict[str, Any] | None]:
    """(TOML text, generator overrides) of a design; the overrides are None when its URDF
    is the base robot's file (no generated parameter set, the legs not regenerated)."""
    upd = _group_updates(params, valid)
    gen = {p: v for p, v in upd.items() if p in base.generated}
    toml_upd = {p: v for p, v in upd.items() if p not in base.generated}
    header = "reachmap sweep design: " + ", ".join(
        f"{p} = {format_value(v)}" for p, v in params.items())
    text = set_toml_values(base.toml_text, toml_upd, header, base.where)
    regen = bool(gen) or (base.name in _GEN_BODY_HEIGHT and "body_height" in toml_upd)
    return text, gen if regen else None


def _generate_urdf(base: _Base, gen: dict[str, Any], body_height: Any) -> str:
    """The built-in robot's URDF generated with the overrides ``gen``."""
    from reachmap.model import urdfgen

    specs = _spec_defaults()
    over: dict[str, dict[str, Any]] = {"torch": {}, "spot": {}}
    for p, v in gen.items():
        s, f = base.generated[p]
        over[s][f] = tuple(float(x) for x in v) if isinstance(v, list) else float(v)
    torch = replace(specs["torch"], **over["torch"])
    if base.name == "spot_z1":
        if isinstance(body_height, bool) or not isinstance(body_height, (int, float)):
            raise ConfigError(f"spot_z1: body_height must be a number [m] (its legs are "
                              f"generated for it), got {body_height!r}")
        spot = replace(specs["spot"], body_height=float(body_height), **over["spot"])
        return urdfgen.spot_z1_urdf(spot, torch)
    return urdfgen.b1_z1_urdf(torch)


def make_design(base: _Base, index: int, params: dict[str, Any], valid: dict[str, Any],
                where: str = "sweep") -> Design:
    """Make one design: its TOML (checked: a value the robot TOML refuses is a ConfigError
    here, the sweep file's fault), its URDF and its robot (an error there makes a failed
    design, with :attr:`Design.error`)."""
    from reachmap.model.registry import parse_toml, read_robot_text

    digest = params_digest(params)
    did = f"{index:03d}-{digest}"
    label = f"{where}: design {did} (" + ", ".join(
        f"{p} = {format_value(v)}" for p, v in params.items()) + ")"
    toml_text, gen = _design_texts(base, params, valid)
    try:
        cfg = parse_toml(toml_text, "robot")
    except ConfigError as err:
        raise ConfigError(f"{label}: {err}") from err
    urdf_text = None
    try:
        if gen is not None:
            urdf_text = _generate_urdf(base, gen, cfg.body_height)
        src = read_robot_text(toml_text, base.toml_dir, f"design {did}", urdf_text=urdf_text,
                              origin=f"{base.where} design {did}")
    except ReachmapError as err:
        return Design(index, did, digest, params, toml_text, urdf_text, None,
                      " ".join(str(err).split()))
    return Design(index, did, digest, params, toml_text, urdf_text, src, None)


def parse_sweep(text: str, sweep_dir: str | Path = ".", where: str = "sweep") -> SweepSpec:
    """Parse a sweep file's text; robot paths are relative to ``sweep_dir``.

    Raises:
        ConfigError: not valid TOML, an unknown key, a parameter the robot does not have
            (the valid ones listed), a value of the wrong shape, a tie to nothing or in a
            cycle, a value the robot TOML refuses (naming the design).
    """
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{where}: not valid TOML: {err}") from err
    bad = sorted(set(d) - set(SWEEP_KEYS))
    if bad:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(bad)}; valid: "
                          f"{', '.join(SWEEP_KEYS)}")
    for k in ("robot", "resolution"):
        if k not in d:
            raise ConfigError(f"{where}: missing key {k!r}")
    robot = d["robot"]
    if not isinstance(robot, str) or not robot:
        raise ConfigError(f"{where}: robot must be a built-in name or a TOML path, got "
                          f"{robot!r}")
    resolution = _number(d, "resolution", where)
    radii = _radii(d, where)
    heights = _heights(d, where)
    seed = _int_or_none(d, "seed", where, 0)
    samples = _int_or_none(d, "samples", where, 1)
    collision = d.get("collision", True)
    if not isinstance(collision, bool):
        raise ConfigError(f"{where}: collision must be true or false, got {collision!r}")
    if ("grid" in d) == ("design" in d):
        raise ConfigError(f"{where}: give either a [grid] table (every combination is a "
                          f"design) or a [[design]] list, "
                          + ("not both" if "grid" in d else "got neither"))
    base = _read_base(robot, Path(sweep_dir), where)
    valid = base_values(base)
    if "grid" in d:
        combos, ties, order = _grid_designs(d["grid"], valid, where)
    else:
        combos, ties, order = _list_designs(d["design"], valid, where)
    spec = SweepSpec(text=text, where=where, robot=robot, robot_toml=base.toml_text,
                     resolution=resolution, radii=radii, heights=heights, seed=seed,
                     samples=samples, collision=collision, parameters=order, ties=ties)
    try:
        spec.build_config()  # resolution and radii checked by GridConfig
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from err
    designs = [make_design(base, k, c, valid, where) for k, c in enumerate(combos)]
    seen: dict[str, int] = {}
    for ds in designs:
        if ds.digest in seen:
            raise ConfigError(f"{where}: designs {seen[ds.digest]} and {ds.index} have the "
                              f"same parameters ({ds.id})")
        seen[ds.digest] = ds.index
    return replace(spec, designs=tuple(designs))


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and parse a sweep file (:func:`parse_sweep`; robot paths relative to its
    folder).

    Raises:
        ConfigError: the file cannot be read, or see :func:`parse_sweep`.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot read sweep file {p}: {err.strerror or err}") from err
    return parse_sweep(text, p.parent, str(p))
