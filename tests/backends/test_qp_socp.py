"""QP and SOCP backends on the iCub: the maths of the shared problem, physics, failure policy.

Requests are built from random *feasible* states: the standing configuration with small random
joint velocities, and a momentum target ``b = A f_feasible`` for a wrench known to be strictly
inside the linearised (hence also the exact) set K of every active foot.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
import qpsolvers

from tests.helpers import posture_torque_map
from wbc.backends import Controller, MomentumCommand, WrenchRequest, make_backend
from wbc.backends.fallback import FALLBACK_POLICIES
from wbc.backends.qp import DEFAULT_SOLVER, QPBackend
from wbc.backends.socp import SOCPBackend
from wbc.backends.wrench_problem import (
    NonFiniteProblemError,
    WrenchBackend,
    build_solver_problem,
    build_wrench_problem,
    restrict,
)
from wbc.contacts import RectangularContact, contact_set, stack_exact, stack_linearized
from wbc.exceptions import BackendNotFoundError
from wbc.linalg import minimum_norm_split
from wbc.robot import Robot, standing_configuration
from wbc.robot.model import GRAVITY
from wbc.tasks import MomentumReference, PostureGains, References
from wbc.torques import contact_dynamics

TWO = ("left", "right")
ONE = ("left",)
N_FACETS = 12
#: Relative feasibility tolerance (N per N of wrench), the backends' default.
TOL = 1e-6


def foot_cones(icub: Robot, **overrides: float) -> dict[str, RectangularContact]:
    """Set K of every foot: the paper's coefficients on the config's sole rectangles."""
    return {
        name: RectangularContact(x=foot.x, y=foot.y, **overrides)
        for name, foot in icub.config.feet.items()
    }


def interior_wrench(
    rng: np.random.Generator,
    cone: RectangularContact,
    fz: float,
    spread: float = 0.8,
    angle: float | None = None,
) -> np.ndarray:
    """A random wrench with normal force ``fz`` strictly inside the inscribed polygon of K.

    ``spread`` (< 1) is the fraction of each admissible range used (friction radius, CoP
    rectangle about its centre, torsion). With ``angle`` given, the tangential force points
    that way with the largest radius ``spread`` allows.
    """
    polygon_radius = cone.mu * math.cos(math.pi / N_FACETS) * fz
    if angle is None:
        radius, angle = spread * rng.uniform(0.0, 1.0) * polygon_radius, rng.uniform(0, 2 * math.pi)
    else:
        radius = spread * polygon_radius
    cop_x = cone.delta_x0 + spread * rng.uniform(-1.0, 1.0) * cone.delta_x
    cop_y = cone.delta_y0 + spread * rng.uniform(-1.0, 1.0) * cone.delta_y
    torsion = spread * rng.uniform(-1.0, 1.0) * cone.mu_z * fz
    return np.array(
        [radius * math.cos(angle), radius * math.sin(angle), fz, cop_y * fz, -cop_x * fz, torsion]
    )


def make_request(
    icub: Robot,
    feet: tuple[str, ...],
    cones: dict[str, RectangularContact],
    rng: np.random.Generator,
    *,
    wrenches: np.ndarray | None = None,
    target: np.ndarray | None = None,
    velocity_scale: float = 0.1,
    spread: float = 0.8,
    push: bool = False,
) -> WrenchRequest:
    """A request on the standing iCub with random joint velocities.

    The momentum target ``b = H_dot* + m g e_3`` is ``target`` if given, else ``A wrenches``,
    else ``A f`` for a random ``f`` inside every foot's polygon carrying about the weight
    (with ``push``, every foot's tangential force points the same random way, as far as
    ``spread`` allows: the momentum rate then needs a large net friction force).
    """
    model = icub.model
    velocity = np.zeros(model.nv)
    velocity[6:] = velocity_scale * rng.standard_normal(model.nv - 6)
    state = model.snapshot(standing_configuration(model), velocity)
    reference = References.hold(state.com, state.s)
    contacts = contact_set(state, cones, feet)
    torques = posture_torque_map(state, contacts, model.v_index, PostureGains(), reference)
    weight = state.mass * GRAVITY
    gravity = np.array([0.0, 0.0, weight, 0.0, 0.0, 0.0])
    if target is None:
        if wrenches is None:
            shares = 0.5 * rng.dirichlet(np.ones(len(feet))) + 0.5 / len(feet)
            angle = rng.uniform(0.0, 2.0 * math.pi) if push else None
            wrenches = np.concatenate(
                [
                    interior_wrench(
                        rng, cones[foot], share * weight * rng.uniform(0.8, 1.2), spread, angle
                    )
                    for foot, share in zip(feet, shares, strict=True)
                ]
            )
        target = contacts.momentum_map @ wrenches
    return WrenchRequest(
        state=state,
        contacts=contacts,
        momentum=MomentumCommand(
            reference=MomentumReference.zero(),
            rate=target - gravity,
            error=np.zeros(6),
            wrench=target,
        ),
        references=reference,
        gravity_wrench=gravity,
        torques=torques,
        measured=np.zeros(contacts.size),
        dt=0.01,
        time=0.0,
    )


def target_of(request: WrenchRequest) -> np.ndarray:
    return request.momentum.rate + request.gravity_wrench


def polygon_violation(request: WrenchRequest, wrenches: np.ndarray) -> float:
    """Largest ``C f - d`` of the stacked inscribed polygons (<= 0 inside)."""
    rows = stack_linearized(request.contacts.contacts, N_FACETS)
    return float(np.max(rows.C @ wrenches - rows.b))


def cost_of(backend: WrenchBackend, request: WrenchRequest, wrenches: np.ndarray) -> float:
    """The shared objective at ``wrenches`` (which must lie on the problem's affine set)."""
    problem = backend.problem(request)
    return problem.cost(problem.coordinates(wrenches))


def scale(wrenches: np.ndarray) -> float:
    return max(1.0, float(np.max(np.abs(wrenches))))


@pytest.fixture(scope="module")
def cones(icub: Robot) -> dict[str, RectangularContact]:
    return foot_cones(icub)


@pytest.fixture(scope="module")
def slippery(icub: Robot) -> dict[str, RectangularContact]:
    """mu = 0.1: friction binds for most random targets."""
    return foot_cones(icub, mu=0.1)


# ---------------------------------------------------------------------------- the problem
@pytest.mark.parametrize("feet", [TWO, ONE], ids=["two_feet", "one_foot"])
def test_shared_problem_is_the_papers(icub: Robot, cones, feet) -> None:
    """``f_u + Z x`` and ``||L x + l||^2`` are the paper's parametrisation and cost."""
    rng = np.random.default_rng(1)
    request = make_request(icub, feet, cones, rng)
    eps, reg = 1e-7, 1e-9
    problem = build_wrench_problem(
        request.contacts.momentum_map, target_of(request), request.torques, eps, reg
    )
    basis, momentum_map, b = problem.basis, request.contacts.momentum_map, target_of(request)
    np.testing.assert_allclose(basis.T @ basis, np.eye(basis.shape[1]), atol=1e-12)
    hessian, gradient = problem.quadratic()
    assert np.max(np.abs(gradient)) <= 1e-9 * max(1.0, np.max(np.abs(hessian)))  # centred
    x = rng.standard_normal(basis.shape[1])
    f = problem.wrenches(x)
    if len(feet) == 1:
        expected = np.sum((momentum_map @ f - b) ** 2) + eps * f @ f
    else:
        np.testing.assert_allclose(momentum_map @ basis, 0.0, atol=1e-12)
        np.testing.assert_allclose(momentum_map @ f, b, atol=1e-9)
        null_part = basis @ basis.T @ f
        expected = np.sum(request.torques.torques(f) ** 2) + reg * null_part @ null_part
    assert problem.cost(x) == pytest.approx(expected, rel=1e-10)


def reference_problem(momentum_map, target, torques, eps, reg):
    """The centred problem of the module docstring, in numpy (independent of the kernel)."""
    if momentum_map.shape[1] == 6:
        particular, basis, weight = np.zeros(6), np.eye(6), eps
        reduced, residual = momentum_map, -target
    else:
        particular, basis = minimum_norm_split(momentum_map, target)
        reduced, residual = torques.gain @ basis, torques.gain @ particular + torques.offset
        weight = reg
    nx = basis.shape[1]
    cost_matrix = np.vstack([reduced, math.sqrt(weight) * np.eye(nx)])
    cost_vector = np.concatenate([residual, np.zeros(nx)])
    x_u = np.linalg.lstsq(cost_matrix, -cost_vector, rcond=None)[0]
    return particular + basis @ x_u, basis, cost_matrix, cost_vector + cost_matrix @ x_u


@pytest.mark.parametrize("feet", [TWO, ONE], ids=["two_feet", "one_foot"])
@pytest.mark.parametrize("rows", ["polygons", "exact"])
def test_solver_problem_matches_the_numpy_formulas(icub: Robot, cones, feet, rows) -> None:
    """The build: the same problem, ``(H, g)`` and constraint rows as the formulas written
    out with general least-squares solves give."""
    rng = np.random.default_rng(11)
    request = make_request(icub, feet, cones, rng)
    if rows == "polygons":
        constraints = stack_linearized(request.contacts.contacts, N_FACETS)
        matrix, bound = constraints.C, constraints.b
    else:
        exact = stack_exact(request.contacts.contacts)
        matrix, bound = np.vstack([exact.G, exact.A_soc]), np.concatenate([exact.h, exact.b_soc])
    args = (request.contacts.momentum_map, target_of(request), request.torques, 1e-7, 1e-9)
    problem, data = build_solver_problem(*args, np.ascontiguousarray(matrix), bound)
    offset, basis, _, cost_vector = reference_problem(*args)
    np.testing.assert_allclose(problem.offset, offset, rtol=1e-9, atol=1e-9)
    # Z is unique up to an orthogonal change of coordinates: compare the projector Z Z^T.
    np.testing.assert_allclose(problem.basis @ problem.basis.T, basis @ basis.T, atol=1e-12)
    assert problem.cost(np.zeros(basis.shape[1])) == pytest.approx(
        float(cost_vector @ cost_vector), rel=1e-9
    )
    hessian, gradient = problem.quadratic()
    np.testing.assert_allclose(data.hessian, hessian, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(data.gradient, gradient, atol=1e-9 * np.abs(hessian).max())
    expected_rows, expected_bound = restrict(matrix, bound, problem)
    np.testing.assert_allclose(data.rows, expected_rows, atol=1e-12)
    np.testing.assert_allclose(data.bound, expected_bound, rtol=1e-12, atol=1e-9)


def test_solver_problem_with_singular_normal_equations_is_minimum_norm(icub, cones) -> None:
    """``Theta = 0`` and no regulariser: ``L = 0``, the normal equations are singular and the
    centring falls to the minimum-norm least-squares solve (``x_u = 0``, ``f_u = A^+ b``)."""
    rng = np.random.default_rng(12)
    request = make_request(icub, TWO, cones, rng)
    torques = request.torques._replace(gain=np.zeros_like(request.torques.gain))
    constraints = stack_linearized(request.contacts.contacts, N_FACETS)
    problem, data = build_solver_problem(
        request.contacts.momentum_map, target_of(request), torques, 0.0, 0.0, *constraints
    )
    np.testing.assert_allclose(
        problem.offset, np.linalg.pinv(request.contacts.momentum_map) @ target_of(request)
    )
    np.testing.assert_array_equal(data.hessian, 0.0)
    np.testing.assert_allclose(data.bound, constraints.b - constraints.C @ problem.offset)


def test_solver_problem_rejects_a_rank_deficient_momentum_map(icub, cones) -> None:
    request = make_request(icub, TWO, cones, np.random.default_rng(13))
    broken = request.contacts.momentum_map.copy()
    broken[5] = broken[4]
    with pytest.raises(ValueError, match="does not have full row rank"):
        build_wrench_problem(broken, target_of(request), request.torques, 1e-7, 1e-9)
    broken[5] = np.nan
    with pytest.raises(NonFiniteProblemError, match="not finite"):
        build_wrench_problem(broken, target_of(request), request.torques, 1e-7, 1e-9)


# ---------------------------------------------------------------------------- membership
@pytest.mark.parametrize("feet", [TWO, ONE], ids=["two_feet", "one_foot"])
@pytest.mark.parametrize("spread", [0.8, 0.99])
def test_qp_wrenches_in_linearized_set(icub: Robot, cones, feet, spread) -> None:
    rng = np.random.default_rng(2)
    backend = QPBackend()
    for _ in range(8):
        request = make_request(icub, feet, cones, rng, spread=spread)
        decision = backend.choose(request)
        assert decision.status == "solved" and not decision.fallback
        assert polygon_violation(request, decision.wrenches) <= TOL * scale(decision.wrenches)
        for k, cone in enumerate(request.contacts.contacts):  # inscribed: also in the exact K
            assert cone.contains(decision.wrenches[6 * k : 6 * k + 6], tol=TOL)


@pytest.mark.parametrize("feet", [TWO, ONE], ids=["two_feet", "one_foot"])
def test_socp_wrenches_in_exact_set(icub: Robot, slippery, feet) -> None:
    rng = np.random.default_rng(3)
    backend = SOCPBackend()
    for _ in range(8):
        request = make_request(icub, feet, slippery, rng, spread=0.99)
        decision = backend.choose(request)
        assert decision.status == "solved" and not decision.fallback
        for k, cone in enumerate(request.contacts.contacts):
            assert cone.contains(decision.wrenches[6 * k : 6 * k + 6], tol=TOL)


@pytest.mark.parametrize("backend_name", ["qp", "socp"])
def test_one_foot_unreachable_target_lands_on_the_boundary(icub: Robot, cones, backend_name):
    """A one-foot target outside K is not infeasible: the least-squares f* stays in the set."""
    rng = np.random.default_rng(4)
    backend = make_backend(backend_name)
    weight = icub.model.mass * GRAVITY
    wrench = np.array([0.6 * weight, 0.0, weight, 0.0, 0.0, 0.0])  # |f_x| = 0.6 f_z > mu f_z
    request = make_request(icub, ONE, cones, rng, wrenches=wrench)
    decision = backend.choose(request)
    assert not decision.fallback
    cone = request.contacts.contacts[0]
    assert cone.contains(decision.wrenches, tol=TOL)
    assert abs(cone.margins(decision.wrenches).friction) <= 1e-3 * scale(decision.wrenches)


@pytest.mark.parametrize("backend_name", ["qp", "socp"])
def test_two_feet_wrenches_realise_the_momentum_rate(icub: Robot, slippery, backend_name):
    rng = np.random.default_rng(5)
    backend = make_backend(backend_name)
    for _ in range(8):
        request = make_request(icub, TWO, slippery, rng, spread=0.95)
        decision = backend.choose(request)
        assert not decision.fallback
        residual = request.contacts.momentum_map @ decision.wrenches - target_of(request)
        assert np.max(np.abs(residual)) <= 1e-6


# ---------------------------------------------------------------------------- QP vs SOCP
@pytest.mark.parametrize("feet", [TWO, ONE], ids=["two_feet", "one_foot"])
def test_inactive_cones_give_the_same_wrenches(icub: Robot, cones, feet) -> None:
    """When the unconstrained optimum is strictly inside K, QP = SOCP = that optimum."""
    rng = np.random.default_rng(6)
    qp, socp = QPBackend(), SOCPBackend()
    weight = icub.model.mass * GRAVITY
    for _ in range(5):
        if len(feet) == 1:  # the one-foot optimum is (up to eps) the wrench A^-1 b
            wrench = interior_wrench(rng, cones["left"], weight, spread=0.3)
            request = make_request(icub, feet, cones, rng, wrenches=wrench)
        else:  # standing still: the minimum-torque split of the weight is well inside K
            target = np.array([0.0, 0.0, weight, 0.0, 0.0, 0.0])
            request = make_request(icub, feet, cones, rng, target=target, velocity_scale=0.05)
        unconstrained = qp.problem(request).offset
        assert polygon_violation(request, unconstrained) < -1.0, "precondition: cones inactive"
        f_qp, f_socp = qp.choose(request).wrenches, socp.choose(request).wrenches
        np.testing.assert_allclose(f_qp, unconstrained, atol=1e-6)
        np.testing.assert_allclose(f_socp, f_qp, atol=1e-6)


def test_exact_cone_cost_no_worse_than_polygon(icub: Robot, slippery) -> None:
    """With mu = 0.1 friction binds; the exact cone (a superset) never costs more."""
    rng = np.random.default_rng(7)
    qp, socp = QPBackend(), SOCPBackend()
    binding = 0
    for _ in range(10):
        request = make_request(icub, TWO, slippery, rng, spread=0.98, push=True)
        f_qp, f_socp = qp.choose(request).wrenches, socp.choose(request).wrenches
        cost_qp, cost_socp = cost_of(qp, request, f_qp), cost_of(qp, request, f_socp)
        assert cost_socp <= cost_qp + 1e-7 * cost_qp
        rows = stack_linearized(request.contacts.contacts, N_FACETS)
        friction_rows = np.concatenate(
            [
                np.arange(N_FACETS) + k * (N_FACETS + 7)
                for k in range(len(request.contacts.contacts))
            ]
        )
        slack = rows.b[friction_rows] - rows.C[friction_rows] @ f_qp
        binding += bool(np.min(slack) <= 1e-6 * scale(f_qp))
    assert binding >= 3, "the test needs cases where a friction facet is active"


def test_exact_cone_strictly_better_between_facets(icub: Robot, cones) -> None:
    """A one-foot target on the exact cone, mid-way between two polygon vertices.

    The SOCP reaches it (cost ~ eps ||f||^2); the inscribed 12-gon cuts it off by
    ``1 - cos(pi / 12)`` = 3.4 % of ``mu f_z``, so the QP pays for the missing tangential force.
    """
    rng = np.random.default_rng(8)
    cone = cones["left"]
    fz = icub.model.mass * GRAVITY
    angle = math.pi / N_FACETS  # facet 0's mid-point direction (vertices at 0 and 2 pi / 12)
    tangential = cone.mu * fz
    wrench = np.array(
        [tangential * math.cos(angle), tangential * math.sin(angle), fz, 0.0, 0.0, 0.0]
    )
    request = make_request(icub, ONE, cones, rng, wrenches=wrench)
    qp, socp = QPBackend(), SOCPBackend()
    f_qp, f_socp = qp.choose(request).wrenches, socp.choose(request).wrenches
    cost_qp, cost_socp = cost_of(qp, request, f_qp), cost_of(qp, request, f_socp)
    gap = tangential * (1.0 - math.cos(math.pi / N_FACETS))  # ~3.6 N radial
    assert cost_socp < 1e-6 * fz**2  # only the eps term
    assert cost_qp > 0.1 * gap**2 > 100.0 * cost_socp
    np.testing.assert_allclose(f_socp, wrench, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("feet", [TWO, ONE], ids=["two_feet", "one_foot"])
def test_cvxpy_reference_agrees_with_direct_clarabel(icub: Robot, slippery, feet) -> None:
    """Same problem through cvxpy (DPP, compiled once) and Clarabel's own API.

    Both are interior-point solves with Clarabel's default 1e-8 tolerances; on binding cones
    the cost is flat to ~1e-12 over ~1e-5 N, so agreement is checked to 1e-5 relative (per N
    of wrench) and the costs to 1e-8 relative.
    """
    rng = np.random.default_rng(9)
    direct, reference = SOCPBackend(), SOCPBackend(solver="cvxpy")
    for _ in range(4):
        request = make_request(icub, feet, slippery, rng, spread=0.98)
        f_direct = direct.choose(request)
        f_reference = reference.choose(request)
        assert not f_direct.fallback and not f_reference.fallback
        np.testing.assert_allclose(
            f_reference.wrenches, f_direct.wrenches, atol=1e-5 * scale(f_direct.wrenches)
        )
        cost_direct = cost_of(direct, request, f_direct.wrenches)
        cost_reference = cost_of(direct, request, f_reference.wrenches)
        assert cost_reference == pytest.approx(cost_direct, rel=1e-8, abs=1e-9)


# ---------------------------------------------------------------------------- physics
@pytest.mark.parametrize("feet", [TWO, ONE], ids=["two_feet", "one_foot"])
@pytest.mark.parametrize("backend_name", ["qp", "socp"])
def test_eq23_torques_realise_the_wrenches(icub: Robot, cones, feet, backend_name) -> None:
    """Forward rigid-contact dynamics under tau(f*) produce f* and no contact acceleration."""
    rng = np.random.default_rng(10)
    backend = make_backend(backend_name)
    for _ in range(3):
        request = make_request(icub, feet, cones, rng)
        wrenches = backend.choose(request).wrenches
        tau = request.torques.torques(wrenches)
        dynamics = contact_dynamics(request.state, request.contacts, icub.model.v_index, tau)
        np.testing.assert_allclose(dynamics.wrenches, wrenches, atol=1e-6)
        assert np.max(np.abs(dynamics.contact_acceleration)) <= 1e-6


# ---------------------------------------------------------------------------- failures
def infeasible_target(kind: str, weight: float) -> np.ndarray:
    if kind == "pulling":  # the ground would have to pull the robot down
        return np.array([0.0, 0.0, -0.3 * weight, 0.0, 0.0, 0.0])
    return np.array([3.0 * weight, 0.0, weight, 0.0, 0.0, 0.0])  # lateral >> mu m g


@pytest.mark.parametrize("kind", ["pulling", "lateral"])
@pytest.mark.parametrize("policy", FALLBACK_POLICIES)
@pytest.mark.parametrize("backend_name", ["qp", "socp"])
def test_infeasible_request_falls_back(
    icub: Robot, cones, caplog, backend_name, policy, kind
) -> None:
    rng = np.random.default_rng(11)
    backend = make_backend(backend_name, fallback=policy)
    feasible = make_request(icub, TWO, cones, rng)
    first = backend.choose(feasible)
    assert not first.fallback and backend.fallback_count == 0
    weight = icub.model.mass * GRAVITY
    infeasible = make_request(icub, TWO, cones, rng, target=infeasible_target(kind, weight))
    with caplog.at_level(logging.DEBUG, logger="wbc.backends"):
        decisions = [backend.choose(infeasible) for _ in range(2)]
    for decision in decisions:
        assert decision.status != "solved"
        assert decision.fallback
        assert np.all(np.isfinite(decision.wrenches))
    assert backend.fallback_count == 2
    expected = first.wrenches if policy == "last_valid" else backend.problem(infeasible).offset
    np.testing.assert_allclose(decisions[-1].wrenches, expected, atol=1e-9)
    records = [r for r in caplog.records if r.name == "wbc.backends"]
    assert [r.levelno for r in records].count(logging.WARNING) == 1
    assert [r.levelno for r in records].count(logging.DEBUG) == 2


@pytest.mark.parametrize("policy", FALLBACK_POLICIES)
def test_last_valid_without_history_uses_unconstrained(icub: Robot, cones, policy) -> None:
    rng = np.random.default_rng(12)
    backend = QPBackend(fallback=policy)
    weight = icub.model.mass * GRAVITY
    request = make_request(icub, TWO, cones, rng, target=infeasible_target("pulling", weight))
    decision = backend.choose(request)
    assert decision.fallback and "unconstrained" in decision.fallback
    np.testing.assert_allclose(decision.wrenches, backend.problem(request).offset)
    backend.reset()
    assert backend.fallback_count == 0


def test_solver_failure_on_one_foot_is_reported(icub: Robot, cones) -> None:
    """One foot is never infeasible; an iteration limit still exercises the failure path."""
    rng = np.random.default_rng(13)
    backend = SOCPBackend(fallback="unconstrained", solver_options={"max_iter": 1})
    request = make_request(icub, ONE, cones, rng)
    decision = backend.choose(request)
    assert decision.status == "MaxIterations" and decision.fallback
    np.testing.assert_allclose(decision.wrenches, backend.problem(request).offset)
    assert backend.fallback_count == 1


@pytest.mark.parametrize(
    "backend",
    [QPBackend, SOCPBackend, lambda: SOCPBackend(solver="cvxpy")],
    ids=["qp", "socp", "cvxpy"],
)
def test_non_finite_request_never_returns_nan(icub: Robot, cones, backend) -> None:
    rng = np.random.default_rng(14)
    backend = backend()
    broken = make_request(icub, TWO, cones, rng, target=np.full(6, np.nan))
    decision = backend.choose(broken)  # nothing to keep yet: the weight is shared
    assert decision.status == "invalid request" and decision.fallback
    weight = icub.model.mass * GRAVITY
    np.testing.assert_allclose(decision.wrenches[2::6], [weight / 2, weight / 2])
    assert np.all(decision.wrenches[np.arange(12) % 6 < 2] == 0.0)  # no friction, ...
    assert broken.contacts.violation(decision.wrenches) == 0.0  # ... CoP at the centres: in K
    valid = backend.choose(make_request(icub, TWO, cones, rng))
    decision = backend.choose(broken)  # last valid kept
    np.testing.assert_array_equal(decision.wrenches, valid.wrenches)
    assert backend.fallback_count == 2


# ---------------------------------------------------------------------------- solvers
KNOWN_QP_SOLVERS = ["daqp", "quadprog", "proxqp", "osqp", "clarabel", "highs", "scs", "piqp"]
#: Agreement with the default (active-set, exact) per solver, N per N of wrench.
SOLVER_TOLERANCE = {"daqp": 1e-9, "quadprog": 1e-9, "highs": 1e-5}


@pytest.mark.parametrize(
    "solver", [s for s in KNOWN_QP_SOLVERS if s in qpsolvers.available_solvers]
)
def test_every_qp_solver_agrees_or_reports_failure(icub: Robot, slippery, solver) -> None:
    rng = np.random.default_rng(15)
    request = make_request(icub, TWO, slippery, rng, spread=0.98, push=True)
    reference = QPBackend(solver=DEFAULT_SOLVER).choose(request)
    assert not reference.fallback
    assert polygon_violation(request, reference.wrenches) > -1e-9, "precondition: K binds"
    decision = QPBackend(solver=solver).choose(request)
    if decision.fallback:  # a failure is acceptable only when it is reported as one
        assert decision.status != "solved"
        return
    assert decision.status == "solved"
    tolerance = SOLVER_TOLERANCE.get(solver, 1e-6) * scale(reference.wrenches)
    np.testing.assert_allclose(decision.wrenches, reference.wrenches, atol=tolerance)


@pytest.mark.skipif("osqp" not in qpsolvers.available_solvers, reason="osqp not installed")
def test_loose_iterative_solver_is_caught_not_silently_wrong(icub: Robot, slippery) -> None:
    """OSQP at 1e-3 says "solved" with residuals far above the backend's: those answers must
    be rejected (status "inaccurate"), the others must match the exact active-set solver."""
    rng = np.random.default_rng(19)
    loose = QPBackend(solver="osqp", solver_options={"eps_abs": 1e-3, "eps_rel": 1e-3})
    exact = QPBackend()
    rejected = 0
    for k in range(20):
        request = make_request(icub, (TWO, ONE)[k % 2], slippery, rng, spread=0.98, push=True)
        decision, reference = loose.choose(request), exact.choose(request)
        if decision.fallback:
            rejected += 1
            assert decision.status == "inaccurate"
        else:
            np.testing.assert_allclose(
                decision.wrenches, reference.wrenches, atol=1e-5 * scale(reference.wrenches)
            )
    assert rejected >= 3 and loose.fallback_count == rejected


def test_default_solver_accepts_a_semidefinite_hessian(icub: Robot, slippery) -> None:
    """Without regulariser and with a zero torque map the two-feet cost is flat (H = 0):
    DAQP still returns a point of the polygon; quadprog (Cholesky of H) reports a failure."""
    rng = np.random.default_rng(20)
    request = make_request(icub, TWO, slippery, rng)
    flat = request._replace(torques=request.torques._replace(gain=np.zeros((icub.model.n, 12))))
    decision = QPBackend(nullspace_reg=0.0).choose(flat)
    assert decision.status == "solved"
    assert polygon_violation(flat, decision.wrenches) <= TOL * scale(decision.wrenches)
    if "quadprog" in qpsolvers.available_solvers:
        failed = QPBackend(solver="quadprog", nullspace_reg=0.0).choose(flat)
        assert failed.fallback and "positive definite" in failed.status


def test_warm_start_does_not_change_the_answer(icub: Robot, slippery) -> None:
    rng = np.random.default_rng(16)
    warm, cold = QPBackend(warm_start=True), QPBackend(warm_start=False)
    for _ in range(5):
        request = make_request(icub, TWO, slippery, rng, spread=0.98)
        np.testing.assert_allclose(
            warm.choose(request).wrenches, cold.choose(request).wrenches, atol=1e-9
        )


@pytest.mark.parametrize("feet", [TWO, ONE], ids=["two_feet", "one_foot"])
def test_direct_daqp_is_qpsolvers_daqp(icub: Robot, slippery, feet) -> None:
    """The direct call and qpsolvers' DAQP agree on answers and on failures."""
    rng = np.random.default_rng(21)
    direct, wrapped = QPBackend(), QPBackend(direct=False)
    assert direct.direct and not wrapped.direct
    weight = icub.model.mass * GRAVITY
    requests = [make_request(icub, feet, slippery, rng, spread=0.98) for _ in range(4)]
    requests += [
        make_request(icub, feet, slippery, rng, target=infeasible_target(kind, weight))
        for kind in ("pulling", "lateral")
    ]
    for request in requests:
        a, b = direct.choose(request), wrapped.choose(request)
        assert bool(a.fallback) == bool(b.fallback)
        np.testing.assert_allclose(a.wrenches, b.wrenches, atol=1e-9 * scale(b.wrenches))
    # With two feet the infeasible targets cannot be met; one foot only minimises the miss.
    assert direct.fallback_count == wrapped.fallback_count == (2 if feet == TWO else 0)
    assert a.status == ("infeasible" if feet == TWO else "solved")


def test_direct_call_only_for_solvers_that_have_one() -> None:
    with pytest.raises(ValueError, match=r"direct=True.*daqp"):
        QPBackend(solver="quadprog", direct=True)


@pytest.mark.parametrize("size", [12, 18])
def test_minimum_norm_split(size: int) -> None:
    """``A^+ b`` solves ``A f = b`` with no component in ``ker A``; ``Z`` is an orthonormal
    basis of ``ker A``."""
    rng = np.random.default_rng(size)
    matrix, rhs = rng.standard_normal((6, size)), rng.standard_normal(6)
    particular, basis = minimum_norm_split(matrix, rhs)
    np.testing.assert_allclose(particular, np.linalg.pinv(matrix) @ rhs, atol=1e-12)
    np.testing.assert_allclose(matrix @ basis, 0.0, atol=1e-12)
    np.testing.assert_allclose(basis.T @ basis, np.eye(size - 6), atol=1e-12)
    with pytest.raises(ValueError, match="full row rank"):
        minimum_norm_split(np.vstack([matrix[:5], matrix[:1]]), rhs)


def test_clarabel_data_updates_match_a_fresh_solver(icub: Robot, slippery) -> None:
    """One persistent solver per contact set, updated in place, across contact switches."""
    rng = np.random.default_rng(17)
    persistent = SOCPBackend()
    for feet in [TWO, ONE, ONE, TWO, ONE, TWO, TWO, ONE]:
        request = make_request(icub, feet, slippery, rng, spread=0.98)
        fresh = SOCPBackend().choose(request)
        np.testing.assert_allclose(persistent.choose(request).wrenches, fresh.wrenches, atol=1e-9)
    assert len(persistent._structures) == 2
    handles = [entry[1].solver for entry in persistent._structures.values()]
    assert sorted(handle.fixed_rows for handle in handles) == [False, True]


def test_one_foot_constraint_rows_do_not_change(icub: Robot, slippery) -> None:
    """What lets the persistent one-foot solver skip its A update: M Z is M at every step."""
    rng = np.random.default_rng(18)
    backend = SOCPBackend()
    structure = backend._structure((slippery["left"],), np.zeros((0, 6)))
    for _ in range(5):
        request = make_request(icub, ONE, slippery, rng, spread=0.98)
        _, data = build_solver_problem(
            *backend._problem_inputs(request), *backend._constraints(structure, np.zeros(0))
        )
        np.testing.assert_array_equal(data.rows, structure.matrix)


# ---------------------------------------------------------------------------- options
def test_unknown_names_list_what_is_available() -> None:
    with pytest.raises(BackendNotFoundError, match="qp, socp"):
        make_backend("nope")
    with pytest.raises(BackendNotFoundError) as info:
        make_backend("qp", solver="nope")
    message = str(info.value)
    assert all(s in message for s in qpsolvers.available_solvers)
    assert "pip install qpsolvers[nope]" in message
    with pytest.raises(BackendNotFoundError, match="clarabel, cvxpy"):
        SOCPBackend(solver="mosek")


@pytest.mark.parametrize(
    "options",
    [
        {"n_facets": 2},
        {"n_facets": 12.0},
        {"n_facets": True},
        {"eps": -1e-7},
        {"eps": math.nan},
        {"nullspace_reg": -1.0},
        {"feasibility_tol": -1.0},
        {"solver_options": {"not_a_daqp_setting": 1}},
    ],
)
def test_qp_options_are_validated(options) -> None:
    with pytest.raises(ValueError):
        QPBackend(**options)


@pytest.mark.parametrize(
    "options",
    [
        {"eps": -1.0},
        {"solver_options": {"not_a_setting": 1}},
        {"solver_options": {"presolve_enable": True}},
    ],
)
def test_socp_options_are_validated(options) -> None:
    with pytest.raises(ValueError):
        SOCPBackend(**options)


@pytest.mark.parametrize("backend_class", [QPBackend, SOCPBackend])
def test_unknown_fallback_lists_allowed_values(backend_class) -> None:
    with pytest.raises(ValueError, match="last_valid, unconstrained"):
        backend_class(fallback="zeros")


# ---------------------------------------------------------------------------- controller
@pytest.mark.parametrize("active", [TWO, ONE], ids=["two_feet", "one_foot"])
@pytest.mark.parametrize("backend_name", ["qp", "socp"])
def test_controller_step_runs_on_icub(icub: Robot, cones, backend_name, active) -> None:
    rng = np.random.default_rng(18)
    model = icub.model
    velocity = np.zeros(model.nv)
    velocity[6:] = 0.1 * rng.standard_normal(model.nv - 6)
    state = model.snapshot(standing_configuration(model), velocity)
    com = state.com + np.array([0.0, 0.01 if len(active) == 2 else 0.0, -0.005])
    reference = References.hold(com, state.s)
    controller = Controller(model, make_backend(backend_name), cones)
    measured = {foot: np.zeros(6) for foot in model.foot_names}
    for _ in range(3):
        output = controller.step(state, measured, reference, active, dt=0.01)
        diagnostics = output.diagnostics
        assert output.tau.shape == (model.n,) and np.all(np.isfinite(output.tau))
        assert set(output.wrenches) == set(active)
        assert diagnostics.status == "solved" and not diagnostics.fallback
        assert diagnostics.k_violation <= TOL * scale(
            np.concatenate(list(output.wrenches.values()))
        )
        assert diagnostics.solve_time > 0.0 and diagnostics.build_time > 0.0


def test_stationarity_is_the_relative_kkt_residual() -> None:
    """The compiled residual against its formula, and NaN in, NaN out."""
    from wbc.backends.wrench_problem import stationarity

    rng = np.random.default_rng(14)
    root = rng.standard_normal((6, 6))
    hessian, gradient = root @ root.T, rng.standard_normal(6)
    rows, x, duals = rng.standard_normal((19, 6)), rng.standard_normal(6), rng.random(19)
    curvature, reaction = hessian @ x, rows.T @ duals
    expected = np.abs(curvature + gradient + reaction).max() / max(
        1.0, np.abs(curvature).max(), np.abs(reaction).max()
    )
    assert stationarity(hessian, gradient, rows, x, duals) == pytest.approx(expected, rel=1e-12)
    # At a KKT point (g = -H x - rows^T z) the residual vanishes.
    assert stationarity(hessian, -curvature - reaction, rows, x, duals) < 1e-14
    duals[3] = np.nan
    assert math.isnan(stationarity(hessian, gradient, rows, x, duals))


def test_solver_problem_with_three_contacts(icub: Robot, cones) -> None:
    """Any number of force variables: three contacts' worth against the formulas."""
    rng = np.random.default_rng(15)
    request = make_request(icub, TWO, cones, rng)
    momentum_map = np.hstack([request.contacts.momentum_map, request.contacts.momentum_map[:, :6]])
    torques = request.torques._replace(
        gain=np.hstack([request.torques.gain, rng.normal(0.0, 0.1, (icub.model.n, 6))])
    )
    matrix, bound = rng.standard_normal((25, 18)), rng.standard_normal(25)
    args = (momentum_map, target_of(request), torques, 1e-7, 1e-9)
    problem, data = build_solver_problem(*args, matrix, bound)
    offset, basis, _, cost_vector = reference_problem(*args)
    assert problem.basis.shape == (18, 12)
    np.testing.assert_allclose(problem.offset, offset, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(problem.basis @ problem.basis.T, basis @ basis.T, atol=1e-12)
    assert problem.cost(np.zeros(12)) == pytest.approx(float(cost_vector @ cost_vector), rel=1e-9)
    expected_rows, expected_bound = restrict(matrix, bound, problem)
    np.testing.assert_allclose(data.rows, expected_rows, atol=1e-12)
    np.testing.assert_allclose(data.bound, expected_bound, rtol=1e-12, atol=1e-9)


def test_non_finite_solver_x_falls_back(icub: Robot, cones) -> None:
    """A solver that says solved with a NaN in x is not trusted: the failure policy decides."""
    rng = np.random.default_rng(16)
    backend = QPBackend()
    request = make_request(icub, TWO, cones, rng)
    solve = backend._solve

    def nan_solve(*args):
        solution = solve(*args)
        return solution._replace(x=np.r_[solution.x[:-1], np.nan])

    backend._solve = nan_solve  # type: ignore[method-assign]
    decision = backend.choose(request)
    assert decision.fallback.startswith("solver returned a non-finite x")
    assert np.isfinite(decision.wrenches).all() and backend.fallback_count == 1


def test_socp_violation_is_that_of_its_exact_constraints() -> None:
    """The check of the SOCP answer (the contacts' margins) is the violation of ``G f <= h``
    and of the second-order cones of :func:`stack_exact`, also for contacts that differ."""
    from wbc.contacts import stacked_violation

    rng = np.random.default_rng(17)
    cones = (RectangularContact(), RectangularContact(mu=0.2, mu_z=0.02, x=(-0.1, 0.05)))
    exact = stack_exact(cones)
    outside = 0
    for _ in range(300):
        wrenches = np.tile([0.0, 0.0, 150.0, 0.0, 0.0, 0.0], 2) + rng.normal(
            0.0, 1.0, 12
        ) * np.tile([20.0, 20.0, 60.0, 3.0, 3.0, 0.5], 2)
        linear = float((exact.G @ wrenches - exact.h).max())
        slack = (exact.b_soc - exact.A_soc @ wrenches).reshape(-1, 3)
        cone = float((np.hypot(slack[:, 1], slack[:, 2]) - slack[:, 0]).max())
        expected = max(0.0, linear, cone)
        assert stacked_violation(cones, wrenches) == pytest.approx(expected, abs=1e-11)
        outside += expected > 0.0
    assert 30 < outside < 300


@pytest.mark.parametrize("backend_name", ["qp", "socp"])
def test_a_normal_force_bound_is_honoured_and_the_other_foot_takes_the_load(
    icub: Robot, cones, backend_name
) -> None:
    """A bound on the right foot's f_z (a contact being released) holds; the momentum rate
    is still realised, so the left foot carries the rest; a bound below fz_min is infeasible
    and falls back, reported."""
    from wbc.contacts import ForceLimit

    rng = np.random.default_rng(21)
    backend = make_backend(backend_name)
    request = make_request(icub, TWO, cones, rng)
    free = backend.choose(request).wrenches
    bound = 0.85 * free[8]  # the CoM is between the feet: the left CoP moves 1 cm
    bounded = backend.choose(request._replace(force_limits=(None, ForceLimit(bound))))
    assert not bounded.fallback
    assert bounded.wrenches[8] <= bound * (1 + 1e-6) + 1e-6
    np.testing.assert_allclose(
        request.contacts.momentum_map @ bounded.wrenches, target_of(request), atol=1e-5
    )
    assert bounded.wrenches[2] > free[2] + 0.1 * free[8]
    below = ForceLimit(0.5 * cones["right"].fz_min)
    infeasible = backend.choose(request._replace(force_limits=(None, below)))
    assert infeasible.fallback and np.isfinite(infeasible.wrenches).all()
