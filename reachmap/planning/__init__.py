"""CAPM planning on inverse-reachability maps or analytic rings (paper IV-D, IV-E, V-A).

Typical use (load the maps once, then plan, re-plan and query p at run time)::

    from reachmap.planning import CapmPlanner, MapRegions
    planner = CapmPlanner(MapRegions(reach_map))        # or CapmPlanner.from_map_file(path)
    plan = planner.plan(start=(0, 0, 0), troi=(1.5, 0.2, 0.25), end=(3, 0, 0))
    p = planner.probability(plan.k1, (1.5, 0.2, 0.25))  # reference evaluator of eq. (12)
    run = planner.replan(plan, observed_mpoi=(1.55, 0.1))

Importing this package sets ``OMP_WAIT_POLICY=PASSIVE`` unless the variable is already set:
with numba's OpenMP threading layer, spinning worker threads otherwise turn every short
parallel kernel launch into milliseconds on a busy 2-core machine.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from .energy import CostModel  # noqa: E402
from .expectation import (  # noqa: E402
    MPOIModel,
    map_probability_grid,
    probability_reference,
    ring_probability_exact,
)
from .planners import (  # noqa: E402
    CapmPlanner,
    DecoupledPlanner,
    DeterministicPlanner,
    Execution,
    Plan,
    SearchConfig,
    Verifier,
    make_planner,
)
from .regions import (  # noqa: E402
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
    "map_probability_grid",
    "probability_reference",
    "ring_probability_exact",
]
