"""Every file a sweep writes, in one output directory, through this module alone.

The directory is a :class:`wbc.outputs.ResumableDirectory` of kind ``sweep`` (the output
layer's in-place mode, docs/scenarios.md "Outputs and bad input"):

* The path is resolved and refused as every command's ``--out`` is (a symbolic link, the
  root, inside another wbc output, a file), and so is a directory that is neither empty nor a
  sweep's (it has no ``wbc-manifest.json``, or one of another kind), or that holds another
  sweep (another spec ``name``, in ``sweep.json``): all before any run, nothing written.
* The directory is locked (``.NAME.wbc-lock`` beside it) while the sweep writes it: a second
  sweep into it fails at once, naming the process that holds it.
* Every file is listed in the manifest, then written atomically (a temporary file in the same
  folder, then a rename), so a killed sweep leaves at most a listed file missing, never an
  unlisted or a partial one; only listed files are read, overwritten or removed. Results go in
  small Parquet parts, one per batch of finished runs, so that a killed sweep keeps every
  part written; :meth:`SweepStore.compact` later merges them (a reader takes each run once,
  also between the merged file's write and the parts' removal).
* Dask's and MuJoCo's files go into a temporary folder inside the directory
  (:func:`wbc.outputs.temporary_directory`), removed on closing; the next sweep removes one
  a killed sweep left.
* Names in paths come from content hashes or from this module's fixed names only.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path, PurePosixPath
from typing import Any

import pandas as pd

from wbc.exceptions import OutputError
from wbc.outputs import ResumableDirectory, temporary_directory
from wbc.sweep.identity import content_hash
from wbc.sweep.results import from_parquet, to_parquet

__all__ = ["IDENTITY", "KIND", "SweepStore"]

KIND = "sweep"
"""The kind of output in the manifest."""
IDENTITY = "sweep.json"
"""The file that names the sweep a directory holds."""
#: Keys of the row that identify it, per table.
TABLE_KEYS = {"results": "run_id", "limits": "limit_id"}
#: Statuses of the rows that a rerun runs again.
RETRIED = ("timeout", "crashed", "refused")


class SweepStore:
    """The output directory of one sweep, locked while open (see the module docstring).

    Use :meth:`open`; :meth:`close` releases the lock.

    Attributes:
        root: The resolved output directory.
        scratch: The temporary folder for other programs' files (removed on closing).
    """

    def __init__(self, output: ResumableDirectory, scratch: Path) -> None:
        self._output = output
        self.root = output.path
        self.scratch = scratch

    # -- opening -----------------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | Path, sweep: str) -> SweepStore:
        """Open (or make) the directory of the sweep named ``sweep`` and lock it.

        Raises:
            OutputError: The directory is refused (see the module docstring), cannot be
                made, or another command holds its lock.
        """
        output = ResumableDirectory(path, KIND).__enter__()
        try:
            held = cls._held_sweep(output)
            if held is None:
                output.write(IDENTITY, json.dumps({"sweep": sweep}) + "\n")
            elif held != sweep:
                raise OutputError(
                    f"will not write the sweep {sweep!r} to {output.path}: it holds the sweep "
                    f"{held!r}; give another directory"
                )
            scratch = temporary_directory(output.path)
        except BaseException:
            output.close()
            raise
        return cls(output, scratch)

    @staticmethod
    def _held_sweep(output: ResumableDirectory) -> str | None:
        """The name of the sweep the directory holds (None: a new directory)."""
        if IDENTITY not in output.files:
            return None
        path = output.path / IDENTITY
        try:
            name = json.loads(path.read_text(encoding="utf-8"))["sweep"]
        except (OSError, UnicodeDecodeError, ValueError, TypeError, KeyError) as exc:
            raise OutputError(f"{path} is damaged ({exc!r}); give another directory") from exc
        if not isinstance(name, str):
            raise OutputError(f"{path} is damaged (no sweep name); give another directory")
        return name

    # -- writing -----------------------------------------------------------------------------
    def write_file(self, name: str, data: str | bytes) -> Path:
        """Write a top-level file of a fixed name (``index.html``, ``survival.csv``...)."""
        return self._output.write(name, data)

    def read_file(self, name: str) -> str | None:
        """A top-level file's text, or None when the sweep has not written it."""
        if name not in self._output.files:
            return None
        return (self.root / name).read_text(encoding="utf-8")

    def append(
        self, table: str, rows: Sequence[dict[str, Any]], logs: Mapping[str, bytes] | None = None
    ) -> None:
        """Write ``rows`` as a new part of ``table`` (``results`` or ``limits``), after the
        per-step logs of those runs (``logs``: Parquet bytes by run id) as
        ``logs/RUN_ID.parquet``; all are listed in the manifest at once, first."""
        ids = [row[TABLE_KEYS[table]] for row in rows]
        part = f"{table}/part-{content_hash(table, ids, rows[0].get('finished_at'))}.parquet"
        files = {f"logs/{run_id}.parquet": data for run_id, data in (logs or {}).items()}
        self._output.add([*files, part])
        for name, data in files.items():
            self._output.write(name, data)
        self._output.write(part, to_parquet(rows))

    # -- reading -----------------------------------------------------------------------------
    def _parts(self, table: str) -> list[str]:
        return sorted(
            f
            for f in self._output.files
            if PurePosixPath(f).parent == PurePosixPath(table) and f.endswith(".parquet")
        )

    def read(self, table: str) -> pd.DataFrame:
        """Every row of ``table``, one per run (or bisection): the last one written."""
        return from_parquet([str(self.root / p) for p in self._parts(table)], TABLE_KEYS[table])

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
        merged = f"{table}/compact-{content_hash(table, ids)}.parquet"
        self._output.write(merged, to_parquet(rows))
        self._output.remove([p for p in parts if p != merged])

    def close(self) -> None:
        """Remove the scratch folder and release the lock."""
        shutil.rmtree(self.scratch, ignore_errors=True)
        self._output.close()

    def __enter__(self) -> SweepStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
