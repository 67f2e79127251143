"""Bring your own robot: URDFs from packages, tools and cameras added to the URDF, the body
height computed, the joints every TOML must account for (issue 22, item 1).

* :func:`resolve_urdf_path`: ``urdf = "..."`` of a TOML, a path relative to the TOML, a
  ``package://NAME/PATH`` URI or ``NAME:PATH`` (PATH inside the package's share folder,
  the folder ``package://NAME/`` points to; see :func:`package_share_dir`).
* :func:`collision_package_dirs`: the folders Pinocchio needs to resolve the
  ``package://`` URIs of the collision meshes.
* :func:`apply_mounts`: the *effective URDF*: the URDF text with the ``[tool]`` (a link with
  a collision cylinder, and its tip frame) and the ``[camera]`` mount (its optical frame,
  optionally a collision box) added as XML elements (ElementTree).
* :func:`chain_joints`, :func:`unlisted_joints`: which movable joints are on the chains from
  ``arm_mount`` to the tool and the camera; the others must be locked.
* :func:`lowest_points`: the lowest point [m] of every collision shape fixed to the body
  (boxes, spheres, cylinders, capsules, cones, ellipsoids exactly; meshes by their
  vertices): ``body_height = "auto"`` puts the lowest one on z = 0.
* :func:`resolved_toml`: the TOML text a map stores with the effective URDF: numeric body
  height, the added frames named, every locked joint listed; so a map needs no package
  look-up for its mounts and is rebuilt from its own two texts.

Nothing here builds a :class:`~reachmap.model.robot.RobotModel`; ``build_robot`` and
``resolve_robot`` in :mod:`reachmap.model.robot` put the pieces together.
"""

from __future__ import annotations

import json
import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from reachmap.config import RobotConfig
from reachmap.errors import ConfigError, FrameNotFound, RobotModelError

# "NAME:PATH" (NAME a distribution/package name, not a one-letter Windows drive)
_PKG_SPEC = re.compile(r"^([A-Za-z0-9][A-Za-z0-9_.\-]+):(?!//)(.+)$")


# ------------------------------------------------------------------ packages and paths

def _share_in_record(dist: metadata.Distribution, name: str) -> list[Path]:
    """Folders ``.../share/NAME`` named by the files a distribution installed."""
    for f in dist.files or ():
        parts = Path(str(f)).parts
        for k in range(len(parts) - 1):
            if parts[k] == "share" and parts[k + 1] == name:
                return [Path(str(dist.locate_file(Path(*parts[:k + 2]))))]
    return []


def package_share_dir(name: str) -> Path:
    """The share folder of package ``name``: the folder ``package://name/`` points to.

    Looked up, in order: an installed Python distribution ``name`` (importlib.metadata)
    that ships ``share/name`` (cmeel wheels such as example-robot-data: under
    ``cmeel.prefix/share``; or plain ``share/``), then the folders of ``ROS_PACKAGE_PATH``
    (a folder ``name`` in one of them) and ``AMENT_PREFIX_PATH`` (``PREFIX/share/name``).

    Raises:
        RobotModelError: none of them has it.
    """
    cands: list[Path] = []
    try:
        dist = metadata.distribution(name)
    except metadata.PackageNotFoundError:
        dist = None
    if dist is not None:
        for rel in (f"cmeel.prefix/share/{name}", f"share/{name}"):
            cands.append(Path(str(dist.locate_file(rel))))
        if not any(c.is_dir() for c in cands):
            cands += _share_in_record(dist, name)
    for d in filter(None, os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep)):
        cands += [Path(d) / name, Path(d)] if Path(d).name == name else [Path(d) / name]
    for d in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        cands.append(Path(d) / "share" / name)
    for c in cands:
        if c.is_dir() and c.name == name:
            return c
    raise RobotModelError(
        f"package {name!r} not found (no installed distribution with a share/{name} folder, "
        f"none on ROS_PACKAGE_PATH or AMENT_PREFIX_PATH); install it, e.g. `pip install "
        f"{name}`")


def parse_urdf_spec(spec: str) -> tuple[str | None, str]:
    """``(package, path)`` of a TOML's ``urdf`` value: ``("NAME", "PATH")`` for
    ``NAME:PATH`` or ``package://NAME/PATH``, ``(None, spec)`` for a file path."""
    if spec.startswith("package://"):
        rest = spec[len("package://"):]
        name, _, path = rest.partition("/")
        if not name or not path:
            raise ConfigError(f"urdf {spec!r}: expected package://NAME/PATH")
        return name, path
    m = _PKG_SPEC.match(spec)
    if m and not Path(spec).exists():
        return m.group(1), m.group(2)
    return None, spec


def resolve_urdf_path(spec: str, toml_dir: Path | str = ".") -> Path:
    """The file a TOML's ``urdf`` value names.

    * ``"my_robot.urdf"``: relative to the TOML's folder ``toml_dir`` (or absolute);
    * ``"NAME:PATH"`` or ``"package://NAME/PATH"``: PATH inside the share folder of package
      NAME (:func:`package_share_dir`), e.g.
      ``"example-robot-data:robots/ur_description/urdf/ur5_robot.urdf"``. If that file
      does not exist, a PATH that is the unique ending of a ``.urdf`` file in the share
      folder is accepted too (``"example-robot-data:tiago_description/robots/tiago.urdf"``,
      the issue's form), and so is PATH relative to the share folder's parent
      (``"example-robot-data:example-robot-data/robots/..."``).

    Raises:
        ConfigError: no such file (the message names the file looked for).
    """
    pkg, path = parse_urdf_spec(spec)
    if pkg is None:
        p = Path(path)
        p = p if p.is_absolute() else Path(toml_dir) / p
        if not p.is_file():
            raise ConfigError(f"urdf {spec!r}: no file {p.resolve()}")
        return p.resolve()
    try:
        share = package_share_dir(pkg)
    except RobotModelError as err:
        raise ConfigError(f"urdf {spec!r}: {err}") from err
    for p in (share / path, share.parent / path):
        if p.is_file():
            return p.resolve()
    ending = Path(path).as_posix().strip("/")
    hits = [p for p in share.rglob(Path(path).name)
            if p.is_file() and p.as_posix().endswith("/" + ending)]
    if len(hits) == 1:
        return hits[0].resolve()
    if len(hits) > 1:
        shown = ", ".join(f"{pkg}:{h.relative_to(share).as_posix()}" for h in hits[:4])
        raise ConfigError(f"urdf {spec!r} is ambiguous; valid: {shown}")
    raise ConfigError(f"urdf {spec!r}: no file {path} in package {pkg!r} (its share folder "
                      f"is {share}; the path is relative to it)")


def urdf_spec_relative(path: Path, toml_dir: Path) -> str:
    """How a TOML in ``toml_dir`` names the URDF file ``path``: ``NAME:PATH`` when the file
    lies in the share folder of an installed package NAME known to :func:`package_share_dir`
    through its ``share/NAME`` parent, else a path relative to the TOML's folder (absolute
    when there is no relative one)."""
    path = path.resolve()
    parts = path.parts
    for k in range(len(parts) - 2, 0, -1):
        if parts[k - 1] == "share":
            name = parts[k]
            try:
                if package_share_dir(name).resolve() == Path(*parts[:k + 1]):
                    return f"{name}:{Path(*parts[k + 1:]).as_posix()}"
            except RobotModelError:
                pass
            break
    try:
        return Path(os.path.relpath(path, toml_dir.resolve())).as_posix()
    except ValueError:
        return str(path)


def _parse_xml(urdf_text: str) -> ET.Element:
    try:
        return ET.fromstring(urdf_text, parser=ET.XMLParser(
            target=ET.TreeBuilder(insert_comments=True)))
    except ET.ParseError as err:
        raise RobotModelError(f"the URDF is not valid XML: {err}") from err


def collision_meshes(urdf_text: str) -> list[str]:
    """The ``filename`` of every mesh of a ``<collision>`` element, in document order."""
    root = _parse_xml(urdf_text)
    return [m.get("filename", "") for c in root.iter("collision") for m in c.iter("mesh")]


def collision_package_dirs(urdf_text: str, urdf_path: Path | None = None,
                           extra: Iterable[str] = ()) -> list[str]:
    """Folders for Pinocchio's ``package_dirs``: for every package NAME of a
    ``package://NAME/...`` collision mesh, the folder that holds NAME (a parent of the URDF
    file that has a folder NAME, else the parent of :func:`package_share_dir`); the URDF's
    own folder (for relative mesh paths) and ``extra`` come first.

    Raises:
        RobotModelError: a package of a collision mesh is not found (names the mesh).
    """
    out: list[str] = [str(urdf_path.parent)] if urdf_path is not None else []
    out += [str(e) for e in extra]
    done: set[str] = set()
    for fn in collision_meshes(urdf_text):
        if not fn.startswith("package://"):
            continue
        name = fn[len("package://"):].split("/", 1)[0]
        if name in done:
            continue
        done.add(name)
        found = None
        if urdf_path is not None:
            for anc in urdf_path.resolve().parents:
                if (anc / name).is_dir():
                    found = anc
                    break
        if found is None:
            try:
                found = package_share_dir(name).parent
            except RobotModelError as err:
                raise RobotModelError(f"collision mesh {fn}: {err}") from err
        out.append(str(found))
    return list(dict.fromkeys(out))


# ----------------------------------------------------------------------- the mounts

def _num(v: float) -> str:
    """A float as URDF text, exactly (repr round-trips)."""
    return "0" if v == 0 else repr(float(v))


def _vec(v: Iterable[float]) -> str:
    return " ".join(_num(x) for x in v)


def rpy_matrix(rpy: Iterable[float]) -> np.ndarray:
    """URDF's rotation of roll-pitch-yaw (fixed axes x, y, z): Rz(y) Ry(p) Rx(r), (3, 3)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def matrix_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] of a rotation matrix (inverse of :func:`rpy_matrix`)."""
    p = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if abs(math.cos(p)) < 1e-12:  # gimbal lock: put everything into roll
        return (math.atan2(-R[1, 2], R[1, 1]), p, 0.0)
    return (math.atan2(R[2, 1], R[2, 2]), p, math.atan2(R[1, 0], R[0, 0]))


def z_onto(axis: Iterable[float]) -> tuple[float, float, float]:
    """RPY [rad] of a rotation taking +z onto the unit vector ``axis`` (for a URDF cylinder,
    whose axis is z). +x gives (0, pi/2, 0), the built-in torch's."""
    a = np.asarray(list(axis), dtype=float)
    a = a / np.linalg.norm(a)
    if a[2] < -1 + 1e-12:
        return (math.pi, 0.0, 0.0)
    if abs(a[0]) < 1e-15 and abs(a[1]) < 1e-15:
        return (0.0, 0.0, 0.0)
    pitch = math.atan2(math.hypot(a[0], a[1]), a[2])  # about y, then yaw about z
    yaw = math.atan2(a[1], a[0])
    # Rz(yaw) Ry(pitch) takes z onto a
    return matrix_rpy(rpy_matrix((0.0, pitch, yaw)))


def _el(tag: str, **attrs: str) -> ET.Element:
    return ET.Element(tag, attrs)


def _origin(parent: ET.Element, xyz: Iterable[float], rpy: Iterable[float]) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(xyz), rpy=_vec(rpy))


def _fixed(name: str, parent: str, child: str, xyz: Iterable[float],
           rpy: Iterable[float] = (0.0, 0.0, 0.0)) -> ET.Element:
    j = _el("joint", name=name, type="fixed")
    _origin(j, xyz, rpy)
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    return j


def _shape_link(name: str, shape: ET.Element | None, xyz=(0.0, 0.0, 0.0),
                rpy=(0.0, 0.0, 0.0)) -> ET.Element:
    link = _el("link", name=name)
    if shape is None:
        return link
    for tag in ("visual", "collision"):
        el = ET.SubElement(link, tag)
        _origin(el, xyz, rpy)
        g = ET.SubElement(el, "geometry")
        g.append(shape)
    return link


def mount_frames(config: RobotConfig) -> list[str]:
    """The links :func:`apply_mounts` adds for ``config`` (empty without mounts)."""
    out = []
    if config.tool is not None:
        out += [config.tool.name, config.tool.tip_frame]
    if config.camera_mount is not None:
        out.append(config.camera_mount.optical_frame)
    return out


def apply_mounts(urdf_text: str, config: RobotConfig) -> str:
    """The effective URDF: ``urdf_text`` with the config's tool and camera mounts added.

    Tool (``[tool]``): a link ``name`` fixed to ``parent`` at ``xyz``/``rpy`` carrying a
    collision (and visual) cylinder of ``radius`` from its origin to the tip (none for
    radius 0), and a link ``name_tip`` fixed to it at ``length * axis`` (same orientation):
    ``tool_frame``. Camera (``[camera]`` parent/xyz/rpy): a link ``name_optical`` fixed to
    ``parent`` at ``xyz``/``rpy`` (``camera_frame``, z forward, x right, y down), with a
    collision box of ``size`` (depth along z, width along x, height along y) centred at
    ``box_xyz`` when ``size`` is given.

    The text is returned unchanged when the config has no mount (the built-in robots).

    Raises:
        FrameNotFound: a mount's parent link does not exist.
        RobotModelError: an added link or joint name is taken.
    """
    tool, cam = config.tool, config.camera_mount
    if tool is None and cam is None:
        return urdf_text
    root = _parse_xml(urdf_text)
    if root.tag != "robot":
        raise RobotModelError(f"the URDF's root element is <{root.tag}>, not <robot>")
    links = [e.get("name", "") for e in root.findall("link")]
    joints = {e.get("name", "") for e in root.findall("joint")}
    new: list[ET.Element] = []

    def take(link: str, joint: str, key: str) -> None:
        if link in links or link in joints:
            raise RobotModelError(
                f"the URDF already has a link or joint {link!r}; give the mount another "
                f"name ({key} = \"...\")")
        if joint in joints:
            raise RobotModelError(f"the URDF already has a joint {joint!r}; give the mount "
                                  f"another name ({key} = \"...\")")
        links.append(link)

    if tool is not None:
        if tool.parent not in links:
            raise FrameNotFound(tool.parent, links, what="[tool] parent link")
        take(tool.name, f"{tool.name}_mount", "[tool] name")
        take(tool.tip_frame, f"{tool.name}_tip_joint", "[tool] name")
        axis = np.asarray(tool.axis, dtype=float)
        cyl = None
        if tool.radius > 0:
            cyl = _el("cylinder", radius=_num(tool.radius), length=_num(tool.length))
        new += [_fixed(f"{tool.name}_mount", tool.parent, tool.name, tool.xyz, tool.rpy),
                _shape_link(tool.name, cyl, tuple(0.5 * tool.length * axis), z_onto(axis)),
                _fixed(f"{tool.name}_tip_joint", tool.name, tool.tip_frame,
                       tuple(tool.length * axis)),
                _shape_link(tool.tip_frame, None)]
    if cam is not None:
        if cam.parent not in links:
            raise FrameNotFound(cam.parent, links, what="[camera] parent link")
        take(cam.optical_frame, f"{cam.optical_frame}_joint", "[camera] name")
        box = None
        if cam.size is not None:
            depth, width, height = cam.size
            box = _el("box", size=_vec((width, height, depth)))  # optical x, y, z
        new += [_fixed(f"{cam.optical_frame}_joint", cam.parent, cam.optical_frame, cam.xyz,
                       cam.rpy),
                _shape_link(cam.optical_frame, box, cam.box_xyz)]
    root.append(ET.Comment(
        " Added by reachmap from the robot TOML: " + ", ".join(mount_frames(config)) + " "))
    root.extend(new)
    ET.indent(root, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def rename_clashing_fixed_joints(urdf_text: str) -> str:
    """``urdf_text`` with every *fixed* joint that has the name of a link renamed to
    ``NAME_joint`` (Pinocchio's ``buildReducedModel`` fails on a frame name that is both a
    link and a joint, e.g. example-robot-data's b1-z1 ``gripperStator``); unchanged when
    no name clashes (the built-in robots)."""
    root = _parse_xml(urdf_text)
    links = {e.get("name", "") for e in root.findall("link")}
    names = links | {e.get("name", "") for e in root.findall("joint")}
    clash = [e for e in root.findall("joint")
             if e.get("type") == "fixed" and e.get("name", "") in links]
    if not clash:
        return urdf_text
    for e in clash:
        new = e.get("name", "") + "_joint"
        while new in names:
            new += "_"
        names.add(new)
        e.set("name", new)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# --------------------------------------------------------------------- the URDF tree

@dataclass(frozen=True)
class UrdfJoint:
    """A joint of the URDF as written (fixed joints included)."""

    name: str
    type: str  # revolute, continuous, prismatic, fixed, floating, planar
    parent: str
    child: str
    axis: tuple[float, float, float]
    lower: float | None
    upper: float | None


@dataclass(frozen=True)
class UrdfTree:
    """The link tree of a URDF: its root link and joints (document order)."""

    name: str
    root: str
    joints: tuple[UrdfJoint, ...]
    links: tuple[str, ...]
    collision_links: frozenset[str] = frozenset()  # links with collision geometry

    def parent_joint(self) -> dict[str, UrdfJoint]:
        """child link -> the joint that moves it."""
        return {j.child: j for j in self.joints}

    def path(self, link: str) -> list[UrdfJoint]:
        """The joints from the root to ``link`` (root first)."""
        pj = self.parent_joint()
        out: list[UrdfJoint] = []
        while link in pj:
            out.append(pj[link])
            link = pj[link].parent
        return out[::-1]

    def children(self, link: str) -> list[UrdfJoint]:
        return [j for j in self.joints if j.parent == link]

    def body_link(self) -> str:
        """The body: the root, or, when the root is a bare link with one child (a "base"
        or "world" link), the first link down that chain with geometry or branches."""
        link = self.root
        while link not in self.collision_links:
            kids = self.children(link)
            if len(kids) != 1:
                break
            link = kids[0].child
        return link

    def branch(self, link: str) -> str:
        """The child of the body link (:meth:`body_link`) that ``link`` hangs from (the
        body link itself for it and the links above it)."""
        body = self.body_link()
        p = [self.root] + [j.child for j in self.path(link)]
        if body not in p:
            return body
        k = p.index(body)
        return p[k + 1] if k + 1 < len(p) else body


def urdf_tree(urdf_text: str) -> UrdfTree:
    """Parse the link/joint tree of a URDF (XML only, no Pinocchio)."""
    root = _parse_xml(urdf_text)
    links = tuple(e.get("name", "") for e in root.findall("link"))
    joints = []
    for e in root.findall("joint"):
        p, c = e.find("parent"), e.find("child")
        ax = e.find("axis")
        lim = e.find("limit")
        axis = (1.0, 0.0, 0.0)
        if ax is not None and ax.get("xyz"):
            try:
                vals = [float(v) for v in ax.get("xyz", "").split()]
                if len(vals) == 3:
                    axis = (vals[0], vals[1], vals[2])
            except ValueError:
                pass

        def _f(key: str, lim=lim) -> float | None:
            try:
                return None if lim is None or lim.get(key) is None else float(lim.get(key, ""))
            except ValueError:
                return None

        joints.append(UrdfJoint(e.get("name", ""), e.get("type", ""),
                                "" if p is None else p.get("link", ""),
                                "" if c is None else c.get("link", ""), axis,
                                _f("lower"), _f("upper")))
    children = {j.child for j in joints}
    roots = [lk for lk in links if lk not in children]
    if len(roots) != 1:
        raise RobotModelError(f"the URDF has {len(roots)} root links ({', '.join(roots)}); "
                              "a robot has one")
    coll = frozenset(e.get("name", "") for e in root.findall("link")
                     if e.find("collision") is not None)
    return UrdfTree(root.get("name", ""), roots[0], tuple(joints), links, coll)


MOVABLE = ("revolute", "continuous", "prismatic")


# -------------------------------------------------------------------- joints and chains

def frame_joints(model: Any, frame: str) -> tuple[str, ...]:
    """Names of the joints of Pinocchio ``model`` that move ``frame`` (root first)."""
    ids = [i for i, f in enumerate(model.frames) if f.name == frame]
    if not ids:
        raise FrameNotFound(frame, [f.name for f in model.frames])
    j = int(model.frames[ids[-1]].parentJoint)
    return tuple(model.names[k] for k in model.supports[j].tolist() if k != 0)


def chain_joints(model: Any, config: RobotConfig) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(tool joints, camera joints): the joints of ``model`` (the full model, nothing
    locked) on the chains from ``arm_mount`` to ``tool_frame`` and to ``camera_frame``,
    root first. A joint above the mount is on neither."""
    above = set(frame_joints(model, config.arm_mount))
    tool = tuple(j for j in frame_joints(model, config.tool_frame) if j not in above)
    cam = tuple(j for j in frame_joints(model, config.camera_frame) if j not in above)
    return tool, cam


def unlisted_joints(model: Any, config: RobotConfig) -> list[str]:
    """Joints of the full ``model`` that are neither on a chain of :func:`chain_joints`
    nor in ``[locked_joints]`` (model order)."""
    tool, cam = chain_joints(model, config)
    ok = set(tool) | set(cam) | set(config.locked_joints)
    return [n for n in list(model.names)[1:] if n not in ok]


def unlisted_error(names: list[str], config: RobotConfig) -> RobotModelError:
    """The one-line error for joints off the chains that the TOML does not lock."""
    lines = ", ".join(f"{n} = 0.0" for n in names)
    return RobotModelError(
        f"{len(names)} movable joint(s) are neither on the chain from arm_mount "
        f"{config.arm_mount!r} to the tool ({config.tool_frame!r}) or the camera "
        f"({config.camera_frame!r}) nor in [locked_joints]: {', '.join(names)}; lock them "
        f"(add under [locked_joints]: {lines}) or set unlisted_joints = \"lock_at_zero\"")


# -------------------------------------------------------------- the lowest body point

def shape_lowest(shape: Any, R: np.ndarray, p: np.ndarray) -> tuple[float, bool]:
    """Lowest z [m] of a coal shape placed at (R (3, 3), p (3,)), and whether it is exact.

    Boxes, spheres, cylinders, capsules, cones and ellipsoids exactly; meshes (BVH
    models, convex hulls) by their vertices; anything else by its local bounding box
    (``False``: an approximation)."""
    import coal

    c = abs(float(R[2, 2]))
    s = math.sqrt(max(0.0, 1.0 - c * c))
    z = float(p[2])
    if isinstance(shape, coal.Box):
        return z - float(np.abs(R[2]) @ np.asarray(shape.halfSide)), True
    if isinstance(shape, coal.Sphere):
        return z - float(shape.radius), True
    if isinstance(shape, coal.Capsule):
        return z - c * float(shape.halfLength) - float(shape.radius), True
    if isinstance(shape, coal.Cylinder):
        return z - c * float(shape.halfLength) - s * float(shape.radius), True
    if isinstance(shape, coal.Cone):  # apex at +halfLength, base disc at -halfLength
        h, r, a = float(shape.halfLength), float(shape.radius), float(R[2, 2])
        return min(z + a * h, z - a * h - s * r), True
    if isinstance(shape, coal.Ellipsoid):
        return z - float(np.linalg.norm(R[2] * np.asarray(shape.radii))), True
    pts = None
    for attr in ("vertices", "points"):
        f = getattr(shape, attr, None)
        if callable(f):
            try:
                pts = np.asarray(f(), dtype=float).reshape(-1, 3)
                break
            except Exception:  # noqa: BLE001 - not this kind of shape
                pts = None
    if pts is not None and len(pts):
        return z + float(np.min(pts @ R[2])), True
    shape.computeLocalAABB()
    lo, hi = np.asarray(shape.aabb_local.min_), np.asarray(shape.aabb_local.max_)
    corners = np.array([[a, b, cc] for a in (lo[0], hi[0]) for b in (lo[1], hi[1])
                        for cc in (lo[2], hi[2])])
    return z + float(np.min(corners @ R[2])), False


@dataclass(frozen=True)
class GroundContact:
    """Lowest points of the collision shapes fixed to the body, in the root frame."""

    names: tuple[str, ...]  # geometry names (Pinocchio: link name + "_" + index)
    links: tuple[str, ...]  # the URDF link of each
    z: np.ndarray  # lowest point of each in the URDF root frame [m], (n,)
    exact: np.ndarray  # computed exactly (not from a bounding box), (n,) bool

    @property
    def lowest(self) -> int:
        return int(np.argmin(self.z))

    @property
    def auto_height(self) -> float:
        """The body height that puts the lowest point on z = 0 [m]."""
        return -float(self.z[self.lowest])


def lowest_points(model: Any, geom: Any, skip: Iterable[str] = ("ground",)) -> GroundContact:
    """Lowest point of every collision shape fixed to the body (parent joint 0 of the
    reduced ``model``: the body, locked legs, the arm base) in the URDF root frame.

    Raises:
        RobotModelError: nothing is fixed to the body.
    """
    import pinocchio as pin

    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    skip = set(skip)
    names, links, zs, exact = [], [], [], []
    for o in geom.geometryObjects:
        if o.parentJoint != 0 or o.name in skip:
            continue
        M = data.oMi[0] * o.placement
        z, ex = shape_lowest(o.geometry, np.asarray(M.rotation), np.asarray(M.translation))
        names.append(o.name)
        links.append(model.frames[o.parentFrame].name)
        zs.append(z)
        exact.append(ex)
    if not names:
        raise RobotModelError("no collision geometry is fixed to the body: body_height = "
                              "\"auto\" needs one (give body_height in metres)")
    return GroundContact(tuple(names), tuple(links), np.array(zs), np.array(exact))


def check_auto_height(contact: GroundContact) -> float:
    """The auto body height [m] (>= 0: 0 for a root link on the ground, such as a wheeled
    base's ``base_footprint``), refused when the body's geometry lies above the root."""
    h = contact.auto_height
    if -1e-9 <= h < 0.0:  # a root on the ground, up to rounding (a base_footprint link)
        h = 0.0
    if not 0.0 <= h <= 10.0:
        k = contact.lowest
        raise RobotModelError(
            f"body_height = \"auto\": the lowest body geometry {contact.names[k]!r} is at "
            f"z = {contact.z[k]:+.4f} m in the URDF root frame, which gives {h:.4f} m (must "
            "be in [0, 10]); give body_height in metres")
    return h


# ---------------------------------------------------------------------- the stored TOML

def toml_value(v: Any) -> str:
    """``v`` (bool, int, float, str or a list of them) as a TOML value; ConfigError for
    anything else or a non-finite float."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ConfigError(f"cannot write {v!r} to TOML")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a valid TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise ConfigError(f"cannot write {type(v).__name__} to TOML")


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_key(k: str) -> str:
    """A TOML key: bare when it can be, else quoted."""
    return k if _BARE.match(k) else json.dumps(k, ensure_ascii=False)


def dump_toml(d: dict[str, Any], header: str = "") -> str:
    """A flat TOML document: top-level values, then one ``[table]`` per dict value (one
    level, as a robot TOML has)."""
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]
    tables = []
    for k, v in d.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif v is not None:
            lines.append(f"{toml_key(k)} = {toml_value(v)}")
    for k, t in tables:
        lines += ["", f"[{toml_key(k)}]"]
        lines += [f"{toml_key(kk)} = {toml_value(vv)}" for kk, vv in t.items()
                  if vv is not None and not isinstance(vv, dict)]
    return "\n".join(lines) + "\n"


def resolved_toml(given: RobotConfig, resolved: RobotConfig, toml_text: str) -> str:
    """The TOML a map stores with the effective URDF.

    ``toml_text`` itself when resolving changed nothing (no mount, a numeric body height,
    no joint locked by ``unlisted_joints = "lock_at_zero"``: the built-in robots, whose
    sha256 is thus unchanged); otherwise the resolved config as TOML (numeric
    ``body_height``, ``tool_frame``/``tool_axis``/``camera_frame`` naming the added
    frames, every locked joint listed), headed by comments that say so and followed by the
    user's TOML, commented out. (No file path goes in: the text, and so the robot's
    sha256, do not depend on where the TOML lies.)
    """
    if resolved.to_dict() == given.to_dict():
        return toml_text
    d = resolved.to_dict()
    if not d.get("locked_joints"):
        d.pop("locked_joints", None)
    parts = []
    if given.auto_height:
        parts.append(f"body_height \"auto\" = {resolved.body_height!r} m")
    if mount_frames(given):
        parts.append("frames added to the URDF: " + ", ".join(mount_frames(given)))
    extra = [j for j in resolved.locked_joints if j not in given.locked_joints]
    if extra:
        parts.append("locked at 0 (unlisted_joints = \"lock_at_zero\"): " + ", ".join(extra))
    head = ("reachmap: the robot TOML resolved for a map, stored with the effective URDF\n"
            + "".join(f"{p}\n" for p in parts))
    body = dump_toml(d, head)
    user = "\n".join("# | " + ln if ln else "# |" for ln in toml_text.splitlines())
    return body + "\n# the TOML as written:\n" + user + "\n"
