"""The robot: its URDF and TOML, the arm chain extracted for the kernels, collision geometry,
left-right symmetry, the registry of built-in robots, mounts (tools and cameras added to a
URDF, the auto body height), the pre-build check and the starter TOML of ``robot init``.

Frames: B is the body ground frame (the URDF root projected onto the ground, x forward,
y left, z up); every pose here is in B [m, rad] unless its name says otherwise.
"""

from reachmap.model.check import RobotReport, check_robot
from reachmap.model.clearance import ArmSpheres, arm_spheres
from reachmap.model.kinematics import (
    Chain,
    Frame,
    chain_args,
    extract_chain,
    extract_frame,
    fk_batch,
)
from reachmap.model.mounts import apply_mounts, package_share_dir, resolve_urdf_path
from reachmap.model.registry import (
    BUILTIN,
    DEFAULT_ROBOT,
    RobotSource,
    load_robot,
    parse_toml,
    read_robot,
    robot_from_texts,
)
from reachmap.model.robot import (
    BodyBoxes,
    ResolvedRobot,
    RobotModel,
    bounding_box,
    build_robot,
    resolve_robot,
)
from reachmap.model.starter import starter_toml
from reachmap.model.symmetry import MirrorVerdict, mirror_index, mirror_signs, mirror_verdict

__all__ = [
    "BUILTIN",
    "DEFAULT_ROBOT",
    "ArmSpheres",
    "BodyBoxes",
    "Chain",
    "Frame",
    "MirrorVerdict",
    "ResolvedRobot",
    "RobotModel",
    "RobotReport",
    "RobotSource",
    "apply_mounts",
    "arm_spheres",
    "bounding_box",
    "build_robot",
    "chain_args",
    "check_robot",
    "extract_chain",
    "extract_frame",
    "fk_batch",
    "load_robot",
    "mirror_index",
    "mirror_signs",
    "mirror_verdict",
    "package_share_dir",
    "parse_toml",
    "read_robot",
    "resolve_robot",
    "resolve_urdf_path",
    "robot_from_texts",
    "starter_toml",
]
