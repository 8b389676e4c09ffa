"""The Dask engine: a tiny sweep on a 2-worker LocalCluster gives the rows of the same runs
done one after the other in this process; a run that raises, exceeds its timeout or kills
its process is a row saying so."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import wbc
from wbc.sweep.isolation import SCRATCH_VARIABLE, IsolatedRunner
from wbc.sweep.plan import SweepPlan
from wbc.sweep.results import NONDETERMINISTIC_COLUMNS
from wbc.sweep.run import run_sweep
from wbc.sweep.spec import load_spec
from wbc.sweep.task import execute_run, limit_in_worker, run_in_worker


def test_a_sweep_on_two_workers_equals_the_runs_done_serially(write_spec, tmp_path: Path) -> None:
    # a torque limit of 10 N m saturates every step: those runs stand, degraded
    spec_path = write_spec({"axes": [{"key": "simulation.torque_limit", "values": [10.0, 60.0]}]})
    out = run_sweep(spec_path, tmp_path / "out", workers=2, progress=False)
    rows = pd.read_parquet(out / "results").set_index("run_id")
    plan = SweepPlan(load_spec(spec_path))
    tasks = plan.run_tasks(plan.variants(plan.spec.repeats.seeds))
    assert len(tasks) == 8 and sorted(rows.index) == sorted(t.run_id for t in tasks)
    assert set(rows["worker"]) and rows["status"].eq("ok").all()
    serial = pd.DataFrame([execute_run(t)[0] for t in tasks]).set_index("run_id")
    columns = [c for c in serial.columns if c not in NONDETERMINISTIC_COLUMNS]
    assert len(columns) > 60
    pd.testing.assert_frame_equal(
        rows.loc[serial.index, columns], serial[columns], check_dtype=False, check_exact=True
    )
    # one seed, the same variant for both backends: the variant id pairs them
    pairs = rows.groupby("variant_id")["backend"].apply(sorted)
    assert (pairs.apply(tuple) == ("jerk", "qp")).all() and len(pairs) == 4
    for name in ("index.html", "survival.csv", "paired.csv", "spec.yaml"):
        assert (out / name).is_file()
    html = (out / "index.html").read_text()
    assert "Survival per backend" in html and "Paired differences" in html
    limited = rows["axis.simulation.torque_limit"] == 10.0
    assert rows.loc[limited, "outcome"].eq("degraded").all(), rows.loc[limited, "outcome"]
    assert rows.loc[limited, "outcome_reason"].str.contains("saturated torque").all()
    assert rows.loc[~limited, "outcome"].eq("completed").all()
    survival = pd.read_csv(out / "survival.csv").set_index("backend")
    for backend in ("qp", "jerk"):  # degraded runs survive, and are counted on their own
        counts = survival.loc[backend, ["runs", "survived", "degraded", "no_result"]]
        assert counts.tolist() == [4, 4, 2, 0]
        assert survival.loc[backend, "degraded_rate"] == 0.5
    assert "by outcome: completed 4, degraded 4" in html


def test_a_run_that_fails_is_a_row_with_the_error(write_spec, tmp_path: Path) -> None:
    plan = SweepPlan(load_spec(write_spec()))
    task = plan.run_tasks(plan.variants((1,)))[0]
    slow = task._replace(timeout_s=0.5, overrides=(*task.overrides, ("simulation.duration", 30.0)))
    row, log = run_in_worker(slow)
    assert (row["status"], row["outcome"], log) == ("timeout", "", None)
    assert "timeout of 0.5 s" in row["error"] and row["task_time_s"] < 10.0
    missing = task._replace(path=str(tmp_path / "gone.yaml"))
    row, _ = run_in_worker(missing)
    assert row["status"] == "exception" and "scenario file not found" in row["error"]
    other = task._replace(code_version="0" * 32)
    row, _ = run_in_worker(other)
    assert row["status"] == "refused" and np.isnan(
        row["momentum_linear_rms_kgm_per_s"] if "momentum_linear_rms_kgm_per_s" in row else np.nan
    )
    # and the run after them is fine, in a new child
    row, _ = run_in_worker(task)
    assert row["status"] == "ok" and row["outcome"] in ("completed", "fell")


def test_a_child_that_dies_is_reported_crashed() -> None:
    runner = IsolatedRunner()
    try:
        assert runner.call(os.getpid, (), 30.0).status == "ok"
        result = runner.call(os._exit, (3,), 30.0)
        assert result == ("crashed", "the run's process died (exit status 3)")
        assert runner.call(pow, (2, 10), 30.0) == ("ok", 1024)
    finally:
        runner.stop()


def test_the_child_imports_what_its_parent_imports(tmp_path: Path, monkeypatch) -> None:
    # the worker checks its own code version: the child that computes the run must run the
    # same modules, though it works in the scratch folder
    site = tmp_path / "site"
    site.mkdir()
    (site / "wbc_probe_module.py").write_text("WHERE = 'the parent path'\n")
    monkeypatch.syspath_prepend(str(site))
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setenv(SCRATCH_VARIABLE, str(scratch))
    runner = IsolatedRunner()
    try:
        assert runner.call(os.getcwd, (), 30.0) == ("ok", str(scratch))
        probe = runner.call(eval, ("__import__('wbc_probe_module').WHERE",), 30.0)
        assert probe == ("ok", "the parent path"), probe
        assert runner.call(eval, ("__import__('wbc').__file__",), 30.0) == ("ok", wbc.__file__)
    finally:
        runner.stop()


@pytest.mark.parametrize("seed_pair", [(1, 2)])
def test_one_seed_gives_every_backend_the_same_push_and_noise(write_spec, seed_pair) -> None:
    spec = {
        "axes": [
            {
                "key": "simulation.friction",
                "random": {"distribution": "uniform", "low": 0.5, "high": 1.0},
            }
        ],
        "push": {
            "direction_deg": {"random": {"distribution": "uniform", "low": 0, "high": 360}},
            "magnitude_N": {"values": [60]},
            "delay_s": {"values": [0.0]},
            "duration": 0.1,
        },
        "repeats": {"seeds": list(seed_pair)},
    }
    plan = SweepPlan(load_spec(write_spec(spec)))
    tasks = plan.run_tasks(plan.variants(seed_pair))
    logs = {}
    for task in tasks:
        task = task._replace(keep_log=True)
        row, log = execute_run(task)
        logs[dict(task.columns)["seed"], task.label] = pd.read_parquet(
            __import__("io").BytesIO(log)
        )
        assert row["status"] == "ok"
    by = {(dict(t.columns)["seed"], t.label): t for t in tasks}
    for seed in seed_pair:
        qp, jerk = by[seed, "qp"], by[seed, "jerk"]
        assert qp.variant_id == jerk.variant_id and qp.overrides == jerk.overrides
        a, b = logs[seed, "qp"], logs[seed, "jerk"]
        push = [c for c in a.columns if c.startswith("push_f")]
        noise = [f"left_meas_{c}" for c in ("fx", "fy", "fz")]
        true = [f"left_true_{c}" for c in ("fx", "fy", "fz")]
        np.testing.assert_array_equal(a[push].to_numpy(), b[push].to_numpy())
        assert np.abs(a[push].to_numpy()).max() > 1.0
        # the same noise sequence: measured minus true wrench, step by step
        np.testing.assert_allclose(
            a[noise].to_numpy() - a[true].to_numpy(),
            b[noise].to_numpy() - b[true].to_numpy(),
            atol=1e-9,
        )
    first, second = (by[s, "qp"] for s in seed_pair)
    assert first.variant_id != second.variant_id
    assert dict(first.columns)["push_direction_deg"] != dict(second.columns)["push_direction_deg"]
    assert (
        dict(first.columns)["axis.simulation.friction"]
        != dict(second.columns)["axis.simulation.friction"]
    )
    noise_1 = logs[seed_pair[0], "qp"][noise].to_numpy() - logs[seed_pair[0], "qp"][true].to_numpy()
    noise_2 = logs[seed_pair[1], "qp"][noise].to_numpy() - logs[seed_pair[1], "qp"][true].to_numpy()
    assert not np.allclose(noise_1, noise_2)


def test_a_bisection_task_brackets_the_push_its_closed_loops_survive(write_spec) -> None:
    changes = {
        "set": {
            "simulation.duration": 1.5,
            "simulation.settle_time": 0.05,
            "disturbances": [],
        },
        "axes": [],
        "backends": ["qp"],
        "limits": {"safe": 0, "unsafe": 800, "resolution": 200},
    }
    plan = SweepPlan(load_spec(write_spec(changes)))
    (task,) = plan.limit_tasks()[:1]
    row = limit_in_worker(task)
    assert row["status"] == "ok", row["error"]
    assert row["bracket"] == "bracketed" and row["failed_N"] - row["withstood_N"] <= 200
    assert row["runs"] == 2 + 2  # the two ends, then two halvings of 800 N
    for magnitude, survives in ((row["withstood_N"], True), (row["failed_N"], False)):
        run = plan.run_tasks(plan.variants((1,)))[0]
        run = run._replace(overrides=task.run_overrides(magnitude))
        assert execute_run(run)[0]["survived"] is survives
