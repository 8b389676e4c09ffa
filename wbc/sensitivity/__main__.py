"""``python -m wbc.sensitivity [--quiet | --progress] --out DIR``: ``wbc sensitivity``, with its
errors (``wbc: error: ...``, exit status 2) and its handling of SIGINT and SIGTERM (exit
status 130 and 143, the output directory left as it was, no staging directory left)."""

from __future__ import annotations

import sys

from wbc.cli import main as wbc


def main(argv: list[str] | None = None) -> int:
    """Run ``wbc sensitivity`` with these arguments; returns the exit status."""
    return wbc(["sensitivity", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
