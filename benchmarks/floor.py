"""The cost every backend pays: the shared path of a control step, with no wrench choice.

:class:`SharedPathFloor` is a bench instrument, not a controller: it "chooses" the measured
wrenches (inside K in every bench case), so that a step with it costs exactly what all
backends share (the snapshot, the contact set, the momentum task, the eq. 23 map, the request,
the torques and the check of ``f*`` against K, the diagnostics) and nothing else. No backend
of this architecture can take less time per step than this floor; ``make bench`` reports it
as the ``floor`` row, next to the backends, and in the ratio targets.
"""

from __future__ import annotations

from typing import ClassVar

from wbc.backends.base import Backend, WrenchDecision, WrenchRequest

__all__ = ["FLOOR", "SharedPathFloor"]

#: The bench's name of the floor (it is not in the backend registry).
FLOOR = "floor"


class SharedPathFloor(Backend):
    """Returns the measured wrenches of the active contacts: no problem, no solver."""

    name: ClassVar[str] = FLOOR

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        return WrenchDecision(request.measured.copy(), "measured wrenches (floor)", 0, 0.0, 0.0)
