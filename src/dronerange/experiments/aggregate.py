"""Means with Student-t confidence intervals over runs (a run = map x seed; DESIGN §6).

Every statistic is first computed per run (one job), then averaged over the
runs of a group; the interval is ``mean ± t_{(1+c)/2, n-1} · s / sqrt(n)``
with ``s`` the sample standard deviation (``ddof = 1``). A group of one run
has no interval (NaN half-width). NaN values (e.g. the success rate of a run
that accepted nothing) are left out of their statistic.

Rates and panel metrics lie in [0, 1], where a Student-t interval can leave the range
(``recall_high`` 1.009). For them :func:`summarise` takes ``interval="bootstrap"``: the
95% bootstrap percentile interval of the mean over runs (:func:`bootstrap_ci`,
2,000 resamples of the runs from a fixed seed, so reruns give the same bounds), which
stays inside the values' range. ``interval="cluster"`` respects the design instead: the
runs of one map are not independent, so :func:`dronerange.experiments.stats.bootstrap_columns`
resamples maps within each map family (the spec's kind: random, grid, city), then seeds
within each drawn map, and weights the families equally (docs/experiments.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from dronerange.errors import ParameterError

if TYPE_CHECKING:
    import pandas as pd

CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0xB007  # fixed: the same runs always give the same bounds
INTERVALS = ("t", "bootstrap", "cluster")
RATE_COLUMNS = ("acceptance_rate", "success_rate", "delivery_rate")
METRIC_COLUMNS = ("recall", "precision", "edge_coverage")


@dataclass(frozen=True)
class Interval:
    """A mean over ``n`` runs with its interval (``low``/``high`` default to mean ± half)."""

    mean: float
    half_width: float
    n: int
    lower: float | None = None
    upper: float | None = None

    @property
    def low(self) -> float:
        """The lower bound."""
        return self.mean - self.half_width if self.lower is None else self.lower

    @property
    def high(self) -> float:
        """The upper bound."""
        return self.mean + self.half_width if self.upper is None else self.upper


def mean_ci(values: Sequence[float] | np.ndarray | pd.Series,
            confidence: float = CONFIDENCE) -> Interval:
    """The mean and Student-t half-width of finite ``values``.

    >>> ci = mean_ci([1.0, 2.0, 3.0])
    >>> round(ci.mean, 6), round(ci.half_width, 4), ci.n
    (2.0, 2.4841, 3)
    """
    from scipy import stats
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


def bootstrap_ci(values: Sequence[float] | np.ndarray | pd.Series,
                 confidence: float = CONFIDENCE, *, resamples: int = BOOTSTRAP_RESAMPLES
                 ) -> Interval:
    """The mean and its bootstrap percentile interval over finite ``values``.

    The runs are resampled with replacement ``resamples`` times (a generator seeded
    with :data:`BOOTSTRAP_SEED`); the bounds are the ``(1 -+ confidence) / 2`` quantiles
    of the resampled means, so they never leave ``[min(values), max(values)]``.
    ``half_width`` is half the interval's width.

    >>> ci = bootstrap_ci([0.6, 0.7])
    >>> round(ci.mean, 3), round(ci.low, 3), round(ci.high, 3)
    (0.65, 0.6, 0.7)
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return Interval(float("nan"), float("nan"), 0)
    mean = float(x.mean())
    if n == 1:
        return Interval(mean, float("nan"), 1, float("nan"), float("nan"))
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    means = x[rng.integers(0, n, size=(resamples, n))].mean(axis=1)
    low, high = (float(q) for q in np.quantile(means, [0.5 - confidence / 2,
                                                       0.5 + confidence / 2]))
    return Interval(mean, (high - low) / 2, n, low, high)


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
              confidence: float = CONFIDENCE, *, interval: str = "t") -> pd.DataFrame:
    """One row per group of ``by``: each value's mean and interval, and the number of runs.

    For each value ``V``: ``V`` (mean), ``V_ci`` (half-width), ``V_low``, ``V_high``; and
    ``runs``, the number of runs in the group.

    ``per_run`` holds one row per run and group (e.g. the points of each job);
    ``interval`` is ``"t"`` (Student-t, :func:`mean_ci`), ``"bootstrap"``
    (:func:`bootstrap_ci`, bounded: for rates and metrics in [0, 1]) or ``"cluster"`` (the
    two-stage bootstrap over maps then seeds, families weighted equally; ``per_run`` needs
    a ``map`` column; the mean is then the equal-family-weight mean).
    """
    import pandas as pd
    if interval not in INTERVALS:
        raise ParameterError(f"interval must be one of {INTERVALS}, got {interval!r}")
    if interval == "cluster":
        return _summarise_clustered(per_run, by, values, confidence)
    ci_of = mean_ci if interval == "t" else bootstrap_ci
    records = []
    for key, group in per_run.groupby(list(by), sort=True, dropna=False):
        keys = key if isinstance(key, tuple) else (key,)
        record: dict[str, object] = dict(zip(by, keys, strict=True))
        record["runs"] = len(group)
        for name in values:
            ci = ci_of(group[name].to_numpy(), confidence)
            record[name] = ci.mean
            record[f"{name}_ci"] = ci.half_width
            record[f"{name}_low"] = ci.low
            record[f"{name}_high"] = ci.high
        records.append(record)
    return pd.DataFrame.from_records(records)


def _summarise_clustered(per_run: pd.DataFrame, by: Sequence[str], values: Sequence[str],
                         confidence: float) -> pd.DataFrame:
    """:func:`summarise` with the two-stage cluster bootstrap (one draw for every value).

    Groups with the same runs in the same order (each evaluated request count of the same
    runs, say) share one draw and are resampled together.
    """
    import pandas as pd

    from dronerange.experiments.stats import bootstrap_groups

    groups = [(key if isinstance(key, tuple) else (key,), group)
              for key, group in per_run.groupby(list(by), sort=True, dropna=False)]
    layouts: dict[tuple[str, ...], list[int]] = {}
    for i, (_, group) in enumerate(groups):
        layouts.setdefault(tuple(group["map"].astype(str)), []).append(i)
    results: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for maps, members in layouts.items():
        stacked = np.stack([groups[i][1][list(values)].to_numpy(dtype=float)
                            for i in members])
        means, lows, highs = bootstrap_groups(stacked, maps, [m.split(":", 1)[0] for m in maps],
                                              confidence=confidence)
        for j, i in enumerate(members):
            results[i] = (means[j], lows[j], highs[j])
    records = []
    for i, (keys, group) in enumerate(groups):
        record: dict[str, object] = dict(zip(by, keys, strict=True))
        record["runs"] = len(group)
        means, lows, highs = results[i]
        for j, name in enumerate(values):
            record[name] = float(means[j])
            record[f"{name}_ci"] = float((highs[j] - lows[j]) / 2)
            record[f"{name}_low"] = float(lows[j])
            record[f"{name}_high"] = float(highs[j])
        records.append(record)
    return pd.DataFrame.from_records(records)
