"""Sweeps: many seeded variants of scenarios, every backend on each, run on Dask.

``wbc sweep SPEC.yaml --out DIR`` (docs/sweeps.md). One module per concept:

* :mod:`wbc.sweep.spec` - the spec file, validated like a scenario;
* :mod:`wbc.sweep.axes` - grid and random axes, the derived push axes and phase times;
* :mod:`wbc.sweep.seeds` - repeats and their seeds, paired across backends;
* :mod:`wbc.sweep.identity` - content hashes of runs and the code version;
* :mod:`wbc.sweep.plan` - the variants and tasks, validated before any run;
* :mod:`wbc.sweep.isolation` - each run in a child process (timeouts, crashes);
* :mod:`wbc.sweep.task` - what a worker does with a task;
* :mod:`wbc.sweep.engine` - the Dask cluster and the streaming of tasks;
* :mod:`wbc.sweep.results` - the row schema and Parquet;
* :mod:`wbc.sweep.store` - every file written, in one locked output directory;
* :mod:`wbc.sweep.stats` - Wilson intervals, paired differences, Pareto fronts;
* :mod:`wbc.sweep.tune` - the fair tuning protocol;
* :mod:`wbc.sweep.report` - ``index.html``;
* :mod:`wbc.sweep.run` - the order of it all (:func:`run_sweep`).

Importing this package imports none of them (a worker's child process stays light):
``wbc.sweep.run_sweep`` imports :mod:`wbc.sweep.run` on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from wbc.sweep.run import run_sweep

__all__ = ["run_sweep"]


def __getattr__(name: str) -> Any:
    if name == "run_sweep":
        from wbc.sweep.run import run_sweep

        return run_sweep
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
