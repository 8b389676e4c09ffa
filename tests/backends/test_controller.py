"""The controller: its tasks' terms, the torques of f*, the violation of K it reports, and
bad wrenches."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.cases import make_case
from benchmarks.steps import foot_cones
from wbc.backends import Controller
from wbc.backends.base import Backend, BackendError, WrenchDecision, WrenchRequest
from wbc.contacts import RectangularContact, contact_set
from wbc.robot import Robot
from wbc.tasks import MomentumReference, MomentumTask, PostureTask, Task, TaskCommand
from wbc.torques import contact_dynamics


class FixedWrenches(Backend):
    """Returns the wrenches it was given, whatever the request, and keeps the request."""

    name = "fixed"

    def __init__(self, wrenches: np.ndarray) -> None:
        self.wrenches = wrenches
        self.request: WrenchRequest | None = None

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        self.request = request
        return WrenchDecision(self.wrenches, "solved")


def random_wrenches(rng: np.random.Generator, count: int) -> np.ndarray:
    """Wrenches around a standing one, many of them outside K (N and N m)."""
    base = np.array([0.0, 0.0, 160.0, 0.0, 0.0, 0.0])
    spread = np.array([60.0, 60.0, 200.0, 10.0, 15.0, 3.0])
    return base + spread * rng.standard_normal((count, 6))


def test_the_torques_realise_the_backends_wrenches_and_the_violation_is_ks(icub: Robot) -> None:
    """Under rigid contacts, the joint torques of a step produce exactly the wrenches the
    backend chose (eq. 23), whatever they are; the reported violation is K's."""
    cones = foot_cones(icub)
    case = make_case(icub.model, "two_feet", cones, n_states=2)
    state = icub.model.snapshot(case.qs[1], case.vs[1])
    rng = np.random.default_rng(1)
    outside = 0
    for wrenches in random_wrenches(rng, 40).reshape(20, 12):
        controller = Controller(icub.model, FixedWrenches(wrenches), cones)
        output = controller.step(state, case.measured, case.reference, case.active, 0.01)
        contacts = contact_set(state, cones, case.active)
        realised = contact_dynamics(state, contacts, icub.model.v_index, output.tau)
        np.testing.assert_allclose(realised.wrenches, wrenches, rtol=1e-8, atol=1e-6)
        worst = min(
            cones[f].worst_margin(wrenches[6 * i : 6 * i + 6]) for i, f in enumerate(contacts.feet)
        )
        assert output.diagnostics.k_violation == pytest.approx(max(0.0, -worst), abs=1e-12)
        outside += worst < 0
        for i, foot in enumerate(contacts.feet):
            np.testing.assert_array_equal(output.wrenches[foot], wrenches[6 * i : 6 * i + 6])
    assert 0 < outside < 20  # both sides of K were exercised


class ConstantTerms(Task):
    """Adds fixed terms to every step (a user's task)."""

    def __init__(self, reference: MomentumReference, rate: np.ndarray, torque: np.ndarray):
        self.part, self.rate, self.torque = reference, rate, torque

    def reference(self, state, references):
        return self.part

    def command(self, context):
        return TaskCommand(momentum_rate=self.rate, nullspace_torque=self.torque)


def test_every_tasks_terms_are_added(icub: Robot) -> None:
    """A task of the list adds its momentum reference, rate and null-space torque: the
    request carries the sums, and the torques change by exactly N_Lambda times the added
    torque (the map is affine in u_0)."""
    cones = foot_cones(icub)
    case = make_case(icub.model, "two_feet", cones, n_states=1)
    state = icub.model.snapshot(case.qs[0], case.vs[0])
    rng = np.random.default_rng(4)
    extra = ConstantTerms(
        MomentumReference(*rng.standard_normal((3, 6))),
        rng.standard_normal(6),
        rng.standard_normal(icub.model.n),
    )
    wrenches = random_wrenches(rng, 2).reshape(12)
    requests, outputs = [], []
    for tasks in ([MomentumTask(), PostureTask()], [MomentumTask(), PostureTask(), extra]):
        backend = FixedWrenches(wrenches)
        controller = Controller(icub.model, backend, cones, tasks)
        outputs.append(controller.step(state, case.measured, case.reference, case.active, 0.01))
        requests.append(backend.request)
    base, added = requests
    for field in MomentumReference._fields:
        np.testing.assert_allclose(
            getattr(added.momentum.reference, field),
            getattr(base.momentum.reference, field) + getattr(extra.part, field),
            rtol=1e-12,
            atol=1e-12,
        )
    # the momentum task's rate follows the whole reference, which the extra task moved: on
    # the linear axes its rate fed forward and its momentum tracked with the task's damping
    rate_change = added.momentum.rate - base.momentum.rate
    kd = MomentumTask().gains.kd_com
    np.testing.assert_allclose(
        rate_change[:3],
        extra.rate[:3] + extra.part.rate[:3] + kd * extra.part.momentum[:3],
        rtol=1e-12,
        atol=1e-9,
    )
    np.testing.assert_allclose(
        added.momentum.error, state.momentum - added.momentum.reference.momentum, atol=1e-12
    )
    torques = added.torques
    expected = torques.nullspace @ extra.torque
    np.testing.assert_allclose(outputs[1].tau - outputs[0].tau, expected, rtol=1e-8, atol=1e-8)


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


class UnparametrizedSole(RectangularContact):
    """A user's contact shape that has no wrench parametrisation yet."""

    def parametrization(self, tangential: str = "paper"):
        raise NotImplementedError(f"{type(self).__name__} has no wrench parametrisation")


def test_the_controller_refuses_contacts_its_backend_cannot_use(icub: Robot) -> None:
    """At construction, with the backend's own words (not at the first step)."""
    from wbc.backends import make_backend

    contacts = {foot: UnparametrizedSole() for foot in icub.model.foot_names}
    with pytest.raises(ValueError, match="UnparametrizedSole has no wrench parametrisation"):
        Controller(icub.model, make_backend("jerk"), contacts)
    Controller(icub.model, make_backend("qp"), contacts)  # the QP needs only K
