"""Pinocchio and MuJoCo, built from one description, must describe the same robot."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from wbc.robot import Robot, load_robot

N_SAMPLES = 20
TOL = 1e-6


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))


def random_states(robot: Robot, seed: int):
    rng = np.random.default_rng(seed)
    model = robot.model.model
    lower = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -1.0)
    upper = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, 1.0)
    lower[:3], upper[:3] = -1.0, 1.0
    for _ in range(N_SAMPLES):
        q = pin.randomConfiguration(model, lower, upper)
        v = rng.normal(scale=2.0, size=robot.model.nv)
        yield q, v


def mujoco_terms(robot: Robot, q: np.ndarray, v: np.ndarray):
    model = robot.scene.model
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = robot.bridge.to_mujoco(q, v)
    mujoco.mj_forward(model, data)
    mass_matrix = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass_matrix)
    return data, mass_matrix


@pytest.mark.parametrize("robot_name", ["iCubGazeboV2_5", "iCubGenova04"])
def test_dynamics_agree_at_random_states(robot_name: str) -> None:
    robot = load_robot(robot_name)
    t_map = robot.bridge
    for q, v in random_states(robot, seed=1):
        state = robot.model.snapshot(q, v)
        data, m_mj = mujoco_terms(robot, q, v)
        t = t_map.velocity_map(q)
        assert relative_error(t.T @ m_mj @ t, state.mass_matrix) < TOL
        h_mj = t.T @ (data.qfrc_bias + m_mj @ t_map.velocity_map_rate_times_v(q, v))
        assert relative_error(h_mj, state.bias) < TOL
        assert (
            relative_error(
                data.subtree_com[robot.scene.model.body(robot.scene.base_body).id], state.com
            )
            < TOL
        )
        for foot, foot_state in state.feet.items():
            site = data.site(robot.scene.sole_sites[foot])
            assert relative_error(site.xpos, foot_state.position) < TOL
            assert np.abs(site.xmat.reshape(3, 3) - foot_state.rotation).max() < TOL
            jac_lin = np.zeros((3, robot.scene.model.nv))
            jac_ang = np.zeros((3, robot.scene.model.nv))
            mujoco.mj_jacSite(robot.scene.model, data, jac_lin, jac_ang, site.id)
            rotation = foot_state.rotation
            jac_pin_world = np.vstack(
                [rotation @ foot_state.jacobian[:3], rotation @ foot_state.jacobian[3:]]
            )
            assert relative_error(np.vstack([jac_lin, jac_ang]) @ t, jac_pin_world) < TOL


def test_total_mass_agrees(icub: Robot) -> None:
    assert icub.model.mass == pytest.approx(float(np.sum(icub.scene.model.body_mass)), rel=1e-12)
    assert icub.model.mass > 20.0


def test_bias_needs_velocity_map_rate(icub: Robot) -> None:
    """Without the T_dot term the bias forces disagree: the test above can fail."""
    q, v = next(random_states(icub, seed=3))
    state = icub.model.snapshot(q, v)
    data, _ = mujoco_terms(icub, q, v)
    t = icub.bridge.velocity_map(q)
    assert relative_error(t.T @ data.qfrc_bias, state.bias) > 1e-3


def test_bridge_round_trip(icub: Robot) -> None:
    for q, v in random_states(icub, seed=2):
        qpos, qvel = icub.bridge.to_mujoco(q, v)
        q_back, v_back = icub.bridge.to_pinocchio(qpos, qvel)
        np.testing.assert_allclose(q_back, q, atol=1e-14)
        np.testing.assert_allclose(v_back, v, atol=1e-12)
        np.testing.assert_allclose(icub.bridge.velocity_map(q) @ v, qvel, atol=1e-12)


def test_quaternion_matrix_agrees_with_mujoco_and_pinocchio() -> None:
    from wbc.robot.bridge import quat_wxyz_to_matrix

    rng = np.random.default_rng(5)
    for _ in range(50):
        quat = rng.standard_normal(4) * rng.uniform(0.5, 2.0)  # not normalised
        expected = np.empty(9)
        mujoco.mju_quat2Mat(expected, quat / np.linalg.norm(quat))
        rotation = quat_wxyz_to_matrix(quat)
        np.testing.assert_allclose(rotation, expected.reshape(3, 3), atol=1e-15)
        w, x, y, z = quat
        pin_rotation = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
        np.testing.assert_allclose(rotation, pin_rotation, atol=1e-15)


def test_reduced_model_has_the_configured_joints(icub: Robot) -> None:
    assert icub.model.n == 23
    assert icub.model.nv == 29
    assert icub.scene.model.nu == 23
    movable = {icub.scene.model.joint(i).name for i in range(icub.scene.model.njnt)} - {"base"}
    assert movable == set(icub.config.controlled_joints)


def test_locked_posture_is_applied() -> None:
    """Locking a joint at a non-zero angle moves the links beyond it in both models alike."""
    from dataclasses import replace

    from wbc.robot import RobotModel, build_description, build_mujoco_scene
    from wbc.robot.bridge import StateBridge

    base = load_robot("iCubGazeboV2_5")
    locked = dict(base.config.locked_posture, neck_pitch=0.4)
    config = replace(base.config, locked_posture=locked)
    description = build_description(config)
    model = RobotModel(description)
    scene = build_mujoco_scene(description)
    bridge = StateBridge(scene, model)
    q = model.home_configuration()
    com_locked = model.snapshot(q, np.zeros(model.nv)).com
    com_zero = base.model.snapshot(base.model.home_configuration(), np.zeros(model.nv)).com
    assert np.linalg.norm(com_locked - com_zero) > 1e-4
    data = mujoco.MjData(scene.model)
    data.qpos[:], data.qvel[:] = bridge.to_mujoco(q, np.zeros(model.nv))
    mujoco.mj_forward(scene.model, data)
    np.testing.assert_allclose(
        data.subtree_com[scene.model.body(scene.base_body).id], com_locked, atol=1e-9
    )
