"""Statistics against independent formulas: scipy's Wilson interval and paired t-test; what
counts as a survival."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as scipy_stats

from wbc.sim.outcome import FAILED, OUTCOMES
from wbc.sweep.results import SURVIVED_OUTCOMES, survived
from wbc.sweep.stats import paired_differences, pareto_front, survival_table, wilson_interval


@pytest.mark.parametrize(("k", "n"), [(0, 10), (3, 10), (10, 10), (57, 120), (1, 1)])
def test_wilson_interval_matches_scipy(k: int, n: int) -> None:
    expected = scipy_stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    low, high = wilson_interval(k, n)
    assert low == pytest.approx(expected.low, abs=1e-12)
    assert high == pytest.approx(expected.high, abs=1e-12)


def test_wilson_interval_of_no_success_has_the_closed_form_bound() -> None:
    z = 1.959963984540054
    assert wilson_interval(0, 20) == pytest.approx((0.0, z**2 / (20 + z**2)))
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_a_run_survives_when_it_did_not_fail_degraded_included() -> None:
    assert survived("completed") and survived("degraded")
    assert not any(survived(label) for label in ("fell", "collapsed", "diverged", "error", ""))
    assert set(SURVIVED_OUTCOMES) | FAILED == set(OUTCOMES)  # every label is one or the other


def test_survival_table_counts_degraded_runs_and_runs_without_a_result_apart() -> None:
    outcomes = ["completed", "fell", "degraded", "", "degraded", "collapsed", "", "diverged"]
    rows = pd.DataFrame(
        {
            "backend": ["a"] * 5 + ["b"] * 3,
            "status": ["ok", "ok", "ok", "timeout", "ok", "ok", "exception", "ok"],
            "outcome": outcomes,
            "survived": [survived(o) for o in outcomes],
        }
    )
    table = survival_table(rows, ["backend"]).set_index("backend")
    columns = ["runs", "survived", "degraded", "no_result"]
    assert table.loc["a", columns].tolist() == [4, 3, 2, 1]
    assert table.loc["b", columns].tolist() == [2, 0, 0, 1]
    assert (table.loc["a", "ci_low"], table.loc["a", "ci_high"]) == wilson_interval(3, 4)
    assert table.loc["a", "degraded_rate"] == 0.5
    expected = scipy_stats.binomtest(2, 4).proportion_ci(confidence_level=0.95, method="wilson")
    assert table.loc["a", "degraded_ci_low"] == pytest.approx(expected.low, abs=1e-12)
    assert table.loc["a", "degraded_ci_high"] == pytest.approx(expected.high, abs=1e-12)


def test_survival_table_counts_a_run_repeated_in_the_plan_once_per_group() -> None:
    # an axis over the jerk's gains repeats each qp run once per value of that axis
    rows = pd.DataFrame(
        {
            "run_id": ["q1", "q1", "q2", "q2", "j1", "j2", "j3", "j4"],
            "backend": ["qp"] * 4 + ["jerk"] * 4,
            "axis.kp": [15.0, 30.0, 15.0, 30.0, 15.0, 30.0, 15.0, 30.0],
            "status": ["ok"] * 8,
            "outcome": ["completed"] * 2 + ["fell"] * 2 + ["completed"] * 4,
            "survived": [True] * 2 + [False] * 2 + [True] * 4,
        }
    )
    table = survival_table(rows, ["backend"]).set_index("backend")
    assert table.loc["qp", ["runs", "survived"]].tolist() == [2, 1]
    assert (table.loc["qp", "ci_low"], table.loc["qp", "ci_high"]) == wilson_interval(1, 2)
    assert table.loc["jerk", ["runs", "survived"]].tolist() == [4, 4]
    per_value = survival_table(rows, ["backend", "axis.kp"])
    assert per_value.loc[per_value["backend"] == "qp", "runs"].tolist() == [2, 2]


def _paired_rows(seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for variant in range(40):
        base = rng.normal(1.0, 0.3)
        for backend, shift in (("qp", 0.0), ("jerk", 0.4)):
            rows.append(
                {
                    "variant_id": f"v{variant}",
                    "backend": backend,
                    "status": "timeout" if (backend == "jerk" and variant == 7) else "ok",
                    "survived": bool(rng.random() < (0.9 if backend == "qp" else 0.6)),
                    "error_rms": base + shift + rng.normal(0.0, 0.1),
                }
            )
    return pd.DataFrame(rows)


def test_paired_differences_match_a_paired_t_test() -> None:
    rows = _paired_rows()
    table = paired_differences(rows, ["survived", "error_rms"]).set_index("metric")
    ok = rows[rows["status"] == "ok"].pivot(index="variant_id", columns="backend")
    both = ok.dropna(subset=[("status", "jerk"), ("status", "qp")])
    survived = both["survived"].astype(bool)
    # the backends are in name order: a = jerk, b = qp
    for metric, mask in (
        ("survived", np.ones(len(both), bool)),
        ("error_rms", (survived["jerk"] & survived["qp"]).to_numpy()),
    ):
        a = both[metric]["jerk"].to_numpy(float)[mask]
        b = both[metric]["qp"].to_numpy(float)[mask]
        ci = scipy_stats.ttest_rel(a, b).confidence_interval(0.95)
        row = table.loc[metric]
        assert (row["backend_a"], row["backend_b"], row["pairs"]) == ("jerk", "qp", len(a))
        assert row["difference"] == pytest.approx(np.mean(a - b), abs=1e-12)
        assert row["ci_low"] == pytest.approx(ci.low, abs=1e-12)
        assert row["ci_high"] == pytest.approx(ci.high, abs=1e-12)
    assert table.loc["survived", "a_only"] == int((survived["jerk"] & ~survived["qp"]).sum())
    assert table.loc["survived", "b_only"] == int((survived["qp"] & ~survived["jerk"]).sum())
    assert table.loc["survived", "pairs"] == 39  # the timed-out pair is left out


def test_pareto_front_is_the_set_no_point_dominates() -> None:
    points = np.random.default_rng(3).random((60, 2))
    front = pareto_front(points)
    for i, j in itertools.product(range(len(points)), repeat=2):
        if front[i]:
            assert not (np.all(points[j] <= points[i]) and np.any(points[j] < points[i]))
    for i in np.flatnonzero(~front):
        assert any(
            np.all(points[j] <= points[i]) and np.any(points[j] < points[i])
            for j in range(len(points))
        )
