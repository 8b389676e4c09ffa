"""The per-step log: what is derived from the measured wrenches, against each definition."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from wbc.contacts import RectangularContact
from wbc.sim.log import LOADED_FZ, StepLog
from wbc.sim.state_machine import Phase
from wbc.tasks import References

FEET = ("left", "right")
NQ = 9  # MuJoCo's qpos of the test's robot, recorded beside the table
CONTACT = RectangularContact(mu=0.5, mu_z=0.02, fz_min=10.0, x=(-0.07, 0.12), y=(-0.03, 0.05))


def _record(log: StepLog, measured: dict[str, np.ndarray], active: tuple[str, ...]) -> None:
    references = References.hold(np.zeros(3), np.zeros(2))
    state = SimpleNamespace(momentum=np.zeros(6), com=np.zeros(3), s=np.zeros(2), q=np.zeros(9))
    diagnostics = SimpleNamespace(
        status="solved",
        fallback=False,
        fallback_reason="",
        iterations=0,
        k_violation=0.0,
        build_time=0.0,
        solve_time=0.0,
        torque_time=0.0,
        total_time=0.0,
    )
    output = SimpleNamespace(
        wrenches={foot: measured[foot] for foot in active},
        momentum=SimpleNamespace(reference=SimpleNamespace(momentum=np.zeros(6))),
        tau=np.zeros(2),
        diagnostics=diagnostics,
    )
    phase = Phase("test", active, references)
    qpos = np.arange(NQ) + 100.0 * log.rows
    log.record(
        0.01 * log.rows,
        phase,
        state,
        measured,
        measured,
        output,
        0.0,
        np.zeros(6),
        np.zeros(2),
        False,
        qpos,
    )
    qpos[:] = np.nan  # the log keeps its own copy


def test_derived_columns_follow_their_definitions_row_by_row() -> None:
    inside = np.array([5.0, -3.0, 200.0, 1.0, -2.0, 0.5])  # CoP (1 cm, 5 mm), in K
    toe = np.array([0.0, 0.0, 100.0, 0.0, -15.0, 0.0])  # CoP 15 cm forward: past the toe
    slipping = np.array([60.0, 0.0, 100.0, 0.0, 0.0, 0.0])  # |f_t| > mu f_z
    unloaded = np.array([0.0, 0.0, 0.5 * LOADED_FZ, 0.0, 0.0, 0.0])
    rows = [
        ({"left": inside, "right": toe}, ("left", "right")),
        ({"left": inside, "right": toe}, ("left",)),  # the right foot is not in contact
        ({"left": slipping, "right": unloaded}, ("left",)),
    ]
    log = StepLog(FEET, {foot: CONTACT for foot in FEET}, ("a", "b"), capacity=5, nq=NQ)
    for measured, active in rows:
        _record(log, measured, active)
    frame = log.frame()
    assert len(frame) == len(rows)
    for i, (measured, active) in enumerate(rows):
        for foot in FEET:
            w = measured[foot]
            assert frame[f"{foot}_meas_fz"][i] == w[2]
            in_k = foot not in active or bool(CONTACT.contains(w))
            assert frame[f"{foot}_meas_in_K"][i] == in_k
            if w[2] <= LOADED_FZ:
                for column in ("cop_x", "cop_y", "friction_use", "cop_margin"):
                    assert math.isnan(frame[f"{foot}_{column}"][i])
                continue
            cop_x, cop_y = -w[4] / w[2], w[3] / w[2]
            assert frame[f"{foot}_cop_x"][i] == pytest.approx(cop_x, abs=1e-15)
            assert frame[f"{foot}_cop_y"][i] == pytest.approx(cop_y, abs=1e-15)
            margin = min(cop_x + 0.07, 0.12 - cop_x, cop_y + 0.03, 0.05 - cop_y)
            assert frame[f"{foot}_cop_margin"][i] == pytest.approx(margin, abs=1e-15)
            use = math.hypot(w[0], w[1]) / (CONTACT.mu * w[2])
            assert frame[f"{foot}_friction_use"][i] == pytest.approx(use, rel=1e-15)
    assert list(frame["right_meas_in_K"]) == [False, True, True]
    assert list(frame["left_meas_in_K"]) == [True, True, False]
    assert frame["right_cop_margin"][0] == pytest.approx(0.12 - 0.15)
    states = log.states()  # MuJoCo's qpos, one row per row of the table
    expected = np.arange(NQ) + 100.0 * np.arange(len(rows))[:, None]
    np.testing.assert_array_equal(states, expected)


def test_an_empty_log_has_every_column() -> None:
    log = StepLog(FEET, {foot: CONTACT for foot in FEET}, ("a", "b"), capacity=3, nq=NQ)
    frame = log.frame()
    assert len(frame) == 0
    assert log.states().shape == (0, NQ)
    assert {"left_meas_in_K", "right_cop_margin", "tau_b", "push_fx"} <= set(frame.columns)
