"""Run-time reachability queries answered by IK, not by grid lookups.

:class:`EpmcVerifier` decides whether the tool can satisfy EPMC (eq. 5) at a world MPOI
from a given body pose: the MPOI is expressed in B and the compiled point-at IK of
:mod:`reachmap.ik._pointat` is run from the R_m witnesses of the nearest map cells plus fixed random
restarts; a solution counts only if it satisfies EPMC exactly at the MPOI, within joint
limits and (when the map was collision-checked) collision-free. The Table II study uses
it to verify success "with the arm's IK from the chosen body pose".
"""

from __future__ import annotations

import numpy as np

from reachmap.ik import solve_pointat_batch
from reachmap.maps import ReachMap, world_to_body
from reachmap.model.robot import RobotModel


class EpmcVerifier:
    """``verify(body_pose (3,), mpoi_world (2,)) -> bool`` by IK.

    Args:
        robot: the robot model.
        reach_map: optional maps whose R_m witnesses seed the IK (strongly recommended).
        restarts: fixed random start configurations tried in addition [-].
        seed: seed of those restarts.
        collision: reject solutions in collision (default: as the map, else True).
    """

    def __init__(self, robot: RobotModel, reach_map: ReachMap | None = None, restarts: int = 8,
                 seed: int = 0, collision: bool | None = None) -> None:
        self.robot = robot
        self.map = reach_map
        rng = np.random.default_rng(seed)
        self.restarts = rng.uniform(robot.chain.lower, robot.chain.upper,
                                    size=(restarts, robot.nq))
        if collision is None:
            collision = True if reach_map is None else bool(reach_map.collision_checked)
        self.collision = collision
        self.calls = 0

    def _seeds(self, p_b: np.ndarray) -> np.ndarray:
        seeds = [self.restarts]
        if self.map is not None:
            mm = self.map.manipulation
            h = mm.resolution
            i0 = int(np.floor((p_b[0] - mm.x[0]) / h + 0.5))
            j0 = int(np.floor((p_b[1] - mm.y[0]) / h + 0.5))
            near = []
            for di in (0, -1, 1, -2, 2):
                for dj in (0, -1, 1, -2, 2):
                    i, j = i0 + di, j0 + dj
                    if 0 <= i < len(mm.x) and 0 <= j < len(mm.y) and mm.feasible[i, j]:
                        near.append(mm.q[i, j])
            if near:
                seeds.insert(0, np.array(near[:12]))
        return np.concatenate(seeds, 0)

    def solve(self, body_pose, mpoi_world) -> tuple[bool, np.ndarray | None]:
        """(feasible, arm configuration [rad] (nq,) or None) for one body pose and MPOI."""
        self.calls += 1
        p_b = world_to_body(np.asarray(body_pose, float), np.asarray(mpoi_world, float)[:2])
        target = np.array([[p_b[0], p_b[1], 0.0]])
        seeds = self._seeds(p_b)[None]
        res = solve_pointat_batch(self.robot, target, seeds)
        ok = res.ok[0].copy()
        if self.collision and ok.any():
            idx = np.nonzero(ok)[0]
            col = self.robot.collides(res.q[0, idx])
            ok[idx[col]] = False
        if not ok.any():
            return False, None
        k = int(np.argmax(np.where(ok, res.quality[0], -np.inf)))
        return True, res.q[0, k].copy()

    def __call__(self, body_pose, mpoi_world) -> bool:
        return self.solve(body_pose, mpoi_world)[0]


def epmc_verifier(robot: RobotModel, reach_map: ReachMap | None = None, **kw) -> EpmcVerifier:
    """Convenience constructor of :class:`EpmcVerifier`."""
    return EpmcVerifier(robot, reach_map, **kw)


def robot_model_from_map(m: ReachMap) -> RobotModel:
    """The robot model a map was built from, rebuilt from its stored URDF and TOML texts at
    the map's target height."""
    from reachmap.model.registry import robot_from_texts

    return robot_from_texts(m.urdf_text, m.toml_text, where=f"map of {m.robot}",
                            target_height=float(m.target_height))


def view_checker(m: ReachMap):
    """``check(q, centre_in_B (2,), r) -> bool``: the single-TROI view test of a map's
    robot (NSV coverage and resolution, eq. 4, and the occlusion test the map was built
    with; Pinocchio FK of the robot rebuilt from the map's texts at its target height) for
    the close-up taken with map-order arm configuration q (nq,) [rad] of the disc of
    radius r [m] centred at ``centre_in_B`` [m]. The field planner checks each member of a
    shared view with it."""
    from reachmap.analysis.validate import _Checker

    ck = _Checker(m)

    def check(q: np.ndarray, centre_b: np.ndarray, r: float) -> bool:
        c = np.asarray(centre_b, dtype=float).reshape(2)
        return bool(ck.check_nsv(np.asarray(q, dtype=float), (float(c[0]), float(c[1])),
                                 float(r)).ok)

    return check
