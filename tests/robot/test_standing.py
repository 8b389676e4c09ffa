"""Standing still on both feet: measured sole wrenches balance gravity, CoPs in the soles."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from wbc.contacts import RectangularContact
from wbc.robot import Robot, SceneOptions, load_robot, sole_wrenches
from wbc.robot.model import GRAVITY
from wbc.sim.runner import settle as settle_on_ground


def settle(robot: Robot, seconds: float = 1.5) -> mujoco.MjData:
    """Let the robot settle on the ground holding its home posture."""
    data = mujoco.MjData(robot.scene.model)
    settle_on_ground(robot, data, seconds)
    return data


@pytest.mark.parametrize("cone", ["elliptic", "pyramidal"])
def test_standing_wrenches_balance_gravity(cone: str) -> None:
    robot = load_robot("iCubGazeboV2_5", SceneOptions(cone=cone))
    data = settle(robot)
    assert np.abs(data.qvel).max() < 0.1, "robot is not still after settling"
    wrenches = sole_wrenches(robot.scene, data)
    total_fz = sum(w[2] for w in wrenches.values())
    assert total_fz == pytest.approx(robot.model.mass * GRAVITY, rel=0.01)
    for foot, wrench in wrenches.items():
        config = robot.config.feet[foot]
        contact = RectangularContact(mu=1.0, mu_z=1.0, fz_min=1.0, x=config.x, y=config.y)
        cop = contact.cop(wrench)
        assert config.x[0] < cop[0] < config.x[1], f"{foot} CoP_x {cop[0]} outside the sole"
        assert config.y[0] < cop[1] < config.y[1], f"{foot} CoP_y {cop[1]} outside the sole"
        assert wrench[2] > 0.3 * robot.model.mass * GRAVITY, f"{foot} carries too little"


def test_sole_box_bottom_is_the_contact_plane(icub: Robot) -> None:
    """Resting on the ground, each sole-frame origin is at z ~ 0 (penetration < 2 mm)."""
    data = settle(icub, seconds=0.5)
    for foot, site in icub.scene.sole_sites.items():
        assert abs(data.site(site).xpos[2]) < 2e-3, foot


@pytest.mark.parametrize("pushed", [False, True], ids=["still", "foot_pushed"])
def test_wrench_moment_matches_contact_points(icub: Robot, pushed: bool) -> None:
    """The sole wrench is the sum of the raw contact forces, and its moment about the sole
    origin the sum of (p_i - o) x F_i; a perturbation on the foot's own body is not part of
    it."""
    data = settle(icub, seconds=0.5)
    model = icub.scene.model
    if pushed:
        data.xfrc_applied[icub.scene.sole_bodies["left"]] = [10.0, -5.0, 20.0, 1.0, 0.5, -0.3]
        mujoco.mj_forward(model, data)
    wrenches = sole_wrenches(icub.scene, data)
    geom = model.geom(icub.scene.sole_geoms["left"]).id
    site = data.site(icub.scene.sole_sites["left"])
    moment = np.zeros(3)
    force = np.zeros(3)
    buffer = np.zeros(6)
    for i in range(data.ncon):
        contact = data.contact[i]
        if geom not in (contact.geom1, contact.geom2):
            continue
        mujoco.mj_contactForce(model, data, i, buffer)
        f_world = contact.frame.reshape(3, 3).T @ buffer[:3]
        f_world *= 1.0 if contact.geom2 == geom else -1.0
        assert f_world[2] > 0, "ground must push the foot up"
        force += f_world
        moment += np.cross(contact.pos - site.xpos, f_world)
    rotation = site.xmat.reshape(3, 3)
    np.testing.assert_allclose(wrenches["left"][:3], rotation.T @ force, atol=1e-9)
    np.testing.assert_allclose(wrenches["left"][3:], rotation.T @ moment, atol=1e-9)
