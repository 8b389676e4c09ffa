"""The outcome labels: which run is degraded, and why (synthetic logs)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from wbc.sim.outcome import (
    DEGRADED_COM_ERROR,
    DEGRADED_POSTURE_ERROR,
    DEGRADED_TIME,
    FAILED,
    OUTCOMES,
    Outcome,
    degradation,
    saturated_steps,
)

DT = 0.01


def quiet_log(steps: int = 500) -> pd.DataFrame:
    """A run that stood well: small errors, no fallback, no torque clipped."""
    time = DT * np.arange(steps)
    return pd.DataFrame(
        {
            "time": time,
            "posture_error_norm": 0.1,
            "com_x": 0.0,
            "com_ref_x": 0.01,
            "com_y": 0.0,
            "com_ref_y": 0.0,
            "fallback": False,
            "tau_knee": 10.0,
            "tau_applied_knee": 10.0,
            "torque_saturated": False,
        }
    )


def test_a_run_that_stood_well_is_not_degraded() -> None:
    assert degradation(quiet_log(), DT) is None
    assert Outcome("completed").failed is False
    assert FAILED < set(OUTCOMES) and "degraded" not in FAILED


@pytest.mark.parametrize(
    ("column", "value", "reason"),
    [
        ("posture_error_norm", DEGRADED_POSTURE_ERROR + 0.1, "joint errors above"),
        ("com_x", DEGRADED_COM_ERROR + 0.05, "CoM more than"),
    ],
)
def test_far_from_a_reference_for_long_is_degraded(column: str, value: float, reason: str) -> None:
    """Longer than DEGRADED_TIME in all is degraded, from its first step; shorter is not."""
    for seconds, expected in ((DEGRADED_TIME * 0.8, False), (DEGRADED_TIME * 1.2, True)):
        log = quiet_log()
        far = np.zeros(len(log), dtype=bool)
        far[100 : 100 + round(seconds / DT / 2)] = True  # two separate stretches
        far[300 : 300 + round(seconds / DT / 2)] = True
        log.loc[far, column] = value
        outcome = degradation(log, DT)
        assert (outcome is not None) == expected, (seconds, outcome)
        if expected:
            assert outcome.label == "degraded" and reason in outcome.reason
            assert outcome.time == pytest.approx(1.0)


def test_mostly_fallbacks_or_saturated_torques_is_degraded() -> None:
    log = quiet_log()
    log.loc[log.index[:300], "fallback"] = True
    outcome = degradation(log, DT)
    assert outcome is not None and "60% of the steps solved by a fallback" in outcome.reason
    log = quiet_log()
    log.loc[log.index[200:], "torque_saturated"] = True
    assert saturated_steps(log).sum() == 300
    outcome = degradation(log, DT)
    assert outcome is not None and "with a saturated torque" in outcome.reason
    assert outcome.time == pytest.approx(2.0)
