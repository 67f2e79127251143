"""The visiting order: an asymmetric travelling-salesman / vehicle-routing core.

Generic: it knows nothing of TROIs. The field planner reduces the order of its *visits* (a
group's view and its stances) to a :class:`RouteProblem`:

* ``C[i, j] >= 0`` the (expected) energy of going from the end of visit ``i`` to the start
  of visit ``j``, shape (n, n), asymmetric, not necessarily metric (the diagonal is
  ignored);
* ``from_start[r, j]`` robot r's start depot -> visit j, ``to_end[r, i]`` visit i -> robot
  r's end depot, shape (k, n);
* ``node_cost[j]`` the energy spent inside visit j, added once per visit, shape (n,);
* ``start_end[r]`` the cost of robot r when it visits nothing, shape (k,) (0 by default: an
  idle robot stays where it is).

A robot's route runs start depot -> its visits in order -> end depot; every visit is made
by exactly one robot; a robot may be idle. The cost of a route is the sum of its arcs and
node costs, recomputed from the order in floats by :func:`route_cost` for every method, so
all methods are scored the same way. The objective is the total over robots; ``makespan``
bounds every single route's cost.

Methods: :func:`brute_force` (tests), :func:`exact` (Held-Karp dynamic programming),
:func:`ortools` (OR-Tools' routing solver, guided local search: not proven optimal),
:func:`nearest_neighbour` (the baseline order), :func:`solve` (exact when it fits, else
OR-Tools). OR-Tools is an optional dependency (``pip install "reachmap[field]"``), imported
only inside :func:`ortools`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from reachmap.errors import ConfigError, InfeasibleProblem, InputError, ReachmapError

INSTALL_HINT = 'pip install "reachmap[field]"'

BRUTE_FORCE_MAX_NODES = 8
"""Largest n :func:`brute_force` accepts (8! = 40,320 orders per robot)."""

BRUTE_FORCE_MAX_ASSIGNMENTS = 200_000
"""Largest k**n (assignments of visits to robots) :func:`brute_force` enumerates."""

EXACT_MAX_NODES = 15
"""Largest n :func:`exact` accepts for one or two robots (2^n n^2 DP steps per robot)."""

EXACT_MAX_NODES_MANY = 13
"""Largest n :func:`exact` accepts for three robots or more (3^n per extra robot)."""

EXACT_HARD_MAX_NODES = 20
"""Largest n :func:`exact` accepts with an explicit ``max_nodes`` for one or two robots
(memory: about 16 x 2^n n bytes, 330 MB at n = 20)."""

EXACT_HARD_MAX_NODES_MANY = 16
"""Largest n :func:`exact` accepts with an explicit ``max_nodes`` for three robots or more
(time: 3^n per extra robot; 2.5 s for three robots at n = 16)."""

ORTOOLS_SCALE = 1e8
"""OR-Tools needs integer costs: every arc is multiplied by ``ORTOOLS_SCALE / max arc``
(the largest arc becomes 10^8 units) and rounded to the nearest integer for the objective,
rounded up for the makespan dimension."""

MAKESPAN_STRATEGIES = ("PATH_CHEAPEST_ARC", "LOCAL_CHEAPEST_INSERTION",
                       "PARALLEL_CHEAPEST_INSERTION", "SAVINGS", "GLOBAL_CHEAPEST_ARC",
                       "FIRST_UNBOUND_MIN_VALUE")
"""First-solution strategies :func:`ortools` tries in turn when one fails under a makespan."""

METHODS = ("auto", "exact", "ortools", "brute_force", "nearest_neighbour")


def _tol(bound: float) -> float:
    """Float tolerance of a makespan comparison [energy]."""
    return 1e-9 * max(1.0, abs(bound))


# ------------------------------------------------------------------------------ records
@dataclass(frozen=True, eq=False)
class RouteProblem:
    """An asymmetric routing problem over n visits and k >= 1 robots (costs in energy
    units, finite and >= 0).

    Attributes:
        C: Arc costs between visits, shape (n, n): end of visit i -> start of visit j
            (the diagonal is ignored).
        from_start: Robot r's start depot -> visit j, shape (k, n) (or (n,) for one robot).
        to_end: Visit i -> robot r's end depot, shape (k, n) (or (n,)).
        node_cost: Cost inside visit j, added once per visit, shape (n,); None = zeros.
        start_end: Cost of robot r when it visits nothing, shape (k,); None = zeros.

    A shared depot is the same rows repeated. Arrays are stored read-only as float64;
    problems compare by identity (``eq=False``: arrays have no single truth value).
    """

    C: np.ndarray
    from_start: np.ndarray
    to_end: np.ndarray
    node_cost: np.ndarray | None = None
    start_end: np.ndarray | None = None

    def __post_init__(self) -> None:
        def arr(name: str, value: Any) -> np.ndarray:
            try:
                a = np.array(value, dtype=float)
            except (TypeError, ValueError):
                raise InputError(f"RouteProblem: {name} is not an array of numbers") from None
            if not np.isfinite(a).all():
                raise InputError(f"RouteProblem: {name} has non-finite entries (NaN or inf)")
            if (a < 0).any():
                raise InputError(f"RouteProblem: {name} has negative entries (min "
                                 f"{a.min():g}); costs must be >= 0")
            return a

        C = arr("C", self.C)
        if C.ndim != 2 or C.shape[0] != C.shape[1]:
            raise InputError(f"RouteProblem: C must be square (n, n), got shape {C.shape}")
        n = C.shape[0]
        fs = arr("from_start", self.from_start)
        te = arr("to_end", self.to_end)
        if fs.ndim == 1:
            fs = fs.reshape(1, -1)
        if te.ndim == 1:
            te = te.reshape(1, -1)
        if fs.ndim != 2 or fs.shape[1] != n or fs.shape[0] < 1:
            raise InputError(f"RouteProblem: from_start must have shape (k, {n}) with k >= 1, "
                             f"got {fs.shape}")
        if te.shape != fs.shape:
            raise InputError(f"RouteProblem: to_end must have shape {fs.shape} like "
                             f"from_start, got {te.shape}")
        k = fs.shape[0]
        nc = np.zeros(n) if self.node_cost is None else arr("node_cost", self.node_cost)
        if nc.shape != (n,):
            raise InputError(f"RouteProblem: node_cost must have shape ({n},), got {nc.shape}")
        se = np.zeros(k) if self.start_end is None else arr("start_end", self.start_end)
        if se.shape != (k,):
            raise InputError(f"RouteProblem: start_end must have shape ({k},), got "
                             f"{se.shape}")
        C = C.copy()
        np.fill_diagonal(C, 0.0)
        for name, a in (("C", C), ("from_start", fs), ("to_end", te), ("node_cost", nc),
                        ("start_end", se)):
            a = np.ascontiguousarray(a)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def n(self) -> int:
        """Number of visits."""
        return int(self.C.shape[0])

    @property
    def k(self) -> int:
        """Number of robots."""
        return int(self.from_start.shape[0])

    @classmethod
    def single(cls, C: Any, from_start: Any, to_end: Any, node_cost: Any = None,
               start_end: float = 0.0) -> RouteProblem:
        """One robot: ``from_start`` and ``to_end`` of shape (n,)."""
        return cls(C, np.reshape(from_start, (1, -1)), np.reshape(to_end, (1, -1)), node_cost,
                   np.array([start_end], dtype=float))


@dataclass(frozen=True)
class Routes:
    """A solution: one visit order per robot, scored by :func:`route_cost`.

    Attributes:
        orders: Per robot the visit indices in visiting order (tuples; empty = idle).
        costs: Per robot the route cost [energy], recomputed in floats from the order.
        total: Sum of ``costs`` [energy]: the objective.
        makespan: The largest route cost [energy].
        method: ``"brute_force"``, ``"exact"``, ``"ortools"`` or ``"nearest_neighbour"``.
        proven_optimal: True for brute force and exact; False for OR-Tools (guided local
            search is a heuristic: it stops at the time limit without a proof) and for
            nearest neighbour.
        exact_total: The exact optimum of the same problem when it was computed for
            comparison (``ortools(..., check_exact=True)``), else None.
        gap: ``(total - exact_total) / exact_total`` (absolute when exact_total is 0), or
            None.
        seconds: Wall time of the solve [s].
        status: Solver status (OR-Tools' ``RoutingSearchStatus`` name), "" otherwise.
    """

    orders: tuple[tuple[int, ...], ...]
    costs: tuple[float, ...]
    total: float
    makespan: float
    method: str
    proven_optimal: bool
    exact_total: float | None = None
    gap: float | None = None
    seconds: float = 0.0
    status: str = ""


def _check_orders(problem: RouteProblem, orders: Sequence[Sequence[int]]) -> list[list[int]]:
    if len(orders) != problem.k:
        raise InputError(f"route_cost: {len(orders)} orders for {problem.k} robot(s)")
    out = [[int(j) for j in o] for o in orders]
    flat = sorted(j for o in out for j in o)
    if flat != list(range(problem.n)):
        raise InputError(f"route_cost: the orders must visit each of the {problem.n} visits "
                         f"exactly once (got {len(flat)} visits, {len(set(flat))} distinct)")
    return out


def route_cost(problem: RouteProblem, orders: Sequence[Sequence[int]]) -> np.ndarray:
    """Per robot route cost [energy] of the given visit orders, shape (k,), in float64.

    A robot's cost is ``from_start[r, o0] + sum C[o_i, o_i+1] + to_end[r, o_last] + sum
    node_cost[o]``, or ``start_end[r]`` when its order is empty.

    Raises:
        InputError: not k orders, or the orders do not visit every visit exactly once.
    """
    out = np.empty(problem.k)
    for r, o in enumerate(_check_orders(problem, orders)):
        if not o:
            out[r] = problem.start_end[r]
            continue
        a = np.asarray(o)
        out[r] = (problem.from_start[r, a[0]] + problem.C[a[:-1], a[1:]].sum()
                  + problem.to_end[r, a[-1]] + problem.node_cost[a].sum())
    return out


def _routes(problem: RouteProblem, orders: Sequence[Sequence[int]], method: str,
            proven: bool, t0: float, **extra: Any) -> Routes:
    costs = route_cost(problem, orders)
    return Routes(orders=tuple(tuple(int(j) for j in o) for o in orders),
                  costs=tuple(float(c) for c in costs), total=float(costs.sum()),
                  makespan=float(costs.max()), method=method, proven_optimal=proven,
                  seconds=time.perf_counter() - t0, **extra)


def _check_makespan(makespan: float | None) -> float | None:
    if makespan is None:
        return None
    if isinstance(makespan, bool) or not isinstance(makespan, (int, float, np.floating)) \
            or not math.isfinite(makespan) or makespan < 0:
        raise ConfigError(f"makespan must be a finite number >= 0 (energy), got {makespan!r}")
    return float(makespan)


def _infeasible(problem: RouteProblem, makespan: float, smallest: float | None,
                how: str) -> InfeasibleProblem:
    tail = (f"; the smallest achievable longest route is {smallest:.6g} ({how})"
            if smallest is not None else f" ({how})")
    return InfeasibleProblem("makespan", f"makespan {makespan:.6g}: no assignment of the "
                             f"{problem.n} visits to {problem.k} robot(s) keeps every route "
                             f"within it{tail}")


def _makespan_lower_bound(problem: RouteProblem) -> float:
    """A valid lower bound on the longest route [energy]: some robot makes visit j, paying
    its node cost, its cheapest way in (from the start or another visit) and out (to the
    end or another visit); the max over j (0 without visits)."""
    n = problem.n
    if n == 0:
        return 0.0
    C = problem.C + np.diag(np.full(n, np.inf))
    into = np.minimum(problem.from_start, C.min(axis=0)[None, :]) if n > 1 \
        else problem.from_start
    out = np.minimum(problem.to_end, C.min(axis=1)[None, :]) if n > 1 else problem.to_end
    return float((problem.node_cost[None, :] + into + out).min(axis=0).max())


# ------------------------------------------------------------------ subset combination
def _bits(n: int) -> np.ndarray:
    """Membership matrix of every subset mask: shape (2^n, n), uint8."""
    return ((np.arange(1 << n)[:, None] >> np.arange(n)) & 1).astype(np.uint8)


def _combine(best: list[np.ndarray], n: int,
             op: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> tuple[float, list[int]]:
    """Split the full set of n visits among k robots.

    ``best[r][S]`` is robot r's cost of covering subset mask S (inf = not allowed), shape
    (2^n,). Minimises ``op``-combined costs (``np.add``: the total; ``np.maximum``: the
    longest route) over all assignments; returns the value and the mask of each robot.
    Exact: a min-plus (or min-max) subset convolution, O(3^n) per robot beyond the second.
    """
    k = len(best)
    full = (1 << n) - 1
    if k == 1:
        return float(best[0][full]), [full]
    masks = np.arange(1 << n)
    sel = {c: ((np.arange(1 << c)[:, None] >> np.arange(c)) & 1).astype(np.int64)
           for c in range(n + 1)} if k > 2 else {}  # submask patterns per size
    g = best[0]
    choice: list[np.ndarray] = []
    for r in range(1, k - 1):  # robots 0..r share every subset S
        gn = np.empty(1 << n)
        ch = np.empty(1 << n, dtype=np.int64)
        for S in range(1 << n):
            bits = [b for b in range(n) if S >> b & 1]
            T = sel[len(bits)] @ (np.int64(1) << np.array(bits, dtype=np.int64)) \
                if bits else np.zeros(1, dtype=np.int64)
            v = op(g[S ^ T], best[r][T])
            a = int(np.argmin(v))
            gn[S], ch[S] = v[a], T[a]
        g = gn
        choice.append(ch)
    v = op(g[full ^ masks], best[k - 1][masks])  # the last robot takes T, the others the rest
    a = int(np.argmin(v))
    value = float(v[a])
    out = [0] * k
    out[k - 1] = a
    S = full ^ a
    for r in range(k - 2, 0, -1):
        T = int(choice[r - 1][S])
        out[r] = T
        S ^= T
    out[0] = S
    return value, out


# -------------------------------------------------------------------------- brute force
def brute_force(problem: RouteProblem, makespan: float | None = None) -> Routes:
    """The optimum by enumeration of every order of every subset and every assignment of
    visits to robots (for tests: n <= :data:`BRUTE_FORCE_MAX_NODES`).

    Minimises the total cost subject to every route cost <= ``makespan`` (when given).
    Independent of :func:`exact`: per robot and subset the cheapest of all orders
    (``itertools.permutations``), then the cheapest of all k^n assignments.

    Raises:
        ConfigError: n or k^n too large.
        InfeasibleProblem: no assignment meets ``makespan``.
    """
    t0 = time.perf_counter()
    bound = _check_makespan(makespan)
    n, k = problem.n, problem.k
    if n > BRUTE_FORCE_MAX_NODES or k**n > BRUTE_FORCE_MAX_ASSIGNMENTS:
        raise ConfigError(f"brute_force: n = {n} visits, k = {k} robot(s) is too large "
                          f"(n <= {BRUTE_FORCE_MAX_NODES}, k^n <= "
                          f"{BRUTE_FORCE_MAX_ASSIGNMENTS}); use exact() or ortools()")
    P, C, nc = problem, problem.C, problem.node_cost
    subsets = [(1 << n) - 1] if k == 1 else list(range(1 << n))
    cost = np.full((k, 1 << n), np.inf)
    order: dict[tuple[int, int], tuple[int, ...]] = {}
    for S in subsets:
        members = np.array([j for j in range(n) if S >> j & 1], dtype=np.int64)
        for r in range(k):
            if len(members) == 0:
                cost[r, S], order[r, S] = P.start_end[r], ()
                continue
            perms = members[np.array(list(itertools.permutations(range(len(members)))))]
            c = (P.from_start[r, perms[:, 0]] + C[perms[:, :-1], perms[:, 1:]].sum(axis=1)
                 + P.to_end[r, perms[:, -1]] + nc[members].sum())
            a = int(np.argmin(c))
            cost[r, S], order[r, S] = c[a], tuple(int(j) for j in perms[a])
    unbounded = cost.copy()
    if bound is not None:
        cost[cost > bound + _tol(bound)] = np.inf
    if k == 1:
        assign = np.zeros((1, n), dtype=np.int64)
    else:
        assign = np.array(list(itertools.product(range(k), repeat=n)), dtype=np.int64)
    weights = np.int64(1) << np.arange(n, dtype=np.int64)
    masks = np.stack([((assign == r) * weights).sum(axis=1) for r in range(k)])  # (k, k^n)
    total = sum(cost[r, masks[r]] for r in range(k))
    a = int(np.argmin(total))
    if not np.isfinite(total[a]):
        assert bound is not None
        longest = np.max([unbounded[r, masks[r]] for r in range(k)], axis=0)
        raise _infeasible(problem, bound, float(longest.min()), "brute force")
    orders = [order[r, int(masks[r, a])] for r in range(k)]
    return _routes(problem, orders, "brute_force", True, t0)


# -------------------------------------------------------------------------- Held-Karp
def exact_limit(k: int) -> int:
    """The largest n :func:`exact` accepts by default for k robots."""
    return EXACT_MAX_NODES if k <= 2 else EXACT_MAX_NODES_MANY


def exact_fits(n: int, k: int) -> bool:
    """Whether :func:`exact` accepts n visits and k robots by default (what ``"auto"``
    uses to choose it)."""
    return n <= exact_limit(k)


class _HeldKarp:
    """Held-Karp DP of one robot over every subset of the n visits (numpy, vectorised
    over the subsets of each size): ``dp[S, j]`` = cheapest start -> visits S -> ending at
    j in S (arcs only), shape (2^n, n); ``best[S]`` = cheapest route covering exactly S,
    start to end, node costs included, shape (2^n,)."""

    def __init__(self, C: np.ndarray, start: np.ndarray, end: np.ndarray,
                 node_cost_of: np.ndarray, idle: float, layers: list[list[np.ndarray]]):
        n = len(start)
        N = 1 << n
        dp = np.full((N, n), np.inf)
        par = np.full((N, n), -1, dtype=np.int8)
        one = np.int64(1) << np.arange(n, dtype=np.int64)
        dp[one, np.arange(n)] = start
        for size in range(2, n + 1):
            for j in range(n):
                Mj = layers[size][j]  # masks of this size containing j
                vals = dp[Mj ^ one[j]] + C[:, j]  # (m, n): from i in S - {j} (others inf)
                a = np.argmin(vals, axis=1)
                dp[Mj, j] = vals[np.arange(len(Mj)), a]
                par[Mj, j] = a
        dp += end  # in place (dp is not needed again): cheapest start -> S -> j -> end
        self.end_at = np.argmin(dp, axis=1) if n else np.zeros(N, dtype=np.int64)
        self.best = (dp[np.arange(N), self.end_at] if n else np.zeros(N)) + node_cost_of
        self.best[0] = idle
        self.par = par

    def order(self, S: int) -> tuple[int, ...]:
        """The cheapest order covering subset mask S."""
        if S == 0:
            return ()
        j = int(self.end_at[S])
        out = [j]
        while S & (S - 1):  # more than one member left
            i = int(self.par[S, j])
            S ^= 1 << j
            j = i
            out.append(j)
        return tuple(reversed(out))


def _held_karp_tables(problem: RouteProblem) -> list[_HeldKarp]:
    n = problem.n
    bits = _bits(n)
    size = bits.sum(axis=1)
    layers = [[np.flatnonzero((size == s) & (bits[:, j] == 1)) for j in range(n)]
              for s in range(n + 1)]
    node_cost_of = bits @ problem.node_cost
    tables: list[_HeldKarp] = []
    for r in range(problem.k):
        for q in range(r):  # a shared depot: the same rows, the same table
            if (np.array_equal(problem.from_start[q], problem.from_start[r])
                    and np.array_equal(problem.to_end[q], problem.to_end[r])
                    and problem.start_end[q] == problem.start_end[r]):
                tables.append(tables[q])
                break
        else:
            tables.append(_HeldKarp(problem.C, problem.from_start[r], problem.to_end[r],
                                    node_cost_of, float(problem.start_end[r]), layers))
    return tables


def exact(problem: RouteProblem, makespan: float | None = None, *,
          max_nodes: int | None = None) -> Routes:
    """The optimum by Held-Karp dynamic programming over subsets.

    One robot: ``dp[S, j]``, O(2^n n^2) time, O(2^n n) memory. Several robots: one table
    per distinct depot gives each robot's cheapest route for *every* subset; an exact
    subset convolution then splits the visits (O(2^n) for two robots, O(3^n) per further
    robot). Minimises the total subject to every route cost <= ``makespan`` (+1e-9
    relative) when given. Limits: n <= :data:`EXACT_MAX_NODES` for k <= 2 robots, n <=
    :data:`EXACT_MAX_NODES_MANY` for more (:func:`exact_fits`); ``max_nodes`` raises them
    up to :data:`EXACT_HARD_MAX_NODES` (k <= 2; memory about 16 x 2^n n bytes, plus 9 x
    2^n n per further distinct depot: 330 MB at n = 20; time about doubles per visit,
    1.2 s at n = 18 and 6 s at n = 20 for one robot) or :data:`EXACT_HARD_MAX_NODES_MANY`
    (k >= 3).

    Raises:
        ConfigError: the problem is beyond the limits (use ``method="ortools"``), or
            ``max_nodes`` is above the hard limit.
        InfeasibleProblem: no assignment meets ``makespan`` (the message gives the smallest
            achievable longest route).
    """
    t0 = time.perf_counter()
    bound = _check_makespan(makespan)
    n, k = problem.n, problem.k
    lim = exact_limit(k) if max_nodes is None else max_nodes
    hard = EXACT_HARD_MAX_NODES if k <= 2 else EXACT_HARD_MAX_NODES_MANY
    if isinstance(lim, bool) or not isinstance(lim, int) or not 0 <= lim <= hard:
        raise ConfigError(f"exact: max_nodes must be an integer in [0, {hard}] for {k} "
                          f"robot(s), got {max_nodes!r}")
    if n > lim:
        raise ConfigError(f"exact: {n} visits is beyond the exact solver's limit of {lim} for "
                          f"{k} robot(s) (time 2^n n^2); use method=\"ortools\"")
    tables = _held_karp_tables(problem)
    best = [t.best for t in tables]
    if bound is not None:
        best = [np.where(b > bound + _tol(bound), np.inf, b) for b in best]
    value, masks = _combine(best, n, np.add)
    if not math.isfinite(value):
        assert bound is not None
        smallest, _ = _combine([t.best for t in tables], n, np.maximum)
        raise _infeasible(problem, bound, smallest, "exact")
    orders = [tables[r].order(masks[r]) for r in range(k)]
    return _routes(problem, orders, "exact", True, t0)


def min_makespan(problem: RouteProblem) -> float:
    """The smallest achievable longest route [energy] (exact; same limits as
    :func:`exact`)."""
    if not exact_fits(problem.n, problem.k):
        raise ConfigError(f"min_makespan: {problem.n} visits is beyond the exact solver's "
                          f"limit of {exact_limit(problem.k)}")
    return _combine([t.best for t in _held_karp_tables(problem)], problem.n, np.maximum)[0]


# --------------------------------------------------------------------- nearest neighbour
def nearest_neighbour(problem: RouteProblem) -> Routes:
    """The baseline order: from the start, always the cheapest next visit by ``C``
    (``from_start`` for a robot's first visit; ties to the lowest index). Several robots
    take turns (round-robin, robot 0 first), each extending its own route by its cheapest
    unvisited visit, so the visits are split evenly (counts differ by at most one).
    Ignores ``to_end`` when choosing and any makespan; scored by :func:`route_cost`."""
    t0 = time.perf_counter()
    n, k = problem.n, problem.k
    left = np.ones(n, dtype=bool)
    orders: list[list[int]] = [[] for _ in range(k)]
    for step in range(n):
        r = step % k
        row = problem.C[orders[r][-1]] if orders[r] else problem.from_start[r]
        j = int(np.argmin(np.where(left, row, np.inf)))
        orders[r].append(j)
        left[j] = False
    return _routes(problem, orders, "nearest_neighbour", False, t0)


# ----------------------------------------------------------------------------- OR-Tools
def ortools(problem: RouteProblem, time_limit_s: float = 1.0, makespan: float | None = None,
            *, solution_limit: int | None = None, first_solution: str = "PATH_CHEAPEST_ARC",
            check_exact: bool = False) -> Routes:
    """A good route from OR-Tools' routing solver (``pywrapcp.RoutingModel``).

    One vehicle per robot with its own start and end node (visits 0..n-1, starts n..n+k-1,
    ends n+k..n+2k-1); one arc-cost matrix (``RegisterTransitMatrix``): visit i -> j costs
    ``C[i, j] + node_cost[j]``, start_r -> j ``from_start[r, j] + node_cost[j]``, i -> end_r
    ``to_end[r, i]``, start_r -> end_r ``start_end[r]`` (every vehicle is "used when
    empty", else OR-Tools would count an idle robot as 0, not ``start_end[r]``).

    **Integer scaling**: every arc is multiplied by ``ORTOOLS_SCALE / max arc`` (the largest
    arc is 10^8 units) and rounded to the nearest integer (error <= 5e-9 of the largest arc
    per arc); the returned costs are recomputed from the orders in floats
    (:func:`route_cost`). ``makespan`` is a cost dimension of capacity ``floor(makespan x
    scale)`` on arcs rounded *up*, so an accepted route is within the bound in floats too.

    Search: ``first_solution`` (an OR-Tools ``FirstSolutionStrategy`` name; under a
    makespan the others of :data:`MAKESPAN_STRATEGIES` are tried when it fails at once),
    then guided local search until ``time_limit_s`` [s] (GLS never stops earlier unless
    ``solution_limit`` solutions were found): the result is **not proven optimal**
    (``proven_optimal`` is False unless OR-Tools reports ``ROUTING_OPTIMAL``, which it does
    only for trivial problems) and depends on the machine's speed unless ``solution_limit``
    ends the search first (then it is deterministic). If no first solution is found in the
    time limit without a makespan, the search starts from the nearest-neighbour routes; and
    if those are cheaper than what the search returns (a very short limit), they are
    returned (within the makespan), so the result is never worse than
    :func:`nearest_neighbour`.

    Args:
        problem: The routing problem.
        time_limit_s: Wall-time limit of the search [s], > 0 (model building excluded).
        makespan: Upper bound on every route's cost [energy], or None.
        solution_limit: Stop after this many solutions (deterministic), or None.
        first_solution: OR-Tools first-solution strategy name.
        check_exact: Also solve exactly when :func:`exact_fits` and fill ``exact_total`` and
            ``gap``.

    Raises:
        ReachmapError: OR-Tools is not installed (``pip install "reachmap[field]"``), or
            no route within a feasible makespan was found in the time limit.
        ConfigError: a bad time limit, solution limit or strategy name.
        InfeasibleProblem: no route within ``makespan`` exists (exact, or a lower bound,
            says so) or none was found beyond exact's limits.
    """
    t0 = time.perf_counter()
    try:
        from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    except ImportError:
        raise ReachmapError(f"method=\"ortools\" needs OR-Tools: {INSTALL_HINT}") from None
    bound = _check_makespan(makespan)
    if isinstance(time_limit_s, bool) or not isinstance(time_limit_s, (int, float)) \
            or not math.isfinite(time_limit_s) or time_limit_s <= 0:
        raise ConfigError(f"ortools: time_limit_s must be a number > 0 [s], got "
                          f"{time_limit_s!r}")
    if solution_limit is not None and (not isinstance(solution_limit, int)
                                       or solution_limit < 1):
        raise ConfigError(f"ortools: solution_limit must be an integer >= 1, got "
                          f"{solution_limit!r}")
    strategies = routing_enums_pb2.FirstSolutionStrategy
    names = [v.name for v in strategies.DESCRIPTOR.enum_types[0].values
             if v.name not in ("UNSET",)]
    if first_solution not in names:
        raise ConfigError(f"ortools: first_solution {first_solution!r} is not one of "
                          f"{', '.join(names)}")
    n, k = problem.n, problem.k
    if bound is not None and _makespan_lower_bound(problem) > bound + _tol(bound):
        raise _infeasible(problem, bound, None, f"a route through one visit costs at least "
                          f"{_makespan_lower_bound(problem):.6g}")
    size = n + 2 * k
    A = np.zeros((size, size))
    A[:n, :n] = problem.C + problem.node_cost[None, :]
    np.fill_diagonal(A[:n, :n], 0.0)
    for r in range(k):
        A[n + r, :n] = problem.from_start[r] + problem.node_cost
        A[:n, n + k + r] = problem.to_end[r]
        A[n + r, n + k + r] = problem.start_end[r]
    top = float(A.max())
    scale = ORTOOLS_SCALE / top if top > 0 else 1.0
    cost_int = np.rint(A * scale).astype(np.int64).tolist()
    up_int = np.ceil(A * scale).astype(np.int64).tolist() if bound is not None else None

    def attempt(strategy: str, seconds: float) -> tuple[Any, Any, Any, Any, str]:
        manager = pywrapcp.RoutingIndexManager(size, k, list(range(n, n + k)),
                                               list(range(n + k, n + 2 * k)))
        routing = pywrapcp.RoutingModel(manager)
        routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(cost_int))
        for r in range(k):  # OR-Tools counts an empty route's start -> end arc as 0 otherwise
            routing.SetVehicleUsedWhenEmpty(True, r)
        if bound is not None:
            routing.AddDimension(routing.RegisterTransitMatrix(up_int), 0,
                                 int(math.floor(bound * scale)), True, "route_cost")
        params = pywrapcp.DefaultRoutingSearchParameters()
        params.first_solution_strategy = getattr(strategies, strategy)
        params.local_search_metaheuristic = \
            routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
        params.time_limit.FromMilliseconds(max(1, int(round(seconds * 1000))))
        if solution_limit is not None:
            params.solution_limit = solution_limit
        solution = routing.SolveWithParameters(params)
        status = routing_enums_pb2.RoutingSearchStatus.Value.Name(routing.status())
        return manager, routing, params, solution, status

    manager, routing, params, solution, status = attempt(first_solution, time_limit_s)
    if solution is None and bound is not None:
        # a first-solution heuristic cannot backtrack: under a tight makespan it may fail
        # at once (ROUTING_FAIL); try the other strategies in the time left
        for other in MAKESPAN_STRATEGIES:
            left = time_limit_s - (time.perf_counter() - t0)
            if other == first_solution or status != "ROUTING_FAIL" or left <= 0.001:
                continue
            manager, routing, params, solution, status = attempt(other, left)
            if solution is not None:
                status += f" ({other}: {first_solution} found no first solution)"
                break
    if solution is None and bound is None:
        # no first solution within the time limit (a stalled, shared machine): every order
        # is feasible without a makespan, so start from the nearest-neighbour routes
        nn = nearest_neighbour(problem)
        seed = routing.ReadAssignmentFromRoutes(
            [[manager.NodeToIndex(j) for j in o] for o in nn.orders], True)
        if seed is not None:
            solution = routing.SolveFromAssignmentWithParameters(seed, params) or seed
            status += "; seeded with the nearest-neighbour routes"
        else:  # OR-Tools cannot even read a route in the time left: the baseline itself
            return dataclasses.replace(
                nn, method="ortools", seconds=time.perf_counter() - t0,
                status=f"{status}; no route within {time_limit_s:g} s: the nearest-neighbour "
                       f"routes unchanged (raise time_limit_s)")
    if solution is None:
        assert bound is not None
        if exact_fits(n, k):
            smallest = min_makespan(problem)
            if smallest > bound + _tol(bound):
                raise _infeasible(problem, bound, smallest, "exact")
            raise ReachmapError(f"OR-Tools found no route within makespan {bound:.6g} in "
                                f"{time_limit_s:g} s (status {status}), but one exists (the "
                                f"smallest longest route is {smallest:.6g}, exact; arcs are "
                                f"rounded up against the bound, so a bound that close is "
                                f"too tight for it): raise time_limit_s or the bound, or use "
                                f"method=\"exact\"")
        raise InfeasibleProblem("makespan", f"makespan {bound:.6g}: OR-Tools found no route "
                                f"within it in {time_limit_s:g} s (status {status}): "
                                f"infeasible or too tight to find (a lower bound on the "
                                f"longest route is {_makespan_lower_bound(problem):.6g})")
    orders: list[list[int]] = []
    for r in range(k):
        idx = solution.Value(routing.NextVar(routing.Start(r)))
        o: list[int] = []
        while not routing.IsEnd(idx):
            o.append(manager.IndexToNode(idx))
            idx = solution.Value(routing.NextVar(idx))
        orders.append(o)
    nn = nearest_neighbour(problem)  # never return worse than the baseline (a short limit)
    if nn.total < float(route_cost(problem, orders).sum()) and (
            bound is None or nn.makespan <= bound):
        orders = [list(o) for o in nn.orders]
        status += "; the nearest-neighbour routes were cheaper and are returned"
    extra: dict[str, Any] = {"status": status}
    seconds = time.perf_counter() - t0
    if check_exact and exact_fits(n, k):
        ref = exact(problem, bound).total
        costs = route_cost(problem, orders)
        extra["exact_total"] = ref
        extra["gap"] = float((costs.sum() - ref) / ref if ref > 0 else costs.sum() - ref)
    out = _routes(problem, orders, "ortools", status == "ROUTING_OPTIMAL", t0, **extra)
    return dataclasses.replace(out, seconds=seconds)


# -------------------------------------------------------------------------------- solve
def solve(problem: RouteProblem, method: str = "auto", time_limit_s: float = 1.0,
          makespan: float | None = None) -> Routes:
    """Solve with ``method``: ``"auto"`` (exact when :func:`exact_fits`, else OR-Tools),
    ``"exact"``, ``"ortools"`` (``time_limit_s`` [s]), ``"brute_force"`` or
    ``"nearest_neighbour"`` (which ignores ``makespan``).

    Raises:
        ConfigError: an unknown method, or a problem beyond the method's limits.
        ReachmapError: ``"auto"`` beyond exact's limits without OR-Tools (``pip install
            "reachmap[field]"``).
        InfeasibleProblem: no route within ``makespan``.
    """
    if method not in METHODS:
        raise ConfigError(f"route method {method!r} is not one of {', '.join(METHODS)}")
    if method == "auto":
        if exact_fits(problem.n, problem.k):
            return exact(problem, makespan)
        try:
            import ortools as _  # noqa: F401
        except ImportError:
            lim = exact_limit(problem.k)
            raise ReachmapError(f"{problem.n} visits is beyond the exact solver's limit of "
                                f"{lim} and OR-Tools is not installed: {INSTALL_HINT}") \
                from None
        return ortools(problem, time_limit_s, makespan)
    if method == "exact":
        return exact(problem, makespan)
    if method == "ortools":
        return ortools(problem, time_limit_s, makespan)
    if method == "brute_force":
        return brute_force(problem, makespan)
    return nearest_neighbour(problem)
