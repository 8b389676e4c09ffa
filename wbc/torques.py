"""The active contact set and the joint torques of eq. 23, shared by every backend.

Backends only choose the contact wrenches ``f*``; the torques that realise them always come
from :func:`torque_map`, with the same postural ``tau_0``::

    tau = Lambda^+ (J M^-1 (h - J^T f*) - J_dot v) + N_Lambda tau_0(f*)            (eq. 23)
    tau_0 = h_s - J_s^T f - M_sB M_B^-1 (h_B - J_B^T f) + u_0
    u_0 = -Kp N_Lambda M_bar_s (s - s_d) - Kd N_Lambda M_bar_s (s_dot - s_dot_d)
    Lambda = J M^-1 B,  M_bar_s = M_s - M_sB M_B^-1 M_Bs

Both terms are affine in ``f``, so the map is returned as ``tau = gain @ f + offset``
(``Theta`` and ``theta`` of eq. 31, with ``tau_0``'s dependence on ``f`` included). Joint
quantities are in the config's joint order.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from wbc import _kernels
from wbc.robot.model import FootState, RobotState
from wbc.tasks import PostureGains, References


class ContactSet(NamedTuple):
    """The active contacts of one step, stacked in a fixed order.

    Attributes:
        feet: Active foot names, in stacking order.
        jacobian: ``J``, sole-frame Jacobians stacked, shape (6 nc, nv).
        jdot_v: ``J_dot v`` stacked, shape (6 nc,).
        momentum_map: ``A`` of eq. 16, sole-frame wrenches to momentum rate, shape (6, 6 nc).
        momentum_map_dot: ``A_dot`` of eq. 17, shape (6, 6 nc).
    """

    feet: tuple[str, ...]
    jacobian: np.ndarray
    jdot_v: np.ndarray
    momentum_map: np.ndarray
    momentum_map_dot: np.ndarray

    @property
    def size(self) -> int:
        """Number of wrench variables, ``6 nc``."""
        return 6 * len(self.feet)

    def split(self, wrenches: np.ndarray) -> dict[str, np.ndarray]:
        """Stacked wrenches (6 nc,) to a dict of (6,) arrays per foot (new arrays; compiled:
        the dict comprehension of slices and copies cost ~1.4 us with two feet).

        Raises:
            ValueError: ``wrenches`` does not have ``6 nc`` entries.
        """
        return _kernels.split_wrenches(wrenches, self.feet)


#: Positions in :class:`~wbc.robot.model.FootState` of what :func:`contact_set` stacks.
_STACKED_FIELDS = tuple(
    FootState._fields.index(name)
    for name in ("jacobian", "jdot_v", "wrench_to_momentum", "wrench_to_momentum_dot")
)


_JACOBIAN, _JDOT_V, _MAP, _MAP_DOT = _STACKED_FIELDS


def contact_set(state: RobotState, feet: Sequence[str]) -> ContactSet:
    """Stack the kinematics of the active feet.

    Two or more feet are copied into new arrays; one foot's are its ``FootState`` arrays
    themselves (read-only use, as everywhere in a step).

    Args:
        state: The step's dynamics snapshot (must contain every foot in ``feet``).
        feet: Active feet, at least one.

    Raises:
        ValueError: No active foot, or a foot twice.
        KeyError: A foot of ``feet`` is not in ``state.feet``.
    """
    feet = tuple(feet)
    if len(feet) == 1:
        # nothing to stack: ~1 us less than the compiled copy
        foot = state.feet[feet[0]]
        return tuple.__new__(
            ContactSet, (feet, foot[_JACOBIAN], foot[_JDOT_V], foot[_MAP], foot[_MAP_DOT])
        )
    if not feet:
        raise ValueError("at least one contact must be active")
    if len(set(feet)) != len(feet):
        raise ValueError(f"a foot is listed twice in the active contacts {feet}")
    # np.concatenate four times cost ~5 us (axis 1 most); one compiled copy ~1 us.
    stacked = _kernels.stack_contacts(state.feet, feet, *_STACKED_FIELDS, state.v.size)
    # tuple.__new__: the fields in order, no Python-level __new__ (docs/bench.md)
    return tuple.__new__(ContactSet, (feet, *stacked))


class TorqueMap(NamedTuple):
    """Eq. 23 as an affine map ``tau = gain @ f + offset`` (config joint order).

    Attributes:
        gain: ``d tau / d f``, shape (n, 6 nc), m (for forces) or 1 (for moments).
        offset: Torques at ``f = 0``, N m, shape (n,).
        lambda_matrix: ``Lambda = J M^-1 B``, shape (6 nc, n).
    """

    gain: np.ndarray
    offset: np.ndarray
    lambda_matrix: np.ndarray

    @property
    def lambda_pinv(self) -> np.ndarray:
        """``Lambda^+``, shape (n, 6 nc), the one the map was built with (formed on demand:
        the map itself never needs it)."""
        return right_pseudo_inverse(self.lambda_matrix)

    @property
    def nullspace(self) -> np.ndarray:
        """``N_Lambda = 1 - Lambda^+ Lambda``, shape (n, n) (formed on demand)."""
        nullspace = -(self.lambda_pinv @ self.lambda_matrix)
        nullspace.flat[:: nullspace.shape[0] + 1] += 1.0
        return nullspace

    def torques(self, wrenches: np.ndarray) -> np.ndarray:
        """Joint torques realising the stacked wrenches, N m, shape (n,)."""
        return self.gain @ wrenches + self.offset


def torque_map(
    state: RobotState,
    contacts: ContactSet,
    joint_v_index: np.ndarray,
    posture_gains: PostureGains,
    reference: References,
) -> TorqueMap:
    """Build the eq. 23 torque map for one step.

    Every term comes from one Cholesky factor of ``M`` with the base first and the joints in
    config order, ``M = L L^T``, ``L = [[L_B, 0], [L_sB, L_s]]``, and
    ``W = L^-1 [J^T, h]``:

    * ``J M^-1 [J^T, h] = W_J^T W`` and ``Lambda = J M^-1 B = W_Js^T L_s^-1``
      (``W_Js``: the joint rows of ``W_J``);
    * ``M_bar_s = L_s L_s^T`` (the Schur complement of ``M_B``);
    * ``tau_0 = L_s W_s [-f; 1] + u_0``, because ``M_sB M_B^-1 = L_sB L_B^-1`` and
      ``[J_s^T, h_s] - L_sB W_B = L_s W_s`` (forward substitution);
    * ``Lambda^+ X + N_Lambda Y = Y + Lambda^+ (X - Lambda Y)``, so ``N_Lambda`` is never
      formed, and with ``X = W_J^T W``, ``Y = L_s W_s``: ``X - Lambda Y = W_BJ^T W_B`` (the
      joint rows cancel).

    ``Lambda^+`` is :func:`right_pseudo_inverse`'s. The arithmetic runs in the compiled
    ``wbc._kernels.torque_map``: the matrices are tiny, so numpy's per-call overhead, not
    arithmetic, dominated it.

    Args:
        state: Dynamics snapshot.
        contacts: Active contacts.
        joint_v_index: Velocity index of each controlled joint (config order), int64, shape
            (n,) (``RobotModel.v_index``).
        posture_gains: Gains of ``u_0``.
        reference: Posture reference (``posture``, ``posture_velocity``).

    Returns:
        The affine map and ``Lambda``.

    Raises:
        ValueError: ``M`` is not positive definite (not finite, or not a valid model).
    """
    arguments = (
        state.mass_matrix,
        joint_v_index,
        contacts.jacobian,
        state.bias,
        contacts.jdot_v,
        state.s,
        reference.posture,
        state.s_dot,
        reference.posture_velocity,
        posture_gains.kp,
        posture_gains.kd,
    )
    status, lambda_matrix, gain, offset = _kernels.torque_map(*arguments, None)
    if status == _kernels.NOT_CERTIFIED:
        status, lambda_matrix, gain, offset = _kernels.torque_map(
            *arguments, right_pseudo_inverse(lambda_matrix)
        )
    if status == _kernels.NOT_POSITIVE_DEFINITE:
        raise ValueError("the mass matrix is not positive definite (a non-finite state?)")
    # tuple.__new__: the fields in order, no Python-level __new__ (docs/bench.md)
    return tuple.__new__(TorqueMap, (gain, offset, lambda_matrix))


def right_pseudo_inverse(matrix: np.ndarray, rcond: float = 1e-10) -> np.ndarray:
    """Moore-Penrose pseudo-inverse of a wide matrix, as the eq. 23 map uses it.

    ``A^T (A A^T)^-1`` when ``A`` has full row rank, ``lambda_min(A A^T) > rcond
    lambda_max(A A^T)`` (the usual case: ``Lambda`` is rank deficient only at kinematic
    singularities); the SVD-based ``np.linalg.pinv`` otherwise. Both give the same matrix.
    The compiled map certifies full row rank cheaply with a Cholesky factor ``L`` of the Gram
    matrix (``lambda_min >= 1 / ||L^-1||_F^2``, ``lambda_max <= trace``) and calls this
    function only when that certificate fails; here the eigenvalues of ``A A^T`` decide.
    """
    gram = matrix @ matrix.T
    eigenvalues = np.linalg.eigvalsh(gram)
    if eigenvalues[0] > rcond * eigenvalues[-1]:
        return np.linalg.solve(gram, matrix).T
    return np.linalg.pinv(matrix)


class ContactDynamics(NamedTuple):
    """Solution of the rigid-contact forward dynamics (eq. 4).

    Attributes:
        acceleration: ``nu_dot``, shape (nv,).
        wrenches: Contact wrenches, stacked, shape (6 nc,).
        contact_acceleration: ``J nu_dot + J_dot nu`` (zero up to round-off), shape (6 nc,).
    """

    acceleration: np.ndarray
    wrenches: np.ndarray
    contact_acceleration: np.ndarray


def contact_dynamics(
    state: RobotState, contacts: ContactSet, joint_v_index: np.ndarray, tau: np.ndarray
) -> ContactDynamics:
    """Forward dynamics with every active contact rigid: what ``tau`` really produces.

    Solves ``M nu_dot + h = J^T f + B tau``, ``J nu_dot + J_dot nu = 0`` for ``(nu_dot, f)``.
    """
    nv = state.mass_matrix.shape[0]
    k = contacts.size
    jac = contacts.jacobian
    kkt = np.zeros((nv + k, nv + k))
    kkt[:nv, :nv] = state.mass_matrix
    kkt[:nv, nv:] = -jac.T
    kkt[nv:, :nv] = jac
    generalized = np.zeros(nv)
    generalized[joint_v_index] = tau
    rhs = np.concatenate([generalized - state.bias, -contacts.jdot_v])
    solution = np.linalg.solve(kkt, rhs)
    acceleration, wrenches = solution[:nv], solution[nv:]
    return ContactDynamics(acceleration, wrenches, jac @ acceleration + contacts.jdot_v)
