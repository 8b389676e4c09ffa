"""The comparison report: ``index.html`` of a directory written by :mod:`wbc.compare`.

Everything in the report is read back from the directory's CSV files and logs, so
``wbc report DIR`` regenerates it without running anything (:func:`regenerate_report`; with
``--video`` it first renders the videos from the recorded states). The page opens on the
verdict matrix (:mod:`wbc.report.verdict`), then the per-event continuity, the metrics tables
and one section per scenario (its video, its zoomed contact events and its figures); the
scenario files are in a collapsed appendix. Every sentence is computed from the measured
metrics; nothing in them is written in advance. A missing, empty or damaged file of the
directory is an error naming it.
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import yaml
from matplotlib.colors import to_hex

from wbc import metrics
from wbc.exceptions import ConfigError, WbcError, shorten
from wbc.metrics import com_error_since
from wbc.parametrization import reachable_friction_fraction, sampled_coverage
from wbc.progress import Progress
from wbc.report import figures
from wbc.report.html import HtmlReport, collect_run_header
from wbc.report.verdict import (
    EVENT_KINDS,
    ScenarioVerdict,
    ended_early,
    outcome_class,
    scenario_verdict,
)
from wbc.report.video import TILE, VIDEO_COLUMNS, VIDEO_TABLE
from wbc.scenario import ContactParameters, load_scenario

FRICTION_FIGURE = 0.9
"""A scenario gets the figure of the commanded friction use when a run's f* went above this
fraction of the cone (``max_cmd_friction_use``)."""

SUMMARY_COLUMNS = (
    "scenario",
    "backend",
    "outcome",
    "fall_time_s",
    "momentum_linear_rms_kgm_per_s",
    "momentum_angular_rms_kgm2_per_s",
    "com_error_rms_m",
    "posture_error_rms_rad",
    "min_cop_margin_m",
    "max_friction_use",
    "max_cmd_friction_use",
    "steps_meas_outside_K",
    "fallbacks",
    "step_time_median_us",
    "step_time_p99_us",
)


#: Columns of the per-step logs that hold text (or booleans); all others hold numbers.
_LOG_TEXT = ("phase", "active", "status", "fallback_reason")
#: ... of ``metrics_events.csv`` and of ``videos/videos.csv``.
_EVENT_TEXT = ("scenario", "backend", "backend_name", "event", "switching_foot", "foot", "role")
_VIDEO_TEXT = ("scenario", "kind", "file", "runs", "renderer", "reason")


def read_table(
    path: Path, required: tuple[str, ...], text: tuple[str, ...] = (), rows: bool = True
) -> pd.DataFrame:
    """A CSV table of a comparison directory, checked: the ``required`` columns present, the
    ``text`` ones read as text (an empty field as ``""``), every other column numbers (or
    booleans; a table of no rows has only its header).

    Args:
        path: The file.
        required: Columns it must have.
        text: Columns of text.
        rows: It must have a row (else an empty file is an empty table).

    Raises:
        WbcError: The file is missing, unreadable, empty, not CSV or not the table wbc
            writes; the message names it.
    """
    try:
        table = pd.read_csv(path, dtype=dict.fromkeys(text, str))
    except FileNotFoundError:
        raise WbcError(f"{path} is missing: the comparison directory is incomplete") from None
    except pd.errors.EmptyDataError:
        if rows:
            raise WbcError(f"{path} is empty: the comparison directory is damaged") from None
        return pd.DataFrame()
    except OSError as exc:
        raise WbcError(f"cannot read {path}: {exc.strerror}") from None
    except (ValueError, pd.errors.ParserError) as exc:  # UnicodeDecodeError is a ValueError
        raise WbcError(f"{path} is not a CSV table wbc wrote ({shorten(str(exc), 120)})") from None
    missing = [c for c in required if c not in table.columns]
    if missing:
        raise WbcError(f"{path} is not a table wbc wrote: no column {', '.join(missing)}")
    if rows and table.empty:
        raise WbcError(f"{path} has no rows: the comparison directory is damaged")
    for column in table.columns:
        if column in text:
            table[column] = table[column].fillna("")
        elif len(table) and not pd.api.types.is_numeric_dtype(table[column]):
            raise WbcError(f"{path}: the column {shorten(str(column), 60)} holds text, not numbers")
    return table


def _load_logs(directory: Path, scenario: str, labels: list[str]) -> dict[str, pd.DataFrame]:
    from wbc.compare import log_path

    logs = {}
    for label in labels:
        try:
            path = log_path(directory, scenario, label)
        except ValueError as exc:
            raise WbcError(f"{directory / 'metrics.csv'}: a run is named badly: {exc}") from None
        logs[label] = read_table(path, ("time", "phase", "active"), _LOG_TEXT, rows=False)
    return logs


def _recorded_scenarios(directory: Path) -> dict[Path, tuple[str, dict]]:
    """The text and document of each ``scenarios/*.yaml`` of a comparison directory."""
    from wbc.robot.config import parse_yaml, read_text_file

    recorded = {}
    for path in sorted((directory / "scenarios").glob("*.yaml")):
        text = read_text_file(path, ConfigError, "recorded scenario")
        try:
            document = parse_yaml(text, str(path))
        except yaml.YAMLError as exc:
            raise WbcError(f"{path}: not valid YAML: {shorten(str(exc))}") from None
        if not isinstance(document, dict):
            raise WbcError(f"{path}: not a scenario (expected a mapping)")
        recorded[path] = (text, document)
    return recorded


def _fmt(value: float, unit: str) -> str:
    return "n/a" if pd.isna(value) else f"{value:.3g} {unit}"


def near_cone(table: pd.DataFrame) -> bool:
    """Whether a run of the metrics rows ``table`` commanded wrenches within
    ``1 - FRICTION_FIGURE`` of the friction cone (``max_cmd_friction_use``)."""
    return bool(
        "max_cmd_friction_use" in table and (table["max_cmd_friction_use"] > FRICTION_FIGURE).any()
    )


def _signed_cm(value_m: float) -> str:
    return "n/a" if pd.isna(value_m) else f"{100 * value_m:+.2f}"


class PushPrediction(NamedTuple):
    """What the runs' linear momentum loops predict for one scenario's pushes.

    Attributes:
        axes: World axes along which a disturbance pushes (0 x, 1 y, 2 z).
        start: Start of the first disturbance, s.
        predicted: Per run label, the predicted CoM error, m, shape (log rows, 3).
    """

    axes: tuple[int, ...]
    start: float
    predicted: dict[str, np.ndarray]


def predict_pushes(
    scenario_file: Path, logs: Mapping[str, pd.DataFrame], masses: dict[str, float]
) -> PushPrediction | None:
    """The runs' linear-loop predictions for the pushes of a recorded scenario; None when it
    pushes nowhere. ``masses`` caches the robots' masses by robot name."""
    from wbc.robot import build_description, load_robot_config
    from wbc.robot.model import RobotModel
    from wbc.sim.linear_model import predicted_com_error, push_axes

    scenario = load_scenario(scenario_file)
    axes = push_axes(scenario)
    if not axes:
        return None
    if scenario.robot not in masses:
        description = build_description(load_robot_config(scenario.robot))
        masses[scenario.robot] = RobotModel(description).mass
    mass = masses[scenario.robot]
    predicted = {
        label: predicted_com_error(
            scenario, scenario.backend_run(label), mass, log["time"].to_numpy()
        )
        for label, log in logs.items()
    }
    return PushPrediction(axes, min(d.start for d in scenario.disturbances), predicted)


def push_sentence(
    scenario: str, logs: Mapping[str, pd.DataFrame], push: PushPrediction, fell: set[str]
) -> str:
    """The predicted excursion of each run and how far MuJoCo left its prediction (up to the
    fall for the runs in ``fell``)."""
    parts = []
    for label, log in logs.items():
        after, measured = com_error_since(log, push.start)
        if not after.any():
            continue
        predicted = push.predicted[label][after][:, push.axes]
        peak = float(np.abs(predicted).max())
        deviation = float(np.abs(measured[:, push.axes] - predicted).max())
        ending = " before it fell" if label in fell else ""
        parts.append(
            f"{label} {100 * peak:.2f} cm, left by {deviation / max(peak, 1e-12):.0%}{ending}"
        )
    names = ", ".join("xyz"[a] for a in push.axes)
    return (
        f"{scenario}: largest CoM excursion along {names} that each run's linear momentum loop "
        "predicts for the pushes (its wrenches realised, its constraints inactive; "
        "docs/jerk.md), and the largest deviation of MuJoCo's from it as a fraction of it: "
        + "; ".join(parts)
        + "."
    )


def regenerate_report(
    directory: str | Path, video: bool = False, jobs: int = 1, progress: bool | None = None
) -> Path:
    """``wbc report DIR``: rewrite ``DIR/index.html`` of a comparison directory in place,
    holding the directory's lock (:class:`wbc.outputs.ResumableDirectory`).

    Args:
        directory: A comparison directory written by wbc.
        video: First render the videos from ``logs/*.npz`` into ``DIR/videos``
            (:func:`wbc.report.video.write_videos`; each file listed in the manifest before
            it is moved into place), after every file was checked.
        jobs: Videos rendered at once (at least one per core).
        progress: Print progress on stderr (None: on a terminal).

    Raises:
        WbcError: ``directory`` is not a comparison directory written by wbc, another command
            is writing it, or one of its files is missing or damaged (before any rendering).
    """
    from wbc.compare import COMPARISON
    from wbc.outputs import ResumableDirectory
    from wbc.report.video import write_videos

    with ResumableDirectory(directory, COMPARISON, create=False) as output:
        comparison = read_comparison(output.path)
        scenarios = comparison.scenarios
        if video:
            meter = Progress(len(scenarios), "video", enabled=progress)
            write_videos(
                output.path,
                [(scenario, comparison.labels(scenario)) for scenario in scenarios],
                jobs,
                done=lambda entry: meter.done(f"{entry.scenario} ({entry.kind})"),
                add=output.add,
            )
        output.add(["index.html"])
        meter = Progress(len(scenarios), "report", enabled=progress)
        return write_compare_report(output.path, meter)


REASON_LENGTH = 48
"""Longest outcome reason shown in a verdict-matrix cell, characters (all of it on hover)."""


def _badge(outcome: str, reason: str = "") -> str:
    title = f' title="{html.escape(reason, quote=True)}"' if reason else ""
    label = html.escape(str(outcome))
    return f'<span class="badge {outcome_class(outcome)}"{title}>{label}</span>'


def _num(value: float, digits: int = 3) -> str:
    return "n/a" if not np.isfinite(value) else f"{value:.{digits}g}"


def _swatches(styles: Mapping[str, figures.Style]) -> str:
    dash = {"-": "solid", "--": "dashed", "-.": "dashed", ":": "dotted"}
    items = "".join(
        f'<span style="white-space:nowrap;margin-right:1em"><span class="swatch" '
        f'style="border-top:3px {dash[s.linestyle]} {to_hex(s.color)}"></span>'
        f"{html.escape(label)}</span>"
        for label, s in styles.items()
    )
    return f'<p class="caption">Runs, in every figure: {items}</p>'


def verdict_matrix(verdicts: Sequence[ScenarioVerdict], feet: tuple[str, ...]) -> str:
    """The verdict matrix as trusted HTML: per scenario a row with its sentence, then a row per
    run with its outcome (its events below it), its counted failures and the numbers that
    decide."""
    window = round(metrics.CHANGE_WINDOW * 1000)
    head = ["run", "outcome", "fallback / saturated / outside-K steps"]
    head += [
        f"{kind} {foot}: f* / f change over {window} ms [N]"
        for kind in EVENT_KINDS
        for foot in feet
    ]
    head += [f"{kind}: total f*_z change [N, % m g]" for kind in EVENT_KINDS]
    head += ["momentum error RMS, common window: linear [kg m/s] / angular [kg m²/s]"]
    rows = ["<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    span = len(head)
    for verdict in verdicts:
        rows.append(
            f'<tr class="scenario"><th colspan="{span}" style="font-weight:normal;'
            f'background:#e8eef6"><b>{html.escape(verdict.scenario)}'
            f"</b> — {html.escape(verdict.line.split(': ', 1)[1])}</th></tr>"
        )
        for run in verdict.runs:
            cells = [f"<td>{html.escape(run.label)}</td>"]
            outcome = _badge(run.outcome, run.reason)
            if outcome_class(run.outcome) != "ok":
                outcome += f" at {_num(run.decided_s, 4)} s"
            if run.reason:
                outcome += (
                    f'<br><span class="caption" title="{html.escape(run.reason, quote=True)}">'
                    f"{html.escape(shorten(run.reason, REASON_LENGTH))}</span>"
                )
            if run.dominated:
                outcome += (
                    f' <span class="badge warn">mostly fallbacks: {run.fallbacks} of '
                    f"{run.steps} steps</span>"
                )
            if run.events:
                outcome += (
                    f'<br><span class="caption" title="{html.escape(run.events, quote=True)}">'
                    f"events: {html.escape(shorten(run.events, REASON_LENGTH))}</span>"
                )
            cells.append(f"<td>{outcome}</td>")
            counts = f"{run.fallbacks} / {run.saturated} / {run.outside_k}"
            if run.counted:
                counts = (
                    f'<span class="badge warn" title="{html.escape(run.counted, quote=True)}">'
                    f"{counts}</span>"
                )
            cells.append(f'<td class="num">{counts}</td>')
            if not verdict.kinds:
                cells.append(
                    f'<td colspan="{len(EVENT_KINDS) * (len(feet) + 1)}" style="color:#777">'
                    "n/a: no contact switch in this scenario</td>"
                )
            else:
                for kind in EVENT_KINDS:
                    for foot in feet:
                        pair = run.changes.get((kind, foot))
                        text = "n/a" if pair is None else f"{_num(pair[0])} / {_num(pair[1])}"
                        cells.append(f'<td class="num">{text}</td>')
                for kind in EVENT_KINDS:
                    if kind in run.load:
                        text = f"{run.load[kind]:+.3g} ({100 * run.load_per_weight[kind]:+.1f} %)"
                    else:
                        text = "n/a"
                    cells.append(f'<td class="num">{text}</td>')
            cells.append(f'<td class="num">{_num(run.momentum[0])} / {_num(run.momentum[1])}</td>')
            rows.append("<tr>" + "".join(cells) + "</tr>")
    return f'<div class="scroll"><table id="verdict-matrix">{"".join(rows)}</table></div>'


def _video_block(
    directory: Path, scenario: str, videos: pd.DataFrame | None, outcomes: Mapping[str, str]
) -> tuple[str, str, str, int] | None:
    """``(kind, file, trusted header html or reason, tiles)`` of a scenario's video entry."""
    if videos is None:
        return None
    rows = videos[videos["scenario"] == scenario]
    if not len(rows):
        return None
    row = rows.iloc[0]
    labels = [label for label in str(row["runs"]).split("+") if label]
    width = 100 / max(len(labels), 1)
    tiles = "".join(
        f'<div style="width:{width:.3f}%;text-align:center;font-size:.85em">'
        f"{html.escape(label)} {_badge(outcomes.get(label, 'unknown'))}</div>"
        for label in labels
    )
    header = f'<div style="display:flex">{tiles}</div>'
    kind = str(row["kind"])
    if kind in ("video", "keyframes") and (directory / str(row["file"])).is_file():
        extra = header if kind == "video" else str(row["reason"])
        return kind, str(row["file"]), extra, len(labels)
    reason = str(row["reason"]) or "the file is missing"
    return "none", "", reason, len(labels)


class Comparison(NamedTuple):
    """The files of a comparison directory, read and checked (:func:`read_comparison`).

    Attributes:
        metrics: ``metrics.csv``.
        runs: ``runs.csv`` (empty text fields as ``""``).
        by_phase: ``metrics_by_phase.csv``.
        events: ``metrics_events.csv``, or the same computed from the logs for a directory
            made before it.
        videos: ``videos/videos.csv`` (None without it).
        recorded: The text and document of each ``scenarios/*.yaml``, by path.
        logs: Per scenario, the per-step log of each run label.
    """

    metrics: pd.DataFrame
    runs: pd.DataFrame
    by_phase: pd.DataFrame
    events: pd.DataFrame
    videos: pd.DataFrame | None
    recorded: dict[Path, tuple[str, dict]]
    logs: dict[str, dict[str, pd.DataFrame]]

    @property
    def scenarios(self) -> list[str]:
        """The scenarios in the order of ``metrics.csv``."""
        return list(dict.fromkeys(self.metrics["scenario"]))

    def labels(self, scenario: str) -> list[str]:
        """The run labels of a scenario, in the order of ``metrics.csv``."""
        return list(self.metrics.loc[self.metrics["scenario"] == scenario, "backend"])


def read_comparison(directory: str | Path) -> Comparison:
    """Every file the report reads from a comparison directory, checked.

    Raises:
        WbcError: ``directory`` is not a comparison directory, or one of its files is
            missing, empty or damaged (the message names it).
    """
    directory = Path(directory)
    if not (directory / "metrics.csv").is_file():
        raise WbcError(f"{directory} is not a comparison directory (no metrics.csv)")
    names = ("scenario", "backend")
    metrics_table = read_table(
        directory / "metrics.csv",
        (*names, "backend_name", "outcome", "fell", "fall_time_s"),
        (*names, "backend_name", "outcome"),
    )
    runs = read_table(
        directory / "runs.csv",
        (*names, "outcome"),
        (*names, "backend_name", "outcome", "outcome_reason", "events"),
    )
    # no rows when no run logged a step (each failed at its first)
    by_phase = read_table(
        directory / "metrics_by_phase.csv", (*names, "phase"), (*names, "phase"), rows=False
    )
    videos_file = directory / VIDEO_TABLE
    videos = (
        read_table(videos_file, VIDEO_COLUMNS, _VIDEO_TEXT, rows=False)
        if videos_file.is_file()
        else None
    )
    recorded = _recorded_scenarios(directory)
    logs_by_scenario = {
        scenario: _load_logs(
            directory,
            scenario,
            list(metrics_table.loc[metrics_table["scenario"] == scenario, "backend"]),
        )
        for scenario in dict.fromkeys(metrics_table["scenario"])
    }
    events_file = directory / "metrics_events.csv"
    if events_file.is_file():
        events = read_table(events_file, metrics.EVENT_COLUMNS, _EVENT_TEXT, rows=False)
        if not len(events.columns):
            raise WbcError(f"{events_file} is empty: the comparison directory is damaged")
    else:  # a comparison from before the file: the same metrics, from its logs
        scenario_docs = {path.stem: doc for path, (_, doc) in recorded.items()}
        events = _events_from_logs(logs_by_scenario, metrics_table, scenario_docs)
    return Comparison(metrics_table, runs, by_phase, events, videos, recorded, logs_by_scenario)


def write_compare_report(directory: str | Path, progress: Progress | None = None) -> Path:
    """Write ``directory/index.html`` from the comparison files in it.

    Args:
        directory: A comparison directory (:mod:`wbc.compare`).
        progress: Told when each scenario's section starts (:class:`wbc.progress.Progress`).

    Raises:
        WbcError: ``directory`` is not a comparison directory, or one of its files is
            missing, empty or damaged (the message names it).
    """
    directory = Path(directory)
    comparison = read_comparison(directory)
    metrics_table, runs, by_phase = comparison.metrics, comparison.runs, comparison.by_phase
    events, videos, recorded = comparison.events, comparison.videos, comparison.recorded
    logs_by_scenario = comparison.logs
    report = HtmlReport("wbc comparison", collect_run_header())

    scenario_docs = {path.stem: doc for path, (_, doc) in recorded.items()}
    scenarios = comparison.scenarios
    styles = figures.run_styles(list(metrics_table["backend"]))
    feet_of = {scenario: _feet(logs) for scenario, logs in logs_by_scenario.items()}
    all_feet = tuple(dict.fromkeys(f for feet in feet_of.values() for f in feet))
    outcomes = dict(zip(runs["scenario"] + "/" + runs["backend"], runs["outcome"], strict=True))
    verdicts = []
    for scenario in scenarios:
        rows = metrics_table[metrics_table["scenario"] == scenario].set_index("backend")
        verdicts.append(
            scenario_verdict(
                scenario,
                runs[runs["scenario"] == scenario],
                rows.get("fallbacks", pd.Series(dtype=float)).fillna(0).to_dict(),
                events[events["scenario"] == scenario],
                logs_by_scenario[scenario],
                feet_of[scenario],
                rows.get("steps_meas_outside_K", pd.Series(dtype=float)).fillna(0).to_dict(),
            )
        )

    report.section("Verdict")
    report.markup(verdict_matrix(verdicts, all_feet))
    report.markup(_swatches(styles))
    report.paragraph(
        f"How to read it: f* is the commanded force, f the measured one; a change is the "
        f"largest ||f(t + {round(metrics.CHANGE_WINDOW * 1000)} ms) - f(t)|| within "
        f"±{metrics.EVENT_WINDOW:g} s of the run's lift-offs (touch-downs) of the switching "
        "foot, the same for every control rate (metrics_events.csv has every event, with "
        "the peak force rates). The total-load change is the largest change over the same "
        "window of the sum of the commanded normal forces, as a fraction of the robot's weight "
        "m g. Momentum errors are RMS over the window every run of the scenario completed (from "
        "0 s to the first run's end), so a run that fell early is compared over the same "
        "time. Outcomes are those of runs.csv; a label this report does not know counts as a "
        f"failure. A run is 'mostly fallbacks' when more than {metrics.FALLBACK_DOMINATED:.0%} "
        "of its steps fell back (its backend did not choose those wrenches). The failures "
        "counted for every run are its fallback steps, its steps with a saturated torque "
        "(runs.csv) and its steps with a measured wrench of a foot in contact outside K "
        "(metrics.csv); its events (runs.csv: state-machine timeouts, the first fallback, "
        "MuJoCo's warnings) are below its outcome."
    )

    report.section("Contact events")
    if len(events):
        shown = events.drop(columns=["backend_name", "window_s"])
        report.table(
            shown,
            caption=f"Force continuity at each contact event (metrics_events.csv): peak rate "
            f"and {round(metrics.CHANGE_WINDOW * 1000)} ms change of each foot's force within "
            f"±{metrics.EVENT_WINDOW:g} s of the event, commanded and measured",
            float_format="{:.4g}",
        )
    else:
        report.paragraph("No run switched contacts: no event metrics (n/a).")

    report.section("Metrics")
    main = metrics_table[[c for c in SUMMARY_COLUMNS if c in metrics_table.columns]].copy()
    main.insert(
        3,
        "metrics over",
        [
            "whole run" if not ended_early(o) else f"until its end at {t:.4g} s"
            for o, t in zip(main["outcome"], metrics_table["simulated_s"], strict=True)
        ],
    )
    report.table(
        main,
        caption="Main metrics, each over the run's own log (a run that ended early: until its "
        f"end; the verdict compares over the common window); max_friction_use where the "
        f"measured f_z exceeds {metrics.LOADED_FZ:g} N (all in metrics.csv)",
    )
    report.table(
        runs,
        caption=(
            "Runs: outcome, events and real-time factor; slowest_pole_x_per_s is the slowest "
            "pole of the run's momentum loop along x, from its gains (docs/jerk.md): a push "
            "decays no faster"
        ),
    )
    report.begin_details("Momentum error per phase (metrics_by_phase.csv)")
    report.table(by_phase)
    report.end_details()

    masses: dict[str, float] = {}
    for k, scenario in enumerate(scenarios):
        if progress is not None:
            progress.start(scenario)
        logs = {label: log for label, log in logs_by_scenario[scenario].items() if len(log)}
        report.section(f"Scenario {scenario}")
        verdict = verdicts[k]
        report.paragraph(verdict.line)
        doc = scenario_docs.get(scenario, {})
        report.paragraph(" ".join(str(doc.get("description", "")).split()))
        scenario_outcomes = {
            label: outcomes.get(f"{scenario}/{label}", "unknown")
            for label in logs_by_scenario[scenario]
        }
        _add_video(report, directory, scenario, videos, scenario_outcomes)
        if not logs:
            if progress is not None:
                progress.done()
            continue
        ended = {label for label, o in scenario_outcomes.items() if ended_early(o)}
        feet = feet_of[scenario]
        scenario_file = directory / "scenarios" / f"{scenario}.yaml"
        push = None
        if scenario_file.is_file():
            try:
                push = predict_pushes(scenario_file, logs, masses)
            except WbcError as exc:  # a recorded file this version cannot read: say so
                report.paragraph(f"{scenario}: no linear-loop prediction of its pushes: {exc}")
        table = metrics_table[metrics_table["scenario"] == scenario]
        standing = table[[not ended_early(o) for o in table["outcome"]]]
        if len(standing) and "com_offset_end_x_m" in table:
            offsets = "; ".join(
                f"{r.backend} ("
                + ", ".join(_signed_cm(getattr(r, f"com_offset_end_{a}_m")) for a in "xyz")
                + " cm)"
                for r in standing.itertuples()
            )
            report.paragraph(
                f"{scenario}: CoM offset from its reference over the last second (x, y, z), "
                f"runs that completed: {offsets}."
            )
        if push is not None:
            report.paragraph(push_sentence(scenario, logs, push, ended))
        if near_cone(table):
            uses = "; ".join(
                f"{r.backend} {r.max_cmd_friction_use:.3f}" for r in table.itertuples()
            )
            report.paragraph(
                f"{scenario}: largest commanded friction use ||f_t|| / (mu f_z) of the wrenches "
                f"each backend chose (1: on the exact cone): {uses}."
            )
        groups = figures.event_groups(logs)
        for first in range(0, len(groups), figures.ZOOM_COLUMNS):
            chunk = groups[first : first + figures.ZOOM_COLUMNS]
            fig = figures.event_zoom(logs, chunk, feet, styles, ended)
            report.figure(
                fig,
                caption=f"Normal forces ±{figures.ZOOM:g} s around each contact event, each run "
                f"on its own event time (dashed line), {scenario}",
            )
        ft_offsets = (doc.get("measurement") or {}).get("offsets")
        fig_name = "Fig. 2-like" if ft_offsets else "Fig. 4-like"
        for foot in feet:
            fig = figures.foot_wrench_norms(logs, foot, "cmd", styles, ended)
            report.figure(
                fig,
                caption=f"Fig. 3-like: {foot}-foot commanded force and moment norms, {scenario}",
            )
        fig = figures.momentum_error_norms(logs, styles, ended)
        report.figure(
            fig, caption=f"{fig_name}: linear and angular momentum error norms, {scenario}"
        )
        fig = figures.posture_error(logs, styles, ended)
        report.figure(fig, caption=f"Fig. 5-like: joint position error norm, {scenario}")
        fig = figures.cop_traces(logs, _rectangles(doc, feet), styles, ended)
        report.figure(
            fig,
            caption=f"Measured CoP in the sole frames with the contact rectangles, where the "
            f"foot carries more than {metrics.LOADED_FZ:g} N, {scenario}",
        )
        if push is not None:
            fig = figures.push_response(logs, push.predicted, push.axes, push.start, styles, ended)
            report.figure(
                fig,
                caption="CoM error from the first push on: MuJoCo (lines) and the linear "
                f"momentum loop of each run's law (dots), {scenario}",
            )
        if near_cone(table):
            mu = float((doc.get("contacts") or {}).get("mu", ContactParameters().mu))
            fig = figures.commanded_friction_use(logs, feet, mu, styles, ended)
            report.figure(
                fig,
                caption=f"Commanded friction use (a run's f* came within {1 - FRICTION_FIGURE:.0%} "
                f"of the cone), {scenario}",
            )
        if progress is not None:
            progress.done()

    report.section("Wrench parametrisation coverage (Lemma 1)")
    for coverage in (sampled_coverage("paper"), sampled_coverage("radial")):
        closed = float(reachable_friction_fraction(coverage.min_theta, coverage.tangential))
        report.paragraph(
            f"Tangential map {coverage.tangential}, measured by sampling phi on a "
            f"{len(coverage.theta)}-direction grid: the smallest reachable fraction of mu f_z is "
            f"{coverage.min_fraction:.4f}, near {np.degrees(coverage.min_theta):.0f} deg "
            f"(closed form: {closed:.4f} "
            "there). Lemma 1 claims the map is onto K; a fraction below 1 means part of the "
            "friction disc is out of its reach."
        )

    sensitivity = directory / "sensitivity.csv"
    if sensitivity.is_file():
        from wbc.compare import SENSITIVITY_TABLE
        from wbc.sensitivity.icub import figure_backend_cop

        report.section("CoP sensitivity per backend")
        report.paragraph(
            "Static two-feet equilibria of the iCub along a lateral lean (xi = left hip roll, "
            "both soles flat; see docs/sensitivity.md): the force distribution each backend's "
            "criterion produces, its CoP in the sole frames (CoP_y = M_x / f_z) and the "
            "sensitivity eta = dCoP_y / dxi, m/rad."
        )
        summary = read_table(sensitivity, ("backend",), ("backend",))
        report.table(summary, caption="Summary per criterion")
        long_table = directory / SENSITIVITY_TABLE
        if long_table.is_file():
            table = read_table(long_table, ("backend", "xi"), ("backend", "status"))
            fig = figure_backend_cop(table)
            report.figure(fig, caption="Left-foot CoP_y and f_z, and eta of both feet, vs xi")

    report.section("Appendix: scenario files")
    report.paragraph(
        "Friction cones: the qp backend uses a polygon with N facets INSCRIBED in the friction "
        "cone (conservative: every wrench it allows is in the exact cone; N = n_facets of the "
        "run, 12 by default); socp and jerk use the exact cone. The simulator (MuJoCo) uses "
        "its own friction (simulation.friction) and cone type (simulation.cone) of the scenario."
    )
    for path, (text, _) in recorded.items():
        report.begin_details(f"scenarios/{path.name}")
        report.preformatted(text)
        report.end_details()
    return report.write(directory / "index.html")


def _add_video(
    report: HtmlReport,
    directory: Path,
    scenario: str,
    videos: pd.DataFrame | None,
    outcomes: Mapping[str, str],
) -> None:
    from wbc.compare import VIDEO_HINT

    block = _video_block(directory, scenario, videos, outcomes)
    if block is None:
        report.paragraph(f"No video of {scenario}: {VIDEO_HINT}")
        return
    kind, file, extra, tiles = block
    if kind == "video":
        report.video(
            file,
            width=TILE[0] * tiles,
            caption=f"{scenario}: every run on one clock (tiles left to right as labelled); "
            "green arrow: MuJoCo's contact force at its CoP, orange: the commanded f*, grey: "
            "the controllers' friction cone of each foot in contact; a run that ended stays "
            "on its last frame, darkened (red: a failure)",
            header_html=extra,
        )
    elif kind == "keyframes":
        report.image_file(file, caption=f"{scenario}: keyframes (no video: {extra})")
    else:
        report.paragraph(f"No video of {scenario}: {extra}")


def _events_from_logs(
    logs_by_scenario: Mapping[str, Mapping[str, pd.DataFrame]],
    metrics_table: pd.DataFrame,
    scenario_docs: Mapping[str, dict],
) -> pd.DataFrame:
    """``metrics_events.csv`` computed from the logs (:func:`wbc.metrics.event_metrics`)."""
    from wbc.compare import robot_weight

    backends = dict(zip(metrics_table["backend"], metrics_table["backend_name"], strict=True))
    tables = [
        metrics.event_metrics(
            log,
            _feet(logs),
            scenario,
            label,
            backends.get(label, label),
            robot_weight(scenario_docs.get(scenario, {}).get("robot", "iCubGazeboV2_5")),
        )
        for scenario, logs in logs_by_scenario.items()
        for label, log in logs.items()
    ]
    tables = [t for t in tables if len(t)] or [pd.DataFrame(columns=list(metrics.EVENT_COLUMNS))]
    return pd.concat(tables, ignore_index=True)


def _feet(logs: Mapping[str, pd.DataFrame]) -> tuple[str, ...]:
    columns: list[str] = next((list(log.columns) for log in logs.values() if len(log.columns)), [])
    return tuple(sorted({c.split("_cmd_")[0] for c in columns if c.endswith("_cmd_fx")}))


def _rectangles(
    doc: dict, feet: tuple[str, ...]
) -> dict[str, tuple[tuple[float, float], tuple[float, float]]]:
    from wbc.robot.config import load_robot_config

    config = load_robot_config(doc.get("robot", "iCubGazeboV2_5"))
    return {
        foot: (config.feet[foot].x, config.feet[foot].y) for foot in feet if foot in config.feet
    }
