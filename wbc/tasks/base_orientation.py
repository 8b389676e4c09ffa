"""Base orientation as an angular momentum reference."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from wbc.robot.model import base_rotation
from wbc.tasks.base import Task
from wbc.tasks.references import MomentumReference, References

if TYPE_CHECKING:
    from wbc.robot.model import RobotModel, RobotState

__all__ = ["BaseOrientationTask"]


class BaseOrientationTask(Task):
    """Steer the base back to the attitude it had at the first step after a reset.

    ``L_d = -k_R I_c log(R_base R_base,0^T)`` and ``L_dot_d = -k_R I_c omega_base`` (the
    small-error approximation ``d/dt log(R R_0^T) ~ omega_base``, world axes), with ``I_c``
    the locked inertia about the CoM at that first step. Momentum-based control regulates the
    angular momentum, which is not integrable: internal motions can rotate the base with zero
    net angular momentum, and the postural task of eq. 23 cannot act on those directions (they
    lie in the range of ``Lambda^T``). This reference closes that loop for every backend
    alike. The paper has no such task (``gain = 0`` gives none).

    Args:
        robot: The controller's model (for ``I_c``).
        gain: ``k_R``, 1/s, >= 0.

    Raises:
        ValueError: ``gain`` is negative or not finite.
    """

    def __init__(self, robot: RobotModel, gain: float) -> None:
        if not (np.isfinite(gain) and gain >= 0.0):
            raise ValueError(f"base orientation gain must be finite and >= 0, got {gain!r}")
        self.robot, self.gain = robot, float(gain)
        self.reset()

    def reset(self) -> None:
        """Take the attitude and the inertia of the next step as the target."""
        self._target: np.ndarray | None = None
        self._inertia_gain = np.zeros((3, 3))

    def reference(self, state: RobotState, references: References) -> MomentumReference:
        rotation = base_rotation(state.q)
        if self._target is None:
            self._target = rotation
            self._inertia_gain = -self.gain * self.robot.centroidal_inertia(state.q)
        error = pin.log3(rotation @ self._target.T)
        omega_world = rotation @ state.v[3:6]
        zeros = np.zeros(3)
        return MomentumReference(
            momentum=np.concatenate([zeros, self._inertia_gain @ error]),
            rate=np.concatenate([zeros, self._inertia_gain @ omega_world]),
            jerk=np.zeros(6),
        )
