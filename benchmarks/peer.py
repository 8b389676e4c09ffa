"""The PlaCo peer: its virtual environment, its URDF, and the subprocess that times it.

PlaCo pins pinocchio 3.x, so it lives in its own virtual environment (``.venv-placo`` by
default, made by :func:`ensure_peer_venv` or by the Makefile) and runs
:mod:`benchmarks.placo_peer` as a subprocess. :class:`PlacoPeer` sends it one block of steps at
a time, between the blocks of wbc measurements, so that both see the same machine noise (the
parent waits while the peer runs: they never compete for a core).

The peer gets the very URDF wbc's pinocchio model is built from (icub-models' iCub with the
locked joints fixed and the visual/collision geometry removed: PlaCo cannot load the original
file, whose ``package://`` meshes it does not find), plus one massless frame per foot at the
centre of the foot rectangle, because PlaCo's planar contact is a rectangle centred on its
frame while wbc's sole rectangle is not (x in [-0.07, 0.12] m).
"""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from benchmarks.cases import BenchCase
from wbc.robot import Robot
from wbc.tasks import MomentumGains, PostureGains

__all__ = [
    "PEER_REQUIREMENT",
    "PeerError",
    "PeerSetup",
    "PlacoPeer",
    "ensure_peer_venv",
    "peer_urdf",
]

#: The PlaCo release the benchmark was written and checked against.
PEER_REQUIREMENT = "placo==0.10.2"

_SCRIPT = Path(__file__).with_name("placo_peer.py")
_CENTRE_SUFFIX = "_bench_centre"


class PeerError(RuntimeError):
    """The peer could not be installed, started or asked something."""


def venv_python(venv: Path) -> Path:
    """The interpreter of a virtual environment."""
    return venv / "bin" / "python"


def ensure_peer_venv(venv: Path, log: IO[str] | None = None) -> Path:
    """Make the peer's virtual environment if it has no PlaCo yet; return its interpreter.

    Runs ``python -m venv VENV`` and ``VENV/bin/python -m pip install placo==...`` (PyPI).

    Raises:
        PeerError: The environment cannot be made or PlaCo cannot be installed.
    """
    python = venv_python(venv)
    if python.exists() and _has_placo(python):
        return python
    log = log or sys.stderr
    log.write(f"[bench] making the PlaCo peer environment {venv} ({PEER_REQUIREMENT})\n")
    commands = [
        [sys.executable, "-m", "venv", str(venv)],
        [str(python), "-m", "pip", "install", "--quiet", PEER_REQUIREMENT],
    ]
    for command in commands:
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise PeerError(f"`{' '.join(command)}` failed: {done.stderr.strip()[-2000:]}")
    if not _has_placo(python):
        raise PeerError(f"{python} cannot import placo after installing {PEER_REQUIREMENT}")
    return python


def _has_placo(python: Path) -> bool:
    done = subprocess.run(
        [str(python), "-c", "import placo"], capture_output=True, text=True, check=False
    )
    return done.returncode == 0


def peer_urdf(robot: Robot) -> tuple[str, dict[str, dict[str, Any]]]:
    """wbc's reduced URDF plus a frame at the centre of every foot rectangle.

    Returns:
        The URDF text, and per foot the PlaCo contact: ``frame``, ``length`` (along the sole
        x axis) and ``width`` (along y), m.
    """
    root = ET.fromstring(robot.description.urdf)
    contacts: dict[str, dict[str, Any]] = {}
    for name, foot in robot.config.feet.items():
        frame = f"{foot.frame}{_CENTRE_SUFFIX}"
        ET.SubElement(root, "link", name=frame)
        joint = ET.SubElement(root, "joint", name=f"{frame}_fixed_joint", type="fixed")
        centre = (0.5 * (foot.x[0] + foot.x[1]), 0.5 * (foot.y[0] + foot.y[1]), 0.0)
        ET.SubElement(joint, "origin", xyz=" ".join(repr(c) for c in centre), rpy="0 0 0")
        ET.SubElement(joint, "parent", link=foot.frame)
        ET.SubElement(joint, "child", link=frame)
        contacts[name] = {
            "frame": frame,
            "length": foot.x[1] - foot.x[0],
            "width": foot.y[1] - foot.y[0],
        }
    return ET.tostring(root, encoding="unicode"), contacts


@dataclass
class PeerSetup:
    """What the peer reported when one case was set up.

    Attributes:
        key: ``"MODEL/SUPPORT"``.
        nv: PlaCo's velocity size (must equal wbc's).
        versions: Versions in the peer's environment.
        check: First solve: success, sum of the contact normal forces and the weight, N.
    """

    key: str
    nv: int
    versions: dict[str, str]
    check: dict[str, Any] = field(default_factory=dict)


class PlacoPeer:
    """A running peer subprocess.

    Args:
        python: The peer environment's interpreter.
        workdir: Where the URDF and state files are written.
        prefix: A command the interpreter runs under (e.g. valgrind's), none by default.
    """

    def __init__(self, python: Path, workdir: Path, prefix: Sequence[str] = ()) -> None:
        self.workdir = workdir
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.stderr_path = self.workdir / "peer.stderr"
        with self.stderr_path.open("w") as stderr:
            self.process = subprocess.Popen(
                [*prefix, str(python), str(_SCRIPT)],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=stderr,
                text=True,
                bufsize=1,
            )
        self.setups: dict[str, PeerSetup] = {}

    def _ask(self, command: dict[str, Any]) -> dict[str, Any]:
        process = self.process
        if process.poll() is not None or process.stdin is None or process.stdout is None:
            raise PeerError(f"the peer has exited ({self._stderr()})")
        process.stdin.write(json.dumps(command) + "\n")
        process.stdin.flush()
        line = process.stdout.readline()
        if not line:
            raise PeerError(f"the peer exited without answering ({self._stderr()})")
        reply = json.loads(line)
        if not reply.get("ok"):
            raise PeerError(f"the peer failed on {command['cmd']!r}: {reply.get('error')}")
        return reply

    def _stderr(self) -> str:
        try:
            return self.stderr_path.read_text()[-2000:].strip() or "no message"
        except OSError:
            return "no message"

    def setup(
        self,
        model_name: str,
        robot: Robot,
        case: BenchCase,
        dt: float,
        mu: float,
        momentum_gains: MomentumGains | None = None,
        posture_gains: PostureGains | None = None,
    ) -> PeerSetup:
        """Build the peer's solver for one model and support, on the case's states.

        The CoM and posture gains are wbc's (CoM kp/kd of the x axis of the momentum task,
        the posture task's scalar kp/kd) so that both controllers pursue the same goal.

        Raises:
            PeerError: The peer failed (e.g. a joint-order mismatch).
        """
        key = f"{model_name}/{case.support}"
        urdf, contacts = peer_urdf(robot)
        urdf_path = self.workdir / f"{model_name}.urdf"
        urdf_path.write_text(urdf)
        states_path = self.workdir / f"{model_name}_{case.support}.npz"
        np.savez(states_path, qs=case.qs, vs=case.vs)
        momentum = momentum_gains or MomentumGains()
        posture = posture_gains or PostureGains()
        model = robot.model
        reply = self._ask(
            {
                "cmd": "setup",
                "key": key,
                "urdf": str(urdf_path),
                "states": str(states_path),
                "joint_order": list(model.model.names),
                "contacts": contacts,
                "active": list(case.active),
                "mu": mu,
                "dt": dt,
                "com": case.reference.com.tolist(),
                "com_kp": float(momentum.kp_com[0]),
                "com_kd": float(momentum.kd_com[0]),
                "posture": dict(
                    zip(model.joint_names, case.reference.posture.tolist(), strict=True)
                ),
                "posture_kp": float(np.mean(posture.kp)),
                "posture_kd": float(np.mean(posture.kd)),
                "posture_weight": 1e-2,
            }
        )
        if reply["nv"] != model.nv:
            raise PeerError(f"{key}: the peer's nv is {reply['nv']}, wbc's is {model.nv}")
        setup = PeerSetup(key, reply["nv"], reply["versions"], reply["check"])
        self.setups[key] = setup
        return setup

    def run(self, model_name: str, support: str, n: int, times: bool = True) -> dict[str, Any]:
        """Time ``n`` peer steps of one case (see :meth:`PeerCase.run` in the peer script);
        without ``times``, the reply has the number of successful solves only."""
        return self._ask({"cmd": "run", "key": f"{model_name}/{support}", "n": n, "times": times})

    def mark(self, collect: bool = False) -> None:
        """Have the peer call ``os.sched_yield()`` (a cut of an instruction count), after a
        ``gc.collect()`` when ``collect``."""
        self._ask({"cmd": "mark", "collect": collect})

    def close(self) -> None:
        """Ask the peer to quit and wait for it (killing it if it does not)."""
        if self.process.poll() is None:
            try:
                if self.process.stdin is not None:
                    self.process.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
                    self.process.stdin.close()
                self.process.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self.process.kill()
                self.process.wait()

    def __enter__(self) -> PlacoPeer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
