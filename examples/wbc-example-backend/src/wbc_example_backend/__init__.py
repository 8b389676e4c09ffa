"""An example wbc backend: the minimum-norm force distribution, ``f* = A^+ (H_dot* + m g e3)``.

It ignores the contact-stability set K, so it says so: a step whose ``f*`` leaves K reports
the status ``"outside K"`` (wbc's contract, :mod:`wbc.testing`, asks for that), and the
controller's ``k_violation`` gives by how much. A non-finite request keeps the last ``f*``
of the same contacts and reports a fallback.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from wbc.backends import Backend, WrenchDecision, WrenchRequest

__all__ = ["MinimumNormBackend"]


class MinimumNormBackend(Backend):
    """``f* = A^+ b``: the least-norm force variables that give the momentum rate.

    Args:
        rcond: Relative cut-off of the singular values of ``A`` (``numpy.linalg.pinv``).
    """

    name: ClassVar[str] = "minimum_norm"

    def __init__(self, rcond: float = 1e-12) -> None:
        if not rcond > 0.0:
            raise ValueError(f"rcond must be > 0, got {rcond!r}")
        self.rcond = float(rcond)
        self.reset()

    def reset(self) -> None:
        self._last: dict[tuple[str, ...], np.ndarray] = {}

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        contacts = request.contacts
        target = request.momentum.wrench
        if not np.isfinite(target).all():
            last = self._last.get(contacts.feet, contacts.nominal(float(request.gravity_wrench[2])))
            return WrenchDecision(last.copy(), "invalid request", fallback="non-finite target")
        wrenches = np.linalg.pinv(contacts.momentum_map, rcond=self.rcond) @ target
        self._last[contacts.feet] = wrenches
        status = "solved" if contacts.violation(wrenches) == 0.0 else "outside K"
        return WrenchDecision(wrenches, status)
