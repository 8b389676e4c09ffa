"""The model_error, actuation, sensing and simulation.contact sections: off by default,
validated like the rest (errors name the file and the key), sweepable with --set."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import pytest
import yaml

from wbc.plant import ActuationParameters, ModelError, SensingParameters
from wbc.robot import load_robot
from wbc.scenario import ScenarioError, load_scenario
from wbc.sim.runner import scene_options

MINIMAL = {
    "name": "mini",
    "simulation": {"duration": 1.0},
    "backends": [{"backend": "qp"}],
}


def write(tmp_path: Path, **sections) -> Path:
    document = yaml.safe_load(yaml.safe_dump(MINIMAL))
    for key, value in sections.items():
        if key == "simulation":
            document["simulation"].update(value)
        else:
            document[key] = value
    path = tmp_path / "plant.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def test_every_section_defaults_to_off(tmp_path: Path) -> None:
    scenario = load_scenario(write(tmp_path))
    assert scenario.model_error == ModelError()
    assert scenario.actuation == ActuationParameters()
    assert scenario.sensing == SensingParameters()
    assert scenario.actuation.ideal_motors and scenario.sensing.reads_true_state


def test_default_contact_is_the_plant_as_before(tmp_path: Path) -> None:
    """The defaults of simulation.contact compile to MuJoCo's model without them."""
    scenario = load_scenario(write(tmp_path))
    new = load_robot(scenario.robot, scene_options(scenario)).scene.model
    old = load_robot(scenario.robot).scene.model
    for name in ("geom_solref", "geom_solimp", "geom_condim", "geom_friction"):
        assert (getattr(new, name) == getattr(old, name)).all(), name
    assert new.opt.impratio == old.opt.impratio


def test_contact_parameters_reach_mujoco(tmp_path: Path) -> None:
    contact = {
        "solref": [0.01, 0.8],
        "solimp": [0.8, 0.9, 0.002, 0.4, 3],
        "condim": 4,
        "impratio": 5.0,
        "torsional_friction": 0.02,
    }
    scenario = load_scenario(write(tmp_path, simulation={"contact": contact}))
    model = load_robot(scenario.robot, scene_options(scenario)).scene.model
    ground = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    assert list(model.geom_solref[ground]) == [0.01, 0.8]
    assert list(model.geom_solimp[ground]) == [0.8, 0.9, 0.002, 0.4, 3.0]
    assert model.geom_condim[ground] == 4
    assert model.geom_friction[ground][1] == 0.02
    assert model.opt.impratio == 5.0


def test_actuation_joint_properties_reach_the_scene(tmp_path: Path) -> None:
    actuation = {
        "armature": {"*": 0.1, "*_knee": 0.2},
        "coulomb_friction": 0.3,
        "viscous_friction": {"*": 0.0, "torso_*": 1.5},
    }
    scenario = load_scenario(write(tmp_path, actuation=actuation))
    model = load_robot(scenario.robot, scene_options(scenario)).scene.model
    dof = {name: model.joint(name).dofadr[0] for name in ("l_knee", "l_hip_pitch", "torso_yaw")}
    assert model.dof_armature[dof["l_knee"]] == 0.2
    assert model.dof_armature[dof["l_hip_pitch"]] == 0.1
    assert model.dof_frictionloss[dof["l_hip_pitch"]] == 0.3
    assert model.dof_damping[dof["torso_yaw"]] == 1.5
    assert model.dof_damping[dof["l_knee"]] == 0.0


@pytest.mark.parametrize(
    ("sections", "key", "hint"),
    [
        ({"model_error": {"mass_scale": 0.0}}, "model_error.mass_scale", "must be >"),
        ({"model_error": {"mass_sacle": 1.1}}, "model_error.mass_sacle", "unknown key"),
        ({"model_error": {"links": {"mass_std": -0.1}}}, "model_error.links.mass_std", ">= 0"),
        ({"model_error": {"payload": {"mass": 1.0}}}, "model_error.payload.link", "required"),
        (
            {"model_error": {"payload": {"link": "tail", "mass": 1.0}}},
            "model_error.payload.link",
            "not a link",
        ),
        ({"actuation": {"delay_steps": 1.5}}, "actuation.delay_steps", "whole number"),
        ({"actuation": {"bandwidth": 0}}, "actuation.bandwidth", "must be >"),
        ({"actuation": {"armature": {"*_knee": -1}}}, "actuation.armature.*_knee", ">= 0"),
        ({"actuation": {"armature": {"*_elbw": 0.1}}}, "actuation.armature", "matches no"),
        ({"actuation": {"armature": {"*_knee": 0.1}}}, "actuation.armature", "no gain"),
        ({"sensing": {"latency": 0.0005}}, "sensing.latency", "whole number"),
        ({"sensing": {"ft_cutoff": -3}}, "sensing.ft_cutoff", "must be >"),
        ({"sensing": {"noise_std": {"joints": 0.1}}}, "sensing.noise_std.joints", "unknown"),
        (
            {"simulation": {"contact": {"solref": [0.001, 1.0]}}},
            "simulation.contact.solref",
            "two timesteps",
        ),
        (
            {"simulation": {"contact": {"solref": [0.01, -1.0]}}},
            "simulation.contact.solref",
            "both > 0",
        ),
        (
            {"simulation": {"contact": {"solimp": [0.9, 0.8, 0.001, 0.5, 2]}}},
            "simulation.contact.solimp",
            "d_min",
        ),
        (
            {"simulation": {"timestep": 0.005}},
            "simulation.contact.solref",
            "0.005 s is below two timesteps",
        ),
        ({"simulation": {"contact": {"condim": 5}}}, "simulation.contact.condim", "3, 4 or 6"),
        (
            {"simulation": {"contact": {"torsional_friction": 0.01}}},
            "simulation.contact.torsional_friction",
            "condim 4 or 6",
        ),
        ({"simulation": {"contact": {"impratio": 0}}}, "simulation.contact.impratio", "must be >"),
    ],
)
def test_bad_values_name_the_file_and_the_key(tmp_path: Path, sections, key, hint) -> None:
    path = write(tmp_path, **sections)
    with pytest.raises(ScenarioError) as error:
        load_scenario(path)
    message = str(error.value)
    assert str(path) in message
    assert f"key '{key}'" in message
    assert re.search(re.escape(hint), message), message


def test_an_unknown_key_lists_each_allowed_key_once(tmp_path: Path) -> None:
    """actuation's joint-valued keys are read twice (a number or a table of patterns)."""
    with pytest.raises(ScenarioError) as error:
        load_scenario(write(tmp_path, actuation={"viscous_frction": 1.0}))
    allowed = str(error.value).split("allowed keys: ")[1].split(", ")
    assert "viscous_friction" in allowed and "coulomb_friction" in allowed
    assert len(allowed) == len(set(allowed)), allowed


def test_plant_keys_are_sweepable_with_overrides(tmp_path: Path) -> None:
    scenario = load_scenario(
        write(tmp_path),
        [
            ("model_error.mass_scale", 1.1),
            ("model_error.links.seed", 3),
            ("actuation.delay_steps", 2.0),
            ("sensing.latency", 0.004),
            ("sensing.noise_std.joint_position", 0.001),
            ("simulation.contact.solref", [0.01, 1.0]),
        ],
    )
    assert scenario.model_error.mass_scale == 1.1
    assert scenario.model_error.links.seed == 3
    assert scenario.actuation.delay_steps == 2
    assert scenario.sensing.latency == 0.004
    assert scenario.sensing.noise.joint_position == 0.001
    assert scenario.simulation.contact.solref == (0.01, 1.0)
