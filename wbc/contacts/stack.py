"""The active contacts of one control step, stacked: their kinematics and their set K.

The force variables of the active contacts are stacked in the order of ``feet``
(:attr:`ContactSet.offsets` gives where each contact's block starts). Everything a backend
needs of the contacts is here, written with each contact's generator ``G_k``
(:class:`wbc.contacts.Contact`)::

    J         = [G_k^T J_k]          constrained motion, (n_f, nv)
    J_dot v   = [G_k^T J_dot_k v]    (n_f,)
    A         = [A_k G_k]            force variables to momentum rate (eq. 16), (6, n_f)
    A_dot     = [A_k_dot G_k]        its time derivative (eq. 17), (6, n_f)

with ``J_k`` the LOCAL 6D Jacobian of contact ``k``'s frame and ``A_k`` the map of a wrench
in that frame to the momentum rate about the CoM (:class:`wbc.robot.model.FootState`).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from wbc.contacts.base import Contact, ExactConstraints, LinearConstraints

if TYPE_CHECKING:
    from wbc.robot.model import RobotState

__all__ = [
    "ContactSet",
    "block_diagonal",
    "contact_set",
    "stack_exact",
    "stack_linearized",
    "stacked_violation",
]


class ContactSet(NamedTuple):
    """The active contacts of one step, stacked in a fixed order.

    Attributes:
        feet: Active foot names, in stacking order.
        contacts: Their contact-stability sets K, same order.
        jacobian: ``J``, shape (n_f, nv).
        jdot_v: ``J_dot v``, shape (n_f,).
        momentum_map: ``A``, shape (6, n_f).
        momentum_map_dot: ``A_dot``, shape (6, n_f).
        offsets: Start of each contact's block of force variables, and ``n_f`` last.
    """

    feet: tuple[str, ...]
    contacts: tuple[Contact, ...]
    jacobian: np.ndarray
    jdot_v: np.ndarray
    momentum_map: np.ndarray
    momentum_map_dot: np.ndarray
    offsets: tuple[int, ...]

    @property
    def size(self) -> int:
        """Number of stacked force variables ``n_f``."""
        return self.offsets[-1]

    def blocks(self, f: np.ndarray) -> list[np.ndarray]:
        """The force variables of each contact (views of ``f``, shape (n_f,))."""
        return [f[a:b] for a, b in zip(self.offsets, self.offsets[1:], strict=False)]

    def split(self, f: np.ndarray) -> dict[str, np.ndarray]:
        """Stacked force variables to the wrench ``G_k f_k`` of each foot (new (6,) arrays).

        Raises:
            ValueError: ``f`` does not have ``n_f`` entries.
        """
        if np.shape(f) != (self.size,):
            raise ValueError(f"expected {self.size} stacked force variables, got {np.shape(f)}")
        return {
            foot: contact.generator @ block
            for foot, contact, block in zip(self.feet, self.contacts, self.blocks(f), strict=True)
        }

    def stack(self, wrenches: Mapping[str, np.ndarray]) -> np.ndarray:
        """The force variables of per-foot 6D wrenches (measurements), stacked, (n_f,)."""
        return np.concatenate(
            [
                c.from_wrench(wrenches[foot])
                for foot, c in zip(self.feet, self.contacts, strict=True)
            ]
        )

    def violation(self, f: np.ndarray) -> float:
        """How far the stacked ``f`` is outside K (:func:`stacked_violation`), N or N m."""
        return stacked_violation(self.contacts, f)

    def normal_rows(self, selected: Sequence[bool]) -> np.ndarray:
        """The rows giving the normal force ``f_z`` of the selected contacts from the stacked
        force variables (a contact's f_z row of its generator, at its block), shape
        (selected, n_f)."""
        rows = np.zeros((sum(selected), self.size))
        row = 0
        for contact, start, chosen in zip(self.contacts, self.offsets, selected, strict=False):
            if chosen:
                rows[row, start : start + contact.size] = contact.generator[2]
                row += 1
        return rows

    def nominal(self, weight: float) -> np.ndarray:
        """``weight`` (N) shared equally as normal forces at the contacts' centres, (n_f,)."""
        share = weight / len(self.contacts)
        return np.concatenate([c.nominal(share) for c in self.contacts])


def stacked_violation(contacts: Sequence[Contact], f: np.ndarray) -> float:
    """How far stacked force variables are outside the contacts' K: the largest
    :meth:`Contact.violation` of their blocks (0 when every block is in its K), N or N m."""
    worst, start = 0.0, 0
    for contact in contacts:
        worst = max(worst, contact.violation(f[start : start + contact.size]))
        start += contact.size
    return worst


def contact_set(
    state: RobotState, contacts: Mapping[str, Contact], feet: Sequence[str]
) -> ContactSet:
    """Stack the kinematics of the active feet.

    Args:
        state: The step's dynamics snapshot (must contain every foot in ``feet``).
        contacts: The contact of every foot that may be active.
        feet: Active feet, at least one, each once.

    Raises:
        ValueError: No active foot, or a foot twice.
        KeyError: A foot of ``feet`` is not in ``state.feet`` or ``contacts``.
    """
    feet = tuple(feet)
    if not feet:
        raise ValueError("at least one contact must be active")
    if len(set(feet)) != len(feet):
        raise ValueError(f"a foot is listed twice in the active contacts {feet}")
    active = tuple(contacts[foot] for foot in feet)
    parts = []
    for foot, contact in zip(feet, active, strict=True):
        frame = state.feet[foot]
        parts.append(
            contact.restrict(
                frame.jacobian, frame.jdot_v, frame.wrench_to_momentum, frame.wrench_to_momentum_dot
            )
        )
    offsets = (0, *itertools.accumulate(c.size for c in active))
    if len(parts) == 1:
        jacobian, jdot_v, momentum_map, momentum_map_dot = parts[0]
    else:
        jacobians, jdot_vs, maps, map_dots = zip(*parts, strict=True)
        jacobian, jdot_v = np.concatenate(jacobians), np.concatenate(jdot_vs)
        momentum_map = np.concatenate(maps, axis=1)
        momentum_map_dot = np.concatenate(map_dots, axis=1)
    return ContactSet(
        feet=feet,
        contacts=active,
        jacobian=jacobian,
        jdot_v=jdot_v,
        momentum_map=momentum_map,
        momentum_map_dot=momentum_map_dot,
        offsets=offsets,
    )


def block_diagonal(blocks: Sequence[np.ndarray]) -> np.ndarray:
    """The block-diagonal matrix of 2D ``blocks``, in order."""
    rows = sum(b.shape[0] for b in blocks)
    cols = sum(b.shape[1] for b in blocks)
    out = np.zeros((rows, cols))
    r = c = 0
    for block in blocks:
        out[r : r + block.shape[0], c : c + block.shape[1]] = block
        r += block.shape[0]
        c += block.shape[1]
    return out


def _contact_tuple(contacts: Contact | Sequence[Contact]) -> tuple[Contact, ...]:
    out = (contacts,) if isinstance(contacts, Contact) else tuple(contacts)
    if not out:
        raise ValueError("at least one contact is needed")
    for c in out:
        if not isinstance(c, Contact):
            raise TypeError(f"expected a Contact, got {type(c).__name__}")
    return out


def stack_linearized(
    contacts: Contact | Sequence[Contact], n_facets: int = 12
) -> LinearConstraints:
    """Block-diagonal inscribed polytope ``C f <= b`` of the stacked force variables.

    Args:
        contacts: The active contacts, in stacking order.
        n_facets: Friction-polygon sides per contact (>= 3).

    Returns:
        The rows of contact ``k`` follow those of contact ``k - 1``, each in the order of its
        :meth:`Contact.linearized`.
    """
    parts = [c.linearized(n_facets) for c in _contact_tuple(contacts)]
    return LinearConstraints(
        C=block_diagonal([p.C for p in parts]), b=np.concatenate([p.b for p in parts])
    )


def stack_exact(contacts: Contact | Sequence[Contact]) -> ExactConstraints:
    """Block-diagonal exact constraints of the stacked force variables.

    Args:
        contacts: The active contacts, in stacking order.

    Returns:
        The linear rows and the cones of contact ``k`` follow those of contact ``k - 1``.
    """
    parts = [c.exact() for c in _contact_tuple(contacts)]
    return ExactConstraints(
        G=block_diagonal([p.G for p in parts]),
        h=np.concatenate([p.h for p in parts]),
        A_soc=block_diagonal([p.A_soc for p in parts]),
        b_soc=np.concatenate([p.b_soc for p in parts]),
        cone_sizes=tuple(size for p in parts for size in p.cone_sizes),
    )
