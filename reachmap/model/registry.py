"""Robot descriptions on disk: the built-in registry and TOML/URDF loading.

A robot is a URDF plus a TOML file of parameters (see ``urdf/spot_z1.toml`` for every
key). Built-in robots ship inside the package (``reachmap.robot_data``, the repository's
``urdf/`` folder). This is the only module of the robot layer that touches files; the
numerical core takes the resulting :class:`~reachmap.model.robot.RobotModel`.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from reachmap.config import RobotConfig
from reachmap.errors import ConfigError, ReachmapError, choices
from reachmap.io.hdf5 import robot_sha256
from reachmap.model.robot import RobotModel, build_robot
from reachmap.model.urdfgen import erd_share_dir

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

BUILTIN = ("spot_z1", "b1_z1")
DEFAULT_ROBOT = "spot_z1"


@dataclass(frozen=True)
class RobotSource:
    """The two texts that define a robot, and where they came from."""

    name: str
    urdf_text: str
    toml_text: str
    config: RobotConfig
    origin: str  # "builtin" or the TOML path

    @property
    def sha256(self) -> str:
        return robot_sha256(self.urdf_text, self.toml_text)


def _builtin_dir() -> Path:
    """Folder of the built-in robots: package data when installed, else the repo's urdf/."""
    try:
        d = Path(str(resources.files("reachmap.robot_data")))
        if (d / f"{DEFAULT_ROBOT}.toml").is_file():
            return d
    except (ModuleNotFoundError, TypeError):
        pass
    return Path(__file__).resolve().parents[2] / "urdf"


def parse_toml(toml_text: str, where: str) -> RobotConfig:
    """Parse robot parameters from TOML text (data only; nothing is executed)."""
    try:
        d = tomllib.loads(toml_text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{where}: not valid TOML: {err}") from err
    return RobotConfig.from_dict(d, where)


def read_robot(spec: str) -> RobotSource:
    """Read a built-in robot by name, or a robot from a ``PATH.toml``.

    The TOML's ``urdf`` key is resolved relative to the TOML file's folder.
    """
    if spec in BUILTIN:
        toml_path = _builtin_dir() / f"{spec}.toml"
        origin = "builtin"
    elif spec.endswith(".toml"):
        toml_path = Path(spec)
        origin = str(toml_path)
    else:
        raise ConfigError(f"unknown robot {spec!r}; valid: {choices(BUILTIN)} or a PATH.toml")
    try:
        toml_text = toml_path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot read robot file {toml_path}: {err.strerror or err}") from err
    cfg = parse_toml(toml_text, str(toml_path))
    urdf_path = (toml_path.parent / cfg.urdf).resolve()
    try:
        urdf_text = urdf_path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"{toml_path}: cannot read urdf {urdf_path}: {err.strerror or err}"
                          ) from err
    return RobotSource(cfg.name, urdf_text, toml_text, cfg, origin)


def load_robot(spec: str | RobotSource) -> RobotModel:
    """Read (if needed) and build a robot model; see :func:`read_robot`."""
    src = read_robot(spec) if isinstance(spec, str) else spec
    return build_robot(src.urdf_text, src.config, package_dirs=[str(erd_share_dir())])


def robot_from_texts(urdf_text: str, toml_text: str, where: str = "map") -> RobotModel:
    """Build a robot from the two texts stored in a map file (``/robot/urdf``, ``/robot/toml``)."""
    cfg = parse_toml(toml_text, where)
    try:
        share = [str(erd_share_dir())]
    except ReachmapError:
        share = []
    return build_robot(urdf_text, cfg, package_dirs=share)
