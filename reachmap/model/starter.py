"""``reachmap robot init URDF``: a commented robot TOML to start from (issue 22, item 3).

:func:`starter_toml` reads a URDF (a file or ``package-name:path``), describes its
kinematic tree in words, takes the chain from a mount link to a tool-parent link (given,
or guessed: the end of the longest chain of movable joints, and the link its first
movable joint hangs from), locks every other movable joint (at the values of an SRDF
group state when the URDF's package has an SRDF, ``standing`` preferred; else at 0,
flagged), asks for ``body_height = "auto"`` (the value it computes in a comment), and
writes ``[tool]`` and ``[camera]`` templates on the tool parent: the tool along the last
chain joint's axis, the camera 5 cm beside it, looking along it.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np

from reachmap.config import CameraConfig, CameraMount, RobotConfig, TaskConfig, ToolMount
from reachmap.errors import FrameNotFound, ReachmapError, RobotModelError
from reachmap.model import mounts

# a template camera: Intel RealSense D435 colour at 1280 x 720 (as the built-in robots)
TEMPLATE_CAMERA = CameraConfig(width=1280, height=720, fx=924.0, fy=924.0, cx=640.0, cy=360.0,
                               model="Intel RealSense D435 colour, 1280x720 (template)")


def _srdf_candidates(urdf_path: Path) -> list[Path]:
    """SRDF files next to the URDF or in a sibling ``srdf`` folder, the URDF's stem
    first."""
    out: list[Path] = []
    for d in (urdf_path.parent, urdf_path.parent.parent / "srdf", urdf_path.parent / "srdf"):
        if d.is_dir():
            out += sorted(d.glob("*.srdf"))
    out = list(dict.fromkeys(out))
    out.sort(key=lambda p: (p.stem != urdf_path.stem, p.name))
    return out


def srdf_state(urdf_path: Path, joints: set[str]) -> tuple[str, dict[str, float]]:
    """``(description, values)`` of the SRDF group state to lock joints at: the first SRDF
    of :func:`_srdf_candidates` with a group state naming any of ``joints``; the state
    named ``standing`` first, then one whose name contains "stand", then the first.
    ``("", {})`` when there is none."""
    for path in _srdf_candidates(urdf_path):
        try:
            root = ET.parse(path).getroot()
        except (ET.ParseError, OSError):
            continue
        states = root.findall("group_state")
        states.sort(key=lambda s: (s.get("name") != "standing",
                                   "stand" not in (s.get("name") or "")))
        for st in states:
            vals: dict[str, float] = {}
            for j in st.findall("joint"):
                try:
                    v = [float(x) for x in (j.get("value") or "").split()]
                except ValueError:
                    continue
                if len(v) == 1 and j.get("name") in joints:
                    vals[j.get("name", "")] = v[0]
            if vals:
                return f"SRDF {path.name}, group state {st.get('name')!r}", vals
    return "", {}


def _movable(tree: mounts.UrdfTree) -> list[mounts.UrdfJoint]:
    return [j for j in tree.joints if j.type in mounts.MOVABLE]


GRIPPER = re.compile(r"gripper|finger|jaw|thumb|hand_", re.IGNORECASE)


def guess_tool_parent(tree: mounts.UrdfTree) -> str:
    """The link at the end of the longest chain of movable joints (then the deepest),
    not counting gripper joints (names with gripper, finger, jaw, thumb, hand_): a link
    moved by one is never chosen, so a gripper's stator is, and its fingers are locked."""
    best, key = tree.root, (-1, -1)
    for link in tree.links:
        p = tree.path(link)
        mov = [j for j in p if j.type in mounts.MOVABLE]
        if mov and GRIPPER.search(mov[-1].name):
            continue
        k = (sum(not GRIPPER.search(j.name) for j in mov), len(p))
        if k > key:
            best, key = link, k
    return best


def guess_mount(tree: mounts.UrdfTree, tool_parent: str) -> str:
    """The link that the first movable joint on the way to ``tool_parent`` hangs from
    (after the last branching of the tree above it)."""
    path = tree.path(tool_parent)
    mov = [k for k, j in enumerate(path) if j.type in mounts.MOVABLE]
    if not mov:
        raise RobotModelError(f"no movable joint between the root and {tool_parent!r}; "
                              "pass --tool-parent (the link the tool is fixed to)")
    # the arm starts after the last movable joint that leads to a branching (a leg)
    return path[mov[0]].parent


def _tree_words(tree: mounts.UrdfTree, chain: set[str], locked: dict[str, float]) -> list[str]:
    lines: list[str] = [f"{tree.root} (root)"]

    def walk(link: str, depth: int) -> None:
        for j in tree.children(link):
            if j.type in mounts.MOVABLE:
                ax = ", ".join(f"{v:g}" for v in j.axis)
                lim = ("" if j.lower is None or j.upper is None or j.type == "continuous"
                       else f", [{j.lower:.3g}, {j.upper:.3g}] "
                            f"{'m' if j.type == 'prismatic' else 'rad'}")
                role = ("ARM" if j.name in chain else
                        f"locked at {locked[j.name]:g}" if j.name in locked else "")
                lines.append(f"{'  ' * depth}-> {j.child} by {j.name} ({j.type} about "
                             f"({ax}){lim}){': ' + role if role else ''}")
            else:
                lines.append(f"{'  ' * depth}-> {j.child} ({j.type} {j.name})")
            walk(j.child, depth + 1)

    walk(tree.root, 1)
    return lines


def _frame_axis_in(full, link: str, joint: str) -> np.ndarray:
    """The axis (3,) of movable ``joint`` expressed in the frame of ``link`` (fixed to
    that joint's child), from Pinocchio's model at q = 0."""
    import pinocchio as pin

    jid = full.getJointId(joint)
    jm = full.joints[jid]
    short = jm.shortname()
    if "Unaligned" in short:
        a = np.asarray(jm.extract().axis, dtype=float)
    else:
        a = np.asarray({"X": (1.0, 0, 0), "Y": (0, 1.0, 0), "Z": (0, 0, 1.0)}.get(
            short[-1], (1.0, 0, 0)))
    fid = [i for i, f in enumerate(full.frames) if f.name == link][-1]
    data = full.createData()
    pin.framesForwardKinematics(full, data, pin.neutral(full))
    R = data.oMf[fid].rotation.T @ data.oMi[jid].rotation
    return R @ a


def _camera_beside(axis: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A camera 5 cm off the tool axis ``axis`` (3,), looking along it: (xyz, rpy) of the
    optical frame (z = axis, y down = away from the offset)."""
    a = axis / np.linalg.norm(axis)
    cands = [np.array(v, float) for v in ((0, 0, 1), (0, 1, 0), (1, 0, 0))]
    up = min(cands, key=lambda v: abs(v @ a))
    up = up - (up @ a) * a
    up /= np.linalg.norm(up)
    z, y = a, -up
    x = np.cross(y, z)
    R = np.stack([x, y, z], 1)
    rpy = tuple(float(np.round(v, 12)) + 0.0 for v in mounts.matrix_rpy(R))
    xyz = tuple(float(np.round(v, 12)) + 0.0 for v in 0.05 * up)
    return xyz, rpy


def _fmt(v: float) -> str:
    return repr(float(np.round(v, 12)) + 0.0)


def _list(v) -> str:
    return "[" + ", ".join(_fmt(float(x)) for x in v) + "]"


def starter_toml(urdf: str, mount: str | None = None, tool_parent: str | None = None,
                 toml_dir: Path | str = ".", cwd: Path | str = ".") -> str:
    """A commented robot TOML for the URDF ``urdf`` (a path relative to ``cwd`` or
    ``package-name:path``), to be written in ``toml_dir``.

    Raises:
        ConfigError: the URDF is not found.
        FrameNotFound: ``mount`` or ``tool_parent`` is not a link of the URDF.
        RobotModelError: the URDF does not parse, there is no movable joint between the
            mount and the tool parent, or the mount is not above the tool parent.
    """
    from reachmap.model.robot import resolve_robot

    pkg, _ = mounts.parse_urdf_spec(urdf)
    path = mounts.resolve_urdf_path(urdf, cwd)
    text = path.read_text(encoding="utf-8")
    tree = mounts.urdf_tree(text)
    tool_parent_guessed = tool_parent is None
    tool_parent = tool_parent or guess_tool_parent(tree)
    if tool_parent not in tree.links:
        raise FrameNotFound(tool_parent, tree.links, what="tool parent link")
    mount_guessed = mount is None
    mount = mount or guess_mount(tree, tool_parent)
    if mount not in tree.links:
        raise FrameNotFound(mount, tree.links, what="mount link")
    path_joints = tree.path(tool_parent)
    above = [j.child for j in path_joints]
    if mount != tree.root and mount not in above:
        raise RobotModelError(f"mount {mount!r} is not on the way from the root "
                              f"{tree.root!r} to the tool parent {tool_parent!r}; valid: "
                              + ", ".join(repr(v) for v in [tree.root] + above))
    k0 = 0 if mount == tree.root else above.index(mount) + 1
    chain = [j.name for j in path_joints[k0:] if j.type in mounts.MOVABLE]
    if not chain:
        raise RobotModelError(f"no movable joint between mount {mount!r} and tool parent "
                              f"{tool_parent!r}")
    others = [j.name for j in _movable(tree) if j.name not in chain]
    state, srdf_vals = srdf_state(path, set(others))
    locked = {j: srdf_vals.get(j, 0.0) for j in others}

    dirs = mounts.collision_package_dirs(text, path)
    import pinocchio as pin

    try:
        full = pin.buildModelFromXML(text)
    except Exception as err:  # Pinocchio's long messages
        raise RobotModelError(f"the URDF does not parse: {str(err).strip()[:200]}") from err
    axis = _frame_axis_in(full, tool_parent, chain[-1])
    axis = np.round(axis, 9) + 0.0
    cam_xyz, cam_rpy = _camera_beside(axis)
    name = re.sub(r"[^A-Za-z0-9_-]+", "_", tree.name or path.stem) or "robot"
    cfg = RobotConfig(
        name=name, urdf=urdf, body_height="auto", arm_mount=mount,
        tool_frame="tool_tip", tool_axis=tuple(axis / np.linalg.norm(axis)),  # type: ignore
        camera_frame="camera_optical", camera=TEMPLATE_CAMERA, task=TaskConfig(),
        locked_joints=locked,
        tool=ToolMount(parent=tool_parent, axis=tuple(axis / np.linalg.norm(axis)),  # type: ignore
                       length=0.25, radius=0.015),
        camera_mount=CameraMount(parent=tool_parent, xyz=cam_xyz, rpy=cam_rpy,  # type: ignore
                                 size=(0.025, 0.09, 0.025)))
    try:
        res = resolve_robot(text, cfg, dirs, with_contact=True)
        c = res.contact
        assert c is not None
        height_note = (f"computed now: {res.config.body_height:.4f} m (the lowest point, of "
                       f"{c.names[c.lowest]!r}, on the ground)")
        body_height = '"auto"'
    except ReachmapError as err:
        height_note = f"\"auto\" fails here ({err}): give the height in metres"
        body_height = "1.0"
        cfg = replace(cfg, body_height=1.0)
    urdf_value = urdf if pkg is not None else mounts.urdf_spec_relative(path, Path(toml_dir))

    L: list[str] = []
    add = L.append
    add(f"# reachmap robot TOML for {path.name}, written by `reachmap robot init` to start "
        "from: edit it, then")
    add("# run `reachmap robot check THIS.toml --out robot.png`. Keys: docs/robot-toml.md. "
        "Lengths in metres,")
    add("# angles in radians unless a key says _deg.")
    add("#")
    add("# The kinematic tree (-> child link by joint):")
    L += [f"#   {ln}" for ln in _tree_words(tree, set(chain), locked)]
    add("#")
    add(f"# The arm: the chain from the mount {mount!r} to the tool parent {tool_parent!r}: "
        f"{', '.join(chain)}.")
    if mount_guessed or tool_parent_guessed:
        add("# (guessed: pass --mount FRAME and --tool-parent FRAME to choose)")
    add(f"name = {mounts.toml_value(name)}")
    add("description = \"\"")
    add(f"urdf = {mounts.toml_value(urdf_value)}")
    add("# body_height: \"auto\" puts the lowest point of the collision geometry fixed to the "
        "body (locked")
    add(f"# joints at their values below) on the ground; {height_note}")
    add(f"body_height = {body_height}")
    add(f"arm_mount = {mounts.toml_value(mount)}")
    add("")
    add("[tool]  # TEMPLATE: the tool reachmap adds to the URDF; edit to your tool")
    add(f"parent = {mounts.toml_value(tool_parent)}")
    add("xyz = [0.0, 0.0, 0.0]  # start of the tool in the parent link [m]")
    add("rpy = [0.0, 0.0, 0.0]  # the tool frame in the parent link [rad]")
    add(f"axis = {_list(cfg.tool.axis if cfg.tool else axis)}  # the tool axis in the tool "
        f"frame (here: the axis of {chain[-1]}); check its sign")
    add("length = 0.25  # the tip is at xyz + length * axis [m]")
    add("radius = 0.015  # collision cylinder from xyz to the tip [m]")
    add("")
    add("[camera]  # TEMPLATE: a D435 colour camera 5 cm beside the tool, looking along it")
    add(f"model = {mounts.toml_value(TEMPLATE_CAMERA.model)}")
    for k in ("width", "height"):
        add(f"{k} = {getattr(TEMPLATE_CAMERA, k)}")
    for k in ("fx", "fy", "cx", "cy"):
        add(f"{k} = {_fmt(getattr(TEMPLATE_CAMERA, k))}")
    add(f"parent = {mounts.toml_value(tool_parent)}")
    add(f"xyz = {_list(cam_xyz)}  # optical centre in the parent link [m]")
    add(f"rpy = {_list(cam_rpy)}  # optical frame (z forward, x right, y down) in the parent")
    add("size = [0.025, 0.09, 0.025]  # collision box: depth along the view, width, height [m]")
    add("")
    add("[task]")
    t = TaskConfig()
    for k in ("eps_min", "eps_max", "delta", "pointing_tol_deg", "xi", "min_clearance"):
        add(f"{k} = {_fmt(getattr(t, k))}")
    add("")
    add("[locked_joints]")
    if state:
        add(f"# values from {state}")
    for j in others:
        if j in srdf_vals:
            add(f"{mounts.toml_key(j)} = {_fmt(locked[j])}")
        else:
            add(f"{mounts.toml_key(j)} = 0.0  # CHECK: no SRDF value, locked at 0")
    if not others:
        add("# none: every movable joint is on the arm")
    return "\n".join(L) + "\n"

