"""Chatter the control rate does not resolve is reported, and smooth motion is not."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wbc.scenario import load_scenario
from wbc.sim.chatter import ChatterMonitor
from wbc.sim.runner import run_backend

PERIOD, SUBSTEPS = 0.01, 10
BALANCING = Path(__file__).resolve().parents[2] / "scenarios" / "two_feet_balancing.yaml"


def simulate(velocity, seconds: float = 1.0) -> ChatterMonitor:
    """Integrate a joint velocity given per physics step; feed the control steps."""
    monitor = ChatterMonitor(("a", "b"), PERIOD)
    h = PERIOD / SUBSTEPS
    s = np.zeros(2)
    for k in range(round(seconds / h)):
        v = velocity(k, k * h)
        if k % SUBSTEPS == 0:
            monitor.update(k * h, s.copy(), v)
        s = s + h * v
    return monitor


def test_a_period_two_oscillation_is_chatter() -> None:
    monitor = simulate(lambda k, t: np.array([0.0, 24.0 * (-1) ** k]))
    (event,) = monitor.events()[-1:]
    assert event.startswith("chatter from 0.010 s (b:")
    assert "not at rest at the start: b at 24.0 rad/s" in monitor.events()[0]


def test_smooth_fast_motion_is_not() -> None:
    """2 rad amplitude at 2 Hz: 25 rad/s peak speed, 316 rad/s^2 peak acceleration."""
    omega = 2 * np.pi * 2.0
    monitor = simulate(lambda k, t: np.array([2 * omega * np.sin(omega * t), 0.0]))
    assert monitor.events() == []


def test_a_short_burst_is_not() -> None:
    """An impact-like burst shorter than the sustain time."""
    monitor = simulate(lambda k, t: np.array([30.0 * (-1) ** k if 0.3 < t < 0.35 else 0.0, 0.0]))
    assert monitor.events() == []


def test_the_second_robot_without_armature_chatters_in_the_open() -> None:
    """iCubGenova04's links of 1e-5 kg m^2 chatter under the settling PD at the 1 ms step
    when the plant has no reflected motor inertia; its config's armature removes it."""
    scenario = load_scenario(
        BALANCING,
        [("robot", "iCubGenova04"), ("simulation.duration", 0.2), ("actuation.armature", 0.0)],
    )
    without = run_backend(scenario, scenario.backend_run("qp"))
    assert any(e.startswith("not at rest at the start") for e in without.events)
    scenario = load_scenario(BALANCING, [("robot", "iCubGenova04"), ("simulation.duration", 0.2)])
    with_armature = run_backend(scenario, scenario.backend_run("qp"))
    assert not any("chatter" in e or "not at rest" in e for e in with_armature.events)
