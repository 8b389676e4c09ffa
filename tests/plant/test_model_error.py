"""Model errors reach the controller's model only; a payload reaches the plant only."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from wbc.plant import LinkPerturbation, ModelError, Payload, ScaledDynamics
from wbc.plant.model_error import link_inertials
from wbc.robot import Robot, load_robot

ROBOT = "iCubGazeboV2_5"


def mujoco_masses(robot: Robot) -> np.ndarray:
    return robot.scene.model.body_mass.copy()


def random_state(robot: Robot, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = robot.model.home_configuration()
    q[robot.model.q_index] += rng.uniform(-0.3, 0.3, robot.model.n)
    return q, rng.normal(size=robot.model.nv)


@pytest.fixture(scope="module")
def nominal() -> Robot:
    return load_robot(ROBOT)


def test_no_model_error_builds_one_model_for_both(nominal: Robot) -> None:
    robot = load_robot(ROBOT, model_error=ModelError())
    assert robot.plant_model is robot.model
    assert robot.description.urdf == nominal.description.urdf


def test_mass_scale_reaches_the_controller_only(nominal: Robot) -> None:
    robot = load_robot(ROBOT, model_error=ModelError(mass_scale=1.1))
    assert robot.model.mass == pytest.approx(1.1 * nominal.model.mass, rel=1e-12)
    assert robot.plant_model.mass == pytest.approx(nominal.model.mass, rel=1e-12)
    np.testing.assert_array_equal(mujoco_masses(robot), mujoco_masses(nominal))


def test_mass_scale_scales_the_mass_matrix_and_bias_exactly(nominal: Robot) -> None:
    """M and h are linear in the links' inertial parameters: scaling every mass and inertia
    (each link's rotated into link axes on the way) scales both by the same factor."""
    robot = load_robot(ROBOT, model_error=ModelError(mass_scale=1.3))
    for seed in range(3):
        q, v = random_state(nominal, seed)
        scaled, reference = robot.model.snapshot(q, v), nominal.model.snapshot(q, v)
        np.testing.assert_allclose(scaled.mass_matrix, 1.3 * reference.mass_matrix, atol=1e-10)
        np.testing.assert_allclose(scaled.bias, 1.3 * reference.bias, atol=1e-9)
        np.testing.assert_allclose(scaled.com, reference.com, atol=1e-12)
        np.testing.assert_allclose(scaled.momentum, 1.3 * reference.momentum, atol=1e-10)


def test_dynamics_scale_is_the_reference_robustness_test(nominal: Robot) -> None:
    robot = load_robot(ROBOT, model_error=ModelError(dynamics_scale=1.05))
    assert isinstance(robot.model, ScaledDynamics)
    assert robot.model.mass == pytest.approx(1.05 * nominal.model.mass)
    assert robot.model.joint_names == nominal.model.joint_names
    q, v = random_state(nominal, 0)
    scaled, reference = robot.model.snapshot(q, v), nominal.model.snapshot(q, v)
    np.testing.assert_allclose(scaled.mass_matrix, 1.05 * reference.mass_matrix, rtol=1e-14)
    np.testing.assert_allclose(scaled.bias, 1.05 * reference.bias, rtol=1e-14)
    assert scaled.mass == pytest.approx(1.05 * reference.mass)
    np.testing.assert_array_equal(scaled.com, reference.com)
    np.testing.assert_array_equal(scaled.momentum, reference.momentum)
    truth = robot.plant_model.snapshot(q, v)
    np.testing.assert_array_equal(truth.mass_matrix, reference.mass_matrix)
    np.testing.assert_array_equal(mujoco_masses(robot), mujoco_masses(nominal))


def pinocchio_inertias(robot: Robot) -> list[tuple[float, np.ndarray, np.ndarray]]:
    return [(i.mass, i.lever.copy(), i.inertia.copy()) for i in robot.model.model.inertias[1:]]


def test_link_perturbation_reaches_the_controller_only(nominal: Robot) -> None:
    error = ModelError(links=LinkPerturbation(mass_std=0.05, com_std=0.01, inertia_std=0.1))
    robot = load_robot(ROBOT, model_error=error)
    changed = [
        not (np.isclose(a[0], b[0]) and np.allclose(a[1], b[1]) and np.allclose(a[2], b[2]))
        for a, b in zip(pinocchio_inertias(robot), pinocchio_inertias(nominal), strict=True)
    ]
    assert all(changed)  # every moving body has links with a mass
    assert robot.model.mass != pytest.approx(nominal.model.mass, rel=1e-6)
    np.testing.assert_array_equal(mujoco_masses(robot), mujoco_masses(nominal))
    np.testing.assert_array_equal(robot.scene.model.body_inertia, nominal.scene.model.body_inertia)
    assert robot.plant_model.mass == pytest.approx(nominal.model.mass, rel=1e-12)


def perturbed(seed: int, **stds: float):
    error = ModelError(links=LinkPerturbation(seed=seed, **stds))
    return link_inertials(error.controller_description(load_robot(ROBOT).description).urdf)


def test_the_same_seed_gives_the_same_perturbation_and_others_differ() -> None:
    stds = {"mass_std": 0.1, "com_std": 0.02, "inertia_std": 0.2}
    first, again, other = perturbed(4, **stds), perturbed(4, **stds), perturbed(5, **stds)
    assert first.keys() == again.keys() == other.keys()
    for link in first:
        assert first[link].mass == again[link].mass
        np.testing.assert_array_equal(first[link].com, again[link].com)
        np.testing.assert_array_equal(first[link].inertia, again[link].inertia)
        assert first[link].mass != other[link].mass
        assert not np.allclose(first[link].com, other[link].com)


def test_one_standard_deviation_leaves_the_others_draws_alone() -> None:
    """Seven draws per link whatever is perturbed: adding a CoM error keeps the masses."""
    masses = perturbed(2, mass_std=0.1)
    both = perturbed(2, mass_std=0.1, com_std=0.02)
    for link in masses:
        assert masses[link].mass == both[link].mass


@pytest.mark.parametrize("seed", range(5))
def test_perturbed_inertias_stay_physically_valid(seed: int) -> None:
    """Even with 100 % relative errors: positive definite and the triangle inequality
    (checked here on the principal moments, independently of the production code)."""
    nominal = link_inertials(load_robot(ROBOT).description.urdf)
    for link, inertial in perturbed(seed, mass_std=0.5, com_std=0.05, inertia_std=1.0).items():
        assert inertial.mass > 0
        np.testing.assert_allclose(inertial.inertia, inertial.inertia.T, atol=1e-15)
        a, b, c = np.linalg.eigvalsh(inertial.inertia)
        assert a > 0, link
        assert a + b >= c * (1 - 1e-12) and a + c >= b and b + c >= a, link
        assert not np.allclose(inertial.inertia, nominal[link].inertia)


def test_perturbed_model_builds_in_mujoco_too() -> None:
    """MuJoCo refuses inertias that violate the triangle inequality: the controller's
    perturbed description compiles as a plant."""
    error = ModelError(links=LinkPerturbation(mass_std=0.3, inertia_std=1.0, seed=1))
    description = error.controller_description(load_robot(ROBOT).description)
    model = mujoco.MjModel.from_xml_string(description.urdf)
    assert model.nbody > 1


def test_payload_reaches_the_plant_only(nominal: Robot) -> None:
    payload = Payload("chest", mass=3.0, position=(0.05, 0.0, 0.1))
    robot = load_robot(ROBOT, model_error=ModelError(payload=payload))
    assert robot.model.mass == pytest.approx(nominal.model.mass, rel=1e-12)
    assert robot.scene.model.body_mass.sum() == pytest.approx(nominal.model.mass + 3.0)
    assert robot.plant_model.mass == pytest.approx(nominal.model.mass + 3.0)
    # the plant's centre of mass moves to where a 3 kg point on the chest puts it
    q = nominal.model.home_configuration()
    frame = nominal.model.model.getFrameId("chest")
    pin.framesForwardKinematics(nominal.model.model, nominal.model.data, q)
    point = nominal.model.data.oMf[frame].act(np.array(payload.position))
    nominal_com = pin.centerOfMass(nominal.model.model, nominal.model.data, q)
    expected = (nominal.model.mass * nominal_com + 3.0 * point) / (nominal.model.mass + 3.0)
    data = mujoco.MjData(robot.scene.model)
    data.qpos[:], data.qvel[:] = robot.bridge.to_mujoco(q, np.zeros(robot.model.nv))
    mujoco.mj_forward(robot.scene.model, data)
    base = robot.scene.model.body(robot.scene.base_body).id
    np.testing.assert_allclose(data.subtree_com[base], expected, atol=1e-9)
    np.testing.assert_allclose(robot.plant_model.snapshot(q, np.zeros(29)).com, expected, atol=1e-9)


def test_payload_on_an_unknown_link_is_refused() -> None:
    with pytest.raises(ValueError, match="not a link"):
        load_robot(ROBOT, model_error=ModelError(payload=Payload("tail", 1.0)))


@pytest.mark.parametrize(
    "make",
    [
        lambda: ModelError(mass_scale=0.0),
        lambda: ModelError(dynamics_scale=-1.0),
        lambda: LinkPerturbation(mass_std=-0.1),
        lambda: Payload("chest", mass=0.0),
    ],
)
def test_invalid_parameters_are_refused(make) -> None:
    with pytest.raises(ValueError):
        make()
