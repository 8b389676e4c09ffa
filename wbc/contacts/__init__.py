"""Contacts and their contact-stability sets K.

:class:`Contact` is the interface (force variables, generator, K's margins, its linearised
and exact forms, the parametrisation); :class:`RectangularContact` is a flat foot sole and
:class:`PointContact` a point with friction. :mod:`wbc.contacts.stack` stacks the active
contacts of a step.
"""

from wbc.contacts.base import Contact, ExactConstraints, ForceLimit, LinearConstraints
from wbc.contacts.point import PointContact
from wbc.contacts.rectangular import N_LINEAR_ROWS_EXTRA, RectangularContact, WrenchMargins
from wbc.contacts.stack import (
    ContactSet,
    block_diagonal,
    contact_set,
    stack_exact,
    stack_linearized,
    stacked_violation,
)

__all__ = [
    "N_LINEAR_ROWS_EXTRA",
    "Contact",
    "ContactSet",
    "ExactConstraints",
    "ForceLimit",
    "LinearConstraints",
    "PointContact",
    "RectangularContact",
    "WrenchMargins",
    "block_diagonal",
    "contact_set",
    "stack_exact",
    "stack_linearized",
    "stacked_violation",
]
