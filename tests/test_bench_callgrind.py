"""The instruction-count harness: the workload's marks and the parsing of callgrind dumps.

One test runs the real valgrind on the smallest workload (~40 s, most of it Python's start-up
under valgrind); ``make instructions`` does the full counts.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks import callgrind, instructions
from benchmarks.callgrind import Cell, InstructionCountError, count_instructions, window_total


def _dump(folder: Path, name: str, total: int | None) -> Path:
    path = folder / name
    body = "events: Ir\n" + ("" if total is None else f"summary: {total}\ntotals: {total}\n")
    path.write_text(body)
    return path


def test_window_is_the_second_numbered_dump(tmp_path: Path) -> None:
    dumps = [
        _dump(tmp_path, "qp.123.2", 5_000),
        _dump(tmp_path, "qp.123.1", 9_999_999),  # start-up, before the first mark
    ]
    assert window_total(dumps) == 5_000


@pytest.mark.parametrize("count", [1, 3])
def test_window_needs_exactly_two_marks(tmp_path: Path, count: int) -> None:
    dumps = [_dump(tmp_path, f"qp.7.{k + 1}", 10) for k in range(count)]
    with pytest.raises(InstructionCountError, match="expected 2 callgrind dumps"):
        window_total(dumps)


def test_window_without_a_total_is_an_error(tmp_path: Path) -> None:
    dumps = [_dump(tmp_path, "qp.7.1", 10), _dump(tmp_path, "qp.7.2", None)]
    with pytest.raises(InstructionCountError, match="no 'totals:' line"):
        window_total(dumps)


def test_missing_valgrind_is_reported_before_any_run(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(callgrind.shutil, "which", lambda name: None)
    ran: list[object] = []
    monkeypatch.setattr(callgrind.subprocess, "run", lambda *a, **k: ran.append(a))
    with pytest.raises(InstructionCountError, match="apt-get install valgrind"):
        count_instructions([Cell("iCubGazeboV2_5", "two_feet", "qp")], 10, None)
    assert ran == []


def test_workload_marks_exactly_the_counted_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    """Two marks, with the warm-up before the first and exactly ``steps`` steps between."""
    events: list[str] = []
    monkeypatch.setattr(instructions.os, "sched_yield", lambda: events.append("mark"))
    original = instructions.Controller.step

    def counted_step(self, *args, **kwargs):
        events.append("step")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(instructions.Controller, "step", counted_step)
    instructions.run("iCubGazeboV2_5", "jerk", "one_foot", steps=3)
    warmup = ["step"] * instructions.WARMUP_STEPS
    assert events == [*warmup, "mark", "step", "step", "step", "mark"]


def test_markdown_lists_every_cell_and_marks_a_missing_peer() -> None:
    nan = float("nan")
    rows = [
        {
            "model": "iCubGazeboV2_5",
            "support": support,
            "backend": "qp",
            "instructions_per_step": per_step,
            "peer_instructions_per_step": peer,
            "instruction_ratio_to_peer": per_step / peer,
        }
        for support, per_step, peer in (("two_feet", 1.5e6, 1.0e6), ("one_foot", 1.2e6, nan))
    ]
    counts = callgrind.InstructionCounts(rows, "valgrind-3.19.0", {})
    text = callgrind.render_markdown(counts, "python -m benchmarks.callgrind", "t0", "t1", 300)
    assert "| iCubGazeboV2_5 | two_feet | qp | 1500000 | 1000000 | 1.50 |" in text
    assert "| iCubGazeboV2_5 | one_foot | qp | 1200000 | n/a | n/a |" in text
    assert "Peer environment: not run" in text and "valgrind-3.19.0" in text


def test_one_real_count_under_valgrind() -> None:
    """The whole harness with the real valgrind (``.ci/run`` installs it): two marks, one
    window, a plausible count (the floor's step is a few hundred thousand instructions)."""
    (row,) = count_instructions([Cell("iCubGazeboV2_5", "one_foot", "floor")], 3, None).rows
    assert row["steps"] == 3
    assert 1e5 < row["instructions_per_step"] < 1e7
    assert row["valgrind"].startswith("valgrind")


def test_unknown_model_fails_before_any_run(tmp_path: Path, capsys) -> None:
    assert callgrind.main(["--model", "nope", "--no-peer", "--out", str(tmp_path)]) == 2
    assert "unknown robot config 'nope'" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_missing_peer_is_said_and_wbc_is_still_counted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_venv(*args: object) -> Path:
        raise callgrind.PeerError("PlaCo cannot be installed (offline)")

    def fake_count(cells, steps, peer_python, jobs):
        assert peer_python is None
        rows = [
            {
                "model": c.model,
                "support": c.support,
                "backend": c.backend,
                "steps": steps,
                "instructions_per_step": 1e6,
                "peer_instructions_per_step": float("nan"),
                "instruction_ratio_to_peer": float("nan"),
                "valgrind": "valgrind-3.19.0",
            }
            for c in cells
        ]
        return callgrind.InstructionCounts(rows, "valgrind-3.19.0", {})

    monkeypatch.setattr(callgrind, "ensure_peer_venv", no_venv)
    monkeypatch.setattr(callgrind, "count_instructions", fake_count)
    arguments = ["--backends", "qp", "--supports", "two_feet", "--out", str(tmp_path)]
    assert callgrind.main(arguments) == 0
    text = (tmp_path / "instructions.md").read_text()
    assert "Peer environment: not run: PlaCo cannot be installed (offline)" in text
    assert "| iCubGazeboV2_5 | two_feet | qp | 1000000 | n/a | n/a |" in text
    assert (tmp_path / "instructions.csv").read_text().startswith("model,support,backend")
