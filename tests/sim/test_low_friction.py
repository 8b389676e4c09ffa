"""low_friction: the friction limit binds, and each backend's set decides how close to the
cone its wrenches go (the exact cone for the SOCP, inscribed polygons for the QP)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wbc.metrics import max_commanded_friction_use
from wbc.robot import load_robot
from wbc.scenario import load_scenario
from wbc.sim.runner import foot_contacts, run_backend

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
COMPONENTS = ("fx", "fy", "fz", "mx", "my", "mz")


@pytest.fixture(scope="module")
def runs():
    scenario = load_scenario(SCENARIOS / "low_friction.yaml", [("simulation.duration", 4.0)])
    contacts = foot_contacts(scenario, load_robot(scenario.robot))
    logs = {}
    for run in scenario.backends:
        result = run_backend(scenario, run)
        assert result.outcome == "completed", (run.label, result.outcome)
        logs[run.label] = (run, result.log)
    return scenario, contacts, logs


def own_wrenches(log, foot: str) -> np.ndarray:
    """The commanded wrenches of ``foot`` at the steps without a fallback, shape (N, 6)."""
    w = log[[f"{foot}_cmd_{c}" for c in COMPONENTS]].to_numpy()
    return w[~log["fallback"].to_numpy(dtype=bool) & ~np.isnan(w).any(axis=1)]


def test_every_wrench_is_in_its_backend_set(runs) -> None:
    _, contacts, logs = runs
    for label, (run, log) in logs.items():
        for foot, contact in contacts.items():
            w = own_wrenches(log, foot)
            assert len(w) > 300, (label, foot)
            if run.backend == "qp":
                rows = contact.linearized(dict(run.options)["n_facets"])
                assert (w @ rows.C.T - rows.b).max() < 1e-6, (label, foot)
            else:
                assert contact.contains(w, tol=1e-6).all(), (label, foot)


def test_the_cone_binds_and_the_polygons_stop_short(runs) -> None:
    scenario, contacts, logs = runs
    feet = tuple(contacts)
    use = {
        label: max_commanded_friction_use(log, feet, scenario.contacts.mu)
        for label, (_, log) in logs.items()
    }
    assert use["socp"] == pytest.approx(1.0, abs=1e-3)  # on the exact cone
    assert 0.97 < use["qp_12facets"] < 0.995  # the 12-gon's radius is >= cos(15 deg) = 0.966
    assert use["qp_4facets"] < 0.95  # the square's vertices are on the axes, the demand is not
