"""The verdict: outcome labels, fallen runs over the common window, n/a without switches,
fallback-dominated runs and the measured qp/socp identity, on synthetic logs."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tests.comparisons import FEET, synthetic_log
from wbc.metrics import event_metrics
from wbc.report.compare import verdict_matrix
from wbc.report.verdict import ended_early, outcome_class, outcome_label, scenario_verdict


@pytest.mark.parametrize(
    ("outcome", "label", "style"),
    [
        ("completed", "completed", "ok"),
        ("degraded at 3.1 s: 40 % of the steps fell back", "degraded", "warn"),
        ("fell", "fell", "bad"),
        ("collapsed at 2.0 s: CoM below 70 %", "collapsed", "bad"),
        ("diverged", "diverged", "bad"),
        ("error: solver raised", "error", "bad"),
        ("teleported", "teleported", "bad"),  # unknown: a failure
        ("", "", "bad"),
    ],
)
def test_outcome_labels(outcome: str, label: str, style: str) -> None:
    assert outcome_label(outcome) == label
    assert outcome_class(outcome) == style
    assert ended_early(outcome) == (style == "bad")


def _scenario(
    logs: dict[str, pd.DataFrame],
    outcomes: dict[str, str],
    backends: dict[str, str],
    outside_k: dict[str, int] | None = None,
    **recorded: dict[str, object],
):
    """The verdict of one scenario; ``recorded``: more columns of runs.csv, by run label."""
    runs = pd.DataFrame(
        {
            "backend": list(logs),
            "backend_name": [backends[label] for label in logs],
            "outcome": [outcomes[label] for label in logs],
            **{column: [values[label] for label in logs] for column, values in recorded.items()},
        }
    )
    events = pd.concat(
        [
            event_metrics(log, FEET, "s", label, backends[label], 300.0)
            for label, log in logs.items()
        ]
    )
    fallbacks = {label: int(log["fallback"].sum()) for label, log in logs.items()}
    return scenario_verdict("s", runs, fallbacks, events, logs, FEET, outside_k)


def test_a_fallen_run_is_compared_over_the_common_window() -> None:
    qp, jerk = synthetic_log(n=101), synthetic_log(n=60)  # jerk's log ends at 0.59 s
    qp.loc[60:, "H_lx"] = 100.0  # after the jerk fell: not in the comparison
    jerk["H_lx"] = 1.0
    verdict = _scenario(
        {"qp": qp, "jerk": jerk}, {"qp": "completed", "jerk": "fell"}, {"qp": "qp", "jerk": "jerk"}
    )
    assert verdict.window_end == pytest.approx(0.59)
    by_label = {run.label: run for run in verdict.runs}
    assert by_label["qp"].momentum[0] == 0.0
    assert by_label["jerk"].momentum[0] == pytest.approx(1.0)
    assert "qp completed; jerk fell at 0.59 s" in verdict.line
    assert "over 0-0.59 s (every run's): lowest qp 0 kg m/s, highest jerk 1 kg m/s" in verdict.line
    # the jerk fell before the touch-down at 0.70 s: only its lift-off is in the matrix
    assert ("touch-down", "right") in by_label["qp"].changes
    assert ("touch-down", "right") not in by_label["jerk"].changes
    html = verdict_matrix([verdict], FEET)
    assert '<span class="badge bad">fell</span> at 0.59 s' in html


def test_no_switch_reads_na_not_zero() -> None:
    log = synthetic_log()
    log["active"] = "left+right"
    verdict = _scenario({"qp": log}, {"qp": "completed"}, {"qp": "qp"})
    assert verdict.kinds == ()
    assert "no contact switch: continuity at events n/a" in verdict.line
    html = verdict_matrix([verdict], FEET)
    assert "n/a: no contact switch in this scenario" in html


def test_a_fallback_dominated_run_is_named() -> None:
    log = synthetic_log()
    log.loc[:70, "fallback"] = True  # 71 of 101 steps
    verdict = _scenario({"socp": log}, {"socp": "completed"}, {"socp": "socp"})
    assert "socp's wrenches were mostly fallbacks (71 of 101 steps)" in verdict.line
    assert "mostly fallbacks: 71 of 101 steps" in verdict_matrix([verdict], FEET)
    log.loc[:, "fallback"] = False
    log.loc[:5, "fallback"] = True
    verdict = _scenario({"socp": log}, {"socp": "completed"}, {"socp": "socp"})
    assert "mostly fallbacks" not in verdict.line


def test_every_failure_is_counted_beside_the_outcome_and_in_the_line() -> None:
    """Fallbacks too few to dominate, saturated torques and wrenches outside K, and the events
    of runs.csv (a state-machine timeout) are shown for a run that completed."""
    qp, jerk = synthetic_log(), synthetic_log()
    qp.loc[10:14, "fallback"] = True  # 5 of 101 steps: not "mostly fallbacks"
    verdict = _scenario(
        {"qp": qp, "jerk": jerk},
        {"qp": "completed", "jerk": "completed"},
        {"qp": "qp", "jerk": "jerk"},
        outside_k={"qp": 24, "jerk": 0},
        saturated_steps={"qp": 0, "jerk": 3},
        events={"qp": "", "jerk": "state machine timeout in return"},
    )
    assert "all 2 runs completed; counted: qp 5 fallback steps, 24 steps with a measured " in (
        verdict.line
    )
    assert "; jerk 3 steps with a saturated torque;" in verdict.line
    assert "mostly fallbacks" not in verdict.line
    html = verdict_matrix([verdict], FEET)
    assert '24 steps with a measured wrench outside K">5 / 0 / 24</span>' in html
    assert 'saturated torque">0 / 3 / 0</span>' in html
    assert "events: state machine timeout in return</span>" in html
    quiet = _scenario({"qp": synthetic_log()}, {"qp": "completed"}, {"qp": "qp"})
    assert "counted" not in quiet.line
    assert '<td class="num">0 / 0 / 0</td>' in verdict_matrix([quiet], FEET)


def test_the_line_states_the_stance_foot_as_well_as_the_switching_one() -> None:
    qp, jerk = synthetic_log(), synthetic_log()
    jerk.loc[40:, "left_cmd_fz"] = 180.0  # a 30 N jump of the stance foot at the lift-off
    verdict = _scenario(
        {"qp": qp, "jerk": jerk},
        {"qp": "completed", "jerk": "completed"},
        {"qp": "qp", "jerk": "jerk"},
    )
    assert "lift-off of right: smallest change of the commanded right-foot force" in verdict.line
    assert (
        "of the commanded left-foot (stance) force: smallest qp 0 N, largest jerk 30 N"
        in verdict.line
    )


def test_qp_and_socp_identity_is_measured() -> None:
    qp = synthetic_log()
    socp = qp.copy()
    socp["left_cmd_fx"] += 1e-6
    backends = {"qp": "qp", "socp": "socp"}
    outcomes = {"qp": "completed", "socp": "completed"}
    verdict = _scenario({"qp": qp, "socp": socp}, outcomes, backends)
    assert "qp and socp identical: no cone bound" in verdict.line
    socp.loc[20:30, "left_cmd_fx"] += 3.0  # the exact cone lets f_t go further than the polygon
    verdict = _scenario({"qp": qp, "socp": socp}, outcomes, backends)
    assert "identical" not in verdict.line
    assert "qp and socp differ by up to 2 % of the largest commanded force component" in (
        verdict.line
    )


def test_unknown_outcome_is_shown_as_written_and_styled_a_failure() -> None:
    log = synthetic_log()
    verdict = _scenario({"jerk": log}, {"jerk": "wobbled <at> 3 s"}, {"jerk": "jerk"})
    html = verdict_matrix([verdict], FEET)
    assert '<span class="badge bad">wobbled &lt;at&gt; 3 s</span>' in html
    assert "jerk wobbled at 1 s" in verdict.line
    assert np.isfinite(verdict.runs[0].momentum[0])


def test_the_outcome_s_time_and_reason_come_from_runs_csv() -> None:
    """The labels of wbc.sim.outcome: the time the label was decided (not the log's end) and
    its reason, cut short in the cell and whole on hovering."""
    qp, socp, jerk = synthetic_log(), synthetic_log(), synthetic_log(n=60)
    reason = "joint errors above 1 rad (norm) for 1.2 s, then a long tail of words"
    verdict = _scenario(
        {"qp": qp, "socp": socp, "jerk": jerk},
        {"qp": "completed", "socp": "degraded", "jerk": "collapsed"},
        {"qp": "qp", "socp": "socp", "jerk": "jerk"},
        outcome_time_s={"qp": np.nan, "socp": 0.25, "jerk": 0.57},
        outcome_reason={"qp": "", "socp": reason, "jerk": "base tilted 0.85 rad"},
    )
    assert "qp completed; socp degraded at 0.25 s (joint errors above 1 rad" in verdict.line
    assert "jerk collapsed at 0.57 s (base tilted 0.85 rad)" in verdict.line
    html = verdict_matrix([verdict], FEET)
    assert '<span class="badge ok">completed</span></td>' in html  # no time, no reason
    assert f'<span class="badge warn" title="{reason}">degraded</span> at 0.25 s' in html
    assert '<span class="badge bad" title="base tilted 0.85 rad">collapsed</span> at 0.57' in html
    shown = f'<span class="caption" title="{reason}">{reason[:45]}...</span>'
    assert shown in html and f">{reason}<" not in html


def test_every_label_of_the_outcomes_has_its_style() -> None:
    from wbc.report.html import _STYLE
    from wbc.sim.outcome import OUTCOMES

    styles = {label: outcome_class(label) for label in OUTCOMES}
    assert styles == {
        "error": "bad",
        "diverged": "bad",
        "collapsed": "bad",
        "fell": "bad",
        "degraded": "warn",
        "completed": "ok",
    }
    for style, colour in (("ok", "#d5efd5"), ("warn", "#fbe8b0"), ("bad", "#f6cccc")):
        assert f".{style} {{ background: {colour};" in _STYLE  # green, amber, red
