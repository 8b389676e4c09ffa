"""What happened in a run: one label, when, and why.

The labels, from the most to the least severe:

* ``error``: the run could not go on (a backend's bug, MuJoCo's full contact buffer);
* ``diverged``: the numerics failed: a non-finite state, one of MuJoCo's instability
  warnings, a joint faster than :data:`MAX_JOINT_SPEED`, or chatter (a velocity the control
  rate cannot resolve, :mod:`wbc.sim.chatter`): what the run shows is not the controller's;
* ``collapsed``: the base tilted more than :data:`COLLAPSE_BASE_TILT`;
* ``fell``: the CoM dropped below :data:`FALL_COM_HEIGHT_RATIO` of its initial height;
* ``degraded``: the run ended standing, but not well (:func:`degradation`): the posture far
  from its reference for long, the CoM far from its reference for long, most steps solved by
  a fallback, or the torques saturated on many steps;
* ``completed``: none of the above.

The thresholds are physical bounds, not tuned to any scenario; docs/scenarios.md, "Outcomes".
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pandas as pd

__all__ = [
    "COLLAPSE_BASE_TILT",
    "FAILED",
    "FALL_COM_HEIGHT_RATIO",
    "MAX_JOINT_SPEED",
    "OUTCOMES",
    "Outcome",
    "degradation",
    "saturated_steps",
]

#: Every label, from the most to the least severe.
OUTCOMES = ("error", "diverged", "collapsed", "fell", "degraded", "completed")

#: The labels of a run that did not stand to the end.
FAILED = frozenset({"error", "diverged", "collapsed", "fell"})

FALL_COM_HEIGHT_RATIO = 0.7
"""A run has fallen when the CoM drops below this fraction of its initial height."""
COLLAPSE_BASE_TILT = 0.8
"""A run has collapsed when the base tilts more than this from the vertical, rad."""
MAX_JOINT_SPEED = 100.0
"""A joint faster than this is a diverged simulation, rad/s (iCub's joints move at a few
rad/s; a falling robot's limbs at a few tens)."""

DEGRADED_POSTURE_ERROR = 1.0
"""Norm of the joint errors above which a step counts as far from its posture, rad."""
DEGRADED_COM_ERROR = 0.1
"""Horizontal CoM error above which a step counts as far from its reference, m."""
DEGRADED_TIME = 1.0
"""Time far from a reference (added up over the run) that makes a run degraded, s."""
DEGRADED_SHARE = 0.5
"""Share of the control steps solved by a fallback, or with a saturated torque, that makes a
run degraded."""


class Outcome(NamedTuple):
    """A run's label (one of :data:`OUTCOMES`), when it happened and why.

    Attributes:
        label: The label.
        time: When, s (None for ``completed``).
        reason: Why, in words ("" for ``completed``).
    """

    label: str
    time: float | None = None
    reason: str = ""

    @property
    def failed(self) -> bool:
        """Whether the run did not stand to the end."""
        return self.label in FAILED


def saturated_steps(log: pd.DataFrame) -> np.ndarray:
    """Whether the torque limit clipped a joint at each step (the log's ``torque_saturated``:
    a delayed, lagging or noisy motor applies other torques than commanded without being
    saturated)."""
    return log["torque_saturated"].to_numpy(dtype=bool)


def degradation(log: pd.DataFrame, dt: float) -> Outcome | None:
    """Why a run that ended standing is ``degraded`` (the first reason found), or None.

    Args:
        log: The run's per-step log.
        dt: Control period, s.
    """
    if not len(log):
        return None
    time = log["time"].to_numpy()
    checks = [
        (
            log["posture_error_norm"].to_numpy() > DEGRADED_POSTURE_ERROR,
            f"joint errors above {DEGRADED_POSTURE_ERROR:g} rad (norm)",
        ),
        (
            np.hypot(log["com_x"] - log["com_ref_x"], log["com_y"] - log["com_ref_y"]).to_numpy()
            > DEGRADED_COM_ERROR,
            f"CoM more than {DEGRADED_COM_ERROR:g} m from its reference",
        ),
    ]
    for far, what in checks:
        if far.sum() * dt > DEGRADED_TIME:
            first = time[np.flatnonzero(far)[0]]
            return Outcome("degraded", float(first), f"{what} for {far.sum() * dt:.1f} s")
    for steps, what in (
        (log["fallback"].to_numpy(dtype=bool), "solved by a fallback"),
        (saturated_steps(log), "with a saturated torque"),
    ):
        if steps.mean() > DEGRADED_SHARE:
            first = time[np.flatnonzero(steps)[0]]
            return Outcome("degraded", float(first), f"{steps.mean():.0%} of the steps {what}")
    return None
