"""Small scenarios for the tests that run whole comparisons, and synthetic logs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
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


FEET = ("left", "right")
COMPONENTS = ("fx", "fy", "fz", "mx", "my", "mz")


def synthetic_log(n: int = 101, dt: float = 0.01) -> pd.DataFrame:
    t = np.arange(n) * dt
    log = {"time": t, "phase": ["a"] * (n // 2) + ["b"] * (n - n // 2)}
    rows = np.arange(n)
    log["active"] = np.where((rows >= 40) & (rows < 70), "left", "left+right")
    for foot in FEET:
        for kind in ("cmd", "meas", "true"):
            for c in COMPONENTS:
                log[f"{foot}_{kind}_{c}"] = np.zeros(n)
            log[f"{foot}_{kind}_fz"] = np.full(n, 150.0)
        log[f"{foot}_cop_margin"] = np.full(n, 0.03)
        log[f"{foot}_friction_use"] = np.full(n, 0.1)
        log[f"{foot}_meas_in_K"] = np.ones(n, dtype=bool)
    for c in ("lx", "ly", "lz", "ax", "ay", "az"):
        log[f"H_{c}"] = np.zeros(n)
        log[f"H_ref_{c}"] = np.zeros(n)
    for a in "xyz":
        log[f"com_{a}"] = np.zeros(n)
        log[f"com_ref_{a}"] = np.zeros(n)
    log["posture_error_norm"] = np.zeros(n)
    log["tau_j1"] = np.zeros(n)
    log["tau_j2"] = np.zeros(n)
    log["total_time"] = np.full(n, 1e-4)
    log["fallback"] = np.zeros(n, dtype=bool)
    log["k_violation"] = np.zeros(n)
    return pd.DataFrame(log)
