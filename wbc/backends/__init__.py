"""Controller backends: the interface, the controller, and where backends are found.

>>> from wbc.backends import make_backend, backend_names
>>> [name for name in backend_names() if name in ("jerk", "qp", "socp")]
['jerk', 'qp', 'socp']
>>> backend = make_backend("qp", solver="daqp")      # doctest: +SKIP

A name that is unknown, or whose dependencies are not installed, raises
:class:`wbc.exceptions.BackendNotFoundError` listing what is available. Your own backend:
subclass :class:`Backend`, then :func:`register_backend`, an entry point in the group
``wbc.backends``, or ``module:Class`` in a scenario (docs/backends.md, "Adding a backend").
"""

from wbc.backends.base import (
    Backend,
    BackendError,
    Controller,
    ControlOutput,
    MomentumCommand,
    StepDiagnostics,
    WrenchDecision,
    WrenchRequest,
)
from wbc.backends.registry import (
    ENTRY_POINT_GROUP,
    backend_names,
    get_backend_class,
    make_backend,
    register_backend,
)

__all__ = [
    "ENTRY_POINT_GROUP",
    "Backend",
    "BackendError",
    "ControlOutput",
    "Controller",
    "MomentumCommand",
    "StepDiagnostics",
    "WrenchDecision",
    "WrenchRequest",
    "backend_names",
    "get_backend_class",
    "make_backend",
    "register_backend",
]
