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
import pinocchio as pin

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
        sole_bodies: Per foot, the body its sole geom is attached to (MuJoCo merges the sole
            link into its parent).
    """

    model: mujoco.MjModel
    options: SceneOptions
    joint_names: tuple[str, ...]
    sole_sites: dict[str, str]
    sole_geoms: dict[str, str]
    base_body: str
    geom_feet: dict[int, str]
    site_ids: dict[str, int]
    sole_bodies: dict[str, int]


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
        sole_bodies={
            name: int(model.body_weldid[model.geom(geom).bodyid[0]])
            for name, geom in sole_geoms.items()
        },
    )


def sole_wrenches(scene: MujocoScene, data: mujoco.MjData) -> dict[str, np.ndarray]:
    """Contact wrench that the ground exerts on each sole, from MuJoCo's contact forces.

    ``mj_rnePostConstraint`` gives every body's external wrench ``cfrc_ext`` (torque about its
    tree's CoM, then force, world axes): contact forces and the perturbations
    ``xfrc_applied``. A sole's is that of its body (the only colliding geom there) less the
    body's perturbation, moved to the sole frame (pinocchio's ``SE3.actInv``).

    Args:
        scene: The scene.
        data: MuJoCo data after ``mj_step`` or ``mj_forward``.

    Returns:
        Per foot, ``(f, M)`` in the sole frame with ``M`` about the sole origin, shape (6,);
        zero for a foot not in contact.
    """
    mujoco.mj_rnePostConstraint(scene.model, data)
    totals = {}
    for name, body in scene.sole_bodies.items():
        centre = data.subtree_com[scene.model.body_rootid[body]]
        force, torque = data.cfrc_ext[body, 3:].copy(), data.cfrc_ext[body, :3].copy()
        push = data.xfrc_applied[body]
        if push.any():  # a perturbation at the body's CoM, moved to the tree's CoM
            force -= push[:3]
            torque -= push[3:] + np.cross(data.xipos[body] - centre, push[:3])
        site = scene.site_ids[name]
        sole = pin.SE3(data.site_xmat[site].reshape(3, 3), data.site_xpos[site] - centre)
        totals[name] = sole.actInv(pin.Force(force, torque)).vector
    return totals
