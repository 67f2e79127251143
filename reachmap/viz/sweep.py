"""The design chart of a sweep: problem type and overlap over two swept parameters.

:func:`plot_sweep` reads a sweep's folder (``DIR/designs.csv``, ``DIR/sweep.toml``;
:func:`reachmap.sweep.run_sweep`) and draws, for two parameters x and y, one cell per
design coloured by its CAPM problem type (paper Fig. 5: I, II, III, IV; ``nested`` and
``disjoint`` as :func:`reachmap.analysis.problem_types.classify` reports them) and
annotated with its overlap, the area of R_o(r) ∩ R_m [m^2] with the MPOI at the TROI
centre and that area's share of the smaller region [%]. One panel per TROI radius (and
target height); when other parameters vary independently of x and y, one row of panels
per combination of their values. Failed designs are grey and marked ``error``; designs not
built yet are left white.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from reachmap.errors import InputError, ReachmapError
from reachmap.viz.plots import OVERLAP_FILL, RM_FILL, RO_FILL, save_figure

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

TYPE_COLORS = {
    "I": RO_FILL,  # R_o much larger than R_m, R_m inside R_o's inner boundary (blue)
    "II": OVERLAP_FILL,  # significant overlap, neither contains the other (purple)
    "III": RM_FILL,  # R_m much larger, R_o inside R_m's inner boundary (green)
    "IV": "#fdbf6f",  # the MPOI outside the TROI, no overlap (orange)
    "nested": "#e3d3ef",  # overlap with one region inside the other (pale purple)
    "disjoint": "#f2f2f2",  # no overlap, neither enclosed (or a region empty)
}
"""Cell colour of each problem type (the R_o blue, R_m green and overlap purple of the
map figures, :mod:`reachmap.viz.plots`)."""
ERROR_COLOR = "#8c8c8c"
TYPE_ORDER = ("I", "II", "III", "IV", "nested", "disjoint")
MAX_PANEL_ROWS = 12


def _parameters(out_dir: Path, header: Sequence[str]) -> list[str]:
    """The swept parameters: the keys of ``[grid]`` or ``[[design]]`` in sweep.toml (the
    columns of designs.csv that are parameters)."""
    p = out_dir / "sweep.toml"
    try:
        d = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise InputError(f"{p}: cannot read the sweep's file ({err})") from err
    keys: list[str] = []
    if isinstance(d.get("grid"), dict):
        keys = list(d["grid"])
    elif isinstance(d.get("design"), list):
        for t in d["design"]:
            if isinstance(t, dict):
                keys += [k for k in t if k not in keys]
    return [k for k in keys if k in header]


def _about(out_dir: Path) -> str:
    """", robot R, C cm cells" from sweep.toml (empty when it cannot be read)."""
    try:
        d = tomllib.loads((out_dir / "sweep.toml").read_text(encoding="utf-8"))
        return f" (robot {d['robot']}, {100 * float(d['resolution']):g} cm cells)"
    except (OSError, tomllib.TOMLDecodeError, KeyError, TypeError, ValueError):
        return ""


def _key(v: Any) -> Any:
    """A hashable form of a cell value."""
    return tuple(v) if isinstance(v, list) else v


def _sorted_values(vals: list[Any]) -> list[Any]:
    uniq: list[Any] = []
    for v in vals:
        if _key(v) not in [_key(u) for u in uniq]:
            uniq.append(v)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in uniq):
        return sorted(uniq)
    return uniq


def _label(v: Any) -> str:
    from reachmap.sweep import format_value

    return "-" if v is None else format_value(v)


def _free_others(rows: list[dict[str, Any]], params: list[str], x: str, y: str) -> list[str]:
    """The parameters other than x and y whose value is not fixed by (x, y) (a parameter
    tied to x, or constant, is not free)."""
    free = []
    for p in params:
        if p in (x, y):
            continue
        seen: dict[Any, Any] = {}
        for r in rows:
            k = (_key(r.get(x)), _key(r.get(y)))
            if k in seen and seen[k] != _key(r.get(p)):
                free.append(p)
                break
            seen.setdefault(k, _key(r.get(p)))
    return free


def _layers(header: Sequence[str]) -> list[tuple[str, str]]:
    """(column suffix, panel title) of each radius / height, from the ``type_*`` columns."""
    out = []
    for c in header:
        m = re.match(r"^type(?P<s>(_h(?P<h>[-0-9.e+]+))?_r(?P<r>[-0-9.e+]+))$", c)
        if m:
            t = f"r = {m.group('r')} m"
            if m.group("h") is not None:
                t = f"h = {m.group('h')} m, " + t
            out.append((m.group("s"), t))
    return out


def _read(out_dir: Path) -> tuple[list[str], list[dict[str, Any]]]:
    from reachmap.sweep import read_rows

    p = out_dir / "designs.csv"
    if not p.is_file():
        raise InputError(f"{p} not found: run `reachmap sweep SWEEP.toml --out {out_dir}` "
                         "first")
    try:
        header = p.read_text(encoding="utf-8").splitlines()[0].split(",")
        rows = read_rows(out_dir)
    except (OSError, IndexError, ReachmapError) as err:
        raise InputError(f"{p}: cannot read the designs table ({err})") from err
    header = [h.strip('"') for h in header]
    return header, rows


def sweep_figure(out_dir: str | os.PathLike[str], x: str, y: str) -> Figure:
    """The design chart of the sweep in ``out_dir`` over parameters ``x`` and ``y`` (see
    the module docstring); returns the figure (not saved).

    Raises:
        InputError: no designs table, x or y not a swept parameter (the valid ones named),
            x == y, or too many combinations of the other free parameters.
    """
    d = Path(out_dir)
    header, rows = _read(d)
    params = _parameters(d, header)
    for name, v in (("--x", x), ("--y", y)):
        if v not in params:
            raise InputError(f"{name} {v!r} is not a parameter of this sweep; valid: "
                             + ", ".join(repr(p) for p in params))
    if x == y:
        raise InputError(f"--x and --y are both {x!r}: give two different parameters")
    if not rows:
        raise InputError(f"{d / 'designs.csv'} has no designs")
    layers = _layers(header)
    if not layers:
        raise InputError(f"{d / 'designs.csv'} has no type_r* columns")
    xs = _sorted_values([r.get(x) for r in rows])
    ys = _sorted_values([r.get(y) for r in rows])
    others = _free_others(rows, params, x, y)
    combos = _sorted_values([[_key(r.get(p)) for p in others] for r in rows]) if others else [[]]
    if len(combos) > MAX_PANEL_ROWS:
        raise InputError(f"the parameters {', '.join(others)} take {len(combos)} combinations "
                         f"besides {x} and {y} (at most {MAX_PANEL_ROWS} rows of panels): "
                         "sweep fewer, or plot a sub-sweep")
    nrow, ncol = len(combos), len(layers)
    cw = max(0.9, min(1.6, 9.0 / max(1, len(xs) * ncol)))
    fig = Figure(figsize=(max(5.6, ncol * (len(xs) * cw + 1.4)) + 0.6,
                          max(2.8, nrow * (len(ys) * 0.85 * cw + 1.3)) + 0.9),
                 dpi=110, layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False)
    fs = 8.5 if len(xs) * ncol <= 8 else 7
    used: set[str] = set()
    for i, combo in enumerate(combos):
        sel = [r for r in rows if [_key(r.get(p)) for p in others] == list(combo)]
        for j, (suf, title) in enumerate(layers):
            ax = axes[i][j]
            for r in sel:
                ix = [_key(v) for v in xs].index(_key(r.get(x)))
                iy = [_key(v) for v in ys].index(_key(r.get(y)))
                st = r.get("status")
                t = r.get(f"type{suf}")
                if st == "error":
                    color, text, hatch = ERROR_COLOR, "error", "//"
                    used.add("error")
                elif st == "ok" and t:
                    ov, fr = r.get(f"overlap{suf}"), r.get(f"overlap_frac{suf}")
                    color, hatch = TYPE_COLORS.get(str(t), "#ffffff"), None
                    text = str(t)
                    if ov is not None:
                        text += f"\n{ov:.2f} m²"
                    if fr is not None:
                        text += f"\n{100 * fr:.0f} %"
                    used.add(str(t))
                else:
                    color, text, hatch = "#ffffff", "not built", None
                ax.add_patch(Rectangle((ix - 0.5, iy - 0.5), 1, 1, facecolor=color,
                                       edgecolor="white", lw=2, hatch=hatch))
                ax.text(ix, iy, text, ha="center", va="center", fontsize=fs,
                        bbox=dict(boxstyle="round,pad=0.2", facecolor="white", alpha=0.8,
                                  lw=0) if st == "error" else None)
            ax.set_xlim(-0.5, len(xs) - 0.5)
            ax.set_ylim(-0.5, len(ys) - 0.5)
            ax.set_xticks(range(len(xs)), [_label(v) for v in xs], fontsize=8)
            ax.set_yticks(range(len(ys)), [_label(v) for v in ys], fontsize=8)
            ax.set_xlabel(x)
            ax.set_ylabel(y)
            for s in ax.spines.values():
                s.set_visible(False)
            ax.tick_params(length=0)
            sub = ", ".join(f"{p} = {_label(v)}" for p, v in zip(others, combo, strict=True))
            ax.set_title(title + (f"\n{sub}" if sub else ""), fontsize=9)
    handles = [Patch(facecolor=TYPE_COLORS[t], edgecolor="#bbbbbb", label=f"Type {t}"
                     if t in ("I", "II", "III", "IV") else t)
               for t in TYPE_ORDER if t in used]
    if "error" in used:
        handles.append(Patch(facecolor=ERROR_COLOR, hatch="//", label="build failed"))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=min(7, len(handles)),
                   fontsize=8, frameon=False)
    import textwrap

    width = fig.get_figwidth()
    lines = [f"CAPM problem type over {x} and {y}{_about(d)}",
             "cell: type, area of R_o ∩ R_m with the MPOI at the TROI centre [m²], its "
             "share of the smaller region [%]"]
    fig.suptitle("\n".join(textwrap.fill(t, max(40, int(12 * width))) for t in lines),
                 fontsize=9.5)
    return fig


def default_output(out_dir: str | os.PathLike[str], x: str, y: str) -> Path:
    """``DIR/sweep_X_Y.png`` (characters other than letters, digits, ``.``, ``-`` and
    ``_`` of the parameter names replaced by ``_``)."""
    def safe(s: str) -> str:
        return re.sub(r"[^A-Za-z0-9._-]", "_", s)

    return Path(out_dir) / f"sweep_{safe(x)}_{safe(y)}.png"


def plot_sweep(out_dir: str | os.PathLike[str], x: str, y: str,
               out: str | os.PathLike[str] | None = None) -> Path:
    """Draw :func:`sweep_figure` and save it at ``out`` (.png, .pdf or .svg; default
    :func:`default_output`); returns the path written.

    Raises:
        InputError: see :func:`sweep_figure` and :func:`reachmap.viz.plots.save_figure`.
    """
    from reachmap.viz.plots import check_output_path

    target = check_output_path(out if out is not None else default_output(out_dir, x, y))
    fig = sweep_figure(out_dir, x, y)
    return save_figure(fig, target, dpi=150)
