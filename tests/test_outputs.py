"""The output layer: a bad output directory fails every command at once, with an error naming
it, before any run or measurement, and nothing is written; a directory is replaced only if
wbc wrote all of it, whole or not at all, by one writer at a time."""

from __future__ import annotations

import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from benchmarks.files import write_csv
from wbc.cli import main
from wbc.exceptions import OutputError, WbcError
from wbc.outputs import (
    MAX_NAME_LENGTH,
    Manifest,
    OutputDirectory,
    ResumableDirectory,
    TargetLock,
    check_name,
    make_output_dir,
    make_public,
    read_manifest,
    resolve_target,
    temporary_directory,
    write_atomic,
)

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "two_feet_balancing.yaml"


def test_make_output_dir(tmp_path: Path) -> None:
    nested = tmp_path / "a" / "b"
    assert make_output_dir(nested) == nested and nested.is_dir()
    assert make_output_dir(nested) == nested  # already there: fine
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match=r"file: a file is in its place"):
        make_output_dir(blocker)
    with pytest.raises(OutputError, match=r"file/sub: .*Not a directory"):
        make_output_dir(blocker / "sub")
    assert issubclass(OutputError, WbcError) and issubclass(OutputError, OSError)


@pytest.fixture(params=[0o022, 0o027], ids=["umask022", "umask027"])
def umask(request: pytest.FixtureRequest) -> Iterator[int]:
    previous = os.umask(request.param)
    yield request.param
    os.umask(previous)


def test_written_files_get_the_mode_of_a_new_file(tmp_path: Path, umask: int) -> None:
    """tempfile makes its files 0o600 and its directories 0o700; what the commands rename
    into place is readable as any file the user makes."""
    text = write_atomic(tmp_path / "a.md", "x\r\ny\n")
    assert text.read_bytes() == b"x\r\ny\n"  # UTF-8, line ends as given
    write_csv(tmp_path / "b.csv", [{"x": 1.0}], ["x"])
    staging = Path(tempfile.mkdtemp(dir=tmp_path))
    make_public(staging)
    for path, base in ((text, 0o666), (tmp_path / "b.csv", 0o666), (staging, 0o777)):
        assert stat.S_IMODE(path.stat().st_mode) == base & ~umask, path
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.md", "b.csv", staging.name]


@pytest.mark.parametrize("where", ["file", "file/sub"])
@pytest.mark.parametrize(
    "command",
    [
        ["compare", str(SCENARIO), "--no-sensitivity", "--no-progress"],
        ["sensitivity"],
    ],
    ids=["compare", "sensitivity"],
)
def test_the_commands_refuse_an_output_they_cannot_make(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: list[str], where: str
) -> None:
    (tmp_path / "file").write_text("not a directory")
    out = tmp_path / where
    assert main([*command, "--out", str(out)]) == 2
    assert "wbc: error: cannot " in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # nothing else written


def test_the_bench_refuses_bad_names_and_outputs_before_measuring(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from benchmarks.__main__ import main as bench

    quick = ["--no-peer", "--no-closed-loop", "--no-profile", "--quick"]
    assert bench(["--out", str(tmp_path / "o"), "--models", "iCubV9", *quick]) == 2
    assert "unknown robot config 'iCubV9'" in capsys.readouterr().err
    assert bench(["--out", str(tmp_path / "o"), "--no-peer", "--scenario", "/nope.yaml"]) == 2
    assert "scenario file not found: /nope.yaml" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert bench(["--out", str(tmp_path / "file" / "o"), *quick]) == 2
    assert "cannot make the output directory" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_the_instruction_count_refuses_a_bad_output_before_counting(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from benchmarks.callgrind import main as count

    (tmp_path / "file").write_text("x")
    assert count(["--out", str(tmp_path / "file" / "o"), "--no-peer", "--steps", "1"]) == 2
    assert "error: cannot make the output directory" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


# ---------------------------------------------------------------------------- the layer
def _output(target: Path, files: dict[str, str], kind: str = "comparison") -> Path:
    """A directory written by wbc's output layer."""
    with OutputDirectory(target, kind) as output:
        for relative, text in files.items():
            output.write(relative, text)
    return target


def _tree(root: Path) -> dict[str, str]:
    """Every file below ``root`` with its content (directories as '/')."""
    return {
        str(p.relative_to(root)): "/" if p.is_dir() else p.read_text()
        for p in sorted(root.rglob("*"))
    }


def test_the_target_is_normalised_and_never_the_current_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--out .`` or a parent of the current directory is refused; ``D/logs/..`` is D."""
    d = _output(tmp_path / "D", {"logs/a__qp.csv": "1", "runs.csv": "2"})
    before = _tree(tmp_path)
    assert resolve_target(d / "logs" / "..") == d
    monkeypatch.chdir(d / "logs")
    for given, why in ((".", "the current"), ("..", "a parent of"), ("../logs", "the current")):
        with pytest.raises(OutputError, match=f"it is {why}"):
            OutputDirectory(given, "comparison")
    monkeypatch.chdir(d)
    with pytest.raises(OutputError, match="it is the current directory"):
        OutputDirectory(".", "comparison")
    assert main(["run", os.path.relpath(SCENARIO), "--out", ".", "--no-progress"]) == 2
    with pytest.raises(OutputError, match="root of the filesystem"):
        OutputDirectory("/", "comparison")
    assert _tree(tmp_path) == before
    monkeypatch.chdir(tmp_path)
    _output(Path("D/logs/.."), {"runs.csv": "new"})  # the same as D: replaced as a whole
    assert _tree(d) == {"runs.csv": "new", "wbc-manifest.json": _tree(d)["wbc-manifest.json"]}
    assert sorted(os.listdir(tmp_path)) == ["D"]


def test_the_manifest_decides_what_may_be_replaced(tmp_path: Path) -> None:
    """Anything wbc did not write (a file, a directory, a symbolic link) keeps a directory
    from being replaced, whatever else it holds; an empty one or wbc's own is replaced."""
    old = _output(tmp_path / "D", {"metrics.csv": "old", "runs.csv": "old", "logs/x.csv": "1"})
    for intruder in ("thesis.tex", "data/", "logs/notes.txt", "link"):
        with OutputDirectory(tmp_path / "copy", "comparison") as copy:
            shutil.rmtree(copy.path)
            shutil.copytree(old, copy.path)
        victim = tmp_path / "copy"
        if intruder == "link":
            (victim / intruder).symlink_to(tmp_path)
        elif intruder.endswith("/"):
            (victim / intruder).mkdir()
        else:
            (victim / intruder).write_text("keep me")
        before = _tree(victim)
        with pytest.raises(OutputError, match=f"will not replace {victim}: {intruder.rstrip('/')}"):
            OutputDirectory(victim, "comparison").__enter__()
        assert _tree(victim) == before
        shutil.rmtree(victim)
    look_alike = tmp_path / "E"  # the two names of a comparison, but no manifest
    look_alike.mkdir()
    for name in ("metrics.csv", "runs.csv"):
        (look_alike / name).write_text("mine")
    with pytest.raises(OutputError, match="no wbc command wrote it"):
        OutputDirectory(look_alike, "comparison").__enter__()
    (tmp_path / "empty").mkdir()
    _output(tmp_path / "empty", {"a.csv": "1"}, kind="sensitivity")
    _output(old, {"b.csv": "2"})  # a directory wbc wrote is replaced, of any kind
    assert sorted(_tree(old)) == ["b.csv", "wbc-manifest.json"]
    assert read_manifest(old) == Manifest("comparison", frozenset({"b.csv"}), frozenset())
    assert sorted(os.listdir(tmp_path)) == ["D", "E", "empty"]


def test_the_sensitivity_refuses_a_directory_it_did_not_write(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "site"
    out.mkdir()
    (out / "index.html").write_text("<p>my page</p>")
    assert main(["sensitivity", "--out", str(out)]) == 2
    assert "will not replace" in capsys.readouterr().err
    assert _tree(out) == {"index.html": "<p>my page</p>"}


def test_a_failure_or_an_interruption_leaves_the_target_as_it_was(tmp_path: Path) -> None:
    target = _output(tmp_path / "D", {"runs.csv": "old"})
    before = _tree(tmp_path)
    for exception in (OSError("disk full"), KeyboardInterrupt()):
        with pytest.raises(type(exception)), OutputDirectory(target, "comparison") as output:
            output.write("runs.csv", "half")
            raise exception
        assert _tree(tmp_path) == before
    fresh = tmp_path / "a" / "b" / "new"  # its missing parents are removed as well
    with pytest.raises(KeyboardInterrupt), OutputDirectory(fresh, "comparison"):
        raise KeyboardInterrupt
    assert _tree(tmp_path) == before


def test_a_signal_during_the_swap_waits_for_its_end(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """SIGINT arriving between the two renames of the swap (a real signal, sent by the first
    rename) is delivered after the second: the directory is then the new one, whole."""
    import wbc.outputs

    target = _output(tmp_path / "D", {"runs.csv": "old"})
    renames, rename = [], os.rename

    def rename_and_signal(source: str, destination: str) -> None:
        renames.append(destination)
        rename(source, destination)
        if len(renames) == 1:
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(wbc.outputs.os, "rename", rename_and_signal)
    with pytest.raises(KeyboardInterrupt), OutputDirectory(target, "comparison") as output:
        output.write("runs.csv", "new")
    assert len(renames) == 2
    assert _tree(target)["runs.csv"] == "new"
    assert sorted(os.listdir(tmp_path)) == ["D"]


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_what_a_killed_writer_left_is_removed_or_put_back(tmp_path: Path) -> None:
    """Staging directories and old copies of a dead process (its pid in their names) are
    removed by the next writer; if it died between the two renames of its swap (no target),
    its old copy is put back first."""
    from wbc.outputs import _host

    target = _output(tmp_path / "D", {"runs.csv": "old"})
    pid, host = _dead_pid(), _host()
    stale = tmp_path / f".D.wbc-staging.{host}.{pid}.abc123"
    shutil.copytree(target, stale)
    os.rename(target, tmp_path / f".D.wbc-old.{host}.{pid}.0f0f0f0f")
    alive_writer = tmp_path / f".D.wbc-staging.{host}.{os.getppid()}.def456"
    alive_writer.mkdir()  # a live process's: left alone
    with OutputDirectory(target, "comparison") as output:
        assert _tree(target)["runs.csv"] == "old"  # put back before anything else
        output.write("runs.csv", "new")
    assert sorted(os.listdir(tmp_path)) == sorted(["D", alive_writer.name])
    assert _tree(target)["runs.csv"] == "new"


def test_a_second_writer_fails_at_once(tmp_path: Path) -> None:
    target = _output(tmp_path / "D", {"runs.csv": "old"})
    with OutputDirectory(target, "comparison") as first:
        first.write("runs.csv", "first")
        for second in (OutputDirectory(target, "comparison"), ResumableDirectory(target, "x")):
            with pytest.raises(OutputError, match=r"another wbc command is writing .*D \(pid"):
                second.__enter__()
    assert _tree(target)["runs.csv"] == "first"
    with TargetLock(target):  # released and removed: it can be taken again
        pass
    assert sorted(os.listdir(tmp_path)) == ["D"]


def test_a_resumable_directory_lists_before_it_writes(tmp_path: Path) -> None:
    """The sweep engine's mode: made if missing, files listed then written atomically, what
    earlier writers finished is known, a directory of another kind or an unlisted file is
    never written over."""
    target = tmp_path / "sweep"
    with ResumableDirectory(target, "sweep") as out:
        assert out.files == frozenset()
        out.write("runs/0001.csv", "a")
        out.add(["runs/0002.csv"])  # listed, not written (a writer killed here loses nothing)
    (target / "runs" / ".0003.csv.x1.wbc-tmp").write_text("partial")  # a killed write_atomic
    with ResumableDirectory(target, "sweep") as out:
        assert out.files == frozenset({"runs/0001.csv"})
        write_atomic(out.file("runs/0002.csv"), "b")
        assert out.files == frozenset({"runs/0001.csv", "runs/0002.csv"})
        (target / "mine.txt").write_text("keep")
        with pytest.raises(OutputError, match=r"will not overwrite .*mine\.txt"):
            out.write("mine.txt", "x")
        for bad in ("../escape.csv", "/abs.csv", "a/../../b"):
            with pytest.raises(OutputError, match="is not a path inside"):
                out.write(bad, "x")
    assert not (target / "runs" / ".0003.csv.x1.wbc-tmp").exists()
    assert (target / "mine.txt").read_text() == "keep"
    assert not (tmp_path / "escape.csv").exists()
    with pytest.raises(OutputError, match="is not a comparison directory: wbc wrote a sweep"):
        ResumableDirectory(target, "comparison").__enter__()
    with pytest.raises(OutputError, match="no such directory"):
        ResumableDirectory(tmp_path / "none", "sweep", create=False).__enter__()
    assert sorted(os.listdir(tmp_path)) == ["sweep"]


def test_a_resumable_directory_may_be_empty_and_removes_what_it_listed(tmp_path: Path) -> None:
    """An existing empty directory is taken (not one holding anything unlisted); remove()
    deletes listed files only, then unlists them; a killed writer's temporary directory is
    removed by the next writer."""
    target = tmp_path / "empty"
    target.mkdir()
    with ResumableDirectory(target, "sweep") as out:
        out.write("parts/a.parquet", "a")
        out.write("parts/b.parquet", "b")
        out.remove(["parts/a.parquet"])
        assert out.files == frozenset({"parts/b.parquet"})
        with pytest.raises(OutputError, match=r"will not remove .*c\.parquet: it is not listed"):
            out.remove(["parts/c.parquet"])
        scratch = temporary_directory(target)
        (scratch / "worker" / "spill").mkdir(parents=True)
    manifest = read_manifest(target)
    assert manifest is not None and manifest.files == frozenset({"parts/b.parquet"})
    assert sorted(os.listdir(target / "parts")) == ["b.parquet"]
    with ResumableDirectory(target, "sweep"):
        assert not scratch.exists()  # a killed writer's scratch is removed on opening
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("years of work")
    with pytest.raises(OutputError, match=r"no wbc-manifest\.json.*not empty: give a new or"):
        ResumableDirectory(foreign, "sweep").__enter__()
    assert os.listdir(foreign) == ["thesis.tex"]
    assert sorted(os.listdir(tmp_path)) == ["empty", "foreign"]


def test_names_are_safe_file_names() -> None:
    for good in ("qp", "jerk_ke0", "ft_offset_5N", "a.b-c", "9" * MAX_NAME_LENGTH):
        assert check_name(good) == good
    for bad in ("", "../x", "a/b", "a\0b", ".hidden", "-x", "a b", "a__b", "é", "9" * 65, 3):
        with pytest.raises(ValueError):
            check_name(bad)
