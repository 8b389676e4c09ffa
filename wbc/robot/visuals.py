"""The robot's visual meshes, for pictures only.

The reduced description (:mod:`wbc.robot.description`) drops every visual and collision
element, so the plant collides through its sole boxes alone. The renderer puts the URDF's
visual meshes back into a scene of its own (:func:`wbc.robot.build_mujoco_scene` with
``visual_meshes``) as geoms that neither collide (``contype = conaffinity = 0``) nor weigh
(``mass = 0`` on bodies whose inertia the URDF states), so that the same ``qpos`` poses both
models alike and the physics of the rendering scene is the plant's, bit for bit
(``tests/robot/test_visuals.py``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NamedTuple

import numpy as np

#: Colour of a visual without a material colour of its own, RGBA.
DEFAULT_RGBA: tuple[float, ...] = (0.8, 0.8, 0.8, 1.0)

#: The geom group of the visual meshes (MuJoCo shows groups 0-2 by default).
VISUAL_GROUP = 1


#: Edge of the grid cells a mesh's vertices are merged in, m: the iCub's 273k triangles
#: become 22k, which a software renderer (Mesa's llvmpipe) draws in about a third of the
#: time, with no difference visible at the report's 256 x 320 px.
SIMPLIFY_CELL = 0.015


class VisualMesh(NamedTuple):
    """One ``<visual>`` mesh of a URDF link, simplified for display.

    Attributes:
        link: The link (a body of the MuJoCo scene).
        vertices: Vertices in the mesh frame, scaled, m, shape (n, 3).
        faces: Triangles as vertex indices, shape (m, 3).
        pos: Origin of the mesh frame in the link frame, m, 3 numbers.
        quat: Its orientation, MuJoCo's ``(w, x, y, z)``.
        rgba: Colour, 4 numbers.
    """

    link: str
    vertices: np.ndarray
    faces: np.ndarray
    pos: tuple[float, ...]
    quat: tuple[float, float, float, float]
    rgba: tuple[float, ...]


def read_stl(path: Path) -> np.ndarray:
    """The triangles of a binary or ASCII STL file, shape (m, 3, 3), in the file's units."""
    data = path.read_bytes()
    if len(data) >= 84:
        count = int(np.frombuffer(data, np.uint32, 1, 80)[0])
        if len(data) == 84 + 50 * count:
            record = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attr", "<u2")])
            return np.frombuffer(data, record, count, 84)["vertices"].astype(float)
    text = data.decode("ascii", errors="replace").split()
    values = [text[i + 1 : i + 4] for i, word in enumerate(text) if word == "vertex"]
    return np.array(values, dtype=float).reshape(-1, 3, 3)


def simplify(triangles: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: vertices within one cube of edge ``cell`` merge into their mean,
    triangles that collapse are dropped.

    Args:
        triangles: Shape (m, 3, 3), m.
        cell: Grid edge, m (0: only identical vertices merge).

    Returns:
        ``(vertices (n, 3), faces (k, 3))``.
    """
    points = triangles.reshape(-1, 3)
    keys = points if cell <= 0 else np.floor(points / cell)
    _, index = np.unique(keys, axis=0, return_inverse=True)
    index = index.ravel()
    count = np.bincount(index)
    vertices = np.stack([np.bincount(index, points[:, k]) for k in range(3)], axis=1)
    faces = index.reshape(-1, 3)
    kept = (
        (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    )
    return vertices / count[:, None], faces[kept]


def _floats(text: str | None, default: str) -> tuple[float, ...]:
    return tuple(float(v) for v in (text or default).split())


def rpy_quaternion(rpy: tuple[float, ...]) -> tuple[float, float, float, float]:
    """URDF roll-pitch-yaw (``R = Rz(yaw) Ry(pitch) Rx(roll)``) as a ``(w, x, y, z)``
    quaternion."""
    roll, pitch, yaw = (0.5 * a for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    return (
        float(cr * cp * cy + sr * sp * sy),
        float(sr * cp * cy - cr * sp * sy),
        float(cr * sp * cy + sr * cp * sy),
        float(cr * cp * sy - sr * sp * cy),
    )


def resolve_mesh_path(filename: str, urdf_path: Path) -> Path:
    """A URDF mesh reference on disk: ``package://PKG/rest`` below the nearest ancestor of
    the URDF named ``PKG``, ``file://`` and relative paths as they read.

    Raises:
        FileNotFoundError: The file is not there.
    """
    if filename.startswith("package://"):
        package, _, rest = filename.removeprefix("package://").partition("/")
        roots = [p for p in urdf_path.resolve().parents if p.name == package]
        candidates = [root / rest for root in roots]
    elif filename.startswith("file://"):
        candidates = [Path(filename.removeprefix("file://"))]
    else:
        candidates = [urdf_path.parent / filename]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"{urdf_path}: mesh {filename!r} not found")


def read_visual_meshes(
    urdf_path: Path, links: set[str] | None = None, cell: float = SIMPLIFY_CELL
) -> list[VisualMesh]:
    """The STL mesh visuals of a URDF's links, simplified (:func:`simplify`); other visuals
    (boxes, cylinders, spheres, other mesh formats) are not shown.

    Args:
        urdf_path: The full URDF.
        links: Keep only these links (all when None).
        cell: Grid edge of the simplification, m.

    Raises:
        FileNotFoundError: A mesh file is missing.
    """
    root = ET.parse(urdf_path).getroot()
    colours = {}
    for named in root.iter("material"):
        colour = named.find("color")
        if colour is not None:
            colours[named.get("name")] = _floats(colour.get("rgba"), "1 1 1 1")
    meshes = []
    for link in root.iter("link"):
        name = link.get("name", "")
        if links is not None and name not in links:
            continue
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is None or not mesh.get("filename", "").lower().endswith(".stl"):
                continue
            origin = visual.find("origin")
            xyz = _floats(None if origin is None else origin.get("xyz"), "0 0 0")
            rpy = _floats(None if origin is None else origin.get("rpy"), "0 0 0")
            material = visual.find("material")
            rgba = DEFAULT_RGBA
            if material is not None:
                colour = material.find("color")
                if colour is not None:
                    rgba = _floats(colour.get("rgba"), "1 1 1 1")
                else:
                    rgba = colours.get(material.get("name"), DEFAULT_RGBA)
            triangles = read_stl(resolve_mesh_path(mesh.get("filename", ""), urdf_path))
            scale = np.array(_floats(mesh.get("scale"), "1 1 1"))
            vertices, faces = simplify(triangles * scale, cell)
            meshes.append(
                VisualMesh(
                    link=name,
                    vertices=vertices,
                    faces=faces,
                    pos=xyz,
                    quat=rpy_quaternion(rpy),
                    rgba=rgba,
                )
            )
    return meshes
