"""The code of docs/backends.md runs as printed: its backend passes the contract the page
tells a reader to run, and its task acts in a controller."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.cases import make_case
from benchmarks.steps import foot_cones
from wbc.backends import Backend, Controller
from wbc.contacts import contact_set
from wbc.robot import Robot
from wbc.tasks import MomentumTask, PostureTask
from wbc.testing import BackendContract
from wbc.torques import Eq23

DOC = Path(__file__).resolve().parents[1] / "docs" / "backends.md"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)


def _run(name: str) -> dict[str, Any]:
    """The namespace of the page's block that defines ``name``."""
    (block,) = [b for b in _blocks() if f"class {name}" in b]
    namespace: dict[str, Any] = {}
    exec(compile(block, str(DOC), "exec"), namespace)
    return namespace


class TestDocumentedBackend(BackendContract):
    def make_backend(self) -> Backend:
        return _run("MinimumNormBackend")["MinimumNormBackend"]()


def test_the_documented_task_adds_its_torque_in_the_null_space(icub: Robot) -> None:
    """With the page's backend (whose f* does not depend on the torques), the task changes
    the torques by exactly ``N_Lambda (-gain N_Lambda M_bar_s s_dot)``."""
    backend = _run("MinimumNormBackend")["MinimumNormBackend"]
    damping = _run("JointDamping")["JointDamping"]
    cones = foot_cones(icub)
    case = make_case(icub.model, "two_feet", cones, n_states=1)
    state = icub.model.snapshot(case.qs[0], case.vs[0])
    taus = []
    for extra in ([], [damping(icub.model, 2.0)]):
        tasks = [MomentumTask(), PostureTask(), *extra]
        controller = Controller(icub.model, backend(), cones, tasks)
        taus.append(controller.step(state, case.measured, case.reference, case.active, 0.01).tau)
    eq23 = Eq23(state, contact_set(state, cones, case.active), icub.model.v_index)
    torque_map = eq23.torque_map(np.zeros(icub.model.n))
    expected = torque_map.nullspace @ (-2.0 * eq23.nullspace_inertia(state.s_dot))
    assert np.linalg.norm(expected) > 1e-3  # the task does act
    np.testing.assert_allclose(taus[1] - taus[0], expected, rtol=1e-8, atol=1e-8)
