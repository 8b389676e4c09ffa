"""The postural task: eq. 23's torque ``u_0`` in the null space of the contact constraints."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wbc.tasks.base import Task, TaskCommand, TaskContext

__all__ = ["PostureGains", "PostureTask"]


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


class PostureTask(Task):
    """The joints toward the references' posture, in the null space of the contacts.

    Args:
        gains: The impedance gains.
    """

    def __init__(self, gains: PostureGains | None = None) -> None:
        self.gains = gains or PostureGains()

    def command(self, context: TaskContext) -> TaskCommand:
        state, references = context.state, context.references
        errors = np.column_stack(
            (state.s - references.posture, state.s_dot - references.posture_velocity)
        )
        projected = context.eq23.nullspace_inertia(errors)
        torque = -(self.gains.kp * projected[:, 0] + self.gains.kd * projected[:, 1])
        return TaskCommand(nullspace_torque=torque)
