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
applied (:func:`scenario_document`). ``--set KEY=`` (no value) is refused; ``KEY=null`` gives
the key its default.

Everything that can be checked before a run is checked when the file is loaded: types and
ranges, names (the scenario's and the runs' labels name files: :data:`wbc.outputs.NAME_RULE`),
bounds on the timestep (:data:`MIN_TIMESTEP`) and on the number of physics steps
(:data:`MAX_STEPS`), a duration of at least one control period, and, against the robot, the
feet and joints the state machine names, the disturbed bodies, the posture gains, the contact
rectangles after ``cop_margin`` and each backend's options and start forces
(:meth:`wbc.backends.Backend.check_contacts`). A relative ``robot:`` path is read from the
scenario file's folder. Error messages show long values cut short (:func:`wbc.exceptions.brief`).
"""

from __future__ import annotations

import copy
import fnmatch
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from wbc.exceptions import BackendNotFoundError, ConfigError, InvalidContactError, brief, shorten
from wbc.plant.actuation import ActuationParameters, JointValues
from wbc.plant.model_error import LinkPerturbation, ModelError, Payload
from wbc.plant.sensing import EstimationNoise, SensingParameters, whole_steps
from wbc.plugins import is_class_path, load_class

if TYPE_CHECKING:
    from wbc.robot.model import RobotModel
    from wbc.tasks import Task

_REQUIRED = object()

MIN_TIMESTEP = 1e-5
"""Shortest simulation timestep, s."""
MAX_STEPS = 10_000_000
"""Most physics steps of one run, its settling included (about an hour of computing)."""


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

    def error(self, key: Any, message: str) -> ScenarioError:
        key = shorten(str(key), 60)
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
            raise self.error(key, f"must be a finite number, got {brief(value)}")
        if low is not None and (value <= low if strict_low else value < low):
            raise self.error(key, f"must be {'>' if strict_low else '>='} {low}, got {value}")
        if high is not None and value > high:
            raise self.error(key, f"must be <= {high}, got {value}")
        return float(value)

    def integer(self, key: str, default: Any = _REQUIRED, low: int | None = None) -> int:
        value = self.value(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {brief(value)}")
        if low is not None and value < low:
            raise self.error(key, f"must be >= {low}, got {value}")
        return value

    def text(self, key: str, default: Any = _REQUIRED, allowed: tuple[str, ...] = ()) -> str:
        value = self.value(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {brief(value)}")
        if allowed and value not in allowed:
            raise self.error(key, f"must be one of {', '.join(allowed)}; got {brief(value)}")
        return value

    def name(self, key: str, default: Any = _REQUIRED) -> str:
        """A string that names files (:func:`wbc.outputs.check_name`)."""
        from wbc.outputs import check_name

        value = self.value(key, default)
        try:
            return check_name(value)
        except ValueError as exc:
            raise self.error(key, str(exc)) from None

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
            raise self.error(key, f"must be a list of {size} finite numbers, got {brief(value)}")
        return tuple(float(v) for v in value)

    def section(self, key: str) -> Section:
        return Section(
            self.value(key, {}), f"{self.where}.{key}" if self.where else key, self.source
        )

    def done(self) -> None:
        unknown = sorted(set(self.raw) - set(self.known), key=str)
        if unknown:
            raise self.error(
                unknown[0], f"unknown key; allowed keys: {', '.join(sorted(set(self.known)))}"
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

    solref: tuple[float, ...] = (0.005, 1.0)
    solimp: tuple[float, ...] = (0.9, 0.95, 0.001, 0.5, 2.0)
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
    force: tuple[float, ...]
    torque: tuple[float, ...]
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
class TaskSpec:
    """A task of the scenario's own, added to every run's controller (``controller.tasks``).

    Attributes:
        task: ``module:Class`` of a :class:`wbc.tasks.Task` subclass, built as
            ``Class(robot, **options)`` with the controller's :class:`wbc.robot.RobotModel`.
        options: Its keyword options.
    """

    task: str
    options: Mapping[str, Any]

    def build(self, robot: RobotModel) -> Task:
        """A new instance of the task for ``robot``.

        Raises:
            ConfigError: The class cannot be imported or is not a :class:`wbc.tasks.Task`.
            Exception: Whatever its constructor raises for options it refuses.
        """
        from wbc.tasks import Task

        cls = load_class(self.task, Task, f"task {self.task!r}", ConfigError)
        return cls(robot, **dict(self.options))


@dataclass(frozen=True)
class BackendRun:
    """One backend to run on the scenario.

    Attributes:
        label: Unique name of the run in logs and reports (defaults to the backend name;
            for a ``module:Class`` path, to the class name).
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
        tasks: The scenario's own tasks, added to every run's controller after wbc's.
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
    tasks: tuple[TaskSpec, ...] = ()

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
        raise ScenarioError(
            f"{self.source}: no backend run labelled {brief(label)}; runs: {available}"
        )

    def with_backends(self, labels: list[str]) -> Scenario:
        """A copy that runs only the runs with these labels (a label, not a backend name:
        ``qp`` does not select ``qp_4facets``).

        Raises:
            ScenarioError: A label is not one of this scenario's (the message lists them).
        """
        available = [b.label for b in self.backends]
        unknown = [label for label in labels if label not in available]
        if unknown:
            raise ScenarioError(
                f"{self.source}: no run labelled {brief(unknown[0])}; labels: "
                + ", ".join(available)
            )
        return replace(self, backends=tuple(b for b in self.backends if b.label in labels))


def parse_override(text: str) -> tuple[str, Any]:
    """``"KEY=VALUE"`` as ``(KEY, VALUE)``, the value read as YAML (``4`` a number, ``[1, 0]``
    a list, ``radial`` a string, ``null`` the key's default).

    Raises:
        ScenarioError: No ``=``, an empty key or part of a key, no value, or a value that is
            not YAML (or too large: :func:`wbc.robot.config.parse_yaml`).
    """
    from wbc.robot.config import parse_yaml

    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key or not all(key.split(".")):
        raise ScenarioError(
            f"--set {brief(text)}: expected KEY=VALUE, KEY a dotted path such as "
            "simulation.duration"
        )
    if not value.strip():
        raise ScenarioError(
            f"--set {shorten(key, 80)}=: no value; give one (null gives the key its default)"
        )
    try:
        return key, parse_yaml(value, f"--set {shorten(key, 80)}")
    except yaml.YAMLError as exc:
        raise ScenarioError(
            f"--set {shorten(key, 80)}: the value {brief(value)} is not YAML ({shorten(str(exc))})"
        ) from None
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None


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
                if not (part.isascii() and part.isdigit() and int(part) < len(node)):
                    raise ScenarioError(
                        f"{source}: --set {shorten(key, 80)}: '{shorten(where, 80)}' needs an "
                        f"index below {len(node)}"
                    )
                index: Any = int(part)
            elif isinstance(node, dict):
                index = part
            else:
                raise ScenarioError(
                    f"{source}: --set {shorten(key, 80)}: '{shorten(where, 80)}' is inside a "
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
    """The YAML text a run of ``scenario`` used: its file, or, with overrides or a relative
    ``robot:`` path, the file's document with them applied (the robot's path made absolute,
    so that the record reads the same from anywhere), after a comment naming the changes."""
    from wbc.robot.config import parse_yaml, read_text_file

    text = read_text_file(scenario.source, ScenarioError, "scenario")
    document = apply_overrides(
        parse_yaml(text, str(scenario.source)), scenario.overrides, scenario.source
    )
    header = f"# {scenario.source}"
    if scenario.overrides:
        changes = ", ".join(
            f"{key}={json.dumps(value, default=str)}" for key, value in scenario.overrides
        )
        header += f" with --set {changes}"
    if document.get("robot", scenario.robot) != scenario.robot:
        header += f"; robot: {document['robot']}, read from the file's folder"
        document["robot"] = scenario.robot
    if header == f"# {scenario.source}":
        return text
    return header + "\n" + yaml.safe_dump(document, sort_keys=False, default_flow_style=None)


def load_scenario(path: str | Path, overrides: Sequence[tuple[str, Any]] = ()) -> Scenario:
    """Read and validate a scenario file (the robot, backends and links are checked too).

    Args:
        path: The YAML file.
        overrides: ``(KEY, VALUE)`` pairs set in the document before the validation (see the
            module docstring; :func:`parse_override` reads them from ``KEY=VALUE``).

    Raises:
        ScenarioError: The file is missing, unreadable, too large, not UTF-8 or not YAML, any
            key is invalid (or fails a check against the robot), or an override leads
            nowhere.
    """
    from wbc.robot.config import check_document_size, read_yaml

    source = Path(path)
    raw = read_yaml(source, ScenarioError, "scenario")
    overrides = tuple(overrides)
    if overrides:
        raw = apply_overrides(raw, overrides, source)
        try:
            check_document_size(raw, f"{source} with the --set values")
        except ConfigError as exc:
            raise ScenarioError(str(exc)) from None
    scenario = replace(parse_scenario(raw, source), overrides=overrides)
    _check_against_robot(scenario)
    return scenario


def parse_scenario(raw: Any, source: Path) -> Scenario:
    """Validate the scenario mapping (types, ranges, unknown keys); no model is built."""
    from wbc.backends import backend_names
    from wbc.backends.registry import is_backend_path, is_known_backend
    from wbc.sim.state_machine import STATE_MACHINES

    top = Section(raw, "", source)
    name = top.name("name", source.stem)
    description = top.text("description", "")
    robot = top.text("robot", "iCubGazeboV2_5")
    if Path(robot).suffix in (".yaml", ".yml") and not Path(robot).is_absolute():
        robot = os.path.abspath(source.parent / robot)  # the file's folder, not the cwd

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
        timestep=sec.number("timestep", 0.001, low=MIN_TIMESTEP, high=0.01),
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
    tasks = _tasks(sec, source)
    sec.done()
    period_steps = (1.0 / control_rate) / simulation.timestep
    if abs(period_steps - round(period_steps)) > 1e-9 or round(period_steps) < 1:
        raise top.error(
            "controller.rate",
            f"the control period 1/{control_rate} s must be a whole number of simulation "
            f"steps of {simulation.timestep} s",
        )
    if simulation.duration < 1.0 / control_rate:
        raise top.error(
            "simulation.duration",
            f"must be at least one control period ({1.0 / control_rate:g} s at "
            f"{control_rate:g} Hz), got {simulation.duration:g}",
        )
    steps = (simulation.settle_time + simulation.duration) / simulation.timestep
    if steps > MAX_STEPS:
        raise top.error(
            "simulation",
            f"settle_time + duration = {simulation.settle_time + simulation.duration:g} s at a "
            f"timestep of {simulation.timestep:g} s is {steps:.3g} physics steps; at most "
            f"{MAX_STEPS} (a longer timestep or a shorter run)",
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
        if not is_known_backend(backend) and not is_backend_path(backend):
            raise sec.error(
                "backend",
                f"must be one of {', '.join(backend_names())} or a module:Class path; "
                f"got {backend!r}",
            )
        label = sec.name("label", backend.rpartition(":")[2])  # module:Class: the class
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
    if len({label.casefold() for label in labels}) != len(labels):
        raise top.error(
            "backends", f"labels must be unique (letter case aside: they name files), got {labels}"
        )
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
        tasks=tasks,
        **plant,
    )


def _tasks(controller: Section, source: Path) -> tuple[TaskSpec, ...]:
    """``controller.tasks``: a list of ``{task: module:Class, options: {...}}``."""
    raw = controller.value("tasks", [])
    if not isinstance(raw, list):
        raise controller.error("tasks", "must be a list of {task: module:Class, options: {...}}")
    specs = []
    for i, item in enumerate(raw):
        sec = Section(item, f"controller.tasks[{i}]", source)
        path = sec.text("task")
        if not is_class_path(path):
            raise sec.error(
                "task", f"must be a module:Class path of a wbc.tasks.Task, got {brief(path)}"
            )
        options = sec.value("options", {})
        if not isinstance(options, dict):
            raise sec.error("options", "must be a mapping of the task's keyword options")
        sec.done()
        specs.append(TaskSpec(path, options))
    return tuple(specs)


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
                if (
                    isinstance(gain, bool)
                    or not isinstance(gain, int | float)
                    or not 0 <= gain < math.inf
                ):
                    raise sec.error(
                        f"{key}.{pattern}", f"must be a finite number >= 0, got {brief(gain)}"
                    )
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
            raise ValueError(f"pattern {brief(pattern)} matches no controlled joint")
        values[matched] = gain
    missing = [joints[int(i)] for i in np.flatnonzero(np.isnan(values))]
    if missing:
        raise ValueError(f"no gain for joints {', '.join(missing)} (add a pattern, e.g. '*')")
    return values


def _per_foot(sec: Section) -> dict[str, tuple[float, ...]]:
    out = {foot: sec.vector(foot, 6) for foot in list(sec.raw)}
    return out


def _raised(exc: Exception) -> str:
    """A plug-in's exception for a message: its words, with its type unless it is one of the
    refusals a constructor is expected to raise."""
    words = shorten(str(exc))
    expected = isinstance(exc, TypeError | ValueError | LookupError)
    return words if expected else f"{type(exc).__name__}: {words}"


def _check_against_robot(scenario: Scenario) -> None:
    """Checks that need the robot: feet names, the state machine's feet and joints, disturbed
    bodies, posture gains, the contact rectangles, backend options and start forces."""
    from wbc.backends import get_backend_class
    from wbc.robot import load_robot
    from wbc.robot.model import GRAVITY
    from wbc.sim.runner import foot_contacts
    from wbc.sim.state_machine import STATE_MACHINES, SettingError

    source = scenario.source
    try:
        robot = load_robot(scenario.robot)
    except ConfigError as exc:
        raise ScenarioError(f"{source}: key 'robot': {exc}") from exc
    config = robot.config
    measurement = scenario.measurement
    for key, table in (("offsets", measurement.offsets), ("noise_std", measurement.noise_std)):
        for foot in table:
            if foot not in config.feet:
                raise ScenarioError(
                    f"{source}: key 'measurement.{key}.{shorten(str(foot), 60)}': unknown foot; "
                    f"feet of {config.name}: {', '.join(config.feet)}"
                )
    machine = scenario.state_machine
    try:
        STATE_MACHINES[machine.kind].check(machine.settings, config)
    except SettingError as exc:
        raise ScenarioError(f"{source}: key 'state_machine.{exc.key}': {exc.message}") from None
    model = robot.scene.model
    bodies = {model.body(i).name for i in range(1, model.nbody)}
    for i, disturbance in enumerate(scenario.disturbances):
        if disturbance.link not in bodies:
            raise ScenarioError(
                f"{source}: key 'disturbances[{i}].link': {brief(disturbance.link)} is not a "
                f"moving body of {config.name}; bodies: {', '.join(sorted(bodies))}"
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
    for where, gains in gain_tables:
        for key, value in gains.items():
            try:
                resolve_joint_gains(value, joints)
            except ValueError as exc:
                raise ScenarioError(f"{source}: key '{where}.{key}': {exc}") from exc
    try:
        contacts = foot_contacts(scenario, robot)
    except InvalidContactError as exc:
        soles = "; ".join(f"{name} x {list(f.x)}, y {list(f.y)}" for name, f in config.feet.items())
        raise ScenarioError(
            f"{source}: key 'contacts.cop_margin': {scenario.contacts.cop_margin} m on every side "
            f"leaves no contact rectangle on the soles of {config.name} ({config.source}: "
            f"{soles}): {exc}"
        ) from None
    for i, spec in enumerate(scenario.tasks):
        try:
            spec.build(robot.model)
        except ConfigError as exc:
            raise ScenarioError(
                f"{source}: key 'controller.tasks[{i}].task': {shorten(str(exc))}"
            ) from None
        except Exception as exc:  # the user's constructor refused its options, in its words
            raise ScenarioError(
                f"{source}: key 'controller.tasks[{i}].options': {_raised(exc)}"
            ) from None
    weight = robot.model.mass * GRAVITY
    for i, run in enumerate(scenario.backends):
        try:
            backend_class = get_backend_class(run.backend)
        except BackendNotFoundError as exc:
            raise ScenarioError(
                f"{source}: key 'backends[{i}].backend': {shorten(str(exc))}"
            ) from None
        try:
            backend_class(**dict(run.options)).check_contacts(contacts, weight)
        except Exception as exc:  # the backend refused its options, in its words
            raise ScenarioError(f"{source}: key 'backends[{i}].options': {_raised(exc)}") from None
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

    for key in ("solref", "solimp"):  # the scene's own checks (solref against the timestep)
        try:
            SceneOptions(timestep=timestep, **{key: getattr(contact, key)})
        except ValueError as exc:
            raise sec.error(key, str(exc)) from exc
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
