"""Bad robot configs fail early with an error naming the field."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from wbc.exceptions import RobotConfigError
from wbc.robot import load_robot, load_robot_config
from wbc.robot.config import bundled_config_names, bundled_config_path


def write_variant(tmp_path: Path, **changes) -> Path:
    raw = yaml.safe_load(bundled_config_path("iCubGazeboV2_5").read_text())
    for key, value in changes.items():
        if value is None:
            raw.pop(key)
        else:
            raw[key] = value
    path = tmp_path / "variant.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_bundled_configs_load() -> None:
    assert {"iCubGazeboV2_5", "iCubGenova04"} <= set(bundled_config_names())
    for name in bundled_config_names():
        config = load_robot_config(name)
        assert len(config.controlled_joints) >= 6
        assert config.urdf_path.is_file()


def test_second_robot_is_its_own_model() -> None:
    paper = load_robot_config("iCubGazeboV2_5")
    other = load_robot_config("iCubGenova04")
    assert other.urdf_path != paper.urdf_path
    assert other.urdf_path.read_text() != paper.urdf_path.read_text()


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"controlled_joints": ["l_hip_pitch", "l_tail"]}, "controlled_joints"),
        ({"locked_posture": {"no_such_joint": 0.0}}, "locked_posture"),
        ({"locked_posture": {"l_knee": 0.1}}, "locked_posture"),
        ({"home_posture": {"neck_pitch": 0.1}}, "home_posture"),
        ({"home_posture": {"l_knee": "bent"}}, "home_posture.l_knee"),
        (
            {"feet": {"left": {"frame": "l_sole", "x": [0.12, -0.07], "y": [-0.045, 0.045]}}},
            "feet.left.x",
        ),
        (
            {"feet": {"left": {"frame": "l_sole", "x": [-0.07, 0.12], "y": [0.04, 0.04]}}},
            "feet.left.y",
        ),
        (
            {"feet": {"left": {"frame": "l_heel_plate", "x": [-0.07, 0.12], "y": [-0.04, 0.04]}}},
            "feet.left.frame",
        ),
        (
            {
                "feet": {
                    "left": {"frame": "l_sole", "x": [-0.07, 0.12], "y": [-0.04, 0.04], "z": [0, 1]}
                }
            },
            "feet.left.z",
        ),
        ({"controlled_joints": []}, "controlled_joints"),
        ({"controlled_joints": ["l_knee", "l_knee"]}, "controlled_joints"),
        ({"home_posture": [0.1, 0.2]}, "home_posture"),
        ({"feet": "soles"}, "feet"),
        ({"feet": {"left": "l_sole"}}, "feet.left"),
        ({"feet": {"left": {"frame": "l_sole", "x": [0.1], "y": [-0.04, 0.04]}}}, "feet.left.x"),
        ({"robot": None}, "robot"),
        ({"robot": "iCubMars01"}, "robot"),
        ({"urdf": "missing/model.urdf"}, "urdf"),
        ({"torque_limit": -5}, "torque_limit"),
        ({"base_link": "no_link"}, "base_link"),
        ({"torque_limts": 60}, "torque_limts"),
    ],
)
def test_bad_config_names_the_field(tmp_path: Path, changes: dict, field: str) -> None:
    path = write_variant(tmp_path, **changes)
    with pytest.raises(RobotConfigError, match=rf"variant\.yaml: field '{field}'"):
        load_robot(path)


def test_missing_file_and_unknown_name() -> None:
    with pytest.raises(RobotConfigError, match="not found"):
        load_robot_config(Path("/nonexistent/robot.yaml"))
    with pytest.raises(RobotConfigError, match="unknown robot config 'iCubV9'"):
        load_robot_config("iCubV9")
