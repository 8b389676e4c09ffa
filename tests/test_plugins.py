"""Backends as plug-ins: by entry point (the example package), by module:Class, registered."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from wbc.backends import (
    Backend,
    WrenchDecision,
    WrenchRequest,
    backend_names,
    get_backend_class,
    make_backend,
    register_backend,
)
from wbc.cli import main
from wbc.exceptions import BackendNotFoundError
from wbc.tasks import MomentumReference, Task

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "wbc-example-backend"


class HoldMeasured(Backend):
    """Returns the measured wrenches (a stand-in for a user's backend)."""

    name = "hold_measured"

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        return WrenchDecision(request.measured.copy(), "measured")


class LowerCom(Task):
    """A user's task: a vertical momentum reference that takes the CoM ``drop`` m down."""

    def __init__(self, robot, drop: float, gain: float = 2.0) -> None:
        if not drop > 0.0:
            raise ValueError(f"drop must be > 0, got {drop!r}")
        self.robot, self.drop, self.gain = robot, float(drop), float(gain)
        self.reset()

    def reset(self) -> None:
        self.target: float | None = None

    def reference(self, state, references) -> MomentumReference:
        if self.target is None:
            self.target = float(state.com[2]) - self.drop
        momentum, rate = np.zeros(6), np.zeros(6)
        momentum[2] = state.mass * self.gain * (self.target - state.com[2])
        rate[2] = -state.mass * self.gain * state.com_velocity[2]  # its time derivative
        return MomentumReference(momentum=momentum, rate=rate, jerk=np.zeros(6))


class FailsAtOnce(HoldMeasured):
    """A user's backend that raises at its first step."""

    name = "fails_at_once"

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        raise ZeroDivisionError("a bug at the first step")


class ExplodingTask(Task):
    """A task whose constructor raises something no refusal would."""

    def __init__(self, robot) -> None:
        raise RuntimeError("boom in the constructor")


class Nameless(HoldMeasured):
    """A user's backend that forgot its ``name``."""

    name = ""


class NotABackend:
    """A class that does not derive from Backend."""


class Crashing(HoldMeasured):
    """A user's backend with a bug after some steps."""

    name = "crashing"

    def __init__(self) -> None:
        self.steps = 0

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        self.steps += 1
        if self.steps > 5:
            raise ZeroDivisionError("a bug in choose")
        return super().choose(request)


def test_the_example_plug_in_is_found_by_its_entry_point() -> None:
    pytest.importorskip("wbc_example_backend", reason="make setup installs it (pip install -e)")
    assert "minimum_norm" in backend_names()
    assert get_backend_class("minimum_norm").__module__ == "wbc_example_backend"


def test_the_example_plug_in_runs_through_wbc_compare(tmp_path: Path) -> None:
    pytest.importorskip("wbc_example_backend", reason="make setup installs it (pip install -e)")
    out = tmp_path / "plugin"
    status = main(
        [
            "compare",
            str(EXAMPLE / "balancing.yaml"),
            "--out",
            str(out),
            "--no-sensitivity",
            "--no-progress",
            "--set",
            "simulation.duration=0.5",
        ]
    )
    assert status == 0
    runs = pd.read_csv(out / "runs.csv")
    assert list(runs.backend_name) == ["qp", "minimum_norm"]
    assert (runs.outcome == "completed").all()
    log = pd.read_csv(out / "logs" / "plugin_balancing__minimum_norm.csv")
    # the plug-in labels its steps outside K, and the controller measured them
    outside = log.status == "outside K"
    assert (log.k_violation[outside] > 0).all() and (log.k_violation[~outside] == 0).all()


def test_a_module_class_path_needs_no_registration() -> None:
    backend = make_backend("tests.test_plugins:HoldMeasured")
    assert isinstance(backend, HoldMeasured)
    with pytest.raises(BackendNotFoundError, match="has no 'Missing'"):
        get_backend_class("tests.test_plugins:Missing")
    with pytest.raises(BackendNotFoundError, match="cannot be loaded"):
        get_backend_class("no_such_module_anywhere:Backend")
    with pytest.raises(
        BackendNotFoundError, match=r"not a subclass of wbc\.backends\.base\.Backend"
    ):
        get_backend_class("pathlib:Path")


def test_register_backend_refuses_a_taken_name() -> None:
    register_backend("hold_measured_test", HoldMeasured)
    assert make_backend("hold_measured_test").name == "hold_measured"
    register_backend("hold_measured_test", HoldMeasured)  # the same again is fine
    with pytest.raises(ValueError, match="is taken"):
        register_backend("qp", HoldMeasured)
    with pytest.raises(ValueError, match="non-empty and without ':'"):
        register_backend("a:b", HoldMeasured)


def test_entry_points_are_read_once_and_a_later_plug_in_is_still_found(monkeypatch) -> None:
    """parse_scenario asks the registry about every run: the installed packages' entry points
    are read once per process, and read again for a name they lacked, so a backend registered
    or a package installed after the first reading is still found."""
    from wbc.backends import registry
    from wbc.scenario import ScenarioError, parse_scenario

    readings = []
    installed: list[importlib.metadata.EntryPoint] = []  # packages installed meanwhile
    real = importlib.metadata.entry_points

    def entry_points(**selection):
        readings.append(selection)
        return [*real(**selection), *installed]

    path = Path(__file__).resolve().parents[1] / "scenarios" / "two_feet_balancing.yaml"

    def scenario(backend: str) -> dict:
        raw = yaml.safe_load(path.read_text())
        raw["backends"][0]["backend"] = backend
        return raw

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    registry._entry_points.cache_clear()
    try:
        for _ in range(3):
            parse_scenario(scenario("qp"), path)
        assert readings == [{"group": registry.ENTRY_POINT_GROUP}]  # once, not per run
        with pytest.raises(ScenarioError, match=r"must be one of .*got 'later_registered'"):
            parse_scenario(scenario("later_registered"), path)
        register_backend("later_registered", HoldMeasured)
        assert parse_scenario(scenario("later_registered"), path).backends[0].backend == (
            "later_registered"
        )
        installed.append(
            importlib.metadata.EntryPoint(
                "later_installed", "tests.test_plugins:HoldMeasured", registry.ENTRY_POINT_GROUP
            )
        )
        parse_scenario(scenario("later_installed"), path)
        assert get_backend_class("later_installed") is HoldMeasured
        assert "later_installed" in backend_names()
    finally:
        registry._entry_points.cache_clear()  # forget the installed-meanwhile entry point


def test_a_backend_by_path_is_labelled_by_its_class(tmp_path: Path) -> None:
    """A label names files, and a module:Class path is not a safe file name: without a label
    the run is labelled by the class."""
    from wbc.scenario import load_scenario

    path = tmp_path / "by_path.yaml"
    path.write_text("backends: [{backend: qp}, {backend: 'tests.test_plugins:HoldMeasured'}]\n")
    scenario = load_scenario(path)
    assert [run.label for run in scenario.backends] == ["qp", "HoldMeasured"]
    (run,) = scenario.with_backends(["HoldMeasured"]).backends
    assert run.backend == "tests.test_plugins:HoldMeasured"


def test_a_scenario_names_a_backend_by_path(tmp_path: Path) -> None:
    from wbc.scenario import ScenarioError, load_scenario

    text = (EXAMPLE / "balancing.yaml").read_text()
    good = tmp_path / "good.yaml"
    good.write_text(
        text.replace("backend: minimum_norm", "backend: tests.test_plugins:HoldMeasured")
    )
    scenario = load_scenario(good)
    assert scenario.backends[1].backend == "tests.test_plugins:HoldMeasured"
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("backend: minimum_norm", "backend: tests.test_plugins:Missing"))
    with pytest.raises(ScenarioError, match=r"backends\[1\].backend.*has no 'Missing'"):
        load_scenario(bad)
    typo = tmp_path / "typo.yaml"
    typo.write_text(text.replace("backend: minimum_norm", "backend: minimum-norm"))
    with pytest.raises(ScenarioError, match="or a module:Class path"):
        load_scenario(typo)


@pytest.mark.parametrize(
    ("backend", "key", "message"),
    [
        ("tests.test_plugins:Nameless", "backend", "Nameless has no class attribute 'name'"),
        (
            "tests.test_plugins:NotABackend",
            "backend",
            "not a subclass of wbc.backends.base.Backend",
        ),
        ("no_such_module:Backend", "backend", "check the module path"),
        ("qp", "options", "solver"),
    ],
)
def test_a_bad_backend_is_refused_at_the_key_that_is_wrong(
    tmp_path: Path, backend: str, key: str, message: str
) -> None:
    """The class is looked up first (a wrong path or class names ``backend``), then built
    with its options (a bad option names ``options``)."""
    from wbc.scenario import ScenarioError, load_scenario

    path = tmp_path / "bad.yaml"
    options = "{solver: no_such_solver}" if key == "options" else "{}"
    path.write_text(f"backends: [{{backend: '{backend}', label: mine, options: {options}}}]\n")
    with pytest.raises(ScenarioError, match=rf"backends\[0\]\.{key}': .*{message}"):
        load_scenario(path)


def test_a_backend_that_raises_ends_its_run_only(tmp_path: Path) -> None:
    """An exception of a plug-in's choose() labels its run ``error`` with the exception, and
    the other runs of the compare complete and are written."""
    path = tmp_path / "crash.yaml"
    path.write_text(
        "simulation: {duration: 0.3}\n"
        "backends: [{backend: qp}, {backend: 'tests.test_plugins:Crashing', label: crashing}]\n"
    )
    out = tmp_path / "out"
    options = ["--out", str(out), "--no-sensitivity", "--no-progress", "--no-video"]
    assert main(["compare", str(path), *options]) == 0
    runs = pd.read_csv(out / "runs.csv").set_index("backend")  # by label
    assert runs.loc["qp", "outcome"] == "completed"
    assert runs.loc["crashing", "outcome"] == "error"
    reason = runs.loc["crashing", "outcome_reason"]
    assert reason == "ZeroDivisionError in the controller: a bug in choose"


def test_a_scenarios_own_task_acts_on_every_backend(tmp_path: Path) -> None:
    """``controller.tasks`` adds a user's task to every run. Its vertical momentum reference
    ``m k (z_t - z)`` takes the CoM down with every backend: with the QP and SOCP to the
    equilibrium of the momentum task's PD, ``Kp (z - z_d) = Kd k (z_t - z)``, i.e. a drop of
    ``Kd k / (Kp + Kd k)`` of the task's; the jerk law tracks the momentum reference itself."""
    from wbc.scenario import load_scenario
    from wbc.sim.outcome import FAILED
    from wbc.sim.runner import run_backend
    from wbc.tasks import MomentumGains

    drop, gain = 0.03, 5.0
    runs = "backends: [{backend: qp}, {backend: socp}, {backend: jerk}]\n"
    task = f"{{task: 'tests.test_plugins:LowerCom', options: {{drop: {drop}, gain: {gain}}}}}"
    heights = {}
    for name, controller in (("plain", ""), ("lowered", f"controller: {{tasks: [{task}]}}\n")):
        path = tmp_path / f"{name}.yaml"
        path.write_text("simulation: {duration: 3.0}\n" + runs + controller)
        scenario = load_scenario(path)
        for run in scenario.backends:
            result = run_backend(scenario, run)
            assert result.outcome not in FAILED, (name, run.label, result.outcome_reason)
            heights[name, run.label] = result.log["com_z"].iloc[-1]
    gains = MomentumGains()
    kp, kd = gains.kp_com[2], gains.kd_com[2]
    expected = drop * kd * gain / (kp + kd * gain)
    for label in ("qp", "socp"):
        lowered = heights["plain", label] - heights["lowered", label]
        assert lowered == pytest.approx(expected, rel=0.25), label
    assert heights["plain", "jerk"] - heights["lowered", "jerk"] > drop / 2


@pytest.mark.parametrize(
    ("entry", "key", "message"),
    [
        ("{task: 'tests.test_plugins:Missing'}", "task", "has no 'Missing'"),
        ("{task: 'tests.test_plugins:HoldMeasured'}", "task", "not a subclass of wbc.tasks"),
        ("{task: 'lower_com'}", "task", "must be a module:Class path"),
        ("{task: 'tests.test_plugins:LowerCom'}", "options", "missing 1 required"),
        ("{task: 'tests.test_plugins:LowerCom', options: {drop: -1}}", "options", "drop must"),
        ("{task: 'tests.test_plugins:LowerCom', option: {}}", "option", "unknown key"),
    ],
)
def test_a_bad_task_is_refused_at_load(tmp_path: Path, entry: str, key: str, message: str) -> None:
    from wbc.scenario import ScenarioError, load_scenario

    path = tmp_path / "bad.yaml"
    path.write_text(f"backends: [{{backend: qp}}]\ncontroller: {{tasks: [{entry}]}}\n")
    with pytest.raises(ScenarioError, match=rf"controller\.tasks\[0\].*{message}") as caught:
        load_scenario(path)
    assert f"tasks[0].{key}" in str(caught.value) or key == "option"


def test_a_compare_whose_every_run_fails_at_once_is_written(tmp_path: Path) -> None:
    """No run logged a step: the tables have their headers and no rows, the report says
    ``error`` for each run, and the command succeeds (the input was valid)."""
    path = tmp_path / "crash.yaml"
    path.write_text(
        "simulation: {duration: 0.3}\n"
        "backends: [{backend: 'tests.test_plugins:FailsAtOnce', label: first},"
        " {backend: 'tests.test_plugins:FailsAtOnce', label: second}]\n"
    )
    out = tmp_path / "out"
    options = ["--out", str(out), "--no-sensitivity", "--no-progress", "--no-video"]
    assert main(["compare", str(path), *options]) == 0
    runs = pd.read_csv(out / "runs.csv").set_index("backend")
    assert list(runs["outcome"]) == ["error", "error"]
    assert set(runs["outcome_reason"]) == {
        "ZeroDivisionError in the controller: a bug at the first step"
    }
    assert pd.read_csv(out / "metrics_by_phase.csv").empty
    page = (out / "index.html").read_text()
    assert "ZeroDivisionError in the controller" in page


def test_a_broken_plug_in_module_or_constructor_is_refused_at_load(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from wbc.scenario import ScenarioError, load_scenario

    (tmp_path / "broken_module.py").write_text("def x(:\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    cases = {
        "controller: {tasks: [{task: 'broken_module:Task'}]}\nbackends: [{backend: qp}]\n": (
            r"controller\.tasks\[0\]\.task': task 'broken_module:Task': importing "
            r"'broken_module' raised SyntaxError"
        ),
        "backends: [{backend: 'broken_module:Backend'}]\n": (
            r"backends\[0\]\.backend': .*importing 'broken_module' raised SyntaxError"
        ),
        "controller: {tasks: [{task: 'tests.test_plugins:ExplodingTask'}]}\n"
        "backends: [{backend: qp}]\n": (
            r"controller\.tasks\[0\]\.options': RuntimeError: boom in the constructor"
        ),
    }
    for i, (text, message) in enumerate(cases.items()):
        path = tmp_path / f"case{i}.yaml"
        path.write_text(text)
        with pytest.raises(ScenarioError, match=message):
            load_scenario(path)


def test_wbc_backends_says_which_backends_cannot_be_used(monkeypatch, capsys) -> None:
    """An entry point whose class does not load, and one a built-in name takes, are listed
    with why, so that a user sees it before a scenario asks for them."""
    from wbc.backends import registry

    real = importlib.metadata.entry_points
    extra = [
        importlib.metadata.EntryPoint("broken_plugin", "no_such_module:Backend", "wbc.backends"),
        importlib.metadata.EntryPoint("qp", "tests.test_plugins:HoldMeasured", "wbc.backends"),
    ]

    def entry_points(**selection):
        found = list(real(**selection))
        return [*found, *extra] if selection.get("group") == "wbc.backends" else found

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    registry._entry_points.cache_clear()
    try:
        assert main(["backends"]) == 0
    finally:
        registry._entry_points.cache_clear()
    out = capsys.readouterr().out
    assert "broken_plugin: cannot be used: backend 'broken_plugin' cannot be loaded" in out
    assert "entry point qp = tests.test_plugins:HoldMeasured: never used" in out
    assert "  qp: cannot be used" not in out and "  socp: cannot be used" not in out
