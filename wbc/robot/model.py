"""The controller's dynamics model (pinocchio) and the per-step dynamics snapshot.

Pinocchio conventions hold here: ``q = (p_base, quat_xyzw, s)`` with shape ``(7 + n,)``;
``v = (v_base, omega_base, s_dot)`` with the base twist expressed in the base frame,
shape ``(6 + n,)``. The joint order of ``s`` is the config's ``controlled_joints`` order (not
pinocchio's tree order): :class:`RobotModel` keeps the index maps.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from wbc.robot.description import RobotDescription

GRAVITY = 9.81
"""Gravity acceleration magnitude used by both models, m/s^2."""


class FootState(NamedTuple):
    """Kinematics of one sole frame at one instant (pinocchio conventions).

    Attributes:
        rotation: World orientation of the sole frame, shape (3, 3).
        position: World position of the sole-frame origin, m, shape (3,).
        jacobian: Sole-frame (LOCAL) Jacobian, twist ``(v, omega)`` in the sole frame, (6, nv).
        jdot_v: ``J_dot v``: sole spatial acceleration at zero joint acceleration, LOCAL, (6,).
        twist: Sole twist ``(v, omega)`` in the sole frame, (6,).
        wrench_to_momentum: ``A_k`` of eq. 16 for a wrench expressed in the sole frame: maps
            ``(f, M about the sole origin)`` to ``(force, moment about the CoM)`` in world axes,
            shape (6, 6).
        wrench_to_momentum_dot: Time derivative of ``wrench_to_momentum``, shape (6, 6).
    """

    rotation: np.ndarray
    position: np.ndarray
    jacobian: np.ndarray
    jdot_v: np.ndarray
    twist: np.ndarray
    wrench_to_momentum: np.ndarray
    wrench_to_momentum_dot: np.ndarray


class RobotState(NamedTuple):
    """Everything a controller needs at one control step, computed once and shared.

    Attributes:
        q: Configuration, shape (nq,).
        v: Generalised velocity, shape (nv,).
        s: Controlled-joint positions in config order, rad, shape (n,).
        s_dot: Controlled-joint velocities in config order, rad/s, shape (n,).
        mass_matrix: ``M(q)``, shape (nv, nv), symmetric.
        bias: ``h = C(q, v) v + G(q)``, shape (nv,).
        mass: Total mass, kg.
        com: Centre of mass, world, m, shape (3,).
        com_velocity: CoM velocity, world, m/s, shape (3,).
        momentum: Centroidal momentum ``(linear, angular about the CoM)``, world axes, (6,).
        feet: Kinematics per foot name.
    """

    q: np.ndarray
    v: np.ndarray
    s: np.ndarray
    s_dot: np.ndarray
    mass_matrix: np.ndarray
    bias: np.ndarray
    mass: float
    com: np.ndarray
    com_velocity: np.ndarray
    momentum: np.ndarray
    feet: Mapping[str, FootState]


class RobotModel:
    """Pinocchio model of the reduced robot plus the index maps wbc needs.

    Args:
        description: The reduced robot description.

    Attributes:
        model: The pinocchio model (free-flyer root).
        nq, nv, n: Configuration size, velocity size, number of controlled joints.
        joint_names: Controlled joints in config order.
        foot_names: Feet in config order.
        mass: Total mass, kg.
    """

    def __init__(self, description: RobotDescription) -> None:
        self.description = description
        self.model = pin.buildModelFromXML(description.urdf, pin.JointModelFreeFlyer())
        self.model.gravity = pin.Motion(np.array([0.0, 0.0, -GRAVITY, 0.0, 0.0, 0.0]))
        self.data = self.model.createData()
        self.nq, self.nv = self.model.nq, self.model.nv
        self.joint_names = description.controlled_joints
        self.n = len(self.joint_names)
        self.q_index = np.array(
            [self.model.idx_qs[self.model.getJointId(j)] for j in self.joint_names]
        )
        self.v_index = np.array(
            [self.model.idx_vs[self.model.getJointId(j)] for j in self.joint_names]
        )
        self.feet_config = description.config.feet
        self.foot_names = tuple(self.feet_config)
        self.foot_frame_ids = {
            name: self.model.getFrameId(foot.frame) for name, foot in self.feet_config.items()
        }
        self.mass = float(pin.computeTotalMass(self.model))
        self._zero_v = np.zeros(self.nv)

    def configuration(
        self, base_position: np.ndarray, base_quat_xyzw: np.ndarray, s: np.ndarray
    ) -> np.ndarray:
        """Assemble ``q`` from the base pose and the joint positions in config order."""
        q = np.zeros(self.nq)
        q[:3] = base_position
        q[3:7] = base_quat_xyzw
        q[self.q_index] = s
        return q

    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        """Controlled-joint positions of ``q`` in config order, shape (n,)."""
        return q[self.q_index]

    def joint_velocities(self, v: np.ndarray) -> np.ndarray:
        """Controlled-joint velocities of ``v`` in config order, shape (n,)."""
        return v[self.v_index]

    def home_configuration(self) -> np.ndarray:
        """``q`` with the base at the origin, identity orientation and the home posture."""
        home = np.array([self.description.config.home_posture[j] for j in self.joint_names])
        return self.configuration(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), home)

    def centroidal_inertia(self, q: np.ndarray) -> np.ndarray:
        """Rotational part of the locked (composite) inertia about the CoM, world axes, (3, 3)."""
        pin.ccrba(self.model, self.data, q, self._zero_v)
        return self.data.Ig.inertia.copy()

    def foot_poses(self, q: np.ndarray) -> dict[str, pin.SE3]:
        """World pose of every sole frame (a copy, safe to keep)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return {name: pin.SE3(self.data.oMf[fid]) for name, fid in self.foot_frame_ids.items()}

    def snapshot(
        self, q: np.ndarray, v: np.ndarray, feet: Sequence[str] | None = None
    ) -> RobotState:
        """Compute every dynamics term of one control step, with pinocchio's functions.

        ``computeAllTerms`` gives ``M``, ``h``, the joint Jacobians, the CoM, its velocity and
        the centroidal momentum; ``forwardKinematics`` with zero joint acceleration gives the
        joint accelerations ``J_dot v``; the frame functions give each sole's placement,
        LOCAL Jacobian, twist and ``J_dot v`` (:meth:`foot_state`).

        Args:
            q: Configuration, shape (nq,).
            v: Velocity, shape (nv,).
            feet: Feet whose kinematics to compute; all feet when None.

        Returns:
            The snapshot; arrays are fresh copies.

        Raises:
            KeyError: A foot of ``feet`` is not a foot of the robot.
        """
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, q, v)
        pin.forwardKinematics(model, data, q, v, self._zero_v)
        com = data.com[0].copy()
        com_velocity = data.vcom[0].copy()
        names = self.foot_names if feet is None else feet
        return RobotState(
            q=np.array(q, dtype=float),
            v=np.array(v, dtype=float),
            s=q[self.q_index],
            s_dot=v[self.v_index],
            mass_matrix=data.M.copy(),
            bias=data.nle.copy(),
            mass=self.mass,
            com=com,
            com_velocity=com_velocity,
            momentum=data.hg.vector.copy(),
            feet={name: self.foot_state(name, com, com_velocity) for name in names},
        )

    def foot_state(self, foot: str, com: np.ndarray, com_velocity: np.ndarray) -> FootState:
        """One sole's kinematics from the results of the last :meth:`snapshot` in ``data``.

        ``A_k`` is the dual action matrix of the sole's pose seen from a world-aligned frame
        at the CoM, ``(R, p - c)``: it maps a sole wrench to the wrench about the CoM, world
        axes. Its time derivative is ``A_k`` times the dual action of the sole's twist
        relative to that (translating) frame, in sole axes: ``(v - R^T c_dot, omega)``.

        Args:
            foot: Foot name.
            com: CoM, world, m, shape (3,).
            com_velocity: CoM velocity, world, m/s, shape (3,).
        """
        model, data, frame = self.model, self.data, self.foot_frame_ids[foot]
        placement = pin.updateFramePlacement(model, data, frame)
        rotation, position = placement.rotation.copy(), placement.translation.copy()
        twist = pin.getFrameVelocity(model, data, frame, pin.LOCAL)
        a_k = pin.SE3(rotation, position - com).toDualActionMatrix()
        relative = pin.Motion(twist.linear - rotation.T @ com_velocity, twist.angular)
        return FootState(
            rotation=rotation,
            position=position,
            jacobian=pin.getFrameJacobian(model, data, frame, pin.LOCAL),
            jdot_v=pin.getFrameAcceleration(model, data, frame, pin.LOCAL).vector,
            twist=twist.vector,
            wrench_to_momentum=a_k,
            wrench_to_momentum_dot=a_k @ relative.dualAction,
        )


def base_rotation(q: np.ndarray) -> np.ndarray:
    """World orientation of the base of configuration ``q`` (pinocchio order), shape (3, 3)."""
    x, y, z, w = q[3:7]
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()


def standing_configuration(robot: RobotModel, posture: np.ndarray | None = None) -> np.ndarray:
    """Configuration standing with both soles flat on the ground plane ``z = 0``.

    The base is oriented so that the first foot's sole frame is aligned with the world frame
    (x forward, z up) and placed so that the midpoint of the sole origins is at ``x = y = 0``.

    Args:
        robot: The model.
        posture: Controlled-joint positions in config order; the home posture when None.

    The lowest sole touches the ground; the others may float by up to 1 mm (URDF rounding).

    Raises:
        ValueError: The soles are not level and coplanar within 1 mm / 1e-3 rad in this
            posture (they could not both rest flat on the ground).
    """
    q = robot.home_configuration()
    if posture is not None:
        q[robot.q_index] = posture
    poses = robot.foot_poses(q)
    first = poses[robot.foot_names[0]]
    base_rotation = first.rotation.T
    for name, pose in poses.items():
        tilt = np.linalg.norm(base_rotation @ pose.rotation - np.eye(3))
        height = (base_rotation @ (pose.translation - first.translation))[2]
        if tilt > 1e-3 or abs(height) > 1e-3:
            raise ValueError(
                f"sole of foot {name!r} is not level and coplanar with foot "
                f"{robot.foot_names[0]!r} in this posture (tilt {tilt:.2e}, height {height:.2e} m)"
            )
    soles = np.array([base_rotation @ pose.translation for pose in poses.values()])
    quat = pin.Quaternion(base_rotation)
    quat.normalize()
    q[:3] = -soles.mean(axis=0)
    q[2] = -soles[:, 2].min()
    q[3:7] = quat.coeffs()
    return q
