"""Sensing: what the controller reads of the plant, instead of MuJoCo's state.

A :class:`Sample` is the plant at one physics step: the configuration and velocity
(pinocchio conventions) and the sole wrenches. :class:`Sensors` turns the true samples into
what the controller reads at a control step:

1. the force/torque sensors' signal is the true wrench ``ft_delay`` s earlier, through a
   first-order low-pass of cutoff ``ft_cutoff`` (updated at every physics step);
2. the whole reading is the plant ``latency`` s before the control step (the time from
   sensing to acting: the controller's torques then act on a plant that has moved on);
3. white noise on the base pose and twist and on the joint encoders is added at each read
   (the controller reads estimates; the force/torque offsets and noise of
   :class:`wbc.robot.FTMeasurementModel` are then applied by the runner, as before).

Delays are whole physics steps. The FT signal is therefore ``ft_delay + latency`` old.
Everything is off by default: the controller then reads MuJoCo's state of the control step.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin

__all__ = ["EstimationNoise", "Sample", "SensingParameters", "Sensors", "whole_steps"]


class Sample(NamedTuple):
    """The plant at one instant.

    Attributes:
        q: Configuration, pinocchio conventions, shape (nq,).
        v: Velocity, pinocchio conventions (base twist in the base frame), shape (nv,).
        wrenches: Per foot, the sole wrench ``(f, M)`` in the sole frame, N and N m, (6,).
    """

    q: np.ndarray
    v: np.ndarray
    wrenches: Mapping[str, np.ndarray]


@dataclass(frozen=True)
class EstimationNoise:
    """Standard deviations of the white noise on what the controller reads (0: exact).

    Attributes:
        base_position: m, per world axis.
        base_orientation: rad, a random rotation vector in the base frame, per axis.
        base_linear_velocity: m/s, per base axis.
        base_angular_velocity: rad/s, per base axis.
        joint_position: rad, per joint (encoders).
        joint_velocity: rad/s, per joint.
    """

    base_position: float = 0.0
    base_orientation: float = 0.0
    base_linear_velocity: float = 0.0
    base_angular_velocity: float = 0.0
    joint_position: float = 0.0
    joint_velocity: float = 0.0

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"noise {name} must be a finite number >= 0, got {value}")

    @property
    def active(self) -> bool:
        return any(vars(self).values())


@dataclass(frozen=True)
class SensingParameters:
    """What the controller reads (every default: MuJoCo's state at the control step).

    Attributes:
        latency: Sense-to-act latency, s, a whole number of physics steps.
        ft_delay: Further delay of the force/torque signal, s, whole physics steps.
        ft_cutoff: Cutoff of the force/torque sensors' first-order low-pass, Hz (None: none).
        noise: White noise on the state estimate.
        seed: Seed of the noise.
    """

    latency: float = 0.0
    ft_delay: float = 0.0
    ft_cutoff: float | None = None
    noise: EstimationNoise = field(default_factory=EstimationNoise)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("latency", "ft_delay"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be >= 0 s, got {value}")
        if self.ft_cutoff is not None and not (np.isfinite(self.ft_cutoff) and self.ft_cutoff > 0):
            raise ValueError(f"ft_cutoff must be > 0 Hz (or None), got {self.ft_cutoff}")

    @property
    def reads_true_state(self) -> bool:
        """Whether the controller reads the plant's configuration and velocity of the control
        step exactly (no latency, no noise)."""
        return self.latency == 0 and not self.noise.active


def whole_steps(duration: float, timestep: float) -> int:
    """``duration`` as a whole number of ``timestep`` steps.

    Raises:
        ValueError: It is not one (to 1e-9 of a step).
    """
    steps = duration / timestep
    if abs(steps - round(steps)) > 1e-9:
        raise ValueError(f"{duration} s is not a whole number of {timestep} s steps")
    return round(steps)


class Sensors:
    """The sensors and the state estimate between MuJoCo and the controller.

    Args:
        parameters: What the controller reads.
        timestep: Physics step, s.
        q_index: Indices of the joint positions in ``q``, shape (n,).
        v_index: Indices of the joint velocities in ``v``, shape (n,).

    Attributes:
        every_step: Whether :meth:`record` needs every physics step's sample (a delay, the
            latency or the low-pass); otherwise only :meth:`read` does.
    """

    def __init__(
        self,
        parameters: SensingParameters,
        timestep: float,
        q_index: Sequence[int],
        v_index: Sequence[int],
    ) -> None:
        self.parameters = parameters
        self.latency_steps = whole_steps(parameters.latency, timestep)
        self.ft_delay_steps = whole_steps(parameters.ft_delay, timestep)
        self._filter_gain = (
            None
            if parameters.ft_cutoff is None
            else 1.0 - float(np.exp(-2.0 * np.pi * parameters.ft_cutoff * timestep))
        )
        self.every_step = bool(
            self.latency_steps or self.ft_delay_steps or self._filter_gain is not None
        )
        self.q_index = np.asarray(q_index)
        self.v_index = np.asarray(v_index)
        self._rng = np.random.default_rng(parameters.seed)

    def reset(self, sample: Sample) -> None:
        """Start as if the plant had been at ``sample`` for ever (at rest before the run);
        restart the noise from the seed."""
        self._rng = np.random.default_rng(self.parameters.seed)
        wrenches = {foot: np.array(w, dtype=float) for foot, w in sample.wrenches.items()}
        self._ft_line = deque([wrenches] * self.ft_delay_steps)  # + this step's: the delay
        self._ft_output = wrenches
        self._line = deque([Sample(sample.q, sample.v, wrenches)] * (self.latency_steps + 1))

    def record(self, sample: Sample) -> None:
        """The true sample of a physics step (every step when :attr:`every_step`, the
        control steps' through :meth:`read`)."""
        if not self.every_step:
            return
        self._ft_line.append(sample.wrenches)
        delayed = self._ft_line.popleft()
        if self._filter_gain is None:
            self._ft_output = delayed
        else:
            gain = self._filter_gain
            self._ft_output = {
                foot: previous + gain * (delayed[foot] - previous)
                for foot, previous in self._ft_output.items()
            }
        self._line.append(Sample(sample.q, sample.v, self._ft_output))
        self._line.popleft()

    def read(self, sample: Sample) -> Sample:
        """What the controller reads at a control step whose true sample is ``sample``
        (recorded here; do not :meth:`record` it too)."""
        if self.every_step:
            self.record(sample)
            sample = self._line[0]
        if not self.parameters.noise.active:
            return sample
        return Sample(*self._with_noise(sample.q, sample.v), sample.wrenches)

    def _with_noise(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        noise, rng, n = self.parameters.noise, self._rng, self.q_index.size
        q, v = q.copy(), v.copy()
        q[:3] += noise.base_position * rng.standard_normal(3)
        x, y, z, w = q[3:7]
        rotation = pin.Quaternion(w, x, y, z) * pin.Quaternion(
            pin.exp3(noise.base_orientation * rng.standard_normal(3))
        )
        q[3:7] = rotation.normalized().coeffs()
        q[self.q_index] += noise.joint_position * rng.standard_normal(n)
        v[:3] += noise.base_linear_velocity * rng.standard_normal(3)
        v[3:6] += noise.base_angular_velocity * rng.standard_normal(3)
        v[self.v_index] += noise.joint_velocity * rng.standard_normal(n)
        return q, v
