"""Comparison metrics computed from a run's per-step log (one row per scenario x backend).

Definitions (units are in the column names):

* Force continuity, per foot, for the commanded (``cmd``) and measured (``meas``) wrench:
  the largest rate ``max ||f(t+dt) - f(t)|| / dt`` of the force (N/s) and of the moment
  (N m/s), the total variation ``sum ||f(t+dt) - f(t)||`` (N), and the largest one-step jump
  ``||f(t+dt) - f(t)||`` within +-50 ms of any contact switch (N). A foot that is not in
  contact is commanded a zero wrench, so activating or releasing a contact counts as a jump
  of whatever the controller then commands.
* Momentum error ``H - H_d``: RMS over time and max of the norm of its linear part
  (kg m/s) and of its angular part (kg m^2/s), overall (``metrics.csv``) and per phase
  (``metrics_by_phase.csv``).
* CoM error ``c - c_d``: RMS and max of its norm (m), and its mean per axis over the last
  :data:`END_WINDOW` of the run (``com_offset_end_{x,y,z}_m``: the steady-state offset a
  biased force measurement leaves, docs/scenarios.md; NaN when the log is shorter).
* Posture error norm RMS and max (rad); minimum CoP margin to the sole edge over the steps a
  foot is in contact (m, negative: outside); maximum friction use ``||f_t|| / (mu f_z)`` of
  the measured wrenches in contact, and of the commanded ones at the steps without a fallback
  (``max_cmd_friction_use``: how close to the cone each backend's set lets ``f*`` go);
  number of steps with a measured wrench of a foot in contact outside K; torque RMS and
  largest torque rate (N m, N m/s); controller step time median, p99 and max (us); number of
  fallbacks; fell and time of fall.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

SWITCH_WINDOW = 0.05
"""Half-width of the window around a contact switch in which jumps are measured, s."""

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
            f"{foot}_{kind}_max_switch_jump_N": nan,
        }
    dt = np.diff(t)
    force_steps = np.linalg.norm(np.diff(_wrench_block(log, foot, kind, "force"), axis=0), axis=1)
    moment_steps = np.linalg.norm(np.diff(_wrench_block(log, foot, kind, "moment"), axis=0), axis=1)
    switches = contact_switch_times(log)
    step_times = t[1:]
    near = np.zeros_like(step_times, dtype=bool)
    for switch in switches:
        near |= np.abs(step_times - switch) <= SWITCH_WINDOW + 1e-12
    return {
        f"{foot}_{kind}_max_force_rate_N_per_s": float(np.max(force_steps / dt)),
        f"{foot}_{kind}_max_moment_rate_Nm_per_s": float(np.max(moment_steps / dt)),
        f"{foot}_{kind}_force_total_variation_N": float(np.sum(force_steps)),
        f"{foot}_{kind}_max_switch_jump_N": float(np.max(force_steps[near])) if near.any() else 0.0,
    }


def momentum_errors(log: pd.DataFrame) -> dict[str, float]:
    """RMS and max of the linear and angular momentum error norms over the log's rows."""
    out = {}
    for part, axes, unit in (
        ("linear", ("lx", "ly", "lz"), "kgm_per_s"),
        ("angular", ("ax", "ay", "az"), "kgm2_per_s"),
    ):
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
        "fell": outcome != "completed",
        "fall_time_s": np.nan if fall_time is None else fall_time,
        "simulated_s": float(log["time"].iloc[-1]) if len(log) else 0.0,
        "control_steps": len(log),
        "switches": len(contact_switch_times(log)) if len(log) else 0,
    }
    metrics: dict[str, float] = {}
    for foot in feet:
        for kind in ("cmd", "meas"):
            metrics.update(continuity(log, foot, kind))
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
        uses = [log.loc[in_contact[f], f"{f}_friction_use"] for f in feet]
        metrics["max_friction_use"] = float(np.nanmax(pd.concat(uses)))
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
    return pd.DataFrame(rows)
