"""Tests of wbc.parametrization: f = phi(xi), its gradient, inverse and coverage of K."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wbc.contacts import PointContact, RectangularContact
from wbc.exceptions import InvalidContactError
from wbc.parametrization import (
    PAPER_MIN_FRACTION,
    PAPER_MIN_THETA,
    TANGENTIAL_MAPS,
    Phi,
    StackedParametrization,
    det_Phi_closed_form,
    phi,
    phi_and_Phi,
    phi_inv,
    reachable_friction_fraction,
)

# Asymmetric foot: x range not centred (a mirrored CoP convention would be caught).
FOOT = RectangularContact(mu=0.4, mu_z=0.02, fz_min=5.0, x=(-0.05, 0.13), y=(-0.03, 0.06))
ICUB = RectangularContact()
MAPS = pytest.mark.parametrize("tangential", TANGENTIAL_MAPS)


def rand_xi(rng: np.random.Generator, n: int, bound: float, nc: int = 1) -> np.ndarray:
    return rng.uniform(-bound, bound, (n, 6 * nc))


def fd_jacobian(fun, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = [(fun(x + h * e) - fun(x - h * e)) / (2 * h) for e in np.eye(x.size)]
    return np.array(cols).T


def tangential_polar(f: np.ndarray, contact: RectangularContact) -> tuple[np.ndarray, np.ndarray]:
    """(angle, fraction of mu f_z) of the tangential force of wrenches f (N, 6)."""
    return np.arctan2(f[:, 1], f[:, 0]), np.hypot(f[:, 0], f[:, 1]) / (contact.mu * f[:, 2])


def wrench_from_polar(
    contact: RectangularContact, theta: np.ndarray, frac: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Wrenches in K with a given tangential direction and fraction; random f_z, CoP, M_z."""
    n = theta.size
    fz = contact.fz_min + rng.uniform(0.5, 500.0, n)
    cop_x = rng.uniform(*contact.x, n) * 0.98 + 0.01 * sum(contact.x)
    cop_y = rng.uniform(*contact.y, n) * 0.98 + 0.01 * sum(contact.y)
    mz = rng.uniform(-0.98, 0.98, n) * contact.mu_z * fz
    ft = frac * contact.mu * fz
    return np.stack(
        (ft * np.cos(theta), ft * np.sin(theta), fz, cop_y * fz, -cop_x * fz, mz), axis=1
    )


# --------------------------------------------------------------------------- phi maps into K
@MAPS
@pytest.mark.parametrize("contact", [FOOT, ICUB])
def test_phi_is_always_in_k(tangential, contact):
    rng = np.random.default_rng(10)
    xi = rand_xi(rng, 20000, 20.0)
    f = phi(xi, contact, tangential)
    assert f.shape == xi.shape and np.all(np.isfinite(f))
    assert np.all(contact.contains(f))
    # also the extreme corners (tanh saturated to exactly +-1 in float64)
    corners = 40.0 * np.array(np.meshgrid(*[[-1.0, 1.0]] * 6)).reshape(6, -1).T
    corners[:, 2] = rng.uniform(-20, 20, corners.shape[0])
    assert np.all(contact.contains(phi(corners, contact, tangential)))


@MAPS
def test_phi_uses_mu_not_sqrt_mu(tangential):
    # Along a direction that reaches the rim (the +x axis), f_x / f_z -> mu, not sqrt(mu).
    xi = np.array([40.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    f = phi(xi, FOOT, tangential)
    assert f[0] / f[2] == pytest.approx(FOOT.mu, rel=1e-12)
    assert f[2] == pytest.approx(math.e + FOOT.fz_min)


# --------------------------------------------------------------------------- CoP convention
def test_cop_range_equals_the_contact_ranges_not_mirrored():
    s = np.linspace(-30.0, 30.0, 2001)
    xi = np.zeros((s.size, 6))
    xi[:, 4] = s
    cop = FOOT.cop(phi(xi, FOOT))
    assert np.all(np.diff(cop[:, 0]) >= 0.0)  # CoP_x increases with xi_5
    assert cop[:, 0].min() == pytest.approx(FOOT.x[0], abs=1e-15)
    assert cop[:, 0].max() == pytest.approx(FOOT.x[1], abs=1e-15)
    np.testing.assert_allclose(cop[:, 1], FOOT.delta_y0, atol=1e-15)
    xi = np.zeros((s.size, 6))
    xi[:, 3] = s
    cop = FOOT.cop(phi(xi, FOOT))
    assert cop[:, 1].min() == pytest.approx(FOOT.y[0], abs=1e-15)
    assert cop[:, 1].max() == pytest.approx(FOOT.y[1], abs=1e-15)
    # M_y = -CoP_x f_z: toe-loaded (xi_5 -> +inf) means M_y < 0 for this foot.
    f = phi(np.array([0, 0, 2.0, 0, 30.0, 0]), FOOT)
    assert f[4] == pytest.approx(-FOOT.x[1] * f[2])


# --------------------------------------------------------------------------- inverse
@MAPS
@pytest.mark.parametrize("contact", [FOOT, ICUB])
def test_phi_inv_inverts_phi(tangential, contact):
    rng = np.random.default_rng(11)
    xi = rand_xi(rng, 5000, 5.0)
    back = phi_inv(phi(xi, contact, tangential), contact, tangential)
    np.testing.assert_allclose(back, xi, atol=2e-8, rtol=0)
    single = xi[0]
    np.testing.assert_allclose(
        phi_inv(phi(single, contact, tangential), contact, tangential), single, atol=2e-8
    )


@MAPS
def test_phi_inv_saturates_to_finite_values_in_k(tangential):
    rng = np.random.default_rng(12)
    f = rng.normal(scale=[200, 200, 300, 20, 20, 10], size=(5000, 6))
    f[:10] *= 1e9
    f[10:20, 2] = rng.uniform(-1e3, 0.0, 10)  # pulling on the ground
    f[20:30] = [0.0] * 6
    assert not np.all(FOOT.contains(f))
    margin = 1e-3
    xi = phi_inv(f, FOOT, tangential, margin=margin)
    assert np.all(np.isfinite(xi))
    assert np.all(FOOT.contains(phi(xi, FOOT, tangential)))
    # the documented saturation: |tanh xi_i| <= 1 - margin, f_z - fz_min >= fz_floor
    t = np.tanh(xi[:, [3, 4, 5]])
    assert np.all(np.abs(t) <= 1 - margin + 1e-15)
    assert np.all(phi(xi, FOOT, tangential)[:, 2] - FOOT.fz_min >= 1e-6 * (1 - 1e-9))
    # absurdly large but finite wrenches still give finite xi
    with np.errstate(over="ignore"):
        huge = phi_inv(np.array([1e300, -1e300, 1e300, -1e300, 1e300, -1e300]), FOOT, tangential)
    assert np.all(np.isfinite(huge))
    # saturation keeps the direction of the tangential force and clamps the CoP to the edge
    w = np.array([100.0, 100.0, 50.0, 0.0, -10.0, 0.0])  # friction and CoP_x beyond the limits
    back = phi(phi_inv(w, FOOT, tangential, margin=1e-9), FOOT, tangential)
    assert math.atan2(back[1], back[0]) == pytest.approx(math.pi / 4)
    assert FOOT.cop(back)[0] == pytest.approx(FOOT.x[1], abs=1e-8)


def test_phi_inv_rejects_bad_input():
    with pytest.raises(ValueError, match="finite"):
        phi_inv([0, 0, np.nan, 0, 0, 0], FOOT)
    with pytest.raises(ValueError, match="finite"):
        phi_inv([np.inf, 0, 10, 0, 0, 0], FOOT)
    for margin in (0.0, 1.0, -0.1):
        with pytest.raises(ValueError, match="margin"):
            phi_inv(np.zeros(6), FOOT, margin=margin)
    with pytest.raises(ValueError, match="fz_floor"):
        phi_inv(np.zeros(6), FOOT, fz_floor=0.0)


def test_margin_matches_reference_clamp():
    # margin = 0.1 reproduces the reference implementation's +-0.9 clamp of tanh arguments
    f = np.array([0.0, 0.0, 100.0, 0.0, -FOOT.x[1] * 100.0, FOOT.mu_z * 100.0])
    xi = phi_inv(f, FOOT, margin=0.1)
    assert np.tanh(xi[4]) == pytest.approx(0.9)
    assert np.tanh(xi[5]) == pytest.approx(0.9)


# --------------------------------------------------------------------------- phi and Phi at once
@MAPS
@pytest.mark.parametrize(
    "contacts",
    [(FOOT,), (FOOT, ICUB, RectangularContact(mu=0.9, x=(0.0, 0.2), y=(-0.1, -0.05)))],
    ids=["one_contact", "three_contacts"],
)
def test_phi_and_Phi_is_phi_and_Phi(tangential, contacts):
    """The fused evaluation gives phi's and Phi's numbers; one xi and a batch agree."""
    rng = np.random.default_rng(18)
    nc = len(contacts)
    xi = rand_xi(rng, 50, 4.0, nc=nc)
    xi[:10] *= 10.0  # deep in the tanh tails
    xi[10:20, 0::6] = 0.0  # radial map: r = 0, the series and the closed form
    xi[10:20, 1::6] = rng.choice([0.0, 1e-9, 0.049, 0.051, 2.0], (10, nc))
    for x in (xi, xi[0], xi[15]):
        f, gradient = phi_and_Phi(x, contacts, tangential)
        np.testing.assert_array_equal(f, phi(x, contacts, tangential))
        np.testing.assert_array_equal(gradient, Phi(x, contacts, tangential))
    # A batch, and one xi, give the same numbers row by row (broadcasting never mixes the
    # rows), also at r = 0 and on both sides of the radial series' switch.
    f_batch, gradient_batch = phi_and_Phi(xi, contacts, tangential)
    for k, x in enumerate(xi):
        f, gradient = phi_and_Phi(x, contacts, tangential)
        np.testing.assert_allclose(f, f_batch[k], rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(gradient, gradient_batch[k], rtol=1e-13, atol=1e-12)


@MAPS
def test_per_step_parametrization_is_phi_and_Phi(tangential):
    """The per-contact objects of a stack (the formulas on floats, what a control step
    evaluates) give the batch functions' numbers (on numpy arrays) to round-off, and check
    what they are given."""
    contacts = (FOOT, ICUB)
    stack = StackedParametrization(contacts, tangential)
    rng = np.random.default_rng(20)
    xi = rand_xi(rng, 30, 3.0, nc=2)
    xi[:5, 0::6] = 0.0  # radial map: r = 0 and both sides of the series' switch
    xi[:5, 1::6] = rng.choice([0.0, 1e-9, 0.049, 0.051, 2.0], (5, 2))
    xi[5:10] *= 10.0  # deep in the tanh tails
    for x in xi:
        f, gradient = stack(x)
        f_ref, gradient_ref = phi_and_Phi(x, contacts, tangential)
        np.testing.assert_allclose(f, f_ref, rtol=1e-14, atol=1e-12)
        np.testing.assert_allclose(gradient, gradient_ref, rtol=1e-13, atol=1e-12)
        w = f + rng.normal(0.0, 20.0, 12)  # also outside the image: saturated
        np.testing.assert_allclose(
            stack.inverse(w, 1e-3), phi_inv(w, contacts, tangential, 1e-3), rtol=1e-13, atol=1e-12
        )
    assert StackedParametrization((FOOT,), tangential).size == 6
    with pytest.raises(ValueError, match=r"shape \(12,\)"):
        stack(np.zeros(6))
    with pytest.raises(ValueError, match="paper, radial"):
        StackedParametrization(contacts, "sqrt")
    with pytest.raises(ValueError, match="at least one contact"):
        StackedParametrization((), tangential)


@MAPS
def test_point_contact_parametrization_is_the_rectangles_force_part(tangential):
    """A point contact's phi is the first three rows of a rectangle's with the same mu and
    fz_min; it is in K, one-to-one (phi^-1 inverts it) and its gradient is phi's."""
    point = PointContact(mu=FOOT.mu, fz_min=FOOT.fz_min)
    parametrization = point.parametrization(tangential)
    rng = np.random.default_rng(21)
    for x in rand_xi(rng, 20, 3.0):
        f, gradient = parametrization(x[:3])
        f_rect, gradient_rect = phi_and_Phi(x, FOOT, tangential)
        np.testing.assert_allclose(f, f_rect[:3], rtol=1e-14, atol=1e-12)
        np.testing.assert_allclose(gradient, gradient_rect[:3, :3], rtol=1e-13, atol=1e-12)
        assert point.worst_margin(f) >= 0.0
        np.testing.assert_allclose(parametrization.inverse(f), x[:3], atol=1e-8)
        numeric = fd_jacobian(lambda y: parametrization(y)[0], x[:3])
        np.testing.assert_allclose(gradient, numeric, rtol=1e-6, atol=1e-6)


@MAPS
def test_phi_inv_of_one_f_is_the_batched_one(tangential):
    """One f and a batch are inverted to the same numbers, inside the image of phi and where
    it saturates (outside R or the disc, f_z <= 0, f = 0)."""
    rng = np.random.default_rng(19)
    contacts = (FOOT, ICUB)
    xi = rand_xi(rng, 40, 3.0, nc=2)
    f = phi(xi, contacts, tangential)
    f[10:20] *= rng.choice([1.0, 1.5, -1.0], f[10:20].shape)
    f[20:25, 0] = 1e4  # far outside the friction cone
    f[25:30, 8] = -5.0  # the second contact's f_z below fz_min
    f[30] = 0.0
    batch = phi_inv(f, contacts, tangential)
    for k, w in enumerate(f):
        np.testing.assert_allclose(
            phi_inv(w, contacts, tangential), batch[k], rtol=1e-12, atol=1e-12
        )


# --------------------------------------------------------------------------- gradient
@MAPS
@pytest.mark.parametrize("contact", [FOOT, ICUB])
def test_Phi_matches_central_differences(tangential, contact):
    rng = np.random.default_rng(13)
    for xi in rand_xi(rng, 40, 3.0):
        J = Phi(xi, contact, tangential)
        Jn = fd_jacobian(lambda x: phi(x, contact, tangential), xi)
        scale = np.abs(J).max()
        np.testing.assert_allclose(J, Jn, atol=1e-7 * scale, rtol=1e-6)


def test_radial_gradient_is_smooth_at_the_origin():
    base = np.array([0.0, 0.0, 0.5, 0.3, -0.2, 0.1])
    F = math.exp(0.5) + FOOT.fz_min
    J0 = Phi(base, FOOT, "radial")
    np.testing.assert_allclose(J0[:2, :2], FOOT.mu * F * np.eye(2), rtol=1e-15)
    np.testing.assert_array_equal(J0[:2, 2], 0.0)
    assert np.all(np.isfinite(phi(base, FOOT, "radial")))
    # Across r = 0 and across the series / closed-form switch the gradient is continuous
    # and matches finite differences.
    for r in (1e-12, 1e-6, 1e-3, 0.05 - 1e-9, 0.05 + 1e-9, 0.3):
        for ang in (0.3, 2.0):
            xi = base.copy()
            xi[:2] = r * np.array([math.cos(ang), math.sin(ang)])
            J = Phi(xi, FOOT, "radial")
            Jn = fd_jacobian(lambda x: phi(x, FOOT, "radial"), xi, h=1e-5)
            np.testing.assert_allclose(J, Jn, atol=1e-7 * np.abs(J).max())


def test_radial_gradient_eigenvalues():
    rng = np.random.default_rng(14)
    for _ in range(50):
        xi = rand_xi(rng, 1, 4.0)[0]
        r = math.hypot(xi[0], xi[1])
        F = math.exp(xi[2]) + FOOT.fz_min
        block = Phi(xi, FOOT, "radial")[:2, :2] / (FOOT.mu * F)
        eig = np.sort(np.linalg.eigvalsh(block))
        expected = np.sort([math.tanh(r) / r, 1.0 / math.cosh(r) ** 2])
        np.testing.assert_allclose(eig, expected, rtol=1e-10, atol=1e-14)


@MAPS
def test_det_Phi_matches_closed_form_and_never_vanishes(tangential):
    rng = np.random.default_rng(15)
    xi = rand_xi(rng, 2000, 4.0)
    dets = np.linalg.det(Phi(xi, FOOT, tangential))
    closed = det_Phi_closed_form(xi, FOOT, tangential)
    np.testing.assert_allclose(closed, dets, rtol=1e-9)
    assert np.all(closed < 0.0)  # physical CoP convention: F55 < 0, det never changes sign
    far = rand_xi(rng, 2000, 20.0)
    far_det = det_Phi_closed_form(far, FOOT, tangential)
    assert np.all(far_det < 0.0) and np.all(np.isfinite(far_det))
    # Beyond |xi| ~ 8 an LU determinant of the radial block is dominated by round-off
    # (sech^2 r < eps tanh(r)/r); up to there it keeps its sign.
    mid = rand_xi(rng, 2000, 8.0)
    assert np.all(np.linalg.det(Phi(mid, FOOT, tangential)) < 0.0)
    assert isinstance(det_Phi_closed_form(xi[0], FOOT, tangential), float)


def test_appendix_2x2_determinant_and_swapped_off_diagonal_terms():
    """Appendix I: the printed det of the 2x2 block is right; printed F12 and F21 are swapped."""
    rng = np.random.default_rng(16)
    mu, fzmin = FOOT.mu, FOOT.fz_min
    for xi in rand_xi(rng, 30, 2.0):
        a, b = math.tanh(xi[0]), math.tanh(xi[1])
        F = math.exp(xi[2]) + fzmin
        Jn = fd_jacobian(lambda x: phi(x, FOOT), xi)
        printed_det = (
            mu**2
            * F**2
            * (1 - a * a)
            * (1 - b * b)
            / math.sqrt((1 + a * a) * (1 + b * b))
            * (1 + a * a + b * b)
            / ((1 + a * a) * (1 + b * b))
        )
        assert np.linalg.det(Jn[:2, :2]) == pytest.approx(printed_det, rel=1e-7)
        printed_F12 = mu * b * F / (1 + a * a) ** 1.5 * (a**3 - a)
        printed_F21 = mu * a * F / (1 + b * b) ** 1.5 * (b**3 - b)
        assert Jn[1, 0] == pytest.approx(printed_F12, rel=1e-6, abs=1e-9)  # d f_y / d xi_1
        assert Jn[0, 1] == pytest.approx(printed_F21, rel=1e-6, abs=1e-9)  # d f_x / d xi_2


# --------------------------------------------------------------------------- several contacts
@MAPS
def test_multi_contact_is_block_diagonal(tangential):
    contacts = (FOOT, ICUB, RectangularContact(mu=0.9, x=(0.0, 0.2), y=(-0.1, -0.05)))
    rng = np.random.default_rng(17)
    xi = rand_xi(rng, 1, 3.0, nc=3)[0]
    f = phi(xi, contacts, tangential)
    J = Phi(xi, contacts, tangential)
    assert f.shape == (18,) and J.shape == (18, 18)
    for k, c in enumerate(contacts):
        sl = slice(6 * k, 6 * k + 6)
        np.testing.assert_array_equal(f[sl], phi(xi[sl], c, tangential))
        np.testing.assert_array_equal(J[sl, sl], Phi(xi[sl], c, tangential))
        mask = np.ones(18, dtype=bool)
        mask[sl] = False
        np.testing.assert_array_equal(J[sl][:, mask], 0.0)
        assert c.contains(f[sl])
    np.testing.assert_allclose(phi_inv(f, contacts, tangential), xi, atol=1e-8)
    dets = [
        det_Phi_closed_form(xi[6 * k : 6 * k + 6], c, tangential) for k, c in enumerate(contacts)
    ]
    assert det_Phi_closed_form(xi, contacts, tangential) == pytest.approx(np.prod(dets))
    batch = rand_xi(rng, 7, 3.0, nc=3)
    assert phi(batch, contacts, tangential).shape == (7, 18)
    assert Phi(batch, contacts, tangential).shape == (7, 18, 18)
    assert phi_inv(phi(batch, contacts, tangential), contacts, tangential).shape == (7, 18)
    # One xi is evaluated by the compiled kernel, a batch with numpy: the same to round-off.
    np.testing.assert_allclose(
        Phi(batch, contacts, tangential)[3],
        Phi(batch[3], contacts, tangential),
        rtol=1e-14,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        phi(batch, contacts, tangential)[3],
        phi(batch[3], contacts, tangential),
        rtol=1e-14,
        atol=1e-12,
    )
    with pytest.raises(ValueError, match="18"):
        phi(np.zeros(12), contacts, tangential)


def test_argument_validation():
    with pytest.raises(ValueError, match="paper, radial"):
        phi(np.zeros(6), FOOT, "sqrt")
    with pytest.raises(ValueError, match="paper"):
        reachable_friction_fraction(0.0, "box")
    with pytest.raises(InvalidContactError, match="mu_z"):
        phi(np.zeros(6), RectangularContact(mu_z=0.0))
    with pytest.raises(ValueError):
        Phi(np.zeros(5), FOOT)
    with pytest.raises(ValueError):
        phi(np.zeros(6), [])


# --------------------------------------------------------------------------- coverage of K
def test_paper_map_boundary_matches_reachable_fraction():
    """Image of the boundary of the (tanh xi1, tanh xi2) square = boundary of the reached set."""
    s = np.linspace(-1.0, 1.0, 200001)  # includes +-1.0 exactly
    edges = np.concatenate(
        [np.stack((np.full_like(s, sgn), s), 1) for sgn in (-1.0, 1.0)]
        + [np.stack((s, np.full_like(s, sgn)), 1) for sgn in (-1.0, 1.0)]
    )
    xi = np.zeros((edges.shape[0], 6))
    # tanh(40) == 1.0 in float64; interior values through arctanh
    with np.errstate(divide="ignore"):
        xi[:, :2] = np.where(np.abs(edges) == 1.0, 40.0 * np.sign(edges), np.arctanh(edges))
    theta, frac = tangential_polar(phi(xi, FOOT), FOOT)
    np.testing.assert_allclose(frac, reachable_friction_fraction(theta), rtol=1e-9)
    # numerical sweep of the supremum over directions
    i = np.argmin(frac)
    assert frac[i] < 0.96
    assert frac[i] == pytest.approx(PAPER_MIN_FRACTION, abs=1e-6)
    folded = abs(theta[i]) % (math.pi / 2)
    folded = min(folded, math.pi / 2 - folded)
    assert folded == pytest.approx(PAPER_MIN_THETA, abs=2e-3)


def test_paper_map_reaches_the_rim_only_in_eight_directions():
    theta = np.linspace(-math.pi, math.pi, 720001)
    r = reachable_friction_fraction(theta)
    assert r.max() == pytest.approx(1.0, abs=1e-12)
    assert r.min() == pytest.approx(PAPER_MIN_FRACTION, abs=1e-9)
    assert PAPER_MIN_FRACTION == pytest.approx(0.956145, abs=1e-6)
    assert math.degrees(PAPER_MIN_THETA) == pytest.approx(28.42, abs=0.01)
    # local maxima that touch the rim: k pi / 4
    peaks = theta[1:-1][(r[1:-1] >= r[:-2]) & (r[1:-1] >= r[2:]) & (r[1:-1] > 1 - 1e-9)]
    expected = np.arange(-3, 4) * math.pi / 4  # interior of the grid; +-pi checked below
    assert r[0] == pytest.approx(1.0) and r[-1] == pytest.approx(1.0)
    assert all(np.min(np.abs(peaks - e)) < 1e-5 for e in expected)
    assert np.all(np.min(np.abs(peaks[:, None] - expected[None, :]), axis=1) < 1e-5)
    assert reachable_friction_fraction(math.pi / 8) < 0.97


def test_paper_map_never_exceeds_reachable_fraction():
    rng = np.random.default_rng(18)
    xi = rand_xi(rng, 50000, 8.0)
    theta, frac = tangential_polar(phi(xi, FOOT), FOOT)
    assert np.all(frac <= reachable_friction_fraction(theta) * (1 + 1e-12))


@MAPS
def test_reached_wrenches_are_recovered(tangential):
    rng = np.random.default_rng(19)
    theta = rng.uniform(-math.pi, math.pi, 5000)
    frac = reachable_friction_fraction(theta, tangential) * rng.uniform(0.0, 0.999, 5000)
    f = wrench_from_polar(FOOT, theta, frac, rng)
    assert np.all(FOOT.contains(f))
    back = phi(phi_inv(f, FOOT, tangential), FOOT, tangential)
    np.testing.assert_allclose(back, f, rtol=1e-9, atol=1e-9)


def test_radial_map_reaches_the_whole_disc():
    rng = np.random.default_rng(20)
    theta = np.linspace(-math.pi, math.pi, 3601)
    np.testing.assert_array_equal(reachable_friction_fraction(theta, "radial"), 1.0)
    frac = np.full_like(theta, 1.0 - 1e-6)
    f = wrench_from_polar(FOOT, theta, frac, rng)
    back = phi(phi_inv(f, FOOT, "radial", margin=1e-9), FOOT, "radial")
    np.testing.assert_allclose(back, f, rtol=1e-8, atol=1e-8)


def test_paper_map_misses_part_of_k():
    """Lemma 1 claims phi is onto K; wrenches between the reached set and the rim are missed."""
    rng = np.random.default_rng(21)
    theta = rng.uniform(0.2, 0.6, 200)  # around the worst direction (28.4 deg = 0.496 rad)
    gap = 1.0 - reachable_friction_fraction(theta)
    assert np.all(gap > 0.005)
    frac = 1.0 - 0.5 * gap
    f = wrench_from_polar(FOOT, theta, frac, rng)
    assert np.all(FOOT.contains(f))
    back = phi(phi_inv(f, FOOT, "paper", margin=1e-12), FOOT, "paper")
    back_theta, back_frac = tangential_polar(back, FOOT)
    assert np.all(back_frac < frac - 0.002)  # not reached ...
    assert np.all(FOOT.contains(back))  # ... but saturated into K:
    # onto the boundary of the reached set, same direction, same f_z and moments
    np.testing.assert_allclose(back_theta, theta, atol=1e-9)
    np.testing.assert_allclose(back_frac, reachable_friction_fraction(theta), rtol=1e-5)
    np.testing.assert_allclose(back[:, 2:], f[:, 2:], rtol=1e-9)
    back_r = phi(phi_inv(f, FOOT, "radial", margin=1e-12), FOOT, "radial")
    np.testing.assert_allclose(back_r, f, rtol=1e-9, atol=1e-9)  # the radial map reaches them


def test_sampled_coverage_agrees_with_the_closed_form() -> None:
    from wbc.parametrization import reachable_friction_fraction, sampled_coverage

    paper = sampled_coverage("paper")
    closed = reachable_friction_fraction(paper.theta, "paper")  # at the bin centres
    np.testing.assert_allclose(paper.fraction, closed, atol=6e-3)  # 2-degree bins
    assert paper.min_fraction == pytest.approx(float(closed.min()), abs=2e-3)
    assert paper.min_fraction < 0.96
    assert sampled_coverage("radial").min_fraction > 0.999
