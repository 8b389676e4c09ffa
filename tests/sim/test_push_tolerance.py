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
    assert result.fell == falls, (result.outcome, result.outcome_reason)
    assert result.outcome in (("fell", "collapsed") if falls else ("completed", "degraded"))
    if falls:  # during or soon after the push, not later for another reason
        assert push.start < result.fall_time < push.start + 1.5


@pytest.mark.parametrize(("k_zeta", "falls"), [(1.0, False), (2.0, True)])
def test_a_faster_zeta_tolerates_a_smaller_push(k_zeta: float, falls: bool) -> None:
    """docs/jerk.md, K_zeta: driving zeta faster shrinks the excursion the linear loop predicts
    but lowers the push the jerk withstands (forward: 84.4 N with K_zeta = 1, 76.9 N with 2)."""
    loaded = load_scenario(SCENARIOS / "push_forward_100N.yaml")
    index = [run.label for run in loaded.backends].index("jerk")
    loaded = load_scenario(
        loaded.source,
        [("disturbances.0.force.0", 80.0), (f"backends.{index}.options.k_zeta", k_zeta)],
    )
    result = run_backend(loaded, loaded.backend_run("jerk"))
    assert result.fell == falls, (result.outcome, result.outcome_reason)
    assert result.outcome in (("fell", "collapsed") if falls else ("completed", "degraded"))


@pytest.mark.parametrize(("label", "falls"), [("qp", False), ("jerk", True)])
def test_a_70_newton_side_push_topples_only_the_jerk(label: str, falls: bool) -> None:
    """docs/scenarios.md: sideways the QP withstands 84 N, the jerk 56 N (+y)."""
    loaded = load_scenario(
        SCENARIOS / "push_forward_100N.yaml", [("disturbances.0.force", [0.0, 70.0, 0.0])]
    )
    result = run_backend(loaded, loaded.backend_run(label))
    assert result.fell == falls, (result.outcome, result.outcome_reason)
    assert result.outcome in (("fell", "collapsed") if falls else ("completed", "degraded"))
