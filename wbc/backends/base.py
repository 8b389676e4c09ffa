"""The interface every backend shares, and the controller that runs one of them.

One control step (:meth:`Controller.step`):

1. stack the active contacts (:func:`wbc.torques.contact_set`);
2. the momentum task gives ``H_dot*`` (:class:`wbc.tasks.MomentumTask`);
3. the eq. 23 torque map is built once (:func:`wbc.torques.torque_map`);
4. the backend chooses the wrenches ``f*`` (:meth:`Backend.choose`): this is the only
   place where backends differ;
5. ``tau = torque_map(f*)``; ``f*`` is checked against the exact set K of each contact and
   everything is reported in :class:`StepDiagnostics`.
"""

from __future__ import annotations

import abc
import math
import time
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import ClassVar, NamedTuple

import numpy as np

from wbc import _kernels
from wbc.closed_loop import LinearLoop
from wbc.contacts import RectangularContact, stack_margin_constants
from wbc.exceptions import WbcError
from wbc.robot.model import GRAVITY, RobotModel, RobotState
from wbc.tasks import MomentumCommand, MomentumGains, MomentumTask, PostureGains, References
from wbc.torques import ContactSet, TorqueMap, contact_set, torque_map


class WrenchRequest(NamedTuple):
    """Everything a backend may use to choose the wrenches of one step.

    Attributes:
        state: Dynamics snapshot.
        contacts: Active contacts (stacking order of every wrench vector here).
        cones: Contact-stability set K of each active contact, same order.
        momentum: ``H_dot*`` and the momentum error from the momentum task.
        reference: The step's references.
        gravity_wrench: ``m g e_3``, shape (6,).
        torques: The eq. 23 map ``tau = gain f + offset``.
        measured: Measured wrenches of the active contacts, stacked, shape (6 nc,).
        dt: Control period, s.
        time: Controller time, s.
    """

    state: RobotState
    contacts: ContactSet
    cones: tuple[RectangularContact, ...]
    momentum: MomentumCommand
    reference: References
    gravity_wrench: np.ndarray
    torques: TorqueMap
    measured: np.ndarray
    dt: float
    time: float


class WrenchDecision(NamedTuple):
    """What a backend decided.

    Attributes:
        wrenches: ``f*`` of the active contacts, stacked, shape (6 nc,), always finite.
        status: Solver status in the backend's words (``"solved"`` when all went well).
        iterations: Solver iterations (0 when not applicable).
        build_time: Time spent building the problem, s.
        solve_time: Time spent in the solver, s.
        fallback: Empty when the solver's answer was used; otherwise why it was not.
    """

    wrenches: np.ndarray
    status: str
    iterations: int
    build_time: float
    solve_time: float
    fallback: str = ""


class StepDiagnostics(NamedTuple):
    """Per-step diagnostics of a controller.

    Attributes:
        backend: Backend name.
        solver: Solver name ("" when the backend has none).
        status: Solver status.
        fallback: True when the backend did not use its solver's answer.
        fallback_reason: Why (empty otherwise).
        iterations: Solver iterations.
        build_time: Problem build time, s.
        solve_time: Solve time, s.
        torque_time: Time of the tasks, the eq. 23 map, the torques and the check of ``f*``
            against K, s.
        total_time: Whole :meth:`Controller.step`, s.
        k_violation: Largest violation of the exact set K by ``f*`` over the active contacts
            (0 when every ``f*`` is in K), N or N m.
    """

    backend: str
    solver: str
    status: str
    fallback: bool
    fallback_reason: str
    iterations: int
    build_time: float
    solve_time: float
    torque_time: float
    total_time: float
    k_violation: float


class ControlOutput(NamedTuple):
    """Result of one control step.

    Attributes:
        tau: Joint torques, config order, N m, shape (n,).
        wrenches: Commanded wrench ``f*`` per active foot, sole frame, shape (6,) each.
        momentum_rate: Desired momentum rate of the momentum task, shape (6,).
        momentum_error: ``H - H_d``, shape (6,).
        diagnostics: Step diagnostics.
    """

    tau: np.ndarray
    wrenches: dict[str, np.ndarray]
    momentum_rate: np.ndarray
    momentum_error: np.ndarray
    diagnostics: StepDiagnostics


#: The sets K of some active feet, and their :func:`wbc.contacts.stack_margin_constants`.
_ActiveCones = tuple[tuple[RectangularContact, ...], np.ndarray]


class BackendError(WbcError, RuntimeError):
    """A backend produced a non-finite wrench: a bug, never a solver failure (those fall back)."""


class Backend(abc.ABC):
    """Chooses the contact wrenches; everything else is shared.

    Subclasses set :attr:`name`, validate their options in ``__init__`` (raising ``ValueError``
    or :class:`wbc.exceptions.BackendNotFoundError` before any step), and implement
    :meth:`choose`. A backend keeps its own state (warm starts, integrators, last valid
    wrenches); :meth:`reset` clears it.
    """

    name: ClassVar[str]
    solver: str = ""

    def reset(self) -> None:  # noqa: B027 - stateless backends need not override it
        """Forget all internal state (a new run starts)."""

    @abc.abstractmethod
    def choose(self, request: WrenchRequest) -> WrenchDecision:
        """Choose ``f*`` for the active contacts of ``request``; never return NaN."""

    def check_contacts(  # noqa: B027 - most backends accept every contact
        self, contacts: Sequence[RectangularContact], weight: float
    ) -> None:
        """Check the options against the contacts of a run before it starts (accepts all).

        Args:
            contacts: The set K of every foot that may touch the ground.
            weight: The robot's weight ``m g``, N.

        Raises:
            ValueError: An option does not fit them; the message names it.
        """

    def momentum_loop(self, momentum_gains: MomentumGains) -> LinearLoop:
        """The linear loop this backend closes on the momentum error, its wrenches realised.

        A backend that realises the momentum task's ``H_dot*`` (while feasible) closes the
        task's loop, :meth:`MomentumGains.momentum_loop`; a backend with its own law
        overrides this (the jerk's, of eq. 21).
        """
        return momentum_gains.momentum_loop()


class Controller:
    """A momentum-based balancing controller: shared tasks and eq. 23, one backend.

    Args:
        robot: The controller's pinocchio model.
        backend: The backend choosing the wrenches.
        contacts: Contact-stability set K of every foot that may touch the ground.
        momentum_gains: Gains of the momentum task.
        posture_gains: Gains of the postural task.

    Raises:
        ValueError: A foot of ``contacts`` is not a foot of the robot.
    """

    def __init__(
        self,
        robot: RobotModel,
        backend: Backend,
        contacts: Mapping[str, RectangularContact],
        momentum_gains: MomentumGains | None = None,
        posture_gains: PostureGains | None = None,
    ) -> None:
        unknown = set(contacts) - set(robot.foot_names)
        if unknown:
            raise ValueError(
                f"contacts {sorted(unknown)} are not feet of the robot "
                f"({', '.join(robot.foot_names)})"
            )
        self.robot = robot
        self.backend = backend
        self.contacts: Mapping[str, RectangularContact] = MappingProxyType(dict(contacts))
        # per active-feet tuple: their sets K and the constants of their margins
        self._active_cones: dict[tuple[str, ...], _ActiveCones] = {}
        self.momentum_task = MomentumTask(momentum_gains)
        self.posture_gains = posture_gains or PostureGains()
        self._gravity = np.array([0.0, 0.0, robot.mass * GRAVITY, 0.0, 0.0, 0.0])

    def momentum_loop(self) -> LinearLoop:
        """The linear momentum loop of this controller (its backend's
        :meth:`Backend.momentum_loop` with this controller's momentum gains)."""
        return self.backend.momentum_loop(self.momentum_task.gains)

    def reset(self) -> None:
        """Reset the tasks and the backend (a new run starts)."""
        self.momentum_task.reset()
        self.backend.reset()

    def _cones(self, feet: tuple[str, ...]) -> _ActiveCones:
        """The sets K of the active feet and their margin constants (built once per feet)."""
        entry = self._active_cones.get(feet)
        if entry is None:
            cones = tuple(self.contacts[foot] for foot in feet)
            entry = self._active_cones[feet] = (cones, stack_margin_constants(cones))
        return entry

    def step(
        self,
        state: RobotState,
        measured: Mapping[str, np.ndarray],
        reference: References,
        active: Sequence[str],
        dt: float,
        time_s: float = 0.0,
    ) -> ControlOutput:
        """Compute the joint torques of one control step.

        Args:
            state: Dynamics snapshot of the robot.
            measured: Measured sole wrench of every foot, shape (6,) each.
            reference: CoM and posture references.
            active: Feet in contact (whose wrenches the controller chooses).
            dt: Control period, s.
            time_s: Controller time, s.

        Raises:
            BackendError: The backend returned a non-finite wrench (a bug).
        """
        start = time.perf_counter()
        contacts = contact_set(state, active)
        cones, margin_constants = self._cones(contacts.feet)
        momentum = self.momentum_task.update(state, reference, dt)
        torques = torque_map(state, contacts, self.robot.v_index, self.posture_gains, reference)
        torque_time = time.perf_counter() - start
        # np.concatenate([measured[foot] for foot in contacts.feet]), compiled (~1 us less)
        measured_wrenches = _kernels.stack_wrenches(measured, contacts.feet)
        # The per-step NamedTuples are built with tuple.__new__ (their fields in order; the
        # names match them), which skips their Python-level __new__: ~0.5 us less per object
        # than with keywords, a dozen objects per step (docs/bench.md).
        request = tuple.__new__(
            WrenchRequest,
            (
                state,
                contacts,
                cones,
                momentum,
                reference,
                self._gravity,
                torques,
                measured_wrenches,
                dt,
                time_s,
            ),
        )
        decision = self.backend.choose(request)
        torque_start = time.perf_counter()
        wrenches, status, iterations, build_time, solve_time, fallback = decision
        # tau = torques.torques(f*) and max(0, -worst_margin) over the contacts, in one call;
        # NaN when f* is not finite or not of shape (6 nc,)
        k_violation, tau = _kernels.torques_and_violation(
            torques.gain, torques.offset, wrenches, margin_constants
        )
        if math.isnan(k_violation):
            raise BackendError(
                f"backend {self.backend.name!r} returned wrenches {wrenches!r} "
                f"for contacts {contacts.feet}"
            )
        torque_time += time.perf_counter() - torque_start
        backend = self.backend
        diagnostics = tuple.__new__(
            StepDiagnostics,
            (
                backend.name,
                backend.solver,
                status,
                bool(fallback),
                fallback,
                iterations,
                build_time,
                solve_time,
                torque_time,
                time.perf_counter() - start,  # total_time
                k_violation,
            ),
        )
        return tuple.__new__(
            ControlOutput,
            (tau, contacts.split(wrenches), momentum.rate, momentum.error, diagnostics),
        )
