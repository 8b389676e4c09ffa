"""What the QP and SOCP backends do when their solver's answer cannot be used.

Solvers fail: the reference implementation's authors note that "during contact switching there
are always few instants where the QP fails", and iterative solvers hand back an ``x`` even when
they fail. The policy is explicit and chosen at construction (``fallback=...``):

* ``"last_valid"`` (default): the last accepted ``f*`` of the same active-contact set (same
  feet, same sets K); the unconstrained solution when there is none yet.
* ``"unconstrained"``: the minimiser of the same least-squares problem without the cone
  constraints (what the reference implementation does); it may lie outside K.

When the request itself holds NaN or inf (no problem can be built, so there is no
unconstrained solution) and there is no last valid ``f*`` to keep, the weight ``m g`` is shared
equally between the contacts at their centres (:meth:`wbc.contacts.ContactSet.nominal`:
inside K whenever ``m g / nc >= fz_min``, as on iCub), so that no NaN ever reaches the robot.

Every fallback is counted (:attr:`FailurePolicy.count`), returned with a non-empty reason (it
becomes :attr:`wbc.backends.base.WrenchDecision.fallback`) and logged on the
``"wbc.backends"`` logger: the first one since the last reset at WARNING, each one at DEBUG.
"""

from __future__ import annotations

import logging
from collections.abc import Hashable
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from wbc.contacts import ContactSet

__all__ = ["FALLBACK_POLICIES", "FailurePolicy"]

#: Names accepted by ``fallback=``.
FALLBACK_POLICIES: tuple[str, ...] = ("last_valid", "unconstrained")

logger = logging.getLogger("wbc.backends")


class FailurePolicy:
    """Remembers the last valid wrenches per contact set and replaces rejected answers.

    Args:
        policy: One of :data:`FALLBACK_POLICIES`.

    Raises:
        ValueError: Unknown policy name (the message lists the allowed ones).
    """

    def __init__(self, policy: str = "last_valid") -> None:
        if policy not in FALLBACK_POLICIES:
            raise ValueError(
                f"unknown fallback {policy!r}; allowed values: {', '.join(FALLBACK_POLICIES)}"
            )
        self.policy = policy
        self.count = 0
        self._last_valid: dict[Hashable, np.ndarray] = {}

    def reset(self) -> None:
        """Forget every valid wrench and zero the count (a new run starts)."""
        self.count = 0
        self._last_valid.clear()

    def remember(self, key: Hashable, wrenches: np.ndarray) -> None:
        """Record the accepted ``wrenches`` (n_f,) of contact set ``key``."""
        self._last_valid[key] = wrenches.copy()

    def last_valid(self, key: Hashable) -> np.ndarray | None:
        """The last accepted wrenches of contact set ``key`` (None if none), shape (n_f,)."""
        return self._last_valid.get(key)

    def recover(
        self,
        key: Hashable,
        unconstrained: np.ndarray | None,
        contacts: ContactSet,
        weight: float,
        why: str,
    ) -> tuple[np.ndarray, str]:
        """Wrenches to use instead of a rejected answer, and the reason to report.

        Args:
            key: The active contact set.
            unconstrained: The unconstrained solution ``f_u`` (n_f,), None when the request
                was not finite (no problem could be built).
            contacts: The active contacts.
            weight: ``m g``, N (for the last-resort equal share).
            why: Why the solver's answer was rejected.

        Returns:
            ``(wrenches, reason)``: finite force variables of shape (n_f,) and a non-empty
            reason.
        """
        self.count += 1
        last = self._last_valid.get(key) if self.policy == "last_valid" else None
        if last is not None:
            wrenches, used = last.copy(), "kept the last valid wrenches"
        elif unconstrained is not None:
            wrenches, used = unconstrained.copy(), "used the unconstrained solution"
            if self.policy == "last_valid":
                used += " (no valid wrenches yet for this contact set)"
        else:
            wrenches = contacts.nominal(weight if np.isfinite(weight) else 0.0)
            used = "shared the weight equally between the feet"
        reason = f"{why}; {used}"
        if self.count == 1:
            logger.warning("wrench solver failed (%s); later failures are logged at DEBUG", reason)
        logger.debug("wrench solver failure #%d: %s", self.count, reason)
        return wrenches, reason
