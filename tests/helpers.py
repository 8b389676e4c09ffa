"""Small builders shared by the tests."""

from __future__ import annotations

import numpy as np

from wbc.contacts import ContactSet
from wbc.robot.model import RobotState
from wbc.tasks import MomentumReference, PostureGains, PostureTask, References, TaskContext
from wbc.torques import Eq23, TorqueMap


def posture_torque_map(
    state: RobotState,
    contacts: ContactSet,
    v_index: np.ndarray,
    gains: PostureGains,
    reference: References,
) -> TorqueMap:
    """The eq. 23 map a controller whose only null-space task is a postural one builds."""
    eq23 = Eq23(state, contacts, v_index)
    context = TaskContext(state, reference, MomentumReference.zero(), eq23, 0.01)
    command = PostureTask(gains).command(context)
    return eq23.torque_map(command.nullspace_torque)


def momentum_reference(references: References, mass: float) -> MomentumReference:
    """``(H_d, H_dot_d, H_ddot_d)`` of a CoM and angular-momentum reference, written out."""
    return MomentumReference(
        np.concatenate([mass * references.com_velocity, references.angular_momentum]),
        np.concatenate([mass * references.com_acceleration, references.angular_momentum_rate]),
        np.concatenate([mass * references.com_jerk, np.zeros(3)]),
    )


def skew(x: np.ndarray) -> np.ndarray:
    """``S(x)`` with ``S(x) y = x cross y``, shape (3, 3)."""
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def wrench_to_momentum_maps(
    rotation: np.ndarray, lever: np.ndarray, omega: np.ndarray, lever_rate: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``A_k`` of eq. 16 and its time derivative, written out: a wrench ``(f, M)`` of the
    contact frame becomes ``(R f, S(p - c) R f + R M)`` at the CoM in world axes.

    Args:
        rotation: Contact frame orientation ``R``, shape (3, 3).
        lever: ``p_contact - p_com``, world, m, shape (3,).
        omega: Angular velocity of the contact frame, world, rad/s, shape (3,).
        lever_rate: ``p_contact_dot - p_com_dot``, world, m/s, shape (3,).
    """
    rotation_rate = skew(omega) @ rotation
    a_k = np.zeros((6, 6))
    a_k[:3, :3] = rotation
    a_k[3:, :3] = skew(lever) @ rotation
    a_k[3:, 3:] = rotation
    a_k_dot = np.zeros((6, 6))
    a_k_dot[:3, :3] = rotation_rate
    a_k_dot[3:, :3] = skew(lever_rate) @ rotation + skew(lever) @ rotation_rate
    a_k_dot[3:, 3:] = rotation_rate
    return a_k, a_k_dot
