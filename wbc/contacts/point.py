"""A point contact with Coulomb friction: three force variables, no moment.

For a hand on a table, a knee, or a robot whose feet are (approximately) points. The set K::

    f_z >= fz_min                     (normal)
    sqrt(f_x^2 + f_y^2) <= mu f_z     (friction)

in the contact frame (z normal to the surface, out of it). The generator is ``[1_3; 0]``: the
force acts at the frame's origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from wbc.contacts.base import (
    Contact,
    ExactConstraints,
    LinearConstraints,
    finite_coefficient,
    friction_cone_rows,
    friction_polygon_rows,
)
from wbc.exceptions import InvalidContactError

if TYPE_CHECKING:
    from wbc.parametrization import ContactParametrization

__all__ = ["PointContact"]

_GENERATOR = np.vstack((np.eye(3), np.zeros((3, 3))))
_GENERATOR.setflags(write=False)


@dataclass(frozen=True, kw_only=True)
class PointContact(Contact):
    """A frictional point contact.

    Args:
        mu: Friction coefficient (> 0).
        fz_min: Minimum normal force (>= 0), N.

    Raises:
        InvalidContactError: A value is not finite or out of range; the message names it.
    """

    size: ClassVar[int] = 3
    mu: float = 1.0 / 3.0
    fz_min: float = 10.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        mu = finite_coefficient(owner, "mu", self.mu)
        if mu <= 0.0:
            raise InvalidContactError(f"{owner}.mu must be > 0, got {mu}")
        fz_min = finite_coefficient(owner, "fz_min", self.fz_min)
        if fz_min < 0.0:
            raise InvalidContactError(f"{owner}.fz_min must be >= 0, got {fz_min}")
        object.__setattr__(self, "mu", mu)
        object.__setattr__(self, "fz_min", fz_min)

    @property
    def generator(self) -> np.ndarray:
        """``[1_3; 0]``, shape (6, 3)."""
        return _GENERATOR

    def worst_margin(self, f: np.ndarray) -> float:
        """``min(f_z - fz_min, mu f_z - ||(f_x, f_y)||)``, N."""
        fx, fy, fz = (float(v) for v in f)
        return min(fz - self.fz_min, self.mu * fz - math.hypot(fx, fy))

    def linearized(self, n_facets: int = 12) -> LinearConstraints:
        """``n_facets`` friction rows (:func:`wbc.contacts.base.friction_polygon_rows`), then
        the normal row."""
        rows = np.vstack((friction_polygon_rows(self.mu, n_facets), [0.0, 0.0, -1.0]))
        bound = np.zeros(n_facets + 1)
        bound[-1] = -self.fz_min
        return LinearConstraints(C=rows, b=bound)

    def exact(self) -> ExactConstraints:
        """The normal row and one SOC(3) cone ``(mu f_z, f_x, f_y)``."""
        return ExactConstraints(
            G=np.array([[0.0, 0.0, -1.0]]),
            h=np.array([-self.fz_min]),
            A_soc=friction_cone_rows(self.mu),
            b_soc=np.zeros(3),
            cone_sizes=(3,),
        )

    def nominal(self, fz: float) -> np.ndarray:
        """``(0, 0, fz)``."""
        return np.array([0.0, 0.0, fz])

    def from_wrench(self, wrench: np.ndarray) -> np.ndarray:
        """The force of the wrench (its moment is dropped), shape (3,)."""
        return np.asarray(wrench[:3], dtype=float)

    def normal_force(self, f: np.ndarray) -> float:
        """``f_z``, N."""
        return float(f[2])

    def parametrization(self, tangential: str = "paper") -> ContactParametrization:
        """``f = (mu F T(xi_1, xi_2), F)``, ``F = exp(xi_3) + fz_min``
        (:class:`wbc.parametrization.PointParametrization`)."""
        from wbc.parametrization import PointParametrization

        return PointParametrization(self, tangential)
