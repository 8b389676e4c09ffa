"""Soak (``pytest -m slow``, a few minutes): 50 short compares into one ``--out``, each killed
at a random moment by SIGINT, SIGTERM or SIGKILL, or left to finish. After each, the directory
is a complete comparison, the one before or the new one; a command that was not killed with
SIGKILL (which no program can handle) left no staging directory of its own, and one that
finished removed those of the killed ones."""

from __future__ import annotations

import random
import signal
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from tests.commands import BALANCING, command, handles_sigterm, staging_dirs, start, wait_for
from wbc.cli import main
from wbc.outputs import MANIFEST, read_manifest

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1800)]


def _comparison_in(out: Path) -> str | None:
    """The scenario name of the complete comparison in ``out`` (None when there is none:
    a SIGKILL between the two renames of a swap)."""
    if not out.exists():
        return None
    manifest = read_manifest(out)
    assert manifest is not None and manifest.kind == "comparison"
    files = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert files - {MANIFEST} == manifest.files
    (name,) = set(pd.read_csv(out / "runs.csv")["scenario"])
    for part in ("index.html", "metrics.csv", f"logs/{name}__qp.csv", f"scenarios/{name}.yaml"):
        assert part in manifest.files, part
    return name


def _compare(out: Path, name: str, duration: float) -> list[str]:
    return command(
        "compare",
        BALANCING,
        "--backend",
        "qp",
        "--no-sensitivity",
        "--no-progress",
        "--set",
        f"simulation.duration={duration}",
        "--set",
        "simulation.settle_time=0",
        "--set",
        f"name={name}",
        "--out",
        out,
    )


def test_fifty_interrupted_compares_leave_a_whole_comparison(tmp_path: Path) -> None:
    rng = random.Random(22)
    out = tmp_path / "out"
    assert main(["compare", *map(str, _compare(out, "run0", 0.05)[4:])]) == 0
    current = _comparison_in(out)
    outcomes = []
    for k in range(1, 51):
        name = f"run{k}"
        process = start(_compare(out, name, rng.choice([0.05, 0.5, 3.0])))
        stop = rng.choice([signal.SIGINT, signal.SIGTERM, signal.SIGKILL, None])
        # from the start of wbc's main (before it, a signal meets Python's own start-up)
        wait_for(lambda p=process: handles_sigterm(p.pid) or p.poll() is not None, "main")
        try:
            process.wait(timeout=rng.uniform(0.0, 4.0))
        except subprocess.TimeoutExpired:
            if stop is not None:
                process.send_signal(stop)
        _, stderr = process.communicate(timeout=120)
        assert "Traceback" not in stderr, stderr
        state = _comparison_in(out)
        if process.returncode == 0:
            assert state == name
        else:
            # 130 / 143; or death by the signal itself, as a shell also reads as 130 / 143:
            # CPython re-raises SIGINT at exit when it reached code run by a C extension
            # being imported (pybind11's), even though wbc handled the KeyboardInterrupt
            assert process.returncode in (-signal.SIGKILL, -(stop or 0), 130, 143), stderr
            assert state in (current, name) or (state is None and stop == signal.SIGKILL)
        if process.returncode == 0:  # it removed what killed ones left
            assert not staging_dirs(out), staging_dirs(out)
        elif process.returncode != -signal.SIGKILL:  # it removed its own
            assert not [d for d in staging_dirs(out) if f".{process.pid}." in d]
        current = state if state is not None else current
        outcomes.append(process.returncode)
    assert main(["compare", *map(str, _compare(out, "last", 0.05)[4:])]) == 0
    assert _comparison_in(out) == "last"
    assert not staging_dirs(out)
    assert len(set(outcomes)) >= 3  # finished, interrupted and killed runs were all seen
