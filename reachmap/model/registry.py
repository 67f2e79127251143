"""Robot descriptions on disk: the built-in registry and TOML/URDF loading.

A robot is a URDF plus a TOML file of parameters (every key: ``docs/robot-toml.md``).
Built-in robots ship inside the package (``reachmap.robot_data``, the repository's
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
from reachmap.model import mounts
from reachmap.model.robot import RobotModel, build_robot, resolve_robot
from reachmap.model.urdfgen import erd_share_dir

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

BUILTIN = ("spot_z1", "b1_z1")
DEFAULT_ROBOT = "spot_z1"


@dataclass(frozen=True)
class RobotSource:
    """The two texts that define a robot, and where they came from.

    ``urdf_text`` and ``toml_text`` are what a map stores (``/robot/urdf``,
    ``/robot/toml``) and what :attr:`sha256` covers: the *effective* URDF (the TOML's
    ``[tool]`` and ``[camera]`` mounts added) and the *resolved* TOML (numeric body height,
    the added frames named, every locked joint listed), so a map is rebuilt from its own
    two texts (:func:`robot_from_texts`) without the user's files or package look-ups for
    the mounts. For a TOML without mounts, ``"auto"`` or ``lock_at_zero`` (the built-in
    robots) they are the files as read, byte for byte. ``given_urdf`` and ``given_toml``
    are the files as read, ``given`` the config as written.
    """

    name: str
    urdf_text: str
    toml_text: str
    config: RobotConfig  # resolved
    origin: str  # "builtin" or the TOML path
    given_urdf: str = ""
    given_toml: str = ""
    given: RobotConfig | None = None  # the config as written (mounts, "auto")
    urdf_path: str = ""  # the URDF file read
    package_dirs: tuple[str, ...] = ()  # for the package:// URIs of its collision meshes

    @property
    def sha256(self) -> str:
        return robot_sha256(self.urdf_text, self.toml_text)

    @property
    def effective_urdf(self) -> str:
        """The URDF with the mounts added (= :attr:`urdf_text`)."""
        return self.urdf_text

    @property
    def effective_toml(self) -> str:
        """The resolved TOML (= :attr:`toml_text`)."""
        return self.toml_text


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
    """Parse robot parameters from TOML text (data only; nothing is executed). The config
    may have mounts and ``body_height = "auto"`` (see :func:`read_robot`)."""
    try:
        d = tomllib.loads(toml_text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{where}: not valid TOML: {err}") from err
    return RobotConfig.from_dict(d, where)


def _package_dirs(urdf_text: str, urdf_path: Path | None) -> list[str]:
    dirs = mounts.collision_package_dirs(urdf_text, urdf_path)
    try:
        dirs.append(str(erd_share_dir()))  # the built-in robots' meshes
    except ReachmapError:
        pass
    return list(dict.fromkeys(dirs))


def read_robot(spec: str) -> RobotSource:
    """Read a built-in robot by name, or a robot from a ``PATH.toml``, and resolve it.

    The TOML's ``urdf`` key is a path relative to the TOML file's folder, or
    ``"package-name:path/inside/its/share/folder"``
    (:func:`reachmap.model.mounts.resolve_urdf_path`). A TOML with mounts, ``body_height =
    "auto"`` or ``unlisted_joints = "lock_at_zero"`` is resolved here (the URDF's model is
    built once, :func:`reachmap.model.robot.resolve_robot`); one without is only read.
    """
    toml_path, origin = robot_toml_path(spec)
    try:
        toml_text = toml_path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot read robot file {toml_path}: {err.strerror or err}") from err
    return read_robot_text(toml_text, toml_path.parent, str(toml_path), origin=origin)


def robot_toml_path(spec: str) -> tuple[Path, str]:
    """(TOML path, origin) of a robot spec: a built-in name (origin ``"builtin"``) or a
    ``PATH.toml`` (origin: the path as given).

    Raises:
        ConfigError: neither a built-in name nor a path ending in ``.toml``.
    """
    if spec in BUILTIN:
        return _builtin_dir() / f"{spec}.toml", "builtin"
    if spec.endswith(".toml"):
        return Path(spec), str(Path(spec))
    raise ConfigError(f"unknown robot {spec!r}; valid: {choices(BUILTIN)} or a PATH.toml")


def read_robot_text(toml_text: str, base_dir: str | Path = ".", where: str = "robot.toml",
                    *, urdf_text: str | None = None, origin: str | None = None
                    ) -> RobotSource:
    """A robot from a TOML *text* (not a file), resolved as :func:`read_robot` does.

    Args:
        toml_text: the robot TOML (every key: ``docs/robot-toml.md``).
        base_dir: the folder its ``urdf`` key is relative to (a TOML file's folder).
        where: names the TOML in error messages (a path, or e.g. ``"design 3"``).
        urdf_text: the URDF text to use instead of reading the file the ``urdf`` key names
            (e.g. a built-in robot's URDF regenerated by :mod:`reachmap.model.urdfgen` with
            another torch); the key is then only resolved, when it can be, for the
            collision meshes' relative paths.
        origin: :attr:`RobotSource.origin` (default ``where``).

    Raises:
        ConfigError: the TOML is not valid, or the URDF file cannot be read.
        RobotModelError, FrameNotFound: resolving mounts or ``"auto"`` failed.
    """
    cfg = parse_toml(toml_text, where)
    urdf_path: Path | None
    if urdf_text is None:
        try:
            urdf_path = mounts.resolve_urdf_path(cfg.urdf, Path(base_dir))
        except ConfigError as err:
            raise ConfigError(f"{where}: {err}") from err
        try:
            urdf_text = urdf_path.read_text(encoding="utf-8")
        except OSError as err:
            raise ConfigError(f"{where}: cannot read urdf {urdf_path}: "
                              f"{err.strerror or err}") from err
    else:
        try:
            urdf_path = mounts.resolve_urdf_path(cfg.urdf, Path(base_dir))
        except ConfigError:
            urdf_path = None
    dirs = _package_dirs(urdf_text, urdf_path)
    eff_urdf, eff_toml, resolved = urdf_text, toml_text, cfg
    if not cfg.resolved or cfg.unlisted_joints != "error":
        res = resolve_robot(urdf_text, cfg, dirs)
        eff_urdf, resolved = res.urdf_text, res.config
        eff_toml = mounts.resolved_toml(cfg, resolved, toml_text)
    return RobotSource(cfg.name, eff_urdf, eff_toml, resolved,
                       where if origin is None else origin, given_urdf=urdf_text,
                       given_toml=toml_text, given=cfg,
                       urdf_path="" if urdf_path is None else str(urdf_path),
                       package_dirs=tuple(dirs))


def load_robot(spec: str | RobotSource, target_height: float = 0.0) -> RobotModel:
    """Read (if needed) and build a robot model; see :func:`read_robot`. ``target_height``
    [m]: the plane of its targets above the ground (:func:`reachmap.model.robot.build_robot`)."""
    src = read_robot(spec) if isinstance(spec, str) else spec
    dirs = list(src.package_dirs) or _package_dirs(src.urdf_text, None)
    return build_robot(src.urdf_text, src.config, package_dirs=dirs,
                       target_height=target_height)


def robot_from_texts(urdf_text: str, toml_text: str, where: str = "map",
                     target_height: float = 0.0) -> RobotModel:
    """Build a robot from the two texts stored in a map file (``/robot/urdf``, ``/robot/toml``):
    the effective URDF and the resolved TOML of :class:`RobotSource` (a TOML with mounts
    works too: they are added again); ``target_height`` [m] as in :func:`load_robot`."""
    cfg = parse_toml(toml_text, where)
    try:
        dirs = _package_dirs(urdf_text, None)
    except ReachmapError:
        dirs = []
    return build_robot(urdf_text, cfg, package_dirs=dirs, target_height=target_height)
