"""The verdict of a comparison: per scenario and run, the outcome and the numbers that decide,
and one sentence per scenario, all computed from the comparison's tables and logs.

* Outcomes are shown as ``runs.csv`` states them (:mod:`wbc.sim.outcome`), with their time
  and reason (``outcome_time_s``, ``outcome_reason``). The known labels are styled
  (:data:`OUTCOME_CLASSES`: ``completed`` good, ``degraded`` a warning, ``fell``,
  ``collapsed``, ``diverged``, ``error`` failures); a label this version does not know counts
  as a failure. The label is the outcome's first word (``"fell at 2.3 s: ..."`` is ``fell``).
* Continuity at contact events: per event kind, foot and wrench (commanded, measured), the
  largest change of the force over :data:`wbc.metrics.CHANGE_WINDOW` among the run's events
  of that kind (``metrics_events.csv``), and the total commanded normal-force change with the
  largest magnitude; n/a in a scenario without such an event.
* Momentum errors over the window every run of the scenario completed
  (:func:`wbc.metrics.common_window_errors`), so that a run that fell early is not set beside
  the others' whole runs.
* A run whose steps were mostly fallbacks (:func:`wbc.metrics.fallback_dominated`) is named
  as such, whatever its outcome. Every run's fallback steps, steps with a saturated torque
  and steps with a measured wrench outside K are counted beside its outcome, a completed
  run's too, and its notable events (``runs.csv``: state-machine timeouts, MuJoCo's warnings)
  are shown under it.
* qp and socp runs whose commanded wrenches agree to :data:`wbc.metrics.IDENTICAL` at every
  common step are stated identical ("no cone bound"), measured from the logs.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
import pandas as pd

from wbc import metrics
from wbc.sim.outcome import FAILED, OUTCOMES

#: Style class of each known outcome label (``ok``, ``warn``, ``bad``).
OUTCOME_CLASSES = {
    label: "bad" if label in FAILED else "ok" if label == "completed" else "warn"
    for label in OUTCOMES
}

EVENT_KINDS = ("lift-off", "touch-down")


def outcome_label(outcome: str) -> str:
    """The label of an outcome string: its first word, lower case (``""`` when empty)."""
    found = re.match(r"\s*([A-Za-z_-]+)", str(outcome))
    return found.group(1).lower() if found else ""


def outcome_class(outcome: str) -> str:
    """``ok``, ``warn`` or ``bad``: unknown labels are failures."""
    return OUTCOME_CLASSES.get(outcome_label(outcome), "bad")


def ended_early(outcome: str) -> bool:
    """Whether a run with this outcome is marked as ended on the figures (a failure)."""
    return outcome_class(outcome) == "bad"


class RunVerdict(NamedTuple):
    """One cell row of the verdict matrix.

    Attributes:
        label: Run label.
        backend: Backend name.
        outcome: The outcome string of ``runs.csv``.
        outcome_time: When the outcome was decided, s (NaN: completed, or not recorded).
        reason: Why, in a few words (``""``: completed, or not recorded).
        end_s: Last logged time, s (NaN without a log).
        fallbacks: Steps that fell back.
        saturated: Steps with a saturated torque (``runs.csv``; 0 when not recorded).
        outside_k: Steps with a measured wrench of a foot in contact outside K
            (``metrics.csv``; 0 when not recorded).
        events: Its notable events, ``"; "``-separated (``runs.csv``; ``""``: none).
        steps: Logged control steps.
        changes: ``(event kind, foot) -> (commanded, measured)`` largest force change over
            the change window, N (absent: no such event in this run).
        load: Event kind -> total commanded normal-force change of largest magnitude, N.
        load_per_weight: The same as a fraction of the robot's weight.
        momentum: ``(linear kg m/s, angular kg m²/s)`` RMS errors over the common window.
    """

    label: str
    backend: str
    outcome: str
    outcome_time: float
    reason: str
    end_s: float
    fallbacks: int
    saturated: int
    outside_k: int
    events: str
    steps: int
    changes: dict[tuple[str, str], tuple[float, float]]
    load: dict[str, float]
    load_per_weight: dict[str, float]
    momentum: tuple[float, float]

    @property
    def decided_s(self) -> float:
        """When its outcome was decided: :attr:`outcome_time`, else its last logged time, s."""
        return self.outcome_time if np.isfinite(self.outcome_time) else self.end_s

    @property
    def dominated(self) -> bool:
        """Whether most of its steps were fallbacks."""
        return metrics.fallback_dominated(self.fallbacks, self.steps)

    @property
    def counted(self) -> str:
        """Its counted failures in words (``""``: none)."""
        counts = (
            (self.fallbacks, "fallback steps"),
            (self.saturated, "steps with a saturated torque"),
            (self.outside_k, "steps with a measured wrench outside K"),
        )
        return ", ".join(f"{n} {what}" for n, what in counts if n)


class ScenarioVerdict(NamedTuple):
    """A scenario's rows of the verdict matrix and its sentence.

    Attributes:
        scenario: Scenario name.
        runs: One verdict per run, in the comparison's order.
        window_end: End of the window every run completed, s.
        kinds: The event kinds that occur in some run.
        identical: ``(qp label, socp label, relative difference)`` of every qp/socp pair.
        line: The verdict sentence.
    """

    scenario: str
    runs: list[RunVerdict]
    window_end: float
    kinds: tuple[str, ...]
    identical: list[tuple[str, str, float]]
    line: str


def _run_verdict(
    label: str,
    backend: str,
    outcome: str,
    outcome_time: float,
    reason: str,
    counts: tuple[int, int, int],
    events_text: str,
    log: pd.DataFrame,
    events: pd.DataFrame,
    momentum: Mapping[str, float],
) -> RunVerdict:
    cmd, meas = metrics.change_column("cmd"), metrics.change_column("meas")
    total = next(c for c in metrics.EVENT_COLUMNS if c.startswith("total_cmd_fz") and "_N" in c)
    per_weight = next(c for c in metrics.EVENT_COLUMNS if c.endswith("_per_weight"))
    changes, load, load_per_weight = {}, {}, {}
    for kind, part in events.groupby("event", sort=False):
        for foot, rows in part.groupby("foot", sort=False):
            changes[(str(kind), str(foot))] = (float(rows[cmd].max()), float(rows[meas].max()))
        first = part.drop_duplicates("event_index")
        k = int(np.argmax(np.abs(first[total].to_numpy())))
        load[str(kind)] = float(first[total].iloc[k])
        load_per_weight[str(kind)] = float(first[per_weight].iloc[k])
    return RunVerdict(
        label=label,
        backend=backend,
        outcome=outcome,
        outcome_time=outcome_time,
        reason=reason,
        end_s=float(log["time"].iloc[-1]) if len(log) else float("nan"),
        fallbacks=counts[0],
        saturated=counts[1],
        outside_k=counts[2],
        events=events_text,
        steps=len(log),
        changes=changes,
        load=load,
        load_per_weight=load_per_weight,
        momentum=(
            momentum.get("momentum_linear_rms_kgm_per_s", np.nan),
            momentum.get("momentum_angular_rms_kgm2_per_s", np.nan),
        ),
    )


def qp_socp_pairs(
    runs: Sequence[tuple[str, str]], logs: Mapping[str, pd.DataFrame], feet: tuple[str, ...]
) -> list[tuple[str, str, float]]:
    """Every (qp run, socp run) of a scenario with the relative difference of their commanded
    wrenches (:func:`wbc.metrics.commanded_difference`); ``runs`` are ``(label, backend)``."""
    qps = [label for label, backend in runs if backend == "qp"]
    socps = [label for label, backend in runs if backend == "socp"]
    pairs = []
    for qp in qps:
        for socp in socps:
            if len(logs[qp]) and len(logs[socp]):
                pairs.append((qp, socp, metrics.commanded_difference(logs[qp], logs[socp], feet)))
    return pairs


def scenario_verdict(
    scenario: str,
    runs: pd.DataFrame,
    fallbacks: Mapping[str, int],
    events: pd.DataFrame,
    logs: Mapping[str, pd.DataFrame],
    feet: tuple[str, ...],
    outside_k: Mapping[str, int] | None = None,
) -> ScenarioVerdict:
    """The verdict of one scenario.

    Args:
        scenario: Its name.
        runs: Its rows of ``runs.csv`` (``backend`` = label, ``backend_name``, ``outcome``;
            ``outcome_time_s``, ``outcome_reason``, ``saturated_steps`` and ``events`` when
            recorded).
        fallbacks: Fallback steps per run label (``metrics.csv``).
        events: Its rows of ``metrics_events.csv``.
        logs: Per-step log per run label.
        feet: The robot's feet.
        outside_k: Steps with a measured wrench outside K per run label (``metrics.csv``
            ``steps_meas_outside_K``; None: not recorded).
    """
    outside_k = {} if outside_k is None else outside_k
    momentum = metrics.common_window_errors(logs)
    times = runs.get("outcome_time_s", pd.Series(np.nan, index=runs.index))
    reasons = runs.get("outcome_reason", pd.Series("", index=runs.index))
    saturated = runs.get("saturated_steps", pd.Series(0, index=runs.index)).fillna(0)
    notes = runs.get("events", pd.Series("", index=runs.index)).fillna("")
    verdicts = [
        _run_verdict(
            r.backend,
            r.backend_name,
            str(r.outcome),
            float(time),
            str(reason),
            (int(fallbacks.get(r.backend, 0)), int(clipped), int(outside_k.get(r.backend, 0))),
            str(note),
            logs[r.backend],
            events[events["backend"] == r.backend],
            momentum[r.backend],
        )
        for r, time, reason, clipped, note in zip(
            runs.itertuples(), times, reasons, saturated, notes, strict=True
        )
    ]
    kinds = tuple(k for k in EVENT_KINDS if k in set(events["event"]))
    pairs = qp_socp_pairs(list(zip(runs["backend"], runs["backend_name"], strict=True)), logs, feet)
    window_end = metrics.common_window_end(logs)
    line = verdict_line(scenario, verdicts, kinds, pairs, window_end, events)
    return ScenarioVerdict(scenario, verdicts, window_end, kinds, pairs, line)


def _fmt(value: float, digits: int = 3) -> str:
    return "n/a" if not np.isfinite(value) else f"{value:.{digits}g}"


def _outcomes(runs: Sequence[RunVerdict]) -> str:
    completed = [r.label for r in runs if outcome_class(r.outcome) == "ok"]
    others = [
        f"{r.label} {outcome_label(r.outcome) or 'no outcome'} at {_fmt(r.decided_s, 4)} s"
        + (f" ({r.reason})" if r.reason else "")
        for r in runs
        if outcome_class(r.outcome) != "ok"
    ]
    if not others:
        text = f"all {len(runs)} runs completed" if len(runs) > 1 else "the run completed"
    else:
        text = "; ".join(([f"{', '.join(completed)} completed"] if completed else []) + others)
    dominated = [r for r in runs if r.dominated]
    if dominated:
        text += "; but " + ", ".join(
            f"{r.label}'s wrenches were mostly fallbacks ({r.fallbacks} of {r.steps} steps)"
            for r in dominated
        )
    counted = [f"{r.label} {r.counted}" for r in runs if r.counted]
    if counted:
        text += "; counted: " + "; ".join(counted)
    return text


def _extremes(runs: Sequence[RunVerdict], kind: str, foot: str) -> str:
    """``"qp 11.6 N, largest jerk 13 N"``: the runs of the smallest and the largest commanded
    force change of ``foot`` at events of ``kind`` (``""``: no run has one)."""
    values = [(r.changes[(kind, foot)][0], r.label) for r in runs if (kind, foot) in r.changes]
    if not values:
        return ""
    best, worst = min(values, key=lambda v: v[0]), max(values, key=lambda v: v[0])
    return f"{best[1]} {_fmt(best[0])} N, largest {worst[1]} {_fmt(worst[0])} N"


def verdict_line(
    scenario: str,
    runs: Sequence[RunVerdict],
    kinds: Sequence[str],
    pairs: Sequence[tuple[str, str, float]],
    window_end: float,
    events: pd.DataFrame,
) -> str:
    """The scenario's sentence: outcomes (fallback-dominated runs named, the counted failures
    of every run), the commanded force change of the switching foot and of the other feet and
    the total load at each event kind, the momentum errors over the common window, and whether
    qp and socp chose the same wrenches."""
    window = round(metrics.CHANGE_WINDOW * 1000)
    parts = [_outcomes(runs)]
    for kind in kinds:
        switching = events.loc[events["event"] == kind, "switching_foot"]
        load = max(
            (r for r in runs if kind in r.load), key=lambda r: abs(r.load[kind]), default=None
        )
        for foot in sorted(set(switching)):
            extremes = _extremes(runs, kind, foot)
            if not extremes:
                continue
            text = (
                f"{kind} of {foot}: smallest change of the commanded {foot}-foot force over "
                f"{window} ms {extremes}"
            )
            others = sorted({f for r in runs for k, f in r.changes if k == kind and f != foot})
            for other in others:
                text += f"; of the commanded {other}-foot (stance) force: smallest " + (
                    _extremes(runs, kind, other)
                )
            if load is not None:
                text += (
                    f"; largest change of the total commanded load {load.label} "
                    f"{load.load[kind]:+.3g} N ({100 * load.load_per_weight[kind]:+.1f} % of m g)"
                )
            parts.append(text)
    if not kinds:
        parts.append("no contact switch: continuity at events n/a")
    finite = [r for r in runs if np.isfinite(r.momentum[0])]
    if len(finite) > 1:
        low = min(finite, key=lambda r: r.momentum[0])
        high = max(finite, key=lambda r: r.momentum[0])
        parts.append(
            f"RMS linear momentum error over 0-{_fmt(window_end, 4)} s (every run's): lowest "
            f"{low.label} {_fmt(low.momentum[0])} kg m/s, highest {high.label} "
            f"{_fmt(high.momentum[0])} kg m/s"
        )
    fallbacks = {r.label: r.fallbacks for r in runs}
    for qp, socp, difference in pairs:
        if difference <= metrics.IDENTICAL:
            both = (
                f"; both fell back at {fallbacks[qp]} steps"
                if fallbacks.get(qp) or fallbacks.get(socp)
                else ""
            )
            parts.append(
                f"{qp} and {socp} identical: no cone bound (commanded wrenches agree to "
                f"{difference:.1g} of the largest{both})"
            )
        elif np.isfinite(difference):
            parts.append(
                f"{qp} and {socp} differ by up to {100 * difference:.2g} % of the largest "
                "commanded force component (their friction sets differ where a cone binds)"
            )
    return f"{scenario}: " + "; ".join(parts) + "."
