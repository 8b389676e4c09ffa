"""Comparison metrics computed from a run's per-step log (one row per scenario x backend).

Definitions (units are in the column names):

* Force continuity, per foot, for the commanded (``cmd``) and measured (``meas``) wrench:
  the largest rate ``max ||f(t+dt) - f(t)|| / dt`` of the force (N/s) and of the moment
  (N m/s) and the total variation ``sum ||f(t+dt) - f(t)||`` (N) over the run. A foot that is
  not in contact is commanded a zero wrench, so activating or releasing a contact counts as a
  change of whatever the controller then commands.
* Continuity at contact events (:func:`event_metrics`, ``metrics_events.csv``, one row per
  run x event x foot): a lift-off or touch-down is a change of the controller's contact set.
  Within :data:`EVENT_WINDOW` of it, the peak force rate (N/s) and the largest change of the
  force over :data:`CHANGE_WINDOW` (``||f(t + 20 ms) - f(t)||``, N, the force held between
  control steps) of each foot, commanded and measured, and the largest change over the same
  window of the total commanded normal force ``sum_feet f*_z`` (signed, N, and as a fraction of
  the robot's weight). The change over a fixed window does not depend on the control rate (a
  step of 30 N reads 30 N at 50 Hz and at 1 kHz; a ramp of r N/s reads r x 20 ms); the peak
  rate does for a step (it is the step over one period), not for a resolved ramp.
  ``metrics.csv`` carries the largest of them per foot and kind
  (``{foot}_{kind}_max_event_change_N``), NaN in a run without events.
* Momentum error ``H - H_d``: RMS over time and max of the norm of its linear part
  (kg m/s) and of its angular part (kg m^2/s), overall (``metrics.csv``) and per phase
  (``metrics_by_phase.csv``); :func:`common_window_errors` takes them over the window every
  run of a scenario completed, the fair comparison when a run fell.
* CoM error ``c - c_d``: RMS and max of its norm (m), and its mean per axis over the last
  :data:`END_WINDOW` of the run (``com_offset_end_{x,y,z}_m``: the steady-state offset a
  biased force measurement leaves, docs/scenarios.md; NaN when the log is shorter).
* Posture error norm RMS and max (rad); minimum CoP margin to the sole edge over the steps a
  foot is in contact (m, negative: outside); maximum friction use ``||f_t|| / (mu f_z)`` of
  the measured wrenches in contact where ``f_z`` exceeds :data:`LOADED_FZ` (a foot carrying
  almost nothing has no meaningful ratio), and of the commanded ones at the steps without a
  fallback (``max_cmd_friction_use``: how close to the cone each backend's set lets ``f*``
  go); number of steps with a measured wrench of a foot in contact outside K; torque RMS and
  largest torque rate (N m, N m/s); controller step time median, p99 and max (us); number of
  fallbacks; fell and time of fall.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
import pandas as pd

from wbc.sim.log import WRENCH_COMPONENTS
from wbc.sim.outcome import FAILED

EVENT_WINDOW = 0.1
"""Half-width of the window around a contact event in which its continuity is measured, s."""

CHANGE_WINDOW = 0.02
"""Width of the window over which a force change is measured, s (at least one control
period: a slower controller's change is taken over one of its periods)."""

LOADED_FZ = 20.0
"""Measured normal force above which a foot's friction use and CoP are meaningful, N."""

FALLBACK_DOMINATED = 0.5
"""Fraction of a run's steps above which its fallbacks, not its backend, chose the wrenches."""

IDENTICAL = 1e-6
"""Largest difference of two runs' commanded wrench components, as a fraction of the largest
component, at which they count as the same wrenches: solver tolerances (qp and socp agree to
about 1e-7 where no cone binds), far below anything a figure shows."""

END_WINDOW = 1.0
"""Length of the end of a run over which the final CoM offset is averaged, s."""

METRIC_COLUMNS = (
    "scenario",
    "backend",
    "backend_name",
    "outcome",
    "fell",
    "fall_time_s",
    "simulated_s",
    "control_steps",
    "switches",
)
"""Leading identity columns of ``metrics.csv``; the metric columns follow, sorted by name."""


def contact_switch_times(log: pd.DataFrame) -> np.ndarray:
    """Times at which the active contact set changes (the first row after the change), s."""
    active = log["active"].to_numpy()
    changed = np.flatnonzero(active[1:] != active[:-1]) + 1
    return log["time"].to_numpy()[changed]


def _wrench_block(log: pd.DataFrame, foot: str, kind: str, part: str) -> np.ndarray:
    names = ("fx", "fy", "fz") if part == "force" else ("mx", "my", "mz")
    block = log[[f"{foot}_{kind}_{c}" for c in names]].to_numpy(dtype=float)
    return np.nan_to_num(block, nan=0.0)


def continuity(log: pd.DataFrame, foot: str, kind: str) -> dict[str, float]:
    """Force-continuity metrics of one foot's ``cmd`` or ``meas`` wrench (see module doc)."""
    t = log["time"].to_numpy()
    if len(t) < 2:
        nan = float("nan")
        return {
            f"{foot}_{kind}_max_force_rate_N_per_s": nan,
            f"{foot}_{kind}_max_moment_rate_Nm_per_s": nan,
            f"{foot}_{kind}_force_total_variation_N": nan,
        }
    dt = np.diff(t)
    force_steps = np.linalg.norm(np.diff(_wrench_block(log, foot, kind, "force"), axis=0), axis=1)
    moment_steps = np.linalg.norm(np.diff(_wrench_block(log, foot, kind, "moment"), axis=0), axis=1)
    return {
        f"{foot}_{kind}_max_force_rate_N_per_s": float(np.max(force_steps / dt)),
        f"{foot}_{kind}_max_moment_rate_Nm_per_s": float(np.max(moment_steps / dt)),
        f"{foot}_{kind}_force_total_variation_N": float(np.sum(force_steps)),
    }


class ContactEvent(NamedTuple):
    """A change of the controller's contact set.

    Attributes:
        time: First logged step with the new set, s.
        foot: The foot that lifted off or touched down.
        kind: ``"lift-off"`` or ``"touch-down"``.
    """

    time: float
    foot: str
    kind: str


def contact_events(log: pd.DataFrame) -> list[ContactEvent]:
    """Every lift-off and touch-down of a log, in time order (a set change that drops one foot
    and adds another gives both)."""
    active = log["active"].astype(str).to_numpy()
    times = log["time"].to_numpy()
    events = []
    for k in np.flatnonzero(active[1:] != active[:-1]) + 1:
        before, after = set(active[k - 1].split("+")), set(active[k].split("+"))
        events += [ContactEvent(float(times[k]), f, "lift-off") for f in sorted(before - after)]
        events += [ContactEvent(float(times[k]), f, "touch-down") for f in sorted(after - before)]
    return events


def _window_pairs(t: np.ndarray, start: float, end: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(i, j)``: ``t_j`` the last sample at or before ``t_i + CHANGE_WINDOW``
    (at least ``i + 1``), for the ``t_i`` from ``start - CHANGE_WINDOW`` to ``end``."""
    first = np.flatnonzero((t >= start - CHANGE_WINDOW - 1e-9) & (t <= end + 1e-9))
    first = first[first < len(t) - 1]
    later = np.searchsorted(t, t[first] + CHANGE_WINDOW + 1e-9, side="right") - 1
    return first, np.maximum(later, first + 1)


def peak_rate(t: np.ndarray, values: np.ndarray, start: float, end: float) -> float:
    """Largest ``||v(t_k+1) - v(t_k)|| / (t_k+1 - t_k)`` over the steps ending in
    ``[start, end]``; ``values`` shape (steps,) or (steps, n). NaN without such a step."""
    values = values.reshape(len(t), -1)
    steps = np.flatnonzero((t[1:] >= start - 1e-9) & (t[1:] <= end + 1e-9))
    if not len(steps):
        return float("nan")
    change = np.linalg.norm(values[steps + 1] - values[steps], axis=1)
    return float(np.max(change / (t[steps + 1] - t[steps])))


def window_change(t: np.ndarray, values: np.ndarray, start: float, end: float) -> float:
    """Largest ``||v(s + CHANGE_WINDOW) - v(s)||`` for windows that overlap ``[start, end]``,
    ``v`` held between samples; ``values`` shape (steps,) or (steps, n). NaN without one."""
    values = values.reshape(len(t), -1)
    first, later = _window_pairs(t, start, end)
    if not len(first):
        return float("nan")
    return float(np.max(np.linalg.norm(values[later] - values[first], axis=1)))


def signed_window_change(t: np.ndarray, values: np.ndarray, start: float, end: float) -> float:
    """:func:`window_change` of a scalar signal with its sign (a drop is negative)."""
    first, later = _window_pairs(t, start, end)
    if not len(first):
        return float("nan")
    change = values[later] - values[first]
    return float(change[np.argmax(np.abs(change))])


def _forces(log: pd.DataFrame, foot: str, kind: str) -> np.ndarray:
    return _wrench_block(log, foot, kind, "force")


def change_column(kind: str) -> str:
    """Name of the :data:`CHANGE_WINDOW` change column of ``cmd`` or ``meas`` forces."""
    return f"{kind}_change_{round(CHANGE_WINDOW * 1000)}ms_N"


#: Columns of ``metrics_events.csv``, in order (one row per run x event x foot).
EVENT_COLUMNS = (
    "scenario",
    "backend",
    "backend_name",
    "event_index",
    "event",
    "event_time_s",
    "switching_foot",
    "foot",
    "role",
    "cmd_peak_force_rate_N_per_s",
    change_column("cmd"),
    "meas_peak_force_rate_N_per_s",
    change_column("meas"),
    f"total_cmd_fz_change_{round(CHANGE_WINDOW * 1000)}ms_N",
    f"total_cmd_fz_change_{round(CHANGE_WINDOW * 1000)}ms_per_weight",
    "window_s",
)


def event_metrics(
    log: pd.DataFrame,
    feet: tuple[str, ...],
    scenario: str,
    label: str,
    backend: str,
    weight: float,
) -> pd.DataFrame:
    """The continuity of every foot's force at every contact event of one run (module doc),
    as rows of ``metrics_events.csv`` (:data:`EVENT_COLUMNS`; none without events).

    Args:
        log: The run's log.
        feet: The robot's feet.
        scenario, label, backend: Identity of the run.
        weight: The robot's weight ``m g``, N.
    """
    rows: list[list[object]] = []
    if len(log) < 2:
        return pd.DataFrame(rows, columns=list(EVENT_COLUMNS))
    t = log["time"].to_numpy()
    forces = {(f, k): _forces(log, f, k) for f in feet for k in ("cmd", "meas")}
    total = np.sum([forces[(f, "cmd")][:, 2] for f in feet], axis=0)
    for index, event in enumerate(contact_events(log)):
        start, end = event.time - EVENT_WINDOW, event.time + EVENT_WINDOW
        load = signed_window_change(t, total, start, end)
        for foot in feet:
            row = [scenario, label, backend, index, event.kind, event.time, event.foot, foot]
            row.append("switching" if foot == event.foot else "stance")
            for kind in ("cmd", "meas"):
                row.append(peak_rate(t, forces[(foot, kind)], start, end))
                row.append(window_change(t, forces[(foot, kind)], start, end))
            rows.append([*row, load, load / weight, EVENT_WINDOW])
    return pd.DataFrame(rows, columns=list(EVENT_COLUMNS))


def common_window_end(logs: Mapping[str, pd.DataFrame]) -> float:
    """End of the window every run of a scenario completed: the earliest last logged time of
    the non-empty logs, s (NaN when all are empty)."""
    ends = [float(log["time"].iloc[-1]) for log in logs.values() if len(log)]
    return min(ends) if ends else float("nan")


def common_window_errors(logs: Mapping[str, pd.DataFrame]) -> dict[str, dict[str, float]]:
    """:func:`momentum_errors` of each run over :func:`common_window_end`'s window."""
    end = common_window_end(logs)
    return {label: momentum_errors(log[log["time"] <= end + 1e-9]) for label, log in logs.items()}


def commanded_difference(a: pd.DataFrame, b: pd.DataFrame, feet: tuple[str, ...]) -> float:
    """Largest difference of two runs' commanded wrench components over the steps both logged
    (a foot active in one run and not in the other counts as its whole wrench), as a fraction
    of the largest component (compare with :data:`IDENTICAL`); NaN when they share no step.

    Raises:
        ValueError: The logs' steps are at different times.
    """
    columns = [f"{foot}_cmd_{c}" for foot in feet for c in WRENCH_COMPONENTS]
    steps = min(len(a), len(b))
    if not steps:
        return float("nan")
    if not np.allclose(a["time"].to_numpy()[:steps], b["time"].to_numpy()[:steps]):
        raise ValueError("the two logs do not share their control steps")
    first = np.nan_to_num(a[columns].to_numpy(dtype=float)[:steps], nan=0.0)
    second = np.nan_to_num(b[columns].to_numpy(dtype=float)[:steps], nan=0.0)
    scale = max(float(np.max(np.abs(first))), float(np.max(np.abs(second))), 1e-12)
    return float(np.max(np.abs(first - second))) / scale


def fallback_dominated(fallbacks: float, steps: float) -> bool:
    """Whether more than :data:`FALLBACK_DOMINATED` of a run's steps fell back."""
    return bool(steps) and fallbacks / steps > FALLBACK_DOMINATED


_MOMENTUM_PARTS = (
    ("linear", ("lx", "ly", "lz"), "kgm_per_s"),
    ("angular", ("ax", "ay", "az"), "kgm2_per_s"),
)

#: The columns of :func:`momentum_errors`.
MOMENTUM_ERROR_COLUMNS = tuple(
    f"momentum_{part}_{statistic}_{unit}"
    for part, _, unit in _MOMENTUM_PARTS
    for statistic in ("rms", "max")
)

#: The columns of ``metrics_by_phase.csv`` (:func:`metrics_by_phase`).
PHASE_COLUMNS = ("scenario", "backend", "phase", "duration_s", *MOMENTUM_ERROR_COLUMNS)


def momentum_errors(log: pd.DataFrame) -> dict[str, float]:
    """RMS and max of the linear and angular momentum error norms over the log's rows."""
    out = {}
    for part, axes, unit in _MOMENTUM_PARTS:
        error = (
            log[[f"H_{a}" for a in axes]].to_numpy() - log[[f"H_ref_{a}" for a in axes]].to_numpy()
        )
        norm = np.linalg.norm(error, axis=1)
        out[f"momentum_{part}_rms_{unit}"] = (
            float(np.sqrt(np.mean(norm**2))) if len(norm) else np.nan
        )
        out[f"momentum_{part}_max_{unit}"] = float(np.max(norm)) if len(norm) else np.nan
    return out


def com_error(log: pd.DataFrame) -> np.ndarray:
    """CoM minus its reference at every step, m, shape (steps, 3), world axes."""
    return (
        log[[f"com_{a}" for a in "xyz"]].to_numpy()
        - log[[f"com_ref_{a}" for a in "xyz"]].to_numpy()
    )


def com_error_since(log: pd.DataFrame, start: float) -> tuple[np.ndarray, np.ndarray]:
    """The rows of ``log`` from ``start`` on (bool mask, shape (steps,)) and the CoM error there
    less its value at the first of them, m, shape (rows, 3): what a push moved, to compare with
    :func:`wbc.sim.linear_model.predicted_com_error`, which starts from rest."""
    after = log["time"].to_numpy() >= start
    error = com_error(log)[after]
    return after, error - error[0] if len(error) else error


def com_errors(log: pd.DataFrame) -> dict[str, float]:
    """RMS and max of the CoM error norm, and its mean per axis over the run's last
    :data:`END_WINDOW` (see module doc)."""
    if not len(log):
        nan = float("nan")
        return {
            "com_error_rms_m": nan,
            "com_error_max_m": nan,
            **{f"com_offset_end_{a}_m": nan for a in "xyz"},
        }
    error = com_error(log)
    norm = np.linalg.norm(error, axis=1)
    t = log["time"].to_numpy()
    end = t >= t[-1] - END_WINDOW + 1e-12
    long_enough = t[-1] - t[0] >= END_WINDOW
    offset = error[end].mean(axis=0) if long_enough else np.full(3, np.nan)
    return {
        "com_error_rms_m": float(np.sqrt(np.mean(norm**2))),
        "com_error_max_m": float(np.max(norm)),
        **{f"com_offset_end_{a}_m": float(v) for a, v in zip("xyz", offset, strict=True)},
    }


def commanded_friction_use(log: pd.DataFrame, foot: str, mu: float) -> np.ndarray:
    """``||(f_x, f_y)|| / (mu f_z)`` of ``foot``'s commanded wrench at every step, NaN where
    the backend did not choose it itself: the foot was not active (NaN rows) or the step fell
    back (fallbacks are counted apart). Shape (steps,)."""
    fx, fy, fz = (log[f"{foot}_cmd_{c}"].to_numpy(dtype=float) for c in ("fx", "fy", "fz"))
    own = ~log["fallback"].to_numpy(dtype=bool) & (fz > 0.0)
    use = np.full(len(log), np.nan)
    use[own] = np.hypot(fx[own], fy[own]) / (mu * fz[own])
    return use


def max_commanded_friction_use(log: pd.DataFrame, feet: tuple[str, ...], mu: float) -> float:
    """Largest :func:`commanded_friction_use` over the feet and the steps (NaN when the
    backend chose none): at most 1 inside the exact cone, at most the polygon's radius in
    each direction for the QP's linearised one."""
    uses = np.concatenate([commanded_friction_use(log, foot, mu) for foot in feet])
    return float(np.nanmax(uses)) if np.isfinite(uses).any() else float("nan")


def run_metrics(
    log: pd.DataFrame,
    feet: tuple[str, ...],
    scenario: str,
    label: str,
    backend: str,
    outcome: str,
    fall_time: float | None,
    mu: float | None = None,
) -> dict[str, object]:
    """Every metric of one run, as one row (dict) of ``metrics.csv``.

    ``mu`` is the controllers' friction coefficient: with it, ``max_cmd_friction_use`` is
    the largest ``||f_t|| / (mu f_z)`` of the commanded wrenches (NaN without it).
    """
    row: dict[str, object] = {
        "scenario": scenario,
        "backend": label,
        "backend_name": backend,
        "outcome": outcome,
        "fell": outcome in FAILED,
        "fall_time_s": np.nan if fall_time is None else fall_time,
        "simulated_s": float(log["time"].iloc[-1]) if len(log) else 0.0,
        "control_steps": len(log),
        "switches": len(contact_switch_times(log)) if len(log) else 0,
    }
    metrics: dict[str, float] = {}
    events = contact_events(log) if len(log) > 1 else []
    for foot in feet:
        for kind in ("cmd", "meas"):
            metrics.update(continuity(log, foot, kind))
            changes = [
                window_change(
                    log["time"].to_numpy(),
                    _forces(log, foot, kind),
                    e.time - EVENT_WINDOW,
                    e.time + EVENT_WINDOW,
                )
                for e in events
            ]
            metrics[f"{foot}_{kind}_max_event_change_N"] = max(changes) if changes else np.nan
    metrics.update(momentum_errors(log))
    metrics.update(com_errors(log))
    if len(log):
        posture = log["posture_error_norm"].to_numpy()
        metrics["posture_error_rms_rad"] = float(np.sqrt(np.mean(posture**2)))
        metrics["posture_error_max_rad"] = float(np.max(posture))
        in_contact = {
            foot: log["active"].str.split("+").apply(lambda a, f=foot: f in a) for foot in feet
        }
        margins = [log.loc[in_contact[f], f"{f}_cop_margin"] for f in feet]
        metrics["min_cop_margin_m"] = float(np.nanmin(pd.concat(margins))) if margins else np.nan
        uses = [
            log.loc[in_contact[f] & (log[f"{f}_meas_fz"] > LOADED_FZ), f"{f}_friction_use"]
            for f in feet
        ]
        uses = pd.concat(uses)
        metrics["max_friction_use"] = float(uses.max()) if uses.notna().any() else np.nan
        metrics["max_cmd_friction_use"] = (
            max_commanded_friction_use(log, feet, mu) if mu is not None else np.nan
        )
        metrics["steps_meas_outside_K"] = int(
            sum((~log[f"{f}_meas_in_K"].astype(bool)).sum() for f in feet)
        )
        commanded = [c for c in log.columns if c.startswith("tau_") and "_applied_" not in c]
        tau = log[commanded].to_numpy()
        metrics["torque_rms_Nm"] = float(np.sqrt(np.mean(tau**2)))
        dt = np.diff(log["time"].to_numpy())
        metrics["max_torque_rate_Nm_per_s"] = (
            float(np.max(np.abs(np.diff(tau, axis=0)) / dt[:, None])) if len(dt) else np.nan
        )
        step_us = log["total_time"].to_numpy() * 1e6
        metrics["step_time_median_us"] = float(np.median(step_us))
        metrics["step_time_p99_us"] = float(np.percentile(step_us, 99))
        metrics["step_time_max_us"] = float(np.max(step_us))
        metrics["fallbacks"] = int(log["fallback"].astype(bool).sum())
        metrics["max_k_violation"] = float(log["k_violation"].max())
    row.update(dict(sorted(metrics.items())))
    return row


def metrics_by_phase(log: pd.DataFrame, scenario: str, label: str) -> pd.DataFrame:
    """Momentum errors per phase of one run (long format: one row per phase)."""
    rows = []
    for phase, part in log.groupby("phase", sort=False):
        rows.append(
            {
                "scenario": scenario,
                "backend": label,
                "phase": phase,
                "duration_s": float(len(part) * np.median(np.diff(log["time"])))
                if len(log) > 1
                else 0.0,
                **momentum_errors(part),
            }
        )
    return pd.DataFrame(rows, columns=list(PHASE_COLUMNS))  # a run that logged no step: none
