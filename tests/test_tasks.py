"""The momentum task against its law, written out in numpy."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.robot import Robot
from wbc.tasks import MomentumGains, MomentumReference, MomentumTask, References, TaskContext


def step(task: MomentumTask, state, reference: References, dt: float):
    """The task's reference and command of one step, as a controller with only this task."""
    momentum = task.reference(state, reference)
    return momentum, task.command(TaskContext(state, reference, momentum, None, dt))


def test_momentum_task_is_the_pd_and_pi_law(icub: Robot) -> None:
    model = icub.model
    rng = np.random.default_rng(3)
    state = model.snapshot(model.home_configuration(), rng.standard_normal(model.nv))
    gains = MomentumGains(
        kp_com=rng.uniform(1, 60, 3),
        kd_com=rng.uniform(0.1, 5, 3),
        kp_angular=rng.uniform(0.5, 2, 3),
        ki_angular=rng.uniform(0.1, 1, 3),
    )
    # Rows of a matrix and a strided column: any float64 layout must read as in numpy.
    trajectory = rng.standard_normal((5, 3))
    reference = References(
        com=state.com + 0.01 * trajectory[0],
        com_velocity=trajectory[1],
        com_acceleration=np.asfortranarray(rng.standard_normal((3, 2)))[:, 0],
        com_jerk=np.zeros(3),
        posture=state.s,
        posture_velocity=np.zeros(model.n),
        angular_momentum=trajectory[3],
        angular_momentum_rate=trajectory[4],
    )
    task = MomentumTask(gains)
    dt, integral = 0.01, np.zeros(3)
    for _ in range(3):
        momentum, command = step(task, state, reference, dt)
        np.testing.assert_allclose(
            momentum.rate,
            np.concatenate(
                [state.mass * reference.com_acceleration, reference.angular_momentum_rate]
            ),
            rtol=1e-15,
        )
        np.testing.assert_allclose(
            momentum.jerk, np.concatenate([state.mass * reference.com_jerk, np.zeros(3)]), rtol=0
        )
        error = state.momentum - np.concatenate(
            [state.mass * reference.com_velocity, reference.angular_momentum]
        )
        integral += error[3:] * dt
        linear = state.mass * (
            reference.com_acceleration
            - gains.kp_com * (state.com - reference.com)
            - gains.kd_com * (state.com_velocity - reference.com_velocity)
        )
        angular = (
            reference.angular_momentum_rate
            - gains.kp_angular * error[3:]
            - gains.ki_angular * integral
        )
        np.testing.assert_allclose(
            state.momentum - momentum.momentum, error, rtol=1e-14, atol=1e-12
        )
        np.testing.assert_allclose(
            command.momentum_rate, np.concatenate([linear, angular]), rtol=1e-13
        )
        np.testing.assert_allclose(task.angular_integral, integral, rtol=1e-14)
    task.reset()
    np.testing.assert_array_equal(task.angular_integral, 0.0)


def test_momentum_task_tracks_every_tasks_linear_reference(icub: Robot) -> None:
    """Another task's part of ``H_d`` reaches the linear command: ``H_dot*_lin = H_dot_d -
    Kp m (x - x_d) - Kd (m x_dot - H_d)`` with the sums (the QP and SOCP realise it), as the
    angular part already did."""
    model = icub.model
    rng = np.random.default_rng(5)
    state = model.snapshot(model.home_configuration(), rng.standard_normal(model.nv))
    gains = MomentumGains(kp_com=rng.uniform(1, 60, 3), kd_com=rng.uniform(0.1, 5, 3))
    reference = References.hold(state.com + 0.01 * rng.standard_normal(3), state.s)._replace(
        com_velocity=rng.standard_normal(3), com_acceleration=rng.standard_normal(3)
    )
    task = MomentumTask(gains)
    own = task.reference(state, reference)
    other = MomentumReference(
        momentum=np.concatenate([rng.standard_normal(3), np.zeros(3)]),
        rate=np.concatenate([rng.standard_normal(3), np.zeros(3)]),
        jerk=np.zeros(6),
    )
    summed = own + other
    command = task.command(TaskContext(state, reference, summed, None, 0.01))
    m = state.mass
    expected = (
        summed.rate[:3]
        - gains.kp_com * m * (state.com - reference.com)
        - gains.kd_com * (m * state.com_velocity - summed.momentum[:3])
    )
    np.testing.assert_allclose(command.momentum_rate[:3], expected, rtol=1e-12, atol=1e-10)
    alone = task.command(TaskContext(state, reference, own, None, 0.01))
    np.testing.assert_allclose(
        command.momentum_rate[:3] - alone.momentum_rate[:3],
        other.rate[:3] + gains.kd_com * other.momentum[:3],
        rtol=1e-12,
        atol=1e-10,
    )


def test_momentum_task_rejects_a_reference_of_the_wrong_size(icub: Robot) -> None:
    model = icub.model
    state = model.snapshot(model.home_configuration(), np.zeros(model.nv))
    reference = References.hold(state.com, state.s)._replace(com_velocity=np.zeros(2))
    with pytest.raises(ValueError, match=r"references.com_velocity has shape \(2,\)"):
        step(MomentumTask(), state, reference, 0.01)


def test_momentum_gains_loop_poles() -> None:
    """s^2 + Kd s + Kp on the CoM axes, s^2 + Kp_ang s + Ki_ang on the angular ones."""
    gains = MomentumGains(
        kp_com=np.array([50.0, 20.0, 10.0]),
        kd_com=np.array([2 * np.sqrt(50.0), 3.0, 10.0]),
        kp_angular=4.5,
        ki_angular=5.0,
    )
    poles = gains.momentum_loop().poles
    assert poles.shape == (6, 2)
    np.testing.assert_allclose(poles[0], -np.sqrt(50.0), atol=1e-6)  # critically damped
    np.testing.assert_allclose(poles[1], [-1.5 - np.sqrt(17.75) * 1j, -1.5 + np.sqrt(17.75) * 1j])
    np.testing.assert_allclose(poles[2], [-5 - np.sqrt(15), -5 + np.sqrt(15)])
    np.testing.assert_allclose(poles[3:], np.tile([-2.5, -2.0], (3, 1)))
