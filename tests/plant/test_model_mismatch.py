"""A mass error biases the jerk law's momentum rate like a force/torque offset along z."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wbc.metrics import run_metrics
from wbc.robot.model import GRAVITY
from wbc.scenario import load_scenario
from wbc.sim.runner import run_backend

MODEL_MISMATCH = Path(__file__).resolve().parents[2] / "scenarios" / "model_mismatch.yaml"


def test_the_jerks_com_height_offset_under_a_mass_error() -> None:
    """The controller's mass is s m: it reads the true wrenches, m g, against its s m g, a
    rate bias delta_z = (1 - s) m g. At rest the momentum-error integral settles at
    -(K_d + 1) delta_z / K_p (docs/scenarios.md, the force/torque offset), whose linear part
    is s m (c - c_d): c_z - c_d,z = (K_d + 1) (s - 1) g / (K_p s)."""
    scale = 0.995
    scenario = load_scenario(MODEL_MISMATCH, [("model_error.dynamics_scale", scale)])
    run = scenario.backend_run("jerk")
    result = run_backend(scenario, run)
    assert result.outcome == "completed"
    k_p = run.options["kp"][2]
    k_d = 2 * np.sqrt(k_p)
    predicted = (k_d + 1) * (scale - 1) * GRAVITY / (k_p * scale)
    metrics = run_metrics(result.log, ("left", "right"), "", "jerk", "jerk", "completed", None)
    assert metrics["com_offset_end_z_m"] == pytest.approx(predicted, rel=0.03)
