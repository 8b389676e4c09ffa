"""A push's CoM response in MuJoCo against the linear closed loop each backend's law implies.

The QP realises ``H_dot*`` of the momentum task, a second-order CoM loop; the jerk law of
eq. 21 gives a third-order one with a slow real pole in (-1, 0) 1/s, because the contact
wrenches it reads do not see the push (docs/jerk.md, "The closed loop of the law"). Both
models are written out here from the laws and integrated with the push's force; the poles the
package states (``closed_loop_poles``) must be theirs.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from wbc.robot import load_robot
from wbc.scenario import load_scenario, parse_override
from wbc.sim.runner import build_controller, run_backend

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
START, DURATION, PEAK = 1.0, 0.2, 20.0  # s, s, N: a forward half-sine on the chest
END = 3.5  # s


def push_force(t: float) -> float:
    elapsed = t - START
    return PEAK * np.sin(np.pi * elapsed / DURATION) if 0.0 <= elapsed < DURATION else 0.0


def qp_matrix(kp: float, kd: float) -> np.ndarray:
    """CoM error e, e_dot: ``e_ddot = -Kd e_dot - Kp e + F / m``."""
    return np.array([[0.0, 1.0], [-kp, -kd]])


def jerk_matrix(kp: float, kd: float, ko: float) -> np.ndarray:
    """``(I, H~, y)``: ``I_dot = H~``, ``H~_dot = y + F``, and eq. 21 with the measured
    momentum rate ``y``: ``y_dot = -(Kd + 1) y - (Kd + 1/Ko + Kp) H~ - Kp I``."""
    return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-kp, -(kd + 1.0 / ko + kp), -(kd + 1.0)]])


@pytest.fixture(scope="module")
def runs() -> dict[str, tuple[np.ndarray, np.ndarray, object]]:
    """Per label: time, CoM x error (m) and the run's controller."""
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
    robot = load_robot(scenario.robot)
    out = {}
    for label in ("qp", "jerk"):
        run = scenario.backend_run(label)
        result = run_backend(scenario, run)
        assert result.outcome == "completed", result.outcome
        log = result.log
        error = (log.com_x - log.com_ref_x).to_numpy()
        out[label] = (log.time.to_numpy(), error, build_controller(scenario, run, robot))
    return out


def model_com_error(matrix: np.ndarray, gain: float, times: np.ndarray) -> np.ndarray:
    """The first state of ``x_dot = matrix x + e_2 gain F(t)`` from rest at the push."""
    size = matrix.shape[0]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        forcing = np.zeros(size)
        forcing[1] = gain * push_force(t)
        return matrix @ x + forcing

    window = times >= START
    solution = solve_ivp(
        rhs, (START, times[-1]), np.zeros(size), t_eval=times[window], max_step=1e-3, rtol=1e-9
    )
    return solution.y[0]


def test_the_stated_poles_are_those_of_the_laws(runs) -> None:
    qp, jerk = runs["qp"][2], runs["jerk"][2]
    momentum, law = qp.momentum_task.gains, jerk.backend.gains
    qp_poles = np.linalg.eigvals(qp_matrix(momentum.kp_com[0], momentum.kd_com[0]))
    jerk_poles = np.linalg.eigvals(jerk_matrix(law.kp[0], law.kd[0], law.ko[0]))
    np.testing.assert_allclose(qp.closed_loop_poles()[0], np.sort_complex(qp_poles), atol=1e-9)
    np.testing.assert_allclose(jerk.closed_loop_poles()[0], np.sort_complex(jerk_poles), atol=1e-9)


@pytest.mark.parametrize("label", ["qp", "jerk"])
def test_the_push_response_is_the_linear_closed_loop(runs, label: str) -> None:
    times, error, controller = runs[label]
    mass = controller.robot.mass
    if label == "qp":
        g = controller.momentum_task.gains
        predicted = model_com_error(qp_matrix(g.kp_com[0], g.kd_com[0]), 1.0 / mass, times)
    else:
        g = controller.backend.gains
        predicted = model_com_error(jerk_matrix(g.kp[0], g.kd[0], g.ko[0]), 1.0, times) / mass
    measured = error[times >= START] - error[times >= START][0]
    peak = np.abs(predicted).max()
    assert np.abs(measured - predicted).max() < 0.05 * peak
    assert np.abs(measured).max() == pytest.approx(peak, rel=0.05)


def test_the_jerk_recovers_at_its_slow_pole(runs) -> None:
    times, error, controller = runs["jerk"]
    slow = controller.backend.gains.closed_loop_poles()[0, -1]
    assert abs(slow.imag) < 1e-12 and -1.0 < slow.real < 0.0
    late = (times > START + 1.5) & (times < END)
    rate = np.polyfit(times[late], np.log(np.abs(error[late])), 1)[0]
    assert rate == pytest.approx(slow.real, rel=0.1)
    # and the QP is back within 1 % of its excursion by then, the jerk not within 30 %
    qp_times, qp_error, _ = runs["qp"]
    qp_at, at = np.searchsorted(qp_times, START + 1.5), np.searchsorted(times, START + 1.5)
    assert abs(qp_error[qp_at]) < 0.01 * np.abs(qp_error).max()
    assert abs(error[at]) > 0.3 * np.abs(error).max()
