"""The scenario's disturbances as wrenches over time, as the runner applies them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc.scenario import Disturbance

__all__ = ["disturbance_wrenches", "external_wrenches", "link_schedule"]


def disturbance_wrenches(disturbance: Disturbance, times: np.ndarray) -> np.ndarray:
    """One disturbance's wrench at each time, shape (n, 6): force, N, and torque, N m, world
    axes. Active for ``0 <= t - start < duration``; a ``half_sine`` profile scales the peak
    by ``sin(pi (t - start) / duration)``."""
    elapsed = np.asarray(times, dtype=float) - disturbance.start
    active = (elapsed >= 0.0) & (elapsed < disturbance.duration)
    scale = active.astype(float)
    if disturbance.profile == "half_sine":
        scale[active] = np.sin(np.pi * elapsed[active] / disturbance.duration)
    return scale[:, None] * np.concatenate([disturbance.force, disturbance.torque])


def external_wrenches(disturbances: Sequence[Disturbance], times: np.ndarray) -> np.ndarray:
    """The disturbances' wrenches summed at each time, as the runner applies them over the
    physics step starting there, shape (n, 6): force, N, and torque, N m, world axes (each
    applied at its link's centre of mass, so the torque is not the moment about the robot's
    CoM)."""
    total = np.zeros((len(times), 6))
    for disturbance in disturbances:
        total += disturbance_wrenches(disturbance, times)
    return total


def link_schedule(
    disturbances: Sequence[Disturbance], times: np.ndarray
) -> tuple[tuple[str, ...], np.ndarray]:
    """The disturbances summed per link: the links, and their wrenches at each time, shape
    (links, n, 6) (two disturbances on one link at once add up)."""
    links = tuple(dict.fromkeys(d.link for d in disturbances))
    schedule = np.zeros((len(links), len(times), 6))
    for disturbance in disturbances:
        schedule[links.index(disturbance.link)] += disturbance_wrenches(disturbance, times)
    return links, schedule
