"""Rectangular planar contacts and their contact-stability set K.

A :class:`RectangularContact` describes one flat foot (sole) in contact with flat ground and the
set K of wrenches it can transmit without slipping, tipping or twisting (eq. 5a-5e of Gazar et
al., *Jerk Control of Floating Base Systems with Contact-Stable Parametrised Force Feedback*),
written with the physical centre-of-pressure convention used everywhere in wbc.

Conventions:

* A wrench is ``w = (f_x, f_y, f_z, M_x, M_y, M_z)``, shape ``(6,)`` (or ``(N, 6)`` for a batch),
  expressed in the sole (contact) frame; moments are taken about the sole-frame origin; the
  z axis is normal to the ground and points out of the ground into the foot. Units: N, N m.
* A point force ``F`` applied at the point ``p`` of the sole (``p_z = 0``) gives ``M = p x F``,
  hence ``M_x = p_y F_z`` and ``M_y = -p_x F_z``: the centre of pressure is
  ``CoP_x = -M_y / f_z``, ``CoP_y = M_x / f_z``.

The set K (closed version of eq. 5a-5e)::

    f_z >= fz_min                                   (normal)
    sqrt(f_x^2 + f_y^2) <= mu f_z                   (friction)
    x_min f_z <= -M_y <= x_max f_z                  (cop_x_min, cop_x_max)
    y_min f_z <=  M_x <= y_max f_z                  (cop_y_min, cop_y_max)
    |M_z| <= mu_z f_z                               (torsion_pos, torsion_neg)

Three descriptions of K are provided: signed :meth:`RectangularContact.margins`, a polytope
:meth:`RectangularContact.linearized` that is *inscribed* in K (conservative: the friction disc
is replaced by an inscribed regular polygon), and :meth:`RectangularContact.exact` (linear rows
plus one second-order cone, in the form Clarabel takes directly).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, NamedTuple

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

__all__ = ["N_LINEAR_ROWS_EXTRA", "RectangularContact", "WrenchMargins"]

_IDENTITY6 = np.eye(6)
_IDENTITY6.setflags(write=False)

#: Rows of :meth:`RectangularContact.linearized` besides the friction facets:
#: 1 normal, 4 CoP, 2 torsion.
N_LINEAR_ROWS_EXTRA = 7


class WrenchMargins(NamedTuple):
    """Signed margins of a wrench to each constraint of K (``>= 0`` inside, ``< 0`` violated).

    Every field is a float for a single wrench, or an array of shape ``(N,)`` for a batch.

    Attributes:
        normal: ``f_z - fz_min``, N.
        friction: ``mu f_z - ||(f_x, f_y)||``, N.
        cop_x_min: ``-M_y - x_min f_z``, N m (CoP not behind the heel).
        cop_x_max: ``x_max f_z + M_y``, N m (CoP not beyond the toe).
        cop_y_min: ``M_x - y_min f_z``, N m.
        cop_y_max: ``y_max f_z - M_x``, N m.
        torsion_pos: ``mu_z f_z - M_z``, N m.
        torsion_neg: ``mu_z f_z + M_z``, N m.
    """

    normal: float | np.ndarray
    friction: float | np.ndarray
    cop_x_min: float | np.ndarray
    cop_x_max: float | np.ndarray
    cop_y_min: float | np.ndarray
    cop_y_max: float | np.ndarray
    torsion_pos: float | np.ndarray
    torsion_neg: float | np.ndarray

    def as_array(self) -> np.ndarray:
        """Margins stacked on the last axis, in field order: shape ``(8,)`` or ``(N, 8)``."""
        return np.stack(np.broadcast_arrays(*self), axis=-1)

    def worst(self) -> float | np.ndarray:
        """Smallest margin (the most violated constraint): float or shape ``(N,)``."""
        return np.min(self.as_array(), axis=-1)


def _as_wrench(w: np.ndarray | Sequence[float]) -> np.ndarray:
    arr = np.asarray(w, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] != 6:
        raise ValueError(f"a wrench must have shape (6,) or (N, 6), got {arr.shape}")
    return arr


def _interval(owner: str, name: str, value: object) -> tuple[float, float]:
    try:
        lo_raw, hi_raw = value  # type: ignore[misc]
    except (TypeError, ValueError):
        raise InvalidContactError(
            f"{owner}.{name} must be a pair ({name}_min, {name}_max), got {value!r}"
        ) from None
    lo = finite_coefficient(owner, f"{name}[0] ({name}_min)", lo_raw)
    hi = finite_coefficient(owner, f"{name}[1] ({name}_max)", hi_raw)
    if not lo < hi:
        raise InvalidContactError(
            f"{owner}.{name}: {name}_min must be < {name}_max, got ({lo}, {hi})"
        )
    return lo, hi


@dataclass(frozen=True, kw_only=True)
class RectangularContact(Contact):
    """A flat rectangular contact (foot sole) and its contact-stability set K.

    Its force variables are the whole wrench ``(f_x, f_y, f_z, M_x, M_y, M_z)`` in the sole
    frame (:attr:`generator` is the identity).

    Defaults are those of the iCub reference implementation (iCubGazeboV2_5).

    Args:
        mu: Static friction coefficient ``mu_c`` (> 0), dimensionless.
        mu_z: Torsional friction coefficient (>= 0), m (``|M_z| <= mu_z f_z``).
        fz_min: Minimum normal force (>= 0), N.
        x: ``(x_min, x_max)`` of the sole rectangle in the sole frame, m, ``x_min < x_max``.
        y: ``(y_min, y_max)`` of the sole rectangle in the sole frame, m, ``y_min < y_max``.

    Raises:
        InvalidContactError: If a value is not a finite real number or is physically
            impossible; the message names the field.
    """

    size: ClassVar[int] = 6
    mu: float = 1.0 / 3.0
    mu_z: float = 1.0 / 75.0
    fz_min: float = 10.0
    x: tuple[float, float] = (-0.07, 0.12)
    y: tuple[float, float] = (-0.045, 0.045)

    def __post_init__(self) -> None:
        owner = type(self).__name__
        mu = finite_coefficient(owner, "mu", self.mu)
        if mu <= 0.0:
            raise InvalidContactError(f"{owner}.mu must be > 0, got {mu}")
        mu_z = finite_coefficient(owner, "mu_z", self.mu_z)
        if mu_z < 0.0:
            raise InvalidContactError(f"{owner}.mu_z must be >= 0, got {mu_z}")
        fz_min = finite_coefficient(owner, "fz_min", self.fz_min)
        if fz_min < 0.0:
            raise InvalidContactError(f"{owner}.fz_min must be >= 0, got {fz_min}")
        object.__setattr__(self, "mu", mu)
        object.__setattr__(self, "mu_z", mu_z)
        object.__setattr__(self, "fz_min", fz_min)
        object.__setattr__(self, "x", _interval(owner, "x", self.x))
        object.__setattr__(self, "y", _interval(owner, "y", self.y))

    # ------------------------------------------------------------------ the Contact interface
    @property
    def generator(self) -> np.ndarray:
        """The identity: the force variables are the sole wrench, shape (6, 6)."""
        return _IDENTITY6

    def from_wrench(self, wrench: np.ndarray) -> np.ndarray:
        """The wrench itself (as float64), shape (6,)."""
        return np.asarray(wrench, dtype=float)

    def restrict(
        self, jacobian: np.ndarray, jdot_v: np.ndarray, a_k: np.ndarray, a_k_dot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The frame's kinematics unchanged (the generator is the identity)."""
        return jacobian, jdot_v, a_k, a_k_dot

    def normal_force(self, f: np.ndarray) -> float:
        """``f_z``, N."""
        return float(f[2])

    def nominal(self, fz: float) -> np.ndarray:
        """``fz`` (N) at the centre of the rectangle: ``(0, 0, fz, delta_y0 fz,
        -delta_x0 fz, 0)``."""
        return np.array([0.0, 0.0, fz, self.delta_y0 * fz, -self.delta_x0 * fz, 0.0])

    def parametrization(self, tangential: str = "paper") -> ContactParametrization:
        """``phi`` of Lemma 1 onto this K
        (:class:`wbc.parametrization.RectangularParametrization`)."""
        from wbc.parametrization import RectangularParametrization

        return RectangularParametrization(self, tangential)

    # ------------------------------------------------------------------ geometry
    @property
    def delta_x(self) -> float:
        """Half length of the sole, ``(x_max - x_min) / 2``, m."""
        return 0.5 * (self.x[1] - self.x[0])

    @property
    def delta_x0(self) -> float:
        """x of the sole-rectangle centre, ``(x_max + x_min) / 2``, m."""
        return 0.5 * (self.x[1] + self.x[0])

    @property
    def delta_y(self) -> float:
        """Half width of the sole, ``(y_max - y_min) / 2``, m."""
        return 0.5 * (self.y[1] - self.y[0])

    @property
    def delta_y0(self) -> float:
        """y of the sole-rectangle centre, ``(y_max + y_min) / 2``, m."""
        return 0.5 * (self.y[1] + self.y[0])

    # ------------------------------------------------------------------ membership
    def margins(self, w: np.ndarray | Sequence[float]) -> WrenchMargins:
        """Signed margins of ``w`` to every constraint of K.

        Args:
            w: Wrench ``(f_x, f_y, f_z, M_x, M_y, M_z)``, shape ``(6,)`` or ``(N, 6)``, N and N m.

        Returns:
            :class:`WrenchMargins`, in N (normal, friction) and N m (CoP, torsion); fields are
            floats for one wrench, arrays of shape ``(N,)`` for a batch.
        """
        arr = _as_wrench(w)
        fx, fy, fz, mx, my, mz = (arr[..., i] for i in range(6))
        out = WrenchMargins(
            normal=fz - self.fz_min,
            friction=self.mu * fz - np.hypot(fx, fy),
            cop_x_min=-my - self.x[0] * fz,
            cop_x_max=self.x[1] * fz + my,
            cop_y_min=mx - self.y[0] * fz,
            cop_y_max=self.y[1] * fz - mx,
            torsion_pos=self.mu_z * fz - mz,
            torsion_neg=self.mu_z * fz + mz,
        )
        if arr.ndim == 1:
            return WrenchMargins(*(float(m) for m in out))
        return out

    def worst_margin(self, w: np.ndarray | Sequence[float]) -> float:
        """Smallest margin of one wrench, ``margins(w).worst()`` in plain float arithmetic.

        The fast path for a single wrench (no intermediate arrays); negative outside K.

        Args:
            w: Wrench ``(f_x, f_y, f_z, M_x, M_y, M_z)``, shape ``(6,)``, N and N m.

        Returns:
            The most violated margin, N or N m (see :meth:`margins`).

        Raises:
            ValueError: If ``w`` is not a single wrench of shape ``(6,)``.
        """
        arr = np.asarray(w, dtype=float)
        if arr.shape != (6,):
            raise ValueError(f"a single wrench must have shape (6,), got {arr.shape}")
        fx, fy, fz, mx, my, mz = arr.tolist()
        (x_min, x_max), (y_min, y_max), mu_z = self.x, self.y, self.mu_z
        return min(
            fz - self.fz_min,
            self.mu * fz - math.hypot(fx, fy),
            -my - x_min * fz,
            x_max * fz + my,
            mx - y_min * fz,
            y_max * fz - mx,
            mu_z * fz - mz,
            mu_z * fz + mz,
        )

    def contains(self, w: np.ndarray | Sequence[float], tol: float = 1e-9) -> bool | np.ndarray:
        """Whether ``w`` lies in the closed set K, up to a relative tolerance.

        Every margin ``m`` (see :meth:`margins`) must satisfy ``m >= -tol * max(1, |f_z|)``,
        i.e. ``tol`` is in N per N of normal force (K is a cone: its constraints scale with
        ``f_z``, so a relative tolerance accepts round-off on large wrenches).

        Args:
            w: Wrench, shape ``(6,)`` or ``(N, 6)``.
            tol: Relative tolerance (>= 0), dimensionless.

        Returns:
            ``bool`` for one wrench, boolean array of shape ``(N,)`` for a batch.
        """
        arr = _as_wrench(w)
        if arr.ndim == 1:
            return self.worst_margin(arr) >= -tol * max(1.0, abs(float(arr[2])))
        worst = self.margins(arr).worst()
        scale = np.maximum(1.0, np.abs(arr[..., 2]))
        inside = np.asarray(worst) >= -tol * scale
        return bool(inside) if arr.ndim == 1 else inside

    def cop(self, w: np.ndarray | Sequence[float]) -> np.ndarray:
        """Centre of pressure ``(-M_y / f_z, M_x / f_z)`` in the sole frame.

        Args:
            w: Wrench, shape ``(6,)`` or ``(N, 6)``.

        Returns:
            CoP in m, shape ``(2,)`` or ``(N, 2)``; NaN where ``f_z <= 0`` (undefined).
        """
        arr = _as_wrench(w)
        fz = arr[..., 2]
        num = np.stack((-arr[..., 4], arr[..., 3]), axis=-1)
        den = np.where(fz > 0.0, fz, np.nan)[..., None]
        return num / den

    def friction_use(self, w: np.ndarray | Sequence[float]) -> float | np.ndarray:
        """Fraction of the friction cone used, ``||(f_x, f_y)|| / (mu f_z)`` (<= 1 inside K).

        Args:
            w: Wrench, shape ``(6,)`` or ``(N, 6)``.

        Returns:
            Dimensionless float, or array of shape ``(N,)``; NaN where ``f_z <= 0``.
        """
        arr = _as_wrench(w)
        if arr.ndim == 1:
            fx, fy, fz = arr[:3].tolist()
            return math.hypot(fx, fy) / (self.mu * fz) if fz > 0.0 else math.nan
        fz = arr[..., 2]
        den = np.where(fz > 0.0, self.mu * fz, np.nan)
        return np.hypot(arr[..., 0], arr[..., 1]) / den

    # ------------------------------------------------------------------ constraint forms
    def _extra_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """The 7 non-friction rows ``G w <= h``: normal, cop x min/max, cop y min/max, torsion."""
        (xmin, xmax), (ymin, ymax), muz = self.x, self.y, self.mu_z
        G = np.array(
            [
                [0.0, 0.0, -1.0, 0.0, 0.0, 0.0],  # -f_z <= -fz_min
                [0.0, 0.0, xmin, 0.0, 1.0, 0.0],  # x_min f_z + M_y <= 0
                [0.0, 0.0, -xmax, 0.0, -1.0, 0.0],  # -M_y - x_max f_z <= 0
                [0.0, 0.0, ymin, -1.0, 0.0, 0.0],  # y_min f_z - M_x <= 0
                [0.0, 0.0, -ymax, 1.0, 0.0, 0.0],  # M_x - y_max f_z <= 0
                [0.0, 0.0, -muz, 0.0, 0.0, 1.0],  # M_z - mu_z f_z <= 0
                [0.0, 0.0, -muz, 0.0, 0.0, -1.0],  # -M_z - mu_z f_z <= 0
            ]
        )
        h = np.array([-self.fz_min, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        return G, h

    def linearized(self, n_facets: int = 12) -> LinearConstraints:
        """Polytope ``C w <= b`` inscribed in K (conservative).

        The friction disc ``||(f_x, f_y)|| <= mu f_z`` is replaced by the regular polygon with
        ``n_facets`` sides inscribed in it, with vertices at angles ``2 pi k / n_facets`` (one
        vertex on the +x axis). Facet ``k`` (between vertices ``k`` and ``k + 1``) is the row
        ``cos(a_k) f_x + sin(a_k) f_y - mu cos(pi / n_facets) f_z <= 0`` with
        ``a_k = (2 k + 1) pi / n_facets``. Every point of the polygon is inside the exact cone;
        the largest radial gap is ``1 - cos(pi / n_facets)`` of ``mu f_z`` (mid-facet).

        Row order: ``n_facets`` friction rows, then normal (``f_z >= fz_min``), CoP x min,
        CoP x max, CoP y min, CoP y max, torsion ``M_z <= mu_z f_z``, torsion
        ``-M_z <= mu_z f_z``: ``n_facets + 7`` rows (19 for 12 facets).

        Args:
            n_facets: Number of polygon sides, integer >= 3.

        Returns:
            :class:`LinearConstraints` with ``C`` of shape ``(n_facets + 7, 6)``, ``b`` of
            shape ``(n_facets + 7,)``.

        Raises:
            ValueError: If ``n_facets`` is not an integer >= 3.
        """
        polygon = friction_polygon_rows(self.mu, n_facets)
        friction = np.zeros((n_facets, 6))
        friction[:, :3] = polygon
        G, h = self._extra_rows()
        return LinearConstraints(
            C=np.vstack((friction, G)), b=np.concatenate((np.zeros(n_facets), h))
        )

    def exact(self) -> ExactConstraints:
        """K as 7 linear rows plus one second-order cone (see :class:`ExactConstraints`).

        ``G w <= h`` holds the normal, CoP and torsion rows (same order as in
        :meth:`linearized`); the cone slack is ``s = b_soc - A_soc w = (mu f_z, f_x, f_y)``
        with ``A_soc = -[[0, 0, mu, 0, 0, 0], [1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0]]`` and
        ``b_soc = 0``, and ``s[0] >= ||s[1:]||`` is exactly ``||(f_x, f_y)|| <= mu f_z``.

        Returns:
            :class:`ExactConstraints` with ``G`` (7, 6), ``h`` (7,), ``A_soc`` (3, 6),
            ``b_soc`` (3,).
        """
        G, h = self._extra_rows()
        A_soc = np.zeros((3, 6))
        A_soc[:, :3] = friction_cone_rows(self.mu)
        return ExactConstraints(G=G, h=h, A_soc=A_soc, b_soc=np.zeros(3), cone_sizes=(3,))
