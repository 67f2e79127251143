"""Builds as jobs: one map file per job (a robot, a build config, its target heights),
run here one after another or as Dask tasks on a cluster.

A job carries the robot's two texts (the effective URDF and the resolved TOML that a map
stores), so a worker needs only the package: no shared filesystem, no robot files. On a
cluster each job is cut into independent tasks, one per height, flood and map (R_m, and
the R_o chain over the radii): :func:`reachmap.builder.build_part` on the worker, whose
results the client stores as they arrive (``PATH.partial/parts``) and joins
(:func:`~reachmap.builder._pipeline.assemble_parts`, :func:`~reachmap.builder.merge_maps`)
into exactly the map that the serial build makes. A killed worker's task is run again by
Dask (from its per-layer checkpoints when the new worker shares the old one's disk); a
killed client, started again, submits only the parts it has not stored.

Serial (``client=None``) a job is :func:`~reachmap.builder.build_map_file` for one height,
and the same build per height for several (:class:`~reachmap.maps.MapStack`).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from reachmap.builder._config import BuildConfig
from reachmap.builder._context import MANIP, OBS
from reachmap.builder._layers import _Layer
from reachmap.errors import ConfigError, ReachmapError

if TYPE_CHECKING:  # pragma: no cover
    from reachmap.maps import ReachMap
    from reachmap.model.registry import RobotSource

__all__ = ["BuildJob", "JobOutcome", "check_heights", "run_jobs"]

PART_RETRIES = 2
"""Times Dask runs a part again after it raised (a worker that dies is replaced and its
tasks are rescheduled by the scheduler anyway, up to its ``allowed-failures``)."""


def check_heights(heights: Sequence[float], tol: float = 0.01) -> tuple[float, ...]:
    """The target heights [m] of a build, ascending: finite, within +-2 m, at least ``tol``
    [m] apart. Raises ConfigError naming the problem."""
    from reachmap.model.robot import MAX_TARGET_HEIGHT

    hs = [float(h) for h in heights]
    if not hs:
        raise ConfigError("target heights: give at least one height [m]")
    for h in hs:
        if not np.isfinite(h) or abs(h) > MAX_TARGET_HEIGHT:
            raise ConfigError(f"target height {h!r} m: must be within +-{MAX_TARGET_HEIGHT:g} m "
                              "of the ground the body stands on")
    hs.sort()
    for a, b in zip(hs, hs[1:], strict=False):
        if b - a < tol:
            raise ConfigError(f"target heights {a:g} and {b:g} m are closer than {tol:g} m: "
                              "give each layer once")
    return tuple(hs)


@dataclass(frozen=True)
class BuildJob:
    """One map file to build.

    Attributes:
        name: a label (the robot's name, a design id).
        urdf_text, toml_text: the robot's effective URDF and resolved TOML (what a map
            stores, :class:`~reachmap.model.registry.RobotSource`).
        cfg: build parameters.
        heights: target heights [m] above the ground, ascending (one map layer each).
    """

    name: str
    urdf_text: str = field(repr=False)
    toml_text: str = field(repr=False)
    cfg: BuildConfig = field(default_factory=BuildConfig)
    heights: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        object.__setattr__(self, "heights", check_heights(self.heights))

    @property
    def sha256(self) -> str:
        """The robot's hash, as :attr:`RobotSource.sha256` computes it."""
        from reachmap.io.hdf5 import robot_sha256

        return robot_sha256(self.urdf_text, self.toml_text)

    @classmethod
    def from_source(cls, src: RobotSource, cfg: BuildConfig | None = None,
                    heights: Sequence[float] = (0.0,), name: str | None = None) -> BuildJob:
        """The job of a robot read by :func:`~reachmap.model.registry.read_robot`."""
        return cls(name or src.name, src.urdf_text, src.toml_text,
                   BuildConfig() if cfg is None else cfg, tuple(heights))

    def key(self) -> str:
        """A short hash of everything that decides the map (robot, config, heights)."""
        h = hashlib.sha256()
        for part in (self.sha256, json.dumps(self.cfg.to_dict(), sort_keys=True),
                     json.dumps(list(self.heights))):
            h.update(part.encode())
        return h.hexdigest()[:16]


@dataclass(frozen=True)
class JobOutcome:
    """What became of one job.

    Attributes:
        name: the job's name.
        path: the map file.
        error: one line when the job failed (nothing was written), else None.
        seconds: time of its build [s] (0 when skipped): wall time here, the sum of its
            parts' times on a cluster (time waiting for a worker left out).
        skipped: the file existed and was kept (``overwrite`` False).
    """

    name: str
    path: Path
    error: str | None = None
    seconds: float = 0.0
    skipped: bool = False

    @property
    def ok(self) -> bool:
        return self.error is None


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    msg = text[0] if text else ""
    return msg if isinstance(err, ReachmapError) else f"{type(err).__name__}: {msg}"


def run_jobs(jobs: Sequence[BuildJob], paths: Sequence[str | os.PathLike[str]], *,
             client: Any = None, overwrite: bool = False, progress: bool = True,
             keep_going: bool = True, check: bool = True,
             on_done: Callable[[JobOutcome], None] | None = None) -> list[JobOutcome]:
    """Build every job into its file.

    Args:
        jobs: what to build.
        paths: the ``.h5`` file of each job (written atomically; nothing is written for a
            failed job, and a good file is never half-replaced).
        client: a ``dask.distributed.Client`` (its workers build the parts, several jobs
            at once), or None: each job in this process, one after another.
        overwrite: rebuild a job whose file exists (else it is skipped and kept).
        progress: show progress on stderr (serial: the build's bar; on a cluster: one
            line per finished part).
        keep_going: a failing job gives an outcome with its error and the others go on;
            False: its exception is raised (after the jobs already running finish).
        check: check each robot first, in this process
            (:func:`reachmap.model.check.check_robot`, what ``reachmap build`` does): an
            error fails the job before anything is built, warnings go to stderr.
        on_done: called in this process with each job's outcome, as each finishes.

    Returns:
        one outcome per job, in the order of ``jobs``.
    """
    if len(jobs) != len(paths):
        raise ConfigError(f"run_jobs: {len(jobs)} jobs but {len(paths)} paths")
    ps = [Path(os.fspath(p)) for p in paths]
    if len(set(ps)) != len(ps):
        raise ConfigError("run_jobs: two jobs write the same file")
    out: list[JobOutcome | None] = [None] * len(jobs)

    def settle(i: int) -> bool:
        """Outcome of job i without a build (its file kept, or its robot refused)."""
        job, p = jobs[i], ps[i]
        if p.exists() and not overwrite:
            out[i] = JobOutcome(job.name, p, skipped=True)
        elif check and (err := _check_job(job, keep_going)) is not None:
            out[i] = JobOutcome(job.name, p, err)
        else:
            return False
        if on_done is not None:
            on_done(out[i])
        return True

    if client is None:  # in order: each job checked just before its build
        for i in range(len(jobs)):
            if not settle(i):
                out[i] = _run_serial(jobs[i], ps[i], progress, keep_going)
                if on_done is not None:
                    on_done(out[i])
    else:  # every robot checked here before anything is submitted
        todo = [i for i in range(len(jobs)) if not settle(i)]
        _run_dask(client, [jobs[i] for i in todo], [ps[i] for i in todo], progress,
                  keep_going, todo, out, on_done)
    return [o for o in out if o is not None]


def _check_job(job: BuildJob, keep_going: bool) -> str | None:
    """:func:`~reachmap.model.check.check_robot` on a job's robot: its warnings printed on
    stderr, its error returned as one line (raised when not ``keep_going``)."""
    from reachmap.model.check import check_robot
    from reachmap.model.registry import load_robot, read_robot_text

    try:
        src = read_robot_text(job.toml_text, ".", job.name, urdf_text=job.urdf_text)
        for w in check_robot(src, load_robot(src)).warnings:
            print(f"reachmap: warning: {job.name}: {w}", file=sys.stderr)
    except ReachmapError as err:
        if not keep_going:
            raise
        return _one_line(err)
    return None


# --------------------------------------------------------------------------- serial


def _run_serial(job: BuildJob, path: Path, progress: bool, keep_going: bool) -> JobOutcome:
    t = time.perf_counter()
    try:
        _build_serial(job, path, progress)
    except (ReachmapError, OSError, ValueError, RuntimeError, MemoryError) as err:
        if not keep_going:
            raise
        return JobOutcome(job.name, path, _one_line(err), time.perf_counter() - t)
    return JobOutcome(job.name, path, None, time.perf_counter() - t)


def _build_serial(job: BuildJob, path: Path, progress: bool) -> Any:
    """One job in this process: each height's build checkpointed in ``PATH.partial``
    (``height_K`` sub-folders for several heights), then the file written atomically;
    returns the map (a MapStack for several heights)."""
    import reachmap.builder as builder  # looked up now: tests replace build_maps
    from reachmap.builder._files import checkpoint_dir
    from reachmap.builder.progress import progress_bar
    from reachmap.io.hdf5 import save_map
    from reachmap.model.registry import robot_from_texts

    ckpt = checkpoint_dir(path)
    maps = []
    for k, h in enumerate(job.heights):
        robot = robot_from_texts(job.urdf_text, job.toml_text, job.name, target_height=h)
        cb, close = progress_bar() if progress else (None, lambda: None)
        if progress and len(job.heights) > 1:
            print(f"reachmap: {job.name}: target height {h:+.3f} m ({k + 1} of "
                  f"{len(job.heights)})", file=sys.stderr)
        try:
            sub = ckpt if len(job.heights) == 1 else ckpt / f"height_{k}"
            maps.append(builder.build_maps(robot, job.urdf_text, job.toml_text, job.sha256,
                                           job.cfg, progress=cb, checkpoint_dir=sub))
        finally:
            close()
    m = _stack(maps)
    save_map(m, path, overwrite=True)
    shutil.rmtree(ckpt, ignore_errors=True)
    return m


def _stack(maps: list[ReachMap]) -> Any:
    """One map, or the :class:`~reachmap.maps.MapStack` of several heights."""
    if len(maps) == 1:
        return maps[0]
    from reachmap.maps import MapStack

    return MapStack(layers=tuple(maps))


# --------------------------------------------------------------------------- on Dask

_PART_LOCK = threading.Lock()  # one part at a time per worker process (numba's threads)


@dataclass(frozen=True)
class _PartTask:
    """One task: map ``which`` of flood ``flood`` at height index ``k`` of a job."""

    job: BuildJob
    k: int
    flood: int
    which: str

    @property
    def label(self) -> str:
        what = "R_m" if self.which == MANIP else "R_o"
        fl = f" flood {self.flood}" if self.job.cfg.floods > 1 else ""
        return f"{self.job.name} h={self.job.heights[self.k]:+.3f}{fl} {what}"

    @property
    def stem(self) -> str:
        return f"h{self.k}_f{self.flood}_{self.which}"

    def dask_key(self) -> str:
        return f"reachmap-part-{self.job.key()}-{self.stem}"


def _worker_threads() -> int:
    """The threads of the Dask worker running this task (1 outside a worker)."""
    try:
        from distributed import get_worker

        w = get_worker()
    except (ImportError, ValueError):
        return 1
    n = getattr(w, "nthreads", None) or getattr(getattr(w, "state", None), "nthreads", 1)
    return max(1, int(n))


@dataclass(frozen=True)
class _PartError:
    """A part whose build raised a ReachmapError (the robot or config is wrong): sent back
    as a value, so that Dask does not retry what would fail again."""

    message: str


def _compute_part(task: _PartTask, extent0: Sequence[float] | None = None) -> Any:
    """A worker's task: build one part (:func:`reachmap.builder.build_part`) with numba's
    threads set to the worker's share of the cores, checkpointed on the worker's disk
    (a retry on the same disk resumes from its layers). A ReachmapError comes back as a
    :class:`_PartError`; other exceptions raise (Dask retries them)."""
    try:
        return _compute_part_raw(task, extent0)
    except ReachmapError as err:
        return _PartError(_one_line(err))


def _compute_part_raw(task: _PartTask, extent0: Sequence[float] | None = None) -> Any:
    """:func:`_compute_part` without the error conversion."""
    import numba

    from reachmap.builder._pipeline import build_part, flood_config
    from reachmap.model.registry import robot_from_texts

    job = task.job
    with _PART_LOCK:
        numba.set_num_threads(min(_worker_threads(), numba.config.NUMBA_NUM_THREADS))
        robot = robot_from_texts(job.urdf_text, job.toml_text, job.name,
                                 target_height=job.heights[task.k])
        ck = Path(tempfile.gettempdir()) / "reachmap-parts" / f"{job.key()}-{task.stem}"
        part = build_part(robot, job.sha256, flood_config(job.cfg, task.flood, extent0),
                          task.which, checkpoint_dir=ck)
        shutil.rmtree(ck, ignore_errors=True)
    return part


def _part_extent(part: Any) -> list[float]:
    return [float(part.x[0]), float(part.x[-1]), float(part.y[0]), float(part.y[-1])]


def _save_part(folder: Path, task: _PartTask, part: Any) -> None:
    """Store a finished part on the client (atomic: temporary file, rename): its layers in
    ``STEM.npz``, everything else in ``STEM.json``."""
    folder.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {"x": part.x, "y": part.y}
    for i, lay in enumerate(part.layers):
        arrays[f"feasible_{i}"] = lay.feasible
        arrays[f"q_{i}"] = lay.q
        arrays[f"quality_{i}"] = lay.quality
        arrays[f"stats_{i}"] = np.array([lay.solves, lay.seconds, lay.seconds_closure])
    if part.signs is not None:
        arrays["signs"] = np.asarray(part.signs)
    meta = {"job": task.job.key(), "stem": task.stem, "which": part.which,
            "layers": len(part.layers), "forward_samples": part.forward_samples,
            "stages": part.stages, "seconds": part.seconds}
    tmp = folder / f".{task.stem}.tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, folder / f"{task.stem}.npz")
    tmpj = folder / f".{task.stem}.tmp.json"
    tmpj.write_text(json.dumps(meta))
    os.replace(tmpj, folder / f"{task.stem}.json")


def _load_part(folder: Path, task: _PartTask) -> Any:
    """A part stored by :func:`_save_part` for this very job, else None (missing, damaged
    or another job's: it is built again). Never unpickles."""
    from reachmap.builder._pipeline import MapPart

    pj, pz = folder / f"{task.stem}.json", folder / f"{task.stem}.npz"
    if not (pj.is_file() and pz.is_file()):
        return None
    try:
        meta = json.loads(pj.read_text())
        if meta.get("job") != task.job.key() or meta.get("which") != task.which:
            return None
        with np.load(pz, allow_pickle=False) as z:
            layers = []
            for i in range(int(meta["layers"])):
                st = z[f"stats_{i}"]
                layers.append(_Layer(z[f"feasible_{i}"].astype(bool), z[f"q_{i}"].astype(float),
                                     z[f"quality_{i}"].astype(float), int(st[0]), float(st[1]),
                                     float(st[2])))
            signs = z["signs"].copy() if "signs" in z.files else None
            x, y = z["x"].copy(), z["y"].copy()
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return MapPart(task.which, x, y, signs, int(meta["forward_samples"]), layers,
                   list(meta["stages"]), float(meta["seconds"]))


@dataclass
class _JobState:
    """The client's book-keeping of one job on the cluster."""

    index: int
    job: BuildJob
    path: Path
    folder: Path
    parts: dict[tuple[int, int, str], Any] = field(default_factory=dict)
    error: str | None = None
    done: bool = False

    def tasks(self) -> list[_PartTask]:
        return [_PartTask(self.job, k, f, w) for k in range(len(self.job.heights))
                for f in range(self.job.cfg.floods) for w in (MANIP, OBS)]


def _run_dask(client: Any, jobs: list[BuildJob], paths: list[Path], progress: bool,
              keep_going: bool, index: list[int], out: list[JobOutcome | None],
              on_done: Callable[[JobOutcome], None] | None) -> None:
    """Submit every missing part of every job, store parts as they come, finish jobs."""
    from distributed import as_completed

    from reachmap.builder._files import checkpoint_dir

    states = [_JobState(i, j, p, checkpoint_dir(p) / "parts")
              for i, j, p in zip(index, jobs, paths, strict=True)]
    futures: dict[Any, tuple[_JobState, _PartTask]] = {}
    total = sum(len(s.tasks()) for s in states)
    n_done = 0

    def say(msg: str) -> None:
        if progress:
            print(f"reachmap: {msg}", file=sys.stderr, flush=True)

    def submit(st: _JobState, task: _PartTask, extent0: Any = None) -> Any:
        fut = client.submit(_compute_part, task, extent0, key=task.dask_key(),
                            retries=PART_RETRIES, pure=False)
        futures[fut] = (st, task)
        return fut

    first: dict[tuple[int, int], Any] = {}  # (job, height) -> extent of flood 0's grid
    waiting: dict[tuple[int, int], list[_PartTask]] = {}
    for st in states:
        for task in st.tasks():
            part = _load_part(st.folder, task)
            if part is not None:
                st.parts[(task.k, task.flood, task.which)] = part
                n_done += 1
                if task.flood == 0:
                    first[(st.index, task.k)] = _part_extent(part)
    if n_done:
        say(f"{n_done} of {total} parts found in the checkpoints, not built again")
    for st in states:
        for task in st.tasks():
            if (task.k, task.flood, task.which) in st.parts:
                continue
            if task.flood == 0:
                submit(st, task)
            elif (st.index, task.k) in first:
                submit(st, task, first[(st.index, task.k)])
            else:
                waiting.setdefault((st.index, task.k), []).append(task)
    for st in states:
        _maybe_finish(st, say, out, on_done)

    ac = as_completed(list(futures))
    for fut in ac:
        st, task = futures.pop(fut)
        try:
            part = fut.result()
            if isinstance(part, _PartError):
                raise ReachmapError(part.message)
        except Exception as err:  # noqa: BLE001 - a task's error ends its job only
            if not keep_going:
                raise
            if st.error is None:
                st.error = f"{task.label}: {_one_line(err)}"
            _maybe_finish(st, say, out, on_done)
            continue
        _save_part(st.folder, task, part)
        st.parts[(task.k, task.flood, task.which)] = part
        n_done += 1
        say(f"[{n_done}/{total}] {task.label}: {int(sum(l.feasible.sum() for l in part.layers))}"
            f" feasible cells, {part.seconds:.0f} s")
        if task.flood == 0 and (st.index, task.k) in waiting:
            ext = _part_extent(part)
            for t in waiting.pop((st.index, task.k)):
                ac.add(submit(st, t, ext))
        _maybe_finish(st, say, out, on_done)


def _maybe_finish(st: _JobState, say: Callable[[str], None], out: list[JobOutcome | None],
                  on_done: Callable[[JobOutcome], None] | None) -> None:
    """Write a job's file once all its parts are in (or record its error)."""
    if st.done:
        return
    tasks = st.tasks()
    if st.error is None and any((t.k, t.flood, t.which) not in st.parts for t in tasks):
        return
    st.done = True
    if st.error is None:
        try:
            _write_job(st)
        except (ReachmapError, OSError, ValueError) as err:
            st.error = _one_line(err)
    # on a cluster: the parts' compute time (waiting in the queue left out)
    o = JobOutcome(st.job.name, st.path, st.error,
                   float(sum(p.seconds for p in st.parts.values())))
    out[st.index] = o
    say(f"{st.job.name}: {'wrote ' + str(st.path) if o.ok else 'failed: ' + str(o.error)}")
    if on_done is not None:
        on_done(o)


def _write_job(st: _JobState) -> None:
    """Join a job's parts into its maps (floods merged) and write its file."""
    from reachmap.builder._pipeline import DEFAULT_PIPELINE, assemble_parts, flood_config
    from reachmap.builder.merge import merge_maps
    from reachmap.io.hdf5 import save_map
    from reachmap.model.registry import robot_from_texts

    job = st.job
    maps = []
    for k, h in enumerate(job.heights):
        robot = robot_from_texts(job.urdf_text, job.toml_text, job.name, target_height=h)
        floods = []
        for f in range(job.cfg.floods):
            parts = {w: st.parts[(k, f, w)] for w in (MANIP, OBS)}
            cfg_f = flood_config(job.cfg, f, None if f == 0 else _part_extent(
                st.parts[(k, 0, MANIP)]))
            seconds = max(p.seconds for p in parts.values())
            floods.append(assemble_parts(robot, job.urdf_text, job.toml_text, job.sha256,
                                         cfg_f if job.cfg.floods > 1 else job.cfg, parts,
                                         DEFAULT_PIPELINE, seconds))
        if len(floods) == 1:
            maps.append(floods[0])
        else:
            m = merge_maps(floods)
            m.config["build"] = job.cfg.to_dict()
            m.extra["flood_seeds"] = [job.cfg.seed + f for f in range(job.cfg.floods)]
            maps.append(m)
    save_map(_stack(maps), st.path, overwrite=True)
    shutil.rmtree(st.folder.parent, ignore_errors=True)
