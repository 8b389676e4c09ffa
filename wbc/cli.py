"""The ``wbc`` command.

::

    wbc run SCENARIO.yaml [--backend NAME ...] --out DIR
    wbc compare SCENARIO.yaml [SCENARIO.yaml ...] [--backend NAME ...] --out DIR
    wbc report DIR
    wbc sensitivity --out DIR
    wbc backends

Errors in the input (a bad scenario, an unknown backend, an output directory that is refused)
are reported in one line with the file and key, and the command exits with status 2 before
anything runs; so do errors of the system while it runs (a full disk, a permission), the
output directory then left as it was (:mod:`wbc.outputs`). SIGINT (Ctrl-C) and SIGTERM stop
the command and its worker processes at once, remove its staging directory and exit with
status 130 and 143, without a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import signal
import sys
import threading
from pathlib import Path

from wbc.exceptions import WbcError

_OUT_HELP = (
    "output directory, replaced as a whole when the command has finished: it must be new, "
    "empty or written by wbc (see docs/scenarios.md)"
)
_PROGRESS_HELP = "no progress indicator on stderr"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wbc",
        description="Run the balancing controllers (qp, socp, jerk) on MuJoCo scenarios of the "
        "iCub and compare them: per-step logs, metrics.csv and a self-contained index.html.",
        epilog="A bad input (scenario file, key, robot, backend, output directory) stops the "
        "command before any run: 'wbc: error: ...', exit status 2, nothing written. Ctrl-C "
        "and SIGTERM leave the output directory as it was: exit status 130 and 143.",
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
    limit.add_argument("--out", type=Path, help="write DIR/limits.csv; " + _OUT_HELP)
    limit.add_argument("--no-progress", action="store_true", help=_PROGRESS_HELP)

    report = sub.add_parser("report", help="(re)write DIR/index.html from a comparison directory")
    report.add_argument("directory", type=Path, help="output directory of wbc run or compare")

    sensitivity = sub.add_parser("sensitivity", help="CoP sensitivity analysis")
    sensitivity.add_argument("--out", type=Path, required=True, help=_OUT_HELP)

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


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread as SIGINT raises KeyboardInterrupt."""


_stopped_by: list[int] = []
"""The signal that stopped the command, if one did."""


def _stop(signum: int, frame: object) -> None:
    """Turn the first SIGINT or SIGTERM into an exception; ignore the ones after it, so that
    the cleanup it starts is not interrupted."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _stopped_by.append(signum)
    raise KeyboardInterrupt if signum == signal.SIGINT else _Terminated


def _failure(exc: BaseException) -> int:
    """The exit status of a command stopped by ``exc``, after a line on stderr: 130 or 143
    when a signal stopped it (whatever the exception it became, e.g. the ImportError of a C
    extension interrupted while it loads), 2 for a wbc or system error; a bug is re-raised."""
    if _stopped_by:
        word = "interrupted" if _stopped_by[0] == signal.SIGINT else "terminated"
        print(f"wbc: {word} ({signal.Signals(_stopped_by[0]).name})", file=sys.stderr)
        return 128 + _stopped_by[0]
    if isinstance(exc, KeyboardInterrupt):  # SIGINT without our handler (another thread)
        print("wbc: interrupted (SIGINT)", file=sys.stderr)
        return 128 + signal.SIGINT
    if isinstance(exc, WbcError | OSError):  # OSError: a full disk, a permission, ...
        print(f"wbc: error: {exc}", file=sys.stderr)
        return 2
    raise exc


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``wbc`` console script; returns the exit status."""
    _stopped_by.clear()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {n: signal.signal(n, _stop) for n in (signal.SIGINT, signal.SIGTERM)}
    try:
        args = _parser().parse_args(argv)
        logging.basicConfig(
            level=logging.INFO if args.verbose else logging.WARNING,
            format="%(levelname)s %(name)s: %(message)s",
        )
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
            from wbc.report.compare import regenerate_report

            print(f"report: {regenerate_report(args.directory)}")
        elif args.command == "sensitivity":
            from wbc.sensitivity import run_sensitivity

            print(f"report: {run_sensitivity(args.out) / 'index.html'}")
        elif args.command == "backends":
            _list_backends()
    except (Exception, KeyboardInterrupt, _Terminated) as exc:  # not SystemExit (argparse)
        return _failure(exc)
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    return 0


def _limit(args: argparse.Namespace) -> None:
    from wbc.outputs import OutputDirectory, mujoco_log
    from wbc.scenario import parse_override
    from wbc.sim.limits import LIMIT_COLUMNS

    overrides = [parse_override(text) for text in args.overrides]
    output = None if args.out is None else OutputDirectory(args.out, "limit")
    with output or contextlib.nullcontext(), mujoco_log(output.path if output else None):
        results = _bisect(args, overrides)
        if output is not None:
            import pandas as pd

            table = pd.DataFrame(results, columns=list(LIMIT_COLUMNS))
            output.write("limits.csv", table.to_csv(index=False))
    if output is not None:
        print(f"wrote {args.out / 'limits.csv'}")


def _bisect(args: argparse.Namespace, overrides: list) -> list:
    """Bisect every selected run of ``wbc limit`` and print each one's limit."""
    from wbc.sim.limits import find_limits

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
    return results


def _list_backends() -> None:
    import qpsolvers

    from wbc.backends import backend_names

    print("backends:", ", ".join(backend_names()))
    print("installed QP solvers (qp backend):", ", ".join(sorted(qpsolvers.available_solvers)))


if __name__ == "__main__":
    sys.exit(main())
