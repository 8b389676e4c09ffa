"""Scenario files: every shipped one validates; bad ones fail with the file and the key."""

from __future__ import annotations

import re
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
        (["backends"], [{"backend": "lqr"}], "backends[0].backend", "or a module:Class path"),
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


# --- overrides (--set) ------------------------------------------------------------------


def test_parse_override_reads_the_value_as_yaml() -> None:
    from wbc.scenario import parse_override

    assert parse_override("simulation.duration=2.5") == ("simulation.duration", 2.5)
    assert parse_override("measurement.offsets.left=[4, 0, 0, 0, 0, 0]") == (
        "measurement.offsets.left",
        [4, 0, 0, 0, 0, 0],
    )
    assert parse_override("name=ft_offset_4N") == ("name", "ft_offset_4N")
    assert parse_override(" a.b = x=y") == ("a.b", "x=y")  # the first '=' splits
    for bad in ("simulation.duration", "=3", "a..b=1", "a.=1"):
        with pytest.raises(ScenarioError, match="expected KEY=VALUE"):
            parse_override(bad)
    with pytest.raises(ScenarioError, match=r"--set a: the value '\[1' is not YAML"):
        parse_override("a=[1")


def test_overrides_change_the_scenario_and_leave_the_file(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL)
    text = path.read_text()
    scenario = load_scenario(
        path,
        [
            ("simulation.duration", 2.0),
            ("measurement.offsets.left", [4.0, 0, 0, 0, 0, 0]),  # a section the file lacks
            ("backends.0.options", {"solver": "quadprog"}),  # a list entry by its index
        ],
    )
    assert scenario.simulation.duration == 2.0
    assert list(scenario.measurement.offsets["left"]) == [4.0, 0, 0, 0, 0, 0]
    assert scenario.backends[0].options["solver"] == "quadprog"
    assert path.read_text() == text
    assert load_scenario(path).simulation.duration == 1.0


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (("simulaton.duration", 2.0), "key 'simulaton': unknown key"),
        (("simulation.duration", -1.0), "key 'simulation.duration': must be > 0.0, got -1.0"),
        (
            ("backends.3.options.k_e", 1.0),
            "--set backends.3.options.k_e: 'backends.3' needs an index below 1",
        ),
        (("backends.qp.options", {}), "'backends.qp' needs an index below 1"),
        (("simulation.duration.x", 1.0), "'simulation.duration.x' is inside a float"),
    ],
)
def test_a_bad_override_names_the_file_and_the_key(
    tmp_path: Path, override: tuple[str, object], message: str
) -> None:
    path = write(tmp_path, MINIMAL)
    with pytest.raises(ScenarioError, match=re.escape(f"{path}: ") + ".*" + re.escape(message)):
        load_scenario(path, [override])


def test_the_recorded_document_is_the_file_with_the_overrides(tmp_path: Path) -> None:
    from wbc.scenario import scenario_document

    path = write(tmp_path, MINIMAL)
    assert scenario_document(load_scenario(path)) == path.read_text()  # verbatim, comments kept
    overrides = [("name", "mini_2s"), ("simulation.duration", 2.0)]
    scenario = load_scenario(path, overrides)
    text = scenario_document(scenario)
    assert text.splitlines()[0] == (f'# {path} with --set name="mini_2s", simulation.duration=2.0')
    recorded = tmp_path / "recorded.yaml"
    recorded.write_text(text)
    again = load_scenario(recorded)
    assert again.name == "mini_2s" and again.simulation.duration == 2.0
    assert again.backends == scenario.backends


def test_a_backend_run_is_found_by_its_label(tmp_path: Path) -> None:
    document = dict(MINIMAL, backends=[{"backend": "qp"}, {"backend": "jerk", "label": "law"}])
    scenario = load_scenario(write(tmp_path, document))
    assert scenario.backend_run("law").backend == "jerk"
    assert scenario.backend_run("qp") is scenario.backends[0]
    with pytest.raises(ScenarioError, match=r"no backend run labelled 'jerk'; runs: qp, law"):
        scenario.backend_run("jerk")
