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

Scenario and robot files are read by :func:`read_yaml` (PyYAML's safe loader, so no tag runs
code), with these rules: at most :data:`MAX_YAML_BYTES` bytes of UTF-8 text; a key given
twice in one mapping is an error naming the line; numbers follow YAML 1.2, so ``1e-6`` is a
number, not a string; a document expanding to more than :data:`MAX_YAML_VALUES` values (YAML
aliases can repeat a node exponentially) or nested deeper than :data:`MAX_YAML_DEPTH` levels
is refused.
"""

from __future__ import annotations

import math
import os
import re
import stat
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from wbc.exceptions import ConfigError, RobotConfigError, brief, shorten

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

#: Makes the error of one field of the config file being read: ``fail(field, message)``.
_Fail = Callable[[str, str], RobotConfigError]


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
                f"unknown robot config {brief(name_or_path)}; bundled configs: "
                f"{', '.join(bundled_config_names())} (or give a path to a .yaml file)"
            )
    return parse_robot_config(read_yaml(path, RobotConfigError, "robot config"), source=path)


MAX_YAML_BYTES = 1 << 20
"""Largest scenario or robot file, bytes (the shipped ones hold a few kB)."""
MAX_YAML_VALUES = 100_000
"""Most values (scalars, lists, mappings, keys) a document may expand to."""
MAX_YAML_DEPTH = 40
"""Deepest nesting of lists and mappings in a document."""

_FLOAT_TAG = "tag:yaml.org,2002:float"
#: YAML 1.2's floats (a dot or an exponent, or .inf/.nan), underscores allowed as in 1.1.
_FLOAT = re.compile(
    r"""^(?:[-+]?[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.VERBOSE,
)


class DuplicateKeyError(yaml.YAMLError):
    """A mapping of a YAML document has the same key twice."""


class YamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats (``1e-6``) and duplicate keys refused."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        if isinstance(node, yaml.MappingNode):
            lines: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # "<<: *base": the mapping's own keys override the merged ones
                key = self.construct_object(key_node, deep=True)
                try:
                    first = lines.get(key)
                except TypeError:
                    continue  # unhashable: refused by PyYAML below
                line = key_node.start_mark.line + 1
                if first is not None:
                    raise DuplicateKeyError(
                        f"line {line}: the key {brief(key)} is given twice in one mapping "
                        f"(first on line {first}); remove one"
                    )
                lines[key] = line
        return super().construct_mapping(node, deep)


YamlLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != _FLOAT_TAG]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
YamlLoader.add_implicit_resolver(_FLOAT_TAG, _FLOAT, list("-+0123456789."))


def parse_yaml(text: str, name: str = "<text>") -> Any:
    """The document of ``text`` (rules of the module docstring; ``name`` for the messages).

    Raises:
        yaml.YAMLError: Not YAML, or a duplicate key (:class:`DuplicateKeyError`).
        ConfigError: Too large or too deeply nested.
    """
    loader = YamlLoader(text)
    loader.name = name
    try:
        document = loader.get_single_data()
    except RecursionError:
        raise ConfigError(f"{name}: nested too deeply") from None
    finally:
        loader.dispose()
    check_document_size(document, name)
    return document


def check_document_size(document: Any, where: str) -> None:
    """Refuse a document expanding to more than :data:`MAX_YAML_VALUES` values or nested
    deeper than :data:`MAX_YAML_DEPTH` (without expanding it).

    Raises:
        ConfigError: Naming ``where``.
    """
    count, pending = 0, [(document, 0)]
    while pending:
        value, depth = pending.pop()
        count += 1
        if count > MAX_YAML_VALUES:
            raise ConfigError(
                f"{where}: expands to more than {MAX_YAML_VALUES} values (YAML aliases that "
                "repeat a node?); a scenario needs a few hundred"
            )
        if depth > MAX_YAML_DEPTH:
            raise ConfigError(f"{where}: nested more than {MAX_YAML_DEPTH} levels deep")
        if isinstance(value, dict):
            pending.extend((item, depth + 1) for pair in value.items() for item in pair)
        elif isinstance(value, list | tuple):
            pending.extend((item, depth + 1) for item in value)


def read_text_file(path: Path, error: type[ConfigError], what: str) -> str:
    """The UTF-8 text of a regular file of at most :data:`MAX_YAML_BYTES` bytes.

    Raises:
        error: Naming the file: missing, a directory, a loop of symbolic links, unreadable,
            too large, or not UTF-8.
    """
    try:
        info = os.stat(path)
    except FileNotFoundError:
        dangling = " (a symbolic link to a missing file)" if os.path.islink(path) else ""
        raise error(f"{what} file not found: {path}{dangling}") from None
    except OSError as exc:
        raise error(f"cannot read the {what} file {path}: {exc.strerror}") from None
    except ValueError:  # a NUL in the path
        raise error(f"{brief(str(path))} is not a file path") from None
    if stat.S_ISDIR(info.st_mode):
        raise error(f"{path} is a directory, not a {what} file")
    if not stat.S_ISREG(info.st_mode):
        raise error(f"{path} is not a regular file (a {what} is a YAML file)")
    if info.st_size > MAX_YAML_BYTES:
        raise error(
            f"{path}: {info.st_size} bytes; a {what} file may hold at most {MAX_YAML_BYTES}"
        )
    try:
        with open(path, "rb") as stream:
            data = stream.read(MAX_YAML_BYTES + 1)
    except OSError as exc:
        raise error(f"cannot read the {what} file {path}: {exc.strerror}") from None
    if len(data) > MAX_YAML_BYTES:
        raise error(f"{path}: more than {MAX_YAML_BYTES} bytes; too large for a {what} file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise error(
            f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} on line {line}); save it "
            "as UTF-8"
        ) from None


def read_yaml(path: Path, error: type[ConfigError], what: str) -> Any:
    """Parse a YAML file (:func:`parse_yaml`), raising ``error`` naming the file when it is
    missing, unreadable, too large, not UTF-8 or not valid YAML."""
    text = read_text_file(path, error, what)
    try:
        return parse_yaml(text, str(path))
    except DuplicateKeyError as exc:
        raise error(f"{path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML: {shorten(str(exc))}") from None
    except ConfigError as exc:
        raise error(str(exc)) from None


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
                f"unknown joint {brief(joint)} (not a movable joint of {urdf_path.name})",
            )
    if len(set(controlled)) != len(controlled):
        raise fail("controlled_joints", "a joint is listed twice")

    locked_raw = _float_mapping(raw.get("locked_posture", {}), "locked_posture", fail)
    for joint in locked_raw:
        if joint not in joints:
            raise fail("locked_posture", f"unknown joint {brief(joint)}")
        if joint in controlled:
            raise fail("locked_posture", f"joint {brief(joint)} is controlled, it cannot be locked")
    locked = {j: locked_raw.get(j, 0.0) for j in joints if j not in controlled}

    home_raw = _float_mapping(raw.get("home_posture", {}), "home_posture", fail)
    for joint in home_raw:
        if joint not in controlled:
            raise fail("home_posture", f"joint {brief(joint)} is not a controlled joint")
    home = {j: home_raw.get(j, 0.0) for j in controlled}

    links = _urdf_links(urdf_path)
    base_link = raw.get("base_link")
    if not isinstance(base_link, str) or base_link not in links:
        raise fail("base_link", f"must name a link of {urdf_path.name}, got {brief(base_link)}")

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
        raise fail("torque_limit", f"must be a positive number (N m), got {brief(torque_limit)}")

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


def _resolve_urdf(raw: dict, source: Path, fail: _Fail) -> Path:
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
            "robot",
            f"{brief(robot)} is not an icub-models robot; available: {', '.join(sorted(names))}",
        )
    path = Path(icub_models.get_model_file(robot))
    if not path.is_file():
        raise fail("robot", f"icub-models has no URDF file for {brief(robot)} at {path}")
    return path


def _urdf_root(urdf_path: Path) -> ET.Element:
    return ET.parse(urdf_path).getroot()


def _urdf_movable_joints(urdf_path: Path, fail: _Fail) -> set[str]:
    try:
        root = _urdf_root(urdf_path)
    except Exception as exc:  # xml.etree raises ParseError, OSError
        raise fail("urdf", f"cannot read {urdf_path}: {exc}") from exc
    return {
        j.get("name", "")
        for j in root.iter("joint")
        if j.get("type") in ("revolute", "continuous", "prismatic")
    }


def _urdf_links(urdf_path: Path) -> set[str]:
    return {link.get("name", "") for link in _urdf_root(urdf_path).iter("link")}


def _float_mapping(value: Any, field: str, fail: _Fail) -> dict[str, float]:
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
            raise fail(f"{field}.{key}", f"must be a finite number, got {brief(number)}")
        out[str(key)] = float(number)
    return out


def _parse_foot(name: str, spec: Any, links: set[str], fail: _Fail) -> FootConfig:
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
        raise fail(f"{field}.frame", f"{brief(frame)} is not a link of the URDF")
    bounds = {}
    for axis in ("x", "y"):
        value = spec.get(axis)
        if (
            not isinstance(value, list | tuple)
            or len(value) != 2
            or not all(isinstance(v, int | float) and math.isfinite(v) for v in value)
        ):
            raise fail(f"{field}.{axis}", f"must be [min, max] in metres, got {brief(value)}")
        low, high = float(value[0]), float(value[1])
        if not low < high:
            raise fail(f"{field}.{axis}", f"min must be < max, got [{low}, {high}]")
        bounds[axis] = (low, high)
    return FootConfig(name=name, frame=frame, x=bounds["x"], y=bounds["y"])
