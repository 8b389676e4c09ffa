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

from wbc import _kernels
from wbc.robot.description import RobotDescription

GRAVITY = 9.81
"""Gravity acceleration magnitude used by both models, m/s^2."""

_WORLD = pin.Convention.WORLD  # read once: two attribute lookups less per snapshot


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


class _FrameSource(NamedTuple):
    """Where a sole frame's kinematics come from: live views of its parent joint's results in
    the model's ``pin.Data`` (updated in place by :meth:`RobotModel.compute_terms`), the joint
    Jacobians (a view too) and constants, in the order ``_kernels.snapshot_terms`` reads them."""

    joint_rotation: np.ndarray
    joint_translation: np.ndarray
    joint_velocity: np.ndarray
    joint_acceleration_gf: np.ndarray  # with the base accelerated upwards by gravity
    gravity: float  # m/s^2, the magnitude of the model's gravity (along -z)
    joint_jacobians: np.ndarray
    placement: np.ndarray  # (12,): the frame's rotation in the joint (row-major), translation
    columns: np.ndarray  # int64: velocity indices of the joints supporting the frame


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
        self._bind_data_views()

    def _bind_data_views(self) -> None:
        """Keep numpy views of what :meth:`snapshot` reads of ``self.data`` (eigenpy exposes
        the Eigen members of ``pin.Data`` as views without copying; ``self.data`` is never
        replaced, so they stay valid), and check once that they follow :meth:`compute_terms`:
        each pinocchio attribute access costs ~0.3-1 us, the views nothing.

        Raises:
            RuntimeError: A view does not follow the data (this pinocchio returns copies).
        """
        model = self.model
        joints = {name: model.frames[fid].parentJoint for name, fid in self.foot_frame_ids.items()}
        views = self._data_members(joints)
        (
            self._mass_matrix,
            self._bias,
            self._momentum,
            self._com,
            self._com_velocity,
            self._joint_jacobians,
        ) = views[:6]
        self._frames: dict[str, _FrameSource] = {}
        for k, (name, joint) in enumerate(joints.items()):
            placement = model.frames[self.foot_frame_ids[name]].placement
            columns = [
                v
                for j in model.supports[joint]
                if j > 0
                for v in range(model.joints[j].idx_v, model.joints[j].idx_v + model.joints[j].nv)
            ]
            self._frames[name] = _FrameSource(
                *views[6 + 4 * k : 10 + 4 * k],
                GRAVITY,
                self._joint_jacobians,
                np.concatenate([placement.rotation.reshape(-1), placement.translation]),
                np.array(columns, dtype=np.int64),
            )
        self._all_frames = tuple(self._frames.items())
        # the frame sources of each tuple of feet asked for (a handful of subsets; ~0.3 us)
        self._frame_sets: dict[tuple[str, ...], tuple[tuple[str, _FrameSource], ...]] = {}
        rng = np.random.default_rng(0)
        for _ in range(2):  # two different states: a view that kept the first would show
            q = pin.randomConfiguration(model, -np.ones(self.nq), np.ones(self.nq))
            self.compute_terms(q, rng.standard_normal(self.nv))
            fresh = self._data_members(joints)
            if not all(np.array_equal(a, b) for a, b in zip(views, fresh, strict=True)):
                raise RuntimeError(
                    "this pinocchio/eigenpy returns copies of pin.Data members, not views: "
                    "RobotModel.snapshot cannot read them in place"
                )

    def _data_members(self, joints: Mapping[str, int]) -> list[np.ndarray]:
        """What the snapshot reads of ``self.data``, as pinocchio returns it: ``M``, ``h``, the
        centroidal momentum, CoM, CoM velocity, the joint Jacobians, then per foot its parent
        joint's rotation, translation, velocity and acceleration (``a_gf``, gravity included)."""
        data = self.data
        members = [data.M, data.nle, data.hg.vector, data.com[0], data.vcom[0], data.J]
        for joint in joints.values():
            placement = data.oMi[joint]
            members += [
                placement.rotation,
                placement.translation,
                data.v[joint].vector,
                data.a_gf[joint].vector,
            ]
        return members

    def compute_terms(self, q: np.ndarray, v: np.ndarray) -> None:
        """Run the pinocchio algorithms whose results :meth:`snapshot` reads, into ``self.data``.

        ``crba`` in WORLD convention gives ``M`` (upper triangle), the joint placements
        ``oMi`` and the world joint Jacobians ``J``; ``nonLinearEffects`` gives ``h`` and the
        joint velocities and accelerations at zero joint acceleration (``v``, ``a_gf``:
        gravity included); ``computeCentroidalMomentum`` on those gives the CoM, its velocity
        and the centroidal momentum ``hg``. The same terms as ``computeAllTerms`` (to
        round-off, tested), ~2 us less: it also computes the Jacobians' time variation, the
        CoM Jacobian, the centroidal map and its derivative, and the energies.
        """
        model, data = self.model, self.data
        pin.crba(model, data, q, _WORLD)
        pin.nonLinearEffects(model, data, q, v)
        pin.computeCentroidalMomentum(model, data)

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
        """Compute every dynamics term of one control step.

        Args:
            q: Configuration, shape (nq,).
            v: Velocity, shape (nv,).
            feet: Feet whose kinematics to compute; all feet when None.

        Returns:
            The snapshot; arrays are fresh copies.
        """
        # M, h, the joint Jacobians, CoM and its velocity, the centroidal momentum and the
        # joint velocities and accelerations at zero joint acceleration (whence J_dot v); the
        # views bound at construction read them in place.
        self.compute_terms(q, v)
        # One compiled call: M from its upper triangle (all pinocchio fills), copies of h, the
        # momentum ((linear, angular about the CoM), world axes), the CoM terms, q and v, and
        # s, s_dot; and per foot the frame functions of pinocchio (updateFramePlacement,
        # getFrameVelocity, getFrameAcceleration, getFrameJacobian in LOCAL) on its joint-level
        # results, with A_k and A_k_dot, as a FootState (the 6 x 6 blocks cost more in calls
        # than in arithmetic).
        if feet is None:
            frames = self._all_frames
        else:
            try:
                frames = self._frame_sets[feet]  # type: ignore[index]
            except (KeyError, TypeError):  # a first time, or a list
                frames = tuple((name, self._frames[name]) for name in feet)  # KeyError: no foot
                if isinstance(feet, tuple):
                    self._frame_sets[feet] = frames
        mass_matrix, bias, momentum, com, com_velocity, q, v, s, s_dot, foot_states = (
            _kernels.snapshot_terms(
                self._mass_matrix,
                self._bias,
                self._momentum,
                self._com,
                self._com_velocity,
                q,
                v,
                self.q_index,
                self.v_index,
                frames,
                FootState,
            )
        )
        # tuple.__new__: the fields in order, no Python-level __new__ (docs/bench.md)
        return tuple.__new__(
            RobotState,
            (
                q,
                v,
                s,
                s_dot,
                mass_matrix,
                bias,
                self.mass,
                com,
                com_velocity,
                momentum,
                foot_states,
            ),
        )


def base_rotation(q: np.ndarray) -> np.ndarray:
    """World orientation of the base of configuration ``q`` (pinocchio order), shape (3, 3)."""
    x, y, z, w = q[3:7]
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()


def skew(x: np.ndarray) -> np.ndarray:
    """``S(x)`` with ``S(x) y = x cross y``, shape (3, 3)."""
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def wrench_to_momentum_maps(
    rotation: np.ndarray, lever: np.ndarray, omega: np.ndarray, lever_rate: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``A_k`` of eq. 16 and its time derivative, for a wrench in a rotated contact frame.

    A wrench ``(f, M)`` in the contact frame (moment about the contact origin) becomes
    ``(R f, S(p - c) R f + R M)`` at the CoM in world axes.

    Args:
        rotation: Contact frame orientation ``R``, shape (3, 3).
        lever: ``p_contact - p_com``, world, m, shape (3,).
        omega: Angular velocity of the contact frame, world, rad/s, shape (3,).
        lever_rate: ``p_contact_dot - p_com_dot``, world, m/s, shape (3,).

    Returns:
        ``(A_k, A_k_dot)``, each shape (6, 6).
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
