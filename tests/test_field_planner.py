"""The field planner (reachmap.field._planner): invariants checked by independent means.

Regions: the synthetic map at 2 cm (yaw matters, as with real maps) or analytic rings.
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from reachmap.errors import ConfigError, InfeasibleProblem, InputError
from reachmap.field import (
    Field,
    FieldConfig,
    FieldPlanner,
    brute_force,
    enclosing_disc,
    route_cost,
    thomas_field,
)
from reachmap.planning import CostModel, MapRegions
from reachmap.planning.regions import in_rm, in_ro
from reachmap.planning.synthetic import synthetic_reach_map

pytestmark = pytest.mark.xdist_group("field_planner")


@pytest.fixture(scope="module")
def regions():
    return MapRegions(synthetic_reach_map(0.02))


def _cluster_field(n=9, seed=4):
    return thomas_field(n, np.random.default_rng(seed), size=(4.0, 4.0), mean_children=3.0,
                        sigma=0.25)


@pytest.fixture(scope="module")
def plan9(regions):
    fp = FieldPlanner(regions, config=FieldConfig(route_method="exact"))
    return fp, fp.plan(_cluster_field(), (-1.0, 0.0, 0.0), (5.0, 0.0, 0.0))


# ------------------------------------------------------------------ enclosing disc
def _brute_radius(c, r, box, n=161):
    xs = np.linspace(box[0], box[1], n)
    ys = np.linspace(box[2], box[3], n)
    X, Y = np.meshgrid(xs, ys)
    R = np.max(np.hypot(X[..., None] - c[:, 0], Y[..., None] - c[:, 1]) + r, axis=-1)
    k = np.unravel_index(np.argmin(R), R.shape)
    return float(R[k]), float(xs[1] - xs[0])


@pytest.mark.parametrize("seed", range(12))
def test_enclosing_disc_contains_and_is_smallest(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 6))
    c = rng.uniform(-0.4, 0.4, (m, 2))
    r = rng.uniform(0.05, 0.3, m)
    d = enclosing_disc(c, r)
    # every disc inside (exact by construction, to rounding)
    assert np.all(np.hypot(c[:, 0] - d[0], c[:, 1] - d[1]) + r <= d[2] + 1e-12)
    # no grid centre does better than the grid's resolution allows
    lo, hi = c.min(0) - 0.3, c.max(0) + 0.3
    best, h = _brute_radius(c, r, (lo[0], hi[0], lo[1], hi[1]))
    assert d[2] <= best + 1e-9
    assert d[2] >= best - h * math.sqrt(2)


def test_enclosing_disc_cases():
    # one disc inside another: the larger one
    d = enclosing_disc(np.array([[0, 0], [0.05, 0]]), np.array([0.3, 0.1]))
    np.testing.assert_allclose(d, [0, 0, 0.3])
    # two equal discs: midpoint, half the span
    d = enclosing_disc(np.array([[0, 0], [1, 0]]), np.array([0.2, 0.2]))
    np.testing.assert_allclose(d, [0.5, 0, 0.7], atol=1e-12)
    # three equal discs on an equilateral triangle: circumradius + r
    a = np.radians([90, 210, 330])
    d = enclosing_disc(np.column_stack([np.cos(a), np.sin(a)]), np.full(3, 0.1))
    np.testing.assert_allclose(d, [0, 0, 1.1], atol=1e-7)


# ------------------------------------------------------------------ groups
def test_groups_partition_and_membership(regions, plan9):
    fp, plan = plan9
    seen = sorted(i for g in plan.groups for i in g.members)
    assert seen == list(range(len(plan.field)))
    assert any(len(g.members) > 1 for g in plan.groups), "the clustered field forms no group"
    for g, v in zip(plan.groups, plan.visits, strict=True):
        assert len(g.members) <= fp.config.max_group
        for i in g.members:
            t = plan.field.trois[i]
            assert in_ro(regions, v.k1, np.array([t.x, t.y, t.r]))[0]
            assert in_rm(regions, v.x3, np.array([t.x, t.y]))[0]
        assert 0.0 <= v.p <= 1.0


def test_no_shared_stances_gives_singletons(regions):
    fp = FieldPlanner(regions, config=FieldConfig(shared_stances=False, route_method="exact"))
    plan = fp.plan(_cluster_field(), (-1.0, 0.0, 0.0), (5.0, 0.0, 0.0), baseline=False)
    assert all(len(g.members) == 1 for g in plan.groups)


# ------------------------------------------------------------------ probabilities
def test_group_probability_is_the_product_and_matches_sampling(regions, plan9):
    fp, plan = plan9
    g, v = next((g, v) for g, v in zip(plan.groups, plan.visits, strict=True)
                if len(g.members) > 1)
    # fast evaluator (planning) and reference evaluator (eq. 12) agree
    p_ref = float(fp.group_probability(g.members, v.k1)[0])
    assert v.p == pytest.approx(p_ref, abs=0.02)
    # Monte Carlo of independent MPOIs, one per member, all in R_m(k1)
    rng = np.random.default_rng(0)
    n = 4000
    ok = np.ones(n, dtype=bool)
    for i in g.members:
        t = plan.field.trois[i]
        m = fp.mpoi.sample(rng, np.array([t.x, t.y]), t.r, n)
        ok &= np.array([in_rm(regions, v.k1, mk)[0] for mk in m])
    se = math.sqrt(max(p_ref * (1 - p_ref), 1e-4) / n)
    assert abs(ok.mean() - p_ref) <= 4 * se + 0.01


# ------------------------------------------------------------------ energies and order
def _route_energy_by_hand(plan, cost: CostModel) -> list[float]:
    """Eq. (13) along each route, written out independently of RouteProblem."""
    out = []
    for r, order in enumerate(plan.routes):
        e = 0.0
        ends = [(plan.starts[r], 1.0)]
        for g in order:
            v = plan.visits[g]
            e += sum(w * float(cost.cost(x, v.k1)) for x, w in ends)
            e += (1 - v.p) * (float(cost.cost(v.k1, v.x3, forced_move=True)) + (1 - v.p3))
            ends = [(v.k1, v.p), (v.x3, 1 - v.p)]
        e += sum(w * float(cost.cost(x, plan.ends[r])) for x, w in ends)
        out.append(e)
    return out


def test_expected_energy_is_the_route_expectation(plan9):
    fp, plan = plan9
    by_hand = _route_energy_by_hand(plan, fp.cost)
    assert plan.route_energies == pytest.approx(by_hand, rel=1e-12, abs=1e-12)
    assert plan.expected_energy == pytest.approx(sum(by_hand), rel=1e-12)


def test_order_is_optimal_for_its_visits_by_brute_force(regions):
    """7 TROIs as 7 visits: the planner's order, scored on its own visits' costs, equals the
    brute-force optimum over all 7! orders to 1e-9."""
    fld = Field.from_arrays([[0, 0], [1.5, 0.4], [3, -0.5], [0.7, 2], [2.4, 1.8], [3.5, 1],
                             [1.2, -1.5]], np.full(7, 0.22))
    fp = FieldPlanner(regions, config=FieldConfig(shared_stances=False, route_method="exact",
                                                  rounds=1))
    plan = fp.plan(fld, (-1.0, 0.0, 0.0), (4.5, 0.0, 0.0), baseline=False)
    prob = fp._problem(list(plan.visits), plan.starts, plan.ends)
    bf = brute_force(prob)
    assert route_cost(prob, plan.routes)[0] == pytest.approx(bf.total, abs=1e-9)
    # and brute force agrees with an explicit loop over the permutations
    best = min(route_cost(prob, [p])[0] for p in itertools.permutations(range(7)))
    assert bf.total == pytest.approx(best, abs=1e-9)


def test_joint_plan_beats_one_at_a_time_and_reports_the_baseline(plan9):
    fp, plan = plan9
    assert plan.baseline["name"] == "one_at_a_time_nearest_neighbour"
    nn = fp.one_at_a_time(plan.field, plan.starts[0], plan.ends[0])
    assert plan.baseline["expected_energy"] == pytest.approx(nn.expected_energy)
    assert plan.expected_energy < nn.expected_energy
    opt = fp.one_at_a_time(plan.field, plan.starts[0], plan.ends[0], order="optimised")
    assert sorted(opt.order()) == sorted(plan.field.ids)
    assert all(len(g.members) == 1 for g in opt.groups)


def test_several_robots_respect_the_makespan(regions):
    fld = _cluster_field(10, seed=7)
    fp = FieldPlanner(regions, config=FieldConfig(route_method="exact"))
    starts = np.array([[-1.0, 0.0, 0.0], [5.0, 4.0, math.pi]])
    free = fp.plan(fld, starts, starts, robots=2, baseline=False)
    bound = 0.9 * max(free.route_energies)
    tight = fp.plan(fld, starts, starts, robots=2, makespan=bound, baseline=False)
    assert max(tight.route_energies) <= bound * (1 + 1e-9)
    assert sorted(i for o in range(2) for i in tight.order(o)) == sorted(fld.ids)
    with pytest.raises(InfeasibleProblem, match="makespan"):
        fp.plan(fld, starts, starts, robots=2, makespan=1.0, baseline=False)
    # the baseline of several robots: one TROI at a time, the robots taking turns
    with_base = fp.plan(fld, starts, starts, robots=2)
    assert with_base.baseline["name"] == "one_at_a_time_nearest_neighbour"
    b = fp.one_at_a_time(fld, starts, starts, robots=2)
    assert len(b.routes) == 2 and sorted(b.order(0) + b.order(1)) == sorted(fld.ids)
    assert abs(len(b.routes[0]) - len(b.routes[1])) <= 1
    assert with_base.baseline["expected_energy"] == pytest.approx(b.expected_energy)


# ------------------------------------------------------------------ shared views
def test_shared_view_only_when_every_member_passes(regions):
    # two overlapping TROIs whose enclosing disc is within the map's radii (<= 0.30 m)
    fld = Field.from_arrays([[1.0, 0.0], [1.08, 0.02]], [0.2, 0.2])
    seen = []

    def accept(q, cb, r):
        seen.append((tuple(np.round(cb, 6)), r))
        return True

    cfg = FieldConfig(route_method="exact", shared_view_tol=10.0)
    fp = FieldPlanner(regions, config=cfg, view_check=accept)
    plan = fp.plan(fld, (0.0, -1.0, 0.0), (2.0, -1.0, 0.0), baseline=False)
    assert len(plan.groups) == 1 and len(plan.visits[0].views) == 1
    v = plan.visits[0]
    assert in_ro(regions, v.k1, plan.groups[0].disc)[0]  # the one image sees the group
    assert len(seen) >= 2 and len(seen) % 2 == 0  # every member checked, each time
    d = plan.to_json_dict()
    assert d["groups"][0]["shared_view"] and d["groups"][0]["view_disc"]["r"] <= 0.3 + 1e-12
    fp2 = FieldPlanner(regions, config=cfg,
                       view_check=lambda q, cb, r: r < 0.2)  # rejects every member
    plan2 = fp2.plan(fld, (0.0, -1.0, 0.0), (2.0, -1.0, 0.0), baseline=False)
    assert len(plan2.visits[0].views) == 2
    # without the allowance the energy decides: no more than with it
    fp3 = FieldPlanner(regions, config=FieldConfig(route_method="exact", shared_view_tol=0.0),
                       view_check=accept)
    plan3 = fp3.plan(fld, (0.0, -1.0, 0.0), (2.0, -1.0, 0.0), baseline=False)
    assert plan3.expected_energy <= plan.expected_energy + 1e-12
    assert plan2.expected_energy == pytest.approx(plan3.expected_energy)


# ------------------------------------------------------------------ execution
def test_simulate_treats_everything_and_counts_moves(regions, plan9):
    fp, plan = plan9
    rng = np.random.default_rng(3)
    runs = [fp.simulate(plan, rng) for _ in range(5)]
    for run in runs:
        assert run.success
        # at least one move per visit plus the way to the end
        assert run.body_moves.sum() >= len(plan.groups) + 1
        # each move costs at least one unit
        assert run.total_energy >= run.body_moves.sum()
    # without re-planning and with MPOIs at the centres, in-place stances act in place
    centres = np.array([[t.x, t.y] for t in plan.field.trois])
    run = fp.simulate(plan, centres, replan=False)
    assert run.success
    assert run.replans == 0


def test_simulate_reports_unreachable_mpois(regions, plan9):
    fp, plan = plan9
    m = np.array([[t.x, t.y] for t in plan.field.trois])
    run = fp.simulate(plan, m, verify=lambda pose, mpoi: False)
    assert not run.treated.any()
    assert run.n_rejected > 0


# ------------------------------------------------------------------ errors
def test_unserveable_troi_is_named(regions):
    reg = MapRegions(synthetic_reach_map(0.02, ro_slope=5.0))  # no R_o for r >= ~0.25
    fld = Field.from_arrays([[1, 0], [2, 0]], [0.2, 0.29], ids=["ok", "weed-7"])
    with pytest.raises(InfeasibleProblem, match="weed-7"):
        FieldPlanner(reg).plan(fld, (0, 0, 0), (3, 0, 0))


def test_bad_inputs(regions):
    fp = FieldPlanner(regions)
    fld = Field.from_arrays([[1, 0]], [0.2])
    with pytest.raises(InputError, match="radius"):
        fp.plan(Field.from_arrays([[1, 0]], [0.5], ids=["big"]), (0, 0, 0), (3, 0, 0))
    with pytest.raises(InputError, match="start"):
        fp.plan(fld, (0, 0), (3, 0, 0))
    with pytest.raises(InputError, match="robots"):
        fp.plan(fld, (0, 0, 0), (3, 0, 0), robots=0)
    with pytest.raises(InputError, match="height"):
        fp.plan(Field.from_arrays([[1, 0]], [0.2], heights=[0.3]), (0, 0, 0), (3, 0, 0))
    for bad in ({"max_group": 0}, {"route_method": "magic"}, {"yaw_step_deg": 0},
                {"route_solutions": 0}):
        with pytest.raises(ConfigError):
            FieldConfig(**bad)


def test_json_contract(plan9):
    _, plan = plan9
    d = json.loads(json.dumps(plan.to_json_dict()))
    assert set(d) >= {"expected_energy", "cost_model", "mpoi_model", "routes", "baseline"}
    r = d["routes"][0]
    assert r["robot"] == 0 and sorted(r["order"]) == sorted(plan.field.ids)
    kinds = {s["kind"] for s in r["steps"]}
    assert kinds == {"move", "view", "act"}
    for s in r["steps"]:
        assert set(s["body"]) == {"x", "y", "yaw"} and 0.0 <= s["p"] <= 1.0
    # in-place and repositioned acts of a group add up to 1
    acts = [s for s in r["steps"] if s["kind"] == "act"]
    for a, b in zip(acts[::2], acts[1::2], strict=True):
        assert a["p"] + b["p"] == pytest.approx(1.0)
    assert d["baseline"]["name"] == "one_at_a_time_nearest_neighbour"


# ------------------------------------------------------------------ review regressions
def test_simulating_an_earlier_field_uses_its_own_stances(regions):
    """plan(A), plan(B), simulate(A): A's visits are re-planned on A's stance candidates."""
    a = Field.from_arrays([[-3, 0], [0, 0], [0.3, 0.1]], [0.2, 0.25, 0.2])
    b = Field.from_arrays([[-3, 0], [5, 5], [5.3, 5.1]], [0.2, 0.25, 0.2])
    fp = FieldPlanner(regions)
    pa = fp.plan(a, (-4, 0, 0), (1, 0, 0), baseline=False)
    fp.plan(b, (-4, 0, 0), (1, 0, 0), baseline=False)
    run = fp.simulate(pa, np.random.default_rng(0))
    assert run.success
    for x in run.path[0][1:-1]:
        assert np.hypot(*(x[:2] - [5, 5])) > 1.0  # never at B's patch


def test_every_visit_is_planned_towards_its_successors_stance(regions):
    fld = _cluster_field(9, seed=4)
    plan = FieldPlanner(regions, config=FieldConfig(route_method="exact")).plan(
        fld, (-1.0, 0.0, 0.0), (5.0, 0.0, 0.0), baseline=False)
    assert plan.info["rounds"] >= 2
    # the kept plan is the best of the evaluated ones
    assert plan.expected_energy <= min(plan.info["round_energies"]) + 1e-12


def test_a_spread_group_is_not_planned_optimistically(regions):
    """Four TROIs in two pairs 1 m apart (found by review: one stance for all four, whose
    lower branch was counted as one move, was planned at 7.16 and realised at 8.04). With
    the extra move counted when x3 does not reach every MPOI (1 - p3), the expected energy
    is not below what the runs realise, and the merge saves expected body moves."""
    fld = Field.from_arrays([[0, 0], [0, 0.02], [1, 0], [1, 0.02]], [0.2, 0.25, 0.3, 0.3])
    fp = FieldPlanner(regions, config=FieldConfig(route_method="exact"))
    plan = fp.plan(fld, (-1, 0, 0), (1, 0, 0), baseline=False)
    for g in plan.groups:
        if len(g.members) > 1:
            parts = [(i,) for i in g.members]
            assert fp._moves(g.members) <= sum(fp._moves(q) for q in parts) + 1e-12
    e = np.array([fp.simulate(plan, np.random.default_rng(s), replan=False).total_energy
                  for s in range(40)])
    assert e.mean() <= plan.expected_energy + 3 * e.std() / math.sqrt(len(e))
    assert all(0.0 <= v.p3 <= 1.0 for v in plan.visits)


def test_makespan_needs_the_optimised_order(regions):
    fp = FieldPlanner(regions, config=FieldConfig(optimise_order=False))
    with pytest.raises(ConfigError, match="makespan"):
        fp.plan(_cluster_field(), (0, 0, 0), (1, 0, 0), robots=2, makespan=50.0)
    with pytest.raises(InputError, match="makespan"):
        FieldPlanner(regions).plan(_cluster_field(), (0, 0, 0), (1, 0, 0), makespan=-1.0)


def test_stance_search_bound_keeps_the_exhaustive_optimum(regions, plan9):
    """The branch-and-bound of _expected returns the exhaustive search's best candidate
    and, for every candidate it evaluates, the same energy."""
    fp, plan = plan9
    rng = np.random.default_rng(5)
    for g, v in zip(plan.groups, plan.visits, strict=True):
        if len(g.members) < 2:
            continue
        k1c, x3c = fp._stances(g.members)
        p = fp._group_p(g.members, k1c)
        p3 = fp._group_p(g.members, x3c)
        prev = [(np.array([rng.uniform(-2, 5), rng.uniform(-2, 5), 0.0]), 0.7), (v.x3, 0.3)]
        nxt = np.array([rng.uniform(-2, 5), rng.uniform(-2, 5), 1.0])
        e_bb, a_bb = fp._expected(prev, k1c, p, x3c, nxt, p3)
        e_all, a_all = fp._expected(prev, k1c, p, x3c, nxt, p3, exhaustive=True)
        assert np.argmin(e_bb) == np.argmin(e_all)
        done = np.isfinite(e_bb)
        np.testing.assert_array_equal(e_bb[done], e_all[done])
        assert np.all(e_all[~done] > e_all.min() + fp.config.shared_view_tol)
