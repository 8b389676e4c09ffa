"""Shared fixtures: robots are built once per test session (building takes ~10 ms each), and
one tiny comparison with its videos (about 15 s) serves the report's tests and the browser's."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.comparisons import tiny_switching
from wbc.robot import Robot, load_robot


@pytest.fixture(scope="session")
def tiny_comparison(tmp_path_factory) -> Path:
    """``wbc compare`` of :func:`tiny_switching` (four runs, with videos, no sensitivity)."""
    from wbc.cli import main

    tmp = tmp_path_factory.mktemp("compare")
    out = tmp / "out"
    arguments = ["compare", str(tiny_switching(tmp)), "--out", str(out), "--no-progress"]
    assert main([*arguments, "--no-sensitivity"]) == 0
    return out


@pytest.fixture(scope="session")
def icub() -> Robot:
    """The paper's iCub (iCubGazeboV2_5, 23 torque-controlled joints)."""
    return load_robot("iCubGazeboV2_5")
