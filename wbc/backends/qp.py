"""The paper's momentum-QP baseline: linearised (inscribed) cones, any qpsolvers solver.

The problem is the shared least-squares form of :mod:`wbc.backends.wrench_problem` with the
friction disc of each contact replaced by the ``n_facets``-gon *inscribed* in it
(:meth:`wbc.contacts.RectangularContact.linearized`: conservative, every admissible wrench is
in the exact K), plus the normal, CoP and torsion rows: ``n_facets + 7`` rows per foot (19 for
the reference implementation's 12 facets). With ``(H, g)`` of
:meth:`~wbc.backends.wrench_problem.WrenchProblem.quadratic` the QP handed to the solver is::

    minimise 0.5 x^T H x + g^T x   subject to   (C Z) x <= d - C f_u     (6 variables, 1-2 feet)

The default solver, DAQP (dual active set), was chosen by measurement on 1200 iCub problems
(``python -m benchmarks.wrench_backends``, ``docs/backends.md``): with quadprog it is exact
(f* equal to ~1e-16, every infeasible problem reported, no silent error) and the fastest
(solver alone ~5 us vs ~9 us for quadprog); interior-point and ADMM solvers are 5-25x slower.
Unlike quadprog it also accepts a semidefinite Hessian (``eps = nullspace_reg = 0`` at a
singular configuration).

DAQP is called directly (``daqp.solve``, with its constant arrays built once per contact set),
not through qpsolvers, whose problem conversion and checks cost ~25 us more per step
(``make bench``: ``qp/daqp`` vs ``qp/daqp-qpsolvers``). Same solver, same settings, same
answer; ``direct=False`` routes it through qpsolvers like every other solver.
"""

from __future__ import annotations

import ctypes
import time
import warnings
from collections.abc import Mapping
from typing import Any, ClassVar

import daqp
import numpy as np
import qpsolvers
import scipy.sparse as sp

from wbc.backends.wrench_problem import (
    ConeSolution,
    SolverData,
    WrenchBackend,
    WrenchProblem,
    restrict,
    stationarity,
    with_warnings,
)
from wbc.contacts import Contact, LinearConstraints, stack_linearized
from wbc.exceptions import BackendNotFoundError

__all__ = ["ACCURATE_SETTINGS", "DEFAULT_SOLVER", "DIRECT_SOLVERS", "QPBackend"]

#: Default solver (see the module docstring for why).
DEFAULT_SOLVER = "daqp"

#: Settings passed to iterative solvers so that "found" means accurate: their defaults stop
#: far too early for a controller (OSQP's returned found=True with a primal residual of 8e-2
#: on an iCub QP). Active-set solvers (daqp, quadprog) are exact on their active set.
ACCURATE_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 100_000, "raise_error": False},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 100_000},
    "scs": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100_000},
    "highs": {"primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9},
}

#: Solvers whose qpsolvers interface uses ``initvals`` (the others ignore it or warn).
_WARM_STARTED = frozenset({"daqp", "osqp", "proxqp", "scs"})

#: Solvers that :class:`QPBackend` can call without qpsolvers.
DIRECT_SOLVERS = frozenset({"daqp"})

#: DAQP's exit flags (``daqp.solve``), as its documentation names them.
_DAQP_EXIT_FLAGS = {
    1: "optimal",
    2: "soft optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "initial point overdetermined",
}

#: DAQP's "no lower bound".
_DAQP_NO_BOUND = -1e30

#: Errors qpsolvers and its solvers raise on a problem they cannot handle.
_SOLVER_ERRORS = (qpsolvers.QPError, ValueError, ArithmeticError)


class _Structure:
    """The linearised K of one contact set, its normal-force bound rows (last), and the
    constant arrays of a direct DAQP call."""

    def __init__(self, constraints: LinearConstraints, limit_rows: np.ndarray) -> None:
        self.constraints = LinearConstraints(
            np.ascontiguousarray(np.vstack((constraints.C, limit_rows))),
            np.concatenate((constraints.b, np.zeros(limit_rows.shape[0]))),
        )
        self.limits = limit_rows.shape[0]
        rows = self.constraints.b.size
        self.lower = np.full(rows, _DAQP_NO_BOUND)
        self.sense = np.zeros(rows, dtype=ctypes.c_int)  # 0: an inequality row

    def bound(self, limit_bound: np.ndarray) -> np.ndarray:
        """The right-hand side with the step's normal-force bounds."""
        if not self.limits:
            return self.constraints.b
        bound = self.constraints.b.copy()
        bound[-self.limits :] = limit_bound
        return bound


class QPBackend(WrenchBackend[_Structure]):
    """Momentum QP with inscribed polygonal friction cones, solved by a qpsolvers solver.

    Args:
        solver: A name of ``qpsolvers.available_solvers`` (daqp, quadprog, proxqp, osqp,
            clarabel, highs, scs...).
        n_facets: Sides of the polygon inscribed in each friction disc (integer >= 3).
        eps: One-foot weight of ``||f||^2`` (>= 0).
        nullspace_reg: Two-feet Tikhonov weight of ``||N_A f||^2`` (>= 0), m^2.
        fallback: Failure policy, ``"last_valid"`` or ``"unconstrained"``
            (:mod:`wbc.backends.fallback`).
        warm_start: Start the solver from the previous valid ``f*`` of the same contacts
            (used by daqp, osqp, proxqp and scs). Off by default: the solvers start from the
            centred problem's ``x = 0``, the unconstrained optimum, which measured as good or
            better on smooth iCub sequences (daqp: no change; OSQP: 98 instead of 25
            iterations on average with two feet).
        feasibility_tol: Accepted violation of ``C f <= d`` per N of wrench (>= 0).
        optimality_tol: Accepted relative stationarity residual (>= 0), checked when the
            solver returns duals.
        solver_options: Extra keyword arguments for the solver; they override
            :data:`ACCURATE_SETTINGS`.
        direct: Call the solver without qpsolvers (only for :data:`DIRECT_SOLVERS`). None
            (default): directly when possible; False: always through qpsolvers.

    Raises:
        BackendNotFoundError: ``solver`` is unknown or not installed (the message lists the
            installed ones and how to install a missing one).
        ValueError: An option is out of range, the fallback is unknown, the solver rejects
            ``solver_options``, or ``direct=True`` for a solver that has no direct call.
    """

    name: ClassVar[str] = "qp"

    def __init__(
        self,
        solver: str = DEFAULT_SOLVER,
        n_facets: int = 12,
        eps: float = 1e-7,
        nullspace_reg: float = 1e-9,
        fallback: str = "last_valid",
        warm_start: bool = False,
        feasibility_tol: float = 1e-6,
        optimality_tol: float = 1e-6,
        solver_options: Mapping[str, Any] | None = None,
        direct: bool | None = None,
    ) -> None:
        super().__init__(
            eps=eps,
            nullspace_reg=nullspace_reg,
            fallback=fallback,
            feasibility_tol=feasibility_tol,
            optimality_tol=optimality_tol,
        )
        if solver not in qpsolvers.available_solvers:
            raise BackendNotFoundError(
                f"QP solver {solver!r} is not installed; installed qpsolvers solvers: "
                f"{', '.join(qpsolvers.available_solvers)}. Install a missing one with "
                f"`pip install qpsolvers[{solver}]` (or the solver's own package)"
            )
        if isinstance(n_facets, bool) or not isinstance(n_facets, int) or n_facets < 3:
            raise ValueError(f"n_facets must be an integer >= 3, got {n_facets!r}")
        self.solver = solver
        self.n_facets = n_facets
        self.warm_start = bool(warm_start)
        self.uses_warm_start = self.warm_start and solver in _WARM_STARTED
        self.settings = {**ACCURATE_SETTINGS.get(solver, {}), **(solver_options or {})}
        if direct and solver not in DIRECT_SOLVERS:
            raise ValueError(
                f"direct=True: solver {solver!r} has no direct call; those that have one: "
                f"{', '.join(sorted(DIRECT_SOLVERS))}"
            )
        self.direct = solver in DIRECT_SOLVERS if direct is None else bool(direct)
        self._dense = solver in qpsolvers.dense_solvers
        self._check_settings()

    def _check_settings(self) -> None:
        """Solve a one-variable QP so that bad ``solver_options`` fail here, not at step 1."""
        probe = WrenchProblem(np.zeros(1), np.eye(1), np.eye(1), np.ones(1))
        structure = _Structure(
            LinearConstraints(C=np.ones((1, 1)), b=np.zeros(1)), np.zeros((0, 1))
        )
        data = SolverData(*probe.quadratic(), *restrict(*structure.constraints, probe))
        try:
            self._call(data, structure, None)
        except Exception as exc:  # any error here comes from the user's solver options
            raise ValueError(
                f"solver {self.solver!r} rejected the options {self.settings}: {exc}"
            ) from exc

    def _structure(self, cones: tuple[Contact, ...], limit_rows: np.ndarray) -> _Structure:
        return _Structure(stack_linearized(cones, self.n_facets), limit_rows)

    def _violation(
        self, structure: _Structure, wrenches: np.ndarray, limit_bound: np.ndarray
    ) -> float:
        bound = structure.bound(limit_bound)
        return max(0.0, float(np.max(structure.constraints.C @ wrenches - bound)))

    def _constraints(
        self, structure: _Structure, limit_bound: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        return structure.constraints.C, structure.bound(limit_bound)

    def _solve(
        self,
        structure: _Structure,
        problem: WrenchProblem,
        data: SolverData,
        warm: np.ndarray | None,
        limit_bound: np.ndarray,
    ) -> ConeSolution:
        try:
            return self._call(data, structure, warm)
        except _SOLVER_ERRORS as exc:
            return ConeSolution(None, f"{self.solver} error: {exc}", False, 0, np.nan, 0.0)

    def _call(
        self, data: SolverData, structure: _Structure, warm: np.ndarray | None
    ) -> ConeSolution:
        """One solver call; solver exceptions propagate."""
        start = time.perf_counter()
        hessian, gradient, rows, bound = data
        if self.direct:
            return self._call_daqp(structure, hessian, gradient, rows, bound, warm, start)
        if self._dense:
            qp = qpsolvers.Problem(hessian, gradient, rows, bound)
        else:
            qp = qpsolvers.Problem(sp.csc_matrix(hessian), gradient, sp.csc_matrix(rows), bound)
        setup_time = time.perf_counter() - start
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            solution = qpsolvers.solve_problem(
                qp, solver=self.solver, initvals=warm, **self.settings
            )
        status = _status(solution, caught)
        kkt_residual = np.nan
        if solution.found and solution.x is not None and solution.z is not None:
            kkt_residual = stationarity(hessian, gradient, rows, solution.x, solution.z)
        return ConeSolution(
            x=solution.x,
            status=status,
            solved=bool(solution.found),
            iterations=_iterations(solution.extras),
            stationarity=kkt_residual,
            setup_time=setup_time,
        )

    def _call_daqp(
        self,
        structure: _Structure,
        hessian: np.ndarray,
        gradient: np.ndarray,
        rows: np.ndarray,
        bound: np.ndarray,
        warm: np.ndarray | None,
        start: float,
    ) -> ConeSolution:
        """``daqp.solve`` on ``min 0.5 x^T H x + g^T x`` s.t. ``rows x <= bound``.

        Unlike the qpsolvers path, no ``warnings.catch_warnings`` around it: ``daqp.solve`` is
        compiled (Cython on DAQP's C) and emits no Python warning, it reports everything in
        its exit flag, and the context manager cost ~7 us per step, as much as the solve.
        """
        setup_time = time.perf_counter() - start
        x, _, exitflag, info = daqp.solve(
            hessian,
            gradient,
            rows,
            bound,
            structure.lower,
            structure.sense,
            primal_start=warm,
            **self.settings,
        )
        found = exitflag > 0
        return ConeSolution(
            x=x if found else None,
            status=_DAQP_EXIT_FLAGS.get(exitflag, f"exit flag {exitflag}"),
            solved=found,
            iterations=int(info["iterations"]),
            stationarity=stationarity(hessian, gradient, rows, x, info["lam"]) if found else np.nan,
            setup_time=setup_time,
        )


def _status(solution: qpsolvers.Solution, caught: list[warnings.WarningMessage]) -> str:
    """The solver's status in its own words, with any warning it emitted."""
    extras = solution.extras
    status = extras.get("status")
    if status is None and "info" in extras:
        status = getattr(extras["info"], "status", None)
    text = str(status) if status is not None else ("found" if solution.found else "not found")
    return with_warnings(text, caught)


def _iterations(extras: Mapping[str, Any]) -> int:
    """Iteration count from a qpsolvers ``Solution.extras`` (0 when the solver gives none)."""
    value = extras.get("iter", extras.get("iterations"))
    if value is None and "info" in extras:
        value = getattr(extras["info"], "iter", None)
    return 0 if value is None else int(np.ravel(value)[0])
