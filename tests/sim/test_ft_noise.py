"""Sensor noise reaches the jerk's commands and not the QP's or the SOCP's, which never read
the measured wrenches (ft_noise against two_feet_balancing, shortened)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wbc.metrics import continuity
from wbc.scenario import load_scenario
from wbc.sim.runner import run_backend

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
SHORT = [("simulation.duration", 3.0), ("simulation.settle_time", 0.3)]


def commands(name: str, label: str):
    scenario = load_scenario(SCENARIOS / f"{name}.yaml", SHORT)
    result = run_backend(scenario, scenario.backend_run(label))
    assert result.outcome == "completed"
    return result.log


@pytest.mark.parametrize("label", ["qp", "socp", "jerk"])
def test_noise_reaches_only_the_controller_that_reads_it(label: str) -> None:
    noisy, clean = commands("ft_noise", label), commands("two_feet_balancing", label)
    components = ("fx", "fy", "fz", "mx", "my", "mz")
    measured = [f"{foot}_meas_{c}" for foot in ("left", "right") for c in components]
    assert not np.allclose(noisy[measured], clean[measured])  # the sensors did differ
    commanded = [f"{foot}_cmd_{c}" for foot in ("left", "right") for c in components]
    commanded += [c for c in noisy.columns if c.startswith("tau_")]
    if label == "jerk":
        for foot in ("left", "right"):
            noisy_tv = continuity(noisy, foot, "cmd")[f"{foot}_cmd_force_total_variation_N"]
            clean_tv = continuity(clean, foot, "cmd")[f"{foot}_cmd_force_total_variation_N"]
            assert noisy_tv > 1.1 * clean_tv, foot
    else:
        np.testing.assert_array_equal(noisy[commanded].to_numpy(), clean[commanded].to_numpy())
