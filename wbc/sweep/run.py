"""``wbc sweep``: validate the spec, open the output directory, run what is not done yet on
Dask, write the report.

Order: the spec and every variant are validated (:mod:`wbc.sweep.plan`) and the output
directory is checked and locked (:mod:`wbc.sweep.store`) before any run. Then the nominal
runs that time the push phases (reused from ``phases.json`` on a rerun), the runs, the
bisections of the push limits, or the tuning protocol's training and held-out runs; each
finished batch is written at once, and runs and bisections already in the directory are
skipped. Last, the parts are merged and ``index.html`` is written from every result of the
current plan.
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from wbc.sweep import tune as tuning
from wbc.sweep.axes import PhaseTimes
from wbc.sweep.engine import check_scheduler, connect, stream
from wbc.sweep.plan import LimitTask, RunTask, SweepPlan, Variant
from wbc.sweep.results import provenance
from wbc.sweep.spec import SweepSpecError, load_spec
from wbc.sweep.store import SweepStore
from wbc.sweep.task import error_row, limit_error_row, limit_in_worker, run_in_worker

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["execute_limits", "execute_runs", "nominal_phases", "plan_frame", "run_sweep"]

PHASES_FILE = "phases.json"

RunResult = tuple[dict[str, Any], bytes | None]
"""What a run task gives: its row and, when it keeps one, its per-step log (Parquet)."""


def _failed_run(task: RunTask, message: str) -> RunResult:
    return {
        **error_row(task, "crashed", message),
        **provenance(task.code_version, task.variant_id),
    }, None


def _failed_limit(task: LimitTask, message: str) -> dict[str, Any]:
    return {
        **limit_error_row(task, "crashed", message),
        **provenance(task.code_version, task.variant_id),
    }


def execute_runs(
    client: Client,
    store: SweepStore,
    tasks: Sequence[RunTask],
    progress: bool | None,
    what: str,
) -> None:
    """Run the tasks whose results the directory lacks; write each batch as it finishes."""
    done = store.finished("results")
    todo = list({t.run_id: t for t in tasks if t.run_id not in done}.values())

    def write(batch: list[tuple[RunTask, RunResult]]) -> None:
        logs = {task.run_id: log for task, (_, log) in batch if log is not None}
        store.append("results", [row for _, (row, _) in batch], logs)

    skipped = len({t.run_id for t in tasks}) - len(todo)
    stream(client, run_in_worker, todo, write, _failed_run, what, skipped, progress)


def execute_limits(
    client: Client, store: SweepStore, tasks: Sequence[LimitTask], progress: bool | None
) -> None:
    """Bisect the limits the directory lacks."""
    done = store.finished("limits")
    todo = list({t.limit_id: t for t in tasks if t.limit_id not in done}.values())

    def write(batch: list[tuple[LimitTask, dict[str, Any]]]) -> None:
        store.append("limits", [row for _, row in batch])

    stream(
        client,
        limit_in_worker,
        todo,
        write,
        _failed_limit,
        "limits",
        len(tasks) - len(todo),
        progress,
    )


def nominal_phases(
    plan: SweepPlan, store: SweepStore, client: Client, progress: bool | None
) -> list[RunTask]:
    """Time the push phases of every contact-switching base from its nominal run.

    Returns:
        The nominal run tasks.

    Raises:
        SweepSpecError: A nominal run gave no result or no usable switch.
    """
    bases = [b for b in plan.bases if plan.needs_nominal(b)]
    if not bases:
        return []
    cached = json.loads(store.read_file(PHASES_FILE) or "{}")
    tasks = {b.path: plan.nominal_task(b) for b in bases}
    missing = [t for t in tasks.values() if t.run_id not in cached]
    logs: dict[str, RunResult] = {}

    def write(batch: list[tuple[RunTask, RunResult]]) -> None:
        logs.update((task.run_id, result) for task, result in batch)
        kept = {task.run_id: log for task, (_, log) in batch if log is not None}
        store.append("results", [row for _, (row, _) in batch], kept)

    stream(client, run_in_worker, missing, write, _failed_run, "nominal", 0, progress)
    for task in missing:
        row, log = logs[task.run_id]
        if row["status"] != "ok" or log is None:
            raise SweepSpecError(
                f"{plan.spec.source}: the nominal run of {task.path} ({task.label}) that times "
                f"the push phases gave no result: {row['status']}: {row['error']}"
            )
        frame = pd.read_parquet(io.BytesIO(log))
        feet = frame["active"].str.count(r"\+").to_numpy() + 1
        times = PhaseTimes.from_log(
            frame["time"].to_numpy(), feet, float(row["simulated_s"]), task.run_id
        )
        cached[task.run_id] = {**times._asdict(), "outcome": row["outcome"], "label": task.label}
    store.write_file(PHASES_FILE, json.dumps(cached, indent=1, sort_keys=True))
    fields = PhaseTimes._fields
    plan.set_phases(
        {path: PhaseTimes(**{k: cached[t.run_id][k] for k in fields}) for path, t in tasks.items()}
    )
    return list(tasks.values())


def run_tuning(
    plan: SweepPlan, store: SweepStore, client: Client, progress: bool | None
) -> list[RunTask]:
    """The tuning protocol (:mod:`wbc.sweep.tune`): every evaluation on the training
    variants, then the defaults and the chosen gains on the held-out ones.

    Returns:
        Every run task of the protocol (none when the spec has no ``tune`` section).
    """
    spec = plan.spec
    tune = spec.tune
    if tune is None:
        return []
    designs = {label: tuning.design(tune, label) for label in tune.parameters}
    tasks = _evaluation_tasks(plan, designs, plan.variants(spec.repeats.seeds), "train")
    execute_runs(client, store, tasks, progress, "training")
    ranking = tuning.rank_evaluations(plan_frame(tasks, store.read("results")), tune)
    chosen = tuning.best(ranking)
    kept = {
        label: [e for e in evaluations if e.gains_id in (tuning.DEFAULT, chosen.get(label))]
        for label, evaluations in designs.items()
    }
    tasks += _evaluation_tasks(plan, kept, plan.variants(tune.held_out), "test")
    execute_runs(client, store, tasks, progress, "held-out")
    return tasks


def _evaluation_tasks(
    plan: SweepPlan,
    designs: Mapping[str, Sequence[tuning.Evaluation]],
    variants: Sequence[Variant],
    which: str,
) -> list[RunTask]:
    """The run tasks of every evaluation of each label's design on ``variants``, their rows
    marked with the set (``which``: ``"train"`` or ``"test"``) and the gains."""
    tasks: list[RunTask] = []
    for label, evaluations in designs.items():
        for evaluation in evaluations:
            tasks += plan.run_tasks(
                variants,
                {label: evaluation.overrides},
                {
                    "set": which,
                    "gains_id": evaluation.gains_id,
                    "gains": tuning.gains_json(evaluation),
                },
                labels=[label],
            )
    return tasks


def plan_frame(tasks: Sequence[RunTask], results: pd.DataFrame) -> pd.DataFrame:
    """The plan's rows (its columns for every task) joined with their results by run id."""
    plan = pd.DataFrame(
        [{"run_id": t.run_id, "backend": t.label, **dict(t.columns)} for t in tasks]
    )
    if plan.empty:
        return plan
    if results.empty:
        return plan.assign(status="missing")
    own = [c for c in results.columns if c not in plan.columns or c == "run_id"]
    frame = plan.merge(results[own], on="run_id", how="left")
    frame["status"] = frame["status"].fillna("missing")
    return frame


def run_sweep(
    spec_path: str | Path,
    out: str | Path,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool | None = None,
) -> Path:
    """Run a sweep (see the module docstring).

    Args:
        spec_path: The sweep spec.
        out: Output directory (new, empty, or this sweep's: then resumed).
        scheduler: Address of a running Dask scheduler; None starts a local cluster.
        workers: Worker processes of the local cluster (default: the cores).
        progress: Progress bars on stderr: True or False to force, None on a terminal.

    Returns:
        The output directory.

    Raises:
        SweepSpecError: The spec or a variant is invalid (nothing run, nothing written).
        OutputError: The output directory is refused (nothing run).
        WbcError: The scheduler address is invalid (nothing written) or cannot be reached.
    """
    from wbc.sweep.report import write_report

    if scheduler is not None:
        check_scheduler(scheduler)
    spec = load_spec(spec_path)
    plan = SweepPlan(spec)
    with SweepStore.open(out, spec.name) as store:
        store.write_file("spec.yaml", spec.text)
        limit_tasks: list[LimitTask] = []
        with connect(scheduler, workers, store.scratch) as client:
            tasks = nominal_phases(plan, store, client, progress)
            if spec.tune is None:
                runs = plan.run_tasks(plan.variants(spec.repeats.seeds))
                execute_runs(client, store, runs, progress, "runs")
                tasks += runs
                if spec.limits is not None:
                    limit_tasks = plan.limit_tasks()
                    execute_limits(client, store, limit_tasks, progress)
            else:
                tasks += run_tuning(plan, store, client, progress)
        store.compact("results")
        store.compact("limits")
        write_report(store, plan, tasks, limit_tasks)
    return store.root
