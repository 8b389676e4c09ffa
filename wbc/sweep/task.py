"""What a worker does with a task: run it in its child process and return one summary row.

:func:`execute_run` is the run itself (load the scenario with the task's overrides, run the
backend, compute its metrics): the child process calls it, and so does a serial run of the
same tasks. :func:`run_in_worker` and :func:`limit_in_worker` are the Dask tasks: they never
raise; a run that raises, exceeds its timeout or kills its process gives a row saying so.
"""

from __future__ import annotations

import io
import time
from typing import Any

from wbc.sweep.identity import code_version
from wbc.sweep.isolation import runner
from wbc.sweep.plan import LimitTask, RunTask
from wbc.sweep.results import provenance, survived

__all__ = ["error_row", "execute_run", "limit_error_row", "limit_in_worker", "run_in_worker"]


def execute_run(task: RunTask) -> tuple[dict[str, Any], bytes | None]:
    """Run one task here, in this process.

    Returns:
        Its row (without provenance) and, when the task keeps logs, its per-step log as
        Parquet bytes.
    """
    from wbc.metrics import run_metrics
    from wbc.robot.config import load_robot_config
    from wbc.scenario import load_scenario
    from wbc.sim.runner import run_backend

    cpu_start = time.process_time()
    scenario = load_scenario(task.path, task.overrides)
    run = scenario.backend_run(task.label)
    result = run_backend(scenario, run)
    feet = tuple(load_robot_config(scenario.robot).feet)
    metrics = run_metrics(
        result.log,
        feet,
        scenario.name,
        run.label,
        run.backend,
        result.outcome,
        result.fall_time,
        mu=scenario.contacts.mu,
    )
    for key in ("scenario", "outcome", "fell", "fall_time_s"):
        metrics.pop(key)
    row = {
        "run_id": task.run_id,
        "variant_id": task.variant_id,
        "backend": metrics.pop("backend"),
        "backend_name": metrics.pop("backend_name"),
        **dict(task.columns),
        "status": "ok",
        "outcome": result.outcome,
        "survived": survived(result.outcome),
        "fall_time_s": float("nan") if result.fall_time is None else result.fall_time,
        "outcome_time_s": float("nan") if result.outcome_time is None else result.outcome_time,
        "outcome_reason": result.outcome_reason,
        "events": "; ".join(result.events),
        "error": "",
        "timeout_s": task.timeout_s,
        "wall_time_s": result.wall_time,
        "cpu_time_s": time.process_time() - cpu_start,
        **metrics,
    }
    log = None
    if task.keep_log:
        buffer = io.BytesIO()
        result.log.to_parquet(buffer, index=False)
        log = buffer.getvalue()
    return row, log


def error_row(task: RunTask, status: str, message: str) -> dict[str, Any]:
    """The row of a run that gave no result."""
    return {
        "run_id": task.run_id,
        "variant_id": task.variant_id,
        "backend": task.label,
        "backend_name": "",
        **dict(task.columns),
        "status": status,
        "outcome": "",
        "survived": False,
        "fall_time_s": float("nan"),
        "outcome_time_s": float("nan"),
        "outcome_reason": "",
        "events": "",
        "error": message,
        "timeout_s": task.timeout_s,
        "wall_time_s": float("nan"),
        "cpu_time_s": float("nan"),
    }


def _finish(row: dict[str, Any], task: RunTask | LimitTask, started: float) -> dict[str, Any]:
    row["task_time_s"] = time.perf_counter() - started
    row.update(provenance(task.code_version, task.variant_id))
    return row


def _refusal(task: RunTask | LimitTask) -> str | None:
    mine = code_version()
    if mine != task.code_version:
        return f"the worker runs code version {mine}, the sweep {task.code_version}"
    return None


def run_in_worker(task: RunTask) -> tuple[dict[str, Any], bytes | None]:
    """The Dask task of one run: its row and (when asked) its log; never raises."""
    started = time.perf_counter()
    refusal = _refusal(task)
    if refusal is not None:
        return _finish(error_row(task, "refused", refusal), task, started), None
    result = runner().call(execute_run, (task,), task.timeout_s)
    if result.status != "ok":
        return _finish(error_row(task, result.status, result.value), task, started), None
    row, log = result.value
    return _finish(row, task, started), log


class _NoOutcomeError(Exception):
    """A closed loop of a bisection gave no outcome (it raised, timed out or crashed)."""


def limit_error_row(task: LimitTask, status: str, message: str, runs: int = 0) -> dict[str, Any]:
    """The row of a bisection that could not finish."""
    return {
        **_limit_identity(task),
        "status": status,
        "bracket": "",
        "withstood_N": float("nan"),
        "failed_N": float("nan"),
        "failure": "",
        "runs": runs,
        "error": message,
    }


def _limit_identity(task: LimitTask) -> dict[str, Any]:
    return {
        "limit_id": task.limit_id,
        "variant_id": task.variant_id,
        "backend": task.label,
        **dict(task.columns),
        "safe_N": task.safe,
        "unsafe_N": task.unsafe,
        "resolution_N": task.resolution,
    }


def limit_in_worker(task: LimitTask) -> dict[str, Any]:
    """The Dask task of one bisection (:func:`wbc.sim.limits.bisect`, each closed loop in the
    child process); never raises."""
    from wbc.sim.limits import bisect

    started = time.perf_counter()
    refusal = _refusal(task)
    if refusal is not None:
        return _finish(limit_error_row(task, "refused", refusal), task, started)
    runs = 0

    def failure_at(magnitude: float) -> str:
        nonlocal runs
        run = RunTask(
            run_id="",
            variant_id=task.variant_id,
            path=task.path,
            overrides=task.run_overrides(magnitude),
            label=task.label,
            timeout_s=task.timeout_s,
            keep_log=False,
            code_version=task.code_version,
            columns=(),
        )
        result = runner().call(execute_run, (run,), task.timeout_s)
        runs += 1
        if result.status != "ok":
            raise _NoOutcomeError(f"at {magnitude:g} N: {result.status}: {result.value}")
        row = result.value[0]
        if row["survived"]:
            return ""
        at = row["fall_time_s"]
        return row["outcome"] if at != at else f"{row['outcome']} at {at:.2f} s"

    try:
        bracket = bisect(failure_at, task.safe, task.unsafe, task.resolution)
    except _NoOutcomeError as exc:
        return _finish(limit_error_row(task, "exception", str(exc), runs), task, started)
    row = {
        **_limit_identity(task),
        "status": "ok",
        "bracket": bracket.status,
        "withstood_N": bracket.withstood,
        "failed_N": bracket.failed,
        "failure": bracket.failure,
        "runs": bracket.runs,
        "error": "",
    }
    return _finish(row, task, started)
