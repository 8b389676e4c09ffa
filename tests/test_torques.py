"""The eq. 23 torque map against a literal transcription of the paper's formulas."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.robot import Robot
from wbc.tasks import PostureGains, References
from wbc.torques import contact_set, torque_map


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
    )
    reference = References.hold(state.com, state.s + 0.1 * rng.standard_normal(model.n))
    gains = PostureGains(kp=20.0, kd=3.0)

    result = torque_map(state, doubled, model.v_index, gains, reference)
    assert np.linalg.matrix_rank(result.lambda_matrix) == 6
    assert_is_literal_eq23(result, state, doubled, model.v_index, gains, reference, rng)


def test_kernel_rejects_buffers_of_the_wrong_kind_by_name(icub: Robot) -> None:
    """The compiled map checks every array before reading it: size, and the dtype of the
    indices; other inputs are converted; its outputs are new arrays."""
    from wbc import _kernels

    model = icub.model
    state = model.snapshot(model.home_configuration(), np.zeros(model.nv))
    contacts = contact_set(state, ("left",))
    n, k = model.n, contacts.size
    good = [
        state.mass_matrix,
        model.v_index,
        contacts.jacobian,
        state.bias,
        contacts.jdot_v,
        state.s,
        state.s,
        state.s_dot,
        state.s_dot,
        np.ones(1),
        np.ones(n),
        None,
    ]
    status, *outputs = _kernels.torque_map(*good)
    assert status == 0
    assert [a.shape for a in outputs] == [(k, n), (n, k), (n,)]
    converted = {
        2: contacts.jacobian.astype(np.float32),
        5: np.repeat(state.s, 2)[::2],
        6: np.asfortranarray(np.stack([state.s, state.s]))[0],
        9: 1.0,
        10: list(np.ones(n)),
        3: state.bias.astype(">f8"),  # big-endian: read as its values, not its bytes
    }
    for index, value in converted.items():
        arguments = list(good)
        arguments[index] = value
        reference = list(good)
        reference[index] = np.asarray(value, dtype=float).reshape(-1)
        got, want = _kernels.torque_map(*arguments), _kernels.torque_map(*reference)
        assert got[0] == want[0] == 0
        for a, b in zip(got[1:], want[1:], strict=True):
            np.testing.assert_array_equal(a, b)
    cases = {
        1: (good[1].astype(np.int32), "joint_v_index must be an array of int64"),
        0: (state.mass_matrix[:-1], "mass_matrix has 812 elements, expected 841"),
        2: ("abc", r"jacobian must be a float64 array or convertible to one \(could not"),
        3: (state.bias[:-1], "bias has 28 elements, expected 29"),
        5: (np.ones(2 * n)[::2][:-1], "s has 22 elements, expected 23"),
        10: (np.ones(3), "kp and kd must have 1 or n elements"),
        11: (np.empty((n, k + 1)), "lambda_pinv has 161 elements, expected 138"),
    }
    for index, (value, message) in cases.items():
        arguments = list(good)
        arguments[index] = value
        with pytest.raises(ValueError, match=message):
            _kernels.torque_map(*arguments)
    for joints in (np.r_[model.v_index[:-1], 3], np.r_[model.v_index[:-1], model.nv]):
        arguments = list(good)
        arguments[1] = joints  # a base column, or past the last one
        with pytest.raises(ValueError, match=r"joint_v_index has an index out of \[6, nv\)"):
            _kernels.torque_map(*arguments)


def test_torque_map_with_a_third_contact_is_eq23(icub: Robot) -> None:
    """Any number of contacts (k = 6 nc): both feet and the left hand, against the literal
    formulas."""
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
    )
    reference = References.hold(state.com, state.s + 0.1 * rng.standard_normal(model.n))
    gains = PostureGains(kp=rng.uniform(1.0, 50.0, model.n), kd=3.0)

    result = torque_map(state, three, model.v_index, gains, reference)
    assert result.gain.shape == (model.n, 18)
    assert np.linalg.matrix_rank(result.lambda_matrix) == 18
    assert_is_literal_eq23(result, state, three, model.v_index, gains, reference, rng)


def test_ill_conditioned_lambda_between_the_certificate_and_the_eigenvalues(icub: Robot) -> None:
    """``lambda_min / lambda_max`` of ``Lambda Lambda^T`` near 3e-10: the cheap Cholesky
    certificate fails but the eigenvalues show full row rank, so ``Lambda^+`` comes from the
    normal equations (an F-ordered array, which the kernel must still accept)."""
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


def test_torque_map_reads_any_array_layout(icub: Robot) -> None:
    """Fortran-ordered and strided inputs give the same map as the snapshot's own arrays."""
    model = icub.model
    rng = np.random.default_rng(8)
    state = model.snapshot(model.home_configuration(), rng.standard_normal(model.nv))
    contacts = contact_set(state, ("left", "right"))
    reference = References.hold(state.com, state.s + 0.05)
    expected = torque_map(state, contacts, model.v_index, PostureGains(), reference)
    wide = np.zeros((2, model.n))
    wide[0] = reference.posture
    layouts = torque_map(
        state._replace(mass_matrix=np.asfortranarray(state.mass_matrix)),
        contacts._replace(jacobian=np.asfortranarray(contacts.jacobian)),
        model.v_index,
        PostureGains(kp=[10.0] * model.n),
        reference._replace(posture=np.asfortranarray(wide)[0]),
    )
    np.testing.assert_array_equal(layouts.gain, expected.gain)
    np.testing.assert_array_equal(layouts.offset, expected.offset)


def test_scalar_gains_of_any_kind_give_the_same_map(icub: Robot) -> None:
    """A float gain (read in place by the kernel), a numpy float, an int, a 1-element array
    and the per-joint array of the same value give the same map, bit for bit."""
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
    assert not np.array_equal(other.offset, expected.offset)  # the float is really read


def test_contact_set_stacks_the_feet_in_order_from_any_layout(icub: Robot) -> None:
    """The compiled stacking is np.concatenate's, bit for bit, also for Fortran-ordered and
    strided foot arrays; a foot array of the wrong shape is named."""
    model = icub.model
    rng = np.random.default_rng(9)
    state = model.snapshot(model.home_configuration(), rng.standard_normal(model.nv))
    for feet in [("left", "right"), ("right", "left"), ("left",)]:
        contacts = contact_set(state, feet)
        kinematics = [state.feet[foot] for foot in feet]
        assert contacts.feet == feet
        np.testing.assert_array_equal(
            contacts.jacobian, np.concatenate([k.jacobian for k in kinematics])
        )
        np.testing.assert_array_equal(
            contacts.jdot_v, np.concatenate([k.jdot_v for k in kinematics])
        )
        np.testing.assert_array_equal(
            contacts.momentum_map,
            np.concatenate([k.wrench_to_momentum for k in kinematics], axis=1),
        )
        np.testing.assert_array_equal(
            contacts.momentum_map_dot,
            np.concatenate([k.wrench_to_momentum_dot for k in kinematics], axis=1),
        )
    left = state.feet["left"]
    padded = np.zeros((12, 2))
    padded[::2, 0] = left.jdot_v
    odd = left._replace(
        jacobian=np.asfortranarray(left.jacobian),
        jdot_v=padded[::2, 0],
        wrench_to_momentum=np.ascontiguousarray(left.wrench_to_momentum.T).T,
    )
    odd_state = state._replace(feet={**state.feet, "left": odd})
    strided, plain = (
        contact_set(odd_state, ("left", "right")),
        contact_set(state, ("left", "right")),
    )
    for a, b in zip(strided[1:], plain[1:], strict=True):
        np.testing.assert_array_equal(a, b)
    broken = state._replace(feet={**state.feet, "left": left._replace(jdot_v=np.zeros(5))})
    with pytest.raises(ValueError, match=r"jdot_v must be a float64 array of shape \(6,\)"):
        contact_set(broken, ("left", "right"))
    # one foot is not copied: its arrays are the FootState's, checked where they are read
    alone = contact_set(state, ("left",))
    assert alone.jacobian is left.jacobian and alone.momentum_map is left.wrench_to_momentum
    reference = References.hold(state.com, state.s)
    with pytest.raises(ValueError, match=r"jdot_v has 5 elements, expected 6"):
        torque_map(broken, contact_set(broken, ("left",)), model.v_index, PostureGains(), reference)
