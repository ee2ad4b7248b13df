"""Statistics for clustered runs: runs nest in maps, maps in families (docs/experiments.md).

A run is a map x seed. Seeds of one map share its geometry, its buildings and its budget,
so two runs on one map are not independent draws: treating the 560 runs of the paper
profile as 560 independent values understates every interval. Here the unit of
replication is the **map** (a cluster), and a result is given per **family** (random
graphs, grids, cities) and pooled over the families with **equal weights** (each family
counts once, whatever its number of runs).

Two tools, one per kind of quantity:

* **Paired differences** (the verdicts): :func:`cluster_t`, the cluster-robust (CR1)
  standard error of a mean with a Student-t interval on ``G - 1`` degrees of freedom (``G``
  maps). It is analytic, so it also gives the p-values that the multiple-comparison
  corrections (:func:`holm`, :func:`fdr_bh`) need. :func:`pool` averages the families
  with equal weights; its degrees of freedom come from Welch-Satterthwaite.
* **Levels in [0, 1]** (the table's cells, the curves): :func:`two_stage_bootstrap`, which
  resamples maps within each family, then seeds within each drawn map, from a seeded
  :class:`numpy.random.Generator`, and weights the families equally. Its percentile
  interval never leaves the values' range.

Half-widths print with :func:`format_effect` / :func:`format_half`: enough digits to be
non-zero, or ``< 0.0005``.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import special

CONFIDENCE = 0.95
RESAMPLES = 2000
SEED = 0xC1A5  # the bootstrap's generator: the same runs always give the same bounds
SMALLEST = 0.0005  # half-widths below this print as "< 0.0005"


@dataclass(frozen=True)
class Effect:
    """A mean with its cluster-robust standard error and Student-t degrees of freedom.

    ``runs`` counts the finite values, ``maps`` the clusters they fall in. ``se`` and
    ``df`` are NaN when the effect has fewer than two clusters (no interval).
    """

    mean: float
    se: float
    df: float
    runs: int
    maps: int

    def half_width(self, confidence: float = CONFIDENCE) -> float:
        """Half the width of the two-sided ``confidence`` interval."""
        if not (np.isfinite(self.se) and np.isfinite(self.df)):
            return float("nan")
        return float(special.stdtrit(self.df, 0.5 + confidence / 2) * self.se)

    def interval(self, confidence: float = CONFIDENCE) -> tuple[float, float]:
        """The two-sided ``confidence`` interval (NaN bounds without one)."""
        h = self.half_width(confidence)
        return self.mean - h, self.mean + h

    def p_above(self, bound: float = 0.0) -> float:
        """One-sided p-value of ``mean > bound`` (H0: the true mean is ``<= bound``).

        NaN without an interval; a zero standard error gives 0 or 1.
        """
        if not (np.isfinite(self.se) and np.isfinite(self.df)) or not np.isfinite(self.mean):
            return float("nan")
        if self.se == 0.0:
            return 0.0 if self.mean > bound else 1.0
        return float(special.stdtr(self.df, -(self.mean - bound) / self.se))

    def p_below(self, bound: float = 0.0) -> float:
        """One-sided p-value of ``mean < bound``."""
        return Effect(-self.mean, self.se, self.df, self.runs, self.maps).p_above(-bound)

    def p_within(self, margin: float) -> float:
        """p-value of ``|mean| < margin`` (two one-sided tests, TOST: the larger p)."""
        return max(self.p_above(-margin), self.p_below(margin))


def cluster_t(values: Sequence[float] | np.ndarray, clusters: Sequence[object] | np.ndarray
              ) -> Effect:
    """The mean of finite ``values`` and its CR1 cluster-robust standard error.

    ``clusters[i]`` names the cluster (the map) of ``values[i]``. For the intercept-only
    model ``y = mu + u`` the sandwich estimator is
    ``V = G / (G - 1) * sum_g (sum_{i in g} (y_i - ybar))^2 / N^2`` with ``G`` clusters and
    ``N`` values; the interval is Student-t with ``G - 1`` degrees of freedom. With one
    value a cluster it is the ordinary t interval (up to ``N / (N - 1)`` against ``ddof=1``:
    identical); with equal cluster sizes it is the t interval over the cluster means.

    >>> e = cluster_t([1.0, 3.0, 2.0, 4.0], ["a", "a", "b", "b"])
    >>> e.mean, round(e.se, 6), e.df, e.maps
    (2.5, 0.5, 1.0, 2)
    """
    y = np.asarray(values, dtype=float)
    g = np.asarray(clusters, dtype=object)
    keep = np.isfinite(y)
    y, g = y[keep], g[keep]
    n = len(y)
    if n == 0:
        return Effect(float("nan"), float("nan"), float("nan"), 0, 0)
    mean = float(y.mean())
    _, index = np.unique(g.astype(str), return_inverse=True)
    n_clusters = int(index.max()) + 1
    if n_clusters < 2:
        return Effect(mean, float("nan"), float("nan"), n, n_clusters)
    score = np.bincount(index, weights=y - mean, minlength=n_clusters)
    var = n_clusters / (n_clusters - 1) * float((score ** 2).sum()) / n ** 2
    return Effect(mean, float(np.sqrt(var)), float(n_clusters - 1), n, n_clusters)


def pool(effects: Sequence[Effect]) -> Effect:
    """The families' effects averaged with equal weights.

    ``mean = sum(m_f) / F``, ``se^2 = sum(se_f^2) / F^2`` (the families' maps are
    disjoint, so independent), degrees of freedom by Welch-Satterthwaite:
    ``(sum a_f)^2 / sum(a_f^2 / df_f)`` with ``a_f = se_f^2 / F^2``. A family without an
    interval leaves the pool without one. A single family is returned as it is.

    >>> a, b = Effect(0.1, 0.02, 9.0, 200, 10), Effect(0.3, 0.02, 9.0, 200, 10)
    >>> p = pool([a, b])
    >>> round(p.mean, 6), round(p.se, 6), round(p.df, 6), p.runs, p.maps
    (0.2, 0.014142, 18.0, 400, 20)
    """
    effects = [e for e in effects if e.runs > 0]
    if not effects:
        return Effect(float("nan"), float("nan"), float("nan"), 0, 0)
    if len(effects) == 1:
        return effects[0]
    f = len(effects)
    mean = float(np.mean([e.mean for e in effects]))
    runs, maps = sum(e.runs for e in effects), sum(e.maps for e in effects)
    parts = np.array([e.se ** 2 / f ** 2 for e in effects])
    dfs = np.array([e.df for e in effects])
    if not (np.isfinite(parts).all() and np.isfinite(dfs).all()):
        return Effect(mean, float("nan"), float("nan"), runs, maps)
    total = float(parts.sum())
    denominator = float((parts ** 2 / dfs).sum())
    df = total ** 2 / denominator if denominator > 0 else float(dfs.sum())
    return Effect(mean, float(np.sqrt(total)), df, runs, maps)


def by_family(values: Sequence[float] | np.ndarray, maps: Sequence[object] | np.ndarray,
              families: Sequence[object] | np.ndarray) -> dict[str, Effect]:
    """:func:`cluster_t` per family, and ``"pooled"``: the families with equal weights."""
    y = np.asarray(values, dtype=float)
    m = np.asarray(maps, dtype=object)
    fam = np.asarray(families, dtype=object).astype(str)
    out: dict[str, Effect] = {}
    for name in dict.fromkeys(fam):
        mask = fam == name
        out[str(name)] = cluster_t(y[mask], m[mask])
    out["pooled"] = pool(list(out.values()))
    return out


def two_stage_bootstrap(values: Sequence[float] | np.ndarray,
                        maps: Sequence[object] | np.ndarray,
                        families: Sequence[object] | np.ndarray | None = None, *,
                        confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
                        rng: np.random.Generator | None = None
                        ) -> tuple[float, float, float]:
    """The equal-family-weight mean of finite ``values`` and its two-stage bootstrap interval.

    Per resample and family: draw the family's maps with replacement, then, within each
    drawn map, its seeds (values) with replacement; the family's resampled mean is the
    mean of the drawn values, and the pooled one the mean over the families. The bounds
    are the ``(1 -+ confidence) / 2`` quantiles of the resampled pooled means. ``rng``
    defaults to ``numpy.random.default_rng(SEED)``, so the same runs give the same bounds.

    Returns ``(mean, low, high)``; NaN bounds when a family has one value only.

    >>> m, lo, hi = two_stage_bootstrap([0.6, 0.7, 0.8, 0.9], ["a", "a", "b", "b"])
    >>> round(m, 3), 0.6 <= lo <= m <= hi <= 0.9
    (0.75, True)
    """
    y = np.asarray(values, dtype=float).reshape(-1, 1)
    means, lows, highs = bootstrap_columns(y, maps, families, confidence=confidence,
                                           resamples=resamples, rng=rng)
    return float(means[0]), float(lows[0]), float(highs[0])


def bootstrap_columns(values: np.ndarray, maps: Sequence[object] | np.ndarray,
                      families: Sequence[object] | np.ndarray | None = None, *,
                      confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
                      rng: np.random.Generator | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`two_stage_bootstrap` of every column of ``values`` (runs x columns) at once.

    The columns share the resampled maps and seeds (one draw serves every metric of a
    run); NaN values are left out of their column only. Returns the means, the lower and
    the upper bounds, one per column. A resample is a matrix of counts (how often each run
    was drawn), so the draws of one layout of runs (``maps``, ``families``) are made once
    and reused by every group with that layout when ``rng`` is the default.
    """
    y = np.asarray(values, dtype=float)
    means, lows, highs = bootstrap_groups(y[None], maps, families, confidence=confidence,
                                          resamples=resamples, rng=rng)
    return means[0], lows[0], highs[0]


def bootstrap_groups(values: np.ndarray, maps: Sequence[object] | np.ndarray,
                     families: Sequence[object] | np.ndarray | None = None, *,
                     confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
                     rng: np.random.Generator | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`bootstrap_columns` of many groups of one layout (groups x runs x columns).

    Every group has the same runs in the same order (e.g. the points of each evaluated
    request count), so one draw serves them all. Returns ``(means, lows, highs)``, each
    groups x columns.
    """
    y = np.asarray(values, dtype=float)
    n_groups, n_runs, k = y.shape
    m = tuple(np.asarray(maps, dtype=object).astype(str))
    fam = tuple((np.zeros(n_runs, dtype=object) if families is None
                 else np.asarray(families, dtype=object)).astype(str))
    nan = np.full((n_groups, k), np.nan)
    if n_runs == 0:
        return nan, nan.copy(), nan.copy()
    names = list(dict.fromkeys(fam))
    fam_arr = np.asarray(fam, dtype=object)
    rows = [fam_arr == f for f in names]
    finite = np.isfinite(y)
    filled = np.where(finite, y, 0.0)
    counts = (_layout_counts(m, fam, resamples) if rng is None
              else _draw_counts(m, fam, resamples, rng))
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a column with no finite value
        fam_means = np.stack([filled[:, r].sum(axis=1) / finite[:, r].sum(axis=1)
                              for r in rows])  # families x groups x columns
        point = np.nanmean(fam_means, axis=0) if np.isfinite(fam_means).any() else nan
        enough = np.all(np.stack([finite[:, r].sum(axis=1) >= 2 for r in rows]), axis=0)
        draws = np.zeros((n_groups, resamples, k))
        for r, c in zip(rows, counts, strict=True):
            draws += (np.einsum("sn,gnk->gsk", c, filled[:, r])
                      / np.einsum("sn,gnk->gsk", c, finite[:, r].astype(float)))
        draws /= len(names)
        q = np.quantile(draws, [0.5 - confidence / 2, 0.5 + confidence / 2], axis=1)
    low = np.where(enough, q[0], np.nan)
    high = np.where(enough, q[1], np.nan)
    return np.asarray(point, dtype=float), low, high


@functools.lru_cache(maxsize=8)
def _layout_counts(maps: tuple[str, ...], families: tuple[str, ...], resamples: int
                   ) -> tuple[np.ndarray, ...]:
    """The default generator's draws for one layout of runs (cached: groups share it)."""
    counts = _draw_counts(maps, families, resamples, np.random.default_rng(SEED))
    for c in counts:
        c.setflags(write=False)
    return counts


def _draw_counts(maps: tuple[str, ...], families: tuple[str, ...], resamples: int,
                 rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Per family (in order of appearance): resamples x runs counts of the two-stage draw."""
    m = np.asarray(maps, dtype=object)
    fam = np.asarray(families, dtype=object)
    return tuple(_family_counts(m[fam == f], resamples, rng)
                 for f in dict.fromkeys(families))


def _family_counts(maps: np.ndarray, resamples: int, rng: np.random.Generator) -> np.ndarray:
    """How often each run of one family is drawn in each resample (resamples x runs).

    Stage 1 draws the family's maps with replacement; stage 2, within each drawn map, as
    many of its runs (seeds) as it has, with replacement.
    """
    _, index = np.unique(maps.astype(str), return_inverse=True)
    order = np.argsort(index, kind="stable")
    sizes = np.bincount(index)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    n, n_maps, width = len(maps), len(sizes), int(sizes.max())
    chosen = rng.integers(0, n_maps, size=(resamples, n_maps))  # stage 1: maps
    u = rng.random((resamples, n_maps, width))  # stage 2: seeds within each drawn map
    pick = np.floor(u * sizes[chosen][..., None]).astype(np.int64)
    valid = np.arange(width)[None, None, :] < sizes[chosen][..., None]
    position = starts[chosen][..., None] + pick  # in the map-sorted order
    run = order[np.where(valid, position, 0)]
    flat = (np.arange(resamples)[:, None, None] * n + run)[valid]
    return np.bincount(flat, minlength=resamples * n).reshape(resamples, n).astype(float)


def _family_draws(y: np.ndarray, maps: np.ndarray, resamples: int,
                  rng: np.random.Generator) -> np.ndarray:
    """One family's resampled means of ``y`` (resamples x columns; tests and checks)."""
    y = np.asarray(y, dtype=float).reshape(len(y), -1)
    c = _family_counts(np.asarray(maps, dtype=object), resamples, rng)
    finite = np.isfinite(y)
    return np.asarray((c @ np.where(finite, y, 0.0)) / (c @ finite.astype(float)))


def _adjusted(p_values: Sequence[float] | np.ndarray,
              adjust: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """``adjust`` applied to the finite p-values sorted ascending, capped at 1; NaN stays NaN."""
    p = np.asarray(p_values, dtype=float)
    out = np.full(p.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(p))
    if len(finite):
        order = finite[np.argsort(p[finite], kind="stable")]
        out[order] = np.minimum(adjust(p[order]), 1.0)
    return out


def holm(p_values: Sequence[float] | np.ndarray) -> np.ndarray:
    """Holm's step-down adjusted p-values (family-wise error); NaN stays NaN.

    >>> [round(float(p), 3) for p in holm([0.01, 0.04, 0.03])]
    [0.03, 0.06, 0.06]
    """
    def step_down(ascending: np.ndarray) -> np.ndarray:
        m = len(ascending)
        return np.maximum.accumulate((m - np.arange(m)) * ascending)

    return _adjusted(p_values, step_down)


def fdr_bh(p_values: Sequence[float] | np.ndarray) -> np.ndarray:
    """Benjamini-Hochberg adjusted p-values (false discovery rate); NaN stays NaN.

    >>> [round(float(p), 3) for p in fdr_bh([0.01, 0.04, 0.03])]
    [0.03, 0.04, 0.04]
    """
    def step_up(ascending: np.ndarray) -> np.ndarray:
        m = len(ascending)
        scaled = ascending * m / np.arange(1, m + 1)
        return np.minimum.accumulate(scaled[::-1])[::-1]

    return _adjusted(p_values, step_up)


CORRECTIONS = {"holm": holm, "fdr": fdr_bh}


def first_crossing(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray,
                   threshold: float) -> float:
    """Where the curve ``(x, y)`` first reaches ``threshold``, linear between its points.

    ``x[0]`` when the first point already reaches it; NaN when no point does. The fleet
    study's crossings (``x`` = evaluation index) and the report's learning speed
    (``x`` = requests) both read their curves with it.

    >>> first_crossing([10, 20, 30], [0.5, 0.7, 0.9], 0.8), first_crossing([10], [0.5], 0.8)
    (25.0, nan)
    """
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    hit = np.flatnonzero(ys >= threshold)
    if not len(hit):
        return math.nan
    i = int(hit[0])
    if i == 0 or ys[i] == ys[i - 1]:
        return float(xs[i])
    return float(xs[i - 1] + (threshold - ys[i - 1]) / (ys[i] - ys[i - 1]) * (xs[i] - xs[i - 1]))


def format_level(mean: float, low: float, high: float) -> str:
    """``0.955 [0.948, 0.961]``; four digits when the interval is narrower than +-0.005.

    An interval with no width at four digits prints as ``mean (± < 0.0005)``.

    >>> format_level(0.5, 0.4, 0.6), format_level(0.9971, 0.9968, 0.9975)
    ('0.500 [0.400, 0.600]', '0.9971 [0.9968, 0.9975]')
    >>> format_level(0.99712, 0.99711, 0.99714), format_level(0.5, float("nan"), 0.6)
    ('0.9971 (± < 0.0005)', '0.500')
    """
    if not np.isfinite(mean):
        return "—"
    if not (np.isfinite(low) and np.isfinite(high)):
        return f"{mean:.3f}"
    half = (high - low) / 2
    d = 3 if half >= 0.005 else 4
    if f"{low:.4f}" == f"{high:.4f}":  # no width at four digits
        return f"{mean:.4f} (± < 0.0005)"
    return f"{mean:.{d}f} [{low:.{d}f}, {high:.{d}f}]"


def format_half(half: float) -> str:
    """A half-width with enough digits to be non-zero, or ``< 0.0005``.

    >>> format_half(0.0123), format_half(0.0012), format_half(0.0001), format_half(float("nan"))
    ('0.012', '0.0012', '< 0.0005', '—')
    """
    if not np.isfinite(half):
        return "—"
    if half < SMALLEST:
        return "< 0.0005"
    return f"{half:.3f}" if half >= 0.005 else f"{half:.4f}"


def format_effect(mean: float, half: float, *, signed: bool = True) -> str:
    """``+0.012 ± 0.004``; four digits when the half-width is below 0.005.

    >>> format_effect(-0.00213, 0.00031), format_effect(0.02, 0.011), format_effect(0.5, 0.0)
    ('-0.0021 ± < 0.0005', '+0.020 ± 0.011', '+0.5000 ± < 0.0005')
    """
    if not np.isfinite(mean):
        return "—"
    digits = 3 if np.isfinite(half) and half >= 0.005 else 4
    text = f"{mean:+.{digits}f}" if signed else f"{mean:.{digits}f}"
    if not np.isfinite(half):
        return text
    return f"{text} ± {format_half(half)}"


__all__ = [
    "CONFIDENCE",
    "CORRECTIONS",
    "RESAMPLES",
    "SEED",
    "Effect",
    "bootstrap_columns",
    "bootstrap_groups",
    "by_family",
    "cluster_t",
    "fdr_bh",
    "first_crossing",
    "format_effect",
    "format_half",
    "format_level",
    "holm",
    "pool",
    "two_stage_bootstrap",
]
