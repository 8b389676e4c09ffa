"""Tasks shared by every backend: the momentum task and the postural task.

The momentum task turns a CoM reference into a desired momentum rate ``H_dot*`` (a CoM PD
with acceleration feed-forward for the linear part, an angular-momentum PI for the angular
part, as in the reference implementation's momentum QP). The postural task supplies the gains
and reference of the null-space torque ``tau_0`` of eq. 23 (see :mod:`wbc.torques`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from wbc import _kernels
from wbc.closed_loop import LinearLoop
from wbc.robot.model import GRAVITY, RobotState


class References(NamedTuple):
    """What the robot should do at one instant.

    Attributes:
        com: CoM position, world, m, shape (3,).
        com_velocity: m/s, shape (3,).
        com_acceleration: m/s^2, shape (3,).
        com_jerk: m/s^3, shape (3,) (used by the jerk backend's ``H_ddot_d``).
        posture: Controlled-joint positions, config order, rad, shape (n,).
        posture_velocity: rad/s, shape (n,).
        angular_momentum: Reference angular momentum about the CoM, world axes, kg m^2/s,
            shape (3,); zero in the paper (see the state machines' ``orientation_gain``).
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

    def momentum(self, mass: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(H_d, H_dot_d, H_ddot_d)`` implied by the references.

        The angular reference's second derivative is taken as zero.

        Returns:
            Three arrays of shape (6,), units kg m/s, N, N/s.
        """
        zeros = np.zeros(3)
        return (
            np.concatenate([mass * self.com_velocity, self.angular_momentum]),
            np.concatenate([mass * self.com_acceleration, self.angular_momentum_rate]),
            np.concatenate([mass * self.com_jerk, zeros]),
        )


def _diag3(value: float | tuple[float, float, float]) -> np.ndarray:
    array = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if np.any(array < 0) or not np.all(np.isfinite(array)):
        raise ValueError(f"gains must be finite and >= 0, got {value!r}")
    return array


@dataclass(frozen=True)
class MomentumGains:
    """Gains of the momentum task (diagonal, per axis).

    Defaults are the reference implementation's for iCubGazeboV2_5.

    Attributes:
        kp_com: CoM position gain, 1/s^2, shape (3,).
        kd_com: CoM velocity gain, 1/s, shape (3,).
        kp_angular: Angular momentum gain, 1/s.
        ki_angular: Gain on the integral of the angular momentum, 1/s^2.
    """

    kp_com: np.ndarray = field(default_factory=lambda: np.array([50.0, 50.0, 10.0]))
    kd_com: np.ndarray = field(
        default_factory=lambda: 2.0 * np.sqrt(np.array([50.0, 50.0, 10.0])) / 20.0
    )
    kp_angular: np.ndarray = field(default_factory=lambda: np.ones(3))
    ki_angular: np.ndarray = field(default_factory=lambda: np.full(3, 0.25))

    def __post_init__(self) -> None:
        for name in ("kp_com", "kd_com", "kp_angular", "ki_angular"):
            object.__setattr__(self, name, _diag3(getattr(self, name)))

    def momentum_loop(self) -> LinearLoop:
        """The loop of the momentum error when a backend realises ``H_dot*`` exactly.

        State ``(I, H~)`` per axis: ``H~_dot = -K_d H~ - K_p I + w`` with ``(K_p, K_d)`` =
        ``(kp_com, kd_com)`` on the linear axes (the CoM PD, ``I = m (c - c_d)``) and
        ``(ki_angular, kp_angular)`` on the angular ones (the PI on ``L~``). A QP or SOCP
        backend realises ``H_dot*`` while its constraints leave it feasible (docs/scenarios.md
        compares this with pushes in MuJoCo).
        """
        position = np.concatenate([self.kp_com, self.ki_angular])
        velocity = np.concatenate([self.kd_com, self.kp_angular])
        matrix = np.zeros((6, 2, 2))
        matrix[:, 0, 1] = 1.0
        matrix[:, 1, 0], matrix[:, 1, 1] = -position, -velocity
        return LinearLoop(matrix)


class MomentumCommand(NamedTuple):
    """Output of the momentum task at one step.

    Attributes:
        rate: Desired momentum rate ``H_dot*``, shape (6,), N and N m.
        error: Momentum error ``H - H_d``, shape (6,), kg m/s and kg m^2/s.
        wrench: ``H_dot* + m g e_3``: the total contact wrench (force, moment about the CoM,
            world axes) that gives the rate, the ``b`` of ``A f = b`` (eq. 16), shape (6,).
    """

    rate: np.ndarray
    error: np.ndarray
    wrench: np.ndarray


class MomentumTask:
    """Desired momentum rate from a CoM PD with feed-forward and an angular-momentum PI.

    ``H_dot*_lin = m (x_ddot_d - Kp (x - x_d) - Kd (x_dot - x_dot_d))``,
    ``H_dot*_ang = L_dot_d - Kp_ang L~ - Ki_ang int(L~)``, with ``L~ = L - L_d`` the angular
    momentum about the CoM minus its reference (``L_d = 0`` in the paper).

    Args:
        gains: The task gains.
    """

    def __init__(self, gains: MomentumGains | None = None) -> None:
        self.gains = gains or MomentumGains()
        self._angular_integral = np.zeros(3)

    def reset(self) -> None:
        """Zero the angular-momentum integral."""
        self._angular_integral[:] = 0.0

    @property
    def angular_integral(self) -> np.ndarray:
        """Current integral of the angular momentum, kg m^2, shape (3,) (a copy)."""
        return self._angular_integral.copy()

    def update(self, state: RobotState, reference: References, dt: float) -> MomentumCommand:
        """Compute ``H_dot*`` and advance the integral by ``dt`` seconds.

        The arithmetic (on 3-vectors: numpy's per-call overhead dominated it) runs in the
        compiled ``wbc._kernels.momentum_rate``, which also adds the weight ``m g e_3`` for
        :attr:`MomentumCommand.wrench` (a numpy addition per step less for the backends).
        """
        g = self.gains
        fields = _kernels.momentum_rate(
            state.momentum,
            state.com,
            state.com_velocity,
            reference.com,
            reference.com_velocity,
            reference.com_acceleration,
            reference.angular_momentum,
            reference.angular_momentum_rate,
            g.kp_com,
            g.kd_com,
            g.kp_angular,
            g.ki_angular,
            self._angular_integral,
            state.mass,
            GRAVITY,
            dt,
        )
        # tuple.__new__: the fields in order, no Python-level __new__ (docs/bench.md)
        return tuple.__new__(MomentumCommand, fields)


@dataclass(frozen=True)
class PostureGains:
    """Impedance gains of the postural task ``u_0`` of eq. 23.

    ``u_0 = -Kp N_Lambda M_bar_s (s - s_d) - Kd N_Lambda M_bar_s (s_dot - s_dot_d)``: the gains
    multiply the projected joint-space inertia, so they are in 1/s^2 and 1/s. The diagonal
    gains stand on the left as in the paper: the closed-loop null-space stiffness
    ``M_bar_s^-1 N_Lambda Kp N_Lambda M_bar_s`` is then similar to the positive semi-definite
    ``N_Lambda Kp N_Lambda``; with the gains on the right it is not, and per-joint gains
    can destabilise the posture.

    Attributes:
        kp: Position gain, scalar or per joint (config order).
        kd: Velocity gain, scalar or per joint.
    """

    kp: float | np.ndarray = 10.0
    kd: float | np.ndarray = 2.0 * np.sqrt(10.0)

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            value = np.asarray(getattr(self, name), dtype=float)
            if np.any(value < 0) or not np.all(np.isfinite(value)):
                raise ValueError(f"posture gain {name} must be finite and >= 0, got {value!r}")
