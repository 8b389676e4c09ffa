"""The sweep's output directory: refused paths, the manifest, the lock, atomic parts."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from wbc.exceptions import OutputError
from wbc.sweep.store import MANIFEST, SweepStore


def _row(run_id: str, at: str, value: float) -> dict:
    return {"run_id": run_id, "status": "ok", "finished_at": at, "value": value}


def test_a_new_directory_gets_a_manifest_and_parts(tmp_path: Path) -> None:
    with SweepStore.open(tmp_path / "a" / "b", "s") as store:
        store.append("results", [_row("1" * 32, "t1", 1.0)])
        store.append("results", [_row("2" * 32, "t2", 2.0), _row("1" * 32, "t3", 3.0)])
        store.write_file("index.html", "<html></html>")
        rows = store.read("results").set_index("run_id")
        assert rows["value"].to_dict() == {"1" * 32: 3.0, "2" * 32: 2.0}  # the last one
        store.compact("results")
        assert len(list((store.root / "results").iterdir())) == 1
        assert (
            store.read("results").set_index("run_id")["value"].to_dict() == rows["value"].to_dict()
        )
    manifest = json.loads((tmp_path / "a" / "b" / MANIFEST).read_text())
    assert manifest["sweep"] == "s" and manifest["files"] == ["index.html"]
    with SweepStore.open(tmp_path / "a" / "b", "s") as store:  # reopened: resumed
        assert store.finished("results") == {"1" * 32, "2" * 32}


def test_a_second_writer_fails_at_once(tmp_path: Path) -> None:
    with SweepStore.open(tmp_path / "out", "s"):
        with pytest.raises(OutputError, match="another wbc sweep is writing to it"):
            SweepStore.open(tmp_path / "out", "s")
    SweepStore.open(tmp_path / "out", "s").close()  # released


def test_refused_targets(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    for target, why in (
        (".", "is or contains the current directory"),
        ("sub/..", "is or contains the current directory"),
        ("..", "is or contains the current directory"),
    ):
        with pytest.raises(OutputError, match=why):
            SweepStore.open(target, "s")
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="a file is in its place"):
        SweepStore.open("file", "s")
    os.symlink(tmp_path / "sub", tmp_path / "link")
    with pytest.raises(OutputError, match="symbolic link"):
        SweepStore.open("link", "s")
    (tmp_path / "thesis").mkdir()
    (tmp_path / "thesis" / "thesis.tex").write_text("years of work")
    with pytest.raises(OutputError, match="not written by wbc sweep"):
        SweepStore.open("thesis", "s")
    assert (tmp_path / "thesis" / "thesis.tex").read_text() == "years of work"
    SweepStore.open("mine", "s").close()
    with pytest.raises(OutputError, match="holds the sweep 's', not 'other'"):
        SweepStore.open("mine", "other")


def test_a_foreign_entry_in_a_sweep_directory_is_refused(tmp_path: Path) -> None:
    with SweepStore.open(tmp_path / "out", "s") as store:
        store.append("results", [_row("1" * 32, "t1", 1.0)])
        store.write_file("index.html", "")
    (tmp_path / "out" / "results" / f".part-{'a' * 32}.parquet.abc123.tmp").write_text(
        "left by a kill"
    )
    (tmp_path / "out" / ".index.html.q1w2e3.tmp").write_text("left by a kill")
    SweepStore.open(tmp_path / "out", "s").close()  # the tool's leftovers are removed
    assert not list((tmp_path / "out").rglob("*.tmp"))
    for foreign in ("results/notes.txt", "data.csv"):
        path = tmp_path / "out" / foreign
        path.write_text("mine")
        with pytest.raises(OutputError, match=f"{path.name} was not written by wbc sweep"):
            SweepStore.open(tmp_path / "out", "s")
        assert path.read_text() == "mine"
        path.unlink()


def test_names_in_paths_are_checked(tmp_path: Path) -> None:
    with SweepStore.open(tmp_path / "out", "s") as store:
        for name in ("../victim.html", "a/b.csv", "Index.HTML", ""):
            with pytest.raises(ValueError, match="not a sweep file name"):
                store.write_file(name, "x")
        with pytest.raises(ValueError, match="not a run id"):
            store.write_log("../../x", b"")
    assert not (tmp_path / "victim.html").exists()
