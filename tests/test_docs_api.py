"""The example of docs/api.md runs as printed and does what it says: the iCub stands."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def example_code() -> str:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 1, "docs/api.md should hold exactly one Python example"
    return blocks[0]


def test_the_api_example_stands_the_robot(capsys: pytest.CaptureFixture[str]) -> None:
    namespace: dict[str, object] = {"__name__": "docs_api_example"}
    exec(compile(example_code(), str(DOC), "exec"), namespace)
    printed = capsys.readouterr().out
    assert "status='solved'" in printed and "'left'" in printed

    state, reference, output = namespace["state"], namespace["reference"], namespace["output"]
    contacts, robot = namespace["contacts"], namespace["robot"]
    assert namespace["step"] == 199  # the whole loop ran
    # standing where it started: CoM within 5 mm of its reference, both feet loaded
    assert np.linalg.norm(state.com - reference.com) < 5e-3
    total_fz = sum(w[2] for w in output.wrenches.values())
    weight = state.mass * 9.81
    assert abs(total_fz - weight) < 0.05 * weight
    for foot, wrench in output.wrenches.items():
        assert contacts[foot].contains(wrench), foot
    assert output.diagnostics.k_violation == 0.0 and not output.diagnostics.fallback
    measured = namespace["sole_wrenches"](robot.scene, namespace["data"])
    for foot in robot.model.foot_names:
        assert measured[foot][2] > 0.3 * weight / 2, foot  # MuJoCo agrees: both feet bear load
