"""The controller's tail: the torques of f*, the violation of K it reports, and bad wrenches."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wbc import _kernels
from wbc.backends import Controller
from wbc.backends.base import Backend, BackendError, WrenchDecision, WrenchRequest
from wbc.bench.cases import make_case
from wbc.bench.steps import foot_cones
from wbc.contacts import RectangularContact, stack_margin_constants
from wbc.robot import Robot
from wbc.torques import contact_set, torque_map


class FixedWrenches(Backend):
    """Returns the wrenches it was given, whatever the request."""

    name = "fixed"

    def __init__(self, wrenches: np.ndarray) -> None:
        self.wrenches = wrenches

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        return WrenchDecision(self.wrenches, "solved", 0, 0.0, 0.0)


def random_wrenches(rng: np.random.Generator, count: int) -> np.ndarray:
    """Wrenches around a standing one, many of them outside K (N and N m)."""
    base = np.array([0.0, 0.0, 160.0, 0.0, 0.0, 0.0])
    spread = np.array([60.0, 60.0, 200.0, 10.0, 15.0, 3.0])
    return base + spread * rng.standard_normal((count, 6))


def test_kernel_violation_is_the_worst_margin_of_every_contact() -> None:
    rng = np.random.default_rng(0)
    cones = (RectangularContact(), RectangularContact(mu=0.1, x=(-0.05, 0.2), fz_min=0.0))
    constants = stack_margin_constants(cones)
    gain, offset = rng.standard_normal((5, 12)), rng.standard_normal(5)
    outside = 0
    for pair in random_wrenches(rng, 400).reshape(200, 12):
        violation, tau = _kernels.torques_and_violation(gain, offset, pair, constants)
        expected = max(
            max(0.0, -cone.worst_margin(pair[6 * i : 6 * i + 6])) for i, cone in enumerate(cones)
        )
        assert violation == pytest.approx(expected, rel=1e-13, abs=1e-12)
        np.testing.assert_allclose(tau, gain @ pair + offset, rtol=1e-13, atol=1e-12)
        outside += expected > 0.0
    assert 20 < outside < 200  # both sides of K were exercised


def test_kernel_returns_nan_and_no_torques_for_a_non_finite_wrench() -> None:
    constants = stack_margin_constants([RectangularContact()])
    for bad in (math.nan, math.inf, -math.inf):
        wrench = np.array([0.0, 0.0, 100.0, 0.0, bad, 0.0])
        violation, tau = _kernels.torques_and_violation(
            np.ones((3, 6)), np.zeros(3), wrench, constants
        )
        assert math.isnan(violation) and tau is None
    huge = np.array([0.0, 0.0, 1e308, 0.0, 0.0, 1e308])  # finite, but its sum overflows
    violation, tau = _kernels.torques_and_violation(np.zeros((3, 6)), np.zeros(3), huge, constants)
    assert not math.isnan(violation) and tau.shape == (3,)


def test_kernel_names_a_buffer_of_the_wrong_size_and_refuses_misshapen_wrenches() -> None:
    constants = stack_margin_constants([RectangularContact()])
    gain, offset = np.ones((3, 6)), np.zeros(3)
    with pytest.raises(ValueError, match="gain has 12 elements, expected 18"):
        _kernels.torques_and_violation(np.ones((2, 6)), offset, np.ones(6), constants)
    with pytest.raises(ValueError, match=r"constants must have shape \(nc, 7\)"):
        _kernels.torques_and_violation(gain, offset, np.ones(6), np.zeros(8))
    for wrenches in (np.ones(12), np.ones((1, 6)), [1.0] * 5):  # a backend's, not (6,)
        violation, tau = _kernels.torques_and_violation(gain, offset, wrenches, constants)
        assert math.isnan(violation) and tau is None
    violation, tau = _kernels.torques_and_violation(gain, offset, [0, 0, 10, 0, 0, 0], constants)
    np.testing.assert_array_equal(tau, np.full(3, 10.0))  # a sequence is converted


def test_step_reports_the_violation_and_the_torques_of_the_backends_wrenches(
    icub: Robot,
) -> None:
    cones = foot_cones(icub)
    case = make_case(icub.model, "two_feet", cones, n_states=2)
    state = icub.model.snapshot(case.qs[1], case.vs[1])
    rng = np.random.default_rng(1)
    for wrenches in random_wrenches(rng, 40).reshape(20, 12):
        controller = Controller(icub.model, FixedWrenches(wrenches), cones)
        output = controller.step(state, case.measured, case.reference, case.active, 0.01)
        contacts = contact_set(state, case.active)
        expected_tau = torque_map(
            state, contacts, icub.model.v_index, controller.posture_gains, case.reference
        ).torques(wrenches)
        np.testing.assert_allclose(output.tau, expected_tau, rtol=1e-12, atol=1e-9)
        worst = min(
            cones[f].worst_margin(wrenches[6 * i : 6 * i + 6]) for i, f in enumerate(contacts.feet)
        )
        assert output.diagnostics.k_violation == pytest.approx(max(0.0, -worst), abs=1e-12)
        for i, foot in enumerate(contacts.feet):
            np.testing.assert_array_equal(output.wrenches[foot], wrenches[6 * i : 6 * i + 6])


@pytest.mark.parametrize(
    "wrenches",
    [np.full(12, np.nan), np.r_[np.zeros(11), np.inf], np.zeros(6), np.zeros((2, 6))],
    ids=["nan", "inf", "one-foot-size", "2-d"],
)
def test_step_refuses_non_finite_or_misshapen_wrenches(icub: Robot, wrenches: np.ndarray) -> None:
    cones = foot_cones(icub)
    case = make_case(icub.model, "two_feet", cones, n_states=2)
    state = icub.model.snapshot(case.qs[0], case.vs[0])
    controller = Controller(icub.model, FixedWrenches(wrenches), cones)
    with pytest.raises(BackendError, match="backend 'fixed' returned wrenches"):
        controller.step(state, case.measured, case.reference, case.active, 0.01)


def test_controller_contacts_cannot_change_under_its_cache(icub: Robot) -> None:
    controller = Controller(icub.model, FixedWrenches(np.zeros(12)), foot_cones(icub))
    with pytest.raises(TypeError):
        controller.contacts["left"] = RectangularContact(mu=0.1)  # type: ignore[index]
