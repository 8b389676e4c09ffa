"""Every file a sweep writes, in one output directory, through this module alone.

The directory's rules (to be served later by the project's shared output layer):

* The path is made absolute and normalised (``..`` resolved) before anything else. It is
  refused when it is a symbolic link, when it is or contains the current directory, when a
  file is in its place, and when it is a non-empty directory that this tool did not write:
  the manifest ``.wbc-sweep.json`` decides that, listing the files the tool writes at the top
  level and the folders it owns. Inside an owned folder only the tool's own names are
  allowed (``part-HASH.parquet``...); any other entry makes the directory foreign. A
  directory written by another sweep (another spec ``name``) is refused too.
* An exclusive lock (``flock`` on ``.lock``) is held while the sweep runs: a second writer
  fails at once.
* Every file is written atomically (a temporary file in the same folder, then a rename;
  :func:`wbc.outputs.write_atomic`), after the manifest lists it. Results go in small Parquet
  parts, one per batch of finished runs, so that a killed sweep keeps every part written;
  :meth:`SweepStore.compact` later merges them (a reader takes each run once, also between
  the merged file's write and the parts' removal). Leftover temporary files of the tool's
  names are removed when the directory is opened.
* Names in paths come from content hashes or from this module's fixed names only.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from wbc.exceptions import OutputError
from wbc.outputs import write_atomic
from wbc.sweep.identity import content_hash
from wbc.sweep.results import from_parquet, to_parquet

__all__ = ["MANIFEST", "SweepStore"]

MANIFEST = ".wbc-sweep.json"
LOCK = ".lock"
TOOL = "wbc sweep"

_HASH_PARQUET = re.compile(r"[0-9a-f]{32}\.parquet")
_PART = re.compile(r"(part|compact)-[0-9a-f]{32}\.parquet")
#: Owned folders and the names allowed inside (None: the tool's scratch space, any name).
OWNED_DIRS: dict[str, re.Pattern[str] | None] = {
    "results": _PART,
    "limits": _PART,
    "logs": _HASH_PARQUET,
    "scratch": None,
}
#: Keys of the row that identify it, per table.
TABLE_KEYS = {"results": "run_id", "limits": "limit_id"}
#: Statuses of the rows that a rerun runs again.
RETRIED = ("timeout", "crashed", "refused")
_FILE_NAME = re.compile(r"[a-z0-9_]+\.(csv|html|json|yaml)")
_TEMPORARY = re.compile(r"\.(?P<name>.+)\.[^.]+\.tmp")


def _refuse(root: Path, why: str) -> OutputError:
    return OutputError(f"will not write the sweep to {root}: {why}")


class SweepStore:
    """The output directory of one sweep, locked while open (see the module docstring).

    Use :meth:`open`; :meth:`close` releases the lock.
    """

    def __init__(self, root: Path, manifest: dict[str, Any], lock_fd: int) -> None:
        self.root = root
        self._manifest = manifest
        self._lock_fd = lock_fd

    # -- opening -----------------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | Path, sweep: str) -> SweepStore:
        """Open (or make) the directory of the sweep named ``sweep`` and lock it.

        Raises:
            OutputError: The directory is refused (see the module docstring), cannot be
                made, or another sweep holds its lock.
        """
        root = Path(os.path.abspath(path))
        if os.path.islink(root):
            raise _refuse(root, "it is a symbolic link")
        cwd = Path.cwd().resolve()
        real = Path(os.path.realpath(root))
        if real == cwd or real in cwd.parents:
            raise _refuse(root, "it is or contains the current directory")
        if root.exists() and not root.is_dir():
            raise _refuse(root, "a file is in its place")
        if root.is_dir() and any(root.iterdir()):
            cls._read_manifest(root, sweep)
        try:
            root.mkdir(parents=True, exist_ok=True)
            lock_fd = os.open(root / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise _refuse(root, str(exc)) from exc
        try:
            fcntl.flock(lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(lock_fd)
            raise _refuse(root, "another wbc sweep is writing to it (its lock is held)") from None
        try:
            if (root / MANIFEST).exists():
                manifest = cls._read_manifest(root, sweep)
            else:
                manifest = {"tool": TOOL, "format": 1, "sweep": sweep, "files": []}
                write_atomic(root / MANIFEST, json.dumps(manifest, indent=1))
            store = cls(root, manifest, lock_fd)
            store._check_entries()
            shutil.rmtree(root / "scratch", ignore_errors=True)
        except BaseException:
            os.close(lock_fd)
            raise
        return store

    @staticmethod
    def _read_manifest(root: Path, sweep: str) -> dict[str, Any]:
        path = root / MANIFEST
        if not path.is_file() or path.is_symlink():
            raise _refuse(root, f"it is not empty and was not written by {TOOL} (no {MANIFEST})")
        try:
            manifest = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise _refuse(root, f"its {MANIFEST} is unreadable ({exc})") from exc
        if (
            not isinstance(manifest, dict)
            or manifest.get("tool") != TOOL
            or not isinstance(manifest.get("files"), list)
        ):
            raise _refuse(root, f"its {MANIFEST} is not a {TOOL} manifest")
        if manifest.get("sweep") != sweep:
            raise _refuse(
                root, f"it holds the sweep {manifest.get('sweep')!r}, not {sweep!r}; give another"
            )
        return manifest

    def _check_entries(self) -> None:
        """Refuse foreign entries; remove the tool's leftover temporary files."""
        listed = {MANIFEST, LOCK, *self._manifest["files"]}
        for entry in self.root.iterdir():
            self._check_entry(entry, entry.name in listed or entry.name in OWNED_DIRS, listed)
            pattern = OWNED_DIRS.get(entry.name)
            if pattern is not None and entry.is_dir() and not entry.is_symlink():
                for inner in entry.iterdir():
                    allowed = bool(pattern.fullmatch(inner.name)) and inner.is_file()
                    self._check_entry(inner, allowed, None, pattern)

    def _check_entry(
        self,
        entry: Path,
        allowed: bool,
        listed: set[str] | None,
        pattern: re.Pattern[str] | None = None,
    ) -> None:
        if entry.is_symlink():
            raise _refuse(self.root, f"{entry} is a symbolic link")
        if allowed:
            return
        temporary = _TEMPORARY.fullmatch(entry.name)
        if temporary and entry.is_file():
            name = temporary.group("name")
            if (listed is not None and name in listed) or (pattern and pattern.fullmatch(name)):
                entry.unlink()
                return
        raise _refuse(self.root, f"{entry} was not written by {TOOL} (not in its {MANIFEST})")

    # -- writing -----------------------------------------------------------------------------
    def _register(self, name: str) -> None:
        if name not in self._manifest["files"]:
            self._manifest["files"] = sorted({*self._manifest["files"], name})
            write_atomic(self.root / MANIFEST, json.dumps(self._manifest, indent=1))

    def write_file(self, name: str, data: str | bytes) -> Path:
        """Write a top-level file of a fixed name (``[a-z0-9_]+.(csv|html|json|yaml)``)."""
        if not _FILE_NAME.fullmatch(name):
            raise ValueError(f"not a sweep file name: {name!r}")
        self._register(name)
        return write_atomic(self.root / name, data)

    def read_file(self, name: str) -> str | None:
        """A top-level file's text, or None when the sweep has not written it."""
        path = self.root / name
        if name not in self._manifest["files"] or not path.is_file():
            return None
        return path.read_text(encoding="utf-8")

    def _folder(self, name: str) -> Path:
        folder = self.root / name
        folder.mkdir(exist_ok=True)
        return folder

    def append(self, table: str, rows: Sequence[dict[str, Any]]) -> Path:
        """Write ``rows`` as a new part of ``table`` (``results`` or ``limits``)."""
        ids = [row[TABLE_KEYS[table]] for row in rows]
        name = f"part-{content_hash(table, ids, rows[0].get('finished_at'))}.parquet"
        return write_atomic(self._folder(table) / name, to_parquet(rows))

    def write_log(self, run_id: str, data: bytes) -> Path:
        """Write a run's per-step log (Parquet bytes) as ``logs/RUN_ID.parquet``."""
        name = f"{run_id}.parquet"
        if not _HASH_PARQUET.fullmatch(name):
            raise ValueError(f"not a run id: {run_id!r}")
        return write_atomic(self._folder("logs") / name, data)

    @property
    def scratch(self) -> Path:
        """The tool's scratch folder (Dask's and MuJoCo's files; emptied on open and close)."""
        return self._folder("scratch")

    # -- reading -----------------------------------------------------------------------------
    def _parts(self, table: str) -> list[Path]:
        folder = self.root / table
        if not folder.is_dir():
            return []
        return sorted(p for p in folder.iterdir() if _PART.fullmatch(p.name))

    def read(self, table: str) -> pd.DataFrame:
        """Every row of ``table``, one per run (or bisection): the last one written."""
        return from_parquet([str(p) for p in self._parts(table)], TABLE_KEYS[table])

    def finished(self, table: str) -> set[str]:
        """Ids of the rows of ``table`` that are final: every row but those of a run stopped
        by its timeout or its process's death, or refused by a worker running other code
        (rerun: the machine may be to blame)."""
        rows = self.read(table)
        if rows.empty:
            return set()
        final = ~rows["status"].isin(RETRIED)
        return set(rows.loc[final, TABLE_KEYS[table]])

    def compact(self, table: str) -> None:
        """Merge the parts of ``table`` into one file (then remove the parts)."""
        parts = self._parts(table)
        if len(parts) < 2:
            return
        rows = self.read(table)
        ids = sorted(rows[TABLE_KEYS[table]])
        merged = self._folder(table) / f"compact-{content_hash(table, ids)}.parquet"
        write_atomic(merged, to_parquet(rows))
        for part in parts:
            if part != merged:
                part.unlink()

    def close(self) -> None:
        """Empty the scratch folder and release the lock."""
        shutil.rmtree(self.root / "scratch", ignore_errors=True)
        if self._lock_fd >= 0:
            os.close(self._lock_fd)
            self._lock_fd = -1

    def __enter__(self) -> SweepStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
