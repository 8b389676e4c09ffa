"""Instructions per control step, wbc's backends and the PlaCo peer, counted by callgrind.

``make instructions`` (= ``python -m benchmarks.callgrind --out reports/bench``) runs every
cell once under ``valgrind --tool=callgrind --dump-before=sched_yield``: the workload marks
the start and the end of its timed steps with ``os.sched_yield()`` (wbc:
:mod:`benchmarks.instructions`; the peer: its ``mark`` command), so the dump between the two
marks holds exactly those steps, after the warm-up. Instructions per step = that dump's total /
steps. Counts are deterministic for the same binaries, inputs and environment, whatever else
the machine is doing: two runs, or two versions of the code, compare to the instruction.
They are not times (wbc's interpreter-bound code and PlaCo's C++ retire instructions at
different rates), so ``instruction_ratio_to_peer`` complements ``ratio_to_peer`` of
``bench.csv``, it does not replace it.

Both sides run with ``PYTHONHASHSEED=0`` and one BLAS/OpenMP thread, and collect garbage
(``gc.collect()``) right before the first mark, so that the collector's schedule inside the
window depends on the window's work alone. The peer's window also
holds the JSON exchange of one ``run`` and one ``mark`` command (a few thousand instructions,
spread over all the steps).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, NamedTuple

from benchmarks.cases import SUPPORTS, make_case
from benchmarks.files import write_csv
from benchmarks.floor import FLOOR
from benchmarks.instructions import WARMUP_STEPS
from benchmarks.peer import PeerError, PlacoPeer, ensure_peer_venv
from benchmarks.report import (
    format_value,
    machine_info,
    markdown_table,
    now_utc,
    package_versions,
)
from benchmarks.steps import foot_cones
from wbc.exceptions import ConfigError, OutputError
from wbc.outputs import make_output_dir, write_atomic
from wbc.robot import load_robot
from wbc.robot.config import load_robot_config
from wbc.scenario import ContactParameters

__all__ = [
    "INSTRUCTION_COLUMNS",
    "Cell",
    "InstructionCountError",
    "InstructionCounts",
    "count_instructions",
    "render_markdown",
    "window_total",
]

#: Columns of ``instructions.csv``.
INSTRUCTION_COLUMNS = (
    "model",
    "support",
    "backend",
    "steps",
    "instructions_per_step",
    "peer_instructions_per_step",
    "instruction_ratio_to_peer",
    "valgrind",
)

#: Counted by default: each backend's default configuration, and the shared-path floor.
DEFAULT_BACKENDS = ("qp", "socp", "jerk", FLOOR)

_TOTALS = re.compile(r"^totals:\s+(\d+)", re.MULTILINE)
_ENVIRONMENT = {"PYTHONHASHSEED": "0", "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


class InstructionCountError(RuntimeError):
    """valgrind is missing, or a counted run failed or did not mark its window."""


#: The ``backend`` of a peer cell.
PEER = "peer"


@dataclass(frozen=True)
class Cell:
    """One count: a wbc backend (or :data:`PEER`) on one model and support."""

    model: str
    support: str
    backend: str


class InstructionCounts(NamedTuple):
    """What :func:`count_instructions` measured.

    Attributes:
        rows: One row per wbc cell (see :data:`INSTRUCTION_COLUMNS`).
        valgrind: ``valgrind --version``.
        peer_versions: The peer environment's versions (empty without the peer).
    """

    rows: list[dict[str, Any]]
    valgrind: str
    peer_versions: dict[str, str]


def valgrind_command(out_pattern: Path) -> list[str]:
    """The callgrind command prefix, dumping at every ``sched_yield`` into ``out_pattern``
    (with valgrind's ``%p``: the process id), in the fixed environment."""
    return [
        "env",
        *(f"{name}={value}" for name, value in _ENVIRONMENT.items()),
        "valgrind",
        "--tool=callgrind",
        "--dump-before=sched_yield",
        f"--callgrind-out-file={out_pattern}",
    ]


def window_total(dumps: Sequence[Path]) -> int:
    """Instructions between the two marks: the total of the second dump.

    Args:
        dumps: The numbered dump files of one process (``out.PID.1``, ``out.PID.2``; the last
            part, after the second mark, is in ``out.PID``).

    Raises:
        InstructionCountError: Not exactly two numbered dumps, or one without a total.
    """
    numbered = sorted(dumps, key=lambda p: int(p.name.rsplit(".", 1)[1]))
    if len(numbered) != 2:
        raise InstructionCountError(
            f"expected 2 callgrind dumps (one per mark), found {len(numbered)}: "
            f"{[p.name for p in numbered]}"
        )
    match = _TOTALS.search(numbered[1].read_text())
    if match is None:
        raise InstructionCountError(f"no 'totals:' line in {numbered[1]}")
    return int(match.group(1))


def _numbered_dumps(folder: Path, stem: str) -> list[Path]:
    return [p for p in folder.glob(f"{stem}.*.*") if p.name.rsplit(".", 1)[1].isdigit()]


def _count_wbc(cell: Cell, steps: int, folder: Path) -> int:
    stem = f"{cell.backend}_{cell.model}_{cell.support}"
    command = [
        *valgrind_command(folder / f"{stem}.%p"),
        sys.executable,
        "-m",
        "benchmarks.instructions",
        "--model",
        cell.model,
        "--backend",
        cell.backend,
        "--support",
        cell.support,
        "--steps",
        str(steps),
    ]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise InstructionCountError(
            f"{stem}: the counted run failed ({done.returncode}): {done.stderr[-2000:]}"
        )
    return window_total(_numbered_dumps(folder, stem))


def _count_peer(
    cell: Cell, steps: int, warmup: int, python: Path, folder: Path, versions: dict[str, str]
) -> int:
    stem = f"peer_{cell.model}_{cell.support}"
    robot = load_robot(cell.model)
    case = make_case(robot.model, cell.support, foot_cones(robot))
    peer = PlacoPeer(python, folder / stem, prefix=valgrind_command(folder / f"{stem}.%p"))
    with peer:
        versions.update(peer.setup(cell.model, robot, case, 0.01, ContactParameters().mu).versions)
        peer.run(cell.model, cell.support, warmup, times=False)
        peer.mark(collect=True)  # as wbc's workload: a collection just before the window
        reply = peer.run(cell.model, cell.support, steps, times=False)
        peer.mark()
    if reply["successes"] != steps:
        raise InstructionCountError(f"{stem}: {steps - reply['successes']} peer solves failed")
    return window_total(_numbered_dumps(folder, stem))


def count_instructions(
    cells: Sequence[Cell],
    steps: int,
    peer_python: Path | None,
    jobs: int = 2,
    warmup: int = WARMUP_STEPS,
    log: IO[str] | None = None,
) -> InstructionCounts:
    """Count every cell (and the peer per model and support when ``peer_python`` is given).

    Args:
        cells: wbc cells (``backend`` a registered backend name, for its default
            configuration, or :data:`~benchmarks.floor.FLOOR`).
        steps: Counted steps per cell (>= 1), after ``warmup`` steps.
        peer_python: The peer environment's interpreter, or None for wbc alone.
        jobs: Counted runs at once (callgrind runs one thread per process).
        warmup: The peer's warm-up steps (wbc's: :data:`benchmarks.instructions.WARMUP_STEPS`,
            the default).
        log: Progress stream (stderr by default).

    Returns:
        The rows (one per wbc cell), valgrind's version and the peer's versions.

    Raises:
        InstructionCountError: valgrind is not installed, or a run failed.
        ValueError: ``steps`` < 1.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        raise InstructionCountError(
            "valgrind is not on PATH: install it (Debian: `apt-get install valgrind`)"
        )
    version = subprocess.run(
        [valgrind, "--version"], capture_output=True, text=True, check=False
    ).stdout.strip()
    log = log or sys.stderr
    peer_cells = sorted({Cell(c.model, c.support, PEER) for c in cells}, key=str)
    peer_versions: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="wbc-callgrind-") as tmp:
        folder = Path(tmp)

        def count(cell: Cell) -> int:
            if cell.backend == PEER:
                assert peer_python is not None
                total = _count_peer(cell, steps, warmup, peer_python, folder, peer_versions)
            else:
                total = _count_wbc(cell, steps, folder)
            log.write(f"[callgrind] {cell.model} {cell.support} {cell.backend}: {total} instr\n")
            log.flush()
            return total

        todo = list(cells) + (peer_cells if peer_python is not None else [])
        with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
            totals = dict(zip(todo, pool.map(count, todo), strict=True))
    rows = []
    for cell in cells:
        per_step = totals[cell] / steps
        peer_total = totals.get(Cell(cell.model, cell.support, PEER))
        peer_per_step = float("nan") if peer_total is None else peer_total / steps
        rows.append(
            {
                "model": cell.model,
                "support": cell.support,
                "backend": cell.backend,
                "steps": steps,
                "instructions_per_step": per_step,
                "peer_instructions_per_step": peer_per_step,
                "instruction_ratio_to_peer": per_step / peer_per_step,
                "valgrind": version,
            }
        )
    return InstructionCounts(rows, version, peer_versions)


def render_markdown(
    counts: InstructionCounts,
    command: str,
    started: str,
    finished: str,
    steps: int,
    peer_note: str = "not run",
) -> str:
    """``instructions.md``: how it was counted, versions, then the table (``peer_note``: what
    to say when the peer did not run)."""
    machine = machine_info()
    body = [
        [
            r["model"],
            r["support"],
            r["backend"],
            format_value(r["instructions_per_step"], 0),
            format_value(r["peer_instructions_per_step"], 0),
            format_value(r["instruction_ratio_to_peer"], 2),
        ]
        for r in counts.rows
    ]
    peer = ", ".join(f"{k} {v}" for k, v in counts.peer_versions.items()) or peer_note
    lines = [
        "# wbc: instructions per control step (callgrind)",
        "",
        "Generated by `python -m benchmarks.callgrind` (`make instructions`); do not edit. How it",
        "counts: the module docstring and `docs/bench.md`.",
        "",
        f"- Command: `{command}`",
        f"- Date (UTC): {started} to {finished}",
        f"- Machine: {machine['cpu']}, {machine['cores']} cores, {machine['os']}",
        f"- Tool: {counts.valgrind}, `--tool=callgrind --dump-before=sched_yield`; "
        + ", ".join(f"{k}={v}" for k, v in _ENVIRONMENT.items()),
        "- Versions: " + ", ".join(f"{k} {v}" for k, v in package_versions().items()),
        f"- Peer environment: {peer}",
        f"- Per cell: the bench's states and references, {steps} counted steps (snapshot +",
        "  `Controller.step` for wbc, `update_kinematics()` + `solve()` for the peer) after",
        f"  {WARMUP_STEPS} warm-up steps. Instructions are not time: compare versions of wbc "
        "with them, and",
        "  read the time ratios in `README.md` (`make bench`) for the speed targets.",
        "",
        markdown_table(
            ["model", "support", "backend", "instructions/step", "peer", "ratio to peer"], body
        ),
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.callgrind", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--out", type=Path, default=Path("reports/bench"), help="output folder")
    parser.add_argument("--model", default="iCubGazeboV2_5")
    parser.add_argument("--backends", nargs="+", default=list(DEFAULT_BACKENDS))
    parser.add_argument("--supports", nargs="+", default=list(SUPPORTS), choices=SUPPORTS)
    parser.add_argument("--steps", type=int, default=300, help="counted steps per cell")
    parser.add_argument("--jobs", type=int, default=2, help="counted runs at once")
    parser.add_argument("--no-peer", action="store_true", help="count wbc alone")
    parser.add_argument("--peer-venv", type=Path, default=Path(".venv-placo"))
    args = parser.parse_args(argv)
    from wbc.backends import backend_names

    known = [*backend_names(), FLOOR]
    unknown = sorted(set(args.backends) - set(known))
    if unknown:
        parser.error(f"unknown backends {unknown}; known: {', '.join(known)}")
    started = f"{now_utc():%Y-%m-%d %H:%M:%S}"
    python, peer_note = None, "not run (--no-peer)"
    try:
        # a wrong name or output folder fails here, not after the counting
        load_robot_config(args.model)
        make_output_dir(args.out)
        if not args.no_peer:
            try:
                python = ensure_peer_venv(args.peer_venv, sys.stderr)
            except PeerError as exc:  # as make bench: go on without the peer, and say so
                peer_note = f"not run: {exc}"
                print(f"[callgrind] no peer: {exc}", file=sys.stderr)
        cells = [Cell(args.model, s, b) for s in args.supports for b in args.backends]
        counts = count_instructions(cells, args.steps, python, jobs=args.jobs)
    except (InstructionCountError, PeerError, ConfigError, OutputError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    command = " ".join(["python -m benchmarks.callgrind", *(argv or sys.argv[1:])])
    text = render_markdown(counts, command, started, f"{now_utc():%H:%M:%S}", args.steps, peer_note)
    write_csv(args.out / "instructions.csv", counts.rows, INSTRUCTION_COLUMNS)
    write_atomic(args.out / "instructions.md", text)
    print(text)
    print(f"wrote {args.out / 'instructions.csv'} and {args.out / 'instructions.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
