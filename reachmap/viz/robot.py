"""The picture of ``reachmap robot check --out robot.png``: the robot at a configuration
(its reference one: mid-range of the limits), side view (x-z) and top view (x-y) in the
body ground frame B, with the tool axis, the camera's optical axis and its ground
footprint (where the image corners' rays meet z = 0).

matplotlib is imported when a figure is drawn (the module imports nothing heavy at module
level), without pyplot: the returned :class:`matplotlib.figure.Figure` touches no backend.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from reachmap.model.robot import RobotModel

BODY, ARM, TOOL, CAMERA, GROUND = "#8c8c8c", "#3a6ea5", "#d95f02", "#222222", "#7a5c2e"


def shape_points(shape: Any, n: int = 24) -> np.ndarray:
    """Points (k, 3) in a coal shape's frame whose convex hull is the shape (boxes,
    meshes) or a close inner approximation of it (spheres, cylinders, capsules, cones,
    ellipsoids: sampled circles); other shapes by their local bounding box."""
    import coal

    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    circle = np.stack([np.cos(t), np.sin(t), np.zeros(n)], 1)
    if isinstance(shape, coal.Box):
        h = np.asarray(shape.halfSide)
        return np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * h
    if isinstance(shape, (coal.Sphere, coal.Ellipsoid)):
        r = (np.full(3, float(shape.radius)) if isinstance(shape, coal.Sphere)
             else np.asarray(shape.radii))
        u = np.concatenate([circle, circle[:, [0, 2, 1]], circle[:, [2, 0, 1]]])
        return u * r
    if isinstance(shape, (coal.Cylinder, coal.Capsule, coal.Cone)):
        r, h = float(shape.radius), float(shape.halfLength)
        top = circle * r + [0, 0, h]
        bot = circle * r - [0, 0, h]
        if isinstance(shape, coal.Cone):
            top = np.array([[0.0, 0.0, h]])
        pts = np.concatenate([top, bot])
        if isinstance(shape, coal.Capsule):
            pts = np.concatenate([pts, [[0, 0, h + r], [0, 0, -h - r]],
                                  circle[:, [0, 2, 1]] * r + [0, 0, h],
                                  circle[:, [0, 2, 1]] * r - [0, 0, h]])
        return pts
    for attr in ("vertices", "points"):
        f = getattr(shape, attr, None)
        if callable(f):
            try:
                P = np.asarray(f(), dtype=float).reshape(-1, 3)
            except Exception:  # noqa: BLE001 - not this kind of shape
                continue
            if len(P):
                return P[:: max(1, len(P) // 3000)]
    shape.computeLocalAABB()
    lo, hi = np.asarray(shape.aabb_local.min_), np.asarray(shape.aabb_local.max_)
    return np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1])
                     for c in (lo[2], hi[2])])


def _hull(P: np.ndarray) -> np.ndarray:
    """Convex hull polygon (m, 2) of 2-D points (k, 2) (the points when degenerate)."""
    from scipy.spatial import ConvexHull, QhullError

    if len(P) < 3:
        return P
    try:
        return P[ConvexHull(P).vertices]
    except (QhullError, ValueError):
        return P


def footprint(T_cam: np.ndarray, cam: Any) -> np.ndarray | None:
    """Where the rays through the image corners meet the ground z = 0 of B, (4, 2) [m], or
    None when a corner ray does not go down (the camera sees the horizon)."""
    corners = [(0.0, 0.0), (cam.width, 0.0), (cam.width, cam.height), (0.0, cam.height)]
    out = []
    for u, v in corners:
        d = T_cam[:3, :3] @ np.array([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0])
        if d[2] >= -1e-9:
            return None
        t = -T_cam[2, 3] / d[2]
        if t <= 0:
            return None
        out.append((T_cam[:3, 3] + t * d)[:2])
    return np.array(out)


def plot_robot(robot: RobotModel, q: np.ndarray | None = None,
               title: str | None = None) -> Figure:
    """Side and top view of ``robot`` at configuration ``q`` (default: its reference
    configuration), in B [m]: collision shapes (body grey, arm blue, tool orange,
    camera black), the tool axis, the camera's optical axis and its ground footprint."""
    import pinocchio as pin
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    q = robot.q_reference() if q is None else np.asarray(q, dtype=float)
    h = float(robot.config.body_height)
    data = robot.model.createData()
    gdata = pin.GeometryData(robot.geom)
    pin.updateGeometryPlacements(robot.model, data, robot.geom, gdata, q)
    fig = Figure(figsize=(11.0, 5.0), layout="constrained")
    side, top = fig.subplots(1, 2)
    tool_links = {robot.config.tool_frame}
    if robot.config.tool is not None:  # pragma: no cover - a model's config is resolved
        tool_links.add(robot.config.tool.name)
    allpts = []
    for g, o in enumerate(robot.geom.geometryObjects):
        if o.name == "ground":
            continue
        M = gdata.oMg[g]
        P = shape_points(o.geometry) @ np.asarray(M.rotation).T + np.asarray(M.translation)
        P[:, 2] += h
        allpts.append(P)
        link = robot.model.frames[o.parentFrame].name
        colour = (BODY if o.parentJoint == 0 else
                  CAMERA if "camera" in link or link == robot.config.camera_frame else
                  TOOL if link in tool_links or "tool" in link or "torch" in link else ARM)
        for ax, (i, j) in ((side, (0, 2)), (top, (0, 1))):
            ax.add_patch(Polygon(_hull(P[:, [i, j]]), closed=True, facecolor=colour,
                                 edgecolor="black", linewidth=0.4, alpha=0.55))
    Tt = robot.frame_pose(q, robot.tool)
    Tc = robot.frame_pose(q, robot.camera)
    tip, axis = Tt[:3, 3], Tt[:3, :3] @ robot.tool_axis
    c0, cz = Tc[:3, 3], Tc[:3, 2]
    reach = 0.15
    ray_len = (-c0[2] / cz[2]) if cz[2] < -1e-9 else 1.0
    cam_end = c0 + min(ray_len, 1.2) * cz
    fp = footprint(Tc, robot.config.camera)
    for ax, (i, j) in ((side, (0, 2)), (top, (0, 1))):
        ax.annotate("", xy=(tip[i] + reach * axis[i], tip[j] + reach * axis[j]),
                    xytext=(tip[i], tip[j]),
                    arrowprops={"arrowstyle": "->", "color": TOOL, "linewidth": 1.8})
        ax.plot([c0[i], cam_end[i]], [c0[j], cam_end[j]], color=CAMERA, linestyle="--",
                linewidth=1.0, label="optical axis")
        ax.plot([tip[i]], [tip[j]], marker="o", color=TOOL, markersize=4, label="tool tip")
        ax.set_aspect("equal")
        ax.grid(True, linewidth=0.3)
    if fp is not None:
        top.add_patch(Polygon(fp, closed=True, facecolor="none", edgecolor=CAMERA,
                              linestyle=":", linewidth=1.2, label="camera footprint"))
        side.plot([fp[:, 0].min(), fp[:, 0].max()], [0.0, 0.0], color=CAMERA, linewidth=3,
                  label="camera footprint")
    P = np.concatenate(allpts + [cam_end[None], (tip + reach * axis)[None]]
                       + ([np.c_[fp, np.zeros(len(fp))]] if fp is not None else []))
    pad = 0.05
    side.set_xlim(P[:, 0].min() - pad, P[:, 0].max() + pad)
    side.set_ylim(min(-pad, P[:, 2].min() - pad), P[:, 2].max() + pad)
    top.set_xlim(P[:, 0].min() - pad, P[:, 0].max() + pad)
    top.set_ylim(P[:, 1].min() - pad, P[:, 1].max() + pad)
    side.axhline(0.0, color=GROUND, linewidth=1.5)
    side.set_xlabel("x [m] (B)")
    side.set_ylabel("z [m]")
    side.set_title("side view")
    top.set_xlabel("x [m] (B)")
    top.set_ylabel("y [m]")
    top.set_title("top view")
    top.legend(loc="best", fontsize=7)
    fig.suptitle(title or f"{robot.config.name} at its reference configuration "
                 f"(body height {h:.3f} m)")
    return fig
