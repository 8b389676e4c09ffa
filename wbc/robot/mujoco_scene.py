"""The MuJoCo plant, built from the same reduced URDF as the pinocchio model.

The scene has a free joint on the base link, a ground plane, one box per sole whose bottom
face is exactly the foot's contact rectangle in the sole frame, torque motors on the
controlled joints and nothing else that collides. MuJoCo conventions hold inside this module
and :mod:`wbc.robot.bridge` only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import mujoco
import numpy as np

from wbc.robot.description import RobotDescription
from wbc.robot.model import GRAVITY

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
        solref: MuJoCo contact ``solref``: ``(time constant s, damping ratio)``, both > 0
            and the time constant at least two timesteps (MuJoCo would raise it to that),
            or ``(-stiffness, -damping)``, both < 0.
        integrator: ``"implicitfast"``, ``"euler"`` or ``"rk4"``.
        solimp: MuJoCo contact ``solimp``: ``(d_min, d_max, width m, midpoint, power)`` with
            ``0 < d_min <= d_max < 1``, ``width > 0``, ``0 < midpoint < 1``, ``power >= 1``
            (MuJoCo's default).
        impratio: Ratio of the frictional to the normal constraint impedance (> 0).
        armature: Reflected inertia per controlled joint, kg m^2 (None: the robot config's;
            a mapping replaces it, joints not listed get 0).
        frictionloss: Coulomb friction per controlled joint, N m (joints not listed: 0).
        damping: Viscous friction per controlled joint, N m s/rad, added to
            ``joint_damping`` (joints not listed: none).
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
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    impratio: float = 1.0
    armature: Mapping[str, float] | None = None
    frictionloss: Mapping[str, float] = field(default_factory=dict)
    damping: Mapping[str, float] = field(default_factory=dict)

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
        self._check_contact()
        for name in ("armature", "frictionloss", "damping"):
            for joint, value in (getattr(self, name) or {}).items():
                if not (math.isfinite(value) and value >= 0):
                    raise ValueError(f"{name} of {joint!r} must be >= 0, got {value}")

    def _check_contact(self) -> None:
        if len(self.solref) != 2 or not all(math.isfinite(v) for v in self.solref):
            raise ValueError(f"solref must be 2 finite numbers, got {self.solref}")
        timeconst, ratio = self.solref
        if timeconst > 0 and ratio > 0:
            if timeconst < 2 * self.timestep - 1e-12:
                raise ValueError(
                    f"solref time constant {timeconst} s is below two timesteps "
                    f"({2 * self.timestep} s): MuJoCo would raise it to that"
                )
        elif not (timeconst < 0 and ratio <= 0):
            raise ValueError(
                f"solref must be (time constant, damping ratio), both > 0, or (-stiffness, "
                f"-damping), both < 0; got {self.solref}"
            )
        if len(self.solimp) != 5 or not all(math.isfinite(v) for v in self.solimp):
            raise ValueError(f"solimp must be 5 finite numbers, got {self.solimp}")
        d_min, d_max, width, midpoint, power = self.solimp
        if not (0 < d_min <= d_max < 1 and width > 0 and 0 < midpoint < 1 and power >= 1):
            raise ValueError(
                "solimp must satisfy 0 < d_min <= d_max < 1, width > 0, 0 < midpoint < 1, "
                f"power >= 1; got {self.solimp}"
            )
        if not (math.isfinite(self.impratio) and self.impratio > 0):
            raise ValueError(f"impratio must be > 0, got {self.impratio}")
        if not (math.isfinite(self.torsional_friction) and self.torsional_friction >= 0):
            raise ValueError(f"torsional_friction must be >= 0 m, got {self.torsional_friction}")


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
    description: RobotDescription, options: SceneOptions | None = None
) -> MujocoScene:
    """Build the MuJoCo scene of a robot description.

    Args:
        description: The reduced robot (the same one the pinocchio model is built from).
        options: Physical options; defaults when None.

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
    spec.option.impratio = options.impratio

    spec.body(config.base_link).add_freejoint(name="base")
    spec.worldbody.add_geom(
        name="ground",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 1.0],
        friction=[options.friction, options.torsional_friction, 0.0001],
        condim=options.condim,
        solref=list(options.solref),
        solimp=list(options.solimp),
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
            solimp=list(options.solimp),
        )
        body.add_site(name=sole_sites[name], pos=[0.0, 0.0, 0.0])

    armature = config.armature if options.armature is None else options.armature
    for name, table in (
        ("armature", armature),
        ("frictionloss", options.frictionloss),
        ("damping", options.damping),
    ):
        unknown = sorted(set(table) - set(config.controlled_joints))
        if unknown:
            raise ValueError(f"{name}: {unknown[0]!r} is not a controlled joint")
    for joint in spec.joints:
        free = joint.type == mujoco.mjtJoint.mjJNT_FREE
        damping = 0.0 if free else options.joint_damping + options.damping.get(joint.name, 0.0)
        joint.damping = [damping, 0.0, 0.0]
        joint.armature = armature.get(joint.name, 0.0)
        joint.frictionloss = options.frictionloss.get(joint.name, 0.0)
    for joint_name in config.controlled_joints:
        spec.add_actuator(
            name=joint_name,
            target=joint_name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gainprm=[1.0] + [0.0] * 9,
            ctrlrange=[-torque_limit, torque_limit],
            ctrllimited=True,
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
