"""Per-robot configuration files (``robots/*.toml``) and example-robot-data lookup.

A robot file names the URDF inside example-robot-data, the joints to lock, the camera's parent
frame and mount transform, the home posture and the joint velocity/acceleration limits. See
``robots/README.md`` for the schema. Files are resolved at run time from the installed
example-robot-data distribution (``importlib.metadata``); nothing is downloaded.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import tomllib

_ERD = "example-robot-data"
_ENV_DIR = "ARMSERVO_ROBOTS_DIR"


class RobotConfigError(ValueError):
    """A robot configuration file is malformed or does not match its URDF."""


@dataclass(frozen=True)
class RobotConfig:
    """Parsed content of one ``robots/<name>.toml`` file.

    Attributes:
        name: robot name (the file stem).
        path: the file it came from.
        urdf: absolute path of the URDF.
        package_dirs: folders that resolve ``package://`` mesh URIs.
        locked_joints: joint names removed from the model (held at ``locked_positions``).
        locked_positions: position of each locked joint [rad or m].
        camera_parent: frame the camera is mounted on.
        camera_mount: parent frame <- camera optical frame (z forward, x right, y down).
        q_home: home posture [rad], the camera looking forward.
        velocity_limits: per joint [rad/s], or None for the URDF's.
        acceleration_limits: per joint [rad/s²], or None for 2/s x the velocity limits.
        description: free text.
    """

    name: str
    path: Path
    urdf: Path
    package_dirs: tuple[Path, ...]
    locked_joints: tuple[str, ...]
    locked_positions: tuple[float, ...]
    camera_parent: str
    camera_mount: pin.SE3
    q_home: tuple[float, ...]
    velocity_limits: tuple[float, ...] | None
    acceleration_limits: tuple[float, ...] | None
    description: str = ""


def robots_dir() -> Path:
    """Folder holding the robot files.

    Order: ``$ARMSERVO_ROBOTS_DIR`` (instead of the shipped files, not in addition);
    ``robots/`` shipped inside the installed wheel; the repository's top-level ``robots/``
    (editable install / source checkout).

    Raises:
        RobotConfigError: ``$ARMSERVO_ROBOTS_DIR`` is set but is not a folder.
    """
    env = os.environ.get(_ENV_DIR)
    if env:
        if not Path(env).is_dir():
            raise RobotConfigError(f"${_ENV_DIR} is {env!r}, not a folder")
        return Path(env)
    here = Path(__file__).resolve().parent
    for candidate in (here / "robots", here.parent / "robots"):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"no robots/ folder found next to {here}; set ${_ENV_DIR} to the folder of robot files"
    )


def available_robots(directory: Path | None = None) -> list[str]:
    """Names of the configured robots (the ``*.toml`` stems), sorted."""
    d = directory if directory is not None else robots_dir()
    return sorted(p.stem for p in d.glob("*.toml"))


def check_robot_name(name: str, directory: Path | None = None) -> str:
    """``name`` if it is a configured robot (see :func:`available_robots`).

    Raises:
        ValueError: it is not; the message lists the known ones.
    """
    known = available_robots(directory)
    if name not in known:
        raise ValueError(f"unknown robot {str(name)!r}; known robots: {', '.join(known) or 'none'}")
    return name


@cache
def example_robot_data_dir() -> Path:
    """The installed ``share/example-robot-data`` folder (holds ``robots/<..>_description``)."""
    try:
        dist = importlib.metadata.distribution(_ERD)
    except importlib.metadata.PackageNotFoundError:
        raise FileNotFoundError(
            "example-robot-data is not installed (pip install example-robot-data)"
        ) from None
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if "example-robot-data" in parts and "robots" in parts:
            i = parts.index("example-robot-data")
            if i > 0 and parts[i - 1] == "share":
                return Path(str(dist.locate_file(Path(*parts[: i + 1])))).resolve()
    raise FileNotFoundError("example-robot-data is installed but ships no share/ folder of robots")


def resolve_example_robot_data(relative: str) -> tuple[Path, tuple[Path, ...]]:
    """Absolute path of ``robots/<relative>`` inside example-robot-data, and its package dirs."""
    root = example_robot_data_dir()
    path = root / "robots" / relative
    if not path.is_file():
        raise FileNotFoundError(f"{relative!r} is not a file of example-robot-data ({root})")
    # Mesh URIs read package://example-robot-data/robots/...: the package dir is share/.
    return path, (root.parent,)


def _get(table: dict[str, Any], key: str, kind: type | tuple[type, ...], path: Path,
         section: str = "") -> Any:
    """``table[key]`` of type ``kind``; ``section`` names the table in messages (``"camera."``)."""
    if key not in table:
        raise RobotConfigError(f"{path}: missing key {section + key!r} (present: {sorted(table)})")
    value = table[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        raise RobotConfigError(f"{path}: key {section + key!r} has the wrong type "
                               f"({type(value).__name__})")
    return value


def _floats(value: Any, key: str, path: Path, size: int | None = None) -> tuple[float, ...]:
    if not isinstance(value, list) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
    ):
        raise RobotConfigError(f"{path}: key {key!r} must be a list of numbers")
    if size is not None and len(value) != size:
        raise RobotConfigError(f"{path}: key {key!r} must have {size} numbers, got {len(value)}")
    if not all(math.isfinite(v) for v in value):
        raise RobotConfigError(f"{path}: key {key!r} must contain finite numbers")
    return tuple(float(v) for v in value)


def _mount(table: Any, path: Path) -> pin.SE3:
    if not isinstance(table, dict):
        raise RobotConfigError(f"{path}: [camera] mount must be a table")
    xyz = np.array(_floats(table.get("xyz", [0.0, 0.0, 0.0]), "camera.xyz", path, 3))
    rpy = np.array(_floats(table.get("rpy", [0.0, 0.0, 0.0]), "camera.rpy", path, 3))
    unknown = set(table) - {"parent", "xyz", "rpy"}
    if unknown:
        raise RobotConfigError(f"{path}: unknown keys in [camera]: {sorted(unknown)}")
    return pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)


def load_robot_config(name_or_path: str | Path, directory: Path | None = None) -> RobotConfig:
    """Read and check one robot file.

    Args:
        name_or_path: a configured robot name (see :func:`available_robots`) or a path to a
            ``.toml`` file.
        directory: where to look up names (default :func:`robots_dir`).

    Raises:
        ValueError: unknown robot name (the message lists the known ones).
        RobotConfigError: malformed file (the message names the file and the key).
    """
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.is_file():
        path = p
    else:
        d = directory if directory is not None else robots_dir()
        path = d / f"{check_robot_name(str(name_or_path), d)}.toml"
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise RobotConfigError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise RobotConfigError(f"{path}: cannot read: {exc}") from None

    allowed = {"description", "urdf", "package_dirs", "locked_joints", "camera", "q_home", "limits"}
    unknown = set(data) - allowed
    if unknown:
        raise RobotConfigError(f"{path}: unknown keys {sorted(unknown)} (allowed: {sorted(allowed)})")

    urdf_spec = _get(data, "urdf", str, path)
    if urdf_spec.startswith(f"{_ERD}:"):
        try:
            urdf, package_dirs = resolve_example_robot_data(urdf_spec.split(":", 1)[1])
        except FileNotFoundError as exc:
            raise RobotConfigError(f"{path}: key 'urdf': {exc}") from None
    else:
        urdf = (path.parent / urdf_spec).resolve()
        if not urdf.is_file():
            raise RobotConfigError(f"{path}: key 'urdf': no file {urdf}")
        # package://<pkg>/... resolves below a folder holding <pkg>: in the usual layout
        # <pkg>/urdf/<arm>.urdf that is two levels up
        package_dirs = tuple(urdf.parents[:3])
    if "package_dirs" in data:
        dirs = data["package_dirs"]
        if not isinstance(dirs, list) or not all(isinstance(d, str) for d in dirs):
            raise RobotConfigError(f"{path}: key 'package_dirs' must be a list of folder paths")
        extra = tuple((path.parent / d).resolve() for d in dirs)
        missing = [str(d) for d in extra if not d.is_dir()]
        if missing:
            raise RobotConfigError(f"{path}: key 'package_dirs': no folder {', '.join(missing)}")
        package_dirs = (*extra, *package_dirs)

    locked = data.get("locked_joints", {})
    if not isinstance(locked, dict):
        raise RobotConfigError(f"{path}: key 'locked_joints' must be a table name = position")
    for k, v in locked.items():
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise RobotConfigError(f"{path}: locked_joints.{k} must be a finite number, got {v!r}")

    camera = _get(data, "camera", dict, path)
    parent = _get(camera, "parent", str, path, "camera.")
    limits = _get(data, "limits", dict, path) if "limits" in data else {}
    unknown = set(limits) - {"velocity", "acceleration"}
    if unknown:
        raise RobotConfigError(f"{path}: unknown keys in [limits]: {sorted(unknown)}")
    velocity, acceleration = (_floats(limits[k], f"limits.{k}", path) if k in limits else None
                              for k in ("velocity", "acceleration"))
    for key, vals in (("limits.velocity", velocity or ()), ("limits.acceleration", acceleration or ())):
        if any(v <= 0 for v in vals):
            raise RobotConfigError(f"{path}: key {key!r} must be > 0")

    return RobotConfig(
        name=path.stem,
        path=path,
        urdf=urdf,
        package_dirs=package_dirs,
        locked_joints=tuple(locked),
        locked_positions=tuple(float(v) for v in locked.values()),
        camera_parent=parent,
        camera_mount=_mount(camera, path),
        q_home=_floats(_get(data, "q_home", list, path), "q_home", path),
        velocity_limits=velocity,
        acceleration_limits=acceleration,
        description=_get(data, "description", str, path) if "description" in data else "",
    )
