"""Forward sampling: random arm configurations, the ground cells their flame axis and
optical axis hit (the seeds of the first layers, :class:`_Samples`), and the grid extent
they fix ("everything the arm can reach", :func:`_grid_axes`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numba as nb
import numpy as np

from reachmap._rows import run_rows
from reachmap.builder._config import BuildConfig
from reachmap.constraints.nsv import _area_ratio
from reachmap.errors import ReachmapError
from reachmap.model.kinematics import fk_batch
from reachmap.model.robot import RobotModel


@nb.njit(cache=True, nogil=True)
def _ratio_rows(first, step, T, pts, r, fx, fy, cx, cy, w, h, out):
    """Normalised image area of the disc of radius r [m] at pts[i] (n, 2) [m] seen from the
    camera poses T[i] (n, 4, 4), rows i = first, first + step, ...; writes out (n,)."""
    for i in range(first, T.shape[0], step):
        out[i] = _area_ratio(T[i], fx, fy, cx, cy, w, h, pts[i, 0], pts[i, 1], r)


def _ratio_batch(T: np.ndarray, pts: np.ndarray, r: float, fx: float, fy: float, cx: float,
                 cy: float, w: float, h: float) -> np.ndarray:
    """:func:`_ratio_rows` over every row on numba's thread count; returns (n,)."""
    out = np.empty(T.shape[0])
    run_rows(_ratio_rows, (T, pts, r, fx, fy, cx, cy, w, h, out), T.shape[0], min_rows=256)
    return out


def _grid_axis(lo: float, hi: float, res: float) -> np.ndarray:
    i0, i1 = math.floor(lo / res), math.ceil(hi / res)
    return np.round(np.arange(i0, i1 + 1) * res, 9)


def _free_samples(collides: Callable[[np.ndarray], np.ndarray] | None, Q: np.ndarray,
                  used: np.ndarray, n_lead: int) -> np.ndarray:
    """Which forward samples the build keeps: collision-free ones among the ``used``
    samples and among the leading samples, enough of them for ``n_lead`` collision-free
    ones (restarts). Only those are checked, so the kept samples, in their order, are the
    same as if every sample had been checked.

    Args:
        collides: ``robot.collides`` (None: collisions ignored, every sample is free).
        Q: samples [rad], shape (n, nq).
        used: bool, shape (n,): the samples with a ground hit.
        n_lead: collision-free leading samples wanted.

    Returns:
        bool, shape (n,): checked and collision-free (False for samples not checked).
    """
    n = len(Q)
    checked = np.zeros(n, dtype=bool)
    free = np.zeros(n, dtype=bool)
    todo = used.copy()
    lead = min(n, 2 * n_lead + 64)
    while True:
        todo[:lead] = True
        todo &= ~checked  # a longer lead checks only the samples not checked yet
        idx = np.nonzero(todo)[0]
        free[idx] = True if collides is None else ~collides(Q[idx])
        checked |= todo
        if lead == n or free[:lead].sum() >= n_lead:
            return free
        lead = min(n, 2 * lead)


@dataclass
class _Samples:
    """The forward samples a build keeps (collision-free ones only)."""

    P: np.ndarray  # (a, 3) ground hits of the flame axis near the EPMC band [m]
    Qm: np.ndarray  # (a, nq) their configurations [rad]
    G: np.ndarray  # (b, 3) ground hits of the optical axis, disc seen well enough [m]
    Qo: np.ndarray  # (b, nq) their configurations [rad]
    Tk: np.ndarray  # (b, 4, 4) their camera poses in B
    lead_m: np.ndarray  # (c, nq) the leading collision-free samples: the closures' pools
    restarts_m: np.ndarray  # (d, nq) the first of them: random restarts of frontier cells
    lead_o: np.ndarray  # (c', nq) and (d', nq): the same for R_o (the same arrays when
    restarts_o: np.ndarray  # both maps solve over the same joints)
    n_free: int  # samples checked and collision-free


def _sample_forward(robot: RobotModel, cfg: BuildConfig) -> _Samples:
    """Draw ``cfg.n_samples`` configurations uniformly within the joint limits (random
    stream ``default_rng(cfg.seed)``) and keep the collision-free ones that hit the ground
    usefully: the flame axis within [0.5 eps_min, 1.5 eps_max] of the tip (R_m), the
    optical axis from above, the smallest TROI seen at >= half the area ratio (R_o).

    When the camera is not on the tool's chain (:meth:`RobotModel.for_map`), each map's
    samples hold the joints off its chain at their stow values (which moves neither its
    frame nor its hits) and are checked for collisions so."""
    radii = cfg.grid.radii
    nq = robot.nq
    rng = np.random.default_rng(cfg.seed)
    lo, hi = robot.chain.lower, robot.chain.upper
    Q = rng.uniform(lo, hi, size=(cfg.n_samples, nq))
    rm, ro = robot.for_map("manipulation"), robot.for_map("observation")
    if rm is not robot or ro is not robot:
        return _split_samples(robot, rm, ro, cfg, Q)
    hit_m, P = _tool_hits(robot, Q)
    use_o, G, Tc = _camera_hits(robot, Q, float(radii[0]))
    n_restarts, n_lead = _lead_counts(cfg)
    free = _free_samples(robot.collides if cfg.collision else None, Q, hit_m | use_o, n_lead)
    lead = Q[np.nonzero(free)[0][:n_lead]]
    restarts = lead[:n_restarts].copy()
    return _Samples(P=P[free[hit_m]], Qm=Q[hit_m & free], G=G[free[use_o]],
                    Qo=Q[use_o & free], Tk=Tc[use_o & free], lead_m=lead,
                    restarts_m=restarts, lead_o=lead, restarts_o=restarts,
                    n_free=int(free.sum()))


def _lead_counts(cfg: BuildConfig) -> tuple[int, int]:
    """(random restarts, leading collision-free samples) the build's floods take from the
    forward samples."""
    n_restarts = max(cfg.manip.restarts, cfg.obs.restarts, cfg.obs.restarts_next)
    return n_restarts, max(n_restarts, cfg.manip.closure_restarts, cfg.obs.closure_restarts)


def _tool_hits(robot: RobotModel, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Samples whose flame axis meets the ground near the EPMC band: mask (n,), points
    (a, 3) [m]."""
    task = robot.config.task
    Tt = fk_batch(robot.chain, robot.tool, Q)
    ax = Tt[:, :3, :3] @ robot.tool_axis
    tip = Tt[:, :3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -tip[:, 2] / ax[:, 2]
    hit = (ax[:, 2] < 0) & (t >= 0.5 * task.eps_min) & (t <= 1.5 * task.eps_max)
    return hit, tip[hit] + t[hit, None] * ax[hit]


def _camera_hits(robot: RobotModel, Q: np.ndarray, r: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples whose optical axis meets the ground from above, the disc of radius r [m]
    there seen at >= half the area ratio: mask (n,), points (b, 3) [m], camera poses
    (n, 4, 4)."""
    task, cam = robot.config.task, robot.config.camera
    Tc = fk_batch(robot.chain, robot.camera, Q)
    zc, pc = Tc[:, :3, 2], Tc[:, :3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        tc = -pc[:, 2] / zc[:, 2]
    hit = (zc[:, 2] < -0.1) & (pc[:, 2] > 0)
    G = pc[hit] + tc[hit, None] * zc[hit]
    ratio = _ratio_batch(np.ascontiguousarray(Tc[hit]), np.ascontiguousarray(G[:, :2]),
                         float(r), cam.fx, cam.fy, cam.cx, cam.cy, float(cam.width),
                         float(cam.height))
    keep = np.isfinite(ratio) & (ratio >= 0.5 * task.delta)
    use = np.zeros(len(Q), dtype=bool)
    use[np.nonzero(hit)[0][keep]] = True
    return use, G[keep], Tc


def _split_samples(robot: RobotModel, rm: RobotModel, ro: RobotModel, cfg: BuildConfig,
                   Q: np.ndarray) -> _Samples:
    """:func:`_sample_forward` for maps that solve over different joints: the samples Q
    (n, nq) held at the stow values off each map's chain, hits and collisions per map."""
    Qm = np.clip(Q, rm.chain.lower, rm.chain.upper)
    Qo = np.clip(Q, ro.chain.lower, ro.chain.upper)
    hit_m, P = _tool_hits(rm, Qm)
    use_o, G, Tc = _camera_hits(ro, Qo, float(cfg.grid.radii[0]))
    n_restarts, n_lead = _lead_counts(cfg)
    coll = robot.collides if cfg.collision else None
    free_m = _free_samples(coll, Qm, hit_m, n_lead)
    free_o = _free_samples(coll, Qo, use_o, n_lead)
    lead_m = Qm[np.nonzero(free_m)[0][:n_lead]]
    lead_o = Qo[np.nonzero(free_o)[0][:n_lead]]
    return _Samples(P=P[free_m[hit_m]], Qm=Qm[hit_m & free_m], G=G[free_o[use_o]],
                    Qo=Qo[use_o & free_o], Tk=Tc[use_o & free_o], lead_m=lead_m,
                    restarts_m=lead_m[:n_restarts].copy(), lead_o=lead_o,
                    restarts_o=lead_o[:n_restarts].copy(),
                    n_free=int((free_m | free_o).sum()))


def _grid_axes(robot: RobotModel, cfg: BuildConfig, s: _Samples, symmetric: bool
               ) -> tuple[np.ndarray, np.ndarray]:
    """The cell centres x (nx,), y (ny,) [m] of both maps' grids: ``cfg.grid.extent``, or
    the samples' reach plus ``cfg.grid_margin`` (symmetric about y = 0 for a
    ``symmetric`` arm).

    Raises:
        ReachmapError: no sample reaches the ground.
    """
    grid = cfg.grid
    res = grid.resolution
    if grid.extent is None:
        task, cam = robot.config.task, robot.config.camera
        radii = grid.radii
        # A disc whose image covers delta of the image subtends a solid angle of at least
        # delta W H cos^3(theta_c) / (fx fy) (theta_c: angle to the image corner), and a
        # disc of radius r at distance D subtends at most pi r^2 / D^2: so R_o lies within
        # D_max of the camera positions. Clip each sample's footprint to that distance.
        tan_c = math.hypot(cam.width / 2 / cam.fx, cam.height / 2 / cam.fy)
        omega = task.delta * cam.width * cam.height / (cam.fx * cam.fy) / (1 + tan_c**2) ** 1.5
        d_max = float(radii[-1]) * math.sqrt(math.pi / omega)
        Tk = s.Tk
        pts = [s.P[:, :2], s.G[:, :2]]
        for u, v in ((0.0, 0.0), (cam.width, 0.0), (0.0, cam.height), (cam.width, cam.height)):
            ray_c = np.array([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0])
            ray = Tk[:, :3, :3] @ ray_c
            with np.errstate(divide="ignore", invalid="ignore"):
                d = -Tk[:, 2, 3] / ray[:, 2]
            good = (ray[:, 2] < 0) & np.isfinite(d)
            off = d[good, None] * ray[good, :2]
            dist = np.linalg.norm(off, axis=1, keepdims=True)
            off = off * np.minimum(1.0, d_max / np.maximum(dist, 1e-12))
            pts.append(Tk[good, :2, 3] + off)
        pts = np.concatenate(pts, 0)
        if len(pts) == 0:
            raise ReachmapError("no arm configuration reaches the ground: both maps are empty "
                                "(check body_height, the tool and the camera frames)")
        m = cfg.grid_margin
        ext = (pts[:, 0].min() - m, pts[:, 0].max() + m, pts[:, 1].min() - m,
               pts[:, 1].max() + m)
        if symmetric:  # a symmetric arm: a grid symmetric about y = 0
            e = max(-ext[2], ext[3])
            ext = (ext[0], ext[1], -e, e)
    else:
        ext = grid.extent
    return _grid_axis(ext[0], ext[1], res), _grid_axis(ext[2], ext[3], res)
