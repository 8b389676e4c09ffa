"""The command line: --version, --backend by label, progress ("run k of N", ETA), --quiet and
the summary of the expected warnings."""

from __future__ import annotations

import io
from importlib.metadata import version
from pathlib import Path

import pandas as pd
import pytest

from tests.comparisons import SCENARIOS, tiny_switching
from wbc.cli import _warnings_summary, main
from wbc.progress import Progress, format_duration
from wbc.scenario import ScenarioError, load_scenario


def test_version_comes_from_the_package_metadata(capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"wbc {version('wbc')}"


def test_backend_selects_by_label_only() -> None:
    scenario = load_scenario(SCENARIOS / "low_friction.yaml")
    assert [r.label for r in scenario.with_backends(["qp_4facets"]).backends] == ["qp_4facets"]
    with pytest.raises(ScenarioError, match="no run labelled 'qp'; labels: qp_12facets, "):
        scenario.with_backends(["qp"])  # a backend name, not a label


def test_an_unknown_label_is_an_error_listing_the_labels(tmp_path: Path, capsys) -> None:
    out = tmp_path / "never"
    arguments = ["compare", str(SCENARIOS / "low_friction.yaml"), str(tiny_switching(tmp_path))]
    assert main([*arguments, "--backend", "qp_3facets", "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.startswith("wbc: error: --backend 'qp_3facets': no run of the scenarios has")
    assert "labels: qp_12facets, qp_4facets, socp, qp, jerk, jerk_radial" in error
    assert not out.exists()


def test_progress_counts_runs_and_estimates_the_time_left() -> None:
    stream = io.StringIO()
    progress = Progress(3, "run", weights=[1.0, 1.0, 2.0], enabled=True, stream=stream)
    progress.start("a")
    progress.start("b")  # a is done
    progress.done()
    progress.start("c")
    lines = stream.getvalue().splitlines()
    assert lines[0] == "run 1 of 3: a"
    assert lines[1].startswith("run 2 of 3: b (ETA ") and lines[2].startswith("run 3 of 3: c (")
    assert progress.eta() is not None and progress.eta() >= 0.0
    silent = io.StringIO()  # not a terminal, not asked
    Progress(2, "run", stream=silent).start("a")
    assert silent.getvalue() == ""
    assert format_duration(42) == "42 s" and format_duration(185) == "3 min 5 s"


def _short_run(tmp_path: Path, *options: str) -> list[str]:
    scenario = tiny_switching(tmp_path)
    out = tmp_path / "run"
    return ["run", str(scenario), "--backend", "qp", "--no-video", "--out", str(out), *options]


def test_quiet_prints_nothing_on_stderr(tmp_path: Path, capsys) -> None:
    arguments = _short_run(tmp_path, "--set", "simulation.duration=0.2", "--quiet", "--progress")
    assert main(arguments) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert captured.out.startswith("report: ")


def test_progress_when_asked(tmp_path: Path, capsys) -> None:
    assert main(_short_run(tmp_path, "--set", "simulation.duration=0.2", "--progress")) == 0
    error = capsys.readouterr().err
    assert "run 1 of 1: tiny_switching/qp" in error
    assert "report 1 of 1: tiny_switching" in error


def test_the_expected_warnings_are_counted_with_where_to_look(tmp_path: Path, capsys) -> None:
    pd.DataFrame(
        {
            "backend": ["qp", "socp", "jerk", "jerk_radial"],
            "outcome": ["completed", "fell", "collapsed at 2 s: CoM low", "degraded"],
            "outcome_reason": ["", "CoM at 0.69 of its initial height", "", "joint errors"],
            "fallback_steps": [3, 0, 4, 0],
            "saturated_steps": [0, 0, 0, 12],
            "events": [
                "first fallback at 2.1 s: infeasible",
                "",
                "MuJoCo warned BADQACC (1x)",
                "state machine timeout in return",
            ],
        }
    ).to_csv(tmp_path / "runs.csv", index=False)
    _warnings_summary(tmp_path)
    error = capsys.readouterr().err.splitlines()
    assert error[0] == "warnings (expected; -v logs each one):"
    assert error[1] == (
        "  2 runs used a solver fallback (7 steps in all): runs.csv 'fallback_steps' and "
        "'events' (the first one's reason)"
    )
    assert error[2] == "  1 runs saturated a torque (12 steps in all): runs.csv 'saturated_steps'"
    assert error[3] == (
        "  2 runs did not complete (1 fell, 1 collapsed): runs.csv 'outcome', "
        "'outcome_time_s', 'outcome_reason'"
    )
    assert error[4] == "  1 runs completed degraded: runs.csv 'outcome_reason'"
    assert error[5] == "  1 runs hit a state-machine timeout: runs.csv 'events'"
    assert error[6] == "  1 runs had MuJoCo warnings: runs.csv 'events', MUJOCO_LOG.TXT"
    assert len(error) == 7


@pytest.mark.parametrize("verbose", [[], ["-v"]], ids=["summary", "verbose"])
def test_a_failed_run_is_counted_at_the_end_and_logged_only_with_v(
    tmp_path: Path, capfd: pytest.CaptureFixture[str], verbose: list[str]
) -> None:
    """A push far past every backend's limit (200 N): the workers of --jobs 2 log as the
    command does, so their runs' falls are in the summary, and one by one only with -v."""
    push = "disturbances=[{link: chest, force: [-200, 0, 0], start: 0.3, duration: 0.2}]"
    arguments = [*verbose, "run", str(SCENARIOS / "push_backward_30N.yaml"), "--no-video"]
    arguments += ["--backend", "qp", "--backend", "jerk", "--jobs", "2", "--no-progress"]
    arguments += ["--set", "simulation.duration=2", "--set", push, "--out", str(tmp_path / "o")]
    assert main(arguments) == 0
    error = capfd.readouterr().err
    runs = pd.read_csv(tmp_path / "o" / "runs.csv", keep_default_na=False)
    assert all(runs["outcome"].isin(["fell", "collapsed"])), runs
    counts = runs["outcome"].value_counts()
    kinds = ", ".join(f"{n} {label}" for label, n in counts.items())
    assert f"  2 runs did not complete ({kinds}): runs.csv 'outcome', " in error
    for run in runs.itertuples():
        line = f"{run.scenario}/{run.backend}: {run.outcome} at {run.outcome_time_s:.3f} s"
        assert (line in error) == bool(verbose), error
