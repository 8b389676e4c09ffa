"""PlaCo peer of the benchmark: a stand-alone script run in its own virtual environment.

PlaCo (PyPI ``placo``) pins pinocchio 3.x while wbc uses pinocchio 4, so this file imports
nothing from wbc and runs under ``.venv-placo/bin/python`` as a subprocess of
:mod:`benchmarks.peer`. It talks JSON, one object per line, on stdin/stdout:

* ``{"cmd": "setup", "key": ..., "urdf": PATH, "states": NPZ, "joint_order": [...],
  "contacts": {foot: {"frame", "length", "width"}}, "active": [...], "mu": ..,
  "com": [..], "posture": {joint: rad}}``: build one DynamicsSolver (reply: versions, sizes
  and a sanity check of the first solve);
* ``{"cmd": "run", "key": ..., "n": N}``: time N steps, cycling through the states (reply:
  per-step times of ``update_kinematics()`` and ``solve()``, in seconds, and the number of
  successful solves; with ``"times": false``, the number of successful solves only);
* ``{"cmd": "mark", "collect": bool}``: call ``gc.collect()`` (when asked) then
  ``os.sched_yield()``, where an instruction count under
  ``valgrind --tool=callgrind --dump-before=sched_yield`` cuts (:mod:`benchmarks.callgrind`);
* ``{"cmd": "quit"}``.

The problem is PlaCo's whole-body inverse dynamics QP over joint accelerations, contact
wrenches and torques: one hard frame task and one planar (unilateral) contact per active sole,
a soft CoM task and a soft posture (joints) task, PlaCo's default torque limits and torque
regularisation.
"""

from __future__ import annotations

import gc
import json
import os
import sys
import time
from typing import Any

import numpy as np
import placo


class PeerCase:
    """One DynamicsSolver on one robot in one support, with its states.

    Args:
        spec: The ``setup`` command.

    Raises:
        ValueError: The URDF's joint order differs from wbc's.
    """

    def __init__(self, spec: dict[str, Any]) -> None:
        self.robot = placo.RobotWrapper(spec["urdf"], placo.Flags.ignore_collisions)
        names = list(self.robot.model.names)
        if names != list(spec["joint_order"]):
            raise ValueError(f"joint order differs from wbc's: {names} vs {spec['joint_order']}")
        data = np.load(spec["states"])
        self.qs, self.vs = data["qs"], data["vs"]
        self.index = 0
        robot = self.robot
        robot.state.q = self.qs[0].copy()
        robot.state.qd = np.zeros(robot.model.nv)
        robot.update_kinematics()
        self.solver = placo.DynamicsSolver(robot)
        self.solver.dt = float(spec["dt"])
        self.contacts = []
        for foot in spec["active"]:
            contact_spec = spec["contacts"][foot]
            frame = contact_spec["frame"]
            task = self.solver.add_frame_task(frame, robot.get_T_world_frame(frame))
            task.configure(f"{foot}_sole", "hard", 1.0, 1.0)
            contact = self.solver.add_planar_contact(task)
            contact.length = float(contact_spec["length"])
            contact.width = float(contact_spec["width"])
            contact.mu = float(spec["mu"])
            self.contacts.append(contact)
        com_task = self.solver.add_com_task(np.asarray(spec["com"], dtype=float))
        com_task.configure("com", "soft", 1.0)
        com_task.kp = float(spec["com_kp"])
        com_task.kd = float(spec["com_kd"])
        posture = self.solver.add_joints_task()
        posture.set_joints({k: float(v) for k, v in spec["posture"].items()})
        posture.configure("posture", "soft", float(spec["posture_weight"]))
        posture.kp = float(spec["posture_kp"])
        posture.kd = float(spec["posture_kd"])
        self.weight = float(robot.total_mass()) * 9.81

    def check(self) -> dict[str, Any]:
        """Solve the first state once and report what came out (sanity of the setup)."""
        self._load(0)
        result = self.solver.solve(False)
        fz = sum(float(c.wrench[2]) for c in self.contacts)
        return {"success": bool(result.success), "fz_sum": fz, "weight": self.weight}

    def _load(self, i: int) -> None:
        self.robot.state.q = self.qs[i]
        self.robot.state.qd = self.vs[i]

    def run(self, n: int) -> dict[str, Any]:
        """Time ``n`` steps: set the state, ``update_kinematics()``, ``solve(False)``."""
        kinematics, solve = [], []
        successes = 0
        clock = time.perf_counter
        for _ in range(n):
            self._load(self.index)
            self.index = (self.index + 1) % len(self.qs)
            t0 = clock()
            self.robot.update_kinematics()
            t1 = clock()
            result = self.solver.solve(False)
            t2 = clock()
            kinematics.append(t1 - t0)
            solve.append(t2 - t1)
            successes += bool(result.success)
        return {"kinematics": kinematics, "solve": solve, "successes": successes}


def _versions() -> dict[str, str]:
    from importlib.metadata import version

    out = {"python": sys.version.split()[0]}
    for name in ("placo", "pin", "numpy"):
        try:
            out[name] = version(name)
        except Exception:  # a missing distribution: report it, do not fail
            out[name] = "unknown"
    return out


def main() -> int:
    """Serve commands from stdin until ``quit`` or end of input."""
    cases: dict[str, PeerCase] = {}
    for line in sys.stdin:
        if not line.strip():
            continue
        command = json.loads(line)
        try:
            if command["cmd"] == "setup":
                case = PeerCase(command)
                cases[command["key"]] = case
                reply = {
                    "ok": True,
                    "versions": _versions(),
                    "nv": int(case.robot.model.nv),
                    "check": case.check(),
                }
            elif command["cmd"] == "run":
                result = cases[command["key"]].run(int(command["n"]))
                if not command.get("times", True):
                    result = {"successes": result["successes"]}
                reply = {"ok": True, **result}
            elif command["cmd"] == "mark":
                if command.get("collect", False):
                    gc.collect()
                os.sched_yield()
                reply = {"ok": True}
            elif command["cmd"] == "quit":
                break
            else:
                reply = {"ok": False, "error": f"unknown command {command['cmd']!r}"}
        except Exception as exc:  # reported to the parent, which decides what to do
            reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        sys.stdout.write(json.dumps(reply) + "\n")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
