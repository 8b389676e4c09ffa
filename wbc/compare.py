"""Run scenarios x backends and write a comparison directory.

A comparison directory holds::

    metrics.csv            one row per scenario x backend (schema: wbc.metrics)
    metrics_by_phase.csv   momentum errors per phase
    runs.csv               outcome, events, wall time and real-time factor of every run, and
                           the slowest pole of its law along x (from its gains)
    logs/SCENARIO__LABEL.csv   per-control-step logs
    scenarios/*.yaml       copies of the scenario files that were run
    sensitivity.csv        CoP sensitivity summary per backend (iCub lateral lean)
    sensitivity_icub.csv   ... and the long table behind it
    index.html             the report (regenerate with ``wbc report DIR``)

The directory is written to a temporary sibling and moved into place at the end, so a
failed or interrupted comparison never leaves a half-written report behind.

Runs are independent and deterministic: with ``jobs > 1`` they run in that many worker
processes and give the same logs (timing columns aside: the per-step times are then measured
with other runs on the other cores, and ``runs.csv`` says how many ran at once). The CoP
sensitivity, the longest single piece of work, is then one more job of the same pool.
"""

from __future__ import annotations

import logging
import multiprocessing
import shutil
import sys
import tempfile
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import pandas as pd

from wbc.exceptions import OutputError
from wbc.metrics import metrics_by_phase, run_metrics
from wbc.outputs import make_output_dir, make_public
from wbc.scenario import BackendRun, Scenario, ScenarioError, load_scenario, scenario_document
from wbc.sim.runner import RunResult, momentum_loop, run_backend

logger = logging.getLogger("wbc.compare")

SENSITIVITY_TABLE = "sensitivity_icub.csv"
"""Per-criterion CoP sensitivity along the iCub's lateral lean (long table)."""

COMPARISON_FILES = ("metrics.csv", "runs.csv")
"""Files every comparison directory holds: a directory with them may be replaced by a new
comparison; any other non-empty directory is refused (``--out ~`` must not erase a home)."""


def is_comparison_dir(path: Path) -> bool:
    """Whether ``path`` holds the output of an earlier comparison (:data:`COMPARISON_FILES`)."""
    return all((path / name).is_file() for name in COMPARISON_FILES)


def log_path(directory: Path, scenario: str, label: str) -> Path:
    """Where the per-step log of one run lives inside a comparison directory."""
    return directory / "logs" / f"{scenario}__{label}.csv"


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
        out_dir: Output directory: new, empty, or an earlier comparison's (replaced as a
            whole when the comparison has finished).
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
        OutputError: ``out_dir`` cannot be made, or is a directory with other content than
            an earlier comparison's (nothing is run).
        ValueError: ``jobs`` is not a positive integer.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    scenarios: list[Scenario] = [load_scenario(p, overrides) for p in scenario_paths]
    if backends:
        scenarios = [s.with_backends(list(backends)) for s in scenarios]
    first_of: dict[str, Scenario] = {}
    for scenario in scenarios:
        other = first_of.setdefault(scenario.name, scenario)
        if other is not scenario:
            raise ScenarioError(
                f"{scenario.source}: key 'name': {scenario.name!r} is also the name of "
                f"{other.source}; the scenarios of one comparison need distinct names (they "
                "name its logs and report sections)"
            )
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"cannot write the comparison to {out_dir}: a file is in its place")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not is_comparison_dir(out_dir):
        raise OutputError(
            f"will not replace {out_dir}: it is neither empty nor the output of an earlier "
            f"comparison (no {' and '.join(COMPARISON_FILES)}); give a new or empty directory"
        )
    # before any run: the results are written next to out_dir, then moved in place
    make_output_dir(out_dir.parent)
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    except OSError as exc:
        raise OutputError(f"cannot write the comparison next to {out_dir}: {exc}") from exc
    try:
        make_public(staging)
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
        results, table = _run_all(tasks, jobs, progress, sensitivity)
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
        if out_dir.exists():
            shutil.rmtree(out_dir)
        staging.rename(out_dir)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return out_dir


def _run_all(
    tasks: Sequence[tuple[Scenario, BackendRun]], jobs: int, progress: bool, sensitivity: bool
) -> tuple[list[RunResult], pd.DataFrame | None]:
    """Every run's result, in the order of ``tasks``, and the CoP sensitivity table (None
    when not asked for)."""
    from wbc.sensitivity.icub import icub_backend_sensitivity

    if jobs == 1 or len(tasks) + sensitivity == 1:
        done = [run_backend(scenario, run, progress=progress) for scenario, run in tasks]
        return done, icub_backend_sensitivity() if sensitivity else None
    # spawn, not fork: each worker starts clean (no copied solver or MuJoCo state).
    context = multiprocessing.get_context("spawn")
    workers = min(jobs, len(tasks) + sensitivity)
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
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
