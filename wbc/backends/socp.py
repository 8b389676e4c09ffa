"""The momentum-QP problem with the exact friction cones: a second-order cone program.

Same least-squares problem as the QP backend (:mod:`wbc.backends.wrench_problem`), but each
contact keeps ``||(f_x, f_y)|| <= mu f_z`` exactly (:meth:`RectangularContact.exact`: the 7
normal, CoP and torsion rows plus one second-order cone per foot), so no admissible wrench is
cut away by a polygon. In the reduced variable ``x``::

    minimise 0.5 x^T H x + g^T x
    subject to  s = (r - M f_u) - (M Z) x  in  R_+^(7 nc) x SOC(3)^nc,   M = [G; A_soc]

Two solvers:

* ``"clarabel"`` (default): Clarabel called directly. Per active-contact set one
  ``clarabel.DefaultSolver`` is built on the first step, with a sparsity pattern fixed by the
  structure (``P`` dense upper triangle, ``M Z`` from :func:`basis_pattern`, explicit zeros
  kept); every later step only updates its ``P``, ``q``, ``A``, ``b`` values in place
  (``DefaultSolver.update``), so no symbolic work is repeated. Clarabel is an interior-point
  method: it does not warm start.
* ``"cvxpy"``: the identical problem written in cvxpy with parameters (DPP), compiled once per
  active-contact set and re-solved with Clarabel through cvxpy. A slow reference, to check the
  direct formulation.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import clarabel
import numpy as np
import scipy.sparse as sp

from wbc.backends.base import BackendError
from wbc.backends.wrench_problem import (
    ConeSolution,
    SolverData,
    WrenchBackend,
    WrenchProblem,
    basis_pattern,
    stationarity,
    with_warnings,
)
from wbc.contacts import Contact, ExactConstraints, stack_exact, stacked_violation
from wbc.exceptions import BackendNotFoundError

__all__ = ["SOCP_SOLVERS", "SOCPBackend"]

#: Solver names accepted by :class:`SOCPBackend`.
SOCP_SOLVERS: tuple[str, ...] = ("clarabel", "cvxpy")

#: Clarabel settings that must stay off: they change the problem's layout, which forbids
#: updating the data of a persistent solver.
_LAYOUT_SETTINGS = ("presolve_enable", "input_sparse_dropzeros", "chordal_decomposition_enable")


@dataclass
class _Structure:
    """What one active-contact set needs; the solver object is built at its first step.

    Attributes:
        exact: The exact constraints on the stacked wrenches, the normal-force bound rows
            last among the linear rows ``G``.
        matrix: ``M = [G; A_soc]``, shape (m, n_f).
        bound: ``r = [h; b_soc]``, shape (m,).
        contacts: The contacts (the check of ``f*`` against the same K).
        solver: ``clarabel.DefaultSolver`` or ``_CvxpyProblem`` (None before the first step).
    """

    exact: ExactConstraints
    matrix: np.ndarray
    bound: np.ndarray
    contacts: tuple[Contact, ...]
    limit_rows: np.ndarray
    solver: Any = field(default=None)

    def with_limits(self, limit_bound: np.ndarray) -> np.ndarray:
        """``r`` with the step's normal-force bounds (the last linear rows)."""
        limits = self.limit_rows.shape[0]
        if not limits:
            return self.bound
        bound = self.bound.copy()
        start = self.exact.h.size - limits
        bound[start : start + limits] = limit_bound
        return bound


class SOCPBackend(WrenchBackend[_Structure]):
    """Momentum QP with exact friction cones, solved by Clarabel (directly or via cvxpy).

    Args:
        solver: ``"clarabel"`` (direct, fast) or ``"cvxpy"`` (parametrised reference).
        eps: One-foot weight of ``||f||^2`` (>= 0).
        nullspace_reg: Two-feet Tikhonov weight of ``||N_A f||^2`` (>= 0), m^2.
        fallback: Failure policy, ``"last_valid"`` or ``"unconstrained"``
            (:mod:`wbc.backends.fallback`).
        feasibility_tol: Accepted violation of K per N of wrench (>= 0).
        optimality_tol: Accepted relative stationarity residual (>= 0; checked with Clarabel's
            duals for ``"clarabel"``, not available through cvxpy).
        solver_options: Clarabel settings (``clarabel.DefaultSettings`` attributes, e.g.
            ``tol_gap_abs``), for both solvers (cvxpy forwards them to Clarabel).

    Raises:
        BackendNotFoundError: Unknown solver, or cvxpy (with Clarabel) is not installed.
        ValueError: An option is out of range, the fallback is unknown, or a Clarabel setting
            is unknown or would forbid data updates.
    """

    name: ClassVar[str] = "socp"

    def __init__(
        self,
        solver: str = "clarabel",
        eps: float = 1e-7,
        nullspace_reg: float = 1e-9,
        fallback: str = "last_valid",
        feasibility_tol: float = 1e-6,
        optimality_tol: float = 1e-6,
        solver_options: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(
            eps=eps,
            nullspace_reg=nullspace_reg,
            fallback=fallback,
            feasibility_tol=feasibility_tol,
            optimality_tol=optimality_tol,
        )
        if solver not in SOCP_SOLVERS:
            raise BackendNotFoundError(
                f"unknown SOCP solver {solver!r}; available: {', '.join(SOCP_SOLVERS)}"
            )
        self.solver = solver
        self.solver_options = dict(solver_options or {})
        self._settings = _clarabel_settings(self.solver_options)
        if solver == "cvxpy":
            self._cvxpy = _import_cvxpy()

    def _structure(self, cones: tuple[Contact, ...], limit_rows: np.ndarray) -> _Structure:
        contact_rows = stack_exact(cones)
        exact = contact_rows._replace(
            G=np.vstack([contact_rows.G, limit_rows]),
            h=np.concatenate([contact_rows.h, np.zeros(limit_rows.shape[0])]),
        )
        return _Structure(
            exact=exact,
            matrix=np.vstack([exact.G, exact.A_soc]),
            bound=np.concatenate([exact.h, exact.b_soc]),
            contacts=cones,
            limit_rows=limit_rows,
        )

    def _violation(
        self, structure: _Structure, wrenches: np.ndarray, limit_bound: np.ndarray
    ) -> float:
        # K's rows and cones: the contacts' margins; then the normal-force bounds
        violation = stacked_violation(structure.contacts, wrenches)
        if limit_bound.size:
            violation = max(violation, float(np.max(structure.limit_rows @ wrenches - limit_bound)))
        return violation

    def _constraints(
        self, structure: _Structure, limit_bound: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        return structure.matrix, structure.with_limits(limit_bound)

    def _solve(
        self,
        structure: _Structure,
        problem: WrenchProblem,
        data: SolverData,
        warm: np.ndarray | None,
        limit_bound: np.ndarray,
    ) -> ConeSolution:
        if self.solver == "clarabel":
            return self._solve_clarabel(structure, data)
        return self._solve_cvxpy(structure, problem, limit_bound)

    # ------------------------------------------------------------------ Clarabel, direct
    def _solve_clarabel(self, structure: _Structure, data: SolverData) -> ConeSolution:
        start = time.perf_counter()
        hessian, gradient, rows, bound = data
        if structure.solver is None:
            structure.solver = _ClarabelProblem(structure, hessian, rows, self._settings)
        handle: _ClarabelProblem = structure.solver
        data = {"P": hessian[handle.p_rows, handle.p_cols], "q": gradient, "b": bound}
        if not handle.fixed_rows:
            data["A"] = rows[handle.a_rows, handle.a_cols]
        handle.solver.update(**data)
        setup_time = time.perf_counter() - start
        result = handle.solver.solve()
        x = np.asarray(result.x)
        return ConeSolution(
            x=x,
            status=str(result.status),
            solved=result.status == clarabel.SolverStatus.Solved,
            iterations=int(result.iterations),
            stationarity=stationarity(hessian, gradient, rows, x, np.asarray(result.z)),
            setup_time=setup_time,
        )

    # ------------------------------------------------------------------ cvxpy reference
    def _solve_cvxpy(
        self, structure: _Structure, problem: WrenchProblem, limit_bound: np.ndarray
    ) -> ConeSolution:
        cp = self._cvxpy
        start = time.perf_counter()
        if structure.solver is None:
            structure.solver = _CvxpyProblem(cp, structure.exact, problem)
        handle: _CvxpyProblem = structure.solver
        handle.set(problem, structure.with_limits(limit_bound)[: structure.exact.h.size])
        setup_time = time.perf_counter() - start
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                handle.problem.solve(solver=cp.CLARABEL, **self.solver_options)
        except cp.SolverError as exc:
            return ConeSolution(None, f"cvxpy error: {exc}", False, 0, np.nan, setup_time)
        stats = handle.problem.solver_stats
        return ConeSolution(
            x=handle.x.value,
            status=with_warnings(str(handle.problem.status), caught),
            solved=handle.problem.status == cp.OPTIMAL,
            iterations=int(stats.num_iters or 0) if stats is not None else 0,
            stationarity=np.nan,
            setup_time=setup_time,
        )


class _ClarabelProblem:
    """A persistent Clarabel solver for one active-contact set, with its fixed pattern.

    ``p_rows, p_cols`` (``a_rows, a_cols``) index the dense ``H`` (``M Z``) in the order of the
    CSC values of ``P`` (``A``), so ``H[p_rows, p_cols]`` is a full data update. With one
    foot ``Z = 1`` at every step (:mod:`~wbc.backends.wrench_problem`), so ``A = M`` is
    fixed (``fixed_rows``) and only ``P``, ``q`` and ``b`` are updated.
    """

    def __init__(
        self,
        structure: _Structure,
        hessian: np.ndarray,
        rows: np.ndarray,
        settings: clarabel.DefaultSettings,
    ) -> None:
        nx = hessian.shape[0]
        size = structure.matrix.shape[1]
        self.p_rows, self.p_cols = _csc_order(np.triu(np.ones((nx, nx), dtype=bool)))
        pattern = (structure.matrix != 0) @ basis_pattern(size)
        self.a_rows, self.a_cols = _csc_order(pattern)
        p_matrix = _csc(hessian, self.p_rows, self.p_cols)
        a_matrix = _csc(rows, self.a_rows, self.a_cols)
        self.fixed_rows = size <= 6
        cones = [clarabel.NonnegativeConeT(structure.exact.G.shape[0])]
        cones += [clarabel.SecondOrderConeT(d) for d in structure.exact.cone_sizes]
        self.solver = clarabel.DefaultSolver(
            p_matrix, np.zeros(nx), a_matrix, np.zeros(rows.shape[0]), cones, settings
        )
        if not self.solver.is_data_update_allowed():
            raise BackendError("Clarabel refuses data updates with the backend's settings")


class _CvxpyProblem:
    """The parametrised (DPP) cvxpy problem of one active-contact set."""

    def __init__(self, cp: Any, exact: ExactConstraints, problem: WrenchProblem) -> None:
        size, nx = problem.basis.shape
        self.x = cp.Variable(nx)
        self.cost_matrix = cp.Parameter(problem.cost_matrix.shape)
        self.cost_vector = cp.Parameter(problem.cost_vector.shape)
        self.offset = cp.Parameter(size)
        self.basis = cp.Parameter((size, nx))
        self.linear_bound = cp.Parameter(exact.h.size)
        wrenches = self.offset + self.basis @ self.x
        slack = exact.b_soc - exact.A_soc @ wrenches
        constraints = [exact.G @ wrenches <= self.linear_bound]
        start = 0
        for dimension in exact.cone_sizes:
            constraints.append(cp.SOC(slack[start], slack[start + 1 : start + dimension]))
            start += dimension
        objective = cp.sum_squares(self.cost_matrix @ self.x + self.cost_vector)
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        if not self.problem.is_dpp():
            raise BackendError("the cvxpy wrench problem is not DPP: it would recompile")

    def set(self, problem: WrenchProblem, linear_bound: np.ndarray) -> None:
        """Load one step's data into the parameters (``linear_bound``: ``h`` of the linear
        rows, with the step's normal-force bounds)."""
        self.linear_bound.value = linear_bound
        self.cost_matrix.value = problem.cost_matrix
        self.cost_vector.value = problem.cost_vector
        self.offset.value = problem.offset
        self.basis.value = problem.basis


def _csc_order(pattern: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the ``True`` entries of ``pattern``, column by column."""
    cols, rows = np.nonzero(pattern.T)
    return rows, cols


def _csc(dense: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> sp.csc_matrix:
    """CSC matrix holding ``dense`` on the pattern ``(rows, cols)``, zeros kept explicitly."""
    counts = np.bincount(cols, minlength=dense.shape[1])
    indptr = np.concatenate([[0], np.cumsum(counts)])
    return sp.csc_matrix((dense[rows, cols], rows, indptr), shape=dense.shape)


def _clarabel_settings(options: Mapping[str, Any]) -> clarabel.DefaultSettings:
    """Clarabel settings for persistent data updates, plus the user's options."""
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for name in _LAYOUT_SETTINGS:
        setattr(settings, name, False)
    for name, value in options.items():
        if name in _LAYOUT_SETTINGS and value:
            raise ValueError(
                f"Clarabel setting {name}=True is not supported: it forbids updating the "
                "data of the persistent solver"
            )
        if not hasattr(settings, name):
            raise ValueError(f"unknown Clarabel setting {name!r}")
        try:
            setattr(settings, name, value)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"invalid Clarabel setting {name}={value!r}: {exc}") from exc
    return settings


def _import_cvxpy() -> Any:
    """cvxpy, or BackendNotFoundError when it (or its Clarabel interface) is missing."""
    try:
        import cvxpy as cp
    except ImportError as exc:
        raise BackendNotFoundError(
            f"solver 'cvxpy' needs cvxpy ({exc}); install it with `pip install cvxpy`"
        ) from exc
    if cp.CLARABEL not in cp.installed_solvers():
        raise BackendNotFoundError(
            "solver 'cvxpy' solves with Clarabel through cvxpy; install it with "
            f"`pip install clarabel` (cvxpy solvers installed: {cp.installed_solvers()})"
        )
    return cp
