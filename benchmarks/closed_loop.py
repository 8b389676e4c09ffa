"""The closed-loop budget: a whole scenario run against its plant floor, pair by pair.

Each backend run of a scenario (``contact_switching`` by default) is simulated with
:func:`wbc.sim.runner.run_backend` at each control rate, shortened to ``duration`` seconds. Its
wall time is the runner's own (the loop only: building the robot and settling are not
counted), so it holds everything a run does: MuJoCo, the state bridge, the dynamics
snapshot, the sole wrenches and their measurement, the state machine, the controller and the
per-step log.

The *plant floor* of a run is MuJoCo alone doing the same physics: :func:`replay_plant`
starts from the same settled state and steps MuJoCo over the same number of physics steps,
writing the run's logged torques at its control steps (zero-order hold) and the same
disturbances, with no controller. MuJoCo is deterministic, so the replay retraces the run
(its base height at every control step equals the log's, checked and reported as
``replay_max_base_z_error_m``): same contacts, same solver work. No closed loop of this
plant can take less time than its floor.

Each run is followed at once by its replay, and ``ratio_to_plant_floor`` is the median over
the repeats of the run's wall time over its own replay's: the two are seconds apart, so a
slower or faster moment of a shared machine slows both (as the per-step cells and the peer,
:mod:`benchmarks.steps`). The repeats of one rate are interleaved with the other backends.
A run that falls stops early; its replay covers the physics steps it did simulate, and its
outcome is reported, never hidden.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, Any

import mujoco
import numpy as np

from wbc.robot import Robot, load_robot
from wbc.scenario import BackendRun, Scenario, load_scenario
from wbc.sim.disturbances import link_schedule
from wbc.sim.runner import RunResult, run_backend, scene_options, settle

__all__ = [
    "CLOSED_LOOP",
    "PlantReplay",
    "closed_loop_row",
    "default_scenario_path",
    "measure_closed_loop",
    "physics_steps",
    "replay_plant",
    "shortened",
]

#: The ``measurement`` of a closed-loop row of ``bench.csv``.
CLOSED_LOOP = "closed_loop"


def default_scenario_path() -> Path:
    """``scenarios/contact_switching.yaml`` of the source tree."""
    return Path(__file__).resolve().parents[1] / "scenarios" / "contact_switching.yaml"


def shortened(scenario: Scenario, rate: float, duration: float) -> Scenario:
    """The scenario at another control rate and with another duration."""
    return replace(
        scenario,
        control_rate=float(rate),
        simulation=replace(scenario.simulation, duration=float(duration)),
    )


def physics_steps(scenario: Scenario, result: RunResult) -> int:
    """MuJoCo steps a run took: all of them when it completed, those before its end
    otherwise (the runner stops before the step of the control step that ended it)."""
    timestep = scenario.simulation.timestep
    if result.outcome == "completed" or result.fall_time is None:
        return round(scenario.simulation.duration / timestep)
    return round(result.fall_time / timestep)


@dataclass(frozen=True)
class PlantReplay:
    """What :func:`replay_plant` measured.

    Attributes:
        wall_time: Wall-clock time of the replay loop, s.
        steps: MuJoCo steps taken.
        base_z: Base height at each control step before its physics steps, m, shape (rows,).
    """

    wall_time: float
    steps: int
    base_z: np.ndarray


def replay_plant(scenario: Scenario, result: RunResult, robot: Robot | None = None) -> PlantReplay:
    """MuJoCo alone over a run's physics steps, with the run's torques and disturbances.

    Args:
        scenario: The scenario the run was made with.
        result: The run (its log's ``tau_*`` columns are replayed).
        robot: The scenario's robot, to reuse one already built (None: built here).

    Returns:
        The replay's wall time (the loop only) and the base height it went through.
    """
    robot = robot or load_robot(scenario.robot, scene_options(scenario))
    model, bridge = robot.scene.model, robot.bridge
    data = mujoco.MjData(model)
    settle(robot, data, scenario.simulation.settle_time)
    torques = result.log[[f"tau_{joint}" for joint in robot.model.joint_names]].to_numpy()
    substeps, timestep = scenario.substeps, scenario.simulation.timestep
    n_steps = physics_steps(scenario, result)
    links, schedule = link_schedule(scenario.disturbances, timestep * np.arange(n_steps))
    link_ids = np.array([model.body(link).id for link in links], dtype=int)
    base_z = np.empty(-(-n_steps // substeps))
    height = bridge.base_qpos + 2
    start = time.perf_counter()
    for step in range(n_steps):
        if step % substeps == 0:
            base_z[step // substeps] = data.qpos[height]
            bridge.write_torques(data, torques[step // substeps])
        if links:
            data.xfrc_applied[link_ids] = schedule[:, step]
        mujoco.mj_step(model, data)
    return PlantReplay(time.perf_counter() - start, n_steps, base_z)


def measure_closed_loop(
    scenario_path: Path,
    rates: Sequence[float] = (100.0, 1000.0),
    duration: float = 6.0,
    labels: Sequence[str] | None = None,
    repeats: int = 3,
    log: IO[str] | None = None,
) -> list[dict[str, Any]]:
    """Run every backend of a scenario at every rate, each run followed by its plant replay.

    Args:
        scenario_path: The scenario YAML.
        rates: Control rates, Hz (each must divide the simulation rate).
        duration: Simulated duration of every run, s.
        labels: Backend runs to keep (all when None).
        repeats: Pairs (run, replay) per rate and backend (>= 1).
        log: Progress stream (stderr by default).

    Returns:
        One row per rate x backend run (:func:`closed_loop_row`).
    """
    log = log or sys.stderr
    base = load_scenario(scenario_path)
    if labels:
        base = base.with_backends(list(labels))
    robot = load_robot(base.robot, scene_options(base))
    rows: list[dict[str, Any]] = []
    for rate in rates:
        scenario = shortened(base, rate, duration)
        pairs: dict[str, list[tuple[RunResult, PlantReplay]]] = {
            run.label: [] for run in scenario.backends
        }
        for _ in range(max(1, repeats)):
            for run in scenario.backends:
                result = run_backend(scenario, run)
                floor = replay_plant(scenario, result, robot)
                pairs[run.label].append((result, floor))
                log.write(
                    f"[bench] closed loop {scenario.name}/{run.label} at {rate:g} Hz: "
                    f"{result.outcome}, {result.simulated_time:.2f} s simulated in "
                    f"{result.wall_time:.2f} s, plant floor {floor.wall_time:.2f} s "
                    f"({result.wall_time / max(floor.wall_time, 1e-12):.2f}x)\n"
                )
                log.flush()
        rows += [
            closed_loop_row(scenario, run, pairs[run.label], robot) for run in scenario.backends
        ]
    return rows


def _control_time(result: RunResult) -> float:
    """Time a run spent in its control steps (dynamics snapshot + ``Controller.step``), s."""
    log = result.log
    return float(log["dynamics_time"].sum() + log["total_time"].sum()) if len(log) else 0.0


def closed_loop_row(
    scenario: Scenario,
    run: BackendRun,
    pairs: Sequence[tuple[RunResult, PlantReplay]],
    robot: Robot,
) -> dict[str, Any]:
    """The ``bench.csv`` row of one backend run at one rate, from its (run, replay) pairs
    (``robot``: the scenario's robot).

    The per-step statistics (``median_us``, ``p99_us``, ``max_us``: the dynamics snapshot +
    ``Controller.step`` of every logged step, as in the per-step cells) are of the first
    run; the runs are deterministic, so the repeats differ only in their times.
    ``runner_ratio_to_plant_floor`` is, pair by pair, the run's wall time less its control
    steps over the replay's: what the run would take with a controller that cost nothing,
    the bound the runner's own work (sensing, sole wrenches, state machine, log, checks) puts
    on any backend.
    """
    nan = float("nan")
    first, first_floor = pairs[0]
    ratios = np.array([r.wall_time / max(f.wall_time, 1e-12) for r, f in pairs])
    runner_ratios = np.array(
        [(r.wall_time - _control_time(r)) / max(f.wall_time, 1e-12) for r, f in pairs]
    )
    walls = np.array([r.wall_time for r, _ in pairs])
    floors = np.array([f.wall_time for _, f in pairs])
    steps = first.log
    total = (steps["dynamics_time"] + steps["total_time"]).to_numpy() if len(steps) else np.zeros(0)
    # a run that ended at a control step logged it, but took none of its physics steps
    rows = min(len(first_floor.base_z), len(steps))
    replay_error = np.abs(first_floor.base_z[:rows] - steps["base_z"].to_numpy()[:rows])
    wall = float(np.median(walls))
    return {
        "measurement": CLOSED_LOOP,
        "model": scenario.robot,
        "n_joints": robot.model.n,
        "nv": robot.model.nv,
        "scenario": scenario.name,
        "rate_hz": float(scenario.control_rate),
        "label": run.label,
        "backend": run.backend,
        "solver": str(run.options.get("solver", "-")),
        "samples": len(steps),
        "median_us": float(np.median(total) * 1e6) if total.size else nan,
        "p99_us": float(np.percentile(total, 99) * 1e6) if total.size else nan,
        "max_us": float(total.max() * 1e6) if total.size else nan,
        "fallbacks": int(steps["fallback"].sum()) if len(steps) else 0,
        "duration_s": float(scenario.simulation.duration),
        "repeats": len(pairs),
        "outcome": " / ".join(sorted({r.outcome for r, _ in pairs})),
        "fall_time_s": first.fall_time if first.fall_time is not None else nan,
        "simulated_s": first.simulated_time,
        "physics_steps": first_floor.steps,
        "phases": " > ".join(dict.fromkeys(steps["phase"])) if len(steps) else "",
        "wall_s": wall,
        "plant_floor_wall_s": float(np.median(floors)),
        "ratio_to_plant_floor": float(np.median(ratios)),
        "ratio_to_plant_floor_min": float(ratios.min()),
        "ratio_to_plant_floor_max": float(ratios.max()),
        "runner_ratio_to_plant_floor": float(np.median(runner_ratios)),
        "realtime_factor": first.simulated_time / wall if wall > 0 else nan,
        "step_share": float(total.sum() / first.wall_time) if first.wall_time > 0 else nan,
        "replay_max_base_z_error_m": float(replay_error.max()) if rows else nan,
    }


def profile_run(
    scenario_path: Path, label: str | None, rate: float, duration: float, top: int = 30
) -> str:
    """cProfile of one closed-loop run in CPU time (where a run's time goes), as text.

    Args:
        scenario_path: The scenario YAML.
        label: The backend run to profile (the scenario's first when None).
        rate: Control rate, Hz.
        duration: Simulated duration, s.
        top: Number of functions listed.
    """
    import cProfile
    import io
    import pstats

    base = load_scenario(scenario_path)
    label = label or base.backends[0].label
    scenario = shortened(base.with_backends([label]), rate, duration)
    profiler = cProfile.Profile(time.process_time)
    profiler.enable()
    result = run_backend(scenario, scenario.backends[0])
    profiler.disable()
    out = io.StringIO()
    out.write(
        f"# closed loop: {scenario.name}/{label} at {rate:g} Hz, {duration:g} s "
        f"({result.outcome}), CPU time\n"
    )
    stats = pstats.Stats(profiler, stream=out)
    stats.strip_dirs().sort_stats("cumulative").print_stats(top)
    stats.sort_stats("tottime").print_stats(top)
    return out.getvalue()
