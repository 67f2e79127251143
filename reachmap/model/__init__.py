"""The robot: its URDF and TOML, the arm chain extracted for the kernels, collision geometry,
left-right symmetry, and the registry of built-in robots.

Frames: B is the body ground frame (the URDF root projected onto the ground, x forward,
y left, z up); every pose here is in B [m, rad] unless its name says otherwise.
"""

from reachmap.model.clearance import ArmSpheres, arm_spheres
from reachmap.model.kinematics import (
    Chain,
    Frame,
    chain_args,
    extract_chain,
    extract_frame,
    fk_batch,
)
from reachmap.model.registry import (
    BUILTIN,
    DEFAULT_ROBOT,
    RobotSource,
    load_robot,
    parse_toml,
    read_robot,
    robot_from_texts,
)
from reachmap.model.robot import BodyBoxes, RobotModel, bounding_box, build_robot
from reachmap.model.symmetry import mirror_index, mirror_signs

__all__ = [
    "BUILTIN",
    "DEFAULT_ROBOT",
    "ArmSpheres",
    "BodyBoxes",
    "Chain",
    "Frame",
    "RobotModel",
    "RobotSource",
    "arm_spheres",
    "bounding_box",
    "build_robot",
    "chain_args",
    "extract_chain",
    "extract_frame",
    "fk_batch",
    "load_robot",
    "mirror_index",
    "mirror_signs",
    "parse_toml",
    "read_robot",
    "robot_from_texts",
]
