"""The figures plot what the metrics measure, each run in its own style, ends marked."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from wbc.report.figures import commanded_friction_use, loaded_cop, posture_error, run_styles


def test_friction_use_curves_leave_out_fallbacks_and_inactive_feet() -> None:
    n = 5
    log = pd.DataFrame(
        {
            "time": np.arange(n) * 0.01,
            "active": ["left+right"] * n,
            "fallback": [False, False, True, False, False],
            "left_cmd_fx": [3.0, 6.0, 60.0, 0.0, 0.0],
            "left_cmd_fy": [4.0, 8.0, 0.0, 0.0, 0.0],
            "left_cmd_fz": [100.0] * n,
            "right_cmd_fx": [0.0, 0.0, 0.0, np.nan, 0.0],
            "right_cmd_fy": [10.0, 0.0, 0.0, np.nan, 0.0],
            "right_cmd_fz": [100.0, 100.0, 100.0, np.nan, 100.0],
        }
    )
    fig = commanded_friction_use({"run": log}, ("left", "right"), mu=0.1)
    left, right = fig.axes
    np.testing.assert_allclose(left.lines[0].get_ydata(), [0.5, 1.0, np.nan, 0.0, 0.0])
    np.testing.assert_allclose(right.lines[0].get_ydata(), [1.0, 0.0, np.nan, np.nan, 0.0])
    assert left.lines[1].get_ydata()[0] == 1.0  # the exact cone, dashed
    plt.close(fig)


def test_each_run_label_keeps_one_style_and_qp_socp_differ_in_dash() -> None:
    styles = run_styles(["qp", "socp", "jerk", "qp_4facets", "qp", "jerk_ke0"])
    assert list(styles) == ["qp", "socp", "jerk", "qp_4facets", "jerk_ke0"]
    assert len({s.color for s in styles.values()}) == len(styles)
    assert styles["qp"].linestyle != styles["socp"].linestyle  # both seen where they agree
    assert run_styles(["jerk", "qp"])["qp"].color == styles["qp"].color  # in every scenario


def test_cop_is_masked_at_low_force_and_ends_are_marked() -> None:
    n = 6
    log = pd.DataFrame(
        {
            "time": np.arange(n) * 0.01,
            "active": ["left"] * n,
            "left_meas_fz": [200.0, 200.0, 5.0, 200.0, 200.0, 200.0],
            "left_cop_x": [0.01, 0.02, 0.9, 0.03, 0.04, 0.05],
            "left_cop_y": [0.0] * n,
            "posture_error_norm": np.linspace(0.0, 1.0, n),
        }
    )
    x, _ = loaded_cop(log, "left")
    np.testing.assert_array_equal(np.isnan(x), [False, False, True, False, False, False])
    fig = posture_error({"jerk": log}, ended={"jerk"})
    ax = fig.axes[0]
    vertical = [line for line in ax.lines if np.allclose(line.get_xdata(), 0.05)]
    assert vertical, "the run's end is not marked"
    plt.close(fig)
