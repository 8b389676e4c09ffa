"""Repeats and their seeds, paired across backends.

A repeat's seed is the only source of randomness of its runs: it is written into the
scenario keys of ``repeats.seed_keys`` (the force/torque noise's ``measurement.seed`` by
default) and it seeds every random axis and random push draw, one independent stream per
key. No stream depends on the backend, so every backend of a repeat sees the same pushes,
the same variant and the same noise sequence; two seeds give independent draws.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

from wbc.sweep.spec import RandomDraw, RepeatSpec

__all__ = ["draw", "seed_overrides", "stream"]


def stream(seed: int, name: str) -> np.random.Generator:
    """The random generator of the quantity ``name`` (a scenario key) for one seed.

    Args:
        seed: The repeat's seed, >= 0.
        name: What is drawn; different names give independent streams.
    """
    digest = int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:8], "little")
    return np.random.default_rng(np.random.SeedSequence([seed, digest]))


def draw(random: RandomDraw, seed: int, name: str) -> float:
    """The value of a random axis for one seed (rounded to 12 significant digits, so that a
    value reads back as written)."""
    rng = stream(seed, name)
    if random.distribution == "uniform":
        value = rng.uniform(random.a, random.b)
    elif random.distribution == "loguniform":
        value = float(np.exp(rng.uniform(np.log(random.a), np.log(random.b))))
    elif random.distribution == "normal":
        value = rng.normal(random.a, random.b)
    else:  # integers, both ends included
        return float(rng.integers(int(random.a), int(random.b), endpoint=True))
    return float(f"{value:.12g}")


def seed_overrides(repeats: RepeatSpec, seed: int) -> tuple[tuple[str, Any], ...]:
    """The overrides that give a run its repeat's seed."""
    return tuple((key, seed) for key in repeats.seed_keys)
