"""What each run's linear momentum loop predicts for a scenario's pushes.

:class:`wbc.closed_loop.LinearLoop` of the run's gains, driven by the scenario's
disturbances as the runner applies them (per physics step), from rest at the first
disturbance: the CoM error the law would give with its wrenches realised and its
constraints inactive. Where a run leaves this prediction, a constraint (a QP's infeasible
problem, a friction or CoP limit) or a nonlinearity took over (docs/scenarios.md).
"""

from __future__ import annotations

import numpy as np

from wbc.scenario import BackendRun, Scenario
from wbc.sim.runner import external_wrenches, momentum_loop

__all__ = ["predicted_com_error", "push_axes"]


def push_axes(scenario: Scenario) -> tuple[int, ...]:
    """World axes (0 x, 1 y, 2 z) along which some disturbance pushes (non-zero force)."""
    return tuple(
        axis for axis in range(3) if any(d.force[axis] != 0.0 for d in scenario.disturbances)
    )


def predicted_com_error(
    scenario: Scenario, run: BackendRun, mass: float, times: np.ndarray
) -> np.ndarray:
    """The CoM error the run's linear loop predicts, m, shape (n, 3), world axes.

    Zero before the first disturbance starts (the loop starts there at rest). The moments of
    the disturbances are left out: they act at the links, not about the CoM, and only the
    linear axes are predicted.

    Args:
        scenario: The scenario (its disturbances and the run's gains).
        run: One of its runs.
        mass: The robot's mass, kg.
        times: Times at which to predict, s, increasing, shape (n,).

    Raises:
        ValueError: The scenario has no disturbance.
    """
    if not scenario.disturbances:
        raise ValueError(f"scenario {scenario.name!r} has no disturbance to predict a response to")
    times = np.asarray(times, dtype=float)
    start = min(d.start for d in scenario.disturbances)
    step = scenario.simulation.timestep
    end = max(float(times[-1]) if len(times) else start, start)
    grid = start + step * np.arange(int(np.ceil((end - start) / step)) + 1)
    wrenches = external_wrenches(scenario.disturbances, grid)
    wrenches[:, 3:] = 0.0
    integral = momentum_loop(scenario, run).response(wrenches, step)[:, :3, 0]
    predicted = np.zeros((len(times), 3))
    after = times >= start
    for axis in range(3):
        predicted[after, axis] = np.interp(times[after], grid, integral[:, axis]) / mass
    return predicted
