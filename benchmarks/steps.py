"""Per-control-step cost of every backend, measured side by side with the PlaCo peer.

One *cell* is one model x one backend configuration x one support. Every cell has its own
:class:`wbc.backends.Controller` (its own backend state: warm starts, integrators) and cycles
through the states of its :class:`~benchmarks.cases.BenchCase`. A timed step is::

    t0; state = RobotModel.snapshot(q, v); t1; Controller.step(state, ...); t2

``dynamics = t1 - t0`` (the pinocchio terms), ``controller = t2 - t1``, ``total = t2 - t0``,
and, from the step's diagnostics, ``build`` and ``solve`` (the backend's problem build and
solver call) and ``torque`` (contact stacking, momentum task, the eq. 23 map and the torques).

Cells run in blocks of ``block`` steps, round-robin: each round runs one block of every cell
of every model, in an order rotated every round, and each cell's block right after a block of
the peer on the same model and support, so that the two blocks a ratio compares are
milliseconds apart (a round takes seconds, and this machine's speed drifts within seconds).
A cell's ``peer_*`` columns and ratios are of the peer blocks paired with it; the README's
peer table is of all of them. Warm-up steps run first and are discarded.

The first ``block_warmup`` steps of every block (wbc's and the peer's) run on cold caches:
they follow a ``gc.collect()`` and the blocks of the other cells. Measured on this machine,
the first step of a block costs about 4x the median, and at one step in a hundred it alone
set the p99 of the whole cell. These steps are kept apart: their median is the ``first_step``
column, and every other statistic is over the steps after them.
"""

from __future__ import annotations

import functools
import gc
import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np

from benchmarks.cases import SUPPORTS, BenchCase, make_case
from benchmarks.floor import FLOOR, SharedPathFloor
from benchmarks.peer import PlacoPeer
from wbc.backends import Backend, Controller, make_backend
from wbc.contacts import RectangularContact
from wbc.exceptions import BackendNotFoundError
from wbc.robot import Robot, load_robot
from wbc.scenario import ContactParameters

__all__ = [
    "COLUMNS",
    "DEFAULT_MODELS",
    "BackendSpec",
    "StepSettings",
    "default_specs",
    "measure_steps",
]

#: The paper's iCub (23 joints) and the whole iCub (32 joints).
DEFAULT_MODELS = ("iCubGazeboV2_5", "iCubGazeboV2_5_full")

#: Columns of ``bench.csv``, in order. Times are in microseconds.
COLUMNS = (
    "model",
    "n_joints",
    "nv",
    "support",
    "backend",
    "solver",
    "samples",
    "first_step_median_us",
    "median_us",
    "p99_us",
    "max_us",
    "dynamics_median_us",
    "build_median_us",
    "solve_median_us",
    "torque_median_us",
    "other_median_us",
    "controller_median_us",
    "controller_p99_us",
    "backend_median_us",
    "backend_p99_us",
    "fallbacks",
    "peer_first_step_median_us",
    "peer_median_us",
    "peer_p99_us",
    "peer_max_us",
    "peer_solve_median_us",
    "peer_solve_p99_us",
    "peer_solve_max_us",
    "peer_kinematics_median_us",
    "peer_failures",
    "ratio_to_peer",
    "ratio_to_peer_p10",
    "ratio_to_peer_p90",
    "controller_ratio_to_peer",
    "backend_ratio_to_peer",
)

NO_SOLVER = "-"
"""The ``solver`` column of a backend without a solver (jerk)."""


@dataclass(frozen=True)
class BackendSpec:
    """One backend configuration.

    Attributes:
        backend: Registered backend name.
        solver: Solver name (:data:`NO_SOLVER` for the jerk backend).
        options: Keyword options of :func:`wbc.backends.make_backend`.
    """

    backend: str
    solver: str
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """``backend/solver`` or ``backend``."""
        return self.backend if self.solver == NO_SOLVER else f"{self.backend}/{self.solver}"


def default_specs() -> list[BackendSpec]:
    """qp with every installed qpsolvers solver (the default one first; a solver that the
    backend calls directly also through qpsolvers, as ``SOLVER-qpsolvers``), socp (clarabel
    direct and through cvxpy), jerk, and the shared-path floor (:mod:`benchmarks.floor`)."""
    import qpsolvers

    from wbc.backends.qp import DEFAULT_SOLVER, DIRECT_SOLVERS

    solvers = sorted(qpsolvers.available_solvers, key=lambda s: (s != DEFAULT_SOLVER, s))
    specs = []
    for solver in solvers:
        specs.append(BackendSpec("qp", solver, {"solver": solver}))
        if solver in DIRECT_SOLVERS:
            specs.append(
                BackendSpec("qp", f"{solver}-qpsolvers", {"solver": solver, "direct": False})
            )
    specs += [BackendSpec("socp", s, {"solver": s}) for s in ("clarabel", "cvxpy")]
    specs.append(BackendSpec("jerk", NO_SOLVER))
    specs.append(BackendSpec(FLOOR, NO_SOLVER))
    return specs


def make_cell_backend(spec: BackendSpec) -> Backend:
    """The backend of a spec: a registered one, or the bench's :data:`~benchmarks.floor.FLOOR`."""
    if spec.backend == FLOOR:
        return SharedPathFloor()
    return make_backend(spec.backend, **spec.options)


@dataclass(frozen=True)
class StepSettings:
    """How the per-step benchmark runs.

    Attributes:
        warmup: Discarded steps per cell (and per peer case) before timing.
        repetitions: Steps per cell in the timed rounds (rounded up to whole blocks), the
            cold first steps of the blocks included.
        block: Steps per block.
        block_warmup: First steps of every block kept apart as cold-cache steps (>= 0,
            < ``block``); the statistics are over the others.
        n_states: Distinct states per case (cycled).
        velocity_std: Joint-velocity standard deviation of the states, rad/s.
        seed: Seed of the states.
        dt: Control period passed to the controllers, s.
        supports: Supports to measure.
    """

    warmup: int = 200
    repetitions: int = 2000
    block: int = 100
    block_warmup: int = 1
    n_states: int = 64
    velocity_std: float = 0.05
    seed: int = 0
    dt: float = 0.01
    supports: tuple[str, ...] = tuple(SUPPORTS)

    def __post_init__(self) -> None:
        if not 0 <= self.block_warmup < self.block:
            raise ValueError(
                f"block_warmup must be in [0, block = {self.block}), got {self.block_warmup}"
            )

    @property
    def rounds(self) -> int:
        """Number of rounds of blocks."""
        return max(1, math.ceil(self.repetitions / self.block))


@dataclass
class _Samples:
    """Per-step times (s) of one cell."""

    dynamics: list[float] = field(default_factory=list)
    controller: list[float] = field(default_factory=list)
    build: list[float] = field(default_factory=list)
    solve: list[float] = field(default_factory=list)
    torque: list[float] = field(default_factory=list)
    first_step: list[float] = field(default_factory=list)
    fallbacks: int = 0
    statuses: Counter[str] = field(default_factory=Counter)


@dataclass
class _Cell:
    spec: BackendSpec
    case: BenchCase
    controller: Controller
    samples: _Samples = field(default_factory=_Samples)
    cursor: int = 0
    measured: dict[str, np.ndarray] = field(init=False)

    def __post_init__(self) -> None:
        self.measured = dict(self.case.measured)

    def run(self, robot: Robot, n: int, dt: float, keep: bool, cold: int = 0) -> None:
        """Run ``n`` steps; record them when ``keep`` (the first ``cold`` as cold steps).

        Each step's measured wrenches are the previous step's ``f*`` (the case's static split
        at the first step), as a rigid contact would report them: held at the static split,
        the jerk law's null-space term drifts ``xi`` into the tanh tails (with two feet ~80 %
        of 2400 steps saturated), a regime no closed-loop run reaches.
        """
        case, controller, samples = self.case, self.controller, self.samples
        snapshot, step = robot.model.snapshot, controller.step
        measured, reference, active = self.measured, case.reference, case.active
        clock = time.perf_counter
        gc.collect()
        for j in range(n):
            i = self.cursor % case.n_states
            q, v = case.qs[i], case.vs[i]
            time_s = self.cursor * dt
            self.cursor += 1
            t0 = clock()
            state = snapshot(q, v)
            t1 = clock()
            output = step(state, measured, reference, active, dt, time_s)
            t2 = clock()
            measured.update(output.wrenches)
            if not keep:
                continue
            d = output.diagnostics
            samples.fallbacks += d.fallback  # every step's, the cold ones' too
            samples.statuses[d.status] += 1
            if j < cold:
                samples.first_step.append(t2 - t0)
                continue
            samples.dynamics.append(t1 - t0)
            samples.controller.append(t2 - t1)
            samples.build.append(d.build_time)
            samples.solve.append(d.solve_time)
            samples.torque.append(d.torque_time)


def foot_cones(
    robot: Robot, contacts: ContactParameters | None = None
) -> dict[str, RectangularContact]:
    """K of every foot with the paper's contact parameters (those of the shipped scenarios)."""
    c = contacts or ContactParameters()
    return {
        name: RectangularContact(mu=c.mu, mu_z=c.mu_z, fz_min=c.fz_min, x=foot.x, y=foot.y)
        for name, foot in robot.config.feet.items()
    }


def _us(values: Sequence[float] | np.ndarray, stat: str) -> float:
    array = np.asarray(values, dtype=float)
    if array.size == 0:
        return float("nan")
    if stat == "median":
        return float(np.median(array) * 1e6)
    if stat == "p99":
        return float(np.percentile(array, 99) * 1e6)
    return float(array.max() * 1e6)


def _row(model_name: str, robot: Robot, cell: _Cell) -> dict[str, Any]:
    s = cell.samples
    dynamics, controller = np.asarray(s.dynamics), np.asarray(s.controller)
    build, solve, torque = np.asarray(s.build), np.asarray(s.solve), np.asarray(s.torque)
    total = dynamics + controller
    backend = build + solve
    return {
        "model": model_name,
        "n_joints": robot.model.n,
        "nv": robot.model.nv,
        "support": cell.case.support,
        "backend": cell.spec.backend,
        "solver": cell.spec.solver,
        "samples": len(total),
        "first_step_median_us": _us(s.first_step, "median"),
        "median_us": _us(total, "median"),
        "p99_us": _us(total, "p99"),
        "max_us": _us(total, "max"),
        "dynamics_median_us": _us(dynamics, "median"),
        "build_median_us": _us(build, "median"),
        "solve_median_us": _us(solve, "median"),
        "torque_median_us": _us(torque, "median"),
        "other_median_us": _us(controller - build - solve - torque, "median"),
        "controller_median_us": _us(controller, "median"),
        "controller_p99_us": _us(controller, "p99"),
        "backend_median_us": _us(backend, "median"),
        "backend_p99_us": _us(backend, "p99"),
        "fallbacks": s.fallbacks,
        "statuses": dict(s.statuses),
    }


def _block_medians(values: np.ndarray, per_block: int) -> np.ndarray:
    """Median of each block of ``per_block`` consecutive samples (one per round), shape
    (blocks,): a cell block's over the peer block's just before it is one pair's ratio."""
    blocks = len(values) // per_block
    return np.median(values[: blocks * per_block].reshape(blocks, per_block), axis=1)


def _new_peer_store() -> dict[str, Any]:
    return {"solve": [], "kinematics": [], "first_step": [], "failures": 0}


def peer_columns(peer: dict[str, Any]) -> dict[str, Any]:
    """The ``peer_*`` columns of a store of peer samples (which must hold some)."""
    solve = np.asarray(peer["solve"])
    whole = solve + np.asarray(peer["kinematics"])
    return {
        "peer_first_step_median_us": _us(peer["first_step"], "median"),
        "peer_median_us": _us(whole, "median"),
        "peer_p99_us": _us(whole, "p99"),
        "peer_max_us": _us(whole, "max"),
        "peer_solve_median_us": _us(solve, "median"),
        "peer_solve_p99_us": _us(solve, "p99"),
        "peer_solve_max_us": _us(solve, "max"),
        "peer_kinematics_median_us": _us(peer["kinematics"], "median"),
        "peer_failures": int(peer["failures"]),
    }


def _add_peer(
    row: dict[str, Any], peer: dict[str, Any] | None, cell: _Samples, per_block: int
) -> None:
    """The peer's columns (NaN without a peer) and the ratios; ``cell`` holds the cell's
    timed steps in block order, ``per_block`` of them per block, and ``peer`` the peer
    blocks paired with them, in the same order.

    Each ratio is the median over the pairs of blocks of the block medians' ratio: the two
    blocks of a pair run milliseconds apart, so the machine's slower and faster moments
    cancel (the ratio of the whole run's medians mixes them: on a loaded machine it moved by
    up to 0.1 where the pairs agreed to a few hundredths). ``ratio_to_peer_p10`` / ``_p90``
    are the 10th and 90th percentiles of the same pairs.
    """
    nan = float("nan")
    if not peer or not peer["solve"]:
        for column in COLUMNS:
            if column.startswith("peer_") or "ratio_to_peer" in column:
                row[column] = nan
        return
    row.update(peer_columns(peer))
    solve = np.asarray(peer["solve"])
    peer_solve = _block_medians(solve, per_block)
    peer_step = _block_medians(solve + np.asarray(peer["kinematics"]), per_block)
    dynamics, controller = np.asarray(cell.dynamics), np.asarray(cell.controller)
    step = _block_medians(dynamics + controller, per_block) / peer_step
    if not len(step):
        for column in COLUMNS:
            if "ratio_to_peer" in column:
                row[column] = nan
        return
    backend = np.asarray(cell.build) + np.asarray(cell.solve)
    row["ratio_to_peer"] = float(np.median(step))
    row["ratio_to_peer_p10"] = float(np.percentile(step, 10))
    row["ratio_to_peer_p90"] = float(np.percentile(step, 90))
    row["controller_ratio_to_peer"] = float(
        np.median(_block_medians(controller, per_block) / peer_step)
    )
    row["backend_ratio_to_peer"] = float(np.median(_block_medians(backend, per_block) / peer_solve))


def measure_steps(
    models: Sequence[str],
    specs: Sequence[BackendSpec],
    settings: StepSettings,
    peer: PlacoPeer | None = None,
    log: IO[str] | None = None,
    notes: list[str] | None = None,
) -> list[dict[str, Any]]:
    """Time every backend configuration on every model and support (and the peer).

    Args:
        models: Robot config names.
        specs: Backend configurations.
        settings: Repetitions, blocks, states.
        peer: A running peer, or None to time wbc alone (peer columns are then NaN).
        log: Progress stream (stderr by default).
        notes: Receives a line for every configuration that could not be measured.

    Returns:
        One row per model x backend configuration x support (see :data:`COLUMNS`; the
        extra ``statuses`` key counts the solver statuses).
    """
    log = log or sys.stderr
    notes = notes if notes is not None else []
    runs = [_ModelRun(name, specs, settings, peer, log, notes) for name in models]
    start = time.perf_counter()
    for run in runs:
        run.warm_up()
    log.write(f"[bench] warm-up done in {time.perf_counter() - start:.1f} s\n")
    jobs = [job for run in runs for job in run.jobs(settings.block)]
    for r in range(settings.rounds):
        shift = (r * max(1, len(jobs) // settings.rounds)) % len(jobs)
        for job in jobs[shift:] + jobs[:shift]:
            job(True)
        if (r + 1) % max(1, settings.rounds // 5) == 0 or r + 1 == settings.rounds:
            log.write(
                f"[bench] round {r + 1}/{settings.rounds} ({time.perf_counter() - start:.0f} s)\n"
            )
            log.flush()
    return [row for run in runs for row in run.rows()]


class _ModelRun:
    """The measurement of every cell of one model, with the peer's blocks in between."""

    def __init__(
        self,
        model_name: str,
        specs: Sequence[BackendSpec],
        settings: StepSettings,
        peer: PlacoPeer | None,
        log: IO[str],
        notes: list[str],
    ) -> None:
        self.model_name, self.settings, self.peer, self.log = model_name, settings, peer, log
        self.robot = robot = load_robot(model_name)
        cones = foot_cones(robot)
        self.cases = {
            support: make_case(
                robot.model,
                support,
                cones,
                n_states=settings.n_states,
                velocity_std=settings.velocity_std,
                seed=settings.seed,
            )
            for support in settings.supports
        }
        self.cells: list[_Cell] = []
        for spec in specs:
            for support, case in self.cases.items():
                try:
                    backend = make_cell_backend(spec)
                except (BackendNotFoundError, ValueError) as exc:
                    notes.append(f"{model_name} {spec.label} {support}: not measured ({exc})")
                    continue
                self.cells.append(_Cell(spec, case, Controller(robot.model, backend, cones)))
        # the peer blocks run just before each cell's blocks
        self.paired_peer: list[dict[str, Any]] = [_new_peer_store() for _ in self.cells]
        if peer is not None:
            mu = ContactParameters().mu
            for case in self.cases.values():
                setup = peer.setup(model_name, robot, case, settings.dt, mu)
                check = setup.check
                log.write(
                    f"[bench] peer {setup.key}: first solve success={check['success']}, "
                    f"sum fz {check['fz_sum']:.1f} N for a weight of {check['weight']:.1f} N\n"
                )

    def _run_peer(self, support: str, n: int, keep: bool, store: dict[str, Any]) -> None:
        assert self.peer is not None
        reply = self.peer.run(self.model_name, support, n)
        if keep:
            cold = self.settings.block_warmup
            solve, kinematics = reply["solve"], reply["kinematics"]
            store["first_step"].extend(
                s + k for s, k in zip(solve[:cold], kinematics[:cold], strict=True)
            )
            store["solve"].extend(solve[cold:])
            store["kinematics"].extend(kinematics[cold:])
            store["failures"] += n - reply["successes"]

    def _run_pair(self, index: int, n: int, keep: bool) -> None:
        """A block of the peer on cell ``index``'s support (without a peer: nothing), then a
        block of the cell."""
        cell = self.cells[index]
        if self.peer is not None:
            self._run_peer(cell.case.support, n, keep, self.paired_peer[index])
        cell.run(self.robot, n, self.settings.dt, keep, cold=self.settings.block_warmup)

    def jobs(self, n: int) -> list[Callable[[bool], None]]:
        """One callable per cell, each running a peer block and a cell block of ``n`` steps
        (recorded when called with True)."""
        return [functools.partial(self._run_pair, i, n) for i in range(len(self.cells))]

    def warm_up(self) -> None:
        """Run (and discard) the warm-up steps of every cell and peer case."""
        if self.settings.warmup:
            for job in self.jobs(self.settings.warmup):
                job(False)

    def rows(self) -> list[dict[str, Any]]:
        """Summarise every cell (with the peer's figures of its support)."""
        rows = []
        per_block = self.settings.block - self.settings.block_warmup
        overall = {support: _new_peer_store() for support in self.cases}  # every peer block
        for cell, paired in zip(self.cells, self.paired_peer, strict=True):
            store = overall[cell.case.support]
            for key in ("solve", "kinematics", "first_step"):
                store[key].extend(paired[key])
            store["failures"] += paired["failures"]
        for cell, paired in zip(self.cells, self.paired_peer, strict=True):
            row = _row(self.model_name, self.robot, cell)
            _add_peer(row, paired if self.peer is not None else None, cell.samples, per_block)
            if self.peer is not None and overall[cell.case.support]["solve"]:
                row["peer_overall"] = peer_columns(overall[cell.case.support])  # the README's
            rows.append(row)
        return rows


def profile_cell(
    model_name: str, spec: BackendSpec, support: str, steps: int = 500, top: int = 25
) -> str:
    """cProfile of ``steps`` timed steps of one cell (after 100 warm-up steps).

    Returns:
        The profile's top functions by cumulative and by own time, as text.
    """
    import cProfile
    import io
    import pstats

    robot = load_robot(model_name)
    cones = foot_cones(robot)
    case = make_case(robot.model, support, cones)
    cell = _Cell(spec, case, Controller(robot.model, make_cell_backend(spec), cones))
    cell.run(robot, 100, 0.01, keep=False)
    profiler = cProfile.Profile()
    profiler.enable()
    cell.run(robot, steps, 0.01, keep=False)
    profiler.disable()
    out = io.StringIO()
    out.write(
        f"# {model_name} {spec.label} {support}: {steps} steps (snapshot + Controller.step)\n"
    )
    stats = pstats.Stats(profiler, stream=out)
    stats.strip_dirs().sort_stats("cumulative").print_stats(top)
    stats.sort_stats("tottime").print_stats(top)
    return out.getvalue()
