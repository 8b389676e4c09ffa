"""The commanded friction-use figure plots what the metric measures."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from wbc.report.figures import commanded_friction_use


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
