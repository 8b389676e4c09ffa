"""The sweep's output directory (the output layer's in-place mode): the manifest, refused
directories, the lock, atomic parts, the scratch folder."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest

import wbc.sweep.run as sweep_run
from wbc.cli import main
from wbc.exceptions import OutputError
from wbc.outputs import MANIFEST, read_manifest, temporary_directory
from wbc.sweep.store import IDENTITY, SweepStore


def _row(run_id: str, at: str, value: float) -> dict:
    return {"run_id": run_id, "status": "ok", "finished_at": at, "value": value}


def _files(directory: Path) -> set[str]:
    """Every file below ``directory`` but the manifest, as relative POSIX paths."""
    return {
        p.relative_to(directory).as_posix()
        for p in directory.rglob("*")
        if p.is_file() and p.name != MANIFEST
    }


def test_a_new_directory_gets_a_manifest_of_every_file(tmp_path: Path) -> None:
    out = tmp_path / "a" / "b"
    with SweepStore.open(out, "s") as store:
        store.append("results", [_row("1" * 32, "t1", 1.0)], {"1" * 32: b"log one"})
        store.append("results", [_row("2" * 32, "t2", 2.0), _row("1" * 32, "t3", 3.0)])
        store.write_file("index.html", "<html></html>")
        rows = store.read("results").set_index("run_id")
        assert rows["value"].to_dict() == {"1" * 32: 3.0, "2" * 32: 2.0}  # the last one
        assert store.scratch.is_dir() and store.scratch.parent == out
        (store.scratch / "dask-worker-space").mkdir()  # another program's files
        store.compact("results")
        assert len(list((out / "results").iterdir())) == 1
        assert store.read("results").set_index("run_id")["value"].to_dict() == {
            "1" * 32: 3.0,
            "2" * 32: 2.0,
        }
    manifest = read_manifest(out)
    assert manifest is not None and manifest.kind == "sweep"
    assert set(manifest.files) == _files(out)  # the merged parts are unlisted as removed
    assert {"index.html", IDENTITY, f"logs/{'1' * 32}.parquet"} < set(manifest.files)
    assert json.loads((out / IDENTITY).read_text()) == {"sweep": "s"}
    assert sorted(os.listdir(tmp_path / "a")) == ["b"]  # no scratch, no lock left
    with SweepStore.open(out, "s") as store:  # reopened: resumed
        assert store.finished("results") == {"1" * 32, "2" * 32}


def test_an_empty_directory_is_used_and_a_foreign_one_refused(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    SweepStore.open(tmp_path / "empty", "s").close()
    assert (tmp_path / "empty" / MANIFEST).is_file()
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "thesis.tex").write_text("years of work")
    with pytest.raises(OutputError, match=r"not a sweep directory written by wbc .*not empty"):
        SweepStore.open(thesis, "s")
    assert os.listdir(thesis) == ["thesis.tex"]
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="a file is in its place"):
        SweepStore.open(tmp_path / "file", "s")
    os.symlink(tmp_path / "empty", tmp_path / "link")
    with pytest.raises(OutputError, match="symbolic link"):
        SweepStore.open(tmp_path / "link", "s")
    with pytest.raises(OutputError, match="it holds the sweep 's'; give another directory"):
        SweepStore.open(tmp_path / "empty", "other")
    with pytest.raises(OutputError, match=r"inside .*empty, the output of another wbc command"):
        SweepStore.open(tmp_path / "empty" / "nested", "s")


def test_only_listed_files_are_read_and_leftovers_of_a_kill_are_removed(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with SweepStore.open(out, "s") as store:
        store.append("results", [_row("1" * 32, "t1", 1.0)])
    (out / "results" / "notes.parquet").write_bytes(b"not a result")  # the user's, unlisted
    (out / "results" / f".part-{'a' * 32}.parquet.x1.wbc-tmp").write_text("left by a kill")
    killed_scratch = temporary_directory(out)
    (killed_scratch / "worker").mkdir()
    (out / "notes.csv").write_text("mine")
    with SweepStore.open(out, "s") as store:
        assert list(store.read("results")["run_id"]) == ["1" * 32]
        with pytest.raises(OutputError, match=r"will not overwrite .*notes\.csv"):
            store.write_file("notes.csv", "x")
    assert not killed_scratch.exists() and not list(out.rglob("*.wbc-tmp"))
    assert (out / "results" / "notes.parquet").read_bytes() == b"not a result"
    assert (out / "notes.csv").read_text() == "mine"


def test_a_second_sweep_into_a_locked_directory_is_refused(
    write_spec, tmp_path: Path, monkeypatch, capsys
) -> None:
    def no_cluster(*args, **kwargs):
        raise AssertionError("a cluster was started")

    monkeypatch.setattr(sweep_run, "connect", no_cluster)
    spec, out = write_spec(), tmp_path / "out"
    with SweepStore.open(out, "tiny"):
        before = _files(out)
        assert main(["sweep", str(spec), "--out", str(out)]) == 2
        error = capsys.readouterr().err
        assert error.startswith("wbc: error: another wbc command is writing "), error
        assert f"(pid {os.getpid()} " in error
        assert _files(out) == before


def test_a_foreign_directory_is_refused_before_any_run(
    write_spec, tmp_path: Path, monkeypatch, capsys
) -> None:
    def no_cluster(*args, **kwargs):
        raise AssertionError("a cluster was started")

    monkeypatch.setattr(sweep_run, "connect", no_cluster)
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    assert main(["sweep", str(write_spec()), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"wbc: error: {out} is not a sweep directory written by wbc"), error
    assert os.listdir(out) == ["thesis.tex"] and (out / "thesis.tex").read_text() == "years of work"
    assert sorted(os.listdir(tmp_path)) == ["spec.yaml", "thesis"]  # no lock left beside


@pytest.mark.parametrize(
    ("address", "message"),
    [
        ("nonsense", r"missing port number in address 'nonsense'"),
        ("tcp://host", r"missing port number"),
        ("foo://host:8786", r"unknown address scheme 'foo'"),
    ],
)
def test_a_bad_scheduler_address_is_refused_before_anything_is_written(
    write_spec, tmp_path: Path, monkeypatch, capsys, address: str, message: str
) -> None:
    def no_cluster(*args, **kwargs):
        raise AssertionError("a cluster was contacted")

    monkeypatch.setattr(sweep_run, "connect", no_cluster)
    spec, out = write_spec(), tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--scheduler", address]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"wbc: error: --scheduler {address}: not a Dask scheduler "), error
    assert re.search(message, error) and error.endswith("give tcp://HOST:PORT\n"), error
    assert sorted(os.listdir(tmp_path)) == ["spec.yaml"]
