"""CAPM planning on inverse-reachability maps or analytic rings (paper IV-D, IV-E, V-A).

Typical use (load the maps once, then plan, re-plan and query p at run time)::

    from reachmap.planning import CapmPlanner, MapRegions
    planner = CapmPlanner(MapRegions(reach_map))        # or CapmPlanner.from_map_file(path)
    plan = planner.plan(start=(0, 0, 0), troi=(1.5, 0.2, 0.25), end=(3, 0, 0))
    p = planner.probability(plan.k1, (1.5, 0.2, 0.25))  # reference evaluator of eq. (12)
    run = planner.replan(plan, observed_mpoi=(1.55, 0.1))

The planners take one :class:`~reachmap.maps.ReachMap`: the maps of one target height. A
map file built at several heights (``reachmap build --target-heights``) holds one layer per
height; pick the one of the TROIs' height h [m] (within ``reachmap.maps.HEIGHT_TOL``,
else an ``InputError`` naming the layers, never a nearest layer)::

    reach_map = load_map(path, height=h)        # reachmap.io: reads that layer only
    reach_map = load_stack(path).layer(h)       # or every layer, then one

TROIs in a row at different heights: :func:`plan_layers` plans TROI i with planner i (one
planner per layer).
"""

from __future__ import annotations

from reachmap.planning.energy import CostModel
from reachmap.planning.expectation import (
    MPOIModel,
    map_probability_grid,
    probability_reference,
    ring_probability_exact,
)
from reachmap.planning.planners import (
    CapmPlanner,
    DecoupledPlanner,
    DeterministicPlanner,
    Execution,
    Plan,
    SearchConfig,
    Verifier,
    make_planner,
    plan_layers,
)
from reachmap.planning.regions import (
    MapRegions,
    Regions,
    RingRegions,
    candidates_rm,
    candidates_ro,
    in_rm,
    in_ro,
)

__all__ = [
    "CapmPlanner",
    "CostModel",
    "DecoupledPlanner",
    "DeterministicPlanner",
    "Execution",
    "MPOIModel",
    "MapRegions",
    "Plan",
    "Regions",
    "RingRegions",
    "SearchConfig",
    "Verifier",
    "candidates_rm",
    "candidates_ro",
    "in_rm",
    "in_ro",
    "make_planner",
    "plan_layers",
    "map_probability_grid",
    "probability_reference",
    "ring_probability_exact",
]
