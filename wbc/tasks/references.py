"""What the robot should do at one instant, and the centroidal momentum it implies."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["MomentumReference", "References"]


class References(NamedTuple):
    """What the robot should do at one instant (from a state machine or your own loop).

    Attributes:
        com: CoM position, world, m, shape (3,).
        com_velocity: m/s, shape (3,).
        com_acceleration: m/s^2, shape (3,).
        com_jerk: m/s^3, shape (3,) (used by the jerk backend's ``H_ddot_d``).
        posture: Controlled-joint positions, config order, rad, shape (n,).
        posture_velocity: rad/s, shape (n,).
        angular_momentum: Reference angular momentum about the CoM, world axes, kg m^2/s,
            shape (3,); zero in the paper (a :class:`~wbc.tasks.BaseOrientationTask` adds
            its own on top).
        angular_momentum_rate: Its time derivative, kg m^2/s^2, shape (3,).
    """

    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    com_jerk: np.ndarray
    posture: np.ndarray
    posture_velocity: np.ndarray
    angular_momentum: np.ndarray = np.zeros(3)
    angular_momentum_rate: np.ndarray = np.zeros(3)

    @classmethod
    def hold(cls, com: np.ndarray, posture: np.ndarray) -> References:
        """Stand still at ``com`` with ``posture``."""
        zeros = np.zeros(3)
        return cls(com.copy(), zeros, zeros, zeros, posture.copy(), np.zeros_like(posture))


class MomentumReference(NamedTuple):
    """The desired centroidal momentum ``H_d = (linear, angular about the CoM)``, world axes,
    and its first two time derivatives.

    Attributes:
        momentum: ``H_d``, kg m/s and kg m^2/s, shape (6,).
        rate: ``H_dot_d``, N and N m, shape (6,).
        jerk: ``H_ddot_d``, N/s and N m/s, shape (6,).
    """

    momentum: np.ndarray
    rate: np.ndarray
    jerk: np.ndarray

    @classmethod
    def zero(cls) -> MomentumReference:
        """No momentum, no change."""
        return cls(np.zeros(6), np.zeros(6), np.zeros(6))

    def __add__(self, other: object) -> MomentumReference:  # type: ignore[override]
        """The sum of two references, term by term (tasks add their parts)."""
        if not isinstance(other, MomentumReference):
            return NotImplemented
        return MomentumReference(
            self.momentum + other.momentum, self.rate + other.rate, self.jerk + other.jerk
        )
