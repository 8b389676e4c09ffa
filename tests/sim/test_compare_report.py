"""`wbc compare` end to end on a tiny scenario: files, report content, failures."""

from __future__ import annotations

import os
import re
import shutil
import stat
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from tests.comparisons import SCENARIOS, tiny_switching
from wbc.cli import main
from wbc.outputs import ResumableDirectory
from wbc.report.compare import near_cone, write_compare_report
from wbc.scenario import load_scenario


@pytest.fixture(scope="module")
def comparison(tiny_comparison: Path) -> Path:
    return tiny_comparison


def test_directory_layout(comparison: Path) -> None:
    for name in ("metrics.csv", "metrics_by_phase.csv", "metrics_events.csv", "runs.csv"):
        assert (comparison / name).is_file(), name
    assert (comparison / "index.html").is_file()
    for label in ("qp", "socp", "jerk", "jerk_radial"):
        assert (comparison / "logs" / f"tiny_switching__{label}.csv").is_file()
        log = pd.read_csv(comparison / "logs" / f"tiny_switching__{label}.csv")
        states = np.load(comparison / "logs" / f"tiny_switching__{label}.npz")
        np.testing.assert_array_equal(states["time"], log["time"])
        assert states["qpos"].shape == (len(log), 30)  # free joint 7 + 23 joints
        np.testing.assert_allclose(states["qpos"][:, 2], log["base_z"], atol=1e-12)
    assert (comparison / "scenarios" / "tiny_switching.yaml").is_file()
    assert not list(comparison.parent.glob(".out.*")), "staging directory left behind"
    # as any new file or directory of the user (the staging directory began private)
    umask = os.umask(0)
    os.umask(umask)
    for path in [comparison, *comparison.rglob("*")]:
        expected = (0o777 if path.is_dir() else 0o666) & ~umask
        assert stat.S_IMODE(path.stat().st_mode) == expected, path


def test_metrics_table(comparison: Path) -> None:
    metrics = pd.read_csv(comparison / "metrics.csv")
    assert list(metrics["backend"]) == ["qp", "socp", "jerk", "jerk_radial"]
    for column in (
        "scenario",
        "backend",
        "fell",
        "left_cmd_max_event_change_N",
        "momentum_linear_rms_kgm_per_s",
        "com_error_rms_m",
        "com_offset_end_x_m",
        "step_time_p99_us",
        "fallbacks",
    ):
        assert column in metrics.columns, column
    assert (metrics["switches"] >= 1).all(), "the tiny scenario must reach one-foot support"
    phases = pd.read_csv(comparison / "logs" / "tiny_switching__qp.csv")["phase"].unique()
    assert "one_foot" in phases


def test_runs_table_states_each_law_s_slowest_pole(comparison: Path) -> None:
    """From the gains of the recorded scenario: the QP's and SOCP's momentum task, the jerk's
    own law with its real pole in (-1, 0) 1/s."""
    runs = pd.read_csv(comparison / "runs.csv").set_index("backend")
    scenario = load_scenario(comparison / "scenarios" / "tiny_switching.yaml")
    kp, kd = (np.asarray(scenario.momentum_gains[k], dtype=float)[0] for k in ("kp_com", "kd_com"))
    task = np.roots([1.0, kd, kp]).real.max()
    assert runs.loc["qp", "slowest_pole_x_per_s"] == pytest.approx(task)
    assert runs.loc["socp", "slowest_pole_x_per_s"] == pytest.approx(task)
    for label in ("jerk", "jerk_radial"):
        assert -1.0 < runs.loc[label, "slowest_pole_x_per_s"] < 0.0


def test_report_has_every_figure_and_the_metrics(comparison: Path) -> None:
    html = (comparison / "index.html").read_text()
    metrics = pd.read_csv(comparison / "metrics.csv")
    near = near_cone(metrics)
    # event zoom, left + right wrench norms, momentum, posture, CoP traces; friction use when
    # near the cone
    assert html.count("<img") == 6 + near
    assert ("Commanded friction use" in html) == near
    uses = "; ".join(f"{r.backend} {r.max_cmd_friction_use:.3f}" for r in metrics.itertuples())
    assert (f"(1: on the exact cone): {uses}." in html) == near
    for caption in ("Fig. 3-like", "Fig. 4-like", "Fig. 5-like", "Measured CoP"):
        assert caption in html
    assert "momentum_linear_rms_kgm_per_s" in html
    assert "tiny_switching</b> — " in html  # the verdict row
    assert "lift-off of right: smallest change of the commanded right-foot force over 20 ms" in html
    assert "Normal forces ±0.5 s around each contact event" in html
    metrics = pd.read_csv(comparison / "metrics.csv")
    sentence = "CoM offset from its reference over the last second (x, y, z), runs that completed: "
    shown = "; ".join(
        f"{r.backend} ({100 * r.com_offset_end_x_m:+.2f}, {100 * r.com_offset_end_y_m:+.2f}, "
        f"{100 * r.com_offset_end_z_m:+.2f} cm)"
        for r in metrics.itertuples()
        if not r.fell
    )
    assert sentence + shown + "." in html
    assert "inscribed" in html.lower()
    assert "Wrench parametrisation coverage (Lemma 1)" in html
    assert "Tangential map radial" in html
    assert "http://" not in html and "https://" not in html


@pytest.fixture(scope="module")
def push_comparison(tmp_path_factory) -> Path:
    """push_recovery cut to one 20 N push at 1 s, qp and jerk."""
    tmp = tmp_path_factory.mktemp("push")
    out = tmp / "out"
    arguments = [
        "compare",
        str(SCENARIOS / "push_recovery.yaml"),
        "--out",
        str(out),
        "--no-progress",
        "--no-sensitivity",
        "--no-video",
        "--backend",
        "qp",
        "--backend",
        "jerk",
        "--set",
        "simulation.duration=3.0",
        "--set",
        "disturbances=[{link: chest, force: [20, 0, 0], start: 1.0, duration: 0.2, "
        "profile: half_sine}]",
    ]
    assert main(arguments) == 0
    return out


def test_a_push_gets_its_linear_loop_sentence_and_figure(push_comparison: Path) -> None:
    html = (push_comparison / "index.html").read_text()
    # the five figures of every scenario, plus the push response
    assert html.count("<img") == 6
    assert "MuJoCo (lines) and the linear momentum loop of each run" in html
    found = re.search(
        r"push_recovery: largest CoM excursion along x that each run.{1,6}s linear momentum "
        r"loop predicts .*?: qp ([0-9.]+) cm, left by ([0-9]+)%; jerk ([0-9.]+) cm, left by "
        r"([0-9]+)%\.",
        html,
    )
    assert found, "the push sentence is missing"
    assert "No video of push_recovery: the comparison was made without videos" in html
    qp_peak, qp_left, jerk_peak, jerk_left = (float(g) for g in found.groups())
    # the 20 N push of tests/sim/test_push_response.py: both runs stay on their loops
    assert qp_peak == pytest.approx(0.38, abs=0.02) and jerk_peak == pytest.approx(1.89, abs=0.05)
    assert qp_left <= 5 and jerk_left <= 5


def test_a_recorded_scenario_this_version_cannot_read_is_named(
    push_comparison: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(push_comparison, copy)
    recorded = copy / "scenarios" / "push_recovery.yaml"
    recorded.write_text(recorded.read_text().replace("duration:", "duraton:", 1))
    html = write_compare_report(copy).read_text()
    assert "push_recovery: no linear-loop prediction of its pushes: " in html
    assert "key &#x27;simulation.duraton&#x27;: unknown key" in html
    assert html.count("<img") == 5


def test_report_regenerates(comparison: Path) -> None:
    before = (comparison / "index.html").read_text()
    write_compare_report(comparison)
    after = (comparison / "index.html").read_text()
    assert after.count("<img") == before.count("<img")


def test_a_comparison_without_the_events_file_gets_them_from_its_logs(
    comparison: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(comparison, copy)
    (copy / "metrics_events.csv").unlink()
    html = write_compare_report(copy).read_text()
    assert "lift-off of right: smallest change of the commanded right-foot force" in html
    assert "n/a: no contact switch" not in html


def test_bad_scenario_runs_nothing_and_writes_nothing(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"backends": [{"backend": "qp"}], "simulaton": {}}))
    out = tmp_path / "never"
    assert main(["compare", str(bad), "--out", str(out)]) == 2
    assert "key 'simulaton'" in capsys.readouterr().err
    assert not out.exists()
    assert not list(tmp_path.glob(".never.*"))


def test_two_scenarios_of_one_name_run_nothing_and_write_nothing(tmp_path: Path, capsys) -> None:
    first = tiny_switching(tmp_path)
    second = tmp_path / "copy.yaml"
    second.write_text(first.read_text())  # same 'name:' inside
    out = tmp_path / "never"
    assert main(["compare", str(first), str(second), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert f"{second}: key 'name'" in error and str(first) in error
    assert not out.exists()
    assert not list(tmp_path.glob(".never.*"))


def test_report_of_a_non_comparison_directory(tmp_path: Path, capsys) -> None:
    assert main(["report", str(tmp_path)]) == 2
    assert "not a comparison directory" in capsys.readouterr().err


def test_report_shows_the_backend_sensitivity(comparison: Path, tmp_path: Path) -> None:
    import shutil

    from wbc.compare import SENSITIVITY_TABLE
    from wbc.sensitivity.icub import icub_backend_sensitivity, write_compare_table

    copy = tmp_path / "copy"
    shutil.copytree(comparison, copy)
    table = icub_backend_sensitivity(backends=("qp",), xi=[-0.05, 0.0, 0.05])
    table.to_csv(copy / SENSITIVITY_TABLE, index=False)
    write_compare_table(copy, table)
    html = write_compare_report(copy).read_text()
    assert "CoP sensitivity per backend" in html
    metrics = pd.read_csv(copy / "metrics.csv")
    assert html.count("<img") == 7 + near_cone(metrics)


def test_parallel_runs_give_the_same_results(comparison: Path, tmp_path: Path) -> None:
    """``--jobs 2``: the same logs (timing columns aside), in the same order; written over an
    earlier comparison, which is replaced as a whole."""
    import shutil

    out = tmp_path / "parallel"
    shutil.copytree(comparison, out)
    with ResumableDirectory(out, "comparison") as earlier:  # a log of an earlier comparison
        earlier.write("logs/stale__qp.csv", "from an earlier comparison")
    scenario = tiny_switching(tmp_path)
    arguments = ["compare", str(scenario), "--out", str(out), "--no-progress", "--jobs", "2"]
    assert main([*arguments, "--no-sensitivity", "--no-video"]) == 0
    timing = {"dynamics_time", "build_time", "solve_time", "torque_time", "total_time"}
    for log in sorted((comparison / "logs").glob("*.csv")):
        serial, parallel = pd.read_csv(log), pd.read_csv(out / "logs" / log.name)
        columns = [c for c in serial.columns if c not in timing]
        pd.testing.assert_frame_equal(serial[columns], parallel[columns])
    runs = pd.read_csv(out / "runs.csv")
    assert list(runs["backend"]) == list(pd.read_csv(comparison / "runs.csv")["backend"])
    assert set(runs["parallel_runs"]) == {2}
    assert not (out / "logs" / "stale__qp.csv").exists()


@pytest.mark.parametrize("content", ["notes.txt", "metrics.csv"])
def test_a_directory_of_other_files_is_not_replaced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str
) -> None:
    """Only an empty directory or one wbc wrote (its manifest lists every entry) is replaced:
    ``--out ~`` must not erase a home, nor a file named like a comparison's."""
    out = tmp_path / "papers"
    out.mkdir()
    (out / content).write_text("keep me")
    scenario = tiny_switching(tmp_path)
    assert main(["compare", str(scenario), "--out", str(out), "--no-progress"]) == 2
    error = capsys.readouterr().err
    assert f"will not replace {out}: it is not empty and no wbc command wrote it" in error
    assert [p.name for p in out.iterdir()] == [content]
    assert (out / content).read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["papers", scenario.name]


def test_jobs_must_be_positive(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit):
        main(
            ["compare", str(tiny_switching(tmp_path)), "--out", str(tmp_path / "o"), "--jobs", "0"]
        )
    assert "must be >= 1" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_set_changes_the_run_and_the_record(tmp_path: Path, capsys) -> None:
    scenario = tiny_switching(tmp_path)
    out = tmp_path / "set"
    common = ["run", str(scenario), "--backend", "qp", "--no-progress", "--no-video"]
    common += ["--out", str(out)]
    bad = [*common, "--set", "simulation.duraton=0.5"]
    assert main(bad) == 2
    assert "key 'simulation.duraton': unknown key" in capsys.readouterr().err
    assert not out.exists()
    assert main([*common, "--set", "simulation.duration=0.5", "--set", "name=tiny_half"]) == 0
    log = pd.read_csv(out / "logs" / "tiny_half__qp.csv")
    assert len(log) == 50  # 0.5 s at 100 Hz
    recorded = (out / "scenarios" / "tiny_half.yaml").read_text()
    assert recorded.startswith(f'# {scenario} with --set simulation.duration=0.5, name="tiny_half"')
    assert yaml.safe_load(recorded)["simulation"]["duration"] == 0.5


def test_near_cone_is_a_run_within_ten_percent_of_the_cone() -> None:
    assert near_cone(pd.DataFrame({"max_cmd_friction_use": [0.5, 0.95]}))
    assert not near_cone(pd.DataFrame({"max_cmd_friction_use": [0.5, 0.9, float("nan")]}))
    assert not near_cone(pd.DataFrame({"backend": ["qp"]}))  # a table from before the metric
