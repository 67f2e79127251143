"""Clearance of the arm from the fixed body: spheres on the arm against boxes of the body.

The NSV solver filters collisions (coal, through Pinocchio) after it solves; near the
body the views it finds often collide (a torch or camera grazing the body) where a
collision-free view lies a few millimetres away. :func:`_arm_clearance` gives the
max-min refinements of :mod:`reachmap.ik._maxmin` a margin to climb: the least signed distance
[m] from a set of spheres carried by the arm's joints to the boxes fixed to the body
(body, legs, ground slab), minus the sphere radius, with its gradient.

The spheres cover the arm's collision primitives (:func:`arm_spheres`): a cylinder by
spheres on its axis, a box by spheres on its longest axis, each large enough that the
union contains the primitive, so a positive clearance means those primitives miss those
boxes. It only steers: every witness is still checked by coal. Shapes other than boxes
and cylinders (meshes) get no spheres; pairs between arm links are not covered.

Frames: sphere centres in their joint's frame (the joint frames of
:func:`~reachmap.model.kinematics._fk`), boxes in B.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import coal
import numba as nb
import numpy as np
import pinocchio as pin

from reachmap._arraycopy import copy_into


@dataclass(frozen=True)
class ArmSpheres:
    """Spheres on the arm and the fixed boxes they are kept clear of.

    Attributes:
        joint: chain index of each sphere's joint, (ns,) int64.
        centre: sphere centres in their joint's frame [m], (ns, 3).
        radius: sphere radii [m], (ns,).
        mask: mask[s, b]: sphere s is kept clear of box b (a collision pair), (ns, nb) bool.
        names: name of the geometry of each sphere, (ns,).
        group: sphere index range of each geometry, spheres group[g]:group[g + 1], (ng + 1,)
            int64.
        group_centre, group_radius: a sphere around each geometry's spheres, in its joint's
            frame [m], (ng, 3) and (ng,).
        box_names: names of the boxes, (nb,).
        box_T: box frames in B, (nb, 4, 4).
        box_half: half extents [m], (nb, 3).
    """

    joint: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    mask: np.ndarray
    names: tuple[str, ...]
    group: np.ndarray
    group_centre: np.ndarray
    group_radius: np.ndarray
    box_names: tuple[str, ...]
    box_T: np.ndarray
    box_half: np.ndarray


def _axis_spheres(half_len: float, cross: float) -> tuple[np.ndarray, float]:
    """Centres on an axis segment [-half_len, half_len] (k,) and the radius that covers a
    solid whose cross-section lies within ``cross`` [m] of the axis: spheres at most
    ``cross`` apart, radius sqrt(cross^2 + (spacing / 2)^2)."""
    n = max(2, math.ceil(2.0 * half_len / max(cross, 1e-6)) + 1)
    t = np.linspace(-half_len, half_len, n)
    spacing = 2.0 * half_len / (n - 1)
    return t, math.hypot(cross, 0.5 * spacing)


def arm_spheres(model: pin.Model, geom: pin.GeometryModel, body_height: float
                ) -> ArmSpheres:
    """Spheres covering every box or cylinder of the arm that has a collision pair with a
    box fixed to the body (parent joint: the universe), and those boxes.

    Args:
        model: the reduced model (the chain's joints are its joints 1..n, in order).
        geom: its collision model, with the collision pairs set.
        body_height: height of the model's root above the ground [m] (B's origin).
    """
    objs = geom.geometryObjects
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    T_B_root = pin.SE3(np.eye(3), np.array([0.0, 0.0, body_height]))
    boxes = [i for i, o in enumerate(objs)
             if o.parentJoint == 0 and isinstance(o.geometry, coal.Box)]
    pairs = set()
    for cp in geom.collisionPairs:
        pairs.add((cp.first, cp.second))
        pairs.add((cp.second, cp.first))
    joint, centre, radius, mask, names = [], [], [], [], []
    group, gc, gr = [0], [], []
    for i, o in enumerate(objs):
        if o.parentJoint == 0:
            continue
        row = [(i, b) in pairs for b in boxes]
        if not any(row):
            continue
        g = o.geometry
        if isinstance(g, coal.Cylinder):  # axis: local z
            t, rad = _axis_spheres(float(g.halfLength), float(g.radius))
            local = np.zeros((len(t), 3))
            local[:, 2] = t
        elif isinstance(g, coal.Box):
            h = np.asarray(g.halfSide, dtype=float)
            ax = int(np.argmax(h))
            other = np.delete(h, ax)
            t, rad = _axis_spheres(float(h[ax]), float(np.hypot(*other)))
            local = np.zeros((len(t), 3))
            local[:, ax] = t
        else:
            continue
        M = o.placement
        pts = local @ np.asarray(M.rotation).T + np.asarray(M.translation)
        mid = 0.5 * (pts[0] + pts[-1])
        gc.append(mid)
        gr.append(float(np.linalg.norm(pts - mid, axis=1).max()) + rad)
        group.append(group[-1] + len(pts))
        for p in pts:
            joint.append(int(o.parentJoint) - 1)
            centre.append(p)
            radius.append(rad)
            mask.append(row)
            names.append(o.name)
    box_T = np.array([(T_B_root * data.oMi[0] * objs[b].placement).homogeneous
                      for b in boxes]).reshape(-1, 4, 4)
    box_half = np.array([np.asarray(objs[b].geometry.halfSide, dtype=float)
                         for b in boxes]).reshape(-1, 3)
    return ArmSpheres(joint=np.array(joint, dtype=np.int64).reshape(-1),
                      centre=np.array(centre, dtype=float).reshape(-1, 3),
                      radius=np.array(radius, dtype=float).reshape(-1),
                      mask=np.array(mask, dtype=np.bool_).reshape(len(joint), len(boxes)),
                      names=tuple(names), group=np.array(group, dtype=np.int64),
                      group_centre=np.array(gc, dtype=float).reshape(-1, 3),
                      group_radius=np.array(gr, dtype=float).reshape(-1),
                      box_names=tuple(objs[b].name for b in boxes),
                      box_T=box_T, box_half=box_half)


@nb.njit(cache=True)
def _point_box_distance(p, T, half, n):
    """Signed distance [m] of the point p (3,) from the box T (4, 4), half extents (3,):
    Euclidean outside, minus the depth inside; n (3,) gets its gradient in B."""
    q0 = T[0, 0] * (p[0] - T[0, 3]) + T[1, 0] * (p[1] - T[1, 3]) + T[2, 0] * (p[2] - T[2, 3])
    q1 = T[0, 1] * (p[0] - T[0, 3]) + T[1, 1] * (p[1] - T[1, 3]) + T[2, 1] * (p[2] - T[2, 3])
    q2 = T[0, 2] * (p[0] - T[0, 3]) + T[1, 2] * (p[1] - T[1, 3]) + T[2, 2] * (p[2] - T[2, 3])
    e0, e1, e2 = abs(q0) - half[0], abs(q1) - half[1], abs(q2) - half[2]
    s0 = 1.0 if q0 >= 0.0 else -1.0
    s1 = 1.0 if q1 >= 0.0 else -1.0
    s2 = 1.0 if q2 >= 0.0 else -1.0
    if e0 > 0.0 or e1 > 0.0 or e2 > 0.0:
        a0, a1, a2 = max(e0, 0.0) * s0, max(e1, 0.0) * s1, max(e2, 0.0) * s2
        d = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        for i in range(3):
            n[i] = (T[i, 0] * a0 + T[i, 1] * a1 + T[i, 2] * a2) / d
        return d
    if e0 >= e1 and e0 >= e2:
        for i in range(3):
            n[i] = T[i, 0] * s0
        return e0
    if e1 >= e2:
        for i in range(3):
            n[i] = T[i, 1] * s1
        return e1
    for i in range(3):
        n[i] = T[i, 2] * s2
    return e2


@nb.njit(cache=True)
def _arm_clearance(oR, op, axis, jtype, parent, sj, sc, sr, smask, group, grp_cen, grp_rad,
                   box_T, box_half, cap, g):
    """Least clearance [m] of the spheres (joint sj (ns,), centre sc (ns, 3) in its frame,
    radius sr (ns,)) from the boxes their mask smask (ns, nb) names, at the joint frames
    oR (nj, 3, 3), op (nj, 3) of an FK, capped at ``cap``; g (nj,) gets its gradient with
    respect to q (of the least pair: a subgradient; zero when capped).

    A geometry's spheres (``group``: index ranges; ``grp_cen`` (ng, 3), ``grp_rad`` (ng,): a
    sphere around them) are skipped for a box that this bounding sphere clears by ``cap``.
    """
    nj = oR.shape[0]
    best = cap
    bs = -1
    c = np.empty(3)
    n = np.empty(3)
    bc = np.zeros(3)
    bn = np.zeros(3)
    for gi in range(group.shape[0] - 1):
        s0 = group[gi]
        j = sj[s0]
        for i in range(3):
            c[i] = (op[j, i] + oR[j, i, 0] * grp_cen[gi, 0] + oR[j, i, 1] * grp_cen[gi, 1]
                    + oR[j, i, 2] * grp_cen[gi, 2])
        for b in range(box_T.shape[0]):
            if not smask[s0, b]:
                continue
            if _point_box_distance(c, box_T[b], box_half[b], n) - grp_rad[gi] >= best:
                continue
            for s in range(s0, group[gi + 1]):
                for i in range(3):
                    c[i] = (op[j, i] + oR[j, i, 0] * sc[s, 0] + oR[j, i, 1] * sc[s, 1]
                            + oR[j, i, 2] * sc[s, 2])
                d = _point_box_distance(c, box_T[b], box_half[b], n) - sr[s]
                if d < best:
                    best = d
                    bs = s
                    copy_into(bc, c)
                    copy_into(bn, n)
            for i in range(3):  # the group's centre again, for the next box
                c[i] = (op[j, i] + oR[j, i, 0] * grp_cen[gi, 0] + oR[j, i, 1] * grp_cen[gi, 1]
                        + oR[j, i, 2] * grp_cen[gi, 2])
    for k in range(nj):
        g[k] = 0.0
    if bs < 0:
        return best
    k = sj[bs]
    while k >= 0:
        w0 = oR[k, 0, 0] * axis[k, 0] + oR[k, 0, 1] * axis[k, 1] + oR[k, 0, 2] * axis[k, 2]
        w1 = oR[k, 1, 0] * axis[k, 0] + oR[k, 1, 1] * axis[k, 1] + oR[k, 1, 2] * axis[k, 2]
        w2 = oR[k, 2, 0] * axis[k, 0] + oR[k, 2, 1] * axis[k, 1] + oR[k, 2, 2] * axis[k, 2]
        if jtype[k] == 0:  # revolute: the centre moves by w x (c - o)
            dx, dy, dz = bc[0] - op[k, 0], bc[1] - op[k, 1], bc[2] - op[k, 2]
            g[k] = (bn[0] * (w1 * dz - w2 * dy) + bn[1] * (w2 * dx - w0 * dz)
                    + bn[2] * (w0 * dy - w1 * dx))
        else:
            g[k] = bn[0] * w0 + bn[1] * w1 + bn[2] * w2
        k = parent[k]
    return best


def clearance_summary(distances: Any) -> dict[str, Any]:
    """The clearance distribution of signed distances [m] (1-D, any length).

    Returns ``{"n", "min", "p01", "median"}``: the number of finite values, their minimum,
    1st percentile (numpy's linear interpolation) and median [m]; the three values are
    None when there is no finite value. Non-finite values are left out.
    """
    d = np.asarray(distances, dtype=float).ravel()
    d = d[np.isfinite(d)]
    if len(d) == 0:
        return {"n": 0, "min": None, "p01": None, "median": None}
    return {"n": int(len(d)), "min": float(d.min()), "p01": float(np.percentile(d, 1.0)),
            "median": float(np.median(d))}
