"""The results table: one row per run (or per bisection), with a fixed set of columns.

A run's row holds, in this order: ``run_id``, ``variant_id``, ``backend`` (the run label),
``backend_name``; the columns the plan gives it (the sweep, commit, set, base scenario, seed
and repeat, one ``axis.KEY`` column per axis key, ``push_*`` for the push, the tuning's
``gains_id`` and ``gains``); ``status``, ``outcome``, ``survived``, ``fall_time_s``,
``outcome_time_s``, ``outcome_reason``, ``events``, ``error``, ``timeout_s``, ``wall_time_s``
(the runner's), ``cpu_time_s`` (the child's CPU time for loading, running and measuring);
every metric of :func:`wbc.metrics.run_metrics` (absent, so null, in a row without a run);
``task_time_s``
(the task's wall time) and the provenance (:func:`provenance`): ``scenario_hash``,
``code_version``, ``worker``, ``finished_at`` and one ``version_<package>`` per
:data:`wbc.sweep.identity.RUN_PACKAGES` and Python.

``status`` says whether the run gave a result: ``ok``; ``exception`` (the run raised; the
message and the end of the traceback are in ``error``), ``timeout`` (stopped after
``timeout_s``), ``crashed`` (its process died) or ``refused`` (the worker runs other code).
``outcome`` is the runner's label (:data:`wbc.sim.outcome.OUTCOMES`: ``completed``,
``degraded``, ``fell``, ``collapsed``, ``diverged``, ``error``) when ``status`` is ``ok``, else
empty, with when it was decided (``outcome_time_s``, NaN for ``completed``) and why
(``outcome_reason``); a run *survived* when it did not fail (:data:`SURVIVED_OUTCOMES`:
``completed`` or ``degraded``, as ``wbc limit`` counts a run that stood).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from wbc.sim.outcome import FAILED, OUTCOMES
from wbc.sweep.identity import host, run_versions

__all__ = [
    "NONDETERMINISTIC_COLUMNS",
    "SURVIVED_OUTCOMES",
    "from_parquet",
    "to_parquet",
]

SURVIVED_OUTCOMES = tuple(label for label in OUTCOMES if label not in FAILED)
"""Outcomes that count as a survival: the run stood to the end (``degraded``, ``completed``)."""

NONDETERMINISTIC_COLUMNS = frozenset(
    {
        "wall_time_s",
        "cpu_time_s",
        "task_time_s",
        "step_time_median_us",
        "step_time_p99_us",
        "step_time_max_us",
        "worker",
        "finished_at",
    }
)
"""Columns measured on the machine (times, where and when): the others are the same for the
same run wherever and however often it runs."""


def survived(outcome: str) -> bool:
    """Whether a run with this outcome survived."""
    return outcome in SURVIVED_OUTCOMES


def provenance(code_version: str, variant_id: str) -> dict[str, Any]:
    """The provenance columns of a row made now, in this process (``git_sha``, the client's
    commit, comes with the plan's columns)."""
    row: dict[str, Any] = {
        "scenario_hash": variant_id,
        "code_version": code_version,
        "worker": host(),
        "finished_at": datetime.now(UTC).isoformat(),
    }
    row.update({f"version_{name}": version for name, version in run_versions().items()})
    return row


def to_parquet(rows: Sequence[dict[str, Any]] | pd.DataFrame) -> bytes:
    """Rows (dicts, or a table) as one Parquet file (bytes)."""
    frame = rows if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows))
    table = pa.Table.from_pandas(frame, preserve_index=False)
    buffer = io.BytesIO()
    pq.write_table(table, buffer)
    return buffer.getvalue()


def from_parquet(parts: Sequence[bytes | str], key: str) -> pd.DataFrame:
    """The rows of several Parquet files (bytes or paths), columns unified (missing cells
    null), one row per ``key`` (the one finished last)."""
    tables = [pq.read_table(pa.BufferReader(p) if isinstance(p, bytes) else p) for p in parts]
    if not tables:
        return pd.DataFrame()
    frame = pa.concat_tables(tables, promote_options="permissive").to_pandas()
    frame = frame.sort_values("finished_at", kind="stable")
    return frame.drop_duplicates(key, keep="last").reset_index(drop=True)
