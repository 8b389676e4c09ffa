"""Model errors: the controller's pinocchio model is not the MuJoCo plant.

Both models are normally built from one reduced URDF (:mod:`wbc.robot.description`), so a
controller knows its plant exactly. A :class:`ModelError` changes that, in one of two places:

* the **controller's description** (:meth:`ModelError.controller_description`): every link's
  mass and inertia scaled by ``mass_scale`` (centres of mass kept), and per-link random
  perturbations of the mass, the centre of mass and the inertia (:class:`LinkPerturbation`),
  drawn from a seed;
* the **plant's description** (:meth:`ModelError.plant_description`): a point-mass
  :class:`Payload` on a named link, which the controller does not know.

``dynamics_scale`` is the public reference implementation's robustness test: it multiplies
the controller's mass matrix ``M`` and bias forces ``h`` (and the total mass, which that code
reads as ``M[0, 0]``), nothing else (:class:`ScaledDynamics`). A ``mass_scale`` of the same
value scales the same ``M``, ``h`` and mass, and the centroidal momentum as well: ``M`` and
``h`` are linear in the links' inertial parameters.

Inertias stay physically valid by construction. A link's rotational inertia about its centre of
mass is ``I = tr(S) 1 - S``, with ``S`` its second moment of mass (``S = sum m r r^T``):
``I`` is a valid inertia (positive definite, each principal moment at most the sum of the
other two) exactly when ``S`` is positive definite. The perturbation multiplies the principal
values of ``S`` by log-normal factors, which keeps them positive.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from wbc.robot.description import RobotDescription, rpy_to_matrix

if TYPE_CHECKING:
    from wbc.robot.model import RobotModel, RobotState

__all__ = [
    "InertialParameters",
    "LinkPerturbation",
    "ModelError",
    "Payload",
    "ScaledDynamics",
    "is_physical_inertia",
    "link_inertials",
    "perturb_inertial",
]


class InertialParameters(NamedTuple):
    """The inertial parameters of one link, in the link frame.

    Attributes:
        mass: kg.
        com: Centre of mass, m, shape (3,).
        inertia: Rotational inertia about the centre of mass, link axes, kg m^2, (3, 3).
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray


def is_physical_inertia(inertia: np.ndarray, tolerance: float = 1e-12) -> bool:
    """Whether ``inertia`` (3, 3) can be a rigid body's inertia about its centre of mass:
    symmetric, positive definite, and each principal moment at most the sum of the other two
    (to ``tolerance``, kg m^2)."""
    inertia = np.asarray(inertia, dtype=float)
    if inertia.shape != (3, 3) or not np.allclose(inertia, inertia.T, atol=tolerance):
        return False
    moments = np.linalg.eigvalsh(inertia)
    return bool(moments[0] > 0 and moments[0] + moments[1] >= moments[2] - tolerance)


@dataclass(frozen=True)
class LinkPerturbation:
    """Random errors of every link's inertial parameters in the controller's model.

    Per link with a mass, seven standard normal numbers are drawn in the URDF's link order
    (always seven, so that changing one standard deviation leaves the others' draws alone):
    the mass is multiplied by ``exp(mass_std e)``, the centre of mass moved by ``com_std e``
    along each link axis, and each principal second moment of mass multiplied by
    ``exp(inertia_std e)`` (principal axes kept). A log-normal factor has a relative standard
    deviation close to its ``std`` for small values and is always positive.

    Attributes:
        mass_std: Relative standard deviation of the masses (0.05: about 5 %).
        com_std: Standard deviation of each centre-of-mass coordinate, m.
        inertia_std: Relative standard deviation of the principal second moments.
        seed: Seed of the draws.
    """

    mass_std: float = 0.0
    com_std: float = 0.0
    inertia_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("mass_std", "com_std", "inertia_std"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")

    @property
    def active(self) -> bool:
        return bool(self.mass_std or self.com_std or self.inertia_std)


@dataclass(frozen=True)
class Payload:
    """A point mass rigidly attached to a link of the plant, unknown to the controller.

    Attributes:
        link: URDF link it is attached to.
        mass: kg (> 0).
        position: Where, in the link frame, m, shape (3,).
    """

    link: str
    mass: float
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise ValueError(f"payload mass must be > 0 kg, got {self.mass}")
        if len(self.position) != 3 or not np.all(np.isfinite(self.position)):
            raise ValueError(f"payload position must be 3 finite numbers, got {self.position}")


@dataclass(frozen=True)
class ModelError:
    """How the controller's model and the plant differ (every default: not at all).

    Attributes:
        mass_scale: Every link's mass and inertia in the controller's model times this.
        links: Random per-link errors of the controller's model.
        dynamics_scale: The controller's ``M``, ``h`` and total mass times this (the public
            reference implementation's robustness test; 1.05 there).
        payload: A mass added to the plant only.
    """

    mass_scale: float = 1.0
    links: LinkPerturbation = field(default_factory=LinkPerturbation)
    dynamics_scale: float = 1.0
    payload: Payload | None = None

    def __post_init__(self) -> None:
        for name in ("mass_scale", "dynamics_scale"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value}")

    @property
    def changes_controller_description(self) -> bool:
        return self.mass_scale != 1.0 or self.links.active

    def controller_description(self, description: RobotDescription) -> RobotDescription:
        """The description the controller's model is built from: ``description`` itself when
        neither ``mass_scale`` nor ``links`` changes it."""
        if not self.changes_controller_description:
            return description
        rng = np.random.default_rng(self.links.seed)
        perturbed = {}
        for link, inertial in link_inertials(description.urdf).items():
            draws = rng.standard_normal(7)  # drawn for every link, massless or not
            if inertial.mass > 0:
                if self.links.active:
                    inertial = perturb_inertial(inertial, self.links, draws)
                perturbed[link] = _scaled(inertial, self.mass_scale)
        return replace(description, urdf=_with_inertials(description.urdf, perturbed))

    def plant_description(self, description: RobotDescription) -> RobotDescription:
        """The description MuJoCo builds the plant from: ``description`` with the payload."""
        if self.payload is None:
            return description
        inertials = link_inertials(description.urdf)
        if self.payload.link not in _link_names(description.urdf):
            raise ValueError(f"payload link {self.payload.link!r} is not a link of the robot")
        empty = InertialParameters(0.0, np.zeros(3), np.zeros((3, 3)))
        combined = _with_point_mass(inertials.get(self.payload.link, empty), self.payload)
        return replace(
            description, urdf=_with_inertials(description.urdf, {self.payload.link: combined})
        )


def perturb_inertial(
    inertial: InertialParameters, perturbation: LinkPerturbation, draws: np.ndarray
) -> InertialParameters:
    """One link's inertial parameters perturbed by seven standard normal ``draws`` (mass,
    centre of mass x y z, the three principal second moments; see :class:`LinkPerturbation`).

    Raises:
        ValueError: The link's nominal inertia is not physically valid (its second moment of
            mass is not positive definite), so no perturbation can keep it valid.
    """
    mass = inertial.mass * float(np.exp(perturbation.mass_std * draws[0]))
    com = inertial.com + perturbation.com_std * draws[1:4]
    second = second_moment(inertial.inertia)
    values, axes = np.linalg.eigh(second)
    if values[0] <= 0:
        raise ValueError(
            "a link's nominal inertia is not physically valid (principal moments "
            f"{np.linalg.eigvalsh(inertial.inertia)}); it cannot be perturbed"
        )
    values = values * np.exp(perturbation.inertia_std * draws[4:7]) * (mass / inertial.mass)
    return InertialParameters(mass, com, inertia_from_second_moment((axes * values) @ axes.T))


def second_moment(inertia: np.ndarray) -> np.ndarray:
    """``S = tr(I)/2 1 - I``: the second moment of mass ``sum m r r^T`` of a body whose
    rotational inertia about the same point is ``I``, kg m^2, shape (3, 3)."""
    return 0.5 * np.trace(inertia) * np.eye(3) - inertia


def inertia_from_second_moment(second: np.ndarray) -> np.ndarray:
    """The inverse of :func:`second_moment`: ``I = tr(S) 1 - S``, kg m^2, shape (3, 3)."""
    return np.trace(second) * np.eye(3) - second


def _scaled(inertial: InertialParameters, scale: float) -> InertialParameters:
    return InertialParameters(inertial.mass * scale, inertial.com, inertial.inertia * scale)


def _with_point_mass(inertial: InertialParameters, payload: Payload) -> InertialParameters:
    """A link's inertial parameters with a point mass added (parallel-axis theorem)."""
    position = np.asarray(payload.position, dtype=float)
    mass = inertial.mass + payload.mass
    com = (inertial.mass * inertial.com + payload.mass * position) / mass
    inertia = np.zeros((3, 3))
    for part_mass, part_com, part_inertia in (
        (inertial.mass, inertial.com, inertial.inertia),
        (payload.mass, position, np.zeros((3, 3))),
    ):
        offset = part_com - com
        inertia += part_inertia + part_mass * (
            offset @ offset * np.eye(3) - np.outer(offset, offset)
        )
    return InertialParameters(mass, com, inertia)


def _link_names(urdf: str) -> set[str]:
    return {link.get("name") for link in ET.fromstring(urdf).iter("link")}


def link_inertials(urdf: str) -> dict[str, InertialParameters]:
    """The inertial parameters of every link of ``urdf`` that has an ``<inertial>`` element,
    in document order (the inertia rotated from the ``<inertial>`` origin into link axes)."""
    out = {}
    for link in ET.fromstring(urdf).iter("link"):
        element = link.find("inertial")
        if element is None:
            continue
        origin = element.find("origin")
        xyz = _floats(origin, "xyz") if origin is not None else np.zeros(3)
        rpy = _floats(origin, "rpy") if origin is not None else np.zeros(3)
        mass_element = element.find("mass")
        mass = float(mass_element.get("value", "0")) if mass_element is not None else 0.0
        tensor = element.find("inertia")
        inertia = np.zeros((3, 3))
        if tensor is not None:
            get = {k: float(tensor.get(k, "0")) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")}
            inertia = np.array(
                [
                    [get["ixx"], get["ixy"], get["ixz"]],
                    [get["ixy"], get["iyy"], get["iyz"]],
                    [get["ixz"], get["iyz"], get["izz"]],
                ]
            )
        rotation = rpy_to_matrix(rpy)
        out[link.get("name")] = InertialParameters(mass, xyz, rotation @ inertia @ rotation.T)
    return out


def _floats(element: ET.Element, key: str) -> np.ndarray:
    return np.array([float(v) for v in element.get(key, "0 0 0").split()])


def _with_inertials(urdf: str, inertials: Mapping[str, InertialParameters]) -> str:
    """``urdf`` with the ``<inertial>`` of the given links replaced (link axes, no rotation)."""
    root = ET.fromstring(urdf)
    for link in root.iter("link"):
        name = link.get("name")
        if name not in inertials:
            continue
        mass, com, inertia = inertials[name]
        for old in link.findall("inertial"):
            link.remove(old)
        element = ET.SubElement(link, "inertial")
        ET.SubElement(
            element, "origin", xyz=" ".join(repr(float(c)) for c in com), rpy="0.0 0.0 0.0"
        )
        ET.SubElement(element, "mass", value=repr(float(mass)))
        ET.SubElement(
            element,
            "inertia",
            **{
                key: repr(float(inertia[i, j]))
                for key, (i, j) in {
                    "ixx": (0, 0),
                    "iyy": (1, 1),
                    "izz": (2, 2),
                    "ixy": (0, 1),
                    "ixz": (0, 2),
                    "iyz": (1, 2),
                }.items()
            },
        )
    return ET.tostring(root, encoding="unicode")


class ScaledDynamics:
    """The controller's model with its mass matrix, bias forces and total mass scaled.

    The public reference implementation's robustness test (``robustnessFactor``, 1.05 there):
    it multiplies ``M`` and ``h`` and then reads the total mass as ``M[0, 0]``, so the gravity
    wrench and the momentum references scale too. The kinematics, the centre of mass and the
    centroidal momentum are the model's. Every attribute other than :attr:`mass` and
    :meth:`snapshot` is the wrapped model's.

    Args:
        model: The controller's model.
        factor: The scale, > 0.
    """

    def __init__(self, model: RobotModel, factor: float) -> None:
        if not (np.isfinite(factor) and factor > 0):
            raise ValueError(f"dynamics scale must be > 0, got {factor}")
        self.unscaled = model
        self.factor = float(factor)
        self.mass = self.factor * model.mass

    def snapshot(self, q: np.ndarray, v: np.ndarray, feet: Any = None) -> RobotState:
        """:meth:`RobotModel.snapshot` with ``mass_matrix``, ``bias`` and ``mass`` scaled."""
        state = self.unscaled.snapshot(q, v, feet)
        return state._replace(
            mass_matrix=self.factor * state.mass_matrix,
            bias=self.factor * state.bias,
            mass=self.mass,
        )

    def __getattr__(self, name: str) -> Any:
        if name == "unscaled":  # not set yet (a copy being made)
            raise AttributeError(name)
        return getattr(self.unscaled, name)
