"""What the commands write: their output directories, made before any work so that a bad
``--out`` fails at once, not after the runs, and files written whole or not at all.

Files and directories get the permissions the user's umask gives a new file or directory
(``0o644`` and ``0o755`` under the usual ``022``), although they are made as private
temporaries (``tempfile`` makes them ``0o600`` and ``0o700``) and renamed into place.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from wbc.exceptions import OutputError

__all__ = ["make_output_dir", "make_public", "write_atomic"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def make_public(path: Path | str) -> None:
    """Give a file or directory made by ``tempfile`` the mode of a plain new one (see the
    module docstring)."""
    base = 0o777 if Path(path).is_dir() else 0o666
    os.chmod(path, base & ~_umask())


def write_atomic(path: Path | str, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same directory and a rename.

    Readers see either the previous file or the complete new one, never a partial write; on
    failure the temporary file is removed and an existing ``path`` is left untouched.

    Args:
        path: Destination; its parent directory is created if missing.
        data: Text (written as UTF-8, line ends as given) or bytes.

    Returns:
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = data.encode("utf-8") if isinstance(data, str) else data
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as tmp:
            tmp.write(payload)
            tmp.flush()
            os.fsync(tmp.fileno())
        make_public(tmp_name)
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    return path


def make_output_dir(path: Path | str) -> Path:
    """Create ``path`` and its parents if missing.

    Raises:
        OutputError: It cannot be made: a file is in its place or on its way, or the
            permission is missing.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"cannot make the output directory {path}: a file is in its place")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot make the output directory {path}: {exc}") from exc
    return path
