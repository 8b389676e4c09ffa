"""The comparison report: ``index.html`` of a directory written by :mod:`wbc.compare`.

Everything in the report is read back from the directory's CSV files and logs, so
``wbc report DIR`` regenerates it without running anything (:func:`regenerate_report`). The
summary sentences are computed from the measured metrics; nothing in them is written in
advance. A missing, empty or damaged file of the directory is an error naming it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import yaml

from wbc.exceptions import ConfigError, WbcError, shorten
from wbc.metrics import com_error_since
from wbc.parametrization import reachable_friction_fraction, sampled_coverage
from wbc.report import figures
from wbc.report.html import HtmlReport, collect_run_header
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


def read_table(
    path: Path, required: tuple[str, ...], text: tuple[str, ...] = (), rows: bool = True
) -> pd.DataFrame:
    """A CSV table of a comparison directory, checked: the ``required`` columns present, the
    ``text`` ones read as text, every other column numbers (or booleans).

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
        if column not in text and not pd.api.types.is_numeric_dtype(table[column]):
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


def stance_foot(log: pd.DataFrame, feet: tuple[str, ...]) -> str | None:
    """The foot in contact at every logged step of a run that switches contacts, if any."""
    if log["active"].nunique() < 2:
        return None
    for foot in feet:
        if log["active"].str.split("+").apply(lambda a, f=foot: f in a).all():
            return foot
    return None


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


def summarize(metrics: pd.DataFrame, stance: dict[str, str]) -> list[str]:
    """Sentences comparing the backends, computed from the metrics table.

    Args:
        metrics: The ``metrics.csv`` table.
        stance: Stance foot per scenario that has contact switches.
    """
    sentences = []
    for scenario, table in metrics.groupby("scenario", sort=False):
        fell = table[table["fell"].astype(bool)]
        if len(fell):
            who = ", ".join(
                f"{r.backend} ({r.outcome} at {r.fall_time_s:.2f} s)" for r in fell.itertuples()
            )
            sentences.append(f"{scenario}: did not complete: {who}.")
        else:
            sentences.append(f"{scenario}: every backend completed the scenario without falling.")
        foot = stance.get(scenario)
        if foot:
            column = f"{foot}_cmd_max_switch_jump_N"
            jumps = "; ".join(
                f"{r.backend} {_fmt(getattr(r, column), 'N')}" for r in table.itertuples()
            )
            sentences.append(
                f"{scenario}: largest one-step jump of the commanded {foot}-foot (stance) force "
                f"within ±50 ms of a contact switch: {jumps}."
            )
            jerk = table[table["backend_name"] == "jerk"]
            others = table[table["backend_name"] != "jerk"]
            if len(jerk) and len(others):
                ratio = others[column].min() / max(jerk[column].max(), 1e-12)
                sentences.append(
                    f"{scenario}: the largest jerk stance-foot jump is {ratio:.3g} times smaller "
                    "than the smallest of the other backends' (a ratio below 1 means larger)."
                )
        lin = "; ".join(
            f"{r.backend} {_fmt(r.momentum_linear_rms_kgm_per_s, 'kg m/s')}"
            for r in table.itertuples()
        )
        ang = "; ".join(
            f"{r.backend} {_fmt(r.momentum_angular_rms_kgm2_per_s, 'kg m²/s')}"
            for r in table.itertuples()
        )
        sentences.append(f"{scenario}: RMS linear momentum error: {lin}.")
        sentences.append(f"{scenario}: RMS angular momentum error: {ang}.")
        if near_cone(table):
            uses = "; ".join(
                f"{r.backend} {r.max_cmd_friction_use:.3f}" for r in table.itertuples()
            )
            sentences.append(
                f"{scenario}: largest commanded friction use ||f_t|| / (mu f_z) of the wrenches "
                f"each backend chose (1: on the exact cone): {uses}."
            )
        standing = table[~table["fell"].astype(bool)]
        if len(standing) and "com_offset_end_x_m" in table:
            offsets = "; ".join(
                f"{r.backend} ("
                + ", ".join(_signed_cm(getattr(r, f"com_offset_end_{a}_m")) for a in "xyz")
                + " cm)"
                for r in standing.itertuples()
            )
            sentences.append(
                f"{scenario}: CoM offset from its reference over the last second (x, y, z), "
                f"runs that completed: {offsets}."
            )
    return sentences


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


def regenerate_report(directory: str | Path) -> Path:
    """``wbc report DIR``: rewrite ``DIR/index.html`` of a comparison directory in place,
    holding the directory's lock (:class:`wbc.outputs.ResumableDirectory`).

    Raises:
        WbcError: ``directory`` is not a comparison directory written by wbc, another command
            is writing it, or one of its files is missing or damaged.
    """
    from wbc.compare import COMPARISON
    from wbc.outputs import ResumableDirectory

    with ResumableDirectory(directory, COMPARISON, create=False) as output:
        output.add(["index.html"])
        return write_compare_report(output.path)


def write_compare_report(directory: str | Path) -> Path:
    """Write ``directory/index.html`` from the comparison files in it.

    Raises:
        WbcError: ``directory`` is not a comparison directory, or one of its files is
            missing, empty or damaged (the message names it).
    """
    directory = Path(directory)
    if not (directory / "metrics.csv").is_file():
        raise WbcError(f"{directory} is not a comparison directory (no metrics.csv)")
    names = ("scenario", "backend")
    metrics = read_table(
        directory / "metrics.csv",
        (*names, "backend_name", "outcome", "fell", "fall_time_s"),
        (*names, "backend_name", "outcome"),
    )
    runs = read_table(
        directory / "runs.csv",
        (*names, "outcome"),
        (*names, "backend_name", "outcome", "outcome_reason", "events"),
    )
    by_phase = read_table(directory / "metrics_by_phase.csv", (*names, "phase"), (*names, "phase"))
    recorded = _recorded_scenarios(directory)
    report = HtmlReport("wbc comparison", collect_run_header())

    report.section("Scenarios")
    rows = []
    scenario_docs = {}
    for path, (_, doc) in recorded.items():
        scenario_docs[path.stem] = doc
        rows.append(
            {
                "scenario": path.stem,
                "description": " ".join(str(doc.get("description", "")).split()),
                "file": f"scenarios/{path.name}",
            }
        )
    report.table(pd.DataFrame(rows))
    for path, (text, _) in recorded.items():
        report.paragraph(f"Configuration {path.name}:")
        report.preformatted(text)
    report.paragraph(
        "Friction cones: the qp backend uses a polygon with N facets INSCRIBED in the friction "
        "cone (conservative: every wrench it allows is in the exact cone; N = n_facets of the "
        "run, 12 by default); socp and jerk use the exact cone. The simulator (MuJoCo) uses "
        "its own friction (simulation.friction) and cone type (simulation.cone) of the scenario."
    )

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

    report.section("Summary")
    stance: dict[str, str] = {}
    logs_by_scenario = {}
    pushes: dict[str, PushPrediction] = {}
    unpredicted: dict[str, str] = {}
    masses: dict[str, float] = {}
    for scenario, table in metrics.groupby("scenario", sort=False):
        logs = _load_logs(directory, scenario, list(table["backend"]))
        logs_by_scenario[scenario] = logs
        feet = tuple(
            sorted(
                {c.split("_cmd_")[0] for c in next(iter(logs.values())).columns if "_cmd_fx" in c}
            )
        )
        foot = next((stance_foot(log, feet) for log in logs.values() if len(log)), None)
        if foot:
            stance[scenario] = foot
        scenario_file = directory / "scenarios" / f"{scenario}.yaml"
        nonempty = {label: log for label, log in logs.items() if len(log)}
        if scenario_file.is_file() and nonempty:
            try:
                push = predict_pushes(scenario_file, nonempty, masses)
            except WbcError as exc:  # a recorded file this version cannot read: say so
                unpredicted[scenario] = str(exc)
                continue
            if push is not None:
                pushes[scenario] = push
    for sentence in summarize(metrics, stance):
        report.paragraph(sentence)
    for scenario, push in pushes.items():
        table = metrics[metrics["scenario"] == scenario]
        fell = set(table.loc[table["fell"].astype(bool), "backend"])
        report.paragraph(push_sentence(scenario, logs_by_scenario[scenario], push, fell))
    for scenario, reason in unpredicted.items():
        report.paragraph(f"{scenario}: no linear-loop prediction of its pushes: {reason}")

    report.section("Metrics")
    report.table(
        metrics[[c for c in SUMMARY_COLUMNS if c in metrics.columns]],
        caption="Main metrics (all in metrics.csv)",
    )
    continuity = [c for c in metrics.columns if "switch_jump" in c or "max_force_rate" in c]
    report.table(metrics[["scenario", "backend", *continuity]], caption="Force continuity")
    report.table(
        runs,
        caption=(
            "Runs: outcome, events and real-time factor; slowest_pole_x_per_s is the slowest "
            "pole of the run's momentum loop along x, from its gains (docs/jerk.md): a push "
            "decays no faster"
        ),
    )
    report.table(by_phase, caption="Momentum error per phase")

    for scenario, logs in logs_by_scenario.items():
        logs = {label: log for label, log in logs.items() if len(log)}
        if not logs:
            continue
        report.section(f"Scenario {scenario}")
        feet = tuple(
            sorted(
                {c.split("_cmd_")[0] for c in next(iter(logs.values())).columns if "_cmd_fx" in c}
            )
        )
        doc = scenario_docs.get(scenario, {})
        offsets = (doc.get("measurement") or {}).get("offsets")
        fig_name = "Fig. 2-like" if offsets else "Fig. 4-like"
        for foot in feet:
            fig = figures.foot_wrench_norms(logs, foot, "cmd")
            report.figure(
                fig,
                caption=f"Fig. 3-like: {foot}-foot commanded force and moment norms, {scenario}",
            )
            plt.close(fig)
        fig = figures.momentum_error_norms(logs)
        report.figure(
            fig, caption=f"{fig_name}: linear and angular momentum error norms, {scenario}"
        )
        plt.close(fig)
        fig = figures.posture_error(logs)
        report.figure(fig, caption=f"Fig. 5-like: joint position error norm, {scenario}")
        plt.close(fig)
        rectangles = _rectangles(doc, feet)
        fig = figures.cop_traces(logs, rectangles)
        report.figure(
            fig, caption=f"Measured CoP in the sole frames with the contact rectangles, {scenario}"
        )
        plt.close(fig)
        push = pushes.get(scenario)
        if push is not None:
            fig = figures.push_response(logs, push.predicted, push.axes, push.start)
            report.figure(
                fig,
                caption="CoM error from the first push on: MuJoCo (solid) and the linear "
                f"momentum loop of each run's law (dashed), {scenario}",
            )
            plt.close(fig)
        table = metrics[metrics["scenario"] == scenario]
        if near_cone(table):
            mu = float((doc.get("contacts") or {}).get("mu", ContactParameters().mu))
            fig = figures.commanded_friction_use(logs, feet, mu)
            report.figure(
                fig,
                caption=f"Commanded friction use (a run's f* came within {1 - FRICTION_FIGURE:.0%} "
                f"of the cone), {scenario}",
            )
            plt.close(fig)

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
            plt.close(fig)
    return report.write(directory / "index.html")


def _rectangles(
    doc: dict, feet: tuple[str, ...]
) -> dict[str, tuple[tuple[float, float], tuple[float, float]]]:
    from wbc.robot.config import load_robot_config

    config = load_robot_config(doc.get("robot", "iCubGazeboV2_5"))
    return {
        foot: (config.feet[foot].x, config.feet[foot].y) for foot in feet if foot in config.feet
    }
