"""The robot states every benchmarked controller (and the peer) is timed on.

A :class:`BenchCase` is one robot model in one support (``two_feet`` or ``one_foot``): a base
configuration, a fixed-seed set of small random joint velocities about it, references that
hold the CoM and the posture, and measured wrenches equal to a feasible static distribution of
the weight: the first step's measurement (the bench then feeds each step's ``f*`` back as the
next one's, see :mod:`benchmarks.steps`).

* ``two_feet``: :func:`wbc.robot.model.standing_configuration`; measured wrenches
  ``A^+ m g e3`` (the minimum-norm split, inside K for the standing posture).
* ``one_foot``: the standing posture swayed sideways with the hip and ankle roll joints (the
  soles stay level) until the CoM is above the support sole; the support sole rests on the
  ground and the other foot is a few millimetres above it; measured wrench ``A_k^-1 m g e3``
  (the whole weight on the support foot, CoP under the CoM).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.contacts import RectangularContact, contact_set
from wbc.robot.model import GRAVITY, RobotModel, standing_configuration
from wbc.tasks import References

__all__ = [
    "SUPPORTS",
    "BenchCase",
    "make_case",
    "one_foot_configuration",
    "static_wrenches",
]

#: Active feet of each support, as wbc names them (the support foot of one_foot is the left
#: one, as in the contact-switching experiment).
SUPPORTS: dict[str, tuple[str, ...]] = {"two_feet": ("left", "right"), "one_foot": ("left",)}

#: Roll joints that sway the iCub sideways with level soles, with the sign of each joint for
#: a positive sway parameter (the two legs' roll axes are mirrored in the URDF).
_SWAY_JOINTS: dict[str, float] = {
    "l_hip_roll": 1.0,
    "r_hip_roll": -1.0,
    "l_ankle_roll": -1.0,
    "r_ankle_roll": 1.0,
}


@dataclass(frozen=True)
class BenchCase:
    """One model in one support, with the states to time the controllers on.

    Attributes:
        support: ``"two_feet"`` or ``"one_foot"``.
        active: Feet in contact.
        q0: Base configuration (pinocchio convention), shape (nq,).
        qs: Configurations of the timed states, shape (n_states, nq) (all equal to ``q0``).
        vs: Velocities of the timed states, shape (n_states, nv): zero base twist, small
            random joint velocities.
        reference: References holding the CoM and the posture of ``q0``.
        measured: Measured wrench of every foot (zero for a foot not in contact).
    """

    support: str
    active: tuple[str, ...]
    q0: np.ndarray
    qs: np.ndarray
    vs: np.ndarray
    reference: References
    measured: Mapping[str, np.ndarray]

    @property
    def n_states(self) -> int:
        """Number of distinct states, cycled through during a measurement."""
        return len(self.qs)


def _sway(robot: RobotModel, amount: float, support: str) -> np.ndarray:
    """Home configuration swayed by ``amount`` rad, ``support`` sole at the world origin."""
    q = robot.home_configuration()
    names = list(robot.joint_names)
    for joint, sign in _SWAY_JOINTS.items():
        q[robot.q_index[names.index(joint)]] += sign * amount
    sole = robot.foot_poses(q)[support]
    base_rotation = sole.rotation.T
    quat = pin.Quaternion(base_rotation)
    quat.normalize()
    q[3:7] = quat.coeffs()
    q[:3] = -(base_rotation @ sole.translation)
    return q


def one_foot_configuration(robot: RobotModel, support: str = "left") -> np.ndarray:
    """Configuration standing on ``support`` only, with the CoM above its sole origin (y).

    The home posture is swayed sideways with the hip and ankle roll joints (a parallelogram:
    both soles stay level) and the sway is found by bisection so that the CoM projects on the
    support sole's x axis. The support sole is aligned with the world frame at the origin.

    Args:
        robot: The model (an iCub: it must have the hip and ankle roll joints).
        support: The support foot.

    Raises:
        ValueError: The model lacks a roll joint, or no sway within 0.6 rad centres the CoM.
    """
    missing = sorted(set(_SWAY_JOINTS) - set(robot.joint_names))
    if missing:
        raise ValueError(f"one_foot_configuration needs the joints {missing}")
    zero_v = np.zeros(robot.nv)

    def com_offset(amount: float) -> float:
        state = robot.snapshot(_sway(robot, amount, support), zero_v, feet=[support])
        return float(state.com[1] - state.feet[support].position[1])

    low, high = -0.6, 0.6
    f_low, f_high = com_offset(low), com_offset(high)
    if f_low * f_high > 0.0:
        raise ValueError("no sway within +-0.6 rad puts the CoM above the support sole")
    for _ in range(60):
        mid = 0.5 * (low + high)
        f_mid = com_offset(mid)
        if (f_mid > 0.0) == (f_low > 0.0):
            low, f_low = mid, f_mid
        else:
            high = mid
    return _sway(robot, 0.5 * (low + high), support)


def static_wrenches(
    robot: RobotModel, q: np.ndarray, active: Sequence[str]
) -> dict[str, np.ndarray]:
    """Minimum-norm wrenches of the active feet balancing the weight, ``A^+ m g e3``.

    Feet not in ``active`` get a zero wrench.
    """
    state = robot.snapshot(q, np.zeros(robot.nv))
    soles = {foot: RectangularContact() for foot in active}  # only the frames count
    contacts = contact_set(state, soles, active)
    weight = np.array([0.0, 0.0, robot.mass * GRAVITY, 0.0, 0.0, 0.0])
    split = contacts.split(np.linalg.pinv(contacts.momentum_map) @ weight)
    return {foot: split.get(foot, np.zeros(6)) for foot in robot.foot_names}


def make_case(
    robot: RobotModel,
    support: str,
    cones: Mapping[str, RectangularContact] | None = None,
    n_states: int = 64,
    velocity_std: float = 0.05,
    seed: int = 0,
) -> BenchCase:
    """Build the states of one support.

    Args:
        robot: The model.
        support: A key of :data:`SUPPORTS`.
        cones: When given, the measured wrenches are checked to lie in K.
        n_states: Number of distinct velocity samples.
        velocity_std: Standard deviation of the joint velocities, rad/s.
        seed: Seed of the velocity samples.

    Raises:
        ValueError: Unknown support, or the static wrenches are outside K.
    """
    if support not in SUPPORTS:
        raise ValueError(f"support must be one of {', '.join(SUPPORTS)}, got {support!r}")
    active = SUPPORTS[support]
    q0 = (
        standing_configuration(robot)
        if support == "two_feet"
        else one_foot_configuration(robot, active[0])
    )
    measured = static_wrenches(robot, q0, active)
    if cones is not None:
        for foot in active:
            if not cones[foot].contains(measured[foot], tol=1e-6):
                raise ValueError(f"the static wrench of foot {foot!r} is outside K ({support})")
    rng = np.random.default_rng(seed)
    vs = np.zeros((n_states, robot.nv))
    vs[:, robot.v_index] = velocity_std * rng.standard_normal((n_states, robot.n))
    qs = np.tile(q0, (n_states, 1))
    state0 = robot.snapshot(q0, np.zeros(robot.nv))
    reference = References.hold(state0.com, state0.s)
    return BenchCase(support, active, q0, qs, vs, reference, measured)
