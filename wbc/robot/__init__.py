"""Robot layer: config, one description for both models, pinocchio model, MuJoCo scene, bridge."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from wbc.robot.bridge import StateBridge
from wbc.robot.config import FootConfig, RobotConfig, load_robot_config
from wbc.robot.description import RobotDescription, build_description
from wbc.robot.measurement import FTMeasurementModel
from wbc.robot.model import FootState, RobotModel, RobotState, standing_configuration
from wbc.robot.mujoco_scene import MujocoScene, SceneOptions, build_mujoco_scene, sole_wrenches

if TYPE_CHECKING:
    from wbc.plant.model_error import ModelError

__all__ = [
    "FTMeasurementModel",
    "FootConfig",
    "FootState",
    "MujocoScene",
    "Robot",
    "RobotConfig",
    "RobotDescription",
    "RobotModel",
    "RobotState",
    "SceneOptions",
    "StateBridge",
    "build_description",
    "build_mujoco_scene",
    "load_robot",
    "load_robot_config",
    "sole_wrenches",
    "standing_configuration",
]


@dataclass(frozen=True)
class Robot:
    """A robot ready to simulate and control: both models from one description.

    Attributes:
        config: The validated robot config.
        description: The reduced URDF both models were built from (without a model error).
        model: The controller's pinocchio model (a :class:`wbc.plant.ScaledDynamics` of it
            under the reference implementation's robustness test).
        scene: The MuJoCo plant.
        bridge: State conversion between the two.
        plant_model: A pinocchio model of the plant, for its true centre of mass and momentum:
            ``model`` itself when the controller's model is exact.
    """

    config: RobotConfig
    description: RobotDescription
    model: RobotModel
    scene: MujocoScene
    bridge: StateBridge
    plant_model: RobotModel | None = None

    def __post_init__(self) -> None:
        if self.plant_model is None:
            object.__setattr__(self, "plant_model", self.model)


def load_robot(
    name_or_path: str | Path,
    scene_options: SceneOptions | None = None,
    model_error: ModelError | None = None,
) -> Robot:
    """Load a robot config and build both models from it.

    Both models have the config's ``armature``. With a ``model_error`` the controller's model
    is built from its perturbed description and MuJoCo from the nominal one (with the
    payload, if any; :class:`wbc.plant.ModelError`).

    Args:
        name_or_path: Bundled config name (e.g. ``"iCubGazeboV2_5"``) or path to a YAML file.
        scene_options: MuJoCo scene options; defaults when None.
        model_error: How the controller's model differs from the plant; none when None.

    Raises:
        RobotConfigError: The config is invalid (nothing is built).
        ValueError: The model error names a link the robot does not have.
    """
    config = load_robot_config(name_or_path)
    description = build_description(config)
    if model_error is None:
        controller_description = plant_description = description
    else:
        controller_description = model_error.controller_description(description)
        plant_description = model_error.plant_description(description)
    model = _with_armature(RobotModel(controller_description), config)
    plant_model = (
        model
        if plant_description is controller_description
        else _with_armature(RobotModel(plant_description), config)
    )
    scene = build_mujoco_scene(plant_description, scene_options)
    controller_model = model
    if model_error is not None and model_error.dynamics_scale != 1.0:
        from wbc.plant.model_error import ScaledDynamics

        controller_model = ScaledDynamics(model, model_error.dynamics_scale)
    return Robot(
        config, description, controller_model, scene, StateBridge(scene, model), plant_model
    )


def _with_armature(model: RobotModel, config: RobotConfig) -> RobotModel:
    """``model`` with the config's reflected motor inertias (pinocchio adds ``armature`` to
    the diagonal of ``M``)."""
    for joint, value in config.armature.items():
        model.model.armature[model.model.idx_vs[model.model.getJointId(joint)]] = value
    return model
