"""Actuation: what becomes of the controller's joint torques in the plant.

Two parts:

* joint properties of the MuJoCo plant (:class:`ActuationParameters` ``armature``,
  ``coulomb_friction``, ``viscous_friction``), set when the scene is built: MuJoCo's
  ``armature`` (reflected motor inertia, added to the joint's diagonal of the mass matrix),
  ``frictionloss`` (Coulomb friction) and ``damping`` (viscous friction). The controller's
  model does not know them (a robot config's own ``armature`` is known to both models,
  :mod:`wbc.robot.config`).
* the motors' dynamics (:class:`Actuators`), per physics step: the command of ``delay_steps``
  control steps ago, a first-order lag of cutoff ``bandwidth``, a slew-rate limit, white
  noise, and the torque limit, which gives the applied torque returned beside the commanded
  one.

There are no reflected-inertia values in wbc for robots that do not state them: the
iCubGenova04 robot config states the public reference implementation's (its source is
given there); ``armature`` here is a plant-only value a scenario gives with its own source or
as an assumption.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["ActuationParameters", "Actuators", "JointValues"]

JointValues = float | Mapping[str, float]
"""A number for every joint, or shell-style joint-name patterns mapped to numbers (a later
pattern overrides an earlier one; :func:`wbc.scenario.resolve_joint_gains`)."""


@dataclass(frozen=True)
class ActuationParameters:
    """The plant's actuators (every default: ideal, as the controller's model assumes).

    Attributes:
        armature: Reflected inertia of each joint in the plant, kg m^2 (None: the robot
            config's, known to the controller too; a value replaces it in the plant only).
        coulomb_friction: Joint Coulomb friction (MuJoCo ``frictionloss``), N m.
        viscous_friction: Joint viscous friction (MuJoCo ``damping``, added to the scenario's
            uniform ``simulation.joint_damping``), N m s/rad.
        bandwidth: Cutoff of the first-order lag from the command to the torque, Hz (None:
            none).
        rate_limit: Largest torque rate of each motor, N m/s (None: none).
        noise_std: Standard deviation of the white noise added to each joint's torque at each
            physics step, N m.
        delay_steps: Whole control steps between a command and the motors' input.
        seed: Seed of the noise.
    """

    armature: JointValues | None = None
    coulomb_friction: JointValues = 0.0
    viscous_friction: JointValues = 0.0
    bandwidth: float | None = None
    rate_limit: float | None = None
    noise_std: float = 0.0
    delay_steps: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("bandwidth", "rate_limit"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0 (or None), got {value}")
        if not (np.isfinite(self.noise_std) and self.noise_std >= 0):
            raise ValueError(f"noise_std must be >= 0 N m, got {self.noise_std}")
        if isinstance(self.delay_steps, bool) or self.delay_steps < 0:
            raise ValueError(f"delay_steps must be an integer >= 0, got {self.delay_steps}")

    @property
    def ideal_motors(self) -> bool:
        """Whether the applied torque is the command, clipped to the limit."""
        return (
            self.bandwidth is None
            and self.rate_limit is None
            and self.noise_std == 0
            and self.delay_steps == 0
        )


class Actuators:
    """The motors, from the controller's commands to the torques MuJoCo applies.

    Per physics step of ``timestep`` s, with ``u`` the held input (the command of
    ``delay_steps`` control steps ago) and ``x`` the motor torque::

        x <- x + clip(a (u - x), -r timestep, r timestep)    a = 1 - exp(-2 pi bandwidth timestep)
        applied = clip(x + noise, -limit, limit)

    (``a = 1`` without a bandwidth, no clip without a rate limit: ``x = u``.) The lag is the
    exact discretisation of ``x_dot = 2 pi bandwidth (u - x)`` for ``u`` held over the step.

    Args:
        parameters: The motors' parameters.
        limit: Torque limit of each joint, N m, shape (n,).
        timestep: Physics step, s.

    Attributes:
        applied: Torque applied over the current physics step, N m, shape (n,).
        saturated: Which joints the limit clipped at the current physics step, shape (n,).
        any_saturated: Whether any joint is in :attr:`saturated`.
    """

    def __init__(self, parameters: ActuationParameters, limit: np.ndarray, timestep: float) -> None:
        self.parameters = parameters
        self.limit = np.asarray(limit, dtype=float)
        self.n = self.limit.size
        self.timestep = timestep
        self._gain = (
            1.0
            if parameters.bandwidth is None
            else 1.0 - float(np.exp(-2.0 * np.pi * parameters.bandwidth * timestep))
        )
        self._max_change = (
            None if parameters.rate_limit is None else parameters.rate_limit * timestep
        )
        self._follows_input = parameters.bandwidth is None and parameters.rate_limit is None
        self._rng = np.random.default_rng(parameters.seed)
        self.reset(np.zeros(self.n))

    def reset(self, torque: np.ndarray) -> None:
        """Start from motors that apply ``torque`` (N m, shape (n,)) and have been commanded
        it for ``delay_steps`` control steps; restart the noise from the seed."""
        torque = np.array(torque, dtype=float)
        self._line = deque([torque] * self.parameters.delay_steps)  # + the new command
        self._input = torque
        self._torque = torque
        self._rng = np.random.default_rng(self.parameters.seed)
        self._apply(torque)

    def command(self, tau: np.ndarray) -> None:
        """A new command of the controller (N m, shape (n,)), at a control step; the motors'
        input becomes the command of ``delay_steps`` control steps ago."""
        self._line.append(np.asarray(tau, dtype=float))
        self._input = self._line.popleft()
        if self.parameters.ideal_motors:
            self._apply(self._input)

    def step(self) -> np.ndarray:
        """Advance the motors by one physics step (after :meth:`command` at a control step).

        Returns:
            :attr:`applied` (the same array while it does not change, a new one when it does).
        """
        if not self.parameters.ideal_motors:
            if self._follows_input:
                self._torque = self._input
            else:
                change = self._gain * (self._input - self._torque)
                if self._max_change is not None:
                    change = np.clip(change, -self._max_change, self._max_change)
                self._torque = self._torque + change
            torque = self._torque
            if self.parameters.noise_std:
                torque = torque + self.parameters.noise_std * self._rng.standard_normal(self.n)
            self._apply(torque)
        return self.applied

    def _apply(self, torque: np.ndarray) -> None:
        self.applied = np.clip(torque, -self.limit, self.limit)
        self.saturated = np.abs(torque) > self.limit
        self.any_saturated = bool(self.saturated.any())
