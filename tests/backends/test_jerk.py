"""Tests of the momentum-based jerk backend (wbc.backends.jerk)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.helpers import momentum_reference, posture_torque_map, wrench_to_momentum_maps
from wbc.backends import Controller, MomentumCommand, make_backend
from wbc.backends.base import WrenchRequest
from wbc.backends.jerk import JerkBackend
from wbc.contacts import ContactSet, ForceLimit, RectangularContact, contact_set
from wbc.linalg import minimum_norm_split
from wbc.parametrization import TANGENTIAL_MAPS, Phi, phi, phi_inv
from wbc.robot import Robot
from wbc.robot.model import GRAVITY, RobotState, standing_configuration
from wbc.sim.references import MinimumJerk
from wbc.tasks import PostureGains, References
from wbc.torques import TorqueMap

CONE = RectangularContact()  # iCub: mu 1/3, mu_z 1/75, fz_min 10 N, x [-0.07, 0.12] m
TWO_FEET = ("left", "right")


class Scene:
    """The iCub standing still on both feet (or in ``q``), with everything a WrenchRequest
    needs."""

    def __init__(self, icub: Robot, q: np.ndarray | None = None) -> None:
        model = icub.model
        self.model = model
        q = standing_configuration(model) if q is None else q
        self.state = model.snapshot(q, np.zeros(model.nv))
        self.gravity = np.array([0.0, 0.0, model.mass * GRAVITY, 0.0, 0.0, 0.0])
        self.reference = References.hold(self.state.com, self.state.s)
        soles = {foot: CONE for foot in TWO_FEET}
        self.contacts = {
            feet: contact_set(self.state, soles, feet) for feet in (TWO_FEET, ("left",))
        }
        self.torques = {
            feet: posture_torque_map(self.state, cs, model.v_index, PostureGains(), self.reference)
            for feet, cs in self.contacts.items()
        }

    def request(
        self,
        feet: tuple[str, ...],
        measured: np.ndarray,
        dt: float = 1e-3,
        momentum: np.ndarray | None = None,
        contacts: ContactSet | None = None,
    ) -> WrenchRequest:
        state = self.state if momentum is None else self.state._replace(momentum=momentum)
        return make_request(
            state,
            self.contacts[feet] if contacts is None else contacts,
            self.torques[feet],
            self.reference,
            self.gravity,
            measured,
            dt,
        )

    def balancing_wrench(self, feet: tuple[str, ...]) -> np.ndarray:
        """Minimum-norm wrenches carrying the robot's weight, in K for the standing iCub."""
        a = self.contacts[feet].momentum_map
        return a.T @ np.linalg.solve(a @ a.T, self.gravity)


def make_request(
    state: RobotState,
    contacts: ContactSet,
    torques: TorqueMap,
    reference: References,
    gravity: np.ndarray,
    measured: np.ndarray,
    dt: float,
    time_s: float = 0.0,
) -> WrenchRequest:
    zero = np.zeros(6)  # the law reads only the momentum reference
    return WrenchRequest(
        state=state,
        contacts=contacts,
        momentum=MomentumCommand(momentum_reference(reference, state.mass), zero, zero, zero),
        references=reference,
        gravity_wrench=gravity,
        torques=torques,
        measured=measured,
        dt=dt,
        time=time_s,
    )


@pytest.fixture(scope="module")
def scene(icub: Robot) -> Scene:
    return Scene(icub)


@pytest.fixture(scope="module")
def leaning(icub: Robot) -> Scene:
    """Swayed over the left sole (both soles level): the right foot can be released."""
    from benchmarks.cases import one_foot_configuration

    return Scene(icub, one_foot_configuration(icub.model))


def step_bound(backend: JerkBackend, block: slice, dt: float, cone: RectangularContact) -> float:
    """``dt ||Phi(xi) xi_dot||`` of one contact block at the backend's last step."""
    last = backend.last
    return dt * float(np.linalg.norm(Phi(last.xi[block], cone) @ last.xi_dot[block]))


# --------------------------------------------------------------------------- Lyapunov (App. II)
def synthetic_maps(levers: np.ndarray, lever_rates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A`` and ``A_dot`` (eq. 16-17) for flat soles at ``levers = p_contact - p_com``."""
    pairs = [
        wrench_to_momentum_maps(np.eye(3), lever, np.zeros(3), rate)
        for lever, rate in zip(levers, lever_rates, strict=True)
    ]
    return np.hstack([p[0] for p in pairs]), np.hstack([p[1] for p in pairs])


@pytest.mark.parametrize("feet", [TWO_FEET, ("left",)], ids=["two_feet", "one_foot"])
@pytest.mark.parametrize(
    ("seed", "tangential", "k_zeta"),
    [(0, "paper", 1.0), (1, "paper", 1.0), (2, "paper", 4.0), (3, "radial", 1.0)],
)
def test_lyapunov_decreases_and_errors_converge(scene, feet, seed, tangential, k_zeta) -> None:
    """Closed loop on the momentum dynamics alone: ``H_dot = A(t) phi(xi) - m g e3``.

    The contacts move relative to the CoM (``A`` varies, ``A_dot`` is exact) and the CoM
    reference oscillates (``H_d``, ``H_dot_d``, ``H_ddot_d`` non-zero), so every term of eq. 21
    matters. The backend's only input from the plant is the measured wrench, here exactly the
    wrench it commanded at the previous step (``f = phi(xi)``, as in the proof). ``V`` must
    not increase by more than the integration error (forward Euler, dt = 2 ms: measured below
    1e-7 V_0 per step; dropping ``A_dot f`` breaks this) and ``(I, H~, zeta)`` must vanish
    (V decays roughly like exp(-1.6 t) with the default gains). A wrong gain that keeps the
    loop stable can pass here: the exact law is checked by the two tests that follow.
    ``K_zeta = 4`` (this package's extension) keeps ``V_dot = -H~' K_d H~ - zeta' K_o K_zeta
    zeta <= 0``.
    """
    rng = np.random.default_rng(seed)
    dt, duration, mass = 2e-3, 5.0, scene.model.mass
    nc = len(feet)
    cones = (CONE,) * nc
    backend = JerkBackend(tangential=tangential, k_zeta=k_zeta)
    gains = backend.gains
    # Soles 0.5 m below the CoM, the CoM over the support (a single foot's centre).
    feet_y = np.array([0.07, -0.07]) if nc == 2 else np.zeros(1)
    base_levers = np.column_stack([np.full(nc, -0.025), feet_y, np.full(nc, -0.5)])
    amplitude, omega = 0.02, 2.0 * math.pi * 0.5  # CoM reference: 2 cm along x at 0.5 Hz

    def reference(t: float) -> References:
        c, s = math.cos(omega * t), math.sin(omega * t)
        x = amplitude * np.array([s, omega * c, -(omega**2) * s, -(omega**3) * c])
        ref = References.hold(scene.state.com, scene.state.s)
        return ref._replace(
            com=ref.com + np.array([x[0], 0.0, 0.0]),
            com_velocity=np.array([x[1], 0.0, 0.0]),
            com_acceleration=np.array([x[2], 0.0, 0.0]),
            com_jerk=np.array([x[3], 0.0, 0.0]),
        )

    def contacts(t: float) -> ContactSet:
        ref = reference(t)
        offset = np.array([ref.com[0] - scene.state.com[0], 0.0, 0.0])
        levers = base_levers - offset
        a, a_dot = synthetic_maps(levers, np.tile(-ref.com_velocity, (nc, 1)))
        return scene.contacts[feet]._replace(momentum_map=a, momentum_map_dot=a_dot)

    a0 = contacts(0.0).momentum_map
    ref0 = reference(0.0)
    _, rate_d0, _ = momentum_reference(ref0, mass)
    balance = a0.T @ np.linalg.solve(a0 @ a0.T, scene.gravity + rate_d0)
    measured = phi(phi_inv(balance, cones) + rng.normal(0.0, 0.1, 6 * nc), cones)
    momentum = momentum_reference(ref0, mass)[0] + np.concatenate(
        [rng.normal(0.0, 1.0, 3), rng.normal(0.0, 0.2, 3)]
    )
    integral = np.zeros(6)
    history = []
    for k in range(int(duration / dt)):
        t = k * dt
        ref, cs = reference(t), contacts(t)
        h_d, h_dot_d, _ = momentum_reference(ref, mass)
        request = make_request(
            scene.state._replace(momentum=momentum),
            cs,
            scene.torques[feet],
            ref,
            scene.gravity,
            measured,
            dt,
            t,
        )
        decision = backend.choose(request)
        momentum_rate = cs.momentum_map @ measured - scene.gravity
        error, error_rate = momentum - h_d, momentum_rate - h_dot_d
        zeta = error_rate + gains.kd * error + gains.kp * integral
        np.testing.assert_allclose(backend.last.integral, integral, atol=1e-12)
        history.append((gains.lyapunov(integral, error, zeta), error, zeta, integral))
        assert decision.status == "solved"
        momentum = momentum + dt * momentum_rate
        integral = integral + dt * error
        measured = decision.wrenches
    values = np.array([h[0] for h in history])
    increase = np.diff(values).max() / values[0]
    assert increase < 1e-6, f"V increased by {increase:.2e} V_0 in a step"
    assert values[-1] < 1e-3 * values[0]
    # Each error, against the largest value V_0 allows: |x| <= sqrt(2 V_0 / w), w its weight.
    _, error, zeta, integral = history[-1]
    weights = {"I": gains.kp.min(), "H~": 1.0, "zeta": gains.ko.min()}
    for name, value in (("I", integral), ("H~", error), ("zeta", zeta)):
        bound = math.sqrt(1e-3) * math.sqrt(2.0 * values[0] / weights[name])
        assert np.linalg.norm(value) < bound, f"{name} did not converge: {value}"


# --------------------------------------------------------------------------- the law itself
def law_rhs(backend: JerkBackend, request: WrenchRequest, integral: np.ndarray) -> np.ndarray:
    """``r`` of eq. 21 from the request and the momentum-error integral ``I``."""
    g = backend.gains
    h_d, h_dot_d, h_ddot_d = request.momentum.reference
    cs = request.contacts
    error = request.state.momentum - h_d
    error_rate = cs.momentum_map @ request.measured - request.gravity_wrench - h_dot_d
    return (
        h_ddot_d
        - (g.kd + 1.0) * error_rate
        - (g.kd + 1.0 / g.ko + g.kp) * error
        - g.kp * integral
        - cs.momentum_map_dot @ request.measured
    )


def law_terms(backend: JerkBackend, request: WrenchRequest) -> tuple[np.ndarray, np.ndarray]:
    """``(A Phi, r)`` of eq. 21 at the first step (``I = 0``, ``xi = phi^-1(f_m)``)."""
    xi = phi_inv(request.measured, request.contacts.contacts, margin=backend.margin)
    rhs = law_rhs(backend, request, np.zeros(6))
    return request.contacts.momentum_map @ Phi(xi, request.contacts.contacts), rhs


def perturbed_request(
    scene: Scene, feet: tuple[str, ...], rng: np.random.Generator
) -> WrenchRequest:
    """Random momentum error and A_dot; measured wrenches near the CoP centre of each sole."""
    cones = (CONE,) * len(feet)
    centre = np.tile(
        [0.0, 0.0, math.log(scene.gravity[2] / len(feet) - CONE.fz_min), 0, 0, 0], len(feet)
    )
    measured = phi(centre + rng.normal(0.0, 0.2, centre.size), cones)
    momentum = np.concatenate([rng.normal(0.0, 0.2, 3), rng.normal(0.0, 0.05, 3)])
    contacts = scene.contacts[feet]._replace(
        momentum_map_dot=rng.normal(0.0, 0.1, scene.contacts[feet].momentum_map.shape)
    )
    return scene.request(feet, measured, momentum=momentum, contacts=contacts)


def test_two_feet_rate_matches_paper_formula(scene) -> None:
    """Eq. 21 + Appendix II recomputed with the paper's projector and pseudo-inverses."""
    rng = np.random.default_rng(3)
    request = perturbed_request(scene, TWO_FEET, rng)
    backend = JerkBackend(damping=0.0, null_damping=0.0, xi_dot_bound=math.inf)
    backend.choose(request)
    a_phi, rhs = law_terms(backend, request)
    pinv = np.linalg.pinv(a_phi)
    null = np.eye(12) - pinv @ a_phi
    xi = backend.last.xi
    theta_phi = request.torques.gain @ Phi(xi, request.contacts.contacts)
    tau = request.torques.torques(phi(xi, request.contacts.contacts))
    xi_dot_1 = pinv @ rhs
    # rank(Theta Phi N) = 6: the other singular values are round-off, cut them.
    xi_dot_0 = -np.linalg.pinv(theta_phi @ null, rcond=1e-10) @ (theta_phi @ xi_dot_1 + tau)
    expected = xi_dot_1 + null @ xi_dot_0
    np.testing.assert_allclose(backend.last.xi_dot, expected, rtol=1e-7, atol=1e-9)
    # The null-space term leaves the momentum law untouched and lowers the torque rate.
    np.testing.assert_allclose(a_phi @ backend.last.xi_dot, rhs, rtol=1e-8, atol=1e-8)
    objective = np.linalg.norm(theta_phi @ backend.last.xi_dot + tau)
    assert objective < np.linalg.norm(theta_phi @ xi_dot_1 + tau)


def test_one_foot_rate_inverts_a_phi(scene) -> None:
    rng = np.random.default_rng(4)
    request = perturbed_request(scene, ("left",), rng)
    backend = JerkBackend(damping=0.0, xi_dot_bound=math.inf)
    backend.choose(request)
    a_phi, rhs = law_terms(backend, request)
    np.testing.assert_allclose(backend.last.xi_dot, np.linalg.solve(a_phi, rhs), rtol=1e-9)


def test_k_zeta_sets_the_rate_at_which_zeta_is_driven(scene) -> None:
    """With ``K_zeta`` the law is ``A Phi xi_dot = H_ddot_d - A_dot f - K_d H~_dot -
    (K_p + K_o^-1) H~ - K_zeta zeta``, which makes ``zeta_dot = -K_zeta zeta - K_o^-1 H~``
    (Appendix II's derivation with ``-K_zeta zeta`` for ``-zeta``)."""
    rng = np.random.default_rng(4)
    request = perturbed_request(scene, ("left",), rng)
    k_zeta = np.array([3.0, 3.0, 2.0, 5.0, 5.0, 5.0])
    backend = JerkBackend(damping=0.0, xi_dot_bound=math.inf, k_zeta=k_zeta)
    backend.choose(request)
    g = backend.gains
    xi = phi_inv(request.measured, request.contacts.contacts, margin=backend.margin)
    a_phi = request.contacts.momentum_map @ Phi(xi, request.contacts.contacts)
    h_d, h_dot_d, h_ddot_d = request.momentum.reference
    error = request.state.momentum - h_d
    error_rate = request.contacts.momentum_map @ request.measured - request.gravity_wrench - h_dot_d
    zeta = error_rate + g.kd * error  # I = 0 at the first step
    rhs = (
        h_ddot_d
        - request.contacts.momentum_map_dot @ request.measured
        - g.kd * error_rate
        - (g.kp + 1.0 / g.ko) * error
        - k_zeta * zeta
    )
    np.testing.assert_allclose(backend.last.xi_dot, np.linalg.solve(a_phi, rhs), rtol=1e-9)
    np.testing.assert_allclose(backend.last.zeta, zeta, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="k_zeta must be finite and > 0"):
        JerkBackend(k_zeta=0.0)


def test_regularisation_pulls_xi_toward_min_norm_target(scene) -> None:
    """``k_e`` adds exactly ``-k_e (xi - xi_d)``, ``xi_d = phi^-1(A^+ (H_dot_d + m g e3))``."""
    rng = np.random.default_rng(5)
    request = perturbed_request(scene, TWO_FEET, rng)
    a = request.contacts.momentum_map
    xi_d = phi_inv(np.linalg.pinv(a) @ scene.gravity, request.contacts.contacts, margin=1e-3)
    plain = JerkBackend(xi_dot_bound=math.inf)
    regularised = JerkBackend(k_e=2.0, xi_dot_bound=math.inf)
    plain.choose(request)
    regularised.choose(request)
    assert plain.last.xi_d is None
    np.testing.assert_allclose(regularised.last.xi_d, xi_d, rtol=1e-10, atol=1e-12)
    gap = plain.last.xi - xi_d
    assert np.linalg.norm(gap) > 1e-2
    contribution = regularised.last.xi_dot - plain.last.xi_dot
    np.testing.assert_allclose(contribution, -2.0 * gap, rtol=1e-9, atol=1e-12)


def paper_rate(backend: JerkBackend, request: WrenchRequest) -> np.ndarray:
    """Eq. 21 + Appendix II at the backend's last step (its ``xi`` and ``I``), recomputed with
    the SVD formula of the damped ``(A Phi)^+``, the paper's projector and pseudo-inverses."""
    g, last = backend.gains, backend.last
    cs = request.contacts
    rhs = law_rhs(backend, request, last.integral)
    grad = Phi(last.xi, request.contacts.contacts)
    a_phi = cs.momentum_map @ grad
    u, s, vt = np.linalg.svd(a_phi)
    xi_dot_1 = vt[:6].T @ (s / (s * s + backend.damping) * (u.T @ rhs))
    if len(request.contacts.contacts) == 1:
        return xi_dot_1
    null = np.eye(a_phi.shape[1]) - np.linalg.pinv(a_phi) @ a_phi
    theta_phi = request.torques.gain @ grad
    tau = request.torques.torques(phi(last.xi, request.contacts.contacts))
    torque_rate = theta_phi @ xi_dot_1 + g.k_tau * tau
    m = theta_phi @ null
    if backend.null_damping > 0.0:  # pinvDamped(Theta Phi N, lambda) as the public code has it
        xi_dot_0 = -m.T @ np.linalg.solve(
            m @ m.T + backend.null_damping * np.eye(len(m)), torque_rate
        )
    else:  # the round-off singular values of Theta Phi N (rank <= 6) are cut
        xi_dot_0 = -np.linalg.pinv(m, rcond=1e-10) @ torque_rate
    return xi_dot_1 + null @ xi_dot_0


def paper_split(backend: JerkBackend, request: WrenchRequest) -> tuple[np.ndarray, np.ndarray]:
    """``(xi_dot_1, N xi_dot_0)`` of :func:`paper_rate`."""
    last = backend.last
    u, s, vt = np.linalg.svd(
        request.contacts.momentum_map @ Phi(last.xi, request.contacts.contacts)
    )
    rhs = law_rhs(backend, request, last.integral)
    xi_dot_1 = vt[:6].T @ (s / (s * s + backend.damping) * (u.T @ rhs))
    return xi_dot_1, paper_rate(backend, request) - xi_dot_1


def unloading_request(scene: Scene, right_fz: float) -> WrenchRequest:
    """Both feet, the right one nearly unloaded (``f_z`` a few N above ``fz_min``) with its CoP
    at the toe and its torsion at the limit, as a release or the torque minimisation leaves it:
    ``xi`` of those components deep in the tanh tails (``margin=1e-6``: |xi| = 7.25; a backend
    with ``touchdown_margin=0.5`` starts the right foot at this measurement)."""
    measured = np.concatenate(
        [
            scene.balancing_wrench(("left",)),
            [0.0, 0.0, right_fz, 0.0, -CONE.x[1] * right_fz, -CONE.mu_z * right_fz],
        ]
    )
    return scene.request(TWO_FEET, measured, dt=0.01)


@pytest.mark.parametrize("right_fz", [11.0, 50.0])
def test_null_space_term_stays_bounded_in_the_tanh_tails(scene, right_fz) -> None:
    """``Theta Phi N`` loses singular values as a contact unloads (every column of its ``Phi``
    block scales with ``f_z``; ``exp(xi_3) = f_z - fz_min``) and as its CoP or torsion goes into
    a tanh tail (``sech^2 xi``): the minimum-norm ``(Theta Phi N)^+`` of eq. 33 then asks for
    rates of 1e5 1/s and more, which the saturation can only scale away, torque term and all.
    The damped pseudo-inverse (``null_damping``, the public code's 0.1) keeps the rate of the
    same order as for a centred contact, leaves the momentum law alone and still lowers the
    torque rate."""
    request = unloading_request(scene, right_fz)
    options = {"xi_dot_bound": math.inf, "margin": 1e-6, "touchdown_margin": 0.5}
    backend = JerkBackend(**options)
    backend.choose(request)
    last = backend.last
    assert np.abs(last.xi[10:]).min() > 7.0  # CoP x and torsion of the right foot in the tails
    primary, null_term = paper_split(backend, request)
    np.testing.assert_allclose(last.xi_dot, primary + null_term, rtol=1e-7, atol=1e-7)
    grad = Phi(last.xi, request.contacts.contacts)
    a_phi = request.contacts.momentum_map @ grad
    np.testing.assert_allclose(a_phi @ last.xi_dot, a_phi @ primary, atol=1e-7)
    theta_phi = request.torques.gain @ grad
    tau = request.torques.torques(phi(last.xi, request.contacts.contacts))
    assert np.linalg.norm(theta_phi @ last.xi_dot + tau) < np.linalg.norm(theta_phi @ primary + tau)
    assert np.abs(null_term).max() < 10.0  # inside the saturation bound: applied in full
    undamped = JerkBackend(**options, null_damping=0.0)
    undamped.choose(request)
    assert np.abs(undamped.last.xi_dot).max() > 1e5


@pytest.mark.parametrize("damping", [1e-5, 0.0])
def test_rate_matches_paper_formula_along_a_run_with_switches(scene, damping) -> None:
    """``Phi`` is taken at the integrated ``xi`` at every step, across contact switches."""
    rng = np.random.default_rng(7)
    backend = JerkBackend(damping=damping, xi_dot_bound=math.inf)
    dt, started = 1e-3, []
    for feet in [TWO_FEET] * 4 + [("left",)] * 4 + [TWO_FEET] * 4:
        request = perturbed_request(scene, feet, rng)._replace(dt=dt)
        decision = backend.choose(request)
        last = backend.last
        np.testing.assert_allclose(last.xi_dot, paper_rate(backend, request), rtol=1e-7, atol=1e-9)
        # f* = phi(xi + dt xi_dot) (the batch function: the same formulas on arrays)
        np.testing.assert_allclose(
            decision.wrenches,
            phi(last.xi + dt * last.xi_dot, request.contacts.contacts),
            rtol=1e-14,
            atol=1e-12,
        )
        started.append(last.started)
    assert started == [TWO_FEET] + [()] * 7 + [("right",)] + [()] * 3


def test_rank_deficient_torque_map_gets_the_minimum_norm_null_space_term(scene) -> None:
    """``Theta Phi Z`` of rank 3 (< 6): the null-space term is still ``N (Theta Phi N)^+ ...``."""
    rng = np.random.default_rng(8)
    request = perturbed_request(scene, TWO_FEET, rng)
    torques = request.torques
    gain = rng.normal(0.0, 0.1, (torques.gain.shape[0], 3)) @ rng.normal(0.0, 1.0, (3, 12))
    request = request._replace(torques=torques._replace(gain=gain))
    backend = JerkBackend(null_damping=0.0, xi_dot_bound=math.inf)
    backend.choose(request)
    np.testing.assert_allclose(
        backend.last.xi_dot, paper_rate(backend, request), rtol=1e-7, atol=1e-9
    )


@pytest.mark.parametrize("feet", [TWO_FEET, ("left",)], ids=["two_feet", "one_foot"])
def test_rank_deficient_a_phi_without_damping_gets_the_pseudo_inverse(scene, feet) -> None:
    """A zero row of ``A`` (no control of ``L_z``): ``A Phi`` has rank 5; ``damping=0``."""
    rng = np.random.default_rng(9)
    request = perturbed_request(scene, feet, rng)
    a_map = request.contacts.momentum_map.copy()
    a_map[5] = 0.0
    request = request._replace(contacts=request.contacts._replace(momentum_map=a_map))
    backend = JerkBackend(damping=0.0, xi_dot_bound=math.inf)
    backend.choose(request)
    a_phi, rhs = law_terms(backend, request)
    xi_dot = backend.last.xi_dot
    assert np.all(np.isfinite(xi_dot))
    np.testing.assert_allclose(a_phi @ xi_dot, a_phi @ np.linalg.pinv(a_phi) @ rhs, atol=1e-9)
    if len(feet) == 1:
        np.testing.assert_allclose(xi_dot, np.linalg.pinv(a_phi) @ rhs, rtol=1e-9)


def test_damped_rate_is_accurate_when_a_phi_is_ill_conditioned(scene) -> None:
    """CoP and torsion at the sole's edge (``sech^2 xi`` ~ 2e-6): ``cond(A Phi)`` > 1e7, where
    the damping matters; the rate must match the SVD formula to far better than
    ``cond^2 eps`` (the normal equations ``(A Phi)(A Phi)^T + lambda 1`` are off by 5e-8)."""
    rng = np.random.default_rng(10)
    request = perturbed_request(scene, ("left",), rng)
    fz = 300.0
    edge = np.array([0.0, 0.0, fz, CONE.y[1] * fz, -CONE.x[1] * fz, CONE.mu_z * fz])
    request = request._replace(measured=edge)
    backend = JerkBackend(margin=1e-6, xi_dot_bound=math.inf)
    backend.choose(request)
    a_phi, _ = law_terms(backend, request)
    assert np.linalg.cond(a_phi) > 1e7
    np.testing.assert_allclose(backend.last.xi_dot, paper_rate(backend, request), rtol=1e-10)


@pytest.mark.parametrize("tangential", TANGENTIAL_MAPS)
@pytest.mark.parametrize("feet", [TWO_FEET, ("left",)], ids=["two_feet", "one_foot"])
def test_regularisation_target_is_phi_inv_of_the_min_norm_split(scene, feet, tangential) -> None:
    """xi_d is phi^-1(A^+ (H_dot_d + m g e3)) (A^+ from the QR of A^T here) also when the
    target leaves K (large horizontal CoM accelerations and angular-momentum rates: the
    tangential force outside the friction pyramid, the CoP outside the sole), where phi^-1
    saturates."""
    rng = np.random.default_rng(16)
    backend = JerkBackend(tangential=tangential, k_e=1.0)
    cones = (CONE,) * len(feet)
    for acceleration, angular_rate in [
        ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
        ((1.5, -0.8, 0.5), (2.0, -3.0, 1.0)),
        ((25.0, 3.0, 0.0), (0.0, 0.0, 0.0)),
        ((-30.0, -30.0, 2.0), (40.0, -60.0, 30.0)),
    ]:
        request = perturbed_request(scene, feet, rng)
        reference = request.references._replace(
            com_acceleration=np.array(acceleration),
            angular_momentum_rate=np.array(angular_rate),
        )
        target = momentum_reference(reference, scene.state.mass)
        request = request._replace(
            references=reference, momentum=request.momentum._replace(reference=target)
        )
        backend.choose(request)
        rate_d = target.rate
        wrench_d, _ = minimum_norm_split(
            request.contacts.momentum_map, rate_d + request.gravity_wrench
        )
        expected = phi_inv(wrench_d, cones, tangential, backend.margin)
        np.testing.assert_allclose(backend.last.xi_d, expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("nc", [3, 4])
def test_more_contacts_follow_the_papers_law(scene, nc) -> None:
    """Three or four contacts (synthetic flat contacts around the CoM): the rate is the
    paper's formula (projector and pseudo-inverses written out)."""
    rng = np.random.default_rng(14)
    n = scene.model.n
    levers = np.column_stack([rng.uniform(-0.2, 0.2, (nc, 2)), np.full(nc, -0.5)])
    a_map, a_map_dot = synthetic_maps(levers, rng.normal(0.0, 0.05, (nc, 3)))
    feet = tuple(f"c{i}" for i in range(nc))
    contacts = ContactSet(
        feet=feet,
        contacts=(CONE,) * nc,
        jacobian=np.zeros((6 * nc, scene.model.nv)),
        jdot_v=np.zeros(6 * nc),
        momentum_map=a_map,
        momentum_map_dot=a_map_dot,
        offsets=tuple(range(0, 6 * nc + 1, 6)),
    )
    torques = TorqueMap(
        rng.normal(0.0, 0.1, (n, 6 * nc)),
        rng.normal(0.0, 1.0, n),
        np.zeros((6 * nc, n)),
        np.zeros((n, 6 * nc)),
    )
    centre = np.tile([0.0, 0.0, math.log(scene.gravity[2] / nc - CONE.fz_min), 0, 0, 0], nc)
    measured = phi(centre + rng.normal(0.0, 0.2, centre.size), (CONE,) * nc)
    request = make_request(
        scene.state, contacts, torques, scene.reference, scene.gravity, measured, 1e-3
    )
    backend = JerkBackend(xi_dot_bound=math.inf)
    backend.choose(request)
    np.testing.assert_allclose(
        backend.last.xi_dot, paper_rate(backend, request), rtol=1e-7, atol=1e-9
    )


# --------------------------------------------------------------------------- switching
def run_steps(
    backend: JerkBackend,
    scene: Scene,
    feet: tuple[str, ...],
    measured: np.ndarray,
    steps: int,
    dt: float = 1e-3,
) -> np.ndarray:
    """Closed loop on the wrenches only (measured = last command); returns the last f*."""
    for _ in range(steps):
        measured = backend.choose(scene.request(feet, measured, dt=dt)).wrenches
    return measured


def test_switching_without_transfer_keeps_staying_contact_continuous(scene) -> None:
    """``transfer=False`` (the paper's switch): a staying contact keeps its ``xi``."""
    dt, tol = 1e-3, 1e-2  # tol: second-order term of phi over one step (|dt xi_dot| <= 0.01)
    backend = JerkBackend(transfer=False)
    two = run_steps(backend, scene, TWO_FEET, scene.balancing_wrench(TWO_FEET), 20, dt=dt)
    xi_left = backend.last.xi[:6] + dt * backend.last.xi_dot[:6]

    # Two feet -> left foot: the left xi is kept, its f* moves by one integration step only.
    one = backend.choose(scene.request(("left",), two[:6], dt=dt)).wrenches
    assert backend.last.started == ()
    np.testing.assert_allclose(backend.last.xi, xi_left, rtol=0, atol=1e-14)
    bound = step_bound(backend, slice(0, 6), dt, CONE)
    assert np.linalg.norm(one - two[:6]) <= bound * (1 + tol) + 1e-9
    one = run_steps(backend, scene, ("left",), one, 20, dt=dt)
    xi_left = backend.last.xi + dt * backend.last.xi_dot

    # Left foot -> two feet: the right foot starts at its measured wrench (inside K).
    right = np.array([4.0, -2.0, 80.0, 0.5, -1.0, 0.1])
    assert CONE.contains(right)
    both = backend.choose(scene.request(TWO_FEET, np.concatenate([one, right]), dt=dt))
    assert backend.last.started == ("right",) and backend.last.defaulted == ()
    np.testing.assert_allclose(backend.last.xi[:6], xi_left, rtol=0, atol=1e-14)
    np.testing.assert_allclose(phi(backend.last.xi[6:], CONE), right, rtol=1e-9, atol=1e-9)
    bound_left = step_bound(backend, slice(0, 6), dt, CONE)
    bound_right = step_bound(backend, slice(6, 12), dt, CONE)
    assert np.linalg.norm(both.wrenches[:6] - one) <= bound_left * (1 + tol) + 1e-9
    assert np.linalg.norm(both.wrenches[6:] - right) <= bound_right * (1 + tol) + 1e-9


def test_switching_with_transfer_keeps_the_contacts_total_wrench(leaning) -> None:
    """With ``transfer`` (the default) the momentum rate the contacts give, ``A f``, is the
    same just before and just after a removal and a touch-down: the staying foot takes the
    leaving foot's wrench (here released first, to 11 N), and gives up the landing foot's
    measured start."""
    scene, dt = leaning, 1e-3
    backend = JerkBackend()
    two = run_steps(backend, scene, TWO_FEET, leaning_start(scene, 40.0), 20, dt=dt)
    two = release(backend, scene, two, 11.0, 1.0, dt)
    last = backend.last
    before = phi(last.xi + dt * last.xi_dot, (CONE, CONE))  # the f* the next step starts from
    total = scene.contacts[TWO_FEET].momentum_map @ before
    backend.choose(scene.request(("left",), two[:6], dt=dt))
    after = phi(backend.last.xi, CONE)  # the law's xi after the switch, before integration
    np.testing.assert_allclose(scene.contacts[("left",)].momentum_map @ after, total, atol=1e-6)
    assert np.abs(after - before[:6]).max() > 1.0  # the left foot did take the right's load
    one = run_steps(backend, scene, ("left",), after, 20, dt=dt)
    last = backend.last
    before = phi(last.xi + dt * last.xi_dot, CONE)
    total = scene.contacts[("left",)].momentum_map @ before
    right = np.array([0.5, -0.3, 25.0, 0.2, -0.4, 0.02])  # a touch-down, as measured
    backend.choose(scene.request(TWO_FEET, np.concatenate([one, right]), dt=dt))
    after = phi(backend.last.xi, (CONE, CONE))
    np.testing.assert_allclose(after[6:], right, rtol=1e-9, atol=1e-9)  # starts as measured
    np.testing.assert_allclose(scene.contacts[TWO_FEET].momentum_map @ after, total, atol=1e-6)


def leaning_start(scene: Scene, right_fz: float) -> np.ndarray:
    """Both feet balancing the weight, the right one carrying ``right_fz`` N at its centre and
    the left one the rest (inside K: the CoM is above the left sole)."""
    right = CONE.nominal(right_fz)
    a_map = scene.contacts[TWO_FEET].momentum_map
    left = np.linalg.solve(a_map[:, :6], scene.gravity - a_map[:, 6:] @ right)
    assert CONE.contains(left)
    return np.concatenate([left, right])


def release(
    backend: JerkBackend,
    scene: Scene,
    measured: np.ndarray,
    end: float,
    duration: float,
    dt: float,
) -> np.ndarray:
    """Bound the right foot's normal force by a minimum-jerk ramp from its value down to
    ``end`` N over ``duration`` s, as the contact-switching state machine does (wrench loop
    only); returns the last f*."""
    ramp = MinimumJerk(measured[8:9], np.array([end]), 0.0, duration)
    for k in range(round(duration / dt) + 1):
        sample = ramp(k * dt)
        limit = ForceLimit(float(sample.position[0]), float(sample.velocity[0]))
        request = scene.request(TWO_FEET, measured, dt=dt)._replace(force_limits=(None, limit))
        measured = backend.choose(request).wrenches
    return measured


def test_a_released_contact_follows_its_bound_and_the_momentum_law_is_untouched(
    leaning,
) -> None:
    """The bound's term lies in the null space of ``A Phi``: the right foot's f_z follows a
    minimum-jerk ramp from 60 N down to 11 N while ``A f`` (the momentum rate of the
    contacts) stays what it was, to the second-order drift of explicit Euler steps; without a
    bound the right foot keeps its load."""
    scene, dt = leaning, 1e-3
    backend = JerkBackend()
    two = run_steps(backend, scene, TWO_FEET, leaning_start(scene, 60.0), 20, dt=dt)
    total = scene.contacts[TWO_FEET].momentum_map @ two
    ramp = MinimumJerk(two[8:9], np.array([11.0]), 0.0, 1.0)
    measured, gaps, drifts = two, [], []
    for k in range(1100):
        sample = ramp(k * dt)
        limit = ForceLimit(float(sample.position[0]), float(sample.velocity[0]))
        request = scene.request(TWO_FEET, measured, dt=dt)._replace(force_limits=(None, limit))
        measured = backend.choose(request).wrenches
        gaps.append(measured[8] - ramp((k + 1) * dt).position[0])
        drifts.append(np.abs(scene.contacts[TWO_FEET].momentum_map @ measured - total).max())
    assert max(gaps) < 0.5  # N above the bound, on a 49 N ramp
    assert measured[8] == pytest.approx(11.0, abs=0.1)
    assert max(drifts) < 0.1  # N and N m, on a 324 N total
    free = run_steps(JerkBackend(), scene, TWO_FEET, leaning_start(scene, 60.0), 1120, dt=dt)
    assert free[8] > 40.0


def test_touchdown_with_small_measured_force_uses_default_wrench(scene) -> None:
    backend = JerkBackend(touchdown_fz=60.0)
    one = run_steps(backend, scene, ("left",), scene.balancing_wrench(TWO_FEET)[:6], 3)
    light = np.array([0.5, 0.0, CONE.fz_min + 9.0, 0.0, 0.0, 0.0])  # below fz_min + 10 N
    backend.choose(scene.request(TWO_FEET, np.concatenate([one, light])))
    assert backend.last.started == ("right",) and backend.last.defaulted == ("right",)
    expected = np.array([0.0, 0.0, 60.0, CONE.delta_y0 * 60.0, -CONE.delta_x0 * 60.0, 0.0])
    np.testing.assert_allclose(phi(backend.last.xi[6:], CONE), expected, atol=1e-12)


def test_first_step_with_small_measured_force_shares_the_weight(scene) -> None:
    backend = JerkBackend()
    measured = np.concatenate([scene.balancing_wrench(TWO_FEET)[:6], np.zeros(6)])
    backend.choose(scene.request(TWO_FEET, measured))
    assert backend.last.started == TWO_FEET and backend.last.defaulted == ("right",)
    np.testing.assert_allclose(phi(backend.last.xi[:6], CONE), measured[:6], atol=1e-9)
    fz = scene.gravity[2] / 2
    expected = np.array([0.0, 0.0, fz, CONE.delta_y0 * fz, -CONE.delta_x0 * fz, 0.0])
    np.testing.assert_allclose(phi(backend.last.xi[6:], CONE), expected, atol=1e-9)


def test_touchdown_force_below_threshold_of_contact_is_rejected(scene) -> None:
    backend = JerkBackend(touchdown_fz=15.0)  # < fz_min + touchdown_margin = 20 N
    one = run_steps(backend, scene, ("left",), scene.balancing_wrench(TWO_FEET)[:6], 1)
    with pytest.raises(ValueError, match="touchdown_fz"):
        backend.choose(scene.request(TWO_FEET, np.concatenate([one, np.zeros(6)])))


def test_reset_restarts_from_measured(scene) -> None:
    backend = JerkBackend()
    run_steps(backend, scene, TWO_FEET, scene.balancing_wrench(TWO_FEET), 5)
    backend.reset()
    assert backend.last is None and backend.saturation_events == 0
    measured = scene.balancing_wrench(TWO_FEET)
    backend.choose(scene.request(TWO_FEET, measured))
    assert backend.last.started == TWO_FEET
    np.testing.assert_allclose(phi(backend.last.xi, (CONE, CONE)), measured, atol=1e-9)
    np.testing.assert_array_equal(backend.last.integral, np.zeros(6))


# --------------------------------------------------------------------------- K and saturation
@pytest.mark.parametrize("tangential", TANGENTIAL_MAPS)
def test_wrenches_always_in_k_with_noisy_measurements(scene, tangential) -> None:
    """Random contact switches, momentum errors and measurements far outside K."""
    rng = np.random.default_rng(6)
    backend = JerkBackend(tangential=tangential, k_e=0.5)
    f_star = scene.balancing_wrench(TWO_FEET)
    feet = TWO_FEET
    for k in range(300):
        if k % 40 == 39:  # switch: two feet -> left foot, or left foot -> two feet
            f_star = f_star[:6] if len(feet) == 2 else np.concatenate([f_star, f_star])
            feet = ("left",) if len(feet) == 2 else TWO_FEET
        noise = rng.normal(0.0, 1.0, f_star.size) * np.tile([30, 30, 60, 3, 3, 1], len(feet))
        if k % 7 == 0:  # grossly outside K: pulling feet, huge shear, CoP off the sole
            noise += np.tile([200.0, -150.0, -400.0, 30.0, -30.0, 5.0], len(feet))
        momentum = rng.normal(0.0, 2.0, 6)
        decision = backend.choose(scene.request(feet, f_star + noise, dt=0.01, momentum=momentum))
        f_star = decision.wrenches
        assert np.all(np.isfinite(f_star))
        for i in range(len(feet)):
            assert CONE.contains(f_star[6 * i : 6 * i + 6]), (k, f_star)
    assert backend.saturation_events > 0  # the run is violent enough to saturate


def test_saturation_is_reported(scene) -> None:
    request = scene.request(
        TWO_FEET, scene.balancing_wrench(TWO_FEET), momentum=np.array([20.0, 0, 0, 0, 0, 0])
    )
    bounded, free = JerkBackend(xi_dot_bound=10.0), JerkBackend(xi_dot_bound=math.inf)
    decision = bounded.choose(request)
    assert decision.status == "saturated" and bounded.saturation_events == 1
    assert bounded.last.saturated.any()
    assert np.abs(bounded.last.xi_dot).max() == pytest.approx(10.0)
    assert free.choose(request).status == "solved"
    assert np.abs(free.last.xi_dot).max() > 10.0
    clipped = np.clip(free.last.xi_dot, -10.0, 10.0)
    np.testing.assert_allclose(bounded.last.xi_dot, clipped, rtol=1e-12)
    np.testing.assert_array_equal(bounded.last.saturated, np.abs(free.last.xi_dot) > 10.0)
    assert not free.last.saturated.any() and free.saturation_events == 0


# --------------------------------------------------------------------------- integration
def test_runs_through_registry_and_controller(icub, scene) -> None:
    backend = make_backend("jerk", k_e=1.0)
    assert isinstance(backend, JerkBackend) and backend.name == "jerk"
    controller = Controller(icub.model, backend, {foot: CONE for foot in TWO_FEET})
    measured = dict(zip(TWO_FEET, np.split(scene.balancing_wrench(TWO_FEET), 2), strict=True))
    for k in range(5):
        out = controller.step(scene.state, measured, scene.reference, TWO_FEET, 0.01, 0.01 * k)
        assert out.tau.shape == (icub.model.n,) and np.all(np.isfinite(out.tau))
        assert out.diagnostics.backend == "jerk" and out.diagnostics.k_violation == 0.0
        assert out.diagnostics.status == "solved"
        measured = out.wrenches
    out = controller.step(scene.state, measured, scene.reference, ("left",), 0.01, 0.05)
    assert np.all(np.isfinite(out.tau)) and set(out.wrenches) == {"left"}


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("kp", -1.0),
        ("kp", [1.0, 2.0, 3.0]),
        ("kd", 0.0),
        ("ko", math.nan),
        ("k_tau", 0.0),
        ("k_e", -0.1),
        ("k_e", math.inf),
        ("xi_dot_bound", 0.0),
        ("null_damping", -0.1),
        ("xi_dot_bound", "fast"),
        ("damping", -1e-5),
        ("tangential", "sqrt"),
        ("margin", 1.0),
        ("margin", None),
        ("touchdown_margin", 0.0),
        ("touchdown_fz", -50.0),
    ],
)
def test_invalid_options_raise_naming_the_option(option, value) -> None:
    with pytest.raises(ValueError, match=option):
        JerkBackend(**{option: value})


def test_invalid_step_inputs_raise(scene) -> None:
    measured = scene.balancing_wrench(TWO_FEET)
    with pytest.raises(ValueError, match="dt"):
        JerkBackend().choose(scene.request(TWO_FEET, measured, dt=0.0))
    measured[2] = math.nan
    with pytest.raises(ValueError, match="finite"):
        JerkBackend().choose(scene.request(TWO_FEET, measured))


def test_the_closed_loop_always_has_a_slow_real_pole() -> None:
    """Appendix II's loop, per axis: s^3 + (Kd + 1) s^2 + (Kd + 1/Ko + Kp) s + Kp, whose
    roots sum to -(Kd + 1) and multiply to -Kp, with one real root in (-1, 0) for any
    positive gains."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        kp, kd, ko = (10.0 ** rng.uniform(-1, 3, 6) for _ in range(3))
        gains = JerkBackend(kp=kp, kd=kd, ko=ko).gains
        poles = gains.momentum_loop().poles
        assert poles.shape == (6, 3)
        assert np.all(poles.real < 0.0)
        np.testing.assert_allclose(poles.sum(axis=1).real, -(kd + 1.0), rtol=1e-9)
        np.testing.assert_allclose(np.prod(poles, axis=1).real, -kp, rtol=1e-8)
        real = np.abs(poles.imag) < 1e-9 * np.abs(poles).max(axis=1, keepdims=True)
        in_band = real & (poles.real > -1.0) & (poles.real < 0.0)
        assert np.all(in_band.any(axis=1)), poles


def test_a_stiff_zeta_weight_leaves_the_pole_at_minus_one() -> None:
    """K_o -> infinity: p(s) -> (s + 1)(s^2 + Kd s + Kp), the CoM loop and zeta's own rate."""
    gains = JerkBackend(kp=30.0, kd=2.0 * math.sqrt(30.0), ko=1e9).gains
    poles = gains.momentum_loop().poles
    np.testing.assert_allclose(poles[:, -1], -1.0, atol=1e-6)
    np.testing.assert_allclose(poles[:, :2], -math.sqrt(30.0), atol=1e-3)
    softer = JerkBackend(kp=30.0, ko=0.1).gains.momentum_loop().poles[0, -1].real
    assert poles[0, -1].real + 0.2 < softer < 0.0  # a smaller K_o slows it further
