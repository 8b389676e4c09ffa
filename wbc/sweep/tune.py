"""The fair tuning protocol: the same budget, design and objective for every backend.

Every tuned backend run gets ``tune.budget`` gain evaluations from the same design (scrambled
Sobol points of the spec's seed, or an even grid), each one run on every *training* variant
(the spec's axes with the ``repeats`` seeds); its default gains are run too, as a reference
outside the budget. One objective ranks the evaluations of every backend alike, survival
first, then momentum error and force continuity:

1. more survived training runs (that did not fail: ``completed`` or ``degraded``; the
   degraded ones are counted in the table too);
2. then a lower ``momentum / momentum_scale + continuity / continuity_scale``, with
   ``momentum`` the median RMS of the linear momentum error (kg m/s) and ``continuity`` the
   median over the runs of the largest commanded force rate of any foot (N/s), both over the
   survived runs (an evaluation with none ranks last in this term).

The best evaluation's gains, and the default ones, are then run on the *held-out* variants
(the same axes with ``tune.held_out`` seeds, which draw other random values and noise): the
tuning never saw them.
"""

from __future__ import annotations

import json
import math
import warnings
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from wbc.sweep.spec import ParameterSpec, TuneSpec

__all__ = [
    "MOMENTUM_METRIC",
    "Evaluation",
    "continuity",
    "design",
    "rank_evaluations",
]

MOMENTUM_METRIC = "momentum_linear_rms_kgm_per_s"
_RATE_SUFFIX = "_cmd_max_force_rate_N_per_s"
DEFAULT = "default"


class Evaluation(NamedTuple):
    """One set of gains of one backend run.

    Attributes:
        gains_id: ``default`` or ``e000``, ``e001``...
        overrides: The overrides that set them.
        values: Parameter key to its value (empty for the defaults).
    """

    gains_id: str
    overrides: tuple[tuple[str, Any], ...]
    values: dict[str, float]


def _value(parameter: ParameterSpec, unit: float) -> float:
    if parameter.log:
        value = math.exp(
            math.log(parameter.low) + unit * (math.log(parameter.high) - math.log(parameter.low))
        )
    else:
        value = parameter.low + unit * (parameter.high - parameter.low)
    return float(f"{value:.6g}")


def _setting(parameter: ParameterSpec, value: float) -> Any:
    if parameter.scale is None:
        return value
    return [float(f"{value * s:.6g}") for s in parameter.scale]


def design(tune: TuneSpec, label: str) -> list[Evaluation]:
    """The defaults and the ``budget`` evaluations of one run label."""
    from scipy.stats import qmc

    parameters = tune.parameters[label]
    d = len(parameters)
    if tune.design == "sobol":
        with warnings.catch_warnings():  # a budget that is not a power of 2 is fine here
            warnings.simplefilter("ignore", UserWarning)
            units = qmc.Sobol(d, scramble=True, seed=tune.seed).random(tune.budget)
    else:
        side = round(tune.budget ** (1.0 / d))
        axis = np.linspace(0.0, 1.0, side)
        units = np.array(np.meshgrid(*[axis] * d, indexing="ij")).reshape(d, -1).T
    evaluations = [Evaluation(DEFAULT, (), {})]
    for i, unit in enumerate(units):
        values = {p.key: _value(p, float(u)) for p, u in zip(parameters, unit, strict=True)}
        overrides = tuple((p.key, _setting(p, values[p.key])) for p in parameters)
        evaluations.append(Evaluation(f"e{i:03d}", overrides, values))
    return evaluations


def continuity(rows: pd.DataFrame) -> pd.Series:
    """Largest commanded force rate of any foot per row, N/s."""
    columns = [c for c in rows.columns if c.endswith(_RATE_SUFFIX)]
    return rows[columns].max(axis=1)


def rank_evaluations(rows: pd.DataFrame, tune: TuneSpec) -> pd.DataFrame:
    """The objective of every evaluation (see the module docstring), ranked per backend.

    Args:
        rows: Training rows (``backend``, ``gains_id``, ``gains``, ``status``, ``survived``,
            ``outcome`` and the metrics).

    Returns:
        One row per backend and evaluation: ``backend``, ``gains_id``, ``gains``,
        ``in_budget``, ``runs``, ``no_result``, ``survived``, ``degraded`` (of the survived),
        ``momentum``, ``continuity``, ``score``, ``rank`` (1: the best; the defaults are
        ranked with the others but cannot be chosen: ``in_budget`` False).
    """
    ok = rows[rows["status"] == "ok"].copy()
    ok["continuity"] = continuity(ok)
    out = []
    for (backend, gains_id), group in rows.groupby(["backend", "gains_id"], sort=True):
        mine = ok[(ok["backend"] == backend) & (ok["gains_id"] == gains_id)]
        alive = mine[mine["survived"].astype(bool)]
        momentum = float(alive[MOMENTUM_METRIC].median()) if len(alive) else math.nan
        rate = float(alive["continuity"].median()) if len(alive) else math.nan
        score = momentum / tune.momentum_scale + rate / tune.continuity_scale
        out.append(
            {
                "backend": backend,
                "gains_id": gains_id,
                "gains": group["gains"].iloc[0],
                "in_budget": gains_id != DEFAULT,
                "runs": len(group),
                "no_result": int((group["status"] != "ok").sum()),
                "survived": len(alive),
                "degraded": int((alive["outcome"] == "degraded").sum()),
                "momentum": momentum,
                "continuity": rate,
                "score": score if math.isfinite(score) else math.inf,
            }
        )
    table = pd.DataFrame(out)
    table = table.sort_values(["backend", "survived", "score"], ascending=[True, False, True])
    table["rank"] = table.groupby("backend").cumcount() + 1
    return table.reset_index(drop=True)


def best(table: pd.DataFrame) -> dict[str, str]:
    """The chosen evaluation of each backend: the best-ranked one inside the budget."""
    chosen = table[table["in_budget"]].sort_values("rank").groupby("backend").head(1)
    return dict(zip(chosen["backend"], chosen["gains_id"], strict=True))


def gains_json(evaluation: Evaluation) -> str:
    """An evaluation's values as the ``gains`` column."""
    return json.dumps(evaluation.values, sort_keys=True)
