"""Tasks of the controllers: objects in a list, each contributing its terms to a step.

* :class:`MomentumTask`: the CoM references as a momentum reference and the rate that tracks
  it (CoM PD, angular-momentum PI);
* :class:`PostureTask`: eq. 23's postural torque in the null space of the contacts;
* :class:`BaseOrientationTask`: the base attitude as an angular momentum reference.

:class:`Task` is the interface (:mod:`wbc.tasks.base`); docs/backends.md, "Adding a task".
"""

from wbc.tasks.base import Task, TaskCommand, TaskContext
from wbc.tasks.base_orientation import BaseOrientationTask
from wbc.tasks.momentum import MomentumGains, MomentumTask
from wbc.tasks.posture import PostureGains, PostureTask
from wbc.tasks.references import MomentumReference, References

__all__ = [
    "BaseOrientationTask",
    "MomentumGains",
    "MomentumReference",
    "MomentumTask",
    "PostureGains",
    "PostureTask",
    "References",
    "Task",
    "TaskCommand",
    "TaskContext",
]
