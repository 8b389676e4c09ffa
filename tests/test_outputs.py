"""A bad output directory fails every command at once, with an error naming it, before any
run or measurement, and nothing is written."""

from __future__ import annotations

from pathlib import Path

import pytest

from wbc.cli import main
from wbc.exceptions import OutputError, WbcError
from wbc.outputs import make_output_dir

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
    from wbc.bench.__main__ import main as bench

    quick = ["--no-peer", "--no-throughput", "--no-profile", "--quick"]
    assert bench(["--out", str(tmp_path / "o"), "--models", "iCubV9", *quick]) == 2
    assert "unknown robot config 'iCubV9'" in capsys.readouterr().err
    assert bench(["--out", str(tmp_path / "o"), "--no-peer", "--scenario", "/nope.yaml"]) == 2
    assert "scenario file not found: /nope.yaml" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert bench(["--out", str(tmp_path / "file" / "o"), *quick]) == 2
    assert "cannot make the output directory" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
