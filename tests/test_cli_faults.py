"""The ``wbc`` command under faults, as a user meets them: real processes, real signals, real
file permissions (as a plain file owner, also when the suite runs as root), a full disk. Each
ends in ``wbc: error: ...`` naming the path with exit status 2, or in 130 / 143 for SIGINT /
SIGTERM, never in a traceback; the earlier comparison is left as it was, no staging directory
is left beside it, and no worker process outlives the command."""

from __future__ import annotations

import os
import resource
import shutil
import signal
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import wbc.compare
from tests.commands import (
    BALANCING,
    TINY,
    alive,
    as_file_owner,
    children,
    command,
    command_line,
    long_run,
    run,
    staging_dirs,
    start,
    wait_for,
)
from wbc.cli import main


@pytest.fixture(scope="module")
def earlier(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A comparison written by ``wbc run`` (one 50 ms run)."""
    out = tmp_path_factory.mktemp("earlier") / "out"
    assert main(["run", str(BALANCING), *TINY, "--out", str(out)]) == 0
    return out


def _copy(earlier: Path, tmp_path: Path) -> tuple[Path, dict[str, bytes]]:
    """A copy of the earlier comparison (its manifest too) and its content."""
    out = tmp_path / "out"
    shutil.copytree(earlier, out)
    return out, _content(out)


def _content(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): b"/" if p.is_dir() else p.read_bytes()
        for p in sorted(root.rglob("*"))
    }


def _no_traceback(stderr: str) -> None:
    assert "Traceback" not in stderr, stderr


@pytest.fixture
def no_run(monkeypatch: pytest.MonkeyPatch) -> None:
    def run_backend(*args, **kwargs):
        raise AssertionError("a closed loop ran")

    monkeypatch.setattr(wbc.compare, "run_backend", run_backend)


def test_a_read_only_subdirectory_stops_the_replacement_before_any_run(
    earlier: Path, tmp_path: Path
) -> None:
    """As the owner of a comparison whose logs/ is read-only: its files could not be removed,
    so the replacement is refused before any run, and nothing of it is lost."""
    out, before = _copy(earlier, tmp_path)
    (out / "logs").chmod(0o555)
    try:
        done = run(command("run", BALANCING, *TINY, "--out", out), **as_file_owner())
    finally:
        (out / "logs").chmod(0o755)
    assert done.returncode == 2, done.stderr
    assert f"wbc: error: will not replace {out}: {out / 'logs'} is not writable" in done.stderr
    assert _content(out) == before
    assert not staging_dirs(out)


def test_an_unwritable_symbolic_or_dangling_out_fails_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_run: None
) -> None:
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    for name in ("link", "dangling"):
        assert main(["run", str(BALANCING), *TINY, "--out", str(tmp_path / name)]) == 2
        assert f"will not write to {tmp_path / name}: it is a symbolic link" in (
            capsys.readouterr().err
        )
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    done = run(command("run", BALANCING, *TINY, "--out", locked / "out"), **as_file_owner())
    assert done.returncode == 2, done.stderr
    assert f"wbc: error: cannot lock the output directory {locked / 'out'}" in done.stderr
    assert "Permission denied" in done.stderr
    assert sorted(os.listdir(tmp_path)) == ["dangling", "link", "locked", "real"]
    assert os.listdir(real) == os.listdir(locked) == []


def test_undecodable_and_unreadable_files_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_run: None
) -> None:
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(b"description: d\xe9j\xe0 vu\nbackends: [{backend: qp}]\n")
    assert main(["run", str(latin), "--out", str(tmp_path / "o")]) == 2
    assert f"wbc: error: {latin}: not UTF-8 text (byte 0xe9 on line 1)" in capsys.readouterr().err
    robot = tmp_path / "robot.yaml"
    robot.write_bytes(b"robot: iCubGazeboV2_5 # \xff\n")
    scenario = tmp_path / "custom.yaml"
    scenario.write_text("robot: robot.yaml\nbackends: [{backend: qp}]\n")
    assert main(["run", str(scenario), "--out", str(tmp_path / "o")]) == 2
    assert f"{scenario}: key 'robot': {robot}: not UTF-8 text" in capsys.readouterr().err
    secret = tmp_path / "secret.yaml"
    shutil.copy(BALANCING, secret)
    secret.chmod(0o000)
    done = run(command("run", secret, *TINY, "--out", tmp_path / "o"), **as_file_owner())
    assert done.returncode == 2, done.stderr
    assert f"wbc: error: cannot read the scenario file {secret}: Permission denied" in (done.stderr)
    assert not (tmp_path / "o").exists()


def test_a_full_disk_leaves_the_earlier_comparison(earlier: Path, tmp_path: Path) -> None:
    """Files larger than 64 kB cannot be written (the file-size limit gives the error a full
    disk gives to a write: an OSError in the middle of the comparison's files)."""
    out, before = _copy(earlier, tmp_path)

    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (2**16, 2**16))

    done = run(command("run", BALANCING, *TINY, "--out", out), preexec_fn=small_files)
    assert done.returncode == 2, done.stderr
    assert f"wbc: error: cannot write the output directory {out} (left as it was):" in (done.stderr)
    assert "File too large" in done.stderr
    _no_traceback(done.stderr)
    assert _content(out) == before
    assert not staging_dirs(out)


def _set(path: Path, column: str, value: str) -> None:
    table = pd.read_csv(path)
    table[column] = value
    table.to_csv(path, index=False)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda out: (out / "runs.csv").unlink(), "runs.csv is missing"),
        (lambda out: (out / "metrics.csv").write_text(""), "metrics.csv is empty"),
        (lambda out: (out / "metrics.csv").write_bytes(b"\x89PNG\r\n\x1a\n\xff"), "metrics.csv"),
        (lambda out: (out / "metrics.csv").write_text("a,b\n1,2\n"), "no column scenario"),
        (lambda out: _set(out / "metrics.csv", "torque_rms_Nm", "lots"), "holds text, not num"),
        (lambda out: (out / "wbc-manifest.json").unlink(), "is not a comparison directory"),
    ],
    ids=["no runs.csv", "empty metrics", "binary metrics", "foreign table", "text", "no manifest"],
)
@pytest.mark.parametrize("video", [[], ["--video"]], ids=["", "video"])
def test_the_report_of_a_damaged_directory_names_the_file(
    earlier: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    damage,
    message: str,
    video: list[str],
) -> None:
    out, _ = _copy(earlier, tmp_path)
    damage(out)
    before = _content(out)
    assert main(["report", str(out), *video]) == 2  # with --video: before any rendering
    error = capsys.readouterr().err
    assert error.startswith("wbc: error: ") and message in error and str(out) in error
    assert _content(out) == before


def test_the_report_rewrites_index_html_in_place(earlier: Path, tmp_path: Path) -> None:
    out, before = _copy(earlier, tmp_path)
    (out / "index.html").unlink()
    assert main(["report", str(out)]) == 0
    assert set(_content(out)) == set(before)


@pytest.mark.parametrize(
    ("stop", "status", "jobs"),
    [(signal.SIGINT, 130, "1"), (signal.SIGTERM, 143, "2")],
    ids=["SIGINT", "SIGTERM-jobs2"],
)
def test_a_signal_stops_the_runs_and_their_workers_at_once(
    earlier: Path, tmp_path: Path, stop: signal.Signals, status: int, jobs: str
) -> None:
    """Sent while the runs go on (two 30 s scenarios' worth, several seconds of work): the
    command and its workers are gone, no traceback, no staging, the earlier comparison as it
    was. The bound on the wait only guards against a hang (it took 10-15 s when the workers'
    runs were waited for)."""
    out, before = _copy(earlier, tmp_path)
    process = start(command("run", BALANCING, *long_run(30), "--jobs", jobs, "--out", out))
    wait_for(lambda: staging_dirs(out) or process.poll() is not None, "the staging directory")
    wait_for(lambda: len(children(process.pid)) >= int(jobs) or jobs == "1", "the workers")
    time.sleep(1.0)  # into the runs
    helpers = children(process.pid)  # the workers, and multiprocessing's resource tracker
    workers = [pid for pid in helpers if "spawn_main" in command_line(pid)]
    assert len(workers) == (2 if jobs == "2" else 0)
    assert process.poll() is None, process.communicate()
    process.send_signal(stop)
    _, stderr = process.communicate(timeout=10)
    assert process.returncode == status, stderr
    assert stderr.strip().endswith(f"({stop.name})"), stderr
    _no_traceback(stderr)
    assert not [pid for pid in workers if alive(pid)]  # stopped before the command ended
    wait_for(lambda: not [pid for pid in helpers if alive(pid)], "the resource tracker", 10)
    assert _content(out) == before
    assert not staging_dirs(out)


def test_the_sensitivity_module_handles_a_signal_as_the_command(tmp_path: Path) -> None:
    """``python -m wbc.sensitivity`` (documented as ``wbc sensitivity``) stopped by SIGTERM
    while it computes: exit status 143 without a traceback, no staging directory or lock left
    (Python's default action for SIGTERM left both)."""
    out = tmp_path / "sensitivity"
    process = start([sys.executable, "-m", "wbc.sensitivity", "--out", str(out)])
    wait_for(lambda: staging_dirs(out) or process.poll() is not None, "the staging directory")
    assert process.poll() is None, process.communicate()
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 143, stderr
    assert stderr.strip().endswith("(SIGTERM)"), stderr
    _no_traceback(stderr)
    assert os.listdir(tmp_path) == []


def test_a_killed_run_s_staging_is_removed_by_the_next(earlier: Path, tmp_path: Path) -> None:
    out, before = _copy(earlier, tmp_path)
    process = start(command("run", BALANCING, *long_run(30), "--out", out))
    wait_for(lambda: staging_dirs(out), "the staging directory")
    process.kill()
    process.communicate()
    assert _content(out) == before
    assert len(staging_dirs(out)) == 1  # SIGKILL cannot be caught: left for the next run
    assert main(["run", str(BALANCING), *TINY, "--set", "name=next", "--out", str(out)]) == 0
    assert not staging_dirs(out)
    assert (out / "logs" / "next__qp.csv").is_file()


def test_a_second_compare_into_the_same_out_fails_at_once(
    earlier: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, before = _copy(earlier, tmp_path)
    first = start(command("run", BALANCING, *long_run(60), "--out", out))
    lock = out.parent / ".out.wbc-lock"
    wait_for(lambda: staging_dirs(out) or first.poll() is not None, "the first one's staging")
    assert main(["run", str(BALANCING), *TINY, "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert f"wbc: error: another wbc command is writing {out} (pid {first.pid} on " in error
    assert lock.is_file() and first.poll() is None
    first.send_signal(signal.SIGTERM)
    first.communicate(timeout=10)
    assert _content(out) == before
    assert not lock.exists() and not staging_dirs(out)


def test_a_stop_that_python_dropped_is_sent_again(monkeypatch: pytest.MonkeyPatch) -> None:
    """A signal that arrives while a weakref callback runs (as in an import under load) raises
    there, and Python only prints that exception; the command must stop all the same."""
    import weakref

    import wbc.cli as cli

    class Owner:
        pass

    def stopped_in_callback(_: object) -> None:
        cli._stop(signal.SIGINT, None)

    previous = signal.getsignal(signal.SIGINT)
    monkeypatch.setattr(cli, "_stopped_by", [])
    monkeypatch.setattr("sys.unraisablehook", cli._redeliver)
    owner = Owner()
    reference = weakref.ref(owner, stopped_in_callback)
    try:
        with pytest.raises(KeyboardInterrupt):
            del owner  # the callback's KeyboardInterrupt is dropped, then sent again
            for _ in range(100):
                time.sleep(0.01)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert reference() is None
    assert cli._stopped_by[0] == signal.SIGINT
