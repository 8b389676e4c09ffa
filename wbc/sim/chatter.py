"""Chatter: joint motion faster than the control rate resolves, reported, never silent.

A simulation can settle into a numerical oscillation at its own step (a joint's velocity
alternating sign every physics step) that a controller sampling every control period never
sees as motion: the joint does not move on average, yet its sampled velocity is large, and
every quantity sampled at the control steps (contact forces, torques) aliases it.
:class:`ChatterMonitor` compares, at each control step, every joint's sampled velocity with
its mean velocity over the control period just past, ``(s_k - s_{k-1}) / period``. For motion
the control rate resolves the two differ by about half the joint's acceleration times the
period (0.5 rad/s at 100 rad/s^2 and 10 ms); a joint whose difference stays above
:data:`MISMATCH` for :data:`SUSTAIN` consecutive control steps (an acceleration that large
could not last that long) is chattering. It also says when a run does not start at rest.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["MISMATCH", "REST_SPEED", "SUSTAIN", "ChatterMonitor"]

MISMATCH = 2.0
"""Sampled minus mean joint velocity above which a control step counts, rad/s."""
SUSTAIN = 10
"""Consecutive control steps above :data:`MISMATCH` that make a chatter."""
REST_SPEED = 0.5
"""Largest joint speed at the first control step of a run that counts as at rest, rad/s."""


class ChatterMonitor:
    """Watches the controlled joints of one run for chatter (see the module docstring).

    Args:
        joints: Joint names, config order.
        period: Control period, s.
    """

    def __init__(self, joints: Sequence[str], period: float) -> None:
        self.joints = tuple(joints)
        self.period = period
        self._previous: np.ndarray | None = None
        self._run = np.zeros(len(self.joints), dtype=int)
        self._start_speed: tuple[float, str] | None = None
        self.chatter_steps = 0
        self._first: tuple[float, str, float] | None = None
        self._largest = 0.0

    def update(self, t: float, s: np.ndarray, s_dot: np.ndarray) -> None:
        """The plant's joint positions (rad) and velocities (rad/s) at the control step ``t``."""
        if self._previous is None:
            fastest = int(np.argmax(np.abs(s_dot)))
            self._start_speed = (float(abs(s_dot[fastest])), self.joints[fastest])
        else:
            mismatch = np.abs(s_dot - (s - self._previous) / self.period)
            over = mismatch > MISMATCH
            self._run = np.where(over, self._run + 1, 0)
            chattering = self._run >= SUSTAIN
            if chattering.any():
                self.chatter_steps += 1
                self._largest = max(self._largest, float(mismatch[chattering].max()))
                if self._first is None:
                    joint = int(np.argmax(np.where(chattering, mismatch, -1.0)))
                    onset = t - (SUSTAIN - 1) * self.period
                    self._first = (onset, self.joints[joint], float(mismatch[joint]))
        self._previous = np.array(s, dtype=float)

    def events(self) -> list[str]:
        """The run's chatter events (empty when none)."""
        events = []
        if self._start_speed is not None and self._start_speed[0] > REST_SPEED:
            speed, joint = self._start_speed
            events.append(f"not at rest at the start: {joint} at {speed:.1f} rad/s after settling")
        if self._first is not None:
            onset, joint, mismatch = self._first
            events.append(
                f"chatter from {onset:.3f} s ({joint}: its velocity {mismatch:.1f} rad/s off "
                f"its mean over the control period; {self.chatter_steps} control step"
                f"{'s' if self.chatter_steps > 1 else ''}, up to "
                f"{self._largest:.1f} rad/s)"
            )
        return events
