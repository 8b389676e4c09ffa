"""Closed-loop throughput: simulated seconds per wall-clock second of a whole scenario run.

Each backend run of a scenario (``contact_switching`` by default) is simulated with
:func:`wbc.sim.runner.run_backend` at each control rate, shortened to ``duration`` seconds.
The wall time is the runner's own (the loop only: building the robot and the settling phase
are not counted) and so includes everything a run does per step: MuJoCo, the state bridge,
the dynamics snapshot, the state machine, the controller and the per-step log. A run that
falls stops early: its factor is computed over the time it did simulate and its outcome is
reported next to it, never hidden. Each run is repeated (interleaved with the other
backends) and the median factor is reported with the range.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import IO, Any

import numpy as np

from wbc.scenario import BackendRun, Scenario, load_scenario
from wbc.sim.runner import RunResult, run_backend

__all__ = ["THROUGHPUT_COLUMNS", "default_scenario_path", "measure_throughput"]

THROUGHPUT_COLUMNS = (
    "scenario",
    "label",
    "backend",
    "solver",
    "rate_hz",
    "duration_s",
    "repeats",
    "outcome",
    "fall_time_s",
    "simulated_s",
    "wall_s",
    "realtime_factor",
    "realtime_factor_min",
    "realtime_factor_max",
    "control_steps",
    "fallbacks",
    "step_share",
    "step_median_us",
    "step_p99_us",
    "step_max_us",
    "phases",
)


def default_scenario_path() -> Path:
    """``scenarios/contact_switching.yaml`` of the source tree."""
    return Path(__file__).resolve().parents[2] / "scenarios" / "contact_switching.yaml"


def shortened(scenario: Scenario, rate: float, duration: float) -> Scenario:
    """The scenario at another control rate and with another duration."""
    return replace(
        scenario,
        control_rate=float(rate),
        simulation=replace(scenario.simulation, duration=float(duration)),
    )


def measure_throughput(
    scenario_path: Path,
    rates: Sequence[float] = (100.0, 1000.0),
    duration: float = 6.0,
    labels: Sequence[str] | None = None,
    repeats: int = 3,
    log: IO[str] | None = None,
) -> list[dict[str, Any]]:
    """Run every backend of a scenario at every rate, ``repeats`` times, and time it.

    The repeats of one rate are interleaved (backend after backend, then again), so that a
    slow phase of the machine does not hit one backend only; the runs are deterministic, so
    the repeats differ only in their wall time. The reported factor is their median.

    Args:
        scenario_path: The scenario YAML.
        rates: Control rates, Hz (each must divide the simulation rate).
        duration: Simulated duration of every run, s.
        labels: Backend runs to keep (all when None).
        repeats: Runs per rate and backend (>= 1).
        log: Progress stream (stderr by default).

    Returns:
        One row per rate x backend run (see :data:`THROUGHPUT_COLUMNS`).
    """
    log = log or sys.stderr
    base = load_scenario(scenario_path)
    if labels:
        base = base.with_backends(list(labels))
    rows: list[dict[str, Any]] = []
    for rate in rates:
        scenario = shortened(base, rate, duration)
        results: dict[str, list[RunResult]] = {run.label: [] for run in scenario.backends}
        for _ in range(max(1, repeats)):
            for run in scenario.backends:
                result = run_backend(scenario, run)
                results[run.label].append(result)
                log.write(
                    f"[bench] throughput {scenario.name}/{run.label} at {rate:g} Hz: "
                    f"{result.outcome}, {result.simulated_time:.2f} s simulated in "
                    f"{result.wall_time:.2f} s "
                    f"({result.simulated_time / max(result.wall_time, 1e-12):.2f}x real time)\n"
                )
                log.flush()
        for run in scenario.backends:
            rows.append(_throughput_row(scenario, run, rate, duration, results[run.label]))
    return rows


def _throughput_row(
    scenario: Scenario, run: BackendRun, rate: float, duration: float, results: list[RunResult]
) -> dict[str, Any]:
    nan = float("nan")
    first = results[0]
    walls = np.array([r.wall_time for r in results])
    factors = np.array([r.simulated_time / max(r.wall_time, 1e-12) for r in results])
    steps = first.log
    # a control step = the dynamics snapshot + Controller.step
    total = (steps["dynamics_time"] + steps["total_time"]).to_numpy() if len(steps) else np.zeros(0)
    wall = float(np.median(walls))
    outcomes = sorted({r.outcome for r in results})
    return {
        "scenario": scenario.name,
        "label": run.label,
        "backend": run.backend,
        "solver": str(run.options.get("solver", "-")),
        "rate_hz": rate,
        "duration_s": duration,
        "repeats": len(results),
        "outcome": " / ".join(outcomes),
        "fall_time_s": first.fall_time if first.fall_time is not None else "",
        "simulated_s": first.simulated_time,
        "wall_s": wall,
        "realtime_factor": float(np.median(factors)),
        "realtime_factor_min": float(factors.min()),
        "realtime_factor_max": float(factors.max()),
        "control_steps": len(steps),
        "fallbacks": int(steps["fallback"].sum()) if len(steps) else 0,
        "step_share": float(total.sum() / first.wall_time) if first.wall_time > 0 else nan,
        "step_median_us": float(np.median(total) * 1e6) if total.size else nan,
        "step_p99_us": float(np.percentile(total, 99) * 1e6) if total.size else nan,
        "step_max_us": float(total.max() * 1e6) if total.size else nan,
        "phases": " > ".join(dict.fromkeys(steps["phase"])) if len(steps) else "",
    }


def profile_run(
    scenario_path: Path, label: str | None, rate: float, duration: float, top: int = 30
) -> str:
    """cProfile of one closed-loop run (where a run's wall time goes), as text.

    Args:
        scenario_path: The scenario YAML.
        label: The backend run to profile (the scenario's first when None).
        rate: Control rate, Hz.
        duration: Simulated duration, s.
        top: Number of functions listed.
    """
    import cProfile
    import io
    import pstats

    base = load_scenario(scenario_path)
    label = label or base.backends[0].label
    scenario = shortened(base.with_backends([label]), rate, duration)
    profiler = cProfile.Profile()
    profiler.enable()
    result = run_backend(scenario, scenario.backends[0])
    profiler.disable()
    out = io.StringIO()
    out.write(
        f"# closed loop: {scenario.name}/{label} at {rate:g} Hz, {duration:g} s "
        f"({result.outcome}, wall {result.wall_time:.2f} s under the profiler)\n"
    )
    stats = pstats.Stats(profiler, stream=out)
    stats.strip_dirs().sort_stats("cumulative").print_stats(top)
    return out.getvalue()
