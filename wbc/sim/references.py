"""Smooth reference trajectories (minimum-jerk quintics) for CoM and posture."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Sample(NamedTuple):
    """A trajectory sample: value and its first three time derivatives (same shape)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


class MinimumJerk:
    """Quintic transition from a state ``(start, start_velocity, start_acceleration)`` to rest
    at ``goal`` over ``duration`` seconds.

    Before ``t0`` it holds ``start``, after ``t0 + duration`` it holds ``goal``. Starting from
    the current reference's velocity and acceleration keeps position, velocity and
    acceleration continuous when a transition replaces one that has not finished (the jerk
    controller differentiates the momentum reference twice: a velocity step in the CoM
    reference is a momentum-error step for it). With zero start rates this is the classical
    minimum-jerk profile ``10 s^3 - 15 s^4 + 6 s^5``.

    Args:
        start: Initial value, any shape.
        goal: Final value, same shape.
        t0: Start time, s.
        duration: Transition time, s (> 0).
        start_velocity: Initial rate (default zero), same shape.
        start_acceleration: Initial second derivative (default zero), same shape.
    """

    def __init__(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        t0: float,
        duration: float,
        start_velocity: np.ndarray | None = None,
        start_acceleration: np.ndarray | None = None,
    ) -> None:
        if not duration > 0:
            raise ValueError(f"duration must be > 0 s, got {duration}")
        self.start = np.array(start, dtype=float)
        self.goal = np.array(goal, dtype=float)
        self.t0, self.duration = float(t0), float(duration)
        v0 = np.zeros_like(self.start) if start_velocity is None else np.asarray(start_velocity)
        a0 = (
            np.zeros_like(self.start)
            if start_acceleration is None
            else np.asarray(start_acceleration)
        )
        d, T = self.goal - self.start, self.duration
        # rows: the coefficients of tau^0 .. tau^5, flattened values along the columns
        self._coefficients = np.stack(
            [
                self.start,
                v0,
                a0 / 2.0,
                (20.0 * d - 12.0 * v0 * T - 3.0 * a0 * T**2) / (2.0 * T**3),
                (-30.0 * d + 16.0 * v0 * T + 3.0 * a0 * T**2) / (2.0 * T**4),
                (12.0 * d - 6.0 * v0 * T - a0 * T**2) / (2.0 * T**5),
            ]
        ).reshape(6, -1)

    @classmethod
    def hold(cls, value: np.ndarray) -> MinimumJerk:
        """A trajectory that stays at ``value``."""
        return cls(value, value, 0.0, 1.0)

    @classmethod
    def continuing(
        cls, current: Sample, goal: np.ndarray, t0: float, duration: float
    ) -> MinimumJerk:
        """A transition to ``goal`` that starts from the sampled state ``current``."""
        return cls(current.position, goal, t0, duration, current.velocity, current.acceleration)

    def __call__(self, t: float) -> Sample:
        """Sample at time ``t`` (s)."""
        if t >= self.t0 + self.duration:
            zero = np.zeros_like(self.goal)
            return Sample(self.goal.copy(), zero, zero, zero)
        if t < self.t0:
            zero = np.zeros_like(self.start)
            return Sample(self.start.copy(), zero, zero, zero)
        tau = t - self.t0
        t2, t3 = tau * tau, tau * tau * tau
        # d^k/dtau^k of [1, tau, ..., tau^5] for k = 0..3, so that one product gives all four
        powers = np.array(
            [
                [1.0, tau, t2, t3, t2 * t2, t2 * t3],
                [0.0, 1.0, 2.0 * tau, 3.0 * t2, 4.0 * t3, 5.0 * t2 * t2],
                [0.0, 0.0, 2.0, 6.0 * tau, 12.0 * t2, 20.0 * t3],
                [0.0, 0.0, 0.0, 6.0, 24.0 * tau, 60.0 * t2],
            ]
        )
        values = (powers @ self._coefficients).reshape((4, *self.start.shape))
        return Sample(values[0], values[1], values[2], values[3])

    def done(self, t: float) -> bool:
        """Whether the transition is over at ``t``."""
        return t >= self.t0 + self.duration
