"""Four-bar linkage: pinocchio model vs the sympy Lagrangian, static balance, criteria, CoP,
sensitivity, closed forms and the written report.

Every reference value comes from the project's own sympy derivation
(:mod:`wbc.sensitivity.closed_form`), never from the paper's printed expressions.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest
import sympy as sp

from wbc.exceptions import ConfigError
from wbc.sensitivity import closed_form as cf
from wbc.sensitivity.__main__ import main
from wbc.sensitivity.fourbar import (
    GRAVITY,
    Criterion,
    build_fourbar,
    centroidal_matrix,
    check_angle,
    configuration,
    configuration_tangent,
    cop,
    evaluate,
    lemma3_check,
    point_force_wrench,
    sensitivity_fd,
    solve_static,
    static_terms,
)
from wbc.sensitivity.report import CSV_COLUMNS, run_sensitivity, xi_grid

RNG = np.random.default_rng(7)
XI = np.linspace(0.65, np.pi - 0.65, 9)
# (l, d, m_b / m_l): the paper's proportions, a scaled one and a non-Assumption-2 mass ratio.
CASES = [(0.5, 0.2, 2.0), (1.0, 0.4, 2.0), (0.7, 0.5, 3.0)]


def _symbolic(expr: sp.Matrix, leg: float, rod: float, leg_mass: float, ratio: float):
    values = {cf.L: leg, cf.D: rod, cf.LEG_MASS: leg_mass, cf.MASS_RATIO: ratio, cf.G_ACC: GRAVITY}
    return sp.lambdify(cf.Q, expr.subs(values), "numpy")


@pytest.mark.parametrize(("leg", "rod", "ratio"), CASES)
def test_pinocchio_model_matches_symbolic_lagrangian(leg, rod, ratio):
    leg_mass = 1.3
    fourbar = build_fourbar(leg, rod, leg_mass=leg_mass, body_mass=ratio * leg_mass)
    model = cf.symbolic_model()
    mass = _symbolic(model.mass_matrix, leg, rod, leg_mass, ratio)
    gravity = _symbolic(model.gravity, leg, rod, leg_mass, ratio)
    jacobian = _symbolic(model.jacobian, leg, rod, leg_mass, ratio)
    com = _symbolic(model.com, leg, rod, leg_mass, ratio)
    assert fourbar.mass == pytest.approx(pin.computeTotalMass(fourbar.model))
    for _ in range(5):
        q = RNG.uniform(-2.0, 2.0, 7)
        m_pin = pin.crba(fourbar.model, fourbar.data, q)
        np.testing.assert_allclose(m_pin, np.array(mass(*q), dtype=float), atol=1e-12)
        terms = static_terms(fourbar, q)
        np.testing.assert_allclose(terms.gravity, np.ravel(gravity(*q)), atol=1e-12)
        np.testing.assert_allclose(terms.jacobian, np.array(jacobian(*q), dtype=float), atol=1e-12)
        np.testing.assert_allclose(terms.com, np.ravel(com(*q)), atol=1e-12)
        # The motion stays in the y-z plane: the other rows of the 6D Jacobians vanish.
        for fid in fourbar.foot_frames:
            full = pin.getFrameJacobian(fourbar.model, fourbar.data, fid, pin.LOCAL)
            assert np.max(np.abs(full[[0, 4, 5]])) < 1e-14


def test_point_mass_model_has_singular_mass_matrix_and_inertia_fixes_it():
    q = configuration(build_fourbar(0.5, 0.2), 1.0)
    point = build_fourbar(0.5, 0.2)
    regular = build_fourbar(0.5, 0.2, rotational_inertia=1e-3)
    # Nothing moves with the ankles: two zero columns.
    assert np.linalg.matrix_rank(pin.crba(point.model, point.data, q)) == 5
    assert np.linalg.matrix_rank(pin.crba(regular.model, regular.data, q)) == 7
    np.testing.assert_allclose(
        static_terms(point, q).gravity, static_terms(regular, q).gravity, atol=1e-14
    )


@pytest.mark.parametrize("xi", [0.3, 1.0, np.pi / 2, 2.6])
def test_chi_puts_the_feet_on_the_ground_d_apart(xi):
    fourbar = build_fourbar(0.5, 0.2)
    terms = static_terms(fourbar, configuration(fourbar, xi))
    np.testing.assert_allclose(terms.feet_position, [[0.2, 0.0], [0.0, 0.0]], atol=1e-14)
    np.testing.assert_allclose(terms.feet_angle, [0.0, 0.0], atol=1e-14)
    # d chi / d xi spans the null space of the contact Jacobian (1 DoF).
    tangent = configuration_tangent(fourbar, xi)
    np.testing.assert_allclose(terms.jacobian @ tangent, 0.0, atol=1e-14)
    assert np.linalg.matrix_rank(terms.jacobian) == 6
    # The CoM matches the closed form.
    com = cf.symbolic_model().com.subs(cf.chi()).subs({cf.L: 0.5, cf.D: 0.2, cf.MASS_RATIO: 2})
    np.testing.assert_allclose(terms.com, np.array(com.subs(cf.XI, xi), dtype=float).ravel())


@pytest.mark.parametrize("criterion", list(Criterion))
@pytest.mark.parametrize(("leg", "rod", "ratio"), CASES)
def test_static_balance_residuals(criterion, leg, rod, ratio):
    fourbar = build_fourbar(leg, rod, body_mass=ratio)
    for xi in XI:
        terms = static_terms(fourbar, configuration(fourbar, xi))
        solution = solve_static(terms, criterion)
        assert solution.static_residual < 1e-10 * terms.weight
        assert solution.centroidal_residual < 1e-10 * terms.weight
        x = centroidal_matrix(terms)
        np.testing.assert_allclose(x @ solution.wrenches, [0.0, terms.weight, 0.0], atol=1e-9)


@pytest.mark.parametrize(("leg", "rod", "ratio"), CASES)
def test_lemma3_min_tangential_equals_min_norm(leg, rod, ratio):
    fourbar = build_fourbar(leg, rod, body_mass=ratio)
    values = {cf.L: leg, cf.D: rod, cf.MASS_RATIO: ratio}
    reduced = sp.lambdify(cf.XI, cf.lemma3_reduced_matrix().subs(values), "numpy")
    for xi in XI:
        check = lemma3_check(static_terms(fourbar, configuration(fourbar, xi)))
        assert check.max_difference < 1e-12 * fourbar.mass * GRAVITY
        assert check.tangential_of_min_norm < 1e-12 * fourbar.mass * GRAVITY
        assert check.minimiser_dimension == 2
        expected = np.array(reduced(xi), dtype=float)
        np.testing.assert_allclose(check.reduced_matrix, expected, atol=1e-12)


def test_min_joint_torque_is_a_minimum_over_the_balancing_wrenches():
    fourbar = build_fourbar(0.5, 0.2)
    terms = static_terms(fourbar, configuration(fourbar, 1.1))
    best = solve_static(terms, Criterion.MIN_JOINT_TORQUE)
    other = solve_static(terms, Criterion.MIN_WRENCH_NORM)
    basis = np.linalg.svd(centroidal_matrix(terms))[2][3:].T  # null space of X
    tau = np.linalg.pinv(terms.actuation)
    for _ in range(20):
        f = best.wrenches + basis @ RNG.normal(size=3)
        torques = tau @ (terms.gravity - terms.jacobian.T @ f)
        assert np.linalg.norm(torques) > np.linalg.norm(best.torques)
    assert np.linalg.norm(other.torques) > np.linalg.norm(best.torques)
    assert np.linalg.norm(other.wrenches) < np.linalg.norm(best.wrenches)


def test_torques_equal_eq_s23_when_the_mass_matrix_is_invertible():
    fourbar = build_fourbar(0.5, 0.2, rotational_inertia=1e-3)
    for xi in XI:
        q = configuration(fourbar, xi)
        terms = static_terms(fourbar, q)
        mass = pin.crba(fourbar.model, fourbar.data, q)
        bias = pin.rnea(fourbar.model, fourbar.data, q, np.zeros(7), np.zeros(7))  # h at v = 0
        for criterion in Criterion:
            f = solve_static(terms, criterion)
            jm = terms.jacobian @ np.linalg.inv(mass)
            rhs = jm @ (bias - terms.jacobian.T @ f.wrenches)
            s23 = np.linalg.pinv(jm @ terms.actuation) @ rhs
            np.testing.assert_allclose(s23, f.torques, atol=1e-9)


@pytest.mark.parametrize("criterion", list(Criterion))
@pytest.mark.parametrize(("leg", "rod", "ratio"), CASES)
def test_numeric_pipeline_matches_closed_forms(criterion, leg, rod, ratio):
    fourbar = build_fourbar(leg, rod, leg_mass=0.8, body_mass=0.8 * ratio)
    exact = cf.evaluate(criterion, leg, rod, XI, mass_ratio=ratio)
    samples = [evaluate(fourbar, xi, criterion) for xi in XI]
    fz = np.array([s.fz for s in samples]).T
    cops = np.array([s.cop for s in samples]).T
    np.testing.assert_allclose(fz, exact.fz, rtol=1e-10, atol=1e-12)
    loaded = np.abs(fz) > 0.05
    np.testing.assert_allclose(cops[loaded], exact.cop[loaded], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fz.sum(axis=0), 1.0, atol=1e-12)


@pytest.mark.parametrize("criterion", list(Criterion))
def test_finite_differences_match_analytic_eta(criterion):
    leg, rod = 0.5, 0.5  # no vertical force crosses zero on this linkage
    fourbar = build_fourbar(leg, rod)
    exact = cf.evaluate(criterion, leg, rod, XI)
    fd = np.array([sensitivity_fd(fourbar, xi, criterion) for xi in XI]).T
    np.testing.assert_allclose(fd, exact.eta, rtol=1e-6, atol=1e-8)


def test_closed_form_eta_is_the_derivative_of_the_cop():
    for criterion in Criterion:
        forms = cf.derive(criterion)
        pairs = ((forms.cop_left, forms.eta_left), (forms.cop_right, forms.eta_right))
        for cop_form, eta_form in pairs:
            assert cf.identical(sp.diff(cop_form, cf.XI), eta_form)


def test_min_joint_torque_cop_scales_with_length_but_min_norm_does_not():
    xi = 1.2
    cases = ((Criterion.MIN_JOINT_TORQUE, True), (Criterion.MIN_WRENCH_NORM, False))
    for criterion, scales in cases:
        small = evaluate(build_fourbar(0.5, 0.2), xi, criterion).cop
        large = evaluate(build_fourbar(1.0, 0.4), xi, criterion).cop
        assert np.allclose(large, 2.0 * small, rtol=1e-12) is scales


def test_cop_sign_convention_with_a_point_force():
    for point in (0.03, -0.05):
        wrench = point_force_wrench(point, (2.0, 10.0))
        np.testing.assert_allclose(wrench, [2.0, 10.0, 10.0 * point], atol=1e-15)
        assert cop(np.concatenate([wrench, wrench]))[0] == pytest.approx(point)


def test_comparison_machinery_detects_matches_and_differences():
    derived = cf.derive(Criterion.MIN_JOINT_TORQUE)
    own = cf.PrintedForm(
        "T.1",
        "derived CoP",
        Criterion.MIN_JOINT_TORQUE,
        "cop",
        (derived.cop_left.subs(cf.ASSUMPTION_2),),
        (derived.cop_right.subs(cf.ASSUMPTION_2),),
    )
    assert cf.compare_form(own).matches
    off = own._replace(left=(own.left[0] * sp.Rational(101, 100),))
    verdict = cf.compare_form(off)
    assert not verdict.matches and "CoP,L" in verdict.differs and "CoP,R" not in verdict.differs
    # A form of the derivation with m_b = 3 m_l and the feet swapped is diagnosed as such.
    swapped = own._replace(
        left=(derived.cop_right.subs({cf.MASS_RATIO: 3}),),
        right=(derived.cop_left.subs({cf.MASS_RATIO: 3}),),
    )
    verdict = cf.compare_form(swapped)
    assert not verdict.matches
    assert "m_b = 3 m_l" in verdict.differs and "swapped" in verdict.differs
    # A dimensionally inhomogeneous expression is flagged.
    bad = own._replace(left=(own.left[0] + cf.D**2,))
    assert "Not dimensionally homogeneous" in cf.compare_form(bad).differs


def test_comparison_table_is_complete():
    table = cf.comparison_table()
    assert list(table.columns[:3]) == ["expression", "matches", "what differs"]
    labels = table["expression"].str.split(" - ").str[0].tolist()
    for label in ("S.5", "S.6", "S.9", "S.10", "S.21"):
        assert label in labels
    assert set(table["matches"]) <= {"yes", "no"}
    assert (table.loc[table["matches"] == "no", "what differs"] != "-").all()


@pytest.mark.parametrize(("leg", "rod"), [(0.0, 0.2), (-0.5, 0.2), (0.5, 0.0), (0.5, float("nan"))])
def test_invalid_lengths_are_rejected(leg, rod):
    with pytest.raises(ConfigError, match="must be a finite positive"):
        build_fourbar(leg, rod)


@pytest.mark.parametrize("xi", [0.0, np.pi, -0.1, 4.0, float("inf")])
def test_invalid_angles_are_rejected(xi):
    with pytest.raises(ConfigError, match=r"inside \(0, pi\)"):
        check_angle(xi)
    with pytest.raises(ConfigError):
        evaluate(build_fourbar(0.5, 0.2), xi, Criterion.MIN_WRENCH_NORM)


def test_invalid_grids_are_rejected():
    with pytest.raises(ConfigError):
        xi_grid((0.0, 1.0))
    with pytest.raises(ConfigError, match="increasing"):
        xi_grid((2.0, 1.0))
    with pytest.raises(ConfigError, match=">= 2"):
        xi_grid((0.6, 2.0), 1)


def test_run_sensitivity_rejects_bad_input_before_writing(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ConfigError):
        run_sensitivity(out, linkages=[(0.5, -0.2)])
    assert not out.exists()


def test_run_sensitivity_writes_csv_figures_and_report(tmp_path):
    out = tmp_path / "sensitivity"
    backend = pd.DataFrame({"backend": ["qp"], "eta_L": [0.1]})
    linkages = [(0.5, 0.2), (0.5, 0.5)]
    assert run_sensitivity(out, backend_table=backend, linkages=linkages, n_xi=7) == out
    table = pd.read_csv(out / "fourbar.csv")
    assert tuple(table.columns) == CSV_COLUMNS
    assert len(table) == 3 * 2 * 7
    assert set(table["criterion"]) == {c.value for c in Criterion}
    page = (out / "index.html").read_text(encoding="utf-8")
    assert page.count('src="data:image/svg+xml;base64,') == 3
    assert "what differs" in page and "S.21" in page and "Lemma 3" in page
    assert "CoP = M_x / f_z" in page and "qp" in page
    assert not re.search(r'(?:src|href)="(?!data:|#)', page)
    assert sorted(p.name for p in out.glob("*.svg")) == ["cop_left.svg", "eta.svg", "fz_right.svg"]
    assert not list(out.glob(".*tmp"))


def test_backend_placeholder_when_not_computed(tmp_path):
    run_sensitivity(tmp_path, backend_table=None, linkages=[(0.5, 0.2)], n_xi=3)
    page = (tmp_path / "index.html").read_text(encoding="utf-8")
    assert "Not computed in this run" in page


def test_module_entry_point_reports_unwritable_output(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(["--out", str(blocker / "out")]) == 2  # a bad --out, refused before any work
    assert "error: cannot make the output directory" in capsys.readouterr().err
