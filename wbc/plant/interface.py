"""The plant's side of a closed loop: what the controller reads, what its torques become.

:class:`PlantInterface` joins the :class:`~wbc.plant.sensing.Sensors` and the
:class:`~wbc.plant.actuation.Actuators` of one run. A runner calls, at each physics step of
MuJoCo's ``data`` (before ``mj_step``):

* at a control step, :meth:`PlantInterface.sense` (what the controller reads, and MuJoCo's
  true state and wrenches), then :meth:`PlantInterface.act` with the controller's torques
  (writes ``data.ctrl``; returns the applied torque);
* at every other physics step, :meth:`PlantInterface.tick` (the sensors' sample, the
  motors' dynamics).

:meth:`PlantInterface.reset` starts both from the settled plant. With the defaults the
controller reads MuJoCo's state and wrenches of the control step and the applied torque is
its command clipped to the torque limit, which is what MuJoCo's control range does too.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, NamedTuple

import mujoco
import numpy as np

from wbc.plant.actuation import ActuationParameters, Actuators
from wbc.plant.sensing import Sample, SensingParameters, Sensors
from wbc.robot.mujoco_scene import sole_wrenches

if TYPE_CHECKING:
    from wbc.robot import Robot

__all__ = ["PlantInterface", "Reading"]


class Reading(NamedTuple):
    """What the controller reads at a control step, and the truth.

    Attributes:
        q: Configuration the controller reads, pinocchio conventions, shape (nq,).
        v: Velocity it reads, shape (nv,).
        wrenches: The force/torque sensors' signal per foot, sole frame, shape (6,) each
            (before the offsets and noise of :class:`wbc.robot.FTMeasurementModel`).
        true: MuJoCo's state and sole wrenches at this physics step.
    """

    q: np.ndarray
    v: np.ndarray
    wrenches: Mapping[str, np.ndarray]
    true: Sample


class PlantInterface:
    """Sensors and actuators of one run on ``robot``'s MuJoCo scene.

    Args:
        robot: The robot (its scene, bridge and joint index maps).
        actuation: The motors and joint properties (the joint properties are the scene's;
            only the motors' dynamics act here).
        sensing: What the controller reads.

    Attributes:
        reads_true_state: Whether :meth:`sense` returns MuJoCo's ``q, v`` unchanged.
        saturated_steps: Physics steps at which the torque limit clipped a joint.
    """

    def __init__(
        self, robot: Robot, actuation: ActuationParameters, sensing: SensingParameters
    ) -> None:
        self.scene, self.bridge = robot.scene, robot.bridge
        self.joint_names = robot.model.joint_names
        self.timestep = float(self.scene.model.opt.timestep)
        limit = self.scene.model.actuator_ctrlrange[self.bridge.actuator_index, 1]
        self.actuators = Actuators(actuation, limit, self.timestep)
        self.sensors = Sensors(sensing, self.timestep, robot.model.q_index, robot.model.v_index)
        self.reads_true_state = sensing.reads_true_state
        self._written: np.ndarray | None = None  # the torques data.ctrl holds
        self._step = 0
        self.saturated_steps = 0
        self._first_saturation: tuple[float, tuple[str, ...]] | None = None

    def reset(self, data: mujoco.MjData) -> None:
        """Start at ``data`` (the settled plant, time 0): the sensors as if it had been there
        for ever, the motors applying ``data.ctrl`` and commanded it."""
        self.sensors.reset(self._sample(data))
        self.actuators.reset(data.ctrl[self.bridge.actuator_index])
        self._written = self.actuators.applied
        self._step = 0
        self.saturated_steps = 0
        self._first_saturation = None

    def sense(self, data: mujoco.MjData) -> Reading:
        """What the controller reads at this physics step (a control step)."""
        true = self._sample(data)
        read = self.sensors.read(true)
        return Reading(read.q, read.v, read.wrenches, true)

    def act(self, data: mujoco.MjData, tau: np.ndarray) -> np.ndarray:
        """The controller's torques (config order, N m, shape (n,)) at this control step:
        they enter the motors, which then act over this physics step.

        Returns:
            The torque applied over this physics step, N m, shape (n,).
        """
        self.actuators.command(tau)
        return self._actuate(data)

    @property
    def saturated(self) -> bool:
        """Whether the torque limit clipped a joint at the last physics step."""
        return self.actuators.any_saturated

    def tick(self, data: mujoco.MjData) -> None:
        """A physics step between control steps: the sensors sample, the motors act."""
        if self.sensors.every_step:
            self.sensors.record(self._sample(data))
        self._actuate(data)

    def events(self) -> list[str]:
        """What a run's events should say of the plant (torque saturation)."""
        if self._first_saturation is None:
            return []
        t, joints = self._first_saturation
        return [
            f"torque limit reached in {self.saturated_steps} physics step"
            f"{'s' if self.saturated_steps > 1 else ''}, first at "
            f"{t:.3f} s ({', '.join(joints)})"
        ]

    def _sample(self, data: mujoco.MjData) -> Sample:
        q, v = self.bridge.to_pinocchio(data.qpos, data.qvel)
        return Sample(q, v, sole_wrenches(self.scene, data))

    def _actuate(self, data: mujoco.MjData) -> np.ndarray:
        applied = self.actuators.step()
        if applied is not self._written:
            self.bridge.write_torques(data, applied)
            self._written = applied
        if self.actuators.any_saturated:
            self.saturated_steps += 1
            if self._first_saturation is None:
                joints = tuple(np.asarray(self.joint_names)[self.actuators.saturated])
                self._first_saturation = (self._step * self.timestep, joints)
        self._step += 1
        return applied
