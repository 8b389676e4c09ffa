"""A run in a child process of its own, so that a timeout or a crash costs that run alone.

A Dask worker cannot stop a task that runs too long, and a solver that crashes takes the
worker with it. Each worker thread therefore keeps one child Python process
(``python -m wbc.sweep.isolation``, started on first use, its imports paid once) and hands it
one call at a time over a pair of pipes. A call that exceeds its timeout kills the child (the
next call starts a new one); a child that dies is reported with its exit status. The child
exits when its pipe closes or its parent dies; its standard output is discarded (MuJoCo
prints there) and its working directory is the sweep's scratch directory when the
``WBC_SWEEP_SCRATCH`` variable names one (MuJoCo writes its log file there). The child gets its
parent's import path (``PYTHONPATH``), so that it runs the very modules whose code version the
worker checked, whatever its working directory.
"""

from __future__ import annotations

import os
import pickle
import select
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any, NamedTuple

__all__ = ["CallResult", "IsolatedRunner", "runner"]

SCRATCH_VARIABLE = "WBC_SWEEP_SCRATCH"
_HEADER = 8


class CallResult(NamedTuple):
    """What a call in the child gave.

    Attributes:
        status: ``"ok"``, ``"exception"`` (it raised), ``"timeout"`` or ``"crashed"``.
        value: The return value (``"ok"``), else a message.
    """

    status: str
    value: Any


def _send(fd: int, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(len(data).to_bytes(_HEADER, "little") + data)
    while view:
        view = view[os.write(fd, view) :]


def _receive(fd: int, deadline: float | None) -> Any:
    """One message from ``fd``; raises TimeoutError past ``deadline`` (``time.monotonic``)
    and EOFError when the writer has gone."""

    def exactly(size: int) -> bytes:
        chunks, missing = [], size
        while missing:
            if deadline is not None:
                left = deadline - time.monotonic()
                if left <= 0 or not select.select([fd], [], [], left)[0]:
                    raise TimeoutError
            chunk = os.read(fd, min(missing, 1 << 20))
            if not chunk:
                raise EOFError
            chunks.append(chunk)
            missing -= len(chunk)
        return b"".join(chunks)

    return pickle.loads(exactly(int.from_bytes(exactly(_HEADER), "little")))


class IsolatedRunner:
    """One child process serving calls, one at a time (not thread-safe: one per thread)."""

    def __init__(self) -> None:
        self._process: subprocess.Popen[bytes] | None = None
        self._to_child = self._from_child = -1

    def _start(self) -> subprocess.Popen[bytes]:
        to_child_r, to_child_w = os.pipe()
        from_child_r, from_child_w = os.pipe()
        scratch = os.environ.get(SCRATCH_VARIABLE)
        path = [entry or os.getcwd() for entry in sys.path]
        process = subprocess.Popen(
            [sys.executable, "-m", "wbc.sweep.isolation", str(to_child_r), str(from_child_w)],
            pass_fds=(to_child_r, from_child_w),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            cwd=scratch if scratch and os.path.isdir(scratch) else None,
            env={**os.environ, "PYTHONPATH": os.pathsep.join(path)},
        )
        os.close(to_child_r)
        os.close(from_child_w)
        self._to_child, self._from_child = to_child_w, from_child_r
        return process

    def stop(self) -> None:
        """Kill the child (if any) and close the pipes."""
        if self._process is not None:
            self._process.kill()
            self._process.wait()
            os.close(self._to_child)
            os.close(self._from_child)
            self._process = None

    def call(self, function: Callable[..., Any], args: tuple, timeout: float) -> CallResult:
        """``function(*args)`` in the child, within ``timeout`` s of wall time."""
        if self._process is not None and self._process.poll() is not None:
            self.stop()
        if self._process is None:
            self._process = self._start()
        process = self._process
        try:
            _send(self._to_child, (function, args))
            status, value = _receive(self._from_child, time.monotonic() + timeout)
            return CallResult(status, value)
        except TimeoutError:
            self.stop()
            return CallResult("timeout", f"stopped after the timeout of {timeout:g} s")
        except (EOFError, BrokenPipeError):
            code = process.wait()
            self.stop()
            return CallResult("crashed", f"the run's process died (exit status {code})")


_local = threading.local()


def runner() -> IsolatedRunner:
    """This thread's runner."""
    if not hasattr(_local, "runner"):
        _local.runner = IsolatedRunner()
    return _local.runner


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _serve(read_fd: int, write_fd: int) -> None:
    """The child's loop: a call per message until the pipe closes."""
    import logging

    logging.basicConfig(level=logging.CRITICAL)  # outcomes are recorded in the rows
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    while True:
        try:
            function, args = _receive(read_fd, None)
        except EOFError:
            return
        try:
            reply = ("ok", function(*args))
        except Exception as exc:
            lines = traceback.format_exception(exc)
            reply = ("exception", f"{type(exc).__name__}: {exc}\n{''.join(lines[-6:])}")
        _send(write_fd, reply)


if __name__ == "__main__":
    _serve(int(sys.argv[1]), int(sys.argv[2]))
