"""Run scenarios x backends and write a comparison directory.

A comparison directory holds::

    metrics.csv            one row per scenario x backend (schema: wbc.metrics)
    metrics_by_phase.csv   momentum errors per phase
    runs.csv               outcome label, its time and reason (wbc.sim.outcome), fallback and
                           saturated steps, events, wall time and real-time factor of every
                           run, and the slowest pole of its law along x (from its gains)
    logs/SCENARIO__LABEL.csv   per-control-step logs
    scenarios/*.yaml       copies of the scenario files that were run
    sensitivity.csv        CoP sensitivity summary per backend (iCub lateral lean)
    sensitivity_icub.csv   ... and the long table behind it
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
import logging
import multiprocessing
import signal
import sys
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import pandas as pd

from wbc.metrics import metrics_by_phase, run_metrics
from wbc.outputs import OutputDirectory, check_name, mujoco_log, set_mujoco_log
from wbc.scenario import BackendRun, Scenario, ScenarioError, load_scenario, scenario_document
from wbc.sim.outcome import saturated_steps
from wbc.sim.runner import RunResult, momentum_loop, run_backend

logger = logging.getLogger("wbc.compare")

SENSITIVITY_TABLE = "sensitivity_icub.csv"
"""Per-criterion CoP sensitivity along the iCub's lateral lean (long table)."""

COMPARISON = "comparison"
"""The kind of output of ``wbc run`` and ``wbc compare`` (:class:`wbc.outputs.Manifest`)."""


def log_path(directory: Path, scenario: str, label: str) -> Path:
    """Where the per-step log of one run lives inside a comparison directory.

    Raises:
        ValueError: A name is not a safe file name (:func:`wbc.outputs.check_name`).
    """
    return directory / "logs" / f"{check_name(scenario)}__{check_name(label)}.csv"


def run_comparison(
    scenario_paths: Sequence[str | Path],
    out_dir: str | Path,
    backends: Sequence[str] | None = None,
    progress: bool = True,
    sensitivity: bool = True,
    jobs: int = 1,
    overrides: Sequence[tuple[str, Any]] = (),
) -> Path:
    """Validate every scenario, run every (selected) backend on each, write ``out_dir``.

    Args:
        scenario_paths: Scenario YAML files.
        out_dir: Output directory: new, empty, or the output of an earlier wbc command
            (replaced as a whole when the comparison has finished; see
            :class:`wbc.outputs.OutputDirectory` for what is refused).
        backends: Run only the runs with these labels or backend names (all when None).
        progress: Print progress on stderr.
        sensitivity: Also compute the iCub CoP sensitivity of every backend's force
            distribution along a lateral lean (:mod:`wbc.sensitivity.icub`, about 20 s).
        jobs: Runs executed at once, in worker processes (1: one after the other, in this
            process).
        overrides: ``(KEY, VALUE)`` pairs set in every scenario before its validation
            (:func:`wbc.scenario.load_scenario`); the comparison records each scenario with
            them applied.

    Returns:
        ``out_dir`` as a Path.

    Raises:
        ScenarioError: A scenario is invalid, or two scenarios share a name (nothing is
            run, nothing is written).
        OutputError: ``out_dir`` is refused, locked by another command or cannot be made
            (nothing is run), or cannot be written (nothing is changed).
        ValueError: ``jobs`` is not a positive integer.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    scenarios: list[Scenario] = [load_scenario(p, overrides) for p in scenario_paths]
    if backends:
        scenarios = [s.with_backends(list(backends)) for s in scenarios]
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
        for scenario in scenarios:
            (staging / "scenarios" / f"{scenario.name}.yaml").write_text(
                scenario_document(scenario)
            )
        tasks = [(scenario, run) for scenario in scenarios for run in scenario.backends]
        results, table = _run_all(tasks, jobs, progress, sensitivity, staging)
        for (scenario, _), result in zip(tasks, results, strict=True):
            _record(staging, scenario, result, metric_rows, phase_tables, run_rows, jobs)
        pd.DataFrame(metric_rows).to_csv(staging / "metrics.csv", index=False)
        pd.concat(phase_tables, ignore_index=True).to_csv(
            staging / "metrics_by_phase.csv", index=False
        )
        pd.DataFrame(run_rows).to_csv(staging / "runs.csv", index=False)
        if table is not None:
            from wbc.sensitivity.icub import write_compare_table

            table.to_csv(staging / SENSITIVITY_TABLE, index=False)
            write_compare_table(staging, table)
        from wbc.report.compare import write_compare_report

        write_compare_report(staging)
    return Path(out_dir)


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

    if jobs == 1 or len(tasks) + sensitivity == 1:
        done = [run_backend(scenario, run, progress=progress) for scenario, run in tasks]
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
            if progress:  # one line per finished run (workers would interleave their meters)
                print(
                    f"  {result.scenario}/{result.label}: {result.outcome} "
                    f"({result.simulated_time:.2f} s simulated in {result.wall_time:.1f} s)",
                    file=sys.stderr,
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
        initargs=(log_dir,),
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


def _start_worker(log_dir: Path | None) -> None:
    """A worker ignores SIGINT (the parent stops it), dies with the parent (Linux), and
    writes MuJoCo's log into ``log_dir``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        parent = multiprocessing.parent_process()
        ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        if parent is not None and not parent.is_alive():
            raise SystemExit(1)
    set_mujoco_log(log_dir)


def _record(
    staging, scenario, result: RunResult, metric_rows, phase_tables, run_rows, jobs: int
) -> None:
    from wbc.robot.config import load_robot_config

    feet = tuple(load_robot_config(scenario.robot).feet)
    result.log.to_csv(log_path(staging, scenario.name, result.label), index=False)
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
