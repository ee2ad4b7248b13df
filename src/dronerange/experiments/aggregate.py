"""Means with Student-t confidence intervals over runs (a run = map x seed; DESIGN §6).

Every statistic is first computed per run (one job), then averaged over the
runs of a group; the interval is ``mean ± t_{(1+c)/2, n-1} · s / sqrt(n)``
with ``s`` the sample standard deviation (``ddof = 1``). A group of one run
has no interval (NaN half-width). NaN values (e.g. the success rate of a run
that accepted nothing) are left out of their statistic.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

CONFIDENCE = 0.95
RATE_COLUMNS = ("acceptance_rate", "success_rate", "delivery_rate")
METRIC_COLUMNS = ("recall", "precision", "edge_coverage")


@dataclass(frozen=True)
class Interval:
    mean: float
    half_width: float
    n: int

    @property
    def low(self) -> float:
        return self.mean - self.half_width

    @property
    def high(self) -> float:
        return self.mean + self.half_width


def mean_ci(values: Sequence[float] | np.ndarray | pd.Series,
            confidence: float = CONFIDENCE) -> Interval:
    """The mean and Student-t half-width of finite ``values``.

    >>> ci = mean_ci([1.0, 2.0, 3.0])
    >>> round(ci.mean, 6), round(ci.half_width, 4), ci.n
    (2.0, 2.4841, 3)
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return Interval(float("nan"), float("nan"), 0)
    mean = float(x.mean())
    if n == 1:
        return Interval(mean, float("nan"), 1)
    sem = float(x.std(ddof=1)) / np.sqrt(n)
    t = float(stats.t.ppf(0.5 + confidence / 2, df=n - 1))
    return Interval(mean, float(t * sem), n)


def with_rates(points: pd.DataFrame) -> pd.DataFrame:
    """Add acceptance, success and delivery rates over the first ``requests_done`` requests."""
    out = points.copy()
    done = out["requests_done"].astype(float)
    accepted = out["accepted"].astype(float)
    out["acceptance_rate"] = accepted / done
    out["success_rate"] = (out["delivered"] / accepted.where(accepted > 0)).astype(float)
    out["delivery_rate"] = out["delivered"] / done
    return out


def summarise(per_run: pd.DataFrame, by: Sequence[str], values: Sequence[str],
              confidence: float = CONFIDENCE) -> pd.DataFrame:
    """One row per group of ``by``: for each value ``V``, ``V`` (mean), ``V_ci`` (half-width),
    ``V_low``, ``V_high``; and ``runs``, the number of runs in the group.

    ``per_run`` holds one row per run and group (e.g. the points of each job).
    """
    records = []
    for key, group in per_run.groupby(list(by), sort=True, dropna=False):
        keys = key if isinstance(key, tuple) else (key,)
        record: dict[str, object] = dict(zip(by, keys, strict=True))
        record["runs"] = len(group)
        for name in values:
            ci = mean_ci(group[name].to_numpy(), confidence)
            record[name] = ci.mean
            record[f"{name}_ci"] = ci.half_width
            record[f"{name}_low"] = ci.low
            record[f"{name}_high"] = ci.high
        records.append(record)
    return pd.DataFrame.from_records(records)
