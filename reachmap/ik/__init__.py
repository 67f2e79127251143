"""Batch inverse kinematics, compiled with numba: one public function per problem, each
checking its inputs before it calls a private kernel, each returning a named record.

* :func:`solve_pointat_batch`: EPMC (tool tip in the distance band, pointing at the MPOI),
  :class:`PointAtResult`.
* :func:`solve_view_batch`: NSV (camera sees the whole TROI large enough, not hidden),
  :class:`ViewResult`.
* :func:`solve_pose_batch`: a full frame pose (the benchmark against Pinocchio),
  :class:`PoseResult`.
* ``*_clear_batch``: the same constraints with the arm's clearance from the body as one more
  margin.

:class:`IKResult` is the solver-agnostic form (``aux`` holds the two kind-specific fields
stacked); every named result has the same ``q``, ``ok``, ``quality`` and an ``aux`` property.
Bad inputs raise :class:`reachmap.errors.InputError`.
"""

from reachmap.ik._common import CHUNK
from reachmap.ik._pointat import solve_pointat_batch, solve_pointat_clear_batch
from reachmap.ik._pose import solve_pose_batch
from reachmap.ik._results import IKResult, PointAtResult, PoseResult, ViewResult
from reachmap.ik._roll import roll_variants, tool_roll_joints
from reachmap.ik._view import solve_view_batch, solve_view_clear_batch

__all__ = [
    "CHUNK",
    "IKResult",
    "PointAtResult",
    "PoseResult",
    "ViewResult",
    "roll_variants",
    "solve_pointat_batch",
    "solve_pointat_clear_batch",
    "solve_pose_batch",
    "solve_view_batch",
    "solve_view_clear_batch",
    "tool_roll_joints",
]
