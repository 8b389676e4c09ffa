"""The per-step dynamics snapshot against independent computations and finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.robot import Robot
from wbc.robot.model import RobotState, wrench_to_momentum_maps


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


def test_snapshot_terms_reads_any_layout_and_rejects_bad_buffers() -> None:
    """The snapshot's kernel: the full M from any upper-triangle layout, fresh copies, the
    joint entries by index; bad shapes and indices named."""
    from wbc import _kernels
    from wbc.robot.model import FootState

    rng = np.random.default_rng(3)
    nv, nq = 5, 6
    vectors = [rng.normal(size=nv), rng.normal(size=6), rng.normal(size=3), rng.normal(size=3)]
    q, v = rng.normal(size=nq), rng.normal(size=nv)
    q_index, v_index = np.array([5, 2]), np.array([4, 0])
    upper = np.triu(rng.normal(size=(nv, nv)))
    layouts = (upper, np.asfortranarray(upper), np.triu(rng.normal(size=(10, 10)))[::2, ::2])

    def terms(*args):
        return _kernels.snapshot_terms(*args, (), FootState)

    for layout in layouts:
        out = terms(layout, *vectors, q, v, q_index, v_index)
        np.testing.assert_array_equal(out[0], np.triu(layout) + np.triu(layout, 1).T)
        for got, want in zip(out[1:7], [*vectors, q, v], strict=True):
            np.testing.assert_array_equal(got, want)
            assert got is not want and not np.shares_memory(got, want)
        np.testing.assert_array_equal(out[7], q[q_index])
        np.testing.assert_array_equal(out[8], v[v_index])
        assert out[9] == {}
    with pytest.raises(ValueError, match="upper must be a square float64"):
        terms(np.zeros((5, 4)), *vectors, q, v, q_index, v_index)
    with pytest.raises(ValueError, match="bias has 4 elements, expected 5"):
        terms(upper, vectors[0][:4], *vectors[1:], q, v, q_index, v_index)
    with pytest.raises(ValueError, match="q_index or v_index has an index out of range"):
        terms(upper, *vectors, q, v, np.array([6, 0]), v_index)
    with pytest.raises(ValueError, match="q_index and v_index must have one length"):
        terms(upper, *vectors, q, v, q_index, v_index[:1])
    arrays = (upper, *vectors, q, v, q_index, v_index)
    with pytest.raises(ValueError, match="feet must be a tuple of"):
        _kernels.snapshot_terms(*arrays, [], FootState)
    with pytest.raises(ValueError, match="feet must be a tuple of"):
        _kernels.snapshot_terms(*arrays, ("left",), FootState)
    with pytest.raises(ValueError, match="foot_state must be a tuple subclass"):
        _kernels.snapshot_terms(*arrays, (), dict)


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
    """The compiled sole kinematics against pinocchio's own frame functions on a separate
    pin.Data, at random states of both iCub models, all feet and one."""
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


@pytest.mark.parametrize("model_name", ["iCubGazeboV2_5", "iCubGazeboV2_5_full"])
def test_compute_terms_gives_compute_all_terms_results(model_name: str) -> None:
    """crba (WORLD) + nonLinearEffects + computeCentroidalMomentum leave in pin.Data what the
    snapshot reads, as computeAllTerms computes it: M's upper triangle, h, J, hg, the CoM
    terms, every joint's placement and velocity, and its acceleration at zero joint
    acceleration once the gravity term of a_gf is taken out."""
    from wbc.robot import load_robot
    from wbc.robot.model import GRAVITY

    robot = load_robot(model_name)
    model = robot.model.model
    reference = model.createData()
    for seed in range(3):
        q, v = random_state(robot, seed)
        robot.model.compute_terms(q, v)
        data = robot.model.data
        pin.computeAllTerms(model, reference, q, v)
        np.testing.assert_allclose(np.triu(data.M), np.triu(reference.M), rtol=1e-13, atol=1e-13)
        for name in ("nle", "J"):
            np.testing.assert_allclose(
                getattr(data, name), getattr(reference, name), rtol=1e-13, atol=1e-13
            )
        np.testing.assert_allclose(data.hg.vector, reference.hg.vector, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(data.com[0], reference.com[0], atol=1e-14)
        np.testing.assert_allclose(data.vcom[0], reference.vcom[0], atol=1e-14)
        for joint in range(1, model.njoints):
            placement = data.oMi[joint]
            np.testing.assert_allclose(
                placement.homogeneous, reference.oMi[joint].homogeneous, atol=1e-14
            )
            np.testing.assert_allclose(data.v[joint].vector, reference.v[joint].vector, atol=1e-13)
            drift = data.a_gf[joint].vector.copy()
            drift[:3] -= GRAVITY * placement.rotation.T[:, 2]
            np.testing.assert_allclose(drift, reference.a[joint].vector, atol=1e-12)


def test_snapshot_arrays_are_its_own(icub: Robot) -> None:
    """The snapshot reads pin.Data through live views but returns copies: a later snapshot
    does not change an earlier one."""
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


def test_snapshot_terms_checks_the_frame_sources(icub: Robot) -> None:
    from wbc import _kernels
    from wbc.robot.model import FootState

    model = icub.model
    nv = model.nv
    source = model._frames["left"]
    arrays = (
        model._mass_matrix,
        model._bias,
        model._momentum,
        model._com,
        model._com_velocity,
        *random_state(icub, 4),
        model.q_index,
        model.v_index,
    )

    def feet(frame_source) -> dict:
        return _kernels.snapshot_terms(*arrays, (("left", frame_source),), FootState)[-1]

    state = feet(source)["left"]
    shapes = [(3, 3), (3,), (6, nv), (6,), (6,), (6, 6), (6, 6)]
    assert type(state) is FootState and len(state) == len(shapes)
    assert [a.shape for a in state] == shapes and all(a.flags.c_contiguous for a in state)
    again = feet(source)["left"]
    assert all(a is not b for a, b in zip(state, again, strict=True))  # fresh each call
    with pytest.raises(ValueError, match=rf"columns\[1\] = {nv} is not in \[0, {nv}\)"):
        feet(source._replace(columns=np.array([0, nv], dtype=np.int64)))
    with pytest.raises(ValueError, match="placement has 9 elements, expected 12"):
        feet(source._replace(placement=np.zeros(9)))
    with pytest.raises(ValueError, match=r"joint_jacobians must be a \(6, nv\) float64 array"):
        feet(source._replace(joint_jacobians=np.zeros((5, nv))))
    with pytest.raises(ValueError, match="a frame source must be a _FrameSource"):
        feet(tuple(source)[:7])
