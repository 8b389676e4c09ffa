"""Tests of wbc.contacts: the contact-stability set K and its linear / conic descriptions."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.optimize import linprog

from wbc.contacts import (
    N_LINEAR_ROWS_EXTRA,
    RectangularContact,
    WrenchMargins,
    stack_exact,
    stack_linearized,
)
from wbc.exceptions import InvalidContactError, WbcError

# Asymmetric foot (CoP ranges not centred on the origin) to catch sign and mirroring errors.
FOOT = RectangularContact(mu=0.4, mu_z=0.02, fz_min=5.0, x=(-0.05, 0.13), y=(-0.03, 0.06))


def random_wrenches(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    """Wrenches spread around the boundary of FOOT's K (some inside, some outside)."""
    fz = rng.uniform(-20.0, 300.0, n)
    fz_abs = np.abs(fz) + 1.0
    w = np.empty((n, 6))
    w[:, 2] = fz
    w[:, 0] = rng.uniform(-0.6, 0.6, n) * fz_abs * scale
    w[:, 1] = rng.uniform(-0.6, 0.6, n) * fz_abs * scale
    w[:, 3] = rng.uniform(-0.08, 0.08, n) * fz_abs * scale
    w[:, 4] = rng.uniform(-0.16, 0.08, n) * fz_abs * scale
    w[:, 5] = rng.uniform(-0.03, 0.03, n) * fz_abs * scale
    return w


def point_force_wrench(p: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Wrench about the sole origin of a point force ``force`` applied at ``p`` (p_z = 0)."""
    return np.concatenate((force, np.cross(p, force)))


# --------------------------------------------------------------------------- construction
def test_defaults_match_reference():
    c = RectangularContact()
    assert c.mu == pytest.approx(1.0 / 3.0)
    assert c.mu_z == pytest.approx(1.0 / 75.0)
    assert c.fz_min == 10.0
    assert c.x == (-0.07, 0.12)
    assert c.y == (-0.045, 0.045)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mu": 0.0}, "mu"),
        ({"mu": -0.1}, "mu"),
        ({"mu": math.nan}, "mu"),
        ({"mu": math.inf}, "mu"),
        ({"mu": "abc"}, "mu"),
        ({"mu_z": -1e-3}, "mu_z"),
        ({"mu_z": math.nan}, "mu_z"),
        ({"fz_min": -1.0}, "fz_min"),
        ({"fz_min": math.inf}, "fz_min"),
        ({"x": (0.1, 0.1)}, "x"),
        ({"x": (0.2, -0.1)}, "x"),
        ({"x": (math.nan, 0.1)}, "x"),
        ({"x": (0.0,)}, "x"),
        ({"x": 0.3}, "x"),
        ({"y": (0.05, -0.05)}, "y"),
        ({"y": (-0.05, math.inf)}, "y"),
    ],
)
def test_constructor_rejects_bad_values_and_names_the_field(kwargs, field):
    with pytest.raises(InvalidContactError, match=rf"RectangularContact\.{field}\b") as info:
        RectangularContact(**kwargs)
    assert isinstance(info.value, WbcError)
    assert isinstance(info.value, ValueError)


def test_contact_is_frozen_keyword_only_and_hashable():
    c = RectangularContact(mu=0.5)
    with pytest.raises(AttributeError):
        c.mu = 0.2  # type: ignore[misc]
    with pytest.raises(TypeError):
        RectangularContact(0.5)  # type: ignore[misc]
    assert hash(c) == hash(RectangularContact(mu=0.5))
    assert RectangularContact(x=[-0.1, 0.2]).x == (-0.1, 0.2)


def test_zero_torsion_and_zero_fz_min_are_valid():
    c = RectangularContact(mu_z=0.0, fz_min=0.0)
    assert c.contains([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    assert not c.contains([0.0, 0.0, 1.0, 0.0, 0.0, 1e-6])


# --------------------------------------------------------------------------- CoP convention
def test_point_force_cop_is_its_application_point():
    rng = np.random.default_rng(1)
    for _ in range(50):
        p = np.array([rng.uniform(*FOOT.x), rng.uniform(*FOOT.y), 0.0])
        force = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(20, 200)])
        w = point_force_wrench(p, force)
        # The convention spelled out: M_x = p_y F_z, M_y = -p_x F_z (here F_x, F_y act at p_z=0).
        assert w[3] == pytest.approx(p[1] * force[2])
        assert w[4] == pytest.approx(-p[0] * force[2])
        np.testing.assert_allclose(FOOT.cop(w), p[:2], rtol=1e-12, atol=1e-15)


def test_point_force_inside_sole_is_in_k_and_outside_is_not():
    force = np.array([0.0, 0.0, 100.0])
    assert FOOT.contains(point_force_wrench(np.array([0.12, 0.05, 0.0]), force))
    assert not FOOT.contains(point_force_wrench(np.array([0.14, 0.0, 0.0]), force))  # toe
    assert not FOOT.contains(point_force_wrench(np.array([-0.06, 0.0, 0.0]), force))  # heel
    assert not FOOT.contains(point_force_wrench(np.array([0.0, 0.07, 0.0]), force))
    assert not FOOT.contains(point_force_wrench(np.array([0.0, -0.04, 0.0]), force))


def test_cop_and_friction_use_undefined_without_normal_force():
    assert np.all(np.isnan(FOOT.cop([1.0, 0.0, 0.0, 1.0, 1.0, 0.0])))
    assert math.isnan(FOOT.friction_use([1.0, 0.0, -1.0, 0.0, 0.0, 0.0]))


def test_friction_use():
    w = np.array([3.0, 4.0, 50.0, 0.0, 0.0, 0.0])
    assert FOOT.friction_use(w) == pytest.approx(5.0 / (FOOT.mu * 50.0))
    batch = np.stack([w, 2.0 * w])
    np.testing.assert_allclose(FOOT.friction_use(batch), [0.25, 0.25])


# --------------------------------------------------------------------------- margins
def test_margins_of_an_interior_wrench_are_positive_and_in_force_units():
    fz = 100.0
    w = point_force_wrench(np.array([0.02, 0.01, 0.0]), np.array([1.0, -2.0, fz]))
    m = FOOT.margins(w)
    assert isinstance(m, WrenchMargins)
    assert all(isinstance(v, float) and v > 0.0 for v in m)
    assert m.normal == pytest.approx(fz - FOOT.fz_min)
    assert m.friction == pytest.approx(FOOT.mu * fz - math.hypot(1.0, -2.0))
    # CoP margins are distances to the edges times f_z (N m).
    assert m.cop_x_max == pytest.approx((FOOT.x[1] - 0.02) * fz)
    assert m.cop_x_min == pytest.approx((0.02 - FOOT.x[0]) * fz)
    assert m.cop_y_max == pytest.approx((FOOT.y[1] - 0.01) * fz)
    assert m.cop_y_min == pytest.approx((0.01 - FOOT.y[0]) * fz)


@pytest.mark.parametrize(
    ("field", "delta"),
    [
        ("normal", np.array([0, 0, -1.0, 0, 0, 0])),
        ("friction", np.array([1.0, 0, 0, 0, 0, 0])),
        ("cop_x_max", np.array([0, 0, 0, 0, -1.0, 0])),  # M_y < 0 pushes the CoP forward
        ("cop_x_min", np.array([0, 0, 0, 0, 1.0, 0])),
        ("cop_y_max", np.array([0, 0, 0, 1.0, 0, 0])),
        ("cop_y_min", np.array([0, 0, 0, -1.0, 0, 0])),
        ("torsion_pos", np.array([0, 0, 0, 0, 0, 1.0])),
        ("torsion_neg", np.array([0, 0, 0, 0, 0, -1.0])),
    ],
)
def test_each_margin_turns_negative_exactly_when_its_constraint_is_violated(field, delta):
    # f_y = 0 so that a step d in f_x changes ||f_t|| by exactly d; for the normal row a wrench
    # without shear or moments (lowering f_z would otherwise shrink the other margins too).
    if field == "normal":
        base = np.array([0.0, 0.0, 80.0, 0.0, 0.0, 0.0])
    else:
        base = np.array([2.0, 0.0, 80.0, 0.5, -1.0, 0.1])
    m0 = FOOT.margins(base)
    assert min(m0) > 0.0
    # Walk along delta just beyond the margin of `field`: only that margin becomes negative.
    step = getattr(m0, field) + 1e-3
    w = base + step * delta
    m = FOOT.margins(w)
    assert getattr(m, field) < 0.0
    others = [v for name, v in zip(m._fields, m, strict=True) if name != field]
    assert all(v >= 0.0 for v in others)
    assert not FOOT.contains(w)
    w_in = base + (step - 2e-3) * delta
    assert FOOT.contains(w_in)


def test_margins_are_vectorised():
    rng = np.random.default_rng(2)
    w = random_wrenches(rng, 64)
    batch = FOOT.margins(w).as_array()
    rows = np.array([FOOT.margins(wi).as_array() for wi in w])
    assert batch.shape == (64, 8)
    np.testing.assert_allclose(batch, rows)
    inside = FOOT.contains(w)
    assert inside.dtype == bool and inside.shape == (64,)
    np.testing.assert_array_equal(inside, [FOOT.contains(wi) for wi in w])
    assert 0 < inside.sum() < 64  # the sample straddles the boundary
    with pytest.raises(ValueError):
        FOOT.margins(np.zeros(5))


# --------------------------------------------------------------------------- linearised set
def test_linearized_shape_orientation_and_validation():
    lin = FOOT.linearized()
    assert lin.C.shape == (19, 6) and lin.b.shape == (19,)
    for n in (3, 4, 7, 32):
        C, b = FOOT.linearized(n)
        assert C.shape == (n + N_LINEAR_ROWS_EXTRA, 6) and b.shape == (n + N_LINEAR_ROWS_EXTRA,)
        # A vertex on the +x axis: the rim point (mu f_z, 0) is on two facets (active rows).
        fz = 50.0
        w = np.array([FOOT.mu * fz, 0.0, fz, 0.0, 0.0, 0.0])
        slack = b[:n] - C[:n] @ w
        assert np.sum(np.abs(slack) < 1e-9) == 2
        assert np.all(slack > -1e-9)
    for bad in (2, 0, -1, 3.0, True):
        with pytest.raises(ValueError, match="n_facets"):
            FOOT.linearized(bad)  # type: ignore[arg-type]


def _polygon_vertices(C: np.ndarray, n: int) -> np.ndarray:
    """Vertices of the friction polygon at f_z = 1, from consecutive facet rows of C."""
    verts = []
    for k in range(n):
        rows = C[[k, (k + 1) % n]]
        A = rows[:, :2]
        rhs = -rows[:, 2]  # a f_x + b f_y + c f_z <= 0 at f_z = 1
        verts.append(np.linalg.solve(A, rhs))
    return np.array(verts)


@pytest.mark.parametrize("n", [3, 4, 8, 12, 16])
def test_every_point_of_the_linearized_set_is_in_exact_k(n):
    C, b = FOOT.linearized(n)
    # 1. polygon vertices (computed from C) lie inside the exact cone, on its rim.
    verts = _polygon_vertices(C, n)
    np.testing.assert_allclose(np.hypot(verts[:, 0], verts[:, 1]), FOOT.mu, rtol=1e-12)
    for fz in (FOOT.fz_min, 77.0, 1e4):
        for v in verts:
            cop = (FOOT.x[1], FOOT.y[0])  # a corner of the sole
            w = np.array([v[0] * fz, v[1] * fz, fz, cop[1] * fz, -cop[0] * fz, FOOT.mu_z * fz])
            assert np.all(C @ w <= b + 1e-9)
            assert FOOT.contains(w)
    # 2. rejection sampling: random wrenches satisfying C w <= b are in K.
    rng = np.random.default_rng(3)
    w = random_wrenches(rng, 20000)
    feasible = np.all(w @ C.T <= b, axis=1)
    assert feasible.sum() > 100
    assert np.all(FOOT.contains(w[feasible]))
    # 3. LP vertices of the polytope (bounded by f_z <= 500) in random directions.
    A_ub = np.vstack((C, [0, 0, 1.0, 0, 0, 0]))
    b_ub = np.concatenate((b, [500.0]))
    for _ in range(30):
        c = rng.normal(size=6)
        res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * 6, method="highs")
        assert res.status == 0
        assert FOOT.contains(res.x, tol=1e-9)


def _radial_support(C: np.ndarray, n: int, theta: np.ndarray) -> np.ndarray:
    """Largest r with (r cos t, r sin t, 1) satisfying the n friction rows, in units of mu."""
    a = C[:n, 0][None, :] * np.cos(theta)[:, None] + C[:n, 1][None, :] * np.sin(theta)[:, None]
    c = -C[:n, 2][None, :]
    r = np.where(a > 0, c / np.where(a > 0, a, 1.0), np.inf)
    return r.min(axis=1) / FOOT.mu


def test_linearization_gap_shrinks_with_more_facets():
    theta = np.linspace(0.0, 2 * np.pi, 20001)
    gaps, areas = [], []
    for n in (3, 4, 6, 8, 12, 16, 24, 48):
        C, _ = FOOT.linearized(n)
        r = _radial_support(C, n, theta)
        assert r.max() <= 1.0 + 1e-12  # inscribed: never outside the exact cone
        gap = 1.0 - r.min()
        assert gap == pytest.approx(1.0 - math.cos(math.pi / n), rel=1e-6)
        # area ratio polygon / disc from the sampled support function
        areas.append(np.trapezoid(r**2, theta) / (2 * np.pi))
        gaps.append(gap)
    assert all(g1 > g2 for g1, g2 in itertools.pairwise(gaps))
    assert all(a1 < a2 for a1, a2 in itertools.pairwise(areas))
    assert areas[-1] > 0.99


# --------------------------------------------------------------------------- exact form
def _exact_contains(ex, w: np.ndarray, tol: float = 0.0) -> np.ndarray:
    lin_ok = np.all(w @ ex.G.T <= ex.h + tol, axis=-1)
    s = ex.b_soc - w @ ex.A_soc.T
    soc_ok = np.ones(w.shape[0], dtype=bool)
    for k in range(ex.A_soc.shape[0] // 3):
        sk = s[:, 3 * k : 3 * k + 3]
        soc_ok &= sk[:, 0] >= np.hypot(sk[:, 1], sk[:, 2]) - tol
    return lin_ok & soc_ok


def test_exact_form_agrees_with_contains():
    ex = FOOT.exact()
    assert ex.G.shape == (7, 6) and ex.h.shape == (7,)
    assert ex.A_soc.shape == (3, 6) and ex.b_soc.shape == (3,)
    rng = np.random.default_rng(4)
    w = random_wrenches(rng, 5000)
    np.testing.assert_array_equal(_exact_contains(ex, w), FOOT.contains(w, tol=0.0))
    # the cone slack is (mu f_z, f_x, f_y)
    np.testing.assert_allclose(
        ex.b_soc - w @ ex.A_soc.T, np.stack((FOOT.mu * w[:, 2], w[:, 0], w[:, 1]), axis=1)
    )


def test_exact_form_projects_into_k_with_clarabel():
    clarabel = pytest.importorskip("clarabel")
    from scipy import sparse

    ex = FOOT.exact()
    rng = np.random.default_rng(5)
    for _ in range(5):
        target = random_wrenches(rng, 1, scale=3.0)[0]
        # min ||w - target||^2 s.t. w in K  (Clarabel: A x + s = b, s in cones)
        P = sparse.csc_matrix(np.eye(6))
        q = -target
        A = sparse.csc_matrix(np.vstack((ex.G, ex.A_soc)))
        b = np.concatenate((ex.h, ex.b_soc))
        cones = [clarabel.NonnegativeConeT(7), clarabel.SecondOrderConeT(3)]
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
        assert str(sol.status) == "Solved"
        w = np.array(sol.x)
        assert FOOT.contains(w, tol=1e-7)
        if FOOT.contains(target):
            np.testing.assert_allclose(w, target, atol=1e-6)


# --------------------------------------------------------------------------- several contacts
def test_stacked_constraints_are_block_diagonal_and_per_contact():
    other = RectangularContact(mu=0.8, x=(-0.1, 0.1), y=(-0.02, 0.05), fz_min=1.0)
    contacts = (FOOT, other)
    lin = stack_linearized(contacts, n_facets=8)
    m = 8 + N_LINEAR_ROWS_EXTRA
    assert lin.C.shape == (2 * m, 12) and lin.b.shape == (2 * m,)
    np.testing.assert_array_equal(lin.C[:m, 6:], 0.0)
    np.testing.assert_array_equal(lin.C[m:, :6], 0.0)
    np.testing.assert_array_equal(lin.C[m:, 6:], other.linearized(8).C)
    ex = stack_exact(contacts)
    assert ex.G.shape == (14, 12) and ex.A_soc.shape == (6, 12)
    rng = np.random.default_rng(6)
    w1 = random_wrenches(rng, 2000)
    w2 = random_wrenches(rng, 2000)
    w = np.hstack((w1, w2))
    both = FOOT.contains(w1, tol=0.0) & other.contains(w2, tol=0.0)
    np.testing.assert_array_equal(_exact_contains(ex, w), both)
    lin_ok = np.all(w @ lin.C.T <= lin.b, axis=1)
    np.testing.assert_array_equal(
        lin_ok,
        np.all(w1 @ FOOT.linearized(8).C.T <= FOOT.linearized(8).b, axis=1)
        & np.all(w2 @ other.linearized(8).C.T <= other.linearized(8).b, axis=1),
    )
    assert stack_linearized([FOOT]).C.shape == (19, 6)
    with pytest.raises(ValueError):
        stack_linearized([])


def test_worst_margin_equals_the_smallest_margin() -> None:
    contact = RectangularContact(mu=0.4, mu_z=0.02, fz_min=5.0, x=(-0.07, 0.12), y=(-0.04, 0.05))
    rng = np.random.default_rng(11)
    for _ in range(200):
        w = rng.normal(scale=[20, 20, 100, 5, 5, 1]) + np.array([0, 0, 100, 0, 0, 0])
        expected = float(contact.margins(w).worst())
        assert contact.worst_margin(w) == pytest.approx(expected, abs=1e-12)
    with pytest.raises(ValueError):
        contact.worst_margin(np.zeros((2, 6)))


def test_equal_contacts_hash_equal_and_replace_rehashes() -> None:
    """The hash is computed once per contact (backends key caches on it) and follows the
    values: equal contacts, built apart or by dataclasses.replace, hash and compare equal."""
    import dataclasses
    import pickle

    base = RectangularContact()
    same = RectangularContact(x=[-0.07, 0.12])
    other = dataclasses.replace(base, mu=0.2)
    assert base == same and hash(base) == hash(same)
    assert other != base and hash(other) == hash(dataclasses.replace(other))
    assert {base: 1}[same] == 1 and other not in {base: 1}
    restored = pickle.loads(pickle.dumps(other))
    assert restored == other and hash(restored) == hash(other)
