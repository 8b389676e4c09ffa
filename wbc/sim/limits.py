"""How far one key of a scenario can go before a backend fails: a bisection of closed loops.

``wbc limit SCENARIO --key KEY --safe A --unsafe B`` runs every (selected) backend run of the
scenario with ``KEY`` set to values between ``A`` and ``B`` (a peak push, a sensor offset, a
friction coefficient: any number of the file, addressed as ``--set`` addresses it). At ``A``
the run must complete and at ``B`` it must not (it falls, diverges or ends in an error); the
interval is halved until it is at most ``resolution`` wide. The answer is the pair (the last
value that completed, the first that did not): the limit lies between them, provided the
outcome changes only once between ``A`` and ``B``, which the bisection assumes and cannot
check. A run that completes at ``B`` or fails at ``A`` is reported as such, not bisected.

The resolution must be one a float can resolve between ``A`` and ``B`` (at least two units in
the last place of the larger) and need at most :data:`MAX_BISECTIONS` halvings: both are
checked before any run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from wbc.scenario import Scenario, ScenarioError, load_scenario
from wbc.sim.runner import run_backend

__all__ = [
    "LIMIT_COLUMNS",
    "MAX_BISECTIONS",
    "Bracket",
    "LimitResult",
    "bisect",
    "check_resolution",
    "find_limits",
    "most_runs",
]

MAX_BISECTIONS = 40
"""Most halvings of ``[safe, unsafe]`` (closed loops per backend run, beyond the first two)."""

#: Columns of ``limits.csv``, in order.
LIMIT_COLUMNS = (
    "scenario",
    "backend",
    "key",
    "safe",
    "unsafe",
    "resolution",
    "status",
    "withstood",
    "failed",
    "failure",
    "runs",
)


class Bracket(NamedTuple):
    """Where the outcome of a run changes.

    Attributes:
        status: ``"bracketed"``, ``"completes at unsafe"`` or ``"fails at safe"``.
        withstood: Last value that completed (NaN when even ``safe`` failed).
        failed: First value that did not (NaN when even ``unsafe`` completed).
        failure: The outcome at ``failed`` (``"fell at 2.60 s"``), empty when none.
        runs: Closed loops run.
    """

    status: str
    withstood: float
    failed: float
    failure: str
    runs: int


class LimitResult(NamedTuple):
    """One backend run's limit, a row of ``limits.csv`` (see :data:`LIMIT_COLUMNS`)."""

    scenario: str
    backend: str
    key: str
    safe: float
    unsafe: float
    resolution: float
    status: str
    withstood: float
    failed: float
    failure: str
    runs: int


def bisect(
    failure_at: Callable[[float], str], safe: float, unsafe: float, resolution: float
) -> Bracket:
    """Halve ``[safe, unsafe]`` until the change of outcome is at most ``resolution`` wide.

    Args:
        failure_at: The outcome of a run at a value: ``""`` when it completed, else what
            happened.
        safe: A value expected to complete.
        unsafe: A value expected to fail (may be below ``safe``).
        resolution: Width at which to stop, > 0, in the key's units.
    """
    failure = failure_at(safe)
    if failure:
        return Bracket("fails at safe", math.nan, safe, failure, 1)
    failure = failure_at(unsafe)
    if not failure:
        return Bracket("completes at unsafe", unsafe, math.nan, "", 2)
    withstood, failed, runs = safe, unsafe, 2
    while abs(failed - withstood) > resolution:
        middle = (withstood + failed) / 2.0
        outcome = failure_at(middle)
        runs += 1
        if outcome:
            failed, failure = middle, outcome
        else:
            withstood = middle
    return Bracket("bracketed", withstood, failed, failure, runs)


def check_resolution(safe: float, unsafe: float, resolution: float | None) -> float:
    """The bisection's resolution: ``resolution``, or ``|unsafe - safe| / 32`` when None.

    Raises:
        ScenarioError: ``safe`` and ``unsafe`` are not two finite numbers, or the resolution
            is not positive, is finer than a float resolves there, or needs more than
            :data:`MAX_BISECTIONS` halvings.
    """
    span = abs(unsafe - safe)
    if not (math.isfinite(span) and math.isfinite(safe + unsafe)) or safe == unsafe:
        raise ScenarioError(
            f"--safe and --unsafe must be two different numbers (their sum and difference "
            f"finite), got {safe}, {unsafe}"
        )
    width = span / 32.0 if resolution is None else resolution
    if not (math.isfinite(width) and width > 0.0):
        raise ScenarioError(f"--resolution must be a positive number, got {resolution}")
    finest = 2.0 * math.ulp(max(abs(safe), abs(unsafe)))
    if width < finest:
        raise ScenarioError(
            f"--resolution {width:g} is finer than a float resolves between {safe} and "
            f"{unsafe}: at least {finest:g}"
        )
    halvings = math.ceil(math.log2(span / width)) if width < span else 0
    if halvings > MAX_BISECTIONS:
        raise ScenarioError(
            f"--resolution {width:g} needs {halvings} halvings of [{safe:g}, {unsafe:g}] (as "
            f"many closed loops per backend run); at most {MAX_BISECTIONS}: give "
            f"--resolution >= {span / 2.0**MAX_BISECTIONS:g}"
        )
    return width


def most_runs(safe: float, unsafe: float, width: float) -> int:
    """The most closed loops :func:`bisect` runs for one backend run (both ends, then one
    per halving until the interval is at most ``width`` wide)."""
    return 2 + max(0, math.ceil(math.log2(abs(unsafe - safe) / width) - 1e-12))


def find_limits(
    path: str | Path,
    key: str,
    safe: float,
    unsafe: float,
    resolution: float | None = None,
    backends: Sequence[str] | None = None,
    overrides: Sequence[tuple[str, Any]] = (),
    progress: Callable[[str], None] | None = None,
) -> list[LimitResult]:
    """The limit of ``key`` for every (selected) backend run of a scenario file.

    Args:
        path: The scenario file.
        key: Dotted path to a number of the file (``disturbances.0.force.0``).
        safe: A value at which the runs are expected to complete.
        unsafe: One at which they are expected to fail.
        resolution: Width of the answer, in the key's units; ``|unsafe - safe| / 32`` when None.
        backends: Run labels (all runs when None).
        overrides: Other ``(KEY, VALUE)`` pairs, set first.
        progress: Called with a line per closed loop run.

    Raises:
        ScenarioError: The file, the key or a value is invalid (checked at both ends before any
            run), or the two ends or the resolution are (:func:`check_resolution`).
    """
    width = check_resolution(safe, unsafe, resolution)

    def scenario_at(value: float) -> Scenario:
        scenario = load_scenario(path, [*overrides, (key, value)])
        return scenario.with_backends(list(backends)) if backends else scenario

    first = scenario_at(safe)
    scenario_at(unsafe)  # every error before any run
    results = []
    for run in first.backends:

        def failure_at(value: float, label: str = run.label) -> str:
            scenario = scenario_at(value)
            result = run_backend(scenario, scenario.backend_run(label))
            if not result.fell:  # completed, or degraded: it stood
                outcome = ""
            elif result.fall_time is None:
                outcome = result.outcome
            else:
                outcome = f"{result.outcome} at {result.fall_time:.2f} s"
            if progress is not None:
                progress(f"{scenario.name}/{label} at {key} = {value:g}: {outcome or 'completed'}")
            return outcome

        bracket = bisect(failure_at, safe, unsafe, width)
        results.append(LimitResult(first.name, run.label, key, safe, unsafe, width, *bracket))
    return results
