"""The ``wbc`` command.

::

    wbc run SCENARIO.yaml [--backend LABEL ...] --out DIR
    wbc compare SCENARIO.yaml [SCENARIO.yaml ...] [--backend LABEL ...] --out DIR [--no-video]
    wbc report DIR [--video]
    wbc sensitivity --out DIR
    wbc sweep SPEC.yaml --out DIR [--scheduler ADDRESS | --workers N]  (resumable)
    wbc backends
    wbc --version

Errors in the input (a bad scenario, an unknown run label, an output directory that is
refused) are reported in one line with the file and key, and the command exits with status 2
before anything runs; so do errors of the system while it runs (a full disk, a permission),
the output directory then left as it was (:mod:`wbc.outputs`). SIGINT (Ctrl-C) and SIGTERM
stop the command and its worker processes at once, remove its staging directory and exit
with status 130 and 143, without a traceback.

The long commands print "run k of N" with an estimate of the time left on stderr when it is
a terminal (or with ``--progress``), and nothing but errors with ``--quiet``; the expected
warnings (solver fallbacks, runs that did not complete, state-machine timeouts, MuJoCo's
warnings) are counted in one summary at the end, with the files that hold the details
(``-v`` logs each as it happens).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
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
_BACKEND_HELP = "run label, as in the scenario's backends list (repeatable; default: every run)"


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("wbc")
    except PackageNotFoundError:
        import wbc

        return wbc.__version__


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
    parser.add_argument("--version", action="version", version=f"wbc {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    output = argparse.ArgumentParser(add_help=False)
    output.add_argument("-q", "--quiet", action="store_true", help="nothing on stderr but errors")
    output.add_argument(
        "--progress",
        action="store_true",
        help="progress on stderr even when it is not a terminal",
    )

    run = sub.add_parser(
        "run", parents=[output], help="run one scenario (all or some of its backends)"
    )
    run.add_argument("scenario", type=Path, help="scenario YAML file (see docs/scenarios.md)")
    run.add_argument("--backend", action="append", help=_BACKEND_HELP)
    run.add_argument("--out", type=Path, required=True, help=_OUT_HELP)
    run.add_argument("--no-progress", action="store_true", help=_PROGRESS_HELP)

    compare = sub.add_parser(
        "compare", parents=[output], help="run several scenarios and write one report"
    )
    compare.add_argument("scenarios", type=Path, nargs="+", help="scenario YAML files")
    compare.add_argument("--backend", action="append", help=_BACKEND_HELP)
    compare.add_argument("--out", type=Path, required=True, help=_OUT_HELP)
    compare.add_argument("--no-progress", action="store_true", help=_PROGRESS_HELP)
    compare.add_argument(
        "--no-sensitivity", action="store_true", help="skip the per-backend CoP sensitivity"
    )
    for command in (run, compare):
        command.add_argument(
            "--no-video",
            action="store_true",
            help="do not render the runs into videos (docs/report.md)",
        )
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
        parents=[output],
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
    limit.add_argument("--backend", action="append", help=_BACKEND_HELP)
    _add_set(limit)
    limit.add_argument("--out", type=Path, help="write DIR/limits.csv; " + _OUT_HELP)
    limit.add_argument("--no-progress", action="store_true", help=_PROGRESS_HELP)

    report = sub.add_parser(
        "report", parents=[output], help="(re)write DIR/index.html from a comparison directory"
    )
    report.add_argument("directory", type=Path, help="output directory of wbc run or compare")
    report.add_argument(
        "--video", action="store_true", help="first render the videos from DIR/logs/*.npz"
    )
    report.add_argument(
        "--jobs",
        type=_positive_int,
        default=1,
        help="videos rendered at once (at least one per core, the default)",
    )

    sensitivity = sub.add_parser("sensitivity", parents=[output], help="CoP sensitivity analysis")
    sensitivity.add_argument("--out", type=Path, required=True, help=_OUT_HELP)

    sweep = sub.add_parser(
        "sweep",
        parents=[output],
        help="run seeded variants of scenarios on Dask (resumable; see docs/sweeps.md)",
        description="Run every variant of a sweep spec with every backend on a Dask cluster, "
        "write the results as Parquet and DIR/index.html; a rerun into the same DIR skips the "
        "runs already there.",
    )
    sweep.add_argument("spec", type=Path, help="sweep spec YAML file (see sweeps/)")
    sweep.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output directory, written in place and resumed by a rerun: it must be new, "
        "empty or this sweep's (see docs/sweeps.md)",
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


_EXPECTED_WARNINGS = ("wbc.sim", "wbc.backends")
"""Loggers whose warnings a comparison expects (a run that did not complete, a solver's first
fallback): counted in the summary at the end, logged one by one with ``-v``."""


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


def _redeliver(unraisable: sys.UnraisableHookArgs) -> None:
    """Python drops an exception raised where it cannot propagate (a weakref callback during
    an import, a ``__del__``): when that is the stop raised by :func:`_stop`, send the signal
    again, so that it stops the command after all. Anything else goes to Python's hook."""
    if _stopped_by and isinstance(unraisable.exc_value, KeyboardInterrupt | _Terminated):
        signal.signal(_stopped_by[0], _stop)
        # from another thread, so that the handler runs after this hook has returned
        resend = threading.Timer(0.01, os.kill, (os.getpid(), _stopped_by[0]))
        resend.daemon = True
        resend.start()
        return
    sys.__unraisablehook__(unraisable)


def _failure(exc: BaseException) -> int:
    """The exit status of a command stopped by ``exc``, after a line on stderr: 130 or 143
    when a signal stopped it (whatever the exception it became, e.g. the ImportError of a C
    extension interrupted while it loads; the exception's notes follow, one line each), 2 for
    a wbc or system error; a bug is re-raised."""
    notes = [f"wbc: {note}" for note in getattr(exc, "__notes__", ())]
    if _stopped_by:
        word = "interrupted" if _stopped_by[0] == signal.SIGINT else "terminated"
        print(
            f"wbc: {word} ({signal.Signals(_stopped_by[0]).name})",
            *notes,
            sep="\n",
            file=sys.stderr,
        )
        return 128 + _stopped_by[0]
    if isinstance(exc, KeyboardInterrupt):  # SIGINT without our handler (another thread)
        print("wbc: interrupted (SIGINT)", *notes, sep="\n", file=sys.stderr)
        return 128 + signal.SIGINT
    if isinstance(exc, WbcError | OSError):  # OSError: a full disk, a permission, ...
        print(f"wbc: error: {exc}", file=sys.stderr)
        return 2
    raise exc


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``wbc`` console script; returns the exit status."""
    _stopped_by.clear()
    previous = {}
    unraisable_hook = sys.unraisablehook
    if threading.current_thread() is threading.main_thread():
        previous = {n: signal.signal(n, _stop) for n in (signal.SIGINT, signal.SIGTERM)}
        sys.unraisablehook = _redeliver
    levels = {name: logging.getLogger(name).level for name in _EXPECTED_WARNINGS}
    try:
        args = _parser().parse_args(argv)
        quiet = getattr(args, "quiet", False)
        _configure_logging(args.verbose, quiet)
        progress = False if quiet or getattr(args, "no_progress", False) else None
        progress = True if getattr(args, "progress", False) and not quiet else progress
        if args.command in ("run", "compare"):
            from wbc.compare import run_comparison
            from wbc.scenario import parse_override

            paths = [args.scenario] if args.command == "run" else args.scenarios
            overrides = [parse_override(text) for text in args.overrides]
            out = run_comparison(
                paths,
                args.out,
                args.backend,
                progress=progress,
                sensitivity=args.command == "compare" and not args.no_sensitivity,
                jobs=args.jobs,
                overrides=overrides,
                video=not args.no_video,
            )
            print(f"report: {out / 'index.html'}")
            if not quiet:
                _warnings_summary(out)
        elif args.command == "limit":
            _limit(args, progress)
        elif args.command == "report":
            from wbc.report.compare import regenerate_report

            path = regenerate_report(args.directory, args.video, args.jobs, progress)
            print(f"report: {path}")
        elif args.command == "sensitivity":
            from wbc.progress import Progress
            from wbc.sensitivity import run_sensitivity

            meter = Progress(4, "step", [20, 4, 1, 2], enabled=progress)
            print(f"report: {run_sensitivity(args.out, progress=meter) / 'index.html'}")
        elif args.command == "sweep":
            _sweep(args, progress)
        elif args.command == "backends":
            _list_backends()
    except (Exception, KeyboardInterrupt, _Terminated) as exc:  # not SystemExit (argparse)
        return _failure(exc)
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        sys.unraisablehook = unraisable_hook
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)
    return 0


def _configure_logging(verbose: bool, quiet: bool) -> None:
    """Log at INFO with ``-v``, at ERROR with ``--quiet``, else at WARNING; the expected
    warnings (:data:`_EXPECTED_WARNINGS`) only with ``-v``: the summary at the end counts
    them (:func:`_warnings_summary`). :func:`main` restores the loggers' levels."""
    logging.basicConfig(
        level=logging.INFO if verbose else logging.ERROR if quiet else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    for name in _EXPECTED_WARNINGS:
        logging.getLogger(name).setLevel(logging.NOTSET if verbose else logging.ERROR)


def _warnings_summary(directory: Path) -> None:
    """The expected warnings of a comparison, counted, with where to look (stderr)."""
    import pandas as pd

    from wbc.report.verdict import outcome_class, outcome_label

    runs = pd.read_csv(directory / "runs.csv", keep_default_na=False)
    lines = []
    for column, what, where in (
        ("fallback_steps", "used a solver fallback", "and 'events' (the first one's reason)"),
        ("saturated_steps", "saturated a torque", ""),
    ):
        counted = runs[runs[column] > 0]
        if len(counted):
            lines.append(
                f"{len(counted)} runs {what} ({int(counted[column].sum())} steps in all): "
                f"runs.csv '{column}' {where}".rstrip()
            )
    classes = [outcome_class(o) for o in runs["outcome"]]
    failed = runs[[c == "bad" for c in classes]]
    if len(failed):
        counts = pd.Series([outcome_label(o) or "no outcome" for o in failed["outcome"]])
        kinds = ", ".join(f"{n} {label}" for label, n in counts.value_counts().items())
        lines.append(
            f"{len(failed)} runs did not complete ({kinds}): runs.csv 'outcome', "
            "'outcome_time_s', 'outcome_reason'"
        )
    degraded = classes.count("warn")
    if degraded:
        lines.append(f"{degraded} runs completed degraded: runs.csv 'outcome_reason'")
    timed_out = runs[runs["events"].astype(str).str.contains("state machine timeout")]
    if len(timed_out):
        lines.append(f"{len(timed_out)} runs hit a state-machine timeout: runs.csv 'events'")
    warned = runs[runs["events"].astype(str).str.contains("MuJoCo warned")]
    if len(warned) or (directory / "MUJOCO_LOG.TXT").is_file():
        lines.append(f"{len(warned)} runs had MuJoCo warnings: runs.csv 'events', MUJOCO_LOG.TXT")
    if lines:
        print("warnings (expected; -v logs each one):", file=sys.stderr)
        for line in lines:
            print(f"  {line}", file=sys.stderr)


def _limit(args: argparse.Namespace, progress: bool | None) -> None:
    from wbc.outputs import OutputDirectory, mujoco_log
    from wbc.scenario import parse_override
    from wbc.sim.limits import LIMIT_COLUMNS

    overrides = [parse_override(text) for text in args.overrides]
    output = None if args.out is None else OutputDirectory(args.out, "limit")
    with output or contextlib.nullcontext(), mujoco_log(output.path if output else None):
        results = _bisect(args, overrides, progress)
        if output is not None:
            import pandas as pd

            table = pd.DataFrame(results, columns=list(LIMIT_COLUMNS))
            output.write("limits.csv", table.to_csv(index=False))
    if output is not None:
        print(f"wrote {args.out / 'limits.csv'}")


def _bisect(args: argparse.Namespace, overrides: list, progress: bool | None) -> list:
    """Bisect every selected run of ``wbc limit`` and print each one's limit."""
    from wbc.progress import Progress
    from wbc.scenario import load_scenario
    from wbc.sim.limits import check_resolution, find_limits, most_runs

    scenario = load_scenario(args.scenario, overrides)
    runs = len(scenario.with_backends(args.backend).backends if args.backend else scenario.backends)
    width = check_resolution(args.safe, args.unsafe, args.resolution)
    meter = Progress(runs * most_runs(args.safe, args.unsafe, width), "run", enabled=progress)
    results = find_limits(
        args.scenario,
        args.key,
        args.safe,
        args.unsafe,
        args.resolution,
        args.backend,
        overrides,
        progress=meter.done,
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


def _sweep(args: argparse.Namespace, progress: bool | None) -> None:
    from wbc.sweep import run_sweep
    from wbc.sweep.store import IDENTITY

    try:
        out = run_sweep(args.spec, args.out, args.scheduler, args.workers, progress=progress)
    except (KeyboardInterrupt, _Terminated) as exc:
        if (args.out / IDENTITY).is_file():
            exc.add_note(f"the finished runs are kept in {args.out}; the same command resumes")
        raise
    print(f"report: {out / 'index.html'}")


def _list_backends() -> None:
    """Every backend name, with why one cannot be used (its module does not load, or a
    built-in name takes its entry point), and the installed QP solvers."""
    import qpsolvers

    from wbc.backends import backend_names, get_backend_class
    from wbc.backends.registry import shadowed_entry_points
    from wbc.exceptions import BackendNotFoundError, shorten

    print("backends:", ", ".join(backend_names()))
    for name in backend_names():
        try:
            get_backend_class(name)
        except BackendNotFoundError as exc:
            print(f"  {name}: cannot be used: {shorten(str(exc))}")
    for name, path in shadowed_entry_points().items():
        print(f"  entry point {name} = {path}: never used, the name is wbc's (rename it)")
    print("installed QP solvers (qp backend):", ", ".join(sorted(qpsolvers.available_solvers)))


if __name__ == "__main__":
    sys.exit(main())
