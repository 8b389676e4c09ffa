"""The interface of a contact: its force variables, their contact-stability set K, and the
maps every backend uses (the shape of TSID's contact classes).

A contact has ``size`` force variables ``f_k`` (6 for a flat foot: the whole wrench; 3 for a
point contact: a force). Its *generator* ``G_k`` (6 x size) gives the wrench they exert in
the contact frame, moments about the contact origin: ``w_k = G_k f_k``. The controllers
stack the variables of the active contacts and never look inside them: the momentum map,
the constrained motion and the torque map are all expressed through ``G_k``
(:mod:`wbc.contacts.stack`), and K through :meth:`Contact.worst_margin`,
:meth:`Contact.linearized` and :meth:`Contact.exact`. A new contact shape is a new subclass.
"""

from __future__ import annotations

import abc
import math
from typing import TYPE_CHECKING, ClassVar, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from wbc.parametrization import ContactParametrization

from wbc.exceptions import InvalidContactError

__all__ = [
    "Contact",
    "ExactConstraints",
    "ForceLimit",
    "LinearConstraints",
    "finite_coefficient",
    "friction_cone_rows",
    "friction_polygon_rows",
]


class LinearConstraints(NamedTuple):
    """Polytope ``C f <= b`` on force variables.

    Attributes:
        C: Constraint matrix, shape ``(m, size)``.
        b: Right-hand side, shape ``(m,)``.
    """

    C: np.ndarray
    b: np.ndarray


class ExactConstraints(NamedTuple):
    """K as linear rows plus second-order cones (Clarabel's convention ``s = b - A f``).

    ``f`` is in K iff ``G f <= h`` and, for each cone ``j`` of dimension ``d_j``, the slack
    ``s_j = b_soc[rows_j] - A_soc[rows_j] @ f`` satisfies ``s_j[0] >= ||s_j[1:]||``, the rows
    of cone ``j`` following those of cone ``j - 1``. With Clarabel: ``A = vstack(G, A_soc)``,
    ``b = hstack(h, b_soc)``, cones ``[NonnegativeConeT(len(h))] + [SecondOrderConeT(d_j)]``.

    Attributes:
        G: Linear rows, shape ``(m, size)``.
        h: Their right-hand side, shape ``(m,)``.
        A_soc: Cone rows, shape ``(sum d_j, size)``.
        b_soc: Cone offsets, shape ``(sum d_j,)``.
        cone_sizes: ``d_j`` of each cone.
    """

    G: np.ndarray
    h: np.ndarray
    A_soc: np.ndarray
    b_soc: np.ndarray
    cone_sizes: tuple[int, ...]


class ForceLimit(NamedTuple):
    """An upper bound on a contact's normal force at one instant, and how fast it moves: how
    a contact is released before it is removed, or loaded after it is added.

    Attributes:
        value: Largest normal force ``f_z`` the contact may carry, N.
        rate: Its time derivative, N/s.
    """

    value: float
    rate: float = 0.0


class Contact(abc.ABC):
    """A contact with the ground and its contact-stability set K.

    Subclasses are immutable and hashable (backends cache per set of contacts), set
    :attr:`size`, :attr:`mu` and :attr:`fz_min`, and implement the abstract methods. All
    force variables are in the contact frame (z normal to the ground, out of it).

    Attributes:
        size: Number of force variables.
        mu: Friction coefficient of the contact.
        fz_min: Smallest normal force K admits, N.
    """

    size: ClassVar[int]
    mu: float
    fz_min: float

    @property
    @abc.abstractmethod
    def generator(self) -> np.ndarray:
        """``G_k``: wrench ``(f, M about the origin)`` in the contact frame of unit force
        variables, shape (6, size), read-only."""

    @abc.abstractmethod
    def worst_margin(self, f: np.ndarray) -> float:
        """The most violated signed margin of one ``f`` (shape ``(size,)``) to the
        constraints of K: ``>= 0`` inside, negative outside, N or N m."""

    @abc.abstractmethod
    def linearized(self, n_facets: int = 12) -> LinearConstraints:
        """A polytope ``C f <= b`` *inscribed* in K (conservative), ``n_facets`` sides per
        friction disc."""

    @abc.abstractmethod
    def exact(self) -> ExactConstraints:
        """K exactly, as linear rows and second-order cones."""

    @abc.abstractmethod
    def nominal(self, fz: float) -> np.ndarray:
        """The force variables of a normal force ``fz`` (N) at the contact's centre, with no
        tangential force or torsion, shape ``(size,)``."""

    def from_wrench(self, wrench: np.ndarray) -> np.ndarray:
        """The force variables closest to a 6D wrench of the contact frame (a measurement):
        ``G_k^+ w``, shape ``(size,)``."""
        return np.linalg.lstsq(self.generator, wrench, rcond=None)[0]

    def restrict(
        self, jacobian: np.ndarray, jdot_v: np.ndarray, a_k: np.ndarray, a_k_dot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The contact frame's kinematics seen by the force variables: ``(G^T J, G^T J_dot v,
        A_k G, A_k_dot G)``, from the frame's 6D Jacobian (6, nv), ``J_dot v`` (6,) and the
        wrench-to-momentum map ``A_k`` of eq. 16 and its derivative (6, 6)."""
        g = self.generator
        return g.T @ jacobian, g.T @ jdot_v, a_k @ g, a_k_dot @ g

    def normal_force(self, f: np.ndarray) -> float:
        """The normal force ``f_z`` of the force variables ``f``, N."""
        return float(self.generator[2] @ f)

    def violation(self, f: np.ndarray) -> float:
        """How far ``f`` is outside K: ``max(0, -worst_margin(f))``, N or N m."""
        return max(0.0, -self.worst_margin(f))

    def parametrization(self, tangential: str = "paper") -> ContactParametrization:
        """The map ``f = phi(xi)`` onto K of this contact (the jerk backend's).

        Raises:
            NotImplementedError: This contact shape has no parametrisation.
        """
        raise NotImplementedError(f"{type(self).__name__} has no wrench parametrisation")


def finite_coefficient(owner: str, name: str, value: object) -> float:
    """``value`` as a finite float, or :class:`InvalidContactError` naming ``owner.name``."""
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidContactError(f"{owner}.{name} must be a real number, got {value!r}") from None
    if not math.isfinite(out):
        raise InvalidContactError(f"{owner}.{name} must be finite, got {out}")
    return out


def friction_polygon_rows(mu: float, n_facets: int) -> np.ndarray:
    """The ``n_facets``-gon inscribed in the friction disc ``||(f_x, f_y)|| <= mu f_z``, as
    rows on ``(f_x, f_y, f_z)`` (``row @ f <= 0``), shape ``(n_facets, 3)``.

    The polygon's vertices are at the angles ``2 pi k / n_facets`` (one on the +x axis); facet
    ``k`` is ``cos(a_k) f_x + sin(a_k) f_y - mu cos(pi / n_facets) f_z <= 0`` with
    ``a_k = (2 k + 1) pi / n_facets``. Every point of the polygon is in the exact cone; the
    largest radial gap is ``1 - cos(pi / n_facets)`` of ``mu f_z`` (mid-facet).

    Raises:
        ValueError: ``n_facets`` is not an integer >= 3.
    """
    if isinstance(n_facets, bool) or not isinstance(n_facets, int | np.integer) or n_facets < 3:
        raise ValueError(f"n_facets must be an integer >= 3, got {n_facets!r}")
    n = int(n_facets)
    angles = (2.0 * np.arange(n) + 1.0) * np.pi / n
    rows = np.empty((n, 3))
    rows[:, 0] = np.cos(angles)
    rows[:, 1] = np.sin(angles)
    rows[:, 2] = -mu * np.cos(np.pi / n)
    return rows


def friction_cone_rows(mu: float) -> np.ndarray:
    """The friction cone as Clarabel's cone rows on ``(f_x, f_y, f_z)``: ``s = -rows @ f =
    (mu f_z, f_x, f_y)`` in SOC(3), i.e. ``||(f_x, f_y)|| <= mu f_z``, shape (3, 3)."""
    return -np.array([[0.0, 0.0, mu], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
