"""The MuJoCo plant, built from the same reduced URDF as the pinocchio model.

The scene has a free joint on the base link, a ground plane, one box per sole whose bottom
face is exactly the foot's contact rectangle in the sole frame, torque motors on the
controlled joints and nothing else that collides. MuJoCo conventions hold inside this module
and :mod:`wbc.robot.bridge` only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from wbc.robot.description import RobotDescription
from wbc.robot.model import GRAVITY
from wbc.robot.visuals import VISUAL_GROUP, VisualMesh

CONE_TYPES = {
    "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
    "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC,
}
INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


@dataclass(frozen=True)
class SceneOptions:
    """Physical options of the MuJoCo scene.

    Attributes:
        timestep: Simulation step, s.
        friction: Sliding friction coefficient between soles and ground.
        cone: Friction cone of the contact solver, ``"pyramidal"`` or ``"elliptic"``.
        condim: MuJoCo contact dimensionality (3: sliding friction; 4: + torsional; 6: + rolling).
        torsional_friction: Torsional friction coefficient, m (used when ``condim >= 4``).
        torque_limit: Motor torque limit, N m; None takes the robot config's value.
        joint_damping: Viscous joint damping, N m s/rad (0: the controller's model is exact).
        sole_thickness: Height of the sole boxes, m (the box lies above the contact plane).
        solref: MuJoCo contact ``solref`` (time constant s, damping ratio).
        integrator: ``"implicitfast"``, ``"euler"`` or ``"rk4"``.
    """

    timestep: float = 0.001
    friction: float = 1.0
    cone: str = "elliptic"
    condim: int = 3
    torsional_friction: float = 0.005
    torque_limit: float | None = None
    joint_damping: float = 0.0
    sole_thickness: float = 0.01
    solref: tuple[float, float] = field(default=(0.005, 1.0))
    integrator: str = "implicitfast"

    def __post_init__(self) -> None:
        if not self.timestep > 0:
            raise ValueError(f"timestep must be > 0 s, got {self.timestep}")
        if not self.friction > 0:
            raise ValueError(f"friction must be > 0, got {self.friction}")
        if self.cone not in CONE_TYPES:
            raise ValueError(f"cone must be one of {sorted(CONE_TYPES)}, got {self.cone!r}")
        if self.condim not in (3, 4, 6):
            raise ValueError(f"condim must be 3, 4 or 6, got {self.condim}")
        if self.torque_limit is not None and not self.torque_limit > 0:
            raise ValueError(f"torque_limit must be > 0 N m, got {self.torque_limit}")
        if self.joint_damping < 0:
            raise ValueError(f"joint_damping must be >= 0, got {self.joint_damping}")
        if not self.sole_thickness > 0:
            raise ValueError(f"sole_thickness must be > 0 m, got {self.sole_thickness}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(
                f"integrator must be one of {sorted(INTEGRATORS)}, got {self.integrator!r}"
            )


@dataclass(frozen=True)
class MujocoScene:
    """A compiled scene and the names needed to address its parts.

    Attributes:
        model: The compiled MuJoCo model.
        options: The options it was built with.
        joint_names: Controlled joints in config order (= actuator order).
        sole_sites: Site name per foot (at the sole-frame origin, same orientation).
        sole_geoms: Box geom name per foot.
        base_body: Name of the body carrying the free joint.
        geom_feet: The foot of each sole geom, by geom id.
        site_ids: Site id per foot.
    """

    model: mujoco.MjModel
    options: SceneOptions
    joint_names: tuple[str, ...]
    sole_sites: dict[str, str]
    sole_geoms: dict[str, str]
    base_body: str
    geom_feet: dict[int, str]
    site_ids: dict[str, int]


def build_mujoco_scene(
    description: RobotDescription,
    options: SceneOptions | None = None,
    visual_meshes: Sequence[VisualMesh] = (),
) -> MujocoScene:
    """Build the MuJoCo scene of a robot description.

    Args:
        description: The reduced robot (the same one the pinocchio model is built from).
        options: Physical options; defaults when None.
        visual_meshes: Meshes to show (:func:`wbc.robot.visuals.read_visual_meshes`), added
            as geoms that neither collide nor weigh: for a rendering scene, never the plant's.

    Returns:
        The compiled scene.
    """
    options = options or SceneOptions()
    config = description.config
    torque_limit = config.torque_limit if options.torque_limit is None else options.torque_limit
    spec = mujoco.MjSpec.from_string(description.urdf)
    spec.option.timestep = options.timestep
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    spec.option.cone = CONE_TYPES[options.cone]
    spec.option.integrator = INTEGRATORS[options.integrator]

    spec.body(config.base_link).add_freejoint(name="base")
    spec.worldbody.add_geom(
        name="ground",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 1.0],
        friction=[options.friction, options.torsional_friction, 0.0001],
        condim=options.condim,
        solref=list(options.solref),
    )
    sole_sites, sole_geoms = {}, {}
    for name, foot in config.feet.items():
        body = spec.body(foot.frame)
        half = [
            (foot.x[1] - foot.x[0]) / 2,
            (foot.y[1] - foot.y[0]) / 2,
            options.sole_thickness / 2,
        ]
        centre = [
            (foot.x[1] + foot.x[0]) / 2,
            (foot.y[1] + foot.y[0]) / 2,
            options.sole_thickness / 2,
        ]
        sole_geoms[name] = f"{name}_sole"
        sole_sites[name] = f"{name}_sole_site"
        body.add_geom(
            name=sole_geoms[name],
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=half,
            pos=centre,
            mass=0.0,
            friction=[options.friction, options.torsional_friction, 0.0001],
            condim=options.condim,
            solref=list(options.solref),
        )
        body.add_site(name=sole_sites[name], pos=[0.0, 0.0, 0.0])

    for joint in spec.joints:
        damping = 0.0 if joint.type == mujoco.mjtJoint.mjJNT_FREE else options.joint_damping
        joint.damping = [damping, 0.0, 0.0]
        joint.armature = 0.0
        joint.frictionloss = 0.0
    for joint_name in config.controlled_joints:
        spec.add_actuator(
            name=joint_name,
            target=joint_name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gainprm=[1.0] + [0.0] * 9,
            ctrlrange=[-torque_limit, torque_limit],
            ctrllimited=True,
        )
    if visual_meshes:
        spec.compiler.discardvisual = False  # the URDF default drops geoms that do not collide
    for k, visual in enumerate(visual_meshes):
        spec.add_mesh(
            name=f"visual_{k}",
            uservert=visual.vertices.ravel().tolist(),
            userface=visual.faces.ravel().tolist(),
        )
        spec.body(visual.link).add_geom(
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=f"visual_{k}",
            pos=list(visual.pos),
            quat=list(visual.quat),
            rgba=list(visual.rgba),
            contype=0,
            conaffinity=0,
            group=VISUAL_GROUP,
            mass=0.0,
        )
    model = spec.compile()
    return MujocoScene(
        model=model,
        options=options,
        joint_names=config.controlled_joints,
        sole_sites=sole_sites,
        sole_geoms=sole_geoms,
        base_body=config.base_link,
        geom_feet={
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, geom): name
            for name, geom in sole_geoms.items()
        },
        site_ids={
            name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
            for name, site in sole_sites.items()
        },
    )


def sole_wrenches(scene: MujocoScene, data: mujoco.MjData) -> dict[str, np.ndarray]:
    """Contact wrench that the ground exerts on each sole, from MuJoCo's contact forces.

    Args:
        scene: The scene.
        data: MuJoCo data after ``mj_step`` or ``mj_forward``.

    Returns:
        Per foot, ``(f, M)`` in the sole frame with ``M`` about the sole origin, shape (6,);
        zero for a foot not in contact.
    """
    model = scene.model
    totals = {name: np.zeros(6) for name in scene.sole_geoms}
    ncon = data.ncon
    if ncon == 0:
        return totals
    geom_to_foot = scene.geom_feet
    contacts = data.contact
    geom1, geom2 = contacts.geom1.tolist(), contacts.geom2.tolist()
    frames, positions = contacts.frame.tolist(), contacts.pos.tolist()
    # Per foot, in world axes: sum of forces, sum of (torques + pos x force).
    sums: dict[str, list[float]] = {}
    contact_force = np.zeros(6)
    for i in range(ncon):
        if geom1[i] in geom_to_foot:
            foot, sign = geom_to_foot[geom1[i]], -1.0
        elif geom2[i] in geom_to_foot:
            foot, sign = geom_to_foot[geom2[i]], 1.0
        else:
            continue
        mujoco.mj_contactForce(model, data, i, contact_force)
        f0, f1, f2, t0, t1, t2 = contact_force.tolist()
        # The rows of the contact frame are its axes in world coordinates: world = frame^T local.
        a0, a1, a2, b0, b1, b2, c0, c1, c2 = frames[i]
        fx = sign * (a0 * f0 + b0 * f1 + c0 * f2)
        fy = sign * (a1 * f0 + b1 * f1 + c1 * f2)
        fz = sign * (a2 * f0 + b2 * f1 + c2 * f2)
        px, py, pz = positions[i]
        acc = sums.setdefault(foot, [0.0] * 6)
        acc[0] += fx
        acc[1] += fy
        acc[2] += fz
        acc[3] += sign * (a0 * t0 + b0 * t1 + c0 * t2) + py * fz - pz * fy
        acc[4] += sign * (a1 * t0 + b1 * t1 + c1 * t2) + pz * fx - px * fz
        acc[5] += sign * (a2 * t0 + b2 * t1 + c2 * t2) + px * fy - py * fx
    for foot, acc in sums.items():
        sid = scene.site_ids[foot]
        rotation_t = data.site_xmat[sid].reshape(3, 3).T
        fx, fy, fz = acc[:3]
        ox, oy, oz = data.site_xpos[sid].tolist()
        # Moment about the sole origin: sum (pos - origin) x f + torques.
        moment = (
            acc[3] - (oy * fz - oz * fy),
            acc[4] - (oz * fx - ox * fz),
            acc[5] - (ox * fy - oy * fx),
        )
        total = totals[foot]
        total[:3] = rotation_t @ acc[:3]
        total[3:] = rotation_t @ moment
    return totals
