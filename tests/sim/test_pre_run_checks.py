"""Everything that can be checked before a run is checked when a scenario is loaded, with an
error naming the file and the key: names, the state machine's feet and joints, start forces,
gains, contact rectangles, timestep and step bounds, the YAML rules; nothing runs, nothing is
written, and an error message stays short whatever the value."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

import wbc.compare
from tests.commands import BALANCING, SCENARIOS, TINY
from wbc.cli import main
from wbc.robot.config import MAX_YAML_BYTES, bundled_config_path
from wbc.scenario import MAX_STEPS, ScenarioError, load_scenario, parse_override
from wbc.sim import limits

SWITCHING = SCENARIOS / "contact_switching.yaml"


@pytest.fixture
def no_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any closed loop run fails the test."""

    def run(*args, **kwargs):
        raise AssertionError("a closed loop ran")

    monkeypatch.setattr(wbc.compare, "run_backend", run)
    monkeypatch.setattr(limits, "run_backend", run)


def _error(path: Path, overrides: list[tuple[str, object]] = ()) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, overrides)
    return str(info.value)


def _listing(directory: Path) -> list[str]:
    return sorted(str(p.relative_to(directory)) for p in directory.rglob("*"))


@pytest.mark.parametrize(
    ("name", "hint"),
    [
        ("../../victim", "not a safe file name"),
        ('""', "must not be empty"),
        ("a/b", "not a safe file name"),
        ('"a\\0b"', "not a safe file name"),  # YAML's escape of NUL
        ("two__parts", "not a safe file name"),
        ("x" * 65, "not a safe file name"),
    ],
)
def test_unsafe_names_are_refused_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_run: None, name: str, hint: str
) -> None:
    victim = tmp_path / "victim.yaml"
    victim.write_text("mine")
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    for key in ("name", "backends.0.label"):
        out = work / "out"
        arguments = ["run", str(BALANCING), "--out", str(out), *TINY, "--set", f"{key}={name}"]
        assert main(arguments) == 2
        error = capsys.readouterr().err
        assert f"{BALANCING}: key '{key.replace('.0.', '[0].')}': " in error and hint in error
        assert len(error) < 400
    assert victim.read_text() == "mine"
    assert _listing(tmp_path) == ["a", "a/b", "victim.yaml"]


@pytest.mark.parametrize(
    ("overrides", "key", "hint"),
    [
        ([("state_machine.support_foot", "middle")], "state_machine.support_foot", "not a foot"),
        ([("state_machine.swing_foot", "left")], "state_machine.swing_foot", "must differ"),
        (
            [("state_machine.movements", [{"{swing}_knee": 0.1, "tail": 0.2}])],
            "state_machine.movements[0]",
            "'tail' is not a controlled joint",
        ),
        (
            [("state_machine.movements", [{"{0}_knee": 0.1}])],
            "state_machine.movements[0]",
            "'{0}_knee' has a format field other than {swing}",
        ),
        (
            [("state_machine.movements", [{"{swing.real}_knee": 0.1}])],
            "state_machine.movements[0]",
            "format field",
        ),
        ([("contacts.fz_min", 200.0)], "backends[2].options", "touchdown_margin"),
        (
            [("backends.2.options.touchdown_fz", 5.0)],
            "backends[2].options",
            "default start force (5 N",
        ),
        ([("controller.posture_gains.kp", {"*": float("inf")})], "controller", "finite number"),
        ([("controller.posture_gains.kd", float("inf"))], "controller", "finite number"),
        ([("simulation.duration", 0.0001)], "simulation.duration", "one control period"),
        ([("contacts.cop_margin", 0.05)], "contacts.cop_margin", "must be <= 0.04"),
    ],
)
def test_inputs_that_failed_during_the_runs_are_refused_at_load(
    overrides: list, key: str, hint: str
) -> None:
    error = _error(SWITCHING, overrides)
    assert error.startswith(f"{SWITCHING}: key '{key}")
    assert hint in error


def test_a_compare_with_one_bad_scenario_runs_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_run: None
) -> None:
    """The second file's swing foot is checked before the first file's runs start."""
    bad = tmp_path / "bad.yaml"
    document = yaml.safe_load(SWITCHING.read_text())
    document["state_machine"]["support_foot"] = "right"
    document["state_machine"]["swing_foot"] = "right"
    bad.write_text(yaml.safe_dump(document))
    assert main(["compare", str(BALANCING), str(bad), "--out", str(tmp_path / "out")]) == 2
    assert f"{bad}: key 'state_machine.swing_foot': must differ" in capsys.readouterr().err
    assert _listing(tmp_path) == ["bad.yaml"]


def _small_feet_robot(folder: Path, half_width: float) -> Path:
    """The bundled iCub with soles ``2 half_width`` m wide, in ``folder``."""
    config = yaml.safe_load(bundled_config_path("iCubGazeboV2_5").read_text())
    for foot in config["feet"].values():
        foot["y"] = [-half_width, half_width]
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "narrow_feet.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def test_a_cop_margin_too_wide_for_a_custom_robot_names_both_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The robot is given by a path relative to the scenario's folder (read from there, not
    from the current directory); 1.5 cm on every side of a 2 cm wide sole leaves nothing."""
    robot = _small_feet_robot(tmp_path / "scenarios" / "robots", 0.01)
    scenario = tmp_path / "scenarios" / "narrow.yaml"
    document = yaml.safe_load(BALANCING.read_text())
    document.update(robot="robots/narrow_feet.yaml", contacts={"cop_margin": 0.015})
    scenario.write_text(yaml.safe_dump(document))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    error = _error(Path("../scenarios/narrow.yaml"))
    assert error.startswith("../scenarios/narrow.yaml: key 'contacts.cop_margin': 0.015 m")
    assert str(robot) in error and "y [-0.01, 0.01]" in error
    loaded = load_scenario(Path("../scenarios/narrow.yaml"), [("contacts.cop_margin", 0.005)])
    assert loaded.robot == str(robot)


def test_runs_that_would_never_end_are_refused(no_run: None) -> None:
    error = _error(BALANCING, [("simulation.timestep", 1e-300)])
    assert "key 'simulation.timestep': must be >= 1e-05, got 1e-300" in error
    error = _error(BALANCING, [("simulation.timestep", 1e-5), ("simulation.duration", 120.0)])
    assert "key 'simulation': settle_time + duration = 121 s" in error
    assert f"at most {MAX_STEPS}" in error
    for resolution, hint in ((1e-300, "finer than a float resolves"), (1e-14, "needs 45 halvings")):
        with pytest.raises(ScenarioError, match=hint):
            limits.find_limits(BALANCING, "contacts.mu", 0.3, 0.5, resolution)


_ALIAS_BOMB = "a: &a [x,x,x,x,x,x,x,x,x]\n" + "".join(
    f"{b}: &{b} [{', '.join([f'*{a}'] * 9)}]\n" for a, b in zip("abcdefgh", "bcdefghi", strict=True)
)


def test_huge_documents_and_values_give_short_errors(tmp_path: Path) -> None:
    """An alias bomb (each level repeats the one below nine times: 9^9 strings), a long value,
    and a file past the size limit (refused from its size alone, not read)."""
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(_ALIAS_BOMB)
    assert len(_ALIAS_BOMB) < 400
    error = _error(bomb)
    assert "expands to more than 100000 values" in error and len(error) < 300
    bomb.write_text("backends: [{backend: qp}]\nname: &n [[[[[[[[[[1]]]]]]]]]]\n")
    assert "must be a string" in _error(bomb)
    for key, value in (("simulation.cone", "x" * 100_000), ("name", [list(range(50))] * 50)):
        error = _error(BALANCING, [(key, value)])
        assert f"key '{key}': must be" in error and len(error) < 400
    big = tmp_path / "big.yaml"
    with open(big, "wb") as stream:
        stream.truncate(50 * 2**20)  # sparse: 50 MB that cost nothing to make
    error = _error(big)
    assert f"{big}: {50 * 2**20} bytes; a scenario file may hold at most {MAX_YAML_BYTES}" in error


def test_a_long_backend_label_gives_a_short_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_run: None
) -> None:
    """``--backend`` of ``run``/``compare`` and of ``limit`` (which selects in the scenario)."""
    label = "x" * 100_000
    out = str(tmp_path / "out")
    limit = ["limit", str(BALANCING), "--key", "contacts.mu", "--safe", "0.3", "--unsafe", "0.5"]
    for arguments in (["run", str(BALANCING), "--out", out], limit):
        assert main([*arguments, "--backend", label]) == 2
        error = capsys.readouterr().err
        assert error.startswith("wbc: error: ") and "xxx..." in error and len(error) < 400
    assert os.listdir(tmp_path) == []


def test_yaml_is_read_without_surprises(tmp_path: Path) -> None:
    """A duplicated key is an error naming the file, line and key; 1e-6 is a number; --set
    KEY= is refused; a directory, a loop of symbolic links or a dangling one is named as such."""
    path = tmp_path / "twice.yaml"
    path.write_text("backends: [{backend: qp}]\nsimulation: {duration: 1}\nsimulation: {}\n")
    assert _error(path) == (
        f"{path}: line 3: the key 'simulation' is given twice in one mapping (first on line "
        "2); remove one"
    )
    path.write_text("backends: [{backend: qp}]\ncontacts: {mu_z: 1e-2, fz_min: 5E0}\n")
    contacts = load_scenario(path).contacts
    assert (contacts.mu_z, contacts.fz_min) == (0.01, 5.0)
    assert parse_override("contacts.mu_z=1e-3") == ("contacts.mu_z", 0.001)
    assert parse_override("name='1e-3'") == ("name", "1e-3")
    with pytest.raises(ScenarioError, match=r"--set simulation.duration=: no value"):
        parse_override("simulation.duration=")
    assert parse_override("simulation.duration=null") == ("simulation.duration", None)
    assert "is a directory, not a scenario file" in _error(tmp_path)
    loop = tmp_path / "loop.yaml"
    loop.symlink_to(loop)
    assert f"cannot read the scenario file {loop}: Too many levels of symbolic links" in (
        _error(loop)
    )
    dangling = tmp_path / "dangling.yaml"
    dangling.symlink_to(tmp_path / "gone.yaml")
    assert "not found: " in _error(dangling) and "a symbolic link to a missing file" in (
        _error(dangling)
    )


def test_wbc_limit_checks_its_output_before_making_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_run: None
) -> None:
    out = tmp_path / "new" / "limits"
    common = ["limit", str(BALANCING), "--key", "contacts.mu", "--safe", "0.3", "--unsafe", "0.5"]
    assert main([*common, "--resolution", "1e-300", "--out", str(out)]) == 2
    assert "finer than a float resolves" in capsys.readouterr().err
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    assert main([*common, "--out", str(foreign)]) == 2
    assert "will not replace" in capsys.readouterr().err
    assert _listing(tmp_path) == ["mine", "mine/notes.txt"]


def test_mujoco_s_log_goes_into_the_output(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A run that diverges (a 1e12 N push) makes MuJoCo write its log: into the comparison,
    not into the current directory."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    push = "disturbances=[{link: chest, force: [1e12, 0, 0], start: 0.0, duration: 0.02}]"
    out = tmp_path / "out"
    assert main(["run", str(BALANCING), *TINY, "--set", push, "--out", str(out)]) == 0
    assert "diverged" in (out / "runs.csv").read_text()
    assert "Nan, Inf or huge value" in (out / "MUJOCO_LOG.TXT").read_text()
    assert os.listdir(work) == []
    capsys.readouterr()
