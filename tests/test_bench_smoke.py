"""Smoke test of the benchmark: the per-step measurement runs and bench.csv has its schema.

Tiny repetition counts, one backend, no peer, no timing assertion (timings are the
benchmark's business, not the test suite's).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from benchmarks.files import write_csv
from benchmarks.report import evaluate_targets
from benchmarks.steps import COLUMNS, BackendSpec, StepSettings, measure_steps, profile_cell

REQUIRED = {
    "backend",
    "solver",
    "support",
    "model",
    "first_step_median_us",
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
    # statuses and fallbacks count every timed step, the cold first ones of the blocks too
    assert [sum(r["statuses"].values()) for r in rows] == [6, 6]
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
        # 2 rounds of blocks of 3 steps, the first of each block kept apart
        assert int(row["samples"]) == 4
        for column in (
            "first_step_median_us",
            "median_us",
            "p99_us",
            "max_us",
            "dynamics_median_us",
            "solve_median_us",
        ):
            assert float(row[column]) > 0.0
        assert row["peer_median_us"] == "" and row["ratio_to_peer"] == ""  # no peer: empty


def test_profile_of_one_cell_names_the_step() -> None:
    text = profile_cell("iCubGazeboV2_5", BackendSpec("jerk", "-"), "one_foot", steps=3, top=5)
    assert "jerk one_foot: 3 steps" in text and "snapshot" in text


def test_block_warmup_must_leave_timed_steps() -> None:
    with pytest.raises(ValueError, match="block_warmup"):
        StepSettings(block=3, block_warmup=3)
    with pytest.raises(ValueError, match="block_warmup"):
        StepSettings(block_warmup=-1)


def _cell(backend: str, solver: str, support: str, p99: float) -> dict:
    return {
        "model": "iCubGazeboV2_5",
        "backend": backend,
        "solver": solver,
        "support": support,
        "p99_us": p99,
        "first_step_median_us": 3 * p99,
        "ratio_to_peer": math.nan,
    }


def _loop(label: str, backend: str, solver: str, rate: float, p99: float) -> dict:
    return {
        "label": label,
        "backend": backend,
        "solver": solver,
        "rate_hz": rate,
        "step_p99_us": p99,
        "outcome": "completed",
        "realtime_factor": 10.0,
        "realtime_factor_min": 9.0,
        "realtime_factor_max": 11.0,
    }


def _p99_status(bench_p99: float, loop_p99: float | None) -> str:
    defaults = [("qp", "daqp"), ("socp", "clarabel"), ("jerk", "-")]
    rows = [
        _cell(b, s, support, 500.0) for b, s in defaults for support in ("two_feet", "one_foot")
    ]
    rows[0]["p99_us"] = bench_p99
    rows.append(_cell("qp", "osqp", "two_feet", 5000.0))  # not a default: listed, not judged
    loops = []
    if loop_p99 is not None:
        loops = [_loop(b, b, s, rate, 600.0) for b, s in defaults for rate in (100.0, 1000.0)]
        loops[-1]["step_p99_us"] = loop_p99  # jerk at 1 kHz
        loops[-2]["step_p99_us"] = 5000.0  # jerk at 100 Hz: not judged
    (target,) = [t for t in evaluate_targets(rows, loops) if "p99" in t.name]
    return target.status


def test_p99_target_needs_the_bench_and_the_closed_loop_at_1_khz() -> None:
    assert _p99_status(900.0, 900.0) == "met"
    assert _p99_status(1100.0, 900.0) == "not met"
    assert _p99_status(900.0, 1100.0) == "not met"
    assert _p99_status(900.0, None) == "not measured"
    assert _p99_status(1100.0, None) == "not met"


def test_instruction_workload_runs_every_backend() -> None:
    from benchmarks.instructions import main

    for backend in ("qp", "socp", "jerk"):
        assert main(["--backend", backend, "--support", "one_foot", "--steps", "1"]) == 0


def test_floor_applies_the_measured_wrenches_through_the_shared_path() -> None:
    """The floor's step is the shared path: its f* is the (in-K) measurement, its torques
    those of the eq. 23 map at that f*."""
    from benchmarks.cases import make_case
    from benchmarks.floor import SharedPathFloor
    from benchmarks.steps import foot_cones
    from wbc.backends import Controller
    from wbc.contacts import contact_set
    from wbc.robot import load_robot
    from wbc.torques import contact_dynamics

    robot = load_robot("iCubGazeboV2_5")
    cones = foot_cones(robot)
    for support in ("two_feet", "one_foot"):
        case = make_case(robot.model, support, cones, n_states=2)
        controller = Controller(robot.model, SharedPathFloor(), cones)
        state = robot.model.snapshot(case.qs[1], case.vs[1])
        output = controller.step(state, case.measured, case.reference, case.active, 0.01)
        for foot in case.active:
            np.testing.assert_array_equal(output.wrenches[foot], case.measured[foot])
        assert output.diagnostics.k_violation == 0.0
        contacts = contact_set(state, cones, case.active)
        realised = contact_dynamics(state, contacts, robot.model.v_index, output.tau)
        measured = np.concatenate([case.measured[f] for f in case.active])
        np.testing.assert_allclose(realised.wrenches, measured, rtol=1e-8, atol=1e-6)


def test_bench_cells_feed_each_f_star_back_as_the_next_measurement() -> None:
    """A cell's measured wrenches are its previous f* (the static split at the first step):
    the jerk cell then stays out of saturation, as in a closed loop."""
    from benchmarks.cases import make_case
    from benchmarks.steps import _Cell, foot_cones
    from wbc.backends import Controller, make_backend
    from wbc.robot import load_robot

    robot = load_robot("iCubGazeboV2_5")
    cones = foot_cones(robot)
    case = make_case(robot.model, "two_feet", cones, n_states=4)
    backend = make_backend("jerk")
    cell = _Cell(BackendSpec("jerk", "-"), case, Controller(robot.model, backend, cones))
    for foot in case.active:
        np.testing.assert_array_equal(cell.measured[foot], case.measured[foot])
    cell.run(robot, 300, 0.01, keep=True)
    last = backend.last
    assert last is not None
    for k, foot in enumerate(last.feet):
        np.testing.assert_array_equal(cell.measured[foot], backend._wrench[6 * k : 6 * k + 6])
    for foot in case.measured:  # the case's own measurement is never overwritten
        assert case.measured[foot] is not cell.measured[foot]
    assert cell.samples.statuses == {"solved": 300}
    assert backend.saturation_events == 0


def test_the_throughput_table_shows_the_same_backend_per_step() -> None:
    from benchmarks.report import _throughput_table

    cells = [
        {
            "model": "m",
            "backend": "qp",
            "solver": "daqp",
            "support": "two_feet",
            "median_us": 41.94,
        },
        {"model": "m", "backend": "qp", "solver": "daqp", "support": "one_foot", "median_us": 37.1},
        {
            "model": "big",
            "backend": "qp",
            "solver": "daqp",
            "support": "two_feet",
            "median_us": 99.0,
        },
        {"model": "m", "backend": "jerk", "solver": "-", "support": "two_feet", "median_us": 33.9},
    ]
    run = {
        "label": "qp",
        "backend": "qp",
        "solver": "daqp",
        "rate_hz": 100.0,
        "outcome": "completed",
        "simulated_s": 6.0,
        "wall_s": 0.45,
        "realtime_factor": 13.3,
        "realtime_factor_min": 13.0,
        "realtime_factor_max": 15.0,
        "repeats": 3,
        "control_steps": 600,
        "fallbacks": 0,
        "step_share": 0.17,
        "step_median_us": 108.4,
        "step_p99_us": 184.9,
        "phases": "two_feet",
    }
    jerk = {**run, "label": "jerk", "backend": "jerk", "solver": "-"}
    socp = {**run, "label": "socp", "backend": "socp", "solver": "clarabel"}
    table = _throughput_table([run, jerk, socp], cells).splitlines()
    assert "per-step cells' medians, two / one foot (us)" in table[0]
    assert "| 108.4 | 41.9 / 37.1 | 184.9 |" in table[2]  # the first model's, not "big"'s
    assert "| 108.4 | 33.9 / - | 184.9 |" in table[3]
    assert "| 108.4 | - | 184.9 |" in table[4]


def test_the_ratio_is_the_median_over_pairs_of_adjacent_blocks() -> None:
    """Two pairs of blocks of 3 timed steps: the machine was twice as slow during the second
    peer block; the ratio is the median of the pairs' ratios (0.5 and 0.75), not the ratio of
    the whole run's medians (2 / 3)."""
    from benchmarks.steps import _add_peer, _Samples

    us = 1e-6
    cell = _Samples()
    for value in (1.0, 1.0, 1.0, 3.0, 3.0, 3.0):
        cell.dynamics.append(0.25 * value * us)
        cell.controller.append(0.75 * value * us)
        cell.build.append(0.1 * value * us)
        cell.solve.append(0.2 * value * us)
    peer = {
        "solve": [1.5 * us] * 3 + [3.5 * us] * 3,
        "kinematics": [0.5 * us] * 6,
        "first_step": [9 * us, 9 * us],
        "failures": 0,
    }
    row: dict = {}
    _add_peer(row, peer, cell, per_block=3)
    assert row["ratio_to_peer"] == pytest.approx(0.625)
    assert row["ratio_to_peer_p10"] == pytest.approx(0.525)
    assert row["ratio_to_peer_p90"] == pytest.approx(0.725)
    assert row["controller_ratio_to_peer"] == pytest.approx(0.75 * 0.625)
    assert row["backend_ratio_to_peer"] == pytest.approx(np.median([0.3 / 1.5, 0.9 / 3.5]))
    assert row["peer_median_us"] == pytest.approx(3.0)  # all six steps of the paired blocks
    empty: dict = {}
    _add_peer(empty, None, cell, per_block=3)
    assert math.isnan(empty["ratio_to_peer_p10"]) and math.isnan(empty["ratio_to_peer"])
