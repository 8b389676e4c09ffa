"""The per-control-step log of a run, preallocated as arrays and turned into one table.

A step records what the run produced (times, wrenches, momenta, torques, diagnostics);
what is derived from it (each foot's CoP, friction use, CoP margin and whether its measured
wrench is in K) is computed for all rows at once when the table is made.

Columns (units in docs/scenarios.md, "Per-step log"), in this order: ``time``, ``phase``,
``active``; per foot and wrench component ``c`` the commanded, measured and true values
(``{foot}_cmd_c``, ``{foot}_meas_c``, ``{foot}_true_c``), then the foot's measured CoP,
whether the measured wrench is in K, the friction use and the CoP margin; per momentum
component ``H_c``, ``H_ref_c``, ``H_err_c``; ``com_*``, ``com_ref_*``;
``posture_error_norm``, ``base_z``; ``tau_<joint>`` (commanded) and ``tau_applied_<joint>``
(what the motors applied, :mod:`wbc.plant.actuation`); the controller's diagnostics; the
disturbances' total wrench ``push_*`` (force, and its moment about the CoM). The robot's
quantities are the plant's (its true momentum, CoM and posture), the references the
controller's. Beside the table, not a column of it: MuJoCo's ``qpos`` at each recorded step
(:meth:`StepLog.states`), what the report's videos render.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from wbc.backends import ControlOutput
from wbc.contacts import RectangularContact
from wbc.robot.model import RobotState
from wbc.sim.state_machine import Phase

__all__ = ["LOADED_FZ", "PUSH_COLUMNS", "WRENCH_COMPONENTS", "StepLog"]

WRENCH_COMPONENTS = ("fx", "fy", "fz", "mx", "my", "mz")
MOMENTUM_COMPONENTS = ("lx", "ly", "lz", "ax", "ay", "az")

#: Log columns of the disturbances' total wrench at a control step: force, N, and its moment
#: about the CoM, N m, world axes.
PUSH_COLUMNS = tuple(f"push_{c}" for c in WRENCH_COMPONENTS)

#: A foot's measured normal force above which its CoP and friction use are logged, N.
LOADED_FZ = 1.0

_DIAGNOSTICS = ("k_violation", "build_time", "solve_time", "torque_time", "total_time")


class StepLog:
    """The log of one run, one row per control step.

    Args:
        feet: Every foot, in the robot's order.
        contacts: The controllers' contact of every foot (for the measured-wrench columns).
        joints: Controlled joints, config order.
        capacity: Largest number of rows.
        nq: Size of MuJoCo's ``qpos``.
    """

    def __init__(
        self,
        feet: Sequence[str],
        contacts: Mapping[str, RectangularContact],
        joints: Sequence[str],
        capacity: int,
        nq: int,
    ) -> None:
        self.feet, self.joints = tuple(feet), tuple(joints)
        self.contacts = contacts
        self.rows = 0
        n, nf = capacity, len(self.feet)
        self.time = np.empty(n)
        self.text: dict[str, list[str]] = {"phase": [], "active": [], "status": []}
        self.fallback_reason: list[str] = []
        self.wrenches = np.full((n, nf, 6, 3), np.nan)  # commanded, measured, true
        self.active = np.empty((n, nf), dtype=bool)
        self.momentum = np.empty((n, 6, 3))  # H, H_ref, H_err
        self.com = np.empty((n, 3, 2))  # com, com_ref
        self.posture_error = np.empty(n)
        self.base_z = np.empty(n)
        self.tau = np.empty((n, len(self.joints)))
        self.tau_applied = np.empty((n, len(self.joints)))
        self.torque_saturated = np.empty(n, dtype=bool)
        self.fallback = np.empty(n, dtype=bool)
        self.iterations = np.empty(n, dtype=np.int64)
        self.diagnostics = np.empty((n, len(_DIAGNOSTICS) + 1))  # + dynamics_time
        self.push = np.empty((n, 6))
        self.qpos = np.empty((n, nq))

    def record(
        self,
        t: float,
        phase: Phase,
        state: RobotState,
        true_wrenches: Mapping[str, np.ndarray],
        measured: Mapping[str, np.ndarray],
        output: ControlOutput,
        dynamics_time: float,
        push: np.ndarray,
        tau_applied: np.ndarray,
        torque_saturated: bool,
        qpos: np.ndarray,
    ) -> None:
        """Append the row of one control step.

        Args:
            t: Time, s.
            phase: The state machine's output.
            state: The plant's state (a snapshot of the true state with the plant's model).
            true_wrenches: Simulated sole wrenches per foot.
            measured: Measured sole wrenches per foot.
            output: The controller's output.
            dynamics_time: Time of the snapshot, s.
            push: The disturbances' force and moment about the CoM, shape (6,).
            tau_applied: The torques the motors applied, N m, shape (n,).
            torque_saturated: Whether the torque limit clipped a joint at this physics step.
            qpos: MuJoCo's ``data.qpos`` (copied), shape (nq,).
        """
        row = self.rows
        self.rows += 1
        self.time[row] = t
        diagnostics = output.diagnostics
        for key, value in (
            ("phase", phase.name),
            ("active", "+".join(phase.active)),
            ("status", diagnostics.status),
        ):
            self.text[key].append(value)
        self.fallback_reason.append(diagnostics.fallback_reason)
        for k, foot in enumerate(self.feet):
            wrenches = self.wrenches[row, k]
            commanded = output.wrenches.get(foot)
            if commanded is not None:
                wrenches[:, 0] = commanded
            wrenches[:, 1] = measured[foot]
            wrenches[:, 2] = true_wrenches[foot]
            self.active[row, k] = foot in phase.active
        references = phase.references
        self.momentum[row, :, 0] = state.momentum
        self.momentum[row, :, 1] = output.momentum.reference.momentum
        self.momentum[row, :, 2] = state.momentum - output.momentum.reference.momentum
        self.com[row, :, 0] = state.com
        self.com[row, :, 1] = references.com
        self.posture_error[row] = np.linalg.norm(state.s - references.posture)
        self.base_z[row] = state.q[2]
        self.tau[row] = output.tau
        self.tau_applied[row] = tau_applied
        self.torque_saturated[row] = torque_saturated
        self.fallback[row] = diagnostics.fallback
        self.iterations[row] = diagnostics.iterations
        self.diagnostics[row, :-1] = [getattr(diagnostics, name) for name in _DIAGNOSTICS]
        self.diagnostics[row, -1] = dynamics_time
        self.push[row] = push
        self.qpos[row] = qpos

    @staticmethod
    def _loaded_values(contact: RectangularContact, wrenches: np.ndarray) -> list[np.ndarray]:
        """``(cop_x, cop_y, friction_use, cop_margin)`` of measured wrenches (rows, 6), each of
        shape (rows,); NaN where the normal force is at most :data:`LOADED_FZ`. The CoP margin
        is the distance to the nearest edge of the contact rectangle, m (< 0 outside)."""
        fz = wrenches[:, 2]
        unloaded = ~(fz > LOADED_FZ)
        with np.errstate(divide="ignore", invalid="ignore"):
            cop_x, cop_y = -wrenches[:, 4] / fz, wrenches[:, 3] / fz
            friction_use = np.asarray(contact.friction_use(wrenches), dtype=float)
        (x_min, x_max), (y_min, y_max) = contact.x, contact.y
        margin = np.minimum.reduce([cop_x - x_min, x_max - cop_x, cop_y - y_min, y_max - cop_y])
        values = [cop_x, cop_y, friction_use, margin]
        for value in values:
            value[unloaded] = np.nan
        return values

    def states(self) -> np.ndarray:
        """MuJoCo's ``qpos`` at each recorded step (rows as :meth:`frame`'s), shape
        (rows, nq)."""
        return self.qpos[: self.rows].copy()

    def frame(self) -> pd.DataFrame:
        """The log as a table, one row per recorded step."""
        n = self.rows
        columns: dict[str, object] = {
            "time": self.time[:n],
            "phase": self.text["phase"],
            "active": self.text["active"],
        }
        for k, foot in enumerate(self.feet):
            for i, c in enumerate(WRENCH_COMPONENTS):
                for j, kind in enumerate(("cmd", "meas", "true")):
                    columns[f"{foot}_{kind}_{c}"] = self.wrenches[:n, k, i, j]
            contact, measured = self.contacts[foot], self.wrenches[:n, k, :, 1]
            cop_x, cop_y, friction_use, margin = self._loaded_values(contact, measured)
            columns[f"{foot}_cop_x"] = cop_x
            columns[f"{foot}_cop_y"] = cop_y
            # a foot out of contact is not asked to be in K
            inside = np.asarray(contact.contains(measured), dtype=bool) if n else np.zeros(0, bool)
            columns[f"{foot}_meas_in_K"] = ~self.active[:n, k] | inside
            columns[f"{foot}_friction_use"] = friction_use
            columns[f"{foot}_cop_margin"] = margin
        for i, c in enumerate(MOMENTUM_COMPONENTS):
            for j, prefix in enumerate(("H", "H_ref", "H_err")):
                columns[f"{prefix}_{c}"] = self.momentum[:n, i, j]
        for i, c in enumerate("xyz"):
            columns[f"com_{c}"] = self.com[:n, i, 0]
            columns[f"com_ref_{c}"] = self.com[:n, i, 1]
        columns["posture_error_norm"] = self.posture_error[:n]
        columns["base_z"] = self.base_z[:n]
        for i, joint in enumerate(self.joints):
            columns[f"tau_{joint}"] = self.tau[:n, i]
        for i, joint in enumerate(self.joints):
            columns[f"tau_applied_{joint}"] = self.tau_applied[:n, i]
        columns["torque_saturated"] = self.torque_saturated[:n]
        columns["status"] = self.text["status"]
        columns["fallback"] = self.fallback[:n]
        columns["fallback_reason"] = self.fallback_reason
        columns["iterations"] = self.iterations[:n]
        for i, name in enumerate((*_DIAGNOSTICS, "dynamics_time")):
            columns[name] = self.diagnostics[:n, i]
        for i, name in enumerate(PUSH_COLUMNS):
            columns[name] = self.push[:n, i]
        return pd.DataFrame(columns)
