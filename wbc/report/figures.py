"""Figures of the comparison report, in the style of the jerk paper's Fig. 2-5.

Every function takes the per-step logs of one scenario, keyed by run label, and returns a
matplotlib Figure (Agg backend, no display needed).
"""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from wbc import metrics

Logs = Mapping[str, pd.DataFrame]
_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink")


def _colour(i: int) -> str:
    return _COLOURS[i % len(_COLOURS)]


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


def foot_wrench_norms(logs: Logs, foot: str, kind: str = "cmd") -> Figure:
    """Fig. 3: norm of a foot's force and moment vs time, backends overlaid."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax in axes:
        shade_multi_contact(ax, _reference_log(logs))
    for i, (label, log) in enumerate(logs.items()):
        t = log["time"]
        axes[0].plot(
            t,
            _norm(log, [f"{foot}_{kind}_{c}" for c in ("fx", "fy", "fz")]),
            color=_colour(i),
            label=label,
            lw=1,
        )
        axes[1].plot(
            t,
            _norm(log, [f"{foot}_{kind}_{c}" for c in ("mx", "my", "mz")]),
            color=_colour(i),
            label=label,
            lw=1,
        )
    word = "commanded f*" if kind == "cmd" else "measured"
    axes[0].set_ylabel(f"{foot} force norm [N]")
    axes[1].set_ylabel(f"{foot} moment norm [N m]")
    axes[1].set_xlabel("time [s]")
    axes[0].set_title(f"{foot} foot, {word} (shaded: more than one contact)")
    axes[0].legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig


def momentum_error_norms(logs: Logs) -> Figure:
    """Fig. 2 / Fig. 4: linear and angular momentum error norms vs time."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax in axes:
        shade_multi_contact(ax, _reference_log(logs))
    for i, (label, log) in enumerate(logs.items()):
        lin = _norm(log, ["H_lx", "H_ly", "H_lz"], ["H_ref_lx", "H_ref_ly", "H_ref_lz"])
        ang = _norm(log, ["H_ax", "H_ay", "H_az"], ["H_ref_ax", "H_ref_ay", "H_ref_az"])
        axes[0].plot(log["time"], lin, color=_colour(i), label=label, lw=1)
        axes[1].plot(log["time"], ang, color=_colour(i), label=label, lw=1)
    axes[0].set_ylabel("linear momentum error [kg m/s]")
    axes[1].set_ylabel("angular momentum error [kg m²/s]")
    axes[1].set_xlabel("time [s]")
    axes[0].legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig


def posture_error(logs: Logs) -> Figure:
    """Fig. 5: joint position error norm vs time."""
    fig, ax = plt.subplots(figsize=(8, 3))
    shade_multi_contact(ax, _reference_log(logs))
    for i, (label, log) in enumerate(logs.items()):
        ax.plot(log["time"], log["posture_error_norm"], color=_colour(i), label=label, lw=1)
    ax.set_ylabel("||s - s_d|| [rad]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig


def cop_traces(
    logs: Logs, rectangles: Mapping[str, tuple[tuple[float, float], tuple[float, float]]]
) -> Figure:
    """Measured CoP of each foot in its sole frame, with the contact rectangle."""
    feet = list(rectangles)
    fig, axes = plt.subplots(1, len(feet), figsize=(4 * len(feet), 4.5), squeeze=False)
    for ax, foot in zip(axes[0], feet, strict=True):
        (x0, x1), (y0, y1) = rectangles[foot]
        ax.add_patch(Rectangle((y0, x0), y1 - y0, x1 - x0, fill=False, ec="black", lw=1.5))
        for i, (label, log) in enumerate(logs.items()):
            ax.plot(
                log[f"{foot}_cop_y"], log[f"{foot}_cop_x"], color=_colour(i), lw=0.8, label=label
            )
        ax.set_xlim(y0 - 0.02, y1 + 0.02)
        ax.set_ylim(x0 - 0.02, x1 + 0.02)
        ax.set_aspect("equal")
        ax.set_xlabel("CoP_y [m] (sole frame)")
        ax.set_ylabel("CoP_x [m] (sole frame, forward)")
        ax.set_title(f"{foot} foot")
    axes[0][0].legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig


def commanded_friction_use(logs: Logs, feet: tuple[str, ...], mu: float) -> Figure:
    """:func:`wbc.metrics.commanded_friction_use` of each foot vs time (1: on the cone)."""
    fig, axes = plt.subplots(len(feet), 1, figsize=(8, 2.5 * len(feet)), sharex=True, squeeze=False)
    for ax, foot in zip(axes[:, 0], feet, strict=True):
        shade_multi_contact(ax, _reference_log(logs))
        for i, (label, log) in enumerate(logs.items()):
            use = metrics.commanded_friction_use(log, foot, mu)
            ax.plot(log["time"], use, color=_colour(i), label=label, lw=1)
        ax.axhline(1.0, color="black", lw=0.8, ls="--")
        ax.set_ylim(0.0, 1.1)
        ax.set_ylabel(f"{foot} friction use")
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(f"commanded ||f_t|| / (mu f_z), mu = {mu:g} (dashed: the exact cone)")
    axes[0, 0].legend(loc="lower right", fontsize="small")
    fig.tight_layout()
    return fig


def push_response(
    logs: Logs, predicted: Mapping[str, np.ndarray], axes: tuple[int, ...], start: float
) -> Figure:
    """CoM error along each push axis from the first push on: measured (solid, less its value
    when the first push starts) and predicted by the run's linear momentum loop (dashed,
    :func:`wbc.sim.linear_model.predicted_com_error`, rows aligned with the log's)."""
    fig, panels = plt.subplots(len(axes), 1, figsize=(8, 3 * len(axes)), sharex=True, squeeze=False)
    measured = {label: metrics.com_error_since(log, start) for label, log in logs.items()}
    for ax, axis in zip(panels[:, 0], axes, strict=True):
        for i, (label, log) in enumerate(logs.items()):
            after, error = measured[label]
            if not after.any():
                continue
            t = log["time"].to_numpy()[after]
            ax.plot(t, 100 * error[:, axis], color=_colour(i), lw=1, label=f"{label} (MuJoCo)")
            ax.plot(
                t,
                100 * predicted[label][after, axis],
                color=_colour(i),
                lw=1,
                ls="--",
                label=f"{label} (linear loop)",
            )
        ax.set_ylabel(f"CoM error {'xyz'[axis]} [cm]")
    panels[-1, 0].set_xlabel("time [s]")
    panels[0, 0].legend(loc="best", fontsize="small", ncol=2)
    fig.tight_layout()
    return fig
