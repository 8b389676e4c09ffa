"""Metrics on synthetic logs whose answers are known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from wbc.metrics import (
    END_WINDOW,
    SWITCH_WINDOW,
    com_errors,
    contact_switch_times,
    continuity,
    max_commanded_friction_use,
    metrics_by_phase,
    run_metrics,
)

FEET = ("left", "right")
COMPONENTS = ("fx", "fy", "fz", "mx", "my", "mz")


def synthetic_log(n: int = 101, dt: float = 0.01) -> pd.DataFrame:
    t = np.arange(n) * dt
    log = {"time": t, "phase": ["a"] * (n // 2) + ["b"] * (n - n // 2)}
    log["active"] = ["left+right"] * 40 + ["left"] * 30 + ["left+right"] * (n - 70)
    for foot in FEET:
        for kind in ("cmd", "meas", "true"):
            for c in COMPONENTS:
                log[f"{foot}_{kind}_{c}"] = np.zeros(n)
            log[f"{foot}_{kind}_fz"] = np.full(n, 150.0)
        log[f"{foot}_cop_margin"] = np.full(n, 0.03)
        log[f"{foot}_friction_use"] = np.full(n, 0.1)
        log[f"{foot}_meas_in_K"] = np.ones(n, dtype=bool)
    for c in ("lx", "ly", "lz", "ax", "ay", "az"):
        log[f"H_{c}"] = np.zeros(n)
        log[f"H_ref_{c}"] = np.zeros(n)
    for a in "xyz":
        log[f"com_{a}"] = np.zeros(n)
        log[f"com_ref_{a}"] = np.zeros(n)
    log["posture_error_norm"] = np.zeros(n)
    log["tau_j1"] = np.zeros(n)
    log["tau_j2"] = np.zeros(n)
    log["total_time"] = np.full(n, 1e-4)
    log["fallback"] = np.zeros(n, dtype=bool)
    log["k_violation"] = np.zeros(n)
    return pd.DataFrame(log)


def test_switch_times() -> None:
    log = synthetic_log()
    np.testing.assert_allclose(contact_switch_times(log), [0.40, 0.70])


def test_step_of_known_size_gives_that_jump_and_rate() -> None:
    log = synthetic_log()
    log.loc[40:, "left_cmd_fz"] += 30.0  # a 30 N step right at the first switch
    log.loc[10:, "left_cmd_fx"] += 4.0  # a 4 N step far from any switch
    out = continuity(log, "left", "cmd")
    assert out["left_cmd_max_switch_jump_N"] == pytest.approx(30.0)
    assert out["left_cmd_max_force_rate_N_per_s"] == pytest.approx(30.0 / 0.01)
    assert out["left_cmd_force_total_variation_N"] == pytest.approx(34.0)
    assert out["left_cmd_max_moment_rate_Nm_per_s"] == 0.0


def test_jump_outside_the_window_is_not_a_switch_jump() -> None:
    log = synthetic_log()
    step = 40 + round(SWITCH_WINDOW / 0.01) + 3
    log.loc[step:, "left_cmd_fz"] += 12.0
    out = continuity(log, "left", "cmd")
    assert out["left_cmd_max_switch_jump_N"] == 0.0
    assert out["left_cmd_force_total_variation_N"] == pytest.approx(12.0)


def test_inactive_foot_counts_as_zero_command() -> None:
    log = synthetic_log()
    log.loc[40:69, [f"right_cmd_{c}" for c in COMPONENTS]] = np.nan
    out = continuity(log, "right", "cmd")
    assert out["right_cmd_max_switch_jump_N"] == pytest.approx(150.0)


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
