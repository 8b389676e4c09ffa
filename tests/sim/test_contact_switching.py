"""contact_switching on either foot: the shipped file and its mirror
(``contact_switching_right.yaml``: support right, swing left, the movements mirrored), every
shipped backend, full length.

What must hold (issue "each controller as robust as its design allows"): every run completes
the whole sequence, standing; the mirrored run's metrics equal the original's within the
tolerances below; at lift-off and touch-down the sum of the commanded normal forces changes by
less than 2 % of m g per control step.

The tolerances: the iCub model is not exactly left/right symmetric (its soles differ in height
by 46 um, and the settled start carries a 0.8 N left/right difference), so the mirror is not
exact. The QP and SOCP solve each step afresh from the state: their metrics agree within 2 %.
The jerk's wrench is a state of its law (``xi``, integrated), so a difference in its history
stays in its internal forces (docs/scenarios.md, "Contact switching on either foot"): its
linear momentum and torque metrics agree within 15 %.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wbc.compare import run_comparison
from wbc.robot import load_robot
from wbc.scenario import load_scenario
from wbc.sim.runner import run_backend

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
FILES = {"left": "contact_switching", "right": "contact_switching_right"}  # by support foot
OTHER = {"left": "right", "right": "left"}
GRAVITY = 9.81
SWITCH_STEP_SHARE = 0.02  # of m g, per control step
MEMORYLESS = {  # the backends that solve each step from the state alone
    "metrics": (
        "momentum_linear_rms_kgm_per_s",
        "momentum_angular_rms_kgm2_per_s",
        "com_error_rms_m",
        "posture_error_rms_rad",
        "torque_rms_Nm",
    ),
    "tolerance": 0.02,
}
WITH_STATE = {"metrics": ("momentum_linear_rms_kgm_per_s", "torque_rms_Nm"), "tolerance": 0.15}


@pytest.fixture(scope="module")
def comparison(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("switching") / "out"
    paths = [SCENARIOS / f"{name}.yaml" for name in FILES.values()]
    return run_comparison(paths, out, progress=False, sensitivity=False, jobs=2)


def _log(out: Path, scenario: str, label: str) -> pd.DataFrame:
    return pd.read_csv(out / "logs" / f"{scenario}__{label}.csv")


def _labels() -> list[str]:
    return [run.label for run in load_scenario(SCENARIOS / "contact_switching.yaml").backends]


def test_the_mirror_is_the_shipped_file_on_the_other_foot() -> None:
    original = load_scenario(SCENARIOS / "contact_switching.yaml")
    mirror = load_scenario(SCENARIOS / "contact_switching_right.yaml")
    assert [r.label for r in original.backends] == [r.label for r in mirror.backends]
    for part in ("contacts", "simulation", "control_rate", "momentum_gains", "posture_gains"):
        assert getattr(original, part) == getattr(mirror, part), part
    assert original.backends == mirror.backends
    a, b = original.state_machine.settings, mirror.state_machine.settings
    assert (a["support_foot"], b["support_foot"]) == ("left", "right")
    assert {k: v for k, v in a.items() if k not in ("support_foot", "swing_foot", "movements")} == {
        k: v for k, v in b.items() if k not in ("support_foot", "swing_foot", "movements")
    }
    # the swing leg's joints by name; the torso's roll and yaw change sign under the mirror
    flips = {"torso_roll", "torso_yaw"}
    for left, right in zip(a["movements"], b["movements"], strict=True):
        assert left.keys() == right.keys()
        for joint, offset in left.items():
            assert right[joint] == pytest.approx(-offset if joint in flips else offset)


def test_every_backend_completes_on_either_foot(comparison: Path) -> None:
    runs = pd.read_csv(comparison / "runs.csv")
    assert len(runs) == 2 * len(_labels())
    for row in runs.itertuples():
        assert row.outcome == "completed", (row.scenario, row.backend, row.outcome_reason)
        log = _log(comparison, row.scenario, row.backend)
        assert log["phase"].iloc[-1] == "two_feet_final", (row.scenario, row.backend)


def test_the_mirrored_metrics_equal_the_original(comparison: Path) -> None:
    metrics = pd.read_csv(comparison / "metrics.csv").set_index(["scenario", "backend"])
    runs = load_scenario(SCENARIOS / "contact_switching.yaml").backends
    for run in runs:
        rule = WITH_STATE if run.backend == "jerk" else MEMORYLESS
        for metric in rule["metrics"]:
            original = metrics.loc[(FILES["left"], run.label), metric]
            mirrored = metrics.loc[(FILES["right"], run.label), metric]
            assert mirrored == pytest.approx(original, rel=rule["tolerance"]), (run.label, metric)


def test_the_stance_foot_carries_the_mirrored_load(comparison: Path) -> None:
    """The supporting foot's commanded normal force, step by step, against its mirror: the QP
    and SOCP within 5 % of m g at every step (the start's 0.8 N difference does not grow)."""
    weight = load_robot("iCubGazeboV2_5").model.mass * GRAVITY
    for run in load_scenario(SCENARIOS / "contact_switching.yaml").backends:
        if run.backend == "jerk":
            continue  # its internal forces carry their history (module docstring)
        a, b = (_log(comparison, FILES[f], run.label) for f in ("left", "right"))
        n = min(len(a), len(b))
        difference = np.abs(a["left_cmd_fz"].to_numpy()[:n] - b["right_cmd_fz"].to_numpy()[:n])
        assert np.nanmax(difference) < 0.05 * weight, run.label


def test_the_total_normal_force_is_continuous_at_the_switches(comparison: Path) -> None:
    weight = load_robot("iCubGazeboV2_5").model.mass * GRAVITY
    for support, scenario in FILES.items():
        for label in _labels():
            log = _log(comparison, scenario, label)
            active = log["active"].to_numpy()
            switches = np.flatnonzero(active[1:] != active[:-1]) + 1
            assert len(switches) == 2, (scenario, label)  # lift-off and touch-down
            total = log[[f"{f}_cmd_fz" for f in (support, OTHER[support])]].fillna(0.0).sum(axis=1)
            step = np.abs(np.diff(total.to_numpy())) / weight
            for k in switches:
                around = step[k - 2 : k + 2]  # the steps into, at and out of the switch
                assert around.max() < SWITCH_STEP_SHARE, (scenario, label, log["time"][k])


def test_a_foot_that_never_touches_down_is_a_degraded_run() -> None:
    """The touch-down threshold out of reach: the state machine waits in touchdown, and the
    run that ends standing on one foot is not called completed."""
    scenario = load_scenario(
        SCENARIOS / "contact_switching.yaml",
        [
            ("state_machine.touchdown_force", 1e4),
            ("state_machine.touchdown_shift", 0.0),
            ("state_machine.movements", []),
            ("simulation.duration", 14.0),
        ],
    )
    result = run_backend(scenario, scenario.backends[0])
    assert result.outcome == "degraded"
    assert "no touch-down" in result.outcome_reason
    assert result.log["phase"].iloc[-1] == "touchdown"
