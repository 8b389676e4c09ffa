"""The bench's CSV files, written atomically (:func:`wbc.outputs.write_atomic`)."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from wbc.outputs import write_atomic

__all__ = ["format_cell", "write_csv"]


def format_cell(value: Any) -> Any:
    """A CSV cell: floats rounded to 0.1 (times in us) or 4 significant digits (ratios)."""
    if isinstance(value, float):
        if value != value:  # NaN
            return ""
        return f"{value:.1f}" if abs(value) >= 10 else f"{value:.4g}"
    return value


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> None:
    """Write ``rows`` (missing keys: empty cells) atomically as CSV with ``columns``."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({c: format_cell(row.get(c, "")) for c in columns})
    write_atomic(path, buffer.getvalue())
