"""The per-step dynamics snapshot against independent computations and finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from tests.helpers import wrench_to_momentum_maps
from wbc.robot import Robot
from wbc.robot.model import RobotState


def random_state(icub: Robot, seed: int) -> tuple[np.ndarray, np.ndarray]:
    model = icub.model
    rng = np.random.default_rng(seed)
    q = model.home_configuration()
    q[model.q_index] += 0.3 * rng.standard_normal(model.n)
    q[:3] = rng.standard_normal(3)
    quat = rng.standard_normal(4)
    q[3:7] = quat / np.linalg.norm(quat)
    return q, rng.standard_normal(model.nv)


def moved(icub: Robot, q: np.ndarray, v: np.ndarray, dt: float) -> RobotState:
    """Snapshot at ``q (+) v dt`` with the same ``v`` (constant body twist of the base)."""
    return icub.model.snapshot(pin.integrate(icub.model.model, q, v * dt), v)


@pytest.mark.parametrize("seed", range(4))
def test_momentum_maps_match_the_formula_of_eq16(icub: Robot, seed: int) -> None:
    q, v = random_state(icub, seed)
    state = icub.model.snapshot(q, v)
    for foot in state.feet.values():
        omega = foot.rotation @ foot.twist[3:]
        lever_rate = foot.rotation @ foot.twist[:3] - state.com_velocity
        a_k, a_k_dot = wrench_to_momentum_maps(
            foot.rotation, foot.position - state.com, omega, lever_rate
        )
        np.testing.assert_allclose(foot.wrench_to_momentum, a_k, atol=1e-12)
        np.testing.assert_allclose(foot.wrench_to_momentum_dot, a_k_dot, atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_rates_are_time_derivatives(icub: Robot, seed: int) -> None:
    """``A_dot`` and ``J_dot v`` equal central differences along the motion."""
    q, v = random_state(icub, seed)
    state = icub.model.snapshot(q, v)
    dt = 1e-6
    ahead, behind = moved(icub, q, v, dt), moved(icub, q, v, -dt)
    for name, foot in state.feet.items():
        a_rate = (ahead.feet[name].wrench_to_momentum - behind.feet[name].wrench_to_momentum) / (
            2 * dt
        )
        np.testing.assert_allclose(foot.wrench_to_momentum_dot, a_rate, atol=1e-6)
        twist_rate = (ahead.feet[name].jacobian @ v - behind.feet[name].jacobian @ v) / (2 * dt)
        np.testing.assert_allclose(
            foot.jdot_v, twist_rate, atol=1e-6 * max(1, np.abs(twist_rate).max())
        )
        np.testing.assert_allclose(foot.twist, foot.jacobian @ v, atol=1e-12)


def test_mass_matrix_is_the_full_symmetric_crba(icub: Robot) -> None:
    q, v = random_state(icub, 7)
    state = icub.model.snapshot(q, v)
    model = icub.model.model
    data = model.createData()
    upper = pin.crba(model, data, q)
    full = np.triu(upper) + np.triu(upper, 1).T
    np.testing.assert_allclose(state.mass_matrix, full, atol=1e-12)
    np.testing.assert_allclose(state.bias, pin.nonLinearEffects(model, data, q, v), atol=1e-10)


def test_snapshot_arrays_are_not_overwritten_by_the_next_step(icub: Robot) -> None:
    q, v = random_state(icub, 8)
    first = icub.model.snapshot(q, v)
    kept = {name: [np.array(x) for x in foot] for name, foot in first.feet.items()}
    icub.model.snapshot(*random_state(icub, 9))
    for name, foot in first.feet.items():
        for before, now in zip(kept[name], foot, strict=True):
            np.testing.assert_array_equal(before, now)


@pytest.mark.parametrize("model_name", ["iCubGazeboV2_5", "iCubGazeboV2_5_full"])
def test_foot_kinematics_are_pinocchios_frame_functions(model_name: str) -> None:
    """The sole kinematics against pinocchio's frame functions on a separate pin.Data after
    computeAllTerms and forwardKinematics, at random states of both iCub models, all feet and
    one: the snapshot reads a consistent state of its own data."""
    from wbc.robot import load_robot

    robot = load_robot(model_name)
    model = robot.model.model
    data = model.createData()
    for seed in range(3):
        q, v = random_state(robot, seed)
        for feet in (None, ("right",)):
            state = robot.model.snapshot(q, v, feet=feet)
            assert tuple(state.feet) == (robot.model.foot_names if feet is None else feet)
            pin.computeAllTerms(model, data, q, v)
            pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
            np.testing.assert_allclose(state.momentum, data.hg.vector, rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(state.com, data.com[0], rtol=0, atol=1e-14)
            np.testing.assert_allclose(state.com_velocity, data.vcom[0], rtol=0, atol=1e-14)
            for name, foot in state.feet.items():
                fid = robot.model.foot_frame_ids[name]
                placement = pin.updateFramePlacement(model, data, fid)
                np.testing.assert_allclose(foot.rotation, placement.rotation, atol=1e-14)
                np.testing.assert_allclose(foot.position, placement.translation, atol=1e-14)
                local = pin.LOCAL
                expected = {
                    "jacobian": pin.getFrameJacobian(model, data, fid, local),
                    "twist": pin.getFrameVelocity(model, data, fid, local).vector,
                    "jdot_v": pin.getFrameAcceleration(model, data, fid, local).vector,
                }
                for field, value in expected.items():
                    np.testing.assert_allclose(
                        getattr(foot, field), value, atol=1e-12, err_msg=f"{name} {field}"
                    )


def test_snapshot_arrays_are_its_own(icub: Robot) -> None:
    """The snapshot returns copies of what it reads of pin.Data: a later snapshot does not
    change an earlier one."""
    first = icub.model.snapshot(*random_state(icub, 1))
    kept = {
        name: np.copy(getattr(first, name)) for name in ("mass_matrix", "bias", "momentum", "com")
    }
    kept_feet = {name: [np.copy(a) for a in foot] for name, foot in first.feet.items()}
    icub.model.snapshot(*random_state(icub, 2))
    for name, value in kept.items():
        np.testing.assert_array_equal(getattr(first, name), value)
    for name, arrays in kept_feet.items():
        for got, want in zip(first.feet[name], arrays, strict=True):
            np.testing.assert_array_equal(got, want)
