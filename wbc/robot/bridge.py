"""State bridge between MuJoCo and pinocchio.

Conventions (the only place in wbc where both meet):

* MuJoCo free joint: ``qpos = (p, quat_wxyz)``; ``qvel = (p_dot in world axes, omega in
  body axes)``.
* Pinocchio free flyer: ``q = (p, quat_xyzw)``; ``v = (R^T p_dot, omega)``: linear *and*
  angular velocity in the base (body) frame.
* Joints are matched by name; MuJoCo and pinocchio may order them differently.

Hence ``qvel = T(q) v`` with ``T = blkdiag(R, 1_3, 1_n)``: the map depends on the base
orientation, and ``T_dot v = (R (omega x v_lin), 0, 0)``. Mass matrices relate as
``M_pin = T^T M_mj T`` and bias forces as ``h_pin = T^T (h_mj + M_mj T_dot v)``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from wbc.robot.model import RobotModel
from wbc.robot.mujoco_scene import MujocoScene


class StateBridge:
    """Converts states between a :class:`MujocoScene` and a :class:`RobotModel`.

    Args:
        scene: The MuJoCo scene.
        robot: The pinocchio model built from the same description.
    """

    def __init__(self, scene: MujocoScene, robot: RobotModel) -> None:
        model = scene.model
        base_joint = model.body(scene.base_body).jntadr[0]
        if model.jnt_type[base_joint] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"body {scene.base_body!r} does not carry the free joint")
        self.base_qpos = int(model.jnt_qposadr[base_joint])
        self.base_dof = int(model.jnt_dofadr[base_joint])
        names = robot.joint_names
        self.mj_qpos_index = np.array([model.jnt_qposadr[model.joint(j).id] for j in names])
        self.mj_dof_index = np.array([model.jnt_dofadr[model.joint(j).id] for j in names])
        self.pin_q_index = robot.q_index
        self.pin_v_index = robot.v_index
        self.actuator_index = np.array([model.actuator(j).id for j in names])
        self.nq, self.nv = robot.nq, robot.nv
        self.mj_nq, self.mj_nv = model.nq, model.nv

    def to_pinocchio(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo ``(qpos, qvel)`` to pinocchio ``(q, v)``."""
        b, d = self.base_qpos, self.base_dof
        q = np.empty(self.nq)
        v = np.empty(self.nv)
        q[:3] = qpos[b : b + 3]
        w, x, y, z = qpos[b + 3 : b + 7]
        q[3:7] = (x, y, z, w)
        q[self.pin_q_index] = qpos[self.mj_qpos_index]
        rotation = quat_wxyz_to_matrix(qpos[b + 3 : b + 7])
        v[:3] = rotation.T @ qvel[d : d + 3]
        v[3:6] = qvel[d + 3 : d + 6]
        v[self.pin_v_index] = qvel[self.mj_dof_index]
        return q, v

    def to_mujoco(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio ``(q, v)`` to MuJoCo ``(qpos, qvel)``."""
        b, d = self.base_qpos, self.base_dof
        qpos = np.zeros(self.mj_nq)
        qvel = np.zeros(self.mj_nv)
        qpos[b : b + 3] = q[:3]
        x, y, z, w = q[3:7]
        qpos[b + 3 : b + 7] = (w, x, y, z)
        qpos[self.mj_qpos_index] = q[self.pin_q_index]
        rotation = quat_wxyz_to_matrix(qpos[b + 3 : b + 7])
        qvel[d : d + 3] = rotation @ v[:3]
        qvel[d + 3 : d + 6] = v[3:6]
        qvel[self.mj_dof_index] = v[self.pin_v_index]
        return qpos, qvel

    def velocity_map(self, q: np.ndarray) -> np.ndarray:
        """``T(q)`` with ``qvel = T v``, in MuJoCo dof order x pinocchio v order, (mj_nv, nv)."""
        d = self.base_dof
        t = np.zeros((self.mj_nv, self.nv))
        x, y, z, w = q[3:7]
        t[d : d + 3, :3] = quat_wxyz_to_matrix(np.array([w, x, y, z]))
        t[d + 3 : d + 6, 3:6] = np.eye(3)
        t[self.mj_dof_index, self.pin_v_index] = 1.0
        return t

    def velocity_map_rate_times_v(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``T_dot(q, v) v`` in MuJoCo dof order, shape (mj_nv,)."""
        d = self.base_dof
        out = np.zeros(self.mj_nv)
        x, y, z, w = q[3:7]
        rotation = quat_wxyz_to_matrix(np.array([w, x, y, z]))
        out[d : d + 3] = rotation @ np.cross(v[3:6], v[:3])
        return out

    def write_torques(self, data: mujoco.MjData, tau: np.ndarray) -> None:
        """Send joint torques (config order, N m) to the motors."""
        data.ctrl[self.actuator_index] = tau


def quat_wxyz_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion ``(w, x, y, z)`` (normalised first), shape (3, 3)."""
    w, x, y, z = np.asarray(quat, dtype=float).tolist()
    s = 2.0 / (w * w + x * x + y * y + z * z)
    return np.array(
        [
            [1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
            [s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)],
            [s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)],
        ]
    )
