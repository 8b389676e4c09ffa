"""Contact-stable wrench parametrisation ``f = phi(xi)`` (Lemma 1 of Gazar et al.).

For one :class:`~wbc.contacts.RectangularContact` with ``F := f_z = exp(xi_3) + fz_min`` and
``t_i := tanh(xi_i)``::

    (f_x, f_y) = mu F * T(xi_1, xi_2)                 tangential map, see below
    f_z        = exp(xi_3) + fz_min
    M_x        =  (delta_y t_4 + delta_y0) F          CoP_y = delta_y t_4 + delta_y0
    M_y        = -(delta_x t_5 + delta_x0) F          CoP_x = delta_x t_5 + delta_x0
    M_z        = mu_z t_6 F

``delta_x = (x_max - x_min)/2``, ``delta_x0 = (x_max + x_min)/2`` (same for y). The sign of
``M_y`` follows the physical convention ``CoP_x = -M_y / f_z`` of :mod:`wbc.contacts`, so the
CoP produced by ``phi`` spans exactly the contact's ``x`` and ``y`` ranges (the paper writes
``M_y = (delta_x t_5 + delta_x0) F``, which with the physical convention mirrors an asymmetric
foot). Friction uses ``mu`` as in the paper (not ``sqrt(mu)``).

Tangential maps (``tangential=``), ``T: R^2 -> open unit disc``:

* ``"paper"`` (eq. 9): ``T = (t_1 / sqrt(1 + t_2^2), t_2 / sqrt(1 + t_1^2))``. It is one-to-one
  with an invertible gradient, but it is **not onto** the friction disc: its image is
  ``R = {(u, v): u^2 (1 + 2 v^2) < 1, v^2 (1 + 2 u^2) < 1}``, which touches the unit circle only
  in the 8 directions ``k pi / 4``; the smallest reachable fraction of ``mu f_z`` is
  ``sqrt(sqrt(2) - 1/2) = 0.95615`` at ``theta = atan(sqrt(1 - 1/sqrt(2))) = 28.42 deg`` (and its
  7 images under the symmetries of the square), see :func:`reachable_friction_fraction`.
  Lemma 1's claim that phi maps onto all of K is therefore false for this map.
* ``"radial"``: ``T = tanh(r) u / r`` with ``u = (xi_1, xi_2)``, ``r = ||u||``. Onto the whole
  open disc, one-to-one, gradient eigenvalues ``tanh(r)/r`` (tangential) and ``sech^2(r)``
  (radial), both > 0; ``r -> 0`` is handled with series expansions.

The inverse :func:`phi_inv` is exact on the image of ``phi`` (up to the saturation margin) and
saturates anything else (noise, sensor offsets, wrenches outside K) into the image: it is
finite for every finite input.

A :class:`~wbc.contacts.PointContact` has the first three components:
``(f_x, f_y, f_z) = (mu F T(xi_1, xi_2), F)``.

Several contacts: pass a sequence of contacts; ``xi`` and ``f`` are then stacked per contact,
shape ``(6 nc,)``, and ``Phi`` is block diagonal ``(6 nc, 6 nc)``. The module functions accept
leading batch axes: ``xi`` of shape ``(..., 6 nc)``. The formulas are written once
(:func:`_tangential_terms`, :func:`_rectangle_terms`, :func:`_tangential_inverse`,
:func:`_rectangle_inverse`), generic in the functions they call: numpy's on arrays for batches,
the ``math`` module's on floats for the one ``xi`` of a control step (6-12 numbers, where
numpy's per-call cost would dominate). :meth:`wbc.contacts.Contact.parametrization` gives the
per-contact object the jerk backend evaluates at every step (:class:`ContactParametrization`),
and :class:`StackedParametrization` stacks them.
"""

from __future__ import annotations

import abc
import functools
import math
from collections.abc import Sequence
from typing import Any, NamedTuple, cast

import numpy as np

from wbc.contacts import Contact, PointContact, RectangularContact
from wbc.exceptions import InvalidContactError

__all__ = [
    "DEFAULT_FZ_FLOOR",
    "DEFAULT_MARGIN",
    "PAPER_MIN_FRACTION",
    "PAPER_MIN_THETA",
    "TANGENTIAL_MAPS",
    "ContactParametrization",
    "Coverage",
    "Phi",
    "PointParametrization",
    "RectangularParametrization",
    "StackedParametrization",
    "det_Phi_closed_form",
    "phi",
    "phi_and_Phi",
    "phi_inv",
    "reachable_friction_fraction",
    "sampled_coverage",
]

#: Names accepted by the ``tangential`` argument.
TANGENTIAL_MAPS: tuple[str, ...] = ("paper", "radial")

#: Default saturation margin of :func:`phi_inv`: tanh arguments are clamped to
#: ``+-(1 - margin)``, i.e. ``|xi_i| <= atanh(1 - 1e-6) = 7.25`` for ``i = 1, 2, 4, 5, 6``.
DEFAULT_MARGIN: float = 1e-6

#: Default floor of ``f_z - fz_min`` in :func:`phi_inv`, N (``xi_3 >= log(1e-6) = -13.8``).
DEFAULT_FZ_FLOOR: float = 1e-6

#: Smallest fraction of ``mu f_z`` reachable by the paper map, over all directions.
PAPER_MIN_FRACTION: float = math.sqrt(math.sqrt(2.0) - 0.5)

#: Direction (rad, in ``[0, pi/4]``) of the tangential force where the paper map reaches least;
#: the minimum is also attained at ``+-PAPER_MIN_THETA + k pi / 2`` and ``pi/2 - ...``.
PAPER_MIN_THETA: float = math.atan(math.sqrt(1.0 - 1.0 / math.sqrt(2.0)))

# Below this radius the radial gradient uses a series expansion (truncation error < 1e-14).
_SMALL_R = 0.05
# Guard against 0 / 0 at exactly r = 0 (tanh(r)/r and atanh(r)/r are exact for tiny r).
_TINY = 1e-300
# Bound of the normalised tangential force in phi_inv (physically irrelevant, avoids inf).
_HUGE = 1e100


class _ArrayMath:
    """The functions the formulas call, on numpy arrays (any shape, broadcast)."""

    tanh = staticmethod(np.tanh)
    atanh = staticmethod(np.arctanh)
    exp = staticmethod(np.exp)
    log = staticmethod(np.log)
    sqrt = staticmethod(np.sqrt)
    hypot = staticmethod(np.hypot)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    where = staticmethod(np.where)
    any = staticmethod(np.any)
    all = staticmethod(np.all)


def _select(condition: bool, a: float, b: float) -> float:
    return a if condition else b


class _FloatMath:
    """The same functions on Python floats: one contact of one ``xi`` costs no numpy call."""

    tanh = staticmethod(math.tanh)
    atanh = staticmethod(math.atanh)
    exp = staticmethod(math.exp)
    log = staticmethod(math.log)
    sqrt = staticmethod(math.sqrt)
    hypot = staticmethod(math.hypot)
    minimum = staticmethod(min)
    maximum = staticmethod(max)
    where = staticmethod(_select)
    any = staticmethod(bool)
    all = staticmethod(bool)


class _Rectangle(NamedTuple):
    """The constants of :class:`~wbc.contacts.RectangularContact` that ``phi`` reads: floats
    for one contact, arrays of shape ``(nc,)`` for a stack."""

    mu: Any
    mu_z: Any
    fz_min: Any
    dx: Any
    dx0: Any
    dy: Any
    dy0: Any
    xmin: Any
    xmax: Any
    ymin: Any
    ymax: Any

    @classmethod
    def of(cls, contact: RectangularContact) -> _Rectangle:
        """The constants of one contact, as floats.

        Raises:
            InvalidContactError: ``mu_z == 0`` (phi would not be one-to-one).
        """
        if contact.mu_z <= 0.0:
            raise InvalidContactError(
                "RectangularContact.mu_z must be > 0 for the parametrisation (phi would not be "
                f"one-to-one), got {contact.mu_z}"
            )
        c = contact
        return cls(c.mu, c.mu_z, c.fz_min, c.delta_x, c.delta_x0, c.delta_y, c.delta_y0, *c.x, *c.y)


@functools.lru_cache(maxsize=128)
def _stacked_constants(contacts: tuple[RectangularContact, ...]) -> _Rectangle:
    """The constants of a stack as read-only arrays of shape ``(nc,)``."""
    for k, c in enumerate(contacts):
        if not isinstance(c, RectangularContact):
            raise TypeError(f"contact {k}: expected RectangularContact, got {type(c).__name__}")
    per_contact = []
    for k, c in enumerate(contacts):
        try:
            per_contact.append(_Rectangle.of(c))
        except InvalidContactError as exc:
            raise InvalidContactError(f"contact {k}: {exc}") from None
    arrays = []
    for values in zip(*per_contact, strict=True):
        a = np.array(values, dtype=float)
        a.setflags(write=False)
        arrays.append(a)
    return _Rectangle(*arrays)


#: ``(row, column)`` of the entries of a rectangle's 6x6 gradient block that can be non-zero,
#: in the order :func:`_rectangle_terms` returns them.
_GRADIENT_PATTERN: tuple[tuple[int, int], ...] = (
    (0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2), (2, 2),
    (3, 2), (3, 3), (4, 2), (4, 4), (5, 2), (5, 5),
)  # fmt: skip
_ROWS, _COLUMNS = (np.array(index) for index in zip(*_GRADIENT_PATTERN, strict=True))
#: The entries of :data:`_GRADIENT_PATTERN` that a point contact has (its 3x3 block).
_POINT_ENTRIES = 7


def _clamp(x: Any, lim: float, m: Any) -> Any:
    """``x`` clamped to ``[-lim, lim]`` (cheaper than ``np.clip`` on tiny arrays)."""
    return m.minimum(m.maximum(x, -lim), lim)


def _sech2(x: Any, m: Any = _ArrayMath) -> Any:
    """``sech^2(x) = 1 - tanh^2(x)`` without cancellation or overflow for large ``|x|``."""
    e = m.exp(-2.0 * abs(x))
    return 4.0 * e / (1.0 + e) ** 2


def _radial_g(r: Any, m: Any = _ArrayMath) -> Any:
    """``tanh(r) / r`` (-> 1 at 0). No cancellation: only ``r = 0`` itself needs a guard."""
    rs = m.maximum(r, _TINY)
    return m.tanh(rs) / rs


def _radial_h(r: Any, m: Any = _ArrayMath) -> Any:
    """``g'(r) / r = (r sech^2 r - tanh r) / r^3`` with ``g = tanh(r)/r``; series near 0."""
    r2 = r * r
    series = -2.0 / 3.0 + r2 * (
        8.0 / 15.0 + r2 * (-34.0 / 105.0 + r2 * (496.0 / 2835.0 - r2 * 2764.0 / 31185.0))
    )
    rs = m.maximum(r, _SMALL_R)
    direct = (rs * _sech2(rs, m) - m.tanh(rs)) / (rs * rs * rs)
    return m.where(r < _SMALL_R, series, direct)


def _radial_block(x1: Any, x2: Any, r: Any, g: Any, m: Any) -> tuple[Any, Any, Any]:
    """Entries ``(J11, J12, J22)`` of ``d T / d (xi_1, xi_2)`` for the radial map.

    ``J = g (I - n n^T) + sech^2(r) n n^T`` with ``n = u / r`` (eigenvalues ``g = tanh(r)/r``
    and ``sech^2 r``), evaluated in this projector form for ``r >= _SMALL_R`` (no cancellation
    when ``sech^2 r << g``) and as ``g I + h u u^T`` with the series of ``h`` below.
    """
    small = r < _SMALL_R
    if not m.any(small):
        s = _sech2(r, m)
        n1, n2 = x1 / r, x2 / r
        return g * n2 * n2 + s * n1 * n1, (s - g) * n1 * n2, g * n1 * n1 + s * n2 * n2
    h = _radial_h(r, m)
    near = g + h * x1 * x1, h * x1 * x2, g + h * x2 * x2
    if m.all(small):
        return near
    rs = np.maximum(r, _SMALL_R)
    s = _sech2(rs)
    n1, n2 = x1 / rs, x2 / rs
    far = g * n2 * n2 + s * n1 * n1, (s - g) * n1 * n2, g * n1 * n1 + s * n2 * n2
    return tuple(np.where(small, a, b) for a, b in zip(near, far, strict=True))  # type: ignore


def _tangential_terms(
    x1: Any, x2: Any, e3: Any, F: Any, mu: Any, tangential: str, gradient: bool, m: Any
) -> tuple[tuple[Any, Any], tuple[Any, ...]]:
    """``(f_x, f_y) = mu F T(xi_1, xi_2)`` and, when ``gradient``, the six entries
    ``d(f_x, f_y) / d(xi_1, xi_2, xi_3)`` row by row (``F = exp(xi_3) + fz_min``,
    ``e3 = exp(xi_3)``)."""
    muF = mu * F
    if tangential == "paper":
        a, b = m.tanh(x1), m.tanh(x2)
        P = 1.0 + a * a  # 1 + tanh^2(xi_1)
        Q = 1.0 + b * b  # 1 + tanh^2(xi_2)
        rP, rQ = 1.0 / m.sqrt(P), 1.0 / m.sqrt(Q)
        force = (muF * a * rQ, muF * b * rP)
        if not gradient:
            return force, ()
        s1, s2 = _sech2(x1, m), _sech2(x2, m)
        # F_ij = d phi_i / d xi_j. NB: the Appendix prints F_12 and F_21 with their
        # expressions swapped; the product F_12 F_21 (hence the determinant) is unaffected.
        return force, (
            muF * s1 * rQ,
            -muF * a * b * s2 * rQ / Q,
            mu * e3 * a * rQ,
            -muF * a * b * s1 * rP / P,
            muF * s2 * rP,
            mu * e3 * b * rP,
        )
    r = m.hypot(x1, x2)
    g = _radial_g(r, m)
    force = (muF * g * x1, muF * g * x2)
    if not gradient:
        return force, ()
    j11, j12, j22 = _radial_block(x1, x2, r, g, m)
    return force, (muF * j11, muF * j12, mu * e3 * g * x1, muF * j12, muF * j22, mu * e3 * g * x2)


def _rectangle_terms(
    x: Sequence[Any], c: _Rectangle, tangential: str, gradient: bool, m: Any = _ArrayMath
) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """``phi`` and the non-zeros of ``Phi`` of a rectangle (floats) or of a stack (arrays).

    Args:
        x: ``(xi_1, ..., xi_6)``.
        c: The contacts' constants.
        tangential: Tangential map, one of :data:`TANGENTIAL_MAPS`.
        gradient: Also compute the gradient.
        m: :class:`_ArrayMath` or :class:`_FloatMath`.

    Returns:
        ``(f, b)``: the six wrench components and the 13 entries of :data:`_GRADIENT_PATTERN`
        (empty unless ``gradient``).
    """
    x1, x2, x3, x4, x5, x6 = x
    e3 = m.exp(x3)
    F = e3 + c.fz_min
    t4, t5, t6 = m.tanh(x4), m.tanh(x5), m.tanh(x6)
    # CoP clipped so that float round-off of delta*t + delta0 never leaves [min, max].
    cop_y = m.minimum(m.maximum(c.dy * t4 + c.dy0, c.ymin), c.ymax)
    cop_x = m.minimum(m.maximum(c.dx * t5 + c.dx0, c.xmin), c.xmax)
    (fx, fy), tangential_rows = _tangential_terms(x1, x2, e3, F, c.mu, tangential, gradient, m)
    f = (fx, fy, F, cop_y * F, -cop_x * F, c.mu_z * t6 * F)
    if not gradient:
        return f, ()
    return f, (
        *tangential_rows,
        e3,
        cop_y * e3,
        c.dy * _sech2(x4, m) * F,
        -cop_x * e3,
        -c.dx * _sech2(x5, m) * F,
        c.mu_z * t6 * e3,
        c.mu_z * _sech2(x6, m) * F,
    )


def _tangential_inverse(
    w1: Any, w2: Any, muF: Any, tangential: str, lim: float, m: Any
) -> tuple[Any, Any]:
    """``(xi_1, xi_2)`` of the tangential force ``(w1, w2)`` at ``mu F = muF`` (see
    :func:`phi_inv`, step 2)."""
    # Tangential force in units of mu F; clamped so that absurd inputs cannot give inf / NaN.
    u = _clamp(w1 / muF, _HUGE, m)
    v = _clamp(w2 / muF, _HUGE, m)
    if tangential == "radial":
        rho = m.hypot(u, v)
        q = m.atanh(m.minimum(rho, lim)) / m.maximum(rho, _TINY)
        return q * u, q * v
    u2, v2 = u * u, v * v
    uv2 = u2 * v2
    if m.any(m.maximum(u2, v2) + 2.0 * uv2 > 1.0):  # (u, v) outside R: saturate
        # A no-op for the (u, v) of a batch that are inside R.
        sc = 1.0 / m.maximum(m.hypot(u, v), 1.0)  # outside the disc: onto the circle first
        u2, v2 = u2 * sc * sc, v2 * sc * sc
        # Largest k^2 <= 1 with (k u, k v) in the closure of R: positive roots of
        # 2 u^2 v^2 K^2 + u^2 K - 1 = 0 (and u <-> v), written without cancellation.
        uv8 = 8.0 * u2 * v2
        k1 = 2.0 / m.maximum(u2 + m.sqrt(u2 * u2 + uv8), _TINY)
        k2 = 2.0 / m.maximum(v2 + m.sqrt(v2 * v2 + uv8), _TINY)
        k = sc * m.sqrt(m.minimum(1.0, m.minimum(k1, k2)))
        u, v = u * k, v * k
        u2, v2 = u * u, v * v
        uv2 = u2 * v2
    den = 1.0 - uv2  # >= 3/4 on R
    return (
        m.atanh(_clamp(u * m.sqrt((1.0 + v2) / den), lim, m)),
        m.atanh(_clamp(v * m.sqrt((1.0 + u2) / den), lim, m)),
    )


def _rectangle_inverse(
    w: Sequence[Any], c: _Rectangle, tangential: str, lim: float, fz_floor: float, m: Any
) -> tuple[Any, ...]:
    """The six components of ``phi^-1`` (see :func:`phi_inv`) for one rectangle (floats) or
    a stack (arrays)."""
    w1, w2, w3, w4, w5, w6 = w
    F = m.maximum(w3, c.fz_min + fz_floor)
    xi1, xi2 = _tangential_inverse(w1, w2, c.mu * F, tangential, lim, m)
    return (
        xi1,
        xi2,
        m.log(F - c.fz_min),
        m.atanh(_clamp((w4 / F - c.dy0) / c.dy, lim, m)),
        m.atanh(_clamp((-w5 / F - c.dx0) / c.dx, lim, m)),
        m.atanh(_clamp(w6 / (c.mu_z * F), lim, m)),
    )


def _check_inverse_options(margin: float, fz_floor: float) -> None:
    if not 0.0 < margin < 1.0:
        raise ValueError(f"margin must be in (0, 1), got {margin}")
    if not (fz_floor > 0.0 and math.isfinite(fz_floor)):
        raise ValueError(f"fz_floor must be a finite positive force in N, got {fz_floor}")


def _check_tangential(tangential: str) -> None:
    if tangential not in TANGENTIAL_MAPS:
        raise ValueError(
            f"unknown tangential map {tangential!r}; allowed: {', '.join(TANGENTIAL_MAPS)}"
        )


# --------------------------------------------------------------------------- per contact
class ContactParametrization(abc.ABC):
    """``f = phi(xi)`` of one contact: ``R^size`` onto the interior of its K, one-to-one.

    What the jerk backend evaluates at every control step, for one ``xi`` (floats).

    Attributes:
        contact: The contact.
        tangential: Tangential map, one of :data:`TANGENTIAL_MAPS`.
        size: Number of parameters (= the contact's force variables).
    """

    def __init__(self, contact: Contact, tangential: str) -> None:
        _check_tangential(tangential)
        self.contact = contact
        self.tangential = tangential
        self.size = contact.size

    @abc.abstractmethod
    def __call__(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(phi(xi), Phi(xi))``, shapes ``(size,)`` and ``(size, size)``."""

    @abc.abstractmethod
    def inverse(
        self, f: np.ndarray, margin: float = DEFAULT_MARGIN, fz_floor: float = DEFAULT_FZ_FLOOR
    ) -> np.ndarray:
        """``phi^-1(f)``, saturated into the image of ``phi`` (:func:`phi_inv`), ``(size,)``."""


class RectangularParametrization(ContactParametrization):
    """Lemma 1's ``phi`` of a :class:`~wbc.contacts.RectangularContact` (module docstring).

    Raises:
        ValueError: Unknown ``tangential`` name.
        InvalidContactError: ``mu_z == 0``.
    """

    def __init__(self, contact: RectangularContact, tangential: str = "paper") -> None:
        super().__init__(contact, tangential)
        self.constants = _Rectangle.of(contact)

    def __call__(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f, entries = _rectangle_terms(
            np.asarray(xi, dtype=float).tolist(), self.constants, self.tangential, True, _FloatMath
        )
        gradient = np.zeros((6, 6))
        gradient[_ROWS, _COLUMNS] = entries
        return np.array(f), gradient

    def inverse(
        self, f: np.ndarray, margin: float = DEFAULT_MARGIN, fz_floor: float = DEFAULT_FZ_FLOOR
    ) -> np.ndarray:
        _check_inverse_options(margin, fz_floor)
        values = np.asarray(f, dtype=float).tolist()
        return np.array(
            _rectangle_inverse(
                values, self.constants, self.tangential, 1.0 - margin, fz_floor, _FloatMath
            )
        )


class PointParametrization(ContactParametrization):
    """``(f_x, f_y, f_z) = (mu F T(xi_1, xi_2), F)``, ``F = exp(xi_3) + fz_min``, of a
    :class:`~wbc.contacts.PointContact` (the first three rows of the rectangle's ``phi``).

    Raises:
        ValueError: Unknown ``tangential`` name.
    """

    def __init__(self, contact: PointContact, tangential: str = "paper") -> None:
        super().__init__(contact, tangential)
        self.mu, self.fz_min = contact.mu, contact.fz_min

    def __call__(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x1, x2, x3 = np.asarray(xi, dtype=float).tolist()
        e3 = math.exp(x3)
        F = e3 + self.fz_min
        force, rows = _tangential_terms(x1, x2, e3, F, self.mu, self.tangential, True, _FloatMath)
        gradient = np.zeros((3, 3))
        gradient[_ROWS[:_POINT_ENTRIES], _COLUMNS[:_POINT_ENTRIES]] = (*rows, e3)
        return np.array((*force, F)), gradient

    def inverse(
        self, f: np.ndarray, margin: float = DEFAULT_MARGIN, fz_floor: float = DEFAULT_FZ_FLOOR
    ) -> np.ndarray:
        _check_inverse_options(margin, fz_floor)
        w1, w2, w3 = np.asarray(f, dtype=float).tolist()
        F = max(w3, self.fz_min + fz_floor)
        xi1, xi2 = _tangential_inverse(
            w1, w2, self.mu * F, self.tangential, 1.0 - margin, _FloatMath
        )
        return np.array((xi1, xi2, math.log(F - self.fz_min)))


class StackedParametrization:
    """The parametrisations of a stack of contacts: ``xi`` and ``f`` stacked per contact,
    ``Phi`` block diagonal.

    Args:
        contacts: The contacts, in stacking order.
        tangential: Tangential map of every contact.

    Attributes:
        parts: Each contact's :class:`ContactParametrization`.
        size: Total number of parameters.

    Raises:
        ValueError: Unknown ``tangential`` name or no contact.
        InvalidContactError: A contact cannot be parametrised with these options.
        NotImplementedError: A contact shape has no parametrisation.
    """

    def __init__(self, contacts: Sequence[Contact], tangential: str = "paper") -> None:
        if not contacts:
            raise ValueError("at least one contact is needed")
        self.parts = tuple(contact.parametrization(tangential) for contact in contacts)
        self.offsets = np.cumsum([0] + [p.size for p in self.parts]).tolist()
        self.size = self.offsets[-1]

    def _blocks(self, values: np.ndarray) -> list[np.ndarray]:
        return [values[a:b] for a, b in zip(self.offsets, self.offsets[1:], strict=False)]

    def __call__(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(phi(xi), Phi(xi))`` for ``xi`` of shape (size,).

        Raises:
            ValueError: ``xi`` does not have ``size`` entries.
        """
        if np.shape(xi) != (self.size,):
            raise ValueError(f"xi must have shape ({self.size},), got {np.shape(xi)}")
        if len(self.parts) == 1:
            return self.parts[0](xi)
        f = np.empty(self.size)
        gradient = np.zeros((self.size, self.size))
        for part, a, b in zip(self.parts, self.offsets, self.offsets[1:], strict=False):
            f[a:b], gradient[a:b, a:b] = part(xi[a:b])
        return f, gradient

    def inverse(
        self, f: np.ndarray, margin: float = DEFAULT_MARGIN, fz_floor: float = DEFAULT_FZ_FLOOR
    ) -> np.ndarray:
        """``phi^-1`` of each contact's block, stacked."""
        return np.concatenate(
            [
                part.inverse(block, margin, fz_floor)
                for part, block in zip(self.parts, self._blocks(f), strict=True)
            ]
        )


# --------------------------------------------------------------------------- batches
def _setup(
    values: np.ndarray | Sequence[float],
    contact: RectangularContact | Sequence[RectangularContact],
    tangential: str,
    what: str,
) -> tuple[np.ndarray, _Rectangle, int]:
    _check_tangential(tangential)
    contacts = (contact,) if isinstance(contact, RectangularContact) else tuple(contact)
    if not contacts:
        raise ValueError("at least one contact is needed")
    p = _stacked_constants(contacts)
    nc = len(contacts)
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 6 * nc:
        raise ValueError(
            f"{what} must have shape (..., {6 * nc}) for {nc} contact(s), got {arr.shape}"
        )
    return arr.reshape((*arr.shape[:-1], nc, 6)), p, nc


def _evaluate(
    x: np.ndarray, p: _Rectangle, tangential: str, gradient: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """``phi`` and, when ``gradient``, its gradient, from one evaluation of tanh and exp.

    Args:
        x: Free parameters, shape ``(..., nc, 6)``.
        p: The contacts' constants.
        tangential: Tangential map, one of :data:`TANGENTIAL_MAPS`.
        gradient: Also compute the gradient.

    Returns:
        ``(f, Phi)``: wrenches, shape ``(..., 6 nc)``, and the block-diagonal gradient,
        shape ``(..., 6 nc, 6 nc)`` (None unless ``gradient``).
    """
    nc = x.shape[-2]
    columns = [x[..., i] for i in range(6)]
    fk, bk = _rectangle_terms(columns, p, tangential, gradient)
    f_batch = np.stack(fk, axis=-1).reshape((*x.shape[:-2], 6 * nc))
    if not gradient:
        return f_batch, None
    B = np.zeros((*x.shape, 6))
    for (i, j), value in zip(_GRADIENT_PATTERN, bk, strict=True):
        B[..., i, j] = value
    return f_batch, _block_diagonal(B)


def _block_diagonal(B: np.ndarray) -> np.ndarray:
    """Blocks of shape ``(..., nc, 6, 6)`` as one block-diagonal ``(..., 6 nc, 6 nc)``."""
    nc = B.shape[-3]
    if nc == 1:
        return B[..., 0, :, :]
    out = np.zeros((*B.shape[:-3], 6 * nc, 6 * nc))
    for k in range(nc):
        out[..., 6 * k : 6 * k + 6, 6 * k : 6 * k + 6] = B[..., k, :, :]
    return out


def phi(
    xi: np.ndarray | Sequence[float],
    contact: RectangularContact | Sequence[RectangularContact],
    tangential: str = "paper",
) -> np.ndarray:
    """Contact-stable wrench ``f = phi(xi)`` (eq. 9 with the physical CoP convention).

    Args:
        xi: Free parameters, shape ``(..., 6 nc)``, dimensionless.
        contact: One contact, or a sequence of ``nc`` contacts (wrenches stacked in order).
        tangential: Tangential map, one of :data:`TANGENTIAL_MAPS`.

    Returns:
        Wrenches ``(f_x, f_y, f_z, M_x, M_y, M_z)`` per contact, shape ``(..., 6 nc)``,
        N and N m; every one lies in the contact's K for every finite ``xi`` (as long as
        ``exp(xi_3)`` does not overflow).

    Raises:
        ValueError: On a wrong shape or an unknown ``tangential`` name.
        InvalidContactError: If a contact has ``mu_z == 0`` (phi would not be one-to-one).
    """
    x, p, _ = _setup(xi, contact, tangential, "xi")
    return _evaluate(x, p, tangential, False)[0]


def Phi(
    xi: np.ndarray | Sequence[float],
    contact: RectangularContact | Sequence[RectangularContact],
    tangential: str = "paper",
) -> np.ndarray:
    """Analytic gradient ``Phi = d phi / d xi`` (eq. 10), block diagonal for several contacts.

    ``Phi[i, j] = d f_i / d xi_j``. Derivatives of ``tanh`` use a cancellation-free
    ``sech^2``, so ``Phi`` stays invertible in float64 up to ``|xi_i|`` of several hundred.

    Args:
        xi: Free parameters, shape ``(..., 6 nc)``.
        contact: One contact or a sequence of ``nc`` contacts.
        tangential: Tangential map, one of :data:`TANGENTIAL_MAPS`.

    Returns:
        Gradient, shape ``(..., 6 nc, 6 nc)``, N (rows 1-3) and N m (rows 4-6) per unit of xi.
    """
    x, p, _ = _setup(xi, contact, tangential, "xi")
    return cast(np.ndarray, _evaluate(x, p, tangential, True)[1])


def phi_and_Phi(
    xi: np.ndarray | Sequence[float],
    contact: RectangularContact | Sequence[RectangularContact],
    tangential: str = "paper",
) -> tuple[np.ndarray, np.ndarray]:
    """``(phi(xi), Phi(xi))`` from one evaluation (they share every tanh and exp).

    Same arguments, shapes and errors as :func:`phi` and :func:`Phi`; the same numbers.
    """
    x, p, _ = _setup(xi, contact, tangential, "xi")
    f, gradient = _evaluate(x, p, tangential, True)
    return f, cast(np.ndarray, gradient)


def det_Phi_closed_form(
    xi: np.ndarray | Sequence[float],
    contact: RectangularContact | Sequence[RectangularContact],
    tangential: str = "paper",
) -> float | np.ndarray:
    """Closed-form ``det Phi`` (Appendix I), product over contacts.

    Per contact ``det Phi_k = F33 F44 F55 F66 det([[F11, F12], [F21, F22]])`` with
    ``F33 = exp(xi_3)``, ``F44 = delta_y sech^2(xi_4) F``, ``F55 = -delta_x sech^2(xi_5) F``
    (negative: physical CoP convention, the paper's is ``+``), ``F66 = mu_z sech^2(xi_6) F``
    and, for the paper map (the Appendix's printed 2x2 determinant, re-derived and correct)::

        det2 = mu^2 F^2 (1 - t1^2)(1 - t2^2) / sqrt((1 + t1^2)(1 + t2^2))
               * (1 + t1^2 + t2^2) / ((1 + t1^2)(1 + t2^2))

    For the radial map ``det2 = mu^2 F^2 (tanh(r) / r) sech^2(r)``. Hence ``det Phi_k < 0``
    for every finite ``xi`` (never zero).

    Args:
        xi: Free parameters, shape ``(..., 6 nc)``.
        contact: One contact or a sequence of ``nc`` contacts.
        tangential: Tangential map, one of :data:`TANGENTIAL_MAPS`.

    Returns:
        ``det Phi`` (float for an unbatched ``xi``, else shape ``batch``).
    """
    x, p, _ = _setup(xi, contact, tangential, "xi")
    t = np.tanh(x)
    s = _sech2(x)
    e3 = np.exp(x[..., 2])
    F = e3 + p.fz_min
    if tangential == "paper":
        a2, b2 = t[..., 0] ** 2, t[..., 1] ** 2
        PQ = (1.0 + a2) * (1.0 + b2)
        det2 = (p.mu * F) ** 2 * s[..., 0] * s[..., 1] / np.sqrt(PQ) * (1.0 + a2 + b2) / PQ
    else:
        r = np.hypot(x[..., 0], x[..., 1])
        det2 = (p.mu * F) ** 2 * _radial_g(r) * _sech2(r)
    det_k = e3 * (p.dy * s[..., 3] * F) * (-p.dx * s[..., 4] * F) * (p.mu_z * s[..., 5] * F) * det2
    out = np.prod(det_k, axis=-1)
    return float(out) if out.ndim == 0 else out


def phi_inv(
    f: np.ndarray | Sequence[float],
    contact: RectangularContact | Sequence[RectangularContact],
    tangential: str = "paper",
    margin: float = DEFAULT_MARGIN,
    fz_floor: float = DEFAULT_FZ_FLOOR,
) -> np.ndarray:
    """Inverse parametrisation ``xi = phi^-1(f)``, saturating outside the image of ``phi``.

    Exact (Appendix I, eq. 29 for the paper tangential map) for wrenches in the image of
    ``phi`` whose normalised coordinates are within the margin. Anything else is saturated
    so that the result is always finite and ``phi(phi_inv(f))`` is a nearby wrench in K:

    1. ``F = max(f_z, fz_min + fz_floor)``; ``xi_3 = log(F - fz_min)``. ``F`` replaces ``f_z``
       in all the ratios below (so ``f_z <= 0`` is handled).
    2. Tangential ``(u, v) = (f_x, f_y) / (mu F)``. Paper map: if ``(u, v)`` is outside the
       reachable set ``R`` it is scaled radially onto its boundary (direction preserved); then
       ``tanh(xi_1) = u sqrt((1 + v^2) / (1 - u^2 v^2))``, ``tanh(xi_2) = v sqrt((1 + u^2) /
       (1 - u^2 v^2))`` (the solution of eq. 29 with the signs of ``f_x``, ``f_y``), each
       clamped to ``+-(1 - margin)``. Radial map: ``rho = ||(u, v)||`` is clamped to
       ``1 - margin`` and ``(xi_1, xi_2) = atanh(rho) (u, v) / rho``.
    3. ``tanh(xi_4) = (M_x / F - delta_y0) / delta_y``, ``tanh(xi_5) = (-M_y / F - delta_x0) /
       delta_x``, ``tanh(xi_6) = M_z / (mu_z F)``, each clamped to ``+-(1 - margin)`` (CoP
       and torsion saturated at the sole's edge, minus the margin).

    Args:
        f: Wrenches, shape ``(..., 6 nc)``, N and N m; must be finite.
        contact: One contact or a sequence of ``nc`` contacts.
        tangential: Tangential map, one of :data:`TANGENTIAL_MAPS`.
        margin: Saturation margin of the tanh arguments, ``0 < margin < 1``; with the default
            ``1e-6``, ``|xi_i| <= 7.25`` (the reference MATLAB code uses 0.1, i.e. +-0.9).
        fz_floor: Floor of ``f_z - fz_min``, N, > 0.

    Returns:
        ``xi``, shape ``(..., 6 nc)``, always finite.

    Raises:
        ValueError: On a wrong shape, non-finite ``f``, bad ``margin`` / ``fz_floor`` or an
            unknown ``tangential`` name.
    """
    _check_inverse_options(margin, fz_floor)
    w, p, nc = _setup(f, contact, tangential, "f")
    if not np.isfinite(w).all():
        raise ValueError("f must be finite (got inf or NaN)")
    columns = [w[..., i] for i in range(6)]
    terms = _rectangle_inverse(columns, p, tangential, 1.0 - margin, fz_floor, _ArrayMath)
    return np.stack(terms, axis=-1).reshape((*w.shape[:-2], 6 * nc))


def reachable_friction_fraction(
    theta: float | np.ndarray, tangential: str = "paper"
) -> float | np.ndarray:
    """Supremum over ``xi`` of ``||(f_x, f_y)|| / (mu f_z)`` along the direction ``theta``.

    For the paper map the image of the tangential map is ``R = {u^2 (1 + 2 v^2) < 1,
    v^2 (1 + 2 u^2) < 1}`` (from eq. 29: ``tanh^2 xi_1 < 1`` iff ``u^2 (1 + 2 v^2) < 1``); both
    constraints increase along each ray, so with ``c = cos(theta)``, ``s = sin(theta)``::

        fraction^2 = min(2 / (c^2 + sqrt(c^4 + 8 c^2 s^2)), 2 / (s^2 + sqrt(s^4 + 8 c^2 s^2)))

    which equals 1 only for ``theta = k pi / 4``. For the radial map the fraction is 1 in
    every direction (the whole open disc is reached).

    Args:
        theta: Direction of the tangential force ``atan2(f_y, f_x)``, rad, any shape.
        tangential: Tangential map, one of :data:`TANGENTIAL_MAPS`.

    Returns:
        Fraction in ``(0, 1]``, same shape as ``theta`` (float for a scalar).
    """
    _check_tangential(tangential)
    th = np.asarray(theta, dtype=float)
    if tangential == "radial":
        out = np.ones_like(th)
    else:
        c2 = np.cos(th) ** 2
        s2 = np.sin(th) ** 2
        cs8 = 8.0 * c2 * s2
        # 2 / 0 would be an absent constraint (c = 0 or s = 0): the other one is then 1.
        k1 = 2.0 / np.maximum(c2 + np.sqrt(c2 * c2 + cs8), _TINY)
        k2 = 2.0 / np.maximum(s2 + np.sqrt(s2 * s2 + cs8), _TINY)
        out = np.sqrt(np.minimum(np.minimum(k1, k2), 1.0))
    return float(out) if out.ndim == 0 else out


class Coverage(NamedTuple):
    """How much of the friction disc a tangential map reaches, measured by sampling ``phi``.

    Attributes:
        tangential: The map.
        theta: Direction bins of the tangential force, rad, shape (n,).
        fraction: Largest ``||f_t|| / (mu f_z)`` sampled in each bin, shape (n,).
        min_fraction: Smallest of ``fraction``.
        min_theta: Bin centre where it occurs, rad.
    """

    tangential: str
    theta: np.ndarray
    fraction: np.ndarray
    min_fraction: float
    min_theta: float


def sampled_coverage(
    tangential: str = "paper", n_directions: int = 180, n_samples: int = 400, xi_max: float = 12.0
) -> Coverage:
    """Measure the reach of ``phi`` per direction by sampling ``xi_1, xi_2`` (independent of
    :func:`reachable_friction_fraction`'s closed form).

    ``(xi_1, xi_2)`` runs over an ``n_samples x n_samples`` grid of ``[-xi_max, xi_max]^2``,
    denser near the edges where ``tanh`` saturates; each sample's tangential force is binned
    by direction and the largest fraction of ``mu f_z`` kept per bin.

    Args:
        tangential: One of :data:`TANGENTIAL_MAPS`.
        n_directions: Number of direction bins over ``[0, 2 pi)``.
        n_samples: Grid points per axis.
        xi_max: Half-width of the grid.
    """
    contact = RectangularContact()
    ramp = np.sinh(np.linspace(-1.0, 1.0, n_samples) * np.arcsinh(xi_max))
    x1, x2 = np.meshgrid(ramp, ramp)
    xi = np.zeros((x1.size, 6))
    xi[:, 0], xi[:, 1] = x1.ravel(), x2.ravel()
    wrenches = phi(xi, contact, tangential)
    fraction = np.hypot(wrenches[:, 0], wrenches[:, 1]) / (contact.mu * wrenches[:, 2])
    angle = np.mod(np.arctan2(wrenches[:, 1], wrenches[:, 0]), 2.0 * np.pi)
    bins = np.minimum((angle / (2.0 * np.pi) * n_directions).astype(int), n_directions - 1)
    best = np.zeros(n_directions)
    np.maximum.at(best, bins, fraction)
    centres = (np.arange(n_directions) + 0.5) * 2.0 * np.pi / n_directions
    worst = int(np.argmin(best))
    return Coverage(tangential, centres, best, float(best[worst]), float(centres[worst]))
