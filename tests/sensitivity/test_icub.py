"""iCub CoP sensitivity per backend: the lean path, the criteria, symmetry, eta and the report.

Reference values are computed independently here (pinocchio kinematics, the centroidal balance
written out by hand, repeated ``Controller.step`` calls), never copied from the module.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest

from wbc.backends import Controller, make_backend
from wbc.exceptions import BackendNotFoundError, ConfigError
from wbc.robot import Robot, standing_configuration
from wbc.robot.model import GRAVITY, base_rotation
from wbc.sensitivity import icub as study
from wbc.sensitivity.report import run_sensitivity
from wbc.tasks import References

#: A symmetric grid reaching the CoP limits of the backends (|xi| = 0.14) and the centre.
GRID = np.array([-0.14, -0.07, 0.0, 0.07, 0.14])
ALL = ("qp", "socp", "jerk", "min_wrench_norm", "min_joint_torque")
FEET = ("left", "right")


@pytest.fixture(scope="module")
def table(icub: Robot) -> pd.DataFrame:
    """Every backend and reference criterion on :data:`GRID` (default options)."""
    return study.icub_backend_sensitivity(icub, xi=GRID)


@pytest.fixture(scope="module")
def cones(icub: Robot):
    return study.default_contacts(icub.config)


def rows(table: pd.DataFrame, backend: str) -> pd.DataFrame:
    return table[table["backend"] == backend].set_index("xi")


# ---------------------------------------------------------------------------- the path
@pytest.mark.parametrize("xi", [-0.15, 0.08, 0.15])
def test_lean_path_keeps_both_soles_flat_at_their_standing_poses(icub: Robot, xi: float):
    model = icub.model
    home = standing_configuration(model)
    point = study.lean_configuration(icub, xi)
    standing, leaning = model.foot_poses(home), model.foot_poses(point.q)
    for foot in FEET:
        assert np.allclose(leaning[foot].translation, standing[foot].translation, atol=1e-9)
        assert np.allclose(leaning[foot].rotation, standing[foot].rotation, atol=1e-9)
        assert leaning[foot].rotation[:, 2] @ np.array([0.0, 0.0, 1.0]) > 1.0 - 1e-6  # level
        assert abs(leaning[foot].translation[2]) < 1e-3  # on the ground (URDF rounding)
    s, s_home = model.joint_positions(point.q), model.joint_positions(home)
    names = model.joint_names
    assert s[names.index("l_hip_roll")] == pytest.approx(s_home[names.index("l_hip_roll")] + xi)
    upper = [k for k, j in enumerate(names) if not j.startswith(("l_", "r_")) or "shoulder" in j]
    upper += [k for k, j in enumerate(names) if j.endswith("elbow")]
    assert np.array_equal(s[upper], s_home[upper])
    # Base: same orientation, height and forward position; only y moves, against xi.
    assert np.allclose(base_rotation(point.q), base_rotation(home), atol=1e-12)
    assert point.q[0] == pytest.approx(home[0]) and point.q[2] == pytest.approx(home[2])
    assert np.sign(point.q[1] - home[1]) == -np.sign(xi)
    assert np.sign(point.com[1]) == -np.sign(xi)
    com = pin.centerOfMass(model.model, model.data, point.q)
    assert np.allclose(com, point.com)


def test_lean_path_is_a_minimal_coordinate_of_the_contact_constraints(icub: Robot):
    """d chi / d xi spans the motions allowed by the two rigid sole contacts (J v = 0)."""
    model, step = icub.model, 1e-5
    for xi in (-0.1, 0.0, 0.12):
        q_minus = study.lean_configuration(icub, xi - step).q
        q_plus = study.lean_configuration(icub, xi + step).q
        q = study.lean_configuration(icub, xi).q
        tangent = pin.difference(model.model, q_minus, q_plus) / (2 * step)
        state = model.snapshot(q, np.zeros(model.nv))
        jacobian = np.vstack([state.feet[f].jacobian for f in FEET])
        assert np.abs(jacobian @ tangent).max() < 1e-6
        assert tangent[model.v_index[model.joint_names.index("l_hip_roll")]] == pytest.approx(1.0)


def test_plain_hip_and_ankle_roll_recipe_does_not_keep_the_soles_in_place(icub: Robot):
    """Why the path solves the closed chain: the hip-roll axis is pitched by the hip pitch."""
    model = icub.model
    q = standing_configuration(model)
    before = model.foot_poses(q)
    for joint, sign in (("l_hip_roll", 1), ("r_hip_roll", -1), ("l_ankle_roll", -1)):
        q[model.q_index[model.joint_names.index(joint)]] += sign * 0.1
    q[model.q_index[model.joint_names.index("r_ankle_roll")]] += 0.1
    after = model.foot_poses(q)
    relative_before = before["left"].actInv(before["right"])
    relative_after = after["left"].actInv(after["right"])
    assert np.abs(relative_after.translation - relative_before.translation).max() > 1e-3
    assert abs(after["left"].rotation[2, 1]) > 1e-3  # the sole rolls


def test_invalid_xi_ranges_name_the_offending_xi(icub: Robot):
    with pytest.raises(ValueError, match=r"xi = 0\.34 rad: the CoM .* support polygon"):
        study.lean_configuration(icub, 0.34)
    with pytest.raises(ValueError, match=r"xi = 0\.36 rad: .*r_hip_roll"):
        study.lean_configuration(icub, 0.36)
    with pytest.raises(ValueError, match=r"xi = 0\.6 rad: no configuration keeps both soles"):
        study.lean_configuration(icub, 0.6)
    with pytest.raises(ConfigError, match=r"xi = 0\.34"):
        study.icub_backend_sensitivity(icub, ("qp",), xi=[0.0, 0.2, 0.34])
    with pytest.raises(ConfigError, match="finite"):
        study.lean_configuration(icub, float("nan"))


# ---------------------------------------------------------------------------- the table
def test_table_columns_criteria_and_grid(table: pd.DataFrame):
    assert tuple(table.columns) == study.COLUMNS
    assert tuple(table["backend"].unique()) == ALL
    for backend in ALL:
        assert np.allclose(rows(table, backend).index.to_numpy(), GRID)
    assert table["converged"].all()
    jerk = rows(table, "jerk")
    assert (jerk["iterations"] > 1).all() and (jerk["wrench_rate"] < study.JERK_RATE_TOL).all()
    assert rows(table, "qp")["wrench_rate"].isna().all()
    assert set(table["status"]) == {"solved"}


def test_every_backend_balances_the_weight(icub: Robot, table: pd.DataFrame):
    """The table's residual, and an independent balance of the qp wrenches at one xi."""
    assert (table["balance_residual"] < 1e-6).all()
    for backend in ("qp", "socp"):
        assert (rows(table, backend)["balance_residual"] < 1e-9).all()
    # Independent: sum of the sole wrenches moved to the CoM with pinocchio's SE3 actions.
    model = icub.model
    point = study.lean_configuration(icub, 0.07)
    state = model.snapshot(point.q, np.zeros(model.nv))
    controller = Controller(
        model, make_backend("qp", solver="daqp"), study.default_contacts(icub.config)
    )
    zero = {foot: np.zeros(6) for foot in FEET}
    out = controller.step(state, zero, References.hold(state.com, state.s), FEET, 0.01)
    poses = model.foot_poses(point.q)
    total = np.zeros(6)
    for foot in FEET:
        force = pin.Force(out.wrenches[foot][:3], out.wrenches[foot][3:])
        at_com = pin.SE3(np.eye(3), state.com).actInv(poses[foot]).act(force)
        total += np.concatenate([at_com.linear, at_com.angular])
    weight = model.mass * GRAVITY
    assert np.abs(total - np.array([0, 0, weight, 0, 0, 0])).max() < 1e-6 * weight
    row = rows(table, "qp").loc[0.07]
    assert row["fz_L"] == pytest.approx(out.wrenches["left"][2] / weight, abs=1e-9)
    cop_y = out.wrenches["right"][3] / out.wrenches["right"][2]
    cop_x = -out.wrenches["right"][4] / out.wrenches["right"][2]
    assert row["cop_R_y"] == pytest.approx(cop_y, abs=1e-9)
    assert row["cop_R_x"] == pytest.approx(cop_x, abs=1e-9)


def test_backend_cops_stay_inside_the_controller_rectangles(table: pd.DataFrame, cones):
    for backend in ("qp", "socp", "jerk"):
        chosen = rows(table, backend)
        for suffix, foot in (("L", "left"), ("R", "right")):
            (x_min, x_max), (y_min, y_max) = cones[foot].x, cones[foot].y
            assert chosen[f"cop_{suffix}_y"].between(y_min - 1e-9, y_max + 1e-9).all()
            assert chosen[f"cop_{suffix}_x"].between(x_min - 1e-9, x_max + 1e-9).all()
        assert (chosen["k_margin"] > -1e-6).all()
        # The lateral CoP limit is reached at |xi| = 0.14 by the unloading foot. The jerk's
        # damped torque minimisation (null_damping) approaches a boundary of K ever more slowly
        # (its rate there scales with sech^2 of the CoP parameter): its iteration stops within
        # 2e-5 m of the limit.
        tol = 5e-5 if backend == "jerk" else 1e-6
        assert chosen.loc[0.14, "cop_L_y"] == pytest.approx(cones["left"].y[0], abs=tol)
        assert chosen.loc[-0.14, "cop_R_y"] == pytest.approx(cones["right"].y[1], abs=tol)
    # Without cones, both references leave K there: the check above can fail.
    for backend in ("min_wrench_norm", "min_joint_torque"):
        assert rows(table, backend).loc[0.14, "k_margin"] < 0.0


def test_backends_equal_min_joint_torque_where_no_cone_binds(table: pd.DataFrame):
    reference = rows(table, "min_joint_torque")
    inside = reference.index[reference["k_margin"] > 1e-3]
    assert len(inside) == 3
    columns = ["fz_L", "fz_R", "cop_L_y", "cop_R_y", "cop_L_x", "cop_R_x"]
    for backend, tol in (("qp", 1e-7), ("socp", 1e-7), ("jerk", 1e-5)):
        diff = (rows(table, backend).loc[inside, columns] - reference.loc[inside, columns]).abs()
        assert diff.to_numpy().max() < tol, backend


def test_min_wrench_norm_and_min_joint_torque_differ(table: pd.DataFrame):
    norm, torque = rows(table, "min_wrench_norm"), rows(table, "min_joint_torque")
    # Both split the weight equally in the symmetric stance...
    assert norm.loc[0.0, "fz_L"] == pytest.approx(0.5, abs=1e-3)
    assert torque.loc[0.0, "fz_L"] == pytest.approx(0.5, abs=1e-3)
    # ...but the CoP moves differently: min norm uses the ankle moments (weighted by 1 m in the
    # norm they are cheap against forces), min torque shifts the weight between the feet.
    assert abs(norm.loc[0.0, "eta_L"] - torque.loc[0.0, "eta_L"]) > 0.05
    assert abs(norm.loc[0.07, "fz_L"] - 0.5) < 0.01
    assert torque.loc[0.07, "fz_L"] < 0.47
    assert (norm["tau_norm"] >= torque["tau_norm"] - 1e-9).all()  # min torque is minimal
    assert norm.loc[0.07, "tau_norm"] > torque.loc[0.07, "tau_norm"] + 0.1


def test_mirror_symmetry_of_the_lean(table: pd.DataFrame):
    """xi -> -xi mirrors the robot about its sagittal plane: left and right swap, y flips."""
    for backend in ALL:
        chosen = rows(table, backend)
        for xi in GRID:
            a, b = chosen.loc[xi], chosen.loc[-xi]
            assert a["fz_L"] == pytest.approx(b["fz_R"], abs=1e-3), backend
            assert a["cop_L_y"] == pytest.approx(-b["cop_R_y"], abs=2e-4), backend
            assert a["cop_L_x"] == pytest.approx(b["cop_R_x"], abs=2e-4), backend
            assert a["eta_L"] == pytest.approx(b["eta_R"], abs=2e-3), backend
            assert a["com_y"] == pytest.approx(-b["com_y"], abs=1e-5)


def test_eta_matches_a_finer_step_and_the_grid_differences(icub: Robot, table: pd.DataFrame):
    for backend, tol in (("qp", 2e-4), ("min_wrench_norm", 2e-4), ("jerk", 2e-3)):
        fine = study.local_sensitivity(icub, backend, 0.07, step=2.5e-4)
        row = rows(table, backend).loc[0.07]
        assert fine == pytest.approx((row["eta_L"], row["eta_R"]), abs=tol), backend
    # Second-order differences of CoPs sampled 5 mrad apart agree with the small-step eta.
    grid = np.array([0.06, 0.065, 0.07, 0.075, 0.08])
    sampled = study.icub_backend_sensitivity(icub, (), xi=grid, eta_step=None)
    stepped = study.icub_backend_sensitivity(icub, (), xi=grid)
    for backend in ("min_wrench_norm", "min_joint_torque"):
        a, b = rows(sampled, backend), rows(stepped, backend)
        assert np.allclose(a["eta_L"], b["eta_L"], atol=2e-3)
        assert np.allclose(a["eta_R"], b["eta_R"], atol=2e-3)
        assert np.allclose(a["cop_L_y"], b["cop_L_y"], atol=1e-12)


def test_summary_and_cone_activity(table: pd.DataFrame):
    summary = study.summary(table)
    assert tuple(summary.columns) == study.SUMMARY_COLUMNS
    assert tuple(summary["backend"]) == ALL
    for _, row in summary.iterrows():
        chosen = rows(table, row["backend"])
        assert row["max_abs_eta_L"] == pytest.approx(chosen["eta_L"].abs().max())
        assert row["mean_abs_eta"] <= max(row["max_abs_eta_L"], row["max_abs_eta_R"])
    activity = study.cone_activity(table).set_index("backend")
    assert activity.loc["qp", "xi_at_or_outside_K"] == "[-0.140, -0.140], [0.140, 0.140]"
    assert activity.loc["qp", "max_diff_cop_y"] < 1e-7
    assert activity.loc["min_wrench_norm", "max_diff_fz"] > 0.02
    with pytest.raises(ConfigError, match="missing columns"):
        study.summary(table.drop(columns="eta_L"))


# ---------------------------------------------------------------------------- the jerk
def test_jerk_iteration_is_repeated_controller_steps(icub: Robot):
    """The fast iteration on the Controller's request equals calling Controller.step."""
    model, cones, n = icub.model, study.default_contacts(icub.config), 40
    point = study.lean_configuration(icub, 0.1)
    fast = study.icub_backend_sensitivity(
        icub,
        ("jerk",),
        xi=[0.09, 0.1, 0.11],
        reference_criteria=(),
        jerk_max_iterations=n,
        eta_step=None,
    )
    state = model.snapshot(point.q, np.zeros(model.nv))
    reference = References.hold(state.com, state.s)
    pinv = np.linalg.pinv(np.hstack([state.feet[f].wrench_to_momentum for f in FEET]))
    wrenches = pinv @ np.array([0, 0, model.mass * GRAVITY, 0, 0, 0])
    controller = Controller(model, make_backend("jerk"), cones)
    for _ in range(n):
        measured = {"left": wrenches[:6], "right": wrenches[6:]}
        out = controller.step(state, measured, reference, FEET, 0.01)
        wrenches = np.concatenate([out.wrenches[f] for f in FEET])
    row = rows(fast, "jerk").loc[0.1]
    weight = model.mass * GRAVITY
    assert row["iterations"] == n and not row["converged"]
    assert "not converged after 40 iterations" in row["status"]
    assert row["fz_L"] == pytest.approx(wrenches[2] / weight, abs=1e-12)
    assert row["cop_L_y"] == pytest.approx(wrenches[3] / wrenches[2], abs=1e-12)
    assert row["cop_R_x"] == pytest.approx(-wrenches[10] / wrenches[8], abs=1e-12)


# ---------------------------------------------------------------------------- validation
def test_invalid_arguments(icub: Robot):
    run = study.icub_backend_sensitivity
    with pytest.raises(BackendNotFoundError, match="unknown backend 'lqr'"):
        run(icub, ("qp", "lqr"), xi=GRID)
    with pytest.raises(ConfigError, match="strictly increasing"):
        run(icub, ("qp",), xi=[0.1, 0.0, 0.2])
    with pytest.raises(ConfigError, match="at least 3"):
        run(icub, ("qp",), xi=[0.0, 0.1])
    with pytest.raises(ConfigError, match="twice"):
        run(icub, ("qp", "qp"), xi=GRID)
    with pytest.raises(ConfigError, match="unknown reference criteria"):
        run(icub, ("qp",), xi=GRID, reference_criteria=("min_tangential",))
    with pytest.raises(ConfigError, match="step"):
        run(icub, ("qp",), xi=GRID, eta_step=0.0)
    with pytest.raises(ConfigError, match="jerk_max_iterations"):
        run(icub, ("jerk",), xi=GRID, jerk_max_iterations=0)
    with pytest.raises(ConfigError, match="not run"):
        run(icub, ("qp",), xi=GRID, backend_options={"socp": {}})
    with pytest.raises(ConfigError, match="sequences"):
        run(icub, "qp", xi=GRID)
    with pytest.raises(ValueError, match="n_facets"):
        run(icub, ("qp",), xi=GRID, backend_options={"qp": {"n_facets": 2}})
    with pytest.raises(ConfigError, match=">= 3"):
        study.xi_grid((-0.1, 0.1), 2)


# ---------------------------------------------------------------------------- report
def test_run_sensitivity_includes_the_icub_table(tmp_path, table: pd.DataFrame):
    out = tmp_path / "sensitivity"
    run_sensitivity(out, backend_table=table, linkages=[(0.5, 0.2)], n_xi=3)
    written = pd.read_csv(out / "icub_backends.csv")
    assert tuple(written.columns) == study.COLUMNS and len(written) == len(table)
    summary = pd.read_csv(out / "icub_backends_summary.csv")
    assert tuple(summary["backend"]) == ALL
    assert (out / "icub_cop.svg").is_file()
    page = (out / "index.html").read_text(encoding="utf-8")
    assert "iCub: CoP sensitivity per backend" in page and "left hip roll" in page
    assert "Not computed in this run" not in page
    assert page.count('src="data:image/svg+xml;base64,') == 4


def test_run_sensitivity_computes_the_icub_table_by_default(tmp_path, monkeypatch, table):
    calls = []

    def fake(*args, **kwargs):
        calls.append((args, kwargs))
        return table

    monkeypatch.setattr(study, "icub_backend_sensitivity", fake)
    run_sensitivity(tmp_path, linkages=[(0.5, 0.2)], n_xi=3)
    assert calls == [((), {})]
    assert (tmp_path / "icub_backends.csv").is_file()
    with pytest.raises(ConfigError, match="backend_table"):
        run_sensitivity(tmp_path / "other", backend_table="later", linkages=[(0.5, 0.2)])
    assert not (tmp_path / "other").exists()


def test_write_compare_table(tmp_path, table: pd.DataFrame):
    path = study.write_compare_table(tmp_path, table)
    assert path == tmp_path / "sensitivity.csv"
    assert tuple(pd.read_csv(path).columns) == study.SUMMARY_COLUMNS
