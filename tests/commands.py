"""Running the ``wbc`` command as a user would, for the tests of bad input, faults and signals:
in a subprocess, on tiny scenarios, as a plain file owner even when the tests run as root."""

from __future__ import annotations

import ctypes
import glob
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
BALANCING = SCENARIOS / "two_feet_balancing.yaml"

#: One backend, 50 ms, no settling: a whole comparison in about a second.
TINY = ["--backend", "qp", "--set", "simulation.duration=0.05"]
TINY += ["--set", "simulation.settle_time=0", "--no-progress"]


def long_run(seconds: float = 30.0) -> list[str]:
    """Options of a run that lasts long enough to be interrupted (about 0.1 s per simulated
    second and backend here)."""
    return ["--set", f"simulation.duration={seconds}", "--set", "simulation.settle_time=0"]


def command(*arguments: str | Path) -> list[str]:
    """The command line of ``python -m wbc.cli ARGUMENTS`` (this interpreter, no shell)."""
    return [sys.executable, "-m", "wbc.cli", *map(str, arguments)]


def run(
    arguments: Sequence[str], cwd: Path | None = None, **popen
) -> subprocess.CompletedProcess[str]:
    """Run ``wbc`` to its end; returns its status and output."""
    return subprocess.run(
        arguments, cwd=cwd, capture_output=True, text=True, timeout=300, env=_env(), **popen
    )


def start(arguments: Sequence[str], cwd: Path | None = None, **popen) -> subprocess.Popen[str]:
    """Start ``wbc`` in the background (stdout and stderr captured)."""
    return subprocess.Popen(
        arguments,
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        **popen,
    )


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT)
    return env


def staging_dirs(out: Path) -> list[str]:
    """The staging directories and old copies of ``out`` beside it."""
    return [
        *glob.glob(str(out.parent / f".{out.name}.wbc-staging.*")),
        *glob.glob(str(out.parent / f".{out.name}.wbc-old.*")),
    ]


def wait_for(condition: Callable[[], object], what: str, timeout: float = 120.0) -> None:
    """Poll ``condition`` until it holds (a bound against hanging, not a measurement)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def children(pid: int) -> list[int]:
    """The live (not zombie) child processes of ``pid`` (Linux ``/proc``)."""
    found = []
    for stat in glob.glob("/proc/[0-9]*/stat"):
        try:
            with open(stat) as stream:
                state, parent = stream.read().rsplit(")", 1)[1].split()[:2]
        except OSError:
            continue
        if int(parent) == pid and state != "Z":
            found.append(int(stat.split("/")[2]))
    return found


def command_line(pid: int) -> str:
    """The command line of process ``pid`` ("" once it has ended)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as stream:
            return stream.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def handles_sigterm(pid: int) -> bool:
    """Whether process ``pid`` has a handler for SIGTERM (wbc's ``main`` installs one first
    thing; Python alone has none): the command has started."""
    try:
        with open(f"/proc/{pid}/status") as stream:
            caught = next(line for line in stream if line.startswith("SigCgt:"))
    except (OSError, StopIteration):
        return False
    return bool(int(caught.split()[1], 16) >> (15 - 1) & 1)


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as stream:
            return stream.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


#: Linux capabilities that let root ignore file permissions (DAC_OVERRIDE,
#: DAC_READ_SEARCH, FOWNER).
_DAC_CAPABILITIES = (1, 2, 3)


def _drop_file_capabilities() -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    for capability in _DAC_CAPABILITIES:
        if libc.prctl(24, capability, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "cannot drop a capability")


def as_file_owner() -> dict[str, Callable[[], None]]:
    """``Popen`` options under which file permissions apply as to their owner: as root, the
    child drops the capabilities that bypass them (skips the test where it cannot)."""
    if os.geteuid() != 0:
        return {}
    try:
        subprocess.run([sys.executable, "-c", "pass"], preexec_fn=_drop_file_capabilities)
    except subprocess.SubprocessError:
        pytest.skip("running as root without the right to drop capabilities")
    return {"preexec_fn": _drop_file_capabilities}
