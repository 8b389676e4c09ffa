"""Actuation: joint properties reach MuJoCo only; the motors' dynamics do what they say."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from wbc.plant import ActuationParameters, Actuators
from wbc.robot import Robot, SceneOptions, load_robot

ROBOT = "iCubGazeboV2_5"


def mujoco_mass_matrix(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    model = robot.scene.model
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = robot.bridge.to_mujoco(q, np.zeros(robot.model.nv))
    mujoco.mj_forward(model, data)
    mass_matrix = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass_matrix)
    return mass_matrix, robot.bridge.velocity_map(q)


def test_armature_enters_mujocos_mass_matrix_and_not_pinocchios() -> None:
    nominal = load_robot(ROBOT)
    armature = {"l_knee": 0.2, "r_hip_pitch": 0.3, "torso_yaw": 0.05}
    robot = load_robot(ROBOT, SceneOptions(armature=armature))
    q = nominal.model.home_configuration()
    with_armature, t_map = mujoco_mass_matrix(robot, q)
    without, _ = mujoco_mass_matrix(nominal, q)
    added = np.zeros(robot.model.nv)
    for joint, value in armature.items():
        added[robot.model.v_index[robot.model.joint_names.index(joint)]] = value
    np.testing.assert_allclose(
        t_map.T @ (with_armature - without) @ t_map, np.diag(added), atol=1e-12
    )
    np.testing.assert_array_equal(
        robot.model.snapshot(q, np.zeros(29)).mass_matrix,
        nominal.model.snapshot(q, np.zeros(29)).mass_matrix,
    )


def test_a_robot_configs_armature_is_in_both_models() -> None:
    """iCubGenova04 states its motors' reflected inertia: pinocchio's M has it as MuJoCo's."""
    robot = load_robot("iCubGenova04")
    assert robot.config.armature
    q = robot.model.home_configuration()
    mj_mass, t_map = mujoco_mass_matrix(robot, q)
    pin_mass = robot.model.snapshot(q, np.zeros(robot.model.nv)).mass_matrix
    np.testing.assert_allclose(t_map.T @ mj_mass @ t_map, pin_mass, atol=1e-10)
    joint = robot.model.joint_names.index("l_knee")
    assert robot.model.model.armature[robot.model.v_index[joint]] == robot.config.armature["l_knee"]


def test_joint_friction_reaches_mujoco() -> None:
    robot = load_robot(
        ROBOT,
        SceneOptions(joint_damping=0.5, frictionloss={"l_knee": 0.7}, damping={"l_knee": 2.0}),
    )
    model = robot.scene.model
    knee = model.joint("l_knee").dofadr[0]
    hip = model.joint("l_hip_pitch").dofadr[0]
    assert model.dof_frictionloss[knee] == 0.7 and model.dof_frictionloss[hip] == 0.0
    assert model.dof_damping[knee] == 2.5 and model.dof_damping[hip] == 0.5


def test_unknown_joints_are_refused() -> None:
    with pytest.raises(ValueError, match="not a controlled joint"):
        load_robot(ROBOT, SceneOptions(armature={"neck_pitch": 0.1}))


LIMIT = np.array([10.0, 10.0])
STEP = 0.001


def test_ideal_motors_clip_the_command_and_say_so() -> None:
    motors = Actuators(ActuationParameters(), LIMIT, STEP)
    motors.command(np.array([3.0, -12.0]))
    np.testing.assert_array_equal(motors.step(), [3.0, -10.0])
    np.testing.assert_array_equal(motors.saturated, [False, True])
    assert motors.any_saturated


def test_delay_of_whole_control_steps() -> None:
    motors = Actuators(ActuationParameters(delay_steps=3), LIMIT, STEP)
    motors.reset(np.array([1.0, 1.0]))
    commands = [np.array([k, -k], dtype=float) for k in range(2, 9)]
    applied = []
    for command in commands:
        motors.command(command)
        applied.append(motors.step().copy())
        motors.step()  # a physics step between control steps changes nothing
    np.testing.assert_array_equal(applied[:3], [[1.0, 1.0]] * 3)
    np.testing.assert_array_equal(applied[3:], commands[:-3])


def test_first_order_lag_is_the_continuous_step_response() -> None:
    cutoff = 20.0
    motors = Actuators(ActuationParameters(bandwidth=cutoff), np.array([100.0]), STEP)
    motors.command(np.array([5.0]))
    response = np.array([motors.step()[0] for _ in range(200)])
    t = STEP * np.arange(1, 201)
    np.testing.assert_allclose(response, 5.0 * (1 - np.exp(-2 * np.pi * cutoff * t)), rtol=1e-12)


def test_rate_limit_bounds_each_physics_step() -> None:
    motors = Actuators(ActuationParameters(rate_limit=300.0), np.array([60.0]), STEP)
    motors.command(np.array([2.0]))
    response = np.array([motors.step()[0] for _ in range(10)])
    np.testing.assert_allclose(response, np.minimum(0.3 * np.arange(1, 11), 2.0), rtol=1e-12)


def test_torque_noise_is_seeded_and_of_its_size() -> None:
    def draw(seed: int) -> np.ndarray:
        motors = Actuators(ActuationParameters(noise_std=0.5, seed=seed), np.full(4, 60.0), STEP)
        motors.command(np.ones(4))
        return np.array([motors.step() for _ in range(2000)])

    first, again, other = draw(1), draw(1), draw(2)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    assert np.std(first - 1.0) == pytest.approx(0.5, rel=0.05)
    assert np.mean(first) == pytest.approx(1.0, abs=0.02)
