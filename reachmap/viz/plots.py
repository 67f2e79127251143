"""Figures of reachmap, drawn with matplotlib from real maps and real plans.

* :func:`plot_regions` (paper Fig. 4): R_o for one TROI radius and R_m, in the body ground
  frame B and in the world around a TROI, and side views of the arm (link origins from
  Pinocchio forward kinematics) at witnesses on the inner and outer boundary of each.
* :func:`plot_problem_types` (paper Fig. 5): one panel per :class:`ProblemCase`, labelled
  by :func:`reachmap.analysis.problem_types.classify`; :func:`problem_type_cases` builds the
  four cases I-IV from real maps of the robot with one camera, tool or MPOI parameter changed
  (:data:`PROBLEM_TYPE_VARIANTS`).
* :func:`plot_plan`: the key states of the three planners side by side, with both
  branches after the close-up view.
* :func:`plot_study` (paper Table II): the table and Avg(c) against the path length.

Every function returns a :class:`matplotlib.figure.Figure` made without pyplot (so no
backend is touched and nothing is shown); save it with :func:`save_figure` or
``fig.savefig``. In a notebook, ``%matplotlib inline`` displays returned figures.

Colour code (as in the paper): R_o is blue (outer boundary dark blue, inner boundary light
blue), R_m is green (outer boundary dark green, inner boundary gold), their overlap purple.
The *outer* boundary of a region is the boundary of the region with its holes filled; the
*inner* boundary is the boundary of its holes (a hole open to the outside counts as
outside).

The module also registers the ``reachmap plot`` command (:func:`add_subparsers`).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon
from matplotlib.transforms import Affine2D

from reachmap.errors import InputError, ReachmapError
from reachmap.maps import MapStack, ReachMap

if TYPE_CHECKING:  # pragma: no cover
    from reachmap.analysis.problem_types import ProblemType
    from reachmap.model.robot import RobotModel
    from reachmap.planning import Plan, Regions
    from reachmap.planning.study import StudyResult

# ----------------------------------------------------------------------------- style

RO_FILL = "#a6cee3"  # light blue
RO_OUT = "#08306b"  # dark blue
RO_IN = "#3a9ad9"  # light(er) blue, still readable on white
RM_FILL = "#b2df8a"  # light green
RM_OUT = "#00441b"  # dark green
RM_IN = "#d99a00"  # gold (the paper's yellow, darkened to be visible on white)
OVERLAP_FILL = "#9e7cc1"  # purple
TROI_COLOR = "#d62728"
MPOI_COLOR = "#e377c2"
BODY_EDGE = "#404040"
FIG_DPI = 110
SAVE_FORMATS = (".png", ".pdf", ".svg")
NOMINAL_BODY = (0.85, 0.24)  # trunk length and width used when no robot model is known [m]


def _new_figure(figsize: tuple[float, float]) -> Figure:
    """A Figure not managed by pyplot, with constrained layout."""
    return Figure(figsize=figsize, dpi=FIG_DPI, layout="constrained")


def check_output_path(path: str | os.PathLike[str]) -> Path:
    """Check that a figure can be written to ``path`` (before any long computation).

    Raises:
        InputError: Unsupported suffix (not .png, .pdf, .svg), a directory, or a folder
            that cannot be created or written.
    """
    p = Path(path)
    if p.suffix.lower() not in SAVE_FORMATS:
        raise InputError(f"output file {p} must end in {', '.join(SAVE_FORMATS)}")
    if p.exists() and p.is_dir():
        raise InputError(f"output path {p} is a directory")
    d = p.parent if str(p.parent) else Path(".")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"cannot create output folder {d}: {err.strerror or err}") from err
    if not os.access(d, os.W_OK | os.X_OK):
        raise InputError(f"output folder {d} is not writable")
    return p


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: float = FIG_DPI) -> Path:
    """Save ``fig`` as PNG, PDF or SVG (by the suffix of ``path``); returns the path.

    Raises:
        InputError: See :func:`check_output_path`, or the file cannot be written.
    """
    p = check_output_path(path)
    try:
        fig.savefig(p, dpi=dpi)
    except OSError as err:
        raise InputError(f"cannot write {p}: {err.strerror or err}") from err
    return p


# ------------------------------------------------------------------- grid geometry


def _fill_holes(f: np.ndarray) -> np.ndarray:
    from scipy import ndimage

    return ndimage.binary_fill_holes(f)


def _contours(x: np.ndarray, y: np.ndarray, f: np.ndarray) -> list[np.ndarray]:
    """Boundary polylines (n, 2) [m] of the cells of a boolean grid (cell centres x, y)."""
    import contourpy

    if not f.any():
        return []
    h = float(x[1] - x[0])
    xp = np.concatenate([[x[0] - h], x, [x[-1] + h]])
    yp = np.concatenate([[y[0] - h], y, [y[-1] + h]])
    z = np.pad(f.astype(float), 1)
    gen = contourpy.contour_generator(xp, yp, z.T, line_type="Separate")
    return [np.asarray(seg, dtype=float) for seg in gen.lines(0.5) if len(seg) > 1]


def boundaries(x: np.ndarray, y: np.ndarray,
               f: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Outer and inner boundary polylines of a region given as a boolean grid.

    Args:
        x, y: Cell centres [m], shapes (nx,), (ny,).
        f: Feasible cells, bool (nx, ny).

    Returns:
        (outer, inner): lists of polylines (n, 2) [m] in the grid's frame. The outer
        boundary is that of ``f`` with its holes filled, the inner one that of the holes.
    """
    f = np.asarray(f, dtype=bool)
    filled = _fill_holes(f)
    return _contours(x, y, filled), _contours(x, y, filled & ~f)


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def body_positions_world(points_b: np.ndarray, target: Sequence[float],
                         yaw: float) -> np.ndarray:
    """World body positions X_b = T - R(yaw) p that put the world target T at p in B.

    Args:
        points_b: Target positions in B [m], shape (n, 2).
        target: World target (x, y) [m].
        yaw: Body yaw [rad].

    Returns:
        Body positions in the world [m], shape (n, 2).
    """
    p = np.atleast_2d(np.asarray(points_b, dtype=float))
    return np.asarray(target[:2], dtype=float) - p @ _rot(yaw).T


def _body_to_world(points_b: np.ndarray, pose: Sequence[float]) -> np.ndarray:
    """Points fixed to the body (B) [m], (n, 2), at a world body pose (x, y, yaw)."""
    p = np.atleast_2d(np.asarray(points_b, dtype=float))
    return p @ _rot(float(pose[2])).T + np.asarray(pose[:2], dtype=float)


def _world_image_transform(target: Sequence[float], yaw: float) -> Affine2D:
    """Affine map p (in B) -> X_b = T - R(yaw) p (in the world), for images."""
    return Affine2D().scale(-1.0, -1.0).rotate(yaw).translate(float(target[0]),
                                                               float(target[1]))


def _rgba(mask: np.ndarray, color: str, alpha: float) -> np.ndarray:
    """RGBA image (ny, nx, 4) of a boolean grid (nx, ny) for imshow(origin='lower')."""
    from matplotlib.colors import to_rgba

    img = np.zeros(mask.T.shape + (4,))
    img[mask.T] = to_rgba(color, alpha)
    return img


def _composite(fo: np.ndarray, fm: np.ndarray, alpha: float = 0.85) -> np.ndarray:
    """RGBA image of R_o only / R_m only / both, (ny, nx, 4)."""
    from matplotlib.colors import to_rgba

    img = np.zeros(fo.T.shape + (4,))
    img[(fo & ~fm).T] = to_rgba(RO_FILL, alpha)
    img[(fm & ~fo).T] = to_rgba(RM_FILL, alpha)
    img[(fo & fm).T] = to_rgba(OVERLAP_FILL, alpha)
    return img


def _imshow_grid(ax: Any, x: np.ndarray, y: np.ndarray, img: np.ndarray,
                 transform: Affine2D | None = None) -> None:
    h = float(x[1] - x[0])
    ext = (x[0] - h / 2, x[-1] + h / 2, y[0] - h / 2, y[-1] + h / 2)
    kw: dict[str, Any] = {}
    if transform is not None:
        kw["transform"] = transform + ax.transData
    ax.imshow(img, origin="lower", extent=ext, interpolation="nearest", zorder=1, **kw)


def _draw_lines(ax: Any, lines: list[np.ndarray], color: str, lw: float = 1.6,
                ls: str = "-", xf: Callable[[np.ndarray], np.ndarray] | None = None,
                zorder: float = 3) -> None:
    for seg in lines:
        s = seg if xf is None else xf(seg)
        ax.plot(s[:, 0], s[:, 1], color=color, lw=lw, ls=ls, zorder=zorder)


def _bbox(*arrays: np.ndarray) -> tuple[float, float, float, float]:
    pts = np.concatenate([np.atleast_2d(a) for a in arrays if a is not None and len(a)])
    return (float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()),
            float(pts[:, 1].max()))


def _set_limits(ax: Any, box: tuple[float, float, float, float], margin: float) -> None:
    ax.set_xlim(box[0] - margin, box[1] + margin)
    ax.set_ylim(box[2] - margin, box[3] + margin)
    ax.set_aspect("equal", adjustable="box")


def _cell_points(x: np.ndarray, y: np.ndarray, f: np.ndarray) -> np.ndarray:
    i, j = np.nonzero(f)
    return np.column_stack([x[i], y[j]])


def _radius_intervals(pts: np.ndarray, h: float) -> list[tuple[float, float]]:
    """Intervals of |p| [m] covered by grid cells at ``pts`` (n, 2) (cell size h)."""
    if len(pts) == 0:
        return []
    rho = np.sort(np.hypot(pts[:, 0], pts[:, 1]))
    gaps = np.nonzero(np.diff(rho) > 1.5 * h)[0]
    starts = np.concatenate([[0], gaps + 1])
    ends = np.concatenate([gaps, [len(rho) - 1]])
    half = h / 2
    return [(max(float(rho[a]) - half, 0.0), float(rho[b]) + half)
            for a, b in zip(starts, ends, strict=True)]


def _m2(a: float) -> str:
    return f"{a:.2f} m²"


# ---------------------------------------------------------------------- the robot


def robot_for_map(m: ReachMap, robot: RobotModel | None = None) -> RobotModel | None:
    """The robot a map was built for (rebuilt from the texts stored in the map), or None.

    ``robot`` is returned unchanged when given; None when the map stores no usable robot
    (e.g. a synthetic map). The robot is built at the map's target height (its frame B on
    the target plane), so that side views put the arm where the map's witnesses are.
    """
    if robot is not None:
        return robot
    if not m.urdf_text or not m.toml_text:
        return None
    from reachmap.model.registry import robot_from_texts

    try:
        return robot_from_texts(m.urdf_text, m.toml_text,
                                target_height=float(m.target_height))
    except ReachmapError:
        return None


def _box_corners(T: np.ndarray, half: np.ndarray) -> np.ndarray:
    s = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return (s * half) @ T[:3, :3].T + T[:3, 3]


def _hull(pts: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points (monotone chain), counter-clockwise, (k, 2)."""
    p = sorted({(round(a, 9), round(b, 9)) for a, b in pts})
    if len(p) <= 2:
        return np.array(p, dtype=float)

    def cross(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple] = []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list[tuple] = []
    for q in reversed(p):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def body_footprint(robot: RobotModel | None) -> list[np.ndarray]:
    """Footprints (x, y) in B [m] of the robot's body boxes, one polygon (k, 2) each.

    Without a robot: the nominal Spot trunk (0.85 m x 0.24 m) centred on the body origin.
    """
    if robot is None or len(robot.body_boxes.names) == 0:
        a, b = NOMINAL_BODY[0] / 2, NOMINAL_BODY[1] / 2
        return [np.array([[-a, -b], [a, -b], [a, b], [-a, b]])]
    return [_hull(_box_corners(T, h)[:, :2]) for T, h in
            zip(robot.body_boxes.T, robot.body_boxes.half, strict=True)]


def _body_side(robot: RobotModel) -> list[np.ndarray]:
    """Side projections (x, z) in B of the body boxes."""
    return [_hull(_box_corners(T, h)[:, [0, 2]]) for T, h in
            zip(robot.body_boxes.T, robot.body_boxes.half, strict=True)]


def _mount_xy(robot: RobotModel | None) -> np.ndarray | None:
    if robot is None:
        return None
    return robot.frame_pose(robot.q_reference(), robot.mount)[:2, 3]


def arm_points(robot: RobotModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """Positions in B [m] of the arm at configuration q, by Pinocchio FK.

    Returns a dict with ``"chain"`` (k, 3): the arm mount, every joint origin and the tool
    tip, in order; ``"tool"`` (3,), ``"flange"`` (3,) (the last joint's origin),
    ``"camera"`` (4, 4) the camera optical frame, ``"tool_axis"`` (3,) the flame axis.
    """
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    t_b = robot.T_B_root()
    fid = {f.name: i for i, f in enumerate(model.frames)}
    mount = (t_b * data.oMf[fid[robot.mount.name]]).translation
    joints = [(t_b * data.oMi[j]).translation for j in range(1, model.njoints)]
    tool = t_b * data.oMf[fid[robot.tool.name]]
    cam = (t_b * data.oMf[fid[robot.camera.name]]).homogeneous
    chain = np.array([mount, *joints, tool.translation])
    return {"chain": chain, "tool": np.array(tool.translation), "flange": np.array(joints[-1]),
            "camera": cam, "tool_axis": tool.rotation @ robot.tool_axis}


def _draw_footprint(ax: Any, polys: list[np.ndarray], pose: Sequence[float] | None = None,
                    color: str = BODY_EDGE, lw: float = 1.2, ls: str = "-",
                    fill: str | None = None, zorder: float = 4, arrow: bool = False,
                    arrow_len: float = 0.35) -> None:
    for poly in polys:
        pw = poly if pose is None else _body_to_world(poly, pose)
        ax.add_patch(Polygon(pw, closed=True, fill=fill is not None,
                             facecolor=fill or "none", edgecolor=color, lw=lw, ls=ls,
                             zorder=zorder))
    if arrow:
        x, y, a = (0.0, 0.0, 0.0) if pose is None else (float(pose[0]), float(pose[1]),
                                                         float(pose[2]))
        ax.annotate("", xy=(x + arrow_len * math.cos(a), y + arrow_len * math.sin(a)),
                    xytext=(x, y), zorder=zorder + 1,
                    arrowprops=dict(arrowstyle="-|>", color=color, lw=1.5))


# ------------------------------------------------------------------ Fig. 4: regions


def _ray_witnesses(x: np.ndarray, y: np.ndarray, f: np.ndarray,
                   origin: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]] | None:
    """Cells on the inner and outer boundary of ``f`` along +x from ``origin``.

    The first feasible cell on the ray and the last one of that contiguous run.
    """
    h = float(x[1] - x[0])
    j = int(np.clip(round((origin[1] - y[0]) / h), 0, len(y) - 1))
    i0 = int(np.clip(math.ceil((origin[0] - x[0]) / h - 1e-9), 0, len(x) - 1))
    row = f[i0:, j]
    hits = np.nonzero(row)[0]
    if len(hits) == 0:
        return None
    a = int(hits[0])
    gaps = np.nonzero(~row[a:])[0]
    b = a + (int(gaps[0]) - 1 if len(gaps) else len(row) - a - 1)
    return (i0 + a, j), (i0 + b, j)


def _camera_rays(cam: np.ndarray, width: int, height: int, fx: float, fy: float, cx: float,
                 cy: float) -> list[np.ndarray]:
    """Ground hits (3,) of the optical axis and the rays through the top/bottom image edge."""
    out = []
    for u, v in ((cx, cy), (cx, 0.0), (cx, float(height))):
        d = cam[:3, :3] @ np.array([(u - cx) / fx, (v - cy) / fy, 1.0])
        if d[2] < -1e-9:
            out.append(cam[:3, 3] + (-cam[2, 3] / d[2]) * d)
    return out


def _side_view(ax: Any, robot: RobotModel, wits: list[dict[str, Any]], kind: str,
               r: float) -> None:
    """Side view (x, z of B) of the arm at witness configurations."""
    for poly in _body_side(robot):
        ax.add_patch(Polygon(poly, closed=True, facecolor="#d9d9d9", edgecolor=BODY_EDGE,
                             lw=1.0, zorder=2))
    cfg = robot.config
    cam_cfg = cfg.camera
    xs: list[float] = [float(p[0]) for poly in _body_side(robot) for p in poly]
    zs: list[float] = [0.0]
    for w in wits:
        pts = arm_points(robot, w["q"])
        ch = pts["chain"]
        col = w["color"]
        tx = w["target"][0]
        if kind == "o":
            ax.plot([tx - r, tx + r], [0, 0], color=TROI_COLOR, lw=5, solid_capstyle="butt",
                    zorder=3)
            cam = pts["camera"]
            for k, hit in enumerate(_camera_rays(cam, cam_cfg.width, cam_cfg.height,
                                                 cam_cfg.fx, cam_cfg.fy, cam_cfg.cx,
                                                 cam_cfg.cy)):
                ax.plot([cam[0, 3], hit[0]], [cam[2, 3], hit[2]], color=col,
                        lw=0.9 if k else 1.1, ls="--" if k == 0 else ":", zorder=3)
                xs.append(float(hit[0]))
            ax.plot(cam[0, 3], cam[2, 3], marker="s", color=col, ms=6, zorder=6)
        else:
            tip = pts["tool"]
            ax.plot([tip[0], tx], [tip[2], 0.0], color="#ff7f0e", lw=1.2, ls="--", zorder=3)
            for e in (cfg.task.eps_min, cfg.task.eps_max):
                ax.add_patch(Circle((tx, 0.0), e, fill=False, edgecolor=col, lw=0.8, ls=":",
                                    zorder=3))
            ax.plot(tx, 0.0, marker="*", color=MPOI_COLOR, ms=11, mec="k", mew=0.5, zorder=6)
        ax.plot(ch[:-1, 0], ch[:-1, 2], "-o", color=col, lw=2.2, ms=3.5, zorder=5)
        ax.plot(ch[-2:, 0], ch[-2:, 2], "-", color="#7f7f7f", lw=3.0, zorder=4)  # torch
        ax.plot(ch[-1, 0], ch[-1, 2], marker="o", color="#7f7f7f", ms=4, zorder=5)
        xs += [float(v) for v in ch[:, 0]] + [tx - r, tx + r]
        zs += [float(v) for v in ch[:, 2]]
        if kind == "o":
            zs.append(float(pts["camera"][2, 3]))
    ax.axhline(0.0, color="#8c6d31", lw=1.5, zorder=1)
    ax.set_xlim(min(xs) - 0.08, max(xs) + 0.08)
    ax.set_ylim(-0.06, max(zs) + 0.1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x in B (forward) [m]")
    ax.set_ylabel("z (up) [m]")
    ax.grid(True, alpha=0.3)


def plot_regions(m: ReachMap, r: float, robot: RobotModel | None = None,
                 troi_world: Sequence[float] | None = None, yaw: float = 0.0) -> Figure:
    """Paper Fig. 4 for a real map: R_o(r) and R_m, in B and around a TROI, and side views.

    Panels:
      (a) B frame: the TROI-centre positions in B from which the camera sees a disc of
          radius r (R_o, layer :meth:`ObservationMap.layer_for_radius`) and the MPOI
          positions the torch can flame (R_m), their overlap (the classifier's R_o ∩ R_m
          for a co-centred MPOI), the body outline and the arm mount.
      (b) World: the body positions around the TROI (centre ``troi_world``, default the
          origin) for the fixed body yaw ``yaw`` [rad] (filled), and for any yaw (the
          union over yaws: dashed circles |X_b - X_w| = const around the TROI).
      (c), (d) Side views (x-z plane of B) of the arm at the witness configuration stored
          in the map for the first and the last feasible cell straight ahead of the arm
          mount (on the inner and on the outer boundary), for R_o and for R_m.

    Args:
        m: The maps.
        r: TROI radius [m].
        robot: The robot model; rebuilt from the map's stored texts when None.
        troi_world: World TROI centre (x, y) [m] of panel (b).
        yaw: Body yaw [rad] of panel (b).

    Raises:
        InputError: r is outside the map's radii.
    """
    from reachmap.analysis.problem_types import classify

    om, mm = m.observation, m.manipulation
    try:
        k = om.layer_for_radius(float(r))
    except ValueError as err:
        raise InputError(str(err)) from err
    robot = robot_for_map(m, robot)
    rk = float(om.r[k])
    x, y = mm.x, mm.y
    fo = np.asarray(om.feasible[k], dtype=bool)
    fm = np.asarray(mm.feasible, dtype=bool)
    pt = classify(m, rk)
    tw = np.array([0.0, 0.0] if troi_world is None else list(troi_world)[:2], dtype=float)

    fig = _new_figure((13.0, 11.0))
    gs = fig.add_gridspec(2, 2, height_ratios=[1.25, 1.0])
    ax_b = fig.add_subplot(gs[0, 0])
    ax_w = fig.add_subplot(gs[0, 1])
    ax_so = fig.add_subplot(gs[1, 0])
    ax_sm = fig.add_subplot(gs[1, 1])

    ob_o, in_o = boundaries(x, y, fo)
    ob_m, in_m = boundaries(x, y, fm)
    polys = body_footprint(robot)
    mount = _mount_xy(robot)

    # (a) B frame
    _imshow_grid(ax_b, x, y, _composite(fo, fm))
    _draw_lines(ax_b, ob_o, RO_OUT)
    _draw_lines(ax_b, in_o, RO_IN)
    _draw_lines(ax_b, ob_m, RM_OUT)
    _draw_lines(ax_b, in_m, RM_IN)
    _draw_footprint(ax_b, polys, lw=1.4, arrow=True, zorder=4)
    if mount is not None:
        ax_b.plot(*mount, marker="P", color="k", ms=9, mec="w", zorder=7, ls="none")
    wit_o = _ray_witnesses(x, y, fo, mount if mount is not None else np.zeros(2))
    wit_m = _ray_witnesses(x, y, fm, mount if mount is not None else np.zeros(2))
    for wit, cols in ((wit_o, (RO_IN, RO_OUT)), (wit_m, (RM_IN, RM_OUT))):
        if wit is None:
            continue
        for (i, j), col, mk in zip(wit, cols, ("^", "v"), strict=True):
            ax_b.plot(x[i], y[j], marker=mk, color=col, mec="k", ms=9, zorder=8, ls="none")
    box = _bbox(_cell_points(x, y, fo | fm), *polys)
    _set_limits(ax_b, box, 0.15)
    ax_b.set_xlabel("x in B: TROI centre / MPOI ahead of the body [m]")
    ax_b.set_ylabel("y in B (left) [m]")
    ax_b.set_title("(a) body ground frame B: where the target may lie", fontsize=10)
    ax_b.grid(True, alpha=0.3)
    handles = [
        Patch(facecolor=RO_FILL, label=f"R_o only (TROI r = {rk:.2f} m)"),
        Patch(facecolor=RM_FILL, label="R_m only (EPMC)"),
        Patch(facecolor=OVERLAP_FILL, label=f"R_o ∩ R_m ({_m2(pt.area_overlap)})"),
        Line2D([], [], color=RO_OUT, lw=1.6, label="R_o outer boundary"),
        Line2D([], [], color=RO_IN, lw=1.6, label="R_o inner boundary"),
        Line2D([], [], color=RM_OUT, lw=1.6, label="R_m outer boundary"),
        Line2D([], [], color=RM_IN, lw=1.6, label="R_m inner boundary"),
        Patch(facecolor="none", edgecolor=BODY_EDGE, label="body boxes (footprint), heading"),
        Line2D([], [], marker="P", color="k", mec="w", ms=9, ls="none", label="arm mount"),
        Line2D([], [], marker="^", color="w", mec="k", ms=8, ls="none",
               label="witness cells of (c), (d)"),
    ]
    ax_b.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncols=2,
                fontsize=8, frameon=False)

    # (b) world frame around the TROI
    tr = _world_image_transform(tw, yaw)
    _imshow_grid(ax_w, x, y, _composite(fo, fm), transform=tr)

    def to_w(seg: np.ndarray) -> np.ndarray:
        return body_positions_world(seg, tw, yaw)

    _draw_lines(ax_w, ob_o, RO_OUT, xf=to_w)
    _draw_lines(ax_w, in_o, RO_IN, xf=to_w)
    _draw_lines(ax_w, ob_m, RM_OUT, xf=to_w)
    _draw_lines(ax_w, in_m, RM_IN, xf=to_w)
    h = mm.resolution
    rings_o = _radius_intervals(_cell_points(x, y, fo), h)
    rings_m = _radius_intervals(_cell_points(x, y, fm), h)
    for rings, col in ((rings_o, RO_OUT), (rings_m, RM_OUT)):
        for a, b in rings:
            for rad in (a, b):
                if rad > 1e-6:
                    ax_w.add_patch(Circle(tuple(tw), rad, fill=False, edgecolor=col, lw=1.1,
                                          ls=(0, (5, 3)), zorder=3))
    ax_w.add_patch(Circle(tuple(tw), rk, facecolor=TROI_COLOR, alpha=0.35,
                          edgecolor=TROI_COLOR, lw=1.5, zorder=5))
    ax_w.plot(*tw, marker="x", color=TROI_COLOR, ms=8, zorder=6)
    if wit_o is not None:  # one example body pose: the R_o inner-boundary witness
        (i, j) = wit_o[0]
        bp = body_positions_world(np.array([[x[i], y[j]]]), tw, yaw)[0]
        _draw_footprint(ax_w, polys, (bp[0], bp[1], yaw), lw=1.4, arrow=True, zorder=6)
    rmax = max([b for _, b in rings_o + rings_m] + [rk])
    _set_limits(ax_w, (tw[0] - rmax, tw[0] + rmax, tw[1] - rmax, tw[1] + rmax), 0.1)
    ax_w.set_xlabel("world x [m]")
    ax_w.set_ylabel("world y [m]")
    ax_w.set_title(f"(b) world: body positions around the TROI, body yaw {math.degrees(yaw):.0f}°"
                   " (fill); any yaw (dashed)", fontsize=10)
    ax_w.grid(True, alpha=0.3)
    ro_txt = ", ".join(f"[{a:.2f}, {b:.2f}]" for a, b in rings_o) or "empty"
    rm_txt = ", ".join(f"[{a:.2f}, {b:.2f}]" for a, b in rings_m) or "empty"
    handles_w = [
        Patch(facecolor=TROI_COLOR, alpha=0.35, edgecolor=TROI_COLOR,
              label=f"TROI (r = {rk:.2f} m); MPOI = TROI centre"),
        Patch(facecolor=OVERLAP_FILL, label=f"R_o ∩ R_m at yaw {math.degrees(yaw):.0f}°"),
        Line2D([], [], color=RO_OUT, lw=1.1, ls=(0, (5, 3)),
               label=f"R_o over all yaws: |X_b − X_w| ∈ {ro_txt} m"),
        Line2D([], [], color=RM_OUT, lw=1.1, ls=(0, (5, 3)),
               label=f"R_m over all yaws: |X_b − X_w| ∈ {rm_txt} m"),
        Patch(facecolor="none", edgecolor=BODY_EDGE,
              label="body at the R_o inner-boundary witness (arrow: heading)"),
    ]
    ax_w.legend(handles=handles_w, loc="upper center", bbox_to_anchor=(0.5, -0.09),
                ncols=1, fontsize=8, frameon=False)

    # (c), (d) side views
    for ax_s, wit, kind, cols, name in ((ax_so, wit_o, "o", (RO_IN, RO_OUT), "R_o"),
                                        (ax_sm, wit_m, "m", (RM_IN, RM_OUT), "R_m")):
        label = "(c)" if kind == "o" else "(d)"
        if robot is None or wit is None:
            ax_s.text(0.5, 0.5, "no robot model or no feasible cell ahead of the mount",
                      ha="center", va="center", transform=ax_s.transAxes)
            ax_s.set_xlabel("x in B (forward) [m]")
            ax_s.set_ylabel("z (up) [m]")
            ax_s.set_title(f"{label} {name} side view", fontsize=10)
            ax_s.legend(handles=[Patch(facecolor="none", label="nothing to show")],
                        loc="upper right")
            continue
        ws = []
        for (i, j), col, which in zip(wit, cols, ("inner", "outer"), strict=True):
            q = om.q[k, i, j] if kind == "o" else mm.q[i, j]
            ws.append({"q": np.asarray(q, float), "color": col, "which": which,
                       "target": (float(x[i]), float(y[j]))})
        _side_view(ax_s, robot, ws, kind, rk)
        what = "TROI disc" if kind == "o" else "MPOI"
        hs = [Line2D([], [], color=w["color"], lw=2.2, marker="o", ms=3.5,
                     label=f"{w['which']} boundary: {what} at x = {w['target'][0]:.2f} m")
              for w in ws]
        hs.append(Line2D([], [], color="#7f7f7f", lw=3, label="torch"))
        if kind == "o":
            hs += [Line2D([], [], color="k", lw=1.1, ls="--", label="optical axis"),
                   Line2D([], [], color="k", lw=0.9, ls=":", label="vertical field of view"),
                   Line2D([], [], color=TROI_COLOR, lw=5, label=f"TROI disc (r = {rk:.2f} m)")]
            ttl = (f"{label} R_o side view: camera sees the whole TROI with area ratio ≥ "
                   f"δ = {robot.config.task.delta:g}")
        else:
            t = robot.config.task
            hs += [Line2D([], [], color="#ff7f0e", lw=1.2, ls="--", label="flame axis"),
                   Line2D([], [], color="k", lw=0.8, ls=":",
                          label=f"ε_min, ε_max = {t.eps_min:g}, {t.eps_max:g} m"),
                   Line2D([], [], marker="*", color=MPOI_COLOR, mec="k", ms=10, ls="none",
                          label="MPOI")]
            ttl = (f"{label} R_m side view: torch tip {t.eps_min:g}-{t.eps_max:g} m from the "
                   f"MPOI, aimed within {t.pointing_tol_deg:g}°")
        ax_s.set_title(ttl, fontsize=10)
        ax_s.legend(handles=hs, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncols=2,
                    fontsize=8, frameon=False)

    cam = (robot.config.camera if robot is not None else None)
    cam_txt = (f"{cam.model or 'camera'} fx={cam.fx:g} px" if cam is not None else "")
    asked = "" if abs(rk - float(r)) < 1e-9 else f" (the map layer used for r = {r:g} m)"
    fig.suptitle(f"Inverse-reachability regions of {m.robot}: R_o for a TROI of radius "
                 f"{rk:.2f} m{asked} and R_m ({mm.resolution * 100:.0f} cm cells; {cam_txt})\n"
                 f"classifier: Type {pt.type} — {pt.explanation}; R_o {pt.area_o:.2f} m², "
                 f"R_m {pt.area_m:.2f} m², overlap {pt.area_overlap:.2f} m²", fontsize=11)
    return fig


def plot_layer_areas(stack: MapStack) -> Figure:
    """R_m and R_o areas [m^2] against the target height, one point per layer of a map of
    several target heights (``reachmap build --target-heights``; ``plot regions``).

    Panels: (a) the R_m (EPMC) area; (b) the R_o (NSV) area per TROI radius, one line per
    radius (darker blue: larger radius). x: the target height h [m] above the ground the
    body stands on (negative: a furrow, positive: a raised bed).
    """
    if not isinstance(stack, MapStack):
        raise InputError(f"plot_layer_areas needs a MapStack, got {type(stack).__name__}")
    hs = np.array(stack.heights)
    am = np.array([m.manipulation.area() for m in stack.layers])
    radii = sorted({float(r) for m in stack.layers for r in m.observation.r})
    fig = _new_figure((12.0, 4.8))
    ax_m, ax_o = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    ax_m.plot(hs, am, "o-", color=RM_OUT, lw=2.2, label="R_m (EPMC)")
    ax_m.fill_between(hs, 0, am, color=RM_FILL, alpha=0.5)
    import matplotlib as mpl

    cmap = mpl.colormaps["Blues"]
    for i, r in enumerate(radii):
        ao = []
        for m in stack.layers:
            k = np.nonzero(np.isclose(m.observation.r, r, atol=1e-9))[0]
            ao.append(m.observation.area(int(k[0])) if len(k) else np.nan)
        col = cmap(0.45 + 0.5 * (i / max(len(radii) - 1, 1)))
        ax_o.plot(hs, ao, "o-", color=col, lw=1.6, ms=4, label=f"r = {r:.2f} m")
    for ax, ttl in ((ax_m, "(a) R_m: where the tool reaches an MPOI on the plane z = h"),
                    (ax_o, "(b) R_o per TROI radius: where the camera sees the whole TROI")):
        ax.set_xlabel("target height h above the ground the body stands on [m]")
        ax.set_ylabel("area [m²]")
        ax.set_title(ttl, fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.set_xticks(hs)
        ax.set_ylim(bottom=0)
    ax_m.legend(loc="best", fontsize=8.5, frameon=False)
    ax_o.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    res = stack.layers[0].manipulation.resolution
    fig.suptitle(f"Inverse-reachability areas of {stack.robot} against the target height "
                 f"({len(hs)} layers, {100 * res:.0f} cm cells)", fontsize=11)
    return fig


# ------------------------------------------------------------- Fig. 5: problem types


@dataclass(frozen=True)
class ProblemCase:
    """One panel of :func:`plot_problem_types`.

    Attributes:
        reach_map: Maps of the (variant) robot.
        r: TROI radius [m].
        mpoi_offset: MPOI minus TROI centre in B [m] (as
            :func:`reachmap.analysis.problem_types.classify`).
        label: What was changed, e.g. ``"camera fx = fy = 3000 px"``.
        expected: The type the parameters were chosen for (shown if the classifier
            disagrees), or None.
    """

    reach_map: ReachMap
    r: float
    mpoi_offset: tuple[float, float] = (0.0, 0.0)
    label: str = ""
    expected: str | None = None


@dataclass(frozen=True)
class Variant:
    """A parameter change of the built-in robot (see :data:`PROBLEM_TYPE_VARIANTS`).

    Attributes:
        label: Human-readable description.
        camera: Overrides of the TOML ``[camera]`` table (e.g. ``{"fx": 3000.0}``).
        task: Overrides of the TOML ``[task]`` table (e.g. ``{"delta": 0.1}``).
        torch: Overrides of :class:`reachmap.model.urdfgen.TorchSpec` (e.g. ``{"length": 1.5}``).
        mpoi_offset: MPOI minus TROI centre in B [m].
    """

    label: str
    camera: dict[str, float] = field(default_factory=dict)
    task: dict[str, float] = field(default_factory=dict)
    torch: dict[str, float] = field(default_factory=dict)
    mpoi_offset: tuple[float, float] = (0.0, 0.0)


PROBLEM_TYPE_VARIANTS: dict[str, Variant] = {
    "I": Variant("far-sighted (telephoto) camera: fx = fy = 3000 px (24° x 14° field of view)",
                 camera={"fx": 3000.0, "fy": 3000.0}),
    "II": Variant("the default robot (D435 colour, fx = fy = 924 px, δ = 0.25, 0.30 m torch)"),
    "III": Variant("near-sighted wide-angle camera fx = fy = 600 px (94° x 62°) looking at "
                   "right angles to a 1.5 m torch", camera={"fx": 600.0, "fy": 600.0},
                   torch={"length": 1.5, "camera_pitch_deg": 90.0}),
    "IV": Variant("the default robot, MPOI 2.5 m ahead of the TROI centre (stale prescan)",
                  mpoi_offset=(2.5, 0.0)),
}
"""Parameter sets of the built-in ``spot_z1`` for which the classifier reports Types I-IV
for r = 0.25 m (checked on 3, 4, 5 and 6 cm grids; notebooks/problem_types.ipynb, run by
the tests, asserts it, and tools/make_figures.py refuses to draw a wrong label)."""


def _toml_with(text: str, updates: dict[tuple[str, str], Any]) -> str:
    """TOML text with ``key = value`` lines replaced, keyed by (table, key) ("" = top)."""
    out, table, done = [], "", set()
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("[") and s.endswith("]"):
            table = s.strip("[]").strip()
        mt = re.match(r"^(\s*)([A-Za-z0-9_]+)\s*=", line)
        if mt and (table, mt.group(2)) in updates:
            key = (table, mt.group(2))
            line = f"{mt.group(1)}{mt.group(2)} = {updates[key]!r}"
            done.add(key)
        out.append(line)
    missing = set(updates) - done
    if missing:
        raise InputError("robot TOML has no key(s) "
                         + ", ".join(f"[{t}] {k}" for t, k in sorted(missing)))
    return "\n".join(out) + "\n"


def build_variant_map(variant: Variant | None = None, *, r: float = 0.25,
                      resolution: float = 0.04, n_samples: int = 30_000,
                      seed: int = 1) -> ReachMap:
    """Build a small real map of ``spot_z1`` with the parameter changes of ``variant``.

    The changed URDF (torch, camera mount) is generated with
    :func:`reachmap.model.urdfgen.spot_z1_urdf` and the changed TOML text is stored in the map,
    so the map records exactly which robot it describes.

    Args:
        variant: The change (None: the default robot).
        r: The single TROI radius of the R_o layer [m].
        resolution: Cell size [m].
        n_samples: Forward samples of the builder.
        seed: Random seed of the builder.
    """
    from reachmap.builder import BuildConfig, build_maps
    from reachmap.config import GridConfig
    from reachmap.io.hdf5 import robot_sha256
    from reachmap.model.registry import read_robot, robot_from_texts
    from reachmap.model.urdfgen import SpotSpec, TorchSpec, spot_z1_urdf

    v = variant or Variant("default")
    src = read_robot("spot_z1")
    if v.torch:
        urdf = spot_z1_urdf(SpotSpec(body_height=src.config.body_height), TorchSpec(**v.torch))
    else:
        urdf = src.urdf_text
    upd: dict[tuple[str, str], Any] = {("camera", k): float(val) for k, val in v.camera.items()}
    upd.update({("task", k): float(val) for k, val in v.task.items()})
    toml = _toml_with(src.toml_text, upd) if upd else src.toml_text
    robot = robot_from_texts(urdf, toml, where="variant")
    cfg = BuildConfig(grid=GridConfig(resolution=resolution, r_min=r, r_max=r, r_step=0.01),
                      n_samples=n_samples, seed=seed)
    return build_maps(robot, urdf, toml, robot_sha256(urdf, toml), cfg)


def problem_type_cases(r: float = 0.25, resolution: float = 0.04, *,
                       default_map: ReachMap | None = None, n_samples: int = 30_000,
                       progress: Callable[[str], None] | None = None) -> list[ProblemCase]:
    """The four cases of :data:`PROBLEM_TYPE_VARIANTS`, each on a real map built here.

    Args:
        r: TROI radius [m].
        resolution: Cell size of the maps built here [m].
        default_map: Map of the default robot used for Types II and IV (e.g. the full
            maps/spot_z1.h5); built at ``resolution`` when None.
        n_samples: Forward samples of each build.
        progress: Called with the type name before each build.
    """
    cases = []
    base = default_map
    for name, v in PROBLEM_TYPE_VARIANTS.items():
        if v.camera or v.task or v.torch:
            if progress:
                progress(name)
            mp = build_variant_map(v, r=r, resolution=resolution, n_samples=n_samples)
        else:
            if base is None:
                if progress:
                    progress(name)
                base = build_variant_map(None, r=r, resolution=resolution,
                                         n_samples=n_samples)
            mp = base
        cases.append(ProblemCase(mp, r, v.mpoi_offset, v.label, name))
    return cases


def _offset_grids(x: np.ndarray, y: np.ndarray, fo: np.ndarray, fm: np.ndarray,
                  di: int, dj: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Grids of F_o and of {p : p + offset in F_m} on a grid extended to hold both."""
    h = float(x[1] - x[0])
    nx, ny = fo.shape
    pi0, pi1 = max(0, di), max(0, -di)  # cells added below / above along x
    pj0, pj1 = max(0, dj), max(0, -dj)
    xe = np.concatenate([x[0] - h * np.arange(pi0, 0, -1), x, x[-1] + h * np.arange(1, pi1 + 1)])
    ye = np.concatenate([y[0] - h * np.arange(pj0, 0, -1), y, y[-1] + h * np.arange(1, pj1 + 1)])
    foe = np.zeros((len(xe), len(ye)), dtype=bool)
    fme = np.zeros_like(foe)
    foe[pi0:pi0 + nx, pj0:pj0 + ny] = fo
    # p in the shifted set iff p + offset is an F_m cell: F_m shifted by -offset
    fme[pi0 - di:pi0 - di + nx, pj0 - dj:pj0 - dj + ny] = fm
    return xe, ye, foe, fme


def plot_problem_types(cases: Sequence[ProblemCase]) -> Figure:
    """Paper Fig. 5: R_o(TROI) and R_m(MPOI) of each case, labelled by the classifier.

    Each panel shows the world around a TROI at the origin for body yaw 0 (body heading
    +x): the body positions from which the camera sees the TROI (R_o) and from which the
    torch can flame the MPOI (R_m, centred on the MPOI), with the classifier's verdict.

    Args:
        cases: One to four :class:`ProblemCase` (typically :func:`problem_type_cases`).
    """
    from reachmap.analysis.problem_types import classify

    if not 1 <= len(cases) <= 4:
        raise InputError(f"plot_problem_types takes 1 to 4 cases, got {len(cases)}")
    n = len(cases)
    ncols = 2 if n > 1 else 1
    nrows = int(math.ceil(n / ncols))
    fig = _new_figure((6.4 * ncols, 6.0 * nrows + 0.8))
    axs = fig.subplots(nrows, ncols, squeeze=False).ravel()
    results: list[ProblemType] = []
    for k, (ax, case) in enumerate(zip(axs, cases, strict=False)):
        m = case.reach_map
        om, mm = m.observation, m.manipulation
        try:
            layer = om.layer_for_radius(float(case.r))
        except ValueError as err:
            raise InputError(str(err)) from err
        pt = classify(m, float(case.r), case.mpoi_offset)
        results.append(pt)
        h = mm.resolution
        di, dj = int(round(case.mpoi_offset[0] / h)), int(round(case.mpoi_offset[1] / h))
        xe, ye, fo, fm = _offset_grids(mm.x, mm.y, np.asarray(om.feasible[layer], bool),
                                       np.asarray(mm.feasible, bool), di, dj)
        tr = _world_image_transform((0.0, 0.0), 0.0)
        _imshow_grid(ax, xe, ye, _composite(fo, fm), transform=tr)

        def to_w(seg: np.ndarray) -> np.ndarray:
            return -seg

        for f, (co, ci) in ((fo, (RO_OUT, RO_IN)), (fm, (RM_OUT, RM_IN))):
            ob, ib = boundaries(xe, ye, f)
            _draw_lines(ax, ob, co, xf=to_w)
            _draw_lines(ax, ib, ci, xf=to_w)
        rk = float(om.r[layer])
        ax.add_patch(Circle((0.0, 0.0), rk, facecolor=TROI_COLOR, alpha=0.35,
                            edgecolor=TROI_COLOR, lw=1.5, zorder=5))
        mp = np.array([di * h, dj * h])
        ax.plot(*mp, marker="*", color=MPOI_COLOR, mec="k", mew=0.6, ms=14, zorder=7,
                ls="none")
        box = _bbox(-_cell_points(xe, ye, fo | fm), np.array([[rk, rk], [-rk, -rk]]))
        _set_limits(ax, box, 0.15)
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("world x [m] (body yaw 0: heading +x)")
        ax.set_ylabel("world y [m]")
        cam = m.config.get("camera", {})
        task = m.config.get("task", {})
        lines = [f"({'abcd'[k]}) classifier: Type {pt.type}"
                 + (f"  (chosen for Type {case.expected})"
                    if case.expected and case.expected != pt.type else ""),
                 _wrap(case.label or m.robot, 72),
                 f"R_o {pt.area_o:.2f} m², R_m {mm.area():.2f} m², overlap "
                 f"{pt.area_overlap:.2f} m²; fx = {cam.get('fx', float('nan')):g} px, "
                 f"δ = {task.get('delta', float('nan')):g}; {100 * h:g} cm cells"]
        ax.set_title("\n".join(lines), fontsize=9,
                     color="k" if not case.expected or case.expected == pt.type else "#b00000")
    for ax in axs[n:]:
        ax.set_visible(False)
    handles = [
        Patch(facecolor=RO_FILL, label="R_o(TROI) only"),
        Patch(facecolor=RM_FILL, label="R_m(MPOI) only"),
        Patch(facecolor=OVERLAP_FILL, label="R_o ∩ R_m"),
        Line2D([], [], color=RO_OUT, label="R_o outer boundary"),
        Line2D([], [], color=RO_IN, label="R_o inner boundary"),
        Line2D([], [], color=RM_OUT, label="R_m outer boundary"),
        Line2D([], [], color=RM_IN, label="R_m inner boundary"),
        Patch(facecolor=TROI_COLOR, alpha=0.35, edgecolor=TROI_COLOR, label="TROI"),
        Line2D([], [], marker="*", color=MPOI_COLOR, mec="k", ms=12, ls="none", label="MPOI"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=5, fontsize=8.5,
               frameon=False)
    robots = sorted({c.reach_map.robot for c in cases})
    radii = sorted({float(c.r) for c in cases})
    fig.suptitle(f"CAPM problem types (paper Fig. 5) from real maps of {', '.join(robots)} "
                 f"with one parameter changed, labelled by the classifier; TROI r = "
                 f"{', '.join(f'{v:g}' for v in radii)} m", fontsize=11)
    return fig


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) or text


# --------------------------------------------------------------------- the planners


def _regions_of(source: ReachMap | Regions) -> Regions:
    from reachmap.planning import MapRegions, Regions

    if isinstance(source, ReachMap):
        return MapRegions(source)
    if isinstance(source, Regions):
        return source
    raise InputError("plot_plan needs a ReachMap or planning Regions")


def _region_layer(ax: Any, regions: Regions, which: str, target: Sequence[float],
                  yaw: float, r: float, color: str, edge: str, inner: str) -> None:
    """Fill and boundaries of R_o(target) or R_m(target) in the world at body yaw."""
    from reachmap.planning import MapRegions, RingRegions

    if isinstance(regions, MapRegions):
        m = regions.map
        g = m.manipulation
        if which == "o":
            f = np.asarray(m.observation.feasible[regions.layer(r)], dtype=bool)
        else:
            f = np.asarray(g.feasible, dtype=bool)
        _imshow_grid(ax, g.x, g.y, _rgba(f, color, 0.55),
                     transform=_world_image_transform(target, yaw))
        ob, ib = boundaries(g.x, g.y, f)

        def to_w(seg: np.ndarray) -> np.ndarray:
            return body_positions_world(seg, target, yaw)

        _draw_lines(ax, ob, edge, lw=1.2, xf=to_w)
        _draw_lines(ax, ib, inner, lw=1.2, xf=to_w)
    elif isinstance(regions, RingRegions):
        a, b = (regions.ro_in, regions.ro_out) if which == "o" else (regions.rm_in,
                                                                     regions.rm_out)
        from matplotlib.patches import Wedge

        ax.add_patch(Wedge(tuple(target[:2]), b, 0, 360, width=b - a, facecolor=color,
                           alpha=0.55, edgecolor="none", zorder=1))
        ax.add_patch(Circle(tuple(target[:2]), b, fill=False, edgecolor=edge, lw=1.2,
                            zorder=3))
        if a > 0:
            ax.add_patch(Circle(tuple(target[:2]), a, fill=False, edgecolor=inner, lw=1.2,
                                zorder=3))


def _region_extent(regions: Regions, which: str, target: Sequence[float], yaw: float,
                   r: float) -> np.ndarray:
    from reachmap.planning import MapRegions, RingRegions

    if isinstance(regions, MapRegions):
        g = regions.map.manipulation
        f = (regions.map.observation.feasible[regions.layer(r)] if which == "o"
             else g.feasible)
        pts = _cell_points(g.x, g.y, np.asarray(f, bool))
        if len(pts) == 0:
            return np.zeros((0, 2))
        return body_positions_world(np.array([[pts[:, 0].min(), pts[:, 1].min()],
                                              [pts[:, 0].min(), pts[:, 1].max()],
                                              [pts[:, 0].max(), pts[:, 1].min()],
                                              [pts[:, 0].max(), pts[:, 1].max()]]),
                                    target, yaw)
    if isinstance(regions, RingRegions):
        b = regions.ro_out if which == "o" else regions.rm_out
        t = np.asarray(target[:2], float)
        return np.array([t - b, t + b])
    return np.zeros((0, 2))


def plot_plan(source: ReachMap | Regions, start: Sequence[float], troi: Sequence[float],
              end: Sequence[float], *, mpoi: Sequence[float] | None = None,
              robot: RobotModel | None = None, n_samples: int = 300, seed: int = 0,
              algorithms: Sequence[str] = ("a", "b", "c"),
              planner_kwargs: dict[str, Any] | None = None) -> Figure:
    """The key states of the planners side by side, one panel per algorithm.

    Each panel: the TROI, MPOI samples of the planner's MPOI model, R_o(TROI) at the body
    yaw of k1 and R_m(X_w) at the body yaw of k3 (for maps both depend on the yaw), the key
    states x_b,0, x_b,k1, x_b,k3 (planned lower-branch pose) and x_b,kmax with body outlines
    and heading arrows, the path to k1 and both branches after the close-up view: act in
    place (k1 -> kmax, probability p) and reposition (k1 -> k3 -> kmax, 1 - p). Alg. a has
    no close-up view and flames X_w from k1. With ``mpoi`` (an observed MPOI) the pose the
    run-time policy (``replan``) acts from is marked too.

    Args:
        source: A ReachMap (planned with MapRegions) or planning Regions (maps or rings).
        start, end: x_b,0 and x_b,kmax (x, y, yaw) [m, m, rad].
        troi: (x_w, y_w, r_w) [m].
        mpoi: Observed MPOI (x, y) [m], optional.
        robot: For the body outlines; rebuilt from the map when None.
        n_samples: MPOI samples drawn from the planner's MPOI model.
        seed: Random seed of the samples.
        algorithms: Subset of ("a", "b", "c").
        planner_kwargs: Passed to :func:`reachmap.planning.make_planner` (cost, mpoi, search).

    Raises:
        InputError: Malformed poses or TROI, unknown algorithm.
        InfeasibleProblem: A region is empty.
    """
    from reachmap.planning import MapRegions, make_planner

    regions = _regions_of(source)
    algs = tuple(algorithms)
    bad = [a for a in algs if a not in ("a", "b", "c")]
    if bad or not algs:
        raise InputError(f"algorithms must be a non-empty subset of a, b, c; got {algs!r}")
    if isinstance(regions, MapRegions):
        robot = robot_for_map(regions.map, robot)
        who = regions.map.robot
    else:
        d = regions.describe()
        who = (f"rings R_o [{d['ro_in']:g}, {d['ro_out']:g}] m, R_m [{d['rm_in']:g}, "
               f"{d['rm_out']:g}] m")
    polys = body_footprint(robot)
    planners = {a: make_planner(a, regions, **(planner_kwargs or {})) for a in algs}
    plans: dict[str, Plan] = {a: planners[a].plan(start, troi, end) for a in algs}
    t = plans[algs[0]].troi
    rng = np.random.default_rng(seed)
    samples = planners[algs[0]].mpoi.sample(rng, t[:2], float(t[2]), int(n_samples))

    boxes = []
    for a in algs:
        pl = plans[a]
        boxes += [_region_extent(regions, "o", t[:2], float(pl.k1[2]), float(t[2])),
                  _region_extent(regions, "m", t[:2], float(pl.k3[2]), float(t[2])),
                  np.array([pl.start[:2], pl.k1[:2], pl.k3[:2], pl.kmax[:2]])]
    box = _bbox(*[b for b in boxes if len(b)])
    margin = 0.45
    dx, dy = box[1] - box[0] + 2 * margin, box[3] - box[2] + 2 * margin
    panel_w = 5.6 if len(algs) > 1 else 8.0
    fig = _new_figure((panel_w * len(algs), panel_w * dy / dx + 2.2))
    axs = fig.subplots(1, len(algs), squeeze=False, sharex=True, sharey=True)[0]
    names = {"a": "a: deterministic", "b": "b: decoupled", "c": "c: CAPM"}
    label_box = dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor="none", alpha=0.8)
    for ax, a in zip(axs, algs, strict=True):
        pl = plans[a]
        _region_layer(ax, regions, "o", t[:2], float(pl.k1[2]), float(t[2]), RO_FILL, RO_OUT,
                      RO_IN)
        _region_layer(ax, regions, "m", t[:2], float(pl.k3[2]), float(t[2]), RM_FILL, RM_OUT,
                      RM_IN)
        ax.plot(samples[:, 0], samples[:, 1], ".", color="#555555", ms=1.6, alpha=0.5,
                zorder=5)
        ax.add_patch(Circle((t[0], t[1]), t[2], facecolor=TROI_COLOR, alpha=0.25,
                            edgecolor=TROI_COLOR, lw=1.8, zorder=6))
        x0, k1, k3, km = pl.start, pl.k1, pl.k3, pl.kmax
        ax.plot([x0[0], k1[0]], [x0[1], k1[1]], "-", color="k", lw=2.0, zorder=7)
        if a == "a":
            ax.plot([k1[0], km[0]], [k1[1], km[1]], "-", color="#1f77b4", lw=2.0, zorder=7)
        else:
            ax.plot([k1[0], km[0]], [k1[1], km[1]], "--", color="#1f77b4", lw=2.0, zorder=7)
            ax.plot([k1[0], k3[0], km[0]], [k1[1], k3[1], km[1]], "-.", color="#ff7f0e",
                    lw=2.0, zorder=7)
        states = [(x0, "x0", "#7f7f7f", (0, 16)), (km, "kmax", "#7f7f7f", (0, 16)),
                  (k1, "k1", "k", (0, -22))]
        if a != "a":
            states.append((k3, "k3", "#c85a00", (0, 16)))
        for pose, lab, col, off in states:
            _draw_footprint(ax, polys, pose, color=col, lw=1.3, arrow=True, zorder=8)
            ax.annotate(lab, (pose[0], pose[1]), xytext=off, textcoords="offset points",
                        fontsize=9, color=col, zorder=11, fontweight="bold", ha="center",
                        va="center", bbox=label_box)
        if mpoi is not None:
            run = planners[a].replan(pl, np.asarray(mpoi, float))
            ax.plot(mpoi[0], mpoi[1], marker="*", color=MPOI_COLOR, mec="k", ms=14, zorder=10,
                    ls="none")
            fp = run.flame_pose
            _draw_footprint(ax, polys, fp, color="#d62728", lw=1.6, ls="--", arrow=True,
                            zorder=9)
            ex = (f"\nobserved MPOI: {'acts in place at k1' if run.in_place else 'repositions'}"
                  f", c = {run.energy:.2f}")
        else:
            ex = ""
        if a == "a":
            sub = f"flames X_w from k1 (no close-up view); c = {pl.expected_energy:.2f}"
        else:
            sub = (f"p(k1) = {pl.p:.2f}, E[c] = {pl.expected_energy:.2f} "
                   f"(c0 {pl.c0:.2f}, c_u {pl.cu:.2f}, c_l {pl.cl:.2f})")
        ax.set_title(f"{names[a]}\n{sub}{ex}", fontsize=9.5)
        ax.set_xlabel("world x [m]")
        ax.grid(True, alpha=0.3)
        ax.set_aspect("equal", adjustable="box")
    axs[0].set_ylabel("world y [m]")
    for ax in axs:
        ax.set_xlim(box[0] - margin, box[1] + margin)
        ax.set_ylim(box[2] - margin, box[3] + margin)
    handles = [
        Patch(facecolor=TROI_COLOR, alpha=0.3, edgecolor=TROI_COLOR, label="TROI"),
        Line2D([], [], marker=".", color="#555555", ls="none", ms=6,
               label=f"MPOI samples (n = {n_samples})"),
        Patch(facecolor=RO_FILL, alpha=0.55, label="R_o(TROI) at the yaw of k1"),
        Patch(facecolor=RM_FILL, alpha=0.55, label="R_m(X_w) at the yaw of k3"),
        Line2D([], [], color="k", lw=2, label="x0 → k1 (close-up view)"),
        Line2D([], [], color="#1f77b4", lw=2, ls="--", label="upper branch: act in place, "
                                                              "k1 → kmax (p)"),
        Line2D([], [], color="#ff7f0e", lw=2, ls="-.", label="lower branch: reposition, "
                                                              "k1 → k3 → kmax (1 − p)"),
        Patch(facecolor="none", edgecolor=BODY_EDGE, label="body outline, arrow: heading"),
    ]
    if mpoi is not None:
        handles += [Line2D([], [], marker="*", color=MPOI_COLOR, mec="k", ms=12, ls="none",
                           label="observed MPOI"),
                    Patch(facecolor="none", edgecolor="#d62728", ls="--",
                          label="pose the tool acts from (replan)")]
    fig.legend(handles=handles, loc="outside lower center", ncols=4, fontsize=8.5,
               frameon=False)
    p0 = plans[algs[0]]
    cm = p0.cost_model
    fig.suptitle(f"Key states of the three planners on {who}: TROI ({t[0]:.2f}, {t[1]:.2f}) m, "
                 f"r = {t[2]:.2f} m; start ({p0.start[0]:.2f}, {p0.start[1]:.2f}), end "
                 f"({p0.kmax[0]:.2f}, {p0.kmax[1]:.2f}) m\ncost: {cm.metric} d, "
                 f"γ = {cm.gamma:g}, β = {cm.beta:g}; MPOI model Σ = "
                 f"{p0.mpoi_model.to_dict()['sigma2']}·I, "
                 + ("truncated to the TROI" if p0.mpoi_model.truncation == "troi"
                    else "not truncated"), fontsize=11)
    return fig


# ------------------------------------------------------------------- Table II study


def plot_study(result: StudyResult, paper: bool = True) -> Figure:
    """Table II of a study (:func:`reachmap.planning.study.run_study`) as a figure.

    Left: the table (success rate over all 5N instances, Avg(c) per path length, η_bc).
    Right: Avg(c) against the path length for the algorithms and, below, η_bc per path
    length; with ``paper`` the published Table II values as faint dashed lines and a
    second table for comparison.
    """
    from reachmap.planning.study import PAPER_TABLE_II

    algs = result.algorithms
    ls = [float(v) for v in result.path_lengths]
    has_bc = "b" in algs and "c" in algs
    fig = _new_figure((13.0, 6.0))
    gs = fig.add_gridspec(2, 2, width_ratios=[1.0, 1.15], height_ratios=[3.0, 1.1])
    ax_t = fig.add_subplot(gs[:, 0])
    ax = fig.add_subplot(gs[0, 1] if has_bc else gs[:, 1])
    ax_e = fig.add_subplot(gs[1, 1], sharex=ax) if has_bc else None
    names = {"a": "a: deterministic", "b": "b: decoupled", "c": "c: CAPM"}
    colors = {"a": "#1f77b4", "b": "#ff7f0e", "c": "#2ca02c"}

    rows = [[a, f"{100 * result.success_rate(a):.1f}"]
            + [f"{v:.2f}" for v in result.avg_cost(a)] for a in algs]
    if has_bc:
        rows.append(["η_bc", ""] + [f"{v:.3f}" for v in result.eta_bc()])
    ax_t.axis("off")
    heads = ["Alg.", "%"] + [f"{v:g}" for v in ls]
    widths = [0.13, 0.13] + [0.74 / len(ls)] * len(ls)
    top = [0.52, 0.40] if paper else [0.1, 0.8]
    tab = ax_t.table(cellText=rows, colLabels=heads, colWidths=widths, cellLoc="center",
                     bbox=[0.0, top[0], 1.0, top[1]])
    tab.auto_set_font_size(False)
    tab.set_fontsize(9.5)
    ax_t.text(0.5, top[0] + top[1] + 0.03, "this run", transform=ax_t.transAxes,
              ha="center", fontsize=10, fontweight="bold")
    if paper:
        pr = [[a, f"{PAPER_TABLE_II['success_pct'][a]}"]
              + [f"{v:.2f}" for v in PAPER_TABLE_II["avg_cost"][a]] for a in algs]
        pr.append(["η_bc", ""] + [f"{v:.2f}" for v in PAPER_TABLE_II["eta_bc"]])
        heads_p = ["Alg.", "%"] + [f"{v:g}" for v in PATH_LENGTHS_PAPER]
        widths_p = [0.13, 0.13] + [0.74 / len(PATH_LENGTHS_PAPER)] * len(PATH_LENGTHS_PAPER)
        t2 = ax_t.table(cellText=pr, colLabels=heads_p, colWidths=widths_p, cellLoc="center",
                        bbox=[0.0, 0.0, 1.0, 0.40])
        t2.auto_set_font_size(False)
        t2.set_fontsize(9)
        for cell in t2.get_celld().values():
            cell.set_text_props(color="#555555")
        ax_t.text(0.5, 0.43, "the paper (Table II, its own energy units)",
                  transform=ax_t.transAxes, ha="center", fontsize=10, color="#555555")
    ax_t.set_title("Table II: success % (all runs) and Avg(c) at path length L [m]",
                   fontsize=10)

    for a in algs:
        ax.plot(ls, result.avg_cost(a), "o-", color=colors[a], lw=2,
                label=f"{names[a]} (success {100 * result.success_rate(a):.1f}%)")
        if paper and len(ls) == len(PATH_LENGTHS_PAPER):
            ax.plot(PATH_LENGTHS_PAPER, PAPER_TABLE_II["avg_cost"][a], "x--", color=colors[a],
                    lw=1, alpha=0.45, label=f"paper Table II, {a}")
    ax.set_ylabel("Avg(c) [energy units]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8.5, frameon=False)
    ax.set_title("Avg(c) against path length", fontsize=10)
    ax.set_xticks(ls)
    if ax_e is not None:
        eta = result.eta_bc()
        w = 0.35 * (min(np.diff(ls)) if len(ls) > 1 else 1.0)
        ax_e.bar(ls, eta, width=w, color=colors["c"], alpha=0.75, label="η_bc, this run")
        if paper and len(ls) == len(PATH_LENGTHS_PAPER):
            ax_e.plot(PATH_LENGTHS_PAPER, PAPER_TABLE_II["eta_bc"], "x--", color="#555555",
                      lw=1, label="η_bc, paper")
        for xv, e in zip(ls, eta, strict=True):  # at the foot of the bars: clear of the line
            ax_e.annotate(f"{e:.3f}", (xv, 0.0), textcoords="offset points", xytext=(0, 3),
                          ha="center", va="bottom", fontsize=8, zorder=5,
                          bbox=dict(boxstyle="round,pad=0.12", facecolor="white",
                                    edgecolor="none", alpha=0.85))
        top = max([float(np.max(eta))] + (list(PAPER_TABLE_II["eta_bc"]) if paper else []))
        ax_e.set_ylim(min(0.0, float(np.min(eta)) * 1.2), 1.35 * max(top, 1e-3))
        ax_e.set_ylabel("η_bc [-]")
        ax_e.grid(True, alpha=0.3)
        ax_e.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8.5, frameon=False)
        ax_e.set_xlabel("path length L [m]")
        ax_e.set_title("energy saving of CAPM over decoupled: η_bc = (Avg_b − Avg_c) / Avg_c",
                       fontsize=9.5)
        ax.tick_params(labelbottom=False)
    else:
        ax.set_xlabel("path length L [m]")
    p = result.params
    reg = p.get("regions", {})
    if reg.get("kind") == "rings":
        where = (f"rings R_o [{reg['ro_in']:g}, {reg['ro_out']:g}] m, R_m [{reg['rm_in']:g}, "
                 f"{reg['rm_out']:g}] m")
    else:
        where = f"maps of {reg.get('robot', '?')}"
    cm = p.get("cost_model", {})
    mp = p.get("mpoi_model", {})
    fig.suptitle(f"Table II study on {where}: N = {p.get('n')} TROIs × {len(ls)} path lengths, "
                 f"seed {p.get('seed')}, r_w ∈ [{p.get('r_min')}, {p.get('r_max')}] m, "
                 f"{p.get('workspace')} m workspace\ncost: {cm.get('metric')} d, "
                 f"γ = {cm.get('gamma')}, β = {cm.get('beta')}; MPOI Σ = {mp.get('sigma2')}·I "
                 f"({mp.get('truncation')}); success verified by {p.get('verifier')}",
                 fontsize=10.5)
    return fig


PATH_LENGTHS_PAPER = (2.75, 3.25, 3.75, 4.25, 4.75)
