"""Energy model of paper IV-D (eqs. 9-10) on planar body poses.

A body pose is ``(x, y, yaw)`` in the world [m, m, rad]. For a planar yaw the body
quaternion is ``(cos(yaw/2), 0, 0, sin(yaw/2))``, so the quaternion term of the paper's
distance is ``|q_j . q_i| = |cos((yaw_j - yaw_i) / 2)|``.

* ``d(x_i, x_j) = ||X_j - X_i||^m + beta * (1 - |cos((yaw_j - yaw_i) / 2)|)`` with
  ``m = 1`` (``metric="euclidean"``, the default) or ``m = 2`` (``metric="squared"``, the
  paper's formula taken literally).
* ``c(x_i, x_j) = 1_move + gamma * d`` where ``1_move = 1`` when ``d > 0`` (eq. 9-10).

The rotation term ``g(theta) = 1 - cos(theta/2)`` of the geodesic yaw difference ``theta``
in [0, pi] is increasing and *convex* (about ``theta^2 / 8`` for small turns), so, like the
squared distance, it does **not** obey the triangle inequality: two half turns cost less
than one whole turn. The planners' lower bounds use ``g(t1) + g(t2) >= 2 g(theta_12 / 2)``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numba import njit

from reachmap.errors import ConfigError

METRICS = ("euclidean", "squared")


@dataclass(frozen=True)
class CostModel:
    """Parameters of the energy cost c (eq. 10).

    Attributes:
        gamma: Weight of the variable energy term [energy per unit of d], >= 0.
        beta: Weight of the rotation term in d [m^m-equivalent], >= 0.
        metric: ``"euclidean"`` (||dX||, default) or ``"squared"`` (||dX||^2, as printed).
    """

    gamma: float = 2.0
    beta: float = 0.0
    metric: str = "euclidean"

    def __post_init__(self) -> None:
        for k in ("gamma", "beta"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"cost: {k} must be a finite number, got {v!r}")
            if v < 0:
                raise ConfigError(f"cost: {k} = {v} must be >= 0")
        if self.metric not in METRICS:
            raise ConfigError(f"cost: metric {self.metric!r} is not one of {', '.join(METRICS)}")

    @property
    def power(self) -> int:
        """Exponent m of the translation term (1 or 2)."""
        return 1 if self.metric == "euclidean" else 2

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON dictionary (the ``cost_model`` key of the JSON contract)."""
        return asdict(self)

    def energy_unit(self) -> str:
        """The energy unit in words, as eq. (10) defines it: a body move's fixed start cost
        is 1; travel adds gamma per metre (per square metre with the squared metric)."""
        per = "metre" if self.power == 1 else "square metre"
        words = f"1 per body move + {self.gamma:g} per {per} of travel"
        if self.beta > 0:
            words += f" + {self.gamma * self.beta:g} x (1 - |cos(dyaw/2)|) per turn"
        return words

    def distance(self, xi: np.ndarray, xj: np.ndarray) -> np.ndarray:
        """d(x_i, x_j) for poses of shape (..., 3) (broadcast); returns shape (...)."""
        xi = np.asarray(xi, dtype=float)
        xj = np.asarray(xj, dtype=float)
        t = np.sqrt((xj[..., 0] - xi[..., 0]) ** 2 + (xj[..., 1] - xi[..., 1]) ** 2)
        if self.power == 2:
            t = t * t
        rot = 1.0 - np.abs(np.cos(0.5 * (xj[..., 2] - xi[..., 2])))
        return t + self.beta * rot

    def cost(self, xi: np.ndarray, xj: np.ndarray, *, forced_move: bool = False) -> np.ndarray:
        """c(x_i, x_j) = 1_move + gamma * d for poses of shape (..., 3); returns shape (...).

        ``forced_move`` counts the start cost even for d = 0 (used for the lower-branch
        repositioning, which is a body move by definition).
        """
        d = self.distance(xi, xj)
        move = np.ones_like(d) if forced_move else (d > 0).astype(float)
        return move + self.gamma * d


@njit(cache=True)
def _dist(x1: float, y1: float, a1: float, x2: float, y2: float, a2: float,
          power: int, beta: float) -> float:
    """Scalar d (see module docstring); ``power`` is 1 or 2."""
    dx = x2 - x1
    dy = y2 - y1
    t2 = dx * dx + dy * dy
    t = math.sqrt(t2) if power == 1 else t2
    return t + beta * (1.0 - abs(math.cos(0.5 * (a2 - a1))))


@njit(cache=True)
def _cost(x1: float, y1: float, a1: float, x2: float, y2: float, a2: float,
          power: int, beta: float, gamma: float, forced: bool) -> float:
    """Scalar c = 1_move + gamma d; ``forced`` counts the move cost even for d = 0."""
    d = _dist(x1, y1, a1, x2, y2, a2, power, beta)
    move = 1.0 if (forced or d > 0.0) else 0.0
    return move + gamma * d


def rotation_term(dyaw: np.ndarray | float) -> np.ndarray:
    """``1 - |cos(dyaw / 2)|`` [-], the quaternion term for a yaw change ``dyaw`` [rad]."""
    return 1.0 - np.abs(np.cos(0.5 * np.asarray(dyaw, dtype=float)))
