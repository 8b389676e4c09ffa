"""One robot description, from which both the pinocchio and the MuJoCo models are built.

The full URDF is rewritten once: every movable joint that is not controlled becomes a
``fixed`` joint whose origin includes the locked position, and visual/collision geometry is
dropped (the MuJoCo scene adds its own sole boxes). Both simulators then read the *same*
XML text, so the kinematic tree, masses and inertias are identical by construction.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from wbc.robot.config import RobotConfig


@dataclass(frozen=True)
class RobotDescription:
    """The reduced robot, ready to be loaded by pinocchio and MuJoCo.

    Attributes:
        config: The robot config it was built from.
        urdf: Reduced URDF text (locked joints fixed, no geometry).
    """

    config: RobotConfig
    urdf: str

    @property
    def controlled_joints(self) -> tuple[str, ...]:
        return self.config.controlled_joints


def build_description(config: RobotConfig) -> RobotDescription:
    """Rewrite the robot's URDF so that only the controlled joints remain movable.

    Args:
        config: A validated robot config.

    Returns:
        The reduced description.
    """
    root = ET.parse(config.urdf_path).getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for joint in root.iter("joint"):
        name = joint.get("name", "")
        if name in config.locked_posture and joint.get("type") != "fixed":
            _lock_joint(joint, config.locked_posture[name])
    return RobotDescription(config=config, urdf=ET.tostring(root, encoding="unicode"))


def _lock_joint(joint: ET.Element, position: float) -> None:
    """Turn a movable joint into a fixed one at ``position`` (rad or m)."""
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
    rotation = rpy_to_matrix(np.array([float(v) for v in origin.get("rpy", "0 0 0").split()]))
    axis_element = joint.find("axis")
    axis = (
        np.array([1.0, 0.0, 0.0])
        if axis_element is None
        else np.array([float(v) for v in axis_element.get("xyz", "1 0 0").split()])
    )
    axis = axis / np.linalg.norm(axis)
    if joint.get("type") == "prismatic":
        xyz = xyz + rotation @ axis * position
    else:
        rotation = rotation @ axis_angle_matrix(axis, position)
    origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
    origin.set("rpy", " ".join(repr(float(v)) for v in matrix_to_rpy(rotation)))
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "dynamics", "safety_controller", "calibration", "mimic"):
        for element in joint.findall(tag):
            joint.remove(element)


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) to a rotation matrix, shape (3, 3)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(rotation: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rpy_to_matrix` (pitch in [-pi/2, pi/2]), shape (3,)."""
    pitch = np.arctan2(-rotation[2, 0], np.hypot(rotation[0, 0], rotation[1, 0]))
    if np.isclose(abs(pitch), np.pi / 2, atol=1e-12):
        roll = 0.0
        yaw = np.arctan2(-rotation[0, 1], rotation[1, 1])
    else:
        roll = np.arctan2(rotation[2, 1], rotation[2, 2])
        yaw = np.arctan2(rotation[1, 0], rotation[0, 0])
    return np.array([roll, pitch, yaw])


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation of ``angle`` rad about the unit ``axis`` (Rodrigues), shape (3, 3)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)
