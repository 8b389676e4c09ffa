"""Scenario files: every shipped one validates; bad ones fail with the file and the key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from wbc.scenario import ScenarioError, load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"

MINIMAL = {
    "name": "mini",
    "simulation": {"duration": 1.0},
    "state_machine": {"kind": "balancing"},
    "backends": [{"backend": "qp"}],
}


def write(tmp_path: Path, document: dict) -> Path:
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def with_change(path: list, value) -> dict:
    document = yaml.safe_load(yaml.safe_dump(MINIMAL))
    target = document
    for key in path[:-1]:
        target = target.setdefault(key, {}) if isinstance(key, str) else target[key]
    target[path[-1]] = value
    return document


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_scenarios_validate(path: Path) -> None:
    scenario = load_scenario(path)
    assert scenario.backends
    assert scenario.substeps >= 1


def test_minimal_scenario_defaults(tmp_path: Path) -> None:
    scenario = load_scenario(write(tmp_path, MINIMAL))
    assert scenario.control_rate == 100.0
    assert scenario.simulation.timestep == 0.001
    assert scenario.substeps == 10
    assert scenario.contacts.mu == pytest.approx(1 / 3)


@pytest.mark.parametrize(
    ("path", "value", "key", "hint"),
    [
        (["simulaton"], {"duration": 1.0}, "simulaton", "unknown key"),
        (["simulation", "duraton"], 1.0, "simulation.duraton", "unknown key"),
        (["simulation", "duration"], "long", "simulation.duration", "finite number"),
        (["simulation", "duration"], -1.0, "simulation.duration", "must be >"),
        (["simulation", "cone"], "round", "simulation.cone", "elliptic, pyramidal"),
        (["contacts", "mu"], 0.0, "contacts.mu", "must be >"),
        (["controller", "rate"], 300.0, "controller.rate", "whole number"),
        (
            ["controller", "momentum_gains"],
            {"kp_com": [1, 2]},
            "controller.momentum_gains.kp_com",
            "3 finite numbers",
        ),
        (["state_machine", "kind"], "walking", "state_machine.kind", "balancing"),
        (["backends"], [{"backend": "lqr"}], "backends[0].backend", "jerk, qp, socp"),
        (
            ["backends"],
            [{"backend": "qp", "options": {"solver": "nosuch"}}],
            "backends[0].options",
            "nosuch",
        ),
        (["backends"], [{"backend": "qp"}, {"backend": "qp"}], "backends", "unique"),
        (
            ["measurement", "offsets"],
            {"middle": [0, 0, 0, 0, 0, 0]},
            "measurement.offsets.middle",
            "unknown foot",
        ),
        (
            ["measurement", "offsets"],
            {"left": [2.5, 0]},
            "measurement.offsets.left",
            "6 finite numbers",
        ),
        (
            ["disturbances"],
            [{"link": "tail", "start": 0.1, "duration": 0.1}],
            "disturbances[0].link",
            "not a moving body",
        ),
        (
            ["disturbances"],
            [{"link": "chest", "start": 0.9, "duration": 0.5}],
            "disturbances[0]",
            "ends after",
        ),
        (["robot"], "iCubV9", "robot", "unknown robot config"),
        (["disturbances"], [{"start": 0.1, "duration": 0.1}], "disturbances[0].link", "required"),
        (["simulation", "duration"], 700.0, "simulation.duration", "must be <= 600"),
        (["measurement", "seed"], 1.5, "measurement.seed", "must be an integer"),
        (["state_machine", "kind"], 5, "state_machine.kind", "must be a string"),
        (["disturbances"], "push", "disturbances", "must be a list"),
        (
            ["measurement", "noise_std"],
            {"left": [-1, 0, 0, 0, 0, 0]},
            "measurement.noise_std.left",
            ">= 0",
        ),
        (["backends"], [], "backends", "non-empty list"),
        (["backends"], [{"backend": "qp", "options": "fast"}], "backends[0].options", "mapping"),
        (
            ["controller", "momentum_gains"],
            {"kp_com": [1, -2, 3]},
            "controller.momentum_gains.kp_com",
            "gains must be >= 0",
        ),
        (
            ["controller", "posture_gains"],
            {"kp": {"*": -1}},
            "controller.posture_gains.kp.*",
            "must be a number >= 0",
        ),
        (
            ["controller", "posture_gains"],
            {"kp": {"*": 10, "tail_*": 5}},
            "controller.posture_gains.kp",
            "'tail_*' matches no controlled joint",
        ),
        (
            ["controller", "posture_gains"],
            {"kd": {"torso_*": 5}},
            "controller.posture_gains.kd",
            "no gain for joints",
        ),
    ],
)
def test_bad_scenarios_name_file_and_key(tmp_path: Path, path, value, key, hint) -> None:
    bad = write(tmp_path, with_change(path, value))
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    message = str(info.value)
    assert str(bad) in message
    assert f"key '{key}'" in message
    assert hint in message


def test_a_scenario_that_is_not_a_mapping(tmp_path: Path) -> None:
    path = tmp_path / "list.yaml"
    path.write_text("- qp\n- socp\n")
    with pytest.raises(ScenarioError, match=r"key '<top level>': must be a mapping, got list"):
        load_scenario(path)


def test_missing_and_invalid_yaml(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("backends: [qp\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(broken)
