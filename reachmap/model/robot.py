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

A config with mounts or ``body_height = "auto"`` is resolved first (:func:`resolve_robot`,
:mod:`reachmap.model.mounts`): the model is built from the *effective URDF* (the mounts
added) and holds the resolved config. Every movable joint must be on the chain from
``arm_mount`` to the tool or the camera, or locked (or ``unlisted_joints =
"lock_at_zero"``).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import coal
import numpy as np
import pinocchio as pin

from reachmap.config import RobotConfig
from reachmap.errors import ConfigError, FrameNotFound, RobotModelError
from reachmap.model import mounts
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
        config: the robot's parameters, resolved (numeric body height, frames that exist).
        urdf_text: the effective URDF (with the config's mounts added).
        model: reduced Pinocchio model (arm joints only), root = URDF root link.
        geom: collision GeometryModel with the collision pairs described above.
        chain: flat kinematic chain for the compiled kernels.
        tool, camera, mount: frames of the tool tip, camera optical frame, arm base.
        tool_axis: unit flame axis in the tool frame, (3,).
        tool_joints, camera_joints: names of the joints (root first) that move the tool
            frame and the camera frame; today both are the arm's, but a camera on another
            chain (a head) would have its own.
        target_height: height h [m] of the target plane above the ground the body stands
            on (0: targets on the ground). Every pose of the model is expressed in the
            target frame B: the body's ground frame raised by h, so that z = 0 is the
            target plane; the ground (the collision slab under the feet) is at z = -h.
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
    tool_joints: tuple[str, ...] = ()
    camera_joints: tuple[str, ...] = ()
    target_height: float = 0.0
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

    def q_stow(self) -> np.ndarray:
        """Where a map holds the joints off its chain [rad or m], (nq,): the TOML's
        ``[stow_joints]`` values, mid-range for the joints it does not list."""
        q = self.q_reference()
        for k, name in enumerate(self.chain.joint_names):
            if name in self.config.stow_joints:
                q[k] = self.config.stow_joints[name]
        return q

    def map_joints(self, which: str) -> tuple[str, ...]:
        """The joints map ``which`` solves over, in chain order: ``"manipulation"`` (R_m)
        the tool's chain, ``"observation"`` (R_o) the camera's (none for a camera fixed to
        the body). A model built without chains (``tool_joints`` empty): every joint."""
        if which not in ("manipulation", "observation"):
            raise ValueError(f"which must be 'manipulation' or 'observation', got {which!r}")
        names = self.tool_joints if which == "manipulation" else self.camera_joints
        if not self.tool_joints and not self.camera_joints:
            return self.chain.joint_names
        return tuple(n for n in self.chain.joint_names if n in set(names))

    def for_map(self, which: str) -> RobotModel:
        """The robot as map ``which`` (see :meth:`map_joints`) solves it: the joints off its
        chain held at :meth:`q_stow` (their limits collapsed to that value), so that its
        witnesses are whole configurations in which only its own chain moves. ``self`` when
        the map solves over every joint (a camera on the tool's chain)."""
        free = np.array([n in set(self.map_joints(which)) for n in self.chain.joint_names])
        if free.all():
            return self
        st = self.q_stow()
        lo = np.where(free, self.chain.lower, st)
        hi = np.where(free, self.chain.upper, st)
        return replace(self, chain=replace(self.chain, lower=lo, upper=hi))

    @property
    def base_height(self) -> float:
        """Height of the URDF root above the target plane [m]: ``body_height -
        target_height``."""
        return float(self.config.body_height) - self.target_height

    def T_B_root(self) -> pin.SE3:
        """Pose of the URDF root in B (the target frame: the body's ground frame raised by
        :attr:`target_height`)."""
        return pin.SE3(np.eye(3), np.array([0.0, 0.0, self.base_height]))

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
            self._spheres = arm_spheres(self.model, self.geom, self.base_height)
        return self._spheres

    @property
    def margin(self) -> float:
        """The task's ``min_clearance`` [m]: :meth:`collides` counts shapes closer than this
        as colliding (0: touching or penetrating only), see :meth:`pair_margins`."""
        return float(self.config.task.min_clearance)

    def pair_margins(self) -> np.ndarray:
        """The clearance each collision pair must keep [m], (npairs,): :attr:`margin`, except
        for pairs already closer than it at the reference configuration (links that cannot
        move apart, such as two wrist links a few millimetres apart): those keep the plain
        collision test (margin 0), as pairs that touch at the reference are not checked at
        all. :func:`reachmap.model.check.check_robot` lists them."""
        npairs = len(self.geom.collisionPairs)
        if self.margin <= 0.0:
            return np.zeros(npairs)
        d = pair_distances(self.model, self.geom, self.q_reference())
        return np.where(d >= self.margin, self.margin, 0.0)

    def tight_pairs(self) -> list[tuple[str, str, float]]:
        """Collision pairs closer than :attr:`margin` at the reference configuration (their
        names and distance [m]): the margin does not apply to them."""
        if self.margin <= 0.0:
            return []
        d = pair_distances(self.model, self.geom, self.q_reference())
        objs = self.geom.geometryObjects
        return [(objs[cp.first].name, objs[cp.second].name, float(dk))
                for cp, dk in zip(self.geom.collisionPairs, d, strict=True)
                if dk < self.margin]

    def collides(self, Q: np.ndarray) -> np.ndarray:
        """Whether each configuration is in collision (coal, through Pinocchio), or closer
        than :attr:`margin` to a collision (the task's ``min_clearance``).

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
                    or self._pool[2] is not self.geom or self._pool[4] != self.margin):
                self._pool = (nt, self.model, self.geom,
                              geometry_pool(self.model, self.geom, nt, self.pair_margins()),
                              self.margin)
            res = pin.computeCollisionsInParallel(nt, self._pool[3], np.asfortranarray(Q.T),
                                                  True)
            return np.asarray(res, dtype=bool).reshape(n)
        if (self._coll is None or self._coll[2] is not self.geom
                or self._coll[3] is not self.model or self._coll[4] != self.margin):
            self._coll = (self.model.createData(),
                          geometry_data(self.geom, self.pair_margins()), self.geom,
                          self.model, self.margin)
        data, gdata = self._coll[:2]
        for s in range(n):
            out[s] = pin.computeCollisions(self.model, data, self.geom, gdata, Q[s], True)
        return out

    def has_meshes(self) -> bool:
        """Whether the collision model has mesh (or convex-hull) geometry, whose distance
        queries cost up to a second each (primitives: tens of microseconds)."""
        prim = (coal.Box, coal.Cylinder, coal.Sphere, coal.Capsule, coal.Cone, coal.Ellipsoid)
        return any(not isinstance(o.geometry, prim) for o in self.geom.geometryObjects)

    def clearance(self, Q: np.ndarray) -> np.ndarray:
        """Least signed distance [m] over the collision pairs (negative: penetration) of
        each configuration, by coal's distance queries (GJK/EPA, exact on meshes too:
        up to a second per configuration there).

        Args:
            Q: configurations [rad], shape (n, nq).

        Returns:
            float, shape (n,) (inf without collision pairs).
        """
        Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=np.float64)
        if len(self.geom.collisionPairs) == 0:
            return np.full(len(Q), np.inf)
        data, gdata = self.model.createData(), pin.GeometryData(self.geom)
        return np.array([_distances(self.model, self.geom, data, gdata, q).min() for q in Q])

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


def robust_requests(gdata: pin.GeometryData, margin: float | np.ndarray = 0.0
                    ) -> pin.GeometryData:
    """Set every collision request of ``gdata`` (changed in place, and returned) so that
    coal's answer does not depend on earlier queries and does not miss penetrations, and
    (``margin`` > 0 [m], one value or one per collision pair: :meth:`RobotModel.pair_margins`)
    so that two shapes closer than ``margin`` count as colliding (coal's
    ``security_margin``).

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
        m = np.broadcast_to(np.asarray(margin, dtype=float), (len(gdata.collisionRequests),))
        for req, mk in zip(gdata.collisionRequests, m, strict=True):
            if mk > 0.0:
                req.security_margin = float(mk)
    return gdata


def geometry_data(geom: pin.GeometryModel, margin: float | np.ndarray = 0.0
                  ) -> pin.GeometryData:
    """GeometryData whose collision queries are independent of the previous one and compute
    contacts (:func:`robust_requests`: both settings made coal miss real collisions);
    ``margin`` [m]: shapes closer than this collide."""
    return robust_requests(pin.GeometryData(geom), margin)


def pair_distances(model: pin.Model, geom: pin.GeometryModel, q: np.ndarray) -> np.ndarray:
    """coal's distance [m] of every collision pair at configuration q (negative:
    penetration), (npairs,)."""
    return _distances(model, geom, model.createData(), pin.GeometryData(geom), q)


def _distances(model: pin.Model, geom: pin.GeometryModel, data: pin.Data,
               gdata: pin.GeometryData, q: np.ndarray) -> np.ndarray:
    """:func:`pair_distances` with the caller's Data and GeometryData (reused over many
    configurations)."""
    pin.computeDistances(model, data, geom, gdata, np.asarray(q, dtype=float))
    return np.array([r.min_distance for r in gdata.distanceResults], dtype=float)


def geometry_pool(model: pin.Model, geom: pin.GeometryModel, size: int,
                  margin: float | np.ndarray = 0.0) -> pin.GeometryPool:
    """A ``pin.GeometryPool`` of ``size`` model/geometry data copies for
    ``pin.computeCollisionsInParallel``, each with :func:`robust_requests` (``margin``)."""
    pool = pin.GeometryPool(model, geom, size)
    for k in range(pool.size()):
        robust_requests(pool.getGeometryData(k), margin)  # a reference: changed in place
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


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _load_full(urdf_text: str, package_dirs: list[str] | None) -> tuple[pin.Model,
                                                                          pin.GeometryModel]:
    try:
        full = pin.buildModelFromXML(urdf_text)
    except Exception as err:  # Pinocchio raises ValueError/RuntimeError with long text
        raise RobotModelError(f"the URDF does not parse: {_first_line(err)}") from err
    try:
        geom_full = pin.buildGeomFromUrdfString(full, urdf_text, pin.COLLISION,
                                                package_dirs=package_dirs or [])
    except Exception as err:
        raise RobotModelError(
            f"the URDF's collision geometry cannot be loaded: {_first_line(err)}") from err
    return full, geom_full


def _lock_value(q: np.ndarray, joint: pin.JointModel, val: float) -> None:
    """Write a locked joint's value [rad or m] into q (a continuous joint is (cos, sin))."""
    if joint.nq == 1:
        q[joint.idx_q] = val
    elif joint.nq == 2 and joint.nv == 1:
        q[joint.idx_q:joint.idx_q + 2] = (np.cos(val), np.sin(val))
    else:
        raise RobotModelError(f"joint {joint.shortname()} with {joint.nq} coordinates cannot "
                              "be locked at one value")


@dataclass
class ResolvedRobot:
    """A config resolved against its URDF (:func:`resolve_robot`)."""

    urdf_text: str  # the effective URDF (mounts added)
    config: RobotConfig  # resolved: numeric body_height, no mounts, every lock listed
    model: pin.Model  # reduced model (locked joints removed)
    geom: pin.GeometryModel  # its collision geometry (no ground slab)
    full: pin.Model  # the model with every joint
    tool_joints: tuple[str, ...]
    camera_joints: tuple[str, ...]
    contact: mounts.GroundContact | None  # lowest body points, when computed


def resolve_robot(urdf_text: str, config: RobotConfig, package_dirs: list[str] | None = None,
                  with_contact: bool = False) -> ResolvedRobot:
    """Resolve ``config`` against ``urdf_text``: add the mounts (the effective URDF), check
    that every movable joint is on the chain from ``arm_mount`` to the tool or the camera
    or locked (locking the others at 0 with ``unlisted_joints = "lock_at_zero"``), lock
    them, and compute ``body_height = "auto"`` (:func:`mounts.lowest_points`).

    Raises:
        RobotModelError: the URDF does not parse, a mount cannot be added, joints are
            neither on the chains nor locked, the auto height is impossible.
        FrameNotFound: a configured frame, mount parent or locked joint does not exist.
    """
    eff = mounts.rename_clashing_fixed_joints(mounts.apply_mounts(urdf_text, config))
    full, geom_full = _load_full(eff, package_dirs)
    names = list(full.names)
    for jn in config.locked_joints:
        if jn not in names:
            raise FrameNotFound(jn, names[1:], what="locked joint")
    for fr in (config.arm_mount, config.tool_frame, config.camera_frame):
        if not any(f.name == fr for f in full.frames):
            raise FrameNotFound(fr, [f.name for f in full.frames])
    locked = dict(config.locked_joints)
    extra = mounts.unlisted_joints(full, config)
    if extra and config.unlisted_joints != "lock_at_zero":
        raise mounts.unlisted_error(extra, config)
    locked.update(dict.fromkeys(extra, 0.0))
    lock_ids, q_ref = [], pin.neutral(full)
    for jn, val in locked.items():
        jid = names.index(jn)
        lock_ids.append(jid)
        _lock_value(q_ref, full.joints[jid], val)
    if lock_ids:
        try:
            model, geom = pin.buildReducedModel(full, geom_full, lock_ids, q_ref)
        except Exception as err:  # Pinocchio's ValueError/RuntimeError
            raise RobotModelError(
                f"Pinocchio cannot lock the joints of this URDF: {_first_line(err)}") from err
    else:
        model, geom = full, geom_full
    contact = None
    body_height = config.body_height
    if with_contact or config.auto_height:
        contact = mounts.lowest_points(model, geom)
        if config.auto_height:
            body_height = mounts.check_auto_height(contact)
    resolved = replace(config, body_height=body_height, tool=None, camera_mount=None,
                       unlisted_joints="error", locked_joints=locked)
    locked_set = set(locked)
    tool_j, cam_j = mounts.chain_joints(full, config)
    return ResolvedRobot(eff, resolved, model, geom, full,
                         tuple(j for j in tool_j if j not in locked_set),
                         tuple(j for j in cam_j if j not in locked_set), contact)


MAX_TARGET_HEIGHT = 2.0
"""Largest |target height| [m] a model accepts (raised beds, furrows, benches)."""


def build_robot(urdf_text: str, config: RobotConfig, package_dirs: list[str] | None = None,
                target_height: float = 0.0) -> RobotModel:
    """Build a :class:`RobotModel` from URDF text and parameters (resolved first by
    :func:`resolve_robot` when the config has mounts or an auto body height).

    ``target_height`` h [m]: the targets lie on the plane z = h above the ground the body
    stands on (see :attr:`RobotModel.target_height`): the model's frame B is raised by h,
    the ground slab stays under the feet. 0 (the default) builds the same model bit for
    bit as before target heights existed.

    Raises:
        RobotModelError: the URDF does not parse, has unsupported joints, or joints that
            are neither on the arm's chains nor locked.
        FrameNotFound: a configured frame or locked joint does not exist.
        ConfigError: ``target_height`` not finite or beyond :data:`MAX_TARGET_HEIGHT`.
    """
    h = float(target_height)
    if not math.isfinite(h) or abs(h) > MAX_TARGET_HEIGHT:
        raise ConfigError(f"target height must be a number in [-{MAX_TARGET_HEIGHT:g}, "
                          f"{MAX_TARGET_HEIGHT:g}] m, got {target_height!r}")
    res = resolve_robot(urdf_text, config, package_dirs)
    cfg, model, geom = res.config, res.model, res.geom
    body_height = float(cfg.body_height)
    base = body_height - h  # the root above the target plane (h = 0: exactly body_height)
    chain = extract_chain(model, base)
    tool = extract_frame(model, cfg.tool_frame)
    camera = extract_frame(model, cfg.camera_frame)
    mount = extract_frame(model, cfg.arm_mount)
    if tool.joint < 0:
        raise RobotModelError(f"tool_frame {tool.name!r} is not moved by any arm joint")
    # a camera frame fixed to the body (joint -1) is a body camera: R_o needs no joint
    _add_ground(geom, body_height)  # under the feet, whatever the target plane
    excluded = _setup_collision_pairs(model, geom)
    boxes = _body_boxes(model, geom, base)
    return RobotModel(config=cfg, urdf_text=res.urdf_text, model=model, geom=geom,
                      chain=chain, tool=tool, camera=camera, mount=mount,
                      tool_axis=np.asarray(cfg.tool_axis, dtype=float),
                      body_boxes=boxes, excluded_pairs=excluded,
                      tool_joints=res.tool_joints, camera_joints=res.camera_joints,
                      target_height=h)


GROUND = "ground"
_POOL_MIN = 64  # batches at least this large are checked by the thread pool


def _add_ground(geom: pin.GeometryModel, body_height: float) -> None:
    """A 20 m x 20 m slab under the ground the body stands on (``body_height`` [m] below the
    root), fixed to the body: nothing of the arm, the torch or the camera may go below the
    ground. (z = 0 of B when the target height is 0.)"""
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
