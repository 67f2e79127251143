"""The figure of a planned field (issue 23): :func:`plot_field` and :func:`field_figure`.

Drawn from the plan as data: the dict of ``reachmap field plan --json``
(``FieldPlan.to_json_dict()``; :func:`read_plan` reads it from a file). Units are metres
and radians in the world frame. What the figure shows:

* the TROIs as light red discs (``trois`` of the plan, or the :class:`~reachmap.field.Field`
  given), and each shared-view group's enclosing disc (``groups[].view_disc``) dashed, in
  the colour of the robot that visits it;
* each robot's route in its own colour (matplotlib's ``tab10`` without its red, which is
  the TROIs'): a polyline from the start (square) through the observation stance k1 of each
  ``move`` step, in order, to the end (star);
* the view stances k1 as filled arrows along the body yaw; the repositioning stances
  (``act`` steps of branch ``repositioned``) as hollow circles joined to their k1 by a thin
  dotted line (a side branch, taken with probability ``p``);
* with at most :data:`MAX_LABELS` TROIs, each TROI's id at its centre and each shared-view
  group's id above its disc.

Optional keys of the plan (``trois``, ``groups``, ``start``, ``end``, ``expected_energy``,
``baseline``, a step's ``branch`` ...) may be missing; what is there must be well formed,
else one :class:`~reachmap.errors.InputError` line naming the entry (``plan
routes[0].steps[3].body.x``). Figures are made without pyplot, on the Agg canvas, and saved
atomically (a temporary file in the same folder, then :func:`os.replace`).
"""

from __future__ import annotations

import json
import math
import os
import secrets
from collections import Counter
from dataclasses import dataclass
from dataclasses import field as dc_field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from reachmap.errors import InputError
from reachmap.viz.plots import FIG_DPI, TROI_COLOR, check_output_path

if TYPE_CHECKING:  # pragma: no cover
    from reachmap.field import Field

MAX_LABELS = 60
"""Largest field whose TROI and group ids are written on the figure."""
MAX_PLAN_BYTES = 64 * 1024 * 1024
"""Largest plan file :func:`read_plan` reads [bytes]."""
STEP_KINDS = ("move", "view", "act")
BRANCHES = ("in_place", "repositioned")
_TAB10 = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
          "#bcbd22", "#17becf")  # tab10 without its red (#d62728, the TROIs' colour)
ROUTE_COLORS = _TAB10
"""Colour of robot k's route: ``ROUTE_COLORS[k % 9]``."""
UNVISITED_COLOR = "#404040"
SHARED_DEPOT_COLOR = "#bbbbbb"


def route_color(robot: int) -> str:
    """The colour of robot ``robot``'s route (:data:`ROUTE_COLORS`, cycled)."""
    return ROUTE_COLORS[robot % len(ROUTE_COLORS)]


# ----------------------------------------------------------------------------- reading
_JSON_TYPES = {dict: "an object", list: "an array", str: "a string", bool: "a boolean",
               int: "a number", float: "a number", type(None): "null"}


def _json_type(v: Any) -> str:
    return _JSON_TYPES.get(type(v), type(v).__name__)


def _show(v: Any, limit: int = 40) -> str:
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def read_plan(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a field plan (the output of ``reachmap field plan --json``) with
    :func:`json.load`: data only, nothing evaluated.

    Returns:
        The plan dict (checked only to be an object with a ``routes`` key; the figure
        checks the rest).

    Raises:
        InputError: unreadable, larger than :data:`MAX_PLAN_BYTES`, not UTF-8, not JSON,
            not an object, or without ``routes`` (one line naming the file).
    """
    p = os.fspath(path)
    where = f"plan file {p!r}"
    try:
        size = os.path.getsize(p)
        if size > MAX_PLAN_BYTES:
            raise InputError(f"{where}: {size} bytes, more than the limit of "
                             f"{MAX_PLAN_BYTES} bytes")
        with open(p, encoding="utf-8") as f:
            doc = json.load(f)
    except OSError as err:
        raise InputError(f"{where}: cannot read it: {err.strerror or err}") from None
    except UnicodeDecodeError as err:
        raise InputError(f"{where}: not UTF-8 text (byte {err.start})") from None
    except json.JSONDecodeError as err:
        raise InputError(f"{where}: not valid JSON: {err.msg} at line {err.lineno} column "
                         f"{err.colno}") from None
    except RecursionError:
        raise InputError(f"{where}: JSON nested too deeply") from None
    _check_top(doc, where)
    return doc


def _check_top(doc: Any, where: str) -> None:
    if not isinstance(doc, dict):
        raise InputError(f"{where}: expected a JSON object with \"routes\" (the output of "
                         f"`reachmap field plan --json`), got {_json_type(doc)}")
    if "routes" not in doc:
        keys = ", ".join(repr(k) for k in list(doc)[:8]) or "none"
        raise InputError(f"{where}: no \"routes\" key (the output of `reachmap field plan "
                         f"--json` has one); its keys: {keys}")


# ----------------------------------------------------------------------------- parsing
@dataclass
class _Route:
    robot: int
    start: tuple[float, float, float | None] | None
    end: tuple[float, float, float | None] | None
    k1: list[tuple[float, float, float | None]] = dc_field(default_factory=list)
    # (k1 it branches from, the repositioning stance, p)
    repos: list[tuple[tuple[float, float], tuple[float, float, float | None], float | None]] \
        = dc_field(default_factory=list)
    groups: list[str] = dc_field(default_factory=list)
    trois: list[str] = dc_field(default_factory=list)
    energy: float | None = None


@dataclass
class _Group:
    id: str
    trois: list[str]
    shared: bool
    disc: tuple[float, float, float] | None


def _number(v: Any, where: str, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}: must be a finite number, got {_show(v)}")
    if positive and v <= 0:
        raise InputError(f"{where}: must be > 0, got {v:g}")
    return float(v)


def _obj(v: Any, where: str) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise InputError(f"{where}: expected an object, got {_json_type(v)}")
    return v


def _list(v: Any, where: str) -> list[Any]:
    if not isinstance(v, list):
        raise InputError(f"{where}: expected an array, got {_json_type(v)}")
    return v


def _pose(v: Any, where: str) -> tuple[float, float, float | None]:
    d = _obj(v, where)
    for k in ("x", "y"):
        if k not in d:
            raise InputError(f"{where}: missing key {k!r} (a pose is {{\"x\", \"y\", "
                             f"\"yaw\"}} [m, m, rad])")
    yaw = None if d.get("yaw") is None else _number(d["yaw"], f"{where}.yaw")
    return _number(d["x"], f"{where}.x"), _number(d["y"], f"{where}.y"), yaw


def _ids(v: Any, where: str) -> list[str]:
    out = []
    for k, t in enumerate(_list(v, where)):
        if isinstance(t, bool) or not isinstance(t, (str, int)):
            raise InputError(f"{where}[{k}]: a TROI or group id must be a string, got "
                             f"{_show(t)}")
        out.append(str(t))
    return out


def _trois(plan: dict[str, Any], fld: Field | None) -> dict[str, tuple[float, float, float]]:
    """TROI id -> (x, y, r) [m], from the field when given, else the plan's ``trois``."""
    if fld is not None:
        return {t.id: (t.x, t.y, t.r) for t in fld.trois}
    out: dict[str, tuple[float, float, float]] = {}
    for k, e in enumerate(_list(plan.get("trois") or [], "plan trois")):
        where = f"plan trois[{k}]"
        d = _obj(e, where)
        for key in ("x", "y", "r"):
            if key not in d:
                raise InputError(f"{where}: missing key {key!r} (a TROI is {{\"id\", \"x\", "
                                 f"\"y\", \"r\"}} [m])")
        tid = str(d.get("id", k + 1))
        if tid in out:
            raise InputError(f"{where}: duplicate TROI id {tid!r}")
        out[tid] = (_number(d["x"], f"{where}.x"), _number(d["y"], f"{where}.y"),
                    _number(d["r"], f"{where}.r", positive=True))
    return out


def _known(ids: list[str], trois: dict[str, Any], where: str, from_field: bool) -> None:
    if not trois:
        return
    for t in ids:
        if t not in trois:
            src = "the field given" if from_field else "the plan's \"trois\""
            raise InputError(f"{where}: TROI {t!r} is not in {src} (a plan of another "
                             f"field?)")


def _groups(plan: dict[str, Any], trois: dict[str, Any], from_field: bool) -> list[_Group]:
    out = []
    for k, e in enumerate(_list(plan.get("groups") or [], "plan groups")):
        where = f"plan groups[{k}]"
        d = _obj(e, where)
        gid = str(d.get("id", f"g{k + 1}"))
        members = _ids(d.get("trois") or [], f"{where}.trois")
        _known(members, trois, f"{where}.trois", from_field)
        disc = None
        if d.get("view_disc") is not None:
            v = _obj(d["view_disc"], f"{where}.view_disc")
            for key in ("x", "y", "r"):
                if key not in v:
                    raise InputError(f"{where}.view_disc: missing key {key!r} (a disc is "
                                     f"{{\"x\", \"y\", \"r\"}} [m])")
            disc = (_number(v["x"], f"{where}.view_disc.x"),
                    _number(v["y"], f"{where}.view_disc.y"),
                    _number(v["r"], f"{where}.view_disc.r", positive=True))
        shared = d.get("shared_view", len(members) > 1)
        if not isinstance(shared, bool):
            raise InputError(f"{where}.shared_view: must be true or false, got {_show(shared)}")
        out.append(_Group(gid, members, shared, disc))
    return out


def _routes(plan: dict[str, Any], trois: dict[str, Any], from_field: bool) -> list[_Route]:
    out = []
    for k, e in enumerate(_list(plan["routes"], "plan routes")):
        where = f"plan routes[{k}]"
        d = _obj(e, where)
        robot = d.get("robot", k)
        if isinstance(robot, bool) or not isinstance(robot, int) or robot < 0:
            raise InputError(f"{where}.robot: must be an integer >= 0, got {_show(robot)}")
        start = None if d.get("start") is None else _pose(d["start"], f"{where}.start")
        end = None if d.get("end") is None else _pose(d["end"], f"{where}.end")
        energy = (None if d.get("expected_energy") is None
                  else _number(d["expected_energy"], f"{where}.expected_energy"))
        r = _Route(robot, start, end, energy=energy)
        r.groups = _ids(d.get("groups") or [], f"{where}.groups")
        r.trois = _ids(d.get("order") or [], f"{where}.order")
        _known(r.trois, trois, f"{where}.order", from_field)
        anchor = None if start is None else (start[0], start[1])
        for i, s in enumerate(_list(d.get("steps") or [], f"{where}.steps")):
            ws = f"{where}.steps[{i}]"
            st = _obj(s, ws)
            kind = st.get("kind")
            if kind not in STEP_KINDS:
                raise InputError(f"{ws}.kind: {_show(kind)} is not a step kind; valid: "
                                 + ", ".join(map(repr, STEP_KINDS)))
            if "body" not in st:
                raise InputError(f"{ws}: missing key 'body' (the body pose {{\"x\", \"y\", "
                                 f"\"yaw\"}})")
            body = _pose(st["body"], f"{ws}.body")
            ids = _ids(st.get("trois") or [], f"{ws}.trois")
            _known(ids, trois, f"{ws}.trois", from_field)
            p = None if st.get("p") is None else _number(st["p"], f"{ws}.p")
            g = st.get("group")
            if g is not None and str(g) not in r.groups:
                r.groups.append(str(g))
            if kind == "move":
                r.k1.append(body)
                anchor = (body[0], body[1])
            elif kind == "act":
                branch = st.get("branch")
                if branch is None:  # not given: repositioned when away from k1
                    at = anchor or (body[0], body[1])
                    branch = ("in_place" if math.hypot(body[0] - at[0], body[1] - at[1])
                              <= 1e-9 else "repositioned")
                if branch not in BRANCHES:
                    raise InputError(f"{ws}.branch: {_show(branch)} is not a branch; valid: "
                                     + ", ".join(map(repr, BRANCHES)))
                if branch == "repositioned":
                    r.repos.append((anchor or (body[0], body[1]), body, p))
        out.append(r)
    return out


def _energy(plan: dict[str, Any], key: str, where: str) -> float | None:
    v = plan.get(key)
    return None if v is None else _number(v, where)


# ------------------------------------------------------------------------------ figure
def _s(n: int) -> str:
    return "" if n == 1 else "s"


def _title(plan: dict[str, Any], n_trois: int, groups: list[_Group], routes: list[_Route],
           ) -> str:
    n_shared = sum(g.shared for g in groups)
    robots = plan.get("robots")
    k = robots if isinstance(robots, int) and not isinstance(robots, bool) else len(routes)
    head = (f"Planned field: {n_trois} TROI{_s(n_trois)}, {len(groups)} group"
            f"{_s(len(groups))} ({n_shared} shared view{_s(n_shared)}), {k} robot{_s(k)}")
    unit = plan.get("energy_unit")
    unit = f" {unit}" if isinstance(unit, str) and unit and len(unit) <= 40 else ""
    parts = []
    e = _energy(plan, "expected_energy", "plan expected_energy")
    if e is not None:
        parts.append(f"expected energy {e:.2f}{unit}")
    base = plan.get("baseline")
    if isinstance(base, dict) and base.get("expected_energy") is not None:
        eb = _number(base["expected_energy"], "plan baseline.expected_energy")
        name = str(base.get("name", "baseline")).replace("_", " ")[:60]
        s = f"{name}: {eb:.2f}{unit}"
        if e is not None and eb > 0:
            s += f" (saving {100 * (eb - e) / eb:.1f} %)"
        parts.append(s)
    return head + ("\n" + "; ".join(parts) if parts else "")


def _xy(pose: tuple[float, float, float | None]) -> tuple[float, float]:
    """A pose's position rounded to 1 mm (to find depots shared by several robots)."""
    return round(pose[0], 3), round(pose[1], 3)


def _box(points: list[tuple[float, float]], discs: list[tuple[float, float, float]]
         ) -> tuple[float, float, float, float]:
    xs = [p[0] for p in points] + [d[0] - d[2] for d in discs] + [d[0] + d[2] for d in discs]
    ys = [p[1] for p in points] + [d[1] - d[2] for d in discs] + [d[1] + d[2] for d in discs]
    if not xs:
        return (-1.0, 1.0, -1.0, 1.0)
    return min(xs), max(xs), min(ys), max(ys)


def field_figure(plan: dict[str, Any], *, field: Field | None = None,
                 title: str | None = None) -> Figure:
    """The figure of a planned field (see the module docstring); not saved.

    Args:
        plan: The plan dict (``reachmap field plan --json``): ``routes`` required, the rest
            optional.
        field: The field planned; its TROIs are drawn instead of the plan's ``trois`` (every
            TROI id the plan names must be in it).
        title: The axes title (default: counts, expected energy, the baseline and saving).

    Raises:
        InputError: a plan that is not a dict, has no ``routes`` or a malformed entry, or
            names a TROI that is not in the field (one line naming the entry).
    """
    _check_top(plan, "plan")
    trois = _trois(plan, field)
    from_field = field is not None
    groups = _groups(plan, trois, from_field)
    routes = _routes(plan, trois, from_field)
    owner: dict[str, int] = {}
    for r in routes:
        for g in r.groups:
            owner.setdefault(g, r.robot)

    pts: list[tuple[float, float]] = []
    for r in routes:
        pts += [(p[0], p[1]) for p in [r.start, r.end, *r.k1] if p is not None]
        pts += [(b[0], b[1]) for _, b, _ in r.repos]
    discs = list(trois.values()) + [g.disc for g in groups if g.shared and g.disc]
    box = _box(pts, discs)
    span = max(box[1] - box[0], box[3] - box[2], 0.5)
    margin = max(0.04 * span, 0.15)
    dx, dy = box[1] - box[0] + 2 * margin, box[3] - box[2] + 2 * margin
    width = 7.5
    fig = Figure(figsize=(width, min(max(width * dy / dx, 3.0), 11.0) + 1.9), dpi=FIG_DPI,
                 layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()

    face, edge = to_rgba(TROI_COLOR, 0.18), to_rgba(TROI_COLOR, 0.8)
    for tid, (x, y, rr) in trois.items():
        ax.add_patch(Circle((x, y), rr, facecolor=face, edgecolor=edge, lw=0.7, zorder=2,
                            gid=f"troi:{tid}"))
    labels = len(trois) <= MAX_LABELS
    text_box = dict(boxstyle="round,pad=0.1", facecolor="white", edgecolor="none", alpha=0.7)
    n_shared_drawn = 0
    for g in groups:
        if not (g.shared and g.disc):
            continue
        c = route_color(owner[g.id]) if g.id in owner else UNVISITED_COLOR
        ax.add_patch(Circle(g.disc[:2], g.disc[2], facecolor="none", edgecolor=c, lw=1.1,
                            ls=(0, (4, 2.5)), zorder=3, gid=f"view_disc:{g.id}"))
        n_shared_drawn += 1
        if labels:
            ax.annotate(g.id, (g.disc[0], g.disc[1] + g.disc[2]), xytext=(0, 2),
                        textcoords="offset points", ha="center", va="bottom", fontsize=6.5,
                        fontstyle="italic", color=c, zorder=9)
    if labels:
        for tid, (x, y, _) in trois.items():
            ax.text(x, y, tid, ha="center", va="center", fontsize=5.5, color="#5a0f10",
                    zorder=8, bbox=text_box)

    arrow = 0.04 * span
    handles: list[Any] = [Patch(facecolor=TROI_COLOR, alpha=0.3, edgecolor=TROI_COLOR,
                                lw=0.7, label=f"TROI ({len(trois)})")]
    if n_shared_drawn:
        handles.append(Patch(facecolor="none", edgecolor=UNVISITED_COLOR, ls=(0, (4, 2.5)),
                             label="shared view: the group's enclosing disc"))
    any_repos = False
    starts = Counter(_xy(r.start) for r in routes if r.start is not None)
    ends = Counter(_xy(r.end) for r in routes if r.end is not None)
    for r in routes:
        c = route_color(r.robot)
        line = ([r.start] if r.start else []) + r.k1 + ([r.end] if r.end else [])
        if len(line) > 1:
            ax.plot([p[0] for p in line], [p[1] for p in line], "-", color=c, lw=1.5,
                    alpha=0.9, zorder=4, solid_joinstyle="round", gid=f"route:{r.robot}")
        for a, b, _ in r.repos:
            ax.plot([a[0], b[0]], [a[1], b[1]], ls=":", color=c, lw=0.9, zorder=4.5)
            ax.plot(b[0], b[1], "o", mfc="none", mec=c, mew=1.1, ms=5.5, zorder=6)
            any_repos = True
        if r.k1:
            k = np.array([(p[0], p[1]) for p in r.k1])
            ax.plot(k[:, 0], k[:, 1], "o", color=c, ms=2.5, zorder=6)
            yawed = [p for p in r.k1 if p[2] is not None]
            if yawed:
                yaw = np.array([p[2] for p in yawed], dtype=float)
                ax.quiver([p[0] for p in yawed], [p[1] for p in yawed], arrow * np.cos(yaw),
                          arrow * np.sin(yaw), angles="xy", scale_units="xy", scale=1,
                          pivot="tail", color=c, width=0.0035, headwidth=3.5,
                          headlength=4.0, headaxislength=3.6, zorder=7)
        # a depot shared by several robots is drawn in grey (one colour would hide others)
        if r.start:
            ax.plot(r.start[0], r.start[1], "s", color=c if starts[_xy(r.start)] == 1
                    else SHARED_DEPOT_COLOR, mec="k", mew=0.8, ms=7, zorder=10)
        if r.end:
            ax.plot(r.end[0], r.end[1], "*", color=c if ends[_xy(r.end)] == 1
                    else SHARED_DEPOT_COLOR, mec="k", mew=0.7, ms=12, zorder=10)
        what = f"{len(r.k1)} stop{'s' if len(r.k1) != 1 else ''}"
        if r.trois:
            what += f", {len(r.trois)} TROIs"
        if r.energy is not None:
            what += f", E = {r.energy:.2f}"
        handles.append(Line2D([], [], color=c, lw=1.5, label=f"robot {r.robot}: {what}"))
    handles.append(Line2D([], [], marker=r"$\rightarrow$", color="#333333", ls="none", ms=9,
                          label="view stance k1 (arrow: body yaw)"))
    if any_repos:
        handles.append(Line2D([], [], marker="o", mfc="none", mec="#333333", ls=":",
                              color="#333333", lw=0.9, ms=5.5,
                              label="repositioning stance (if the MPOIs are not all "
                                    "reachable from k1)"))
    def shared(c: Counter) -> str:
        return " (grey: shared by several robots)" if max(c.values(), default=1) > 1 else ""

    if any(r.start for r in routes):
        handles.append(Line2D([], [], marker="s", color="white", mec="k", ls="none", ms=7,
                              label="start" + shared(starts)))
    if any(r.end for r in routes):
        handles.append(Line2D([], [], marker="*", color="white", mec="k", ls="none", ms=11,
                              label="end" + shared(ends)))
    ax.set_xlim(box[0] - margin, box[1] + margin)
    ax.set_ylim(box[2] - margin, box[3] + margin)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("world x [m]")
    ax.set_ylabel("world y [m]")
    ax.grid(True, alpha=0.3, lw=0.6)
    ax.set_title(title if title is not None else _title(plan, len(trois), groups, routes),
                 fontsize=9.5)
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=7.5,
               frameon=False)
    return fig


def save_atomic(fig: Figure, path: str | os.PathLike[str], dpi: float = 200) -> Path:
    """Save ``fig`` as PNG, PDF or SVG (by the suffix) atomically: into a temporary file
    in the target's folder, then :func:`os.replace` onto ``path``; on any failure the
    target is untouched and the temporary file removed.

    Raises:
        InputError: see :func:`reachmap.viz.plots.check_output_path`, or the file cannot
            be written.
    """
    p = check_output_path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        fig.savefig(tmp, dpi=dpi, format=p.suffix.lower()[1:])
        os.replace(tmp, p)
    except OSError as err:
        raise InputError(f"cannot write {p}: {err.strerror or err}") from err
    finally:
        tmp.unlink(missing_ok=True)  # gone after a successful replace
    return p


def plot_field(plan: dict[str, Any], path: str | os.PathLike[str], *,
               field: Field | None = None, title: str | None = None) -> Path:
    """Draw :func:`field_figure` and save it at ``path`` (.png, .pdf or .svg, 200 dpi),
    atomically (:func:`save_atomic`); returns the path written.

    The output path is checked before drawing, and nothing is written when the plan is
    malformed.

    Raises:
        InputError: see :func:`field_figure` and :func:`save_atomic`.
    """
    target = check_output_path(path)
    fig = field_figure(plan, field=field, title=title)
    return save_atomic(fig, target)
