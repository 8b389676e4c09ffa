"""The two single-push scenarios sit just past one side's push tolerance each, as their
descriptions and docs/scenarios.md say: forward the jerk falls and the QP stands, backward
the reverse."""

from __future__ import annotations

from pathlib import Path

import pytest

from wbc.scenario import load_scenario
from wbc.sim.runner import run_backend

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.mark.parametrize(
    ("scenario", "label", "falls"),
    [
        ("push_forward_100N", "jerk", True),
        ("push_forward_100N", "qp", False),
        ("push_backward_30N", "qp", True),
        ("push_backward_30N", "jerk", False),
    ],
)
def test_who_falls(scenario: str, label: str, falls: bool) -> None:
    loaded = load_scenario(SCENARIOS / f"{scenario}.yaml")
    (push,) = loaded.disturbances
    result = run_backend(loaded, loaded.backend_run(label))
    assert result.outcome == ("fell" if falls else "completed"), result.outcome
    if falls:  # during or soon after the push, not later for another reason
        assert push.start < result.fall_time < push.start + 1.5
