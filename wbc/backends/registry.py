"""Where backends are found: by name, or by ``module:Class``.

Three sources, in this order:

1. the built-in backends (``qp``, ``socp``, ``jerk``) and any backend registered in this
   process with :func:`register_backend`;
2. installed packages that declare an entry point in the group ``wbc.backends``
   (``[project.entry-points."wbc.backends"] mine = "my_package.backend:MyBackend"``, see
   ``examples/wbc-example-backend``), read once per process (reading the installed packages'
   metadata costs about 20 ms, and every scenario checks its runs' backends) and read again
   by :func:`register_backend` and when a name is not found (a package installed since);
3. a ``module:Class`` path (``backend: my_package.backend:MyBackend`` in a scenario), imported
   on demand.

A backend module is imported only when its backend is asked for, so a backend whose
dependencies are missing does not stop the others; asking for it raises
:class:`~wbc.exceptions.BackendNotFoundError` with what is installed and how to install the
rest.
"""

from __future__ import annotations

import functools
import importlib.metadata
from typing import Any

from wbc.backends.base import Backend
from wbc.exceptions import BackendNotFoundError
from wbc.plugins import is_class_path, load_class

__all__ = [
    "ENTRY_POINT_GROUP",
    "backend_names",
    "get_backend_class",
    "is_backend_path",
    "is_known_backend",
    "make_backend",
    "register_backend",
    "shadowed_entry_points",
]

#: The entry-point group installed packages declare their backends in.
ENTRY_POINT_GROUP = "wbc.backends"

_BUILT_IN: dict[str, str] = {
    "qp": "wbc.backends.qp:QPBackend",
    "socp": "wbc.backends.socp:SOCPBackend",
    "jerk": "wbc.backends.jerk:JerkBackend",
}
_REGISTERED: dict[str, str | type[Backend]] = {}


def register_backend(name: str, backend: str | type[Backend]) -> None:
    """Make a backend known under ``name`` in this process.

    Args:
        name: The name scenarios and :func:`make_backend` use.
        backend: The :class:`~wbc.backends.Backend` subclass, or its ``module:Class`` path.

    Raises:
        ValueError: ``name`` is empty or already taken by another backend.
    """
    if not name or ":" in name:
        raise ValueError(f"a backend name must be non-empty and without ':', got {name!r}")
    _entry_points.cache_clear()
    known = _known()
    if name in known and known[name] != backend:
        raise ValueError(f"backend name {name!r} is taken by {known[name]!r}")
    _REGISTERED[name] = backend


@functools.cache
def _entry_points() -> dict[str, str]:
    """The installed packages' backends, by name (cached: see the module docstring; callers
    must not change the dict)."""
    return {ep.name: ep.value for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def _known(name: str | None = None) -> dict[str, str | type[Backend]]:
    """Every backend known by name; the entry points are read again when ``name`` is not
    among them."""
    known = {**_entry_points(), **_BUILT_IN, **_REGISTERED}
    if name is not None and name not in known:
        _entry_points.cache_clear()
        known = {**_entry_points(), **_BUILT_IN, **_REGISTERED}
    return known


def backend_names() -> list[str]:
    """Names of every backend known by name (built in, registered, or an installed entry
    point), sorted; ``module:Class`` paths are accepted too."""
    return sorted(_known())


def shadowed_entry_points() -> dict[str, str]:
    """Installed entry points whose name a built-in or registered backend takes (so they are
    never used), by name: their ``module:Class``."""
    own = {**_BUILT_IN, **_REGISTERED}
    return {name: path for name, path in _entry_points().items() if name in own}


def is_known_backend(name: str) -> bool:
    """Whether ``name`` is a backend known by name (built in, registered, or an installed
    entry point, read again when ``name`` is not among those read before)."""
    return name in _known(name)


def is_backend_path(name: str) -> bool:
    """Whether ``name`` has the form ``module.path:Class``."""
    return is_class_path(name)


def get_backend_class(name: str) -> type[Backend]:
    """The backend class known under ``name``, or at the ``module:Class`` path ``name``.

    Raises:
        BackendNotFoundError: Unknown name, a module that cannot be imported, or a class that
            is not a :class:`~wbc.backends.Backend` or has no ``name``.
    """
    known = _known(name)
    target = known.get(name, name)
    cls: type[Backend]
    if isinstance(target, type):
        cls = target
    elif name in known or is_backend_path(name):
        cls = load_class(target, Backend, f"backend {name!r}", BackendNotFoundError)
    else:
        raise BackendNotFoundError(
            f"unknown backend {name!r}; available backends: {', '.join(backend_names())} "
            "(or a module:Class path)"
        )
    if not (isinstance(getattr(cls, "name", None), str) and cls.name):
        raise BackendNotFoundError(
            f"backend {name!r}: {cls.__name__} has no class attribute 'name' (a non-empty str)"
        )
    return cls


def make_backend(name: str, **options: Any) -> Backend:
    """Instantiate a backend by name (or ``module:Class``) with its options (validated by the
    backend's constructor)."""
    return get_backend_class(name)(**options)
