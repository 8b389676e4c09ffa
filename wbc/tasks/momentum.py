"""The momentum task: the CoM trajectory as a momentum reference, tracked by a CoM PD with
feed-forward and an angular-momentum PI (the reference implementation's momentum QP)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from wbc.closed_loop import LinearLoop
from wbc.tasks.base import Task, TaskCommand, TaskContext
from wbc.tasks.references import MomentumReference, References

if TYPE_CHECKING:
    from wbc.robot.model import RobotState

__all__ = ["MomentumGains", "MomentumTask"]

_THREE_VECTORS = (
    "com",
    "com_velocity",
    "com_acceleration",
    "com_jerk",
    "angular_momentum",
    "angular_momentum_rate",
)


def _diag3(value: float | tuple[float, float, float] | np.ndarray) -> np.ndarray:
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


class MomentumTask(Task):
    """The CoM references as a momentum reference, and the rate ``H_dot*`` that tracks it.

    Reference: ``H_d = (m x_dot_d, L_d)``, ``H_dot_d = (m x_ddot_d, L_dot_d)``,
    ``H_ddot_d = (m x_dddot_d, 0)`` (the angular reference's second derivative is taken as
    zero), with ``L_d`` the references' angular momentum.

    Command, with ``H~ = H - H_d`` the momentum about the CoM minus the step's whole momentum
    reference (every task's :meth:`~wbc.tasks.Task.reference` summed, so ``H_d``, ``H_dot_d``
    below are the sums) and ``L~`` its angular part::

        H_dot*_lin = H_dot_d,lin - Kp m (x - x_d) - Kd H~_lin      (H_lin = m x_dot)
        H_dot*_ang = H_dot_d,ang - Kp_ang L~ - Ki_ang int(L~)

    With this task's reference alone, ``H_dot*_lin = m (x_ddot_d - Kp (x - x_d) - Kd (x_dot -
    x_dot_d))``, the CoM PD with feed-forward, and it is evaluated so: the other tasks' parts
    are added to it.

    The integral advances by ``L~ dt`` before it is used (forward Euler).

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
        """Current integral of the angular momentum error, kg m^2, shape (3,) (a copy)."""
        return self._angular_integral.copy()

    def reference(self, state: RobotState, references: References) -> MomentumReference:
        """Raises:
        ValueError: A CoM or angular-momentum reference is not of shape (3,)."""
        for name in _THREE_VECTORS:
            shape = np.shape(getattr(references, name))
            if shape != (3,):
                raise ValueError(f"references.{name} has shape {shape}, expected (3,)")
        mass = state.mass
        return MomentumReference(
            momentum=np.concatenate([mass * references.com_velocity, references.angular_momentum]),
            rate=np.concatenate(
                [mass * references.com_acceleration, references.angular_momentum_rate]
            ),
            jerk=np.concatenate([mass * references.com_jerk, np.zeros(3)]),
        )

    def command(self, context: TaskContext) -> TaskCommand:
        state, references, reference = context.state, context.references, context.momentum
        g = self.gains
        angular_error = state.momentum[3:] - reference.momentum[3:]
        self._angular_integral += angular_error * context.dt
        mass = state.mass
        linear = mass * (
            references.com_acceleration
            - g.kp_com * (state.com - references.com)
            - g.kd_com * (state.com_velocity - references.com_velocity)
        )
        # the other tasks' parts of the linear reference: their rate fed forward, their
        # momentum tracked with the same damping (zero when this task's reference is alone)
        linear += (reference.rate[:3] - mass * references.com_acceleration) + g.kd_com * (
            reference.momentum[:3] - mass * references.com_velocity
        )
        angular = (
            reference.rate[3:]
            - g.kp_angular * angular_error
            - g.ki_angular * self._angular_integral
        )
        return TaskCommand(momentum_rate=np.concatenate([linear, angular]))
