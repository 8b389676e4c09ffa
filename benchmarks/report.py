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

from benchmarks.floor import FLOOR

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
        throughput_settings: Rates and duration of the throughput runs, as text.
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
    throughput_settings: Mapping[str, Any] = field(default_factory=dict)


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


def _p99_target(
    ours: Sequence[Mapping[str, Any]], throughput: Sequence[Mapping[str, Any]]
) -> Target:
    """Judged on each backend's default configuration, in the per-step bench (steps after
    each block's cold first ones) and in the closed loop at 1 kHz (every control step); the
    other solvers and the cold steps are listed too."""
    from wbc.backends.qp import DEFAULT_SOLVER

    defaults = {("qp", DEFAULT_SOLVER), ("socp", "clarabel"), ("jerk", "-")}
    name = (
        f"every backend (qp/{DEFAULT_SOLVER}, socp/clarabel, jerk): p99 of the step <= 1 ms, "
        "in the per-step bench and in contact_switching at 1 kHz"
    )
    judged = [r for r in ours if (r["backend"], r["solver"]) in defaults]
    if not judged:
        return Target(name, "not run", "not measured")
    closed_loop = [
        r
        for r in throughput
        if float(r["rate_hz"]) == 1000.0 and (r["backend"], r["solver"]) in defaults
    ]

    def cells(chosen: Sequence[Mapping[str, Any]]) -> str:
        return ", ".join(
            f"{r['backend']}/{r['solver']} {r['support']} {r['p99_us']:.0f} us" for r in chosen
        )

    over = [r for r in judged if r["p99_us"] > 1000.0]
    measured = f"{len(over)} of {len(judged)} default cells over 1 ms: {cells(judged)}"
    measured += "; their cold first step of a block (median): " + ", ".join(
        f"{r['backend']}/{r['solver']} {r['support']} {r['first_step_median_us']:.0f} us"
        for r in judged
    )
    loop_over = [r for r in closed_loop if r["step_p99_us"] > 1000.0]
    if closed_loop:
        measured += (
            f"; closed loop at 1 kHz, {len(loop_over)} of {len(closed_loop)} runs over 1 ms: "
            + ", ".join(f"{r['label']} {r['step_p99_us']:.0f} us" for r in closed_loop)
        )
    else:
        measured += "; closed loop at 1 kHz not run"
    others = [
        r for r in ours if (r["backend"], r["solver"]) not in defaults and r["backend"] != FLOOR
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


def evaluate_targets(
    rows: Sequence[Mapping[str, Any]], throughput: Sequence[Mapping[str, Any]]
) -> list[Target]:
    """Where this run stands on each target (judged on the 23-joint iCub, both supports)."""
    from wbc.backends.qp import DEFAULT_SOLVER

    targets = [
        _ratio_target(
            rows, "qp", DEFAULT_SOLVER, 1.0, f"qp ({DEFAULT_SOLVER}, the default) <= 1.0x the peer"
        ),
        _ratio_target(rows, "jerk", "-", 0.5, "jerk <= 0.5x the peer"),
        _ratio_target(rows, "socp", "clarabel", 3.0, "socp (clarabel direct) <= 3x the peer"),
    ]
    targets.append(_p99_target([r for r in rows if r["model"] == TARGET_MODEL], throughput))
    at_100 = [r for r in throughput if float(r["rate_hz"]) == 100.0]
    if at_100:
        ok = all(r["outcome"] == "completed" and r["realtime_factor"] >= 5.0 for r in at_100)
        measured = ", ".join(
            f"{r['label']} {r['realtime_factor']:.2f}x (range {r['realtime_factor_min']:.2f}-"
            f"{r['realtime_factor_max']:.2f}; {r['outcome']}"
            + (f" at {r['fall_time_s']:.2f} s" if r["outcome"] != "completed" else "")
            + ")"
            for r in at_100
        )
        targets.append(
            Target(
                "contact_switching at 100 Hz >= 5x real time (every backend, run completed)",
                measured,
                "met" if ok else "not met",
            )
        )
    else:
        targets.append(
            Target("contact_switching at 100 Hz >= 5x real time", "not run", "not measured")
        )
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


def _throughput_table(rows: Sequence[Mapping[str, Any]], cells: Sequence[Mapping[str, Any]]) -> str:
    model = cells[0]["model"] if cells else ""
    body = [
        [
            r["label"],
            r["solver"],
            f"{r['rate_hz']:g}",
            r["outcome"] + (f" at {r['fall_time_s']:.2f} s" if r["outcome"] != "completed" else ""),
            f"{r['simulated_s']:.2f}",
            f"{r['wall_s']:.2f}",
            f"{r['realtime_factor']:.2f} ({r['realtime_factor_min']:.2f}-"
            f"{r['realtime_factor_max']:.2f}, {r['repeats']} runs)",
            r["control_steps"],
            r["fallbacks"],
            f"{100 * r['step_share']:.0f} %",
            r["step_median_us"],
            _cell_medians(cells, model, r["backend"], r["solver"]),
            r["step_p99_us"],
            r["phases"],
        ]
        for r in rows
    ]
    return markdown_table(
        [
            "run",
            "solver",
            "rate (Hz)",
            "outcome",
            "simulated (s)",
            "median wall (s)",
            "x real time: median (range, runs)",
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


def _steps(count: int) -> str:
    return "step" if count == 1 else f"{count} steps"


def render_readme(
    info: RunInfo,
    rows: Sequence[Mapping[str, Any]],
    scaling: Sequence[Mapping[str, Any]],
    throughput: Sequence[Mapping[str, Any]],
    targets: Sequence[Target],
) -> str:
    """The whole README text."""
    s = info.settings
    models = list(dict.fromkeys(r["model"] for r in rows))
    joints = {r["model"]: r["n_joints"] for r in rows}
    lines = [
        "# wbc benchmark: per-step cost, the PlaCo peer, throughput",
        "",
        "Generated by `python -m benchmarks` (`make bench`); do not edit. How to read it and what",
        "was noticed: `docs/bench.md`.",
        "",
        f"- Command: `{info.command}`",
        f"- Date (UTC): {info.started:%Y-%m-%d %H:%M:%S} to {info.finished:%H:%M:%S}",
        f"- Machine: {info.machine_start['cpu']}, {info.machine_start['cores']} cores, "
        f"{info.machine_start['os']}; "
        f"OPENBLAS_NUM_THREADS={info.machine_start['openblas_threads']}; "
        f"{info.machine_start.get('pinning', 'not pinned')}",
        f"- Load average (1, 5, 15 min) at the start: {info.machine_start['load_average']}; at "
        f"the end: {info.machine_end['load_average']}. The machine is shared and noisy: compare "
        "the ratios of one run (measured interleaved), not absolute times across runs.",
        "- Versions: " + ", ".join(f"{k} {v}" for k, v in info.versions.items()),
        "- Peer environment: "
        + (
            ", ".join(f"{k} {v}" for k, v in info.peer_versions.items())
            if info.peer_versions
            else "not run"
        ),
        "",
        "## How it was measured",
        "",
        f"- Models: {', '.join(f'{m} ({joints[m]} controlled joints)' for m in models)}.",
        "- States: `standing_configuration` (two_feet) or the posture swayed sideways with the hip",
        "  and ankle rolls until the CoM is above the left sole (one_foot: left sole on the",
        "  ground, right foot a few mm above it), zero base twist, joint velocities drawn from",
        f"  N(0, {s['velocity_std']} rad/s) with seed {s['seed']}, {s['n_states']} states cycled.",
        "  References hold the CoM and the posture; the measured wrenches are the previous",
        "  step's f* (as a rigid contact reports them), the static minimum-norm split",
        "  `A^+ m g e3` (inside K) at the first step. Control period "
        f"{s['dt']} s; contact model mu = 1/3, mu_z = 1/75, fz_min = 10 N.",
        f"- Per cell (model x backend x solver x support): {s['warmup']} warm-up steps, then "
        f"{s['rounds']} rounds x {s['block']} steps = {s['rounds'] * s['block']} timed steps.",
        "  Every round runs one block of every cell, in an order rotated each round, each right",
        "  after a block of the peer on the same support (the parent waits while the peer runs:",
        "  they never share a core); a cell's peer columns and ratios are of the peer blocks",
        "  paired with it. Garbage collection stays enabled (a `gc.collect()` before each block).",
        f"- The first {_steps(s['block_warmup'])} of every block, wbc's and the peer's, "
        f"{'is' if s['block_warmup'] == 1 else 'are'} kept apart (`first_step_median_us`,",
        "  `peer_first_step_median_us` in `bench.csv`): they follow the `gc.collect()` and the",
        "  other cells' blocks, so they run on cold caches and cost several times the median",
        "  (one such step per block of 100 alone set the p99). Median, p99 and max are over the",
        f"  other {s['rounds'] * (s['block'] - s['block_warmup'])} steps. The closed-loop p99"
        " below has no such split.",
        "- *floor* (`benchmarks.floor`): a step whose f* is the measured wrenches, i.e. the path",
        "  every backend shares (snapshot, contact set, momentum task, eq. 23 map, torques, the",
        "  check against K) and no wrench choice: no backend can be faster than it.",
        "- wbc's whole step = `RobotModel.snapshot` (the pinocchio terms: *dynamics*) +",
        "  `Controller.step`, timed with `time.perf_counter`. Inside the controller, from its",
        "  diagnostics: *build* and *solve* (the backend's problem build and solver call; for",
        "  jerk: its law's linear algebra and integration), *torque* (contact stacking, momentum",
        "  task, eq. 23 map and torques), *other* = the rest of `Controller.step` (the request,",
        "  the check of f* against K). *Backend* = build + solve.",
        "- The peer: PlaCo's `DynamicsSolver` on the same URDF (wbc's reduced one, plus one frame",
        "  at the centre of each foot rectangle), one hard frame task and one planar contact",
        "  (rectangle 0.19 x 0.09 m, mu = 1/3) per active sole, a soft CoM task (wbc's CoM",
        "  gains) and a soft posture task, PlaCo's default torque limits and torque",
        "  regularisation, `solve(False)` (no integration). *Peer step* = `update_kinematics()`",
        "  + `solve()` on the same states.",
        "- What is compared: PlaCo solves one inverse-dynamics QP over joint accelerations,",
        "  contact wrenches and torques (its `solve()` also computes M and h), with box friction",
        "  (a pyramid circumscribed to the cone: not conservative) and no torsion limit. wbc's",
        "  step computes the dynamics terms, chooses the wrenches (qp: a 12-facet pyramid",
        "  *inscribed* in the cone, conservative; socp: the exact cone; jerk: in K by",
        "  construction) and maps them to torques in closed form (eq. 23). *step / peer* compares",
        "  the whole steps, *controller / peer* leaves wbc's dynamics out, *backend / peer",
        "  solve()* compares wbc's wrench choice alone with PlaCo's whole QP. Each ratio is",
        "  taken pair by pair: the median over the rounds of the cell block's median over the",
        "  median of the peer block run just before it (same support); in brackets after",
        "  *step / peer*, the 10th-90th percentile of those pairs, how much the machine's state",
        "  moved the ratio during the run.",
        "",
        "## Targets (23-joint iCub, both supports, ratios of this run)",
        "",
        markdown_table(
            ["target", "this run", "status"], [[t.name, t.measured, t.status] for t in targets]
        ),
        "",
    ]
    for model in models:
        lines += [
            f"## Per step, {model} ({joints[model]} joints), medians in us unless named",
            "",
            _step_table(rows, model),
            "",
        ]
    if any(not _nan(r.get("peer_median_us")) for r in rows):
        lines += ["## The peer (PlaCo), us", "", _peer_table(rows), ""]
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
            "## How the cost grows with the model (medians, us)",
            "",
            _scaling_table(scaling),
            "",
        ]
    if throughput:
        t = info.throughput_settings
        lines += [
            "## Closed-loop throughput",
            "",
            f"`{t.get('scenario', 'contact_switching')}` shortened to {t.get('duration', '?')} s"
            " simulated, MuJoCo at 1 kHz, each backend run of the scenario file at each",
            "control rate. Wall time = the runner's loop (MuJoCo, state bridge, snapshot, state",
            "machine, controller, per-step log); robot building and settling are not counted. A",
            "fall ends the run: its factor is over the time simulated until then. Each run is",
            f"repeated {t.get('repeats', 1)} times, interleaved with the other backends; the",
            "factor is the median of the repeats (their range in brackets); the per-step columns",
            "come from the first repeat. A *control step* is `RobotModel.snapshot` +",
            "`Controller.step`, the same as in the per-step tables; between two of them the",
            "loop runs MuJoCo and the rest, as a controller on a robot would. The per-step",
            "cells of the same backend and solver (the first model, the bench's options) stand",
            "beside it: in the loop the step starts on caches the rest has evicted, and costs",
            "more (`docs/bench.md`).",
            "",
            _throughput_table(throughput, rows),
            "",
        ]
    if info.notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in info.notes] + [""]
    lines += [
        "## Files",
        "",
        "- `bench.csv`: one row per model x backend x solver x support (all columns above, us).",
        "- `throughput.csv`: one row per control rate x backend run.",
        "- `scaling.csv`: the growth table.",
        "- `profile.txt`: cProfile of `Controller.step` + snapshot for two cells (where the",
        "  time goes).",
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
