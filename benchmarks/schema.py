"""The schema of ``bench.csv``: one long table, one row per measurement, fixed columns.

A row is one of two measurements (its ``measurement`` column):

* ``step`` (:mod:`benchmarks.steps`): one model x backend configuration x support, timed
  step by step next to the PlaCo peer;
* ``closed_loop`` (:mod:`benchmarks.closed_loop`): one scenario x control rate x backend run,
  timed against its plant floor.

Columns that do not apply to a row's measurement are empty. Times are in microseconds
(``*_us``) or seconds (``*_s``); ratios are dimensionless.
"""

from __future__ import annotations

__all__ = ["CLOSED_LOOP_COLUMNS", "COLUMNS", "IDENTITY_COLUMNS", "PEER_COLUMNS", "STEP_COLUMNS"]

#: What a row is.
IDENTITY_COLUMNS = (
    "measurement",
    "model",
    "n_joints",
    "nv",
    "support",
    "scenario",
    "rate_hz",
    "label",
    "backend",
    "solver",
)

#: Per control step (the dynamics snapshot + ``Controller.step``), wall clock but ``cpu_*``
#: (CPU time, per-step rows only); in a closed-loop row, of every logged step of the run.
STEP_COLUMNS = (
    "samples",
    "first_step_median_us",
    "median_us",
    "p99_us",
    "max_us",
    "cpu_median_us",
    "cpu_p99_us",
    "dynamics_median_us",
    "build_median_us",
    "solve_median_us",
    "torque_median_us",
    "other_median_us",
    "controller_median_us",
    "controller_p99_us",
    "backend_median_us",
    "backend_p99_us",
    "fallbacks",
)

#: The PlaCo peer's blocks paired with a step row, and the ratios pair by pair.
PEER_COLUMNS = (
    "peer_first_step_median_us",
    "peer_median_us",
    "peer_p99_us",
    "peer_max_us",
    "peer_solve_median_us",
    "peer_solve_p99_us",
    "peer_solve_max_us",
    "peer_kinematics_median_us",
    "peer_failures",
    "ratio_to_peer",
    "ratio_to_peer_p10",
    "ratio_to_peer_p90",
    "controller_ratio_to_peer",
    "backend_ratio_to_peer",
)

#: A closed-loop run and its plant floor.
CLOSED_LOOP_COLUMNS = (
    "duration_s",
    "repeats",
    "outcome",
    "fall_time_s",
    "simulated_s",
    "physics_steps",
    "phases",
    "wall_s",
    "plant_floor_wall_s",
    "ratio_to_plant_floor",
    "ratio_to_plant_floor_min",
    "ratio_to_plant_floor_max",
    "runner_ratio_to_plant_floor",
    "realtime_factor",
    "step_share",
    "replay_max_base_z_error_m",
)

#: Every column of ``bench.csv``, in order.
COLUMNS = IDENTITY_COLUMNS + STEP_COLUMNS + PEER_COLUMNS + CLOSED_LOOP_COLUMNS
