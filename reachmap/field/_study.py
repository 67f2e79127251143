"""The field study (issue 23, item 6): joint planning against one TROI at a time.

Fields of n weeds in a plot, uniformly scattered or in patches (:func:`thomas_field`),
N fields per (n, layout), each planned by every method below and executed ``runs`` times
against MPOIs drawn from the MPOI model (the same MPOIs for every method):

========================  ==============================================================
``capm_nn``               (i) the paper's CAPM one TROI at a time (IV-E midpoint horizon),
                          TROIs in nearest-neighbour order of their centres
``capm_opt``              (ii) the same in the optimised order of the centres
``joint``                 (iii) joint planning: groups with shared views and stances,
                          routing over the visits, each visit between its neighbours
``decoupled_opt``         (iv) the decoupled baseline (Alg. b) in the optimised order
``joint_no_stances``      (iii) without shared stances (every TROI its own visit)
``joint_nn``              (iii) in nearest-neighbour order of the visits
``joint_no_views``        (iii) with one close-up per TROI (no shared views)
========================  ==============================================================

Shared views change the number of images; the energy only through the stance they may
prefer (at most ``FieldConfig.shared_view_tol`` per group) and what follows from it.
One-at-a-time plans are executed as planned (their k1 fixed, repositioning after the
view); joint plans re-plan each k1 from the actual pose (``FieldPlanner.simulate``).
Success is the arm's IK at the stance the tool acts from (``default_verifier``), as in the
Table II study.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from reachmap.errors import ConfigError
from reachmap.field._input import Field
from reachmap.field._planner import FieldConfig, FieldPlan, FieldPlanner
from reachmap.field._synthetic import thomas_field, uniform_field
from reachmap.planning import CostModel, MPOIModel
from reachmap.planning.planners import Verifier
from reachmap.planning.regions import Regions

METHODS = ("capm_nn", "capm_opt", "joint", "decoupled_opt", "joint_no_stances", "joint_nn",
           "joint_no_views")
LAYOUTS = ("uniform", "thomas")


@dataclass(frozen=True)
class FieldStudyConfig:
    """Parameters of the field study (units in brackets).

    Attributes:
        sizes: Weeds per field [-].
        layouts: ``"uniform"`` and/or ``"thomas"``.
        fields: Fields per (size, layout) [-].
        runs: Executions per field, each with new MPOIs [-].
        seed: Seed of the fields and MPOIs.
        plot: Plot size (x, y) [m], its corner at the origin.
        r_range: TROI radii, uniform [m].
        mean_children: Thomas process: mean weeds per patch [-].
        sigma: Thomas process: patch spread, std of the Gaussian offsets [m].
        depot: Start and end pose of the robot (x, y, yaw) [m, m, rad].
        methods: The methods to run (see the module docstring).
        route_solutions: OR-Tools stops after this many solutions (deterministic); None:
            its time limit (``FieldConfig.route_time_limit_s``; faster, not bit-reproducible).
    """

    sizes: tuple[int, ...] = (20, 50, 200)
    layouts: tuple[str, ...] = LAYOUTS
    fields: int = 3
    runs: int = 3
    seed: int = 0
    plot: tuple[float, float] = (10.0, 10.0)
    r_range: tuple[float, float] = (0.2, 0.3)
    mean_children: float = 5.0
    sigma: float = 0.3
    depot: tuple[float, float, float] = (-1.0, -1.0, 0.0)
    methods: tuple[str, ...] = METHODS
    route_solutions: int | None = None

    def __post_init__(self) -> None:
        for k in ("fields", "runs"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"field study: {k} must be an integer >= 1, got {v!r}")
        if not self.sizes or any(isinstance(n, bool) or not isinstance(n, int) or n < 1
                                 for n in self.sizes):
            raise ConfigError(f"field study: sizes must be integers >= 1, got {self.sizes!r}")
        bad = [x for x in self.layouts if x not in LAYOUTS]
        if bad or not self.layouts:
            raise ConfigError(f"field study: layouts {bad or '()'} invalid; valid: "
                              f"{', '.join(LAYOUTS)}")
        bad = [x for x in self.methods if x not in METHODS]
        if bad or not self.methods:
            raise ConfigError(f"field study: methods {bad or '()'} invalid; valid: "
                              f"{', '.join(METHODS)}")


@dataclass
class FieldStudyResult:
    """Per (size, layout, method): lists over fields of the per-field means."""

    config: FieldStudyConfig
    verifier: str
    rows: dict[tuple[int, str, str], dict[str, list[float]]] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)

    def summary(self) -> list[dict[str, Any]]:
        """One row per (size, layout, method): means over the fields."""
        out = []
        for (n, lay, meth), v in self.rows.items():
            row: dict[str, Any] = {"weeds": n, "layout": lay, "method": meth}
            for k, vals in v.items():
                row[k] = float(np.mean(vals))
            out.append(row)
        # savings of joint planning over (i) and (iv), per field, then averaged
        for row in out:
            if row["method"] != "joint":
                continue
            key = (row["weeds"], row["layout"])
            for other in ("capm_nn", "decoupled_opt"):
                o = self.rows.get((*key, other))
                j = self.rows.get((*key, "joint"))
                if o and j:
                    s = 1.0 - np.array(j["expected_energy"]) / np.array(o["expected_energy"])
                    row[f"saving_vs_{other}"] = float(np.mean(s))
        return out

    def to_json(self) -> dict[str, Any]:
        return {"config": asdict(self.config), "verifier": self.verifier,
                "summary": self.summary(), "seconds": self.seconds,
                "per_field": [{"weeds": k[0], "layout": k[1], "method": k[2], **v}
                              for k, v in self.rows.items()]}

    def table(self) -> str:
        head = (f"{'weeds':>5} {'layout':<8} {'method':<17} {'success':>7} {'E exp/weed':>10} "
                f"{'E real/weed':>11} {'moves/weed':>10} {'images/weed':>11} {'plan s':>7}")
        lines = [head, "-" * len(head)]
        for r in self.summary():
            lines.append(f"{r['weeds']:>5} {r['layout']:<8} {r['method']:<17} "
                         f"{100 * r['success']:>6.1f}% {r['expected_per_weed']:>10.3f} "
                         f"{r['realised_per_weed']:>11.3f} {r['moves_per_weed']:>10.2f} "
                         f"{r['images_per_weed']:>11.2f} {r['plan_seconds']:>7.2f}")
        lines.append("")
        for r in self.summary():
            if r["method"] == "joint":
                parts = [f"{100 * r[k]:.1f} % vs {k[10:]}" for k in
                         ("saving_vs_capm_nn", "saving_vs_decoupled_opt") if k in r]
                lines.append(f"joint planning, {r['weeds']} weeds, {r['layout']}: expected "
                             f"energy saved {', '.join(parts)}")
        return "\n".join(lines)


def make_field(n: int, layout: str, rng: np.random.Generator,
               cfg: FieldStudyConfig) -> Field:
    """One field of the study."""
    if layout == "uniform":
        return uniform_field(n, rng, size=cfg.plot, r_range=cfg.r_range)
    return thomas_field(n, rng, size=cfg.plot, r_range=cfg.r_range,
                        mean_children=cfg.mean_children, sigma=cfg.sigma)


_CTX: dict[str, Any] = {}
_METRICS = ("success", "expected_energy", "expected_per_weed", "realised_per_weed",
            "moves_per_weed", "images_per_weed", "treated", "plan_seconds", "groups")


def _setup(regions: Regions, cfg: FieldStudyConfig, cost: CostModel | None,
           mpoi: MPOIModel | None, verify: Verifier | None, default_verify: bool) -> None:
    """The study's planners (and the verifier) in this process."""
    if default_verify:
        from reachmap.planning.study import default_verifier

        verify, _ = default_verifier(regions)
    rs = cfg.route_solutions
    _CTX.clear()
    _CTX.update(cfg=cfg, verify=verify, planners={
        "joint": FieldPlanner(regions, cost, mpoi, FieldConfig(route_solutions=rs)),
        "joint_no_stances": FieldPlanner(regions, cost, mpoi,
                                         FieldConfig(shared_stances=False,
                                                     route_solutions=rs)),
        "joint_nn": FieldPlanner(regions, cost, mpoi,
                                 FieldConfig(optimise_order=False, route_solutions=rs)),
        "joint_no_views": FieldPlanner(regions, cost, mpoi,
                                       FieldConfig(shared_views=False, route_solutions=rs))})


def _worker_init(payload: bytes) -> None:
    """A worker process (spawned): one numba thread, the context rebuilt from the parent's
    in-memory objects (the parent pickles them; nothing read from a file is unpickled)."""
    import pickle

    import numba

    numba.set_num_threads(1)
    _setup(*pickle.loads(payload))


def _field_job(n: int, lay: str, f: int) -> dict[str, dict[str, float]]:
    """Every method on field f of (n, layout): metric -> value, per method."""
    cfg: FieldStudyConfig = _CTX["cfg"]
    planners: dict[str, FieldPlanner] = _CTX["planners"]
    verify = _CTX["verify"]
    one = planners["joint"]
    rng = np.random.default_rng([cfg.seed, n, LAYOUTS.index(lay), f])
    fld = make_field(n, lay, rng, cfg)
    mp = [np.array([one.mpoi.sample(rng, np.array([t.x, t.y]), t.r, 1)[0]
                    for t in fld.trois]) for _ in range(cfg.runs)]
    depot = np.array(cfg.depot, dtype=float)
    out: dict[str, dict[str, float]] = {}
    for meth in cfg.methods:
        t0 = time.perf_counter()
        plan: FieldPlan
        if meth in planners:
            plan = planners[meth].plan(fld, depot, depot, baseline=False)
            planner, replan = planners[meth], True
        else:
            order = "nearest_neighbour" if meth.endswith("_nn") else "optimised"
            alg = "b" if meth.startswith("decoupled") else "c"
            plan = one.one_at_a_time(fld, depot, depot, order=order, algorithm=alg)
            planner, replan = one, False
        t_plan = time.perf_counter() - t0
        runs = [planner.simulate(plan, m, verify=verify, replan=replan) for m in mp]
        out[meth] = {
            "success": float(np.mean([r.success for r in runs])),
            "treated": float(np.mean([r.treated.mean() for r in runs])),
            "expected_energy": plan.expected_energy,
            "expected_per_weed": plan.expected_energy / n,
            "realised_per_weed": float(np.mean([r.total_energy for r in runs])) / n,
            "moves_per_weed": float(np.mean([r.body_moves.sum() for r in runs])) / n,
            "images_per_weed": sum(len(v.views) for v in plan.visits) / n,
            "plan_seconds": t_plan,
            "groups": float(len(plan.groups))}
    return out


def run_field_study(regions: Regions, cfg: FieldStudyConfig | None = None, *,
                    cost: CostModel | None = None, mpoi: MPOIModel | None = None,
                    verify: Verifier | None = None, verifier_label: str = "",
                    default_verifier: bool = False, workers: int = 1,
                    progress: Callable[[str], None] | None = None) -> FieldStudyResult:
    """Run the study on one map layer (or rings); see the module docstring.

    Args:
        regions: R_o and R_m.
        cfg: Study parameters.
        cost, mpoi: Energy and MPOI models.
        verify: Success test at the acting stance (None: R_m grid membership).
        verifier_label: Its name for the report.
        default_verifier: Use :func:`reachmap.planning.study.default_verifier` (the arm's
            IK on maps), made in every worker (``verify`` is then ignored).
        workers: Processes (fields are independent; each worker one numba thread). With
            ``workers > 1`` a custom ``verify`` must be picklable.
        progress: Called with a line per field.
    """
    cfg = cfg if cfg is not None else FieldStudyConfig()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"field study: workers must be an integer >= 1, got {workers!r}")
    if default_verifier:
        from reachmap.planning.study import default_verifier as dv

        _, verifier_label = dv(regions)
    res = FieldStudyResult(cfg, verifier_label or ("grid_membership" if verify is None
                                                   else "custom"))
    jobs = [(n, lay, f) for n in cfg.sizes for lay in cfg.layouts for f in range(cfg.fields)]
    t_all = time.perf_counter()
    results: dict[tuple[int, str, int], dict[str, dict[str, float]]] = {}

    def done(job: tuple[int, str, int], out: dict[str, dict[str, float]]) -> None:
        results[job] = out
        if progress is not None:
            progress(f"{job[0]} weeds, {job[1]}, field {job[2] + 1}/{cfg.fields}: done "
                     f"({len(results)}/{len(jobs)}, {time.perf_counter() - t_all:.0f} s)")

    args = (regions, cfg, cost, mpoi, None if default_verifier else verify, default_verifier)
    if workers == 1 or len(jobs) == 1:
        _setup(*args)
        for job in jobs:
            done(job, _field_job(*job))
    else:
        import multiprocessing as mp
        import pickle
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=mp.get_context("spawn"),
                                 initializer=_worker_init,
                                 initargs=(pickle.dumps(args),)) as pool:
            # the largest fields first: the pool's tail is short
            futs = {pool.submit(_field_job, *job): job
                    for job in sorted(jobs, key=lambda j: -j[0])}
            for fut in as_completed(futs):
                done(futs[fut], fut.result())
    for job in jobs:  # in the configuration's order, whatever the completion order
        n, lay, _ = job
        for meth, vals in results[job].items():
            row = res.rows.setdefault((n, lay, meth), {k: [] for k in _METRICS})
            for k in _METRICS:
                row[k].append(vals[k])
    res.seconds["total"] = time.perf_counter() - t_all
    res.seconds["workers"] = float(workers)
    return res
