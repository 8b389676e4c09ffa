"""The benchmark's logic on tiny counts: the measurements run, bench.csv has its schema, the
ratios are taken pair by pair, the plant floor replays the run, the targets are judged.

No timing assertion (timings are the benchmark's business, not the test suite's).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from benchmarks.files import write_csv
from benchmarks.report import evaluate_targets
from benchmarks.schema import COLUMNS
from benchmarks.steps import BackendSpec, StepSettings, measure_steps, profile_cell

REQUIRED = {
    "measurement",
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
        assert (row["measurement"], row["model"], row["backend"], row["solver"]) == (
            "step",
            "iCubGazeboV2_5",
            "qp",
            "daqp",
        )
        assert row["label"] == "qp/daqp" and float(row["rate_hz"]) == 100.0
        assert row["ratio_to_plant_floor"] == ""  # a closed-loop column: empty
        # 2 rounds of blocks of 3 steps, the first of each block kept apart
        assert int(row["samples"]) == 4
        for column in (
            "first_step_median_us",
            "median_us",
            "p99_us",
            "max_us",
            "cpu_median_us",
            "cpu_p99_us",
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
        "measurement": "step",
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
        "measurement": "closed_loop",
        "scenario": "contact_switching",
        "label": label,
        "backend": backend,
        "solver": solver,
        "rate_hz": rate,
        "p99_us": p99,
        "outcome": "completed",
        "ratio_to_plant_floor": 1.5,
        "ratio_to_plant_floor_min": 1.4,
        "ratio_to_plant_floor_max": 1.6,
        "runner_ratio_to_plant_floor": 1.2,
        "model": "iCubGazeboV2_5",
        "simulated_s": 6.0,
        "wall_s": 1.0,
        "plant_floor_wall_s": 0.5,
        "realtime_factor": 6.0,
        "repeats": 3,
        "samples": 600,
        "fallbacks": 0,
        "step_share": 0.5,
        "median_us": 400.0,
        "phases": "two_feet > shift",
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
        loops[-1]["p99_us"] = loop_p99  # jerk at 1 kHz
        loops[-2]["p99_us"] = 5000.0  # jerk at 100 Hz: not judged
    (target,) = [t for t in evaluate_targets(rows + loops) if "p99" in t.name]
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


def test_the_closed_loop_table_shows_the_same_backend_per_step() -> None:
    from benchmarks.report import closed_loop_table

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
        "model": "m",
        "label": "qp",
        "backend": "qp",
        "solver": "daqp",
        "rate_hz": 100.0,
        "outcome": "completed",
        "simulated_s": 6.0,
        "wall_s": 0.45,
        "plant_floor_wall_s": 0.15,
        "ratio_to_plant_floor": 3.0,
        "ratio_to_plant_floor_min": 2.9,
        "ratio_to_plant_floor_max": 3.2,
        "runner_ratio_to_plant_floor": 1.8,
        "realtime_factor": 13.3,
        "repeats": 3,
        "samples": 600,
        "fallbacks": 0,
        "step_share": 0.17,
        "median_us": 108.4,
        "p99_us": 184.9,
        "phases": "two_feet",
    }
    jerk = {**run, "label": "jerk", "backend": "jerk", "solver": "-"}
    socp = {**run, "label": "socp", "backend": "socp", "solver": "clarabel"}
    table = closed_loop_table([run, jerk, socp], cells).splitlines()
    assert "per-step cells' medians, two / one foot (us)" in table[0]
    assert "| 3.00 (2.90-3.20, 3 pairs) |" in table[2]
    assert "| 108.4 | 41.9 / 37.1 | 184.9 |" in table[2]  # the run's model's, not "big"'s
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


def _short_scenario(tmp_path: Path, duration: float, disturbances: list | None = None) -> Path:
    """The shipped two-feet balancing scenario, shortened (and pushed when asked)."""
    import yaml

    root = Path(__file__).resolve().parents[1]
    doc = yaml.safe_load((root / "scenarios" / "two_feet_balancing.yaml").read_text())
    doc["simulation"]["duration"] = duration
    doc["simulation"]["settle_time"] = 0.2
    if disturbances:
        doc["disturbances"] = disturbances
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_the_plant_floor_retraces_the_run(tmp_path: Path) -> None:
    """MuJoCo replaying a run's logged torques (and its push) from the same settled state
    goes through the same base heights at every control step, to the bit: the floor does
    the same physics as the run, without the controller."""
    from benchmarks.closed_loop import physics_steps, replay_plant
    from wbc.scenario import load_scenario
    from wbc.sim.runner import run_backend

    push = {"link": "chest", "force": [0.0, 30.0, 0.0], "start": 0.05, "duration": 0.1}
    scenario = load_scenario(_short_scenario(tmp_path, 0.3, [push]))
    result = run_backend(scenario, scenario.backend_run("jerk"))
    assert physics_steps(scenario, result) == 300
    replay = replay_plant(scenario, result)
    assert replay.steps == 300 and replay.wall_time > 0.0
    np.testing.assert_array_equal(replay.base_z, result.log["base_z"].to_numpy())
    # without the push the trajectory differs: the check can fail
    still = load_scenario(_short_scenario(tmp_path, 0.3))
    other = replay_plant(still, result)
    assert np.abs(other.base_z - result.log["base_z"].to_numpy()).max() > 0.0


def test_a_fallen_run_is_replayed_over_the_steps_it_took(tmp_path: Path) -> None:
    """A push too strong: the run logs the control step where it fell and stops before its
    physics steps; the replay takes the steps before it and retraces the run."""
    from benchmarks.closed_loop import measure_closed_loop
    from wbc.sim.outcome import FAILED

    push = {"link": "chest", "force": [0.0, 400.0, 0.0], "start": 0.05, "duration": 0.3}
    path = _short_scenario(tmp_path, 1.0, [push])
    (row,) = measure_closed_loop(path, rates=(100.0,), duration=1.0, labels=["qp"], repeats=1)
    assert row["outcome"] in FAILED and 0.05 < row["fall_time_s"] < 1.0  # fell or collapsed
    assert row["physics_steps"] == round(row["fall_time_s"] / 0.001)
    assert row["samples"] == row["physics_steps"] // 10 + 1  # the fall's step is logged
    assert row["replay_max_base_z_error_m"] == 0.0


def test_closed_loop_rows_take_the_ratio_pair_by_pair(tmp_path: Path) -> None:
    """Each run over its own replay: the median of the pairs, not the ratio of the medians;
    the per-step statistics are of every logged control step (snapshot + Controller.step)."""
    import dataclasses

    from benchmarks.closed_loop import PlantReplay, closed_loop_row, measure_closed_loop
    from wbc.robot import load_robot
    from wbc.scenario import load_scenario
    from wbc.sim.runner import run_backend

    path = _short_scenario(tmp_path, 0.2)
    (row,) = measure_closed_loop(path, rates=(100.0,), duration=0.2, labels=["qp"], repeats=2)
    assert (row["measurement"], row["outcome"], row["samples"]) == ("closed_loop", "completed", 20)
    assert (row["physics_steps"], row["repeats"], row["rate_hz"]) == (200, 2, 100.0)
    assert row["replay_max_base_z_error_m"] == 0.0
    assert row["ratio_to_plant_floor_min"] <= row["ratio_to_plant_floor"]
    assert row["ratio_to_plant_floor"] <= row["ratio_to_plant_floor_max"]
    assert set(row) <= set(COLUMNS)

    scenario = load_scenario(path)
    run = scenario.backend_run("qp")
    result = run_backend(scenario, run)
    log = result.log.copy()
    log["dynamics_time"] = np.linspace(1e-5, 2e-5, len(log))
    log["total_time"] = 1e-4
    base_z = log["base_z"].to_numpy()
    # the machine twice as slow during the second pair: both of its times double
    pairs = [
        (dataclasses.replace(result, log=log, wall_time=wall), PlantReplay(floor, 200, base_z))
        for wall, floor in ((0.4, 0.1), (0.6, 0.2), (1.0, 0.2))
    ]
    row = closed_loop_row(scenario, run, pairs, load_robot(scenario.robot))
    assert row["ratio_to_plant_floor"] == pytest.approx(4.0)  # of 4, 3, 5
    assert row["ratio_to_plant_floor_min"] == pytest.approx(3.0)
    assert row["ratio_to_plant_floor_max"] == pytest.approx(5.0)
    assert row["wall_s"] == pytest.approx(0.6) and row["plant_floor_wall_s"] == 0.2
    step = log["dynamics_time"] + log["total_time"]
    assert row["median_us"] == pytest.approx(1e6 * step.median())
    assert row["max_us"] == pytest.approx(120.0)
    assert row["step_share"] == pytest.approx(step.sum() / 0.4)
    # the wall time less the control steps, over the replay's, pair by pair
    runner = [(wall - step.sum()) / floor for wall, floor in ((0.4, 0.1), (0.6, 0.2), (1.0, 0.2))]
    assert row["runner_ratio_to_plant_floor"] == pytest.approx(np.median(runner))


def test_the_closed_loop_budget_is_judged_per_rate_on_every_run() -> None:
    from benchmarks.report import summary

    loops = [
        _loop(label, label, "-", rate, 500.0)
        for label in ("qp", "jerk")
        for rate in (100.0, 1000.0)
    ]
    loops[0]["ratio_to_plant_floor"] = 2.5  # qp at 100 Hz over its 2x
    loops[1]["ratio_to_plant_floor"] = 4.9  # qp at 1 kHz within its 5x
    loops[3]["ratio_to_plant_floor"] = 5.0  # jerk at 1 kHz: at the limit
    loops[2]["runner_ratio_to_plant_floor"] = 1.9  # jerk at 100 Hz with a free controller
    targets = {t.name: t for t in evaluate_targets(loops) if "plant floor" in t.name}
    every = "its plant floor (every backend run)"
    at_100 = targets[f"contact_switching at 100 Hz control <= 2x {every}"]
    at_1k = targets[f"contact_switching at 1000 Hz control <= 5x {every}"]
    assert (at_100.status, at_1k.status) == ("not met", "met")
    assert "qp 2.50x (pairs 1.40-1.60; completed)" in at_100.measured
    assert at_100.measured.endswith("; the runner alone 1.20-1.90x")
    assert [t.status for t in evaluate_targets([]) if "plant floor" in t.name] == [
        "not measured",
        "not measured",
    ]
    text = summary(loops, list(targets.values()))
    assert "| contact_switching at 100 Hz control <= 2x its plant floor" in text
    assert "Closed loop against the plant floor" in text


def test_a_pushed_request_asks_for_more_horizontal_momentum_rate() -> None:
    """The head to head's harder requests change what the problems are built from."""
    from benchmarks.cases import make_case
    from benchmarks.steps import foot_cones
    from benchmarks.wrench_backends import TimedBackend, pushed
    from wbc.backends import Controller
    from wbc.backends.qp import QPBackend
    from wbc.robot import load_robot

    robot = load_robot("iCubGazeboV2_5")
    cones = foot_cones(robot)
    case = make_case(robot.model, "two_feet", cones, n_states=2)
    timed = TimedBackend(QPBackend())
    state = robot.model.snapshot(case.qs[1], case.vs[1])
    controller = Controller(robot.model, timed, cones)
    controller.step(state, case.measured, case.reference, case.active, 0.01)
    (request,) = timed.requests
    harder = pushed(request, 4.0)
    np.testing.assert_allclose(harder.momentum.wrench[:2], 4.0 * request.momentum.rate[:2])
    np.testing.assert_array_equal(harder.momentum.wrench[2:], request.momentum.wrench[2:])
    # the problem's unconstrained optimum realises the harder demand (two feet: A f_u = b)
    realised = request.contacts.momentum_map @ QPBackend().problem(harder).offset
    np.testing.assert_allclose(realised, harder.momentum.wrench, atol=1e-9)
    assert not np.allclose(realised, request.momentum.wrench, atol=1e-9)
