"""A push's CoM response in MuJoCo against the linear loop each backend's law closes.

The QP realises ``H_dot*`` of the momentum task, a second-order CoM loop; the jerk law of
eq. 21 closes a third-order one with a slow real pole in (-1, 0) 1/s, because the contact
wrenches it reads do not see the push (docs/jerk.md, "The closed loop of the law"). The
predictions are ``wbc.sim.linear_model.predicted_com_error``'s (the report's figure).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import pytest

from wbc.metrics import com_error
from wbc.robot import load_robot
from wbc.scenario import load_scenario, parse_override
from wbc.sim.linear_model import predicted_com_error
from wbc.sim.runner import build_controller, run_backend

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
START, DURATION, PEAK = 1.0, 0.2, 20.0  # s, s, N: a forward half-sine on the chest
END = 3.5  # s


class PushRun(NamedTuple):
    """One backend's run under the push, from the push's start on."""

    times: np.ndarray  # s
    measured: np.ndarray  # CoM x error less its value at the start, m
    predicted: np.ndarray  # the linear loop's, m
    log: pd.DataFrame  # the whole run's log


@pytest.fixture(scope="module")
def runs() -> dict[str, PushRun]:
    push = {
        "link": "chest",
        "force": [PEAK, 0.0, 0.0],
        "start": START,
        "duration": DURATION,
        "profile": "half_sine",
    }
    overrides = [
        parse_override(f"simulation.duration={END}"),
        parse_override("disturbances=" + json.dumps([push])),
    ]
    scenario = load_scenario(SCENARIOS / "push_recovery.yaml", overrides)
    mass = load_robot(scenario.robot).model.mass
    out = {}
    for label in ("qp", "jerk"):
        run = scenario.backend_run(label)
        result = run_backend(scenario, run)
        assert result.outcome == "completed", result.outcome
        log = result.log[result.log.time >= START]
        times = log.time.to_numpy()
        measured = com_error(log)[:, 0]
        predicted = predicted_com_error(scenario, run, mass, times)
        assert np.all(predicted[:, 1:] == 0.0)  # the push is along x
        out[label] = PushRun(times, measured - measured[0], predicted[:, 0], result.log)
    return out


@pytest.mark.parametrize("label", ["qp", "jerk"])
def test_the_push_response_is_the_linear_loop(runs, label: str) -> None:
    _, measured, predicted, _ = runs[label]
    peak = np.abs(predicted).max()
    assert np.abs(measured - predicted).max() < 0.05 * peak
    assert np.abs(measured).max() == pytest.approx(peak, rel=0.05)


def test_the_jerk_is_five_times_softer_against_the_push(runs) -> None:
    qp, jerk = (np.abs(runs[label].measured).max() for label in ("qp", "jerk"))
    assert 4.0 < jerk / qp < 6.0


def test_the_jerk_recovers_at_its_slow_pole(runs) -> None:
    scenario = load_scenario(SCENARIOS / "push_recovery.yaml")
    robot = load_robot(scenario.robot)
    loop = build_controller(scenario, scenario.backend_run("jerk"), robot).momentum_loop()
    slow = loop.poles[0, -1]
    assert abs(slow.imag) < 1e-12 and -1.0 < slow.real < 0.0
    times, measured, _, _ = runs["jerk"]
    late = times > START + 1.5
    rate = np.polyfit(times[late], np.log(np.abs(measured[late])), 1)[0]
    assert rate == pytest.approx(slow.real, rel=0.1)
    # and the QP is back within 1 % of its excursion by then, the jerk not within 30 %
    for label, bound in (("qp", lambda r: r < 0.01), ("jerk", lambda r: r > 0.3)):
        times, measured, _, _ = runs[label]
        at = np.searchsorted(times, START + 1.5)
        assert bound(abs(measured[at]) / np.abs(measured).max()), label


def test_the_log_records_the_push_and_its_moment_about_the_com(runs) -> None:
    log = runs["qp"].log
    t = log.time.to_numpy()
    elapsed = t - START
    expected = np.where(
        (elapsed >= 0.0) & (elapsed < DURATION), PEAK * np.sin(np.pi * elapsed / DURATION), 0.0
    )
    np.testing.assert_allclose(log.push_fx, expected, atol=1e-9)
    assert np.all(log[["push_fy", "push_fz", "push_mx"]].abs().to_numpy() < 1e-9)
    pushed = expected > 1.0
    # about the CoM: the chest's CoM stands about a quarter metre above the robot's
    lever = log.push_my[pushed] / log.push_fx[pushed]
    assert np.all((lever > 0.15) & (lever < 0.35)), lever.describe()


def test_two_pushes_on_one_link_at_once_add_up() -> None:
    """Two overlapping disturbances on the chest act as their sum (as the log, the report's
    prediction and docs/scenarios.md say): the run equals one push of the summed force."""

    def run(forces: list[float]) -> pd.DataFrame:
        pushes = [
            {"link": "chest", "force": [f, 0.0, 0.0], "start": START, "duration": DURATION}
            for f in forces
        ]
        overrides = [
            parse_override("simulation.duration=1.5"),
            parse_override("disturbances=" + json.dumps(pushes)),
        ]
        scenario = load_scenario(SCENARIOS / "push_recovery.yaml", overrides)
        return run_backend(scenario, scenario.backend_run("qp")).log

    both, summed = run([15.0, 10.0]), run([25.0])
    columns = [c for c in summed.columns if not c.endswith("_time")]
    pd.testing.assert_frame_equal(both[columns], summed[columns])
    assert both.push_fx.max() == pytest.approx(25.0)
