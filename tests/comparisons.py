"""Small scenarios for the tests that run whole comparisons."""

from __future__ import annotations

from pathlib import Path

import yaml

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def tiny_switching(tmp_path: Path) -> Path:
    """Contact switching cut right after the switch to one foot."""
    doc = yaml.safe_load((SCENARIOS / "contact_switching.yaml").read_text())
    doc["name"] = "tiny_switching"
    doc["simulation"]["duration"] = 3.4
    doc["simulation"]["settle_time"] = 0.3
    doc["state_machine"].update(two_feet_time=0.2, shift_time=1.5)
    path = tmp_path / "tiny_switching.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path
