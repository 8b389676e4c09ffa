"""Every built-in backend honours the backend contract (wbc.testing); a backend that breaks
it is caught."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.backends import Backend, WrenchDecision, WrenchRequest, make_backend
from wbc.testing import (
    BackendContract,
    check_deterministic,
    check_failure_policy,
    check_in_k_or_reported,
)


class TestQP(BackendContract):
    def make_backend(self) -> Backend:
        return make_backend("qp")


class TestQPUnconstrainedFallback(BackendContract):
    def make_backend(self) -> Backend:
        return make_backend("qp", fallback="unconstrained")


class TestSOCP(BackendContract):
    def make_backend(self) -> Backend:
        return make_backend("socp")


class TestJerk(BackendContract):
    def make_backend(self) -> Backend:
        return make_backend("jerk", kp=[30, 30, 10, 30, 30, 30], touchdown_margin=0.5)


class TestJerkRadial(BackendContract):
    def make_backend(self) -> Backend:
        return make_backend("jerk", tangential="radial", k_e=1.0)


class Unconstrained(Backend):
    """The minimum-norm split, reported as solved whatever K says: breaks the contract."""

    name = "unconstrained"

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        wrenches = np.linalg.pinv(request.contacts.momentum_map) @ request.momentum.wrench
        return WrenchDecision(np.nan_to_num(wrenches), "solved")


class Noisy(Backend):
    """Differs from one instance to the next: breaks determinism."""

    name = "noisy"

    def __init__(self) -> None:
        self.rng = np.random.default_rng()

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        wrenches = np.linalg.pinv(request.contacts.momentum_map) @ request.momentum.wrench
        return WrenchDecision(wrenches + self.rng.normal(0.0, 1e-9, wrenches.size), "noisy")


def test_the_contract_catches_what_it_promises() -> None:
    with pytest.raises(AssertionError, match="violates K by"):
        check_in_k_or_reported(Unconstrained)
    with pytest.raises(AssertionError, match="reported as solved"):
        check_failure_policy(Unconstrained)
    with pytest.raises(AssertionError, match="two fresh backends differ"):
        check_deterministic(Noisy)
