"""Planning a field of many TROIs (issue 23): the field as input and the visiting order.

* :mod:`reachmap.field._input`: :class:`Troi`, :class:`Field`, :func:`read_field` (CSV or
  JSON), :func:`check_radii`, :func:`parse_pose`.
* :mod:`reachmap.field._route`: the generic routing core: :class:`RouteProblem`,
  :class:`Routes`, :func:`route_cost`, :func:`brute_force`, :func:`exact`,
  :func:`ortools`, :func:`nearest_neighbour`, :func:`solve`.

Importing this package imports numpy only (OR-Tools is imported inside :func:`ortools`).
"""

from reachmap.field._input import (
    MAX_FILE_BYTES,
    MAX_TROIS,
    Field,
    Troi,
    check_radii,
    parse_pose,
    read_field,
)
from reachmap.field._route import (
    BRUTE_FORCE_MAX_NODES,
    EXACT_HARD_MAX_NODES,
    EXACT_HARD_MAX_NODES_MANY,
    EXACT_MAX_NODES,
    EXACT_MAX_NODES_MANY,
    INSTALL_HINT,
    MAKESPAN_STRATEGIES,
    ORTOOLS_SCALE,
    RouteProblem,
    Routes,
    brute_force,
    exact,
    exact_fits,
    exact_limit,
    min_makespan,
    nearest_neighbour,
    ortools,
    route_cost,
    solve,
)

__all__ = [
    "BRUTE_FORCE_MAX_NODES",
    "EXACT_HARD_MAX_NODES",
    "EXACT_HARD_MAX_NODES_MANY",
    "EXACT_MAX_NODES",
    "EXACT_MAX_NODES_MANY",
    "INSTALL_HINT",
    "MAKESPAN_STRATEGIES",
    "MAX_FILE_BYTES",
    "MAX_TROIS",
    "ORTOOLS_SCALE",
    "Field",
    "RouteProblem",
    "Routes",
    "Troi",
    "brute_force",
    "check_radii",
    "exact",
    "exact_fits",
    "exact_limit",
    "min_makespan",
    "nearest_neighbour",
    "ortools",
    "parse_pose",
    "read_field",
    "route_cost",
    "solve",
]
