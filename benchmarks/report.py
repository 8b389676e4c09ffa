"""The generated ``reports/bench/README.md``: how it was measured, the tables, the targets."""

from __future__ import annotations

import datetime as _dt
import math
import os
import platform
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from typing import Any

from benchmarks.closed_loop import CLOSED_LOOP
from benchmarks.floor import FLOOR
from benchmarks.steps import STEP

__all__ = [
    "RunInfo",
    "Target",
    "evaluate_targets",
    "format_value",
    "machine_info",
    "markdown_table",
    "package_versions",
    "render_readme",
]

#: Distributions whose versions the report lists (those installed).
_PACKAGES = (
    "wbc",
    "numpy",
    "scipy",
    "pin",
    "mujoco",
    "icub-models",
    "qpsolvers",
    "daqp",
    "quadprog",
    "proxsuite",
    "osqp",
    "clarabel",
    "highspy",
    "scs",
    "cvxpy",
    "pandas",
)

#: The paper's robot: the targets are judged on it.
TARGET_MODEL = "iCubGazeboV2_5"


def package_versions() -> dict[str, str]:
    """Versions of the installed packages of :data:`_PACKAGES` (and Python)."""
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            continue
    return out


def machine_info() -> dict[str, str]:
    """CPU model, core count, OS, BLAS threads and load average (as seen now)."""
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "unknown"
    return {
        "cpu": cpu,
        "cores": str(os.cpu_count()),
        "os": platform.platform(),
        "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "unset"),
        "load_average": load,
    }


@dataclass
class RunInfo:
    """Everything the README says about how the run was made.

    Attributes:
        command: The command line.
        started: Start time (UTC).
        finished: End time (UTC).
        settings: The per-step settings (warm-up, repetitions, ...), as text.
        machine_start: :func:`machine_info` at the start.
        machine_end: :func:`machine_info` at the end.
        versions: :func:`package_versions`.
        peer_versions: Versions in the peer's environment (empty without a peer).
        peer_checks: Per peer case, what its first solve returned.
        notes: Anything that could not be measured, and why.
        closed_loop_settings: Scenario, duration and repeats of the closed-loop runs.
    """

    command: str
    started: _dt.datetime
    finished: _dt.datetime
    settings: Mapping[str, Any]
    machine_start: Mapping[str, str]
    machine_end: Mapping[str, str]
    versions: Mapping[str, str]
    peer_versions: Mapping[str, str] = field(default_factory=dict)
    peer_checks: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    notes: Sequence[str] = field(default_factory=list)
    closed_loop_settings: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Target:
    """One speed target and where this run stands.

    Attributes:
        name: What is asked.
        measured: What this run measured.
        status: ``"met"``, ``"not met"`` or ``"not measured"``.
    """

    name: str
    measured: str
    status: str


def _nan(value: Any) -> bool:
    return not isinstance(value, int | float) or (isinstance(value, float) and math.isnan(value))


def format_value(value: Any, digits: int = 1) -> str:
    """A table cell: floats with ``digits`` decimals, NaN as ``n/a``, anything else as text."""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        return f"{value:.{digits}f}"
    return str(value)


def _round_spread(row: Mapping[str, Any]) -> str:
    """`` (rounds 0.47-0.53x)``: the 10th-90th percentile of the ratios of the pairs of blocks
    (one pair per round), or ``""``."""
    low, high = row.get("ratio_to_peer_p10"), row.get("ratio_to_peer_p90")
    if _nan(low) or _nan(high):
        return ""
    return f" (rounds {low:.2f}-{high:.2f}x)"


def _ratio_target(
    rows: Sequence[Mapping[str, Any]], backend: str, solver: str, limit: float, name: str
) -> Target:
    chosen = [
        r
        for r in rows
        if r["model"] == TARGET_MODEL and r["backend"] == backend and r["solver"] == solver
    ]
    ratios = [(r["support"], r.get("ratio_to_peer", float("nan"))) for r in chosen]
    if not ratios or any(_nan(x) for _, x in ratios):
        return Target(name, "no peer measurement" if ratios else "not run", "not measured")
    backend_ratios = ", ".join(f"{r['support']} {r['backend_ratio_to_peer']:.2f}x" for r in chosen)
    spreads = [_round_spread(r) for r in chosen]
    measured = (
        ", ".join(f"{s} {x:.2f}x{spread}" for (s, x), spread in zip(ratios, spreads, strict=True))
        + f" (backend alone vs peer solve(): {backend_ratios})"
    )
    floor = [
        r
        for r in rows
        if r["model"] == TARGET_MODEL and r["backend"] == FLOOR and not _nan(r.get("ratio_to_peer"))
    ]
    if floor:
        measured += "; the shared path alone (floor): " + ", ".join(
            f"{r['support']} {r['ratio_to_peer']:.2f}x" for r in floor
        )
    status = "met" if all(x <= limit for _, x in ratios) else "not met"
    return Target(name, measured, status)


def _p99_target(steps: Sequence[Mapping[str, Any]], loops: Sequence[Mapping[str, Any]]) -> Target:
    """Judged on each backend's default configuration, in the per-step bench (steps after
    each block's cold first ones) and in the closed loop at 1 kHz (every control step); the
    other solvers and the cold steps are listed too."""
    from wbc.backends.qp import DEFAULT_SOLVER

    defaults = {("qp", DEFAULT_SOLVER), ("socp", "clarabel"), ("jerk", "-")}
    name = (
        f"every backend (qp/{DEFAULT_SOLVER}, socp/clarabel, jerk): p99 of the step <= 1 ms, "
        "in the per-step bench and in contact_switching at 1 kHz"
    )
    judged = [r for r in steps if (r["backend"], r["solver"]) in defaults]
    if not judged:
        return Target(name, "not run", "not measured")
    closed_loop = [
        r
        for r in loops
        if float(r["rate_hz"]) == 1000.0 and (r["backend"], r["solver"]) in defaults
    ]

    def cells(chosen: Sequence[Mapping[str, Any]]) -> str:
        return ", ".join(
            f"{r['backend']}/{r['solver']} {r['support']} {r['p99_us']:.0f} us" for r in chosen
        )

    over = [r for r in judged if r["p99_us"] > 1000.0]
    measured = f"{len(over)} of {len(judged)} default cells over 1 ms: {cells(judged)}"
    measured += "; in CPU time (no wait for a core): " + ", ".join(
        f"{r['backend']}/{r['solver']} {r['support']} {r['cpu_p99_us']:.0f} us"
        for r in judged
        if not _nan(r.get("cpu_p99_us"))
    )
    measured += "; their cold first step of a block (median): " + ", ".join(
        f"{r['backend']}/{r['solver']} {r['support']} {r['first_step_median_us']:.0f} us"
        for r in judged
    )
    loop_over = [r for r in closed_loop if r["p99_us"] > 1000.0]
    if closed_loop:
        measured += (
            f"; closed loop at 1 kHz, {len(loop_over)} of {len(closed_loop)} runs over 1 ms: "
            + ", ".join(f"{r['label']} {r['p99_us']:.0f} us" for r in closed_loop)
        )
    else:
        measured += "; closed loop at 1 kHz not run"
    others = [
        r for r in steps if (r["backend"], r["solver"]) not in defaults and r["backend"] != FLOOR
    ]
    if others:
        others_over = [r for r in others if r["p99_us"] > 1000.0]
        measured += f"; other solvers: {len(others_over)} of {len(others)} cells over 1 ms"
    peer = {r["support"]: r for r in judged if not _nan(r.get("peer_p99_us"))}
    if peer:
        measured += "; the peer's own p99 on the same machine: " + ", ".join(
            f"{support} {r['peer_p99_us']:.0f} us "
            f"({r['peer_p99_us'] / r['peer_median_us']:.1f}x its median)"
            for support, r in peer.items()
        )
    if over or loop_over:
        return Target(name, measured, "not met")
    return Target(name, measured, "met" if closed_loop else "not measured")


#: The closed-loop budget: the largest ratio to the plant floor at each control rate, Hz.
PLANT_FLOOR_BUDGET = {100.0: 2.0, 1000.0: 5.0}


def _plant_floor_target(loops: Sequence[Mapping[str, Any]], rate: float, limit: float) -> Target:
    """Every backend run of the scenario at ``rate``: its wall time over its plant floor's
    (median of the pairs) at most ``limit``."""
    chosen = [r for r in loops if float(r["rate_hz"]) == rate]
    scenario = chosen[0]["scenario"] if chosen else "contact_switching"
    name = f"{scenario} at {rate:g} Hz control <= {limit:g}x its plant floor (every backend run)"
    if not chosen:
        return Target(name, "not run", "not measured")
    measured = ", ".join(
        f"{r['label']} {r['ratio_to_plant_floor']:.2f}x (pairs {r['ratio_to_plant_floor_min']:.2f}"
        f"-{r['ratio_to_plant_floor_max']:.2f}; {r['outcome']})"
        for r in chosen
    )
    runner = [r["runner_ratio_to_plant_floor"] for r in chosen]
    measured += f"; the runner alone {min(runner):.2f}-{max(runner):.2f}x"
    ok = all(r["ratio_to_plant_floor"] <= limit for r in chosen)
    return Target(name, measured, "met" if ok else "not met")


def evaluate_targets(rows: Sequence[Mapping[str, Any]]) -> list[Target]:
    """Where this run stands on each target: the per-step ones judged on the 23-joint iCub
    (both supports), the closed-loop ones on every backend run."""
    from wbc.backends.qp import DEFAULT_SOLVER

    steps = [r for r in rows if r["measurement"] == STEP]
    loops = [r for r in rows if r["measurement"] == CLOSED_LOOP]
    targets = [
        _ratio_target(
            steps, "qp", DEFAULT_SOLVER, 1.0, f"qp ({DEFAULT_SOLVER}, the default) <= 1.0x the peer"
        ),
        _ratio_target(steps, "jerk", "-", 0.5, "jerk <= 0.5x the peer"),
        _ratio_target(steps, "socp", "clarabel", 3.0, "socp (clarabel direct) <= 3x the peer"),
        _p99_target([r for r in steps if r["model"] == TARGET_MODEL], loops),
    ]
    targets += [
        _plant_floor_target(loops, rate, limit) for rate, limit in PLANT_FLOOR_BUDGET.items()
    ]
    return targets


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub-flavoured markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(format_value(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _step_table(rows: Sequence[Mapping[str, Any]], model: str) -> str:
    headers = [
        "backend",
        "solver",
        "support",
        "median",
        "p99",
        "max",
        "CPU median",
        "CPU p99",
        "cold first step",
        "dynamics",
        "build",
        "solve",
        "torque",
        "other",
        "peer step",
        "peer solve()",
        "step / peer (rounds p10-p90)",
        "controller / peer",
        "backend / peer solve()",
        "fallbacks",
    ]
    body = [
        [
            r["backend"],
            r["solver"],
            r["support"],
            r["median_us"],
            r["p99_us"],
            r["max_us"],
            r.get("cpu_median_us", float("nan")),
            r.get("cpu_p99_us", float("nan")),
            r["first_step_median_us"],
            r["dynamics_median_us"],
            r["build_median_us"],
            r["solve_median_us"],
            r["torque_median_us"],
            r["other_median_us"],
            r.get("peer_median_us", float("nan")),
            r.get("peer_solve_median_us", float("nan")),
            format_value(r.get("ratio_to_peer", float("nan")), 2)
            + _round_spread(r).replace(" (rounds ", " (").replace("x)", ")"),
            format_value(r.get("controller_ratio_to_peer", float("nan")), 2),
            format_value(r.get("backend_ratio_to_peer", float("nan")), 2),
            r["fallbacks"],
        ]
        for r in rows
        if r["model"] == model
    ]
    return markdown_table(headers, body)


def _peer_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The peer over all its blocks of each model and support (``peer_overall``; a row of a
    ``bench.csv`` read back has only its paired blocks' columns)."""
    seen: dict[tuple[str, str], Mapping[str, Any]] = {}
    for r in rows:
        if not _nan(r.get("peer_median_us")):
            seen.setdefault((r["model"], r["support"]), r.get("peer_overall", r))
    body = [
        [
            model,
            support,
            r["peer_median_us"],
            r["peer_p99_us"],
            r["peer_max_us"],
            r["peer_first_step_median_us"],
            r["peer_solve_median_us"],
            r["peer_solve_p99_us"],
            r["peer_solve_max_us"],
            r["peer_kinematics_median_us"],
            r["peer_failures"],
        ]
        for (model, support), r in seen.items()
    ]
    return markdown_table(
        [
            "model",
            "peer case",
            "step median",
            "step p99",
            "step max",
            "cold first step",
            "solve() median",
            "solve() p99",
            "solve() max",
            "update_kinematics() median",
            "failed solves",
        ],
        body,
    )


def _scaling_table(scaling: Sequence[Mapping[str, Any]]) -> str:
    body = [
        [
            s["backend"],
            s["solver"],
            s["support"],
            s["small_median_us"],
            s["large_median_us"],
            f"{s['growth']:.2f}",
            s["small_dynamics_us"],
            s["large_dynamics_us"],
            s["small_controller_us"],
            s["large_controller_us"],
            s["small_peer_us"],
            s["large_peer_us"],
            format_value(s["small_ratio_to_peer"], 2),
            format_value(s["large_ratio_to_peer"], 2),
        ]
        for s in scaling
    ]
    return markdown_table(
        [
            "backend",
            "solver",
            "support",
            "step 23 j",
            "step 32 j",
            "growth",
            "dynamics 23 j",
            "dynamics 32 j",
            "controller 23 j",
            "controller 32 j",
            "peer 23 j",
            "peer 32 j",
            "step/peer 23 j",
            "step/peer 32 j",
        ],
        body,
    )


def _cell_medians(cells: Sequence[Mapping[str, Any]], model: str, backend: str, solver: str) -> str:
    """The per-step medians of one backend on ``model``, two feet / one foot, us."""
    medians = {
        c["support"]: c["median_us"]
        for c in cells
        if (c["model"], c["backend"], c["solver"]) == (model, backend, solver)
    }
    if not medians:
        return "-"
    return " / ".join(
        f"{medians[s]:.1f}" if s in medians else "-" for s in ("two_feet", "one_foot")
    )


def closed_loop_table(
    loops: Sequence[Mapping[str, Any]], cells: Sequence[Mapping[str, Any]] = ()
) -> str:
    """The closed-loop rows, with the per-step cells' medians of the same backend and solver
    on the same model beside them (when ``cells`` are given)."""
    body = [
        [
            r["label"],
            r["solver"],
            f"{r['rate_hz']:g}",
            r["outcome"] + (f" at {r['fall_time_s']:.2f} s" if r["outcome"] != "completed" else ""),
            f"{r['simulated_s']:.2f}",
            f"{r['wall_s']:.2f}",
            f"{r['plant_floor_wall_s']:.3f}",
            f"{r['ratio_to_plant_floor']:.2f} ({r['ratio_to_plant_floor_min']:.2f}-"
            f"{r['ratio_to_plant_floor_max']:.2f}, {r['repeats']} pairs)",
            f"{r['runner_ratio_to_plant_floor']:.2f}",
            f"{r['realtime_factor']:.2f}",
            r["samples"],
            r["fallbacks"],
            f"{100 * r['step_share']:.0f} %",
            r["median_us"],
            _cell_medians(cells, r["model"], r["backend"], r["solver"]),
            r["p99_us"],
            r["phases"],
        ]
        for r in loops
    ]
    return markdown_table(
        [
            "run",
            "solver",
            "rate (Hz)",
            "outcome",
            "simulated (s)",
            "wall (s)",
            "plant floor (s)",
            "wall / plant floor: median (range, pairs)",
            "runner alone / plant floor",
            "x real time",
            "control steps",
            "fallbacks",
            "control step share of wall",
            "control step median (us)",
            "per-step cells' medians, two / one foot (us)",
            "p99 (us)",
            "phases reached",
        ],
        body,
    )


def summary(rows: Sequence[Mapping[str, Any]], targets: Sequence[Target]) -> str:
    """What ``python -m benchmarks`` prints when it ends: the targets and the closed loop."""
    steps = [r for r in rows if r["measurement"] == STEP]
    loops = [r for r in rows if r["measurement"] == CLOSED_LOOP]
    lines = [
        "Targets (ratios of this run):",
        "",
        markdown_table(
            ["target", "status", "this run"], [[t.name, t.status, t.measured] for t in targets]
        ),
    ]
    if loops:
        lines += ["", "Closed loop against the plant floor:", "", closed_loop_table(loops, steps)]
    return "\n".join(lines) + "\n"


def _steps(count: int) -> str:
    return "step" if count == 1 else f"{count} steps"


def render_readme(
    info: RunInfo,
    rows: Sequence[Mapping[str, Any]],
    scaling: Sequence[Mapping[str, Any]],
    targets: Sequence[Target],
) -> str:
    """The whole README text (``rows``: every row of ``bench.csv``)."""
    s = info.settings
    steps = [r for r in rows if r["measurement"] == STEP]
    loops = [r for r in rows if r["measurement"] == CLOSED_LOOP]
    models = list(dict.fromkeys(r["model"] for r in steps))
    joints = {r["model"]: r["n_joints"] for r in steps}
    lines = [
        "# wbc benchmark: per-step cost, the PlaCo peer, the closed-loop budget",
        "",
        "Generated by `python -m benchmarks` (`make bench`); do not edit. The method:",
        "`docs/bench.md`.",
        "",
        f"- Command: `{info.command}`",
        f"- Date (UTC): {info.started:%Y-%m-%d %H:%M:%S} to {info.finished:%H:%M:%S}",
        f"- Machine: {info.machine_start['cpu']}, {info.machine_start['cores']} cores, "
        f"{info.machine_start['os']}; "
        f"OPENBLAS_NUM_THREADS={info.machine_start['openblas_threads']}; "
        f"{info.machine_start.get('pinning', 'not pinned')}",
        f"- Load average (1, 5, 15 min) at the start: {info.machine_start['load_average']}; at "
        f"the end: {info.machine_end['load_average']}. Compare the ratios of one run (each",
        "  measured pair by pair), not absolute times across runs.",
        "- Versions: " + ", ".join(f"{k} {v}" for k, v in info.versions.items()),
        "- Peer environment: "
        + (
            ", ".join(f"{k} {v}" for k, v in info.peer_versions.items())
            if info.peer_versions
            else "not run"
        ),
        "",
        "## Targets (ratios of this run)",
        "",
        markdown_table(
            ["target", "this run", "status"], [[t.name, t.measured, t.status] for t in targets]
        ),
        "",
    ]
    if steps:
        lines += [
            "## Per step",
            "",
            f"Models: {', '.join(f'{m} ({joints[m]} controlled joints)' for m in models)}.",
            f"Per cell: {s['warmup']} warm-up steps, then {s['rounds']} rounds x {s['block']} "
            "steps, each block right after a peer block on the same support; the first "
            f"{_steps(s['block_warmup'])} of every block kept apart (*cold first step*). States: "
            f"{s['n_states']} joint-velocity samples of N(0, {s['velocity_std']} rad/s), seed "
            f"{s['seed']}; control period {s['dt']} s.",
            "",
        ]
    for model in models:
        lines += [
            f"### {model} ({joints[model]} joints), medians in us unless named",
            "",
            _step_table(steps, model),
            "",
        ]
    if any(not _nan(r.get("peer_median_us")) for r in steps):
        lines += ["### The peer (PlaCo), us", "", _peer_table(steps), ""]
        if info.peer_checks:
            lines += ["First solve of each peer case (sanity of the setup):", ""]
            lines += [
                f"- {key}: success {c['success']}, sum of the contact normal forces "
                f"{c['fz_sum']:.1f} N for a weight of {c['weight']:.1f} N"
                for key, c in info.peer_checks.items()
            ]
            lines.append("")
    if scaling:
        lines += [
            "### How the cost grows with the model (medians, us)",
            "",
            _scaling_table(scaling),
            "",
        ]
    if loops:
        t = info.closed_loop_settings
        lines += [
            "## Closed loop against the plant floor",
            "",
            f"`{t.get('scenario', 'contact_switching')}` shortened to {t.get('duration', '?')} s"
            " simulated, MuJoCo at 1 kHz, each backend run of the scenario file at each",
            "control rate, each run followed by its plant floor (MuJoCo alone replaying the",
            "run's torques over the same physics steps); the ratio is the median over the",
            f"{t.get('repeats', 1)} pairs. Wall times are the loops' alone (no robot building,",
            "no settling). A *control step* is `RobotModel.snapshot` + `Controller.step`, as in",
            "the per-step tables. Every replay retraced its run: largest base-height error "
            + ", ".join(
                f"{r['label']}@{r['rate_hz']:g} Hz {r['replay_max_base_z_error_m']:.1g} m"
                for r in loops
            )
            + ".",
            "",
            closed_loop_table(loops, steps),
            "",
        ]
    if info.notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in info.notes] + [""]
    lines += [
        "## Files",
        "",
        "- `bench.csv`: one row per measurement, fixed columns (`benchmarks.schema`): the",
        "  per-step cells (`measurement` = `step`) and the closed-loop runs (`closed_loop`).",
        "- `scaling.csv`: the growth table (derived from the per-step rows).",
        "- `profile.txt`: cProfile (CPU time) of snapshot + `Controller.step` for two cells and",
        "  of one closed-loop run.",
        "",
    ]
    return "\n".join(lines)


def now_utc() -> _dt.datetime:
    """The current time, UTC."""
    return _dt.datetime.now(_dt.UTC)


def command_line() -> str:
    """How this process was started, e.g. ``python -m benchmarks --out reports/bench``."""
    args = sys.argv[1:]
    return " ".join(["python -m benchmarks", *args])
