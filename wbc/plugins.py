"""Classes named by a ``module:Class`` path: a user's backend or task, imported on demand."""

from __future__ import annotations

import importlib
import re
from typing import Any

__all__ = ["is_class_path", "load_class"]

_PATH = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


def is_class_path(text: str) -> bool:
    """Whether ``text`` has the form ``module.path:Class``."""
    return bool(_PATH.match(text))


def load_class(path: str, base: type, what: str, error: type[Exception]) -> type[Any]:
    """The class at ``module:Class`` ``path``, a subclass of ``base``.

    Args:
        path: ``module.path:Class``.
        base: The class it must derive from.
        what: How messages name it (``"backend 'my.module:Mine'"``).
        error: The exception raised when it cannot be had.

    Raises:
        error: The module cannot be imported (or raises when it is), has no such attribute,
            or it is not a subclass of ``base``.
    """
    module_name, _, class_name = path.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        hint = (
            "wbc's own dependencies come with `pip install -e .`"
            if module_name.split(".")[0] == "wbc"
            else "check the module path, or install its package"
        )
        raise error(f"{what} cannot be loaded ({exc}): {hint}") from exc
    except Exception as exc:  # the module itself is broken: a SyntaxError, a NameError, ...
        raise error(
            f"{what}: importing {module_name!r} raised {type(exc).__name__}: {exc}"
        ) from exc
    cls = getattr(module, class_name, None)
    if cls is None:
        raise error(f"{what}: module {module_name!r} has no {class_name!r}")
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise error(f"{what} is {cls!r}, not a subclass of {base.__module__}.{base.__qualname__}")
    return cls
