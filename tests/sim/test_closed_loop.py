"""Short closed-loop runs: every backend keeps the robot standing; the runner is deterministic."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from wbc.scenario import load_scenario
from wbc.sim.runner import run_backend

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def short_scenario(tmp_path: Path, duration: float = 1.5, **changes) -> Path:
    """The shipped two-feet balancing scenario, shortened."""
    doc = yaml.safe_load((SCENARIOS / "two_feet_balancing.yaml").read_text())
    doc["simulation"]["duration"] = duration
    doc["simulation"]["settle_time"] = 0.3
    for key, value in changes.items():
        doc.setdefault(key, {}).update(value) if isinstance(value, dict) else doc.update(
            {key: value}
        )
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize("label", ["qp", "socp", "jerk"])
def test_backend_keeps_the_robot_standing(tmp_path: Path, label: str) -> None:
    scenario = load_scenario(short_scenario(tmp_path))
    run = scenario.backend_run(label)
    result = run_backend(scenario, run)
    assert result.outcome == "completed", result.outcome
    log = result.log
    assert len(log) == round(scenario.simulation.duration * scenario.control_rate)
    assert np.abs(log["base_z"] - log["base_z"].iloc[0]).max() < 0.02
    assert not log["fallback"].any()
    assert log["k_violation"].max() < 1e-6
    assert np.isfinite(log[[c for c in log.columns if c.startswith("tau_")]].to_numpy()).all()


def test_one_kilohertz_control_works(tmp_path: Path) -> None:
    scenario = load_scenario(short_scenario(tmp_path, duration=0.3, controller={"rate": 1000}))
    run = scenario.backend_run("qp")
    result = run_backend(scenario, run)
    assert result.outcome == "completed"
    assert len(result.log) == 300
    assert np.allclose(np.diff(result.log["time"]), 1e-3)


def test_same_scenario_same_log(tmp_path: Path) -> None:
    scenario = load_scenario(
        short_scenario(
            tmp_path,
            duration=0.3,
            measurement={"noise_std": {"left": [0.5, 0.5, 1.0, 0.01, 0.01, 0.001]}, "seed": 4},
        )
    )
    run = scenario.backend_run("jerk")
    first, second = run_backend(scenario, run).log, run_backend(scenario, run).log
    numeric = first.select_dtypes("number").columns.drop(
        ["dynamics_time", "build_time", "solve_time", "torque_time", "total_time"]
    )
    np.testing.assert_array_equal(first[numeric].to_numpy(), second[numeric].to_numpy())


def test_push_is_applied_and_measured(tmp_path: Path) -> None:
    """A lateral push shows up in the measured sole forces with the opposite sign."""
    scenario = load_scenario(
        short_scenario(
            tmp_path,
            duration=0.6,
            disturbances=[
                {"link": "chest", "force": [0.0, 40.0, 0.0], "start": 0.2, "duration": 0.3}
            ],
        )
    )
    run = scenario.backend_run("qp")
    log = run_backend(scenario, run).log
    lateral = log["left_true_fy"] + log["right_true_fy"]
    before, during = lateral[log["time"] < 0.2].mean(), lateral[log["time"] > 0.4].mean()
    assert during - before < -20.0


def test_throughput_row_counts_the_whole_control_step(tmp_path: Path) -> None:
    """``step_*`` of the throughput table are snapshot + Controller.step of every logged step,
    ``step_share`` their sum over the wall time, the factor simulated over wall time."""
    import dataclasses

    from benchmarks.throughput import _throughput_row, measure_throughput

    path = short_scenario(tmp_path, duration=0.2)
    (row,) = measure_throughput(path, rates=(100.0,), duration=0.2, labels=["qp"], repeats=1)
    assert row["outcome"] == "completed" and row["control_steps"] == 20
    assert row["realtime_factor"] == pytest.approx(row["simulated_s"] / row["wall_s"])

    scenario = load_scenario(path)
    run = scenario.backend_run("qp")
    result = run_backend(scenario, run)
    assert (result.log["dynamics_time"] > 0).all() and (result.log["total_time"] > 0).all()
    log = result.log.copy()
    log["dynamics_time"] = np.linspace(1e-5, 2e-5, len(log))
    log["total_time"] = 1e-4
    faked = dataclasses.replace(result, log=log, wall_time=0.01)
    row = _throughput_row(scenario, run, 100.0, 0.2, [faked])
    step = log["dynamics_time"] + log["total_time"]
    assert row["step_median_us"] == pytest.approx(1e6 * step.median())
    assert row["step_max_us"] == pytest.approx(120.0)
    assert row["step_share"] == pytest.approx(step.sum() / 0.01)


def test_a_push_too_strong_is_a_fall(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    push = {"link": "chest", "force": [0.0, 400.0, 0.0], "start": 0.1, "duration": 0.3}
    scenario = load_scenario(short_scenario(tmp_path, duration=2.0, disturbances=[push]))
    run = scenario.backend_run("qp")
    result = run_backend(scenario, run)
    assert result.outcome == "fell" and result.fell
    assert 0.1 < result.fall_time < 2.0
    assert result.log["time"].iloc[-1] == pytest.approx(result.fall_time)
    assert result.simulated_time == pytest.approx(result.fall_time)
    assert "fell at" in caplog.text


def test_a_backend_error_ends_the_run_and_is_reported(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """A backend that returns a NaN wrench (a bug) stops the run at that step, by name."""
    import wbc.sim.runner as runner
    from wbc.backends.base import Backend, WrenchDecision, WrenchRequest

    class FailsAtTheFifthStep(Backend):
        name = "fails"

        def __init__(self, inner: Backend) -> None:
            self.inner, self.steps = inner, 0

        def choose(self, request: WrenchRequest) -> WrenchDecision:
            self.steps += 1
            decision = self.inner.choose(request)
            if self.steps < 5:
                return decision
            return decision._replace(wrenches=np.full(request.contacts.size, np.nan))

    make = runner.make_backend
    monkeypatch.setattr(runner, "make_backend", lambda *a, **k: FailsAtTheFifthStep(make(*a, **k)))
    scenario = load_scenario(short_scenario(tmp_path, duration=0.5))
    result = run_backend(scenario, scenario.backend_run("jerk"))
    assert result.outcome.startswith("error: backend 'fails' returned wrenches")
    assert result.fell and result.fall_time == pytest.approx(4 * scenario.control_period)
    assert len(result.log) == 4  # the steps before
    assert "returned wrenches" in caplog.text


def test_a_simulation_mujoco_resets_is_diverged_not_a_fall(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """MuJoCo resets the state it finds a NaN or huge velocity in (and zeroes a bad control)
    and carries on: the state stays finite, so only its warning counters tell. The run must
    end there as diverged, not as a fall of the reset robot or not at all."""
    import mujoco

    import wbc.sim.runner as runner

    step, settle, armed = mujoco.mj_step, runner.settle, []

    def unstable_step(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if armed and 0.1 <= data.time < 0.1 + model.opt.timestep / 2:
            data.qvel[10] = np.nan
        step(model, data)

    def settle_then_arm(*args: object) -> None:
        settle(*args)
        armed.append(True)

    monkeypatch.setattr(mujoco, "mj_step", unstable_step)
    monkeypatch.setattr(runner, "settle", settle_then_arm)
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to MUJOCO_LOG.TXT here
    scenario = load_scenario(short_scenario(tmp_path, duration=0.5))
    result = run_backend(scenario, scenario.backend_run("qp"))
    assert result.outcome == "diverged" and result.fell
    assert 0.1 < result.fall_time <= 0.1 + scenario.control_period + 1e-9
    assert any("mjWARN_BADQVEL" in event for event in result.events), result.events


@pytest.mark.parametrize(
    ("warning", "outcome", "consequence"),
    [
        ("mjWARN_BADQPOS", "diverged", "it reset the state"),
        ("mjWARN_BADQACC", "diverged", "it reset the state"),
        ("mjWARN_BADCTRL", "diverged", "it zeroed the controls"),
        ("mjWARN_CONTACTFULL", "error", "it dropped contacts"),
        ("mjWARN_CNSTRFULL", "error", "it dropped constraints"),
    ],
)
def test_every_mujoco_fault_is_named(warning: str, outcome: str, consequence: str) -> None:
    import mujoco

    from wbc.sim.runner import simulation_fault

    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    data = mujoco.MjData(model)
    assert simulation_fault(data) is None
    data.warning[int(getattr(mujoco.mjtWarning, warning))].number = 3
    assert simulation_fault(data) == (outcome, f"MuJoCo warned {warning} (3x): {consequence}")
    data.qvel[0] = np.inf  # a non-finite state is named first
    assert simulation_fault(data) == ("diverged", "non-finite state")
