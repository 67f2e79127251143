"""Planners: optimality against exhaustive search, feasibility, re-planning, sequences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reachmap.errors import InfeasibleProblem, InputError
from reachmap.maps import ReachMap, lookup, world_to_body
from reachmap.planning import _geometry as geo
from reachmap.planning.energy import CostModel
from reachmap.planning.expectation import MPOIModel, probability_reference
from reachmap.planning.planners import (
    CapmPlanner,
    DecoupledPlanner,
    DeterministicPlanner,
    Plan,
)
from reachmap.planning.regions import MapRegions, RingRegions
from reachmap.planning.synthetic import synthetic_reach_map

COST = CostModel()
RINGS = RingRegions(0.45, 0.75, 0.25, 0.55)


@pytest.fixture(scope="module")
def synth_map() -> ReachMap:
    return synthetic_reach_map(0.02)


# ------------------------------------------------------------ independent references
def _lattice(center: np.ndarray, radius: float, h: float) -> np.ndarray:
    g = np.arange(-radius, radius + 1e-9, h)
    x, y = np.meshgrid(center[0] + g, center[1] + g, indexing="ij")
    return np.column_stack([x.ravel(), y.ravel()])


def _ring_sets(t: np.ndarray, yaw: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    pos = _lattice(t[:2], 0.8, h)
    d = np.hypot(pos[:, 0] - t[0], pos[:, 1] - t[1])
    x1 = pos[(d >= 0.45) & (d <= 0.75)]
    x3 = pos[(d >= 0.25) & (d <= 0.55)]
    add = lambda p: np.column_stack([p, np.full(len(p), yaw)])  # noqa: E731
    return add(x1), add(x3)


def _map_sets(m: ReachMap, t: np.ndarray, h: float,
              yaws: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World lattice poses in R_o(t) and R_m(t), by the contract's lookup."""
    pos = _lattice(t[:2], 1.35, h)
    o, mm = m.observation, m.manipulation
    k = o.layer_for_radius(float(t[2]))
    x1, x3 = [], []
    for a in yaws:
        poses = np.column_stack([pos, np.full(len(pos), a)])
        pb = world_to_body(poses, t[:2])
        x1.append(poses[lookup(o.x, o.y, o.feasible[k], pb)])
        x3.append(poses[lookup(mm.x, mm.y, mm.feasible, pb)])
    return np.concatenate(x1), np.concatenate(x3)


def _exhaustive_capm(x0: np.ndarray, xm: np.ndarray, x1: np.ndarray, p: np.ndarray,
                     x3: np.ndarray, use_p: bool = True) -> float:
    """min over x1 of c0 + p c_u + (1 - p) min_x3 c_l, brute force (Euclidean, beta = 0)."""
    assert COST.metric == "euclidean" and COST.beta == 0
    g2 = COST.gamma
    c0 = COST.cost(x0, x1)
    cu = COST.cost(x1, xm)
    tail = COST.cost(x3, xm)
    g = np.empty(len(x1))
    for s in range(0, len(x1), 512):
        blk = x1[s:s + 512, :2]
        d = np.sqrt((blk[:, None, 0] - x3[None, :, 0]) ** 2
                    + (blk[:, None, 1] - x3[None, :, 1]) ** 2)
        g[s:s + 512] = (1.0 + g2 * d + tail[None, :]).min(axis=1)  # forced move: 1 + gamma d
    e = c0 + p * cu + (1 - p) * g if use_p else c0 + g
    return float(e.min())


def _recompute(plan: Plan, spec: tuple, model: MPOIModel) -> float:
    p = probability_reference(spec, plan.k1, plan.troi, model)[0]
    cl = COST.cost(plan.k1, plan.k3, forced_move=True) + COST.cost(plan.k3, plan.kmax)
    return float(COST.cost(plan.start, plan.k1) + p * COST.cost(plan.k1, plan.kmax)
                 + (1 - p) * cl)


PROBLEMS = [  # start, TROI, end
    (np.array([-1.4, 0.2, 0.0]), np.array([0.0, 0.0, 0.25]), np.array([1.5, -0.4, 0.0])),
    (np.array([-1.2, -1.0, 0.7]), np.array([0.1, 0.2, 0.22]), np.array([-0.9, 1.2, 2.0])),
    (np.array([0.9, 0.9, -2.3]), np.array([0.0, 0.0, 0.29]), np.array([-1.8, 0.3, 3.1])),
]


# ------------------------------------------------------------------------- tests
@pytest.mark.parametrize("start,troi,end", PROBLEMS)
def test_capm_within_1pct_of_exhaustive_on_rings(start: np.ndarray, troi: np.ndarray,
                                                 end: np.ndarray) -> None:
    model = MPOIModel()
    plan = CapmPlanner(RINGS).plan(start, troi, end)
    x1, x3 = _ring_sets(troi, float(start[2]), 0.012)
    p = probability_reference(RINGS.rm_spec(), x1, troi, model)
    e_exh = _exhaustive_capm(start, end, x1, p, x3)
    e_plan = _recompute(plan, RINGS.rm_spec(), model)
    assert 0.45 - 1e-6 <= math.dist(plan.k1[:2], troi[:2]) <= 0.75 + 1e-6
    assert 0.25 - 1e-6 <= math.dist(plan.k3[:2], troi[:2]) <= 0.55 + 1e-6
    assert e_plan <= 1.01 * e_exh
    assert plan.expected_energy == pytest.approx(e_plan, rel=0.005)
    assert 0.0 < plan.p < 1.0


@pytest.mark.parametrize("start,troi,end", PROBLEMS[:2])
def test_capm_within_1pct_of_exhaustive_on_a_map(synth_map: ReachMap, start: np.ndarray,
                                                 troi: np.ndarray, end: np.ndarray) -> None:
    model = MPOIModel()
    reg = MapRegions(synth_map)
    plan = CapmPlanner(reg).plan(start, troi, end)
    yaws = np.deg2rad(np.arange(-180, 180, 30.0))
    x1, x3 = _map_sets(synth_map, troi, 0.02, yaws)
    x3 = np.unique(np.round(x3[:, :2], 9), axis=0)  # beta = 0: yaw-free cost, any yaw works
    x3 = np.column_stack([x3, np.zeros(len(x3))])
    p = probability_reference(reg.rm_spec(), x1, troi, model)
    e_exh = _exhaustive_capm(start, end, x1, p, x3)
    o, mm = synth_map.observation, synth_map.manipulation
    k = o.layer_for_radius(float(troi[2]))
    assert lookup(o.x, o.y, o.feasible[k], world_to_body(plan.k1, troi[:2])[None])[0]
    assert lookup(mm.x, mm.y, mm.feasible, world_to_body(plan.k3, troi[:2])[None])[0]
    e_plan = _recompute(plan, reg.rm_spec(), model)
    assert e_plan <= 1.01 * e_exh
    assert plan.expected_energy == pytest.approx(e_plan, rel=0.005)
    assert plan.k2_q is not None and plan.k3_q is not None


def test_decoupled_and_deterministic_within_1pct_of_exhaustive() -> None:
    start, troi, end = PROBLEMS[1]
    x1, x3 = _ring_sets(troi, float(start[2]), 0.01)
    b = DecoupledPlanner(RINGS).plan(start, troi, end)
    e_b = (COST.cost(start, b.k1) + COST.cost(b.k1, b.k3, forced_move=True)
           + COST.cost(b.k3, end))
    assert e_b <= 1.01 * _exhaustive_capm(start, end, x1, np.zeros(len(x1)), x3, use_p=False)
    a = DeterministicPlanner(RINGS).plan(start, troi, end)
    e_a = COST.cost(start, a.k1) + COST.cost(a.k1, end)
    assert e_a <= 1.01 * float((COST.cost(start, x3) + COST.cost(x3, end)).min())
    assert 0.25 - 1e-6 <= math.dist(a.k1[:2], troi[:2]) <= 0.55 + 1e-6
    # ordering of the planned objectives (same instance): a <= c <= b
    c = CapmPlanner(RINGS).plan(start, troi, end)
    assert a.expected_energy <= c.expected_energy <= b.objective + 1e-9


def test_deterministic_stops_at_the_first_reachable_point() -> None:
    """Ties along a straight path go to the cheapest first move (Alg. a, V-A)."""
    start, end = np.array([-2.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0])
    a = DeterministicPlanner(RINGS).plan(start, [0, 0, 0.25], end)
    assert a.k1[0] == pytest.approx(-0.55, abs=0.01) and abs(a.k1[1]) < 0.01


def test_replan_in_place_and_reposition() -> None:
    start, troi, end = PROBLEMS[0]
    pl = CapmPlanner(RINGS)
    plan = pl.plan(start, troi, end)
    rng = np.random.default_rng(0)
    seen = set()
    for m in MPOIModel().sample(rng, troi[:2], troi[2], 40):
        run = pl.replan(plan, m)
        inside = 0.25 <= math.dist(plan.k1[:2], m) <= 0.55
        assert run.in_place == inside
        assert 0.25 - 1e-6 <= math.dist(run.flame_pose[:2], m) <= 0.55 + 1e-6
        if inside:
            assert run.energy == pytest.approx(plan.c0 + float(COST.cost(plan.k1, end)))
        else:
            cl = COST.cost(plan.k1, run.flame_pose, forced_move=True) + COST.cost(
                run.flame_pose, end)
            assert run.energy == pytest.approx(plan.c0 + float(cl))
            _, x3 = _ring_sets(np.array([*m, 0.2]), 0.0, 0.01)
            best = (COST.cost(plan.k1, x3, forced_move=True) + COST.cost(x3, end)).min()
            assert run.energy_after_k1 <= 1.01 * best
        seen.add(inside)
    assert seen == {True, False}


def test_replan_tries_the_next_candidate_when_the_verifier_rejects() -> None:
    start, troi, end = PROBLEMS[0]
    pl = CapmPlanner(RINGS)
    plan = pl.plan(start, troi, end)
    m = np.array(plan.k1[:2]) + 0.9 * (troi[:2] - plan.k1[:2]) / math.dist(plan.k1[:2],
                                                                           troi[:2]) * 2.2
    first = pl.replan(plan, m)
    assert not first.in_place
    banned = first.flame_pose.copy()

    def verify(pose: np.ndarray, mpoi: np.ndarray) -> bool:
        return math.dist(pose[:2], banned[:2]) > 0.05 and 0.25 <= math.dist(pose[:2],
                                                                          mpoi) <= 0.55

    run = pl.replan(plan, m, verify=verify)
    assert run.verified and run.n_rejected >= 1
    assert verify(run.flame_pose, m)
    assert run.energy >= first.energy - 1e-9


def test_sequence_kmax_midpoints_and_yaw() -> None:
    trois = np.array([[0.0, 0.0, 0.25], [2.0, 1.0, 0.22], [3.0, -1.0, 0.3]])
    start, end = np.array([-1.5, 0.0, 0.0]), np.array([4.5, -1.0, 0.5])
    plans = CapmPlanner(RINGS).plan_sequence(start, trois, end)
    assert len(plans) == 3
    assert np.allclose(plans[0].kmax, [1.0, 0.5, math.atan2(1.0, 2.0)])
    assert np.allclose(plans[1].kmax, [2.5, 0.0, math.atan2(-2.0, 1.0)])
    assert np.allclose(plans[2].kmax, end)
    assert np.allclose(plans[1].start, plans[0].kmax)
    assert np.allclose(plans[2].start, plans[1].kmax)


def test_json_contract(synth_map: ReachMap) -> None:
    plan = CapmPlanner(MapRegions(synth_map)).plan(*PROBLEMS[0])
    d = plan.to_json_dict()
    assert set(d) >= {"p", "expected_energy", "cost_model", "mpoi_model", "key_states"}
    assert set(d["cost_model"]) >= {"gamma", "beta", "metric"}
    ks = d["key_states"]
    assert set(ks) >= {"k1", "k2_q", "k3", "k3_q", "kmax"}
    for k in ("k1", "k3", "kmax"):
        assert set(ks[k]) == {"x", "y", "yaw"}
    assert len(ks["k2_q"]) == 6 and len(ks["k3_q"]) == 6
    assert d["mpoi_model"]["truncation"] == "troi_disc"
    ring = CapmPlanner(RINGS).plan(*PROBLEMS[0]).to_json_dict()
    assert ring["key_states"]["k2_q"] is None


def test_beta_and_squared_metric_plans_are_consistent() -> None:
    """With beta > 0 (yaw search) and the squared metric the reported energy is honest."""
    model = MPOIModel()
    for cost in (CostModel(beta=0.5), CostModel(metric="squared", beta=0.3)):
        global COST
        saved, COST = COST, cost
        try:
            plan = CapmPlanner(RINGS, cost=cost).plan(*PROBLEMS[1])
            assert plan.expected_energy == pytest.approx(_recompute(plan, RINGS.rm_spec(),
                                                                    model), rel=0.005)
        finally:
            COST = saved


def test_infeasible_and_bad_input(synth_map: ReachMap) -> None:
    o = synth_map.observation
    empty = ReachMap(**{**synth_map.__dict__, "observation": type(o)(
        x=o.x, y=o.y, r=o.r, feasible=np.zeros_like(o.feasible), q=o.q, quality=o.quality)})
    with pytest.raises(InfeasibleProblem) as ei:
        CapmPlanner(MapRegions(empty)).plan(*PROBLEMS[0])
    assert ei.value.constraint == "R_o"
    pl = CapmPlanner(MapRegions(synth_map))
    with pytest.raises(InputError):
        pl.plan(PROBLEMS[0][0], [0, 0, 0.5], PROBLEMS[0][2])
    with pytest.raises(InputError):
        pl.plan([0, float("inf"), 0], [0, 0, 0.25], PROBLEMS[0][2])
    p = pl.probability(np.array([[-0.8, 0.0, 0.0]]), [0, 0, 0.25])
    assert 0 < p[0] < 1
    assert geo.member(pl.regions.rm_spec(), np.array([-0.8, 0, 0]), np.zeros(2))[0]


def test_map_replan_picks_flaming_poses_away_from_the_map_edge(synth_map: ReachMap) -> None:
    reg = MapRegions(synth_map)
    pl = CapmPlanner(reg)
    start, troi, end = PROBLEMS[0]
    plan = pl.plan(start, troi, end)
    eroded = reg.eroded_rm(1)
    assert eroded.map.manipulation.feasible.sum() < synth_map.manipulation.feasible.sum()
    moved = 0
    for m in MPOIModel().sample(np.random.default_rng(4), troi[:2], troi[2], 30):
        run = pl.replan(plan, m)
        full = lookup(synth_map.manipulation.x, synth_map.manipulation.y,
                      synth_map.manipulation.feasible, world_to_body(run.flame_pose, m)[None])
        assert full[0]
        if not run.in_place:
            moved += 1
            em = eroded.map.manipulation
            assert lookup(em.x, em.y, em.feasible, world_to_body(run.flame_pose, m)[None])[0]
    assert moved > 0


def test_annulus_two_leg_matches_brute_force() -> None:
    """The closed-form inner optimum (fast path) against a dense search of the annulus."""
    from numba import njit

    from reachmap.planning._search import _annulus_point

    @njit(cache=False)
    def call(a, b, rlo, rhi):  # noqa: ANN001, ANN202
        return _annulus_point(a[0], a[1], b[0], b[1], 0.0, 0.0, rlo, rhi, 1)

    rng = np.random.default_rng(8)
    rr, th = np.meshgrid(np.linspace(0, 1, 201), np.linspace(0, 2 * np.pi, 1441))
    for _ in range(60):
        a, b = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        rlo = rng.uniform(0, 0.4)
        rhi = rlo + rng.uniform(0.1, 0.6)
        v, x, y = call(a, b, rlo, rhi)
        rad = rlo + (rhi - rlo) * rr.ravel()
        pts = np.column_stack([rad * np.cos(th.ravel()), rad * np.sin(th.ravel())])
        brute = (np.hypot(*(pts - a).T) + np.hypot(*(pts - b).T)).min()
        assert v <= brute + 1e-5 and v >= brute - 0.01  # the grid is coarser than the optimum
        assert rlo - 1e-9 <= math.hypot(x, y) <= rhi + 1e-9
        assert math.hypot(x - a[0], y - a[1]) + math.hypot(x - b[0], y - b[1]) == \
            pytest.approx(v, abs=1e-9)


def _on_threads(n: int, fn, *args):
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    try:
        return fn(*args)
    finally:
        numba.set_num_threads(old)


def _same(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_batch_kernels_give_the_same_bits_on_one_and_two_threads(synth_map: ReachMap) -> None:
    """Each batch kernel runs its rows in pieces on threads (reachmap._rows.run_rows): the
    results do not depend on the thread count, every row is written whatever the pieces
    (helpers.rows_in_pieces), and a batch's rows equal those of a batch of one start."""
    from helpers import rows_in_pieces

    from reachmap.planning import _search as ks

    reg = MapRegions(synth_map)
    rng = np.random.default_rng(11)
    rlo, rhi = reg.rm_annulus()
    rmin, rmax = reg.rm_radial_range()
    yaws = np.linspace(-math.pi, math.pi, 13)[:-1]
    for spec, pb, enc in ((reg.rm_spec(), reg.rm_boundary(), reg.rm_enclosing()),
                          (RINGS.rm_spec(), RINGS.rm_boundary(), RINGS.rm_enclosing())):
        starts = np.ascontiguousarray(np.column_stack([rng.uniform(-2, 2, (300, 2)),
                                                       rng.uniform(-3, 3, 300)]))
        end = np.array([1.7, -0.4, 0.3])
        for forced in (False, True):
            args = (starts, end, 0.1, -0.05, forced, spec, rlo, rhi, 1, 2.0, 360, forced)
            one = _on_threads(1, ks.fast_two_leg_batch, *args)
            assert _same(one, _on_threads(2, ks.fast_two_leg_batch, *args))
            assert one[3].any()
            single = ks.fast_two_leg_batch(starts[7:8], *args[1:])
            assert _same([o[7:8] for o in one], single)
            assert _same(one, rows_in_pieces(ks._fast_rows, args, one))
            for power, beta in ((1, 0.0), (2, 0.4)):
                args = (starts[:40], end, 0.1, -0.05, forced, not forced, spec, pb, enc, yaws,
                        True, 0.01, rmin, rmax, power, beta, 2.0, 1e-3, forced)
                one = _on_threads(1, ks.two_leg_batch, *args)
                assert _same(one, _on_threads(2, ks.two_leg_batch, *args))
                assert np.isfinite(one[0]).any()
                assert _same(one, rows_in_pieces(ks._two_leg_rows, args, one))
    pts = np.ascontiguousarray(rng.uniform(-1, 1, (6000, 2)))  # > 2 pieces of rows
    pv = rng.uniform(0, 1, 6000)
    x0, xm = np.array([-1.5, 0.3, 0.4]), np.array([1.6, -0.2, -1.0])
    for use_p, power, beta, fr in ((True, 1, 0.0, -1.0), (False, 2, 0.5, 0.3)):
        args = (pts, pv, yaws, 0.05, 0.1, x0, xm, use_p, power, beta, 2.0, rmin, rmax,
                use_p, 0.0, 0.0, fr)
        one = _on_threads(1, ks.lower_bounds, *args)
        assert _same(one, _on_threads(2, ks.lower_bounds, *args))
        assert _same(one, rows_in_pieces(ks._lower_bounds_rows, args, one))
        c0, cu = (np.ascontiguousarray(v.ravel()) for v in one[1:])
        idx = rng.permutation(len(c0))[:3000].astype(np.int64)
        args = (idx, pts, pv, yaws, c0, cu, 0.05, 0.1, xm, use_p, beta, 2.0, rmin, rmax, True)
        t1 = _on_threads(1, ks.tight_lower_bounds, *args)
        assert np.array_equal(t1, _on_threads(2, ks.tight_lower_bounds, *args))
        assert np.isfinite(t1).any()
        kargs = (*args[:-1], 0.0)  # end_free=True: the kernel's end_move 0
        assert np.array_equal(t1, rows_in_pieces(ks._tlb_rows, kargs, (t1,))[0])


def test_refinement_points_are_those_of_the_full_test() -> None:
    """The refinement's bounding-box prefilter keeps exactly the positions of the full test."""
    from reachmap.planning.planners import _refine_points

    rng = np.random.default_rng(3)
    g = np.arange(-1.2, 1.2, 0.01)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    lattice = np.column_stack([gx.ravel(), gy.ravel()])
    for pts in (lattice[rng.random(len(lattice)) < 0.4], RINGS.ro_points(0.25)[0]):
        pts = np.ascontiguousarray(pts)
        prad, pang = np.hypot(pts[:, 0], pts[:, 1]), np.arctan2(pts[:, 1], pts[:, 0])
        for _ in range(200):
            rho, fr = rng.uniform(0, 1.3), rng.choice([0.05, 0.1, 0.3])
            ang0 = None if rho <= fr else rng.uniform(-4, 4)
            span = rng.choice([0.05, 0.3, 1.6, 3.0, 3.5])
            keep = np.abs(prad - rho) <= fr + 1e-9
            if ang0 is not None:
                keep &= np.abs((pang - ang0 + math.pi) % (2 * math.pi) - math.pi) <= span
            assert np.array_equal(_refine_points(pts, rho, fr, ang0, span), np.nonzero(keep)[0])


def test_what_the_energies_and_p_of_each_plan_mean(synth_map: ReachMap) -> None:
    """Alg. a's energy is the fixed cost of its one path (no close-up view, it acts from k1
    whatever p is); b's and c's are expectations over the MPOI (eq. 13). The same p
    evaluator and cost model serve all three, so p is comparable between them."""
    reg = MapRegions(synth_map)
    start, end = np.array([-2.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0])
    troi = np.array([0.0, 0.0, 0.25])
    straight = 2.0 + COST.gamma * 4.0  # two moves, 4 m of travel along the line
    for regions in (RINGS, reg):
        plans = {cls.algorithm: cls(regions).plan(start, troi, end)
                 for cls in (DeterministicPlanner, DecoupledPlanner, CapmPlanner)}
        a = plans["a"]
        assert not a.energy_is_expectation and a.energy_repositioned is None
        assert a.expected_energy == a.energy_in_place == pytest.approx(a.c0 + a.cu)
        assert a.success_probability == a.p
        assert a.expected_energy == pytest.approx(straight)  # k1 on the straight line
        # it stops at the first pose of the line that reaches the TROI centre (the cheaper
        # first move wins ties): the edge of R_m, where only part of the MPOIs are in reach
        assert 0.0 < a.p < 1.0
        for alg in "bc":
            pl = plans[alg]
            assert pl.energy_is_expectation and pl.success_probability == 1.0
            assert pl.energy_in_place == pytest.approx(pl.c0 + pl.cu)
            assert pl.energy_repositioned == pytest.approx(pl.c0 + pl.cl)
            assert pl.expected_energy == pytest.approx(
                pl.p * pl.energy_in_place + (1 - pl.p) * pl.energy_repositioned)
            assert pl.p == pytest.approx(float(CapmPlanner(regions).probability_fast(
                pl.k1, troi)[0]))
        # never below the straight-line cost; c is the cheapest expectation
        assert plans["c"].expected_energy >= straight - 1e-9
        assert plans["c"].expected_energy <= plans["b"].expected_energy + 1e-9
        d = plans["a"].to_json_dict()
        assert d["expected_energy_is_expectation"] is False
        assert d["energy_if_repositioned"] is None and d["success_probability"] == a.p
        assert d["energy_unit"] == "1 per body move + 2 per metre of travel"
        assert plans["c"].to_json_dict()["energy_if_repositioned"] == pytest.approx(
            plans["c"].c0 + plans["c"].cl)


def test_first_incumbent_is_argpartition_then_argmin() -> None:
    """The one-pass selection of the 64 smallest bounds picks what argpartition picked,
    also with ties (at the 64th bound, or at the smallest tightened bound) and infinities."""
    from reachmap.planning import _search as ks

    rng = np.random.default_rng(7)
    for trial in range(300):
        n = int(rng.integers(65, 3000))
        kind = trial % 4
        lb = rng.random(n) if kind == 0 else np.round(rng.random(n), 2)  # ties when rounded
        if kind == 2:
            lb[rng.random(n) < 0.97] = np.inf
        if kind == 3:
            lb = np.sort(lb)[::-1].copy()  # decreasing: many buffer insertions

        lb0 = lb.copy()

        def fake_tight(sel: np.ndarray, lb0: np.ndarray = lb0) -> np.ndarray:
            return np.round(lb0[sel] + 0.05 * (sel % 3), 1)  # a tighter bound, own ties

        want = lb.copy()
        head = np.argpartition(want, 64)[:64]
        want[head] = np.maximum(want[head], fake_tight(head))
        first_want = int(head[np.argmin(want[head])])
        got = lb.copy()
        tight = np.zeros(n, dtype=bool)

        def tighten(sel: np.ndarray, got: np.ndarray = got, tight: np.ndarray = tight) -> None:
            sel = sel[~tight[sel]]
            got[sel] = np.maximum(got[sel], fake_tight(sel))
            tight[sel] = True

        first = CapmPlanner._first_incumbent(got, tighten)
        assert int(first[0]) == first_want
        assert np.array_equal(got, want)
        idx, sure = ks.smallest(lb0, 64)
        order = np.lexsort((np.arange(n), lb0))
        assert np.array_equal(idx, order[:64])
        assert sure == bool(lb0[order[63]] < lb0[order[64]])
