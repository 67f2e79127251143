"""The robot model: Pinocchio kinematics and coal collision geometry of the arm on its body.

:class:`RobotModel` is built from the *text* of a URDF and a :class:`RobotConfig` (file
reading lives in :mod:`reachmap.model.registry`). Locked joints (legs of a legged body, a gripper)
are removed with ``pin.buildReducedModel``; every remaining joint is an arm joint.

Collision pairs: every arm-moving geometry against every geometry fixed to the body
(body, legs, arm base), and arm geometries against each other, excluding adjacent links
(parent/child joints) and pairs that already touch at the reference configuration
(mid-range of the limits) — the usual "never/adjacent" rule of SRDF generators. A ground
slab (z < 0 in B, fixed to the body) collides with every arm geometry, so no witness puts
the arm, torch or camera below the ground.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from reachmap.config import RobotConfig
from reachmap.errors import FrameNotFound, RobotModelError
from reachmap.model.clearance import ArmSpheres, arm_spheres
from reachmap.model.kinematics import Chain, Frame, extract_chain, extract_frame


@dataclass(frozen=True)
class BodyBoxes:
    """Boxes fixed to the body, used for the view-occlusion test (in B): the body's fixed
    collision boxes, and bounding boxes of its other fixed collision shapes."""

    names: tuple[str, ...]
    T: np.ndarray  # box frames in B, (nb, 4, 4)
    half: np.ndarray  # half extents [m], (nb, 3)


@dataclass
class RobotModel:
    """A robot ready for reachmap: reduced Pinocchio model, chain, frames, collisions.

    Attributes:
        config: the robot's parameters.
        model: reduced Pinocchio model (arm joints only), root = URDF root link.
        geom: collision GeometryModel with the collision pairs described above.
        chain: flat kinematic chain for the compiled kernels.
        tool, camera, mount: frames of the tool tip, camera optical frame, arm base.
        tool_axis: unit flame axis in the tool frame, (3,).
    """

    config: RobotConfig
    urdf_text: str = field(repr=False)
    model: pin.Model
    geom: pin.GeometryModel
    chain: Chain
    tool: Frame
    camera: Frame
    mount: Frame
    tool_axis: np.ndarray
    body_boxes: BodyBoxes
    excluded_pairs: list[tuple[str, str]] = field(default_factory=list)
    _coll: tuple | None = field(default=None, repr=False, compare=False)
    _spheres: ArmSpheres | None = field(default=None, repr=False, compare=False)
    _pool: tuple | None = field(default=None, repr=False, compare=False)

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.chain.joint_names

    def q_reference(self) -> np.ndarray:
        """Mid-range configuration [rad], (nq,)."""
        return 0.5 * (self.chain.lower + self.chain.upper)

    def T_B_root(self) -> pin.SE3:
        """Pose of the URDF root in the body ground frame B."""
        return pin.SE3(np.eye(3), np.array([0.0, 0.0, self.config.body_height]))

    def frame_pose(self, q: np.ndarray, frame: Frame | str) -> np.ndarray:
        """Pose in B of a frame computed with Pinocchio (reference path), (4, 4)."""
        name = frame.name if isinstance(frame, Frame) else frame
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, dtype=float))
        fid = _frame_id(self.model, name)
        return (self.T_B_root() * data.oMf[fid]).homogeneous

    def in_limits(self, q: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Whether configurations are within joint limits, (n,) bool for q (n, nq)."""
        q = np.atleast_2d(q)
        return np.all((q >= self.chain.lower - tol) & (q <= self.chain.upper + tol), axis=1)

    def spheres(self) -> ArmSpheres:
        """Spheres on the arm and the body's boxes, for the solver's clearance margin
        (:func:`reachmap.model.clearance.arm_spheres`; computed once)."""
        if self._spheres is None:
            self._spheres = arm_spheres(self.model, self.geom, self.config.body_height)
        return self._spheres

    def collides(self, Q: np.ndarray) -> np.ndarray:
        """Whether each configuration is in collision (coal, through Pinocchio).

        Batches of at least ``_POOL_MIN`` configurations go to
        ``pin.computeCollisionsInParallel`` over a ``pin.GeometryPool`` (one
        GeometryData per thread, numba's thread count); smaller ones to
        ``pin.computeCollisions`` configuration by configuration (tens of us each: 68 us
        near contact on a slow machine, contacts on). Every
        GeometryData has its requests set by :func:`robust_requests` (no GJK warm start,
        contacts on): with coal's defaults, real collisions were missed (1 in 30,000 with
        the warm start; deep torch-leg penetrations without contacts). Both paths give the
        same answers (a test compares them); the pool's is about twice as fast on two
        cores.

        Args:
            Q: configurations [rad], shape (n, nq).

        Returns:
            bool, shape (n,).
        """
        Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=np.float64)
        n = Q.shape[0]
        out = np.zeros(n, dtype=bool)
        if n == 0 or len(self.geom.collisionPairs) == 0:
            return out
        if n >= _POOL_MIN and _threads() > 1:
            nt = _threads()
            # the caches belong to this model and geometry (not to a dataclasses.replace copy)
            if (self._pool is None or self._pool[0] != nt or self._pool[1] is not self.model
                    or self._pool[2] is not self.geom):
                self._pool = (nt, self.model, self.geom,
                              geometry_pool(self.model, self.geom, nt))
            res = pin.computeCollisionsInParallel(nt, self._pool[3], np.asfortranarray(Q.T),
                                                  True)
            return np.asarray(res, dtype=bool).reshape(n)
        if self._coll is None or self._coll[2] is not self.geom or self._coll[3] is not self.model:
            self._coll = (self.model.createData(), geometry_data(self.geom), self.geom,
                          self.model)
        data, gdata = self._coll[:2]
        for s in range(n):
            out[s] = pin.computeCollisions(self.model, data, self.geom, gdata, Q[s], True)
        return out

    def colliding_pairs(self, q: np.ndarray) -> list[tuple[str, str]]:
        """Names of the geometry pairs in collision at q (for diagnostics)."""
        data = self.model.createData()
        gdata = geometry_data(self.geom)
        pin.computeCollisions(self.model, data, self.geom, gdata, np.asarray(q, float), False)
        out = []
        for k, cp in enumerate(self.geom.collisionPairs):
            if gdata.collisionResults[k].isCollision():
                out.append((self.geom.geometryObjects[cp.first].name,
                            self.geom.geometryObjects[cp.second].name))
        return out


def robust_requests(gdata: pin.GeometryData) -> pin.GeometryData:
    """Set every collision request of ``gdata`` (changed in place, and returned) so that
    coal's answer does not depend on earlier queries and does not miss penetrations.

    Two coal 3.0 behaviours (through pin 4.1) made it report real collisions as free:

    * the GJK warm start (``enable_cached_gjk_guess``, on in a ``GeometryData``): the
      guess cached from the previous configuration missed about 1 in 30,000 collisions;
    * ``enable_contact = False`` (Pinocchio's default): the GJK-only answer missed deep
      penetrations of the torch cylinder into a leg box (12 of the 17,598 R_m witnesses of
      the 2026-12-14 default map, up to 4.7 cm deep, confirmed by signed distances and by
      points of the cylinder sampled inside the box). With contacts on (EPA after GJK) all
      of them are found (68 against 59 us per configuration near contact here).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        for req in gdata.collisionRequests:
            req.gjk_initial_guess = coal.GJKInitialGuess.DefaultGuess
            req.enable_cached_gjk_guess = False
            req.enable_contact = True
    return gdata


def geometry_data(geom: pin.GeometryModel) -> pin.GeometryData:
    """GeometryData whose collision queries are independent of the previous one and compute
    contacts (:func:`robust_requests`: both settings made coal miss real collisions)."""
    return robust_requests(pin.GeometryData(geom))


def geometry_pool(model: pin.Model, geom: pin.GeometryModel, size: int) -> pin.GeometryPool:
    """A ``pin.GeometryPool`` of ``size`` model/geometry data copies for
    ``pin.computeCollisionsInParallel``, each with :func:`robust_requests`."""
    pool = pin.GeometryPool(model, geom, size)
    for k in range(pool.size()):
        robust_requests(pool.getGeometryData(k))  # a reference: changed in place
    return pool


def _threads() -> int:
    """Threads for the pooled collision checks: numba's (the build's thread budget)."""
    import numba

    return int(numba.get_num_threads())


def _frame_id(model: pin.Model, name: str) -> int:
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if not ids:
        raise FrameNotFound(name, [f.name for f in model.frames])
    return ids[-1]


def build_robot(urdf_text: str, config: RobotConfig, package_dirs: list[str] | None = None,
                ) -> RobotModel:
    """Build a :class:`RobotModel` from URDF text and parameters.

    Raises:
        RobotModelError: the URDF does not parse or has unsupported joints.
        FrameNotFound: a configured frame or locked joint does not exist.
    """
    try:
        full = pin.buildModelFromXML(urdf_text)
    except Exception as err:  # Pinocchio raises ValueError/RuntimeError with long text
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise RobotModelError(f"the URDF does not parse: {first}") from err
    try:
        geom_full = pin.buildGeomFromUrdfString(full, urdf_text, pin.COLLISION,
                                                package_dirs=package_dirs or [])
    except Exception as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise RobotModelError(f"the URDF's collision geometry cannot be loaded: {first}") from err

    names = list(full.names)
    lock_ids, q_ref = [], pin.neutral(full)
    for jn, val in config.locked_joints.items():
        if jn not in names:
            raise FrameNotFound(jn, names[1:], what="locked joint")
        jid = names.index(jn)
        lock_ids.append(jid)
        q_ref[full.joints[jid].idx_q] = val
    if lock_ids:
        model, geom = pin.buildReducedModel(full, geom_full, lock_ids, q_ref)
    else:
        model, geom = full, geom_full
    chain = extract_chain(model, config.body_height)
    tool = extract_frame(model, config.tool_frame)
    camera = extract_frame(model, config.camera_frame)
    mount = extract_frame(model, config.arm_mount)
    for fr, what in ((tool, "tool_frame"), (camera, "camera_frame")):
        if fr.joint < 0:
            raise RobotModelError(f"{what} {fr.name!r} is not moved by any arm joint")
    _add_ground(geom, config.body_height)
    excluded = _setup_collision_pairs(model, geom)
    boxes = _body_boxes(model, geom, config.body_height)
    return RobotModel(config=config, urdf_text=urdf_text, model=model, geom=geom, chain=chain,
                      tool=tool, camera=camera, mount=mount,
                      tool_axis=np.asarray(config.tool_axis, dtype=float),
                      body_boxes=boxes, excluded_pairs=excluded)


GROUND = "ground"
_POOL_MIN = 64  # batches at least this large are checked by the thread pool


def _add_ground(geom: pin.GeometryModel, body_height: float) -> None:
    """A 20 m x 20 m slab under z = 0 of B, fixed to the body: nothing of the arm, the torch
    or the camera may go below the ground."""
    box = coal.Box(20.0, 20.0, 0.2)
    placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, -body_height - 0.1]))
    obj = pin.GeometryObject(GROUND, 0, 0, placement, box)
    geom.addGeometryObject(obj)


def _adjacent(model: pin.Model, a: int, b: int) -> bool:
    """Joints a and b are the same or parent/child (0 = the fixed body)."""
    return a == b or model.parents[a] == b or model.parents[b] == a


def _setup_collision_pairs(model: pin.Model, geom: pin.GeometryModel) -> list[tuple[str, str]]:
    objs = geom.geometryObjects
    geom.removeAllCollisionPairs()
    cand = []
    for i in range(len(objs)):
        for j in range(i + 1, len(objs)):
            a, b = objs[i].parentJoint, objs[j].parentJoint
            if a == 0 and b == 0:
                continue  # body against body: never moves
            if _adjacent(model, a, b):
                continue
            cand.append((i, j))
    for i, j in cand:
        geom.addCollisionPair(pin.CollisionPair(i, j))
    # drop pairs already in contact at the reference configuration
    q_ref = 0.5 * (model.lowerPositionLimit + model.upperPositionLimit)
    data, gdata = model.createData(), geometry_data(geom)
    pin.computeCollisions(model, data, geom, gdata, q_ref, False)
    excluded = []
    keep = []
    for k, cp in enumerate(geom.collisionPairs):
        if gdata.collisionResults[k].isCollision():
            excluded.append((objs[cp.first].name, objs[cp.second].name))
        else:
            keep.append((cp.first, cp.second))
    geom.removeAllCollisionPairs()
    for i, j in keep:
        geom.addCollisionPair(pin.CollisionPair(i, j))
    return excluded


def bounding_box(shape: coal.CollisionGeometry) -> tuple[np.ndarray, np.ndarray]:
    """A box that contains a coal shape, in the shape's frame: centre (3,) and half
    extents (3,) [m]. A box is itself; any other shape (cylinder, sphere, capsule, mesh)
    gets coal's local axis-aligned bounding box, so an occlusion test against it is
    conservative (it may call a view hidden that only grazes the box, never the reverse).
    """
    if isinstance(shape, coal.Box):
        return np.zeros(3), np.asarray(shape.halfSide, dtype=float)
    shape.computeLocalAABB()
    lo = np.asarray(shape.aabb_local.min_, dtype=float)
    hi = np.asarray(shape.aabb_local.max_, dtype=float)
    return (lo + hi) / 2, (hi - lo) / 2


def _body_boxes(model: pin.Model, geom: pin.GeometryModel, body_height: float) -> BodyBoxes:
    """Every collision shape fixed to the body (not the ground slab) as a box in B: boxes
    as they are, other shapes by their bounding boxes (:func:`bounding_box`)."""
    names, Ts, halves = [], [], []
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    T_B_root = pin.SE3(np.eye(3), np.array([0.0, 0.0, body_height]))
    for o in geom.geometryObjects:
        if o.parentJoint != 0 or o.name == GROUND:
            continue
        centre, half = bounding_box(o.geometry)
        T = (T_B_root * data.oMi[0] * o.placement).homogeneous
        T[:3, 3] += T[:3, :3] @ centre
        names.append(o.name)
        Ts.append(T)
        halves.append(half)
    if not names:
        return BodyBoxes((), np.zeros((0, 4, 4)), np.zeros((0, 3)))
    return BodyBoxes(tuple(names), np.array(Ts), np.array(halves))
