"""Scenario files: one YAML file per experiment, validated before anything runs.

A scenario names the robot, the contact model every controller uses, the simulation, the
controller rate and gains, the state machine and its references, disturbances, the
force/torque measurement model, and the backends to run. See ``scenarios/*.yaml`` and
``docs/scenarios.md`` for every key. A typo, an unknown key, a wrong type or an out-of-range
value raises :class:`ScenarioError` naming the file, the key and what is allowed.

A run can change keys of a file without editing it: overrides ``KEY=VALUE`` (the command
line's ``--set``), ``KEY`` a dotted path into the document (a list entry by its index:
``backends.2.options.k_e``), ``VALUE`` read as YAML. They are applied before the validation,
which checks them as it checks the file; what a comparison records is the file with them
applied (:func:`scenario_document`).
"""

from __future__ import annotations

import copy
import fnmatch
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from wbc.exceptions import ConfigError
from wbc.plant.actuation import ActuationParameters, JointValues
from wbc.plant.model_error import LinkPerturbation, ModelError, Payload
from wbc.plant.sensing import EstimationNoise, SensingParameters, whole_steps

_REQUIRED = object()


class ScenarioError(ConfigError):
    """A scenario file is invalid; the message names the file and the key."""


class Section:
    """Reads one mapping of a scenario file, checking every key it is asked for."""

    def __init__(self, raw: Any, where: str, source: Path) -> None:
        self.where, self.source = where, source
        if raw is None:
            raw = {}
        if not isinstance(raw, dict):
            raise self.error("", f"must be a mapping, got {type(raw).__name__}")
        self.raw = raw
        self.known: list[str] = []

    def error(self, key: str, message: str) -> ScenarioError:
        path = ".".join(p for p in (self.where, key) if p) or "<top level>"
        return ScenarioError(f"{self.source}: key '{path}': {message}")

    def value(self, key: str, default: Any = _REQUIRED) -> Any:
        self.known.append(key)
        if key not in self.raw or self.raw[key] is None:
            if default is _REQUIRED:
                raise self.error(key, "is required")
            return default
        return self.raw[key]

    def number(
        self,
        key: str,
        default: Any = _REQUIRED,
        low: float | None = None,
        high: float | None = None,
        strict_low: bool = False,
    ) -> float:
        value = self.value(key, default)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise self.error(key, f"must be a finite number, got {value!r}")
        if low is not None and (value <= low if strict_low else value < low):
            raise self.error(key, f"must be {'>' if strict_low else '>='} {low}, got {value}")
        if high is not None and value > high:
            raise self.error(key, f"must be <= {high}, got {value}")
        return float(value)

    def integer(self, key: str, default: Any = _REQUIRED, low: int | None = None) -> int:
        value = self.value(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {value!r}")
        if low is not None and value < low:
            raise self.error(key, f"must be >= {low}, got {value}")
        return value

    def text(self, key: str, default: Any = _REQUIRED, allowed: tuple[str, ...] = ()) -> str:
        value = self.value(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        if allowed and value not in allowed:
            raise self.error(key, f"must be one of {', '.join(allowed)}; got {value!r}")
        return value

    def vector(self, key: str, size: int, default: Any = _REQUIRED) -> tuple[float, ...]:
        value = self.value(key, default)
        if isinstance(value, int | float) and not isinstance(value, bool):
            value = [value] * size
        if (
            not isinstance(value, list | tuple)
            or len(value) != size
            or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in value
            )
        ):
            raise self.error(key, f"must be a list of {size} finite numbers, got {value!r}")
        return tuple(float(v) for v in value)

    def section(self, key: str) -> Section:
        return Section(
            self.value(key, {}), f"{self.where}.{key}" if self.where else key, self.source
        )

    def done(self) -> None:
        unknown = sorted(set(self.raw) - set(self.known))
        if unknown:
            raise self.error(
                unknown[0], f"unknown key; allowed keys: {', '.join(sorted(self.known))}"
            )


@dataclass(frozen=True)
class ContactParameters:
    """Contact model shared by every controller (the foot rectangles come from the robot).

    Attributes:
        mu: Friction coefficient ``mu_c`` the controllers assume.
        mu_z: Torsional friction coefficient, m.
        fz_min: Minimum normal force, N.
        cop_margin: The controllers' contact rectangle is the sole's shrunk by this much on
            every side, m (0: the sole itself; the simulated sole is never shrunk).
    """

    mu: float = 1.0 / 3.0
    mu_z: float = 1.0 / 75.0
    fz_min: float = 10.0
    cop_margin: float = 0.0


# --- The plant is not the model (model_error, actuation, sensing, simulation.contact) ----------
# Their parsing and checks are the block at the end of this module.


@dataclass(frozen=True)
class SimulationContact:
    """MuJoCo's contact parameters between the soles and the ground (MuJoCo's meaning; the
    defaults are the plant's until now, see :class:`wbc.robot.SceneOptions`).

    Attributes:
        solref: ``(time constant s, damping ratio)``, or ``(-stiffness, -damping)``.
        solimp: ``(d_min, d_max, width m, midpoint, power)``.
        condim: 3 (sliding friction), 4 (+ torsional) or 6 (+ rolling).
        impratio: Frictional-to-normal constraint impedance ratio.
        torsional_friction: Torsional friction coefficient, m (acts with ``condim >= 4``).
    """

    solref: tuple[float, float] = (0.005, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    condim: int = 3
    impratio: float = 1.0
    torsional_friction: float = 0.005

    def scene_options(self) -> dict[str, Any]:
        """The :class:`wbc.robot.SceneOptions` keywords of these parameters."""
        return {
            "solref": self.solref,
            "solimp": self.solimp,
            "condim": self.condim,
            "impratio": self.impratio,
            "torsional_friction": self.torsional_friction,
        }


# --- end of the plant block ---------------------------------------------------------------------


@dataclass(frozen=True)
class SimulationParameters:
    """MuJoCo plant settings.

    Attributes:
        timestep: Simulation step, s (1 ms by default).
        duration: Simulated time, s.
        friction: Sliding friction of soles and ground in the simulator.
        cone: ``"elliptic"`` or ``"pyramidal"`` (MuJoCo's friction cone).
        torque_limit: Motor torque limit, N m (None: the robot config's).
        joint_damping: Viscous joint damping of the plant, N m s/rad.
        settle_time: Time the robot settles on the ground under a stiff joint PD before the
            run starts (not logged; the same initial state for every backend), s.
        contact: MuJoCo's contact parameters.
    """

    timestep: float = 0.001
    duration: float = 10.0
    friction: float = 1.0
    cone: str = "elliptic"
    torque_limit: float | None = None
    joint_damping: float = 0.0
    settle_time: float = 1.0
    contact: SimulationContact = field(default_factory=SimulationContact)


@dataclass(frozen=True)
class StateMachineParameters:
    """Which reference generator runs and its timings (see :mod:`wbc.sim.state_machine`).

    Attributes:
        kind: ``"balancing"`` (two feet, fixed references) or ``"contact_switching"``.
        settings: The kind's own validated settings (see the state machine module).
    """

    kind: str = "balancing"
    settings: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Disturbance:
    """An external wrench on a link.

    Attributes:
        link: Body of the robot it is applied to (at the body's centre of mass, world axes).
        force: N, world axes, shape (3,).
        torque: N m, world axes, shape (3,).
        start: Start time, s.
        duration: Duration, s.
        profile: ``"step"`` (constant) or ``"half_sine"`` (smooth pulse with the given peak).
    """

    link: str
    force: tuple[float, float, float]
    torque: tuple[float, float, float]
    start: float
    duration: float
    profile: str = "step"


@dataclass(frozen=True)
class MeasurementParameters:
    """Force/torque sensor model.

    Attributes:
        offsets: Per foot, constant offset on ``(f, M)``, shape (6,).
        noise_std: Per foot, white-noise standard deviation, shape (6,).
        seed: Noise seed.
    """

    offsets: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    noise_std: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    seed: int = 0


@dataclass(frozen=True)
class BackendRun:
    """One backend to run on the scenario.

    Attributes:
        label: Unique name of the run in logs and reports (defaults to the backend name).
        backend: Registered backend name.
        options: Keyword options of the backend's constructor.
        momentum_gains: Overrides of the momentum-task gains for this run.
        posture_gains: Overrides of the postural gains for this run.
    """

    label: str
    backend: str
    options: Mapping[str, Any]
    momentum_gains: Mapping[str, Any]
    posture_gains: Mapping[str, Any]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    Attributes:
        name: Scenario name (file stem unless given).
        source: The YAML file.
        description: Free text.
        robot: Robot config name or path.
        contacts: Contact model of the controllers.
        simulation: Plant settings.
        control_rate: Controller rate, Hz (the simulation step must divide its period).
        orientation_gain: Gain of the base-orientation task, 1/s (0: no such task, the
            paper; :class:`wbc.tasks.BaseOrientationTask`).
        momentum_gains: Momentum-task gains (``kp_com``, ``kd_com``, ``kp_angular``,
            ``ki_angular``) shared by every run unless overridden.
        posture_gains: Postural gains (``kp``, ``kd``) shared by every run unless overridden.
        state_machine: Reference generator.
        disturbances: External wrenches.
        measurement: Force/torque sensor model.
        backends: Runs, in order.
        overrides: The ``(KEY, VALUE)`` overrides applied to the file, in order.
        model_error: How the controller's model differs from the plant.
        actuation: The plant's actuators.
        sensing: What the controller reads of the plant.
    """

    name: str
    source: Path
    description: str
    robot: str
    contacts: ContactParameters
    simulation: SimulationParameters
    control_rate: float
    orientation_gain: float
    momentum_gains: Mapping[str, Any]
    posture_gains: Mapping[str, Any]
    state_machine: StateMachineParameters
    disturbances: tuple[Disturbance, ...]
    measurement: MeasurementParameters
    backends: tuple[BackendRun, ...]
    overrides: tuple[tuple[str, Any], ...] = ()
    model_error: ModelError = field(default_factory=ModelError)
    actuation: ActuationParameters = field(default_factory=ActuationParameters)
    sensing: SensingParameters = field(default_factory=SensingParameters)

    @property
    def control_period(self) -> float:
        """Controller period, s."""
        return 1.0 / self.control_rate

    @property
    def substeps(self) -> int:
        """Simulation steps per control step."""
        return round(self.control_period / self.simulation.timestep)

    def backend_run(self, label: str) -> BackendRun:
        """The run with this label.

        Raises:
            ScenarioError: No run has this label (the message lists the labels).
        """
        for run in self.backends:
            if run.label == label:
                return run
        available = ", ".join(b.label for b in self.backends)
        raise ScenarioError(f"{self.source}: no backend run labelled {label!r}; runs: {available}")

    def with_backends(self, labels: list[str]) -> Scenario:
        """A copy that runs only the backends with these labels (or backend names)."""
        chosen = tuple(b for b in self.backends if b.label in labels or b.backend in labels)
        if not chosen:
            available = ", ".join(b.label for b in self.backends)
            raise ScenarioError(f"{self.source}: no backend run named {labels}; runs: {available}")
        return replace(self, backends=chosen)


def parse_override(text: str) -> tuple[str, Any]:
    """``"KEY=VALUE"`` as ``(KEY, VALUE)``, the value read as YAML (``4`` a number, ``[1, 0]``
    a list, ``radial`` a string).

    Raises:
        ScenarioError: No ``=``, an empty key or part of a key, or a value that is not YAML.
    """
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key or not all(key.split(".")):
        raise ScenarioError(
            f"--set {text!r}: expected KEY=VALUE, KEY a dotted path such as simulation.duration"
        )
    try:
        return key, yaml.safe_load(value)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"--set {key}: the value {value!r} is not YAML ({exc})") from exc


def apply_overrides(raw: Any, overrides: Sequence[tuple[str, Any]], source: Path) -> Any:
    """A copy of the document ``raw`` with each ``(KEY, VALUE)`` set, in order.

    A missing last part of a key is added (the validation then says whether it is allowed);
    every part before it must lead to a mapping, or to a list through an index.

    Raises:
        ScenarioError: A part of a key leads nowhere; the message names the file and the key.
    """
    document = copy.deepcopy(raw) if raw is not None else {}
    for key, value in overrides:
        parts = key.split(".")
        node = document
        for depth, part in enumerate(parts):
            where = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                if not (part.isdigit() and int(part) < len(node)):
                    raise ScenarioError(
                        f"{source}: --set {key}: '{where}' needs an index below {len(node)}"
                    )
                index: Any = int(part)
            elif isinstance(node, dict):
                index = part
            else:
                raise ScenarioError(
                    f"{source}: --set {key}: '{where}' is inside a "
                    f"{type(node).__name__}, not a mapping or a list"
                )
            if depth == len(parts) - 1:
                node[index] = value
            else:
                if isinstance(node, dict) and node.get(index) is None:
                    node[index] = {}
                node = node[index]
    return document


def scenario_document(scenario: Scenario) -> str:
    """The YAML text a run of ``scenario`` used: its file, or, with overrides, the file's
    document with them applied, after a comment naming them."""
    text = scenario.source.read_text()
    if not scenario.overrides:
        return text
    document = apply_overrides(yaml.safe_load(text), scenario.overrides, scenario.source)
    changes = ", ".join(
        f"{key}={json.dumps(value, default=str)}" for key, value in scenario.overrides
    )
    header = f"# {scenario.source} with --set {changes}\n"
    return header + yaml.safe_dump(document, sort_keys=False, default_flow_style=None)


def load_scenario(path: str | Path, overrides: Sequence[tuple[str, Any]] = ()) -> Scenario:
    """Read and validate a scenario file (the robot, backends and links are checked too).

    Args:
        path: The YAML file.
        overrides: ``(KEY, VALUE)`` pairs set in the document before the validation (see the
            module docstring; :func:`parse_override` reads them from ``KEY=VALUE``).

    Raises:
        ScenarioError: The file is missing, not YAML, any key is invalid, or an override leads
            nowhere.
    """
    from wbc.robot.config import read_yaml

    source = Path(path)
    raw = read_yaml(source, ScenarioError, "scenario")
    overrides = tuple(overrides)
    if overrides:
        raw = apply_overrides(raw, overrides, source)
    scenario = replace(parse_scenario(raw, source), overrides=overrides)
    _check_against_robot(scenario)
    return scenario


def parse_scenario(raw: Any, source: Path) -> Scenario:
    """Validate the scenario mapping (types, ranges, unknown keys); no model is built."""
    from wbc.backends import backend_names
    from wbc.backends.registry import is_backend_path
    from wbc.sim.state_machine import STATE_MACHINES

    top = Section(raw, "", source)
    name = top.text("name", source.stem)
    description = top.text("description", "")
    robot = top.text("robot", "iCubGazeboV2_5")

    sec = top.section("contacts")
    contacts = ContactParameters(
        mu=sec.number("mu", 1.0 / 3.0, low=0.0, strict_low=True),
        mu_z=sec.number("mu_z", 1.0 / 75.0, low=0.0),
        fz_min=sec.number("fz_min", 10.0, low=0.0),
        cop_margin=sec.number("cop_margin", 0.0, low=0.0, high=0.04),
    )
    sec.done()

    sec = top.section("simulation")
    simulation = SimulationParameters(
        timestep=sec.number("timestep", 0.001, low=0.0, strict_low=True, high=0.01),
        duration=sec.number("duration", 10.0, low=0.0, strict_low=True, high=600.0),
        friction=sec.number("friction", 1.0, low=0.0, strict_low=True),
        cone=sec.text("cone", "elliptic", allowed=("elliptic", "pyramidal")),
        torque_limit=(
            None
            if sec.value("torque_limit", None) is None
            else sec.number("torque_limit", low=0.0, strict_low=True)
        ),
        joint_damping=sec.number("joint_damping", 0.0, low=0.0),
        settle_time=sec.number("settle_time", 1.0, low=0.0, high=10.0),
    )
    simulation = replace(simulation, contact=_contact(sec.section("contact"), simulation.timestep))
    sec.done()

    sec = top.section("controller")
    control_rate = sec.number("rate", 100.0, low=1.0, high=10000.0)
    orientation_gain = sec.number("orientation_gain", 0.0, low=0.0)
    momentum_gains = _gains(sec.section("momentum_gains"), _MOMENTUM_GAIN_KEYS)
    posture_gains = _posture_gains(sec.section("posture_gains"))
    sec.done()
    period_steps = (1.0 / control_rate) / simulation.timestep
    if abs(period_steps - round(period_steps)) > 1e-9 or round(period_steps) < 1:
        raise top.error(
            "controller.rate",
            f"the control period 1/{control_rate} s must be a whole number of simulation "
            f"steps of {simulation.timestep} s",
        )

    sec = top.section("state_machine")
    if "orientation_gain" in sec.raw:
        raise sec.error(
            "orientation_gain", "moved to controller.orientation_gain (the base-orientation task)"
        )
    kind = sec.text("kind", "balancing", allowed=tuple(sorted(STATE_MACHINES)))
    settings = STATE_MACHINES[kind].validate(sec)
    sec.done()
    state_machine = StateMachineParameters(kind=kind, settings=settings)

    disturbances = []
    raw_disturbances = top.value("disturbances", [])
    if not isinstance(raw_disturbances, list):
        raise top.error("disturbances", "must be a list")
    for i, item in enumerate(raw_disturbances):
        sec = Section(item, f"disturbances[{i}]", source)
        start = sec.number("start", low=0.0)
        disturbances.append(
            Disturbance(
                link=sec.text("link"),
                force=sec.vector("force", 3, (0.0, 0.0, 0.0)),
                torque=sec.vector("torque", 3, (0.0, 0.0, 0.0)),
                start=start,
                duration=sec.number("duration", low=0.0, strict_low=True),
                profile=sec.text("profile", "step", allowed=("step", "half_sine")),
            )
        )
        sec.done()

    sec = top.section("measurement")
    offsets = _per_foot(sec.section("offsets"))
    noise = _per_foot(sec.section("noise_std"))
    for foot, values in noise.items():
        if any(v < 0 for v in values):
            raise sec.error(f"noise_std.{foot}", "standard deviations must be >= 0")
    measurement = MeasurementParameters(offsets, noise, sec.integer("seed", 0, low=0))
    sec.done()

    raw_backends = top.value("backends")
    if not isinstance(raw_backends, list) or not raw_backends:
        raise top.error("backends", "must be a non-empty list of {backend, label, options}")
    runs = []
    for i, item in enumerate(raw_backends):
        sec = Section(item, f"backends[{i}]", source)
        backend = sec.text("backend")
        if backend not in backend_names() and not is_backend_path(backend):
            raise sec.error(
                "backend",
                f"must be one of {', '.join(backend_names())} or a module:Class path; "
                f"got {backend!r}",
            )
        label = sec.text("label", backend)
        options = sec.value("options", {})
        if not isinstance(options, dict):
            raise sec.error("options", "must be a mapping of backend options")
        runs.append(
            BackendRun(
                label=label,
                backend=backend,
                options=options,
                momentum_gains=_gains(sec.section("momentum_gains"), _MOMENTUM_GAIN_KEYS),
                posture_gains=_posture_gains(sec.section("posture_gains")),
            )
        )
        sec.done()
    labels = [r.label for r in runs]
    if len(set(labels)) != len(labels):
        raise top.error("backends", f"labels must be unique, got {labels}")
    plant = _plant_sections(top, simulation, control_rate)
    top.done()

    return Scenario(
        name=name,
        source=source,
        description=description,
        robot=robot,
        contacts=contacts,
        simulation=simulation,
        control_rate=control_rate,
        orientation_gain=orientation_gain,
        momentum_gains=momentum_gains,
        posture_gains=posture_gains,
        state_machine=state_machine,
        disturbances=tuple(disturbances),
        measurement=measurement,
        backends=tuple(runs),
        **plant,
    )


_MOMENTUM_GAIN_KEYS = {"kp_com": 3, "kd_com": 3, "kp_angular": 3, "ki_angular": 3}


def _gains(sec: Section, keys: Mapping[str, int]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, size in keys.items():
        if key in sec.raw:
            value = sec.vector(key, size)
            if any(v < 0 for v in value):
                raise sec.error(key, "gains must be >= 0")
            out[key] = value if size > 1 else value[0]
        else:
            sec.known.append(key)
    sec.done()
    return out


def _posture_gains(sec: Section) -> dict[str, Any]:
    """``kp``/``kd``: a number for every joint, or a mapping of joint-name patterns to numbers.

    Patterns are shell-style (``fnmatch``: ``"*_knee"``, ``"l_*"``, ``"*"``); a later pattern
    overrides an earlier one for the joints both match. Every controlled joint must be matched
    (checked against the robot when the scenario is loaded).
    """
    out: dict[str, Any] = {}
    for key in ("kp", "kd"):
        if key not in sec.raw:
            sec.known.append(key)
            continue
        value = sec.value(key)
        if isinstance(value, dict):
            table = {}
            for pattern, gain in value.items():
                if isinstance(gain, bool) or not isinstance(gain, int | float) or not gain >= 0:
                    raise sec.error(f"{key}.{pattern}", f"must be a number >= 0, got {gain!r}")
                table[str(pattern)] = float(gain)
            out[key] = table
        else:
            out[key] = sec.number(key, low=0.0)
    sec.done()
    return out


def resolve_joint_gains(gains: float | Mapping[str, float], joints: Sequence[str]) -> np.ndarray:
    """Per-joint gains (config order) from a number or a pattern mapping (see above).

    Raises:
        ValueError: A joint is matched by no pattern, or a pattern matches no joint.
    """
    if not isinstance(gains, Mapping):
        return np.full(len(joints), float(gains))
    values = np.full(len(joints), np.nan)
    for pattern, gain in gains.items():
        matched = [i for i, joint in enumerate(joints) if fnmatch.fnmatchcase(joint, pattern)]
        if not matched:
            raise ValueError(f"pattern {pattern!r} matches no controlled joint")
        values[matched] = gain
    missing = [joints[i] for i in np.flatnonzero(np.isnan(values))]
    if missing:
        raise ValueError(f"no gain for joints {', '.join(missing)} (add a pattern, e.g. '*')")
    return values


def _per_foot(sec: Section) -> dict[str, tuple[float, ...]]:
    out = {foot: sec.vector(foot, 6) for foot in list(sec.raw)}
    return out


def _check_against_robot(scenario: Scenario) -> None:
    """Checks that need the robot: feet names, disturbed bodies, backend options."""
    from wbc.backends import make_backend
    from wbc.robot import load_robot

    source = scenario.source
    try:
        robot = load_robot(scenario.robot)
    except ConfigError as exc:
        raise ScenarioError(f"{source}: key 'robot': {exc}") from exc
    measurement = scenario.measurement
    for key, table in (("offsets", measurement.offsets), ("noise_std", measurement.noise_std)):
        for foot in table:
            if foot not in robot.config.feet:
                raise ScenarioError(
                    f"{source}: key 'measurement.{key}.{foot}': unknown foot; "
                    f"feet of {robot.config.name}: {', '.join(robot.config.feet)}"
                )
    model = robot.scene.model
    bodies = {model.body(i).name for i in range(1, model.nbody)}
    for i, disturbance in enumerate(scenario.disturbances):
        if disturbance.link not in bodies:
            raise ScenarioError(
                f"{source}: key 'disturbances[{i}].link': {disturbance.link!r} is not a moving "
                f"body of {robot.config.name}; bodies: {', '.join(sorted(bodies))}"
            )
        end = disturbance.start + disturbance.duration
        if end > scenario.simulation.duration:
            raise ScenarioError(
                f"{source}: key 'disturbances[{i}]': ends after the simulation "
                f"({end} s > {scenario.simulation.duration} s)"
            )
    joints = robot.model.joint_names
    gain_tables = [("controller.posture_gains", scenario.posture_gains)] + [
        (f"backends[{i}].posture_gains", run.posture_gains)
        for i, run in enumerate(scenario.backends)
    ]
    for where, table in gain_tables:
        for key, value in table.items():
            try:
                resolve_joint_gains(value, joints)
            except ValueError as exc:
                raise ScenarioError(f"{source}: key '{where}.{key}': {exc}") from exc
    for i, run in enumerate(scenario.backends):
        try:
            make_backend(run.backend, **dict(run.options))
        except (TypeError, ValueError, LookupError) as exc:
            raise ScenarioError(f"{source}: key 'backends[{i}].options': {exc}") from exc
    _check_plant_against_robot(scenario, robot)


# --- The plant is not the model: model_error, actuation, sensing, simulation.contact ---------
# Every key defaults to off: a file without these sections runs the plant as before.


def _contact(sec: Section, timestep: float) -> SimulationContact:
    defaults = SimulationContact()
    contact = SimulationContact(
        solref=sec.vector("solref", 2, defaults.solref),
        solimp=sec.vector("solimp", 5, defaults.solimp),
        condim=sec.integer("condim", defaults.condim),
        impratio=sec.number("impratio", defaults.impratio, low=0.0, strict_low=True),
        torsional_friction=sec.number("torsional_friction", defaults.torsional_friction, low=0.0),
    )
    sec.done()
    if contact.condim not in (3, 4, 6):
        raise sec.error("condim", f"must be 3, 4 or 6, got {contact.condim}")
    if "torsional_friction" in sec.raw and contact.condim == 3:
        raise sec.error("torsional_friction", "acts only with condim 4 or 6 (condim is 3)")
    from wbc.robot.mujoco_scene import SceneOptions

    try:  # the scene's own checks (solref against the timestep, solimp's ranges)
        SceneOptions(timestep=timestep, **contact.scene_options())
    except ValueError as exc:
        raise sec.error("", str(exc)) from exc
    return contact


def _plant_sections(top: Section, simulation: SimulationParameters, rate: float) -> dict:
    """The ``model_error``, ``actuation`` and ``sensing`` sections, as Scenario keywords."""
    sec = top.section("model_error")
    links = sec.section("links")
    perturbation = LinkPerturbation(
        mass_std=links.number("mass_std", 0.0, low=0.0, high=1.0),
        com_std=links.number("com_std", 0.0, low=0.0, high=0.1),
        inertia_std=links.number("inertia_std", 0.0, low=0.0, high=1.0),
        seed=links.integer("seed", 0, low=0),
    )
    links.done()
    payload = None
    if sec.value("payload", None) is not None:
        part = sec.section("payload")
        payload = Payload(
            link=part.text("link"),
            mass=part.number("mass", low=0.0, strict_low=True, high=100.0),
            position=part.vector("position", 3, (0.0, 0.0, 0.0)),
        )
        part.done()
    model_error = ModelError(
        mass_scale=sec.number("mass_scale", 1.0, low=0.0, strict_low=True, high=10.0),
        links=perturbation,
        dynamics_scale=sec.number("dynamics_scale", 1.0, low=0.0, strict_low=True, high=10.0),
        payload=payload,
    )
    sec.done()

    sec = top.section("actuation")
    armature = None if sec.value("armature", None) is None else _joint_values(sec, "armature")
    actuation = ActuationParameters(
        armature=armature,
        coulomb_friction=_joint_values(sec, "coulomb_friction", 0.0),
        viscous_friction=_joint_values(sec, "viscous_friction", 0.0),
        bandwidth=_optional_positive(sec, "bandwidth"),
        rate_limit=_optional_positive(sec, "rate_limit"),
        noise_std=sec.number("noise_std", 0.0, low=0.0),
        delay_steps=_whole_number(sec, "delay_steps", high=100),
        seed=sec.integer("seed", 0, low=0),
    )
    sec.done()

    sec = top.section("sensing")
    durations = {}
    for key in ("latency", "ft_delay"):
        durations[key] = sec.number(key, 0.0, low=0.0, high=1.0)
        try:
            whole_steps(durations[key], simulation.timestep)
        except ValueError as exc:
            raise sec.error(key, f"{exc} (simulation.timestep)") from exc
    noise_sec = sec.section("noise_std")
    noise = EstimationNoise(
        **{
            key: noise_sec.number(key, 0.0, low=0.0)
            for key in (
                "base_position",
                "base_orientation",
                "base_linear_velocity",
                "base_angular_velocity",
                "joint_position",
                "joint_velocity",
            )
        }
    )
    noise_sec.done()
    sensing = SensingParameters(
        **durations,
        ft_cutoff=_optional_positive(sec, "ft_cutoff"),
        noise=noise,
        seed=sec.integer("seed", 0, low=0),
    )
    sec.done()
    return {"model_error": model_error, "actuation": actuation, "sensing": sensing}


def _joint_values(sec: Section, key: str, default: Any = _REQUIRED) -> JointValues:
    """A number >= 0 for every joint, or joint-name patterns mapped to numbers >= 0
    (:func:`resolve_joint_gains`; matched against the robot when the scenario is loaded)."""
    value = sec.value(key, default)
    if not isinstance(value, dict):
        return sec.number(key, default, low=0.0)
    table = {}
    for pattern, number in value.items():
        if (
            isinstance(number, bool)
            or not isinstance(number, int | float)
            or not (math.isfinite(number) and number >= 0)
        ):
            raise sec.error(f"{key}.{pattern}", f"must be a number >= 0, got {number!r}")
        table[str(pattern)] = float(number)
    return table


def _optional_positive(sec: Section, key: str) -> float | None:
    if sec.value(key, None) is None:
        return None
    return sec.number(key, low=0.0, strict_low=True)


def _whole_number(sec: Section, key: str, high: int) -> int:
    """An integer from 0 to ``high``; a number with no fractional part counts (``wbc limit``
    bisects with numbers such as ``4.0``)."""
    value = sec.number(key, 0, low=0.0, high=high)
    if value != int(value):
        raise sec.error(key, f"must be a whole number, got {value}")
    return int(value)


def _check_plant_against_robot(scenario: Scenario, robot: Any) -> None:
    """The plant sections' checks that need the robot: the payload's link, joint patterns."""
    source = scenario.source
    try:
        scenario.model_error.plant_description(robot.description)
    except ValueError as exc:
        raise ScenarioError(f"{source}: key 'model_error.payload.link': {exc}") from exc
    actuation = scenario.actuation
    for key in ("armature", "coulomb_friction", "viscous_friction"):
        value = getattr(actuation, key)
        if value is None:
            continue
        try:
            resolve_joint_gains(value, robot.model.joint_names)
        except ValueError as exc:
            raise ScenarioError(f"{source}: key 'actuation.{key}': {exc}") from exc
