"""``python -m benchmarks``: run the whole benchmark and write ``reports/bench/``.

Examples::

    python -m benchmarks --out reports/bench            # everything (~5 min on 2 cores)
    python -m benchmarks --quick --out /tmp/bench       # tiny counts, to try it out
    python -m benchmarks --backends qp/daqp jerk --no-throughput --models iCubGazeboV2_5
"""

from __future__ import annotations

# isort: off
import wbc  # noqa: F401  (first: sets OPENBLAS_NUM_THREADS=1 before numpy is loaded)

# isort: on
import argparse
import os
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path

from benchmarks.files import write_csv
from benchmarks.peer import PeerError, PlacoPeer, ensure_peer_venv
from benchmarks.report import (
    RunInfo,
    command_line,
    evaluate_targets,
    machine_info,
    now_utc,
    package_versions,
    render_readme,
)
from benchmarks.scaling import SCALING_COLUMNS, scaling_rows
from benchmarks.steps import (
    COLUMNS,
    DEFAULT_MODELS,
    BackendSpec,
    StepSettings,
    default_specs,
    measure_steps,
    profile_cell,
)
from benchmarks.throughput import (
    THROUGHPUT_COLUMNS,
    default_scenario_path,
    measure_throughput,
    profile_run,
)
from wbc.exceptions import ConfigError, OutputError
from wbc.outputs import make_output_dir, write_atomic
from wbc.robot import load_robot_config
from wbc.scenario import load_scenario


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("reports/bench"), help="output folder")
    p.add_argument("--quick", action="store_true", help="tiny counts (a try, not a measurement)")
    p.add_argument("--warmup", type=int, default=None, help="warm-up steps per cell (200)")
    p.add_argument("--repetitions", type=int, default=None, help="timed steps per cell (2000)")
    p.add_argument("--block", type=int, default=None, help="steps per interleaved block (100)")
    p.add_argument("--models", nargs="+", default=list(DEFAULT_MODELS), help="robot configs")
    p.add_argument(
        "--backends",
        nargs="+",
        default=None,
        help="per-step cells to keep, e.g. qp/daqp socp/clarabel jerk",
    )
    p.add_argument("--no-peer", action="store_true", help="do not run the PlaCo peer")
    p.add_argument(
        "--peer-venv",
        type=Path,
        default=Path(".venv-placo"),
        help="the peer's virtual environment (made with PlaCo when missing)",
    )
    p.add_argument("--peer-python", type=Path, default=None, help="use this peer interpreter")
    p.add_argument("--no-throughput", action="store_true", help="skip the closed-loop runs")
    p.add_argument("--scenario", type=Path, default=None, help="throughput scenario YAML")
    p.add_argument("--rates", type=float, nargs="+", default=[100.0, 1000.0], help="Hz")
    p.add_argument("--duration", type=float, default=None, help="throughput run length, s (6)")
    p.add_argument("--repeats", type=int, default=None, help="throughput runs per backend (3)")
    p.add_argument("--no-profile", action="store_true", help="skip profile.txt")
    p.add_argument(
        "--cpu",
        type=int,
        default=None,
        help="pin the bench and the peer to this CPU (default: the last allowed one; -1: no pin)",
    )
    return p


def _specs(labels: list[str] | None) -> list[BackendSpec]:
    specs = default_specs()
    if not labels:
        return specs
    chosen = [s for s in specs if s.label in labels or s.backend in labels]
    unknown = set(labels) - {s.label for s in chosen} - {s.backend for s in chosen}
    if unknown:
        known = ", ".join(s.label for s in specs)
        raise SystemExit(f"unknown backend labels {sorted(unknown)}; known: {known}")
    return chosen


def pin_cpu(cpu: int | None) -> str:
    """Pin this process (and the peer, which inherits it) to one CPU.

    wbc and the peer then always run on the same core, one after the other (the parent waits
    while the peer runs), so that the other work on a shared machine slows both alike.

    Returns:
        What was done, for the README.
    """
    if cpu == -1 or not hasattr(os, "sched_setaffinity"):
        return "not pinned"
    allowed = sorted(os.sched_getaffinity(0))
    chosen = allowed[-1] if cpu is None else cpu
    try:
        os.sched_setaffinity(0, {chosen})
    except OSError as exc:
        return f"not pinned ({exc})"
    return f"bench and peer pinned to CPU {chosen} (of {len(allowed)} allowed)"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; the exit status is 0 whatever the targets (it measures, it does
    not judge)."""
    args = _parser().parse_args(argv)
    quick = args.quick
    settings = StepSettings(
        warmup=args.warmup if args.warmup is not None else (20 if quick else 200),
        repetitions=args.repetitions if args.repetitions is not None else (100 if quick else 2000),
        block=args.block if args.block is not None else (50 if quick else 100),
    )
    duration = args.duration if args.duration is not None else (1.0 if quick else 6.0)
    repeats = args.repeats if args.repeats is not None else (1 if quick else 3)
    specs = _specs(args.backends)
    out: Path = args.out
    scenario = args.scenario or default_scenario_path()
    try:  # wrong names and a bad --out fail here, before the peer is made or a step is timed
        for model in args.models:
            load_robot_config(model)
        if not args.no_throughput:
            load_scenario(scenario)
        make_output_dir(out)
    except (ConfigError, OutputError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    log = sys.stderr
    pinning = pin_cpu(args.cpu)
    started, machine_start = now_utc(), machine_info()
    machine_start["pinning"] = pinning
    notes: list[str] = []
    if quick:
        notes.append("--quick: tiny repetition counts, the figures are not a measurement")

    peer = None
    peer_versions: dict[str, str] = {}
    peer_checks: dict[str, dict] = {}
    workdir = tempfile.TemporaryDirectory(prefix="wbc-bench-peer-")
    if not args.no_peer:
        try:
            python = args.peer_python or ensure_peer_venv(args.peer_venv, log)
            peer = PlacoPeer(Path(python), Path(workdir.name))
        except (PeerError, OSError) as exc:
            notes.append(f"the PlaCo peer was not run: {exc}")
            log.write(f"[bench] no peer: {exc}\n")
    try:
        rows = measure_steps(args.models, specs, settings, peer=peer, log=log, notes=notes)
        if peer is not None:
            for key, setup in peer.setups.items():
                peer_versions = setup.versions
                peer_checks[key] = setup.check
    finally:
        if peer is not None:
            peer.close()
        workdir.cleanup()
    write_csv(out / "bench.csv", rows, COLUMNS)
    log.write(f"[bench] wrote {out / 'bench.csv'}\n")

    scaling = []
    if len(args.models) >= 2:
        scaling = scaling_rows(rows, args.models[0], args.models[1])
        write_csv(out / "scaling.csv", scaling, SCALING_COLUMNS)

    throughput = []
    if not args.no_throughput:
        throughput = measure_throughput(scenario, args.rates, duration, repeats=repeats, log=log)
        write_csv(out / "throughput.csv", throughput, THROUGHPUT_COLUMNS)
        log.write(f"[bench] wrote {out / 'throughput.csv'}\n")

    if not args.no_profile:
        profile_specs = [s for s in specs if s.label in ("qp/daqp", "jerk")] or specs[:1]
        parts = [
            profile_cell(args.models[0], spec, "two_feet", steps=100 if quick else 500)
            for spec in profile_specs
        ]
        if not args.no_throughput:
            parts.append(profile_run(scenario, None, 100.0, 1.0 if quick else 3.0))
        text = "\n".join(parts)
        write_atomic(out / "profile.txt", text)

    info = RunInfo(
        command=command_line(),
        started=started,
        finished=now_utc(),
        settings={**asdict(settings), "rounds": settings.rounds},
        machine_start=machine_start,
        machine_end=machine_info(),
        versions=package_versions(),
        peer_versions=peer_versions,
        peer_checks=peer_checks,
        notes=notes,
        throughput_settings={"scenario": scenario.stem, "duration": duration, "repeats": repeats},
    )
    targets = evaluate_targets(rows, throughput)
    write_atomic(out / "README.md", render_readme(info, rows, scaling, throughput, targets))
    log.write(f"[bench] wrote {out / 'README.md'}\n")
    for target in targets:
        log.write(f"[bench] target {target.name}: {target.status} ({target.measured})\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
