"""The ``wbc`` command.

::

    wbc run SCENARIO.yaml [--backend NAME ...] --out DIR
    wbc compare SCENARIO.yaml [SCENARIO.yaml ...] [--backend NAME ...] --out DIR
    wbc report DIR
    wbc sensitivity --out DIR
    wbc sweep SPEC.yaml --out DIR [--scheduler ADDRESS | --workers N]
    wbc backends

Errors in the input (a bad scenario, an unknown backend) are reported in one line with the
file and key, and the command exits with status 2 before anything runs.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from wbc.exceptions import WbcError

_OUT_HELP = "output directory (made if missing; its previous content is replaced)"
_PROGRESS_HELP = "no progress indicator on stderr"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wbc",
        description="Run the balancing controllers (qp, socp, jerk) on MuJoCo scenarios of the "
        "iCub and compare them: per-step logs, metrics.csv and a self-contained index.html.",
        epilog="A bad input (scenario file, key, robot, backend, output directory) stops the "
        "command before any run: 'wbc: error: ...', exit status 2, nothing written.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run one scenario (all or some of its backends)")
    run.add_argument("scenario", type=Path, help="scenario YAML file (see docs/scenarios.md)")
    run.add_argument("--backend", action="append", help="run label or backend name (repeatable)")
    run.add_argument("--out", type=Path, required=True, help=_OUT_HELP)
    run.add_argument("--no-progress", action="store_true", help=_PROGRESS_HELP)

    compare = sub.add_parser("compare", help="run several scenarios and write one report")
    compare.add_argument("scenarios", type=Path, nargs="+", help="scenario YAML files")
    compare.add_argument(
        "--backend", action="append", help="run label or backend name (repeatable)"
    )
    compare.add_argument("--out", type=Path, required=True, help=_OUT_HELP)
    compare.add_argument("--no-progress", action="store_true", help=_PROGRESS_HELP)
    compare.add_argument(
        "--no-sensitivity", action="store_true", help="skip the per-backend CoP sensitivity"
    )
    for command in (run, compare):
        _add_set(command)
        command.add_argument(
            "--jobs",
            type=_positive_int,
            default=1,
            help="runs executed at once in worker processes (default 1; per-step times are "
            "then measured with other runs on the other cores)",
        )

    limit = sub.add_parser(
        "limit",
        help="how far one key of a scenario can go before each backend fails (bisection)",
        description="Bisect one number of a scenario file (a push, an offset, a friction "
        "coefficient) between a value where the runs complete and one where they fail, per "
        "backend run: see wbc.sim.limits and docs/scenarios.md.",
    )
    limit.add_argument("scenario", type=Path, help="scenario YAML file")
    limit.add_argument(
        "--key", required=True, help="dotted path to a number, e.g. disturbances.0.force.0"
    )
    limit.add_argument("--safe", type=float, required=True, help="a value where runs complete")
    limit.add_argument("--unsafe", type=float, required=True, help="a value where they fail")
    limit.add_argument(
        "--resolution", type=float, help="width of the answer (default |unsafe - safe| / 32)"
    )
    limit.add_argument("--backend", action="append", help="run label or backend name (repeatable)")
    _add_set(limit)
    limit.add_argument("--out", type=Path, help="write DIR/limits.csv (made if missing)")
    limit.add_argument("--no-progress", action="store_true", help=_PROGRESS_HELP)

    report = sub.add_parser("report", help="(re)write DIR/index.html from a comparison directory")
    report.add_argument("directory", type=Path, help="output directory of wbc run or compare")

    sensitivity = sub.add_parser("sensitivity", help="CoP sensitivity analysis")
    sensitivity.add_argument(
        "--out", type=Path, required=True, help="output directory (made if missing)"
    )

    sweep = sub.add_parser(
        "sweep",
        help="run seeded variants of scenarios on Dask (resumable; see docs/sweeps.md)",
        description="Run every variant of a sweep spec with every backend on a Dask cluster, "
        "write the results as Parquet and DIR/index.html; a rerun into the same DIR skips the "
        "runs already there.",
    )
    sweep.add_argument("spec", type=Path, help="sweep spec YAML file (see sweeps/)")
    sweep.add_argument(
        "--out", type=Path, required=True, help="output directory (new, or this sweep's)"
    )
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler")
    where.add_argument(
        "--workers", type=_positive_int, help="local worker processes (default: the cores)"
    )
    sweep.add_argument("--no-progress", action="store_true", help=_PROGRESS_HELP)

    sub.add_parser("backends", help="list backends and installed QP solvers")
    return parser


def _add_set(command: argparse.ArgumentParser) -> None:
    """The ``--set KEY=VALUE`` option (``args.overrides``, read by
    :func:`wbc.scenario.parse_override`)."""
    command.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set a key of the scenario file(s) before the run (repeatable): KEY a dotted "
        "path (backends.2.options.k_e), VALUE read as YAML, e.g. "
        "--set measurement.offsets.left=[4,0,0,0,0,0] --set name=ft_offset_4N",
    )


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``wbc`` console script; returns the exit status."""
    args = _parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        if args.command in ("run", "compare"):
            from wbc.compare import run_comparison
            from wbc.scenario import parse_override

            paths = [args.scenario] if args.command == "run" else args.scenarios
            overrides = [parse_override(text) for text in args.overrides]
            out = run_comparison(
                paths,
                args.out,
                args.backend,
                progress=not args.no_progress,
                sensitivity=args.command == "compare" and not args.no_sensitivity,
                jobs=args.jobs,
                overrides=overrides,
            )
            print(f"report: {out / 'index.html'}")
        elif args.command == "limit":
            _limit(args)
        elif args.command == "report":
            from wbc.report.compare import write_compare_report

            print(f"report: {write_compare_report(args.directory)}")
        elif args.command == "sensitivity":
            from wbc.sensitivity import run_sensitivity

            print(f"report: {run_sensitivity(args.out) / 'index.html'}")
        elif args.command == "sweep":
            return _sweep(args)
        elif args.command == "backends":
            _list_backends()
    except WbcError as exc:
        print(f"wbc: error: {exc}", file=sys.stderr)
        return 2
    return 0


def _limit(args: argparse.Namespace) -> None:
    from wbc.outputs import make_output_dir, write_atomic
    from wbc.scenario import parse_override
    from wbc.sim.limits import LIMIT_COLUMNS, find_limits

    overrides = [parse_override(text) for text in args.overrides]
    if args.out is not None:
        make_output_dir(args.out)
    results = find_limits(
        args.scenario,
        args.key,
        args.safe,
        args.unsafe,
        args.resolution,
        args.backend,
        overrides,
        progress=None if args.no_progress else lambda line: print(line, file=sys.stderr),
    )
    for r in results:
        if r.status == "bracketed":
            found = f"withstands {r.withstood:g}, not {r.failed:g} ({r.failure})"
        elif r.status == "fails at safe":
            found = f"already fails at --safe {r.safe:g} ({r.failure})"
        else:
            found = f"still completes at --unsafe {r.unsafe:g}"
        print(f"{r.scenario}/{r.backend}: {r.key} {found}; {r.runs} runs")
    if args.out is not None:
        import pandas as pd

        table = pd.DataFrame(results, columns=list(LIMIT_COLUMNS))
        print(f"wrote {write_atomic(args.out / 'limits.csv', table.to_csv(index=False))}")


def _sweep(args: argparse.Namespace) -> int:
    from wbc.sweep import run_sweep

    try:
        out = run_sweep(
            args.spec, args.out, args.scheduler, args.workers, progress=not args.no_progress
        )
    except KeyboardInterrupt:
        print(f"wbc: interrupted; finished runs are kept in {args.out}", file=sys.stderr)
        return 130
    print(f"report: {out / 'index.html'}")
    return 0


def _list_backends() -> None:
    import qpsolvers

    from wbc.backends import backend_names

    print("backends:", ", ".join(backend_names()))
    print("installed QP solvers (qp backend):", ", ".join(sorted(qpsolvers.available_solvers)))


if __name__ == "__main__":
    sys.exit(main())
