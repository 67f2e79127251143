"""The visiting order (reachmap.field._route): exact Held-Karp against brute force, OR-Tools
against the exact optimum, the makespan bound, the nearest-neighbour baseline and the
float re-scoring of every order."""

from __future__ import annotations

import itertools
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reachmap.errors import ConfigError, InfeasibleProblem, InputError, ReachmapError
from reachmap.field import (
    EXACT_MAX_NODES,
    EXACT_MAX_NODES_MANY,
    RouteProblem,
    brute_force,
    exact,
    exact_fits,
    min_makespan,
    nearest_neighbour,
    ortools,
    route_cost,
    solve,
)

KINDS = ("uniform", "planar", "skewed")


def random_problem(rng: np.random.Generator, n: int, k: int = 1, kind: str = "uniform",
                   shared: bool = False) -> RouteProblem:
    """A random problem of n visits and k robots.

    uniform: every cost U(0, 10), asymmetric, not metric. planar: points in a 10 m square,
    c = 1 + 2 d (eq. 10 with gamma = 2) plus U(0, 1) asymmetric noise. skewed: costs
    U(0, 1)^4 x 100, heavy-tailed: the triangle inequality fails for most triples.
    shared: one depot row repeated for every robot.
    """
    rows = 1 if shared else k
    if kind == "planar":
        X, S, E = rng.random((n, 2)) * 10, rng.random((rows, 2)) * 10, rng.random((rows, 2)) * 10

        def dist(a, b):
            return np.linalg.norm(a[:, None] - b[None], axis=2)

        C = 1 + 2 * dist(X, X) + rng.random((n, n))
        fs, te = 1 + 2 * dist(S, X), 1 + 2 * dist(X, E).T
    elif kind == "skewed":
        C, fs, te = (rng.random(s) ** 4 * 100 for s in ((n, n), (rows, n), (rows, n)))
    else:
        C, fs, te = (rng.random(s) * 10 for s in ((n, n), (rows, n), (rows, n)))
    if shared:
        fs, te = np.repeat(fs, k, axis=0), np.repeat(te, k, axis=0)
    return RouteProblem(C, fs, te, rng.random(n), rng.random(k) if not shared else None)


def violates_triangle(P: RouteProblem) -> bool:
    n = P.n
    return any(P.C[i, j] > P.C[i, m] + P.C[m, j] + 1e-9
               for i, j, m in itertools.permutations(range(n), 3))


# ------------------------------------------------------------------- problem, route cost
def test_route_cost_by_hand():
    C = [[0, 1, 5], [2, 0, 3], [4, 7, 0]]
    P = RouteProblem(C, [[1, 2, 3], [9, 9, 0.5]], [[10, 20, 30], [1, 1, 1]], [0.1, 0.2, 0.3],
                     [0.0, 4.0])
    # robot 0: start -> 0 -> 1 -> end, robot 1: start -> 2 -> end
    np.testing.assert_allclose(route_cost(P, [[0, 1], [2]]),
                               [1 + 1 + 20 + 0.1 + 0.2, 0.5 + 1 + 0.3])
    np.testing.assert_allclose(route_cost(P, [[2, 0, 1], []]), [3 + 4 + 1 + 20 + 0.6, 4.0])
    for bad, words in (([[0, 1]], "1 orders for 2 robot"), ([[0, 1], [1]], "exactly once"),
                       ([[0], [2]], "exactly once"), ([[0, 1, 2, 3], []], "exactly once")):
        with pytest.raises(InputError, match=words):
            route_cost(P, bad)


def test_problem_is_checked_and_read_only():
    ok = dict(C=np.ones((2, 2)), from_start=np.ones((1, 2)), to_end=np.ones((1, 2)))
    P = RouteProblem(**ok)
    assert P.n == 2 and P.k == 1 and list(P.node_cost) == [0, 0] and list(P.start_end) == [0]
    assert P.C[0, 0] == 0  # the diagonal is ignored
    with pytest.raises(ValueError):
        P.C[0, 1] = 5.0
    for change, words in ((dict(C=-np.ones((2, 2))), "negative"),
                          (dict(C=np.full((2, 2), np.nan)), "non-finite"),
                          (dict(C=np.ones((2, 3))), "square"),
                          (dict(from_start=np.ones((1, 3))), "from_start must have shape"),
                          (dict(to_end=np.ones((2, 2))), "to_end must have shape"),
                          (dict(node_cost=np.ones(3)), "node_cost must have shape"),
                          (dict(start_end=np.ones(2)), "start_end must have shape"),
                          (dict(C="abc"), "not an array of numbers")):
        with pytest.raises(InputError, match=words):
            RouteProblem(**{**ok, **change})
    single = RouteProblem.single(np.ones((2, 2)), [1, 2], [3, 4], start_end=0.5)
    assert single.k == 1 and single.start_end[0] == 0.5 and single.from_start.shape == (1, 2)


def test_the_diagonal_does_not_change_the_answer():
    P = random_problem(np.random.default_rng(5), 6, 2)
    C = np.array(P.C)
    np.fill_diagonal(C, 1e6)
    Q = RouteProblem(C, P.from_start, P.to_end, P.node_cost, P.start_end)
    assert exact(Q).total == exact(P).total and brute_force(Q).total == brute_force(P).total


# --------------------------------------------------------------- exact vs brute force
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", range(6))
def test_exact_equals_brute_force_seven_nodes(kind, seed):
    P = random_problem(np.random.default_rng(seed), 7, 1, kind)
    if kind == "skewed":
        assert violates_triangle(P)  # the non-metric case is really non-metric
    e, b = exact(P), brute_force(P)
    assert abs(e.total - b.total) <= 1e-9
    assert e.proven_optimal and b.proven_optimal and e.method == "exact"
    assert sorted(e.orders[0]) == list(range(7))
    assert abs(float(route_cost(P, e.orders).sum()) - e.total) <= 1e-12
    # and no order beats it: every permutation scored independently
    perms = np.array(list(itertools.permutations(range(7))))
    c = (P.from_start[0, perms[:, 0]] + P.C[perms[:, :-1], perms[:, 1:]].sum(axis=1)
         + P.to_end[0, perms[:, -1]] + P.node_cost.sum())
    assert abs(c.min() - e.total) <= 1e-9


@pytest.mark.parametrize("shared", [False, True])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", range(3))
def test_two_robots_exact_equals_brute_force(kind, seed, shared):
    P = random_problem(np.random.default_rng(100 + seed), 7, 2, kind, shared)
    e, b = exact(P), brute_force(P)
    assert abs(e.total - b.total) <= 1e-9
    assert sorted(j for o in e.orders for j in o) == list(range(7))
    np.testing.assert_allclose(route_cost(P, e.orders), e.costs, rtol=0, atol=1e-12)
    assert e.makespan == max(e.costs) and abs(e.total - sum(e.costs)) <= 1e-12


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 7), k=st.integers(1, 3),
       kind=st.sampled_from(KINDS), shared=st.booleans())
def test_exact_equals_brute_force_property(seed, n, k, kind, shared):
    P = random_problem(np.random.default_rng(seed), n, k, kind, shared)
    e, b = exact(P), brute_force(P)
    assert abs(e.total - b.total) <= 1e-9 * max(1.0, b.total)
    assert abs(float(route_cost(P, e.orders).sum()) - e.total) <= 1e-12 * max(1.0, e.total)
    nn = nearest_neighbour(P)  # the baseline is one of the orders exact minimises over
    assert nn.total >= e.total - 1e-9
    counts = [len(o) for o in nn.orders]
    assert max(counts) - min(counts) <= 1 and sum(counts) == n


def test_no_visits_and_one_visit():
    P0 = RouteProblem(np.zeros((0, 0)), np.zeros((2, 0)), np.zeros((2, 0)),
                      start_end=[1.5, 2.0])
    for f in (exact, brute_force, nearest_neighbour, lambda P: ortools(P, 0.05)):
        r = f(P0)
        assert r.orders == ((), ()) and r.total == 3.5 and r.makespan == 2.0
    P1 = RouteProblem(np.zeros((1, 1)), [[1.0], [0.2]], [[1.0], [0.3]], [0.5], [0.0, 0.0])
    for f in (exact, brute_force, lambda P: ortools(P, 0.05)):
        r = f(P1)
        assert r.orders == ((), (0,)) and abs(r.total - 1.0) <= 1e-12


def test_exact_limits_name_ortools():
    rng = np.random.default_rng(0)
    big = random_problem(rng, EXACT_MAX_NODES + 1)
    assert not exact_fits(big.n, 1) and exact_fits(EXACT_MAX_NODES, 2)
    with pytest.raises(ConfigError, match='limit of 15 .*use method="ortools"'):
        exact(big)
    many = random_problem(rng, EXACT_MAX_NODES_MANY + 1, 3, shared=True)
    with pytest.raises(ConfigError, match='limit of 13 for 3 robot.*method="ortools"'):
        exact(many)
    with pytest.raises(ConfigError, match="max_nodes must be an integer in \\[0, 20\\] for 1"):
        exact(big, max_nodes=21)
    with pytest.raises(ConfigError, match="max_nodes must be an integer in \\[0, 16\\] for 3"):
        exact(many, max_nodes=17)
    r = exact(random_problem(rng, 14, 3, shared=True), max_nodes=14)  # explicit: allowed
    assert r.proven_optimal and sorted(j for o in r.orders for j in o) == list(range(14))
    with pytest.raises(ConfigError, match="n = 9 visits"):
        brute_force(random_problem(rng, 9))


# ------------------------------------------------------------------------------ makespan
def brute_min_makespan(P: RouteProblem) -> float:
    """min over assignments of the longest route, each robot's order the cheapest."""
    best = np.inf
    for assign in itertools.product(range(P.k), repeat=P.n):
        longest = 0.0
        for r in range(P.k):
            members = [j for j in range(P.n) if assign[j] == r]
            if not members:
                longest = max(longest, P.start_end[r])
                continue
            cheapest = min(P.from_start[r, o[0]] + sum(P.C[o[i], o[i + 1]]
                                                       for i in range(len(o) - 1))
                           + P.to_end[r, o[-1]] for o in itertools.permutations(members))
            longest = max(longest, cheapest + P.node_cost[members].sum())
        best = min(best, longest)
    return best


@pytest.mark.parametrize("seed", range(4))
def test_makespan_bound_is_respected_and_an_infeasible_one_refused(seed):
    P = random_problem(np.random.default_rng(200 + seed), 6, 2, KINDS[seed % 3])
    m = min_makespan(P)
    assert abs(m - brute_min_makespan(P)) <= 1e-9
    free = exact(P)
    bound = m + 0.3 * (free.makespan - m) if free.makespan > m else m * 1.05
    e, b = exact(P, bound), brute_force(P, bound)
    assert abs(e.total - b.total) <= 1e-9 and e.makespan <= bound + 1e-9
    assert e.total >= free.total - 1e-12  # a bound never makes the total cheaper
    o = ortools(P, 0.1, makespan=bound, check_exact=True)  # GLS rarely counts 300 here
    assert max(route_cost(P, o.orders)) <= bound  # in floats, not only in integers
    assert o.exact_total == e.total and o.gap is not None and o.gap >= -1e-12
    for f in (lambda B: exact(P, B), lambda B: brute_force(P, B),
              lambda B: ortools(P, 0.1, makespan=B)):
        with pytest.raises(InfeasibleProblem, match="smallest achievable longest route is "
                                                    f"{m:.6g}") as info:
            f(0.98 * m)
        assert info.value.constraint == "makespan"


def test_makespan_refused_early_beyond_exact():
    P = random_problem(np.random.default_rng(9), 30, 2, "planar")
    with pytest.raises(InfeasibleProblem, match="a route through one visit costs at least"):
        ortools(P, 5.0, makespan=1.0)  # refused by the lower bound, not after 5 s
    for bad in (-1.0, float("nan"), "3"):
        with pytest.raises(ConfigError, match="makespan must be a finite number >= 0"):
            exact(random_problem(np.random.default_rng(0), 3), bad)  # type: ignore[arg-type]


def test_makespan_balances_two_identical_robots():
    """A shared depot at the left end of a line of visits: without a bound one robot does
    everything (a second robot costs a second start); a bound splits the work."""
    x = np.arange(1, 7, dtype=float)
    C = 1 + 2 * np.abs(x[:, None] - x[None])
    fs = np.repeat((1 + 2 * x)[None], 2, axis=0)
    P = RouteProblem(C, fs, fs.copy())
    free = exact(P)
    assert sorted(len(o) for o in free.orders) == [0, 6] and free.total == 31.0
    bound = (min_makespan(P) + free.makespan) / 2
    split = exact(P, bound)
    assert all(split.orders) and split.makespan <= bound and split.total > free.total
    assert abs(split.total - brute_force(P, bound).total) <= 1e-9


# ------------------------------------------------------------------------------ OR-Tools
def gaps(problems, **kw) -> np.ndarray:
    return np.array([ortools(P, 30, check_exact=True, **kw).gap for P in problems])


def test_ortools_gap_one_robot():
    """50 random problems of 8-10 visits (half uniform non-metric, half planar), one robot,
    guided local search stopped after 300 solutions (deterministic: the same orders on a
    loaded machine). Measured with OR-Tools 9.15: all 50 optimal (to 1e-9); on 150 more
    (50 each of uniform, planar, skewed) the worst gap was 0 / 0 / 0.21 (skewed: 5 of 50
    non-optimal at 300 solutions, none at 1000). Bound asserted, with room for other
    OR-Tools versions: worst <= 0.02, at least 47 of 50 optimal."""
    rng = np.random.default_rng(123)
    problems = [random_problem(rng, int(rng.integers(8, 11)), 1,
                               "uniform" if i % 2 else "planar") for i in range(50)]
    g = gaps(problems, solution_limit=300)
    assert g.min() >= -1e-12  # never below the optimum: exact is exact
    assert g.max() <= 0.02 and np.sum(g <= 1e-9) >= 47, (g.max(), np.sum(g > 1e-9))


def test_ortools_gap_two_robots_small():
    """Two robots, shared depot, planar costs: 10 problems of 8-10 visits, all optimal
    (measured on 50: 0 non-optimal at 300 solutions)."""
    rng = np.random.default_rng(7)
    problems = [random_problem(rng, int(rng.integers(8, 11)), 2, "planar", shared=True)
                for _ in range(10)]
    g = gaps(problems, solution_limit=300)
    assert g.max() <= 1e-9, g


@pytest.mark.slow
def test_ortools_gap_several_robots():
    """15 problems of 8-10 visits for each of: 2 robots with their own depots, 2 and 3 with
    a shared depot, uniform and planar costs (90 problems), 1000 solutions each. Measured
    (OR-Tools 9.15, 50 problems per case): all optimal at 1000 solutions; at 300 the worst
    gaps were 0.079 (2 own depots, uniform), 0.014 (shared, uniform), 0.006 (2 own depots,
    planar). Bound asserted: worst <= 0.005."""
    worst = 0.0
    for kind in ("uniform", "planar"):
        for k, shared in ((2, False), (2, True), (3, True)):
            rng = np.random.default_rng(123)
            problems = [random_problem(rng, int(rng.integers(8, 11)), k, kind, shared)
                        for _ in range(15)]
            worst = max(worst, gaps(problems, solution_limit=1000).max())
    assert worst <= 0.005, worst


def test_ortools_result_fields_and_scaling():
    P = random_problem(np.random.default_rng(3), 8, 1, "skewed")
    r = ortools(P, 30, solution_limit=300, check_exact=True)
    assert r.method == "ortools" and not r.proven_optimal and r.status == "ROUTING_SUCCESS"
    assert r.exact_total == exact(P).total and r.gap is not None
    assert abs(float(route_cost(P, r.orders).sum()) - r.total) == 0.0  # floats, re-scored
    # integer scaling is relative to the largest arc: the same orders at any magnitude
    for s in (1e-6, 1e6):
        Q = RouteProblem(P.C * s, P.from_start * s, P.to_end * s, P.node_cost * s)
        q = ortools(Q, 30, solution_limit=300)
        assert q.orders == r.orders and abs(q.total - r.total * s) <= 1e-9 * r.total * s
    with pytest.raises(ConfigError, match="first_solution 'FASTEST' is not one of"):
        ortools(P, first_solution="FASTEST")
    for bad in (0, -1.0, float("inf")):
        with pytest.raises(ConfigError, match="time_limit_s must be a number > 0"):
            ortools(P, bad)


def test_ortools_without_a_first_solution_falls_back_to_nearest_neighbour():
    """A time limit too short for the first solution (1 ms on 300 visits): the routes are
    never missing; they are the nearest-neighbour ones, improved if time allows."""
    P = random_problem(np.random.default_rng(1), 300, 2, "uniform", shared=True)
    r = ortools(P, 0.001)
    assert "nearest-neighbour" in r.status
    assert r.total <= nearest_neighbour(P).total + 1e-9
    assert sorted(j for o in r.orders for j in o) == list(range(300))


@pytest.mark.parametrize("limit", [0.01, 0.05])
def test_ortools_is_never_worse_than_nearest_neighbour(limit):
    rng = np.random.default_rng(4)
    for k in (1, 2):
        P = random_problem(rng, 120, k, "planar", shared=True)
        assert ortools(P, limit).total <= nearest_neighbour(P).total + 1e-9


# ----------------------------------------------------------------- nearest neighbour
def test_nearest_neighbour_on_a_line():
    """Visits at x = 1, 2, 4, 8 and 3, start at 0: the cheapest next visit each time."""
    x = np.array([1.0, 2.0, 4.0, 8.0, 3.0])
    C = np.abs(x[:, None] - x[None])
    P = RouteProblem(C, x[None], np.zeros((1, 5)))
    assert nearest_neighbour(P).orders == ((0, 1, 4, 2, 3),)
    two = RouteProblem(C, np.stack([x, np.abs(x - 8)]), np.zeros((2, 5)))
    assert nearest_neighbour(two).orders == ((0, 1, 4), (3, 2))  # round-robin, robot 0 first


@pytest.mark.parametrize("k", [1, 2, 3])
def test_nearest_neighbour_never_beats_exact(k):
    rng = np.random.default_rng(k)
    for kind in KINDS:
        for _ in range(5):
            P = random_problem(rng, 9, k, kind)
            assert nearest_neighbour(P).total >= exact(P).total - 1e-9


# ----------------------------------------------------------------------------- solve
def test_solve_chooses_and_refuses(monkeypatch):
    rng = np.random.default_rng(11)
    small = random_problem(rng, 6, 2)
    assert solve(small).method == "exact"
    assert solve(small, "brute_force").total == pytest.approx(solve(small).total, abs=1e-9)
    assert solve(small, "nearest_neighbour").method == "nearest_neighbour"
    big = random_problem(rng, EXACT_MAX_NODES + 1, 1, "planar")
    r = solve(big, time_limit_s=0.2)
    assert r.method == "ortools" and not r.proven_optimal and r.exact_total is None
    with pytest.raises(ConfigError, match="'greedy' is not one of auto, exact, ortools"):
        solve(small, "greedy")
    monkeypatch.setitem(sys.modules, "ortools", None)  # OR-Tools not installed
    monkeypatch.setitem(sys.modules, "ortools.constraint_solver", None)
    assert solve(small).method == "exact"  # exact needs nothing
    with pytest.raises(ReachmapError, match='OR-Tools is not installed: pip install '
                                            '"reachmap\\[field\\]"'):
        solve(big)
    with pytest.raises(ReachmapError, match='pip install "reachmap\\[field\\]"'):
        ortools(small)
