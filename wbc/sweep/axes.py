"""Axes: the values a sweep gives its scenario keys, and the derived push axes.

Grid axes (``values`` or ``range``) multiply: the sweep runs every combination. A random
axis adds no grid dimension: its key gets a value drawn from each repeat's seed
(:mod:`wbc.sweep.seeds`). The push axes derive one disturbance per run: a horizontal force
of ``magnitude`` N in the direction ``direction`` deg (0 forward, +x; 90 to the left, +y;
world axes), on ``push.link``, starting ``delay`` s after a phase event of the scenario:

* ``two_feet``: the start of the run (both feet in contact);
* ``one_foot``, ``lift_off``: the first time the active contacts drop to one foot;
* ``touch_down``: the first time they return to two feet.

``two_feet`` and ``one_foot`` also require the push to start inside that phase.
The event times of a ``balancing`` scenario come from its settings (two feet the whole run,
no switch). Those of a ``contact_switching`` scenario depend on the closed loop (the shift
ends when the CoM has arrived), so they are read from a nominal run: the base scenario with
the spec's fixed overrides, its own file's duration, no push, run once with the spec's
``push.phase_backend`` (default: the first backend). Every backend and variant is then pushed
at the same time, so that the pushes are paired; a variant's own switch may come a few
control steps earlier or later than the nominal one.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from typing import Any, NamedTuple

import numpy as np

from wbc.sweep.spec import AxisSpec, PushSpec, SweepSpec, SweepSpecError

__all__ = ["PhaseTimes", "grid_points", "push_disturbance", "push_start"]


class PhaseTimes(NamedTuple):
    """When a scenario's support changes, s.

    Attributes:
        lift_off: First switch from two feet to one (None: never).
        touch_down: First switch back to two feet after ``lift_off`` (None: never).
        end: Simulated duration of the run they were read from.
        source: How they were found: ``"settings"``, the nominal run's id, or
            ``"provisional"`` (not known yet: the phase windows are not checked).
    """

    lift_off: float | None
    touch_down: float | None
    end: float
    source: str

    @classmethod
    def from_log(
        cls, times: np.ndarray, feet_active: np.ndarray, end: float, source: str
    ) -> PhaseTimes:
        """The switches of a run's log: ``times``, s, and the number of active feet at each
        control step, shape (steps,) each."""
        lift_off = touch_down = None
        for k in range(1, len(times)):
            if feet_active[k - 1] >= 2 and feet_active[k] == 1 and lift_off is None:
                lift_off = float(times[k])
            elif feet_active[k - 1] == 1 and feet_active[k] >= 2 and lift_off is not None:
                touch_down = float(times[k])
                break
        return cls(lift_off, touch_down, end, source)


def grid_points(axes: tuple[AxisSpec, ...]) -> Iterator[dict[str, Any]]:
    """Every combination of the grid axes, as ``{key: value}`` (the last axis varies fastest)."""
    for point in itertools.product(*(axis.values for axis in axes)):
        yield {
            key: value
            for axis, values in zip(axes, point, strict=True)
            for key, value in zip(axis.keys, values, strict=True)
        }


def push_start(times: PhaseTimes, phase: str, delay: float, spec: SweepSpec) -> float:
    """Start time of a push ``delay`` s after ``phase``'s event (see the module docstring), s.

    Raises:
        SweepSpecError: The scenario has no such event, or the push would start before the
            run or outside its phase.
    """
    where = f"{spec.source}: key 'push.delay_s'"
    if times.source == "provisional" and phase != "two_feet":  # checked on the nominal times
        return round(max(delay, 0.0), 9)
    if phase == "two_feet":
        start, end = 0.0, times.lift_off if times.lift_off is not None else times.end
    else:
        event = times.touch_down if phase == "touch_down" else times.lift_off
        if event is None:
            raise SweepSpecError(
                f"{spec.source}: key 'push.phase': no {phase.replace('_', ' ')} in the "
                f"scenario's {'nominal run' if times.source != 'settings' else 'state machine'}"
            )
        start = event
        end = (times.touch_down or times.end) if phase == "one_foot" else times.end
    at = round(start + delay, 9)
    if at < 0.0:
        raise SweepSpecError(f"{where}: a push {delay} s after {phase} starts before the run")
    if (
        phase in ("two_feet", "one_foot")
        and times.source != "provisional"
        and not start <= at < end
    ):
        raise SweepSpecError(
            f"{where}: a push {delay} s into {phase} starts at {at} s, outside that phase "
            f"({start} to {end} s)"
        )
    return at


def push_disturbance(
    push: PushSpec, direction_deg: float, magnitude: float, start: float
) -> dict[str, Any]:
    """The push as a scenario disturbance (a mapping of the ``disturbances`` list)."""
    angle = math.radians(direction_deg)
    force = [round(magnitude * math.cos(angle), 9), round(magnitude * math.sin(angle), 9), 0.0]
    return {
        "link": push.link,
        "force": force,
        "start": start,
        "duration": push.duration,
        "profile": push.profile,
    }
