"""Statistics of a sweep: survival rates with Wilson intervals, paired differences between
backends over seeds, and Pareto fronts.

A run survived when it did not fail (``survived``: outcome ``completed`` or ``degraded``,
:data:`wbc.sweep.results.SURVIVED_OUTCOMES`); the degraded runs are counted again on their
own, with their rate and its interval, so that a survival never hides them. Rows without a
result (``status`` other than ``ok``) are counted apart (``no_result``) and left out of every
rate and difference; they are listed in the report, never dropped.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats as scipy_stats

__all__ = ["paired_differences", "pareto_front", "survival_table", "wilson_interval"]

CONFIDENCE = 0.95


def wilson_interval(
    successes: int, trials: int, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion.

    Args:
        successes: Successes, 0 <= successes <= trials.
        trials: Trials (0 gives ``(nan, nan)``).
        confidence: Two-sided level.

    Returns:
        ``(low, high)``, within [0, 1].
    """
    if trials == 0:
        return math.nan, math.nan
    z = float(scipy_stats.norm.ppf(0.5 + confidence / 2.0))
    p = successes / trials
    denominator = 1.0 + z**2 / trials
    centre = (p + z**2 / (2.0 * trials)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / trials + z**2 / (4.0 * trials**2)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def survival_table(rows: pd.DataFrame, by: Sequence[str]) -> pd.DataFrame:
    """Survival rate and degraded rate, each with its Wilson interval, per group.

    A run is counted once per group: an axis over another run's options repeats a run in
    the plan (the same ``run_id`` for every value of that axis).

    Args:
        rows: Run rows (``status``, ``survived``, ``outcome``; ``run_id`` when a run may
            appear more than once).
        by: Grouping columns (``["backend"]``, ``["backend", "push_phase"]``).

    Returns:
        One row per group: ``by``, ``runs`` (with a result), ``survived`` (degraded
        included), ``rate``, ``ci_low``, ``ci_high``, ``degraded``, ``degraded_rate``,
        ``degraded_ci_low``, ``degraded_ci_high`` (of the same runs), ``no_result``.
    """
    if "run_id" in rows:
        rows = rows.drop_duplicates([*by, "run_id"])
    out = []
    for key, group in rows.groupby(list(by), sort=True, dropna=False):
        ok = group["status"] == "ok"
        survived = int(group.loc[ok, "survived"].astype(bool).sum())
        degraded = int((group.loc[ok, "outcome"] == "degraded").sum())
        runs = int(ok.sum())
        low, high = wilson_interval(survived, runs)
        degraded_low, degraded_high = wilson_interval(degraded, runs)
        keys = key if isinstance(key, tuple) else (key,)
        out.append(
            {
                **dict(zip(by, keys, strict=True)),
                "runs": runs,
                "survived": survived,
                "rate": survived / runs if runs else math.nan,
                "ci_low": low,
                "ci_high": high,
                "degraded": degraded,
                "degraded_rate": degraded / runs if runs else math.nan,
                "degraded_ci_low": degraded_low,
                "degraded_ci_high": degraded_high,
                "no_result": int((~ok).sum()),
            }
        )
    return pd.DataFrame(out)


def mean_interval(values: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """Mean of ``values`` and its Student-t interval, ``(mean, low, high)`` (NaN bounds
    below two values; zero width when every value is equal)."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan, math.nan
    mean = float(np.mean(values))
    if n < 2:
        return mean, math.nan, math.nan
    half = (
        float(scipy_stats.t.ppf(0.5 + confidence / 2.0, n - 1))
        * float(np.std(values, ddof=1))
        / math.sqrt(n)
    )
    return mean, mean - half, mean + half


def paired_differences(
    rows: pd.DataFrame, metrics: Sequence[str], pair_on: str = "variant_id"
) -> pd.DataFrame:
    """Differences between every two backends over the variants (and seeds) both ran.

    Survival (``survived`` among ``metrics``) is paired over the variants where both runs
    gave a result (difference of 0/1 outcomes: the difference of the survival rates on the
    same variants); any other metric over the variants both survived.

    Returns:
        One row per backend pair and metric: ``backend_a``, ``backend_b``, ``metric``,
        ``pairs``, ``mean_a``, ``mean_b``, ``difference`` (a - b, mean over pairs),
        ``ci_low``, ``ci_high`` (95 % Student t), ``a_only`` and ``b_only`` (pairs where
        only a, or only b, survived).
    """
    ok = rows[rows["status"] == "ok"]
    out = []
    backends = sorted(ok["backend"].unique())
    for a, b in itertools.combinations(backends, 2):
        left = ok[ok["backend"] == a].set_index(pair_on)
        right = ok[ok["backend"] == b].set_index(pair_on)
        common = left.index.intersection(right.index)
        sa = left.loc[common, "survived"].astype(bool)
        sb = right.loc[common, "survived"].astype(bool)
        for metric in metrics:
            if metric == "survived":
                xa, xb = sa.to_numpy(float), sb.to_numpy(float)
            else:
                both = common[(sa & sb).to_numpy()]
                xa = left.loc[both, metric].to_numpy(float)
                xb = right.loc[both, metric].to_numpy(float)
                finite = np.isfinite(xa) & np.isfinite(xb)
                xa, xb = xa[finite], xb[finite]
            difference, low, high = mean_interval(xa - xb)
            out.append(
                {
                    "backend_a": a,
                    "backend_b": b,
                    "metric": metric,
                    "pairs": len(xa),
                    "mean_a": float(np.mean(xa)) if len(xa) else math.nan,
                    "mean_b": float(np.mean(xb)) if len(xb) else math.nan,
                    "difference": difference,
                    "ci_low": low,
                    "ci_high": high,
                    "a_only": int((sa & ~sb).sum()),
                    "b_only": int((sb & ~sa).sum()),
                }
            )
    return pd.DataFrame(out)


def pareto_front(points: np.ndarray) -> np.ndarray:
    """Which points no other point dominates (every coordinate <=, one <), to minimise.

    Args:
        points: Shape (n, d).

    Returns:
        Boolean mask, shape (n,).
    """
    points = np.asarray(points, dtype=float)
    front = np.ones(len(points), dtype=bool)
    for i, p in enumerate(points):
        dominated = np.all(points <= p, axis=1) & np.any(points < p, axis=1)
        front[i] = not dominated.any()
    return front
