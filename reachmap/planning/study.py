"""The Table II study of paper V-A on rings or maps.

Scenario (exact definitions, also in docs/planner.md)
-----------------------------------------------------
* ``N`` TROI centres uniform in the ``workspace x workspace`` square [m] (default 3 x 3),
  radii ``r_w ~ U[r_min, r_max]`` (default 0.2-0.3 m), one true MPOI per TROI drawn from the
  planners' own :class:`~reachmap.planning.expectation.MPOIModel`.
* Path length ``L`` [m]: the length of the nominal polyline start -> TROI centre -> end,
  ``L = |X_0 - X_w| + |X_w - X_end|``. Start and end are placed at ``L / 2`` from the
  centre in two independent uniform directions ``theta_s``, ``theta_e`` drawn once per TROI
  and reused for all five lengths (common random numbers). The start yaw is drawn uniform
  in [-pi, pi) once per TROI (``yaw_s``; default ``start_yaw="random"``: the robot arrives
  from an arbitrary previous task) or faces the TROI (``start_yaw="facing"``,
  ``atan2(X_w - X_0)``); the end yaw is the direction of travel away from the TROI
  (``theta_e``).
* Each algorithm plans from the same instance; b and c then observe the true MPOI and
  follow :meth:`replan`; a flames from k1. Energy is what the robot spends
  (``c0 + c_u`` or ``c0 + c_l``), averaged over all N instances of a path length.
* Success: the pluggable ``verify(body_pose, mpoi) -> bool`` at the pose the tool acts
  from. For rings it is the geometric ring test; for maps it must be the IK-based EPMC
  verifier of the robot (``reachmap.analysis.reach.epmc_verifier``); grid membership is only a
  clearly labelled fallback.
* Random numbers: one ``numpy.random.default_rng(seed)`` draws, in this order, the centres
  (N, 2), the radii (N,), the MPOI radial and angular uniforms (N,) each, theta_s (N,),
  theta_e (N,) and yaw_s (N,). Same seed, same numbers.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from reachmap.errors import ConfigError, ReachmapError
from reachmap.planning.energy import CostModel
from reachmap.planning.expectation import MPOIModel
from reachmap.planning.planners import SearchConfig, Verifier, make_planner
from reachmap.planning.regions import MapRegions, Regions, RingRegions, in_rm
from reachmap.runtime import configure

PATH_LENGTHS = (2.75, 3.25, 3.75, 4.25, 4.75)
START_YAWS = ("random", "facing")
PAPER_TABLE_II = {
    "success_pct": {"a": 38, "b": 100, "c": 100},
    "avg_cost": {"a": [3.29, 3.56, 4.01, 4.21, 4.52], "b": [4.35, 4.62, 4.89, 5.18, 5.48],
                 "c": [3.82, 4.20, 4.46, 4.73, 5.09]},
    "eta_bc": [0.14, 0.10, 0.10, 0.09, 0.08],
}


def default_rings() -> RingRegions:
    """Ring radii used for the ring study [m]: R_o 0.45-0.75, R_m 0.25-0.55 (the paper
    does not give its radii; these are the ones of the notes' quick simulation)."""
    return RingRegions(0.45, 0.75, 0.25, 0.55)


@dataclass(frozen=True)
class StudyConfig:
    """Parameters of the study (see the module docstring)."""

    n: int = 1000  # TROIs [-]
    seed: int = 0
    workspace: float = 3.0  # side of the square workspace [m]
    r_min: float = 0.2  # smallest TROI radius [m]
    r_max: float = 0.3  # largest TROI radius [m]
    path_lengths: tuple[float, ...] = PATH_LENGTHS  # [m]
    start_yaw: str = "random"  # "random" (uniform, drawn per TROI) or "facing" the TROI

    def __post_init__(self) -> None:
        if self.start_yaw not in START_YAWS:
            raise ConfigError(f"study: start_yaw must be one of {', '.join(START_YAWS)}, got "
                              f"{self.start_yaw!r}")
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1:
            raise ConfigError(f"study: n must be an integer >= 1, got {self.n!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"study: seed must be an integer >= 0, got {self.seed!r}")
        vals = [self.workspace, self.r_min, self.r_max, *self.path_lengths]
        if not all(math.isfinite(v) and v > 0 for v in vals) or self.r_min > self.r_max:
            raise ConfigError("study: workspace, radii and path lengths must be finite > 0 "
                              "with r_min <= r_max")
        if len(self.path_lengths) == 0:
            raise ConfigError("study: need at least one path length")


@dataclass(frozen=True)
class Scenarios:
    """Random draws of the study (arrays of length N)."""

    centers: np.ndarray  # TROI centres [m], (N, 2)
    radii: np.ndarray  # TROI radii [m], (N,)
    mpoi: np.ndarray  # true MPOIs [m], (N, 2)
    theta_s: np.ndarray  # direction of the start from the centre [rad], (N,)
    theta_e: np.ndarray  # direction of the end from the centre [rad], (N,)
    yaw_s: np.ndarray  # start yaw when drawn at random [rad], (N,)


def make_scenarios(cfg: StudyConfig, mpoi_model: MPOIModel) -> Scenarios:
    """Draw the study's TROIs, MPOIs and directions (deterministic in ``cfg.seed``)."""
    rng = np.random.default_rng(cfg.seed)
    n = cfg.n
    centers = rng.random((n, 2)) * cfg.workspace
    radii = cfg.r_min + (cfg.r_max - cfg.r_min) * rng.random(n)
    u, th = rng.random(n), rng.random(n) * (2 * math.pi)
    s = np.array([mpoi_model.radial_quantile(np.array([ui]), ri)[0]
                  for ui, ri in zip(u, radii, strict=True)])
    mpoi = centers + np.column_stack([s * np.cos(th), s * np.sin(th)])
    theta_s = rng.random(n) * (2 * math.pi) - math.pi
    theta_e = rng.random(n) * (2 * math.pi) - math.pi
    yaw_s = rng.random(n) * (2 * math.pi) - math.pi
    return Scenarios(centers, radii, mpoi, theta_s, theta_e, yaw_s)


def place(center: np.ndarray, length: float, theta_s: float, theta_e: float,
          yaw_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Start and end poses (x, y, yaw) (3,) for a path length [m] (module docstring).

    ``yaw_s`` [rad] is the start yaw; None makes the start face the TROI centre.
    """
    h = 0.5 * length
    sx, sy = center[0] + h * math.cos(theta_s), center[1] + h * math.sin(theta_s)
    ex, ey = center[0] + h * math.cos(theta_e), center[1] + h * math.sin(theta_e)
    ys = math.atan2(center[1] - sy, center[0] - sx) if yaw_s is None else float(yaw_s)
    start = np.array([sx, sy, ys])
    end = np.array([ex, ey, float(theta_e)])
    return start, end


class RingVerifier:
    """The geometric ring test rm_in <= |X_b - X| <= rm_out as a verifier (picklable)."""

    label = "ring_geometry"

    def __init__(self, regions: RingRegions) -> None:
        self.rm_in, self.rm_out = regions.rm_in, regions.rm_out

    def __call__(self, body_pose: np.ndarray, mpoi: np.ndarray) -> bool:
        d = math.hypot(body_pose[0] - mpoi[0], body_pose[1] - mpoi[1])
        return self.rm_in <= d <= self.rm_out


class GridMembershipVerifier:
    """FALLBACK ONLY: R_m grid membership (nearest cell), not the arm's IK (picklable)."""

    label = "grid_membership_FALLBACK_not_IK"

    def __init__(self, regions: Regions) -> None:
        self.regions = regions

    def __call__(self, body_pose: np.ndarray, mpoi: np.ndarray) -> bool:
        return bool(in_rm(self.regions, body_pose, mpoi)[0])


def ring_verifier(regions: RingRegions) -> Verifier:
    """The geometric ring test as a verifier."""
    return RingVerifier(regions)


def grid_membership_verifier(regions: Regions) -> Verifier:
    """FALLBACK ONLY: R_m grid membership (nearest cell), not the arm's IK."""
    return GridMembershipVerifier(regions)


def default_verifier(regions: Regions) -> tuple[Verifier, str]:
    """(verifier, label): the ring test for rings; for maps the arm's IK-based EPMC check
    (``reachmap.analysis.reach.epmc_verifier`` on the robot the map was built from, seeded by the
    map's witnesses); the grid-membership fallback only when that robot cannot be rebuilt
    (for example the synthetic test map), labelled as such."""
    if isinstance(regions, RingRegions):
        return ring_verifier(regions), RingVerifier.label
    why = "not a map"
    if isinstance(regions, MapRegions):
        if not regions.map.urdf_text:
            why = "the map carries no URDF"
        else:
            try:
                from reachmap.analysis.reach import epmc_verifier
                from reachmap.model.registry import robot_from_texts

                m = regions.map  # the robot at the map's target height (B on its plane)
                robot = robot_from_texts(m.urdf_text, m.toml_text, where=f"map of {m.robot}",
                                         target_height=float(m.target_height))
                return epmc_verifier(robot, regions.map), "epmc_ik"
            except (ImportError, ReachmapError) as err:
                why = " ".join(str(err).split())
    return grid_membership_verifier(regions), f"{GridMembershipVerifier.label} ({why})"


@dataclass
class StudyResult:
    """Per-instance outcomes and the Table II summary."""

    params: dict[str, Any]
    path_lengths: tuple[float, ...]
    algorithms: tuple[str, ...]
    energy: np.ndarray  # executed energy, (n_alg, n_len, N)
    success: np.ndarray  # bool, (n_alg, n_len, N)
    in_place: np.ndarray  # bool, (n_alg, n_len, N)
    rejected: np.ndarray  # verifier rejections before success, (n_alg, n_len, N)
    seconds: float = 0.0  # wall time (not part of the JSON: it is not reproducible)
    timing: dict[str, float] = field(default_factory=dict)

    def avg_cost(self, alg: str) -> np.ndarray:
        """Avg(c) per path length over all N instances, shape (n_len,)."""
        return self.energy[self.algorithms.index(alg)].mean(axis=1)

    def success_rate(self, alg: str) -> float:
        """Success over all 5N instances [0..1]."""
        return float(self.success[self.algorithms.index(alg)].mean())

    def eta_bc(self) -> np.ndarray:
        """(Avg_b - Avg_c) / Avg_c per path length."""
        b, c = self.avg_cost("b"), self.avg_cost("c")
        return (b - c) / c

    def to_json(self) -> dict[str, Any]:
        """The ``simulate`` JSON contract."""
        algs = {}
        for k, a in enumerate(self.algorithms):
            algs[a] = {
                "name": {"a": "deterministic", "b": "decoupled", "c": "capm"}[a],
                "success_rate": self.success_rate(a),
                "avg_cost": [float(v) for v in self.avg_cost(a)],
                "success_rate_per_length": [float(v) for v in self.success[k].mean(axis=1)],
                "in_place_rate_per_length": [float(v) for v in self.in_place[k].mean(axis=1)],
                "verifier_rejections": int(self.rejected[k].sum()),
            }
        out: dict[str, Any] = {"params": self.params,
                               "path_lengths": [float(v) for v in self.path_lengths],
                               "algorithms": algs}
        if "b" in self.algorithms and "c" in self.algorithms:
            out["eta_bc"] = [float(v) for v in self.eta_bc()]
        return out

    def table(self) -> str:
        """Table II layout as text."""
        ls = self.path_lengths
        head = f"{'Alg.':<6}{'%':>6}   " + "".join(f"{v:>8.2f}" for v in ls)
        lines = ["Avg(c) at different path length (m)", head, "-" * len(head)]
        for a in self.algorithms:
            lines.append(f"{a:<6}{100 * self.success_rate(a):>6.1f}   "
                         + "".join(f"{v:>8.2f}" for v in self.avg_cost(a)))
        if "b" in self.algorithms and "c" in self.algorithms:
            lines.append(f"{'eta_bc':<6}{'':>6}   " + "".join(f"{v:>8.3f}" for v in self.eta_bc()))
        return "\n".join(lines)

    def plot(self, path: str) -> None:
        """Avg(c) vs path length for each algorithm, eta_bc annotated; saved to ``path``."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4.5))
        names = {"a": "a: deterministic", "b": "b: decoupled", "c": "c: CAPM"}
        for a in self.algorithms:
            ax.plot(self.path_lengths, self.avg_cost(a), "o-",
                    label=f"{names[a]} (success {100 * self.success_rate(a):.1f}%)")
        if "b" in self.algorithms and "c" in self.algorithms:
            c = self.avg_cost("c")
            for x, y, e in zip(self.path_lengths, c, self.eta_bc(), strict=True):
                ax.annotate(f"$\\eta_{{bc}}$={e:.3f}", (x, y), textcoords="offset points",
                            xytext=(0, -16), ha="center", fontsize=8)
            ax.margins(x=0.06, y=0.12)
        p = self.params
        cm = p["cost_model"]
        ax.set_xlabel("path length L [m]")
        ax.set_ylabel("Avg(c) [energy units]")
        where = p["regions"].get("robot") or p["regions"]["kind"]
        ax.set_title(f"Table II study on {where}: N={p['n']}, seed={p['seed']}, "
                     f"{cm['metric']} d, $\\gamma$={cm['gamma']:g}, $\\beta$={cm['beta']:g}, "
                     f"$\\Sigma$={p['mpoi_model']['sigma2']}·I, "
                     f"trunc={p['mpoi_model']['truncation']}",
                     fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)


_SHARED: dict[str, Any] = {}  # the study context (set in the parent or in each worker)


def _worker_init(payload: bytes) -> None:
    """Worker process (spawned): rebuild the context; one numba thread per worker."""
    import pickle

    import numba

    numba.set_num_threads(1)
    ctx = pickle.loads(payload)
    if ctx["verify"] is None:  # the default verifier is rebuilt here (it holds a robot)
        ctx["verify"], _ = default_verifier(ctx["regions"])
    ctx["planners"] = {a: make_planner(a, ctx["regions"], cost=ctx["cost"], mpoi=ctx["mpoi"],
                                       search=ctx["search"]) for a in ctx["algorithms"]}
    _SHARED.clear()
    _SHARED.update(ctx)


def _simulate_range(lo: int, hi: int) -> tuple[np.ndarray, ...]:
    """Run TROIs lo..hi-1 of the shared context; arrays of shape (n_alg, n_len, hi - lo)."""
    ctx = _SHARED
    sc: Scenarios = ctx["scenarios"]
    planners, algorithms, lengths, verify = (ctx["planners"], ctx["algorithms"],
                                             ctx["lengths"], ctx["verify"])
    shape = (len(algorithms), len(lengths), hi - lo)
    energy = np.zeros(shape)
    success = np.zeros(shape, dtype=bool)
    in_place = np.zeros(shape, dtype=bool)
    rejected = np.zeros(shape, dtype=np.int64)
    t_plan = np.zeros(len(algorithms))
    for i in range(lo, hi):
        troi = np.array([sc.centers[i, 0], sc.centers[i, 1], sc.radii[i]])
        m = sc.mpoi[i]
        for li, length in enumerate(lengths):
            start, end = place(sc.centers[i], length, sc.theta_s[i], sc.theta_e[i],
                               sc.yaw_s[i] if ctx["start_yaw"] == "random" else None)
            for ai, a in enumerate(algorithms):
                tp = time.perf_counter()
                plan = planners[a].plan(start, troi, end)
                run = planners[a].replan(plan, m, verify=None if a == "a" else verify)
                t_plan[ai] += time.perf_counter() - tp
                ok = run.verified if run.verified is not None else bool(verify(run.flame_pose, m))
                energy[ai, li, i - lo] = run.energy
                success[ai, li, i - lo] = ok
                in_place[ai, li, i - lo] = run.in_place
                rejected[ai, li, i - lo] = run.n_rejected
        if ctx.get("progress") is not None:
            ctx["progress"](i + 1, sc.radii.shape[0])
    return energy, success, in_place, rejected, t_plan


def _payload(regions: Regions, sc: Scenarios, cost: CostModel, mpoi: MPOIModel,
             search: SearchConfig, algorithms: tuple[str, ...], cfg: StudyConfig,
             verify: Verifier, default: bool) -> bytes | None:
    """Pickled context for spawned workers; None when the verifier cannot be sent."""
    import pickle

    ctx = dict(scenarios=sc, regions=regions, cost=cost, mpoi=mpoi, search=search,
               algorithms=algorithms, lengths=tuple(cfg.path_lengths),
               start_yaw=cfg.start_yaw,
               verify=None if default and isinstance(regions, MapRegions) else verify)
    try:
        return pickle.dumps(ctx)
    except (pickle.PicklingError, TypeError, AttributeError):
        return None  # an unpicklable custom verifier: run in this process


def auto_workers() -> int:
    """Worker processes for ``workers=0``: the CPU cores this process may run on [-].

    The TROIs are independent, so they are what parallelises well; a single plan is a chain
    of short kernels and Python steps that threads hardly speed up (docs/planner.md,
    *Speed of the study*).
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def run_study(regions: Regions, cfg: StudyConfig | None = None,
              cost: CostModel | None = None, mpoi: MPOIModel | None = None,
              search: SearchConfig | None = None, verify: Verifier | None = None,
              verifier_label: str | None = None, algorithms: tuple[str, ...] = ("a", "b", "c"),
              progress: Callable[[int, int], None] | None = None,
              workers: int = 1) -> StudyResult:
    """Run the study.

    Args:
        regions: Maps or rings.
        cfg: Scenario parameters.
        cost: Energy model (default Euclidean, gamma 2, beta 0).
        mpoi: MPOI model (default sigma2 = r_w, truncated to the TROI), used both to plan
            and to draw the true MPOIs.
        search: Planner grids.
        verify: Success test at the pose the tool acts from; default
            :func:`default_verifier`.
        verifier_label: Name recorded in the parameters.
        algorithms: Subset of ("a", "b", "c").
        progress: Called with (done, total) after each TROI (single process only).
        workers: Worker processes (spawned; the context is pickled, the default map
            verifier is rebuilt in each); the numbers do not depend on it. 0 means one
            per CPU core this process may use (:func:`auto_workers`).
    """
    configure()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ConfigError(f"study: workers must be an integer >= 0, got {workers!r}")
    if workers == 0:
        workers = auto_workers()
    cfg = cfg or StudyConfig()
    cost = cost or CostModel()
    mpoi = mpoi or MPOIModel()
    search = search or SearchConfig()
    default = verify is None
    if verify is None:
        verify, label = default_verifier(regions)
    else:
        label = verifier_label or getattr(verify, "label", None) or getattr(
            verify, "__name__", "custom")
    sc = make_scenarios(cfg, mpoi)
    planners = {a: make_planner(a, regions, cost=cost, mpoi=mpoi, search=search)
                for a in algorithms}
    _SHARED.clear()
    _SHARED.update(scenarios=sc, planners=planners, algorithms=tuple(algorithms),
                   lengths=tuple(cfg.path_lengths), start_yaw=cfg.start_yaw, verify=verify,
                   progress=progress if workers == 1 else None)
    t0 = time.perf_counter()
    n = cfg.n
    payload = _payload(regions, sc, cost, mpoi, search, tuple(algorithms), cfg, verify,
                       default) if workers > 1 and n >= 2 * workers else None
    if payload is None:
        parts = [_simulate_range(0, n)]
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        # spawned (not forked) workers: numba's threading layer (started by
        # numba.get_num_threads) and run_rows' thread pool are not fork-safe
        cuts = np.linspace(0, n, 4 * workers + 1).astype(int)
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                 initializer=_worker_init, initargs=(payload,)) as ex:
            futs = [ex.submit(_simulate_range, int(a), int(b))
                    for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a]
            parts = [f.result() for f in futs]
    _SHARED.clear()
    energy, success, in_place, rejected = (np.concatenate([p[k] for p in parts], axis=2)
                                           for k in range(4))
    t_plan = np.sum([p[4] for p in parts], axis=0)
    seconds = time.perf_counter() - t0
    params = {
        **asdict(cfg),
        "path_lengths": [float(v) for v in cfg.path_lengths],
        "placement": "start and end at L/2 from the TROI centre in independent uniform "
                     "directions drawn once per TROI; start yaw "
                     + ("uniform in [-pi, pi), drawn once per TROI" if cfg.start_yaw == "random"
                        else "faces the TROI")
                     + "; end yaw is the direction from the centre to the end",
        "regions": regions.describe(),
        "cost_model": cost.to_dict(),
        "mpoi_model": mpoi.to_dict(),
        "search": asdict(search),
        "verifier": label,
        "energy_averaged_over": "all N instances of each path length (failures included)",
    }
    return StudyResult(params, tuple(cfg.path_lengths), tuple(algorithms), energy, success,
                       in_place, rejected, seconds,
                       {a: float(v) for a, v in zip(algorithms, t_plan, strict=True)})
