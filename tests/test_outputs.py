"""A bad output directory fails every command at once, with an error naming it, before any
run or measurement, and nothing is written."""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from benchmarks.files import write_csv
from wbc.cli import main
from wbc.exceptions import OutputError, WbcError
from wbc.outputs import make_output_dir, make_public, write_atomic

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

    quick = ["--no-peer", "--no-throughput", "--no-profile", "--quick"]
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
