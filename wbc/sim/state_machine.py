"""Reference generators: which feet are in contact and what the robot should do.

Two kinds, chosen by ``state_machine.kind`` in a scenario:

* ``balancing`` — both feet in contact the whole time; CoM reference at its initial position
  plus an optional sinusoid; home posture.
* ``contact_switching`` — the public demo's sequence (two feet -> left foot -> two feet)
  with a dynamic movement of our own design on the left foot; see :class:`ContactSwitching`.

A state machine sees the measured wrenches (as a real robot's would), never the simulator's
true ones.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

import numpy as np

from wbc.contacts import ForceLimit
from wbc.exceptions import brief, shorten
from wbc.robot.config import RobotConfig
from wbc.robot.model import GRAVITY, RobotModel, RobotState
from wbc.sim.references import MinimumJerk
from wbc.tasks import References

if TYPE_CHECKING:
    from wbc.scenario import Section


class Phase(NamedTuple):
    """Output of a state machine at one control step.

    Attributes:
        name: Phase name (logged, shaded in the report's figures).
        active: Feet in contact, i.e. whose wrenches the controller chooses.
        references: CoM and posture references.
        force_limits: Upper bounds on the normal force of some active feet (a contact being
            released before its removal, or loaded after its touch-down).
    """

    name: str
    active: tuple[str, ...]
    references: References
    force_limits: Mapping[str, ForceLimit] = MappingProxyType({})


class SettingError(ValueError):
    """A state-machine setting does not fit the robot.

    Attributes:
        key: The setting, under ``state_machine`` (``"support_foot"``, ``"movements[1]"``).
        message: What is wrong.
    """

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"state_machine.{key}: {message}")
        self.key, self.message = key, message


class StateMachine(abc.ABC):
    """Base of the reference generators.

    Args:
        settings: Validated settings (from :meth:`validate`).
        robot: The controller's model (joint names, mass).
        initial: State at time 0.
    """

    kind: ClassVar[str]

    def __init__(self, settings: Mapping[str, Any], robot: RobotModel, initial: RobotState) -> None:
        self.settings = dict(settings)
        self.robot = robot
        self.home_posture = np.array(
            [robot.description.config.home_posture[j] for j in robot.joint_names]
        )
        self.initial_com = initial.com.copy()

    @staticmethod
    @abc.abstractmethod
    def validate(section: Section) -> dict[str, Any]:
        """Read and check this kind's keys from a :class:`wbc.scenario.Section`."""

    @staticmethod  # noqa: B027 - a kind without robot-dependent settings has nothing to check
    def check(settings: Mapping[str, Any], config: RobotConfig) -> None:
        """Check validated settings against the robot (before any run): raises
        :class:`SettingError`. Nothing to check by default."""

    @abc.abstractmethod
    def update(self, t: float, state: RobotState, measured: Mapping[str, np.ndarray]) -> Phase:
        """The phase, active feet and references at time ``t`` (s)."""

    def stalled(self, t: float) -> tuple[float, str] | None:
        """Since when and why the sequence is stuck at ``t`` (s), waiting for an event that
        did not come; None when it is not. A run that ends standing but stalled is
        ``degraded`` (:mod:`wbc.sim.outcome`): it did not do what the scenario asks."""
        return None


def _references(com: MinimumJerk, posture: MinimumJerk, t: float) -> References:
    c, p = com(t), posture(t)
    return References(c.position, c.velocity, c.acceleration, c.jerk, p.position, p.velocity)


class Balancing(StateMachine):
    """Two feet the whole time; CoM at its initial position plus ``amplitude sin(2 pi f t)``.

    Settings:
        com_amplitude: Sinusoid amplitude per axis, m (default 0).
        com_frequency: Sinusoid frequency, Hz (default 0.25).
    """

    kind = "balancing"

    @staticmethod
    def validate(section: Section) -> dict[str, Any]:
        return {
            "com_amplitude": np.array(section.vector("com_amplitude", 3, (0.0, 0.0, 0.0))),
            "com_frequency": section.number("com_frequency", 0.25, low=0.0),
        }

    def update(self, t: float, state: RobotState, measured: Mapping[str, np.ndarray]) -> Phase:
        amplitude = self.settings["com_amplitude"]
        w = 2.0 * np.pi * self.settings["com_frequency"]
        com = self.initial_com + amplitude * np.sin(w * t)
        references = References(
            com,
            amplitude * w * np.cos(w * t),
            -amplitude * w**2 * np.sin(w * t),
            -amplitude * w**3 * np.cos(w * t),
            self.home_posture,
            np.zeros_like(self.home_posture),
        )
        return Phase("two_feet", tuple(self.robot.foot_names), references)


class ContactSwitching(StateMachine):
    """Two feet -> CoM over the support foot -> swing foot lifted -> movements -> two feet.

    Phases (thresholds and timings of the public demo where it has them):

    1. ``two_feet``: hold for ``two_feet_time`` s.
    2. ``shift``: CoM reference to above the support sole's origin, moved ``shift_overshoot`` m
       further away from the swing foot (min-jerk, ``shift_time`` s); wait
       until ``|CoM_y - CoM_y,ref| < com_tolerance`` and the swing foot's measured f_z is below
       ``unload_force``. Both feet are in contact.
    3. ``release`` (when ``release_time > 0``): both feet in contact; the swing foot's normal
       force is bounded by a minimum-jerk ramp from its measured value down to
       ``release_force`` (just above the contacts' ``fz_min``) in ``release_time`` s, while
       the support foot takes the load; then wait until the swing foot's measured f_z is below
       ``lift_force`` (``phase_timeout`` s at most).
    4. ``one_foot``: only the support foot is in contact. The joint positions measured at the
       switch are the *switching pose*; the swing leg is lifted from it by a posture change
       (``lift``: hip pitch +a, knee -2a, and the ankle pitch that keeps the sole level: -a on
       the iCub, whose ankle pitch turns the other way round) over
       ``lift_time`` s, then held for ``one_foot_time`` s.
    5. ``movements``: the dynamic movement, our own design: a sequence of swing-leg and torso
       postures (``movements``, each a joint-offset mapping added to the lifted pose, reached
       in ``movement_time`` s) with the CoM reference raised by ``com_raise`` m on every other
       posture.
    6. ``return``: back to the lifted pose until every swing-leg joint is within
       ``return_tolerance`` rad of it.
    7. ``lower``: swing leg back toward the switching pose (both soles were flat there) and
       ``touchdown_press`` times the lift beyond it, so that the sole keeps descending until it
       meets the ground, in ``touchdown_time`` s. The first step at which the swing foot
       measures f_z above ``touchdown_force`` (a touch: 1 N by default, above the sensor's
       noise) is the touch-down: on to ``load``. A foot that has not touched when the lowering
       ends goes to ``touchdown``: the CoM reference moves ``touchdown_shift`` m toward it in
       ``touchdown_time`` s (the public demo's lean) until it measures ``touchdown_force``.
    8. ``load`` (when ``load_time > 0``): both feet; the swing foot's normal force is bounded
       by a ramp from ``release_force`` up to the robot's weight in ``load_time`` s (a landing
       foot starts carrying little, whatever its impact); the CoM reference starts back to its
       initial position and the posture back to the home posture (in ``final_shift_time`` s).
    9. ``two_feet_final``: both feet, no bound.

    ``shift``, ``release`` and ``return`` give up waiting after ``phase_timeout`` s (recorded
    in :attr:`timeouts` and in the run's events) and move on; ``touchdown`` never declares a
    contact that the force sensor has not seen: a run that waits there for longer than
    ``phase_timeout`` s is :meth:`stalled` (``degraded`` if it ends standing). With
    ``release_time = load_time = 0`` the contacts switch in one step, as in the public demo
    (a binary contact flag).
    """

    kind = "contact_switching"
    DEFAULT_MOVEMENTS: ClassVar[list[dict[str, float]]] = [
        {"{swing}_hip_pitch": 0.35, "{swing}_knee": -0.2},
        {"{swing}_hip_pitch": -0.15, "{swing}_knee": -0.3, "torso_pitch": 0.1},
        {"{swing}_hip_roll": 0.25, "torso_roll": -0.05},
        {"torso_yaw": 0.25, "l_shoulder_pitch": -0.4, "r_shoulder_pitch": -0.4},
    ]

    @staticmethod
    def validate(section: Section) -> dict[str, Any]:
        settings = {
            "support_foot": section.text("support_foot", "left"),
            "swing_foot": section.text("swing_foot", "right"),
            "two_feet_time": section.number("two_feet_time", 1.0, low=0.0),
            "shift_time": section.number("shift_time", 2.0, low=0.0, strict_low=True),
            "shift_overshoot": section.number("shift_overshoot", 0.0, low=-0.05, high=0.05),
            "com_tolerance": section.number("com_tolerance", 0.02, low=0.0, strict_low=True),
            "unload_force": section.number("unload_force", 100.0, low=0.0, strict_low=True),
            "lift": section.number("lift", 0.3, low=0.0),
            "lift_time": section.number("lift_time", 1.0, low=0.0, strict_low=True),
            "one_foot_time": section.number("one_foot_time", 1.0, low=0.0),
            "movement_time": section.number("movement_time", 1.5, low=0.0, strict_low=True),
            "com_raise": section.number("com_raise", 0.02, low=0.0, high=0.1),
            "return_tolerance": section.number("return_tolerance", np.deg2rad(5.0), low=0.0),
            "touchdown_shift": section.number("touchdown_shift", 0.05, low=0.0, high=0.2),
            "touchdown_press": section.number("touchdown_press", 0.3, low=0.0, high=1.0),
            "touchdown_time": section.number("touchdown_time", 1.5, low=0.0, strict_low=True),
            "touchdown_force": section.number("touchdown_force", 1.0, low=0.0, strict_low=True),
            "release_time": section.number("release_time", 1.0, low=0.0),
            "release_force": section.number("release_force", 11.0, low=0.0),
            "lift_force": section.number("lift_force", 20.0, low=0.0, strict_low=True),
            "load_time": section.number("load_time", 1.0, low=0.0),
            "final_shift_time": section.number("final_shift_time", 2.0, low=0.0, strict_low=True),
            "phase_timeout": section.number("phase_timeout", 3.0, low=0.0, strict_low=True),
        }
        movements = section.value("movements", ContactSwitching.DEFAULT_MOVEMENTS)
        if not isinstance(movements, list) or not all(
            isinstance(m, dict)
            and all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in m.values()
            )
            for m in movements
        ):
            raise section.error(
                "movements", "must be a list of {joint: offset_rad} mappings of finite numbers"
            )
        settings["movements"] = [dict(m) for m in movements]
        return settings

    @staticmethod
    def check(settings: Mapping[str, Any], config: RobotConfig) -> None:
        ContactSwitching.swing_offsets(settings, config)

    @staticmethod
    def swing_offsets(
        settings: Mapping[str, Any], config: RobotConfig
    ) -> tuple[str, dict[str, float], list[dict[str, float]]]:
        """The swing leg's joint prefix (``"r"`` for ``r_sole``), the lift's joint offsets and
        each movement's, by joint name (``{swing}`` in a movement's keys replaced by the
        prefix; keys naming one joint add up), rad.

        Raises:
            SettingError: A foot is not the robot's, the two feet are one, a movement's key
                has a format field other than ``{swing}``, or a joint is not controlled.
        """
        feet, joints = tuple(config.feet), config.controlled_joints
        for key in ("support_foot", "swing_foot"):
            if settings[key] not in feet:
                raise SettingError(
                    key,
                    f"{brief(settings[key])} is not a foot of {config.name} ({', '.join(feet)})",
                )
        if settings["support_foot"] == settings["swing_foot"]:
            raise SettingError(
                "swing_foot", f"must differ from support_foot ({settings['support_foot']})"
            )
        prefix = config.feet[settings["swing_foot"]].frame.split("_")[0]
        lift = settings["lift"]
        lifted = {f"{prefix}_hip_pitch": lift, f"{prefix}_knee": -2.0 * lift}
        lifted[f"{prefix}_ankle_pitch"] = lift
        for joint in lifted:
            if joint not in joints:
                raise SettingError(
                    "swing_foot", f"the lift moves {joint}, not a controlled joint of {config.name}"
                )
        movements = []
        for i, movement in enumerate(settings["movements"]):
            offsets: dict[str, float] = {}
            for key, offset in movement.items():
                try:
                    joint = str(key).format(swing=prefix)
                except (KeyError, IndexError, ValueError, AttributeError, TypeError) as exc:
                    raise SettingError(
                        f"movements[{i}]",
                        f"{brief(key)} has a format field other than {{swing}} "
                        f"({shorten(str(exc), 80)})",
                    ) from None
                if joint not in joints:
                    raise SettingError(
                        f"movements[{i}]",
                        f"{brief(joint)} is not a controlled joint of {config.name}",
                    )
                offsets[joint] = offsets.get(joint, 0.0) + float(offset)
            movements.append(offsets)
        return prefix, lifted, movements

    def __init__(self, settings: Mapping[str, Any], robot: RobotModel, initial: RobotState) -> None:
        super().__init__(settings, robot, initial)
        s = self.settings
        prefix, lifted, movements = self.swing_offsets(s, robot.description.config)
        self.support, self.swing = s["support_foot"], s["swing_foot"]
        self.swing_index = [
            i for i, j in enumerate(robot.joint_names) if j.startswith(prefix + "_")
        ]
        ankle = f"{prefix}_ankle_pitch"
        lifted[ankle] = self._level_sole_ankle(initial.feet[self.swing].jacobian, lifted, ankle)
        self.lift_offsets = self._offsets(lifted)
        self.movement_offsets = [self._offsets(m) for m in movements]
        self.switching_posture = self.home_posture.copy()
        self.feet_mid = 0.5 * (
            initial.feet[self.support].position + initial.feet[self.swing].position
        )
        outward = initial.feet[self.support].position[:2] - self.feet_mid[:2]
        outward /= np.linalg.norm(outward)
        self.support_xy = initial.feet[self.support].position[:2] + s["shift_overshoot"] * outward
        self.phase = "two_feet"
        self.phase_start = 0.0
        self.com = MinimumJerk.hold(self.initial_com)
        self.posture = MinimumJerk.hold(self.home_posture)
        self.movement_index = 0
        self.timeouts: list[str] = []
        self.weight = robot.mass * GRAVITY
        self.swing_limit: MinimumJerk | None = None  # the bound on the swing foot's f_z

    def _level_sole_ankle(
        self, jacobian: np.ndarray, offsets: Mapping[str, float], ankle: str
    ) -> float:
        """The ankle-pitch offset that cancels the pitch the lift's other offsets give the swing
        sole, rad: ``-sum_j J_pitch,j q_j / J_pitch,ankle`` with ``J_pitch`` the sole's pitch
        rate per joint rate (the LOCAL Jacobian's angular y row) at the initial state. On the
        iCub the hip pitch and knee turn about -y and the ankle pitch about +y, so it is -lift
        (+lift pitched the sole 2 lift toe down)."""
        pitch = jacobian[4]
        rate = {j: pitch[self.robot.v_index[self.robot.joint_names.index(j)]] for j in offsets}
        return -sum(rate[j] * q for j, q in offsets.items() if j != ankle) / rate[ankle]

    def _offsets(self, offsets: Mapping[str, float]) -> np.ndarray:
        """Joint offsets by name (controlled joints: :meth:`swing_offsets`) as a vector in
        config order."""
        vector = np.zeros(self.robot.n)
        for joint, offset in offsets.items():
            vector[self.robot.joint_names.index(joint)] += offset
        return vector

    @property
    def lifted_posture(self) -> np.ndarray:
        """The switching posture with the swing foot lifted."""
        return self.switching_posture + self.lift_offsets

    def _go(self, phase: str, t: float) -> None:
        self.phase, self.phase_start = phase, t

    def _move_com(self, goal: np.ndarray, t: float, duration: float) -> None:
        self.com = MinimumJerk.continuing(self.com(t), goal, t, duration)

    def _move_posture(self, goal: np.ndarray, t: float, duration: float) -> None:
        self.posture = MinimumJerk.continuing(self.posture(t), goal, t, duration)

    def _timed_out(self, t: float) -> bool:
        if t - self.phase_start > self.settings["phase_timeout"]:
            self.timeouts.append(f"{self.phase}@{t:.2f}s")
            return True
        return False

    def update(self, t: float, state: RobotState, measured: Mapping[str, np.ndarray]) -> Phase:
        s = self.settings
        elapsed = t - self.phase_start
        swing_fz = float(measured[self.swing][2])
        if self.phase == "two_feet" and elapsed >= s["two_feet_time"]:
            goal = self.initial_com.copy()
            goal[:2] = self.support_xy
            self._move_com(goal, t, s["shift_time"])
            self._go("shift", t)
        elif self.phase == "shift" and self.com.done(t):
            com_error = abs(state.com[1] - self.com(t).position[1])
            if (com_error < s["com_tolerance"] and swing_fz < s["unload_force"]) or self._timed_out(
                t
            ):
                if s["release_time"] > 0.0:
                    self._ramp_swing(swing_fz, s["release_force"], t, s["release_time"])
                    self._go("release", t)
                else:
                    self._lift(state, t)
        elif self.phase == "release" and self.swing_limit is not None and self.swing_limit.done(t):
            if swing_fz < s["lift_force"] or self._timed_out(t):
                self._lift(state, t)
        elif self.phase == "one_foot" and elapsed >= s["lift_time"] + s["one_foot_time"]:
            self.movement_index = -1
            self._go("movements", t)
            self._next_movement(t)
        elif self.phase == "movements" and self.posture.done(t):
            self._next_movement(t)
        elif self.phase == "return" and self.posture.done(t):
            index = self.swing_index
            error = np.abs(state.s[index] - self.lifted_posture[index]).max()
            if error < s["return_tolerance"] or self._timed_out(t):
                pressed = self.switching_posture - s["touchdown_press"] * self.lift_offsets
                self._move_posture(pressed, t, s["touchdown_time"])
                self._go("lower", t)
        elif self.phase == "lower" and swing_fz > s["touchdown_force"]:
            self._land(t)
        elif self.phase == "lower" and self.posture.done(t):
            direction = self.feet_mid[:2] - self.support_xy
            goal = self.com(t).position.copy()
            goal[:2] += s["touchdown_shift"] * direction / np.linalg.norm(direction)
            self._move_com(goal, t, s["touchdown_time"])
            self._go("touchdown", t)
        elif self.phase == "touchdown" and swing_fz > s["touchdown_force"]:
            self._land(t)
        elif self.phase == "load" and self.swing_limit is not None and self.swing_limit.done(t):
            self.swing_limit = None
            self._go("two_feet_final", t)
        two_feet = self.phase in ("two_feet", "shift", "release", "load", "two_feet_final")
        active = (self.support, self.swing) if two_feet else (self.support,)
        limits = {}
        if self.phase in ("release", "load") and self.swing_limit is not None:
            bound = self.swing_limit(t)
            limits[self.swing] = ForceLimit(float(bound.position[0]), float(bound.velocity[0]))
        return Phase(self.phase, active, _references(self.com, self.posture, t), limits)

    def stalled(self, t: float) -> tuple[float, str] | None:
        """Stuck in ``touchdown`` for more than ``phase_timeout`` s: the swing foot never
        measured ``touchdown_force``, so the contact was never added."""
        waited = t - self.phase_start
        if self.phase == "touchdown" and waited > self.settings["phase_timeout"]:
            return self.phase_start, (
                f"no touch-down: the swing foot stayed below touchdown_force "
                f"({self.settings['touchdown_force']:g} N) for {waited:.1f} s"
            )
        return None

    def _land(self, t: float) -> None:
        """Add the swing contact (its force ramped up by ``load``) and head back home."""
        s = self.settings
        self._move_com(self.initial_com, t, s["final_shift_time"])
        self._move_posture(self.home_posture, t, s["final_shift_time"])
        if s["load_time"] > 0.0:
            self._ramp_swing(s["release_force"], self.weight, t, s["load_time"])
            self._go("load", t)
        else:
            self._go("two_feet_final", t)

    def _ramp_swing(self, start: float, end: float, t: float, duration: float) -> None:
        """Bound the swing foot's normal force by a minimum-jerk ramp ``start`` -> ``end`` N."""
        self.swing_limit = MinimumJerk(np.array([start]), np.array([end]), t, duration)

    def _lift(self, state: RobotState, t: float) -> None:
        """Remove the swing contact and lift the leg from the pose it has now."""
        self.swing_limit = None
        self.switching_posture = state.s.copy()
        self.posture = MinimumJerk.hold(self.switching_posture)
        self._move_posture(self.lifted_posture, t, self.settings["lift_time"])
        self._go("one_foot", t)

    def _next_movement(self, t: float) -> None:
        """Start the next movement, or the return to the lifted pose after the last one."""
        s = self.settings
        self.movement_index += 1
        if self.movement_index < len(self.movement_offsets):
            self._start_movement(t)
            return
        self._move_posture(self.lifted_posture, t, s["movement_time"])
        goal = self.com(t).position.copy()
        goal[2] = self.initial_com[2]
        self._move_com(goal, t, s["movement_time"])
        self._go("return", t)

    def _start_movement(self, t: float) -> None:
        s = self.settings
        goal = self.lifted_posture + self.movement_offsets[self.movement_index]
        self._move_posture(goal, t, s["movement_time"])
        raise_up = s["com_raise"] if self.movement_index % 2 == 0 else 0.0
        goal = self.com(t).position.copy()
        goal[2] = self.initial_com[2] + raise_up
        self._move_com(goal, t, s["movement_time"])


STATE_MACHINES: dict[str, type[StateMachine]] = {
    Balancing.kind: Balancing,
    ContactSwitching.kind: ContactSwitching,
}
