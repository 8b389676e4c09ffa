"""``DIR/index.html`` of a sweep, and the tables behind it as CSV files.

Sections (each when the sweep has what it needs): what ran (runs, results, no-result rows
by status); survival per backend with Wilson 95 % intervals, per backend and push phase,
and per value of every other grid axis; polar survival maps (push direction x magnitude,
one per backend and phase); the largest survived push per direction (bisections); paired
differences between backends over the same variants and seeds; metric distributions (box
plots over the survived runs); the tuning protocol's training and held-out tables and the
Pareto front of momentum error against force continuity; the runs without a result; the spec.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.projections.polar import PolarAxes

from wbc.report.html import DEFAULT_PACKAGES, HtmlReport, collect_run_header
from wbc.sim.outcome import OUTCOMES
from wbc.sweep import stats
from wbc.sweep import tune as tuning
from wbc.sweep.plan import LimitTask, RunTask, SweepPlan
from wbc.sweep.spec import SweepSpec
from wbc.sweep.store import SweepStore

__all__ = ["DISTRIBUTION_METRICS", "write_report"]

#: Metrics shown as distributions and compared pair by pair (column, label).
DISTRIBUTION_METRICS = (
    ("momentum_linear_rms_kgm_per_s", "linear momentum error RMS, kg m/s"),
    ("momentum_angular_rms_kgm2_per_s", "angular momentum error RMS, kg m^2/s"),
    ("force_rate_max_N_per_s", "largest commanded force rate of a foot, N/s"),
    ("com_error_max_m", "largest CoM error, m"),
    ("min_cop_margin_m", "smallest CoP margin to a sole edge, m"),
)
PACKAGES = (*DEFAULT_PACKAGES, "dask", "distributed", "pyarrow", "tqdm")
#: The outcome labels, from the best to the worst.
_OUTCOMES = tuple(reversed(OUTCOMES))
_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown")


def _sectors(directions: np.ndarray) -> tuple[np.ndarray, float]:
    """Sector centres and width, deg: the distinct directions when there are few (width
    their smallest spacing), else 12 sectors of 30 deg."""
    distinct = np.unique(directions)
    if len(distinct) > 36:
        return np.arange(12) * 30.0, 30.0
    if len(distinct) == 1:
        return distinct, 360.0
    gaps = np.diff(np.append(distinct, distinct[0] + 360.0))
    return distinct, float(gaps.min())


def _rings(magnitudes: np.ndarray) -> np.ndarray:
    """Ring edges, N: around the distinct magnitudes when there are few, else 8 even rings."""
    distinct = np.unique(magnitudes)
    if len(distinct) > 24:
        return np.linspace(distinct[0], distinct[-1], 9)
    if len(distinct) == 1:
        return np.array([0.0, max(distinct[0], 1.0) * 1.2])
    mids = (distinct[1:] + distinct[:-1]) / 2
    first = max(distinct[0] - (mids[0] - distinct[0]), 0.0)
    return np.concatenate([[first], mids, [distinct[-1] + (distinct[-1] - mids[-1])]])


def survival_map(rows: pd.DataFrame, backends: Sequence[str], phase: str) -> Figure:
    """Polar heat maps of the survival rate over push direction and magnitude, one per
    backend (rows with a result only; a cell without runs is left blank)."""
    from matplotlib import cm, colors

    ok = rows[rows["status"] == "ok"]
    directions = ok["push_direction_deg"].to_numpy(float) % 360.0
    centres, width = _sectors(directions)
    edges = _rings(ok["push_magnitude_N"].to_numpy(float))
    offset = (directions[:, None] - centres[None, :] + 180.0) % 360.0 - 180.0
    sector = np.abs(offset).argmin(axis=1)
    ring = np.clip(
        np.searchsorted(edges, ok["push_magnitude_N"].to_numpy(float)) - 1, 0, len(edges) - 2
    )
    colour_map, norm = matplotlib.colormaps["RdYlGn"], colors.Normalize(0.0, 1.0)
    fig = Figure(figsize=(4.2 * len(backends) + 1.0, 4.4))
    for i, backend in enumerate(backends):
        ax = cast(PolarAxes, fig.add_subplot(1, len(backends), i + 1, projection="polar"))
        mine = (ok["backend"] == backend).to_numpy()
        survived = ok["survived"].astype(bool).to_numpy()
        for s in range(len(centres)):
            for r in range(len(edges) - 1):
                cell = mine & (sector == s) & (ring == r)
                if cell.any():
                    ax.bar(
                        np.radians(centres[s]),
                        edges[r + 1] - edges[r],
                        width=np.radians(width),
                        bottom=edges[r],
                        color=colour_map(norm(survived[cell].mean())),
                        edgecolor="white",
                        linewidth=0.5,
                    )
        ax.set_ylim(0.0, edges[-1])
        ax.set_title(f"{backend} ({phase})", pad=14)
        ax.set_theta_zero_location("N")  # forward (+x) up, left (+y) to the left
        ax.set_rlabel_position(200)
    mappable = cm.ScalarMappable(norm=norm, cmap=colour_map)
    fig.colorbar(mappable, ax=fig.axes, shrink=0.7, label="survival rate")
    return fig


def limits_figure(limits: pd.DataFrame, backends: Sequence[str], phase: str) -> Figure:
    """Largest survived push (N) per direction and backend: the median over the bisections
    of each direction (seeds, other axes), every bisection as a dot."""
    fig = Figure(figsize=(5.2, 5.0))
    ax = cast(PolarAxes, fig.add_subplot(projection="polar"))
    ok = limits[limits["status"] == "ok"]
    for i, backend in enumerate(backends):
        mine = ok[ok["backend"] == backend]
        if mine.empty:
            continue
        theta = np.radians(mine["push_direction_deg"].to_numpy(float))
        ax.plot(theta, mine["withstood_N"], "o", ms=3, alpha=0.4, color=_COLOURS[i % 6])
        median = mine.groupby("push_direction_deg")["withstood_N"].median()
        angles = np.radians(np.append(median.index.to_numpy(float), median.index[0]))
        ax.plot(
            angles,
            np.append(median.to_numpy(), median.iloc[0]),
            "-",
            color=_COLOURS[i % 6],
            label=backend,
        )
    ax.set_theta_zero_location("N")
    ax.set_title(f"largest survived push, N ({phase})", pad=14)
    ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.15), fontsize=8)
    return fig


def distributions_figure(rows: pd.DataFrame, backends: Sequence[str]) -> Figure:
    """Box plots of :data:`DISTRIBUTION_METRICS` per backend over the survived runs."""
    alive = rows[(rows["status"] == "ok") & rows["survived"].astype(bool)]
    shown = [(c, label) for c, label in DISTRIBUTION_METRICS if c in alive.columns]
    fig = Figure(figsize=(3.4 * len(shown), 3.6))
    for i, (column, label) in enumerate(shown):
        ax = fig.add_subplot(1, len(shown), i + 1)
        data = [alive.loc[alive["backend"] == b, column].dropna().to_numpy(float) for b in backends]
        ax.boxplot(data, tick_labels=list(backends), showfliers=True)
        ax.set_title(label, fontsize=8)
        ax.tick_params(labelsize=8)
    fig.tight_layout()
    return fig


def pareto_figure(ranking: pd.DataFrame) -> Figure:
    """Momentum error against force continuity of every training evaluation per backend; the
    Pareto front (among each backend's evaluations of highest survival) joined by a line."""
    fig = Figure(figsize=(6.0, 4.4))
    ax = fig.add_subplot()
    for i, (backend, group) in enumerate(ranking.groupby("backend", sort=True)):
        colour = _COLOURS[i % 6]
        finite = group[np.isfinite(group["momentum"]) & np.isfinite(group["continuity"])]
        ax.scatter(finite["continuity"], finite["momentum"], s=12, alpha=0.4, color=colour)
        top = finite[finite["survived"] == finite["survived"].max()] if len(finite) else finite
        if len(top):
            front = top[stats.pareto_front(top[["continuity", "momentum"]].to_numpy())]
            front = front.sort_values("continuity")
            ax.plot(front["continuity"], front["momentum"], "o-", color=colour, label=backend)
        default = finite[finite["gains_id"] == tuning.DEFAULT]
        ax.scatter(default["continuity"], default["momentum"], marker="x", s=50, color=colour)
    ax.set_xlabel("largest commanded force rate, N/s (median over survived runs)")
    ax.set_ylabel("linear momentum error RMS, kg m/s (median)")
    if (ranking["continuity"] > 0).any():
        ax.set_xscale("log")
    else:  # no evaluation has a survived run (or a result): the tables say why
        ax.text(0.5, 0.5, "no evaluation with a survived run", ha="center", transform=ax.transAxes)
    ax.set_title("tuning: evaluations (dots), Pareto front (line), defaults (x)", fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _with_force_rate(rows: pd.DataFrame) -> pd.DataFrame:
    if rows.empty or not any(c.endswith("_cmd_max_force_rate_N_per_s") for c in rows.columns):
        return rows
    return rows.assign(force_rate_max_N_per_s=tuning.continuity(rows))


def write_report(
    store: SweepStore, plan: SweepPlan, tasks: Sequence[RunTask], limit_tasks: Sequence[LimitTask]
) -> None:
    """Write ``index.html`` and the CSV tables of the current plan's results."""
    from wbc.sweep.run import plan_frame

    spec = plan.spec
    frame = _with_force_rate(plan_frame(tasks, store.read("results")))
    runs = frame[frame["set"] != "nominal"] if len(frame) else frame
    backends = sorted(runs["backend"].unique()) if len(runs) else []
    # an axis over another run's options repeats that run in the plan: count it once
    distinct = runs.drop_duplicates("run_id") if len(runs) else runs
    report = HtmlReport(f"Sweep {spec.name}", collect_run_header(PACKAGES))
    report.section("What ran")
    if spec.description:
        report.paragraph(spec.description.strip())
    counts = distinct["status"].value_counts().to_dict() if len(runs) else {}
    outcomes = (
        distinct.loc[distinct["status"] == "ok", "outcome"].value_counts() if len(runs) else {}
    )
    report.paragraph(
        f"{len(distinct)} runs planned ({len(spec.scenarios)} base scenario(s), backends "
        f"{', '.join(backends)}, seeds {', '.join(map(str, plan.all_seeds()))}); by status: "
        + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        + "; by outcome: "
        + (", ".join(f"{label} {outcomes[label]}" for label in _OUTCOMES if label in outcomes))
        + ". A run survived when it did not fail: its outcome is 'completed' or 'degraded' "
        "(it stood to the end, but not well); the degraded runs are also counted on their "
        "own. Runs without a result (exception, timeout, crashed, refused, missing) are left "
        "out of every rate and listed at the end."
    )
    phases = store.read_file("phases.json")
    if phases:
        report.paragraph(
            "The push phases were timed on the nominal run of each contact-switching base "
            "(fixed overrides, no push; lift-off and touch-down in s):"
        )
        report.preformatted(phases)

    if spec.tune is None and len(runs):
        _survival_sections(report, store, runs)
        if spec.push is not None:
            _maps(report, runs, backends)
        if limit_tasks:
            _limits(report, store, limit_tasks, backends)
        paired = stats.paired_differences(
            runs, ["survived", *[c for c, _ in DISTRIBUTION_METRICS if c in runs.columns]]
        )
        report.section("Paired differences between backends")
        report.paragraph(
            "Each backend pair over the variants and seeds both ran (the same disturbance and "
            "noise): survival over the pairs where both gave a result, every other metric over "
            "the pairs both survived; difference a - b, mean with its Student-t 95 % interval; "
            "a_only / b_only: pairs only a / only b survived."
        )
        report.table(paired)
        store.write_file("paired.csv", paired.to_csv(index=False))
        report.section("Metric distributions")
        report.figure(distributions_figure(distinct, backends), "Over the survived runs.")
    elif spec.tune is not None and len(runs):
        _tuning(report, store, runs, spec)

    failed = distinct[distinct["status"] != "ok"] if len(runs) else runs
    report.section("Runs without a result")
    if len(failed):
        columns = [c for c in ("run_id", "backend", "seed", "status", "error") if c in failed]
        report.table(failed[columns].head(200), caption=f"{len(failed)} runs (200 shown)")
    else:
        report.paragraph("None: every run gave a result.")
    report.section("Spec")
    report.preformatted(spec.text)
    store.write_file("index.html", report.render())


def _survival_sections(report: HtmlReport, store: SweepStore, runs: pd.DataFrame) -> None:
    report.section("Survival per backend")
    table = stats.survival_table(runs, ["backend"])
    report.table(
        table,
        caption="Survival rate (completed or degraded) and degraded rate, each with its "
        "Wilson 95 % interval, over the runs with a result.",
    )
    store.write_file("survival.csv", table.to_csv(index=False))
    ok = runs[runs["status"] == "ok"].drop_duplicates("run_id")
    if len(ok):
        counts = pd.crosstab(ok["backend"], ok["outcome"])
        counts = counts[[label for label in _OUTCOMES if label in counts.columns]]
        report.table(counts.reset_index(), caption="Runs per outcome label.")
    if "push_phase" in runs:
        report.table(
            stats.survival_table(runs, ["backend", "push_phase"]), caption="Per push phase."
        )
    axis_columns = [c for c in runs.columns if c.startswith("axis.")]
    for column in axis_columns:
        if runs[column].nunique() > 1:
            report.table(stats.survival_table(runs, ["backend", column]), caption=f"Per {column}.")


def _maps(report: HtmlReport, runs: pd.DataFrame, backends: Sequence[str]) -> None:
    report.section("Survival maps")
    report.paragraph(
        "Survival rate per push direction (0 deg: forward, +x, at the top; 90 deg: to the left, "
        "+y) and peak force (radius, N), over the seeds and every other axis; white: no run."
    )
    for phase, group in runs.groupby("push_phase", sort=True):
        report.figure(survival_map(group, backends, str(phase)), f"Phase {phase}.")


def _limits(
    report: HtmlReport,
    store: SweepStore,
    limit_tasks: Sequence[LimitTask],
    backends: Sequence[str],
) -> None:
    limits = store.read("limits")
    ids = {t.limit_id for t in limit_tasks}
    limits = limits[limits["limit_id"].isin(ids)] if len(limits) else limits
    report.section("Largest survived push per direction")
    report.paragraph(
        "Bisection of the peak force per direction, backend, phase and seed (wbc.sim.limits."
        "bisect, as wbc limit does), each bisection one Dask task. It assumes one change of "
        "outcome between safe and unsafe; the survival maps show where that does not hold."
    )
    if limits.empty:
        report.paragraph("No bisection finished.")
        return
    for phase, group in limits.groupby("push_phase", sort=True):
        report.figure(limits_figure(group, backends, str(phase)), f"Phase {phase}.")
    shown = [
        c
        for c in (
            "backend",
            "push_phase",
            "push_delay_s",
            "push_direction_deg",
            "seed",
            "status",
            "bracket",
            "withstood_N",
            "failed_N",
            "failure",
            "runs",
            "error",
        )
        if c in limits
    ]
    table = limits[shown].sort_values(["backend", "push_phase", "push_direction_deg", "seed"])
    report.table(table)
    store.write_file("limits.csv", table.to_csv(index=False))


def _tuning(report: HtmlReport, store: SweepStore, runs: pd.DataFrame, spec: SweepSpec) -> None:
    tune = spec.tune
    if tune is None:
        return
    train = runs[runs["set"] == "train"]
    ranking = tuning.rank_evaluations(train, tune)
    chosen = tuning.best(ranking)
    report.section("Tuning: training variants")
    report.paragraph(
        f"Every backend: {tune.budget} gain evaluations ({tune.design} design, seed "
        f"{tune.seed}) on the same {train['variant_id'].nunique()} training variants (seeds "
        f"{', '.join(map(str, spec.repeats.seeds))}), ranked by survived runs, then by "
        f"momentum / {tune.momentum_scale:g} kg m/s + continuity / {tune.continuity_scale:g} "
        "N/s (medians over the survived runs). 'default' is the scenario's gains, outside the "
        "budget. Chosen: " + ", ".join(f"{b} {g}" for b, g in sorted(chosen.items())) + "."
    )
    top = ranking[(ranking["rank"] <= 5) | (ranking["gains_id"] == tuning.DEFAULT)]
    report.table(top, caption="Best five evaluations and the defaults per backend.")
    store.write_file("tuning_train.csv", ranking.to_csv(index=False))
    report.figure(
        pareto_figure(ranking),
        "Pareto front of momentum error against force continuity per backend (training).",
    )
    test = runs[runs["set"] == "test"]
    report.section("Tuning: held-out variants")
    report.paragraph(
        f"The chosen and the default gains on {test['variant_id'].nunique()} held-out variants "
        f"(seeds {', '.join(map(str, tune.held_out))}) the tuning never saw."
    )
    survival = stats.survival_table(test, ["backend", "gains_id"])
    held = tuning.rank_evaluations(test, tune)[
        ["backend", "gains_id", "gains", "momentum", "continuity", "score"]
    ]
    table = survival.merge(held, on=["backend", "gains_id"], how="left")
    report.table(table)
    store.write_file("tuning_test.csv", table.to_csv(index=False))
    report.section("Paired differences between backends (held-out, chosen gains)")
    chosen_rows = test[
        [chosen.get(b) == g for b, g in zip(test["backend"], test["gains_id"], strict=True)]
    ]
    report.table(
        stats.paired_differences(
            chosen_rows, ["survived", "momentum_linear_rms_kgm_per_s", "force_rate_max_N_per_s"]
        )
    )
