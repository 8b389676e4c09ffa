"""What identifies a run: content hashes of the resolved scenario, the backend and the code.

A run's id is the SHA-256 (first 32 hex digits) of the scenario document with every override
applied (its ``name`` and ``description`` left out: they change nothing simulated), the
entry of its backend run, and the code version. The code version hashes every source file
of the ``wbc`` package (``.py``, ``.c``, the bundled robot configs) and the versions of the
packages a run's numbers depend on: a change of either gives new ids, so a rerun computes
the runs again instead of mixing versions; a change to the docs, the tests or a spec's
comments keeps them. The variant id hashes the document with every backend entry (it is the
same for every run of one variant and seed): the runs of every backend on one variant and seed
share it (the pairing key of the statistics), and an axis over one run's options (the jerk's
gains) gives variants of their own, each paired with the runs of the other backends, whose
ids it leaves unchanged (they are computed once).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import json
import platform
import socket
from pathlib import Path
from typing import Any

import wbc

__all__ = ["RUN_PACKAGES", "code_version", "content_hash", "run_versions"]

#: Packages whose versions a run's numbers depend on (hashed into the code version and
#: recorded in every row as ``version_<name>``).
RUN_PACKAGES = (
    "numpy",
    "scipy",
    "pin",
    "mujoco",
    "qpsolvers",
    "daqp",
    "clarabel",
    "cvxpy",
    "icub-models",
    "pandas",
)

_SOURCE_SUFFIXES = (".py", ".c", ".yaml")
_DESCRIPTIVE = ("name", "description")


def content_hash(*parts: Any) -> str:
    """SHA-256 of the canonical JSON of ``parts`` (sorted keys), first 32 hex digits."""
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:32]


def physical_content(document: dict[str, Any], backends: bool = False) -> dict[str, Any]:
    """A scenario document without its name and description, and without its backends
    unless ``backends``."""
    left_out = _DESCRIPTIVE if backends else (*_DESCRIPTIVE, "backends")
    return {k: v for k, v in document.items() if k not in left_out}


@functools.cache
def run_versions() -> dict[str, str]:
    """Python's and :data:`RUN_PACKAGES`' versions in this process (missing: ``""``)."""
    versions = {"python": platform.python_version(), "wbc": wbc.__version__}
    for name in RUN_PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = ""
    return versions


@functools.cache
def code_version() -> str:
    """Hash of the ``wbc`` package's sources and :func:`run_versions` (see the module doc)."""
    root = Path(wbc.__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.suffix in _SOURCE_SUFFIXES):
        if "__pycache__" in path.parts:
            continue
        digest.update(path.relative_to(root).as_posix().encode("utf-8") + b"\0")
        digest.update(path.read_bytes() + b"\0")
    digest.update(json.dumps(run_versions(), sort_keys=True).encode("utf-8"))
    return digest.hexdigest()[:32]


@functools.cache
def host() -> str:
    """This machine's name (recorded in every row as ``worker``)."""
    return socket.gethostname()
