"""The plant pieces in closed loops: delays seen in the logs, estimates read, truth logged."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
import pytest

from wbc.robot import load_robot
from wbc.scenario import load_scenario
from wbc.sim.outcome import saturated_steps
from wbc.sim.runner import RunResult, run_backend, scene_options, settle

BALANCING = Path(__file__).resolve().parents[2] / "scenarios" / "two_feet_balancing.yaml"
TIMING = ("build_time", "solve_time", "torque_time", "total_time", "dynamics_time")


def run(
    *overrides, backend: str = "qp", duration: float = 0.5, path: Path = BALANCING
) -> RunResult:
    scenario = load_scenario(path, [("simulation.duration", duration), *overrides])
    return run_backend(scenario, scenario.backend_run(backend))


def joints(log: pd.DataFrame) -> list[str]:
    return [c[len("tau_applied_") :] for c in log.columns if c.startswith("tau_applied_")]


@pytest.fixture(scope="module")
def nominal() -> RunResult:
    return run()


def test_explicit_defaults_change_nothing(nominal: RunResult) -> None:
    """Every key of the four sections given at its default: the log of the file without them."""
    links = {"mass_std": 0.0, "com_std": 0.0, "inertia_std": 0.0, "seed": 7}
    noise = dict.fromkeys(
        (
            "base_position",
            "base_orientation",
            "base_linear_velocity",
            "base_angular_velocity",
            "joint_position",
            "joint_velocity",
        ),
        0.0,
    )
    explicit = run(
        (
            "model_error",
            {"mass_scale": 1.0, "dynamics_scale": 1.0, "links": links, "payload": None},
        ),
        (
            "actuation",
            {
                "armature": None,
                "coulomb_friction": 0.0,
                "viscous_friction": {"*": 0.0},
                "bandwidth": None,
                "rate_limit": None,
                "noise_std": 0.0,
                "delay_steps": 0,
                "seed": 7,
            },
        ),
        (
            "sensing",
            {"latency": 0.0, "ft_delay": 0.0, "ft_cutoff": None, "noise_std": noise, "seed": 7},
        ),
        (
            "simulation.contact",
            {
                "solref": [0.005, 1.0],
                "solimp": [0.9, 0.95, 0.001, 0.5, 2],
                "condim": 3,
                "impratio": 1.0,
            },
        ),
    )
    pd.testing.assert_frame_equal(
        explicit.log.drop(columns=list(TIMING)),
        nominal.log.drop(columns=list(TIMING)),
        check_exact=True,
    )


def test_applied_torque_is_the_clipped_command_by_default(nominal: RunResult) -> None:
    log = nominal.log
    for joint in joints(log):
        np.testing.assert_array_equal(
            log[f"tau_applied_{joint}"], log[f"tau_{joint}"].clip(-60, 60)
        )


def test_actuation_delay_is_the_delay_in_the_logs() -> None:
    log = run(("actuation.delay_steps", 2)).log
    assert (log[[f"tau_{j}" for j in joints(log)]].abs() < 60).all().all()
    for joint in joints(log):
        applied, commanded = log[f"tau_applied_{joint}"].to_numpy(), log[f"tau_{joint}"].to_numpy()
        np.testing.assert_array_equal(applied[2:], commanded[:-2])
        assert not np.array_equal(applied[2:], commanded[2:])


def test_sensing_delays_are_the_delays_in_the_logs() -> None:
    """The controller's measured wrenches are MuJoCo's of latency + ft_delay earlier."""
    log = run(("sensing.latency", 0.01), ("sensing.ft_delay", 0.02)).log
    for foot in ("left", "right"):
        for component in ("fx", "fz", "my"):
            measured = log[f"{foot}_meas_{component}"].to_numpy()
            true = log[f"{foot}_true_{component}"].to_numpy()
            np.testing.assert_array_equal(measured[3:], true[:-3])
            lags = range(0, 6)
            errors = [np.abs(measured[5:] - true[5 - lag : len(true) - lag]).max() for lag in lags]
            assert int(np.argmin(errors)) == 3


def test_torque_saturation_is_logged_and_counted() -> None:
    result = run(("simulation.torque_limit", 11.5), duration=0.3)
    log = result.log
    saturated = 0
    for joint in joints(log):
        commanded, applied = log[f"tau_{joint}"], log[f"tau_applied_{joint}"]
        np.testing.assert_array_equal(applied, commanded.clip(-11.5, 11.5))
        saturated += int((commanded.abs() > 11.5).sum())
    assert saturated > 0
    assert any(e.startswith("torque limit reached in ") for e in result.events)
    clipped = (log[[f"tau_{j}" for j in joints(log)]].abs() > 11.5).any(axis=1)
    np.testing.assert_array_equal(saturated_steps(log), clipped)


@pytest.mark.parametrize(
    "motor", [("actuation.delay_steps", 1), ("actuation.noise_std", 0.01)], ids=str
)
def test_a_motor_that_is_not_ideal_is_not_saturated(motor: tuple[str, float]) -> None:
    """A delayed or noisy motor applies other torques than commanded, within its limit: no
    step is saturated, and the run is not degraded for it."""
    result = run(motor)
    log = result.log
    commanded, applied = (
        log.filter(regex=rf"^tau_{kind}") for kind in ("(?!applied_)", "applied_")
    )
    assert (commanded.to_numpy() != applied.to_numpy()).any()
    assert not saturated_steps(log).any()
    assert result.outcome == "completed", result.outcome_reason


def test_the_controller_reads_estimates_and_the_log_keeps_the_truth(nominal: RunResult) -> None:
    noisy = run(("sensing.noise_std", {"joint_position": 0.002, "base_angular_velocity": 0.01}))
    first, reference = noisy.log.iloc[0], nominal.log.iloc[0]
    for column in ("com_x", "com_z", "H_lx", "base_z", "left_true_fz"):
        assert first[column] == reference[column]  # the same plant at t = 0
    assert first["tau_l_knee"] != reference["tau_l_knee"]  # the controller read otherwise
    again = run(("sensing.noise_std", {"joint_position": 0.002, "base_angular_velocity": 0.01}))
    pd.testing.assert_frame_equal(
        again.log.drop(columns=list(TIMING)), noisy.log.drop(columns=list(TIMING)), check_exact=True
    )


def test_with_a_payload_the_log_has_the_plants_com_not_the_controllers() -> None:
    payload = {"link": "chest", "mass": 2.0, "position": [0.1, 0.0, 0.0]}
    result = run(("model_error.payload", payload))
    scenario = load_scenario(BALANCING, [("model_error.payload", payload)])
    robot = load_robot(scenario.robot, scene_options(scenario), scenario.model_error)
    data = mujoco.MjData(robot.scene.model)
    settle(robot, data, scenario.simulation.settle_time)  # the run's initial state
    q, v = robot.bridge.to_pinocchio(data.qpos, data.qvel)
    plant, controller = robot.plant_model.snapshot(q, v), robot.model.snapshot(q, v)
    assert np.linalg.norm(plant.com - controller.com) > 5e-4  # the payload moves it
    logged = result.log.iloc[0]
    np.testing.assert_allclose([logged.com_x, logged.com_y, logged.com_z], plant.com, rtol=1e-12)


def test_torque_metrics_are_of_the_commanded_torques() -> None:
    from wbc.metrics import run_metrics

    log = run(("simulation.torque_limit", 11.5), duration=0.3).log
    commanded = log[[f"tau_{j}" for j in joints(log)]].to_numpy()
    metrics = run_metrics(log, ("left", "right"), "", "qp", "qp", "completed", None)
    assert metrics["torque_rms_Nm"] == pytest.approx(np.sqrt(np.mean(commanded**2)), rel=1e-12)
