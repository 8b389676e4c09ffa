"""The contact_switching state machine, driven without a simulation: its phase sequence, the
feet it declares in contact, its waits and time-outs, and references that stay continuous
(position, velocity, acceleration) through every switch.

The driven "robot" follows the references exactly (its CoM and joint positions at a step are
the references of the step before) and its swing-foot force sensor reads what each test
says; the support foot always carries the weight.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from wbc.robot import Robot
from wbc.robot.model import RobotState, standing_configuration
from wbc.scenario import ScenarioError, Section
from wbc.sim.state_machine import ContactSwitching, Phase

DT = 0.01  # the scenarios' 100 Hz control
SHORT = {  # the demo's sequence, faster: every phase takes a few tenths of a second
    "two_feet_time": 0.2,
    "shift_time": 0.5,
    "lift_time": 0.3,
    "one_foot_time": 0.2,
    "movement_time": 0.3,
    "touchdown_time": 0.4,
    "final_shift_time": 0.5,
    "phase_timeout": 1.0,
    "release_time": 0.3,
    "load_time": 0.3,
}
SEQUENCE = (
    "two_feet",
    "shift",
    "release",
    "one_foot",
    "movements",
    "return",
    "lower",
    "touchdown",
    "load",
    "two_feet_final",
)
BINARY = {"release_time": 0.0, "load_time": 0.0}  # the public demo's one-step switches
BOTH_FEET = ("two_feet", "shift", "release", "load", "two_feet_final")
# N: below lift_force (20) and unload_force (100), above touchdown_force (1)
UNLOADED, LOADED = 15.0, 300.0

SwingForce = Callable[[str, float], float]


def _machine(icub: Robot, **settings: object) -> tuple[ContactSwitching, RobotState]:
    section = Section({**SHORT, **settings}, "state_machine", Path("test.yaml"))
    model = icub.model
    initial = model.snapshot(standing_configuration(model), np.zeros(model.nv))
    return ContactSwitching(ContactSwitching.validate(section), model, initial), initial


def _unloads_then_touches_down(touchdown_after: float = 0.3) -> SwingForce:
    """The swing foot unloads when the CoM has shifted, and meets the ground
    ``touchdown_after`` s into the touch-down phase."""
    start: list[float] = []

    def force(phase: str, t: float) -> float:
        if phase in ("two_feet", "two_feet_final", "load"):
            return LOADED
        if phase in ("shift", "release"):
            return UNLOADED
        if phase == "touchdown":
            start.append(t)
            return LOADED if t - start[0] >= touchdown_after else 0.0
        return 0.0  # lifted

    return force


def _drive(
    machine: ContactSwitching, initial: RobotState, duration: float, swing_force: SwingForce
) -> list[tuple[float, Phase, tuple[np.ndarray, ...]]]:
    """Steps of ``(t, phase, the trajectories sampled at t before the update)``."""
    state, steps = initial, []
    for k in range(round(duration / DT)):
        t = k * DT
        before = machine.com(t), machine.posture(t)
        measured = {
            machine.support: np.array([0.0, 0.0, LOADED, 0.0, 0.0, 0.0]),
            machine.swing: np.array([0.0, 0.0, swing_force(machine.phase, t), 0.0, 0.0, 0.0]),
        }
        phase = machine.update(t, state, measured)
        sampled = (
            before[0].position,
            before[0].velocity,
            before[0].acceleration,
            before[1].position,
            before[1].velocity,
        )
        steps.append((t, phase, sampled))
        state = state._replace(com=phase.references.com.copy(), s=phase.references.posture.copy())
    return steps


def _phases(steps: list[tuple[float, Phase, tuple[np.ndarray, ...]]]) -> list[tuple[str, float]]:
    """(phase, start time) of each phase in order."""
    starts: list[tuple[str, float]] = []
    for t, phase, _ in steps:
        if not starts or starts[-1][0] != phase.name:
            starts.append((phase.name, t))
    return starts


@pytest.mark.parametrize("ramps", [True, False], ids=["ramps", "binary"])
def test_the_demo_sequence_and_its_contacts(icub: Robot, ramps: bool) -> None:
    machine, initial = _machine(icub, **({} if ramps else BINARY))
    steps = _drive(machine, initial, 7.0, _unloads_then_touches_down())
    sequence = [p for p in SEQUENCE if ramps or p not in ("release", "load")]
    assert [name for name, _ in _phases(steps)] == sequence
    both, support = ("left", "right"), ("left",)
    for _, phase, _ in steps:
        expected = both if phase.name in BOTH_FEET else support
        assert phase.active == expected, phase.name
    assert machine.timeouts == []
    starts = dict(_phases(steps))
    assert starts["shift"] == pytest.approx(SHORT["two_feet_time"])
    # the shift waits for its min-jerk transition, then for the CoM and the unloaded foot
    after_shift = "release" if ramps else "one_foot"
    assert starts[after_shift] == pytest.approx(starts["shift"] + SHORT["shift_time"], abs=DT)
    if ramps:  # the release waits for its ramp, then for the foot below lift_force
        assert starts["one_foot"] - starts["release"] == pytest.approx(0.3, abs=1.5 * DT)
    movements = len(ContactSwitching.DEFAULT_MOVEMENTS) * SHORT["movement_time"]
    assert starts["return"] - starts["movements"] == pytest.approx(movements, abs=5 * DT)
    # the sensor reads the ground 0.3 s into the touch-down (seen from its second step on)
    after_touchdown = "load" if ramps else "two_feet_final"
    assert starts[after_touchdown] - starts["touchdown"] == pytest.approx(0.3, abs=2.5 * DT)


@pytest.mark.parametrize("ramps", [True, False], ids=["ramps", "binary"])
def test_the_report_s_contact_events_are_the_lift_off_and_the_touch_down(
    icub: Robot, ramps: bool
) -> None:
    """:func:`wbc.metrics.contact_events` on the machine's log: the swing foot lifts off at the
    start of ``one_foot`` (after the release ramp) and touches down at the start of ``load``
    (before the load ramp), or of ``two_feet_final`` without ramps; nothing else is an event."""
    import pandas as pd

    from wbc.metrics import contact_events

    machine, initial = _machine(icub, **({} if ramps else BINARY))
    steps = _drive(machine, initial, 7.0, _unloads_then_touches_down())
    log = pd.DataFrame(
        {
            "time": [t for t, _, _ in steps],
            "phase": [p.name for _, p, _ in steps],
            "active": ["+".join(p.active) for _, p, _ in steps],
        }
    )
    starts = dict(_phases(steps))
    landed = "load" if ramps else "two_feet_final"
    assert contact_events(log) == [
        (pytest.approx(starts["one_foot"]), "right", "lift-off"),
        (pytest.approx(starts[landed]), "right", "touch-down"),
    ]


def test_the_swing_foot_is_released_and_loaded_by_smooth_bounds(icub: Robot) -> None:
    """During ``release`` the swing foot's normal force is bounded by a ramp from its
    measured force down to ``release_force``, during ``load`` by one from ``release_force``
    up to the weight; the bound's rate is its derivative; no other phase bounds a foot."""
    machine, initial = _machine(icub)
    steps = _drive(machine, initial, 7.0, _unloads_then_touches_down())
    weight = icub.model.mass * 9.81
    for name, start, end in (("release", UNLOADED, 11.0), ("load", 11.0, weight)):
        bounds = [(t, p.force_limits["right"]) for t, p, _ in steps if p.name == name]
        values = np.array([b.value for _, b in bounds])
        rates = np.array([b.rate for _, b in bounds])
        assert values[0] == pytest.approx(start) and values[-1] == pytest.approx(end, rel=0.05)
        assert np.all(np.diff(values) * np.sign(end - start) >= -1e-9)  # monotonic
        peak = np.abs(rates).max()
        np.testing.assert_allclose(
            np.diff(values) / DT, 0.5 * (rates[1:] + rates[:-1]), rtol=0.0, atol=0.01 * peak
        )
    assert all(not p.force_limits for _, p, _ in steps if p.name not in ("release", "load"))


def test_a_foot_that_stays_loaded_after_its_release_is_lifted_at_the_timeout(icub) -> None:
    machine, initial = _machine(icub)
    force = _unloads_then_touches_down()
    steps = _drive(machine, initial, 3.0, lambda p, t: 60.0 if p == "release" else force(p, t))
    starts = dict(_phases(steps))
    assert machine.timeouts == [f"release@{starts['one_foot']:.2f}s"]
    waited = starts["one_foot"] - starts["release"]
    assert waited == pytest.approx(SHORT["phase_timeout"], abs=1.5 * DT)


def _meets_the_ground_while_lowered() -> SwingForce:
    """The swing foot reads the ground in the first step of the lowering: its posture
    transition is cut short by the touch-down and the final shift, no lean."""
    base = _unloads_then_touches_down()
    return lambda phase, t: LOADED if phase == "lower" else base(phase, t)


@pytest.mark.parametrize(
    "swing_force", [_unloads_then_touches_down, _meets_the_ground_while_lowered]
)
def test_references_are_continuous_through_every_switch(
    icub: Robot, swing_force: Callable[[], SwingForce]
) -> None:
    """Each new transition starts from the state of the one it replaces (MinimumJerk.continuing):
    at every step the references equal the trajectories before the update, sampled at the
    same instant. A CoM velocity step would be a momentum-error step for every backend."""
    machine, initial = _machine(icub)
    steps = _drive(machine, initial, 7.0, swing_force())
    sequence = [name for name, _ in _phases(steps)]
    lean = swing_force is _unloads_then_touches_down
    assert sequence == [p for p in SEQUENCE if lean or p != "touchdown"]
    switches = 0
    for k, (t, phase, sampled) in enumerate(steps):
        r = phase.references
        now = (r.com, r.com_velocity, r.com_acceleration, r.posture, r.posture_velocity)
        for name, before, after in zip(
            ("com", "v", "a", "posture", "posture v"), sampled, now, strict=True
        ):
            np.testing.assert_allclose(after, before, atol=1e-12, err_msg=f"{name} at {t:.2f}s")
        switches += k > 0 and phase.name != steps[k - 1][1].name
    assert switches == len(sequence) - 1


def test_a_foot_that_does_not_unload_ends_the_shift_at_the_timeout(icub: Robot) -> None:
    machine, initial = _machine(icub, **BINARY)
    steps = _drive(machine, initial, 2.5, lambda phase, t: LOADED)
    starts = dict(_phases(steps))
    assert machine.timeouts == [f"shift@{starts['one_foot']:.2f}s"]
    waited = starts["one_foot"] - starts["shift"]
    assert waited == pytest.approx(SHORT["phase_timeout"], abs=1.5 * DT)


def test_touchdown_waits_for_the_sensor_however_long(icub: Robot) -> None:
    """The swing foot is never declared in contact before its sensor reads the ground; a wait
    longer than phase_timeout is reported as stalled, since the touchdown began."""
    machine, initial = _machine(icub)
    steps = _drive(machine, initial, 12.0, _unloads_then_touches_down(touchdown_after=1e9))
    assert steps[-1][1].name == "touchdown"
    assert steps[-1][1].active == ("left",)
    assert machine.timeouts == []
    start = dict(_phases(steps))["touchdown"]
    assert machine.stalled(start + 0.9 * SHORT["phase_timeout"]) is None
    since, reason = machine.stalled(steps[-1][0]) or (None, "")
    assert since == pytest.approx(start)
    assert "no touch-down" in reason and "touchdown_force (1 N)" in reason


def test_a_lowered_foot_that_meets_the_ground_is_loaded_at_once(icub: Robot) -> None:
    """A touch while lowering is the touch-down: the next step loads the foot, with no lean of
    the CoM toward it, and the lowering is cut short."""
    machine, initial = _machine(icub)
    steps = _drive(machine, initial, 7.0, _meets_the_ground_while_lowered())
    starts = dict(_phases(steps))
    assert "touchdown" not in starts
    assert starts["load"] - starts["lower"] == pytest.approx(DT)  # the next step
    assert not machine.posture.done(starts["load"] - DT)  # lowering was cut short
    assert machine.stalled(steps[-1][0]) is None


@pytest.mark.parametrize(("support", "swing"), [("left", "right"), ("right", "left")])
def test_the_lift_keeps_the_swing_sole_level(icub: Robot, support: str, swing: str) -> None:
    """The lifted pose (and the pressed one of the touch-down, its mirror) moves the swing sole
    up and back without tilting it, so that the foot neither scrapes its toe nor lands on its
    heel: the sole's pitch relative to the base changes by well under a degree."""
    machine, initial = _machine(icub, support_foot=support, swing_foot=swing, lift=0.3)
    model = icub.model

    def sole(posture: np.ndarray) -> np.ndarray:
        q = model.configuration(initial.q[:3], initial.q[3:7], posture)
        return model.foot_poses(q)[swing]

    home, lifted = sole(machine.home_posture), sole(machine.home_posture + machine.lift_offsets)
    tilt = np.degrees(np.arccos(np.clip(home.rotation[:, 2] @ lifted.rotation[:, 2], -1, 1)))
    assert tilt < 1.0
    assert lifted.translation[2] - home.translation[2] > 0.03  # it is a lift


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"swing_foot": "left"}, "swing_foot: must differ from support_foot"),
        ({"support_foot": "middle"}, "'middle' is not a foot"),
        ({"movements": [{"torso_yaw": 0.1, "tail": 0.2}]}, "'tail' is not a controlled joint"),
    ],
)
def test_wrong_settings_are_refused_when_the_machine_is_built(
    icub: Robot, settings: dict[str, object], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        _machine(icub, **settings)


def test_a_timeout_that_is_not_positive_is_a_scenario_error() -> None:
    section = Section({"phase_timeout": 0.0}, "state_machine", Path("test.yaml"))
    with pytest.raises(ScenarioError, match=r"state_machine.phase_timeout': must be > 0"):
        ContactSwitching.validate(section)
