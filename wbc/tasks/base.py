"""The interface of a task: what it contributes to a control step.

A momentum-based balancing controller has two places where a task can act
(:class:`wbc.backends.Controller`):

1. the desired centroidal momentum ``H_d`` and its derivatives (:meth:`Task.reference`):
   the CoM trajectory gives its linear part, a base-orientation task its angular part;
   every backend tracks their sum;
2. the step's commands (:meth:`Task.command`), once the momentum reference is known: a
   desired momentum rate ``H_dot*`` (the momentum task's feedback, what the QP and SOCP
   realise; the jerk law does not read it), and a torque ``u_0`` in the null space of the
   contact constraints (eq. 23's postural term, in every backend's torques).

A task contributes to either, both or neither; the controller adds the contributions of all
its tasks. A new task is a new subclass in its own module.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from wbc.tasks.references import MomentumReference, References

if TYPE_CHECKING:
    from wbc.robot.model import RobotState
    from wbc.torques import Eq23

__all__ = ["Task", "TaskCommand", "TaskContext"]


class TaskContext(NamedTuple):
    """What a task may read when it computes its command.

    Attributes:
        state: The step's dynamics snapshot.
        references: The step's references.
        momentum: The momentum reference every task contributed to (:meth:`Task.reference`).
        eq23: The step's eq. 23 factorisations (``N_Lambda M_bar_s`` for postural terms).
        dt: Control period, s.
    """

    state: RobotState
    references: References
    momentum: MomentumReference
    eq23: Eq23
    dt: float


class TaskCommand(NamedTuple):
    """A task's contribution to the step's commands (None: nothing).

    Attributes:
        momentum_rate: Desired momentum rate ``H_dot*``, N and N m, shape (6,).
        nullspace_torque: Torque ``u_0`` of eq. 23, joint config order, N m, shape (n,).
    """

    momentum_rate: np.ndarray | None = None
    nullspace_torque: np.ndarray | None = None


class Task:
    """A task of the controller. Override :meth:`reference`, :meth:`command` or both, and
    :meth:`reset` when the task keeps state (an integral, an initial pose)."""

    def reset(self) -> None:
        """Forget all internal state (a new run starts)."""

    def reference(self, state: RobotState, references: References) -> MomentumReference | None:
        """This task's part of the desired centroidal momentum (None: no part)."""
        return None

    def command(self, context: TaskContext) -> TaskCommand | None:
        """This task's part of the step's commands (None: no part)."""
        return None
