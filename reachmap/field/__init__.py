"""Planning a field of many TROIs (issue 23): the field as input and the visiting order.

* :mod:`reachmap.field._input`: :class:`Troi`, :class:`Field`, :func:`read_field` (CSV or
  JSON), :func:`check_radii`, :func:`parse_pose`.
* :mod:`reachmap.field._route`: the generic routing core: :class:`RouteProblem`,
  :class:`Routes`, :func:`route_cost`, :func:`brute_force`, :func:`exact`,
  :func:`ortools`, :func:`nearest_neighbour`, :func:`solve`.
* :mod:`reachmap.field._planner`: :class:`FieldPlanner` (groups, shared views and
  stances, visiting order, several robots, online re-planning), :class:`FieldPlan`,
  :class:`FieldRun`, :func:`enclosing_disc`.
* :mod:`reachmap.field._synthetic`: :func:`uniform_field`, :func:`thomas_field`.
* :mod:`reachmap.field._study`: :func:`run_field_study` (the field study of docs/field.md).

Importing this package imports numpy only: the planner's names (which import the CAPM
planners, numba and scipy) load on first use, and OR-Tools is imported inside
:func:`ortools`.
"""

from typing import Any

from reachmap.field._input import (
    MAX_FILE_BYTES,
    MAX_TROIS,
    Field,
    Troi,
    check_radii,
    parse_numbers,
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
from reachmap.field._synthetic import MAX_PARENTS, MAX_REDRAWS, thomas_field, uniform_field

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
    "FieldConfig",
    "FieldPlan",
    "FieldPlanner",
    "FieldRun",
    "FieldStudyConfig",
    "FieldStudyResult",
    "Group",
    "MAX_PARENTS",
    "MAX_REDRAWS",
    "Visit",
    "enclosing_disc",
    "thomas_field",
    "uniform_field",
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
    "parse_numbers",
    "parse_pose",
    "read_field",
    "route_cost",
    "run_field_study",
    "solve",
]

_LAZY = {name: "reachmap.field._planner" for name in
         ("FieldConfig", "FieldPlan", "FieldPlanner", "FieldRun", "Group", "Visit",
          "enclosing_disc")}
_LAZY.update({name: "reachmap.field._study" for name in
              ("FieldStudyConfig", "FieldStudyResult", "run_field_study")})


def __getattr__(name: str) -> Any:
    """The planner's and the study's names, imported on first use (PEP 562)."""
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'reachmap.field' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(mod), name)
    globals()[name] = value
    return value

