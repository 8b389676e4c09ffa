"""The visual meshes of the rendering scene: read from the URDF, simplified, and without any
effect on the physics (the rendering scene steps bit for bit as the plant)."""

from __future__ import annotations

import struct
from pathlib import Path

import mujoco
import numpy as np
import pytest

from wbc.robot import build_description, build_mujoco_scene, load_robot_config
from wbc.robot.model import standing_configuration
from wbc.robot.visuals import VISUAL_GROUP, read_stl, read_visual_meshes, rpy_quaternion, simplify

TETRAHEDRON = np.array(
    [
        [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
        [[0, 0, 0], [0, 0, 1], [1, 0, 0]],
        [[0, 0, 0], [0, 1, 0], [0, 0, 1]],
        [[1, 0, 0], [0, 0, 1], [0, 1, 0]],
    ],
    dtype=float,
)


@pytest.fixture(scope="module")
def scenes():
    config = load_robot_config("iCubGazeboV2_5")
    description = build_description(config)
    meshes = read_visual_meshes(config.urdf_path)
    return (
        config,
        meshes,
        build_mujoco_scene(description),
        build_mujoco_scene(description, visual_meshes=meshes),
    )


def test_binary_and_ascii_stl_read_alike(tmp_path: Path) -> None:
    binary = tmp_path / "b.stl"
    records = b"".join(
        struct.pack("<12fH", 0, 0, 0, *triangle.ravel(), 0) for triangle in TETRAHEDRON
    )
    binary.write_bytes(b"\0" * 80 + struct.pack("<I", len(TETRAHEDRON)) + records)
    ascii_lines = ["solid t"]
    for triangle in TETRAHEDRON:
        ascii_lines += ["facet normal 0 0 0", "outer loop"]
        ascii_lines += [f"vertex {x} {y} {z}" for x, y, z in triangle]
        ascii_lines += ["endloop", "endfacet"]
    text = tmp_path / "a.stl"
    text.write_text("\n".join([*ascii_lines, "endsolid t"]))
    np.testing.assert_array_equal(read_stl(binary), TETRAHEDRON)
    np.testing.assert_array_equal(read_stl(text), TETRAHEDRON)


def test_simplify_merges_shared_vertices_and_drops_collapsed_triangles() -> None:
    vertices, faces = simplify(TETRAHEDRON, 0.0)
    assert len(vertices) == 4 and len(faces) == 4  # the soup's 12 vertices are 4
    np.testing.assert_array_equal(vertices[faces], TETRAHEDRON)
    vertices, faces = simplify(TETRAHEDRON * 0.001, 0.01)  # 1 mm edges in a 1 cm cell
    assert len(vertices) == 1 and len(faces) == 0


def test_rpy_quaternion_matches_mujoco() -> None:
    rpy = (0.3, -1.1, 2.0)
    expected = np.zeros(4)
    mujoco.mju_euler2Quat(expected, np.array(rpy), "XYZ")  # extrinsic x, then y, then z
    np.testing.assert_allclose(rpy_quaternion(rpy), expected, atol=1e-12)


def test_every_visual_mesh_is_read(scenes) -> None:
    _, meshes, _, _ = scenes
    assert len(meshes) == 39  # the iCub 2.5's STL visuals, one per link with a visual
    assert {"root_link", "chest", "head", "l_foot", "r_foot"} <= {m.link for m in meshes}
    for mesh in meshes:
        assert len(mesh.faces) > 0 and mesh.faces.max() < len(mesh.vertices)
        extent = np.ptp(mesh.vertices, axis=0)
        assert 0.005 < extent.max() < 0.5, mesh.link  # scaled to metres


def test_the_meshes_neither_collide_nor_weigh(scenes) -> None:
    _, meshes, plant, render = scenes
    visual = render.model.geom_group == VISUAL_GROUP
    assert visual.sum() == len(meshes)
    assert (render.model.geom_contype[visual] == 0).all()
    assert (render.model.geom_conaffinity[visual] == 0).all()
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos"):
        np.testing.assert_array_equal(getattr(render.model, field), getattr(plant.model, field))
    assert plant.model.ngeom == render.model.ngeom - len(meshes)


def test_the_rendering_scene_steps_bit_for_bit_as_the_plant(scenes, icub) -> None:
    """From the standing configuration, with the same torques, 300 steps of contact dynamics
    give the same state to the last bit: the meshes change nothing in the physics."""
    _, _, plant, render = scenes
    q0 = standing_configuration(icub.model)
    qpos, qvel = icub.bridge.to_mujoco(q0, np.zeros(icub.model.nv))
    states = []
    for scene in (plant, render):
        data = mujoco.MjData(scene.model)
        data.qpos[:], data.qvel[:] = qpos, qvel
        rng = np.random.default_rng(3)
        for _ in range(300):
            data.ctrl[:] = rng.normal(0.0, 5.0, scene.model.nu)
            mujoco.mj_step(scene.model, data)
        assert data.ncon > 0  # the soles are on the ground
        states.append((data.qpos.copy(), data.qvel.copy(), data.ncon))
    (plant_q, plant_v, plant_contacts), (render_q, render_v, render_contacts) = states
    np.testing.assert_array_equal(plant_q, render_q)
    np.testing.assert_array_equal(plant_v, render_v)
    assert plant_contacts == render_contacts
