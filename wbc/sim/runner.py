"""Closed-loop runs: MuJoCo at its timestep, the controller at its rate with zero-order hold.

One run = one scenario x one backend. Everything is deterministic for a given scenario (the
measurement noise has its own seed). The per-control-step log is a pandas DataFrame whose
columns are listed in ``docs/scenarios.md``; failures (a solver fallback, a wrench outside K,
a fall, a NaN, a backend error) are logged and counted, never hidden.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import pandas as pd

from wbc.backends import Controller, make_backend
from wbc.backends.base import BackendError
from wbc.closed_loop import LinearLoop
from wbc.contacts import RectangularContact, contact_set
from wbc.plant import PlantInterface
from wbc.robot import FTMeasurementModel, Robot, SceneOptions, load_robot, load_robot_config
from wbc.robot.model import GRAVITY, RobotState, standing_configuration
from wbc.scenario import BackendRun, Scenario, resolve_joint_gains
from wbc.sim.chatter import ChatterMonitor
from wbc.sim.disturbances import external_wrenches, link_schedule
from wbc.sim.log import PUSH_COLUMNS, WRENCH_COMPONENTS, StepLog
from wbc.sim.outcome import (
    COLLAPSE_BASE_TILT,
    FALL_COM_HEIGHT_RATIO,
    MAX_JOINT_SPEED,
    Outcome,
    degradation,
)
from wbc.sim.state_machine import STATE_MACHINES
from wbc.tasks import (
    BaseOrientationTask,
    MomentumGains,
    MomentumTask,
    PostureGains,
    PostureTask,
    Task,
)
from wbc.torques import Eq23

__all__ = [
    "PUSH_COLUMNS",
    "WRENCH_COMPONENTS",
    "RunResult",
    "build_controller",
    "external_wrenches",
    "foot_contacts",
    "momentum_gains",
    "momentum_loop",
    "run_backend",
    "scene_options",
    "settle",
    "simulation_fault",
]

logger = logging.getLogger("wbc.sim")

_NO_PUSH = np.zeros(6)


#: MuJoCo's warnings after which a run no longer simulates the physics, with the outcome they
#: give it. On a NaN or huge position, velocity or acceleration MuJoCo resets the state, and
#: it zeroes a bad control, then carries on: the state stays finite, so only these counters
#: tell. With a full contact or constraint buffer it drops contacts or constraints.
_MUJOCO_FAULTS = {
    int(mujoco.mjtWarning.mjWARN_BADQPOS): ("diverged", "it reset the state"),
    int(mujoco.mjtWarning.mjWARN_BADQVEL): ("diverged", "it reset the state"),
    int(mujoco.mjtWarning.mjWARN_BADQACC): ("diverged", "it reset the state"),
    int(mujoco.mjtWarning.mjWARN_BADCTRL): ("diverged", "it zeroed the controls"),
    int(mujoco.mjtWarning.mjWARN_CONTACTFULL): ("error", "it dropped contacts"),
    int(mujoco.mjtWarning.mjWARN_CNSTRFULL): ("error", "it dropped constraints"),
}


_FAULT_WARNINGS = np.array(list(_MUJOCO_FAULTS))


def simulation_fault(data: mujoco.MjData) -> tuple[str, str] | None:
    """Why a run's simulation is not to be trusted any more, as ``(outcome, reason)``, or None.

    ``("diverged", ...)`` for a non-finite state or one of MuJoCo's instability warnings,
    ``("error", ...)`` for a full MuJoCo buffer; the warnings count from the making of
    ``data`` (the first one raised is named).
    """
    if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
        return "diverged", "non-finite state"
    counts = data.warning.number[_FAULT_WARNINGS]
    if not counts.any():
        return None
    first = int(np.flatnonzero(counts)[0])
    index = int(_FAULT_WARNINGS[first])
    outcome, consequence = _MUJOCO_FAULTS[index]
    name = mujoco.mjtWarning(index).name
    return outcome, f"MuJoCo warned {name} ({counts[first]}x): {consequence}"


@dataclass(frozen=True)
class RunResult:
    """Outcome of one run.

    Attributes:
        scenario: Scenario name.
        label: Run label.
        backend: Backend name.
        log: Per-control-step log.
        fell: Whether the run did not stand to the end (its label is a failure:
            :data:`wbc.sim.outcome.FAILED`).
        fall_time: Time of that failure, s (None if there was none).
        outcome: The run's label (:mod:`wbc.sim.outcome`: ``completed``, ``degraded``,
            ``fell``, ``collapsed``, ``diverged``, ``error``).
        events: Notable events (state-machine timeouts, first fallback, ...).
        wall_time: Wall-clock duration of the run, s.
        simulated_time: Simulated duration actually run, s.
        qpos: MuJoCo's ``data.qpos`` at each logged control step (rows as the log's), shape
            (steps, nq): what the report's videos render.
        outcome_time: Time the label was decided, s (None for ``completed``).
        outcome_reason: Why, in a few words (empty for ``completed``).
    """

    scenario: str
    label: str
    backend: str
    log: pd.DataFrame
    fell: bool
    fall_time: float | None
    outcome: str
    events: tuple[str, ...]
    wall_time: float
    simulated_time: float
    qpos: np.ndarray
    outcome_time: float | None = None
    outcome_reason: str = ""


def foot_contacts(scenario: Scenario, robot: Robot) -> dict[str, RectangularContact]:
    """The contact-stability set K of every foot, as every controller of the scenario uses it."""
    c = scenario.contacts
    m = c.cop_margin
    return {
        name: RectangularContact(
            mu=c.mu,
            mu_z=c.mu_z,
            fz_min=c.fz_min,
            x=(foot.x[0] + m, foot.x[1] - m),
            y=(foot.y[0] + m, foot.y[1] - m),
        )
        for name, foot in robot.config.feet.items()
    }


def scene_options(scenario: Scenario) -> SceneOptions:
    """MuJoCo options of a scenario."""
    s = scenario.simulation
    return SceneOptions(
        timestep=s.timestep,
        friction=s.friction,
        cone=s.cone,
        torque_limit=s.torque_limit,
        joint_damping=s.joint_damping,
        **_plant_scene_options(scenario),
    )


def _plant_scene_options(scenario: Scenario) -> dict[str, Any]:
    """The scene options of ``simulation.contact`` and of the joints of ``actuation``."""
    joints = load_robot_config(scenario.robot).controlled_joints
    actuation = scenario.actuation

    def per_joint(values: float | Mapping[str, float]) -> dict[str, float]:
        return dict(zip(joints, resolve_joint_gains(values, joints).tolist(), strict=True))

    return {
        **scenario.simulation.contact.scene_options(),
        "armature": None if actuation.armature is None else per_joint(actuation.armature),
        "frictionloss": per_joint(actuation.coulomb_friction),
        "damping": per_joint(actuation.viscous_friction),
    }


def momentum_gains(scenario: Scenario, run: BackendRun) -> MomentumGains:
    """The momentum-task gains of one run: the scenario's, with the run's overrides."""
    merged = {**scenario.momentum_gains, **run.momentum_gains}
    return MomentumGains(**{k: np.asarray(v) for k, v in merged.items()})


def momentum_loop(scenario: Scenario, run: BackendRun) -> LinearLoop:
    """The linear momentum loop of one run, from its gains alone
    (:meth:`wbc.backends.Backend.momentum_loop`; no robot is loaded)."""
    backend = make_backend(run.backend, **dict(run.options))
    return backend.momentum_loop(momentum_gains(scenario, run))


def build_controller(scenario: Scenario, run: BackendRun, robot: Robot) -> Controller:
    """The controller of one run: the backend with its options, and its tasks: the momentum
    and postural tasks with the merged gains, the base-orientation task when the scenario's
    ``controller.orientation_gain`` is positive, then the scenario's ``controller.tasks``."""
    posture = {**scenario.posture_gains, **run.posture_gains}
    posture_gains = PostureGains(
        **{k: resolve_joint_gains(v, robot.model.joint_names) for k, v in posture.items()}
    )
    tasks: list[Task] = [MomentumTask(momentum_gains(scenario, run)), PostureTask(posture_gains)]
    if scenario.orientation_gain > 0.0:
        tasks.append(BaseOrientationTask(robot.model, scenario.orientation_gain))
    tasks.extend(spec.build(robot.model) for spec in scenario.tasks)
    return Controller(
        robot.model,
        make_backend(run.backend, **dict(run.options)),
        foot_contacts(scenario, robot),
        tasks,
    )


SETTLE_STIFFNESS = 300.0
"""Joint PD stiffness used to let the robot settle on the ground before a run, N m/rad."""
SETTLE_DAMPING = 10.0
"""... and its damping, N m s/rad."""


def settle(robot: Robot, data: mujoco.MjData, seconds: float) -> None:
    """Place the robot standing on the ground and let it settle before a run starts.

    The torques hold the home posture: a stiff joint PD plus the static torques of eq. 23
    that realise the minimum-norm wrenches balancing gravity on all feet (computed once at
    the initial configuration), so the robot neither sags nor rocks. Every run starts from
    the state this leaves (the same for every backend), and no controller has to absorb the
    touch-down of a foot that started a fraction of a millimetre above the ground.

    Args:
        robot: The robot.
        data: MuJoCo data, overwritten.
        seconds: Settling time, s (0: just place the robot).
    """
    model = robot.plant_model
    q0 = standing_configuration(model)
    v0 = np.zeros(model.nv)
    data.qpos[:], data.qvel[:] = robot.bridge.to_mujoco(q0, v0)
    state = model.snapshot(q0, v0)
    soles = {foot: RectangularContact() for foot in model.foot_names}  # only their frames count
    contacts = contact_set(state, soles, model.foot_names)
    s_ref = model.joint_positions(q0)
    static = Eq23(state, contacts, model.v_index).torque_map(np.zeros(model.n))
    gravity = np.array([0.0, 0.0, state.mass * GRAVITY, 0.0, 0.0, 0.0])
    tau_static = static.torques(np.linalg.pinv(contacts.momentum_map) @ gravity)
    for _ in range(round(seconds / robot.scene.model.opt.timestep)):
        q, v = robot.bridge.to_pinocchio(data.qpos, data.qvel)
        s, s_dot = model.joint_positions(q), model.joint_velocities(v)
        pd = -SETTLE_STIFFNESS * (s - s_ref) - SETTLE_DAMPING * s_dot
        robot.bridge.write_torques(data, tau_static + pd)
        mujoco.mj_step(robot.scene.model, data)
    data.time = 0.0
    mujoco.mj_forward(robot.scene.model, data)


def _fault_outcome(fault: tuple[str, str], t: float, events: list[str]) -> Outcome:
    """The run's outcome for a simulation fault seen at ``t``; logs it in ``events``."""
    label, reason = fault
    events.append(f"{label} by {t:.3f} s: {reason}")
    return Outcome(label, t, reason)


def _standing(
    state: RobotState, initial_com_z: float, base_tilt: float, t: float
) -> Outcome | None:
    """Whether the robot is down or its simulation unsound at control step ``t`` (None: on)."""
    speed = np.abs(state.s_dot)
    if not speed.max() <= MAX_JOINT_SPEED:
        return Outcome("diverged", t, f"a joint at {speed.max():.0f} rad/s")
    if base_tilt > COLLAPSE_BASE_TILT:
        return Outcome("collapsed", t, f"base tilted {base_tilt:.2f} rad")
    if state.com[2] < FALL_COM_HEIGHT_RATIO * initial_com_z:
        ratio = state.com[2] / initial_com_z
        return Outcome("fell", t, f"CoM at {ratio:.2f} of its initial height")
    return None


def _push_about_com(wrenches: np.ndarray, positions: np.ndarray, com: np.ndarray) -> np.ndarray:
    """The total force and moment about ``com`` of wrenches (links, 6) applied at the links'
    centres of mass ``positions`` (links, 3), shape (6,)."""
    force = wrenches[:, :3]
    moment = wrenches[:, 3:] + np.cross(positions - com, force)
    return np.concatenate([force.sum(axis=0), moment.sum(axis=0)])


class _Progress:
    """A one-line progress indicator on stderr."""

    def __init__(self, label: str, total: float, enabled: bool) -> None:
        self.label, self.total = label, total
        self.enabled = enabled and sys.stderr.isatty()
        self.next_tenth = 1

    def update(self, t: float) -> None:
        if self.enabled and t >= self.next_tenth * self.total / 10:
            self.next_tenth += 1
            end = "\n" if t >= self.total * 0.999 else ""
            sys.stderr.write(
                f"\r  {self.label}: {100 * t / self.total:5.1f} % of {self.total:g} s{end}"
            )
            sys.stderr.flush()

    def close(self, summary: str, show: bool) -> None:
        if self.enabled:
            sys.stderr.write("\n")
        if show:
            sys.stderr.write(f"  {self.label}: {summary}\n")


def run_backend(scenario: Scenario, run: BackendRun, progress: bool = False) -> RunResult:
    """Simulate one backend on one scenario.

    Args:
        scenario: A validated scenario.
        run: Which backend (must be one of ``scenario.backends``).
        progress: Print a progress indicator on stderr.

    Returns:
        The run's log and outcome.
    """
    robot = load_robot(scenario.robot, scene_options(scenario), scenario.model_error)
    model, bridge, rmodel = robot.scene.model, robot.bridge, robot.model
    controller = build_controller(scenario, run, robot)
    feet = rmodel.foot_names
    measurement = FTMeasurementModel(
        feet,
        scenario.measurement.offsets,
        scenario.measurement.noise_std,
        scenario.measurement.seed,
    )
    data = mujoco.MjData(model)
    settle(robot, data, scenario.simulation.settle_time)
    plant = PlantInterface(robot, scenario.actuation, scenario.sensing)
    plant.reset(data)
    # the controller reads the plant's state exactly with its own model: log what it sees
    exact = plant.reads_true_state and robot.plant_model is rmodel
    initial = rmodel.snapshot(*bridge.to_pinocchio(data.qpos, data.qvel))
    initial_truth = initial if exact else robot.plant_model.snapshot(initial.q, initial.v)
    chatter = ChatterMonitor(rmodel.joint_names, scenario.control_period)
    machine_class = STATE_MACHINES[scenario.state_machine.kind]
    machine = machine_class(scenario.state_machine.settings, rmodel, initial)
    base_body = model.body(robot.scene.base_body).id
    initial_com_z = initial_truth.com[2]

    dt, substeps = scenario.control_period, scenario.substeps
    timestep = scenario.simulation.timestep
    n_steps = round(scenario.simulation.duration / timestep)
    # the disturbances' wrenches per link and physics step, applied at the links' CoM
    links, schedule = link_schedule(scenario.disturbances, timestep * np.arange(n_steps))
    link_ids = np.array([model.body(link).id for link in links], dtype=int)
    capacity = -(-n_steps // substeps)
    log = StepLog(feet, foot_contacts(scenario, robot), rmodel.joint_names, capacity, model.nq)
    events: list[str] = []
    outcome: Outcome | None = None
    meter = _Progress(f"{scenario.name}/{run.label}", scenario.simulation.duration, progress)
    wall_start = time.perf_counter()
    t = 0.0
    for step in range(n_steps):
        t = round(step * timestep, 9)  # no float noise in the logged times
        applied = schedule[:, step]
        if step % substeps == 0:
            fault = simulation_fault(data)
            if fault is not None:
                outcome = _fault_outcome(fault, t, events)
                break
            reading = plant.sense(data)
            snapshot_start = time.perf_counter()
            state = rmodel.snapshot(reading.q, reading.v)
            dynamics_time = time.perf_counter() - snapshot_start
            truth = state if exact else robot.plant_model.snapshot(reading.true.q, reading.true.v)
            chatter.update(t, truth.s, truth.s_dot)
            true_wrenches = reading.true.wrenches
            measured = measurement.measure(reading.wrenches)
            phase = machine.update(t, state, measured)
            try:
                output = controller.step(
                    state, measured, phase.references, phase.active, dt, t, phase.force_limits
                )
            except BackendError as exc:
                outcome = Outcome("error", t, str(exc))
                logger.error("%s/%s: %s", scenario.name, run.label, exc)
                break
            except Exception as exc:  # a plug-in's bug ends its run, not the others
                outcome = Outcome("error", t, f"{type(exc).__name__} in the controller: {exc}")
                logger.exception(
                    "%s/%s: the controller raised at %.3f s", scenario.name, run.label, t
                )
                break
            tau_applied = plant.act(data, output.tau)
            diag = output.diagnostics
            if diag.fallback and not any(e.startswith("first fallback") for e in events):
                events.append(f"first fallback at {t:.3f} s: {diag.fallback_reason}")
            push = _push_about_com(applied, data.xipos[link_ids], truth.com) if links else _NO_PUSH
            log.record(
                t,
                phase,
                truth,
                true_wrenches,
                measured,
                output,
                dynamics_time,
                push,
                tau_applied,
                plant.saturated,
                data.qpos,
            )
            meter.update(t)
            base_tilt = float(np.arccos(np.clip(data.xmat[base_body][8], -1.0, 1.0)))
            outcome = _standing(truth, initial_com_z, base_tilt, t)
            if outcome is not None:
                break
        else:
            plant.tick(data)
        if links:
            data.xfrc_applied[link_ids] = applied
        mujoco.mj_step(model, data)
    if outcome is None and (fault := simulation_fault(data)) is not None:
        outcome = _fault_outcome(fault, t, events)  # after the last control step
    frame = log.frame()
    if outcome is None and chatter.onset is not None:
        onset, joint = chatter.onset
        outcome = Outcome("diverged", onset, f"chatter ({joint}; events)")
    if outcome is None and (stall := machine.stalled(t)) is not None:
        outcome = Outcome("degraded", *stall)
    if outcome is None:
        outcome = degradation(frame, dt) or Outcome("completed")
    meter.close(
        f"{outcome.label} ({t:.2f} s simulated in {time.perf_counter() - wall_start:.1f} s)",
        progress,
    )
    events.extend(f"state machine timeout in {name}" for name in getattr(machine, "timeouts", []))
    events.extend(plant.events() + chatter.events())
    if outcome.label != "completed":
        logger.warning(
            "%s/%s: %s at %.3f s (%s)",
            scenario.name,
            run.label,
            outcome.label,
            outcome.time,
            outcome.reason,
        )
    return RunResult(
        scenario=scenario.name,
        label=run.label,
        backend=run.backend,
        log=frame,
        fell=outcome.failed,
        fall_time=outcome.time if outcome.failed else None,
        outcome=outcome.label,
        events=tuple(events),
        wall_time=time.perf_counter() - wall_start,
        simulated_time=t,
        qpos=log.states(),
        outcome_time=outcome.time,
        outcome_reason=outcome.reason,
    )
