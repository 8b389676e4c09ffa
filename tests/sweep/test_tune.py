"""The fair tuning protocol: the same budget and design for every backend, the objective's
order, and held-out variants the tuning never ran."""

from __future__ import annotations

import io
import math
from pathlib import Path

import pandas as pd
import pytest

from wbc.sweep.report import pareto_figure
from wbc.sweep.run import run_sweep
from wbc.sweep.spec import TuneSpec, load_spec
from wbc.sweep.tune import DEFAULT, design, rank_evaluations

TUNE = {
    "budget": 2,
    "design": "sobol",
    "held_out": {"seeds": [7]},
    "parameters": {
        "qp": [
            {
                "key": "backends.0.momentum_gains.kp_com",
                "low": 20,
                "high": 80,
                "log": True,
                "scale": [1, 1, 0.2],
            }
        ],
        "jerk": [
            {"key": "backends.2.options.kp", "low": 10, "high": 60, "scale": [1, 1, 0.3, 1, 1, 1]}
        ],
    },
}


def test_every_backend_gets_the_same_design(write_spec) -> None:
    tune = load_spec(write_spec({"tune": TUNE})).tune
    qp, jerk = design(tune, "qp"), design(tune, "jerk")
    assert [e.gains_id for e in qp] == [e.gains_id for e in jerk] == [DEFAULT, "e000", "e001"]
    # one parameter each: the same unit points, mapped into each box (qp's on a log scale)
    for a, b in zip(qp[1:], jerk[1:], strict=True):
        (kp_qp,), (kp_jerk,) = a.values.values(), b.values.values()
        unit_qp = math.log(kp_qp / 20) / math.log(80 / 20)
        assert unit_qp == pytest.approx((kp_jerk - 10) / 50, abs=1e-4)
        assert a.overrides[0][1] == pytest.approx([kp_qp, kp_qp, 0.2 * kp_qp], rel=1e-5)


def test_the_objective_puts_survival_first() -> None:
    rows = pd.DataFrame(
        {
            "backend": ["qp"] * 6,
            "gains_id": ["e000"] * 3 + ["e001"] * 3,
            "gains": ["{}"] * 6,
            "status": ["ok"] * 6,
            "outcome": ["completed", "degraded", "fell", "completed", "completed", "completed"],
            "survived": [True, True, False, True, True, True],
            "momentum_linear_rms_kgm_per_s": [0.01, 0.01, 0.01, 0.5, 0.5, 0.5],
            "left_cmd_max_force_rate_N_per_s": [10.0] * 6,
        }
    )
    tune = TuneSpec(2, "sobol", 0, {}, (9,), 0.1, 1000.0)
    table = rank_evaluations(rows, tune).set_index("gains_id")
    assert table.loc["e001", "rank"] == 1  # 3 survived beat 2, however small the error
    assert table.loc["e000", ["survived", "degraded"]].tolist() == [2, 1]
    assert table.loc["e000", "score"] == pytest.approx(0.01 / 0.1 + 10.0 / 1000.0)


def test_the_pareto_figure_draws_a_tuning_without_a_survived_run() -> None:
    # every run refused (a worker running other code): the report must still be written
    rows = pd.DataFrame(
        {
            "backend": ["qp", "qp", "jerk", "jerk"],
            "gains_id": [DEFAULT, "e000"] * 2,
            "gains": ["{}"] * 4,
            "status": ["refused"] * 4,
            "outcome": [""] * 4,
            "survived": [False] * 4,
            "momentum_linear_rms_kgm_per_s": [math.nan] * 4,
        }
    )
    table = rank_evaluations(rows, TuneSpec(1, "sobol", 0, {}, (9,), 0.1, 1000.0))
    assert table["no_result"].tolist() == [1, 1, 1, 1]
    pareto_figure(table).savefig(io.BytesIO(), format="png")


def test_the_protocol_tunes_on_training_variants_and_tests_on_held_out_ones(
    write_spec, tmp_path: Path
) -> None:
    spec = write_spec({"tune": TUNE, "axes": [], "repeats": {"seeds": [1]}})
    out = run_sweep(spec, tmp_path / "out", workers=2, progress=False)
    rows = pd.read_parquet(out / "results")
    train, test = rows[rows["set"] == "train"], rows[rows["set"] == "test"]
    assert set(train["seed"]) == {1} and set(test["seed"]) == {7}
    assert not set(train["variant_id"]) & set(test["variant_id"])
    per_backend = train.groupby("backend")["gains_id"].nunique()
    assert per_backend.to_dict() == {"jerk": 3, "qp": 3}  # the budget and the defaults
    chosen = pd.read_csv(out / "tuning_train.csv")
    held = pd.read_csv(out / "tuning_test.csv")
    assert set(held["backend"]) == {"qp", "jerk"}
    for backend, group in held.groupby("backend"):
        best = chosen[(chosen["backend"] == backend) & chosen["in_budget"]].sort_values("rank")
        assert set(group["gains_id"]) == {DEFAULT, best["gains_id"].iloc[0]}
    html = (out / "index.html").read_text()
    assert "Tuning: held-out variants" in html and "Pareto front" in html
