"""Run a sweep: build every design's maps, one row per design in ``DIR/designs.csv``.

Outputs in ``DIR`` (``docs/sweeps.md``):

* ``maps/ID.h5``: the design's maps (:func:`reachmap.builder.jobs.run_jobs`).
* ``designs.csv`` (and ``designs.parquet`` when pyarrow imports): one row per design, in
  index order, rewritten atomically after each design (a reader sees the previous file or
  the new one, never half a file). Columns: ``id``, ``index``, ``status`` (``ok``,
  ``error`` or ``pending``), ``error``; one per swept parameter; ``area_m`` [m^2] (R_m,
  independent of the TROI radius) and per radius r ``area_o_rR``, ``overlap_rR`` [m^2],
  ``overlap_frac_rR`` [-], ``type_rR`` (a ``_hH`` part before ``_rR`` per target height
  when the sweep has heights other than 0); ``seconds`` (build wall time), ``map``
  (relative to DIR), ``robot_sha256``, ``build_key``; with a study, ``study_*``.
* ``sweep.toml``: the sweep file as read (``reachmap plot sweep`` reads what was swept).

*Overlap* is the area of R_o(r) ∩ R_m with the MPOI at the TROI centre: the cells (body
positions in B) from which the robot sees the whole TROI of radius r and reaches its centre
(:func:`reachmap.analysis.problem_types.classify`, offset 0); ``overlap_frac`` is that
area over the smaller of the two, the share the Type II test uses.

Resume: a design whose previous row says ``ok``, with the same parameters (digest), robot
(``robot_sha256``), build settings (``build_key``) and an existing map file, is not built
again (its file renamed when its index changed); a map file that exists without such a row
is summarised as it is when its robot and build settings match (a sweep killed after the
file was written), else replaced. Failed designs are built again.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from reachmap.errors import ConfigError, ReachmapError
from reachmap.io.atomic import atomic_write as _atomic_write
from reachmap.sweep._spec import Design, SweepSpec, format_value

CSV_NAME = "designs.csv"
PARQUET_NAME = "designs.parquet"
SPEC_NAME = "sweep.toml"
MAP_DIR = "maps"
STUDY_ALGS = ("a", "b", "c")

Row = dict[str, Any]


# ------------------------------------------------------------------------- columns


def _num(v: float) -> str:
    return f"{v:g}"


def layer_suffix(spec_heights: Sequence[float], h: float, r: float | None = None) -> str:
    """Column suffix of target height ``h`` [m] and radius ``r`` [m]: ``_r0.25``, or
    ``_h0.1_r0.25`` when the sweep has a height other than 0 (``_h0.1`` alone for R_m)."""
    hp = "" if tuple(spec_heights) == (0.0,) else f"_h{_num(h)}"
    return hp + ("" if r is None else f"_r{_num(r)}")


def result_columns(spec: SweepSpec, study: int | None = None) -> list[str]:
    """The columns after the parameters, in order."""
    cols: list[str] = []
    for h in spec.heights:
        cols.append("area_m" + layer_suffix(spec.heights, h))
        for r in spec.radii:
            s = layer_suffix(spec.heights, h, r)
            cols += [f"area_o{s}", f"overlap{s}", f"overlap_frac{s}", f"type{s}"]
    cols += ["seconds", "map", "robot_sha256", "build_key"]
    if study:
        cols += ["study_n", *(f"study_success_{a}" for a in STUDY_ALGS),
                 *(f"study_cost_{a}" for a in STUDY_ALGS), "study_eta_bc", "study_seconds"]
    return cols


def columns(spec: SweepSpec, study: int | None = None) -> list[str]:
    """Every column of ``designs.csv``, in order."""
    return ["id", "index", "status", "error", *spec.parameters, *result_columns(spec, study)]


def build_key(spec: SweepSpec) -> str:
    """First 12 hex digits of the SHA-256 of the build settings every design shares (the
    :class:`~reachmap.builder.BuildConfig` and the target heights)."""
    d = {"build": spec.build_config().to_dict(), "heights": list(spec.heights)}
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


# ---------------------------------------------------------------------- CSV in/out


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float) and not math.isfinite(v):
        return ""
    return format_value(v)


def _parse_cell(s: str) -> Any:
    """A CSV cell back as a value: "" -> None, numbers -> float, ``[..]`` -> list,
    true/false -> bool, else the string."""
    if s == "":
        return None
    if s in ("true", "false"):
        return s == "true"
    try:
        return float(s)
    except ValueError:
        pass
    if s.startswith("[") and s.endswith("]"):
        try:
            v = json.loads(s)
            if isinstance(v, list):
                return v
        except ValueError:
            pass
    return s


def read_rows(out_dir: str | Path) -> list[Row]:
    """The rows of ``DIR/designs.csv`` (values parsed: numbers as floats, ``index`` an int;
    an empty cell is None); [] when there is no file.

    Raises:
        ConfigError: the file cannot be read or is not a sweep's table.
    """
    p = Path(out_dir) / CSV_NAME
    if not p.exists():
        return []
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot read {p}: {err.strerror or err}") from err
    rd = csv.DictReader(io.StringIO(text))
    if rd.fieldnames is None or not {"id", "index", "status"} <= set(rd.fieldnames):
        raise ConfigError(f"{p} is not a sweep's designs table (no id, index, status columns)")
    rows = []
    for raw in rd:
        row = {k: (v if k in ("id", "status", "error", "map", "robot_sha256", "build_key")
                   or k.startswith("type")
                   else _parse_cell(v)) for k, v in raw.items() if k is not None}
        row["error"] = row.get("error") or None
        try:
            row["index"] = int(raw["index"])
        except (TypeError, ValueError):
            raise ConfigError(f"{p}: bad index {raw.get('index')!r}") from None
        rows.append(row)
    return rows


def write_rows(out_dir: Path, rows: Sequence[Row], cols: Sequence[str]) -> None:
    """Write ``designs.csv`` (and ``designs.parquet`` when pyarrow imports) atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for row in rows:
        w.writerow([_cell(row.get(c)) for c in cols])
    _atomic_write(out_dir / CSV_NAME, buf.getvalue().encode("utf-8"))
    try:
        _write_parquet(out_dir / PARQUET_NAME, rows, cols)
    except (OSError, ValueError, TypeError) as err:  # pyarrow's errors derive from these
        print(f"reachmap: warning: {out_dir / PARQUET_NAME} not written: "
              f"{_one_line(str(err))}", file=sys.stderr)


def _write_parquet(path: Path, rows: Sequence[Row], cols: Sequence[str]) -> None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return
    data: dict[str, Any] = {}
    for c in cols:
        vals = [row.get(c) for row in rows]
        nums = [v for v in vals if v is not None]
        if c == "index":
            data[c] = pa.array(vals, type=pa.int64())
        elif nums and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                          for v in nums):
            data[c] = pa.array([None if v is None else float(v) for v in vals],
                               type=pa.float64())
        else:
            data[c] = pa.array([None if v is None else _cell(v) for v in vals],
                               type=pa.string())
    sink = pa.BufferOutputStream()
    pq.write_table(pa.table(data), sink)
    _atomic_write(path, sink.getvalue().to_pybytes())


# ------------------------------------------------------------------------ summaries


def summarize_map(path: Path, spec: SweepSpec) -> Row:
    """The area, overlap and type columns of a design's map file (every layer, every
    radius of the sweep)."""
    from reachmap.analysis.problem_types import classify
    from reachmap.io.hdf5 import load_stack

    stack = load_stack(path, witnesses=False)
    row: Row = {}
    for m in stack.layers:
        h = float(m.target_height)
        row["area_m" + layer_suffix(spec.heights, h)] = float(
            m.manipulation.feasible.sum()) * m.manipulation.resolution ** 2
        for r in spec.radii:
            pt = classify(m, r)
            s = layer_suffix(spec.heights, h, r)
            smaller = min(pt.area_o, pt.area_m)
            row.update({f"area_o{s}": pt.area_o, f"overlap{s}": pt.area_overlap,
                        f"overlap_frac{s}": pt.area_overlap / smaller if smaller else 0.0,
                        f"type{s}": pt.type})
    if "seconds_total" in stack.layers[0].extra:
        row["_file_seconds"] = float(stack.layers[0].extra["seconds_total"])
    return row


def study_summary(path: Path, n: int, seed: int = 0) -> Row:
    """The Table II summary of a design's map (:func:`reachmap.planning.study.run_study`
    with N TROIs whose radii are drawn in the map's radius range, its default verifier:
    the arm's IK on the map's robot), on the map's first target-height layer: success per
    algorithm [%], mean Avg(c) over the path lengths per algorithm [energy units], mean
    eta_bc [-], wall time [s]."""
    from reachmap.io.hdf5 import load_stack
    from reachmap.planning.regions import MapRegions
    from reachmap.planning.study import StudyConfig, run_study

    m = load_stack(path).layers[0]
    r = m.observation.r
    res = run_study(MapRegions(m), StudyConfig(n=n, seed=seed, r_min=float(r[0]),
                                               r_max=float(r[-1])))
    row: Row = {"study_n": n, "study_seconds": res.seconds}
    for a in STUDY_ALGS:
        row[f"study_success_{a}"] = 100.0 * res.success_rate(a)
        row[f"study_cost_{a}"] = float(res.avg_cost(a).mean())
    row["study_eta_bc"] = float(res.eta_bc().mean())
    return row


# ------------------------------------------------------------------------- the run


def _header_matches(path: Path, design: Design, spec: SweepSpec) -> bool:
    """Whether an existing map file is the design's (robot, build settings, heights)."""
    from reachmap.io.hdf5 import read_header

    try:
        h = read_header(path)
    except ReachmapError:
        return False
    want = json.loads(json.dumps(spec.build_config().to_dict()))
    got = (h.get("config") or {}).get("build")
    hs = h.get("target_heights") or [0.0]
    return (h.get("robot_sha256") == design.source.sha256 and got == want
            and [float(x) for x in hs] == list(spec.heights))


def _why(err: BaseException) -> str:
    return str(err) if isinstance(err, ReachmapError) else f"{type(err).__name__}: {err}"


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _study_into(row: Row, path: Path, n: int) -> None:
    """Add the study columns to an ok row; a study that fails leaves them empty and says
    why in ``error`` (the maps stay ok)."""
    try:
        row.update(study_summary(path, n))
    except Exception as err:  # noqa: BLE001 - one design's study, not the sweep
        row["error"] = _one_line(f"study: {_why(err)}")


def _base_row(d: Design, key: str) -> Row:
    row: Row = {"id": d.id, "index": d.index, "status": "pending", "error": None,
                **d.params, "map": f"{MAP_DIR}/{d.id}.h5", "build_key": key,
                "robot_sha256": d.source.sha256 if d.source is not None else None}
    return row


def _say(progress: bool, text: str) -> None:
    if progress:
        print(f"reachmap sweep: {text}", file=sys.stderr, flush=True)


def run_sweep(spec: SweepSpec, out_dir: str | Path, *, client: Any = None,
              study: int | None = None, progress: bool = True,
              on_row: Callable[[Row], None] | None = None) -> list[Row]:
    """Build the maps of every design of ``spec`` into ``DIR/maps`` and tabulate them.

    Args:
        spec: the sweep (:func:`~reachmap.sweep.load_sweep`).
        out_dir: DIR (created); see the module docstring for what it holds.
        client: a ``dask.distributed.Client`` to build on, or None (serial, here).
        study: N > 0: a Table II study of N TROIs on each design's map
            (:func:`study_summary`, run in this process as each map arrives).
        progress: the builds' progress and one line per design on stderr.
        on_row: called with the row of each design built (or found built) in this run,
            as it is written.

    Returns:
        The rows, in design order (the content of ``designs.csv``).

    Raises:
        ConfigError: ``study`` is not a positive integer, or DIR cannot be written.
    """
    from reachmap.builder.jobs import BuildJob, run_jobs

    if study is not None and (isinstance(study, bool) or not isinstance(study, int)
                              or study < 1):
        raise ConfigError(f"sweep: study must be an integer >= 1 (TROIs), got {study!r}")
    out = Path(out_dir)
    try:
        (out / MAP_DIR).mkdir(parents=True, exist_ok=True)
        _atomic_write(out / SPEC_NAME, spec.text.encode("utf-8"))
    except OSError as err:
        raise ConfigError(f"cannot write the sweep folder {out}: {err.strerror or err}"
                          ) from err
    cfg = spec.build_config()
    key = build_key(spec)
    cols = columns(spec, study)
    old = {r["id"].split("-", 1)[-1]: r for r in read_rows(out) if r.get("status") == "ok"}
    rows: list[Row] = [_base_row(d, key) for d in spec.designs]
    todo: list[Design] = []
    for d, row in zip(spec.designs, rows, strict=True):
        path = out / row["map"]
        if not d.ok:
            row.update(status="error", error=d.error, seconds=0.0)
            continue
        prev = old.get(d.digest)
        prev_path = None if prev is None else out / str(prev.get("map") or "")
        if (prev is not None and prev.get("robot_sha256") == d.source.sha256
                and prev.get("build_key") == key and prev_path is not None
                and prev_path.is_file()):
            if prev_path != path:  # renumbered: the map follows its design's id
                os.replace(prev_path, path)
            row.update({c: prev.get(c) for c in result_columns(spec, study)
                        if c in prev and c not in ("map", "build_key", "robot_sha256")})
            row["status"] = "ok"
            continue
        if path.exists() and not _header_matches(path, d, spec):
            path.unlink()
        todo.append(d)
    by_id = {row["id"]: row for row in rows}
    done = [0]
    # rows carried over without a study that this run wants: studied now
    for row in rows:
        if study and row["status"] == "ok" and row.get("study_n") != study:
            _study_into(row, out / row["map"], study)
    write_rows(out, rows, cols)
    n_skip = sum(1 for r in rows if r["status"] == "ok")
    if n_skip:
        _say(progress, f"{n_skip} of {len(rows)} designs already built in {out} (skipped)")
    for row in rows:
        if row["status"] == "error":
            _say(progress, f"design {row['id']} cannot be made: {row['error']}")

    def finish(outcome: Any) -> None:
        row = by_id[outcome.name]
        path = out / row["map"]
        if outcome.error is None:
            try:
                s = summarize_map(path, spec)
                fsec = s.pop("_file_seconds", None)
                row.update(s)
                row["seconds"] = (float(outcome.seconds) if not outcome.skipped
                                  else fsec)
                row.update(status="ok", error=None)
                if study:
                    _study_into(row, path, study)
            except Exception as err:  # noqa: BLE001 - one design's summary, not the sweep
                row.update(status="error", error=_one_line(f"summary: {_why(err)}"))
        else:
            row.update(status="error", error=_one_line(outcome.error),
                       seconds=float(outcome.seconds))
        write_rows(out, rows, cols)
        done[0] += 1
        kinds = ", ".join(f"{row.get('type' + layer_suffix(spec.heights, h, r))}"
                          for h in spec.heights for r in spec.radii)
        what = (f"ok in {row['seconds'] or 0:.1f} s, type {kinds}"
                if row["status"] == "ok" else f"FAILED: {row['error']}")
        _say(progress, f"[{done[0]}/{len(todo)}] design {row['id']}: {what}")
        if on_row is not None:
            on_row(row)

    if todo:
        jobs = [BuildJob.from_source(d.source, cfg, heights=spec.heights, name=d.id)
                for d in todo]
        paths = [out / MAP_DIR / f"{d.id}.h5" for d in todo]
        t0 = time.perf_counter()
        run_jobs(jobs, paths, client=client, overwrite=False, progress=progress,
                 keep_going=True, on_done=finish)
        n_ok = sum(1 for d in todo if by_id[d.id]["status"] == "ok")
        _say(progress, f"{len(todo)} build(s) in {time.perf_counter() - t0:.1f} s: {n_ok} ok, "
                       f"{len(todo) - n_ok} failed")
    write_rows(out, rows, cols)
    return rows


def summary_table(rows: Sequence[Row], spec: SweepSpec) -> str:
    """The rows as a text table: id, parameters, per radius type and overlap [m^2], build
    seconds, status (the error, shortened, for a failed design)."""
    heads = ["id", *spec.parameters]
    per = [(h, r) for h in spec.heights for r in spec.radii]
    for h, r in per:
        s = layer_suffix(spec.heights, h, r).lstrip("_")
        heads += [f"type {s}", f"overlap {s} [m^2]"]
    heads += ["seconds", "status"]
    body = []
    for row in rows:
        cells = [row["id"], *(format_value(row.get(p)) for p in spec.parameters)]
        for h, r in per:
            s = layer_suffix(spec.heights, h, r)
            t, ov = row.get(f"type{s}"), row.get(f"overlap{s}")
            cells += ["-" if t is None else str(t), "-" if ov is None else f"{ov:.3f}"]
        sec = row.get("seconds")
        cells.append("-" if sec is None else f"{sec:.1f}")
        st = row["status"]
        if st == "error":
            err = str(row.get("error") or "")
            st = "error: " + (err if len(err) <= 70 else err[:67] + "...")
        cells.append(st)
        body.append(cells)
    widths = [max(len(str(c)) for c in col) for col in zip(heads, *body, strict=True)]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(r_, widths, strict=True)).rstrip()
             for r_ in [heads, *body]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
