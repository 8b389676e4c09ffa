"""Tiny sweeps for the tests: short runs of the shipped push scenario, two backends."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
SWEEPS = Path(__file__).resolve().parents[2] / "sweeps"

#: A sweep of 2 frictions x 2 seeds x 2 backends = 8 runs of 0.15 s.
TINY = {
    "name": "tiny",
    "scenarios": [str(SCENARIOS / "push_forward_100N.yaml")],
    "backends": ["qp", "jerk"],
    "set": {
        "simulation.duration": 0.15,
        "simulation.settle_time": 0.05,
        "disturbances": [],
        "measurement.noise_std.left": [1.0, 1.0, 2.0, 0.02, 0.02, 0.005],
        "measurement.noise_std.right": [1.0, 1.0, 2.0, 0.02, 0.02, 0.005],
    },
    "axes": [{"key": "simulation.friction", "values": [0.8, 1.0]}],
    "push": {
        "direction_deg": {"values": [90]},
        "magnitude_N": {"values": [60]},
        "delay_s": {"values": [0.02]},
        "duration": 0.1,
    },
    "repeats": {"count": 2, "seed": 1},
}


@pytest.fixture
def write_spec(tmp_path: Path):
    """``write_spec(changes)``: TINY with top-level keys replaced, as a file."""

    def write(changes: dict | None = None, name: str = "spec.yaml") -> Path:
        document = {**yaml.safe_load(yaml.safe_dump(TINY)), **(changes or {})}
        path = tmp_path / name
        path.write_text(yaml.safe_dump(document, sort_keys=False))
        return path

    return write
