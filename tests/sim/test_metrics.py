"""Metrics on synthetic logs whose answers are known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tests.comparisons import COMPONENTS, FEET, synthetic_log
from wbc.metrics import (
    CHANGE_WINDOW,
    END_WINDOW,
    EVENT_COLUMNS,
    EVENT_WINDOW,
    IDENTICAL,
    LOADED_FZ,
    com_errors,
    commanded_difference,
    common_window_end,
    common_window_errors,
    contact_events,
    contact_switch_times,
    continuity,
    event_metrics,
    fallback_dominated,
    max_commanded_friction_use,
    metrics_by_phase,
    peak_rate,
    run_metrics,
    window_change,
)


def test_switch_times() -> None:
    log = synthetic_log()
    np.testing.assert_allclose(contact_switch_times(log), [0.40, 0.70])


def test_step_of_known_size_gives_that_change_and_rate() -> None:
    log = synthetic_log()
    log.loc[40:, "left_cmd_fz"] += 30.0  # a 30 N step right at the first switch
    log.loc[10:, "left_cmd_fx"] += 4.0  # a 4 N step far from any switch
    out = continuity(log, "left", "cmd")
    assert out["left_cmd_max_force_rate_N_per_s"] == pytest.approx(30.0 / 0.01)
    assert out["left_cmd_force_total_variation_N"] == pytest.approx(34.0)
    assert out["left_cmd_max_moment_rate_Nm_per_s"] == 0.0
    row = run_metrics(log, FEET, "s", "b", "qp", "completed", None)
    assert row["left_cmd_max_event_change_N"] == pytest.approx(30.0)


def test_a_change_outside_the_event_window_is_not_an_event_change() -> None:
    log = synthetic_log()
    # on at 0.53 s, off at 0.57 s: after the lift-off's window, before the touch-down's
    assert 0.40 + EVENT_WINDOW + CHANGE_WINDOW < 0.53 and 0.57 < 0.70 - EVENT_WINDOW - CHANGE_WINDOW
    log.loc[53:56, "left_cmd_fz"] += 12.0
    row = run_metrics(log, FEET, "s", "b", "qp", "completed", None)
    assert row["left_cmd_max_event_change_N"] == 0.0
    assert row["left_cmd_force_total_variation_N"] == pytest.approx(24.0)


def test_inactive_foot_counts_as_zero_command() -> None:
    log = synthetic_log()
    log.loc[40:69, [f"right_cmd_{c}" for c in COMPONENTS]] = np.nan
    row = run_metrics(log, FEET, "s", "b", "qp", "completed", None)
    assert row["right_cmd_max_event_change_N"] == pytest.approx(150.0)


def test_no_event_is_nan_not_zero() -> None:
    log = synthetic_log()
    log["active"] = "left+right"
    row = run_metrics(log, FEET, "s", "b", "qp", "completed", None)
    assert np.isnan(row["left_cmd_max_event_change_N"])
    assert event_metrics(log, FEET, "s", "b", "qp", 300.0).empty


def test_events_are_lift_offs_and_touch_downs() -> None:
    events = contact_events(synthetic_log())
    assert [(e.time, e.foot, e.kind) for e in events] == [
        (pytest.approx(0.40), "right", "lift-off"),
        (pytest.approx(0.70), "right", "touch-down"),
    ]


def _signal_log(rate: float, profile) -> pd.DataFrame:
    """1 s at ``rate`` Hz, lift-off of the right foot at 0.5 s, the left foot's commanded f_z
    given by ``profile(t)``, the right foot's released to zero."""
    t = np.arange(0.0, 1.0, 1.0 / rate)
    log = synthetic_log(len(t), 1.0 / rate)
    log["time"] = t
    log["active"] = np.where(t < 0.5, "left+right", "left")
    log["left_cmd_fz"] = profile(t)
    log.loc[t >= 0.5, [f"right_cmd_{c}" for c in COMPONENTS]] = np.nan
    return log


@pytest.mark.parametrize("rate", [50.0, 100.0, 200.0, 1000.0])
def test_window_change_and_ramp_rate_do_not_depend_on_the_control_rate(rate: float) -> None:
    """A 40 N step reads 40 N over 20 ms at every rate; a 500 N/s ramp reads 500 N/s and
    500 x 20 ms = 10 N; the step's one-period rate is what changes with the rate."""
    step = _signal_log(rate, lambda t: np.where(t < 0.5, 150.0, 190.0))
    t = step["time"].to_numpy()
    f = step["left_cmd_fz"].to_numpy()
    assert window_change(t, f, 0.4, 0.6) == pytest.approx(40.0)
    assert peak_rate(t, f, 0.4, 0.6) == pytest.approx(40.0 * rate)
    ramp = _signal_log(rate, lambda t: 150.0 + 500.0 * np.clip(t - 0.4, 0.0, 0.2))
    t, f = ramp["time"].to_numpy(), ramp["left_cmd_fz"].to_numpy()
    assert peak_rate(t, f, 0.45, 0.55) == pytest.approx(500.0)
    assert window_change(t, f, 0.45, 0.55) == pytest.approx(500.0 * CHANGE_WINDOW)
    table = event_metrics(step, FEET, "s", "qp", "qp", weight=300.0)
    assert list(table.columns) == list(EVENT_COLUMNS)
    rows = table.set_index("foot")
    assert rows.loc["left", "cmd_change_20ms_N"] == pytest.approx(40.0)
    assert rows.loc["left", "role"] == "stance" and rows.loc["right", "role"] == "switching"
    assert rows.loc["right", "cmd_change_20ms_N"] == pytest.approx(150.0)  # released at once
    # total commanded f_z: 300 N before, 190 N after: -110 N, -110 / 300 of the weight
    assert rows.loc["left", "total_cmd_fz_change_20ms_N"] == pytest.approx(-110.0)
    assert rows.loc["left", "total_cmd_fz_change_20ms_per_weight"] == pytest.approx(-110 / 300)


def test_a_control_period_longer_than_the_window_takes_one_period() -> None:
    log = _signal_log(25.0, lambda t: np.where(t < 0.5, 150.0, 190.0))
    t, f = log["time"].to_numpy(), log["left_cmd_fz"].to_numpy()
    assert window_change(t, f, 0.4, 0.6) == pytest.approx(40.0)


def test_common_window_ends_with_the_first_run_to_stop() -> None:
    full, fell = synthetic_log(n=100), synthetic_log(n=40)
    full.loc[60:, "H_lx"] = 10.0  # after the other run fell: outside the common window
    fell["H_lx"] = 1.0
    logs = {"qp": full, "jerk": fell}
    assert common_window_end(logs) == pytest.approx(0.39)
    errors = common_window_errors(logs)
    assert errors["qp"]["momentum_linear_rms_kgm_per_s"] == 0.0
    assert errors["jerk"]["momentum_linear_rms_kgm_per_s"] == pytest.approx(1.0)
    assert (
        run_metrics(full, FEET, "s", "qp", "qp", "completed", None)["momentum_linear_rms_kgm_per_s"]
        > 0.0
    )


def test_identical_commands_are_told_from_a_bound_cone() -> None:
    qp = synthetic_log()
    socp = qp.copy()
    socp["left_cmd_fx"] += 1e-5  # solver tolerance
    assert commanded_difference(qp, socp, FEET) <= IDENTICAL
    socp.loc[30:35, "left_cmd_fx"] += 2.0  # the exact cone lets the tangential force go further
    assert commanded_difference(qp, socp, FEET) == pytest.approx(2.0 / 150.0, rel=1e-4)
    assert commanded_difference(qp, socp, FEET) > IDENTICAL
    assert commanded_difference(qp, socp.iloc[:30], FEET) <= IDENTICAL  # common steps only


def test_fallback_dominated() -> None:
    assert fallback_dominated(600, 1000) and not fallback_dominated(6, 1000)
    assert not fallback_dominated(0, 0)


def test_momentum_error_rms_and_max() -> None:
    log = synthetic_log(n=100)
    log["H_lx"] = 3.0
    log["H_ly"] = 4.0
    log.loc[:49, "H_az"] = 1.0
    row = run_metrics(log, FEET, "s", "b", "qp", "completed", None)
    assert row["momentum_linear_rms_kgm_per_s"] == pytest.approx(5.0)
    assert row["momentum_linear_max_kgm_per_s"] == pytest.approx(5.0)
    assert row["momentum_angular_rms_kgm2_per_s"] == pytest.approx(np.sqrt(0.5))
    assert row["momentum_angular_max_kgm2_per_s"] == pytest.approx(1.0)


def test_com_error_and_end_offset() -> None:
    log = synthetic_log(n=301)  # 3 s
    t = log["time"].to_numpy()
    log["com_x"] = np.where(t < 1.0, -0.02 * t, -0.02)  # settles 2 cm behind
    log["com_ref_z"] = 0.5
    log["com_z"] = 0.5 + np.where(t < 1.5, 0.0, 0.004)  # 4 mm up, from 1.5 s on
    out = com_errors(log)
    tail = t >= t[-1] - END_WINDOW + 1e-12
    assert tail.sum() == round(END_WINDOW / 0.01)
    assert out["com_offset_end_x_m"] == pytest.approx(-0.02)
    assert out["com_offset_end_y_m"] == 0.0
    assert out["com_offset_end_z_m"] == pytest.approx(0.004)
    norm = np.hypot(log["com_x"], log["com_z"] - 0.5)
    assert out["com_error_max_m"] == pytest.approx(np.hypot(0.02, 0.004))
    assert out["com_error_rms_m"] == pytest.approx(np.sqrt(np.mean(norm**2)))
    short = com_errors(log.iloc[:50])  # 0.49 s: no end window
    assert np.isnan(short["com_offset_end_x_m"]) and short["com_error_max_m"] > 0
    row = run_metrics(log, FEET, "s", "b", "b", "completed", None)
    assert row["com_offset_end_x_m"] == pytest.approx(-0.02)


def test_commanded_friction_use() -> None:
    log = synthetic_log()  # f_z = 150 N on both feet
    log.loc[10, "left_cmd_fx"] = 9.0
    log.loc[10, "left_cmd_fy"] = 12.0  # |f_t| = 15 N: 15 / (0.2 * 150) = 0.5
    log.loc[20, "right_cmd_fy"] = -24.0  # 0.8
    log.loc[30:35, [f"right_cmd_{c}" for c in COMPONENTS]] = np.nan  # not active
    log.loc[40, "left_cmd_fx"] = 60.0  # a fallback's wrench, outside K: counted apart
    log.loc[40, "fallback"] = True
    assert max_commanded_friction_use(log, FEET, 0.2) == pytest.approx(0.8)
    row = run_metrics(log, FEET, "s", "b", "b", "completed", None, mu=0.2)
    assert row["max_cmd_friction_use"] == pytest.approx(0.8)
    assert np.isnan(
        run_metrics(log, FEET, "s", "b", "b", "completed", None)["max_cmd_friction_use"]
    )


def test_counts_and_extremes() -> None:
    log = synthetic_log()
    log.loc[5, "left_meas_in_K"] = False
    log.loc[[7, 8], "fallback"] = True
    log.loc[50, "left_cop_margin"] = -0.004
    log.loc[50, "right_cop_margin"] = -0.5  # right foot is not in contact at row 50: ignored
    log.loc[20, "right_friction_use"] = 0.9
    log.loc[21, "right_friction_use"] = 3.0  # a foot carrying almost nothing: not counted
    log.loc[21, "right_meas_fz"] = LOADED_FZ / 2
    log["tau_j1"] = np.linspace(0.0, 1.0, len(log))
    log["total_time"] = np.linspace(1e-4, 2e-4, len(log))
    row = run_metrics(log, FEET, "s", "b", "qp", "fell", 0.9)
    assert row["steps_meas_outside_K"] == 1
    assert row["fallbacks"] == 2
    assert row["min_cop_margin_m"] == pytest.approx(-0.004)
    assert row["max_friction_use"] == pytest.approx(0.9)
    assert row["max_torque_rate_Nm_per_s"] == pytest.approx(1.0 / (len(log) - 1) / 0.01)
    assert row["step_time_max_us"] == pytest.approx(200.0)
    assert row["fell"] and row["fall_time_s"] == 0.9
    assert row["switches"] == 2


def test_metrics_by_phase() -> None:
    log = synthetic_log()
    log.loc[log["phase"] == "b", "H_lz"] = 2.0
    table = metrics_by_phase(log, "s", "b")
    assert list(table["phase"]) == ["a", "b"]
    assert table.loc[0, "momentum_linear_rms_kgm_per_s"] == 0.0
    assert table.loc[1, "momentum_linear_rms_kgm_per_s"] == pytest.approx(2.0)
