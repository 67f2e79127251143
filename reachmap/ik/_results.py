"""The result records of the batch solvers: one per constraint kind, each field named.

Every solver takes n targets with s seeds each and returns one result per seed: shapes
are (n, s) for scores and flags, (n, s, nq) for configurations. A seed that was empty (a
row of NaN) gives NaN in every float field and ``ok = False``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["IKResult", "PointAtResult", "PoseResult", "ViewResult"]


@dataclass(frozen=True)
class IKResult:
    """Per-seed results of a batch solve in the solver-agnostic form (n targets, s seeds,
    nq joints), as the map builder concatenates them.

    Prefer the named results (:class:`PointAtResult`, :class:`ViewResult`,
    :class:`PoseResult`); each has the same ``q``, ``ok``, ``quality`` and an ``aux`` that
    stacks its two kind-specific fields.
    """

    q: np.ndarray  # solutions [rad], (n, s, nq); NaN where the seed was empty
    ok: np.ndarray  # the solution satisfies the constraint within limits, (n, s) bool
    quality: np.ndarray  # robustness score (larger is better), (n, s); -inf where not ok
    aux: np.ndarray  # kind-specific: pointat (n,s,2) distance [m], angle [rad];
    #                  view (n,s,2) coverage margin [m], area ratio; pose (n,s,2) pos, rot err


class PointAtResult(NamedTuple):
    """Results of the EPMC solvers (:func:`~reachmap.ik.solve_pointat_batch`,
    :func:`~reachmap.ik.solve_pointat_clear_batch`).

    ``ok`` is judged on EPMC itself: ``eps_min <= distance <= eps_max`` and
    ``angle <= pointing tolerance``, joints within their limits.
    """

    q: np.ndarray
    """Solutions [rad], (n, s, nq); NaN where the seed was empty."""
    ok: np.ndarray
    """EPMC holds at ``q``, (n, s) bool."""
    quality: np.ndarray
    """min(joint-limit margin, band margin, pointing margin), each at most 1, (n, s);
    -inf where not ok."""
    distance: np.ndarray
    """Distance from the tool tip to the MPOI [m], (n, s)."""
    angle: np.ndarray
    """Angle between the tool axis and the direction tip -> MPOI [rad], (n, s)."""

    @property
    def aux(self) -> np.ndarray:
        """(distance [m], angle [rad]) stacked, (n, s, 2): the form of :class:`IKResult`."""
        return np.stack([self.distance, self.angle], axis=-1)


class ViewResult(NamedTuple):
    """Results of the NSV solvers (:func:`~reachmap.ik.solve_view_batch`,
    :func:`~reachmap.ik.solve_view_clear_batch`).

    ``ok`` is judged on NSV itself: ``coverage_margin >= 0``, ``area_ratio >= delta`` and
    the body does not hide the view (occlusion test), joints within their limits.
    """

    q: np.ndarray
    """Solutions [rad], (n, s, nq); NaN where the seed was empty (or skipped because an
    earlier seed of the target was already good enough)."""
    ok: np.ndarray
    """NSV holds at ``q`` and the view is not hidden, (n, s) bool."""
    quality: np.ndarray
    """min(coverage_margin / r, (area_ratio - delta) / delta, joint-limit margin), (n, s);
    -inf where not ok."""
    coverage_margin: np.ndarray
    """Signed distance of the TROI disc inside the image's ground footprint [m], (n, s)
    (negative: part of the disc is outside the image)."""
    area_ratio: np.ndarray
    """Image area of the disc / image area, (n, s); inf when the disc straddles the
    camera's principal plane."""

    @property
    def aux(self) -> np.ndarray:
        """(coverage margin [m], area ratio) stacked, (n, s, 2): the form of
        :class:`IKResult`."""
        return np.stack([self.coverage_margin, self.area_ratio], axis=-1)


class PoseResult(NamedTuple):
    """Results of the full-pose solver (:func:`~reachmap.ik.solve_pose_batch`)."""

    q: np.ndarray
    """Solutions [rad], (n, s, nq); NaN where the seed was empty."""
    ok: np.ndarray
    """Both errors below the tolerance, (n, s) bool."""
    quality: np.ndarray
    """Joint-limit margin (min over joints of the distance to the nearer limit / half
    range), (n, s); -inf where not ok."""
    position_error: np.ndarray
    """Distance of the frame from its target position [m], (n, s)."""
    rotation_error: np.ndarray
    """Norm of the orientation error 0.5 sum_i R_i x Rt_i [rad, small-angle], (n, s)."""

    @property
    def aux(self) -> np.ndarray:
        """(position error [m], rotation error) stacked, (n, s, 2): the form of
        :class:`IKResult`."""
        return np.stack([self.position_error, self.rotation_error], axis=-1)
