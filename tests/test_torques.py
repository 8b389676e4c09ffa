"""The eq. 23 torque map against a literal transcription of the paper's formulas."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import posture_torque_map
from wbc.contacts import ContactSet, PointContact, RectangularContact
from wbc.contacts import contact_set as stack_contacts
from wbc.robot import Robot
from wbc.robot.model import RobotState
from wbc.tasks import PostureGains, References
from wbc.torques import contact_dynamics

SOLES = {"left": RectangularContact(), "right": RectangularContact()}


def contact_set(state: RobotState, feet: tuple[str, ...]) -> ContactSet:
    return stack_contacts(state, SOLES, feet)


torque_map = posture_torque_map


def literal_eq23(state, contacts, v_index, gains: PostureGains, reference: References):
    """Eq. 23 written term by term with general inverses (slow, independent of wbc.torques)."""
    M, h, J = state.mass_matrix, state.bias, contacts.jacobian
    base = np.arange(6)
    B = np.zeros((M.shape[0], v_index.size))
    B[v_index, np.arange(v_index.size)] = 1.0
    M_inv = np.linalg.inv(M)
    Lambda = J @ M_inv @ B
    Lambda_pinv = np.linalg.pinv(Lambda)
    N = np.eye(v_index.size) - Lambda_pinv @ Lambda
    M_B, M_sB, M_s = M[np.ix_(base, base)], M[np.ix_(v_index, base)], M[np.ix_(v_index, v_index)]
    M_bar_s = M_s - M_sB @ np.linalg.inv(M_B) @ M_sB.T
    u0 = -np.asarray(gains.kp) * (N @ M_bar_s @ (state.s - reference.posture)) - np.asarray(
        gains.kd
    ) * (N @ M_bar_s @ (state.s_dot - reference.posture_velocity))
    J_B, J_s, h_B, h_s = J[:, base], J[:, v_index], h[base], h[v_index]

    def tau(f: np.ndarray) -> np.ndarray:
        tau0 = h_s - J_s.T @ f - M_sB @ np.linalg.solve(M_B, h_B - J_B.T @ f) + u0
        return Lambda_pinv @ (J @ M_inv @ (h - J.T @ f) - contacts.jdot_v) + N @ tau0

    return tau, Lambda_pinv, N


def assert_is_literal_eq23(result, state, contacts, v_index, gains, reference, rng) -> None:
    """``Lambda^+``, ``N_Lambda`` and the torques of three random wrenches as the literal
    transcription gives them."""
    tau, lambda_pinv, nullspace = literal_eq23(state, contacts, v_index, gains, reference)
    np.testing.assert_allclose(result.lambda_pinv, lambda_pinv, atol=1e-9)
    np.testing.assert_allclose(result.nullspace, nullspace, atol=1e-9)
    for _ in range(3):
        f = rng.normal(0.0, 100.0, contacts.size)
        expected = tau(f)
        np.testing.assert_allclose(
            result.torques(f), expected, atol=1e-9 * max(1.0, np.abs(expected).max())
        )


@pytest.mark.parametrize("feet", [("left", "right"), ("left",), ("right",)])
@pytest.mark.parametrize("seed", range(3))
def test_torque_map_is_eq23(icub: Robot, feet, seed: int) -> None:
    model = icub.model
    rng = np.random.default_rng(seed)
    q = model.home_configuration()
    q[model.q_index] += 0.2 * rng.standard_normal(model.n)
    quat = rng.standard_normal(4)
    q[3:7] = quat / np.linalg.norm(quat)
    state = model.snapshot(q, rng.standard_normal(model.nv))
    reference = References.hold(state.com, state.s + 0.1 * rng.standard_normal(model.n))
    reference = reference._replace(posture_velocity=rng.standard_normal(model.n))
    gains = PostureGains(kp=rng.uniform(1.0, 50.0, model.n), kd=rng.uniform(0.1, 5.0, model.n))
    contacts = contact_set(state, feet)

    result = torque_map(state, contacts, model.v_index, gains, reference)
    assert_is_literal_eq23(result, state, contacts, model.v_index, gains, reference, rng)


def test_non_finite_state_is_an_error_not_nan_torques(icub: Robot) -> None:
    model = icub.model
    state = model.snapshot(model.home_configuration(), np.zeros(model.nv))
    broken = state._replace(mass_matrix=np.full_like(state.mass_matrix, np.nan))
    reference = References.hold(state.com, state.s)
    with pytest.raises(ValueError, match="positive definite"):
        torque_map(broken, contact_set(broken, ("left",)), model.v_index, PostureGains(), reference)


def perturbed_state(model, rng: np.random.Generator):
    """Snapshot near the home posture (joints +- 0.1 rad) with a random velocity."""
    q = model.home_configuration()
    q[model.q_index] += 0.1 * rng.standard_normal(model.n)
    return model.snapshot(q, rng.standard_normal(model.nv))


def test_rank_deficient_lambda_gets_the_svd_pseudo_inverse(icub: Robot) -> None:
    """The same foot stacked twice: ``Lambda`` has rank 6 of 12, the Cholesky certificate
    fails, and the map must still be eq. 23 with the SVD ``Lambda^+``."""
    model = icub.model
    rng = np.random.default_rng(5)
    state = perturbed_state(model, rng)
    single = contact_set(state, ("left",))
    doubled = single._replace(
        feet=("left", "left again"),
        jacobian=np.vstack([single.jacobian, single.jacobian]),
        jdot_v=np.concatenate([single.jdot_v, single.jdot_v]),
        offsets=(0, 6, 12),
    )
    reference = References.hold(state.com, state.s + 0.1 * rng.standard_normal(model.n))
    gains = PostureGains(kp=20.0, kd=3.0)

    result = torque_map(state, doubled, model.v_index, gains, reference)
    assert np.linalg.matrix_rank(result.lambda_matrix) == 6
    assert_is_literal_eq23(result, state, doubled, model.v_index, gains, reference, rng)


def test_torque_map_with_a_third_contact_is_eq23(icub: Robot) -> None:
    """Any number of contacts: both feet and the left hand, against the literal formulas."""
    import pinocchio as pin

    model = icub.model
    rng = np.random.default_rng(6)
    state = perturbed_state(model, rng)
    q, v = state.q, state.v
    feet = contact_set(state, ("left", "right"))
    hand = model.model.getFrameId("l_hand")
    data = model.model.createData()
    pin.computeAllTerms(model.model, data, q, v)
    pin.updateFramePlacements(model.model, data)
    hand_jacobian = pin.getFrameJacobian(model.model, data, hand, pin.LOCAL)
    hand_drift = pin.getFrameAcceleration(model.model, data, hand, pin.LOCAL).vector
    three = feet._replace(
        feet=(*feet.feet, "l_hand"),
        jacobian=np.vstack([feet.jacobian, hand_jacobian]),
        jdot_v=np.concatenate([feet.jdot_v, hand_drift]),
        offsets=(0, 6, 12, 18),
    )
    reference = References.hold(state.com, state.s + 0.1 * rng.standard_normal(model.n))
    gains = PostureGains(kp=rng.uniform(1.0, 50.0, model.n), kd=3.0)

    result = torque_map(state, three, model.v_index, gains, reference)
    assert result.gain.shape == (model.n, 18)
    assert np.linalg.matrix_rank(result.lambda_matrix) == 18
    assert_is_literal_eq23(result, state, three, model.v_index, gains, reference, rng)


def test_ill_conditioned_lambda_between_the_certificate_and_the_eigenvalues(icub: Robot) -> None:
    """``lambda_min / lambda_max`` of ``Lambda Lambda^T`` near 3e-10: the cheap Cholesky
    certificate fails though the rank is full, and the SVD pseudo-inverse is still eq. 23's."""
    model = icub.model
    rng = np.random.default_rng(7)
    state = perturbed_state(model, rng)
    single = contact_set(state, ("left",))
    direction = rng.standard_normal(single.jacobian.shape)
    reference = References.hold(state.com, state.s)
    gains = PostureGains()

    def nearly_doubled(delta: float):
        return single._replace(
            feet=("left", "left nearby"),
            jacobian=np.vstack([single.jacobian, single.jacobian + delta * direction]),
            jdot_v=np.concatenate([single.jdot_v, single.jdot_v]),
            offsets=(0, 6, 12),
        )

    def eigen_ratio(delta: float) -> float:
        lam = torque_map(state, nearly_doubled(delta), model.v_index, gains, reference)
        eigenvalues = np.linalg.eigvalsh(lam.lambda_matrix @ lam.lambda_matrix.T)
        return eigenvalues[0] / eigenvalues[-1]

    delta = 1e-3 * np.sqrt(3e-10 / eigen_ratio(1e-3))
    contacts = nearly_doubled(delta)
    assert 1.5e-10 < eigen_ratio(delta) < 6e-10
    result = torque_map(state, contacts, model.v_index, gains, reference)
    tau, _, _ = literal_eq23(state, contacts, model.v_index, gains, reference)
    f = rng.normal(0.0, 100.0, contacts.size)
    expected = tau(f)
    np.testing.assert_allclose(
        result.torques(f), expected, atol=1e-5 * max(1.0, np.abs(expected).max())
    )


def test_scalar_gains_of_any_kind_give_the_same_map(icub: Robot) -> None:
    """A float gain, a numpy float, an int, a 1-element array and the per-joint array of the
    same value give the same map; another value another map."""
    model = icub.model
    rng = np.random.default_rng(9)
    state = model.snapshot(model.home_configuration(), rng.standard_normal(model.nv))
    contacts = contact_set(state, ("left",))
    reference = References.hold(state.com, state.s - 0.05)
    expected = torque_map(state, contacts, model.v_index, PostureGains(12.0, 3.5), reference)
    for kp, kd in [
        (np.float64(12.0), np.float64(3.5)),
        (12, 3.5),
        (np.array([12.0]), np.array([3.5])),
        (np.full(model.n, 12.0), np.full(model.n, 3.5)),
    ]:
        result = torque_map(state, contacts, model.v_index, PostureGains(kp, kd), reference)
        np.testing.assert_array_equal(result.gain, expected.gain)
        np.testing.assert_array_equal(result.offset, expected.offset)
    other = torque_map(state, contacts, model.v_index, PostureGains(13.0, 3.5), reference)
    assert not np.array_equal(other.offset, expected.offset)


def test_contact_set_stacks_the_feet_in_order(icub: Robot) -> None:
    """The stacked kinematics are the feet's, in the order asked for."""
    model = icub.model
    rng = np.random.default_rng(9)
    state = model.snapshot(model.home_configuration(), rng.standard_normal(model.nv))
    for feet in [("left", "right"), ("right", "left"), ("left",)]:
        contacts = contact_set(state, feet)
        kinematics = [state.feet[foot] for foot in feet]
        assert contacts.feet == feet and contacts.offsets == tuple(range(0, 6 * len(feet) + 1, 6))
        for field, name, axis in (
            ("jacobian", "jacobian", 0),
            ("jdot_v", "jdot_v", 0),
            ("momentum_map", "wrench_to_momentum", 1),
            ("momentum_map_dot", "wrench_to_momentum_dot", 1),
        ):
            np.testing.assert_array_equal(
                getattr(contacts, field),
                np.concatenate([getattr(k, name) for k in kinematics], axis=axis),
            )
    with pytest.raises(ValueError, match="listed twice"):
        contact_set(state, ("left", "left"))
    with pytest.raises(ValueError, match="at least one"):
        contact_set(state, ())


def test_point_contacts_are_their_generators_rows(icub: Robot) -> None:
    """A point contact's force variables see its frame through the generator ``[1; 0]``: the
    first three rows of the Jacobian and of ``J_dot v``, the first three columns of ``A``;
    and the eq. 23 torques of point forces realise them under rigid point contacts."""
    model = icub.model
    rng = np.random.default_rng(10)
    state = perturbed_state(model, rng)
    points = {"left": PointContact(), "right": PointContact(mu=0.5)}
    contacts = stack_contacts(state, points, ("left", "right"))
    assert contacts.size == 6 and contacts.offsets == (0, 3, 6)
    for k, foot in enumerate(("left", "right")):
        frame = state.feet[foot]
        rows = slice(3 * k, 3 * k + 3)
        np.testing.assert_array_equal(contacts.jacobian[rows], frame.jacobian[:3])
        np.testing.assert_array_equal(contacts.jdot_v[rows], frame.jdot_v[:3])
        np.testing.assert_array_equal(
            contacts.momentum_map[:, rows], frame.wrench_to_momentum[:, :3]
        )
    gains = PostureGains(kp=20.0, kd=3.0)
    reference = References.hold(state.com, state.s + 0.1 * rng.standard_normal(model.n))
    result = torque_map(state, contacts, model.v_index, gains, reference)
    assert_is_literal_eq23(result, state, contacts, model.v_index, gains, reference, rng)
    forces = np.array([5.0, -3.0, 150.0, 2.0, 4.0, 170.0])
    realised = contact_dynamics(state, contacts, model.v_index, result.torques(forces))
    np.testing.assert_allclose(realised.wrenches, forces, rtol=1e-8, atol=1e-6)
    np.testing.assert_allclose(realised.contact_acceleration, 0.0, atol=1e-8)
    wrenches = contacts.split(forces)
    np.testing.assert_array_equal(wrenches["right"], [2.0, 4.0, 170.0, 0.0, 0.0, 0.0])
