"""The interface every backend shares, and the controller that runs one of them.

One control step (:meth:`Controller.step`):

1. stack the active contacts (:func:`wbc.contacts.contact_set`);
2. every task contributes to the desired centroidal momentum (:meth:`wbc.tasks.Task.reference`);
3. the eq. 23 factorisations (:class:`wbc.torques.Eq23`);
4. every task contributes its commands: the momentum rate ``H_dot*`` and the null-space
   torque ``u_0`` (:meth:`wbc.tasks.Task.command`); the torque map is built with ``u_0``;
5. the backend chooses the force variables ``f*`` (:meth:`Backend.choose`): this is the only
   place where backends differ;
6. ``tau = torque_map(f*)``; ``f*`` is checked against the exact set K of each contact and
   everything is reported in :class:`StepDiagnostics`.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import ClassVar, NamedTuple

import numpy as np

from wbc.closed_loop import LinearLoop
from wbc.contacts import Contact, ContactSet, ForceLimit, contact_set
from wbc.exceptions import WbcError
from wbc.robot.model import GRAVITY, RobotModel, RobotState
from wbc.tasks import (
    MomentumGains,
    MomentumReference,
    MomentumTask,
    PostureTask,
    References,
    Task,
    TaskContext,
)
from wbc.torques import Eq23, TorqueMap

__all__ = [
    "Backend",
    "BackendError",
    "ControlOutput",
    "Controller",
    "MomentumCommand",
    "StepDiagnostics",
    "WrenchDecision",
    "WrenchRequest",
]


class MomentumCommand(NamedTuple):
    """What the tasks ask of the momentum at one step.

    Attributes:
        reference: The desired momentum and its derivatives (every task's part).
        rate: Desired momentum rate ``H_dot*`` (every task's part), N and N m, shape (6,).
        error: Momentum error ``H - H_d``, kg m/s and kg m^2/s, shape (6,).
        wrench: ``H_dot* + m g e_3``: the total contact wrench (force, moment about the CoM,
            world axes) that gives the rate, the ``b`` of ``A f = b`` (eq. 16), shape (6,).
    """

    reference: MomentumReference
    rate: np.ndarray
    error: np.ndarray
    wrench: np.ndarray


class WrenchRequest(NamedTuple):
    """Everything a backend may use to choose the force variables of one step.

    Attributes:
        state: Dynamics snapshot.
        contacts: Active contacts: their sets K and kinematics (stacking order of every
            force vector here).
        momentum: The tasks' momentum reference and rate.
        references: The step's references.
        gravity_wrench: ``m g e_3``, shape (6,).
        torques: The eq. 23 map ``tau = gain f + offset``.
        measured: Measured force variables of the active contacts, stacked, shape (n_f,).
        dt: Control period, s.
        time: Controller time, s.
        force_limits: Per active contact (stacking order), the upper bound on its normal force
            while it is released or loaded (None: no bound); empty: no bound at all.
    """

    state: RobotState
    contacts: ContactSet
    momentum: MomentumCommand
    references: References
    gravity_wrench: np.ndarray
    torques: TorqueMap
    measured: np.ndarray
    dt: float
    time: float
    force_limits: tuple[ForceLimit | None, ...] = ()

    @property
    def limits(self) -> tuple[ForceLimit | None, ...]:
        """:attr:`force_limits` with one entry per active contact."""
        return self.force_limits or (None,) * len(self.contacts.feet)


class WrenchDecision(NamedTuple):
    """What a backend decided.

    Attributes:
        wrenches: ``f*`` of the active contacts, stacked, shape (n_f,), always finite.
        status: Solver status in the backend's words (``"solved"`` when all went well).
        iterations: Solver iterations (0 when not applicable).
        build_time: Time spent building the problem, s.
        solve_time: Time spent in the solver, s.
        fallback: Empty when the solver's answer was used; otherwise why it was not.
    """

    wrenches: np.ndarray
    status: str
    iterations: int = 0
    build_time: float = 0.0
    solve_time: float = 0.0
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
        wrenches: Commanded wrench ``G_k f*_k`` per active foot, contact frame, shape (6,).
        momentum: The tasks' momentum reference, rate ``H_dot*`` and error.
        diagnostics: Step diagnostics.
    """

    tau: np.ndarray
    wrenches: dict[str, np.ndarray]
    momentum: MomentumCommand
    diagnostics: StepDiagnostics


class BackendError(WbcError, RuntimeError):
    """A backend produced a non-finite wrench: a bug, never a solver failure (those fall back)."""


class Backend(abc.ABC):
    """Chooses the contact force variables; everything else is shared.

    Subclasses set :attr:`name`, validate their options in ``__init__`` (raising ``ValueError``
    or :class:`wbc.exceptions.BackendNotFoundError` before any step), and implement
    :meth:`choose`. A backend keeps its own state (warm starts, integrators, last valid
    wrenches); :meth:`reset` clears it. :mod:`wbc.testing` holds the contract every backend
    must pass; docs/backends.md, "Adding a backend".
    """

    name: ClassVar[str]
    solver: str = ""

    def reset(self) -> None:  # noqa: B027 - stateless backends need not override it
        """Forget all internal state (a new run starts)."""

    @abc.abstractmethod
    def choose(self, request: WrenchRequest) -> WrenchDecision:
        """Choose ``f*`` for the active contacts of ``request``; never return NaN."""

    def check_contacts(  # noqa: B027 - most backends accept every contact
        self, contacts: Mapping[str, Contact], weight: float
    ) -> None:
        """Check the options against the contacts of a run before it starts (accepts all).

        Args:
            contacts: The contact of every foot that may touch the ground.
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
    """A momentum-based balancing controller: the tasks, eq. 23 and one backend.

    Args:
        robot: The controller's pinocchio model.
        backend: The backend choosing the force variables.
        contacts: The contact (and its set K) of every foot that may touch the ground.
        tasks: The tasks, in the order they are evaluated; by default a
            :class:`~wbc.tasks.MomentumTask` and a :class:`~wbc.tasks.PostureTask` with
            their default gains.

    Raises:
        ValueError: A foot of ``contacts`` is not a foot of the robot, or the backend cannot
            work with one of them (:meth:`Backend.check_contacts`).
    """

    def __init__(
        self,
        robot: RobotModel,
        backend: Backend,
        contacts: Mapping[str, Contact],
        tasks: Sequence[Task] | None = None,
    ) -> None:
        unknown = set(contacts) - set(robot.foot_names)
        if unknown:
            raise ValueError(
                f"contacts {sorted(unknown)} are not feet of the robot "
                f"({', '.join(robot.foot_names)})"
            )
        backend.check_contacts(contacts, robot.mass * GRAVITY)
        self.robot = robot
        self.backend = backend
        self.contacts: Mapping[str, Contact] = MappingProxyType(dict(contacts))
        self.tasks: tuple[Task, ...] = (
            (MomentumTask(), PostureTask()) if tasks is None else tuple(tasks)
        )
        self._gravity = np.array([0.0, 0.0, robot.mass * GRAVITY, 0.0, 0.0, 0.0])

    @property
    def momentum_task(self) -> MomentumTask | None:
        """The first :class:`~wbc.tasks.MomentumTask` of :attr:`tasks` (None if there is none)."""
        return next((t for t in self.tasks if isinstance(t, MomentumTask)), None)

    def momentum_loop(self) -> LinearLoop:
        """The linear momentum loop of this controller: its backend's
        :meth:`Backend.momentum_loop` with the gains of its momentum task."""
        task = self.momentum_task
        return self.backend.momentum_loop(task.gains if task else MomentumGains())

    def reset(self) -> None:
        """Reset the tasks and the backend (a new run starts)."""
        for task in self.tasks:
            task.reset()
        self.backend.reset()

    def step(
        self,
        state: RobotState,
        measured: Mapping[str, np.ndarray],
        references: References,
        active: Sequence[str],
        dt: float,
        time_s: float = 0.0,
        force_limits: Mapping[str, ForceLimit] | None = None,
    ) -> ControlOutput:
        """Compute the joint torques of one control step.

        Args:
            state: Dynamics snapshot of the robot.
            measured: Measured contact-frame wrench of every active foot, shape (6,) each.
            references: CoM and posture references.
            active: Feet in contact (whose force variables the controller chooses).
            dt: Control period, s.
            time_s: Controller time, s.
            force_limits: Upper bounds on the normal force of some active feet (a contact
                being released or loaded, :class:`wbc.sim.state_machine.Phase`).

        Raises:
            BackendError: The backend returned non-finite or wrongly shaped force variables
                (a bug).
        """
        start = time.perf_counter()
        contacts = contact_set(state, self.contacts, active)
        reference = MomentumReference.zero()
        for task in self.tasks:
            part = task.reference(state, references)
            if part is not None:
                reference = reference + part
        eq23 = Eq23(state, contacts, self.robot.v_index)
        context = TaskContext(state, references, reference, eq23, dt)
        rate, nullspace_torque = np.zeros(6), np.zeros(self.robot.n)
        for task in self.tasks:
            command = task.command(context)
            if command is None:
                continue
            if command.momentum_rate is not None:
                rate = rate + command.momentum_rate
            if command.nullspace_torque is not None:
                nullspace_torque = nullspace_torque + command.nullspace_torque
        torques = eq23.torque_map(nullspace_torque)
        momentum = MomentumCommand(
            reference=reference,
            rate=rate,
            error=state.momentum - reference.momentum,
            wrench=rate + self._gravity,
        )
        request = WrenchRequest(
            state=state,
            contacts=contacts,
            momentum=momentum,
            references=references,
            gravity_wrench=self._gravity,
            torques=torques,
            measured=contacts.stack(measured),
            dt=dt,
            time=time_s,
            force_limits=(
                tuple(force_limits.get(foot) for foot in contacts.feet) if force_limits else ()
            ),
        )
        torque_time = time.perf_counter() - start
        decision = self.backend.choose(request)
        check_start = time.perf_counter()
        wrenches = np.asarray(decision.wrenches, dtype=float)
        if wrenches.shape != (contacts.size,) or not np.isfinite(wrenches).all():
            raise BackendError(
                f"backend {self.backend.name!r} returned wrenches {wrenches!r} "
                f"for contacts {contacts.feet} ({contacts.size} finite values expected)"
            )
        tau = torques.torques(wrenches)
        k_violation = contacts.violation(wrenches)
        diagnostics = StepDiagnostics(
            backend=self.backend.name,
            solver=self.backend.solver,
            status=decision.status,
            fallback=bool(decision.fallback),
            fallback_reason=decision.fallback,
            iterations=decision.iterations,
            build_time=decision.build_time,
            solve_time=decision.solve_time,
            torque_time=torque_time + time.perf_counter() - check_start,
            total_time=time.perf_counter() - start,
            k_violation=k_violation,
        )
        return ControlOutput(tau, contacts.split(wrenches), momentum, diagnostics)
