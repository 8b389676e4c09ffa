"""The momentum-QP wrench problems, written once for the QP and SOCP backends.

The paper's momentum-QP baseline (Gazar et al., section VI-C; reference implementation
``floating-base-balancing-torque-control``) chooses the stacked force variables ``f`` (n_f,)
of the active contacts (the sole wrenches: 6 per foot) from ``A``
(``request.contacts.momentum_map``, 6 x n_f) and the target momentum rate
``b = H_dot* + m g e_3`` (``request.momentum.wrench``):

* one foot (n_f <= 6): ``min ||A f - b||^2 + eps ||f||^2`` s.t. ``f in K``;
* two or more feet (n_f > 6): ``f = A^+ b + N_A f_0``, ``min over f_0 of ||tau(f)||^2`` s.t.
  ``f in K``, with ``tau(f) = Theta f + theta`` the eq. 23 torque map
  (:class:`wbc.torques.TorqueMap`, postural ``tau_0`` included).

Both are written here as one least-squares problem in a reduced variable ``x``::

    f = f_u + Z x,     minimise  ||L x + l||^2     subject to  f in K,

where ``Z`` has orthonormal columns and ``x = 0`` is the unconstrained minimiser (``f_u``):

* One foot: ``Z = 1`` and, before centring, ``f = x``, ``L = [A; sqrt(eps) 1]``,
  ``l = [-b; 0]`` (``eps = 1e-7`` as in the paper, dimensionless).
* Two feet: ``A^T = [Q_1 Q_2] [R; 0]`` (complete QR,
  :func:`wbc.linalg.minimum_norm_split`),
  ``f_p = Q_1 R^-T b = A^+ b`` and ``Z = Q_2``, an orthonormal basis of the null space of
  ``A`` (n_f x (n_f - 6)). ``f_p + Z x`` spans exactly
  the set ``A^+ b + N_A f_0`` (``N_A = Z Z^T``), but with ``n_f - 6`` coordinates instead of
  ``n_f``, and the Hessian ``Z^T Theta^T Theta Z`` is definite where the projector form's is
  singular (``f_0`` has 6 directions that ``N_A`` annihilates). Before centring,
  ``L = [Theta Z; sqrt(nullspace_reg) 1]`` and ``l = [Theta f_p + theta; 0]``: the tiny
  Tikhonov term ``nullspace_reg ||N_A f||^2`` (default 1e-9 m^2) keeps the problem strictly
  convex at singular configurations; on the standing iCub ``sigma_min(Theta Z)^2`` is about
  1e-2 m^2, so it moves the optimum by ~1e-7 relative. ``A`` has full row rank for any contact
  set (each 6 x 6 block ``A_k`` is invertible: ``S > 0``).
* Centring: with ``x_u`` the unconstrained minimiser, ``f_u = f_p + Z x_u`` and
  ``l <- L x_u + l``. The cost (same numbers) is then ``||L x + l||^2`` with a zero gradient
  at ``x = 0``: the QP/SOCP objective ``0.5 x^T H x + g^T x`` has ``g ~ 0`` and no large
  constant, so interior-point and ADMM solvers reach the same *relative* accuracy on ``f``
  that active-set solvers get (without it, Clarabel's ``f`` was off by ~2e-4 N). The
  unconstrained solution (a fallback) is ``f_u``.

Every solver (qpsolvers QP, Clarabel, cvxpy) receives the data of this one problem, so their
objective values (:meth:`WrenchProblem.cost`) are directly comparable. The cone ``K`` on
``f`` becomes, in ``x``, ``C Z x <= d - C f_u`` (:func:`restrict`).

:class:`WrenchBackend` is the step shared by the QP and SOCP backends: cache what depends
only on the active-contact set, build the problem, let the subclass solve it, check the answer
(status, finiteness, constraint violation, stationarity) and apply the failure policy of
:mod:`wbc.backends.fallback`.
"""

from __future__ import annotations

import abc
import math
import time
import warnings
from typing import Generic, NamedTuple, TypeVar

import numpy as np
from scipy.linalg import lapack

from wbc.backends.base import Backend, WrenchDecision, WrenchRequest
from wbc.backends.fallback import FailurePolicy
from wbc.contacts import Contact
from wbc.linalg import minimum_norm_split
from wbc.torques import TorqueMap

__all__ = [
    "ConeSolution",
    "NonFiniteProblemError",
    "SolverData",
    "StructureKey",
    "WrenchBackend",
    "WrenchProblem",
    "basis_pattern",
    "build_solver_problem",
    "build_wrench_problem",
    "restrict",
    "stationarity",
    "with_warnings",
]

#: The active contacts of a step (feet, their sets K, and which have a bound on their normal
#: force): everything that is constant per structure (constraint matrices, sparsity patterns,
#: compiled solvers) is cached under it.
StructureKey = tuple[tuple[str, ...], tuple[Contact, ...], tuple[bool, ...]]


class WrenchProblem(NamedTuple):
    """One step's problem: ``f = offset + basis x``, minimise ``||L x + l||^2`` (x = 0 optimal
    without the cones).

    Attributes:
        offset: ``f_u``, the unconstrained optimum, N and N m, shape (n_f,).
        basis: ``Z``, orthonormal columns, shape (n_f, nx) (nx = n_f for one foot, n_f - 6
            otherwise).
        cost_matrix: ``L``, shape (6 + nx, nx) for one foot, (n + nx, nx) otherwise.
        cost_vector: ``l``, shape (6 + nx,) (N) or (n + nx,) (N m); ``L^T l ~ 0``.
    """

    offset: np.ndarray
    basis: np.ndarray
    cost_matrix: np.ndarray
    cost_vector: np.ndarray

    def wrenches(self, x: np.ndarray) -> np.ndarray:
        """``f = f_u + Z x``, shape (n_f,)."""
        return self.offset + self.basis @ x

    def coordinates(self, wrenches: np.ndarray) -> np.ndarray:
        """``x`` whose ``f_u + Z x`` is closest to ``wrenches``: ``Z^T (f - f_u)``, shape (nx,)."""
        return self.basis.T @ (wrenches - self.offset)

    def cost(self, x: np.ndarray) -> float:
        """The objective ``||L x + l||^2`` (N^2 for one foot, N^2 m^2 otherwise)."""
        residual = self.cost_matrix @ x + self.cost_vector
        return float(residual @ residual)

    def quadratic(self) -> tuple[np.ndarray, np.ndarray]:
        """``(H, g)`` with cost ``= x^T H x + 2 g^T x + l^T l``.

        Returns:
            ``H = L^T L`` (nx, nx), symmetric positive definite when a regulariser is > 0, and
            ``g = L^T l`` (nx,), zero up to round-off. ``0.5 x^T H x + g^T x`` (the QP form)
            has the same minimiser.
        """
        L = self.cost_matrix
        return L.T @ L, L.T @ self.cost_vector


class NonFiniteProblemError(ValueError):
    """The data of a wrench problem (``A``, ``b``, ``Theta``, ``theta``) is not finite."""


class SolverData(NamedTuple):
    """What a solver gets for one :class:`WrenchProblem` and one constraint set ``M f <= r``.

    Attributes:
        hessian: ``H = L^T L``, shape (nx, nx) (:meth:`WrenchProblem.quadratic`).
        gradient: ``g = L^T l``, zero up to round-off, shape (nx,).
        rows: ``M Z``, shape (m, nx) (:func:`restrict`).
        bound: ``r - M f_u``, shape (m,).
    """

    hessian: np.ndarray
    gradient: np.ndarray
    rows: np.ndarray
    bound: np.ndarray


def build_wrench_problem(
    momentum_map: np.ndarray,
    target: np.ndarray,
    torques: TorqueMap,
    eps: float,
    nullspace_reg: float,
) -> WrenchProblem:
    """Write the step's problem in the shared least-squares form (see the module docstring).

    Args:
        momentum_map: ``A``, force variables to momentum rate, shape (6, n_f).
        target: ``b = H_dot* + m g e_3``, N and N m, shape (6,).
        torques: The eq. 23 map ``tau = Theta f + theta``.
        eps: One-foot weight of ``||f||^2`` (>= 0).
        nullspace_reg: Multi-foot weight of ``||N_A f||^2`` (>= 0), m^2.

    Returns:
        The centred problem.

    Raises:
        NonFiniteProblemError: The data is not finite.
        ValueError: ``A`` does not have full row rank (several feet).
    """
    data = (momentum_map, target, torques.gain, torques.offset)
    if not all(np.isfinite(a).all() for a in data):
        raise NonFiniteProblemError("the wrench problem's data (A, b, Theta, theta) is not finite")
    size = momentum_map.shape[1]
    if size <= 6:
        basis, particular = np.eye(size), np.zeros(size)
        cost_matrix = np.vstack((momentum_map, np.sqrt(eps) * np.eye(size)))
        cost_vector = np.concatenate((-target, np.zeros(size)))
    else:
        particular, basis = minimum_norm_split(momentum_map, target)
        nx = basis.shape[1]
        cost_matrix = np.vstack((torques.gain @ basis, np.sqrt(nullspace_reg) * np.eye(nx)))
        cost_vector = np.concatenate((torques.gain @ particular + torques.offset, np.zeros(nx)))
    # Centre on the unconstrained minimiser x_u: normal equations, or a minimum-norm
    # least-squares solution when they are singular (both regularisers 0 at a singularity).
    factor, info = lapack.dpotrf(cost_matrix.T @ cost_matrix, lower=1)
    if info == 0:
        x_u, _ = lapack.dpotrs(factor, -(cost_matrix.T @ cost_vector), lower=1)
    else:
        x_u = np.linalg.lstsq(cost_matrix, -cost_vector, rcond=None)[0]
    return WrenchProblem(
        offset=particular + basis @ x_u,
        basis=basis,
        cost_matrix=cost_matrix,
        cost_vector=cost_vector + cost_matrix @ x_u,
    )


def build_solver_problem(
    momentum_map: np.ndarray,
    target: np.ndarray,
    torques: TorqueMap,
    eps: float,
    nullspace_reg: float,
    matrix: np.ndarray,
    bound: np.ndarray,
) -> tuple[WrenchProblem, SolverData]:
    """:func:`build_wrench_problem` and the solver's data for the constraints ``M f <= r``.

    Args:
        momentum_map, target, torques, eps, nullspace_reg: As :func:`build_wrench_problem`.
        matrix: ``M``, shape (m, n_f).
        bound: ``r``, shape (m,).

    Raises:
        NonFiniteProblemError: The data is not finite.
        ValueError: ``A`` does not have full row rank.
    """
    problem = build_wrench_problem(momentum_map, target, torques, eps, nullspace_reg)
    return problem, SolverData(*problem.quadratic(), *restrict(matrix, bound, problem))


def basis_pattern(size: int) -> np.ndarray:
    """Structural nonzeros of ``Z`` for ``size`` force variables (the identity for one foot,
    ``size <= 6``; dense otherwise).

    Solvers that keep a fixed sparsity pattern across steps use it: the pattern of ``C Z`` is
    ``(C != 0) @ basis_pattern(n_f)``, whatever the values of ``Z`` at a given step.

    Returns:
        Boolean array, shape (n_f, nx).
    """
    if size <= 6:
        return np.eye(size, dtype=bool)
    return np.ones((size, size - 6), dtype=bool)


def restrict(
    matrix: np.ndarray, bound: np.ndarray, problem: WrenchProblem
) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``M f <= r`` on the wrenches as rows on ``x``: ``(M Z, r - M f_u)``.

    Also valid for cone slacks ``s = r - M f``, which become ``s = (r - M f_u) - (M Z) x``.

    Args:
        matrix: ``M``, shape (m, n_f).
        bound: ``r``, shape (m,).
        problem: The step's problem.

    Returns:
        ``(M Z, r - M f_u)``, shapes (m, nx) and (m,).
    """
    return matrix @ problem.basis, bound - matrix @ problem.offset


def stationarity(
    hessian: np.ndarray, gradient: np.ndarray, rows: np.ndarray, x: np.ndarray, duals: np.ndarray
) -> float:
    """Relative KKT stationarity residual of ``min 0.5 x^T H x + g^T x`` s.t. ``b - rows x in K``.

    Args:
        hessian: ``H``, shape (nx, nx).
        gradient: ``g``, shape (nx,).
        rows: Constraint matrix in ``x``, shape (m, nx).
        x: Primal solution, shape (nx,).
        duals: Dual solution ``z`` (``>= 0`` on linear rows, in the dual cone on cones), (m,).

    Returns:
        ``||H x + g + rows^T z||_inf / max(1, ||H x||_inf, ||rows^T z||_inf)``.
    """
    dual_term = rows.T @ duals
    primal_term = hessian @ x
    residual = np.abs(primal_term + gradient + dual_term).max(initial=0.0)
    scale = max(1.0, np.abs(primal_term).max(initial=0.0), np.abs(dual_term).max(initial=0.0))
    return float(residual / scale)


def with_warnings(status: str, caught: list[warnings.WarningMessage]) -> str:
    """``status`` followed by the warnings a solver emitted (recorded by the backend)."""
    if not caught:
        return status
    return status + " [" + "; ".join(str(w.message) for w in caught) + "]"


class ConeSolution(NamedTuple):
    """What a solver returned for one :class:`WrenchProblem`, before any check.

    Attributes:
        x: The solver's ``x`` (None when it returned none), shape (nx,).
        status: The solver's status, in its own words.
        solved: Whether that status means "solved to the requested accuracy".
        iterations: Solver iterations (0 when unknown).
        stationarity: Relative stationarity residual ``||H x + g + M^T z||_inf /
            max(1, ||H x||_inf, ||M^T z||_inf)`` with the solver's duals ``z`` and constraint
            matrix ``M`` in ``x`` (see :meth:`WrenchProblem.quadratic`), NaN when the solver
            gives no duals (see :func:`stationarity`).
        setup_time: Time spent putting the data into the solver's format, s.
    """

    x: np.ndarray | None
    status: str
    solved: bool
    iterations: int
    stationarity: float
    setup_time: float


StructureT = TypeVar("StructureT")


class WrenchBackend(Backend, Generic[StructureT]):
    """A backend solving :class:`WrenchProblem` with one treatment of the cone K.

    Subclasses implement :meth:`_structure` (whatever depends only on the active contacts,
    built once per :data:`StructureKey`), :meth:`_constraints`, :meth:`_solve` and
    :meth:`_violation`, and set
    :attr:`uses_warm_start` when :meth:`_solve` uses its ``warm`` argument.

    The answer of the solver is used only when its status says solved, ``x`` is finite, the
    largest constraint violation of ``f`` is at most ``feasibility_tol * max(1, ||f||_inf)``
    and, when the solver returns duals, the stationarity residual is at most
    ``optimality_tol`` (relative, see :class:`ConeSolution`). Otherwise the failure policy
    chooses the wrenches and the decision's status is the solver's (``"inaccurate"`` when the
    solver said solved but a check failed).

    Args:
        eps: One-foot weight of ``||f||^2`` (>= 0), the paper's 1e-7.
        nullspace_reg: Two-feet weight of ``||N_A f||^2`` (>= 0), m^2.
        fallback: Failure policy, one of :data:`wbc.backends.fallback.FALLBACK_POLICIES`.
        feasibility_tol: Accepted constraint violation per N of wrench (>= 0).
        optimality_tol: Accepted stationarity residual, relative (>= 0).

    Raises:
        ValueError: An option is out of range or the fallback name is unknown.
    """

    uses_warm_start: bool = False

    def __init__(
        self,
        *,
        eps: float,
        nullspace_reg: float,
        fallback: str,
        feasibility_tol: float,
        optimality_tol: float,
    ) -> None:
        for option, value in (
            ("eps", eps),
            ("nullspace_reg", nullspace_reg),
            ("feasibility_tol", feasibility_tol),
            ("optimality_tol", optimality_tol),
        ):
            real = isinstance(value, int | float) and not isinstance(value, bool)
            if not (real and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{option} must be a finite number >= 0, got {value!r}")
        self.eps = float(eps)
        self.nullspace_reg = float(nullspace_reg)
        self.feasibility_tol = float(feasibility_tol)
        self.optimality_tol = float(optimality_tol)
        self.failure_policy = FailurePolicy(fallback)
        self._structures: dict[StructureKey, tuple[int, StructureT]] = {}

    @property
    def fallback(self) -> str:
        """Name of the failure policy."""
        return self.failure_policy.policy

    @property
    def fallback_count(self) -> int:
        """Steps whose wrenches came from the failure policy since the last :meth:`reset`."""
        return self.failure_policy.count

    def reset(self) -> None:
        """Forget the last valid wrenches and warm starts, zero the failure count."""
        self.failure_policy.reset()

    def problem(self, request: WrenchRequest) -> WrenchProblem:
        """The step's :class:`WrenchProblem` (what :meth:`choose` solves)."""
        return build_wrench_problem(*self._problem_inputs(request))

    def _problem_inputs(
        self, request: WrenchRequest
    ) -> tuple[np.ndarray, np.ndarray, TorqueMap, float, float]:
        """``(A, b, torques, eps, nullspace_reg)`` of the step's problem."""
        return (
            request.contacts.momentum_map,
            request.momentum.wrench,
            request.torques,
            self.eps,
            self.nullspace_reg,
        )

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        """Solve the step's problem; fall back (never NaN) when the answer cannot be trusted."""
        start = time.perf_counter()
        contacts, limits = request.contacts, request.limits
        limited = tuple(limit is not None for limit in limits)
        key: StructureKey = (contacts.feet, contacts.contacts, limited)
        entry = self._structures.get(key)
        if entry is None:
            # The failure policy files wrenches under a small int: hashing the key's
            # contact dataclasses once per step is enough.
            structure = self._structure(contacts.contacts, contacts.normal_rows(limited))
            entry = self._structures[key] = (len(self._structures), structure)
        slot, structure = entry
        bound = np.array([limit.value for limit in limits if limit is not None])
        try:
            problem, data = build_solver_problem(
                *self._problem_inputs(request), *self._constraints(structure, bound)
            )
        except NonFiniteProblemError:
            wrenches, reason = self.failure_policy.recover(
                slot,
                None,
                request.contacts,
                float(request.gravity_wrench[2]),
                "non-finite request data",
            )
            return WrenchDecision(
                wrenches, "invalid request", 0, time.perf_counter() - start, 0.0, reason
            )
        last = self.failure_policy.last_valid(slot) if self.uses_warm_start else None
        warm = None if last is None else problem.coordinates(last)
        build_time = time.perf_counter() - start
        solve_start = time.perf_counter()
        solution = self._solve(structure, problem, data, warm, bound)
        solve_time = time.perf_counter() - solve_start - solution.setup_time
        wrenches, reason = self._check(structure, problem, solution, bound)
        if wrenches is None or reason:
            weight = float(request.gravity_wrench[2])
            wrenches, reason = self.failure_policy.recover(
                slot, problem.offset, request.contacts, weight, reason
            )
            status = solution.status if not solution.solved else "inaccurate"
        else:
            self.failure_policy.remember(slot, wrenches)
            status = "solved"
        return WrenchDecision(
            wrenches=wrenches,
            status=status,
            iterations=solution.iterations,
            build_time=build_time + solution.setup_time,
            solve_time=solve_time,
            fallback=reason,
        )

    def _check(
        self,
        structure: StructureT,
        problem: WrenchProblem,
        solution: ConeSolution,
        limit_bound: np.ndarray,
    ) -> tuple[np.ndarray | None, str]:
        """The solution's wrenches (None without a finite ``x``) and why they cannot be used
        ("" when they can)."""
        if not solution.solved or solution.x is None:
            return None, f"solver status {solution.status!r}"
        if not np.isfinite(solution.x).all():
            return None, f"solver returned a non-finite x (status {solution.status!r})"
        wrenches = problem.wrenches(solution.x)
        largest = float(np.abs(wrenches).max())
        violation = self._violation(structure, wrenches, limit_bound)
        allowed = self.feasibility_tol * max(1.0, largest)
        if not violation <= allowed:
            return wrenches, f"constraint violation {violation:.3g} > {allowed:.3g} (status solved)"
        if solution.stationarity > self.optimality_tol:
            return wrenches, (
                f"relative stationarity residual {solution.stationarity:.3g} > "
                f"{self.optimality_tol:.3g} (status solved)"
            )
        return wrenches, ""

    @abc.abstractmethod
    def _structure(self, cones: tuple[Contact, ...], limit_rows: np.ndarray) -> StructureT:
        """Everything that depends only on the active contacts and which of them have a
        normal-force bound (``limit_rows``: :meth:`wbc.contacts.ContactSet.normal_rows`), built
        once per structure."""

    @abc.abstractmethod
    def _constraints(
        self, structure: StructureT, limit_bound: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The rows ``(M, r)`` of the backend's constraints ``M f <= r`` (or cone slacks
        ``r - M f``) on the stacked force variables, ``M`` of shape (m, n_f), with the
        normal-force bounds ``limit_bound`` of the step."""

    @abc.abstractmethod
    def _solve(
        self,
        structure: StructureT,
        problem: WrenchProblem,
        data: SolverData,
        warm: np.ndarray | None,
        limit_bound: np.ndarray,
    ) -> ConeSolution:
        """Run the solver on ``problem`` (``data``: its ``(H, g)`` and constraint rows in
        ``x``, the step's normal-force bounds ``limit_bound`` included; ``warm``: previous
        valid ``x``, may be ignored).

        Must not raise on a solver failure: report it in :class:`ConeSolution` instead.
        """

    @abc.abstractmethod
    def _violation(
        self, structure: StructureT, wrenches: np.ndarray, limit_bound: np.ndarray
    ) -> float:
        """Largest violation (>= 0) by ``wrenches`` of the backend's constraint set and of the
        step's normal-force bounds, N or N m."""
