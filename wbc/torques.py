"""The joint torques of eq. 23, shared by every backend.

Backends only choose the contact forces ``f*``; the torques that realise them always come
from one :class:`TorqueMap`, with the same postural ``tau_0``::

    tau = Lambda^+ (J M^-1 (h - J^T f*) - J_dot v) + N_Lambda tau_0(f*)            (eq. 23)
    tau_0 = h_s - J_s^T f - M_sB M_B^-1 (h_B - J_B^T f) + u_0
    Lambda = J M^-1 B,  N_Lambda = 1 - Lambda^+ Lambda,  M_bar_s = M_s - M_sB M_B^-1 M_Bs

``J`` is the active contacts' constrained motion (:class:`wbc.contacts.ContactSet`), ``u_0``
the tasks' null-space torque (the postural task's
``-Kp N_Lambda M_bar_s (s - s_d) - Kd N_Lambda M_bar_s (s_dot - s_dot_d)``). Both terms are
affine in ``f``, so the map is ``tau = gain @ f + offset`` (``Theta`` and ``theta`` of
eq. 31, with ``tau_0``'s dependence on ``f`` included). Joint quantities are in the config's
joint order.

:class:`Eq23` holds the factorisations of one step, computed once and shared by the tasks
(:meth:`Eq23.nullspace_inertia`) and the map (:meth:`Eq23.torque_map`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy.linalg import lapack

if TYPE_CHECKING:
    from wbc.contacts import ContactSet
    from wbc.robot.model import RobotState

__all__ = ["ContactDynamics", "Eq23", "TorqueMap", "contact_dynamics", "right_pseudo_inverse"]


class TorqueMap(NamedTuple):
    """Eq. 23 as an affine map ``tau = gain @ f + offset`` (config joint order).

    Attributes:
        gain: ``d tau / d f``, shape (n, n_f), m (for forces) or 1 (for moments).
        offset: Torques at ``f = 0``, N m, shape (n,).
        lambda_matrix: ``Lambda = J M^-1 B``, shape (n_f, n).
        lambda_pinv: ``Lambda^+``, shape (n, n_f) (:func:`right_pseudo_inverse`).
    """

    gain: np.ndarray
    offset: np.ndarray
    lambda_matrix: np.ndarray
    lambda_pinv: np.ndarray

    @property
    def nullspace(self) -> np.ndarray:
        """``N_Lambda = 1 - Lambda^+ Lambda``, shape (n, n) (formed on demand)."""
        return np.eye(self.lambda_matrix.shape[1]) - self.lambda_pinv @ self.lambda_matrix

    def torques(self, wrenches: np.ndarray) -> np.ndarray:
        """Joint torques realising the stacked force variables, N m, shape (n,)."""
        return self.gain @ wrenches + self.offset


class Eq23:
    """The factorisations of eq. 23 at one step.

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

    Args:
        state: Dynamics snapshot.
        contacts: Active contacts.
        joint_v_index: Velocity index of each controlled joint (config order), shape (n,)
            (``RobotModel.v_index``).

    Raises:
        ValueError: ``M`` is not positive definite (not finite, or not a valid model).
    """

    def __init__(self, state: RobotState, contacts: ContactSet, joint_v_index: np.ndarray) -> None:
        order = np.concatenate((np.arange(6), joint_v_index))
        mass_matrix = state.mass_matrix.take(order, axis=0).take(order, axis=1)
        factor, info = lapack.dpotrf(mass_matrix, lower=1, clean=1)
        if info != 0 or not np.isfinite(factor.diagonal()).all():
            raise ValueError("the mass matrix is not positive definite (a non-finite state?)")
        k = contacts.size
        # [J^T, h] reordered, and W = L^-1 [J^T, h]
        columns = np.empty((order.size, k + 1))
        columns[:, :k] = contacts.jacobian.T[order]
        columns[:, k] = state.bias[order]
        w, _ = lapack.dtrtrs(factor, columns, lower=1)
        base_w, joint_factor = w[:6], factor[6:, 6:]
        #: ``L_s W_s = [J_s^T, h_s] - L_sB W_B``: tau_0 without u_0 is ``posture_terms [-f; 1]``
        self.posture_terms = columns[6:] - factor[6:, :6] @ base_w
        lambda_t, _ = lapack.dtrtrs(joint_factor, w[6:, :k], lower=1, trans=1)
        self.lambda_matrix = np.ascontiguousarray(lambda_t.T)
        self.lambda_pinv = right_pseudo_inverse(self.lambda_matrix)
        #: ``W_BJ^T W_B``: ``J M^-1 [J^T, h] - Lambda tau_0`` without ``u_0``
        self.task_terms = base_w[:, :k].T @ base_w
        self.joint_factor = joint_factor
        self.jdot_v = contacts.jdot_v

    def nullspace_inertia(self, x: np.ndarray) -> np.ndarray:
        """``N_Lambda M_bar_s x`` for joint vectors ``x``, shape (n,) or (n, m)."""
        z = self.joint_factor @ (self.joint_factor.T @ x)
        return z - self.lambda_pinv @ (self.lambda_matrix @ z)

    def torque_map(self, nullspace_torque: np.ndarray) -> TorqueMap:
        """The map of eq. 23 with the tasks' ``u_0`` (N m, shape (n,))."""
        k = self.lambda_matrix.shape[0]
        tau_0 = self.posture_terms.copy()
        tau_0[:, k] += nullspace_torque
        remainder = self.task_terms.copy()
        remainder[:, k] -= self.jdot_v + self.lambda_matrix @ nullspace_torque
        combined = tau_0 + self.lambda_pinv @ remainder  # [-gain, offset]
        return TorqueMap(
            gain=-combined[:, :k],
            offset=combined[:, k],
            lambda_matrix=self.lambda_matrix,
            lambda_pinv=self.lambda_pinv,
        )


def right_pseudo_inverse(matrix: np.ndarray, rcond: float = 1e-10) -> np.ndarray:
    """Moore-Penrose pseudo-inverse of a wide matrix, as the eq. 23 map uses it.

    ``A^T (A A^T)^-1`` when ``A`` has full row rank with ``lambda_min(A A^T) > rcond
    lambda_max(A A^T)`` (the usual case: ``Lambda`` is rank deficient only at kinematic
    singularities), from the Cholesky factor ``L`` of ``A A^T``; that bound is certified by
    ``lambda_min >= 1 / ||L^-1||_F^2`` and ``lambda_max <= trace``. The SVD-based
    ``np.linalg.pinv`` otherwise. Both give the same matrix where both apply.
    """
    gram = matrix @ matrix.T
    factor, info = lapack.dpotrf(gram, lower=1, clean=1)
    if info == 0:
        inverse, info = lapack.dtrtri(factor, lower=1)
        if info == 0 and np.sum(inverse * inverse) * rcond * np.trace(gram) < 1.0:
            return (inverse @ matrix).T @ inverse
    return np.linalg.pinv(matrix)


class ContactDynamics(NamedTuple):
    """Solution of the rigid-contact forward dynamics (eq. 4).

    Attributes:
        acceleration: ``nu_dot``, shape (nv,).
        wrenches: Contact force variables, stacked, shape (n_f,).
        contact_acceleration: ``J nu_dot + J_dot nu`` (zero up to round-off), shape (n_f,).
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
