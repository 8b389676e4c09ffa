"""Closed-loop runs: MuJoCo at its timestep, the controller at its rate with zero-order hold.

One run = one scenario x one backend. Everything is deterministic for a given scenario (the
measurement noise has its own seed). The per-control-step log is a pandas DataFrame whose
columns are listed in ``docs/scenarios.md``; failures (a solver fallback, a wrench outside K,
a fall, a NaN, a backend error) are logged and counted, never hidden.
"""

from __future__ import annotations

import functools
import logging
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import pandas as pd

from wbc.backends import Controller, make_backend
from wbc.backends.base import BackendError
from wbc.closed_loop import LinearLoop
from wbc.contacts import RectangularContact
from wbc.robot import FTMeasurementModel, Robot, SceneOptions, load_robot, sole_wrenches
from wbc.robot.model import GRAVITY, standing_configuration
from wbc.scenario import BackendRun, Disturbance, Scenario, resolve_joint_gains
from wbc.sim.state_machine import STATE_MACHINES
from wbc.tasks import MomentumGains, PostureGains, References
from wbc.torques import contact_set, torque_map

logger = logging.getLogger("wbc.sim")

WRENCH_COMPONENTS = ("fx", "fy", "fz", "mx", "my", "mz")
FALL_COM_HEIGHT_RATIO = 0.7
"""A run has fallen when the CoM drops below this fraction of its initial height ..."""
FALL_BASE_TILT = 0.8
"""... or the base tilts more than this, rad."""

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


def simulation_fault(data: mujoco.MjData) -> tuple[str, str] | None:
    """Why a run's simulation is not to be trusted any more, as ``(outcome, reason)``, or None.

    ``("diverged", ...)`` for a non-finite state or one of MuJoCo's instability warnings,
    ``("error", ...)`` for a full MuJoCo buffer; the warnings count from the making of
    ``data`` (the first one raised is named).
    """
    if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
        return "diverged", "non-finite state"
    warnings = data.warning
    for index, (outcome, consequence) in _MUJOCO_FAULTS.items():
        count = warnings[index].number
        if count:
            name = mujoco.mjtWarning(index).name
            return outcome, f"MuJoCo warned {name} ({count}x): {consequence}"
    return None


@dataclass(frozen=True)
class RunResult:
    """Outcome of one run.

    Attributes:
        scenario: Scenario name.
        label: Run label.
        backend: Backend name.
        log: Per-control-step log.
        fell: Whether the robot fell (or the run was aborted).
        fall_time: Time of the fall or abort, s (None if it did not happen).
        outcome: ``"completed"``, ``"fell"``, ``"diverged"`` (a non-finite state, or MuJoCo
            warned of an unstable simulation: the events say which) or ``"error: ..."`` (a
            backend's error, or MuJoCo's full contact or constraint buffer).
        events: Notable events (state-machine timeouts, first fallback, ...).
        wall_time: Wall-clock duration of the run, s.
        simulated_time: Simulated duration actually run, s.
        qpos: MuJoCo's ``data.qpos`` at each logged control step (rows as the log's), shape
            (steps, nq): what the report's videos render.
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
    )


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
    """The controller of one run: the backend with its options and the merged gains."""
    posture = {**scenario.posture_gains, **run.posture_gains}
    return Controller(
        robot.model,
        make_backend(run.backend, **dict(run.options)),
        foot_contacts(scenario, robot),
        momentum_gains=momentum_gains(scenario, run),
        posture_gains=PostureGains(
            **{k: resolve_joint_gains(v, robot.model.joint_names) for k, v in posture.items()}
        ),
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
    model = robot.model
    q0 = standing_configuration(model)
    v0 = np.zeros(model.nv)
    data.qpos[:], data.qvel[:] = robot.bridge.to_mujoco(q0, v0)
    state = model.snapshot(q0, v0)
    contacts = contact_set(state, model.foot_names)
    s_ref = model.joint_positions(q0)
    hold = References.hold(state.com, s_ref)
    static = torque_map(state, contacts, model.v_index, PostureGains(kp=0.0, kd=0.0), hold)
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


def _fault_outcome(fault: tuple[str, str], t: float, events: list[str]) -> tuple[str, float]:
    """The run's outcome and end time for a simulation fault seen at ``t``; logs it in
    ``events``."""
    outcome, reason = fault
    events.append(f"{outcome} by {t:.3f} s: {reason}")
    return (outcome if outcome == "diverged" else f"{outcome}: {reason}"), t


def _disturbance_wrench(disturbance: Disturbance, t: float) -> np.ndarray | None:
    elapsed = t - disturbance.start
    if not 0.0 <= elapsed < disturbance.duration:
        return None
    scale = 1.0
    if disturbance.profile == "half_sine":
        scale = float(np.sin(np.pi * elapsed / disturbance.duration))
    return scale * np.concatenate([disturbance.force, disturbance.torque])


def external_wrenches(disturbances: Sequence[Disturbance], times: np.ndarray) -> np.ndarray:
    """The disturbances' wrenches summed at each time, as the runner applies them over the
    physics step starting there, shape (n, 6): force, N, and torque, N m, world axes (each
    applied at its link's centre of mass, so the torque is not the moment about the robot's
    CoM)."""
    total = np.zeros((len(times), 6))
    for k, t in enumerate(times):
        for disturbance in disturbances:
            wrench = _disturbance_wrench(disturbance, float(t))
            if wrench is not None:
                total[k] += wrench
    return total


#: Log columns of the disturbances' total wrench at a control step: force, N, and its moment
#: about the CoM, N m, world axes.
PUSH_COLUMNS = tuple(f"push_{c}" for c in WRENCH_COMPONENTS)


def _push_about_com(
    applied: Sequence[tuple[int, np.ndarray]], data: mujoco.MjData, com: np.ndarray
) -> list[float]:
    """The total force and moment about ``com`` of the ``(body, wrench)`` pairs applied over
    a physics step (each force acts at its body's centre of mass, ``data.xipos``)."""
    total = np.zeros(6)
    for body, wrench in applied:
        total[:3] += wrench[:3]
        total[3:] += np.cross(data.xipos[body] - com, wrench[:3]) + wrench[3:]
    return total.tolist()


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
    robot = load_robot(scenario.robot, scene_options(scenario))
    model, bridge, rmodel = robot.scene.model, robot.bridge, robot.model
    controller = build_controller(scenario, run, robot)
    contacts = controller.contacts
    feet = rmodel.foot_names
    measurement = FTMeasurementModel(
        feet,
        scenario.measurement.offsets,
        scenario.measurement.noise_std,
        scenario.measurement.seed,
    )
    data = mujoco.MjData(model)
    settle(robot, data, scenario.simulation.settle_time)
    initial = rmodel.snapshot(*bridge.to_pinocchio(data.qpos, data.qvel))
    machine_class = STATE_MACHINES[scenario.state_machine.kind]
    machine = machine_class(scenario.state_machine.settings, rmodel, initial)
    disturbed = [(d, model.body(d.link).id) for d in scenario.disturbances]
    base_body = model.body(robot.scene.base_body).id
    initial_com_z = initial.com[2]

    dt, substeps = scenario.control_period, scenario.substeps
    timestep = scenario.simulation.timestep
    n_steps = round(scenario.simulation.duration / timestep)
    rows: list[dict[str, Any]] = []
    qpos: list[np.ndarray] = []  # MuJoCo's state at each logged step, for rendering
    events: list[str] = []
    outcome, fall_time = "completed", None
    tau = np.zeros(rmodel.n)
    meter = _Progress(f"{scenario.name}/{run.label}", scenario.simulation.duration, progress)
    wall_start = time.perf_counter()
    t = 0.0
    for step in range(n_steps):
        t = step * timestep
        applied = [  # (body, wrench) of the disturbances acting over this physics step
            (body, wrench)
            for disturbance, body in disturbed
            if (wrench := _disturbance_wrench(disturbance, t)) is not None
        ]
        if step % substeps == 0:
            fault = simulation_fault(data)
            if fault is not None:
                outcome, fall_time = _fault_outcome(fault, t, events)
                break
            q, v = bridge.to_pinocchio(data.qpos, data.qvel)
            snapshot_start = time.perf_counter()
            state = rmodel.snapshot(q, v)
            dynamics_time = time.perf_counter() - snapshot_start
            true_wrenches = sole_wrenches(robot.scene, data)
            measured = measurement.measure(true_wrenches)
            phase = machine.update(t, state, measured)
            try:
                output = controller.step(state, measured, phase.references, phase.active, dt, t)
            except BackendError as exc:
                outcome, fall_time = f"error: {exc}", t
                logger.error("%s/%s: %s", scenario.name, run.label, exc)
                break
            tau = output.tau
            bridge.write_torques(data, tau)
            diag = output.diagnostics
            if diag.fallback and not any(e.startswith("first fallback") for e in events):
                events.append(f"first fallback at {t:.3f} s: {diag.fallback_reason}")
            row = _log_row(
                t, phase, state, true_wrenches, measured, output, contacts, rmodel, dynamics_time
            )
            push = _push_about_com(applied, data, state.com)
            row.update(zip(PUSH_COLUMNS, push, strict=True))
            rows.append(row)
            qpos.append(data.qpos.copy())
            meter.update(t)
            base_tilt = np.arccos(np.clip(data.xmat[base_body][8], -1.0, 1.0))
            if state.com[2] < FALL_COM_HEIGHT_RATIO * initial_com_z or base_tilt > FALL_BASE_TILT:
                outcome, fall_time = "fell", t
                break
        data.xfrc_applied[:] = 0.0
        for body, wrench in applied:  # two at once on one link add up
            data.xfrc_applied[body] += wrench
        mujoco.mj_step(model, data)
    if outcome == "completed" and (fault := simulation_fault(data)) is not None:
        outcome, fall_time = _fault_outcome(fault, t, events)  # after the last control step
    meter.close(
        f"{outcome} ({t:.2f} s simulated in {time.perf_counter() - wall_start:.1f} s)", progress
    )
    events.extend(f"state machine timeout in {name}" for name in getattr(machine, "timeouts", []))
    if outcome != "completed":
        logger.warning("%s/%s: %s at %.3f s", scenario.name, run.label, outcome, fall_time)
    return RunResult(
        scenario=scenario.name,
        label=run.label,
        backend=run.backend,
        log=pd.DataFrame(rows),
        fell=outcome != "completed",
        fall_time=fall_time,
        outcome=outcome,
        events=tuple(events),
        wall_time=time.perf_counter() - wall_start,
        simulated_time=t,
        qpos=np.array(qpos).reshape(len(qpos), model.nq),
    )


@functools.cache
def _foot_columns(foot: str) -> tuple[tuple[str, str, str], ...]:
    """``({foot}_cmd_c, {foot}_meas_c, {foot}_true_c)`` per wrench component."""
    return tuple(
        (f"{foot}_cmd_{c}", f"{foot}_meas_{c}", f"{foot}_true_{c}") for c in WRENCH_COMPONENTS
    )


_MOMENTUM_COLUMNS = tuple(
    (f"H_{c}", f"H_ref_{c}", f"H_err_{c}") for c in ("lx", "ly", "lz", "ax", "ay", "az")
)
_COM_COLUMNS = tuple((f"com_{c}", f"com_ref_{c}") for c in "xyz")
_NO_WRENCH = (np.nan,) * 6


@functools.cache
def _torque_columns(joints: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"tau_{joint}" for joint in joints)


def _log_row(
    t, phase, state, true_wrenches, measured, output, contacts, rmodel, dynamics_time
) -> dict[str, Any]:
    diag = output.diagnostics
    row: dict[str, Any] = {
        "time": t,
        "phase": phase.name,
        "active": "+".join(phase.active),
    }
    for foot in rmodel.foot_names:
        commanded = output.wrenches.get(foot)
        wrench, contact = measured[foot], contacts[foot]
        values = zip(
            _foot_columns(foot),
            _NO_WRENCH if commanded is None else commanded.tolist(),
            wrench.tolist(),
            true_wrenches[foot].tolist(),
            strict=True,
        )
        for (cmd_column, meas_column, true_column), cmd, meas, true in values:
            row[cmd_column], row[meas_column], row[true_column] = cmd, meas, true
        fz = float(wrench[2])
        loaded = fz > 1.0
        cop_x = -float(wrench[4]) / fz if loaded else np.nan
        cop_y = float(wrench[3]) / fz if loaded else np.nan
        row[f"{foot}_cop_x"] = cop_x
        row[f"{foot}_cop_y"] = cop_y
        row[f"{foot}_meas_in_K"] = bool(contact.contains(wrench)) if foot in phase.active else True
        row[f"{foot}_friction_use"] = float(contact.friction_use(wrench)) if loaded else np.nan
        (x_min, x_max), (y_min, y_max) = contact.x, contact.y
        row[f"{foot}_cop_margin"] = (  # distance to the nearest sole edge, m (< 0 outside)
            min(cop_x - x_min, x_max - cop_x, cop_y - y_min, y_max - cop_y) if loaded else np.nan
        )
    momentum_ref, _, _ = phase.references.momentum(state.mass)
    momentum = zip(_MOMENTUM_COLUMNS, state.momentum.tolist(), momentum_ref.tolist(), strict=True)
    for (column, ref_column, err_column), value, ref in momentum:
        row[column], row[ref_column], row[err_column] = value, ref, value - ref
    com = zip(_COM_COLUMNS, state.com.tolist(), phase.references.com.tolist(), strict=True)
    for (column, ref_column), value, ref in com:
        row[column], row[ref_column] = value, ref
    row["posture_error_norm"] = float(np.linalg.norm(state.s - phase.references.posture))
    row["base_z"] = state.q[2]
    row.update(zip(_torque_columns(rmodel.joint_names), output.tau.tolist(), strict=True))
    row.update(
        status=diag.status,
        fallback=diag.fallback,
        fallback_reason=diag.fallback_reason,
        iterations=diag.iterations,
        k_violation=diag.k_violation,
        build_time=diag.build_time,
        solve_time=diag.solve_time,
        torque_time=diag.torque_time,
        total_time=diag.total_time,
        dynamics_time=dynamics_time,
    )
    return row
