"""Robot configuration: which robot, which joints are torque-controlled, the locked posture.

A robot config is a small YAML file (see ``wbc/robot/configs/``)::

    robot: iCubGazeboV2_5          # a robot of the icub-models package ...
    # urdf: path/to/model.urdf     # ... or an explicit URDF file (relative to the YAML file)
    base_link: root_link
    controlled_joints: [l_hip_pitch, ...]
    locked_posture: {neck_pitch: 0.0}   # rad; joints not controlled and not listed: 0
    home_posture: {l_knee: -0.5}        # rad; initial posture of the controlled joints
    feet:
      left:  {frame: l_sole, x: [-0.07, 0.12], y: [-0.045, 0.045]}
      right: {frame: r_sole, x: [-0.07, 0.12], y: [-0.045, 0.045]}
    torque_limit: 60.0                  # N m, per actuated joint
    armature: {l_knee: 0.1367}          # kg m^2, reflected motor inertia; not listed: 0

Everything is validated against the URDF when the config is loaded: a wrong key, an unknown
joint, a missing file or an impossible foot rectangle raises :class:`RobotConfigError` naming
the file and the field, before any model is built.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from wbc.exceptions import ConfigError, RobotConfigError

_CONFIG_KEYS = {
    "robot",
    "urdf",
    "base_link",
    "controlled_joints",
    "locked_posture",
    "home_posture",
    "feet",
    "torque_limit",
    "armature",
}
_FOOT_KEYS = {"frame", "x", "y"}


@dataclass(frozen=True)
class FootConfig:
    """One foot: the sole frame and its contact rectangle.

    Attributes:
        name: Foot name used everywhere in wbc (``"left"``, ``"right"``).
        frame: URDF link name of the sole frame (z normal to the sole, pointing into the foot).
        x: ``(x_min, x_max)`` of the contact rectangle in the sole frame, m.
        y: ``(y_min, y_max)`` of the contact rectangle in the sole frame, m.
    """

    name: str
    frame: str
    x: tuple[float, float]
    y: tuple[float, float]


@dataclass(frozen=True)
class RobotConfig:
    """A validated robot configuration.

    Attributes:
        name: Config name (file stem), e.g. ``"iCubGazeboV2_5"``.
        source: The YAML file this config was read from.
        urdf_path: The URDF describing the full robot.
        base_link: Link carrying the floating base.
        controlled_joints: The torque-controlled joints, in the order wbc uses for ``s``.
        locked_posture: Position of every locked joint, rad (or m for prismatic joints).
        home_posture: Initial position of every controlled joint, rad.
        feet: The feet, by name.
        torque_limit: Actuator torque limit, N m, identical for every controlled joint.
        armature: Reflected motor inertia of controlled joints, kg m^2 (joints not listed:
            none). Part of the robot: both the controller's model and the plant have it.
    """

    name: str
    source: Path
    urdf_path: Path
    base_link: str
    controlled_joints: tuple[str, ...]
    locked_posture: Mapping[str, float]
    home_posture: Mapping[str, float]
    feet: Mapping[str, FootConfig]
    torque_limit: float
    armature: Mapping[str, float] = field(default_factory=dict)


def bundled_config_path(name: str) -> Path:
    """Path of a robot config shipped with wbc (``wbc/robot/configs/NAME.yaml``)."""
    return Path(str(resources.files("wbc.robot") / "configs" / f"{name}.yaml"))


def bundled_config_names() -> list[str]:
    """Names of the robot configs shipped with wbc."""
    folder = resources.files("wbc.robot") / "configs"
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_robot_config(name_or_path: str | Path) -> RobotConfig:
    """Load and validate a robot config.

    Args:
        name_or_path: A bundled config name (see :func:`bundled_config_names`) or a YAML path.

    Returns:
        The validated config.

    Raises:
        RobotConfigError: The file is missing, unreadable, or a field is invalid.
    """
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = bundled_config_path(str(name_or_path))
        if not path.is_file():
            raise RobotConfigError(
                f"unknown robot config {name_or_path!r}; bundled configs: "
                f"{', '.join(bundled_config_names())} (or give a path to a .yaml file)"
            )
    return parse_robot_config(read_yaml(path, RobotConfigError, "robot config"), source=path)


def read_yaml(path: Path, error: type[ConfigError], what: str) -> Any:
    """Parse a YAML file, raising ``error`` (naming the file) when it is missing or invalid."""
    if not path.is_file():
        raise error(f"{what} file not found: {path}")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML: {exc}") from exc


def parse_robot_config(raw: Any, source: Path) -> RobotConfig:
    """Validate the mapping read from a robot config YAML file.

    Args:
        raw: The parsed YAML document.
        source: The file it came from (used in error messages and to resolve ``urdf``).

    Raises:
        RobotConfigError: A field is missing, unknown or invalid; the message names it.
    """

    def fail(field: str, message: str) -> RobotConfigError:
        return RobotConfigError(f"{source}: field '{field}': {message}")

    if not isinstance(raw, dict):
        raise RobotConfigError(f"{source}: expected a mapping at the top level")
    unknown = set(raw) - _CONFIG_KEYS
    if unknown:
        raise fail(
            sorted(unknown)[0], f"unknown key; allowed keys: {', '.join(sorted(_CONFIG_KEYS))}"
        )
    urdf_path = _resolve_urdf(raw, source, fail)
    joints = _urdf_movable_joints(urdf_path, fail)

    controlled = raw.get("controlled_joints")
    if not isinstance(controlled, list) or not controlled:
        raise fail("controlled_joints", "must be a non-empty list of joint names")
    for joint in controlled:
        if joint not in joints:
            raise fail(
                "controlled_joints",
                f"unknown joint {joint!r} (not a movable joint of {urdf_path.name})",
            )
    if len(set(controlled)) != len(controlled):
        raise fail("controlled_joints", "a joint is listed twice")

    locked_raw = _float_mapping(raw.get("locked_posture", {}), "locked_posture", fail)
    for joint in locked_raw:
        if joint not in joints:
            raise fail("locked_posture", f"unknown joint {joint!r}")
        if joint in controlled:
            raise fail("locked_posture", f"joint {joint!r} is controlled, it cannot be locked")
    locked = {j: locked_raw.get(j, 0.0) for j in joints if j not in controlled}

    home_raw = _float_mapping(raw.get("home_posture", {}), "home_posture", fail)
    for joint in home_raw:
        if joint not in controlled:
            raise fail("home_posture", f"joint {joint!r} is not a controlled joint")
    home = {j: home_raw.get(j, 0.0) for j in controlled}

    links = _urdf_links(urdf_path)
    base_link = raw.get("base_link")
    if not isinstance(base_link, str) or base_link not in links:
        raise fail("base_link", f"must name a link of {urdf_path.name}, got {base_link!r}")

    feet_raw = raw.get("feet")
    if not isinstance(feet_raw, dict) or not feet_raw:
        raise fail("feet", "must map foot names to {frame, x, y}")
    feet = {name: _parse_foot(name, spec, links, fail) for name, spec in feet_raw.items()}

    torque_limit = raw.get("torque_limit", 60.0)
    if (
        isinstance(torque_limit, bool)
        or not isinstance(torque_limit, int | float)
        or not torque_limit > 0
    ):
        raise fail("torque_limit", f"must be a positive number (N m), got {torque_limit!r}")

    if not isinstance(raw.get("armature") or {}, dict):
        raise fail("armature", "must map controlled joints to reflected inertias, kg m^2")
    armature = _float_mapping(raw.get("armature", {}), "armature", fail)
    for joint, value in armature.items():
        if joint not in controlled:
            raise fail("armature", f"joint {joint!r} is not a controlled joint")
        if value < 0:
            raise fail(f"armature.{joint}", f"must be >= 0 kg m^2, got {value}")

    return RobotConfig(
        name=source.stem,
        source=source,
        urdf_path=urdf_path,
        base_link=base_link,
        controlled_joints=tuple(controlled),
        locked_posture=locked,
        home_posture=home,
        feet=feet,
        torque_limit=float(torque_limit),
        armature=armature,
    )


def _resolve_urdf(raw: dict, source: Path, fail) -> Path:
    if "urdf" in raw and raw["urdf"] is not None:
        path = Path(raw["urdf"])
        if not path.is_absolute():
            path = source.parent / path
        if not path.is_file():
            raise fail("urdf", f"file not found: {path}")
        return path
    robot = raw.get("robot")
    if not isinstance(robot, str):
        raise fail("robot", "give an icub-models robot name (or a 'urdf' path)")
    import icub_models

    names = icub_models.get_robot_names()
    if robot not in names:
        raise fail(
            "robot", f"{robot!r} is not an icub-models robot; available: {', '.join(sorted(names))}"
        )
    path = Path(icub_models.get_model_file(robot))
    if not path.is_file():
        raise fail("robot", f"icub-models has no URDF file for {robot!r} at {path}")
    return path


def _urdf_root(urdf_path: Path):
    import xml.etree.ElementTree as ET

    return ET.parse(urdf_path).getroot()


def _urdf_movable_joints(urdf_path: Path, fail) -> set[str]:
    try:
        root = _urdf_root(urdf_path)
    except Exception as exc:  # xml.etree raises ParseError, OSError
        raise fail("urdf", f"cannot read {urdf_path}: {exc}") from exc
    return {
        j.get("name")
        for j in root.iter("joint")
        if j.get("type") in ("revolute", "continuous", "prismatic")
    }


def _urdf_links(urdf_path: Path) -> set[str]:
    return {link.get("name") for link in _urdf_root(urdf_path).iter("link")}


def _float_mapping(value: Any, field: str, fail) -> dict[str, float]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise fail(field, "must map joint names to positions")
    out = {}
    for key, number in value.items():
        if (
            isinstance(number, bool)
            or not isinstance(number, int | float)
            or not math.isfinite(number)
        ):
            raise fail(f"{field}.{key}", f"must be a finite number, got {number!r}")
        out[str(key)] = float(number)
    return out


def _parse_foot(name: str, spec: Any, links: set[str], fail) -> FootConfig:
    field = f"feet.{name}"
    if not isinstance(spec, dict):
        raise fail(field, "must be a mapping with keys frame, x, y")
    unknown = set(spec) - _FOOT_KEYS
    if unknown:
        raise fail(
            f"{field}.{sorted(unknown)[0]}",
            f"unknown key; allowed: {', '.join(sorted(_FOOT_KEYS))}",
        )
    frame = spec.get("frame")
    if frame not in links:
        raise fail(f"{field}.frame", f"{frame!r} is not a link of the URDF")
    bounds = {}
    for axis in ("x", "y"):
        value = spec.get(axis)
        if (
            not isinstance(value, list | tuple)
            or len(value) != 2
            or not all(isinstance(v, int | float) and math.isfinite(v) for v in value)
        ):
            raise fail(f"{field}.{axis}", f"must be [min, max] in metres, got {value!r}")
        low, high = float(value[0]), float(value[1])
        if not low < high:
            raise fail(f"{field}.{axis}", f"min must be < max, got [{low}, {high}]")
        bounds[axis] = (low, high)
    return FootConfig(name=name, frame=frame, x=bounds["x"], y=bounds["y"])
