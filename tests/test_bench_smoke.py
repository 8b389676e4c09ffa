"""Smoke test of the benchmark: the per-step measurement runs and bench.csv has its schema.

Tiny repetition counts, one backend, no peer, no timing assertion (timings are the
benchmark's business, not the test suite's).
"""

from __future__ import annotations

import csv
from pathlib import Path

from wbc.bench.files import write_csv
from wbc.bench.steps import COLUMNS, BackendSpec, StepSettings, measure_steps

REQUIRED = {
    "backend",
    "solver",
    "support",
    "model",
    "median_us",
    "p99_us",
    "max_us",
    "dynamics_median_us",
    "build_median_us",
    "solve_median_us",
    "torque_median_us",
    "peer_median_us",
    "ratio_to_peer",
}


def test_per_step_benchmark_writes_the_csv_schema(tmp_path: Path) -> None:
    settings = StepSettings(warmup=2, repetitions=6, block=3, n_states=4)
    spec = BackendSpec("qp", "daqp", {"solver": "daqp"})
    notes: list[str] = []
    rows = measure_steps(["iCubGazeboV2_5"], [spec], settings, peer=None, notes=notes)
    assert notes == []
    path = tmp_path / "bench.csv"
    write_csv(path, rows, COLUMNS)
    with path.open() as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames is not None
        assert REQUIRED <= set(reader.fieldnames)
        read = list(reader)
    assert sorted(r["support"] for r in read) == ["one_foot", "two_feet"]
    for row in read:
        assert (row["model"], row["backend"], row["solver"]) == ("iCubGazeboV2_5", "qp", "daqp")
        assert int(row["samples"]) == 6
        for column in ("median_us", "p99_us", "max_us", "dynamics_median_us", "solve_median_us"):
            assert float(row[column]) > 0.0
        assert row["peer_median_us"] == "" and row["ratio_to_peer"] == ""  # no peer: empty


def test_instruction_workload_runs_every_backend() -> None:
    from wbc.bench.instructions import main

    for backend in ("qp", "socp", "jerk"):
        assert main(["--backend", backend, "--support", "one_foot", "--steps", "1"]) == 0
