"""Run scenarios x backends and write a comparison directory.

A comparison directory holds::

    metrics.csv            one row per scenario x backend (schema: wbc.metrics)
    metrics_by_phase.csv   momentum errors per phase
    metrics_events.csv     force continuity at each contact event (schema: wbc.metrics)
    runs.csv               outcome label, its time and reason (wbc.sim.outcome), fallback and
                           saturated steps, events, wall time and real-time factor of every
                           run, and the slowest pole of its law along x (from its gains)
    logs/SCENARIO__LABEL.csv   per-control-step logs
    logs/SCENARIO__LABEL.npz   MuJoCo's qpos at each logged step ("time", "qpos"), rendered
                               into the report's videos
    scenarios/*.yaml       copies of the scenario files that were run
    sensitivity.csv        CoP sensitivity summary per backend (iCub lateral lean)
    sensitivity_icub.csv   ... and the long table behind it
    videos/SCENARIO.mp4    the runs of each scenario side by side (wbc.report.video), and
    videos/videos.csv      what was rendered, or why not
    index.html             the report (regenerate with ``wbc report DIR``)
    MUJOCO_LOG.TXT         MuJoCo's warnings, when it had any
    wbc-manifest.json      what wbc wrote (:mod:`wbc.outputs`)

The directory is written through :class:`wbc.outputs.OutputDirectory`: into a staging
directory beside it, swapped in when everything is written; a failed or interrupted
comparison (Ctrl-C, SIGTERM) leaves the earlier one as it was, and nothing else.

Runs are independent and deterministic: with ``jobs > 1`` they run in that many worker
processes and give the same logs (timing columns aside: the per-step times are then measured
with other runs on the other cores, and ``runs.csv`` says how many ran at once). The CoP
sensitivity, the longest single piece of work, is then one more job of the same pool. The
workers ignore SIGINT (a Ctrl-C reaches the whole process group): on an error or a signal the
parent stops them at once instead of waiting for their runs.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import multiprocessing
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wbc.exceptions import brief
from wbc.metrics import EVENT_COLUMNS, event_metrics, metrics_by_phase, run_metrics
from wbc.outputs import OutputDirectory, check_name, mujoco_log, set_mujoco_log
from wbc.progress import Progress, progress_enabled
from wbc.scenario import BackendRun, Scenario, ScenarioError, load_scenario, scenario_document
from wbc.sim.outcome import saturated_steps
from wbc.sim.runner import RunResult, momentum_loop, run_backend

logger = logging.getLogger("wbc.compare")

SENSITIVITY_TABLE = "sensitivity_icub.csv"
"""Per-criterion CoP sensitivity along the iCub's lateral lean (long table)."""

COMPARISON = "comparison"
"""The kind of output of ``wbc run`` and ``wbc compare`` (:class:`wbc.outputs.Manifest`)."""

VIDEO_HINT = (
    "the comparison was made without videos (--no-video, or before states were recorded); "
    "'wbc report DIR --video' renders them from logs/*.npz"
)
"""What the report says where a scenario has no video entry."""


def log_path(directory: Path, scenario: str, label: str) -> Path:
    """Where the per-step log of one run lives inside a comparison directory.

    Raises:
        ValueError: A name is not a safe file name (:func:`wbc.outputs.check_name`).
    """
    return directory / "logs" / f"{check_name(scenario)}__{check_name(label)}.csv"


def state_path(directory: Path, scenario: str, label: str) -> Path:
    """Where the recorded MuJoCo states of one run live (beside its log)."""
    return log_path(directory, scenario, label).with_suffix(".npz")


def run_comparison(
    scenario_paths: Sequence[str | Path],
    out_dir: str | Path,
    backends: Sequence[str] | None = None,
    progress: bool | None = True,
    sensitivity: bool = True,
    jobs: int = 1,
    overrides: Sequence[tuple[str, Any]] = (),
    video: bool = False,
) -> Path:
    """Validate every scenario, run every (selected) backend on each, write ``out_dir``.

    Args:
        scenario_paths: Scenario YAML files.
        out_dir: Output directory: new, empty, or the output of an earlier wbc command
            (replaced as a whole when the comparison has finished; see
            :class:`wbc.outputs.OutputDirectory` for what is refused).
        backends: Run only the runs with these labels (all when None); scenarios with none
            of them are left out.
        progress: Print progress on stderr ("run k of N" and an ETA; None: on a terminal).
        sensitivity: Also compute the iCub CoP sensitivity of every backend's force
            distribution along a lateral lean (:mod:`wbc.sensitivity.icub`, about 20 s).
        jobs: Runs executed at once, in worker processes (1: one after the other, in this
            process).
        overrides: ``(KEY, VALUE)`` pairs set in every scenario before its validation
            (:func:`wbc.scenario.load_scenario`); the comparison records each scenario with
            them applied.
        video: Render each scenario's runs into ``videos/`` (:mod:`wbc.report.video`).

    Returns:
        ``out_dir`` as a Path.

    Raises:
        ScenarioError: A scenario is invalid, two scenarios share a name, or a label of
            ``backends`` is no run's (nothing is run, nothing is written).
        OutputError: ``out_dir`` is refused, locked by another command or cannot be made
            (nothing is run), or cannot be written (nothing is changed).
        ValueError: ``jobs`` is not a positive integer.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    scenarios: list[Scenario] = [load_scenario(p, overrides) for p in scenario_paths]
    if backends:  # by run label; a scenario without any of them is left out
        labels = list(dict.fromkeys(run.label for s in scenarios for run in s.backends))
        unknown = [label for label in backends if label not in labels]
        if unknown:
            raise ScenarioError(
                f"--backend {brief(unknown[0])}: no run of the scenarios has this label; labels: "
                + ", ".join(labels)
            )
        chosen = [s for s in scenarios if any(run.label in backends for run in s.backends)]
        scenarios = [
            s.with_backends([b for b in backends if b in {r.label for r in s.backends}])
            for s in chosen
        ]
    first_of: dict[str, Scenario] = {}
    for scenario in scenarios:
        other = first_of.setdefault(scenario.name.casefold(), scenario)
        if other is not scenario:
            raise ScenarioError(
                f"{scenario.source}: key 'name': {scenario.name!r} is also the name of "
                f"{other.source}; the scenarios of one comparison need distinct names, letter "
                "case aside (they name its logs and report sections)"
            )
    # before any run: refused, locked or unwritable here; written beside it, then swapped in
    output = OutputDirectory(out_dir, COMPARISON)
    with output, mujoco_log(output.path):
        staging = output.path
        (staging / "logs").mkdir()
        (staging / "scenarios").mkdir()
        metric_rows: list[dict[str, Any]] = []
        phase_tables: list[pd.DataFrame] = []
        run_rows: list[dict[str, Any]] = []
        event_tables: list[pd.DataFrame] = []
        for scenario in scenarios:
            (staging / "scenarios" / f"{scenario.name}.yaml").write_text(
                scenario_document(scenario)
            )
        tasks = [(scenario, run) for scenario in scenarios for run in scenario.backends]
        show = progress_enabled(progress)
        results, table = _run_all(tasks, jobs, show, sensitivity, staging)
        for (scenario, _), result in zip(tasks, results, strict=True):
            _record(staging, scenario, result, metric_rows, phase_tables, run_rows, jobs)
            event_tables.append(_events(scenario, result))
        pd.DataFrame(metric_rows).to_csv(staging / "metrics.csv", index=False)
        pd.concat(phase_tables, ignore_index=True).to_csv(
            staging / "metrics_by_phase.csv", index=False
        )
        pd.DataFrame(run_rows).to_csv(staging / "runs.csv", index=False)
        events = [t for t in event_tables if len(t)] or [pd.DataFrame(columns=list(EVENT_COLUMNS))]
        pd.concat(events, ignore_index=True).to_csv(staging / "metrics_events.csv", index=False)
        if table is not None:
            from wbc.sensitivity.icub import write_compare_table

            table.to_csv(staging / SENSITIVITY_TABLE, index=False)
            write_compare_table(staging, table)
        if video:
            _videos(staging, scenarios, jobs, show)
        from wbc.report.compare import write_compare_report

        write_compare_report(staging, Progress(len(scenarios), "report", enabled=show))
    return Path(out_dir)


def _videos(staging: Path, scenarios: Sequence[Scenario], jobs: int, show: bool) -> None:
    from wbc.report.video import write_videos

    meter = Progress(
        len(scenarios),
        "video",
        [s.simulation.duration * len(s.backends) for s in scenarios],
        enabled=show,
    )
    write_videos(
        staging,
        [(s.name, [run.label for run in s.backends]) for s in scenarios],
        jobs,
        done=lambda entry: meter.done(f"{entry.scenario} ({entry.kind}, {entry.seconds:.0f} s)"),
    )


def _run_all(
    tasks: Sequence[tuple[Scenario, BackendRun]],
    jobs: int,
    progress: bool,
    sensitivity: bool,
    log_dir: Path | None = None,
) -> tuple[list[RunResult], pd.DataFrame | None]:
    """Every run's result, in the order of ``tasks``, and the CoP sensitivity table (None
    when not asked for); workers write MuJoCo's log into ``log_dir``."""
    from wbc.sensitivity.icub import icub_backend_sensitivity

    meter = Progress(len(tasks), "run", [s.simulation.duration for s, _ in tasks], progress)
    if jobs == 1 or len(tasks) + sensitivity == 1:
        done: list[RunResult] = []
        for scenario, run in tasks:
            meter.start(f"{scenario.name}/{run.label}")
            done.append(run_backend(scenario, run, progress=progress))
            meter.done()
        if sensitivity and progress:
            print("CoP sensitivity of every backend (about 20 s)", file=sys.stderr)
        return done, icub_backend_sensitivity() if sensitivity else None
    workers = min(jobs, len(tasks) + sensitivity)
    with _worker_pool(workers, log_dir) as pool:
        # submitted first: the longest job, so that the runs fill the other workers around it
        table = pool.submit(icub_backend_sensitivity) if sensitivity else None
        futures = {
            pool.submit(run_backend, scenario, run): k for k, (scenario, run) in enumerate(tasks)
        }
        results: list[RunResult | None] = [None] * len(tasks)
        for future in as_completed(futures):
            result = results[futures[future]] = future.result()
            # one line per finished run (workers would interleave their meters)
            meter.done(
                f"{result.scenario}/{result.label}: {result.outcome} "
                f"({result.simulated_time:.2f} s simulated in {result.wall_time:.1f} s)"
            )
        return [r for r in results if r is not None], table.result() if table else None


@contextlib.contextmanager
def _worker_pool(workers: int, log_dir: Path | None) -> Iterator[ProcessPoolExecutor]:
    """``workers`` worker processes; on an error or a signal in the block they are stopped
    at once (SIGTERM, then SIGKILL after a second), not waited for."""
    before = set(multiprocessing.active_children())
    # spawn, not fork: each worker starts clean (no copied solver or MuJoCo state).
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_start_worker,
        initargs=(log_dir, _logging_levels()),
    )
    try:
        yield pool
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        started = [p for p in multiprocessing.active_children() if p not in before]
        for process in started:
            process.terminate()
        for process in started:
            process.join(1.0)
            if process.is_alive():
                process.kill()
                process.join()
        raise
    pool.shutdown()


def _logging_levels() -> dict[str, int]:
    """The levels set on this process's loggers, by name (``""``: the root logger)."""
    loggers = logging.Logger.manager.loggerDict.items()
    levels = {name: lg.level for name, lg in loggers if isinstance(lg, logging.Logger)}
    return {"": logging.getLogger().level, **{n: v for n, v in levels.items() if v}}


def _start_worker(log_dir: Path | None, levels: dict[str, int]) -> None:
    """A worker stops with the parent (:func:`stop_with_parent`), writes MuJoCo's log into
    ``log_dir`` and logs as the parent does (``levels``: :func:`_logging_levels`; its records
    go to stderr)."""
    parent = multiprocessing.parent_process()
    stop_with_parent(lambda: parent is None or parent.is_alive())
    for name, level in levels.items():
        logging.getLogger(name).setLevel(level)
    set_mujoco_log(log_dir)


def stop_with_parent(parent_alive: Callable[[], bool]) -> None:
    """Set up a worker process: it ignores SIGINT (the parent stops it) and, on Linux, gets
    SIGTERM when its parent dies; it exits at once when ``parent_alive()`` says the parent has
    died already."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        if not parent_alive():
            raise SystemExit(1)


@functools.cache
def robot_weight(robot: str) -> float:
    """The weight ``m g`` of a robot (config name or path), N."""
    from wbc.robot import build_description, load_robot_config
    from wbc.robot.model import GRAVITY, RobotModel

    return RobotModel(build_description(load_robot_config(robot))).mass * GRAVITY


def _events(scenario: Scenario, result: RunResult) -> pd.DataFrame:
    from wbc.robot.config import load_robot_config

    feet = tuple(load_robot_config(scenario.robot).feet)
    return event_metrics(
        result.log, feet, scenario.name, result.label, result.backend, robot_weight(scenario.robot)
    )


def _record(
    staging, scenario, result: RunResult, metric_rows, phase_tables, run_rows, jobs: int
) -> None:
    from wbc.robot.config import load_robot_config

    feet = tuple(load_robot_config(scenario.robot).feet)
    result.log.to_csv(log_path(staging, scenario.name, result.label), index=False)
    times = result.log["time"].to_numpy() if len(result.log) else np.zeros(0)
    np.savez_compressed(
        state_path(staging, scenario.name, result.label), time=times, qpos=result.qpos
    )
    metric_rows.append(
        run_metrics(
            result.log,
            feet,
            scenario.name,
            result.label,
            result.backend,
            result.outcome,
            result.fall_time,
            mu=scenario.contacts.mu,
        )
    )
    phase_tables.append(metrics_by_phase(result.log, scenario.name, result.label))
    run_rows.append(
        {
            "scenario": scenario.name,
            "backend": result.label,
            "backend_name": result.backend,
            "outcome": result.outcome,
            "outcome_time_s": result.outcome_time,
            "outcome_reason": result.outcome_reason,
            "fallback_steps": int(result.log["fallback"].sum()) if len(result.log) else 0,
            "saturated_steps": int(saturated_steps(result.log).sum()),
            "events": "; ".join(result.events),
            "simulated_s": result.simulated_time,
            "wall_s": result.wall_time,
            "realtime_factor": result.simulated_time / result.wall_time
            if result.wall_time
            else 0.0,
            "control_rate_hz": scenario.control_rate,
            # from the gains, not measured: no push along x decays faster than this
            "slowest_pole_x_per_s": float(
                momentum_loop(scenario, scenario.backend_run(result.label)).slowest_rate[0]
            ),
            "parallel_runs": jobs,
        }
    )
    logger.info(
        "%s/%s: %s, %.1f s simulated in %.1f s",
        scenario.name,
        result.label,
        result.outcome,
        result.simulated_time,
        result.wall_time,
    )
