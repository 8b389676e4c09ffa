"""How the per-step cost grows from the 23-joint iCub to the whole 32-joint iCub."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["SCALING_COLUMNS", "scaling_rows"]

SCALING_COLUMNS = (
    "backend",
    "solver",
    "support",
    "small_model",
    "large_model",
    "small_median_us",
    "large_median_us",
    "growth",
    "small_dynamics_us",
    "large_dynamics_us",
    "dynamics_growth",
    "small_controller_us",
    "large_controller_us",
    "controller_growth",
    "small_peer_us",
    "large_peer_us",
    "peer_growth",
    "small_ratio_to_peer",
    "large_ratio_to_peer",
)


def _growth(large: float, small: float) -> float:
    return large / small if small and small == small and large == large else float("nan")


def scaling_rows(rows: Sequence[Mapping[str, Any]], small: str, large: str) -> list[dict[str, Any]]:
    """Pair the rows of two models by backend, solver and support.

    Args:
        rows: Rows of :func:`benchmarks.steps.measure_steps`.
        small: The smaller model's name.
        large: The larger model's name.

    Returns:
        One row per backend x solver x support measured on both models, with the medians of
        both and their ratio (``growth`` = large / small) for the whole step, the dynamics,
        the controller and the peer.
    """
    by_key = {(r["model"], r["backend"], r["solver"], r["support"]): r for r in rows}
    out = []
    for (model, backend, solver, support), a in by_key.items():
        if model != small:
            continue
        b = by_key.get((large, backend, solver, support))
        if b is None:
            continue
        out.append(
            {
                "backend": backend,
                "solver": solver,
                "support": support,
                "small_model": f"{small} ({a['n_joints']} joints)",
                "large_model": f"{large} ({b['n_joints']} joints)",
                "small_median_us": a["median_us"],
                "large_median_us": b["median_us"],
                "growth": _growth(b["median_us"], a["median_us"]),
                "small_dynamics_us": a["dynamics_median_us"],
                "large_dynamics_us": b["dynamics_median_us"],
                "dynamics_growth": _growth(b["dynamics_median_us"], a["dynamics_median_us"]),
                "small_controller_us": a["controller_median_us"],
                "large_controller_us": b["controller_median_us"],
                "controller_growth": _growth(b["controller_median_us"], a["controller_median_us"]),
                "small_peer_us": a.get("peer_median_us", float("nan")),
                "large_peer_us": b.get("peer_median_us", float("nan")),
                "peer_growth": _growth(
                    b.get("peer_median_us", float("nan")), a.get("peer_median_us", float("nan"))
                ),
                "small_ratio_to_peer": a.get("ratio_to_peer", float("nan")),
                "large_ratio_to_peer": b.get("ratio_to_peer", float("nan")),
            }
        )
    return out
