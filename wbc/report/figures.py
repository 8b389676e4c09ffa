"""Figures of the comparison report, in the style of the jerk paper's Fig. 2-5.

Every function takes the per-step logs of one scenario, keyed by run label, and returns a
matplotlib Figure (Agg backend, no display needed). Each run label keeps one colour and one
line style across the whole report (:func:`run_styles`): a later run is drawn dashed over an
earlier one, so two runs that agree (qp and socp where no cone binds) both stay visible.
Runs that ended early (``ended``: a fall or any outcome other than completed) get a cross and
a dotted vertical line at their last logged step on every time axis.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from typing import NamedTuple

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from wbc import metrics

Logs = Mapping[str, pd.DataFrame]
BACKEND_COLOURS = {"qp": "tab:blue", "socp": "tab:orange", "jerk": "tab:green"}
"""Colours of the runs labelled like the backends, as the CoP-sensitivity figure draws them."""

_COLOURS = (
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "tab:gray",
    "tab:red",
    "gold",
    "navy",
    "teal",
)
_DASHES = ("-", "--", "-.", ":")

ZOOM = 0.5
"""Half-width of the zoomed figures around a contact event, s."""

ZOOM_COLUMNS = 4
"""Events per zoomed figure (more events make more figures)."""


class Style(NamedTuple):
    """How one run label is drawn everywhere in a report."""

    color: str
    linestyle: str
    linewidth: float


def run_styles(labels: Sequence[str]) -> dict[str, Style]:
    """One colour and line style per run label, in the order given (labels repeated across
    scenarios keep their first style): the runs labelled ``qp``, ``socp`` and ``jerk`` get
    :data:`BACKEND_COLOURS`, the others the next colour of a palette without them."""
    styles: dict[str, Style] = {}
    others = iter(_COLOURS * (1 + len(labels) // len(_COLOURS)))
    for label in labels:
        if label not in styles:
            dash = _DASHES[len(styles) % len(_DASHES)]
            colour = BACKEND_COLOURS.get(label) or next(others)
            styles[label] = Style(colour, dash, 1.8 if dash == "-" else 1.3)
    return styles


def _styles(logs: Logs, styles: Mapping[str, Style] | None) -> Mapping[str, Style]:
    return run_styles(list(logs)) if styles is None else styles


def _line(ax, x, y, style: Style, label: str | None = None) -> None:
    ax.plot(x, y, color=style.color, ls=style.linestyle, lw=style.linewidth, label=label)


def mark_ends(ax, logs: Logs, styles: Mapping[str, Style], ended: Collection[str]) -> None:
    """A dotted vertical line and a cross at the top of the axis at the last logged step of
    each run in ``ended``."""
    for label in ended:
        log = logs.get(label)
        if log is None or not len(log):
            continue
        t = float(log["time"].iloc[-1])
        color = styles[label].color
        ax.axvline(t, color=color, ls=":", lw=1.2)
        ax.plot(
            [t],
            [1.0],
            marker="X",
            ms=8,
            color=color,
            transform=ax.get_xaxis_transform(),
            clip_on=False,
            ls="none",
        )


def _legend(fig: Figure, ax, ended: Collection[str]) -> None:
    """One legend right of the axes, naming the runs that ended early."""
    handles, labels = ax.get_legend_handles_labels()
    labels = [f"{label} (ended: X)" if label in ended else label for label in labels]
    ax.legend(
        handles,
        labels,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize="small",
        frameon=False,
    )


def shade_multi_contact(ax, log: pd.DataFrame) -> None:
    """Shade the intervals where more than one contact is active (the paper's blue background)."""
    if log.empty:
        return
    multi = log["active"].str.contains(r"\+").to_numpy()
    t = log["time"].to_numpy()
    start = None
    for i, flag in enumerate(multi):
        if flag and start is None:
            start = t[i]
        if start is not None and (not flag or i == len(multi) - 1):
            ax.axvspan(start, t[i], color="tab:blue", alpha=0.08, lw=0)
            start = None


def _norm(log: pd.DataFrame, columns: list[str], subtract: list[str] | None = None) -> np.ndarray:
    values = np.nan_to_num(log[columns].to_numpy(dtype=float), nan=0.0)
    if subtract:
        values = values - log[subtract].to_numpy(dtype=float)
    return np.linalg.norm(values, axis=1)


def _reference_log(logs: Logs) -> pd.DataFrame:
    return max(logs.values(), key=len)


def _time_panels(logs: Logs, rows: int, height: float) -> tuple[Figure, np.ndarray]:
    fig, axes = plt.subplots(rows, 1, figsize=(9, height), sharex=True, squeeze=False)
    for ax in axes[:, 0]:
        shade_multi_contact(ax, _reference_log(logs))
    return fig, axes[:, 0]


def _finish(fig: Figure, axes, logs: Logs, styles, ended, xlabel: str = "time [s]") -> Figure:
    for ax in axes:
        mark_ends(ax, logs, styles, ended)
    axes[-1].set_xlabel(xlabel)
    _legend(fig, axes[0], ended)
    fig.align_ylabels(axes)
    fig.tight_layout()
    return fig


def foot_wrench_norms(
    logs: Logs,
    foot: str,
    kind: str = "cmd",
    styles: Mapping[str, Style] | None = None,
    ended: Collection[str] = (),
) -> Figure:
    """Fig. 3: norm of a foot's force and moment vs time, backends overlaid."""
    styles = _styles(logs, styles)
    fig, axes = _time_panels(logs, 2, 5)
    for label, log in logs.items():
        t = log["time"]
        force = _norm(log, [f"{foot}_{kind}_{c}" for c in ("fx", "fy", "fz")])
        moment = _norm(log, [f"{foot}_{kind}_{c}" for c in ("mx", "my", "mz")])
        _line(axes[0], t, force, styles[label], label)
        _line(axes[1], t, moment, styles[label])
    word = "commanded f*" if kind == "cmd" else "measured"
    axes[0].set_ylabel("force [N]")
    axes[1].set_ylabel("moment [N m]")
    axes[0].set_title(f"{foot} foot, {word} (shaded: more than one contact)")
    return _finish(fig, axes, logs, styles, ended)


def momentum_error_norms(
    logs: Logs, styles: Mapping[str, Style] | None = None, ended: Collection[str] = ()
) -> Figure:
    """Fig. 2 / Fig. 4: linear and angular momentum error norms vs time."""
    styles = _styles(logs, styles)
    fig, axes = _time_panels(logs, 2, 5)
    for label, log in logs.items():
        lin = _norm(log, ["H_lx", "H_ly", "H_lz"], ["H_ref_lx", "H_ref_ly", "H_ref_lz"])
        ang = _norm(log, ["H_ax", "H_ay", "H_az"], ["H_ref_ax", "H_ref_ay", "H_ref_az"])
        _line(axes[0], log["time"], lin, styles[label], label)
        _line(axes[1], log["time"], ang, styles[label])
    axes[0].set_ylabel("linear\n[kg m/s]")
    axes[1].set_ylabel("angular\n[kg m²/s]")
    axes[0].set_title("momentum error norm ||H - H_d||")
    return _finish(fig, axes, logs, styles, ended)


def posture_error(
    logs: Logs, styles: Mapping[str, Style] | None = None, ended: Collection[str] = ()
) -> Figure:
    """Fig. 5: joint position error norm vs time."""
    styles = _styles(logs, styles)
    fig, axes = _time_panels(logs, 1, 3)
    for label, log in logs.items():
        _line(axes[0], log["time"], log["posture_error_norm"], styles[label], label)
    axes[0].set_ylabel("||s - s_d|| [rad]")
    return _finish(fig, axes, logs, styles, ended)


def loaded_cop(log: pd.DataFrame, foot: str) -> tuple[np.ndarray, np.ndarray]:
    """A foot's measured CoP ``(x, y)`` in its sole frame, NaN where its measured ``f_z`` is
    at most :data:`wbc.metrics.LOADED_FZ` (so no line joins samples across an unloaded foot)."""
    loaded = log[f"{foot}_meas_fz"].to_numpy(dtype=float) > metrics.LOADED_FZ
    x = np.where(loaded, log[f"{foot}_cop_x"].to_numpy(dtype=float), np.nan)
    y = np.where(loaded, log[f"{foot}_cop_y"].to_numpy(dtype=float), np.nan)
    return x, y


def cop_traces(
    logs: Logs,
    rectangles: Mapping[str, tuple[tuple[float, float], tuple[float, float]]],
    styles: Mapping[str, Style] | None = None,
    ended: Collection[str] = (),
) -> Figure:
    """Measured CoP of each foot in its sole frame, with the contact rectangle, where the foot
    carries more than :data:`wbc.metrics.LOADED_FZ`; a cross at the last CoP of a run that
    ended early."""
    styles = _styles(logs, styles)
    feet = list(rectangles)
    fig, axes = plt.subplots(1, len(feet), figsize=(3.6 * len(feet) + 1.6, 4.5), squeeze=False)
    for ax, foot in zip(axes[0], feet, strict=True):
        (x0, x1), (y0, y1) = rectangles[foot]
        ax.add_patch(Rectangle((y0, x0), y1 - y0, x1 - x0, fill=False, ec="black", lw=1.5))
        for label, log in logs.items():
            x, y = loaded_cop(log, foot)
            style = styles[label]
            ax.plot(y, x, color=style.color, ls=style.linestyle, lw=0.9, label=label)
            if label in ended and np.isfinite(x).any():
                last = np.flatnonzero(np.isfinite(x))[-1]
                ax.plot(y[last], x[last], marker="X", ms=8, color=style.color, ls="none")
        ax.set_xlim(y0 - 0.02, y1 + 0.02)
        ax.set_ylim(x0 - 0.02, x1 + 0.02)
        ax.set_aspect("equal")
        ax.set_xlabel("CoP_y [m] (sole frame)")
        ax.set_title(f"{foot} foot")
    axes[0][0].set_ylabel("CoP_x [m] (sole frame, forward)")
    _legend(fig, axes[0][-1], ended)
    fig.tight_layout()
    return fig


def commanded_friction_use(
    logs: Logs,
    feet: tuple[str, ...],
    mu: float,
    styles: Mapping[str, Style] | None = None,
    ended: Collection[str] = (),
) -> Figure:
    """:func:`wbc.metrics.commanded_friction_use` of each foot vs time (1: on the cone)."""
    styles = _styles(logs, styles)
    fig, axes = _time_panels(logs, len(feet), 2.5 * len(feet))
    for ax, foot in zip(axes, feet, strict=True):
        for label, log in logs.items():
            use = metrics.commanded_friction_use(log, foot, mu)
            _line(ax, log["time"], use, styles[label], label if ax is axes[0] else None)
        ax.axhline(1.0, color="black", lw=0.8, ls="--")
        ax.set_ylim(0.0, 1.1)
        ax.set_ylabel(f"{foot} friction use")
    axes[0].set_title(f"commanded ||f_t|| / (mu f_z), mu = {mu:g} (dashed: the exact cone)")
    return _finish(fig, axes, logs, styles, ended)


def push_response(
    logs: Logs,
    predicted: Mapping[str, np.ndarray],
    axes: tuple[int, ...],
    start: float,
    styles: Mapping[str, Style] | None = None,
    ended: Collection[str] = (),
) -> Figure:
    """CoM error along each push axis from the first push on: measured (thick, less its value
    when the first push starts) and predicted by the run's linear momentum loop (thin black
    dots over it, :func:`wbc.sim.linear_model.predicted_com_error`, rows aligned with the
    log's)."""
    styles = _styles(logs, styles)
    fig, panels = plt.subplots(len(axes), 1, figsize=(9, 3 * len(axes)), sharex=True, squeeze=False)
    panels = panels[:, 0]
    measured = {label: metrics.com_error_since(log, start) for label, log in logs.items()}
    for ax, axis in zip(panels, axes, strict=True):
        for label, log in logs.items():
            after, error = measured[label]
            if not after.any():
                continue
            t = log["time"].to_numpy()[after]
            style = styles[label]
            _line(ax, t, 100 * error[:, axis], style, f"{label} (MuJoCo)")
            ax.plot(
                t,
                100 * predicted[label][after, axis],
                color=style.color,
                lw=0.8,
                ls="none",
                marker=".",
                ms=1.5,
                markevery=5,
                label=f"{label} (linear loop)",
            )
        ax.set_ylabel(f"CoM error {'xyz'[axis]} [cm]")
    return _finish(fig, panels, logs, styles, ended)


class EventGroup(NamedTuple):
    """The same contact event in every run of a scenario (its n-th lift-off or touch-down of
    one foot), with each run's time of it, s."""

    foot: str
    kind: str
    ordinal: int
    times: dict[str, float]


def event_groups(logs: Logs) -> list[EventGroup]:
    """The contact events of a scenario's runs, matched across runs by foot, kind and order
    (runs that fell before an event are missing from its ``times``)."""
    groups: dict[tuple[str, str, int], dict[str, float]] = {}
    for label, log in logs.items():
        seen: dict[tuple[str, str], int] = {}
        for event in metrics.contact_events(log) if len(log) > 1 else []:
            ordinal = seen[(event.foot, event.kind)] = seen.get((event.foot, event.kind), 0) + 1
            groups.setdefault((event.foot, event.kind, ordinal), {})[label] = event.time
    ordered = sorted(groups.items(), key=lambda item: min(item[1].values()))
    return [EventGroup(foot, kind, n, times) for (foot, kind, n), times in ordered]


def event_zoom(
    logs: Logs,
    groups: Sequence[EventGroup],
    feet: tuple[str, ...],
    styles: Mapping[str, Style] | None = None,
    ended: Collection[str] = (),
) -> Figure:
    """The normal forces ±:data:`ZOOM` s around contact events, each run on its own event
    time: per foot the commanded f*_z and the measured f_z, and the total commanded f*_z."""
    styles = _styles(logs, styles)
    rows = [(foot, kind) for foot in feet for kind in ("cmd", "meas")] + [("total", "cmd")]
    fig, axes = plt.subplots(
        len(rows),
        len(groups),
        figsize=(2.6 * len(groups) + 1.8, 1.45 * len(rows) + 0.6),
        sharex=True,
        sharey="row",
        squeeze=False,
    )
    for column, group in enumerate(groups):
        for label, event_time in group.times.items():
            log = logs[label]
            near = np.abs(log["time"].to_numpy() - event_time) <= ZOOM + 1e-9
            t = log["time"].to_numpy()[near] - event_time
            for row, (foot, kind) in enumerate(rows):
                if foot == "total":
                    values = np.sum(
                        [np.nan_to_num(log[f"{f}_cmd_fz"].to_numpy(dtype=float)) for f in feet],
                        axis=0,
                    )
                else:
                    values = np.nan_to_num(log[f"{foot}_{kind}_fz"].to_numpy(dtype=float))
                style = styles[label]
                axes[row, column].plot(
                    t,
                    values[near],
                    color=style.color,
                    ls=style.linestyle,
                    lw=style.linewidth,
                    label=label if row == 0 else None,
                    drawstyle="steps-post",
                )
                if label in ended and float(log["time"].iloc[-1]) <= event_time + ZOOM:
                    axes[row, column].plot(
                        t[-1], values[near][-1], marker="X", ms=7, color=style.color, ls="none"
                    )
        axes[0, column].set_title(f"{group.foot} {group.kind} #{group.ordinal}", fontsize="small")
        axes[-1, column].set_xlabel("t - t_event [s]")
        for ax in axes[:, column]:
            ax.axvline(0.0, color="black", lw=0.6, ls="--")
            ax.tick_params(labelsize="small")
    for row, (foot, kind) in enumerate(rows):
        name = "total f*_z" if foot == "total" else f"{foot} {'f*_z' if kind == 'cmd' else 'f_z'}"
        axes[row, 0].set_ylabel(f"{name} [N]", fontsize="small")
    _legend(fig, axes[0, -1], ended)
    fig.align_ylabels(axes[:, 0])
    fig.tight_layout()
    return fig
