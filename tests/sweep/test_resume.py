"""Resumable sweeps: a sweep killed mid-way (a real subprocess, SIGKILL or SIGINT), rerun,
has every run exactly once, keeps every run finished before the kill, and runs only the
others; every file of the directory is then in its manifest, and nothing the killed sweep
left (its scratch folder, its lock) remains."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from wbc.outputs import MANIFEST, read_manifest
from wbc.sweep.plan import SweepPlan
from wbc.sweep.run import run_sweep
from wbc.sweep.spec import load_spec


def _rows(out: Path):
    """Every row of every part file, raw (no deduplication)."""
    files = sorted((out / "results").glob("*.parquet"))
    return [row for f in files for row in pq.read_table(f).to_pylist()]


def _wait_for_parts(out: Path, process: subprocess.Popen, timeout: float = 240.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if (out / "results").is_dir() and any((out / "results").glob("part-*.parquet")):
            return
        assert process.poll() is None, process.communicate()
        time.sleep(0.1)
    pytest.fail("no part was written")


@pytest.mark.parametrize(
    "sig", [signal.SIGKILL, signal.SIGINT, signal.SIGTERM], ids=["SIGKILL", "SIGINT", "SIGTERM"]
)
def test_a_killed_sweep_rerun_has_every_run_once(write_spec, tmp_path: Path, sig) -> None:
    spec_path = write_spec(
        {"repeats": {"count": 6, "seed": 1}, "axes": [], "backends": ["qp"]}
    )  # 6 runs, one worker: the kill comes with some finished and some not
    out = tmp_path / "out"
    command = [sys.executable, "-m", "wbc.cli", "sweep", str(spec_path), "--out", str(out)]
    process = subprocess.Popen(
        [*command, "--workers", "1", "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _wait_for_parts(out, process)
    process.send_signal(sig)
    _, stderr = process.communicate(timeout=60)
    if sig != signal.SIGKILL:  # the command's own handling: exit 128 + signal, no traceback
        word = "interrupted" if sig == signal.SIGINT else "terminated"
        assert process.returncode == 128 + sig and "Traceback" not in stderr, stderr
        assert stderr.endswith(
            f"wbc: {word} ({sig.name})\n"
            f"wbc: the finished runs are kept in {out}; the same command resumes\n"
        ), stderr
    before = {row["run_id"]: row["finished_at"] for row in _rows(out)}
    plan = SweepPlan(load_spec(spec_path))
    planned = {t.run_id for t in plan.run_tasks(plan.variants(plan.spec.repeats.seeds))}
    assert before and set(before) < planned  # killed mid-way
    run_sweep(spec_path, out, workers=1, progress=False)
    after = _rows(out)
    ids = [row["run_id"] for row in after]
    assert sorted(ids) == sorted(planned)  # every run exactly once (the parts merged)
    finished = {row["run_id"]: row["finished_at"] for row in after}
    assert all(finished[run_id] == at for run_id, at in before.items())  # none rerun
    manifest = read_manifest(out)
    assert manifest is not None and manifest.kind == "sweep"
    on_disk = {
        p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.name != MANIFEST
    }
    assert on_disk == set(manifest.files)  # every file listed, every listed file there
    assert {"index.html", "spec.yaml", "sweep.json", "survival.csv"} < on_disk
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "spec.yaml"]  # no lock left
