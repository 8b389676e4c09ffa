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
from typing import NamedTuple

import numpy as np

from wbc.exceptions import InvalidContactError

__all__ = [
    "MARGIN_CONSTANTS",
    "N_LINEAR_ROWS_EXTRA",
    "ExactConstraints",
    "LinearConstraints",
    "RectangularContact",
    "WrenchMargins",
    "stack_exact",
    "stack_linearized",
    "stack_margin_constants",
]

#: Columns of :func:`stack_margin_constants`: what :meth:`RectangularContact.worst_margin`
#: reads of a contact.
MARGIN_CONSTANTS = ("fz_min", "mu", "x_min", "x_max", "y_min", "y_max", "mu_z")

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


class LinearConstraints(NamedTuple):
    """Polytope ``C w <= b``.

    Attributes:
        C: Constraint matrix, shape ``(m, 6 n_c)``.
        b: Right-hand side, shape ``(m,)``.
    """

    C: np.ndarray
    b: np.ndarray


class ExactConstraints(NamedTuple):
    """Exact K as linear rows plus second-order cones (Clarabel convention ``s = b - A w``).

    A wrench is in K iff ``G w <= h`` and, for each contact ``k``, the slack
    ``s_k = b_soc[3k:3k+3] - A_soc[3k:3k+3] @ w`` lies in the second-order cone
    ``s_k[0] >= ||s_k[1:]||``. For one contact ``s = (mu f_z, f_x, f_y)``, i.e. the cone row is
    ``||(f_x, f_y)|| <= mu f_z``. With Clarabel: ``A = vstack(G, A_soc)``, ``b = hstack(h,
    b_soc)``, cones ``[NonnegativeConeT(len(h))] + [SecondOrderConeT(3)] * n_c``.

    Attributes:
        G: Linear rows (normal, 4 CoP, 2 torsion per contact), shape ``(7 n_c, 6 n_c)``.
        h: Right-hand side of the linear rows, shape ``(7 n_c,)``.
        A_soc: Cone rows, shape ``(3 n_c, 6 n_c)``.
        b_soc: Cone offsets (zeros), shape ``(3 n_c,)``.
    """

    G: np.ndarray
    h: np.ndarray
    A_soc: np.ndarray
    b_soc: np.ndarray


def _as_wrench(w: np.ndarray | Sequence[float]) -> np.ndarray:
    arr = np.asarray(w, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] != 6:
        raise ValueError(f"a wrench must have shape (6,) or (N, 6), got {arr.shape}")
    return arr


def _finite_float(owner: str, name: str, value: object) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidContactError(f"{owner}.{name} must be a real number, got {value!r}") from None
    if not math.isfinite(out):
        raise InvalidContactError(f"{owner}.{name} must be finite, got {out}")
    return out


def _interval(owner: str, name: str, value: object) -> tuple[float, float]:
    try:
        lo_raw, hi_raw = value  # type: ignore[misc]
    except (TypeError, ValueError):
        raise InvalidContactError(
            f"{owner}.{name} must be a pair ({name}_min, {name}_max), got {value!r}"
        ) from None
    lo = _finite_float(owner, f"{name}[0] ({name}_min)", lo_raw)
    hi = _finite_float(owner, f"{name}[1] ({name}_max)", hi_raw)
    if not lo < hi:
        raise InvalidContactError(
            f"{owner}.{name}: {name}_min must be < {name}_max, got ({lo}, {hi})"
        )
    return lo, hi


@dataclass(frozen=True, kw_only=True)
class RectangularContact:
    """A flat rectangular contact (foot sole) and its contact-stability set K.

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

    mu: float = 1.0 / 3.0
    mu_z: float = 1.0 / 75.0
    fz_min: float = 10.0
    x: tuple[float, float] = (-0.07, 0.12)
    y: tuple[float, float] = (-0.045, 0.045)

    def __post_init__(self) -> None:
        owner = type(self).__name__
        mu = _finite_float(owner, "mu", self.mu)
        if mu <= 0.0:
            raise InvalidContactError(f"{owner}.mu must be > 0, got {mu}")
        mu_z = _finite_float(owner, "mu_z", self.mu_z)
        if mu_z < 0.0:
            raise InvalidContactError(f"{owner}.mu_z must be >= 0, got {mu_z}")
        fz_min = _finite_float(owner, "fz_min", self.fz_min)
        if fz_min < 0.0:
            raise InvalidContactError(f"{owner}.fz_min must be >= 0, got {fz_min}")
        object.__setattr__(self, "mu", mu)
        object.__setattr__(self, "mu_z", mu_z)
        object.__setattr__(self, "fz_min", fz_min)
        object.__setattr__(self, "x", _interval(owner, "x", self.x))
        object.__setattr__(self, "y", _interval(owner, "y", self.y))
        # backends key their per-contact-set caches on contacts: hash once, not per step
        object.__setattr__(self, "_hash", hash((self.mu, self.mu_z, self.fz_min, self.x, self.y)))

    def __hash__(self) -> int:
        return self._hash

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
        if isinstance(n_facets, bool) or not isinstance(n_facets, int | np.integer):
            raise ValueError(f"n_facets must be an integer >= 3, got {n_facets!r}")
        if n_facets < 3:
            raise ValueError(f"n_facets must be an integer >= 3, got {n_facets}")
        n = int(n_facets)
        angles = (2.0 * np.arange(n) + 1.0) * np.pi / n
        friction = np.zeros((n, 6))
        friction[:, 0] = np.cos(angles)
        friction[:, 1] = np.sin(angles)
        friction[:, 2] = -self.mu * np.cos(np.pi / n)
        G, h = self._extra_rows()
        return LinearConstraints(C=np.vstack((friction, G)), b=np.concatenate((np.zeros(n), h)))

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
        A_soc[0, 2] = -self.mu
        A_soc[1, 0] = -1.0
        A_soc[2, 1] = -1.0
        return ExactConstraints(G=G, h=h, A_soc=A_soc, b_soc=np.zeros(3))


def _block_diag(blocks: Sequence[np.ndarray]) -> np.ndarray:
    rows = sum(b.shape[0] for b in blocks)
    cols = sum(b.shape[1] for b in blocks)
    out = np.zeros((rows, cols))
    r = c = 0
    for blk in blocks:
        out[r : r + blk.shape[0], c : c + blk.shape[1]] = blk
        r += blk.shape[0]
        c += blk.shape[1]
    return out


def _contact_tuple(contacts: Sequence[RectangularContact]) -> tuple[RectangularContact, ...]:
    if isinstance(contacts, RectangularContact):
        return (contacts,)
    out = tuple(contacts)
    if not out:
        raise ValueError("at least one contact is needed")
    for c in out:
        if not isinstance(c, RectangularContact):
            raise TypeError(f"expected RectangularContact, got {type(c).__name__}")
    return out


def stack_linearized(
    contacts: Sequence[RectangularContact], n_facets: int = 12
) -> LinearConstraints:
    """Block-diagonal inscribed polytope for the stacked wrench ``(w_1, ..., w_nc)``.

    Args:
        contacts: The active contacts, in the order of the stacked wrench.
        n_facets: Friction-polygon sides per contact (>= 3).

    Returns:
        :class:`LinearConstraints` with ``C`` of shape ``(nc (n_facets + 7), 6 nc)``; the rows
        of contact ``k`` are ``k (n_facets + 7) ... (k + 1)(n_facets + 7) - 1``, in the order of
        :meth:`RectangularContact.linearized`.
    """
    parts = [c.linearized(n_facets) for c in _contact_tuple(contacts)]
    return LinearConstraints(
        C=_block_diag([p.C for p in parts]), b=np.concatenate([p.b for p in parts])
    )


def stack_exact(contacts: Sequence[RectangularContact]) -> ExactConstraints:
    """Block-diagonal exact constraints for the stacked wrench ``(w_1, ..., w_nc)``.

    Args:
        contacts: The active contacts, in the order of the stacked wrench.

    Returns:
        :class:`ExactConstraints` with ``G`` (7 nc, 6 nc), ``h`` (7 nc,), ``A_soc``
        (3 nc, 6 nc), ``b_soc`` (3 nc,); cone ``k`` is rows ``3k .. 3k + 2`` of ``A_soc``.
    """
    parts = [c.exact() for c in _contact_tuple(contacts)]
    return ExactConstraints(
        G=_block_diag([p.G for p in parts]),
        h=np.concatenate([p.h for p in parts]),
        A_soc=_block_diag([p.A_soc for p in parts]),
        b_soc=np.concatenate([p.b_soc for p in parts]),
    )


def stack_margin_constants(contacts: Sequence[RectangularContact]) -> np.ndarray:
    """The constants of :meth:`RectangularContact.worst_margin` of every contact, one row each.

    The compiled tail of a control step (``wbc._kernels.torques_and_violation``) evaluates the
    margins of all active contacts from this array, with the formulas of ``worst_margin``.

    Args:
        contacts: The active contacts, in the order of the stacked wrench.

    Returns:
        Read-only float64 array of shape ``(nc, 7)``, columns :data:`MARGIN_CONSTANTS`.
    """
    rows = [
        (c.fz_min, c.mu, c.x[0], c.x[1], c.y[0], c.y[1], c.mu_z) for c in _contact_tuple(contacts)
    ]
    constants = np.array(rows, dtype=float)
    constants.setflags(write=False)
    return constants
