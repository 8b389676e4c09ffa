"""The contract every backend must honour, as checks any test suite can run.

A backend (built in or a plug-in, docs/backends.md) is driven through a real
:class:`~wbc.backends.Controller` on the iCub, along a fixed sequence of requests: two feet,
the left foot alone, two feet again, each state with seeded random joint velocities and a
CoM reference that moves (some targets lie outside K), the measured wrenches being the
previous step's ``f*``. The checks:

* :func:`check_finite`: every ``f*`` is finite, one value per force variable;
* :func:`check_in_k_or_reported`: every ``f*`` is in K, or the step says it is not (a status
  other than ``"solved"``, or a fallback);
* :func:`check_failure_policy`: a request with non-finite data (references) gives finite
  wrenches with a fallback reason, or a ``ValueError`` naming the problem: never NaN;
* :func:`check_deterministic`: two fresh backends give the same ``f*``, bit for bit;
* :func:`check_reset`: after :meth:`~wbc.backends.Backend.reset` a backend repeats itself.

:func:`check_backend` runs them all; with pytest, subclass :class:`BackendContract`::

    from wbc.testing import BackendContract

    class TestMyBackend(BackendContract):
        def make_backend(self):
            return MyBackend(option=1.0)
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterator
from typing import NamedTuple

import numpy as np

from wbc.backends import Backend, Controller, ControlOutput
from wbc.contacts import RectangularContact, contact_set
from wbc.robot import Robot, load_robot
from wbc.robot.model import GRAVITY, RobotState, standing_configuration
from wbc.tasks import References

__all__ = [
    "BackendContract",
    "ContractStep",
    "check_backend",
    "check_deterministic",
    "check_failure_policy",
    "check_finite",
    "check_in_k_or_reported",
    "check_reset",
    "contract_steps",
]

BackendFactory = Callable[[], Backend]

#: Accepted violation of K per N of force by a step that reports success.
K_TOLERANCE = 1e-6


class ContractStep(NamedTuple):
    """One request of the contract's sequence.

    Attributes:
        state: Dynamics snapshot.
        references: References of the step.
        active: Feet in contact.
    """

    state: RobotState
    references: References
    active: tuple[str, ...]


@functools.cache
def _robot() -> Robot:
    return load_robot("iCubGazeboV2_5")


def _contacts(robot: Robot) -> dict[str, RectangularContact]:
    return {
        name: RectangularContact(x=foot.x, y=foot.y) for name, foot in robot.config.feet.items()
    }


def contract_steps(robot: Robot | None = None, seed: int = 0) -> list[ContractStep]:
    """The contract's fixed sequence of 15 requests (see the module docstring)."""
    robot = robot or _robot()
    model = robot.model
    rng = np.random.default_rng(seed)
    q = standing_configuration(model)
    feet = model.foot_names
    phases = [tuple(feet)] * 5 + [feet[:1]] * 5 + [tuple(feet)] * 5
    steps = []
    for k, active in enumerate(phases):
        v = np.zeros(model.nv)
        v[6:] = 0.05 * rng.standard_normal(model.nv - 6)
        state = model.snapshot(q, v)
        shift = np.array([0.02 * math.sin(k), 0.03 * math.cos(k), 0.0])
        references = References.hold(state.com + shift, state.s)
        references = references._replace(com_acceleration=rng.normal(0.0, 2.0, 3))
        steps.append(ContractStep(state, references, active))
    return steps


def _run(
    backend: Backend, robot: Robot | None = None
) -> Iterator[tuple[ContractStep, ControlOutput]]:
    """Drive ``backend`` along :func:`contract_steps`, the measured wrenches being the
    previous ``f*`` (the static split of the weight at the first step)."""
    robot = robot or _robot()
    contacts = _contacts(robot)
    controller = Controller(robot.model, backend, contacts)
    steps = contract_steps(robot)
    first = steps[0]
    stack = contact_set(first.state, contacts, first.active)
    weight = np.array([0.0, 0.0, robot.model.mass * GRAVITY, 0.0, 0.0, 0.0])
    measured = stack.split(np.linalg.pinv(stack.momentum_map) @ weight)
    for k, step in enumerate(steps):
        wrenches = {foot: measured.get(foot, np.zeros(6)) for foot in robot.model.foot_names}
        output = controller.step(step.state, wrenches, step.references, step.active, 0.01, k * 0.01)
        measured = output.wrenches
        yield step, output


def check_finite(make_backend: BackendFactory) -> None:
    """Every ``f*`` is finite, with one value per force variable of the active contacts.

    Raises:
        AssertionError: A step returned something else (the controller's
            :class:`~wbc.backends.BackendError` says what).
    """
    from wbc.backends import BackendError

    try:
        for step, output in _run(make_backend()):
            missing = set(step.active) - set(output.wrenches)
            assert not missing, f"no wrench for the active feet {sorted(missing)}"
    except BackendError as exc:
        raise AssertionError(str(exc)) from exc


def check_in_k_or_reported(make_backend: BackendFactory) -> None:
    """Every ``f*`` is in K (to :data:`K_TOLERANCE` per N), or the step reports that it is
    not: a status other than ``"solved"``, or a fallback.

    Raises:
        AssertionError: A step outside K reported success.
    """
    for k, (_, output) in enumerate(_run(make_backend())):
        diagnostics = output.diagnostics
        largest = max(float(np.abs(w).max()) for w in output.wrenches.values())
        if diagnostics.k_violation > K_TOLERANCE * max(1.0, largest):
            assert diagnostics.fallback or diagnostics.status != "solved", (
                f"step {k}: f* violates K by {diagnostics.k_violation:.3g} and the step "
                f"reports status {diagnostics.status!r} without a fallback"
            )


def check_failure_policy(make_backend: BackendFactory) -> None:
    """A request with non-finite data (a NaN CoM position and velocity reference) gives
    finite wrenches with a fallback reason or a status other than ``"solved"``, or a
    ``ValueError``; never NaN.

    Raises:
        AssertionError: The backend returned NaN, or claimed success.
    """
    from wbc.backends import BackendError

    robot = _robot()
    backend = make_backend()
    controller = Controller(robot.model, backend, _contacts(robot))
    steps = contract_steps(robot)
    first = steps[0]
    stack = contact_set(first.state, controller.contacts, first.active)
    weight = np.array([0.0, 0.0, robot.model.mass * GRAVITY, 0.0, 0.0, 0.0])
    measured = stack.split(np.linalg.pinv(stack.momentum_map) @ weight)
    controller.step(first.state, measured, first.references, first.active, 0.01)
    broken = first.references._replace(com=np.full(3, np.nan), com_velocity=np.full(3, np.nan))
    try:
        output = controller.step(first.state, measured, broken, first.active, 0.01, 0.01)
    except ValueError:
        return
    except BackendError as exc:
        raise AssertionError(f"a non-finite request made the backend return NaN: {exc}") from exc
    diagnostics = output.diagnostics
    assert diagnostics.fallback or diagnostics.status != "solved", (
        "a non-finite request was reported as solved, with no fallback"
    )


def _sequence(backend: Backend) -> list[np.ndarray]:
    return [np.concatenate(list(output.wrenches.values())) for _, output in _run(backend)]


def check_deterministic(make_backend: BackendFactory) -> None:
    """Two fresh backends give the same ``f*`` at every step, bit for bit.

    Raises:
        AssertionError: They differ.
    """
    first, second = _sequence(make_backend()), _sequence(make_backend())
    for k, (a, b) in enumerate(zip(first, second, strict=True)):
        assert np.array_equal(a, b), f"step {k}: two fresh backends differ by {np.abs(a - b).max()}"


def check_reset(make_backend: BackendFactory) -> None:
    """After ``reset()`` a backend gives the sequence of a fresh one again.

    Raises:
        AssertionError: It does not.
    """
    backend = make_backend()
    first = _sequence(backend)
    backend.reset()
    again = _sequence(backend)
    for k, (a, b) in enumerate(zip(first, again, strict=True)):
        assert np.array_equal(a, b), (
            f"step {k}: after reset() the backend differs by {np.abs(a - b).max()}"
        )


CHECKS: tuple[Callable[[BackendFactory], None], ...] = (
    check_finite,
    check_in_k_or_reported,
    check_failure_policy,
    check_deterministic,
    check_reset,
)


def check_backend(make_backend: BackendFactory) -> None:
    """Run every check of the contract on backends made by ``make_backend``.

    Raises:
        AssertionError: The first broken promise, named.
    """
    for check in CHECKS:
        check(make_backend)


class BackendContract:
    """The contract as pytest tests: subclass it and define :meth:`make_backend`."""

    def make_backend(self) -> Backend:
        """A new backend to check."""
        raise NotImplementedError("define make_backend() in the subclass")

    def test_finite_wrenches(self) -> None:
        check_finite(self.make_backend)

    def test_in_k_or_reported(self) -> None:
        check_in_k_or_reported(self.make_backend)

    def test_failure_policy(self) -> None:
        check_failure_policy(self.make_backend)

    def test_deterministic(self) -> None:
        check_deterministic(self.make_backend)

    def test_reset(self) -> None:
        check_reset(self.make_backend)
