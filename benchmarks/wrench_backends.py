"""Per-step cost and reliability of the QP and SOCP backends on iCub states (not a test).

For every backend and solver, a :class:`wbc.backends.Controller` runs the same sequence of
iCub states (see :func:`scenario`: a smooth periodic motion about the standing configuration;
the backends take turns every 50 steps), with both feet and with the left foot only, and
with two friction coefficients (the paper's mu = 1/3, and mu = 0.1 where friction binds).
Measured per step: the backend's ``choose()`` (and, inside it, the solver call alone,
``WrenchDecision.solve_time``) and the whole ``Controller.step``. Reliability:
on the same requests, each solver's ``f*`` is compared with a reference solution of the same
problem (quadprog, an exact dual active-set method, for the QP; Clarabel through cvxpy for the
SOCP), and its reported failures (fallbacks) are counted.

Run::

    .venv/bin/python -m benchmarks.wrench_backends [--steps 500] [--states 100] \\
        [--out reports/bench]

Writes ``wrench_backends.csv`` and ``wrench_qp_solvers.csv`` into ``--out`` and prints the
tables. The machine is noisy: compare
ratios between rows of one run, not absolute times between runs.
"""

from __future__ import annotations

# isort: off
import wbc  # noqa: F401  (first: sets OPENBLAS_NUM_THREADS=1 before numpy is loaded)

# isort: on
import argparse
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import qpsolvers
import scipy.sparse as sp

from benchmarks.files import write_csv
from wbc.backends import Backend, Controller, WrenchDecision, WrenchRequest
from wbc.backends.qp import ACCURATE_SETTINGS, QPBackend
from wbc.backends.socp import SOCPBackend
from wbc.backends.wrench_problem import restrict
from wbc.contacts import RectangularContact, stack_linearized
from wbc.robot import Robot, RobotState, load_robot, standing_configuration
from wbc.tasks import References

QP_SOLVERS = ["daqp", "quadprog", "proxqp", "osqp", "clarabel", "highs", "scs"]
BLOCK = 50


class TimedBackend(Backend):
    """Wraps a backend: times each ``choose()`` and keeps the requests and decisions."""

    def __init__(self, inner: Backend) -> None:
        self.inner = inner
        self.name = inner.name  # type: ignore[misc]
        self.solver = inner.solver
        self.times: list[float] = []
        self.requests: list[WrenchRequest] = []
        self.decisions: list[WrenchDecision] = []

    def reset(self) -> None:
        self.inner.reset()
        self.times.clear()
        self.requests.clear()
        self.decisions.clear()

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        start = time.perf_counter()
        decision = self.inner.choose(request)
        self.times.append(time.perf_counter() - start)
        self.requests.append(request)
        self.decisions.append(decision)
        return decision


@dataclass(frozen=True)
class Case:
    feet: tuple[str, ...]
    mu: float

    @property
    def label(self) -> str:
        return f"{'two feet' if len(self.feet) == 2 else 'one foot'}, mu={self.mu:.3g}"


def scenario(robot: Robot, n_states: int, seed: int) -> tuple[list[RobotState], list[References]]:
    """One period of a smooth motion, sampled at ``n_states`` points (same for every backend).

    Joint velocities ``0.1 sin(w t + phase_j)`` rad/s with random phases, and a CoM reference
    moving on a 2 cm circle about the standing CoM in 2 s (with its acceleration as
    feed-forward): the momentum task then asks for up to ~27 N of horizontal force, so that
    friction binds with mu = 0.1 (capacity ~32 N). Consecutive steps are close, as in a
    controller, so warm starts are meaningful.
    """
    rng = np.random.default_rng(seed)
    model = robot.model
    q = standing_configuration(model)
    phases = rng.uniform(0.0, 2.0 * np.pi, model.nv - 6)
    period = 2.0  # s
    omega = 2.0 * np.pi / period
    states, references = [], []
    for k in range(n_states):
        t = period * k / n_states
        velocity = np.zeros(model.nv)
        velocity[6:] = 0.1 * np.sin(omega * t + phases)
        state = model.snapshot(q, velocity)
        offset = 0.02 * np.array([np.cos(omega * t), np.sin(omega * t), 0.0])
        states.append(state)
        references.append(
            References.hold(state.com + offset, state.s)._replace(
                com_acceleration=-(omega**2) * offset
            )
        )
    return states, references


def run(
    robot: Robot,
    backends: dict[tuple[str, str], Backend],
    case: Case,
    states: list[RobotState],
    references: list[References],
    steps: int,
) -> dict[tuple[str, str], tuple[TimedBackend, list[float]]]:
    """Run ``steps`` controller steps per backend, cycling through the states.

    The backends take turns every :data:`BLOCK` steps (so that the machine's load changes
    affect them alike while each keeps its caches warm within a block).
    """
    cones = {
        name: RectangularContact(mu=case.mu, x=foot.x, y=foot.y)
        for name, foot in robot.config.feet.items()
    }
    timed = {key: TimedBackend(backend) for key, backend in backends.items()}
    controllers = {key: Controller(robot.model, backend, cones) for key, backend in timed.items()}
    measured = {foot: np.zeros(6) for foot in robot.model.foot_names}
    for controller in controllers.values():  # warm-up: builds, compiles and caches
        for state, reference in zip(states[:5], references[:5], strict=True):
            controller.step(state, measured, reference, case.feet, dt=0.001)
        controller.reset()
    step_times: dict[tuple[str, str], list[float]] = {key: [] for key in backends}
    for first in range(0, steps, BLOCK):
        for key, controller in controllers.items():
            for k in range(first, min(first + BLOCK, steps)):
                state, reference = states[k % len(states)], references[k % len(references)]
                start = time.perf_counter()
                controller.step(state, measured, reference, case.feet, dt=0.001)
                step_times[key].append(time.perf_counter() - start)
    return {key: (timed[key], step_times[key]) for key in backends}


def compare(decisions: list[WrenchDecision], reference: list[WrenchDecision]) -> tuple[int, float]:
    """Steps where only one of the two fell back, and the largest relative difference of f*
    over the steps where both used their solver."""
    mismatched, deviation = 0, 0.0
    for mine, ref in zip(decisions, reference, strict=True):
        if bool(mine.fallback) != bool(ref.fallback):
            mismatched += 1
        elif not mine.fallback:
            scale = max(1.0, float(np.max(np.abs(ref.wrenches))))
            deviation = max(deviation, float(np.max(np.abs(mine.wrenches - ref.wrenches))) / scale)
    return mismatched, deviation


def friction_active(request: WrenchRequest, wrenches: np.ndarray, polygon: bool) -> bool:
    """Whether a friction constraint is active at ``wrenches`` (a polygon facet for the QP,
    the exact cone for the SOCP), within 1e-6 per N."""
    tol = 1e-6 * max(1.0, float(np.max(np.abs(wrenches))))
    for k, cone in enumerate(request.contacts.contacts):
        wrench = wrenches[6 * k : 6 * k + 6]
        if polygon:
            rows = cone.linearized()
            margin = float(np.min(rows.b[:-7] - rows.C[:-7] @ wrench))
        else:
            margin = float(cone.margins(wrench).friction)
        if margin <= tol:
            return True
    return False


def pushed(request: WrenchRequest, factor: float) -> WrenchRequest:
    """The same request with the horizontal momentum-rate demand multiplied by ``factor``."""
    rate = request.momentum.rate * np.array([factor, factor, 1.0, 1.0, 1.0, 1.0])
    return request._replace(momentum=request.momentum._replace(rate=rate))


def raw_solver_times(requests: list[WrenchRequest], solvers: list[str]) -> dict[str, list[float]]:
    """The solvers' own time (``qpsolvers.Solution.solve_time``: without the conversions done by
    qpsolvers and without the backend's checks) on the requests' QPs."""
    qps = []
    for request in requests:
        problem = QPBackend().problem(request)
        hessian, gradient = problem.quadratic()
        polygon = stack_linearized(request.contacts.contacts)
        rows, bound = restrict(polygon.C, polygon.b, problem)
        qps.append((hessian, gradient, rows, bound))
    times: dict[str, list[float]] = {solver: [] for solver in solvers}
    for solver in solvers:
        settings = ACCURATE_SETTINGS.get(solver, {})
        dense = solver in qpsolvers.dense_solvers
        for hessian, gradient, rows, bound in qps:
            if not dense:
                hessian, rows = sp.csc_matrix(hessian), sp.csc_matrix(rows)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                solution = qpsolvers.solve_problem(
                    qpsolvers.Problem(hessian, gradient, rows, bound), solver=solver, **settings
                )
            times[solver].append(solution.solve_time)
    return times


def head_to_head(
    requests: list[WrenchRequest], solvers: list[str], rounds: int = 3
) -> list[dict[str, object]]:
    """Every QP solver on the same requests.

    Each solver runs all the requests in a row (as in a controller, which calls one solver);
    ``rounds`` rounds with the solver order rotated spread the machine's load changes. The
    decisions of the first round are checked.

    Returns one row per solver: choose() median and p99, the solver call inside it (over all
    rounds) and the solver's own time (:func:`raw_solver_times`), reported failures,
    disagreements with quadprog on whether a solution exists, the largest relative deviation
    from quadprog's f* where both solved, and "silent" errors:
    answers reported as solved that violate the polygon by more than 1e-6 per N (the
    backends' acceptance tolerance) or deviate from quadprog by more than 1e-5 per N.
    """
    backends = {solver: QPBackend(solver=solver) for solver in solvers}
    times: dict[str, list[float]] = {solver: [] for solver in solvers}
    solve_times: dict[str, list[float]] = {solver: [] for solver in solvers}
    decisions: dict[str, list[WrenchDecision]] = {solver: [] for solver in solvers}
    for round_ in range(rounds):
        for solver in solvers[round_:] + solvers[:round_]:
            for request in requests:
                start = time.perf_counter()
                decision = backends[solver].choose(request)
                times[solver].append(time.perf_counter() - start)
                solve_times[solver].append(decision.solve_time)
                if round_ == 0:
                    decisions[solver].append(decision)
    raw = raw_solver_times(requests, solvers)
    rows = []
    for solver in solvers:
        silent = 0
        pairs = zip(requests, decisions[solver], decisions["quadprog"], strict=True)
        for request, mine, ref in pairs:
            if mine.fallback:
                continue
            rows_k = stack_linearized(request.contacts.contacts)
            scale = max(1.0, float(np.max(np.abs(mine.wrenches))))
            violation = float(np.max(rows_k.C @ mine.wrenches - rows_k.b)) / scale
            deviation = (
                float(np.max(np.abs(mine.wrenches - ref.wrenches))) / scale
                if not ref.fallback
                else 0.0
            )
            silent += violation > 1e-6 or deviation > 1e-5
        mismatched, deviation = compare(decisions[solver], decisions["quadprog"])
        rows.append(
            {
                "solver": solver,
                "requests": len(requests),
                "choose_median_us": round(float(np.median(times[solver])) * 1e6, 1),
                "choose_p99_us": round(float(np.percentile(times[solver], 99)) * 1e6, 1),
                "solve_median_us": round(float(np.median(solve_times[solver])) * 1e6, 1),
                "raw_solver_median_us": round(float(np.median(raw[solver])) * 1e6, 1),
                "failures": sum(bool(d.fallback) for d in decisions[solver]),
                "mismatch_vs_quadprog": mismatched,
                "max_rel_dev_vs_quadprog": f"{deviation:.1e}",
                "silent_errors": silent,
            }
        )
    return rows


def _print_table(rows: list[dict[str, object]], columns: list[tuple[str, str, int]]) -> None:
    """Print ``rows`` as a text table; columns are ``(key, header, width)``, a negative width
    right-aligns."""

    def cell(value: object, width: int) -> str:
        return f"{value!s:>{-width}}" if width < 0 else f"{value!s:{width}}"

    header = " ".join(cell(title, width) for _, title, width in columns)
    print(header)
    print("-" * len(header))
    for row in rows:
        print(" ".join(cell(row[key], width) for key, _, width in columns))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="timed steps per row")
    parser.add_argument("--states", type=int, default=100, help="states per motion period")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("reports/bench"), help="output folder")
    args = parser.parse_args()
    report = args.out / "wrench_backends.csv"
    duel_report = args.out / "wrench_qp_solvers.csv"

    robot = load_robot("iCubGazeboV2_5")
    states, references = scenario(robot, args.states, args.seed)
    # (backend, row label) -> constructor arguments
    specs: dict[tuple[str, str], dict[str, object]] = {
        ("qp", s): {"solver": s} for s in QP_SOLVERS if s in qpsolvers.available_solvers
    }
    specs["qp", "daqp/warm"] = {"solver": "daqp", "warm_start": True}
    specs["qp", "osqp/warm"] = {"solver": "osqp", "warm_start": True}
    specs["socp", "clarabel"] = {"solver": "clarabel"}
    specs["socp", "cvxpy"] = {"solver": "cvxpy"}
    classes: dict[str, type[Backend]] = {"qp": QPBackend, "socp": SOCPBackend}
    references_of = {"qp": "quadprog", "socp": "cvxpy"}
    cases = [Case(feet, mu) for feet in (("left", "right"), ("left",)) for mu in (1 / 3, 0.1)]

    rows = []
    recorded: list[WrenchRequest] = []
    for case in cases:
        backends = {key: classes[key[0]](**options) for key, options in specs.items()}
        results = run(robot, backends, case, states, references, args.steps)
        recorded += results["qp", "quadprog"][0].requests[: args.states]
        for (name, solver), (timed, step_times) in results.items():
            reference = results[name, references_of[name]][0].decisions
            mismatched, deviation = compare(timed.decisions, reference)
            choose_us = 1e6 * np.array(timed.times)
            solve_us = 1e6 * np.array([d.solve_time for d in timed.decisions])
            step_us = 1e6 * np.array(step_times)
            rows.append(
                {
                    "backend": name,
                    "solver": solver,
                    "feet": len(case.feet),
                    "mu": round(case.mu, 4),
                    "steps": args.steps,
                    "choose_median_us": round(float(np.median(choose_us)), 1),
                    "choose_p99_us": round(float(np.percentile(choose_us, 99)), 1),
                    "solve_median_us": round(float(np.median(solve_us)), 1),
                    "iterations_mean": round(
                        float(np.mean([d.iterations for d in timed.decisions])), 1
                    ),
                    "step_median_us": round(float(np.median(step_us)), 1),
                    "step_p99_us": round(float(np.percentile(step_us, 99)), 1),
                    "fallbacks": sum(bool(d.fallback) for d in timed.decisions),
                    "friction_active": sum(
                        friction_active(r, d.wrenches, name == "qp")
                        for r, d in zip(timed.requests, timed.decisions, strict=True)
                    ),
                    "fallback_mismatch_vs_ref": mismatched,
                    "max_rel_dev_vs_ref": f"{deviation:.1e}",
                    "statuses": ";".join(sorted({d.status[:40] for d in timed.decisions})),
                }
            )

    write_csv(report, rows, list(rows[0]))

    _print_table(
        rows,
        [
            ("backend", "backend", 7),
            ("solver", "solver", 10),
            ("feet", "feet", -4),
            ("mu", "mu", -6),
            ("choose_median_us", "choose med", -10),
            ("choose_p99_us", "p99", -8),
            ("solve_median_us", "solve med", -9),
            ("iterations_mean", "iters", -5),
            ("step_median_us", "step med", -9),
            ("step_p99_us", "p99", -8),
            ("friction_active", "fric", -4),
            ("fallbacks", "fallb", -5),
            ("fallback_mismatch_vs_ref", "mism", -4),
            ("max_rel_dev_vs_ref", "dev vs ref", -10),
        ],
    )
    print(
        f"\ntimes in us (median, p99); {args.steps} steps per row, {args.states} states per "
        "period. iters: mean solver iterations (0: not reported); fric: steps with an active "
        "friction facet (QP) or cone (SOCP); fallb: fallbacks; mism: steps where only one of "
        "the solver and the reference (quadprog for qp, cvxpy for socp) fell back; dev vs ref: "
        "max |f - f_ref| / max(1, |f_ref|)."
    )

    solvers = [s for s in QP_SOLVERS if s in qpsolvers.available_solvers]
    stress = recorded + [pushed(r, factor) for factor in (2.0, 4.0) for r in recorded]
    duel = head_to_head(stress, solvers)
    write_csv(duel_report, duel, list(duel[0]))
    print(
        f"\nQP solvers head to head on {len(stress)} requests (the recorded ones, and the same "
        "with 2x and 4x the horizontal demand):"
    )
    _print_table(
        duel,
        [
            ("solver", "solver", 9),
            ("choose_median_us", "choose med", -10),
            ("choose_p99_us", "p99", -8),
            ("solve_median_us", "solve med", -9),
            ("raw_solver_median_us", "raw solver", -10),
            ("failures", "failures", -8),
            ("mismatch_vs_quadprog", "mismatch", -8),
            ("max_rel_dev_vs_quadprog", "dev vs quadprog", -15),
            ("silent_errors", "silent", -6),
        ],
    )
    print(f"\nwrote {report} and {duel_report}")


if __name__ == "__main__":
    main()
