"""Output directories of the commands, made before any work so that a bad ``--out`` fails
at once, not after the runs."""

from __future__ import annotations

from pathlib import Path

from wbc.exceptions import OutputError

__all__ = ["make_output_dir"]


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
