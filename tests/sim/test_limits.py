"""wbc limit: the bisection's bracket, its errors before any run, and a real push limit."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

import wbc.sim.limits as limits
from wbc.cli import main
from wbc.scenario import ScenarioError
from wbc.sim.limits import LIMIT_COLUMNS, bisect, find_limits

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
PUSH = SCENARIOS / "push_forward_100N.yaml"


def threshold(limit: float, direction: float = 1.0):
    """A fake closed loop that fails beyond ``limit`` (in ``direction``), counting its runs."""
    calls = []

    def failure_at(value: float) -> str:
        calls.append(value)
        return "fell" if direction * (value - limit) > 0 else ""

    return failure_at, calls


@pytest.mark.parametrize(("limit", "safe", "unsafe"), [(87.3, 50.0, 150.0), (-27.0, 0.0, -100.0)])
def test_the_bracket_holds_the_limit(limit: float, safe: float, unsafe: float) -> None:
    failure_at, calls = threshold(limit, math.copysign(1.0, unsafe - safe))
    bracket = bisect(failure_at, safe, unsafe, resolution=1.0)
    assert bracket.status == "bracketed" and bracket.failure == "fell"
    low, high = sorted((bracket.withstood, bracket.failed))
    assert low <= limit < high or low < limit <= high
    assert abs(bracket.failed - bracket.withstood) <= 1.0
    assert bracket.runs == len(calls) == 2 + math.ceil(math.log2(abs(unsafe - safe)))


def test_a_range_without_a_change_is_reported_not_bisected() -> None:
    failure_at, calls = threshold(200.0)
    assert bisect(failure_at, 50.0, 150.0, 1.0)[:4] == ("completes at unsafe", 150.0, math.nan, "")
    assert calls == [50.0, 150.0]
    failure_at, calls = threshold(10.0)
    bracket = bisect(failure_at, 50.0, 150.0, 1.0)
    assert (bracket.status, bracket.failed, bracket.failure, bracket.runs) == (
        "fails at safe",
        50.0,
        "fell",
        1,
    )


@pytest.mark.parametrize(
    ("key", "safe", "unsafe", "resolution", "message"),
    [
        ("disturbances.3.force.0", 50.0, 150.0, None, "'disturbances.3' needs an index below 1"),
        ("disturbances.0.forse", 50.0, 150.0, None, "key 'disturbances[0].forse'|unknown key"),
        ("disturbances.0.force.0", 50.0, 50.0, None, "two different numbers"),
        ("disturbances.0.force.0", 50.0, 150.0, 0.0, "--resolution must be a positive"),
    ],
)
def test_bad_requests_fail_before_any_run(
    monkeypatch: pytest.MonkeyPatch, key: str, safe: float, unsafe: float, resolution, message
) -> None:
    def no_run(*args, **kwargs):
        raise AssertionError("a closed loop ran")

    monkeypatch.setattr(limits, "run_backend", no_run)
    with pytest.raises(ScenarioError, match=message):
        find_limits(PUSH, key, safe, unsafe, resolution)


def test_the_jerk_push_limit_from_the_command_line(tmp_path: Path, capsys) -> None:
    """Coarse (4 runs): 75 N completes and 100 N does not (docs/scenarios.md: 85 / 90 N)."""
    arguments = ["limit", str(PUSH), "--key", "disturbances.0.force.0", "--safe", "50"]
    arguments += ["--unsafe", "150", "--resolution", "25", "--backend", "jerk"]
    assert main([*arguments, "--no-progress", "--out", str(tmp_path)]) == 0
    assert "push_forward_100N/jerk: disturbances.0.force.0 withstands 75, not 100" in (
        capsys.readouterr().out
    )
    table = pd.read_csv(tmp_path / "limits.csv")
    assert tuple(table.columns) == LIMIT_COLUMNS
    row = table.iloc[0]
    assert (row.backend, row.status, row.withstood, row.failed, row.runs) == (
        "jerk",
        "bracketed",
        75.0,
        100.0,
        4,
    )
    assert row.failure.startswith(("fell at ", "collapsed at "))  # the run's outcome label
