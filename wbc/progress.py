"""Progress of the long commands on stderr: "run k of N" with an estimate of the time left.

::

    progress = Progress(len(tasks), "run", weights=[s.duration for s in tasks])
    for task in tasks:
        progress.start(task.name)   # "run 3 of 28: push_recovery/qp (ETA 1 min 5 s)"
        ...
        progress.done()

Shown on a terminal, or when asked (``enabled=True``, ``--progress``); never with
``enabled=False`` (``--quiet``, ``--no-progress``). The estimate is the time per unit of
weight so far times the weight left (weights: e.g. the simulated seconds of each run).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import TextIO


def format_duration(seconds: float) -> str:
    """``"42 s"``, ``"3 min 5 s"``, ``"1 h 2 min"``."""
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{int(seconds // 60)} min {int(seconds % 60)} s"
    return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60)} min"


def progress_enabled(requested: bool | None, stream: TextIO | None = None) -> bool:
    """``requested`` when given, else whether ``stream`` (stderr) is a terminal."""
    if requested is not None:
        return requested
    stream = sys.stderr if stream is None else stream
    return bool(getattr(stream, "isatty", lambda: False)())


class Progress:
    """Counts items of work and prints one line per item.

    Args:
        total: Number of items.
        noun: What an item is ("run", "video", "scenario").
        weights: Relative cost of each item, in order (all 1 when None).
        enabled: True or False to force, None for "on a terminal".
        stream: Where to print (stderr).
    """

    def __init__(
        self,
        total: int,
        noun: str,
        weights: Sequence[float] | None = None,
        enabled: bool | None = None,
        stream: TextIO | None = None,
    ) -> None:
        self.total, self.noun = total, noun
        self.weights = [1.0] * total if weights is None else [float(w) for w in weights]
        self.stream = sys.stderr if stream is None else stream
        self.enabled = progress_enabled(enabled, self.stream)
        self.started = 0
        self.finished = 0
        self._done_weight = 0.0
        self._clock = time.perf_counter()

    def eta(self) -> float | None:
        """Seconds left, estimated from the finished items (None before the first)."""
        if not self._done_weight:
            return None
        elapsed = time.perf_counter() - self._clock
        left = sum(self.weights[self.finished :])
        return elapsed / self._done_weight * left

    def _eta_text(self) -> str:
        eta = self.eta()
        return "" if eta is None else f" (ETA {format_duration(eta)})"

    def _print(self, text: str) -> None:
        if self.enabled:
            print(text, file=self.stream, flush=True)

    def start(self, what: str) -> None:
        """Item ``k`` begins: ``"run k of N: what (ETA ...)"``; the item before it, if not
        marked done, is done now."""
        if self.finished < self.started:
            self.done()
        self.started += 1
        self._print(f"{self.noun} {self.started} of {self.total}: {what}{self._eta_text()}")

    def done(self, what: str | None = None) -> None:
        """An item finished; with ``what``, print ``"run k of N done: what (ETA ...)"`` (for
        items that run in parallel and finish in any order)."""
        if self.finished < self.total:
            self._done_weight += self.weights[self.finished]
        self.finished += 1
        if what is not None:
            self._print(
                f"{self.noun} {self.finished} of {self.total} done: {what}{self._eta_text()}"
            )
